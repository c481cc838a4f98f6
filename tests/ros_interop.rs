//! The node set against a real ROS 2 peer's DDS stack: while `boxpush launch` runs a greedy
//! team of three with the recorder, Eclipse Cyclone DDS (the DDS behind rmw_cyclonedds),
//! driven from Python by `tests/cyclone_ros_peer.py`, subscribes to `/box_world/state` as a
//! ROS 2 Jazzy node would and reads `ros_discovery_info`, the topic `ros2 node list` reads
//! the graph from.
//!
//! ROS domain 70 (ids 70-79 belong to the node-set process tests: 70 here, 71-72 `netns`,
//! 73-76 `launch_scripts`).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use serde_json::{json, Value};

use crate::node_procs::{exe, greedy_weights, python, read_step_log, Running};
use crate::util::root;

const DOMAIN: u16 = 70;
const TEAM: u32 = 3;
const EPISODES: u32 = 2;
const SEED: u64 = 11;

fn field(v: &Value, key: &str) -> f64 {
    v[key].as_f64().unwrap_or_else(|| panic!("{key} in {v}"))
}

fn int(v: &Value, key: &str) -> u32 {
    v[key]
        .as_u64()
        .and_then(|n| u32::try_from(n).ok())
        .unwrap_or_else(|| panic!("{key} in {v}"))
}

#[test]
fn a_cyclone_dds_peer_decodes_the_states_and_sees_every_node_in_the_ros_graph() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let dir = tmp.path();
    let weights = greedy_weights(dir, TEAM);

    let mut expected: Vec<String> = vec!["/box_world".into(), "/boxpush/recorder".into()];
    expected.extend((0..TEAM).map(|i| format!("/team/agent_{i}")));
    expected.sort();
    let (mut peer, result) = start_cyclone_peer(dir, &expected);
    let out = dir.join("launch");
    let mut launch = launch_team(dir, &weights, &out);
    let status = launch.wait(Duration::from_secs(120));
    assert!(status.success(), "{status}\n{}", launch.logs());
    let status = peer.wait(Duration::from_secs(120));
    assert!(
        status.success(),
        "{status}\n{}\n{}",
        peer.logs(),
        launch.logs()
    );

    let found: Value =
        serde_json::from_str(&std::fs::read_to_string(&result).expect("peer.json")).expect("json");
    assert_the_graph_is_one_node_per_process(&found, &expected);
    assert_cyclone_decoded_every_state(&found, &out);
}

/// Starts the Cyclone DDS peer, waiting for `expected` nodes; returns it and where it
/// writes what it found.
fn start_cyclone_peer(dir: &Path, expected: &[String]) -> (Running, PathBuf) {
    let result = dir.join("peer.json");
    let plan = dir.join("plan.json");
    std::fs::write(
        &plan,
        json!({"domain_id": DOMAIN, "episodes": EPISODES, "expect_nodes": expected,
               "timeout_s": 90, "out": result})
        .to_string(),
    )
    .expect("plan");
    let mut peer_cmd = Command::new(python());
    peer_cmd
        .arg(root().join("tests/cyclone_ros_peer.py"))
        .arg(&plan);
    let mut peer = Running::spawn("cyclone_ros_peer", peer_cmd, dir);
    // The state topic is volatile: the peer's reader must exist before the first step.
    peer.wait_for_line(Duration::from_secs(30), |l| l == "ready");
    (peer, result)
}

/// `boxpush launch` of the greedy team with the recorder, into `out`.
fn launch_team(dir: &Path, weights: &Path, out: &Path) -> Running {
    let mut launch_cmd = Command::new(exe());
    launch_cmd
        .args(["launch", "--weights"])
        .arg(weights)
        .args([
            "--team",
            &TEAM.to_string(),
            "--episodes",
            &EPISODES.to_string(),
        ])
        .args([
            "--seed",
            &SEED.to_string(),
            "--domain-id",
            &DOMAIN.to_string(),
        ])
        .args(["--no-analyst", "--record", "--out"])
        .arg(out)
        .env("RUST_LOG", "info,rustdds=error,ros2_client=error");
    Running::spawn("launch", launch_cmd, dir)
}

/// The graph: exactly the nodes `ros2 node list` would show, one per process.
fn assert_the_graph_is_one_node_per_process(found: &Value, expected: &[String]) {
    let nodes: Vec<String> = found["nodes"]
        .as_array()
        .expect("nodes")
        .iter()
        .map(|n| n.as_str().expect("name").to_owned())
        .collect();
    assert_eq!(nodes, expected, "{found}");
    let participants: BTreeMap<String, Vec<String>> =
        serde_json::from_value(found["participants"].clone()).expect("participants");
    let mut by_process: Vec<Vec<String>> = participants.values().cloned().collect();
    by_process.sort();
    assert_eq!(
        by_process,
        expected.iter().map(|n| vec![n.clone()]).collect::<Vec<_>>(),
        "each node in its own DDS participant (its own process): {participants:?}"
    );
}

/// The states, as Cyclone decoded them.
fn assert_cyclone_decoded_every_state(found: &Value, out: &Path) {
    assert_eq!(
        found["checks"],
        json!([]),
        "the peer's checks of each state"
    );
    let states = found["states"].as_array().expect("states");
    let steps = read_step_log(&out.join("steps.csv"));
    let (mut row, mut want_episode, mut k) = (0, 0, 0);
    for (i, s) in states.iter().enumerate() {
        let (episode, step) = (int(s, "episode"), int(s, "step"));
        assert_eq!(
            s["state"].as_array().map(Vec::len),
            Some(9),
            "state {i}: {s}"
        );
        // Every state once, episode by episode, step by step from 0: none lost.
        assert_eq!(
            (episode, step),
            (want_episode, k),
            "state {i} out of sequence: {s}"
        );
        let done = s["done"].as_bool().expect("done");
        if step == 0 {
            assert_eq!(field(s, "reward"), 0.0, "initial state {s}");
        }
        if done {
            (want_episode, k) = (want_episode + 1, 0);
            continue;
        }
        k += 1;
        // Every state that is answered is the pose the world's step log has before the
        // step: the same numbers, bit for bit (both print shortest round-trip decimals).
        let r = &steps[row];
        row += 1;
        assert_eq!((r.run, r.step), (episode, step), "step log row {row}");
        assert_eq!(
            (r.box_x_m, r.box_y_m, r.heading_deg),
            (field(s, "x_m"), field(s, "y_m"), field(s, "heading_deg")),
            "state {s} and step log row {r:?}"
        );
    }
    assert_eq!(row, steps.len(), "every step of the log has its state");
    assert_eq!(
        want_episode, EPISODES,
        "every episode's final state arrived"
    );
    assert_eq!(
        states.last().map(|s| s["done"].clone()),
        Some(json!(true)),
        "the run ends with a final state"
    );
    // A greedy team of 3 on the strong task: every step is a real push somewhere.
    assert!(steps.len() >= EPISODES as usize, "{}", steps.len());
}
