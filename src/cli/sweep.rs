//! `boxpush sweep`: the brute-force verification (paper, Figs. 8 and 11), whose work is
//! `boxpush_sweep` (the folder it writes is described there). This module parses the
//! arguments, resolves the config and paths, shows the progress and prints.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::anyhow;
use boxpush_analyst::MAX_TEAM_SIZE;
use boxpush_config::TaskConfig;
use boxpush_sweep::{
    Cell, Outputs, Plan, Progress, Session, Settings, Shard, SweepError, FIGURE, SUMMARY_CSV,
    SWEEP_CSV, VERDICT_JSON, VERDICT_MD,
};
use clap::{Args, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};

use super::lists::{parse_list, parse_seeds, SeedList};
use super::{load_config, resolve_config, Failure};

/// Train every team size on every seed, score each greedily, and set the
/// scores beside the effective-entropy prediction (brute-force verification).
///
/// Each cell (team size, seed) is one `boxpush train` run of the config's
/// trainer with that team size, then `--eval-runs` greedy runs from random
/// initial regions (`--eval-seed`). A team size's score is the mean of its
/// seeds' scores; its 95 % interval is the Wilson interval for that mean
/// over the number of seeds (see docs/sweep.md). The prediction comes from
/// `--predict-report` (a `boxpush predict` or `boxpush analyze` report
/// folder); without one the effective-entropy curve at the config's
/// `paper_threshold_deg` is used and the verdict says so.
///
/// Finished cells are kept in `<out-dir>/cells/`: running the same command
/// again continues a killed sweep. `--shard i/n` runs a fixed share of the
/// grid; `boxpush sweep merge` combines shards.
#[derive(Debug, Args)]
#[command(args_conflicts_with_subcommands = true)]
pub struct SweepArgs {
    #[command(subcommand)]
    command: Option<SweepCommand>,
    #[command(flatten)]
    run: SweepRunArgs,
}

#[derive(Debug, Subcommand)]
enum SweepCommand {
    Merge(MergeArgs),
}

#[derive(Debug, Args)]
struct SweepRunArgs {
    /// Task config (ROS 2 parameter file) [default: config/strong.yaml].
    #[arg(long)]
    config: Option<PathBuf>,
    /// Team sizes: `N` (that one), `A..B` (A to B, both included; `A..=B` is the
    /// same) or a comma list of those, e.g. `1..10,15`; run in ascending order.
    #[arg(long, value_parser = parse_teams, default_value = "1..20")]
    teams: TeamList,
    /// Seeds: `N` (that one), `A..B` (A to B, both included; `A..=B` is the same)
    /// or a comma list of those: `0..99` is 100 seeds [default: 0 to the config's
    /// trainer.seeds - 1].
    #[arg(long, value_parser = parse_seeds)]
    seeds: Option<SeedList>,
    /// Run only shard i of n (0 <= i < n): the cells whose index in the
    /// team-major grid is i modulo n.
    #[arg(long, value_parser = parse_shard)]
    shard: Option<Shard>,
    /// Threads, each training one stack at a time [default: available
    /// cores].
    #[arg(long)]
    jobs: Option<usize>,
    /// Seeds of one team size trained together as one stack (a seed's
    /// result does not depend on its stack) [default: as many of the size's
    /// cells as keep a stack within 20 agents, the count of stacks a
    /// multiple of the jobs where it can be; larger stacks fall out of the
    /// CPU caches].
    #[arg(long)]
    stack: Option<usize>,
    /// Training episodes per cell [default: the config's trainer.episodes].
    #[arg(long)]
    episodes: Option<u32>,
    /// Greedy runs per trained team.
    #[arg(long, default_value_t = 100)]
    eval_runs: u32,
    /// Seed of the evaluation's initial regions (as `boxpush eval --seed`).
    #[arg(long, default_value_t = 0)]
    eval_seed: u64,
    /// Folder of a predict report (report.json, entropy.csv)
    /// [default: runs/predict/<config stem>/report if it exists].
    #[arg(long)]
    predict_report: Option<PathBuf>,
    /// Published scores to draw over the measured ones: a CSV whose first column is the
    /// team size and each further column one series of scores in 0..1 (named by its
    /// header; `#` lines are comments), e.g. docs/results/authors_success_rate.csv.
    #[arg(long)]
    reference: Option<PathBuf>,
    /// Output folder [default: runs/sweep/<config stem>].
    #[arg(long)]
    out_dir: Option<PathBuf>,
}

