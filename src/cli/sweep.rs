//! `boxpush sweep`: the brute-force verification (paper, Figs. 8 and 11).
//! Every team size is trained on every seed with the same trainer as
//! `boxpush train` and scored greedily; the scores per size are set beside
//! the effective-entropy prediction.
//!
//! A sweep is a grid of cells, one per (team size, seed). An output folder
//! holds:
//!
//! - `sweep.json`: the grid and the settings (config text, evaluation runs and
//!   seed): a later run into the same folder must have the same settings (its
//!   grid may differ: cells it shares with the folder are reused);
//! - `cells/team<N>__seed<S>.json`: one finished cell each, written
//!   atomically; a cell with a file is never trained again (resume);
//! - `runs/<config stem>__team<N>__seed<S>/`: the cell's training run (agent
//!   weights, episodes.csv, config.yaml; the checkpoint only while the cell
//!   is unfinished, so a killed cell continues from its last checkpoint);
//! - `sweep.csv` (one row per cell; depends only on the settings and seeds),
//!   `timing.csv` (seconds per cell), and, once every cell of the grid is
//!   there, `summary.csv` (per team size), `score_vs_team_size.png` and
//!   `verdict.md` / `verdict.json`.
//!
//! `--shard i/n` runs cell k of the grid (team-major order) when
//! k mod n = i; shards may share one folder or each have its own, and
//! `boxpush sweep merge` combines folders.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::Instant;

use anyhow::{anyhow, bail, Context};
use boxpush_agent::trainer::{default_stack_size, preflight, run_dir_name, train_stack};
use boxpush_agent::{evaluate_greedy, AgentError, RunOutcome, RunSpec, CHECKPOINT_FILE};
use boxpush_analyst::sweep_plot::{
    plot_sweep, SweepEntropyCurve, SweepFigure, SweepReference, SweepScorePoint,
};
use boxpush_analyst::{
    wilson_interval, EntropyTable, EntropyTableParams, ReportFile, MAX_TEAM_SIZE, REPORT_JSON,
};
use boxpush_config::TaskConfig;
use clap::{Args, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use serde::{Deserialize, Serialize};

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

/// Shard `index` of `count`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Shard {
    index: usize,
    count: usize,
}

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

// ---------------------------------------------------------------- files

/// The grid and settings of a sweep folder (`sweep.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Manifest {
    /// Layout version of the folder.
    format: u32,
    /// Stem of the config file (names run folders and the default predict report).
    config_stem: String,
    /// The resolved config every cell trains with (its trainer.team_size is
    /// replaced by the cell's).
    config_yaml: String,
    teams: Vec<usize>,
    seeds: Vec<u64>,
    eval_runs: u32,
    eval_seed: u64,
}

const MANIFEST: &str = "sweep.json";
const FORMAT: u32 = 1;
const CELLS: &str = "cells";
const SWEEP_CSV: &str = "sweep.csv";
const SWEEP_CSV_HEADER: &str =
    "team_size,seed,runs,successes,score,trained,episodes,last100_success,gradient_steps";
const TIMING_CSV: &str = "timing.csv";
const SUMMARY_CSV: &str = "summary.csv";
const SUMMARY_CSV_HEADER: &str = "team_size,seeds,mean_score,ci95_low,ci95_high,seeds_trained,\
                                  min_score,max_score,effective_entropy_bits";
const FIGURE: &str = "score_vs_team_size.png";
/// What the intervals are, for the figure and the verdict.
const INTERVAL: &str = "Wilson 95 % over seeds";

/// One finished cell (`cells/team<N>__seed<S>.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Cell {
    team_size: usize,
    seed: u64,
    runs: u32,
    successes: u32,
    score: f64,
    /// Score at least the config's trainer.success_score.
    trained: bool,
    episodes: usize,
    /// Share of the last 100 training episodes that reached the goal.
    last100_success: f64,
    gradient_steps: u64,
    /// Seconds of training (over all sessions of a resumed cell).
    train_secs: f64,
    /// Seconds of the greedy evaluation.
    eval_secs: f64,
    /// CPU seconds of the training thread in the session that finished the
    /// cell (Linux `/proc/thread-self/schedstat`; 0 where unreadable): with
    /// other work on the machine, wall seconds overstate the cost, this does not.
    #[serde(default)]
    train_cpu_secs: f64,
}

/// CPU seconds this thread has run so far (0 where the kernel does not say).
fn thread_cpu_secs() -> f64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|text| text.split_whitespace().next()?.parse::<u64>().ok())
        .map_or(0.0, |ns| ns as f64 * 1e-9)
}

impl Cell {
    /// Everything but the times, which differ from run to run.
    fn same_result(&self, other: &Cell) -> bool {
        let strip = |c: &Cell| Cell {
            train_secs: 0.0,
            eval_secs: 0.0,
            train_cpu_secs: 0.0,
            ..c.clone()
        };
        strip(self) == strip(other)
    }
}

fn cell_file(dir: &Path, team: usize, seed: u64) -> PathBuf {
    dir.join(CELLS)
        .join(format!("team{team:03}__seed{seed}.json"))
}

/// A sweep file (manifest or cell) as its type; errors name the file and the field.
fn read_json<T: for<'de> Deserialize<'de>>(path: &Path) -> anyhow::Result<T> {
    boxpush_files::read_json(path)
        .with_context(|| format!("{} is not a sweep file", path.display()))
}

