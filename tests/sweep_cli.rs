//! `boxpush sweep` and `boxpush sweep merge`: shards merged equal the
//! unsharded sweep byte for byte, a second run trains nothing and a removed
//! cell is trained again to the same numbers, the prediction's source is
//! stated, and bad arguments (a report with a renamed column among them) are
//! refused before anything is written.
//!
//! Every sweep here uses `train_cli::tiny_config` (a 16-unit network,
//! 30-step episodes, 6 episodes per cell), so the module takes seconds.

use std::path::{Path, PathBuf};

use crate::analyze_cli::{analyze, config_with, synthetic_run, write_bag};
use crate::train_cli::tiny_config;
use crate::util::{boxpush, ok, text};

/// Runs `boxpush sweep` on the tiny config over team sizes 1..3 and 2 seeds.
fn sweep(dir: &Path, config: &Path, out: &str, extra: &[&str]) -> std::process::Output {
    sweep_teams(dir, config, out, "1..3", extra)
}

/// Runs `boxpush sweep` on the tiny config over `teams` and 2 seeds.
fn sweep_teams(
    dir: &Path,
    config: &Path,
    out: &str,
    teams: &str,
    extra: &[&str],
) -> std::process::Output {
    let mut args = vec![
        "sweep",
        "--config",
        config.to_str().expect("utf-8"),
        "--teams",
        teams,
        "--seeds",
        "0..1",
        "--eval-runs",
        "2",
        "--jobs",
        "2",
        "--out-dir",
        out,
    ];
    args.extend_from_slice(extra);
    boxpush(dir, &args)
}

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// A predict report folder as `boxpush predict` writes it (the stable keys only).
/// A predict report folder: `boxpush analyze` of a synthetic bag (a real report.json and
/// entropy.csv), its optimum then set to `optimum` with the entropy curve to match, so a
/// sweep over sizes 1..3 has a prediction inside its grid to judge.
fn report(dir: &Path, optimum: usize) -> PathBuf {
    let bag = dir.join("report_bag");
    write_bag(&bag, &synthetic_run());
    let config = config_with(dir, "report.yaml", &[]);
    let report = dir.join("report");
    ok(&analyze(dir, &bag, &config, &report, &[]));
    let path = report.join("report.json");
    let mut json: serde_json::Value =
        serde_json::from_str(&read(&path)).expect("report.json parses");
    json["optimal_team_size"] = serde_json::json!(optimum);
    json["threshold_deg"] = serde_json::json!(10.0);
    std::fs::write(&path, json.to_string()).expect("report.json");
    std::fs::write(
        report.join("entropy.csv"),
        "team_size,total_entropy_bits,effective_entropy_bits,mc_effective_entropy_bits,\
         mc_standard_error_bits\n1,1.58,1.58,1.58,0.001\n2,2.2,2.0,2.0,0.001\n3,2.5,1.9,1.9,0.001\n",
    )
    .expect("entropy.csv");
    report
}

const OUTPUTS: [&str; 4] = ["sweep.csv", "summary.csv", "verdict.json", "verdict.md"];

fn cells(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir.join("cells"))
        .expect("cells")
        .filter_map(Result::ok)
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    names
}

/// A report whose entropy.csv has a renamed column is refused before any training,
/// naming the file and the column.
fn refuses_a_report_with_a_renamed_column(dir: &Path, config: &Path, report: &Path) {
    let renamed = dir.join("renamed_report");
    std::fs::create_dir_all(&renamed).expect("renamed_report");
    std::fs::copy(report.join("report.json"), renamed.join("report.json")).expect("copy");
    let entropy =
        read(&report.join("entropy.csv")).replacen("effective_entropy_bits", "ee_bits", 1);
    std::fs::write(renamed.join("entropy.csv"), entropy).expect("entropy.csv");
    let refused = sweep(
        dir,
        config,
        "refused",
        &["--predict-report", renamed.to_str().expect("utf-8")],
    );
    let stderr = text(&refused.stderr);
    assert_eq!(refused.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("renamed_report/entropy.csv")
            && stderr.contains("missing field `effective_entropy_bits`"),
        "{stderr}"
    );
    assert!(!dir.join("refused").exists());
}

