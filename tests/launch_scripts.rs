//! `launch_scripts/`: the node set's launch as a plain shell script (`launch.sh`, run for
//! real: a greedy team to the end, a killed agent, SIGTERM) and as a ROS 2 Python launch file
//! (`boxpush.launch.py`: compiled, its description built against stand-ins for the `launch`
//! package by `tests/launch_file_check.py`, and the commands it would start run as a team).
//!
//! ROS domains 73 to 76.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use serde_json::{json, Value};

use crate::node_procs::{exe, greedy_weights, python, read_step_log, signal_pid, Running};
use crate::util::{root, text};

const TEAM: u32 = 3;

fn launch_sh(dir: &Path, weights: &Path, domain: u16, episodes: u32, out: &Path) -> Running {
    let mut command = Command::new("bash");
    command
        .arg(root().join("launch_scripts/launch.sh"))
        .arg("--weights")
        .arg(weights)
        .args([
            "--team",
            &TEAM.to_string(),
            "--episodes",
            &episodes.to_string(),
        ])
        .args(["--seed", "3", "--domain-id", &domain.to_string()])
        .args(["--no-analyst", "--record", "--out"])
        .arg(out)
        .env("BOXPUSH", exe())
        .env(
            "RUST_LOG",
            "info,rustdds=error,ros2_client=error,ros2_client::rosout=info",
        );
    Running::spawn("launch.sh", command, dir)
}

/// The boxpush processes running on `domain` (their command line names it), as (pid,
/// command line).
fn nodes_on(domain: u16) -> Vec<(u32, String)> {
    let domain = domain.to_string();
    let mut found = Vec::new();
    for entry in std::fs::read_dir("/proc").expect("/proc").flatten() {
        let Ok(pid) = entry.file_name().to_string_lossy().parse::<u32>() else {
            continue;
        };
        let Ok(raw) = std::fs::read(entry.path().join("cmdline")) else {
            continue;
        };
        let args: Vec<String> = raw
            .split(|b| *b == 0)
            .map(|a| String::from_utf8_lossy(a).into_owned())
            .collect();
        let on_domain = args
            .windows(2)
            .any(|w| w[0] == "--domain-id" && w[1] == domain);
        if on_domain && args.first().is_some_and(|a| a == exe()) {
            found.push((pid, args.join(" ")));
        }
    }
    found
}

