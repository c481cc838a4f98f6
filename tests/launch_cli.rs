//! The ROS 2 node set as separate processes over real DDS: `boxpush launch` (world, one
//! process per agent), `boxpush agent` started by hand, `boxpush param` against running
//! nodes, and a hostile Eclipse Cyclone DDS publisher (tests/cyclone_publish.py) on the
//! team's topic. The in-process evaluator (`boxpush eval`) is the reference: for the same
//! weights and seed the node set must give the same trajectories, bit for bit.
//!
//! ROS domain ids taken here: 80 (equivalence), 81 (Ctrl-C), 82 (a crashed agent), 83
//! (hostile choices), 84 (an agent started by hand), 85 (parameters), 86 (live and offline
//! analysis), 87 (an agent's decisions), 88 (absent, dead, stalled and restarted agents),
//! 89 (train mode), 79 (the reset service), 98 (a world that never comes up), 77 (launch
//! killed), 69 (a team that must be whole and is not).

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use serde_json::{json, Value};

use crate::node_procs::{
    agent_pid, agent_summary, count_after, evaluated_steps, greedy_weights, launch, node_log,
    node_pid, python, signal_pid, wait_for_log, wait_until_stepping, world_summary, Running, WAIT,
};
use crate::util::{boxpush, config, root, strong_config_edited, text};

#[test]
fn the_node_set_and_the_evaluator_give_bit_identical_trajectories() {
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path();
    let weights = greedy_weights(d, 4);
    let (episodes, seed) = (4, 11);
    let expected = evaluated_steps(d, &weights, episodes, seed);
    let mut run = launch(d, &weights, u64::from(episodes), seed, 80, &[]);
    let status = run.wait(WAIT);
    assert!(status.success(), "launch failed\n{}", run.logs());
    assert!(
        run.stdout().contains("all 5 nodes stopped cleanly"),
        "{}",
        run.logs()
    );
    let summary = world_summary(d);
    assert_eq!(count_after(&summary, "absent agent-steps "), 0, "{summary}");
    let got = std::fs::read_to_string(d.join("launch/steps.csv")).expect("steps.csv");
    assert!(expected.lines().count() > 4 * 10, "{expected}");
    assert_eq!(
        got, expected,
        "the node set's trajectory differs from the evaluator's"
    );
    // Each agent process wrote its own log file.
    for id in 0..4 {
        let log = std::fs::read_to_string(d.join(format!("launch/logs/agent_{id}.node.log")))
            .unwrap_or_default();
        assert!(
            log.contains(&format!("/team/agent_{id} ready")),
            "agent_{id}: {log}"
        );
    }
}

/// Every node a launch starts runs `boxpush-node`, and launch itself `boxpush`: neither maps
/// libtorch (docs/profile.md: its static initialisers cost each process about 0.4 s of
/// CPU). Only `boxpush-bench` links it, for the update benchmark's floor, which shows that
/// the check can tell them apart.
#[test]
fn the_launched_nodes_run_without_libtorch() {
    const DOMAIN: u16 = 66;
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path();
    let weights = greedy_weights(d, 2);
    let mut run = launch(d, &weights, 0, 0, DOMAIN, &["--record"]);
    wait_until_stepping(d, &mut run);
    let maps = |pid: u32| std::fs::read_to_string(format!("/proc/{pid}/maps")).unwrap_or_default();
    let program = |pid: u32| {
        let cmdline = std::fs::read(format!("/proc/{pid}/cmdline")).unwrap_or_default();
        let first = cmdline
            .split(|&b| b == 0)
            .next()
            .unwrap_or_default()
            .to_vec();
        let name = String::from_utf8_lossy(&first).into_owned();
        Path::new(&name)
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default()
    };
    let (mut nodes, mut launchers) = (0, 0);
    for pid in crate::node_procs::processes_on_domain(DOMAIN) {
        match program(pid).as_str() {
            "boxpush-node" => {
                nodes += 1;
                let mapped = maps(pid);
                assert!(!mapped.is_empty(), "no maps for node {pid}");
                assert!(
                    !mapped.contains("libtorch"),
                    "node {pid} maps libtorch:\n{}",
                    mapped
                        .lines()
                        .filter(|l| l.contains("libtorch"))
                        .collect::<Vec<_>>()
                        .join("\n")
                );
            }
            "boxpush" => {
                launchers += 1;
                let mapped = maps(pid);
                assert!(!mapped.is_empty(), "no maps for launch {pid}");
                assert!(!mapped.contains("libtorch"), "launch {pid} maps libtorch");
            }
            other => panic!("an unexpected process {pid} ({other}) on domain {DOMAIN}"),
        }
    }
    // The world, the recorder and two agents; and launch itself.
    assert_eq!((nodes, launchers), (4, 1), "{}", run.logs());
    // The programs' dynamic sections: only the benchmarks need libtorch.
    let needs_libtorch = |program: &str| {
        let bytes = std::fs::read(program).unwrap_or_else(|e| panic!("{program}: {e}"));
        bytes
            .windows(b"libtorch_cpu.so".len())
            .any(|w| w == b"libtorch_cpu.so")
    };
    assert!(needs_libtorch(env!("CARGO_BIN_EXE_boxpush-bench")));
    assert!(!needs_libtorch(env!("CARGO_BIN_EXE_boxpush")));
    assert!(!needs_libtorch(env!("CARGO_BIN_EXE_boxpush-node")));
    run.signal("INT");
    let status = run.wait(WAIT);
    assert!(status.success(), "launch after SIGINT\n{}", run.logs());
}