#[test]
fn shards_merged_equal_the_whole_sweep_and_a_rerun_trains_nothing() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let dir = tmp.path();
    let config = tiny_config(dir, 6);
    let report = report(dir, 2);
    let report = report.to_str().expect("utf-8");

    let out = ok(&sweep(dir, &config, "whole", &["--predict-report", report]));
    assert!(out.contains("6 to train (0 already done)"), "{out}");
    assert!(out.contains("verdict: predicted optimum 2"), "{out}");
    let whole = dir.join("whole");
    assert_eq!(cells(&whole).len(), 6);
    let csv = read(&whole.join("sweep.csv"));
    assert_eq!(csv.lines().count(), 7, "{csv}");
    assert!(whole.join("score_vs_team_size.png").exists());
    // The finished cells' checkpoints are gone; their weights stay.
    let run = whole.join("runs/tiny__team3__seed1");
    assert!(run.join("agent_2.safetensors").exists());
    assert!(!run.join("checkpoint.safetensors").exists());
    let verdict: serde_json::Value =
        serde_json::from_str(&read(&whole.join("verdict.json"))).expect("verdict.json");
    assert_eq!(verdict["prediction"]["optimal_team_size"], 2);
    assert_eq!(verdict["prediction"]["measured"], true);
    assert!(verdict["agree"].is_boolean(), "{verdict}");

    refuses_a_report_with_a_renamed_column(dir, &config, Path::new(report));

    // Two shards, each in its own folder, share out the cells.
    let mut shard_cells = Vec::new();
    for i in 0..2 {
        let name = format!("shard{i}");
        let shard = format!("{i}/2");
        let out = ok(&sweep(
            dir,
            &config,
            &name,
            &["--shard", &shard, "--predict-report", report],
        ));
        assert!(out.contains("3 to train"), "{out}");
        assert!(out.contains("3 cell(s) of the grid are not in"), "{out}");
        assert!(!dir.join(&name).join("verdict.json").exists());
        shard_cells.extend(cells(&dir.join(&name)));
    }
    shard_cells.sort();
    assert_eq!(shard_cells, cells(&whole), "the shards split the grid");

    // A merge of one shard is refused: cells are missing.
    let partial = boxpush(
        dir,
        &[
            "sweep",
            "merge",
            "shard0",
            "--out-dir",
            "partial",
            "--predict-report",
            report,
        ],
    );
    assert_eq!(partial.status.code(), Some(1), "{}", text(&partial.stdout));
    assert!(text(&partial.stderr).contains("3 cell(s) are missing"));

    let out = ok(&boxpush(
        dir,
        &[
            "sweep",
            "merge",
            "shard0",
            "shard1",
            "--out-dir",
            "merged",
            "--predict-report",
            report,
        ],
    ));
    assert!(out.contains("merged 6 cell(s) of 6"), "{out}");
    for name in OUTPUTS {
        assert_eq!(
            read(&dir.join("merged").join(name)),
            read(&whole.join(name)),
            "{name}: merged shards differ from the whole sweep"
        );
    }

    // Again: every cell is done, nothing is trained, the outputs are the same.
    let before = std::fs::metadata(whole.join("cells/team001__seed0.json"))
        .and_then(|m| m.modified())
        .expect("mtime");
    let out = ok(&sweep(dir, &config, "whole", &["--predict-report", report]));
    assert!(out.contains("0 to train (6 already done)"), "{out}");
    assert!(out.contains("nothing to train"), "{out}");
    let after = std::fs::metadata(whole.join("cells/team001__seed0.json"))
        .and_then(|m| m.modified())
        .expect("mtime");
    assert_eq!(before, after, "a finished cell was written again");
    assert_eq!(read(&whole.join("sweep.csv")), csv);

    // A lost cell is trained again, alone, to the same numbers.
    std::fs::remove_file(whole.join("cells/team002__seed1.json")).expect("remove");
    let out = ok(&sweep(dir, &config, "whole", &["--predict-report", report]));
    assert!(out.contains("1 to train (5 already done)"), "{out}");
    assert!(out.contains("team   2 seed   1"), "{out}");
    assert_eq!(read(&whole.join("sweep.csv")), csv);
}

#[test]
fn without_a_report_the_paper_threshold_is_used_and_said_so() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let dir = tmp.path();
    let config = tiny_config(dir, 4);
    let out = ok(&boxpush(
        dir,
        &[
            "sweep",
            "--config",
            config.to_str().expect("utf-8"),
            "--teams",
            "4..6",
            "--seeds",
            "0",
            "--eval-runs",
            "1",
            "--out-dir",
            "s",
        ],
    ));
    assert!(out.contains("NOT measured"), "{out}");
    let verdict: serde_json::Value =
        serde_json::from_str(&read(&dir.join("s/verdict.json"))).expect("verdict.json");
    assert_eq!(verdict["prediction"]["measured"], false);
    // strong.yaml: 5 deg units, paper threshold 15 deg: effective entropy peaks at 5.
    assert_eq!(verdict["prediction"]["optimal_team_size"], 5);
    assert_eq!(verdict["prediction"]["threshold_deg"], 15.0);
    assert!(read(&dir.join("s/verdict.md")).contains("NOT measured"));
}

