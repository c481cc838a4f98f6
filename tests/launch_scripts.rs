//! `launch_scripts/`: the node set's launch as a ROS 2 Python launch file
//! (`boxpush.launch.py`: compiled, its description built against stand-ins for the `launch`
//! package by `tests/launch_file_check.py`, and the commands it would start run as a team).
//!
//! ROS domain 74.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use serde_json::{json, Value};

use crate::node_procs::{exe, greedy_weights, python, read_step_log, Running};
use crate::util::{root, text};

const TEAM: u32 = 3;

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
