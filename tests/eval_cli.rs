//! `boxpush eval` and `boxpush baseline`: scores, the step log, the agent
//! files as Python reads them, and refusals of bad weight files.

use std::path::{Path, PathBuf};

use crate::train_cli::{run_dir, tiny_config, train};
use crate::util::{boxpush, config, text};

/// A trained tiny run in `dir`, seed 0; returns its folder.
fn trained(dir: &Path) -> PathBuf {
    let config = tiny_config(dir, 4);
    let output = train(dir, &config, &["--seeds", "0"]);
    assert!(output.status.success(), "stderr: {}", text(&output.stderr));
    run_dir(dir, 0)
}

/// The percentage in a "...: 12.0 % (..." score line.
fn score_percent(stdout: &str, label: &str) -> f64 {
    let line = stdout
        .lines()
        .find(|l| l.starts_with(label))
        .unwrap_or_else(|| panic!("no `{label}` line in: {stdout}"));
    line[label.len()..]
        .split_whitespace()
        .next()
        .and_then(|p| p.parse().ok())
        .unwrap_or_else(|| panic!("unreadable score: {line}"))
}

#[test]
fn eval_reports_a_score_with_its_interval_and_writes_the_step_log() {
    let dir = tempfile::tempdir().expect("tempdir");
    let run = trained(dir.path());
    let log = dir.path().join("steps.csv");
    let output = boxpush(
        dir.path(),
        &[
            "eval",
            "--weights",
            run.to_str().expect("utf-8"),
            "--runs",
            "3",
            "--step-log",
            log.to_str().expect("utf-8"),
        ],
    );
    let stdout = text(&output.stdout);
    assert!(output.status.success(), "stderr: {}", text(&output.stderr));
    let score = score_percent(&stdout, "performance score: ");
    assert!(score == 0.0 || score == 100.0 || (0.0..=100.0).contains(&score));
    assert!(
        stdout.contains("of 3 runs reached the goal; Wilson 95 % interval"),
        "{stdout}"
    );
    let csv = std::fs::read_to_string(&log).expect("step log");
    let mut lines = csv.lines();
    assert_eq!(
        lines.next(),
        Some("run,step,box_x_m,box_y_m,heading_deg,rotation_deg,collided")
    );
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|f| f.parse().expect("number")).collect())
        .collect();
    assert_eq!(
        rows[0][..5],
        [0.0, 0.0, 4.0, 5.0, 0.0],
        "first row starts at the start pose"
    );
    let runs: std::collections::BTreeSet<u64> = rows.iter().map(|r| r[0] as u64).collect();
    assert_eq!(runs.into_iter().collect::<Vec<_>>(), vec![0, 1, 2]);
    for r in &rows {
        assert_eq!(r.len(), 7);
        assert!(r[1] < 30.0, "step {} beyond max_steps", r[1]);
        assert_eq!(r[5] % 5.0, 0.0, "rotation {} not a multiple of 5 deg", r[5]);
        assert!(r[6] == 0.0 || r[6] == 1.0);
    }
}

/// The Python the interop checks run (the project venv, as in msgs/tests).
fn python() -> PathBuf {
    let python = std::env::var_os("BOXPUSH_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| crate::util::root().join(".venv/bin/python"));
    assert!(
        python.exists(),
        "no Python at {}: run scripts/test (it installs the project venv with safetensors \
         and numpy), or point BOXPUSH_PYTHON at one",
        python.display()
    );
    python
}

#[test]
fn python_safetensors_reads_the_agents_as_pytorch_linear_layers() {
    // Python loads every agent file, checks the nn.Linear names and
    // [out, in] shapes, runs each network on the start state in numpy and
    // sums the rotations of the agents' greedy regions: that must be the
    // first rotation the Rust team made in `boxpush eval`.
    let dir = tempfile::tempdir().expect("tempdir");
    let run = trained(dir.path());
    let log = dir.path().join("steps.csv");
    let output = boxpush(
        dir.path(),
        &[
            "eval",
            "--weights",
            run.to_str().expect("utf-8"),
            "--runs",
            "1",
            "--step-log",
            log.to_str().expect("utf-8"),
        ],
    );
    assert!(output.status.success(), "stderr: {}", text(&output.stderr));
    let csv = std::fs::read_to_string(&log).expect("step log");
    let first_rotation: f64 = csv
        .lines()
        .nth(1)
        .expect("a step")
        .split(',')
        .nth(5)
        .and_then(|f| f.parse().ok())
        .expect("rotation");
    let script = r#"
import sys
import numpy as np
from safetensors.numpy import load_file
run = sys.argv[1]
phi = [1, -1, 1, -1, 0, 0]  # R1..R6, the paper's rotation per region
state = np.array([0.0] * 8 + [-1.0], dtype=np.float32)  # the start: nothing sensed, heading 0
total = 0
for i in range(3):
    t = load_file(f"{run}/agent_{i}.safetensors")
    expect = {"hidden0.weight": (16, 9), "hidden0.bias": (16,),
              "advantage.weight": (6, 16), "advantage.bias": (6,),
              "value.weight": (1, 16), "value.bias": (1,)}
    got = {k: v.shape for k, v in t.items()}
    assert got == expect, got
    assert all(v.dtype == np.float32 for v in t.values())
    h = np.maximum(t["hidden0.weight"] @ state + t["hidden0.bias"], 0)
    a = t["advantage.weight"] @ h + t["advantage.bias"]
    q = t["value.weight"] @ h + t["value.bias"] + a - a.mean()
    total += phi[int(np.argmax(q))]
print(total * 5.0)
"#;
    let out = std::process::Command::new(python())
        .args(["-c", script, run.to_str().expect("utf-8")])
        .output()
        .expect("python runs");
    assert!(out.status.success(), "python: {}", text(&out.stderr));
    let python_rotation: f64 = text(&out.stdout).trim().parse().expect("a number");
    assert_eq!(python_rotation, first_rotation);
}

fn copy_run(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).expect("mkdir");
    for entry in std::fs::read_dir(from).expect("run dir") {
        let entry = entry.expect("entry");
        std::fs::copy(entry.path(), to.join(entry.file_name())).expect("copy");
    }
}

