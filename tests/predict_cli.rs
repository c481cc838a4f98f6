//! `boxpush predict` end to end on a tiny task: train two seeds, keep them by
//! `trainer.success_score`, run each through the ROS 2 node set while recording, analyse
//! the bags together; `--paper-scale`, SIGTERM passed on to the running phase, and a
//! world that never comes up tried again. ROS domains 78 and 99.

use std::path::Path;

use crate::node_procs::{exe, node_pid, signal_pid, Running, WAIT};
use crate::util::{boxpush, strong_config_edited, text};

/// strong.yaml shrunk to seconds: a team of 3, 10 training episodes, every episode
/// counted over the whole field, and `success_score` as given.
fn tiny(dir: &Path, success_score: &str) -> std::path::PathBuf {
    let score = format!("success_score: {success_score} ");
    strong_config_edited(
        dir,
        "tiny.yaml",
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
            // Two runs (one per seed): 2.0 a run is the smallest limit at which two runs
            // can name a threshold (`min_runs_for_threshold`).
            ("min_count_per_run: 0.25 ", "min_count_per_run: 2.0 "),
            ("team_size: 10 ", "team_size: 3 "),
            ("episodes: 500 ", "episodes: 10 "),
            ("success_score: 0.8 ", &score),
            ("monte_carlo_samples: 200000", "monte_carlo_samples: 20000"),
        ],
    )
}

/// `boxpush predict` on `cfg` with `seeds` seeds and `episodes` episodes each, into `out`.
fn predict(d: &Path, cfg: &Path, seeds: u32, episodes: u32, out: &Path) -> std::process::Output {
    let (seeds, episodes) = (format!("0..{}", seeds - 1), episodes.to_string());
    boxpush(
        d,
        &[
            "predict",
            "--config",
            cfg.to_str().expect("utf-8"),
            "--seeds",
            &seeds,
            "--episodes",
            &episodes,
            "--domain-id",
            "78",
            "--out",
            out.to_str().expect("utf-8"),
        ],
    )
}

#[test]
fn predict_trains_runs_the_node_set_and_reports_from_the_recorded_data() {
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path();
    let cfg = tiny(d, "0.0");
    let out = d.join("predict");
    let output = predict(d, &cfg, 2, 3, &out);
    assert!(output.status.success(), "{}", text(&output.stderr));
    for seed in 0..2 {
        assert!(out
            .join(format!("runs/seed{seed}/bag/metadata.yaml"))
            .exists());
        assert!(out
            .join(format!("train/tiny__team3__seed{seed}/greedy_score.json"))
            .exists());
    }
    let report: serde_json::Value = serde_json::from_slice(
        &std::fs::read(out.join("report/report.json")).expect("report.json"),
    )
    .expect("json");
    // Two seeds, three greedy episodes each, analysed together: a greedy team repeats
    // its run exactly, over DDS too, so each seed's three episodes are one run.
    assert_eq!(
        report["entropy_report"]["episodes_analysed"],
        serde_json::json!(2)
    );
    assert_eq!(report["counts"]["repeats_folded"], serde_json::json!(4));
    assert_eq!(report["counts"]["sources"], serde_json::json!(2));
    let optimum = report["optimal_team_size"].as_u64().expect("optimum");
    let md = std::fs::read_to_string(out.join("report/report.md")).expect("report.md");
    assert!(
        md.contains(&format!("**Predicted optimal team size: {optimum}**")),
        "{md}"
    );
    assert!(md.contains("seeds 0, 1 met"), "{md}");
    assert!(
        md.contains("![effective entropy](effective_entropy.png)"),
        "{md}"
    );
    assert!(md.contains("![1 units](action_map_01u.png)"), "{md}");
    for file in [
        "bootstrap.json",
        "effective_entropy.png",
        "action_map_01u.png",
    ] {
        assert!(out.join("report").join(file).exists(), "no {file}");
    }
    let summary: serde_json::Value = serde_json::from_slice(
        &std::fs::read(out.join("report/predict.json")).expect("predict.json"),
    )
    .expect("json");
    assert_eq!(summary["optimal_team_size"], serde_json::json!(optimum));
    assert_eq!(summary["kept_seeds"].as_array().map(Vec::len), Some(2));
    assert_eq!(summary["runs_counted"], serde_json::json!(2), "{summary}");
    assert_eq!(summary["repeats_folded"], serde_json::json!(4), "{summary}");
    let stderr = text(&output.stderr);
    for phase in ["[1/4]", "[2/4]", "[3/4]", "[4/4]", "seed 1 (2/2)"] {
        assert!(stderr.contains(phase), "no {phase} in {stderr}");
    }
    assert!(text(&output.stdout).contains(&format!("predict: optimal team size {optimum}")));
}