/// Combine the folders of several `boxpush sweep --shard` runs: checks that
/// they are shards of one sweep, copies their cells into --out-dir and
/// writes the CSVs, the figure and the verdict there.
#[derive(Debug, Args)]
struct MergeArgs {
    /// The shards' output folders.
    #[arg(required = true)]
    shards: Vec<PathBuf>,
    /// Where the merged sweep goes (may be one of the shards' folders).
    #[arg(long)]
    out_dir: PathBuf,
    /// Folder of a predict report [default: runs/predict/<config stem>/report
    /// if it exists].
    #[arg(long)]
    predict_report: Option<PathBuf>,
    /// Published scores to draw over the measured ones (as `boxpush sweep --reference`).
    #[arg(long)]
    reference: Option<PathBuf>,
}

// ---------------------------------------------------------------- arguments

/// Team sizes, ascending, distinct.
#[derive(Debug, Clone, PartialEq)]
struct TeamList(Vec<usize>);

fn parse_teams(text: &str) -> Result<TeamList, String> {
    let mut teams = parse_list(text, "team size")?;
    teams.sort_unstable();
    if let Some(bad) = teams.iter().find(|&&n| n < 1 || n > MAX_TEAM_SIZE as u64) {
        return Err(format!(
            "team size {bad} is out of range (1..={MAX_TEAM_SIZE})"
        ));
    }
    Ok(TeamList(teams.into_iter().map(|n| n as usize).collect()))
}

fn parse_shard(text: &str) -> Result<Shard, String> {
    let usage = "expected i/n with 0 <= i < n, e.g. 0/4 (Slurm: \
                 $SLURM_ARRAY_TASK_ID/$SLURM_ARRAY_TASK_COUNT)";
    let (i, n) = text
        .split_once('/')
        .ok_or_else(|| format!("`{text}`: {usage}"))?;
    let index: usize = i
        .trim()
        .parse()
        .map_err(|_| format!("`{text}`: `{i}` is not a shard index; {usage}"))?;
    let count: usize = n
        .trim()
        .parse()
        .map_err(|_| format!("`{text}`: `{n}` is not a shard count; {usage}"))?;
    if count == 0 {
        return Err(format!("`{text}`: the shard count must be at least 1"));
    }
    if index >= count {
        return Err(format!(
            "`{text}`: shard index {index} is not below the count {count} (shards are 0..{})",
            count - 1
        ));
    }
    Ok(Shard { index, count })
}

// ---------------------------------------------------------------- run

pub fn run(args: SweepArgs) -> Result<(), Failure> {
    match args.command {
        Some(SweepCommand::Merge(merge_args)) => merge(merge_args),
        None => run_sweep(args.run),
    }
}

/// The exit status of a sweep's error: 2 for the user's input, 1 otherwise.
fn failure(error: SweepError) -> Failure {
    if error.is_bad_input() {
        Failure::bad_input(error.into_error())
    } else {
        Failure::from(error.into_error())
    }
}

fn run_sweep(args: SweepRunArgs) -> Result<(), Failure> {
    let predict_report = args.predict_report.clone();
    let reference = args.reference.clone();
    let settings = settings(args)?;
    let references = match &reference {
        Some(path) => boxpush_sweep::read_references(path).map_err(failure)?,
        None => Vec::new(),
    };
    if let Some(dir) = &predict_report {
        // Refuse a bad report now, not after hours of training.
        boxpush_sweep::check_predict_report(dir).map_err(failure)?;
    }
    let plan = boxpush_sweep::plan(&settings).map_err(failure)?;
    if let Some((config, teams)) = plan.largest_stack() {
        super::check_stack_memory(config.dqn(), config.trainer(), teams, plan.concurrent())?;
    }
    print_plan(&plan, &settings);
    let session = run_with_bar(&plan);
    print_timing(&session.finished, session.wall_secs, plan.concurrent());
    let outputs = boxpush_sweep::finish(
        plan.out_dir(),
        plan.grid(),
        predict_report.as_deref(),
        &references,
    )
    .map_err(failure)?;
    report_outputs(plan.out_dir(), &outputs);
    let Some(error) = session.failure(plan.cells_to_train()) else {
        return Ok(());
    };
    for f in &session.failures {
        eprintln!(
            "boxpush: team {} seed {} failed: {}",
            f.team, f.seed, f.error
        );
    }
    Err(failure(error))
}

