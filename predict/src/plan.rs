//! What a prediction runs: the seeds, the folders, and each phase's command line.

use std::path::{Path, PathBuf};

use anyhow::anyhow;
use boxpush_config::TaskConfig;

use crate::{ErrorKind, PhaseError};

/// Seeds trained by `--paper-scale` (paper, Sec. 4.2: 100 runs of the large team).
pub const PAPER_SEEDS: u32 = 100;

/// A prediction, its arguments resolved.
#[derive(Debug)]
pub struct Request {
    /// The task config's file, as the phases are given it.
    pub config_path: PathBuf,
    /// The task config.
    pub config: TaskConfig,
    /// The seeds to train.
    pub seeds: Vec<u64>,
    /// The seeds in the list syntax every subcommand reads (`0..9`).
    pub seed_list: String,
    /// Greedy episodes each kept team runs through the node set.
    pub episodes: u64,
    /// Whether a stopped prediction continues (seeds trained are kept).
    pub resume: bool,
    /// Bootstrap resamples.
    pub bootstrap: u32,
    /// The ROS 2 domain of the node-set runs.
    pub domain_id: u16,
    /// The output folder.
    pub out: PathBuf,
    /// Seconds each launch's world gets to come up.
    pub world_up_timeout_s: f64,
}

/// The programs the phases run: `boxpush` (train, analyze) and `boxpush-node`
/// (launch: no libtorch to load, one launch a seed).
#[derive(Debug)]
pub struct Programs {
    /// `boxpush`.
    pub boxpush: PathBuf,
    /// `boxpush-node`.
    pub node: PathBuf,
}

/// The seeds a prediction trains: `--paper-scale`'s 100, else those given, else 0 to
/// the config's `trainer.seeds` - 1.
pub fn seeds_to_train(paper_scale: bool, given: Option<Vec<u64>>, config_seeds: u32) -> Vec<u64> {
    if paper_scale {
        (0..u64::from(PAPER_SEEDS)).collect()
    } else {
        given.unwrap_or_else(|| (0..u64::from(config_seeds)).collect())
    }
}

/// Refuses a prediction with no seed or no episode.
pub fn check_counts(seeds: &[u64], episodes: u64, config_path: &Path) -> Result<(), PhaseError> {
    if seeds.is_empty() || episodes == 0 {
        return Err(PhaseError::new(
            ErrorKind::BadInput,
            anyhow!(
                "trainer.seeds in {} and --episodes must be at least 1",
                config_path.display()
            ),
        ));
    }
    Ok(())
}

/// The config file's stem, which names the training runs and the default output folder.
pub fn config_stem(config_path: &Path) -> String {
    config_path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "config".into())
}

/// `runs/predict/<config stem>`, with `_paper_scale` added for `--paper-scale`.
pub fn default_out(config_path: &Path, paper_scale: bool) -> PathBuf {
    let stem = config_stem(config_path);
    let name = if paper_scale {
        format!("{stem}_paper_scale")
    } else {
        stem
    };
    PathBuf::from("runs").join("predict").join(name)
}

/// OUT/train: one folder per seed.
pub fn train_dir(out: &Path) -> PathBuf {
    out.join("train")
}

/// OUT/runs/seed<S>: one seed's launch and bag.
pub fn run_dir(out: &Path, seed: u64) -> PathBuf {
    out.join("runs").join(format!("seed{seed}"))
}

/// OUT/report: the analysis, predict.json and report.md.
pub fn report_dir(out: &Path) -> PathBuf {
    out.join("report")
}

/// Phase 1's command line: `train` every seed, afresh or (`--resume`) from where a
/// stopped prediction left them.
pub fn train_args(request: &Request) -> Vec<String> {
    vec![
        "train".into(),
        "--config".into(),
        request.config_path.display().to_string(),
        "--seeds".into(),
        request.seed_list.clone(),
        "--out-dir".into(),
        train_dir(&request.out).display().to_string(),
        if request.resume {
            "--resume".into()
        } else {
            "--overwrite".into()
        },
    ]
}