#[test]
fn bad_weight_files_are_refused_naming_the_file() {
    let dir = tempfile::tempdir().expect("tempdir");
    let run = trained(dir.path());
    // A second team with another network, for a wrong-shape file.
    let other_dir = tempfile::tempdir().expect("tempdir");
    let other_config = tiny_config(other_dir.path(), 4);
    let yaml = std::fs::read_to_string(&other_config).expect("tiny");
    std::fs::write(
        &other_config,
        yaml.replace("hidden_sizes: [16]", "hidden_sizes: [8]"),
    )
    .expect("write");
    assert!(train(other_dir.path(), &other_config, &["--seeds", "0"])
        .status
        .success());
    let other_run = run_dir(other_dir.path(), 0);

    type Prepare = Box<dyn Fn(&Path)>;
    let cases: Vec<(&str, Prepare, Vec<&str>)> = vec![
        (
            "missing member",
            Box::new(|d| std::fs::remove_file(d.join("agent_2.safetensors")).expect("rm")),
            vec![
                "agent_2.safetensors is missing",
                "config.yaml says the team has 3 agents",
            ],
        ),
        (
            "extra member",
            Box::new(|d| {
                std::fs::copy(d.join("agent_0.safetensors"), d.join("agent_3.safetensors"))
                    .expect("cp");
            }),
            vec!["agent_3.safetensors", "is not a member of the team"],
        ),
        (
            "truncated",
            Box::new(|d| {
                let path = d.join("agent_1.safetensors");
                let bytes = std::fs::read(&path).expect("read");
                std::fs::write(&path, &bytes[..bytes.len() - 7]).expect("truncate");
            }),
            vec!["agent_1.safetensors is not a readable safetensors file"],
        ),
        (
            "wrong shape",
            Box::new(move |d| {
                std::fs::copy(
                    other_run.join("agent_0.safetensors"),
                    d.join("agent_0.safetensors"),
                )
                .expect("cp");
            }),
            vec![
                "agent_0.safetensors",
                "tensor `hidden0.weight` has shape [8, 9]",
                "needs [16, 9]",
            ],
        ),
        (
            "config of another network",
            Box::new(|d| {
                let path = d.join("config.yaml");
                let yaml = std::fs::read_to_string(&path).expect("config");
                assert!(yaml.contains("- 16"), "{yaml}");
                std::fs::write(&path, yaml.replacen("- 16", "- 32", 1)).expect("write");
            }),
            vec![
                "agent_0.safetensors",
                "config.yaml",
                "hidden_sizes [32]",
                "needs [32, 9]",
            ],
        ),
        (
            "no config",
            Box::new(|d| std::fs::remove_file(d.join("config.yaml")).expect("rm")),
            vec!["config.yaml is missing", "boxpush train` run folder"],
        ),
    ];
    for (name, prepare, words) in cases {
        let case = dir.path().join(name.replace(' ', "_"));
        copy_run(&run, &case);
        prepare(&case);
        let output = boxpush(
            dir.path(),
            &[
                "eval",
                "--weights",
                case.to_str().expect("utf-8"),
                "--runs",
                "2",
            ],
        );
        let stderr = text(&output.stderr);
        assert_eq!(output.status.code(), Some(2), "{name}: {stderr}");
        for w in words {
            assert!(stderr.contains(w), "{name}: `{w}` not in: {stderr}");
        }
        assert!(!stderr.contains("panicked"), "{name}: {stderr}");
        assert!(output.stdout.is_empty(), "{name}: {}", text(&output.stdout));
    }
}

#[test]
fn a_random_team_of_the_default_task_reaches_the_goal_in_at_most_a_fifth_of_runs() {
    // The calibration's second half (docs/calibration.md): the strong task,
    // a 10-agent team pushing from random regions at every step.
    let dir = tempfile::tempdir().expect("tempdir");
    let strong = config("reconstruction.yaml");
    let output = boxpush(
        dir.path(),
        &[
            "baseline",
            "--config",
            strong.to_str().expect("utf-8"),
            "--runs",
            "100",
        ],
    );
    let stdout = text(&output.stdout);
    assert!(output.status.success(), "stderr: {}", text(&output.stderr));
    assert!(stdout.contains("random team of 10"), "{stdout}");
    let score = score_percent(&stdout, "random-team score: ");
    assert!(score <= 20.0, "{stdout}");
}
