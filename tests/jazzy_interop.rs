//! The node set against real ROS 2 Jazzy: rclpy 7.1.6 on rmw_fastrtps_cpp (Fast DDS,
//! Jazzy's default middleware), with the boxpush_msgs types the Jazzy toolchain generated
//! from msgs/, driven by `tests/jazzy_ros_peer.py` beside real `boxpush` processes:
//!
//! - beside `boxpush launch --manual-agent 2`: the graph (node names, namespaces, topic
//!   names and types), every parameter of three nodes listed, read and described, with
//!   `read_only` true exactly where a set is refused as read-only, a set that takes effect,
//!   `use_sim_time: true` refused; `/rosout` with rcl's logger names; the rclpy node as
//!   agent 2 (its choices recorded, applied and counted present); a subscriber with a depth
//!   of 10 receiving every state of the run;
//! - the world's parameters (through `config/fastdds_loopback.xml`) and
//!   `/box_world/reset` called from rclpy;
//! - rclpy publishing into `boxpush record` and `boxpush analyst`: what is sent is what is
//!   recorded and counted;
//! - beside `boxpush launch`, the analyst's action-map image and the world's markers.
//!
//! Needs the Jazzy venv that `scripts/test` installs (scripts/jazzy-env.sh); fails, never
//! skips, without it. ROS domains 140 to 144 (140-159 are this file's).

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use boxpush_msgs::{
    BoxState, PushChoice, RosMessage, RotationEvent, PUSH_CHOICE_TOPIC, ROTATION_TOPIC, STATE_TOPIC,
};
use boxpush_recorder::{type_hash, BagReader, BoxpushMessage};
use serde_json::{json, Value};

use crate::node_procs::{exe, greedy_weights, node_log, read_step_log, Running, WAIT};
use crate::util::root;

const TEAM_DOMAIN: u16 = 140;
const RESET_DOMAIN: u16 = 141;
const PUBLISH_DOMAIN: u16 = 142;
const IMAGE_DOMAIN: u16 = 144;

