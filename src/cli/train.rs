//! `boxpush train`: trains a team of independent deep Q-learners for each
//! seed, in this process, seeds spread over threads.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{anyhow, Context};
use boxpush_agent::trainer::{
    default_stack_size, preflight, run_dir_name, run_stacks, train_stack,
};
use boxpush_agent::{
    agent_file_name, evaluate_greedy, AgentError, GreedyScoreFile, RunOutcome, RunSpec, Score,
    CHECKPOINT_FILE, EPISODES_CSV, GREEDY_SCORE_JSON,
};
use boxpush_analyst::{plot_learning_curve, wilson_interval, OutputError};
use boxpush_config::TaskConfig;
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};

use super::lists::{parse_seeds, SeedList};
use super::{load_config, resolve_config, Failure};

/// Train a team of independent deep Q-learners per seed, then score it.
///
/// Each seed's run trains `--team` agents (one Q-network, target network,
/// replay memory, epsilon schedule and Adam optimiser each; shared state
/// and team reward) for the config's `trainer.episodes`, in
/// `trainer.envs_per_seed` box worlds side by side, writing an atomic
/// checkpoint every `trainer.checkpoint_every_episodes`. Seeds run in
/// stacks (--stack), the stacks over threads (--jobs), one libtorch thread
/// each; a seed's results depend on neither, nor on the CPU: the same seed
/// gives the same bits on any x86-64 machine (docs/reproducibility.md). Each run writes, into
/// `<out-dir>/<config stem>__team<N>__seed<S>/`: agent_<i>.safetensors,
/// config.yaml (the resolved config), episodes.csv, learning_curve.png and
/// checkpoint.safetensors. Afterwards every team is run greedily from
/// random initial regions (`--eval-runs`) and its performance score printed
/// with the training seconds and written to greedy_score.json, with whether
/// it meets the config's `trainer.success_score`.
#[derive(Debug, Args)]
pub struct TrainArgs {
    /// Task config (ROS 2 parameter file) [default: config/strong.yaml].
    #[arg(long)]
    config: Option<PathBuf>,
    /// Team size [default: the config's trainer.team_size].
    #[arg(long)]
    team: Option<u32>,
    /// Seeds, in the order given: `N` (that one), `A..B` (A to B, both included;
    /// `A..=B` is the same) or a comma list of those: `0..9` is 10 seeds [default: 0
    /// to the config's trainer.seeds - 1].
    #[arg(long, value_parser = parse_seeds)]
    seeds: Option<SeedList>,
    /// Training episodes per seed [default: the config's trainer.episodes].
    #[arg(long)]
    episodes: Option<u32>,
    /// Threads, each training its stacks one after the other [default:
    /// available cores].
    #[arg(long)]
    jobs: Option<usize>,
    /// Seeds trained together as one stack, in lockstep by one learner; a
    /// seed's results do not depend on its stack [default: the seeds split
    /// evenly over the jobs, at most 20 agents a stack (larger stacks fall
    /// out of the CPU caches), the count of stacks a multiple of the jobs
    /// where it can be].
    #[arg(long)]
    stack: Option<usize>,
    /// Folder that receives one folder per seed [default: runs/train].
    #[arg(long)]
    out_dir: Option<PathBuf>,
    /// Continue each seed from its checkpoint (seeds without one start
    /// afresh). The config and arguments must be those of the first run.
    #[arg(long)]
    resume: bool,
    /// Delete an earlier run's files in a seed's folder and start again.
    #[arg(long, conflicts_with = "resume")]
    overwrite: bool,
    /// Greedy evaluation runs per trained team (0: none).
    #[arg(long, default_value_t = 100)]
    eval_runs: u32,
    /// Seed of the evaluation's initial regions (as `boxpush eval --seed`).
    #[arg(long, default_value_t = 0)]
    eval_seed: u64,
}

/// Files a training run writes into its folder.
const RUN_FILES: [&str; 5] = [
    CHECKPOINT_FILE,
    EPISODES_CSV,
    "learning_curve.png",
    "config.yaml",
    GREEDY_SCORE_JSON,
];

/// One seed's run, resolved.
struct SeedRun {
    seed: u64,
    dir: PathBuf,
    config: TaskConfig,
    config_yaml: String,
    resume_from: Option<u32>,
}

/// What one seed's run reported.
struct SeedResult {
    seed: u64,
    episodes: usize,
    session_secs: f64,
    total_secs: f64,
    gradient_steps: u64,
    recent_success: f64,
    score: Option<Score>,
    resumed_from: Option<u32>,
}

fn bad(error: anyhow::Error) -> Failure {
    Failure::bad_input(error)
}

/// Whether `dir` holds any file of an earlier run.
fn holds_a_run(dir: &Path) -> bool {
    RUN_FILES.iter().any(|f| dir.join(f).exists()) || dir.join(agent_file_name(0)).exists()
}