#[test]
fn ctrl_c_stops_every_node_cleanly() {
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path();
    let weights = greedy_weights(d, 3);
    let mut run = launch(d, &weights, 0, 0, 81, &[]);
    wait_until_stepping(d, &mut run);
    run.signal("INT");
    let status = run.wait(WAIT);
    assert!(status.success(), "launch after SIGINT\n{}", run.logs());
    assert!(
        run.stdout().contains("all 4 nodes stopped cleanly"),
        "{}",
        run.logs()
    );
    let summary = world_summary(d);
    assert!(summary.contains("stopped by signal"), "{summary}");
    assert!(count_after(&summary, "at the goal), ") > 0, "{summary}");
    for id in 0..3 {
        let line = agent_summary(d, id);
        assert!(count_after(&line, ": ") > 0, "{line}\nworld: {summary}");
    }
    // The world wrote its step log on the way out.
    let steps = std::fs::read_to_string(d.join("launch/steps.csv")).expect("steps.csv");
    assert!(steps.lines().count() > 10, "{steps}");
}

#[test]
fn the_nodes_stop_cleanly_when_launch_is_killed() {
    // SIGKILL gives launch no chance to stop its nodes: they stop because the kernel
    // tells each (PR_SET_PDEATHSIG: SIGTERM), and finish their files as at a stop.
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path();
    let weights = greedy_weights(d, 2);
    let mut run = launch(d, &weights, 0, 0, 77, &[]);
    wait_until_stepping(d, &mut run);
    let nodes: Vec<u32> = [agent_pid(0, 77), agent_pid(1, 77), node_pid(&["world"], 77)]
        .into_iter()
        .map(|pid| pid.expect("a node of the launch is running"))
        .collect();
    assert!(signal_pid(run.child.id(), "KILL"));
    let _ = run.child.wait();
    // A zombie (exited, not yet reaped by its new parent) has no command line.
    let alive = |pid: &u32| {
        std::fs::read(format!("/proc/{pid}/cmdline")).is_ok_and(|line| !line.is_empty())
    };
    let start = Instant::now();
    while nodes.iter().any(alive) {
        assert!(
            start.elapsed() < Duration::from_secs(20),
            "nodes outlived launch: {nodes:?}"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    let summary = world_summary(d);
    assert!(summary.contains("stopped by signal"), "{summary}");
    let steps = std::fs::read_to_string(d.join("launch/steps.csv")).expect("steps.csv");
    assert!(steps.lines().count() > 1, "{steps}");
}

#[test]
fn a_crashed_agent_makes_launch_fail_naming_it() {
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path();
    let weights = greedy_weights(d, 3);
    let mut run = launch(d, &weights, 0, 0, 82, &[]);
    wait_until_stepping(d, &mut run);
    let pid = agent_pid(1, 82).expect("agent 1 is running");
    let killed = Command::new("kill")
        .args(["-KILL", &pid.to_string()])
        .status();
    assert!(killed.expect("kill(1)").success());
    let status = run.wait(WAIT);
    assert_eq!(status.code(), Some(1), "launch must fail\n{}", run.logs());
    let stderr = run.stderr();
    assert!(
        stderr.contains("agent_1 stopped unexpectedly (signal 9)"),
        "{stderr}"
    );
    assert!(
        agent_pid(0, 82).is_none() && agent_pid(2, 82).is_none(),
        "the others were stopped"
    );
}

#[test]
fn a_world_that_never_comes_up_is_killed_and_launch_exits_3() {
    // A world stopped (SIGSTOP) before it has created its topics stands for one stuck in
    // RustDDS's start-up deadlock: it prints nothing and answers no signal but SIGKILL.
    // It must be stopped before it prints the up line; a try that loses that race runs on.
    const UP_LINE: &str = "box_world is up";
    for _try in 0..3 {
        let dir = tempfile::tempdir().expect("tempdir");
        let d = dir.path();
        let weights = greedy_weights(d, 2);
        let mut run = launch(d, &weights, 1, 0, 98, &["--world-up-timeout-s", "3"]);
        let start = Instant::now();
        let world = loop {
            if let Some(pid) = node_pid(&["world"], 98) {
                break pid;
            }
            assert!(start.elapsed() < WAIT, "no world\n{}", run.logs());
            std::thread::sleep(Duration::from_millis(2));
        };
        assert!(signal_pid(world, "STOP"));
        if node_log(d, "world").contains(UP_LINE) {
            assert!(signal_pid(world, "CONT"));
            let _ = run.wait(WAIT);
            continue;
        }
        let status = run.wait(WAIT);
        let stderr = run.stderr();
        assert_eq!(status.code(), Some(3), "{}", run.logs());
        assert!(
            stderr.contains("did not create its topics within 3s")
                && stderr.contains("Atostek/RustDDS#440")
                && stderr.contains("run the same command again"),
            "{stderr}"
        );
        assert!(
            node_pid(&["world"], 98).is_none() && agent_pid(0, 98).is_none(),
            "every node was stopped"
        );
        return;
    }
    panic!("the world printed its up line before it could be stopped, three times");
}

#[test]
fn a_world_whose_team_must_be_whole_steps_nothing_without_it_and_launch_exits_3() {
    // Agent 1 is left to be started by hand and never is: it stands for an agent stuck in
    // RustDDS's start-up. Without --whole-team the world would start without it and wait
    // for its choice at every step; with it the world steps nothing.
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path();
    let config_path = strong_config_edited(
        d,
        "quick.yaml",
        &[("startup_timeout_s: 30.0", "startup_timeout_s: 2.0")],
    );
    let weights = greedy_weights(d, 2);
    let config_arg = config_path.to_str().expect("utf-8");
    let mut run = launch(
        d,
        &weights,
        1,
        0,
        69,
        &[
            "--config",
            config_arg,
            "--team",
            "2",
            "--manual-agent",
            "1",
            "--whole-team",
        ],
    );
    let status = run.wait(WAIT);
    let stderr = run.stderr();
    assert_eq!(status.code(), Some(3), "{}", run.logs());
    assert!(
        stderr.contains("team was not whole") && stderr.contains("run the same command again"),
        "{stderr}"
    );
    let world = node_log(d, "world");
    assert!(world.contains("only 1 of 2 agents discovered"), "{world}");
    assert!(world.contains("stepping nothing"), "{world}");
    assert!(
        world.contains("box_world: 0 episodes (0 at the goal), 0 steps"),
        "{world}"
    );
    assert!(agent_pid(0, 69).is_none(), "agent 0 was stopped");
}

fn choice(agent_id: u64, episode: u64, step: u64, region: u64) -> Value {
    json!({"topic": "/team/push_choice", "kind": "PushChoice",
           "value": {"agent_id": agent_id, "episode": episode, "step": step, "region": region}})
}

#[test]
fn bad_choices_are_counted_logged_once_and_never_applied() {
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path();
    let weights = greedy_weights(d, 3);
    let (episodes, seed) = (12, 3);
    let expected = evaluated_steps(d, &weights, episodes, seed);

    // A foreign DDS participant sprays the team's topic with choices the world must drop:
    // ids outside the team, regions outside 1..6 (also for the right agent and step) and
    // steps of episodes that have not happened.
    let mut messages = Vec::new();
    for k in 0..150u64 {
        messages.push(choice(3, 0, k, 1));
        messages.push(choice(1_000_000, k % 3, k, 2));
        messages.push(choice(k % 3, k % 4, k, 0));
        messages.push(choice(k % 3, k % 4, k, 7 + k % 200));
        messages.push(choice(k % 3, 4_000_000_000, k, 3));
        messages.push(
            json!({"topic": "/team/push_choice", "kind": "Truncated", "value": {"episode": k}}),
        );
    }
    let plan = d.join("hostile.json");
    let body = json!({"domain_id": 83, "match_timeout_s": 30, "ack_timeout_s": 10,
                      "interval_s": 0.002, "messages": messages});
    std::fs::write(&plan, body.to_string()).expect("plan");
    let mut publisher = Command::new(python());
    publisher
        .arg(root().join("tests/cyclone_publish.py"))
        .arg(&plan)
        .current_dir(d);
    let mut hostile = Running::spawn("hostile", publisher, d);

    let mut run = launch(d, &weights, u64::from(episodes), seed, 83, &[]);
    let status = run.wait(WAIT);
    assert!(status.success(), "launch failed\n{}", run.logs());
    let hostile_status = hostile.wait(WAIT);
    assert!(hostile_status.success(), "{}", hostile.logs());

    let got = std::fs::read_to_string(d.join("launch/steps.csv")).expect("steps.csv");
    assert_eq!(got, expected, "a bad choice changed the trajectory");
    let summary = world_summary(d);
    assert_eq!(count_after(&summary, "absent agent-steps "), 0, "{summary}");
    let unknown = count_after(&summary, "unknown agent ");
    let invalid = count_after(&summary, "invalid region ");
    let future = count_after(&summary, "future ");
    assert!(unknown > 0 && invalid > 0 && future > 0, "{summary}");
    assert!(
        unknown <= 300 && invalid <= 300 && future <= 150,
        "{summary}"
    );
    // Logged once per kind, then only counted.
    let world_log = node_log(d, "world");
    for kind in [
        "has an agent id outside the team",
        "has a region outside 1..6",
        "answers a step or episode not yet published",
    ] {
        assert_eq!(world_log.matches(kind).count(), 1, "{kind}:\n{world_log}");
    }
}

#[test]
fn an_agent_started_by_hand_joins_the_launched_team() {
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path();
    let weights = greedy_weights(d, 3);
    let (episodes, seed) = (2, 5);
    let expected = evaluated_steps(d, &weights, episodes, seed);
    let mut run = launch(
        d,
        &weights,
        u64::from(episodes),
        seed,
        84,
        &["--manual-agent", "2"],
    );
    // Launch prints the command that starts agent 2.
    let start = Instant::now();
    let command_line = loop {
        if let Some(line) = run
            .stderr()
            .lines()
            .find(|l| l.contains(" agent --id 2 "))
            .map(str::to_owned)
        {
            break line;
        }
        assert!(start.elapsed() < WAIT, "no command printed\n{}", run.logs());
        std::thread::sleep(Duration::from_millis(50));
    };
    // Started by hand, a second later, as a user at a debugger would.
    std::thread::sleep(Duration::from_secs(1));
    let words: Vec<&str> = command_line.split_whitespace().collect();
    let mut by_hand = Command::new(words[0]);
    by_hand.args(&words[1..]).current_dir(d);
    let mut agent = Running::spawn("agent_2_by_hand", by_hand, d);
    let status = run.wait(WAIT);
    assert!(status.success(), "launch failed\n{}", run.logs());
    let got = std::fs::read_to_string(d.join("launch/steps.csv")).expect("steps.csv");
    assert_eq!(got, expected);
    agent.signal("INT");
    assert!(agent.wait(WAIT).success(), "{}", agent.logs());
    assert!(agent.stdout().contains("agent_2: "), "{}", agent.logs());
}

fn param(dir: &Path, args: &[&str]) -> std::process::Output {
    let mut all = vec!["param"];
    all.extend_from_slice(args);
    all.extend_from_slice(&["--domain-id", "85"]);
    boxpush(dir, &all)
}

#[test]
fn parameters_are_declared_and_set_while_the_nodes_run() {
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path();
    let weights = greedy_weights(d, 3);
    let mut run = launch(d, &weights, 0, 0, 85, &[]);
    wait_until_stepping(d, &mut run);

    // The config's values, declared.
    let got = param(d, &["get", "/box_world", "push.unit_rotation_deg"]);
    assert_eq!(
        text(&got.stdout).trim(),
        "Double value is: 5.0",
        "{}",
        text(&got.stderr)
    );
    let got = param(d, &["get", "/team/agent_1", "mode"]);
    assert_eq!(
        text(&got.stdout).trim(),
        "String value is: greedy",
        "{}",
        text(&got.stderr)
    );
    // Checked as the config file is.
    for (node, name, value, reason) in [
        (
            "/box_world",
            "obstacle.radius_m",
            "-1.0",
            "obstacle.radius_m",
        ),
        ("/box_world", "team_size", "4", "read-only"),
        ("/team/agent_1", "mode", "bogus", "mode must be"),
        ("/team/agent_1", "epsilon", "1.5", "epsilon must be"),
    ] {
        let out = param(d, &["set", node, name, value]);
        assert_eq!(out.status.code(), Some(1), "{node} {name}={value}");
        assert!(text(&out.stderr).contains(reason), "{}", text(&out.stderr));
    }
    // Accepted, and acted on: agent 1 explores from now on.
    let out = param(d, &["set", "/team/agent_1", "epsilon", "1.0"]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let out = param(
        d,
        &["set", "/box_world", "lockstep.choice_timeout_ms", "800"],
    );
    assert!(out.status.success(), "{}", text(&out.stderr));
    let got = param(d, &["get", "/box_world", "lockstep.choice_timeout_ms"]);
    assert_eq!(text(&got.stdout).trim(), "Integer value is: 800");
    std::thread::sleep(Duration::from_millis(500));
    run.signal("INT");
    assert!(run.wait(WAIT).success(), "{}", run.logs());
    let explored = |id: u32| {
        let line = agent_summary(d, id);
        count_after(&line, "choices (")
    };
    assert!(explored(1) > 0, "agent 1 did not explore after epsilon = 1");
    assert_eq!(explored(0), 0);
    assert_eq!(explored(2), 0);
}

#[test]
fn the_live_analyst_and_the_offline_analysis_of_the_bag_agree() {
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path();
    // Count every episode and the whole field, so an untrained team's runs give a
    // threshold; the point here is that live and offline see the same numbers.
    let config_path = strong_config_edited(
        d,
        "loose.yaml",
        &[
            (
                "successful_episodes_only: true",
                "successful_episodes_only: false",
            ),
            (
                "rectangle_m: [8.0, 12.0, 0.0, 5.0]",
                "rectangle_m: [0.0, 24.0, 0.0, 5.0]",
            ),
            (
                "rectangle_m: [8.0, 12.0, 5.0, 10.0]",
                "rectangle_m: [0.0, 24.0, 5.0, 10.0]",
            ),
            // Reports after 3 and 6 runs, each episode a run of its own: at 1.25 a
            // run, three are enough to name a threshold (`min_runs_for_threshold`).
            ("min_count_per_run: 0.25 ", "min_count_per_run: 1.25 "),
            ("distinct_runs_only: true", "distinct_runs_only: false"),
            // A debug build's Monte Carlo at 200,000 draws per size takes seconds per report.
            ("monte_carlo_samples: 200000", "monte_carlo_samples: 20000"),
        ],
    );
    let out = d.join("train");
    let trained = boxpush(
        d,
        &[
            "train",
            "--config",
            config_path.to_str().expect("utf-8"),
            "--team",
            "3",
            "--seeds",
            "0",
            "--episodes",
            "10",
            "--eval-runs",
            "1",
            "--out-dir",
            out.to_str().expect("utf-8"),
        ],
    );
    assert!(trained.status.success(), "{}", text(&trained.stderr));
    let weights = out.join("loose__team3__seed0");

    let mut command = Command::new(env!("CARGO_BIN_EXE_boxpush"));
    command
        .args([
            "launch",
            "--record",
            "--episodes-per-report",
            "3",
            "--weights",
        ])
        .arg(&weights)
        .args([
            "--episodes",
            "6",
            "--seed",
            "5",
            "--domain-id",
            "86",
            "--out",
        ])
        .arg(d.join("launch"))
        .current_dir(d)
        .env_remove("RUST_LOG");
    let mut run = Running::spawn("launch", command, d);
    assert!(run.wait(WAIT).success(), "{}", run.logs());
    assert!(
        run.stdout().contains("all 6 nodes stopped cleanly"),
        "{}",
        run.logs()
    );
    let analyst_log = node_log(d, "analyst");
    assert!(analyst_log.contains("900 rotation events"), "{analyst_log}");

    let offline = d.join("offline");
    let analyzed = boxpush(
        d,
        &[
            "analyze",
            d.join("launch/bag").to_str().expect("utf-8"),
            "--config",
            weights.join("config.yaml").to_str().expect("utf-8"),
            "--out-dir",
            offline.to_str().expect("utf-8"),
        ],
    );
    assert!(analyzed.status.success(), "{}", text(&analyzed.stderr));
    let read = |path: PathBuf| -> Value {
        serde_json::from_str(
            &std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display())),
        )
        .expect("report.json parses")
    };
    let mut live = read(d.join("launch/analyst/report.json"));
    let mut bag = read(offline.join("report.json"));
    assert_eq!(live["episodes_ended"], json!(6));
    for report in [&mut live, &mut bag] {
        report.as_object_mut().expect("an object").remove("source");
    }
    assert_eq!(live, bag, "the live analyst and `boxpush analyze` disagree");
    for name in ["action_map_counts.csv", "entropy.csv"] {
        assert_eq!(
            std::fs::read(d.join("launch/analyst").join(name)).expect("live file"),
            std::fs::read(offline.join(name)).expect("offline file"),
            "{name}"
        );
    }
}

#[test]
fn one_agent_publishes_its_decisions_for_a_foreign_subscriber() {
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path();
    let weights = greedy_weights(d, 3);
    let out = d.join("decisions.jsonl");
    let mut watch = Command::new(python());
    watch
        .arg(root().join("tests/cyclone_watch_decisions.py"))
        .args(["87", "1"])
        .arg(&out)
        .arg("25")
        .current_dir(d);
    let mut watcher = Running::spawn("watcher", watch, d);
    watcher.wait_for_line(WAIT, |l| l == "subscribed");
    // The world waits for the team; the watcher is already matched by then.
    let mut run = launch(d, &weights, 2, 4, 87, &["--publish-decisions", "1"]);
    assert!(run.wait(WAIT).success(), "{}", run.logs());
    let steps = std::fs::read_to_string(d.join("launch/steps.csv")).expect("steps.csv");
    let step_count = steps.lines().count() - 1;
    // The watcher stops 2 s after the last decision.
    assert!(watcher.wait(WAIT).success(), "{}", watcher.logs());
    let decisions: Vec<Value> = std::fs::read_to_string(&out)
        .expect("decisions file")
        .lines()
        .map(|l| serde_json::from_str(l).expect("a JSON line"))
        .collect();
    assert_eq!(
        decisions.len(),
        step_count,
        "one decision per step of agent 1"
    );
    for d in &decisions {
        assert_eq!(d["agent_id"], json!(1));
        assert_eq!(d["explored"], json!(false));
        let q: Vec<f64> = d["q_values"]
            .as_array()
            .expect("q_values")
            .iter()
            .map(|v| v.as_f64().expect("a number"))
            .collect();
        let best = (0..6).fold(0, |b, i| if q[i] > q[b] { i } else { b });
        assert_eq!(
            d["region"],
            json!(best + 1),
            "greedy: the region is the argmax, {d}"
        );
    }
}

#[test]
fn agents_that_never_start_die_stall_or_restart_never_deadlock_the_world() {
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path();
    let config_path = strong_config_edited(
        d,
        "quick.yaml",
        &[
            ("choice_timeout_ms: 1000", "choice_timeout_ms: 100"),
            ("startup_timeout_s: 30.0", "startup_timeout_s: 2.0"),
        ],
    );
    let weights = greedy_weights(d, 3);
    let node = |name: &'static str, args: &[&str]| {
        let mut command = Command::new(env!("CARGO_BIN_EXE_boxpush"));
        command
            .args(args)
            .arg("--config")
            .arg(&config_path)
            .args(["--team", "3", "--domain-id", "88"])
            .current_dir(d)
            .env_remove("RUST_LOG");
        Running::spawn(name, command, d)
    };
    let weights_arg = weights.to_str().expect("utf-8");
    let agent = |id: &'static str| {
        node(
            if id == "0" { "agent_0" } else { "agent_1" },
            &["agent", "--id", id, "--weights", weights_arg],
        )
    };
    let mut world = node("world", &["world", "--episodes", "0"]);
    let agent_0 = agent("0");
    let mut agent_1 = agent("1");
    let world_log = || world_stderr(d);

    // Agent 2 never starts: the world starts without it and counts it absent.
    wait_for_log("the world", world_log, "only 2 of 3 agents discovered");
    wait_for_log("the world", world_log, "agent 2 sent no choice");
    // Agent 1 dies...
    let killed = Command::new("kill")
        .args(["-KILL", &agent_1.child.id().to_string()])
        .status();
    assert!(killed.expect("kill(1)").success());
    let _ = agent_1.child.wait();
    wait_for_log("the world", world_log, "agent 1 sent no choice");
    // ...and a new agent 1 rejoins.
    agent_1 = agent("1");
    wait_for_log("the world", world_log, "agent 1 is back");
    // Agent 0 stalls for longer than the timeout, then goes on.
    agent_0.signal("STOP");
    wait_for_log("the world", world_log, "agent 0 sent no choice");
    agent_0.signal("CONT");
    wait_for_log("the world", world_log, "agent 0 is back");

    world.signal("INT");
    assert!(world.wait(WAIT).success(), "{}", world.logs());
    let summary = world
        .stdout()
        .lines()
        .find(|l| l.starts_with("box_world: "))
        .map(str::to_owned)
        .unwrap_or_else(|| panic!("no summary\n{}", world.logs()));
    assert!(
        count_after(&summary, "absent agent-steps ") > 0,
        "{summary}"
    );
    for mut a in [agent_0, agent_1] {
        a.signal("INT");
        assert!(a.wait(WAIT).success(), "{}", a.logs());
    }
}