/// The library's settings from the arguments: the config with `--episodes`, the seeds
/// (default: the config's trainer.seeds), the jobs (default: the cores) and the folder.
fn settings(args: SweepRunArgs) -> Result<Settings, Failure> {
    let bad = |e: anyhow::Error| Failure::bad_input(e);
    let config_path = resolve_config(args.config);
    let mut config = load_config(&config_path)?;
    if let Some(episodes) = args.episodes {
        config.trainer.ros_parameters.episodes = episodes;
    }
    let config =
        TaskConfig::from_yaml(&config.to_yaml(), &config_path).map_err(Failure::bad_input)?;
    let config_stem = config_path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "config".to_owned());
    let seeds = args.seeds.map_or_else(
        || (0..u64::from(config.trainer().seeds)).collect(),
        |s| {
            let mut seeds = s.0;
            seeds.sort_unstable();
            seeds
        },
    );
    let jobs = match args.jobs {
        Some(0) => return Err(bad(anyhow!("--jobs must be at least 1"))),
        Some(j) => j,
        None => std::thread::available_parallelism().map_or(1, usize::from),
    };
    if args.stack == Some(0) {
        return Err(bad(anyhow!("--stack must be at least 1")));
    }
    if args.eval_runs == 0 {
        return Err(bad(anyhow!(
            "--eval-runs must be at least 1: the sweep measures scores"
        )));
    }
    let out_dir = args
        .out_dir
        .unwrap_or_else(|| super::default_out_dir("sweep", &config_path));
    Ok(Settings {
        config,
        config_stem,
        teams: args.teams.0,
        seeds,
        shard: args.shard.unwrap_or(Shard::ALL),
        jobs,
        stack: args.stack,
        eval_runs: args.eval_runs,
        eval_seed: args.eval_seed,
        out_dir,
    })
}

/// The cells that resume, then one line of what the session will do.
fn print_plan(plan: &Plan, settings: &Settings) {
    for (team, seed, at) in plan.resumed() {
        println!("team {team} seed {seed}: resuming at episode {at} from its checkpoint");
    }
    let grid = plan.grid();
    let shard = plan.shard();
    let todo_cells = plan.cells_to_train();
    let skipped = plan.shard_cells() - todo_cells;
    println!(
        "sweep {}: team sizes {:?} x {} seeds = {} cells{}; {} to train ({skipped} already \
         done) in {} stack(s), {} job(s), {} episodes per cell, {} greedy runs, kernels \
         {}",
        grid.config_stem,
        grid.teams,
        grid.seeds.len(),
        grid.teams.len() * grid.seeds.len(),
        if shard.count > 1 {
            format!(
                ", shard {}/{} holds {}",
                shard.index,
                shard.count,
                plan.shard_cells()
            )
        } else {
            String::new()
        },
        todo_cells,
        plan.stack_count(),
        plan.concurrent(),
        settings.config.trainer().episodes,
        grid.eval_runs,
        boxpush_agent::cpu::simd_level().label()
    );
}

/// The progress bar over the session's episodes, and a line per finished cell.
struct Bar {
    bar: ProgressBar,
    cells: usize,
}

impl Progress for Bar {
    fn episode(&self) {
        self.bar.inc(1);
    }

    fn cell_finished(&self, cell: &Cell, done: usize) {
        self.bar.set_message(format!("{done}/{} cells", self.cells));
        self.bar.suspend(|| {
            println!(
                "team {:>3} seed {:>3}: score {:>5.1} % ({} of {}), {} episodes, {:.1} s \
                 training, {:.2} s evaluation",
                cell.team_size,
                cell.seed,
                100.0 * cell.score,
                cell.successes,
                cell.runs,
                cell.episodes,
                cell.train_secs,
                cell.eval_secs
            );
        });
    }
}

