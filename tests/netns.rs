//! The node set across hosts: two Linux network namespaces joined by a veth pair behave as
//! two machines on one link (each has its own interfaces, loopback and routes). The world
//! runs in one (`ip netns exec`), the agents in the other, and they run in lockstep over DDS
//! with no configuration: RustDDS sends its discovery (SPDP) multicast out of every
//! multicast-capable interface (`IP_MULTICAST_IF` per interface address), so the veth needs
//! an IPv4 address and its default MULTICAST flag, but no multicast route or peer list. The
//! second test shows that flag matters: with multicast off on the veth, nobody is found.
//!
//! Needs root (CI runs as root): the tests fail, never skip, without it. Namespace and
//! interface names carry the test's number and the pid, and a guard deletes them (and with
//! them the veth pair) however the test ends.
//!
//! ROS domains 71 and 72.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

use crate::node_procs::{exe, greedy_weights, read_step_log, Running};
use crate::util::text;

const TEAM: u32 = 3;

/// Runs `ip` with `args`, failing the test if it fails.
fn ip(args: &[&str]) {
    let output = Command::new("ip")
        .args(args)
        .stdin(Stdio::null())
        .output()
        .unwrap_or_else(|err| panic!("ip {}: {err}", args.join(" ")));
    assert!(
        output.status.success(),
        "ip {}: {}{}",
        args.join(" "),
        text(&output.stdout),
        text(&output.stderr)
    );
}

fn assert_root() {
    let output = Command::new("id").arg("-u").output().expect("id -u");
    assert_eq!(
        text(&output.stdout).trim(),
        "0",
        "the network-namespace tests need root (ip netns add); CI runs them as root"
    );
}

/// Two namespaces, "world" and "team", joined by a veth pair with 10.<net>.0.1/24 and .2/24;
/// both namespaces and the pair are deleted on drop.
struct TwoHosts {
    world: String,
    team: String,
}

impl TwoHosts {
    fn new(tag: u8, multicast: bool) -> Self {
        assert_root();
        let pid = std::process::id();
        let hosts = TwoHosts {
            world: format!("bpw{tag}-{pid}"),
            team: format!("bpt{tag}-{pid}"),
        };
        // Interface names: at most 15 bytes.
        let (vw, vt) = (format!("bvw{tag}{pid}"), format!("bvt{tag}{pid}"));
        ip(&["netns", "add", &hosts.world]);
        ip(&["netns", "add", &hosts.team]);
        ip(&["link", "add", &vw, "type", "veth", "peer", "name", &vt]);
        ip(&["link", "set", &vw, "netns", &hosts.world]);
        ip(&["link", "set", &vt, "netns", &hosts.team]);
        let mc = if multicast { "on" } else { "off" };
        for (ns, dev, host) in [(&hosts.world, &vw, 1), (&hosts.team, &vt, 2)] {
            let addr = format!("10.{tag}.0.{host}/24");
            ip(&["-n", ns, "addr", "add", &addr, "dev", dev]);
            ip(&["-n", ns, "link", "set", dev, "multicast", mc]);
            ip(&["-n", ns, "link", "set", dev, "up"]);
            ip(&["-n", ns, "link", "set", "lo", "up"]);
        }
        hosts
    }

    /// `boxpush args...` inside namespace `ns`.
    fn boxpush(ns: &str, args: &[String]) -> Command {
        let mut command = Command::new("ip");
        command
            .args(["netns", "exec", ns, exe()])
            .args(args)
            .env("RUST_LOG", "info,rustdds=error,ros2_client=error");
        command
    }
}

impl Drop for TwoHosts {
    fn drop(&mut self) {
        // Deleting a namespace deletes the veth end inside it, and so the pair.
        for ns in [&self.world, &self.team] {
            let _ = Command::new("ip")
                .args(["netns", "del", ns])
                .stderr(Stdio::null())
                .status();
        }
    }
}

/// `config` with `replacements` applied (each must be found), written into `dir`.
fn config_with(dir: &Path, config: &Path, replacements: &[(&str, &str)]) -> PathBuf {
    let mut body = std::fs::read_to_string(config).expect("config");
    for (from, to) in replacements {
        assert!(
            body.contains(from),
            "`{from}` is not in {}",
            config.display()
        );
        body = body.replacen(from, to, 1);
    }
    let path = dir.join("world.yaml");
    std::fs::write(&path, body).expect("write config");
    path
}