fn world_stderr(dir: &Path) -> String {
    std::fs::read_to_string(dir.join("world.stderr")).unwrap_or_default()
}

#[test]
fn agents_in_train_mode_learn_online_from_the_stream() {
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path();
    let mut command = Command::new(env!("CARGO_BIN_EXE_boxpush"));
    command
        .args(["launch", "--no-analyst", "--mode", "train", "--team", "2"])
        .arg("--config")
        .arg(config("reconstruction.yaml"))
        .args([
            "--episodes",
            "5",
            "--seed",
            "1",
            "--domain-id",
            "89",
            "--out",
        ])
        .arg(d.join("launch"))
        .current_dir(d)
        .env_remove("RUST_LOG");
    let mut run = Running::spawn("launch", command, d);
    assert!(run.wait(WAIT).success(), "{}", run.logs());
    let summary = world_summary(d);
    assert_eq!(count_after(&summary, "absent agent-steps "), 0, "{summary}");
    for id in 0..2 {
        let line = agent_summary(d, id);
        // 5 episodes of 150 steps: a transition per step, gradient steps once the memory
        // holds learning_starts (500), and exploration at epsilon near 1.
        assert_eq!(count_after(&line, "skipped, "), 750, "{line}");
        assert!(count_after(&line, "learned, ") > 200, "{line}");
        assert!(count_after(&line, "choices (") > 500, "{line}");
    }
}