fn write_json<T: Serialize>(path: &Path, value: &T) -> anyhow::Result<()> {
    let mut text = serde_json::to_string_pretty(value).context("serialising")?;
    text.push('\n');
    boxpush_files::write_bytes(path, text.as_bytes())
        .with_context(|| format!("writing {}", path.display()))
}

/// The cells of `grid` found in `dir`, by (team, seed).
fn read_cells(dir: &Path, grid: &Manifest) -> anyhow::Result<BTreeMap<(usize, u64), Cell>> {
    let mut cells = BTreeMap::new();
    for &team in &grid.teams {
        for &seed in &grid.seeds {
            let path = cell_file(dir, team, seed);
            if !path.exists() {
                continue;
            }
            let cell: Cell = read_json(&path)?;
            if (cell.team_size, cell.seed) != (team, seed) || cell.runs != grid.eval_runs {
                bail!(
                    "{} does not hold team {team}, seed {seed} with {} evaluation runs",
                    path.display(),
                    grid.eval_runs
                );
            }
            cells.insert((team, seed), cell);
        }
    }
    Ok(cells)
}

/// Names the first field in which two manifests differ.
fn manifest_difference(a: &Manifest, b: &Manifest) -> Option<&'static str> {
    if a.format != b.format {
        Some("the folder format")
    } else if a.config_yaml != b.config_yaml {
        Some("the config (or --episodes)")
    } else if a.teams != b.teams {
        Some("--teams")
    } else if a.seeds != b.seeds {
        Some("--seeds")
    } else if a.eval_runs != b.eval_runs {
        Some("--eval-runs")
    } else if a.eval_seed != b.eval_seed {
        Some("--eval-seed")
    } else if a.config_stem != b.config_stem {
        Some("the config file's name")
    } else {
        None
    }
}

// ---------------------------------------------------------------- statistics

/// A team size's scores over its seeds.
#[derive(Debug, Clone, Serialize)]
struct SizeSummary {
    team_size: usize,
    seeds: usize,
    mean_score: f64,
    ci95_low: f64,
    ci95_high: f64,
    seeds_trained: usize,
    min_score: f64,
    max_score: f64,
    #[serde(skip)]
    seed_scores: Vec<f64>,
}

fn summarise(grid: &Manifest, cells: &BTreeMap<(usize, u64), Cell>) -> Vec<SizeSummary> {
    grid.teams
        .iter()
        .map(|&team| {
            let scores: Vec<f64> = grid
                .seeds
                .iter()
                .filter_map(|&seed| cells.get(&(team, seed)))
                .map(|c| c.score)
                .collect();
            let trained = grid
                .seeds
                .iter()
                .filter_map(|&seed| cells.get(&(team, seed)))
                .filter(|c| c.trained)
                .count();
            let mean = scores.iter().sum::<f64>() / scores.len().max(1) as f64;
            let (low, high) = wilson_interval(mean, scores.len() as u64);
            SizeSummary {
                team_size: team,
                seeds: scores.len(),
                mean_score: mean,
                ci95_low: low,
                ci95_high: high,
                seeds_trained: trained,
                min_score: scores.iter().copied().fold(f64::INFINITY, f64::min),
                max_score: scores.iter().copied().fold(f64::NEG_INFINITY, f64::max),
                seed_scores: scores,
            }
        })
        .collect()
}

// ---------------------------------------------------------------- prediction

/// The predicted curve and optimum, and where they came from.
#[derive(Debug, Clone, Serialize)]
struct Prediction {
    /// "predict report" or "paper threshold (not measured)".
    source: String,
    /// The report folder read, or the one looked for.
    report_dir: String,
    /// Whether the threshold was measured (a report was read).
    measured: bool,
    threshold_deg: f64,
    optimal_team_size: usize,
    /// (team size, effective entropy bits).
    #[serde(skip)]
    curve: Vec<(usize, f64)>,
}

fn default_report_dir(stem: &str) -> PathBuf {
    PathBuf::from("runs/predict").join(stem).join("report")
}

/// Reads a predict report folder's report.json and entropy.csv.
fn read_report(dir: &Path) -> anyhow::Result<Prediction> {
    let path = dir.join(REPORT_JSON);
    let report: ReportFile = boxpush_files::read_json(&path)?;
    let (Some(optimal), Some(threshold)) = (report.optimal_team_size, report.threshold_deg) else {
        bail!(
            "{}: no prediction to compare: {}",
            path.display(),
            report.threshold_statement
        );
    };
    let optimal = optimal as u64;
    let csv_path = dir.join("entropy.csv");
    let text = std::fs::read_to_string(&csv_path)
        .with_context(|| format!("reading {}", csv_path.display()))?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or_default().split(',').collect();
    let column = |name: &str| {
        header
            .iter()
            .position(|h| h.trim() == name)
            .ok_or_else(|| anyhow!("{}: no `{name}` column", csv_path.display()))
    };
    let (n_col, ee_col) = (column("team_size")?, column("effective_entropy_bits")?);
    let mut curve = Vec::new();
    for (i, line) in lines.enumerate().filter(|(_, l)| !l.trim().is_empty()) {
        let fields: Vec<&str> = line.split(',').collect();
        let bad = || {
            anyhow!(
                "{} line {}: unreadable row `{line}`",
                csv_path.display(),
                i + 2
            )
        };
        let n: usize = fields
            .get(n_col)
            .and_then(|f| f.trim().parse().ok())
            .ok_or_else(bad)?;
        let ee: f64 = fields
            .get(ee_col)
            .and_then(|f| f.trim().parse().ok())
            .filter(|x: &f64| x.is_finite())
            .ok_or_else(bad)?;
        curve.push((n, ee));
    }
    if curve.is_empty() {
        bail!("{} has no rows", csv_path.display());
    }
    Ok(Prediction {
        source: "predict report (measured threshold)".to_owned(),
        report_dir: dir.display().to_string(),
        measured: true,
        threshold_deg: threshold,
        optimal_team_size: optimal as usize,
        curve,
    })
}

