//! The fault suite (issue 8, docs/faults.md), over real DDS with real processes: agents
//! SIGKILLed at random steps and restarted, stalled (SIGSTOP past the timeout, then SIGCONT)
//! and started late, in greedy and in train mode with a team of 10; the world, the analyst
//! and the recorder killed under `boxpush launch`; 10,000 bad choices (and garbage bytes)
//! from a foreign Eclipse Cyclone DDS participant (tests/cyclone_hostile.py); and nodes on
//! another ROS domain that never see the team (tests/cyclone_domain_watch.py).
//!
//! The random draws (which agent, when) come from a seed printed by each test;
//! `BOXPUSH_FAULT_SEED=N` replays one.
//!
//! ROS domain ids taken here: 90 (greedy team under faults), 91 (train-mode team under
//! faults), 92 (the world killed), 93 (the analyst and the recorder killed), 94 (agents
//! without a world), 95 (hostile choices), 96 and 97 (domain isolation).

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::Value;

use crate::node_procs::{
    count_after, evaluated_steps, exe, greedy_weights, node_log, processes_on_domain, python,
    read_step_log, signal_pid, wait_until_stepping, world_summary, Running, WAIT,
};
use crate::util::{boxpush, root, strong_config_edited, text};

/// The team of the agent-fault runs (the 10).
const TEAM: u32 = 10;
/// SIGKILL trials per mode.
const KILL_TRIALS: usize = 20;
/// The choice timeout of the fault runs: long enough that a healthy agent on a busy 2-core
/// machine is never late, short enough that a dead one costs little.
const CHOICE_TIMEOUT_MS: u64 = 400;

/// The seed of a test's random draws: `BOXPUSH_FAULT_SEED`, else the clock. Printed, so a
/// failure can be replayed.
fn fault_seed(test: &str) -> u64 {
    let seed = std::env::var("BOXPUSH_FAULT_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| {
            std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(0, |d| d.as_nanos() as u64)
        });
    eprintln!("{test}: BOXPUSH_FAULT_SEED={seed}");
    seed
}

/// strong.yaml with the quick lockstep of the fault runs.
fn quick_config(dir: &Path, startup_s: &str, max_steps: Option<&str>) -> PathBuf {
    let timeout = format!("choice_timeout_ms: {CHOICE_TIMEOUT_MS}");
    let startup = format!("startup_timeout_s: {startup_s}");
    let mut edits = vec![
        ("choice_timeout_ms: 1000", timeout.as_str()),
        ("startup_timeout_s: 30.0", startup.as_str()),
    ];
    let steps = max_steps.map(|s| format!("max_steps: {s}"));
    if let Some(steps) = &steps {
        edits.push(("max_steps: 150", steps.as_str()));
    }
    strong_config_edited(dir, "quick.yaml", &edits)
}

/// How many times the world's log says agent `id` went missing, and came back.
fn absences(log: &str, id: u32) -> (usize, usize) {
    (
        log.matches(&format!("agent {id} sent no choice")).count(),
        log.matches(&format!("agent {id} is back")).count(),
    )
}

/// The (episode, step) of the world's latest "agent <id> sent no choice for episode E step K".
fn last_absence_step(log: &str, id: u32) -> (u64, u64) {
    let needle = format!("agent {id} sent no choice for episode ");
    let at = log.rfind(&needle).expect("an absence line") + needle.len();
    let rest = &log[at..];
    let episode = count_after(rest, "");
    let step = count_after(rest, " step ");
    (episode, step)
}

