//! The authors' world (`box_world.model: authors`, the default task) end to
//! end: a tiny sweep, a seed's bits, its one-episode greedy test.
//!
//! `tiny_authors_config` keeps every rule and number of `config/strong.yaml`
//! except the training length (a few hundred episodes, a shorter warm-up and
//! decay), so the module takes seconds in a debug build.

use std::path::{Path, PathBuf};

use crate::util::{boxpush, config, ok};

/// config/strong.yaml trained for `episodes` episodes, with the warm-up and
/// the epsilon decay shortened in proportion.
pub fn tiny_authors_config(dir: &Path, episodes: u32) -> PathBuf {
    let mut text = std::fs::read_to_string(config("strong.yaml")).expect("strong.yaml");
    for (from, to) in [
        ("random_steps: 2000 ", "random_steps: 200 "),
        ("learning_starts: 2000 ", "learning_starts: 200 "),
        ("epsilon_decay_steps: 100000", "epsilon_decay_steps: 4000"),
        ("episodes: 8000 ", &format!("episodes: {episodes} ")),
        (
            "checkpoint_every_episodes: 500",
            "checkpoint_every_episodes: 40",
        ),
        ("max_steps: 500 ", "max_steps: 120 "),
    ] {
        assert!(text.contains(from), "`{from}` is not in strong.yaml");
        text = text.replacen(from, to, 1);
    }
    let path = dir.join("tinyauthors.yaml");
    std::fs::write(&path, text).expect("write tinyauthors.yaml");
    path
}

fn read(path: &Path) -> Vec<u8> {
    std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

#[test]
fn a_tiny_sweep_on_the_authors_world_scores_each_seed_by_one_greedy_episode() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let dir = tmp.path();
    let config = tiny_authors_config(dir, 120);
    let config = config.to_str().expect("utf-8");
    let args = [
        "sweep",
        "--config",
        config,
        "--teams",
        "1..2",
        "--seeds",
        "0..1",
        "--eval-runs",
        "100",
        "--jobs",
        "2",
        "--out-dir",
        "sweep",
    ];
    let out = ok(&boxpush(dir, &args));
    assert!(out.contains("4 to train (0 already done)"), "{out}");
    assert!(out.contains("1 greedy runs"), "{out}");
    let summary = String::from_utf8(read(&dir.join("sweep/summary.csv"))).expect("utf-8");
    assert_eq!(summary.lines().count(), 3, "{summary}");
    for team in 1..=2 {
        for seed in 0..2 {
            let cell = dir.join(format!("sweep/cells/team{team:03}__seed{seed}.json"));
            let cell: serde_json::Value = serde_json::from_slice(&read(&cell)).expect("cell json");
            // One fixed start: the greedy test is one episode, pass or fail.
            assert_eq!(cell["runs"], 1, "{cell}");
            let successes = cell["successes"].as_u64().expect("successes");
            assert!(successes <= 1, "{cell}");
            assert_eq!(cell["score"].as_f64(), Some(successes as f64), "{cell}");
            assert_eq!(cell["episodes"], 120, "{cell}");
        }
    }
    // A second run finds every cell and trains nothing.
    let again = ok(&boxpush(dir, &args));
    assert!(again.contains("0 to train (4 already done)"), "{again}");
}

#[test]
fn an_authors_seed_trains_the_same_bits_twice_and_differs_from_another() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let dir = tmp.path();
    let config = tiny_authors_config(dir, 60);
    let config = config.to_str().expect("utf-8");
    for (out, seeds) in [("a", "0,1"), ("b", "1")] {
        ok(&boxpush(
            dir,
            &[
                "train",
                "--config",
                config,
                "--team",
                "3",
                "--seeds",
                seeds,
                "--jobs",
                "1",
                "--eval-runs",
                "1",
                "--out-dir",
                out,
            ],
        ));
    }
    let weights = |out: &str, seed: u64, agent: usize| {
        read(&dir.join(format!(
            "{out}/tinyauthors__team3__seed{seed}/agent_{agent}.safetensors"
        )))
    };
    let episodes = |out: &str, seed: u64| {
        read(&dir.join(format!("{out}/tinyauthors__team3__seed{seed}/episodes.csv")))
    };
    for agent in 0..3 {
        assert_eq!(
            weights("a", 1, agent),
            weights("b", 1, agent),
            "agent {agent}"
        );
    }
    assert_eq!(episodes("a", 1), episodes("b", 1));
    assert_ne!(weights("a", 0, 0), weights("a", 1, 0), "seeds must differ");
    // Collisions end the authors' episodes: early episodes are short, and
    // every episode ends by the goal, a collision or the 120-step cap.
    let csv = String::from_utf8(episodes("a", 0)).expect("utf-8");
    let header: Vec<&str> = csv.lines().next().expect("header").split(',').collect();
    let length = header
        .iter()
        .position(|h| *h == "length")
        .expect("length column");
    let lengths: Vec<u32> = csv
        .lines()
        .skip(1)
        .map(|l| {
            l.split(',')
                .nth(length)
                .expect("length")
                .parse()
                .expect("number")
        })
        .collect();
    assert_eq!(lengths.len(), 60);
    assert!(
        lengths.iter().all(|&l| (1..=120).contains(&l)),
        "{lengths:?}"
    );
    assert!(
        lengths.iter().any(|&l| l < 120),
        "some episode must end before the cap"
    );
}