/// Waits until `path` exists and holds `needle`.
fn wait_for_text(path: &Path, needle: &str, limit: Duration, launch: &mut Running) {
    let start = Instant::now();
    loop {
        if std::fs::read_to_string(path).is_ok_and(|t| t.contains(needle)) {
            return;
        }
        if let Some(status) = launch.child.try_wait().expect("try_wait") {
            panic!("launch.sh exited ({status}) early\n{}", launch.logs());
        }
        assert!(
            start.elapsed() < limit,
            "no `{needle}` in {} within {limit:?}\n{}",
            path.display(),
            launch.logs()
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

fn eval_log(dir: &Path, weights: &Path, runs: u32, seed: u64) -> PathBuf {
    let path = dir.join("eval.csv");
    let output = Command::new(exe())
        .args(["eval", "--weights"])
        .arg(weights)
        .args(["--runs", &runs.to_string(), "--seed", &seed.to_string()])
        .arg("--step-log")
        .arg(&path)
        .env("RUST_LOG", "warn")
        .output()
        .expect("boxpush eval");
    assert!(output.status.success(), "{}", text(&output.stderr));
    path
}

fn summary_of(world_log: &Path) -> String {
    std::fs::read_to_string(world_log)
        .unwrap_or_default()
        .lines()
        .find(|l| l.starts_with("box_world: "))
        .unwrap_or_else(|| panic!("no summary in {}", world_log.display()))
        .to_owned()
}

#[test]
fn launch_sh_runs_a_greedy_team_to_the_end_and_exits_0() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let dir = tmp.path();
    let weights = greedy_weights(dir, TEAM);
    let out = dir.join("run");
    let mut launch = launch_sh(dir, &weights, 73, 2, &out);
    let status = launch.wait(Duration::from_secs(120));
    assert!(status.success(), "{status}\n{}", launch.logs());
    assert!(
        launch
            .stdout()
            .contains("launch.sh: all 5 nodes stopped cleanly"),
        "{}",
        launch.logs()
    );
    // The same trajectories as the in-process evaluator, so every node took part.
    let want = read_step_log(&eval_log(dir, &weights, 2, 3));
    assert_eq!(read_step_log(&out.join("steps.csv")), want);
    let summary = summary_of(&out.join("logs/world.log"));
    assert!(summary.starts_with("box_world: 2 episodes ("), "{summary}");
    assert!(
        summary.contains(&format!("), {} steps; absent agent-steps 0,", want.len())),
        "{summary}"
    );
    for i in 0..TEAM {
        let log = std::fs::read_to_string(out.join(format!("logs/agent_{i}.node.log")))
            .expect("agent log");
        assert!(log.contains(&format!("/team/agent_{i} ready")), "{log}");
    }
    assert!(out.join("bag/metadata.yaml").exists(), "the recorder's bag");
    assert!(nodes_on(73).is_empty(), "{:?}", nodes_on(73));
}

#[test]
fn launch_sh_stops_everything_and_exits_1_when_an_agent_is_killed() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let dir = tmp.path();
    let weights = greedy_weights(dir, TEAM);
    let out = dir.join("run");
    // Episodes 0: the world runs until stopped.
    let mut launch = launch_sh(dir, &weights, 75, 0, &out);
    wait_for_text(
        &out.join("logs/world.log"),
        "box_world: team of 3",
        Duration::from_secs(60),
        &mut launch,
    );
    let victims: Vec<u32> = nodes_on(75)
        .into_iter()
        .filter(|(_, cmd)| cmd.contains(" agent --id 1 "))
        .map(|(pid, _)| pid)
        .collect();
    assert_eq!(victims.len(), 1, "{:?}", nodes_on(75));
    assert!(signal_pid(victims[0], "KILL"));
    let status = launch.wait(Duration::from_secs(60));
    assert_eq!(status.code(), Some(1), "{}", launch.logs());
    assert!(
        launch
            .stderr()
            .contains("launch.sh: agent_1 stopped unexpectedly (signal 9)"),
        "{}",
        launch.logs()
    );
    assert!(nodes_on(75).is_empty(), "left running: {:?}", nodes_on(75));
    // The world was stopped by the forwarded SIGINT, not killed: it printed its summary.
    let summary = summary_of(&out.join("logs/world.log"));
    assert!(summary.ends_with("(stopped by signal)"), "{summary}");
}

#[test]
fn launch_sh_forwards_sigterm_to_every_node_and_exits_0() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let dir = tmp.path();
    let weights = greedy_weights(dir, TEAM);
    let out = dir.join("run");
    let mut launch = launch_sh(dir, &weights, 76, 0, &out);
    wait_for_text(
        &out.join("logs/world.log"),
        "box_world: team of 3",
        Duration::from_secs(60),
        &mut launch,
    );
    assert_eq!(nodes_on(76).len(), 5, "{:?}", nodes_on(76));
    launch.signal("TERM");
    let status = launch.wait(Duration::from_secs(60));
    assert!(status.success(), "{status}\n{}", launch.logs());
    assert!(
        launch
            .stderr()
            .contains("launch.sh: SIGTERM: stopping every node"),
        "{}",
        launch.logs()
    );
    assert!(nodes_on(76).is_empty(), "left running: {:?}", nodes_on(76));
    let summary = summary_of(&out.join("logs/world.log"));
    assert!(summary.ends_with("(stopped by signal)"), "{summary}");
    let recorder = std::fs::read_to_string(out.join("logs/recorder.log")).expect("recorder log");
    assert!(recorder.contains("(stop: SIGINT)"), "{recorder}");
    for i in 0..TEAM {
        let log = std::fs::read_to_string(out.join(format!("logs/agent_{i}.log"))).expect("log");
        assert!(log.contains(&format!("agent_{i}: ")), "{log}");
    }
}