/// The Jazzy venv's Python with boxpush_msgs (scripts/jazzy-env.sh writes it).
fn jazzy_python() -> PathBuf {
    let python = std::env::var_os("BOXPUSH_JAZZY_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| root().join(".venv-jazzy/bin/jazzy-python"));
    assert!(
        python.exists(),
        "no ROS 2 Jazzy Python at {}: run scripts/test (scripts/jazzy-env.sh installs the \
         Jazzy wheels and builds msgs/ with them), or point BOXPUSH_JAZZY_PYTHON at it",
        python.display()
    );
    python
}

/// Starts the peer on `plan` (written to DIR/<name>.plan.json); waits for its "ready".
/// With `fast_dds_profile`, its Fast DDS reads that XML profile.
fn start_peer(
    dir: &Path,
    name: &str,
    plan: Value,
    fast_dds_profile: Option<&Path>,
) -> (Running, PathBuf) {
    let out = dir.join(format!("{name}.json"));
    let mut plan = plan;
    plan["out"] = json!(out);
    let plan_path = dir.join(format!("{name}.plan.json"));
    std::fs::write(&plan_path, plan.to_string()).expect("plan");
    let mut command = Command::new(jazzy_python());
    command
        .arg(root().join("tests/jazzy_ros_peer.py"))
        .arg(&plan_path)
        .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST");
    if let Some(profile) = fast_dds_profile {
        // The LOCALHOST range makes rmw_fastrtps set its own transports over the profile's.
        command
            .env("FASTRTPS_DEFAULT_PROFILES_FILE", profile)
            .env_remove("ROS_AUTOMATIC_DISCOVERY_RANGE");
    }
    let mut peer = Running::spawn(name, command, dir);
    peer.wait_for_line(Duration::from_secs(60), |l| l == "ready");
    (peer, out)
}

/// Every parameter the peer listed on `nodes` is readable and described, `read_only`
/// exactly where the peer's probe set was refused as read-only, and every accepted probe
/// was set back.
fn assert_parameters_described_as_they_behave(found: &Value, nodes: &[&str]) {
    let probes = found["probes"].as_array().expect("probes");
    for node in nodes {
        let p = &found["parameters"][node];
        let names: Vec<String> = serde_json::from_value(p["names"].clone()).expect("names");
        assert!(
            names.contains(&"use_sim_time".to_owned()),
            "{node}: {names:?}"
        );
        let read_only: BTreeMap<String, bool> =
            serde_json::from_value(p["read_only"].clone()).expect("read_only");
        assert_eq!(
            read_only.keys().collect::<Vec<_>>(),
            names.iter().collect::<Vec<_>>(),
            "{node}: every listed parameter described"
        );
        for name in &names {
            let value = &p["values"][name];
            assert!(!value.is_null(), "{node} {name}: no value");
            let Some(probe) = probes
                .iter()
                .find(|x| x["node"] == json!(node) && x["name"] == json!(name))
            else {
                assert!(changed(value).is_none(), "{node} {name} not probed");
                continue;
            };
            let refused_as_read_only = probe["successful"] == json!(false)
                && probe["reason"]
                    .as_str()
                    .is_some_and(|r| r.contains("read-only"));
            assert_eq!(
                read_only[name], refused_as_read_only,
                "{node} {name}: read_only {} but the set gave {probe}",
                read_only[name]
            );
            if probe["successful"] == json!(true) {
                assert_eq!(probe["restored"], json!(true), "{probe}");
            }
        }
    }
}

/// The parameters of `node` the peer found described as read-only, sorted.
fn read_only_names(found: &Value, node: &str) -> Vec<String> {
    let described: BTreeMap<String, bool> =
        serde_json::from_value(found["parameters"][node]["read_only"].clone()).expect("read_only");
    described
        .into_iter()
        .filter(|(_, read_only)| *read_only)
        .map(|(name, _)| name)
        .collect()
}

fn read_json(path: &Path) -> Value {
    let text =
        std::fs::read_to_string(path).unwrap_or_else(|err| panic!("{}: {err}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|err| panic!("{}: {err}", path.display()))
}

fn int(v: &Value, key: &str) -> u64 {
    v[key].as_u64().unwrap_or_else(|| panic!("{key} in {v}"))
}

fn float(v: &Value, key: &str) -> f64 {
    v[key].as_f64().unwrap_or_else(|| panic!("{key} in {v}"))
}

fn launch(dir: &Path, weights: &Path, domain: u16, episodes: u32, extra: &[&str]) -> Running {
    let mut command = Command::new(exe());
    command
        .args(["launch", "--weights"])
        .arg(weights)
        .args([
            "--team",
            "3",
            "--episodes",
            &episodes.to_string(),
            "--seed",
            "11",
        ])
        .args(["--domain-id", &domain.to_string(), "--out"])
        .arg(dir.join("launch"))
        .args(extra)
        // The nodes' default log filter: the reset test reads the world's rosout lines.
        .env_remove("RUST_LOG");
    Running::spawn("launch", command, dir)
}

/// A value of the same type as `v` that differs from it, for probing a parameter.
fn changed(v: &Value) -> Option<(&'static str, Value)> {
    match v {
        Value::Bool(b) => Some(("bool", json!(!b))),
        Value::Number(n) if n.is_i64() => Some(("int", json!(n.as_i64()? + 1))),
        Value::Number(n) => Some(("double", json!(n.as_f64()? + 0.5))),
        Value::String(s) => Some(("string", json!(format!("{s}x")))),
        _ => None,
    }
}

const EPISODES: u32 = 2;
const STAND_IN: u64 = 2;

#[test]
fn an_rclpy_node_on_fast_dds_sees_the_graph_sets_parameters_hears_rosout_and_joins_the_team() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let d = tmp.path();
    let weights = greedy_weights(d, 3);
    // Not /box_world: on Fast DDS's default transports its larger replies are lost
    // (RustDDS's DATA_FRAG; docs/jazzy.md). The reset test reads them, through the shipped
    // loopback profile.
    let param_nodes = ["/team/agent_0", "/team/agent_1", "/analyst"];
    let found = run_a_team_with_the_peer_as_agent_2(d, &weights, &param_nodes);
    assert_the_graph_has_every_node_and_topic(&found);
    assert_state_endpoints_carry_type_hashes_as_documented(&found);
    assert_parameters_read_and_set_as_they_behave(&found, &param_nodes);
    assert_rosout_has_rcls_logger_names(&found);
    let sent = assert_the_stand_ins_choices_were_seen_and_recorded(&found, d);
    assert_the_stand_in_counted_present_and_its_pushes_applied(&found, &sent);
    assert_agent_0_published_its_decisions(&found, &sent);
    assert_every_state_arrived_in_order(&found, d);
    assert_markers_follow_the_states(&found, &weights.join("config.yaml"), 3);
}

/// `boxpush launch --manual-agent 2 --record` with the rclpy peer standing in for agent 2,
/// listing the graph, probing parameters and listening; returns what the peer found.
fn run_a_team_with_the_peer_as_agent_2(d: &Path, weights: &Path, param_nodes: &[&str]) -> Value {
    let expect_nodes = [
        "/analyst",
        "/box_world",
        "/boxpush/recorder",
        "/team/agent_0",
        "/team/agent_1",
    ];
    let mut run = launch(
        d,
        weights,
        TEAM_DOMAIN,
        EPISODES,
        &["--manual-agent", "2", "--record"],
    );
    // The peer joins once the world is up (it waits for the whole team, agent 2 too, up to
    // lockstep.startup_timeout_s): an rclpy node that is up before boxpush's nodes start
    // may never list some of them (docs/jazzy.md).
    let start = Instant::now();
    while !node_log(d, "world").contains("box_world is up") {
        assert!(start.elapsed() < WAIT, "no world\n{}", run.logs());
        std::thread::sleep(Duration::from_millis(50));
    }
    let (mut peer, out) = start_peer(
        d,
        "peer",
        json!({"mode": "team", "domain_id": TEAM_DOMAIN, "timeout_s": 150,
               "agent_id": STAND_IN, "episodes": EPISODES, "expect_nodes": expect_nodes,
               "param_nodes": param_nodes, "probe_sets": true,
               "param_sets": [["/team/agent_0", "publish_decisions", "bool", true],
                              ["/team/agent_0", "use_sim_time", "bool", true],
                              ["/analyst", "use_sim_time", "bool", false]]}),
        None,
    );
    let status = peer.wait(Duration::from_secs(180));
    assert!(
        status.success(),
        "{status}\n{}\n{}",
        peer.logs(),
        run.logs()
    );
    let status = run.wait(WAIT);
    assert!(status.success(), "{status}\n{}", run.logs());
    let found = read_json(&out);
    assert_eq!(found["problems"], json!([]), "{}", peer.logs());
    println!("services asked again: {}", found["retried"]);
    found
}

/// The graph: every boxpush node with its namespace, and our topics with one type each.
fn assert_the_graph_has_every_node_and_topic(found: &Value) {
    let nodes: BTreeSet<(String, String)> =
        serde_json::from_value(found["nodes"].clone()).expect("nodes");
    for (namespace, name) in [
        ("/", "analyst"),
        ("/", "box_world"),
        ("/boxpush", "recorder"),
        ("/team", "agent_0"),
        ("/team", "agent_1"),
        ("/", "jazzy_peer"),
    ] {
        assert!(
            nodes.contains(&(namespace.to_owned(), name.to_owned())),
            "{namespace} {name} not in {nodes:?}"
        );
    }
    let topics: BTreeMap<String, Vec<String>> =
        serde_json::from_value(found["topics"].clone()).expect("topics");
    for (topic, ty) in [
        (STATE_TOPIC, BoxState::ros_type_name()),
        (PUSH_CHOICE_TOPIC, PushChoice::ros_type_name()),
        (ROTATION_TOPIC, RotationEvent::ros_type_name()),
        (
            "/box_world/diagnostics",
            "boxpush_msgs/msg/LockstepStatus".to_owned(),
        ),
        (
            "/analyst/entropy_report",
            "boxpush_msgs/msg/EntropyReport".to_owned(),
        ),
        ("/rosout", "rcl_interfaces/msg/Log".to_owned()),
        (
            "/parameter_events",
            "rcl_interfaces/msg/ParameterEvent".to_owned(),
        ),
    ] {
        assert_eq!(topics.get(topic), Some(&vec![ty]), "{topic}: {topics:?}");
    }
}

/// Every boxpush node's endpoints on the state topic, as rcl sees them.
fn assert_state_endpoints_carry_type_hashes_as_documented(found: &Value) {
    // rclpy's own subscription carries the RIHS01 hash of the type the Jazzy generators
    // built, which is the one our bags carry. Ours carry none (RustDDS 0.15.1 writes no
    // USER_DATA: docs/jazzy.md); this fails when that changes, so the docs can be updated.
    let state = &found["endpoints"][STATE_TOPIC];
    let ours = type_hash::<BoxState>();
    let mut by_node: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for kind in ["publishers", "subscriptions"] {
        for e in state[kind].as_array().expect("endpoints") {
            assert_eq!(e["type"], json!(BoxState::ros_type_name()), "{e}");
            by_node
                .entry(e["node"].as_str().expect("node").to_owned())
                .or_default()
                .insert(e["type_hash"].as_str().expect("hash").to_owned());
        }
    }
    assert_eq!(
        by_node.get("/jazzy_peer"),
        Some(&BTreeSet::from([ours.clone()])),
        "{state}"
    );
    for node in [
        "/box_world",
        "/team/agent_0",
        "/analyst",
        "/boxpush/recorder",
    ] {
        assert_eq!(
            by_node.get(node),
            Some(&BTreeSet::from(["INVALID".to_owned()])),
            "{node}: {state}"
        );
    }
}

/// Every parameter listed, read and described as it behaves; the sets as asked.
fn assert_parameters_read_and_set_as_they_behave(found: &Value, param_nodes: &[&str]) {
    assert_parameters_described_as_they_behave(found, param_nodes);
    for (node, read_only) in [
        (
            "/team/agent_0",
            vec!["id", "seed", "team_size", "weights_path"],
        ),
        (
            "/team/agent_1",
            vec!["id", "seed", "team_size", "weights_path"],
        ),
        ("/analyst", vec!["episodes_per_report"]),
    ] {
        assert_eq!(read_only_names(found, node), read_only, "{node}");
    }
    let agent_0 = &found["parameters"]["/team/agent_0"]["values"];
    assert_eq!(
        (&agent_0["id"], &agent_0["team_size"], &agent_0["mode"]),
        (&json!(0), &json!(3), &json!("greedy"))
    );
    let sets = found["sets"].as_array().expect("sets");
    assert_eq!(
        (&sets[0]["successful"], &sets[0]["after"]),
        (&json!(true), &json!(true)),
        "{}",
        sets[0]
    );
    // Sim time is refused, saying why, rather than silently ignored; false is fine.
    assert_eq!(sets[1]["successful"], json!(false), "{}", sets[1]);
    assert!(
        sets[1]["reason"]
            .as_str()
            .is_some_and(|r| r.contains("/clock")),
        "{}",
        sets[1]
    );
    assert_eq!(sets[1]["after"], json!(false), "{}", sets[1]);
    assert_eq!(sets[2]["successful"], json!(true), "{}", sets[2]);
}

/// /rosout, with the logger names rcl gives: the namespace, dots for slashes.
fn assert_rosout_has_rcls_logger_names(found: &Value) {
    let loggers: BTreeSet<String> = found["rosout"]
        .as_array()
        .expect("rosout")
        .iter()
        .map(|l| l["name"].as_str().expect("name").to_owned())
        .collect();
    for name in ["team.agent_0", "team.agent_1", "box_world", "analyst"] {
        assert!(loggers.contains(name), "{name} not in {loggers:?}");
    }
    assert!(!loggers.contains("agent_0"), "{loggers:?}");
}

/// The stand-in agent: what it sent is what the others saw and the bag holds. Returns what
/// it sent.
fn assert_the_stand_ins_choices_were_seen_and_recorded(found: &Value, d: &Path) -> Vec<Value> {
    let sent = found["sent"].as_array().expect("sent").clone();
    assert!(!sent.is_empty());
    let choices = found["choices"].as_array().expect("choices");
    let seen: Vec<&Value> = choices
        .iter()
        .filter(|c| int(c, "agent_id") == STAND_IN)
        .collect();
    assert_eq!(seen, sent.iter().collect::<Vec<_>>(), "choices seen");
    let bag = BagReader::open(d.join("launch/bag"))
        .and_then(|r| r.read_all())
        .expect("the bag");
    let recorded: Vec<Value> = bag
        .iter()
        .filter_map(|(_, m)| match m {
            BoxpushMessage::PushChoice(c) if u64::from(c.agent_id) == STAND_IN => {
                Some(serde_json::to_value(c).expect("json"))
            }
            _ => None,
        })
        .collect();
    assert_eq!(recorded, sent, "the stand-in's choices in the bag");
    assert_tf_follows_the_states(&bag);
    sent
}

/// The stand-in counted present at every step, and its push applied.
fn assert_the_stand_in_counted_present_and_its_pushes_applied(found: &Value, sent: &[Value]) {
    let choices = found["choices"].as_array().expect("choices");
    let rotations = found["rotations"].as_array().expect("rotations");
    let heard: std::collections::BTreeSet<(u64, u64)> = rotations
        .iter()
        .map(|r| (int(r, "episode"), int(r, "step")))
        .collect();
    let missing: Vec<(u64, u64)> = sent
        .iter()
        .map(|c| (int(c, "episode"), int(c, "step")))
        .filter(|key| !heard.contains(key))
        .collect();
    assert_eq!(
        rotations.len(),
        sent.len(),
        "one rotation event per step; (episode, step) not heard: {missing:?}"
    );
    for r in rotations {
        assert_eq!(int(r, "pushing_agents"), 3, "{r}");
    }
    let last = found["diagnostics"]
        .as_array()
        .and_then(|d| d.last())
        .expect("diagnostics");
    assert_eq!(int(last, "absent_total"), 0, "{last}");
    // Its push applied: the authors' world turns the box by
    // unit x (n1 + n3 - n2 - n4) for n_r agents at region r.
    // The strong task's unit rotation (config/strong.yaml, which the weights' config keeps).
    let unit = 5.0;
    let mut by_step: BTreeMap<(u64, u64), [i32; 7]> = BTreeMap::new();
    for c in choices {
        by_step
            .entry((int(c, "episode"), int(c, "step")))
            .or_default()[int(c, "region") as usize] += 1;
    }
    for r in rotations {
        let n = by_step[&(int(r, "episode"), int(r, "step"))];
        assert_eq!(n[1..].iter().sum::<i32>(), 3, "{r}");
        let want = unit * f64::from(n[1] + n[3] - n[2] - n[4]);
        assert!((float(r, "rotation_deg") - want).abs() < 1e-9, "{r}: {n:?}");
    }
}

/// The parameter set took effect: agent 0 published its decisions, matching its choices.
fn assert_agent_0_published_its_decisions(found: &Value, sent: &[Value]) {
    let choices = found["choices"].as_array().expect("choices");
    let decisions = found["decisions"].as_array().expect("decisions");
    assert_eq!(decisions.len(), sent.len(), "a decision per step");
    for dec in decisions {
        let key = (int(dec, "episode"), int(dec, "step"));
        let choice = choices
            .iter()
            .find(|c| int(c, "agent_id") == 0 && (int(c, "episode"), int(c, "step")) == key)
            .unwrap_or_else(|| panic!("no choice of agent 0 for {key:?}"));
        assert_eq!(dec["region"], choice["region"], "{dec}");
    }
}

/// The depth-10 subscriber: every state of the run, in order, as the world's log has it.
fn assert_every_state_arrived_in_order(found: &Value, d: &Path) {
    let states = found["states"].as_array().expect("states");
    let steps = read_step_log(&d.join("launch/steps.csv"));
    let (mut row, mut episode, mut k) = (0, 0u64, 0u64);
    for s in states {
        assert_eq!(
            (int(s, "episode"), int(s, "step")),
            (episode, k),
            "out of sequence: {s}"
        );
        if s["done"] == json!(true) {
            (episode, k) = (episode + 1, 0);
            continue;
        }
        k += 1;
        let r = &steps[row];
        row += 1;
        let bits = |key: &str| f64::from_bits(int(s, &format!("{key}_bits")));
        assert_eq!(
            (r.box_x_m, r.box_y_m, r.heading_deg),
            (bits("x_m"), bits("y_m"), bits("heading_deg")),
            "{s} and {r:?}"
        );
    }
    assert_eq!(row, steps.len(), "every step of the log has its state");
    assert_eq!(episode, u64::from(EPISODES), "every episode's final state");
}

/// `/tf` as recorded (the Jazzy wheels have no tf2_msgs for rclpy): `world` → `box` at the
/// pose of each state, in the states' order, for nearly every state.
fn assert_tf_follows_the_states(bag: &[(boxpush_recorder::BagMessage, BoxpushMessage)]) {
    let states: Vec<&BoxState> = bag
        .iter()
        .filter_map(|(_, m)| match m {
            BoxpushMessage::BoxState(s) => Some(s),
            _ => None,
        })
        .collect();
    let transforms: Vec<&boxpush_msgs::TransformStamped> = bag
        .iter()
        .filter_map(|(_, m)| match m {
            BoxpushMessage::TFMessage(tf) => Some(&tf.transforms),
            _ => None,
        })
        .flatten()
        .collect();
    assert!(
        transforms.len() * 10 >= states.len() * 9,
        "{} transforms for {} states",
        transforms.len(),
        states.len()
    );
    let mut next = 0;
    for t in transforms {
        assert_eq!(
            (t.header.frame_id.as_str(), t.child_frame_id.as_str()),
            ("world", "box")
        );
        let (x, y) = (t.transform.translation.x, t.transform.translation.y);
        let k = next
            + states[next..]
                .iter()
                .position(|s| s.x_m == x && s.y_m == y)
                .unwrap_or_else(|| panic!("a transform to ({x}, {y}) that no later state has"));
        next = k + 1;
        let half = states[k].heading_deg.to_radians() / 2.0;
        assert!((t.transform.rotation.z - half.sin()).abs() < 1e-12);
        assert!((t.transform.rotation.w - half.cos()).abs() < 1e-12);
    }
}

/// The markers the peer saw: the scenery once, as the world's config draws it; moving
/// parts whose box stands at the states' poses, in their order, with every agent at a
/// place of its own in a colour of its own; and traces that end at the pose of the state
/// they were sent after, with a point for each state of the episode so far.
fn assert_markers_follow_the_states(found: &Value, config: &Path, team: usize) {
    let config = boxpush_config::TaskConfig::load(config).expect("the run's config");
    let scenery = boxpush_box_world::scenery(config.world());
    let close = |a: f64, b: f64| (a - b).abs() < 1e-9;
    let vec3 = |v: &Value| -> Vec<f64> { serde_json::from_value(v.clone()).expect("numbers") };

    let seen = found["scenery"]
        .as_array()
        .expect("the scenery arrived (transient-local)");
    let namespaces: Vec<&str> = seen.iter().map(|m| m["ns"].as_str().expect("ns")).collect();
    assert_eq!(
        namespaces[..4],
        ["walls", "obstacle", "finish", "goal"],
        "{namespaces:?}"
    );
    assert!(namespaces[4..].iter().all(|n| *n == "learning_region"));
    assert!(namespaces.len() > 4, "the learning region is drawn");
    assert!(seen.iter().all(|m| m["frame_id"] == json!("world")));
    let obstacle = &seen[1];
    let (position, scale) = (vec3(&obstacle["position"]), vec3(&obstacle["scale"]));
    assert!(
        close(position[0], scenery.disc_centre_m.0) && close(position[1], scenery.disc_centre_m.1)
    );
    assert!(close(scale[0], 2.0 * scenery.disc_radius_m), "{obstacle}");

    let states = found["states"].as_array().expect("states");
    let moving = found["moving"].as_array().expect("moving parts");
    assert!(
        moving.len() * 2 >= states.len(),
        "{} moving-parts arrays for {} states",
        moving.len(),
        states.len()
    );
    let mut next = 0;
    for array in moving {
        let array = array.as_array().expect("markers");
        let body = array
            .iter()
            .find(|m| m["ns"] == json!("box"))
            .expect("the box");
        let at = vec3(&body["position"]);
        let k = next
            + states[next..]
                .iter()
                .position(|s| close(float(s, "x_m"), at[0]) && close(float(s, "y_m"), at[1]))
                .unwrap_or_else(|| panic!("a box at {at:?} that no later state has"));
        next = k + 1;
        let state = &states[k];
        let yaw = float(state, "heading_deg").to_radians() / 2.0;
        let q = vec3(&body["orientation"]);
        assert!(
            close(q[2], yaw.sin()) && close(q[3], yaw.cos()),
            "{body} at {state}"
        );
        let agents = array
            .iter()
            .find(|m| m["ns"] == json!("agents"))
            .expect("the agents");
        let places: BTreeSet<String> = agents["point_list"]
            .as_array()
            .expect("points")
            .iter()
            .map(Value::to_string)
            .collect();
        let colours: BTreeSet<String> = agents["colors"]
            .as_array()
            .expect("colours")
            .iter()
            .map(Value::to_string)
            .collect();
        assert_eq!((places.len(), colours.len()), (team, team), "{agents}");
    }
    let traces = found["traces"].as_array().expect("traces");
    assert!(!traces.is_empty(), "no trace");
    for trace in traces {
        let points = trace["points"].as_u64().expect("points");
        let end = vec3(&trace["last_point"]);
        assert!(
            states.iter().any(|s| int(s, "step") + 1 == points
                && close(float(s, "x_m"), end[0])
                && close(float(s, "y_m"), end[1])),
            "a trace of {points} points ending at {end:?} that no state matches"
        );
    }
}

/// An image from the analyst while `boxpush launch` runs: the action maps, which it draws
/// after each batch of episodes even before the threshold is determined (here maps of
/// every episode of a barely trained team, a batch after each), received by rclpy through
/// the profile we ship for ROS 2 tools beside boxpush. Without its receive buffer no
/// image arrived under CI load (every burst of fragments overflowed the default one).
#[test]
fn rclpy_gets_the_analysts_action_maps_during_a_launch() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let d = tmp.path();
    let weights = greedy_weights(d, 3);
    let config = weights.join("config.yaml");
    let text = std::fs::read_to_string(&config).expect("the run's config");
    let every_episode = text.replace(
        "successful_episodes_only: true",
        "successful_episodes_only: false",
    );
    assert_ne!(text, every_episode, "{}", config.display());
    std::fs::write(&config, every_episode).expect("writing the config");
    let mut run = launch(
        d,
        &weights,
        IMAGE_DOMAIN,
        0,
        &["--episodes-per-report", "1"],
    );
    let start = Instant::now();
    while !node_log(d, "world").contains("box_world is up") {
        assert!(start.elapsed() < WAIT, "no world\n{}", run.logs());
        std::thread::sleep(Duration::from_millis(50));
    }
    // A 2 MB image needs a receive buffer that holds it on a busy host: the profile's.
    let profile = root().join("config/fastdds_loopback.xml");
    let (mut peer, out) = start_peer(
        d,
        "peer",
        json!({"mode": "watch", "domain_id": IMAGE_DOMAIN, "timeout_s": 120}),
        Some(&profile),
    );
    let status = peer.wait(Duration::from_secs(150));
    run.signal("INT");
    assert!(run.wait(WAIT).success(), "{}", run.logs());
    assert!(
        status.success(),
        "{status}\n{}\n{}",
        peer.logs(),
        run.logs()
    );
    let found = read_json(&out);
    let maps = &found["images"]["/analyst/action_maps"];
    assert_eq!(
        (&maps["encoding"], &maps["frame_id"], &maps["is_bigendian"]),
        (&json!("rgb8"), &json!("analyst"), &json!(0)),
        "{maps}"
    );
    assert_eq!(int(maps, "step"), 3 * int(maps, "width"), "{maps}");
    assert_eq!(
        int(maps, "data_len"),
        int(maps, "step") * int(maps, "height")
    );
    assert!(int(maps, "height") > 100, "{maps}");
    assert!(int(maps, "distinct_colours_sampled") > 3, "{maps}");
    assert!(int(&found, "moving_arrays") > 0, "markers too: {found}");
}

#[test]
fn rclpy_reads_and_sets_the_worlds_parameters_and_calls_its_reset_service() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let d = tmp.path();
    // The authors' world (config/strong.yaml), whose 45 parameters make the large replies;
    // a team that trains, so no weights are needed.
    let mut command = Command::new(exe());
    command
        .args(["launch", "--config"])
        .arg(root().join("config/strong.yaml"))
        .args([
            "--mode",
            "train",
            "--team",
            "3",
            "--episodes",
            "0",
            "--seed",
            "11",
        ])
        .args([
            "--no-analyst",
            "--domain-id",
            &RESET_DOMAIN.to_string(),
            "--out",
        ])
        .arg(d.join("launch"))
        // The nodes' default log filter: the test reads the world's rosout lines.
        .env_remove("RUST_LOG");
    let mut run = Running::spawn("launch", command, d);
    // As in the team test: an rclpy node up before the node set may miss some of it.
    let start = Instant::now();
    while !node_log(d, "world").contains("box_world is up") {
        assert!(start.elapsed() < WAIT, "no world\n{}", run.logs());
        std::thread::sleep(Duration::from_millis(50));
    }
    // The world's list, get and describe replies (45 parameters) are over a datagram on a
    // 1,400-1,500 byte MTU; RustDDS 0.15.1 then sends DATA_FRAG with a stray byte, which
    // Fast DDS drops. The shipped loopback profile is the documented way round it for a
    // peer on the same host (docs/jazzy.md, config/fastdds_loopback.xml).
    let profile = root().join("config/fastdds_loopback.xml");
    let (mut peer, out) = start_peer(
        d,
        "peer",
        json!({"mode": "reset", "domain_id": RESET_DOMAIN, "timeout_s": 120, "reset_seed": 7,
               "param_nodes": ["/box_world"], "probe_sets": true,
               "param_sets": [["/box_world", "lockstep.choice_timeout_ms", "int", 4321]]}),
        Some(&profile),
    );
    let status = peer.wait(Duration::from_secs(150));
    assert!(
        status.success(),
        "{status}\n{}\n{}",
        peer.logs(),
        run.logs()
    );
    let found = read_json(&out);
    assert_eq!(found["problems"], json!([]), "{}", peer.logs());
    println!("services asked again: {}", found["retried"]);
    assert_parameters_described_as_they_behave(&found, &["/box_world"]);
    assert_eq!(
        read_only_names(&found, "/box_world"),
        ["episodes", "seed", "team_size"]
    );
    let world = &found["parameters"]["/box_world"];
    let names = world["names"].as_array().expect("names");
    assert!(names.len() > 40, "the whole world config: {names:?}");
    assert_eq!(world["values"]["model"], json!("authors"), "{world}");
    assert_eq!(world["values"]["team_size"], json!(3), "{world}");
    let set = &found["sets"][0];
    assert_eq!(
        (&set["successful"], &set["after"]),
        (&json!(true), &json!(4321)),
        "{set}"
    );
    assert_eq!(found["reply"]["accepted"], json!(true), "{found}");
    let episode = int(&found["reply"], "episode");
    assert_eq!(found["first_state_of_the_episode_seen"], json!(true));
    let want = format!("reset with seed 7: episode {episode} starts");
    let start = Instant::now();
    while !node_log(d, "world").contains(&want) {
        assert!(start.elapsed() < WAIT, "{want}\n{}", node_log(d, "world"));
        std::thread::sleep(Duration::from_millis(50));
    }
    run.signal("INT");
    assert!(run.wait(WAIT).success(), "{}", run.logs());
}