/// Deletes an earlier run's files in `dir` (and nothing else).
fn clear_run(dir: &Path) -> anyhow::Result<()> {
    let entries = std::fs::read_dir(dir).with_context(|| format!("reading {}", dir.display()))?;
    for entry in entries {
        let entry = entry.with_context(|| format!("reading {}", dir.display()))?;
        let name = entry.file_name().to_string_lossy().into_owned();
        let ours = RUN_FILES.contains(&name.as_str())
            || (name.starts_with("agent_") && name.ends_with(".safetensors"));
        if ours {
            std::fs::remove_file(entry.path())
                .with_context(|| format!("removing {}", entry.path().display()))?;
        }
    }
    Ok(())
}

pub fn run(args: TrainArgs) -> Result<(), Failure> {
    // Resolve and check everything before any training starts.
    let config_path = resolve_config(args.config.clone());
    let config = config_with_overrides(&config_path, args.team, args.episodes)?;
    let trainer = config.trainer().clone();
    let team = trainer.team_size as usize;
    let seeds = args
        .seeds
        .clone()
        .map(|s| s.0)
        .unwrap_or_else(|| (0..u64::from(trainer.seeds)).collect());
    let jobs = match args.jobs {
        Some(0) => return Err(bad(anyhow!("--jobs must be at least 1"))),
        Some(jobs) => jobs,
        None => std::thread::available_parallelism().map_or(1, usize::from),
    }
    .min(seeds.len());
    let runs = prepare_runs(&args, &config, &config_path, &seeds)?;

    // Work: seeds in stacks, stacks over threads, each thread taking the
    // next stack when free.
    let stack_size = match args.stack {
        Some(0) => return Err(bad(anyhow!("--stack must be at least 1"))),
        Some(size) => size,
        None => default_stack_size(team, runs.len(), jobs),
    }
    .min(runs.len())
    .max(1);
    super::check_stack_memory(config.dqn(), &trainer, stack_size, jobs)?;
    let stacks: Vec<&[SeedRun]> = runs.chunks(stack_size).collect();
    let jobs = jobs.min(stacks.len());
    println!(
        "training {} seed(s) of a {team}-agent team, {} episodes each, {} worlds per seed, \
         {} stack(s) of up to {stack_size} seed(s), {jobs} job(s), kernels {}",
        runs.len(),
        trainer.episodes,
        trainer.envs_per_seed,
        stacks.len(),
        boxpush_agent::cpu::simd_level().label()
    );
    let started = Instant::now();
    let results = train_stacks(&stacks, jobs, &trainer, &args);
    print_summary(
        &results,
        started.elapsed().as_secs_f64(),
        args.eval_runs,
        trainer.success_score,
    );
    conclude(&results)
}

/// The config at `config_path` with `--team` and `--episodes` put in, checked as the
/// file is.
fn config_with_overrides(
    config_path: &Path,
    team: Option<u32>,
    episodes: Option<u32>,
) -> Result<TaskConfig, Failure> {
    let mut config = load_config(config_path)?;
    let trainer = &mut config.trainer.ros_parameters;
    if let Some(team) = team {
        trainer.team_size = team;
    }
    if let Some(episodes) = episodes {
        trainer.episodes = episodes;
    }
    // The overrides pass the same checks as the file.
    TaskConfig::from_yaml(&config.to_yaml(), config_path).map_err(Failure::bad_input)
}

/// Each seed's run folder, checked against what an earlier run left there (refused,
/// cleared with --overwrite, continued with --resume), and its resolved config.
fn prepare_runs(
    args: &TrainArgs,
    config: &TaskConfig,
    config_path: &Path,
    seeds: &[u64],
) -> Result<Vec<SeedRun>, Failure> {
    let trainer = config.trainer();
    let team = trainer.team_size as usize;
    let root = args
        .out_dir
        .clone()
        .unwrap_or_else(|| PathBuf::from("runs/train"));
    let stem = config_path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "config".to_owned());
    let mut runs = Vec::with_capacity(seeds.len());
    for &seed in seeds {
        let dir = run_dir_name(&root, &stem, team, seed);
        check_run_dir(&dir, args.resume, args.overwrite)?;
        let config_yaml = format!(
            "# boxpush train: seed {seed}, team of {team}\n{}",
            config.to_yaml()
        );
        let spec = RunSpec {
            world: config.world(),
            dqn: config.dqn(),
            trainer,
            seed,
            run_dir: &dir,
            config_yaml: &config_yaml,
            resume: args.resume,
        };
        let resume_from = preflight(&spec).map_err(Failure::from)?;
        runs.push(SeedRun {
            seed,
            dir,
            config: config.clone(),
            config_yaml,
            resume_from,
        });
    }
    Ok(runs)
}