#[test]
fn predict_stops_when_no_seed_trained_well_enough() {
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path();
    // 10 episodes never give a 100 % greedy score.
    let cfg = tiny(d, "1.0");
    let out = d.join("predict");
    let output = predict(d, &cfg, 1, 2, &out);
    assert_eq!(output.status.code(), Some(1), "{}", text(&output.stderr));
    assert!(
        text(&output.stderr).contains("no seed reached trainer.success_score"),
        "{}",
        text(&output.stderr)
    );
    assert!(!out.join("runs").exists(), "nothing was run");
}

/// Processes whose command line mentions `needle`.
fn processes_mentioning(needle: &str) -> Vec<String> {
    let mut found = Vec::new();
    for entry in std::fs::read_dir("/proc").expect("/proc").flatten() {
        let Ok(cmdline) = std::fs::read(entry.path().join("cmdline")) else {
            continue;
        };
        let cmdline = String::from_utf8_lossy(&cmdline).replace('\0', " ");
        if cmdline.contains(needle) {
            found.push(cmdline);
        }
    }
    found
}

#[test]
fn paper_scale_trains_100_seeds_and_sigterm_stops_the_phase_it_is_in() {
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path();
    let cfg = tiny(d, "0.0");
    let out = d.join("paper");
    let out_text = out.to_str().expect("utf-8");

    let refused = boxpush(
        d,
        &[
            "predict",
            "--paper-scale",
            "--seeds",
            "3",
            "--out",
            out_text,
        ],
    );
    assert_eq!(refused.status.code(), Some(2), "{}", text(&refused.stderr));

    let mut command = std::process::Command::new(exe());
    command.current_dir(d).args([
        "predict",
        "--config",
        cfg.to_str().expect("utf-8"),
        "--paper-scale",
        "--domain-id",
        "78",
        "--out",
        out_text,
    ]);
    let mut predict = Running::spawn("predict", command, d);
    let start = std::time::Instant::now();
    while !predict.stdout().contains("training 100 seed(s)") {
        assert!(
            start.elapsed() < WAIT && predict.child.try_wait().expect("try_wait").is_none(),
            "{}",
            predict.logs()
        );
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    assert!(
        predict.stderr().contains("on seeds 0..99"),
        "{}",
        predict.logs()
    );
    predict.signal("TERM");
    let status = predict.wait(WAIT);
    assert_eq!(status.code(), Some(1), "{}", predict.logs());
    let stderr = predict.stderr();
    assert!(
        stderr.contains("SIGTERM: stopped during boxpush train") && stderr.contains("--resume"),
        "{stderr}"
    );
    // The training child was stopped too, not left running.
    let left = processes_mentioning(out_text);
    assert!(left.is_empty(), "still running: {left:?}");
    assert!(!out.join("runs").exists(), "no node-set run was started");
}

#[test]
fn a_seed_whose_world_never_comes_up_is_launched_again() {
    // The first world is stopped (SIGSTOP) before it creates its topics, as one stuck in
    // RustDDS's start-up deadlock would be; launch kills it and exits 3, and predict
    // launches that seed again. A try in which the world printed its up line first (it
    // lost the race) is let go and made again.
    for _try in 0..3 {
        let dir = tempfile::tempdir().expect("tempdir");
        let d = dir.path();
        let cfg = tiny(d, "0.0");
        let out = d.join("predict");
        let mut command = std::process::Command::new(exe());
        command
            .args(["predict", "--config"])
            .arg(&cfg)
            .args(["--seeds", "0", "--episodes", "1", "--bootstrap", "0"])
            .args(["--domain-id", "99", "--world-up-timeout-s", "3", "--out"])
            .arg(&out)
            .current_dir(d);
        let mut run = Running::spawn("predict", command, d);
        let start = std::time::Instant::now();
        let world = loop {
            if let Some(pid) = node_pid(&["world"], 99) {
                break pid;
            }
            assert!(start.elapsed() < WAIT * 2, "no world\n{}", run.logs());
            std::thread::sleep(std::time::Duration::from_millis(2));
        };
        assert!(signal_pid(world, "STOP"));
        let world_log = out.join("runs/seed0/logs/world.log");
        let raced = std::fs::read_to_string(&world_log)
            .unwrap_or_default()
            .contains("box_world is up");
        if raced {
            assert!(signal_pid(world, "CONT"));
        }
        let status = run.wait(WAIT * 2);
        assert!(status.success(), "{}", run.logs());
        if raced {
            continue;
        }
        let stderr = run.stderr();
        assert!(
            stderr.contains("seed 0: nothing ran (the world never came up")
                && stderr.contains("(2/3)"),
            "{stderr}"
        );
        assert!(stderr.contains("seed 0 (1/1): 1 episodes"), "{stderr}");
        assert!(out.join("runs/seed0/bag/metadata.yaml").exists());
        assert!(out.join("report/report.json").exists());
        return;
    }
    panic!("the world printed its up line before it could be stopped, three times");
}