/// States and rotation events of `episodes` episodes of `steps` steps each, as the world
/// would publish them (a final state with done set ends each episode).
fn stream(episodes: u32, steps: u32) -> (Vec<BoxState>, Vec<RotationEvent>) {
    let (mut states, mut rotations) = (Vec::new(), Vec::new());
    for episode in 0..episodes {
        for step in 0..=steps {
            let f = f64::from(episode * 1000 + step);
            let done = step == steps;
            states.push(BoxState {
                episode,
                step,
                state: [0.0, 1.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0],
                x_m: 100.0 + f / 7.0,
                y_m: 240.0 - f / 11.0,
                heading_deg: 0.0,
                reward: -0.01,
                done,
                success: done && episode % 2 == 0,
            });
            if !done {
                rotations.push(RotationEvent {
                    episode,
                    step,
                    rotation_deg: 5.0 * f64::from(step % 3) - 5.0,
                    box_x_m: 100.0 + f / 7.0,
                    box_y_m: 240.0 - f / 11.0,
                    heading_deg: 0.0,
                    collided: false,
                    team_size: 3,
                    pushing_agents: 3,
                });
            }
        }
    }
    (states, rotations)
}

#[test]
fn what_rclpy_publishes_is_what_the_recorder_records_and_the_analyst_counts() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let d = tmp.path();
    let bag = d.join("bag");
    let mut record = Command::new(exe());
    record
        .args([
            "record",
            "--domain-id",
            &PUBLISH_DOMAIN.to_string(),
            "--out",
        ])
        .arg(&bag)
        .env("RUST_LOG", "info,rustdds=error,ros2_client=error");
    let mut record = Running::spawn("record", record, d);
    let mut analyst = Command::new(exe());
    analyst
        .args(["analyst", "--domain-id", &PUBLISH_DOMAIN.to_string()])
        .args(["--episodes-per-report", "1000", "--out-dir"])
        .arg(d.join("analyst"))
        .env("RUST_LOG", "info,rustdds=error,ros2_client=error");
    let mut analyst = Running::spawn("analyst", analyst, d);

    let (states, rotations) = stream(6, 20);
    let mut messages = Vec::new();
    for s in &states {
        messages.push(json!({"topic": STATE_TOPIC, "kind": "BoxState", "value": s}));
        if let Some(r) = rotations
            .iter()
            .find(|r| (r.episode, r.step) == (s.episode, s.step))
        {
            messages.push(json!({"topic": ROTATION_TOPIC, "kind": "RotationEvent", "value": r}));
        }
    }
    let (mut peer, out) = start_peer(
        d,
        "peer",
        json!({"mode": "publish", "domain_id": PUBLISH_DOMAIN, "timeout_s": 60,
               "messages": messages, "pace_every": 50, "pace_s": 0.02,
               "expect_readers": {STATE_TOPIC: 2, ROTATION_TOPIC: 2}}),
        None,
    );
    let status = peer.wait(Duration::from_secs(90));
    assert!(
        status.success(),
        "{status}\n{}\n{}\n{}",
        peer.logs(),
        record.logs(),
        analyst.logs()
    );
    assert_eq!(read_json(&out)["acked"], json!(true));
    record.signal("INT");
    analyst.signal("INT");
    assert!(record.wait(WAIT).success(), "{}", record.logs());
    assert!(analyst.wait(WAIT).success(), "{}", analyst.logs());

    let bag = BagReader::open(&bag)
        .and_then(|r| r.read_all())
        .expect("the bag");
    let got_states: Vec<&BoxState> = bag
        .iter()
        .filter_map(|(_, m)| match m {
            BoxpushMessage::BoxState(s) => Some(s),
            _ => None,
        })
        .collect();
    let got_rotations: Vec<&RotationEvent> = bag
        .iter()
        .filter_map(|(_, m)| match m {
            BoxpushMessage::RotationEvent(r) => Some(r),
            _ => None,
        })
        .collect();
    assert_eq!(got_states, states.iter().collect::<Vec<_>>());
    assert_eq!(got_rotations, rotations.iter().collect::<Vec<_>>());
    let counted = format!(
        "analyst: {} rotation events and {} states received (0 refused), 6 episodes ended",
        rotations.len(),
        states.len()
    );
    assert!(
        analyst.stdout().contains(&counted),
        "{counted}\n{}",
        analyst.logs()
    );
}