/// The prediction: the given report (which must be readable), else the
/// default report if there is one, else the entropy curve at the config's
/// paper threshold, labelled as such.
fn prediction(
    given: Option<&Path>,
    stem: &str,
    config: &TaskConfig,
) -> Result<Prediction, Failure> {
    if let Some(dir) = given {
        return read_report(dir)
            .with_context(|| format!("--predict-report {}", dir.display()))
            .map_err(Failure::bad_input);
    }
    let default = default_report_dir(stem);
    if default.join("report.json").exists() {
        return read_report(&default).map_err(Failure::from);
    }
    let threshold = config.entropy().paper_threshold_deg;
    let params = EntropyTableParams::from_config(
        config.entropy(),
        config.world().unit_rotation_deg(),
        threshold,
    );
    let table = EntropyTable::compute(&params).map_err(Failure::bad_input)?;
    Ok(Prediction {
        source: format!(
            "paper threshold {threshold} deg from the config (NOT measured: no predict report \
             at {})",
            default.display()
        ),
        report_dir: default.display().to_string(),
        measured: false,
        threshold_deg: threshold,
        optimal_team_size: table.optimal_team_size().team_size,
        curve: table
            .rows()
            .iter()
            .map(|r| (r.team_size, r.effective_entropy_bits))
            .collect(),
    })
}

// ---------------------------------------------------------------- verdict

#[derive(Debug, Clone, Serialize)]
struct Verdict {
    prediction: Prediction,
    interval: &'static str,
    seeds: usize,
    eval_runs: u32,
    /// The smallest team size with the highest mean score.
    measured_best: usize,
    measured_best_score: f64,
    measured_best_ci95: (f64, f64),
    /// Every size with the highest mean score.
    tied_best: Vec<usize>,
    /// Sizes whose interval overlaps the best size's.
    indistinguishable_from_best: Vec<usize>,
    /// The predicted size's score, if it was swept.
    predicted_score: Option<f64>,
    predicted_ci95: Option<(f64, f64)>,
    /// Best mean minus the predicted size's mean, score points (0..=1).
    score_gap: Option<f64>,
    /// |best - predicted|, team sizes.
    size_gap: usize,
    /// Predicted size within the best size's interval overlap.
    agree: Option<bool>,
    /// False when so few seeds were run that the intervals of 0 % and
    /// 100 % overlap (3 seeds or fewer at 95 %): then "agree" says nothing.
    decisive: bool,
    summary: String,
}

fn verdict(grid: &Manifest, sizes: &[SizeSummary], prediction: Prediction) -> Verdict {
    let top = sizes
        .iter()
        .map(|s| s.mean_score)
        .fold(f64::NEG_INFINITY, f64::max);
    let tied: Vec<usize> = sizes
        .iter()
        .filter(|s| s.mean_score == top)
        .map(|s| s.team_size)
        .collect();
    let best = sizes
        .iter()
        .find(|s| s.mean_score == top)
        .cloned()
        .unwrap_or_else(|| sizes[0].clone());
    let overlapping: Vec<usize> = sizes
        .iter()
        .filter(|s| s.ci95_high >= best.ci95_low)
        .map(|s| s.team_size)
        .collect();
    let predicted = prediction.optimal_team_size;
    let at = sizes.iter().find(|s| s.team_size == predicted);
    let agree = at.map(|_| overlapping.contains(&predicted));
    let seeds = sizes.iter().map(|s| s.seeds).min().unwrap_or(0);
    let decisive = wilson_interval(1.0, seeds as u64).0 > wilson_interval(0.0, seeds as u64).1;
    let pct = |x: f64| format!("{:.0} %", 100.0 * x);
    let ci = |s: &SizeSummary| format!("{}-{}", pct(s.ci95_low), pct(s.ci95_high));
    let summary = match at {
        None => format!(
            "predicted optimum {predicted} was not swept (team sizes {:?}); measured best {} \
             ({}, {INTERVAL} {}); cannot compare",
            grid.teams,
            best.team_size,
            pct(best.mean_score),
            ci(&best)
        ),
        Some(p) => format!(
            "predicted optimum {predicted} scores {} ({INTERVAL} {}); measured best {} scores {} \
             ({}){}; {}: the prediction is {} size(s) and {:.0} score points from the best",
            pct(p.mean_score),
            ci(p),
            best.team_size,
            pct(best.mean_score),
            ci(&best),
            if tied.len() > 1 {
                format!(" (tied at the top: {tied:?})")
            } else {
                String::new()
            },
            if overlapping.contains(&predicted) {
                "AGREE within the 95 % intervals"
            } else {
                "DISAGREE: the intervals do not overlap"
            },
            best.team_size.abs_diff(predicted),
            100.0 * (best.mean_score - p.mean_score)
        ),
    };
    let summary = if decisive {
        summary
    } else {
        format!(
            "{summary}. NOT DECISIVE: with {seeds} seed(s) per size even 0 % and 100 % have \
             overlapping intervals, so no size can be told from another; run at least 4 seeds"
        )
    };
    Verdict {
        decisive,
        interval: INTERVAL,
        seeds: grid.seeds.len(),
        eval_runs: grid.eval_runs,
        measured_best: best.team_size,
        measured_best_score: best.mean_score,
        measured_best_ci95: (best.ci95_low, best.ci95_high),
        tied_best: tied,
        indistinguishable_from_best: overlapping,
        predicted_score: at.map(|s| s.mean_score),
        predicted_ci95: at.map(|s| (s.ci95_low, s.ci95_high)),
        score_gap: at.map(|s| best.mean_score - s.mean_score),
        size_gap: best.team_size.abs_diff(predicted),
        agree,
        summary,
        prediction,
    }
}

