//! `boxpush train`: the files of a run, reproducibility across --jobs,
//! checkpoints that survive SIGKILL, and refusals of bad input.
//!
//! Every run here uses `tiny_config`: a small network, short episodes, few
//! episodes, so the whole module takes seconds in a debug build.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use crate::util::{boxpush, config, ok, text};

/// config/reconstruction.yaml with a tiny network and short, few episodes:
/// `episodes` per seed, a checkpoint every 4, 2 worlds side by side.
pub fn tiny_config(dir: &Path, episodes: u32) -> PathBuf {
    let original =
        std::fs::read_to_string(config("reconstruction.yaml")).expect("reconstruction.yaml");
    let mut text = original.clone();
    for (from, to) in [
        ("hidden_sizes: [64, 64]", "hidden_sizes: [16]"),
        ("max_steps: 150 ", "max_steps: 30 "),
        ("epsilon_decay_episodes: 300", "epsilon_decay_episodes: 10"),
        ("replay_capacity: 50000", "replay_capacity: 2000"),
        ("batch_size: 32 ", "batch_size: 8 "),
        ("learning_starts: 500 ", "learning_starts: 32 "),
        ("target_update_steps: 250", "target_update_steps: 50"),
        ("episodes: 500 ", &format!("episodes: {episodes} ")),
        (
            "checkpoint_every_episodes: 50",
            "checkpoint_every_episodes: 4",
        ),
        ("envs_per_seed: 8 ", "envs_per_seed: 2 "),
    ] {
        assert!(
            text.contains(from),
            "`{from}` is not in reconstruction.yaml"
        );
        text = text.replacen(from, to, 1);
    }
    let path = dir.join("tiny.yaml");
    std::fs::write(&path, text).expect("write tiny.yaml");
    path
}

/// Runs `boxpush train` in `dir` with the tiny config and `extra` args.
pub fn train(dir: &Path, config: &Path, extra: &[&str]) -> std::process::Output {
    boxpush_with_env(dir, config, extra, &[])
}

/// The folder of seed `seed`'s run under `dir/runs/train`.
pub fn run_dir(dir: &Path, seed: u64) -> PathBuf {
    dir.join(format!("runs/train/tiny__team3__seed{seed}"))
}

fn read(path: &Path) -> Vec<u8> {
    std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn hidden_files(dir: &Path) -> Vec<String> {
    std::fs::read_dir(dir)
        .expect("run dir")
        .filter_map(Result::ok)
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|name| name.starts_with('.'))
        .collect()
}

#[test]
fn a_run_writes_weights_config_episodes_curve_and_checkpoint_per_seed() {
    let dir = tempfile::tempdir().expect("tempdir");
    let config = tiny_config(dir.path(), 6);
    let stdout = ok(&train(dir.path(), &config, &["--seeds", "0..1"]));
    for seed in [0, 1] {
        let run = run_dir(dir.path(), seed);
        for agent in 0..3 {
            assert!(run.join(format!("agent_{agent}.safetensors")).exists());
        }
        assert!(!run.join("agent_3.safetensors").exists());
        assert!(run.join("checkpoint.safetensors").exists());
        let csv = String::from_utf8(read(&run.join("episodes.csv"))).expect("utf-8");
        let mut lines = csv.lines();
        assert_eq!(lines.next(), Some("episode,return,length,success,epsilon"));
        let rows: Vec<&str> = lines.collect();
        assert_eq!(rows.len(), 6, "{csv}");
        for (i, row) in rows.iter().enumerate() {
            let fields: Vec<&str> = row.split(',').collect();
            assert_eq!(fields.len(), 5, "{row}");
            assert_eq!(fields[0], i.to_string());
            let length: u32 = fields[2].parse().expect("length");
            assert!((1..=30).contains(&length), "{row}");
            assert!(fields[3] == "0" || fields[3] == "1", "{row}");
        }
        // Epsilon decays over 10 episodes from 1.0.
        assert!(rows[0].ends_with(",1"), "{}", rows[0]);
        let png = read(&run.join("learning_curve.png"));
        assert!(png.starts_with(b"\x89PNG\r\n\x1a\n"));
        let saved = String::from_utf8(read(&run.join("config.yaml"))).expect("utf-8");
        assert!(saved.contains(&format!("# boxpush train: seed {seed}, team of 3")));
        assert!(saved.contains("team_size: 3"), "{saved}");
        assert!(saved.contains("episodes: 6"), "{saved}");
        // The greedy score, for workflows that pick seeds by it.
        let score: serde_json::Value =
            serde_json::from_slice(&read(&run.join("greedy_score.json"))).expect("json");
        assert_eq!(score["seed"], serde_json::json!(seed));
        assert_eq!(score["runs"], serde_json::json!(2));
        let (runs, successes) = (2.0, score["successes"].as_f64().expect("successes"));
        assert_eq!(score["score"].as_f64(), Some(successes / runs));
        assert_eq!(score["success_score"].as_f64(), Some(0.8));
        assert_eq!(score["trained"].as_bool(), Some(successes / runs >= 0.8));
        assert!(hidden_files(&run).is_empty(), "temporaries left");
        assert!(
            stdout.contains(&format!("seed {seed}: 6 episodes in ")),
            "{stdout}"
        );
    }
    assert!(
        stdout.contains("training seconds per seed: median"),
        "{stdout}"
    );
    assert!(stdout.contains("greedy score"), "{stdout}");
}