const STOP_DOMAIN: u16 = 143;

/// A long run's stream (`episodes` of 40 steps across the learning region, a third failing,
/// rotations drawn from -10..10 deg by a fixed generator), as (topic, kind, value) entries.
fn long_run(episodes: u32) -> Vec<Value> {
    let mut state: u64 = 0x9e37_79b9_7f4a_7c15;
    let mut draw = |n: u64| {
        state = state
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        (state >> 33) % n
    };
    let mut messages = Vec::new();
    for episode in 0..episodes {
        for step in 0..=40u32 {
            let done = step == 40;
            let x = 1.8 + f64::from(step) * 0.03;
            let y = 2.4 + (draw(3) as f64 - 1.0) * 0.01 * f64::from(step);
            let s = BoxState {
                episode,
                step,
                state: [0.0; 9],
                x_m: x,
                y_m: y,
                heading_deg: 0.0,
                reward: -0.01,
                done,
                success: done && episode % 3 != 0,
            };
            messages.push(json!({"topic": STATE_TOPIC, "kind": "BoxState", "value": s}));
            if !done {
                let units = [-2.0, -1.0, 0.0, 0.0, 0.0, 1.0, 2.0][draw(7) as usize];
                let r = RotationEvent {
                    episode,
                    step,
                    rotation_deg: 5.0 * units,
                    box_x_m: x,
                    box_y_m: y,
                    heading_deg: 0.0,
                    collided: false,
                    team_size: 3,
                    pushing_agents: 3,
                };
                messages
                    .push(json!({"topic": ROTATION_TOPIC, "kind": "RotationEvent", "value": r}));
            }
        }
    }
    messages
}

