//! Training a sweep's cells: [`plan`] checks the folder against the settings, writes
//! its manifest and lays out the cells still to train as stacks (the seeds of one team
//! size trained together); [`Plan::run`] trains the stacks on a pool of threads, then
//! scores and records each cell. A killed session loses at most each cell's episodes
//! since its last checkpoint.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use anyhow::{anyhow, Context};
use boxpush_agent::trainer::{
    default_stack_size, preflight, run_dir_name, run_stacks, train_stack,
};
use boxpush_agent::{evaluate_greedy, AgentError, RunOutcome, RunSpec, CHECKPOINT_FILE};
use boxpush_config::TaskConfig;

use crate::error::SweepError;
use crate::folder::{
    cell_file, manifest_difference, read_cells, read_json, write_json, Cell, Manifest, CELLS,
    FORMAT, MANIFEST,
};

/// Shard `index` of `count`: the cells whose index in the team-major grid is `index`
/// modulo `count`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    /// Which shard, `0..count`.
    pub index: usize,
    /// How many shards.
    pub count: usize,
}

impl Shard {
    /// The whole grid.
    pub const ALL: Shard = Shard { index: 0, count: 1 };
}

/// What a sweep session is asked to do, resolved by the command line.
#[derive(Debug, Clone)]
pub struct Settings {
    /// The config every cell trains with (its team size replaced by the cell's).
    pub config: TaskConfig,
    /// Stem of the config file (names run folders and the default predict report).
    pub config_stem: String,
    /// Team sizes, ascending, distinct.
    pub teams: Vec<usize>,
    /// Seeds, ascending, distinct.
    pub seeds: Vec<u64>,
    /// The share of the grid this session trains.
    pub shard: Shard,
    /// Threads, each training one stack at a time (at least 1).
    pub jobs: usize,
    /// Seeds of one team size per stack [default: `default_stack_size`].
    pub stack: Option<usize>,
    /// Greedy runs per trained team (at least 1).
    pub eval_runs: u32,
    /// Seed of the evaluation's initial regions.
    pub eval_seed: u64,
    /// The sweep folder.
    pub out_dir: PathBuf,
}

/// Reports a session's progress as it happens (from the training threads).
pub trait Progress: Sync {
    /// One training episode of some cell has finished.
    fn episode(&self);
    /// `cell` is trained, scored and recorded, the `done`th of the session's cells.
    fn cell_finished(&self, cell: &Cell, done: usize);
}

/// A cell that could not be trained or recorded.
#[derive(Debug)]
pub struct CellFailure {
    /// Team size.
    pub team: usize,
    /// Training seed.
    pub seed: u64,
    /// What went wrong.
    pub error: AgentError,
}

/// What a session did.
#[derive(Debug)]
pub struct Session {
    /// The cells it trained and recorded, in the order they finished.
    pub finished: Vec<Cell>,
    /// The cells that failed.
    pub failures: Vec<CellFailure>,
    /// Wall seconds of the training.
    pub wall_secs: f64,
}

impl Session {
    /// An error when any cell failed (bad input when every failure was): running the
    /// same command again retries them. `planned` is the count of cells the session had
    /// to train.
    pub fn failure(&self, planned: usize) -> Option<SweepError> {
        if self.failures.is_empty() {
            return None;
        }
        let error = anyhow!(
            "{} of {} cells failed; run the same command again to retry them",
            self.failures.len(),
            planned
        );
        Some(if self.failures.iter().all(|f| f.error.is_bad_input()) {
            SweepError::BadInput(error)
        } else {
            SweepError::Failed(error)
        })
    }
}

/// A session's work, laid out: the grid and the stacks of cells still to train.
pub struct Plan {
    grid: Manifest,
    out_dir: PathBuf,
    shard: Shard,
    shard_cells: usize,
    stacks: Vec<Vec<CellRun>>,
    concurrent: usize,
}