#[test]
fn seeds_give_the_same_bits_whatever_the_jobs_and_differ_from_each_other() {
    let one = tempfile::tempdir().expect("tempdir");
    let two = tempfile::tempdir().expect("tempdir");
    let config = tiny_config(one.path(), 6);
    ok(&train(
        one.path(),
        &config,
        &["--seeds", "0..2", "--jobs", "1"],
    ));
    // Another order and another thread count.
    ok(&train(
        two.path(),
        &config,
        &["--seeds", "2,0,1", "--jobs", "2"],
    ));
    for seed in 0..3 {
        for file in ["agent_0.safetensors", "agent_2.safetensors", "episodes.csv"] {
            assert_eq!(
                read(&run_dir(one.path(), seed).join(file)),
                read(&run_dir(two.path(), seed).join(file)),
                "seed {seed}: {file} depends on --jobs"
            );
        }
    }
    let agent0 = |seed| read(&run_dir(one.path(), seed).join("agent_0.safetensors"));
    assert_ne!(
        agent0(0),
        agent0(1),
        "seeds 0 and 1 trained the same weights"
    );
    let seed0 = run_dir(one.path(), 0);
    assert_ne!(
        read(&seed0.join("agent_0.safetensors")),
        read(&seed0.join("agent_1.safetensors")),
        "two agents of one team have the same weights"
    );
}

#[test]
fn a_seed_trains_the_same_bits_alone_in_any_stack_and_on_any_simd_level() {
    let dirs: Vec<tempfile::TempDir> = (0..5).map(|_| tempfile::tempdir().expect("dir")).collect();
    let config = tiny_config(dirs[0].path(), 6);
    ok(&train(dirs[0].path(), &config, &["--seeds", "1"]));
    ok(&train(
        dirs[1].path(),
        &config,
        &["--seeds", "0..3", "--stack", "4", "--jobs", "1"],
    ));
    ok(&train(
        dirs[2].path(),
        &config,
        &["--seeds", "1,5", "--stack", "2"],
    ));
    // The oldest x86-64 CPU, simulated: the kernels' baseline build, and
    // libtorch and MKL told to use nothing newer than the baseline and
    // SSE4.2 (which the pinning overrides for libtorch; MKL's strict
    // compatible mode already stays below SSE4.2).
    let old_cpu = boxpush_with_env(
        dirs[3].path(),
        &config,
        &["--seeds", "1"],
        &[
            ("BOXPUSH_SIMD", "baseline"),
            ("ATEN_CPU_CAPABILITY", "default"),
            ("MKL_ENABLE_INSTRUCTIONS", "SSE4_2"),
        ],
    );
    ok(&old_cpu);
    // A newer one: every path libtorch and MKL have for this CPU.
    let new_cpu = boxpush_with_env(
        dirs[4].path(),
        &config,
        &["--seeds", "1"],
        &[
            ("ATEN_CPU_CAPABILITY", "avx2"),
            ("MKL_ENABLE_INSTRUCTIONS", "AVX2"),
            ("MKL_CBWR", "AUTO"),
        ],
    );
    ok(&new_cpu);
    assert!(text(&old_cpu.stdout).contains("baseline x86-64"));
    for file in [
        "agent_0.safetensors",
        "agent_1.safetensors",
        "agent_2.safetensors",
        "episodes.csv",
    ] {
        let alone = read(&run_dir(dirs[0].path(), 1).join(file));
        for (what, dir) in [
            ("the middle of a stack of 4", &dirs[1]),
            ("first of a stack of 2", &dirs[2]),
            ("on the baseline kernels", &dirs[3]),
            ("with AVX2 asked of libtorch and MKL", &dirs[4]),
        ] {
            assert_eq!(
                read(&run_dir(dir.path(), 1).join(file)),
                alone,
                "seed 1's {file} differs {what}"
            );
        }
    }
}