#[test]
fn bad_arguments_are_refused_naming_the_argument() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let dir = tmp.path();
    let config = tiny_config(dir, 4);
    let config = config.to_str().expect("utf-8");
    std::fs::write(dir.join("ref_bad.csv"), "agents,published\n1,0.3\n2,1.7\n").expect("csv");
    std::fs::write(dir.join("ref_short.csv"), "agents,a,b\n1,0.3\n").expect("csv");
    let cases: [(&[&str], &str); 14] = [
        (&["--teams", "0..3"], "--teams"),
        (&["--teams", "5..2"], "--teams"),
        (&["--teams", "two"], "--teams"),
        (&["--teams", "2,2"], "--teams"),
        (&["--seeds", "3..1"], "--seeds"),
        (&["--shard", "2/2"], "--shard"),
        (&["--shard", "0/0"], "--shard"),
        (&["--shard", "1"], "--shard"),
        (&["--jobs", "0"], "--jobs"),
        (&["--eval-runs", "0"], "--eval-runs"),
        (&["--predict-report", "no/such/report"], "--predict-report"),
        (&["--reference", "no/such.csv"], "--reference no/such.csv"),
        (&["--reference", "ref_bad.csv"], "line 3: score `1.7`"),
        (&["--reference", "ref_short.csv"], "line 2: 2 fields"),
    ];
    for (extra, named) in cases {
        let mut args = vec!["sweep", "--config", config, "--out-dir", "out"];
        args.extend_from_slice(extra);
        let output = boxpush(dir, &args);
        let stderr = text(&output.stderr);
        assert_eq!(output.status.code(), Some(2), "{extra:?}: {stderr}");
        assert!(stderr.contains(named), "{extra:?} not named: {stderr}");
        assert!(!dir.join("out").exists(), "{extra:?} wrote output");
    }

    // A folder that holds a sweep with other settings is refused, and kept.
    let config = Path::new(config);
    // A good reference is drawn (and changes nothing else).
    std::fs::write(
        dir.join("ref.csv"),
        "# published\nagents,series_a,series_b\n1,0.25,0.5\n",
    )
    .expect("csv");
    ok(&sweep_teams(
        dir,
        config,
        "out",
        "1",
        &["--reference", "ref.csv"],
    ));
    assert!(dir.join("out/score_vs_team_size.png").exists());
    let listing = cells(&dir.join("out"));
    let other = sweep_teams(dir, config, "out", "1", &["--eval-seed", "3"]);
    assert_eq!(other.status.code(), Some(2));
    assert!(text(&other.stderr).contains("--eval-seed differs"));
    assert_eq!(cells(&dir.join("out")), listing);
    // Shards of different sweeps are not merged.
    ok(&sweep_teams(dir, config, "two", "2", &[]));
    let merged = boxpush(dir, &["sweep", "merge", "out", "two", "--out-dir", "m"]);
    assert_eq!(merged.status.code(), Some(2));
    assert!(text(&merged.stderr).contains("--teams differs"));
    assert!(!dir.join("m").exists());
}

/// One list syntax with one meaning: `train` and `sweep` read a bare `N` as that one seed
/// and `A..B` as A to B with both ends included.
#[test]
fn train_and_sweep_read_a_seed_list_the_same_way() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let dir = tmp.path();
    let config = tiny_config(dir, 2);
    let trained_seeds = |out: &str| -> Vec<String> {
        let mut seeds: Vec<String> = std::fs::read_dir(dir.join(out))
            .expect("train's folder")
            .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
            .collect();
        seeds.sort();
        seeds
    };
    let swept_seeds = |out: &str| -> serde_json::Value {
        let manifest: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(dir.join(out).join("sweep.json")).expect("sweep.json"),
        )
        .expect("sweep.json parses");
        manifest["seeds"].clone()
    };
    for (list, seeds) in [
        ("1..2", vec![1, 2]),
        ("3", vec![3]),
        ("0..=1,4", vec![0, 1, 4]),
    ] {
        let (train_out, sweep_out) = (format!("train_{list}"), format!("sweep_{list}"));
        let config = config.to_str().expect("utf-8");
        ok(&boxpush(
            dir,
            &[
                "train",
                "--config",
                config,
                "--team",
                "1",
                "--seeds",
                list,
                "--eval-runs",
                "1",
                "--out-dir",
                &train_out,
            ],
        ));
        let want: Vec<String> = seeds
            .iter()
            .map(|s| format!("tiny__team1__seed{s}"))
            .collect();
        assert_eq!(trained_seeds(&train_out), want, "train --seeds {list}");
        ok(&boxpush(
            dir,
            &[
                "sweep",
                "--config",
                config,
                "--teams",
                "1",
                "--seeds",
                list,
                "--episodes",
                "2",
                "--eval-runs",
                "1",
                "--out-dir",
                &sweep_out,
            ],
        ));
        assert_eq!(
            swept_seeds(&sweep_out),
            serde_json::json!(seeds),
            "sweep --seeds {list}"
        );
    }
}