/// Refuses a folder holding an earlier run unless told what to do with it (clearing it
/// with `overwrite`), and a `resume` of results without their checkpoint.
fn check_run_dir(dir: &Path, resume: bool, overwrite: bool) -> Result<(), Failure> {
    if dir.exists() && holds_a_run(dir) && !resume {
        if overwrite {
            clear_run(dir)?;
        } else {
            return Err(bad(anyhow!(
                "{} already holds a training run; pass --resume to continue it or \
                 --overwrite to start again",
                dir.display()
            )));
        }
    }
    let orphaned = [agent_file_name(0).as_str(), EPISODES_CSV]
        .iter()
        .any(|f| dir.join(f).exists());
    if resume && orphaned && !dir.join(CHECKPOINT_FILE).exists() {
        return Err(bad(anyhow!(
            "{} holds a run's results but no {CHECKPOINT_FILE} to resume from; pass \
             --overwrite to start again",
            dir.display()
        )));
    }
    Ok(())
}

/// Trains the stacks on `jobs` threads, each taking the next stack when free, with one
/// progress bar; every seed's result, in seed order.
fn train_stacks(
    stacks: &[&[SeedRun]],
    jobs: usize,
    trainer: &boxpush_agent::TrainerParams,
    args: &TrainArgs,
) -> Vec<(u64, Result<SeedResult, SeedFailure>)> {
    let total: u64 = stacks
        .iter()
        .flat_map(|stack| stack.iter())
        .map(|r| u64::from(trainer.episodes - r.resume_from.unwrap_or(0)))
        .sum();
    let bar = ProgressBar::new(total);
    bar.set_style(
        ProgressStyle::with_template(
            "{elapsed_precise} [{wide_bar}] {pos}/{len} episodes, {per_sec}, eta {eta}",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let per_stack = run_stacks(stacks, jobs, |stack| {
        let trained = train_seeds(stack, &bar, args.eval_runs, args.eval_seed);
        for r in trained.iter().flatten() {
            bar.suspend(|| println!("{}", seed_line(r)));
        }
        let seeds = stack.iter().map(|run| run.seed);
        seeds.zip(trained).collect::<Vec<_>>()
    });
    bar.finish_and_clear();
    let mut results: Vec<_> = per_stack.into_iter().flatten().collect();
    results.sort_by_key(|(seed, _)| *seed);
    results
}

/// Success when every seed trained; else names each failed seed, bad input only when
/// every failure was.
fn conclude(results: &[(u64, Result<SeedResult, SeedFailure>)]) -> Result<(), Failure> {
    let failures: Vec<&SeedFailure> = results
        .iter()
        .filter_map(|(_, r)| r.as_ref().err())
        .collect();
    if failures.is_empty() {
        return Ok(());
    }
    for (seed, result) in results {
        if let Err(error) = result {
            eprintln!("boxpush: seed {seed} failed: {error}");
        }
    }
    let error = anyhow!("{} of {} seeds failed", failures.len(), results.len());
    if failures.iter().all(|e| e.is_bad_input()) {
        Err(bad(error))
    } else {
        Err(error.into())
    }
}

/// Why one seed of a run failed: training or scoring it, or writing its learning curve.
#[derive(Debug, thiserror::Error)]
enum SeedFailure {
    #[error(transparent)]
    Agent(#[from] AgentError),
    #[error(transparent)]
    Output(#[from] OutputError),
}

impl SeedFailure {
    fn is_bad_input(&self) -> bool {
        matches!(self, Self::Agent(e) if e.is_bad_input())
    }
}

/// Trains `stack` as one stack, then scores each seed.
fn train_seeds(
    stack: &[SeedRun],
    bar: &ProgressBar,
    eval_runs: u32,
    eval_seed: u64,
) -> Vec<Result<SeedResult, SeedFailure>> {
    let mut specs = Vec::with_capacity(stack.len());
    let mut ready = Vec::with_capacity(stack.len());
    for run in stack {
        let prepared = std::fs::create_dir_all(&run.dir)
            .map_err(|source| AgentError::Read {
                path: run.dir.clone(),
                source,
            })
            .and_then(|()| {
                boxpush_files::write_bytes(&run.dir.join("config.yaml"), run.config_yaml.as_bytes())
                    .map_err(AgentError::from)
            });
        ready.push(prepared);
        specs.push(RunSpec {
            world: run.config.world(),
            dqn: run.config.dqn(),
            trainer: run.config.trainer(),
            seed: run.seed,
            run_dir: &run.dir,
            config_yaml: &run.config_yaml,
            resume: run.resume_from.is_some(),
        });
    }
    if let Some(Err(_)) = ready.iter().find(|r| r.is_err()) {
        return ready
            .into_iter()
            .map(|r| {
                r.and_then(|()| {
                    Err(AgentError::Stack(
                        "not trained: another seed of its stack could not start".to_owned(),
                    ))
                })
                .map_err(SeedFailure::from)
            })
            .collect();
    }
    let outcomes = train_stack(&specs, &|| bar.inc(1));
    stack
        .iter()
        .zip(outcomes)
        .map(|(run, outcome)| score_seed(run, outcome?, eval_runs, eval_seed))
        .collect()
}

/// A trained seed's learning curve, greedy score and summary.
fn score_seed(
    run: &SeedRun,
    outcome: RunOutcome,
    eval_runs: u32,
    eval_seed: u64,
) -> Result<SeedResult, SeedFailure> {
    let config = &run.config;
    let returns: Vec<f64> = outcome.episodes.iter().map(|e| e.episode_return).collect();
    let successes: Vec<bool> = outcome.episodes.iter().map(|e| e.success).collect();
    plot_learning_curve(
        &run.dir.join("learning_curve.png"),
        &format!(
            "seed {}, team of {}: learning curve",
            run.seed,
            outcome.team.team_size()
        ),
        &returns,
        &successes,
    )?;
    let score = if eval_runs > 0 {
        let score = evaluate_greedy(
            &outcome.team,
            config.world(),
            eval_runs,
            eval_seed,
            &mut |_| {},
        )?;
        // For workflows that pick seeds by score (predict): what was measured, and whether
        // it meets the config's criterion.
        let file = GreedyScoreFile {
            eval_seed,
            runs: score.runs,
            score: score.fraction(),
            seed: run.seed,
            success_score: config.trainer().success_score,
            successes: score.successes,
            trained: score.fraction() >= config.trainer().success_score,
        };
        boxpush_files::write_bytes(&run.dir.join(GREEDY_SCORE_JSON), file.to_json().as_bytes())
            .map_err(AgentError::from)?;
        Some(score)
    } else {
        None
    };
    let recent = successes.len().min(100);
    let recent_success = successes[successes.len() - recent..]
        .iter()
        .filter(|&&s| s)
        .count() as f64
        / recent.max(1) as f64;
    Ok(SeedResult {
        seed: run.seed,
        episodes: outcome.episodes.len(),
        session_secs: outcome.session_secs,
        total_secs: outcome.total_train_secs,
        gradient_steps: outcome.gradient_steps,
        recent_success,
        score,
        resumed_from: outcome.resumed_from,
    })
}

fn score_text(score: &Score) -> String {
    let (lo, hi) = wilson_interval(score.fraction(), u64::from(score.runs));
    format!(
        "{:.1} % ({} of {}; 95 % CI {:.1}-{:.1} %)",
        100.0 * score.fraction(),
        score.successes,
        score.runs,
        100.0 * lo,
        100.0 * hi
    )
}

fn seed_line(r: &SeedResult) -> String {
    let resumed = r
        .resumed_from
        .map(|at| format!(", resumed at episode {at}"))
        .unwrap_or_default();
    let score = r
        .score
        .as_ref()
        .map(|s| format!(", greedy score {}", score_text(s)))
        .unwrap_or_default();
    format!(
        "seed {}: {} episodes in {:.1} s{resumed}{score}",
        r.seed, r.episodes, r.session_secs
    )
}

fn print_summary(
    results: &[(u64, Result<SeedResult, SeedFailure>)],
    wall_secs: f64,
    eval_runs: u32,
    success_score: f64,
) {
    println!(
        "{:>6}  {:>8}  {:>10}  {:>14}  {:>16}  {:>12}",
        "seed", "episodes", "train_secs", "gradient_steps", "last100_success", "greedy_score"
    );
    let mut trained = 0;
    let mut secs = Vec::new();
    for (seed, result) in results {
        match result {
            Ok(r) => {
                let score = r
                    .score
                    .map(|s| format!("{:.1} %", 100.0 * s.fraction()))
                    .unwrap_or_else(|| "-".to_owned());
                trained += usize::from(r.score.is_some_and(|s| s.fraction() >= success_score));
                secs.push(r.total_secs);
                println!(
                    "{:>6}  {:>8}  {:>10.1}  {:>14}  {:>14.1} %  {:>12}",
                    r.seed,
                    r.episodes,
                    r.total_secs,
                    r.gradient_steps,
                    100.0 * r.recent_success,
                    score
                );
            }
            Err(_) => println!("{seed:>6}  failed"),
        }
    }
    secs.sort_by(f64::total_cmp);
    if let Some(median) = secs.get(secs.len() / 2) {
        println!("training seconds per seed: median {median:.1} (wall {wall_secs:.1} s in all)");
    }
    if eval_runs > 0 {
        println!(
            "{trained} of {} seeds reached a greedy score >= {:.0} %",
            results.len(),
            100.0 * success_score
        );
    }
}