/// Issue #16's fifth point: after a long run the analyst did not stop within launch's 30 s
/// grace. Every report recomputed the entropy table's Monte Carlo estimate (most of an
/// analysis), and on SIGINT the analyst "aborted" the analysis in flight, which a blocking
/// task ignores, computed a second table for the final report, and then waited for the
/// first on exit. Now a report reuses the table while the threshold holds, so once the
/// analyst has reported on the stream, its stop costs no table at all.
#[test]
fn the_analyst_stops_promptly_on_sigint_after_a_long_stream_from_rclpy() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let d = tmp.path();
    let mut analyst = Command::new(exe());
    analyst
        .args(["analyst", "--domain-id", &STOP_DOMAIN.to_string()])
        .args(["--episodes-per-report", "10", "--out-dir"])
        .arg(d.join("analyst"))
        .env("RUST_LOG", "info,rustdds=error,ros2_client=error");
    let mut analyst = Running::spawn("analyst", analyst, d);
    let episodes = 300;
    let messages = long_run(episodes);
    let (states, rotations) = (episodes * 41, episodes * 40);
    let (mut peer, out) = start_peer(
        d,
        "peer",
        json!({"mode": "publish", "domain_id": STOP_DOMAIN, "timeout_s": 400,
               "messages": messages, "wait_reports": 2, "wait_images": true,
               "pace_every": 50, "pace_s": 0.02,
               "expect_readers": {STATE_TOPIC: 1, ROTATION_TOPIC: 1}}),
        None,
    );
    let status = peer.wait(Duration::from_secs(450));
    assert!(
        status.success(),
        "{status}\n{}\n{}",
        peer.logs(),
        analyst.logs()
    );
    assert_eq!(read_json(&out)["acked"], json!(true));
    let stop = Instant::now();
    analyst.signal("INT");
    let status = analyst.wait(WAIT);
    let took = stop.elapsed();
    assert!(status.success(), "{}", analyst.logs());
    println!("the analyst stopped {took:?} after SIGINT");
    let counted = format!(
        "analyst: {rotations} rotation events and {states} states received (0 refused), \
         {episodes} episodes ended"
    );
    assert!(
        analyst.stdout().contains(&counted),
        "{counted}\n{}",
        analyst.logs()
    );
    assert!(
        analyst.stdout().contains("analyst: threshold "),
        "{}",
        analyst.logs()
    );
    // One entropy table takes seconds even optimised (200,000 draws for each of 20 team
    // sizes; ~15 s in a debug build here): a stop that computes one cannot be this quick.
    assert!(
        took < Duration::from_secs(5),
        "the analyst took {took:?} to stop\n{}",
        analyst.logs()
    );
    assert_images_are_the_reports_pictures(&read_json(&out)["images"], &d.join("analyst"));
}