#[test]
fn the_ros2_launch_file_compiles_and_its_commands_run_a_team() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let dir = tmp.path();
    let launch_file = root().join("launch_scripts/boxpush.launch.py");
    // Valid Python (compiled into the temporary folder, not next to the file).
    let output = Command::new(python())
        .args(["-c", "import py_compile, sys; py_compile.compile(sys.argv[1], cfile=sys.argv[2], doraise=True)"])
        .arg(&launch_file)
        .arg(dir.join("launch.pyc"))
        .output()
        .expect("python");
    assert!(output.status.success(), "{}", text(&output.stderr));

    let weights = greedy_weights(dir, TEAM);
    let out = dir.join("run");
    let values = json!({
        "weights": weights, "team": TEAM.to_string(), "episodes": "1", "seed": "5",
        "domain_id": "74", "analyst": "false", "record": "false", "out": out,
        "boxpush": exe(),
    });
    let args = dir.join("args.json");
    std::fs::write(&args, values.to_string()).expect("args");
    let described = dir.join("described.json");
    let output = Command::new(python())
        .arg(root().join("tests/launch_file_check.py"))
        .arg(&launch_file)
        .arg(&args)
        .arg(&described)
        .env("PYTHONDONTWRITEBYTECODE", "1")
        .output()
        .expect("python");
    assert!(
        output.status.success(),
        "{}{}",
        text(&output.stdout),
        text(&output.stderr)
    );
    let described: Value =
        serde_json::from_str(&std::fs::read_to_string(&described).expect("json")).expect("json");
    let declared: Vec<&str> = described["arguments"]
        .as_array()
        .expect("arguments")
        .iter()
        .map(|a| a.as_str().expect("name"))
        .collect();
    for name in ["config", "team", "weights", "episodes", "seed", "domain_id"] {
        assert!(
            declared.contains(&name),
            "{name} not declared: {declared:?}"
        );
    }
    let nodes = described["nodes"].as_array().expect("nodes");
    let names: Vec<&str> = nodes
        .iter()
        .map(|n| n["name"].as_str().expect("name"))
        .collect();
    assert_eq!(names, ["agent_0", "agent_1", "agent_2", "world"]);

    // Run what `ros2 launch` would start.
    std::fs::create_dir_all(out.join("logs")).expect("logs");
    let mut running = Vec::new();
    for node in nodes {
        let cmd: Vec<String> = serde_json::from_value(node["cmd"].clone()).expect("cmd");
        assert_eq!(cmd[0], exe());
        let mut command = Command::new(&cmd[0]);
        command.args(&cmd[1..]).env(
            "RUST_LOG",
            "info,rustdds=error,ros2_client=error,ros2_client::rosout=info",
        );
        for (k, v) in node["env"].as_object().expect("env") {
            command.env(k, v.as_str().expect("env value"));
        }
        assert_eq!(node["env"]["ROS_DOMAIN_ID"], json!("74"));
        running.push(Running::spawn(
            node["name"].as_str().expect("name"),
            command,
            dir,
        ));
    }
    let mut world = running.pop().expect("world");
    let status = world.wait(Duration::from_secs(120));
    assert!(status.success(), "{status}\n{}", world.logs());
    let want = read_step_log(&eval_log(dir, &weights, 1, 5));
    assert_eq!(read_step_log(&out.join("steps.csv")), want);
    assert!(
        world
            .stdout()
            .contains(&format!("), {} steps; absent agent-steps 0,", want.len())),
        "{}",
        world.logs()
    );
    for agent in &mut running {
        agent.signal("INT");
        let status = agent.wait(Duration::from_secs(30));
        assert!(
            status.success(),
            "{}: {status}\n{}",
            agent.name,
            agent.logs()
        );
    }
}