fn verdict_markdown(grid: &Manifest, sizes: &[SizeSummary], v: &Verdict) -> String {
    let mut md = String::new();
    let _ = writeln!(md, "# Sweep verdict: {}\n", grid.config_stem);
    let _ = writeln!(md, "{}\n", v.summary);
    let _ = writeln!(
        md,
        "- prediction: optimum **{}** at threshold {} deg, from {}",
        v.prediction.optimal_team_size, v.prediction.threshold_deg, v.prediction.source
    );
    let _ = writeln!(
        md,
        "- measured best: **{}** ({:.0} %, {} {:.0}-{:.0} %); tied at the top: {:?}; \
         intervals overlapping the best's: {:?}",
        v.measured_best,
        100.0 * v.measured_best_score,
        INTERVAL,
        100.0 * v.measured_best_ci95.0,
        100.0 * v.measured_best_ci95.1,
        v.tied_best,
        v.indistinguishable_from_best
    );
    let _ = writeln!(
        md,
        "- {} seeds per size ({:?}), {} greedy runs per trained team (eval seed {})\n",
        grid.seeds.len(),
        grid.seeds,
        grid.eval_runs,
        grid.eval_seed
    );
    let ee: BTreeMap<usize, f64> = v.prediction.curve.iter().copied().collect();
    let _ = writeln!(
        md,
        "| team size | mean score | 95 % interval | seeds >= success_score | seed scores | EE (bits) |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|");
    for s in sizes {
        let seeds: Vec<String> = s
            .seed_scores
            .iter()
            .map(|x| format!("{:.0}", 100.0 * x))
            .collect();
        let _ = writeln!(
            md,
            "| {}{} | {:.0} % | {:.0}-{:.0} % | {} of {} | {} | {} |",
            s.team_size,
            if s.team_size == v.prediction.optimal_team_size {
                " (predicted)"
            } else if s.team_size == v.measured_best {
                " (best)"
            } else {
                ""
            },
            100.0 * s.mean_score,
            100.0 * s.ci95_low,
            100.0 * s.ci95_high,
            s.seeds_trained,
            s.seeds,
            seeds.join(" "),
            ee.get(&s.team_size)
                .map_or_else(|| "-".to_owned(), |b| format!("{b:.4}"))
        );
    }
    md
}

// ---------------------------------------------------------------- outputs

/// Reads a `--reference` CSV: a team-size column, then one column per series of scores
/// in 0..=1, named by the header; `#` lines and blank lines are skipped.
fn read_references(path: &Path) -> anyhow::Result<Vec<SweepReference>> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("--reference {}: cannot read", path.display()))?;
    let mut rows = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty() && !l.trim_start().starts_with('#'));
    let (_, header) = rows
        .next()
        .ok_or_else(|| anyhow!("--reference {}: no header line", path.display()))?;
    let names: Vec<&str> = header.split(',').map(str::trim).skip(1).collect();
    if names.is_empty() {
        bail!(
            "--reference {}: the header needs a team-size column and at least one series",
            path.display()
        );
    }
    let mut series: Vec<SweepReference> = names
        .iter()
        .map(|n| SweepReference {
            label: n.replace('_', " "),
            points: Vec::new(),
        })
        .collect();
    for (index, line) in rows {
        let at = || format!("--reference {} line {}", path.display(), index + 1);
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        if fields.len() != names.len() + 1 {
            bail!(
                "{}: {} fields, the header has {}",
                at(),
                fields.len(),
                names.len() + 1
            );
        }
        let team: usize = fields[0].parse().ok().filter(|&n| n >= 1).ok_or_else(|| {
            anyhow!(
                "{}: team size `{}` is not a whole number >= 1",
                at(),
                fields[0]
            )
        })?;
        for (s, field) in series.iter_mut().zip(&fields[1..]) {
            let score: f64 = field
                .parse()
                .ok()
                .filter(|v: &f64| (0.0..=1.0).contains(v))
                .ok_or_else(|| anyhow!("{}: score `{field}` is not a number in 0..1", at()))?;
            s.points.push((team, score));
        }
    }
    Ok(series)
}