/// The world in one namespace and the team of [`TEAM`] agents in the other, one greedy
/// episode on `domain`; returns the world's summary line and its step log.
fn run_across(
    hosts: &TwoHosts,
    dir: &Path,
    weights: &Path,
    config: &Path,
    domain: u16,
    seed: u64,
) -> (String, PathBuf) {
    let s = |v: &str| v.to_owned();
    let mut agents = Vec::new();
    for id in 0..TEAM {
        let args = [
            s("agent"),
            s("--id"),
            id.to_string(),
            s("--weights"),
            weights.display().to_string(),
            s("--team"),
            TEAM.to_string(),
            s("--domain-id"),
            domain.to_string(),
            s("--log-file"),
            dir.join(format!("agent_{id}.log")).display().to_string(),
        ];
        agents.push(Running::spawn(
            &format!("agent_{id}"),
            TwoHosts::boxpush(&hosts.team, &args),
            dir,
        ));
    }
    let step_log = dir.join("steps.csv");
    let args = [
        s("world"),
        s("--config"),
        config.display().to_string(),
        s("--team"),
        TEAM.to_string(),
        s("--episodes"),
        s("1"),
        s("--seed"),
        seed.to_string(),
        s("--domain-id"),
        domain.to_string(),
        s("--step-log"),
        step_log.display().to_string(),
    ];
    let mut world = Running::spawn("world", TwoHosts::boxpush(&hosts.world, &args), dir);
    let status = world.wait(Duration::from_secs(120));
    let all_logs = || {
        let mut logs = world.logs();
        for agent in &agents {
            logs.push('\n');
            logs.push_str(&agent.logs());
        }
        logs
    };
    assert!(status.success(), "world: {status}\n{}", all_logs());
    let summary = world
        .stdout()
        .lines()
        .find(|l| l.starts_with("box_world: "))
        .unwrap_or_else(|| panic!("no summary\n{}", all_logs()))
        .to_owned();
    // The agents keep answering until stopped; SIGINT stops them cleanly.
    for agent in &mut agents {
        agent.signal("INT");
        let status = agent.wait(Duration::from_secs(30));
        assert!(
            status.success(),
            "{}: {status}\n{}",
            agent.name,
            agent.logs()
        );
    }
    (summary, step_log)
}

#[test]
fn a_greedy_episode_runs_in_lockstep_between_two_network_namespaces() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let dir = tmp.path();
    let weights = greedy_weights(dir, TEAM);
    let hosts = TwoHosts::new(71, true);
    let seed = 4;
    let config = weights.join("config.yaml");
    let (summary, step_log) = run_across(&hosts, dir, &weights, &config, 71, seed);

    // The in-process evaluator on the same weights and seed: the episode the nodes ran.
    let eval_log = dir.join("eval.csv");
    let output = Command::new(exe())
        .args(["eval", "--weights"])
        .arg(&weights)
        .args(["--runs", "1", "--seed", &seed.to_string(), "--step-log"])
        .arg(&eval_log)
        .env("RUST_LOG", "warn")
        .output()
        .expect("boxpush eval");
    assert!(output.status.success(), "{}", text(&output.stderr));
    let want = read_step_log(&eval_log);
    let got = read_step_log(&step_log);
    assert!(!want.is_empty());
    assert_eq!(got, want, "the nodes' episode is the evaluator's");
    assert!(summary.starts_with("box_world: 1 episodes ("), "{summary}");
    assert!(
        summary.contains(&format!(
            "), {} steps; absent agent-steps 0, dropped choices: late 0, future 0, duplicate \
             0, invalid region 0, unknown agent 0;",
            want.len()
        )),
        "every step with the whole team: {summary}"
    );
}

#[test]
fn without_multicast_on_the_link_the_world_finds_no_agent() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let dir = tmp.path();
    let weights = greedy_weights(dir, TEAM);
    let hosts = TwoHosts::new(72, false);
    // Short timeouts: the world gives up on discovery after 3 s, then each step waits 10 ms.
    let config = config_with(
        dir,
        &weights.join("config.yaml"),
        &[
            ("choice_timeout_ms: 1000", "choice_timeout_ms: 10"),
            ("startup_timeout_s: 30.0", "startup_timeout_s: 3.0"),
            ("max_steps: 150", "max_steps: 20"),
        ],
    );
    let (summary, step_log) = run_across(&hosts, dir, &weights, &config, 72, 4);
    let steps = read_step_log(&step_log).len();
    assert_eq!(steps, 20, "{summary}");
    assert!(
        summary.contains(&format!(
            "20 steps; absent agent-steps {}, dropped",
            20 * TEAM
        )),
        "{summary}"
    );
}
