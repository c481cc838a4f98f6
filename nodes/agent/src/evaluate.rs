//! Greedy evaluation and the random-team baseline.
//!
//! The performance score (paper, Sec. 4.4) is the share of runs, each from
//! initial agent regions drawn uniformly at random, in which the box
//! reaches the finish line within the episode's step limit. A greedy run
//! has every agent take the region of its highest Q-value (no
//! exploration); a random run has every agent pick a region uniformly at
//! random at every step. Initial regions come from a world seeded with the
//! evaluation seed, so two evaluations with the same seed start their runs
//! alike.
//!
//! Note: when `push.ring_moves_per_step` reaches every region in one step
//! (the default 3), initial regions cannot change what a greedy team does,
//! so every greedy run of a team is the same run and its score is 0 % or
//! 100 %.

use boxpush_box_world::{random_regions, BoxWorld, Region, WorldParams};

use crate::error::AgentError;
use crate::network::TeamWeights;
use crate::policy::Policy;
use crate::rng::stream_rng;

/// The random team's region choices use this stream of the evaluation
/// seed (the world's own generator draws the initial regions).
const RANDOM_ACTIONS_STREAM: u64 = 1;

/// The file a trained seed's greedy score is written to, beside its weights.
pub const GREEDY_SCORE_JSON: &str = "greedy_score.json";

/// `greedy_score.json`: a trained seed's greedy score, which `boxpush train` writes and
/// `boxpush predict` reads to pick the seeds it keeps. Fields in name order, as the file
/// has always had them.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GreedyScoreFile {
    /// Seed of the evaluation's initial regions.
    pub eval_seed: u64,
    /// Greedy runs made.
    pub runs: u32,
    /// The share of runs that reached the goal, 0..=1.
    pub score: f64,
    /// The training seed.
    pub seed: u64,
    /// The config's `trainer.success_score`.
    pub success_score: f64,
    /// Runs that reached the goal.
    pub successes: u32,
    /// `score >= success_score`: the seed counts as trained.
    pub trained: bool,
}

impl GreedyScoreFile {
    /// The file's text (one line of JSON).
    pub fn to_json(&self) -> String {
        serde_json::to_string(self).unwrap_or_default()
    }

    /// Reads `path`; an error names the file and what is missing or wrong.
    pub fn read(path: &std::path::Path) -> Result<Self, boxpush_files::ReadJsonError> {
        boxpush_files::read_json(path)
    }
}

/// How many runs reached the goal.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Score {
    /// Runs made.
    pub runs: u32,
    /// Runs in which the box reached the finish line.
    pub successes: u32,
}

impl Score {
    /// The share of successful runs, 0..=1 (0 for no runs).
    pub fn fraction(&self) -> f64 {
        if self.runs == 0 {
            0.0
        } else {
            f64::from(self.successes) / f64::from(self.runs)
        }
    }
}

/// One step of an evaluation run, for the action maps; one row of the step log
/// (`steps.csv`: written by `eval --step-log`, `baseline --step-log` and the world node's
/// `--step-log`, read by `render`) through `boxpush_files::csv`.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct StepRecord {
    /// Run index, from 0.
    pub run: u32,
    /// Steps taken in the run before this one (0 for the first).
    pub step: u32,
    /// Box centre x where the team pushed from (the pose before the step), m.
    #[serde(serialize_with = "boxpush_files::csv::shortest")]
    pub box_x_m: f64,
    /// Box centre y before the step, m.
    #[serde(serialize_with = "boxpush_files::csv::shortest")]
    pub box_y_m: f64,
    /// Box heading before the step, degrees in [0, 360).
    #[serde(serialize_with = "boxpush_files::csv::shortest")]
    pub heading_deg: f64,
    /// Team rotation the pushes produced this step, degrees (signed; applied
    /// unless the move collided).
    #[serde(serialize_with = "boxpush_files::csv::shortest")]
    pub rotation_deg: f64,
    /// The move collided and was rejected (`0` or `1` in the step log).
    #[serde(with = "boxpush_files::csv::digit")]
    pub collided: bool,
}

/// Runs `runs` episodes; `choose` fills the team's regions from the state.
fn evaluate(
    world_params: &WorldParams,
    team_size: usize,
    runs: u32,
    seed: u64,
    on_step: &mut dyn FnMut(&StepRecord),
    choose: &mut dyn FnMut(&[f64], &mut [Region]),
) -> Result<Score, AgentError> {
    let mut world = BoxWorld::new(world_params.clone(), team_size, seed)?;
    let unit_deg = world_params.unit_rotation_deg();
    let mut regions = vec![Region::R1; team_size];
    let mut successes = 0;
    for run in 0..runs {
        let mut observation = world.reset();
        loop {
            let before = world.pose();
            choose(&observation, &mut regions);
            let outcome = world.step(&regions)?;
            on_step(&StepRecord {
                run,
                step: outcome.step_index - 1,
                box_x_m: before.x_m,
                box_y_m: before.y_m,
                heading_deg: before.heading_deg,
                rotation_deg: f64::from(outcome.rotation_units) * unit_deg,
                collided: outcome.collided,
            });
            observation = outcome.observation;
            if outcome.done {
                successes += u32::from(outcome.success);
                break;
            }
        }
    }
    Ok(Score { runs, successes })
}