/// The verdict (None while cells are missing) and the missing cells.
type Outputs = (Option<Verdict>, Vec<(usize, u64)>);

/// Writes sweep.csv and timing.csv for the cells present and, when the grid
/// is complete, summary.csv, the figure and the verdict. Returns the verdict
/// (None for an incomplete grid) and the missing cells.
fn write_outputs(
    dir: &Path,
    grid: &Manifest,
    cells: &BTreeMap<(usize, u64), Cell>,
    predict_report: Option<&Path>,
    references: &[SweepReference],
) -> Result<Outputs, Failure> {
    let mut csv = format!("{SWEEP_CSV_HEADER}\n");
    let mut timing = "team_size,seed,train_secs,train_cpu_secs,eval_secs\n".to_owned();
    for c in cells.values() {
        let _ = writeln!(
            csv,
            "{},{},{},{},{},{},{},{},{}",
            c.team_size,
            c.seed,
            c.runs,
            c.successes,
            c.score,
            c.trained,
            c.episodes,
            c.last100_success,
            c.gradient_steps
        );
        let _ = writeln!(
            timing,
            "{},{},{:.3},{:.3},{:.3}",
            c.team_size, c.seed, c.train_secs, c.train_cpu_secs, c.eval_secs
        );
    }
    let write = |name: &str, text: &str| -> anyhow::Result<()> {
        boxpush_files::write_bytes(&dir.join(name), text.as_bytes())
            .with_context(|| format!("writing {}", dir.join(name).display()))
    };
    write(SWEEP_CSV, &csv)?;
    write(TIMING_CSV, &timing)?;
    let missing: Vec<(usize, u64)> = grid
        .teams
        .iter()
        .flat_map(|&t| grid.seeds.iter().map(move |&s| (t, s)))
        .filter(|key| !cells.contains_key(key))
        .collect();
    if !missing.is_empty() {
        return Ok((None, missing));
    }

    let config = TaskConfig::from_yaml(&grid.config_yaml, &dir.join(MANIFEST))
        .map_err(Failure::bad_input)?;
    let prediction = prediction(predict_report, &grid.config_stem, &config)?;
    let sizes = summarise(grid, cells);
    let ee: BTreeMap<usize, f64> = prediction.curve.iter().copied().collect();
    let mut summary = format!("{SUMMARY_CSV_HEADER}\n");
    for s in &sizes {
        let _ = writeln!(
            summary,
            "{},{},{},{},{},{},{},{},{}",
            s.team_size,
            s.seeds,
            s.mean_score,
            s.ci95_low,
            s.ci95_high,
            s.seeds_trained,
            s.min_score,
            s.max_score,
            ee.get(&s.team_size)
                .map_or_else(String::new, |b| b.to_string())
        );
    }
    write(SUMMARY_CSV, &summary)?;
    let v = verdict(grid, &sizes, prediction);
    let figure = SweepFigure {
        title: format!(
            "{}: performance score against team size ({} seeds, {} greedy runs each)",
            grid.config_stem,
            grid.seeds.len(),
            grid.eval_runs
        ),
        scores: sizes
            .iter()
            .map(|s| SweepScorePoint {
                team_size: s.team_size,
                mean: s.mean_score,
                low: s.ci95_low,
                high: s.ci95_high,
                seed_scores: s.seed_scores.clone(),
            })
            .collect(),
        interval_label: INTERVAL.to_owned(),
        entropy: Some(SweepEntropyCurve {
            label: format!(
                "effective entropy, threshold {} deg{}",
                v.prediction.threshold_deg,
                if v.prediction.measured {
                    " (predict report)"
                } else {
                    " (paper's, not measured)"
                }
            ),
            points: v.prediction.curve.clone(),
            optimum: v.prediction.optimal_team_size,
        }),
        best: v.measured_best,
        references: references.to_vec(),
    };
    plot_sweep(&dir.join(FIGURE), &figure).context("drawing the figure")?;
    write("verdict.md", &verdict_markdown(grid, &sizes, &v))?;
    write_json(&dir.join("verdict.json"), &v)?;
    Ok((Some(v), missing))
}

fn report_outputs(dir: &Path, result: &Outputs) {
    match result {
        (Some(v), _) => {
            println!("verdict: {}", v.summary);
            println!("prediction from: {}", v.prediction.source);
            println!(
                "wrote {}/{{{SWEEP_CSV},{SUMMARY_CSV},{FIGURE},verdict.md,verdict.json}}",
                dir.display()
            );
        }
        (None, missing) => {
            let first: Vec<String> = missing
                .iter()
                .take(3)
                .map(|(t, s)| format!("team {t} seed {s}"))
                .collect();
            println!(
                "{} cell(s) of the grid are not in {} yet (e.g. {}); the figure and verdict \
                 come once every shard is done (`boxpush sweep merge`)",
                missing.len(),
                dir.display(),
                first.join(", ")
            );
        }
    }
}

// ---------------------------------------------------------------- run

pub fn run(args: SweepArgs) -> Result<(), Failure> {
    match args.command {
        Some(SweepCommand::Merge(merge_args)) => merge(merge_args),
        None => run_sweep(args.run),
    }
}