/// A PNG's width and height, from its IHDR chunk.
fn png_size(path: &Path) -> (u64, u64) {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert_eq!(&bytes[1..4], b"PNG", "{}", path.display());
    let be = |at: usize| {
        u64::from(u32::from_be_bytes([
            bytes[at],
            bytes[at + 1],
            bytes[at + 2],
            bytes[at + 3],
        ]))
    };
    (be(16), be(20))
}

/// The last images rclpy got are rgb8 pictures the size of the analysis' own PNGs: the
/// action maps side by side, and the effective-entropy curve.
fn assert_images_are_the_reports_pictures(images: &Value, analysis_dir: &Path) {
    for topic in ["/analyst/action_maps", "/analyst/effective_entropy"] {
        let i = &images[topic];
        assert_eq!(
            (&i["encoding"], &i["is_bigendian"], &i["frame_id"]),
            (&json!("rgb8"), &json!(0), &json!("analyst")),
            "{topic}: {i}"
        );
        assert_eq!(int(i, "step"), 3 * int(i, "width"), "{topic}: {i}");
        assert_eq!(
            int(i, "data_len"),
            int(i, "step") * int(i, "height"),
            "{topic}: {i}"
        );
        assert!(
            int(i, "distinct_colours_sampled") > 3,
            "a picture, not a blank: {i}"
        );
    }
    let mut maps: Vec<PathBuf> = std::fs::read_dir(analysis_dir)
        .expect("the analysis")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with("action_map_") && n.ends_with("u.png"))
        })
        .collect();
    maps.sort();
    assert!(
        !maps.is_empty(),
        "no action maps in {}",
        analysis_dir.display()
    );
    let sizes: Vec<(u64, u64)> = maps.iter().map(|p| png_size(p)).collect();
    let i = &images["/analyst/action_maps"];
    assert_eq!(
        (int(i, "width"), int(i, "height")),
        (
            sizes.iter().map(|s| s.0).sum(),
            sizes.iter().map(|s| s.1).max().unwrap_or(0)
        ),
        "one panel per magnitude, side by side: {sizes:?}"
    );
    let curve = png_size(&analysis_dir.join("effective_entropy.png"));
    let i = &images["/analyst/effective_entropy"];
    assert_eq!((int(i, "width"), int(i, "height")), curve);
}