/// Checks `settings` against the folder's manifest (if it has one), writes the
/// manifest, and lays out the shard's cells that have no result yet, checking each
/// half-trained cell's checkpoint.
pub fn plan(settings: &Settings) -> Result<Plan, SweepError> {
    if settings.jobs == 0 || settings.stack == Some(0) || settings.eval_runs == 0 {
        return Err(SweepError::bad_input(anyhow!(
            "a sweep needs at least one job, one seed per stack and one evaluation run"
        )));
    }
    let out_dir = &settings.out_dir;
    let grid = Manifest {
        format: FORMAT,
        config_stem: settings.config_stem.clone(),
        config_yaml: settings.config.to_yaml(),
        teams: settings.teams.clone(),
        seeds: settings.seeds.clone(),
        // A world with one fixed start makes every greedy run the same run.
        eval_runs: boxpush_agent::evaluate::greedy_runs(
            settings.config.world(),
            settings.eval_runs,
        ),
        eval_seed: settings.eval_seed,
    };
    check_folder(out_dir, &grid)?;
    std::fs::create_dir_all(out_dir.join(CELLS))
        .with_context(|| format!("creating {}", out_dir.display()))?;
    write_json(&out_dir.join(MANIFEST), &grid)?;

    let shard = settings.shard;
    let mine: Vec<(usize, u64)> = grid
        .cell_keys()
        .into_iter()
        .enumerate()
        .filter(|(k, _)| k % shard.count == shard.index)
        .map(|(_, cell)| cell)
        .collect();
    let done = read_cells(out_dir, &grid)?;
    let mut todo: Vec<CellRun> = Vec::new();
    for &(team, seed) in mine.iter().filter(|key| !done.contains_key(key)) {
        let cell = CellRun::new(settings, team, seed).map_err(SweepError::BadInput)?;
        todo.push(cell);
    }
    for cell in &mut todo {
        cell.resume_from = cell.preflight()?;
    }
    let stacks = stacks(todo, settings.stack, settings.jobs);
    let concurrent = settings.jobs.min(stacks.len()).max(1);
    Ok(Plan {
        grid,
        out_dir: out_dir.clone(),
        shard,
        shard_cells: mine.len(),
        stacks,
        concurrent,
    })
}

/// Refuses a folder that holds a sweep with other settings. Cells are kept per (team,
/// seed): another grid over the same settings reuses the cells it shares with the
/// folder's (e.g. more seeds later).
fn check_folder(out_dir: &Path, grid: &Manifest) -> Result<(), SweepError> {
    let manifest_path = out_dir.join(MANIFEST);
    if !manifest_path.exists() {
        return Ok(());
    }
    let old: Manifest = read_json(&manifest_path).map_err(SweepError::BadInput)?;
    let same_grid = Manifest {
        teams: grid.teams.clone(),
        seeds: grid.seeds.clone(),
        ..old
    };
    match manifest_difference(&same_grid, grid) {
        Some(field) => Err(SweepError::bad_input(anyhow!(
            "{} holds a sweep with other settings ({field} differs); use another --out-dir \
             or delete it",
            out_dir.display()
        ))),
        None => Ok(()),
    }
}

/// Stacks: the cells of one team size, seeds ascending, at most `stack` each (else
/// `default_stack_size`); the largest teams first, since they take longest, so the last
/// stacks of the session are short.
fn stacks(todo: Vec<CellRun>, stack: Option<usize>, jobs: usize) -> Vec<Vec<CellRun>> {
    let mut cells_of_size = BTreeMap::<usize, usize>::new();
    for cell in &todo {
        *cells_of_size.entry(cell.team).or_default() += 1;
    }
    let mut stacks: Vec<Vec<CellRun>> = Vec::new();
    for cell in todo {
        let cap =
            stack.unwrap_or_else(|| default_stack_size(cell.team, cells_of_size[&cell.team], jobs));
        match stacks.last_mut() {
            Some(stack) if stack[0].team == cell.team && stack.len() < cap => stack.push(cell),
            _ => stacks.push(vec![cell]),
        }
    }
    stacks.sort_by_key(|stack| std::cmp::Reverse(stack[0].team));
    stacks
}

impl Plan {
    /// The sweep's grid and settings, as written to its manifest.
    pub fn grid(&self) -> &Manifest {
        &self.grid
    }

    /// The sweep folder.
    pub fn out_dir(&self) -> &Path {
        &self.out_dir
    }

    /// The share of the grid this session trains.
    pub fn shard(&self) -> Shard {
        self.shard
    }

    /// Cells of the grid in this session's shard.
    pub fn shard_cells(&self) -> usize {
        self.shard_cells
    }

