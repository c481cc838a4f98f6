//! `boxpush eval` and `boxpush baseline`: performance scores of a trained
//! team run greedily, and of a team that pushes from random regions.

use std::path::{Path, PathBuf};

use anyhow::{anyhow, Context};
use boxpush_agent::{evaluate_greedy, evaluate_random, load_team, Score, StepRecord};
use boxpush_analyst::wilson_interval;
use clap::Args;

use super::{load_config, resolve_config, Failure};

/// Greedy performance score of a trained team: the share of `--runs` runs
/// in which the box reaches the goal, with a Wilson 95 % interval.
///
/// Reads DIR/config.yaml (as `boxpush train` wrote it: the world, the
/// network and the team size) and DIR/agent_<i>.safetensors, one per agent.
/// In the authors' world (the default configs) the box always starts from
/// the same pose, so every greedy run is the same run: eval runs one,
/// whatever `--runs` asks, and the score is 0 % or 100 % (the authors' own
/// test). In the reconstruction's world each run starts from initial agent
/// regions drawn at random (`--seed`).
#[derive(Debug, Args)]
pub struct EvalArgs {
    /// A training run's folder (runs/train/<config>__team<N>__seed<S>).
    #[arg(long)]
    weights: PathBuf,
    /// Greedy runs (one in a world with a fixed start).
    #[arg(long, default_value_t = 100)]
    runs: u32,
    /// Seed of the initial regions (worlds with random starts).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Also write every step as CSV (run, step, box pose before the step,
    /// team rotation in degrees, collided), for action maps.
    #[arg(long)]
    step_log: Option<PathBuf>,
}

/// Performance score of a team that picks every agent's region uniformly
/// at random at every step (the bar a trained team must clear), with a
/// Wilson 95 % interval.
#[derive(Debug, Args)]
pub struct BaselineArgs {
    /// Task config (ROS 2 parameter file) [default: config/strong.yaml].
    #[arg(long)]
    config: Option<PathBuf>,
    /// Team size [default: the config's trainer.team_size].
    #[arg(long)]
    team: Option<u32>,
    /// Runs.
    #[arg(long, default_value_t = 100)]
    runs: u32,
    /// Seed of the initial regions and the random choices.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Also write every step as CSV, like `boxpush eval --step-log`.
    #[arg(long)]
    step_log: Option<PathBuf>,
}

fn check_runs(runs: u32) -> Result<(), Failure> {
    if runs == 0 {
        return Err(Failure::bad_input(anyhow!("--runs must be at least 1")));
    }
    Ok(())
}

fn print_score(what: &str, score: &Score) {
    let (lo, hi) = wilson_interval(score.fraction(), u64::from(score.runs));
    println!(
        "{what}: {:.1} % ({} of {} runs reached the goal; Wilson 95 % interval {:.1}-{:.1} %)",
        100.0 * score.fraction(),
        score.successes,
        score.runs,
        100.0 * lo,
        100.0 * hi
    );
}

/// Writes the steps to the step log at `path`, if one was asked for.
fn write_log(path: Option<&Path>, steps: &[StepRecord]) -> Result<(), Failure> {
    if let Some(path) = path {
        boxpush_files::csv::write_csv(path, steps)
            .with_context(|| format!("writing the step log {}", path.display()))?;
        println!("wrote {}", path.display());
    }
    Ok(())
}

pub fn run(args: EvalArgs) -> Result<(), Failure> {
    check_runs(args.runs)?;
    let config_path = args.weights.join("config.yaml");
    if !config_path.exists() {
        return Err(Failure::bad_input(anyhow!(
            "{} is missing: is {} a `boxpush train` run folder?",
            config_path.display(),
            args.weights.display()
        )));
    }
    let config = load_config(&config_path)?;
    let team_size = config.trainer().team_size as usize;
    let team =
        load_team(&args.weights, config.dqn(), team_size, &config_path).map_err(Failure::from)?;
    let mut steps = Vec::new();
    let logging = args.step_log.is_some();
    let score = evaluate_greedy(&team, config.world(), args.runs, args.seed, &mut |r| {
        if logging {
            steps.push(*r);
        }
    })
    .map_err(Failure::from)?;
    println!(
        "{}: team of {team_size}, {} greedy runs from random initial regions (seed {})",
        args.weights.display(),
        args.runs,
        args.seed
    );
    print_score("performance score", &score);
    write_log(args.step_log.as_deref(), &steps)
}

pub fn run_baseline(args: BaselineArgs) -> Result<(), Failure> {
    check_runs(args.runs)?;
    let config_path = resolve_config(args.config);
    let config = load_config(&config_path)?;
    let team_size = args.team.unwrap_or(config.trainer().team_size) as usize;
    if team_size == 0 {
        return Err(Failure::bad_input(anyhow!("--team must be at least 1")));
    }
    let mut steps = Vec::new();
    let logging = args.step_log.is_some();
    let score = evaluate_random(config.world(), team_size, args.runs, args.seed, &mut |r| {
        if logging {
            steps.push(*r);
        }
    })
    .map_err(Failure::from)?;
    println!(
        "{}: random team of {team_size}, regions drawn uniformly at every step, {} runs (seed {})",
        config_path.display(),
        args.runs,
        args.seed
    );
    print_score("random-team score", &score);
    write_log(args.step_log.as_deref(), &steps)
}
