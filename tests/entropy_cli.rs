//! `boxpush entropy`: the printed table, the files, and argument errors.

use crate::util::{boxpush, config, text};

fn optimal_size(stdout: &str) -> usize {
    let line = stdout
        .lines()
        .find(|line| line.starts_with("optimal team size: "))
        .unwrap_or_else(|| panic!("no optimum in: {stdout}"));
    line["optimal team size: ".len()..]
        .split_whitespace()
        .next()
        .and_then(|size| size.parse().ok())
        .unwrap_or_else(|| panic!("unreadable optimum: {line}"))
}

#[test]
fn strong_default_config_reproduces_the_paper_optimum_of_five() {
    let dir = tempfile::tempdir().expect("tempdir");
    let strong = config("strong.yaml");
    let output = boxpush(
        dir.path(),
        &[
            "entropy",
            "--config",
            strong.to_str().expect("utf-8"),
            "--samples",
            "20000",
        ],
    );
    let stdout = text(&output.stdout);
    assert!(output.status.success(), "stderr: {}", text(&output.stderr));
    assert_eq!(optimal_size(&stdout), 5, "{stdout}");
    assert!(stdout.contains("threshold 15 deg"), "{stdout}");

    // Default output folder: runs/entropy/<config stem>, relative to cwd.
    let out = dir.path().join("runs/entropy/strong");
    let csv = std::fs::read_to_string(out.join("entropy.csv")).expect("entropy.csv");
    assert_eq!(csv.lines().count(), 21, "header + 20 team sizes");
    for figure in [
        "fig3a_rotation_distribution.png",
        "fig3b_total_entropy.png",
        "fig7_effective_entropy.png",
    ] {
        let bytes = std::fs::read(out.join(figure)).expect(figure);
        assert!(
            bytes.starts_with(b"\x89PNG\r\n\x1a\n"),
            "{figure} is not a PNG"
        );
    }
    let saved = std::fs::read_to_string(out.join("config.yaml")).expect("config.yaml");
    assert!(saved.contains("unit_rotation_deg: 5.0"), "{saved}");
    let leftovers: Vec<_> = std::fs::read_dir(&out)
        .expect("out dir")
        .filter_map(Result::ok)
        .filter(|entry| entry.file_name().to_string_lossy().contains("tmp"))
        .collect();
    assert!(leftovers.is_empty(), "temporary files left: {leftovers:?}");
}

#[test]
fn weak_agents_peak_at_eight_with_nine_close() {
    let dir = tempfile::tempdir().expect("tempdir");
    let output = boxpush(
        dir.path(),
        &[
            "entropy",
            "--unit-deg",
            "2.5",
            "--threshold-deg",
            "10",
            "--samples",
            "1000",
            "--out-dir",
            "out",
        ],
    );
    let stdout = text(&output.stdout);
    assert!(output.status.success(), "stderr: {}", text(&output.stderr));
    assert_eq!(optimal_size(&stdout), 8, "{stdout}");
    assert!(stdout.contains("runner-up 9 is 0.001"), "{stdout}");
}

#[test]
fn weak_config_uses_its_own_unit_and_threshold() {
    let dir = tempfile::tempdir().expect("tempdir");
    let weak = config("weak.yaml");
    let output = boxpush(
        dir.path(),
        &[
            "entropy",
            "--config",
            weak.to_str().expect("utf-8"),
            "--samples",
            "1000",
        ],
    );
    let stdout = text(&output.stdout);
    assert!(output.status.success(), "stderr: {}", text(&output.stderr));
    assert!(
        stdout.contains("unit rotation 2.5 deg, threshold 10 deg"),
        "{stdout}"
    );
    assert_eq!(optimal_size(&stdout), 8, "{stdout}");
    assert!(dir.path().join("runs/entropy/weak/entropy.csv").exists());
}

#[test]
fn monte_carlo_is_reproducible_from_its_seed() {
    let dir = tempfile::tempdir().expect("tempdir");
    let run = |seed: &str, out: &str| {
        let output = boxpush(
            dir.path(),
            &[
                "entropy",
                "--samples",
                "5000",
                "--seed",
                seed,
                "--max-team",
                "8",
                "--out-dir",
                out,
            ],
        );
        assert!(output.status.success(), "stderr: {}", text(&output.stderr));
        std::fs::read_to_string(dir.path().join(out).join("entropy.csv")).expect("csv")
    };
    let first = run("3", "a");
    assert_eq!(first, run("3", "b"), "same seed, different numbers");
    assert_ne!(
        first,
        run("4", "c"),
        "different seeds, same Monte Carlo numbers"
    );
}

fn assert_bad_arguments(args: &[&str], reason: &str) {
    let dir = tempfile::tempdir().expect("tempdir");
    let mut all = vec!["entropy", "--out-dir", "out"];
    all.extend_from_slice(args);
    let output = boxpush(dir.path(), &all);
    let stderr = text(&output.stderr);
    assert_eq!(output.status.code(), Some(2), "stderr: {stderr}");
    assert!(stderr.contains(reason), "no `{reason}` in: {stderr}");
    assert!(
        !dir.path().join("out").exists(),
        "output written for bad arguments"
    );
}

#[test]
fn threshold_must_be_a_multiple_of_the_unit() {
    assert_bad_arguments(
        &["--threshold-deg", "12"],
        "threshold 12 deg is not a multiple of the unit rotation 5 deg",
    );
}

#[test]
fn team_size_must_be_at_least_one() {
    assert_bad_arguments(&["--max-team", "0"], "team size must be at least 1, got 0");
}

#[test]
fn unit_must_be_positive() {
    assert_bad_arguments(
        &["--unit-deg=-5"],
        "unit rotation must be a finite number of degrees greater than 0, got -5 deg",
    );
}

#[test]
fn garbage_numbers_are_refused_by_the_parser() {
    assert_bad_arguments(&["--threshold-deg", "fifteen"], "invalid value 'fifteen'");
}