/// [`train`] with extra environment variables (as `util::boxpush` runs it).
fn boxpush_with_env(
    dir: &Path,
    config: &Path,
    extra: &[&str],
    env: &[(&str, &str)],
) -> std::process::Output {
    let mut command = Command::new(env!("CARGO_BIN_EXE_boxpush"));
    command.current_dir(dir).env("RUST_LOG", "warn").args([
        "train",
        "--config",
        config.to_str().expect("utf-8"),
        "--team",
        "3",
        "--eval-runs",
        "2",
    ]);
    command.args(extra);
    for (key, value) in env {
        command.env(key, value);
    }
    command.output().expect("run boxpush")
}

/// Trains the tiny config in the background and SIGKILLs it as soon as it
/// has written its first checkpoint, returning once it is dead.
fn train_and_kill(dir: &Path, config: &Path) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_boxpush"))
        .args([
            "train",
            "--config",
            config.to_str().expect("utf-8"),
            "--team",
            "3",
            "--seeds",
            "0",
            "--eval-runs",
            "2",
        ])
        .current_dir(dir)
        .env("RUST_LOG", "warn")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("boxpush starts");
    let checkpoint = run_dir(dir, 0).join("checkpoint.safetensors");
    // Not a timing assertion: a generous bound so a broken trainer fails
    // the test instead of hanging it.
    let give_up = Instant::now() + Duration::from_secs(120);
    while !checkpoint.exists() {
        if let Some(status) = child.try_wait().expect("try_wait") {
            panic!("the run ended ({status}) before its first checkpoint");
        }
        assert!(Instant::now() < give_up, "no checkpoint after 120 s");
        std::thread::sleep(Duration::from_millis(2));
    }
    child.kill().expect("SIGKILL");
    child.wait().expect("reaped");
}

#[test]
fn a_killed_run_resumes_to_the_planned_episodes_bit_for_bit() {
    const PLANNED: usize = 160;
    let dir = tempfile::tempdir().expect("tempdir");
    let config = tiny_config(dir.path(), PLANNED as u32);
    let whole = tempfile::tempdir().expect("tempdir");
    ok(&train(whole.path(), &config, &["--seeds", "0"]));

    train_and_kill(dir.path(), &config);
    let run = run_dir(dir.path(), 0);
    let csv = String::from_utf8(read(&run.join("episodes.csv"))).expect("utf-8");
    let killed_at = csv.lines().count() - 1;
    assert!(
        killed_at < PLANNED,
        "the run finished before it was killed; the test needs a longer run"
    );
    assert!(csv.lines().all(|l| l.split(',').count() == 5), "torn CSV");
    assert!(
        !run.join("agent_0.safetensors").exists(),
        "weights before the end"
    );

    let stdout = ok(&train(dir.path(), &config, &["--seeds", "0", "--resume"]));
    assert!(stdout.contains("resumed at episode "), "{stdout}");
    let rows = String::from_utf8(read(&run.join("episodes.csv"))).expect("utf-8");
    assert_eq!(rows.lines().count() - 1, PLANNED);
    let reference = run_dir(whole.path(), 0);
    for file in [
        "agent_0.safetensors",
        "agent_1.safetensors",
        "agent_2.safetensors",
        "episodes.csv",
        "config.yaml",
    ] {
        assert_eq!(
            read(&run.join(file)),
            read(&reference.join(file)),
            "{file} differs from the uninterrupted run's"
        );
    }
    assert!(
        hidden_files(&run).is_empty(),
        "temporaries left: {:?}",
        hidden_files(&run)
    );
    // The resumed weights are usable.
    let eval = boxpush(
        dir.path(),
        &[
            "eval",
            "--weights",
            run.to_str().expect("utf-8"),
            "--runs",
            "2",
        ],
    );
    ok(&eval);

    // Resuming a finished run changes nothing.
    let again = ok(&train(dir.path(), &config, &["--seeds", "0", "--resume"]));
    assert!(
        again.contains(&format!("resumed at episode {PLANNED}")),
        "{again}"
    );
    assert_eq!(
        read(&run.join("agent_0.safetensors")),
        read(&reference.join("agent_0.safetensors"))
    );
}