/// Phase 3's command line for one kept seed, its team in `weights`: a greedy, recorded
/// launch without the analyst.
pub fn launch_args(request: &Request, seed: u64, weights: &Path) -> Vec<String> {
    vec![
        "launch".into(),
        "--weights".into(),
        weights.display().to_string(),
        "--episodes".into(),
        request.episodes.to_string(),
        "--seed".into(),
        seed.to_string(),
        "--record".into(),
        "--no-analyst".into(),
        "--domain-id".into(),
        request.domain_id.to_string(),
        "--out".into(),
        run_dir(&request.out, seed).display().to_string(),
        "--world-up-timeout-s".into(),
        request.world_up_timeout_s.to_string(),
        // A member stuck in its DDS start-up would hold every step for the choice
        // timeout, for a run that is thrown away: end it at once and run it again.
        "--whole-team".into(),
    ]
}

/// Phase 4's command line: `analyze` the bags together, with the bootstrap.
pub fn analyze_args(request: &Request, bags: &[String]) -> Vec<String> {
    let mut args = vec!["analyze".to_owned()];
    args.extend(bags.iter().cloned());
    args.extend([
        "--config".into(),
        request.config_path.display().to_string(),
        "--bootstrap".into(),
        request.bootstrap.to_string(),
        "--out-dir".into(),
        report_dir(&request.out).display().to_string(),
    ]);
    args
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_seeds_are_the_paper_scale_the_list_given_or_the_configs() {
        assert_eq!(seeds_to_train(true, Some(vec![7]), 3).len(), 100);
        assert_eq!(seeds_to_train(false, Some(vec![7, 2]), 3), [7, 2]);
        assert_eq!(seeds_to_train(false, None, 3), [0, 1, 2]);
        let path = Path::new("config/strong.yaml");
        assert!(check_counts(&[0], 1, path).is_ok());
        for (seeds, episodes) in [(&[][..], 5), (&[0][..], 0)] {
            let err = check_counts(seeds, episodes, path).expect_err("refused");
            assert_eq!(err.kind, ErrorKind::BadInput);
            assert!(err.error.to_string().contains("config/strong.yaml"));
        }
    }

    fn request(resume: bool) -> Request {
        let config_path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/strong.yaml");
        Request {
            config: TaskConfig::load(&config_path).expect("config/strong.yaml"),
            config_path: PathBuf::from("config/strong.yaml"),
            seeds: vec![0, 1, 2],
            seed_list: "0..2".into(),
            episodes: 5,
            resume,
            bootstrap: 100,
            domain_id: 7,
            out: PathBuf::from("out"),
            world_up_timeout_s: 2.5,
        }
    }

    #[test]
    fn a_resumed_prediction_resumes_training_and_a_fresh_one_overwrites_it() {
        let fresh = train_args(&request(false));
        assert_eq!(
            fresh.join(" "),
            "train --config config/strong.yaml --seeds 0..2 --out-dir out/train --overwrite"
        );
        let resumed = train_args(&request(true));
        assert_eq!(resumed.last().map(String::as_str), Some("--resume"));
    }

    #[test]
    fn each_kept_seed_is_launched_greedily_recorded_into_its_own_folder() {
        let args = launch_args(
            &request(false),
            4,
            Path::new("out/train/strong__team10__seed4"),
        );
        assert_eq!(
            args.join(" "),
            "launch --weights out/train/strong__team10__seed4 --episodes 5 --seed 4 --record \
             --no-analyst --domain-id 7 --out out/runs/seed4 --world-up-timeout-s 2.5 \
             --whole-team"
        );
        let bags = [
            "out/runs/seed0/bag".to_owned(),
            "out/runs/seed4/bag".to_owned(),
        ];
        assert_eq!(
            analyze_args(&request(false), &bags).join(" "),
            "analyze out/runs/seed0/bag out/runs/seed4/bag --config config/strong.yaml \
             --bootstrap 100 --out-dir out/report"
        );
    }

    #[test]
    fn the_output_folder_is_named_after_the_config() {
        let path = Path::new("config/weak.yaml");
        assert_eq!(default_out(path, false), Path::new("runs/predict/weak"));
        assert_eq!(
            default_out(path, true),
            Path::new("runs/predict/weak_paper_scale")
        );
        assert_eq!(config_stem(Path::new("/")), "config");
        assert_eq!(run_dir(Path::new("o"), 4), Path::new("o/runs/seed4"));
    }
}