fn run_sweep(args: SweepRunArgs) -> Result<(), Failure> {
    let bad = |e: anyhow::Error| Failure::bad_input(e);
    let config_path = resolve_config(args.config);
    let mut config = load_config(&config_path)?;
    if let Some(episodes) = args.episodes {
        config.trainer.ros_parameters.episodes = episodes;
    }
    let config =
        TaskConfig::from_yaml(&config.to_yaml(), &config_path).map_err(Failure::bad_input)?;
    let stem = config_path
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
    let references = match &args.reference {
        Some(path) => read_references(path).map_err(bad)?,
        None => Vec::new(),
    };
    if let Some(dir) = &args.predict_report {
        // Refuse a bad report now, not after hours of training.
        read_report(dir)
            .with_context(|| format!("--predict-report {}", dir.display()))
            .map_err(bad)?;
    }
    let out_dir = args
        .out_dir
        .unwrap_or_else(|| super::default_out_dir("sweep", &config_path));
    let grid = Manifest {
        format: FORMAT,
        config_stem: stem.clone(),
        config_yaml: config.to_yaml(),
        teams: args.teams.0.clone(),
        seeds: seeds.clone(),
        // A world with one fixed start makes every greedy run the same run.
        eval_runs: boxpush_agent::evaluate::greedy_runs(config.world(), args.eval_runs),
        eval_seed: args.eval_seed,
    };
    let manifest_path = out_dir.join(MANIFEST);
    if manifest_path.exists() {
        // Cells are kept per (team, seed): another grid over the same settings reuses
        // the cells it shares with the folder's (e.g. more seeds later).
        let old: Manifest = read_json(&manifest_path).map_err(bad)?;
        let same_grid = Manifest {
            teams: grid.teams.clone(),
            seeds: grid.seeds.clone(),
            ..old
        };
        if let Some(field) = manifest_difference(&same_grid, &grid) {
            return Err(bad(anyhow!(
                "{} holds a sweep with other settings ({field} differs); use another --out-dir \
                 or delete it",
                out_dir.display()
            )));
        }
    }
    std::fs::create_dir_all(out_dir.join(CELLS))
        .with_context(|| format!("creating {}", out_dir.display()))?;
    write_json(&manifest_path, &grid)?;

    // The shard's cells, then those not yet done.
    let all: Vec<(usize, u64)> = grid
        .teams
        .iter()
        .flat_map(|&t| grid.seeds.iter().map(move |&s| (t, s)))
        .collect();
    let shard = args.shard.unwrap_or(Shard { index: 0, count: 1 });
    let mine: Vec<(usize, u64)> = all
        .iter()
        .enumerate()
        .filter(|(k, _)| k % shard.count == shard.index)
        .map(|(_, &cell)| cell)
        .collect();
    let done = read_cells(&out_dir, &grid)?;
    let mut todo: Vec<CellRun> = Vec::new();
    for &(team, seed) in &mine {
        if done.contains_key(&(team, seed)) {
            continue;
        }
        todo.push(CellRun::new(&config, &out_dir, &stem, team, seed).map_err(bad)?);
    }
    for cell in &mut todo {
        cell.resume_from = cell.preflight()?;
    }
    // Stacks: the cells of one team size, seeds ascending, at most --stack
    // each; the largest teams first, since they take longest, so the last
    // stacks of the session are short.
    let mut stacks: Vec<Vec<CellRun>> = Vec::new();
    let mut cells_of_size = std::collections::BTreeMap::<usize, usize>::new();
    for cell in &todo {
        *cells_of_size.entry(cell.team).or_default() += 1;
    }
    for cell in todo {
        let cap = args
            .stack
            .unwrap_or_else(|| default_stack_size(cell.team, cells_of_size[&cell.team], jobs));
        match stacks.last_mut() {
            Some(stack) if stack[0].team == cell.team && stack.len() < cap => stack.push(cell),
            _ => stacks.push(vec![cell]),
        }
    }
    stacks.sort_by_key(|stack| std::cmp::Reverse(stack[0].team));
    let concurrent = jobs.min(stacks.len()).max(1);
    if let Some(biggest) = stacks.iter().max_by_key(|s| s[0].team * s.len()) {
        let config = &biggest[0].config;
        super::check_stack_memory(config.dqn(), config.trainer(), biggest.len(), concurrent)?;
    }
    let todo_cells: usize = stacks.iter().map(Vec::len).sum();
    for cell in stacks.iter().flatten() {
        if let Some(at) = cell.resume_from {
            println!(
                "team {} seed {}: resuming at episode {at} from its checkpoint",
                cell.team, cell.seed
            );
        }
    }
    let skipped = mine.len() - todo_cells;
    println!(
        "sweep {stem}: team sizes {:?} x {} seeds = {} cells{}; {} to train ({skipped} already \
         done) in {} stack(s), {concurrent} job(s), {} episodes per cell, {} greedy runs, kernels \
         {}",
        grid.teams,
        grid.seeds.len(),
        all.len(),
        if shard.count > 1 {
            format!(
                ", shard {}/{} holds {}",
                shard.index,
                shard.count,
                mine.len()
            )
        } else {
            String::new()
        },
        todo_cells,
        stacks.len(),
        config.trainer().episodes,
        grid.eval_runs,
        boxpush_agent::cpu::simd_level().label()
    );

    let total: u64 = stacks
        .iter()
        .flatten()
        .map(|c| u64::from(config.trainer().episodes - c.resume_from.unwrap_or(0)))
        .sum();
    let bar = ProgressBar::new(total);
    bar.set_style(
        ProgressStyle::with_template(
            "{elapsed_precise} [{wide_bar}] {pos}/{len} episodes, {msg}, eta {eta}",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let cells_done = AtomicUsize::new(0);
    bar.set_message(format!("0/{todo_cells} cells"));
    let started = Instant::now();
    let next = AtomicUsize::new(0);
    let failures: Mutex<Vec<(usize, u64, AgentError)>> = Mutex::new(Vec::new());
    let finished: Mutex<Vec<Cell>> = Mutex::new(Vec::new());
    std::thread::scope(|scope| {
        for _ in 0..concurrent {
            scope.spawn(|| loop {
                let index = next.fetch_add(1, Ordering::SeqCst);
                let Some(stack) = stacks.get(index) else {
                    break;
                };
                let results = run_stack(stack, &out_dir, &grid, &bar);
                for (cell, result) in stack.iter().zip(results) {
                    match result {
                        Ok(result) => {
                            let n = cells_done.fetch_add(1, Ordering::SeqCst) + 1;
                            bar.set_message(format!("{n}/{todo_cells} cells"));
                            bar.suspend(|| {
                                println!(
                                    "team {:>3} seed {:>3}: score {:>5.1} % ({} of {}), {} \
                                     episodes, {:.1} s training, {:.2} s evaluation",
                                    result.team_size,
                                    result.seed,
                                    100.0 * result.score,
                                    result.successes,
                                    result.runs,
                                    result.episodes,
                                    result.train_secs,
                                    result.eval_secs
                                );
                            });
                            finished
                                .lock()
                                .unwrap_or_else(|e| e.into_inner())
                                .push(result);
                        }
                        Err(error) => failures
                            .lock()
                            .unwrap_or_else(|e| e.into_inner())
                            .push((cell.team, cell.seed, error)),
                    }
                }
            });
        }
    });
    bar.finish_and_clear();
    let wall = started.elapsed().as_secs_f64();
    let finished = finished.into_inner().unwrap_or_else(|e| e.into_inner());
    print_timing(&finished, wall, concurrent);

    let cells = read_cells(&out_dir, &grid)?;
    let result = write_outputs(
        &out_dir,
        &grid,
        &cells,
        args.predict_report.as_deref(),
        &references,
    )?;
    report_outputs(&out_dir, &result);
    let failures = failures.into_inner().unwrap_or_else(|e| e.into_inner());
    if failures.is_empty() {
        return Ok(());
    }
    for (team, seed, error) in &failures {
        eprintln!("boxpush: team {team} seed {seed} failed: {error}");
    }
    let error = anyhow!(
        "{} of {} cells failed; run the same command again to retry them",
        failures.len(),
        todo_cells
    );
    if failures.iter().all(|(_, _, e)| e.is_bad_input()) {
        Err(Failure::bad_input(error))
    } else {
        Err(error.into())
    }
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

/// One cell to train, resolved.
struct CellRun {
    team: usize,
    seed: u64,
    dir: PathBuf,
    config: TaskConfig,
    config_yaml: String,
    resume_from: Option<u32>,
}

impl CellRun {
    fn new(
        base: &TaskConfig,
        out_dir: &Path,
        stem: &str,
        team: usize,
        seed: u64,
    ) -> anyhow::Result<Self> {
        let mut config = base.clone();
        config.trainer.ros_parameters.team_size =
            u32::try_from(team).context("team size too large")?;
        let config = TaskConfig::from_yaml(&config.to_yaml(), Path::new(MANIFEST))
            .with_context(|| format!("team size {team}"))?;
        let config_yaml = format!(
            "# boxpush sweep: seed {seed}, team of {team}\n{}",
            config.to_yaml()
        );
        Ok(Self {
            team,
            seed,
            dir: run_dir_name(&out_dir.join("runs"), stem, team, seed),
            config,
            config_yaml,
            resume_from: None,
        })
    }

    fn spec(&self) -> RunSpec<'_> {
        RunSpec {
            world: self.config.world(),
            dqn: self.config.dqn(),
            trainer: self.config.trainer(),
            seed: self.seed,
            run_dir: &self.dir,
            config_yaml: &self.config_yaml,
            resume: true,
        }
    }

    /// Checks a half-trained cell's checkpoint before any work starts;
    /// returns the episode it resumes at.
    fn preflight(&self) -> Result<Option<u32>, Failure> {
        preflight(&self.spec()).map_err(|e| {
            if e.is_bad_input() {
                Failure::bad_input(e)
            } else {
                Failure::from(anyhow::Error::new(e))
            }
        })
    }

    /// Scores a trained cell and records it.
    fn finish(
        &self,
        outcome: RunOutcome,
        train_cpu_secs: f64,
        out_dir: &Path,
        grid: &Manifest,
    ) -> Result<Cell, AgentError> {
        boxpush_files::write_bytes(&self.dir.join("config.yaml"), self.config_yaml.as_bytes())?;
        let eval_started = Instant::now();
        let score = evaluate_greedy(
            &outcome.team,
            self.config.world(),
            grid.eval_runs,
            grid.eval_seed,
            &mut |_| {},
        )?;
        let eval_secs = eval_started.elapsed().as_secs_f64();
        let recent = outcome.episodes.len().min(100);
        let last100 = outcome.episodes[outcome.episodes.len() - recent..]
            .iter()
            .filter(|e| e.success)
            .count() as f64
            / recent.max(1) as f64;
        let cell = Cell {
            team_size: self.team,
            seed: self.seed,
            runs: score.runs,
            successes: score.successes,
            score: score.fraction(),
            trained: score.fraction() >= self.config.trainer().success_score,
            episodes: outcome.episodes.len(),
            last100_success: last100,
            gradient_steps: outcome.gradient_steps,
            train_secs: outcome.total_train_secs,
            eval_secs,
            train_cpu_secs,
        };
        let path = cell_file(out_dir, self.team, self.seed);
        let mut text = serde_json::to_string_pretty(&cell).unwrap_or_default();
        text.push('\n');
        boxpush_files::write_bytes(&path, text.as_bytes())?;
        // The cell is recorded: its checkpoint (mostly replay memory) is no longer needed.
        let checkpoint = self.dir.join(CHECKPOINT_FILE);
        if checkpoint.exists() {
            std::fs::remove_file(&checkpoint).map_err(|source| AgentError::Read {
                path: checkpoint,
                source,
            })?;
        }
        Ok(cell)
    }
}

/// Trains `stack`'s cells as one stack, then scores and records each.
fn run_stack(
    stack: &[CellRun],
    out_dir: &Path,
    grid: &Manifest,
    bar: &ProgressBar,
) -> Vec<Result<Cell, AgentError>> {
    let specs: Vec<RunSpec<'_>> = stack.iter().map(CellRun::spec).collect();
    let cpu_before = thread_cpu_secs();
    let outcomes = train_stack(&specs, &|| bar.inc(1));
    // Each cell is charged an equal share of the stack's CPU time.
    let cpu_share = (thread_cpu_secs() - cpu_before) / stack.len().max(1) as f64;
    stack
        .iter()
        .zip(outcomes)
        .map(|(cell, outcome)| cell.finish(outcome?, cpu_share, out_dir, grid))
        .collect()
}

// ---------------------------------------------------------------- merge

fn merge(args: MergeArgs) -> Result<(), Failure> {
    let bad = |e: anyhow::Error| Failure::bad_input(e);
    let references = match &args.reference {
        Some(path) => read_references(path).map_err(bad)?,
        None => Vec::new(),
    };
    let mut grid: Option<(PathBuf, Manifest)> = None;
    for dir in &args.shards {
        let manifest: Manifest = read_json(&dir.join(MANIFEST))
            .with_context(|| format!("{} is not a sweep folder", dir.display()))
            .map_err(bad)?;
        match &grid {
            None => grid = Some((dir.clone(), manifest)),
            Some((first, g)) => {
                if let Some(field) = manifest_difference(g, &manifest) {
                    return Err(bad(anyhow!(
                        "{} and {} are not shards of one sweep: {field} differs",
                        first.display(),
                        dir.display()
                    )));
                }
            }
        }
    }
    let Some((_, grid)) = grid else {
        return Err(bad(anyhow!("no shard folder given")));
    };
    let mut cells: BTreeMap<(usize, u64), (PathBuf, Cell)> = BTreeMap::new();
    for dir in &args.shards {
        for (key, cell) in read_cells(dir, &grid).map_err(bad)? {
            if let Some((other, existing)) = cells.get(&key) {
                if !existing.same_result(&cell) {
                    return Err(bad(anyhow!(
                        "team {} seed {}: {} and {} disagree",
                        key.0,
                        key.1,
                        other.display(),
                        dir.display()
                    )));
                }
                continue;
            }
            cells.insert(key, (dir.clone(), cell));
        }
    }
    let out = &args.out_dir;
    if out.join(MANIFEST).exists() {
        let old: Manifest = read_json(&out.join(MANIFEST)).map_err(bad)?;
        if let Some(field) = manifest_difference(&old, &grid) {
            return Err(bad(anyhow!(
                "{} holds another sweep ({field} differs)",
                out.display()
            )));
        }
    }
    std::fs::create_dir_all(out.join(CELLS))
        .with_context(|| format!("creating {}", out.display()))?;
    write_json(&out.join(MANIFEST), &grid)?;
    for ((team, seed), (_, cell)) in &cells {
        write_json(&cell_file(out, *team, *seed), cell)?;
    }
    let cells: BTreeMap<(usize, u64), Cell> = cells.into_iter().map(|(k, (_, c))| (k, c)).collect();
    println!(
        "merged {} cell(s) of {} from {} folder(s) into {}",
        cells.len(),
        grid.teams.len() * grid.seeds.len(),
        args.shards.len(),
        out.display()
    );
    let result = write_outputs(
        out,
        &grid,
        &cells,
        args.predict_report.as_deref(),
        &references,
    )?;
    report_outputs(out, &result);
    if result.0.is_none() {
        return Err(anyhow!(
            "{} cell(s) are missing: run the shards that hold them, then merge again",
            result.1.len()
        )
        .into());
    }
    Ok(())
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