#[test]
fn the_reset_service_reseeds_the_world_and_starts_an_episode() {
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path();
    let weights = greedy_weights(d, 3);
    let mut run = launch(d, &weights, 0, 0, 79, &[]);
    wait_until_stepping(d, &mut run);
    let reset = boxpush(d, &["reset", "--seed", "7", "--domain-id", "79"]);
    assert!(reset.status.success(), "{}", text(&reset.stderr));
    let said = text(&reset.stdout);
    let episode: u32 = said
        .trim()
        .strip_prefix("reset with seed 7: episode ")
        .and_then(|rest| rest.strip_suffix(" started"))
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("unexpected answer: {said}"));
    // Let the new episode run to its end, then stop.
    let start = Instant::now();
    while !node_log(d, "world").contains(&format!("reset with seed 7: episode {episode} starts")) {
        assert!(start.elapsed() < WAIT, "{}", node_log(d, "world"));
        std::thread::sleep(Duration::from_millis(50));
    }
    std::thread::sleep(Duration::from_secs(3));
    run.signal("INT");
    assert!(run.wait(WAIT).success(), "{}", run.logs());
    // The episode after the reset is the evaluator's first run from seed 7.
    let expected: Vec<String> = evaluated_steps(d, &weights, 1, 7)
        .lines()
        .skip(1)
        .map(|l| l.split_once(',').expect("a row").1.to_owned())
        .collect();
    let got: Vec<String> = std::fs::read_to_string(d.join("launch/steps.csv"))
        .expect("steps.csv")
        .lines()
        .skip(1)
        .filter(|l| l.split(',').next() == Some(&episode.to_string()))
        .map(|l| l.split_once(',').expect("a row").1.to_owned())
        .collect();
    assert_eq!(got, expected, "episode {episode} after the reset");
}