fn assert_refused(output: &std::process::Output, words: &[&str]) {
    let stderr = text(&output.stderr);
    assert_eq!(output.status.code(), Some(2), "stderr: {stderr}");
    for w in words {
        assert!(stderr.contains(w), "`{w}` not in: {stderr}");
    }
    assert!(!stderr.contains("panicked"), "{stderr}");
}

#[test]
fn an_existing_run_is_neither_overwritten_nor_resumed_from_bad_files() {
    let dir = tempfile::tempdir().expect("tempdir");
    let config = tiny_config(dir.path(), 4);
    ok(&train(dir.path(), &config, &["--seeds", "0"]));
    let run = run_dir(dir.path(), 0);
    let before = read(&run.join("agent_0.safetensors"));

    let again = train(dir.path(), &config, &["--seeds", "0"]);
    assert_refused(
        &again,
        &[
            "tiny__team3__seed0",
            "already holds a training run",
            "--resume",
        ],
    );
    assert_eq!(read(&run.join("agent_0.safetensors")), before);

    // Another episode count is another config: no resume.
    let other = train(
        dir.path(),
        &config,
        &["--seeds", "0", "--resume", "--episodes", "8"],
    );
    assert_refused(&other, &["checkpoint.safetensors", "another config"]);

    // A truncated checkpoint is named, never silently replaced.
    let checkpoint = run.join("checkpoint.safetensors");
    let bytes = read(&checkpoint);
    std::fs::write(&checkpoint, &bytes[..bytes.len() / 3]).expect("truncate");
    let truncated = train(dir.path(), &config, &["--seeds", "0", "--resume"]);
    assert_refused(
        &truncated,
        &["checkpoint.safetensors", "not a readable safetensors file"],
    );
    assert_eq!(
        read(&checkpoint).len(),
        bytes.len() / 3,
        "checkpoint rewritten"
    );

    // Results without a checkpoint cannot be resumed either.
    std::fs::remove_file(&checkpoint).expect("rm checkpoint");
    let orphaned = train(dir.path(), &config, &["--seeds", "0", "--resume"]);
    assert_refused(&orphaned, &["no checkpoint.safetensors to resume from"]);

    // --overwrite starts again, from the same seed: the same weights.
    ok(&train(
        dir.path(),
        &config,
        &["--seeds", "0", "--overwrite"],
    ));
    assert_eq!(read(&run.join("agent_0.safetensors")), before);
}

#[test]
fn bad_arguments_are_refused_before_any_output() {
    let dir = tempfile::tempdir().expect("tempdir");
    let config = tiny_config(dir.path(), 4);
    for (args, words) in [
        (vec!["--seeds", "3..2"], "is empty"),
        (vec!["--seeds", "1,1"], "seed 1 is given twice"),
        (
            vec!["--jobs", "0", "--seeds", "0"],
            "--jobs must be at least 1",
        ),
        (
            vec!["--episodes", "0", "--seeds", "0"],
            "trainer.ros__parameters.episodes",
        ),
    ] {
        let output = train(dir.path(), &config, &args);
        assert_eq!(
            output.status.code(),
            Some(2),
            "{args:?}: {}",
            text(&output.stderr)
        );
        assert!(
            text(&output.stderr).contains(words),
            "{args:?}: {}",
            text(&output.stderr)
        );
    }
    // A negative end learning rate, refused by the config validator.
    let yaml = std::fs::read_to_string(&config).expect("tiny");
    let bad_rate = yaml.replacen("learning_rate_end: 0.0 ", "learning_rate_end: -1.0 ", 1);
    assert_ne!(bad_rate, yaml, "no learning_rate_end in the config");
    std::fs::write(&config, bad_rate).expect("write");
    let output = train(dir.path(), &config, &["--seeds", "0"]);
    let stderr = text(&output.stderr);
    assert_eq!(output.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("agent.ros__parameters.dqn.learning_rate_end"),
        "{stderr}"
    );
    assert!(
        !dir.path().join("runs").exists(),
        "output written for bad input"
    );
}
