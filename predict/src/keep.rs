//! Phase 2: the seeds whose team learned, by the `greedy_score.json` that `train` wrote
//! beside each seed's weights.

use std::path::{Path, PathBuf};

use anyhow::anyhow;
use boxpush_agent::{GreedyScoreFile, GREEDY_SCORE_JSON};
use serde::Serialize;

use crate::PhaseError;

/// A trained seed's greedy score, and whether it met `trainer.success_score`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SeedScore {
    /// The seed.
    pub seed: u64,
    /// Its team's greedy performance score, 0..=1.
    pub greedy_score: f64,
    /// Whether it met `trainer.success_score`, so its team runs through the node set.
    pub kept: bool,
}

/// A kept seed and its training run's folder (its weights).
#[derive(Debug, Clone, PartialEq)]
pub struct KeptSeed {
    /// The seed.
    pub seed: u64,
    /// `train`'s folder for it.
    pub dir: PathBuf,
}

/// Every seed's score, and the seeds kept, in seed order as given.
#[derive(Debug, Default)]
pub struct Selection {
    /// One per seed trained.
    pub scores: Vec<SeedScore>,
    /// The seeds that met `trainer.success_score`.
    pub kept: Vec<KeptSeed>,
}

impl Selection {
    /// "3, 5, 8", or "none".
    pub fn kept_words(&self) -> String {
        if self.kept.is_empty() {
            return "none".to_owned();
        }
        let list: Vec<String> = self.kept.iter().map(|k| k.seed.to_string()).collect();
        list.join(", ")
    }
}

/// `train`'s folder for one seed of a team of `team` trained on the config `stem`.
pub fn seed_dir(train_dir: &Path, stem: &str, team: u32, seed: u64) -> PathBuf {
    train_dir.join(format!("{stem}__team{team}__seed{seed}"))
}

/// Reads every seed's `greedy_score.json` and keeps those whose team was trained well
/// enough (the file's `trained`, which `train` sets from `trainer.success_score`).
pub fn select(
    train_dir: &Path,
    stem: &str,
    team: u32,
    seeds: &[u64],
) -> Result<Selection, PhaseError> {
    let mut selection = Selection::default();
    for &seed in seeds {
        let dir = seed_dir(train_dir, stem, team, seed);
        let score = GreedyScoreFile::read(&dir.join(GREEDY_SCORE_JSON))
            .map_err(|e| PhaseError::from(anyhow!(e)))?;
        selection.scores.push(SeedScore {
            seed,
            greedy_score: score.score,
            kept: score.trained,
        });
        if score.trained {
            selection.kept.push(KeptSeed { seed, dir });
        }
    }
    Ok(selection)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write_score(train_dir: &Path, seed: u64, score: f64) {
        let dir = seed_dir(train_dir, "tiny", 4, seed);
        std::fs::create_dir_all(&dir).expect("seed dir");
        let file = GreedyScoreFile {
            eval_seed: 0,
            runs: 1,
            score,
            seed,
            success_score: 0.5,
            successes: u32::from(score >= 0.5),
            trained: score >= 0.5,
        };
        std::fs::write(dir.join(GREEDY_SCORE_JSON), file.to_json()).expect("write");
    }

    #[test]
    fn the_seeds_that_learned_are_kept_in_the_order_given() {
        let dir = tempfile::tempdir().expect("tempdir");
        for (seed, score) in [(3, 1.0), (1, 0.0), (2, 1.0)] {
            write_score(dir.path(), seed, score);
        }
        let selection = select(dir.path(), "tiny", 4, &[3, 1, 2]).expect("select");
        let kept: Vec<u64> = selection.kept.iter().map(|k| k.seed).collect();
        assert_eq!(kept, [3, 2]);
        assert_eq!(selection.kept_words(), "3, 2");
        assert_eq!(selection.scores[1].greedy_score, 0.0);
        assert!(!selection.scores[1].kept);
        assert_eq!(Selection::default().kept_words(), "none");
    }

    #[test]
    fn a_seed_without_its_score_file_is_named() {
        let dir = tempfile::tempdir().expect("tempdir");
        let err = select(dir.path(), "tiny", 4, &[9]).expect_err("no file");
        assert!(
            err.error.to_string().contains("tiny__team4__seed9"),
            "{:#}",
            err.error
        );
    }
}