    /// Cells this session trains.
    pub fn cells_to_train(&self) -> usize {
        self.stacks.iter().map(Vec::len).sum()
    }

    /// Stacks this session trains.
    pub fn stack_count(&self) -> usize {
        self.stacks.len()
    }

    /// Stacks trained at once.
    pub fn concurrent(&self) -> usize {
        self.concurrent
    }

    /// The stack that needs the most memory: its cells' config and its count of teams.
    pub fn largest_stack(&self) -> Option<(&TaskConfig, usize)> {
        self.stacks
            .iter()
            .max_by_key(|s| s[0].team * s.len())
            .map(|s| (&s[0].config, s.len()))
    }

    /// (team, seed, episode) of each cell that resumes from its checkpoint.
    pub fn resumed(&self) -> Vec<(usize, u64, u32)> {
        self.stacks
            .iter()
            .flatten()
            .filter_map(|c| c.resume_from.map(|at| (c.team, c.seed, at)))
            .collect()
    }

    /// Training episodes this session runs, over all its cells.
    pub fn episodes_to_train(&self) -> u64 {
        self.stacks
            .iter()
            .flatten()
            .map(|c| u64::from(c.config.trainer().episodes - c.resume_from.unwrap_or(0)))
            .sum()
    }

    /// Trains every stack, `concurrent` at a time, then scores and records each cell.
    pub fn run(&self, progress: &dyn Progress) -> Session {
        let started = Instant::now();
        let cells_done = AtomicUsize::new(0);
        let per_stack = run_stacks(&self.stacks, self.concurrent, |stack| {
            let results = run_stack(stack, &self.out_dir, &self.grid, progress);
            let outcomes = stack.iter().zip(results).map(|(cell, result)| {
                result
                    .inspect(|finished| {
                        let n = cells_done.fetch_add(1, Ordering::SeqCst) + 1;
                        progress.cell_finished(finished, n);
                    })
                    .map_err(|error| CellFailure {
                        team: cell.team,
                        seed: cell.seed,
                        error,
                    })
            });
            outcomes.collect::<Vec<_>>()
        });
        let (mut finished, mut failures) = (Vec::new(), Vec::new());
        for outcome in per_stack.into_iter().flatten() {
            match outcome {
                Ok(cell) => finished.push(cell),
                Err(failure) => failures.push(failure),
            }
        }
        Session {
            finished,
            failures,
            wall_secs: started.elapsed().as_secs_f64(),
        }
    }
}

/// CPU seconds this thread has run so far (0 where the kernel does not say).
fn thread_cpu_secs() -> f64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|text| text.split_whitespace().next()?.parse::<u64>().ok())
        .map_or(0.0, |ns| ns as f64 * 1e-9)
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
    fn new(settings: &Settings, team: usize, seed: u64) -> anyhow::Result<Self> {
        let mut config = settings.config.clone();
        config.trainer.ros_parameters.team_size =
            u32::try_from(team).context("team size too large")?;
        let config = TaskConfig::from_yaml(&config.to_yaml(), Path::new(MANIFEST))
            .with_context(|| format!("team size {team}"))?;
        let config_yaml = format!(
            "# boxpush sweep: seed {seed}, team of {team}\n{}",
            config.to_yaml()
        );
        let runs = settings.out_dir.join("runs");
        Ok(Self {
            team,
            seed,
            dir: run_dir_name(&runs, &settings.config_stem, team, seed),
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
    fn preflight(&self) -> Result<Option<u32>, SweepError> {
        preflight(&self.spec()).map_err(|e| {
            if e.is_bad_input() {
                SweepError::bad_input(e)
            } else {
                SweepError::Failed(anyhow::Error::new(e))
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
    progress: &dyn Progress,
) -> Vec<Result<Cell, AgentError>> {
    let specs: Vec<RunSpec<'_>> = stack.iter().map(CellRun::spec).collect();
    let cpu_before = thread_cpu_secs();
    let outcomes = train_stack(&specs, &|| progress.episode());
    // Each cell is charged an equal share of the stack's CPU time.
    let cpu_share = (thread_cpu_secs() - cpu_before) / stack.len().max(1) as f64;
    stack
        .iter()
        .zip(outcomes)
        .map(|(cell, outcome)| cell.finish(outcome?, cpu_share, out_dir, grid))
        .collect()
}