/// Runs the plan under a progress bar, cleared once it is done.
fn run_with_bar(plan: &Plan) -> Session {
    let bar = ProgressBar::new(plan.episodes_to_train());
    bar.set_style(
        ProgressStyle::with_template(
            "{elapsed_precise} [{wide_bar}] {pos}/{len} episodes, {msg}, eta {eta}",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let cells = plan.cells_to_train();
    bar.set_message(format!("0/{cells} cells"));
    let progress = Bar { bar, cells };
    let session = plan.run(&progress);
    progress.bar.finish_and_clear();
    session
}

/// Where the time of this session's cells went.
fn print_timing(cells: &[Cell], wall: f64, jobs: usize) {
    if cells.is_empty() {
        println!("nothing to train: every cell of this shard is done");
        return;
    }
    let train: f64 = cells.iter().map(|c| c.train_secs).sum();
    let cpu: f64 = cells.iter().map(|c| c.train_cpu_secs).sum();
    let eval: f64 = cells.iter().map(|c| c.eval_secs).sum();
    println!(
        "{} cell(s) in {wall:.1} s wall with {jobs} job(s): {train:.1} s training ({cpu:.1} s of \
         it on a CPU), {eval:.1} s evaluation (thread-seconds; {:.0} % of {jobs} x wall); the \
         rest is outputs and idle jobs at the end",
        cells.len(),
        100.0 * (train + eval) / (wall * jobs as f64)
    );
    let mut by_team: BTreeMap<usize, (f64, f64, u64, usize)> = BTreeMap::new();
    for c in cells {
        let e = by_team.entry(c.team_size).or_default();
        e.0 += c.train_secs;
        e.1 += c.train_cpu_secs;
        e.2 += c.gradient_steps;
        e.3 += 1;
    }
    let line: Vec<String> = by_team
        .iter()
        .map(|(t, (secs, cpu, steps, n))| {
            format!(
                "{t}: {:.1} s wall, {:.1} s CPU ({:.2} ms CPU/gradient step)",
                secs / *n as f64,
                cpu / *n as f64,
                1000.0 * cpu / (*steps).max(1) as f64
            )
        })
        .collect();
    println!(
        "mean training seconds per cell by team size: {}",
        line.join(", ")
    );
}

/// What the outputs say: the verdict, or which cells are still missing.
fn report_outputs(dir: &Path, outputs: &Outputs) {
    match &outputs.verdict {
        Some(v) => {
            println!("verdict: {}", v.summary);
            println!("prediction from: {}", v.prediction.source);
            println!(
                "wrote {}/{{{SWEEP_CSV},{SUMMARY_CSV},{FIGURE},{VERDICT_MD},{VERDICT_JSON}}}",
                dir.display()
            );
        }
        None => {
            let first: Vec<String> = outputs
                .missing
                .iter()
                .take(3)
                .map(|(t, s)| format!("team {t} seed {s}"))
                .collect();
            println!(
                "{} cell(s) of the grid are not in {} yet (e.g. {}); the figure and verdict \
                 come once every shard is done (`boxpush sweep merge`)",
                outputs.missing.len(),
                dir.display(),
                first.join(", ")
            );
        }
    }
}

// ---------------------------------------------------------------- merge

fn merge(args: MergeArgs) -> Result<(), Failure> {
    let references = match &args.reference {
        Some(path) => boxpush_sweep::read_references(path).map_err(failure)?,
        None => Vec::new(),
    };
    let out = &args.out_dir;
    let merged = boxpush_sweep::merge_shards(&args.shards, out).map_err(failure)?;
    println!(
        "merged {} cell(s) of {} from {} folder(s) into {}",
        merged.cells.len(),
        merged.grid.teams.len() * merged.grid.seeds.len(),
        args.shards.len(),
        out.display()
    );
    let outputs = boxpush_sweep::write_outputs(
        out,
        &merged.grid,
        &merged.cells,
        args.predict_report.as_deref(),
        &references,
    )
    .map_err(failure)?;
    report_outputs(out, &outputs);
    outputs.require_complete().map_err(failure)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn team_lists_are_inclusive() {
        assert_eq!(parse_teams("1..20").map(|t| t.0.len()), Ok(20));
        assert_eq!(parse_teams("2..=4,7"), Ok(TeamList(vec![2, 3, 4, 7])));
        assert!(parse_teams("0..3").is_err());
        assert!(parse_teams("5..3").is_err());
        assert!(parse_teams("3,3").is_err());
        assert!(parse_teams("a").is_err());
    }

    #[test]
    fn shards() {
        assert_eq!(parse_shard("0/4"), Ok(Shard { index: 0, count: 4 }));
        assert!(parse_shard("4/4").is_err());
        assert!(parse_shard("1/0").is_err());
        assert!(parse_shard("1").is_err());
        assert!(parse_shard("-1/3").is_err());
    }
}