/// Polls `found` every 20 ms; fails with `what` and `context()` after `limit`.
fn wait_until(what: &str, limit: Duration, found: impl Fn() -> bool, context: impl Fn() -> String) {
    let start = Instant::now();
    while !found() {
        assert!(
            start.elapsed() < limit,
            "{what}: not within {limit:?}\n{}",
            context()
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// CPU time (user + system) a process has used, from /proc/<pid>/stat, in seconds.
fn cpu_seconds(pid: u32) -> f64 {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).expect("/proc/<pid>/stat");
    // Fields after the command (which may hold spaces) in parentheses.
    let after = &stat[stat.rfind(')').expect("comm") + 2..];
    let fields: Vec<&str> = after.split_whitespace().collect();
    let ticks: f64 =
        fields[11].parse::<f64>().expect("utime") + fields[12].parse::<f64>().expect("stime");
    ticks / 100.0
}

/// A team run node by node (not through `boxpush launch`, which stops the whole run when an
/// agent dies): a world and up to [`TEAM`] agents on one domain, any of which a test can
/// kill, stop and restart.
struct Team {
    dir: PathBuf,
    config: PathBuf,
    weights: Option<PathBuf>,
    domain: u16,
    world: Running,
    agents: Vec<Option<Running>>,
    starts: u32,
    /// `boxpush record` of the run into `dir/bag`, when asked for.
    recorder: Option<Running>,
}

impl Team {
    fn node_command(&self, args: &[&str]) -> Command {
        let mut command = Command::new(exe());
        command
            .args(args)
            .arg("--config")
            .arg(&self.config)
            .args(["--team", &TEAM.to_string()])
            .args(["--domain-id", &self.domain.to_string()])
            .current_dir(&self.dir)
            .env_remove("RUST_LOG");
        command
    }

    /// Starts the world (running until SIGINT) with agents `0..first_agents`.
    fn start(
        dir: &Path,
        config: PathBuf,
        weights: Option<PathBuf>,
        domain: u16,
        first_agents: u32,
    ) -> Self {
        let mut command = Command::new(exe());
        command
            .args(["world", "--episodes", "0", "--seed", "3", "--step-log"])
            .arg(dir.join("steps.csv"))
            .arg("--config")
            .arg(&config)
            .args([
                "--team",
                &TEAM.to_string(),
                "--domain-id",
                &domain.to_string(),
            ])
            .current_dir(dir)
            .env_remove("RUST_LOG");
        let world = Running::spawn("world", command, dir);
        let mut team = Team {
            dir: dir.to_owned(),
            config,
            weights,
            domain,
            world,
            agents: (0..TEAM).map(|_| None).collect(),
            starts: 0,
            recorder: None,
        };
        for id in 0..first_agents {
            team.start_agent(id);
        }
        team
    }

    fn start_agent(&mut self, id: u32) {
        assert!(self.agents[id as usize].is_none(), "agent {id} is running");
        self.starts += 1;
        let name = format!("agent_{id}__{}", self.starts);
        let log = self.dir.join(format!("{name}.node.log"));
        let id_text = id.to_string();
        let mut args = vec!["agent", "--id", &id_text, "--seed", "3"];
        let weights = self.weights.as_ref().map(|w| w.display().to_string());
        match &weights {
            Some(w) => args.extend_from_slice(&["--mode", "greedy", "--weights", w]),
            None => args.extend_from_slice(&["--mode", "train"]),
        }
        let mut command = self.node_command(&args);
        command.arg("--log-file").arg(log);
        self.agents[id as usize] = Some(Running::spawn(&name, command, &self.dir));
    }

    /// Records every topic of the run into `dir/bag`.
    fn record(&mut self) {
        let mut command = Command::new(exe());
        command
            .args(["record", "--domain-id", &self.domain.to_string(), "--out"])
            .arg(self.dir.join("bag"))
            .current_dir(&self.dir)
            .env("RUST_LOG", "warn");
        self.recorder = Some(Running::spawn("recorder", command, &self.dir));
    }

    fn world_log(&self) -> String {
        self.world.stderr()
    }

    fn context(&self) -> String {
        format!("world log:\n{}", self.world_log())
    }

    /// Every node that should be running is.
    fn assert_all_alive(&mut self, when: &str) {
        if let Some(status) = self.world.child.try_wait().expect("try_wait") {
            panic!("{when}: the world exited ({status})\n{}", self.world.logs());
        }
        for agent in self
            .agents
            .iter_mut()
            .flatten()
            .chain(self.recorder.as_mut())
        {
            if let Some(status) = agent.child.try_wait().expect("try_wait") {
                panic!("{when}: {} exited ({status})\n{}", agent.name, agent.logs());
            }
        }
    }

    /// Waits until the world counts agent `id` present (its last absence has ended).
    fn wait_present(&self, id: u32) {
        wait_until(
            &format!("agent {id} present"),
            WAIT,
            || {
                let (gone, back) = absences(&self.world_log(), id);
                gone == back
            },
            || self.context(),
        );
    }

    /// Waits until the world has logged agent `id` missing more than `gone_before` times.
    fn wait_gone(&self, id: u32, gone_before: usize) -> (u64, u64) {
        wait_until(
            &format!("the world to report agent {id} absent"),
            WAIT,
            || absences(&self.world_log(), id).0 > gone_before,
            || self.context(),
        );
        last_absence_step(&self.world_log(), id)
    }

    fn wait_back(&self, id: u32, back_before: usize) {
        wait_until(
            &format!("agent {id} to rejoin"),
            WAIT,
            || absences(&self.world_log(), id).1 > back_before,
            || self.context(),
        );
    }

    /// Stops the world, then every agent, with SIGINT; each must exit cleanly. Returns the
    /// world's summary line.
    fn stop(mut self) -> String {
        self.assert_all_alive("before the end");
        self.world.signal("INT");
        let status = self.world.wait(WAIT);
        assert!(status.success(), "the world\n{}", self.world.logs());
        let summary = self
            .world
            .stdout()
            .lines()
            .find(|l| l.starts_with("box_world: "))
            .map(str::to_owned)
            .unwrap_or_else(|| panic!("no summary\n{}", self.world.logs()));
        for agent in self.agents.iter_mut().flatten() {
            agent.signal("INT");
        }
        for agent in self.agents.iter_mut().flatten() {
            let status = agent.wait(WAIT);
            assert!(status.success(), "{}\n{}", agent.name, agent.logs());
            assert!(agent.stdout().contains("agent_"), "{}", agent.logs());
        }
        if let Some(mut recorder) = self.recorder.take() {
            recorder.signal("INT");
            assert!(recorder.wait(WAIT).success(), "{}", recorder.logs());
        }
        summary
    }
}

/// Every episode of a step log counts its steps 0, 1, 2, ... with none missing or repeated:
/// the world never skipped or re-ran a step, whoever was absent.
fn assert_steps_contiguous(path: &Path) -> usize {
    let rows = read_step_log(path);
    assert!(!rows.is_empty(), "{}", path.display());
    for pair in rows.windows(2) {
        let (a, b) = (&pair[0], &pair[1]);
        let next_in_episode = b.run == a.run && b.step == a.step + 1;
        let next_episode = b.run == a.run + 1 && b.step == 0;
        assert!(
            next_in_episode || next_episode,
            "step log jumps from {a:?} to {b:?}"
        );
    }
    rows.len()
}

/// Criterion 1: a team of 10 under SIGKILL at random steps (restarted each time), a stall
/// past the timeout and a late start. Prints the kills as (agent, episode, step, seconds
/// from the kill until the restarted agent was back).
fn agent_faults(test: &str, domain: u16, greedy: bool) {
    let seed = fault_seed(test);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path();
    let config = quick_config(d, "4.0", None);
    let weights = greedy.then(|| greedy_weights(d, TEAM));
    // Agent 9 starts late: the world starts without it after the start-up timeout.
    let late = TEAM - 1;
    let mut team = Team::start(d, config, weights, domain, late);
    if greedy {
        // The world's reports on /box_world/diagnostics, recorded.
        team.record();
    }
    wait_until(
        "the world to start stepping",
        WAIT,
        || team.world_log().contains("box_world: team of"),
        || team.context(),
    );
    let log = team.world_log();
    assert!(
        log.contains(&format!(
            "of {TEAM} agents discovered after 4.0 s; starting"
        )),
        "{log}"
    );
    team.wait_gone(late, 0);
    std::thread::sleep(Duration::from_millis(500));
    team.start_agent(late);
    team.wait_back(late, 0);
    eprintln!("{test}: late agent {late} joined");

    let mut kills = Vec::new();
    for trial in 0..KILL_TRIALS {
        let id = rng.random_range(0..TEAM);
        team.wait_present(id);
        std::thread::sleep(Duration::from_millis(rng.random_range(0..800)));
        let (gone, back) = absences(&team.world_log(), id);
        let mut agent = team.agents[id as usize].take().expect("running");
        let killed = Instant::now();
        assert!(signal_pid(agent.child.id(), "KILL"), "kill agent {id}");
        let status = agent.child.wait().expect("wait");
        assert_eq!(
            std::os::unix::process::ExitStatusExt::signal(&status),
            Some(9),
            "{}",
            agent.logs()
        );
        let (episode, step) = team.wait_gone(id, gone);
        team.start_agent(id);
        team.wait_back(id, back);
        let rejoined = killed.elapsed().as_secs_f64();
        team.assert_all_alive(&format!("after kill {trial}"));
        kills.push((id, episode, step, rejoined));
    }
    eprintln!("{test}: {KILL_TRIALS} SIGKILLs (agent, episode, step, s to rejoin): {kills:?}");
    let slowest = kills.iter().map(|k| k.3).fold(0.0, f64::max);
    eprintln!("{test}: slowest rejoin {slowest:.2} s");

    // A stall longer than the timeout: the agent is counted absent, then resumes.
    let id = rng.random_range(0..TEAM);
    team.wait_present(id);
    let (gone, back) = absences(&team.world_log(), id);
    let pid = team.agents[id as usize]
        .as_ref()
        .expect("running")
        .child
        .id();
    assert!(signal_pid(pid, "STOP"));
    team.wait_gone(id, gone);
    std::thread::sleep(Duration::from_millis(3 * CHOICE_TIMEOUT_MS));
    assert!(signal_pid(pid, "CONT"));
    team.wait_back(id, back);
    eprintln!("{test}: agent {id} stalled and came back");
    // The world keeps stepping with everybody back.
    std::thread::sleep(Duration::from_millis(500));
    team.assert_all_alive("after the stall");

    let summary = team.stop();
    let absent = count_after(&summary, "absent agent-steps ");
    assert!(absent >= KILL_TRIALS as u64 + 2, "{summary}");
    let steps = assert_steps_contiguous(&d.join("steps.csv"));
    assert_eq!(
        count_after(&summary, "at the goal), "),
        steps as u64,
        "{summary}"
    );
    if greedy {
        // One LockstepStatus per step with an absent agent: at least one per kill, the stall
        // and the late start.
        let bag = d.join("bag");
        let info = boxpush(d, &["bag", "info", bag.to_str().expect("utf-8")]);
        assert!(info.status.success(), "{}", text(&info.stderr));
        let info = text(&info.stdout);
        let reports = bag_count(&info, "/box_world/diagnostics");
        assert!(
            reports >= KILL_TRIALS as u64 + 2,
            "{reports} diagnostics\n{info}"
        );
        eprintln!("{test}: {reports} LockstepStatus reports recorded");
    }
    eprintln!("{test}: {summary}");
}

#[test]
fn a_greedy_team_of_10_survives_20_sigkills_a_stall_and_a_late_start() {
    agent_faults("greedy faults", 90, true);
}

#[test]
fn a_training_team_of_10_survives_20_sigkills_a_stall_and_a_late_start() {
    agent_faults("train faults", 91, false);
}

/// `boxpush launch` of a greedy team of 3 with the analyst and the recorder, running until
/// stopped; outputs in `dir/launch`.
fn launch_recorded(dir: &Path, domain: u16) -> Running {
    let weights = greedy_weights(dir, 3);
    let config = strong_config_edited(
        dir,
        "analysed.yaml",
        &[("monte_carlo_samples: 200000", "monte_carlo_samples: 20000")],
    );
    let mut command = Command::new(exe());
    command
        .args(["launch", "--record", "--episodes", "0", "--team", "3"])
        .arg("--config")
        .arg(&config)
        .arg("--weights")
        .arg(&weights)
        .args([
            "--episodes-per-report",
            "1",
            "--domain-id",
            &domain.to_string(),
        ])
        .arg("--out")
        .arg(dir.join("launch"))
        .current_dir(dir)
        .env_remove("RUST_LOG");
    Running::spawn("launch", command, dir)
}

/// The pid of launch's child `node` (`boxpush <node> ... --domain-id <domain>`).
fn node_pid(node: &str, domain: u16) -> u32 {
    processes_on_domain(domain)
        .into_iter()
        .find(|&pid| {
            std::fs::read(format!("/proc/{pid}/cmdline"))
                .map(|c| c.split(|&b| b == 0).nth(1) == Some(node.as_bytes()))
                .unwrap_or(false)
        })
        .unwrap_or_else(|| panic!("no {node} process on domain {domain}"))
}

/// The messages of one topic in `boxpush bag info`'s output.
fn bag_count(info: &str, topic: &str) -> u64 {
    let line = info
        .lines()
        .find(|l| l.split_whitespace().any(|w| w == topic))
        .unwrap_or_else(|| panic!("{topic} not in:\n{info}"));
    line.split_whitespace()
        .filter_map(|w| w.parse::<u64>().ok())
        .next()
        .unwrap_or_else(|| panic!("no count on `{line}`"))
}

/// After launch has failed: no node of its run is left, and it said which died, how and
/// where its log is.
fn assert_launch_failed_naming(run: &mut Running, domain: u16, dead: &[&str]) {
    let status = run.wait(WAIT);
    assert_eq!(status.code(), Some(1), "launch must fail\n{}", run.logs());
    let stderr = run.stderr();
    assert!(
        dead.iter()
            .any(|node| stderr.contains(&format!("{node} stopped unexpectedly (signal 9); see "))),
        "{stderr}"
    );
    assert!(stderr.contains("logs/"), "{stderr}");
    let left = processes_on_domain(domain);
    assert!(left.is_empty(), "nodes left running: {left:?}");
}

#[test]
fn a_killed_world_stops_the_run_with_an_error_and_leaves_a_finished_bag() {
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path();
    let mut run = launch_recorded(d, 92);
    wait_until_stepping(d, &mut run);
    // Past the recorder's first flushes and the analyst's first report.
    std::thread::sleep(Duration::from_millis(2500));
    let world = node_pid("world", 92);
    assert!(signal_pid(world, "KILL"));
    let killed = Instant::now();
    assert_launch_failed_naming(&mut run, 92, &["world"]);
    let took = killed.elapsed();
    eprintln!("the world killed: launch exited 1 after {took:?}");
    assert!(took < Duration::from_secs(15), "{took:?}\n{}", run.logs());
    // The agents, the analyst and the recorder were stopped, not killed.
    for node in ["agent_0", "agent_1", "agent_2", "analyst", "recorder"] {
        assert!(
            !run.stderr().contains(&format!("{node} (")),
            "{node} did not stop cleanly: {}",
            run.stderr()
        );
    }
    // The recorder finished the bag: it opens as it is, with the run's messages.
    let bag = d.join("launch/bag");
    let info = boxpush(d, &["bag", "info", bag.to_str().expect("utf-8")]);
    assert!(info.status.success(), "{}", text(&info.stderr));
    let info = text(&info.stdout);
    assert!(bag_count(&info, "/box_world/state") > 100, "{info}");
    assert!(bag_count(&info, "/box_world/rotation") > 100, "{info}");
}

#[test]
fn a_killed_analyst_and_recorder_stop_the_run_and_the_bag_is_recovered() {
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path();
    let mut run = launch_recorded(d, 93);
    wait_until_stepping(d, &mut run);
    std::thread::sleep(Duration::from_millis(2500));
    // As if their host had died: no chance to finish anything.
    let (analyst, recorder) = (node_pid("analyst", 93), node_pid("record", 93));
    assert!(signal_pid(analyst, "KILL") && signal_pid(recorder, "KILL"));
    assert_launch_failed_naming(&mut run, 93, &["analyst", "recorder"]);
    // The world was stopped cleanly and wrote its step log.
    let steps = read_step_log(&d.join("launch/steps.csv")).len();
    assert!(steps > 100, "{steps}");
    assert!(world_summary(d).contains("stopped by signal"));

    // The torn bag is refused as it is, naming the file, and recovered.
    let bag = d.join("launch/bag");
    let analyzed = boxpush(
        d,
        &["analyze", bag.to_str().expect("utf-8"), "--out-dir", "out"],
    );
    assert_eq!(
        analyzed.status.code(),
        Some(2),
        "{}",
        text(&analyzed.stderr)
    );
    assert!(
        text(&analyzed.stderr).contains("bag"),
        "{}",
        text(&analyzed.stderr)
    );
    assert!(
        !d.join("out").exists(),
        "analyze wrote output for a torn bag"
    );
    let recovered = d.join("recovered");
    let out = boxpush(
        d,
        &[
            "bag",
            "recover",
            bag.to_str().expect("utf-8"),
            "--out",
            recovered.to_str().expect("utf-8"),
        ],
    );
    assert!(out.status.success(), "{}", text(&out.stderr));
    eprintln!("bag recover: {}", text(&out.stdout).trim());
    let info = boxpush(d, &["bag", "info", recovered.to_str().expect("utf-8")]);
    assert!(info.status.success(), "{}", text(&info.stderr));
    let info = text(&info.stdout);
    // All but about the last second (the recorder flushes every second).
    let rotations = bag_count(&info, "/box_world/rotation");
    assert!(
        rotations > 100 && rotations as usize <= steps,
        "{rotations} of {steps}\n{info}"
    );
}

#[test]
fn agents_without_a_world_idle_and_rejoin_a_new_one() {
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path();
    let config = quick_config(d, "10.0", Some("30"));
    let weights = greedy_weights(d, 3);
    let node = |name: &str, args: &[&str]| {
        let mut command = Command::new(exe());
        command
            .args(args)
            .arg("--config")
            .arg(&config)
            .args(["--team", "3", "--domain-id", "94"])
            .current_dir(d)
            .env_remove("RUST_LOG");
        Running::spawn(name, command, d)
    };
    let w = weights.to_str().expect("utf-8");
    let mut world = node("world", &["world", "--episodes", "0"]);
    let mut agents: Vec<Running> = (0..3)
        .map(|id| {
            let id = id.to_string();
            let log = d.join(format!("agent_{id}.node.log"));
            let log = log.to_str().expect("utf-8").to_owned();
            node(
                &format!("agent_{id}"),
                &["agent", "--id", &id, "--weights", w, "--log-file", &log],
            )
        })
        .collect();
    wait_until(
        "the first world to start",
        WAIT,
        || world.stderr().contains("box_world: team of"),
        || world.logs(),
    );
    std::thread::sleep(Duration::from_secs(1));
    assert!(signal_pid(world.child.id(), "KILL"));
    let _ = world.child.wait();
    // The world is gone for good: the agents wait for states without burning the CPU.
    std::thread::sleep(Duration::from_millis(500));
    let before: Vec<f64> = agents.iter().map(|a| cpu_seconds(a.child.id())).collect();
    let idle = Duration::from_secs(3);
    std::thread::sleep(idle);
    for (agent, before) in agents.iter_mut().zip(&before) {
        assert!(
            agent.child.try_wait().expect("try_wait").is_none(),
            "{}",
            agent.logs()
        );
        let used = cpu_seconds(agent.child.id()) - before;
        eprintln!(
            "{} without a world: {used:.2} s CPU in {idle:?}",
            agent.name
        );
        assert!(
            used < 0.15 * idle.as_secs_f64(),
            "{} spun: {used} s\n{}",
            agent.name,
            agent.logs()
        );
    }
    // A new world finds the same agents and runs its episodes with all of them.
    let mut second = node("world_2", &["world", "--episodes", "2"]);
    assert!(second.wait(WAIT).success(), "{}", second.logs());
    let summary = second
        .stdout()
        .lines()
        .find(|l| l.starts_with("box_world: "))
        .map(str::to_owned)
        .unwrap_or_else(|| panic!("{}", second.logs()));
    assert!(summary.starts_with("box_world: 2 episodes"), "{summary}");
    assert_eq!(count_after(&summary, "absent agent-steps "), 0, "{summary}");
    // And they stop promptly when told to.
    for agent in &agents {
        agent.signal("INT");
    }
    for agent in &mut agents {
        assert!(
            agent.wait(Duration::from_secs(10)).success(),
            "{}",
            agent.logs()
        );
    }
}

/// The bad samples a hostile peer sends in [`hostile_choices_are_dropped_counted_and_never_applied`].
const HOSTILE_TOTAL: u64 = 10_000;

#[test]
fn hostile_choices_are_dropped_counted_and_never_applied() {
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path();
    let weights = greedy_weights(d, 3);
    let seed = 5;
    let mut run = crate::node_procs::launch(d, &weights, 0, seed, 95, &[]);
    wait_until_stepping(d, &mut run);

    // During the run, a foreign participant follows the steps and sprays the team's topic.
    let report = d.join("hostile.json");
    let mut command = Command::new(python());
    command
        .arg(root().join("tests/cyclone_hostile.py"))
        .args(["95", "3", &HOSTILE_TOTAL.to_string()])
        .arg(&report)
        .arg(fault_seed("hostile").to_string())
        .current_dir(d);
    let mut hostile = Running::spawn("hostile", command, d);
    let status = hostile.wait(Duration::from_secs(180));
    assert!(status.success(), "{}", hostile.logs());
    assert!(hostile.stdout().contains("acked"), "{}", hostile.logs());
    assert!(
        run.child.try_wait().expect("try_wait").is_none(),
        "the run ended before the hostile peer was done\n{}",
        run.logs()
    );
    std::thread::sleep(Duration::from_millis(500));
    run.signal("INT");
    assert!(run.wait(WAIT).success(), "{}", run.logs());

    // The trajectory is the clean run's (the evaluator's), step for step.
    let got = std::fs::read_to_string(d.join("launch/steps.csv")).expect("steps.csv");
    let rows = read_step_log(&d.join("launch/steps.csv"));
    let episodes = rows.last().expect("steps").run + 1;
    let expected = evaluated_steps(d, &weights, episodes, seed);
    assert!(got.lines().count() > 300, "{got}");
    let first_difference = got.lines().zip(expected.lines()).position(|(a, b)| a != b);
    assert!(
        first_difference.is_none() && expected.starts_with(&got),
        "a bad choice changed the trajectory ({} rows; first difference at line {:?})\n{}\n{}",
        rows.len(),
        first_difference,
        world_summary(d),
        hostile.stdout()
    );

    // Every bad sample was dropped and counted, by kind.
    let sent: Value =
        serde_json::from_str(&std::fs::read_to_string(&report).expect("report")).expect("json");
    let n = |kind: &str| sent["sent"][kind].as_u64().expect("a count");
    assert_eq!(sent["total"].as_u64(), Some(HOSTILE_TOTAL));
    let summary = world_summary(d);
    let got = |label: &str| count_after(&summary, label);
    assert_eq!(got("absent agent-steps "), 0, "{summary}");
    let decodable_garbage = sent["garbage_decodable"].as_u64().expect("count");
    assert_eq!(
        got("unknown agent "),
        n("unknown_agent") + decodable_garbage,
        "{summary}\n{sent}"
    );
    assert_eq!(
        got("invalid region "),
        n("invalid_region"),
        "{summary}\n{sent}"
    );
    // A replayed choice is a duplicate while its step is collected, late after; a choice
    // for a step beyond the episode's end is future until the episode ends, late after.
    assert_eq!(
        got("late ") + got("duplicate ") + got("future "),
        n("late") + n("duplicate") + n("future"),
        "{summary}\n{sent}"
    );
    assert!(
        got("duplicate ") > 0 && got("future ") > n("future") / 2 && got("late ") >= n("late"),
        "{summary}\n{sent}"
    );
    let world_log = node_log(d, "world");
    let undecodable = count_after(&world_log, "undecodable choice samples dropped: ");
    let undecodable_sent = n("garbage") - decodable_garbage;
    assert_eq!(
        undecodable, undecodable_sent,
        "undecodable samples counted, and sent\n{world_log}"
    );
    assert_eq!(
        world_log.matches("does not decode as a PushChoice").count(),
        1,
        "{world_log}"
    );
    eprintln!(
        "hostile: {sent}; world: {summary}; undecodable samples counted {undecodable} of \
         {undecodable_sent} sent"
    );
}

/// Runs tests/cyclone_domain_watch.py on `domain` for `seconds`.
fn watch_domain(dir: &Path, domain: u16, seconds: u32) -> (Running, PathBuf) {
    let out = dir.join(format!("watch_{domain}.json"));
    let mut command = Command::new(python());
    command
        .arg(root().join("tests/cyclone_domain_watch.py"))
        .args([domain.to_string(), seconds.to_string()])
        .arg(&out)
        .current_dir(dir);
    let mut watcher = Running::spawn(&format!("watch_{domain}"), command, dir);
    watcher.wait_for_line(WAIT, |l| l == "subscribed");
    (watcher, out)
}

#[test]
fn nodes_on_another_domain_never_see_the_team() {
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path();
    let weights = greedy_weights(d, 3);
    let mut run = crate::node_procs::launch(d, &weights, 0, 0, 96, &[]);
    wait_until_stepping(d, &mut run);
    // Watchers on the team's domain (the control: it must see the team) and on the next.
    let (mut same, same_out) = watch_domain(d, 96, 8);
    let (mut other, other_out) = watch_domain(d, 97, 8);
    // A world on the other domain, waiting for a team of 3 that is not there.
    let config = quick_config(d, "3.0", Some("5"));
    let mut command = Command::new(exe());
    command
        .args([
            "world",
            "--episodes",
            "1",
            "--team",
            "3",
            "--domain-id",
            "97",
        ])
        .arg("--config")
        .arg(&config)
        .current_dir(d)
        .env_remove("RUST_LOG");
    let mut lonely = Running::spawn("world_97", command, d);

    assert!(lonely.wait(WAIT).success(), "{}", lonely.logs());
    let log = lonely.stderr();
    assert!(log.contains("only 0 of 3 agents discovered"), "{log}");
    let summary = lonely.stdout();
    assert!(summary.contains("absent agent-steps 15"), "{summary}");
    for watcher in [&mut same, &mut other] {
        assert!(watcher.wait(WAIT).success(), "{}", watcher.logs());
    }
    run.signal("INT");
    assert!(run.wait(WAIT).success(), "{}", run.logs());

    let read = |path: &Path| -> Value {
        serde_json::from_str(&std::fs::read_to_string(path).expect("watch report")).expect("json")
    };
    let (same, other) = (read(&same_out), read(&other_out));
    eprintln!(
        "domain 96 (the team's): samples {}, {} participants; domain 97: samples {}, {} \
         participants",
        same["samples"],
        same["participants"].as_array().map_or(0, Vec::len),
        other["samples"],
        other["participants"].as_array().map_or(0, Vec::len)
    );
    let samples = |report: &Value, topic: &str| report["samples"][topic].as_u64().expect("count");
    for topic in [
        "/box_world/state",
        "/team/push_choice",
        "/box_world/rotation",
    ] {
        assert!(samples(&same, topic) > 100, "control: {same}");
    }
    // On the other domain: only the lonely world's own episode (5 steps: 6 states and 5
    // rotation events), and not one choice.
    assert_eq!(samples(&other, "/team/push_choice"), 0, "{other}");
    assert!(samples(&other, "/box_world/state") <= 6, "{other}");
    assert!(samples(&other, "/box_world/rotation") <= 5, "{other}");
    // On the team's domain: the world and 3 agents; on the other, only the lonely world.
    assert!(
        same["participants"].as_array().map_or(0, Vec::len) >= 4,
        "{same}"
    );
    assert_eq!(
        other["participants"].as_array().map(Vec::len),
        Some(1),
        "{other}"
    );
    let foreign: Vec<&Value> = other["publications"]
        .as_array()
        .expect("publications")
        .iter()
        .filter(|t| t.as_str().is_some_and(|t| t.contains("team/")))
        .collect();
    assert!(
        foreign.is_empty(),
        "team writers seen from domain 97: {foreign:?}"
    );
}