/// The greedy runs [`evaluate_greedy`] makes when asked for `runs`: all of
/// them where starts are drawn at random, at most one from a fixed start.
pub fn greedy_runs(world_params: &WorldParams, runs: u32) -> u32 {
    if world_params.random_starts() {
        runs
    } else {
        runs.min(1)
    }
}

/// The greedy performance score of `team` over `runs` runs.
///
/// A world with one fixed start (the authors') makes every greedy run the
/// same run, so it runs one: the authors' own test, and no interval that
/// counts one run `runs` times.
pub fn evaluate_greedy(
    team: &TeamWeights,
    world_params: &WorldParams,
    runs: u32,
    seed: u64,
    on_step: &mut dyn FnMut(&StepRecord),
) -> Result<Score, AgentError> {
    let mut state = [0.0f32; 9];
    // The agents' greedy forward pass in plain Rust, as the agent nodes run it, so the
    // node set and this evaluator act identically (see `policy`).
    let policies: Vec<Policy> = (0..team.team_size())
        .map(|agent| Policy::of_team_member(team, agent))
        .collect();
    let runs = greedy_runs(world_params, runs);
    evaluate(
        world_params,
        team.team_size(),
        runs,
        seed,
        on_step,
        &mut |observation, regions| {
            for (s, &o) in state.iter_mut().zip(observation) {
                *s = o as f32;
            }
            for (r, policy) in regions.iter_mut().zip(&policies) {
                *r = Region::ALL[usize::from(policy.act(&state).0)];
            }
        },
    )
}

/// The score of a team of `team_size` agents that picks every agent's
/// region uniformly at random at every step.
pub fn evaluate_random(
    world_params: &WorldParams,
    team_size: usize,
    runs: u32,
    seed: u64,
    on_step: &mut dyn FnMut(&StepRecord),
) -> Result<Score, AgentError> {
    let mut rng = stream_rng(seed, RANDOM_ACTIONS_STREAM);
    evaluate(
        world_params,
        team_size,
        runs,
        seed,
        on_step,
        &mut |_, regions| random_regions(&mut rng, regions),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::team_rngs;
    use crate::test_support::{strong_world, tiny_config};

    #[test]
    fn a_greedy_score_file_reads_back_and_a_renamed_field_is_named() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join(GREEDY_SCORE_JSON);
        let file = GreedyScoreFile {
            eval_seed: 0,
            runs: 100,
            score: 0.97,
            seed: 4,
            success_score: 0.8,
            successes: 97,
            trained: true,
        };
        std::fs::write(&path, file.to_json()).expect("write");
        assert_eq!(GreedyScoreFile::read(&path).expect("reads back"), file);
        // What the file has always looked like (serde_json's sorted keys).
        assert_eq!(
            file.to_json(),
            r#"{"eval_seed":0,"runs":100,"score":0.97,"seed":4,"success_score":0.8,"successes":97,"trained":true}"#
        );
        std::fs::write(&path, file.to_json().replace("\"score\"", "\"scor\"")).expect("write");
        let err = GreedyScoreFile::read(&path)
            .expect_err("a renamed field")
            .to_string();
        assert!(
            err.contains(GREEDY_SCORE_JSON) && err.contains("`scor`"),
            "{err}"
        );
        std::fs::write(&path, r#"{"seed":4}"#).expect("write");
        let err = GreedyScoreFile::read(&path)
            .expect_err("missing fields")
            .to_string();
        assert!(err.contains(&path.display().to_string()), "{err}");
        assert!(err.contains("missing field `eval_seed`"), "{err}");
    }

    #[test]
    fn the_step_log_follows_the_runs() {
        let mut world = strong_world();
        world.episode.max_steps = 9;
        let team =
            crate::network::TeamWeights::new_random(&tiny_config(true), &mut team_rngs(0, 4));
        let mut log = Vec::new();
        let score = evaluate_greedy(&team, &world, 3, 0, &mut |r| log.push(*r)).expect("eval");
        assert_eq!(score.runs, 3);
        assert_eq!(log.len(), 27, "3 runs of 9 steps, none at the goal");
        assert_eq!((log[0].run, log[0].step), (0, 0));
        assert_eq!((log[0].box_x_m, log[0].box_y_m), (4.0, 5.0));
        assert_eq!((log[26].run, log[26].step), (2, 8));
        let rotations: Vec<f64> = log.iter().map(|r| r.rotation_deg).collect();
        assert!(rotations.iter().all(|d| (d / 5.0).fract() == 0.0));
    }

    #[test]
    fn random_runs_depend_on_the_seed_only() {
        let world = strong_world();
        let mut a = Vec::new();
        let mut b = Vec::new();
        evaluate_random(&world, 5, 2, 7, &mut |r| a.push(*r)).expect("a");
        evaluate_random(&world, 5, 2, 7, &mut |r| b.push(*r)).expect("b");
        assert_eq!(a, b);
        let mut c = Vec::new();
        evaluate_random(&world, 5, 2, 8, &mut |r| c.push(*r)).expect("c");
        assert_ne!(a, c);
    }
}
