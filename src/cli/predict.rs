//! `boxpush predict`: the paper's method as one command, in four phases, each a `boxpush`
//! command run as a child process so that every phase is also something a user can run
//! alone:
//!
//! 1. `train` the large team on K seeds;
//! 2. keep the seeds whose `greedy_score.json` meets `trainer.success_score`;
//! 3. `launch --record` each kept team greedily through the ROS 2 node set (one bag per
//!    seed);
//! 4. `analyze` all the bags together (each bag one source: repeats of a run within it
//!    fold), with the bootstrap over seeds and runs;
//!
//! then writes `report.md` and `predict.json` beside the analysis's files.

use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::time::Instant;

use anyhow::{anyhow, Context as _};
use boxpush_agent::{GreedyScoreFile, GREEDY_SCORE_JSON};
use boxpush_analyst::action_map::MagnitudeCount;
use boxpush_analyst::analysis::{action_map_file_name, EFFECTIVE_ENTROPY_PNG};
use boxpush_analyst::bootstrap::{ThresholdBootstrap, BOOTSTRAP_JSON};
use boxpush_analyst::entropy::{EntropyTable, EntropyTableParams};
use boxpush_analyst::{ReportFile, REPORT_JSON};
use boxpush_config::TaskConfig;
use clap::Args;
use serde::Serialize;
use serde_json::Value;

use super::lists::{format_list, parse_seeds, SeedList};
use super::nodes::{absent_agent_steps, resolve_domain, ABSENT_AGENT_STEPS};
use super::{load_config, resolve_config, Failure, NEVER_CAME_UP_EXIT_CODE};
use boxpush_node::{parse_domain_id, ShutdownSignal, ShutdownSignals};

/// Tries per kept seed at `launch`, for a world that never comes up (exit status 3) or a
/// team member that ran absent.
const LAUNCH_ATTEMPTS: u32 = 3;

/// Checks that every agent of the launched team pushed at every step: the world's log
/// in `run_dir` must report no absent agent-steps.
fn full_team_ran(run_dir: &Path) -> Result<(), Failure> {
    let log_path = run_dir.join("logs").join("world.log");
    let log = std::fs::read_to_string(&log_path)
        .with_context(|| format!("reading the world's log {}", log_path.display()))?;
    match absent_agent_steps(&log) {
        Some(0) => Ok(()),
        Some(absent) => Err(Failure::team_incomplete(anyhow!(
            "the world counted {absent} absent agent-steps ({}): an agent did not push, so \
             the bag is not this team's",
            log_path.display()
        ))),
        None => Err(Failure::from(anyhow!(
            "{} has no closing summary (\"{ABSENT_AGENT_STEPS}...\"): the world did not finish",
            log_path.display()
        ))),
    }
}

/// Seeds trained by `--paper-scale` (paper, Sec. 4.2: 100 runs of the large team).
const PAPER_SEEDS: u32 = 100;

/// Predict the optimal team size from one large team's runs (paper, Sec. 4).
///
/// Phases, each with its progress: 1 train `trainer.team_size` agents on K seeds; 2 keep
/// the seeds whose greedy score is at least `trainer.success_score`; 3 run each kept team
/// greedily through the ROS 2 node set (`boxpush launch --record`); 4 analyse all the
/// recorded bags together: action maps, the threshold from the data, effective entropy per
/// team size, its argmax, and a bootstrap over seeds and runs. Writes OUT/report/
/// (report.md, predict.json, report.json, bootstrap.json, the maps, the entropy curve and
/// tables), OUT/train/ (one folder per seed) and OUT/runs/ (one launch and bag per kept
/// seed).
#[derive(Debug, Args)]
pub struct PredictArgs {
    /// Task config [default: config/strong.yaml].
    #[arg(long)]
    config: Option<PathBuf>,
    /// Seeds trained: `N` (that one), `A..B` (A to B, both included; `A..=B` is the
    /// same) or a comma list of those: `0..9` is 10 seeds [default: 0 to the config's
    /// trainer.seeds - 1].
    #[arg(long, value_parser = parse_seeds, conflicts_with = "paper_scale")]
    seeds: Option<SeedList>,
    /// The paper's scale: 100 seeds (training episodes stay the config's).
    #[arg(long)]
    paper_scale: bool,
    /// Greedy episodes each kept team runs through the node set. A greedy team repeats
    /// one run exactly, so a few show that it does; the repeats count once.
    #[arg(long, default_value_t = 5)]
    episodes: u64,
    /// Continue a stopped predict: seeds already trained are kept, unfinished ones
    /// continue from their checkpoints (the config must be the first run's).
    #[arg(long)]
    resume: bool,
    /// Bootstrap resamples for the stability of the threshold and the optimum.
    #[arg(long, default_value_t = 1000)]
    bootstrap: u32,
    /// The ROS 2 domain of the node-set runs [default: $ROS_DOMAIN_ID, else 0].
    #[arg(long, value_parser = parse_domain_id)]
    domain_id: Option<u16>,
    /// Output folder [default: runs/predict/<config stem>, with `_paper_scale` added for
    /// --paper-scale].
    #[arg(long)]
    out: Option<PathBuf>,
    /// Passed to each `launch`: seconds its world gets to come up. Shorter than launch's
    /// own 30 s: the nodes start in milliseconds (`boxpush-node`), and a world stuck in
    /// RustDDS#440 (about one launch in twelve here, docs/lockstep.md) costs predict this
    /// long before it launches that seed again.
    #[arg(long, default_value_t = 10.0, hide = true)]
    world_up_timeout_s: f64,
}

/// A trained seed's greedy score, and whether it met `trainer.success_score`.
#[derive(Debug, Serialize)]
struct SeedScore {
    seed: u64,
    greedy_score: f64,
    kept: bool,
}

/// `predict.json`: the run's own numbers, beside report.json's full analysis.
#[derive(Debug, Serialize)]
struct PredictSummary<'a> {
    config: String,
    team_size: u32,
    seeds_trained: u32,
    training_episodes: u32,
    success_score: f64,
    seeds: &'a [SeedScore],
    kept_seeds: Vec<u64>,
    episodes_per_seed: u64,
    runs_counted: u64,
    repeats_folded: u64,
    /// Whether the runs were enough to name a threshold; when not, the threshold and the
    /// optimum are `null` and `threshold_statement` says how many more runs are needed.
    threshold_determined: bool,
    threshold_statement: String,
    threshold_deg: Option<f64>,
    threshold_units: Option<u64>,
    optimal_team_size: Option<u64>,
    /// bootstrap.json as a JSON value (keys in name order), as predict.json has always held it.
    bootstrap: &'a Value,
    #[serde(skip)]
    stability: Option<&'a ThresholdBootstrap>,
    paper_threshold_deg: f64,
    optimum_at_paper_threshold: usize,
    phase_seconds: &'a PhaseSeconds,
}

#[derive(Debug, Default, Serialize)]
struct PhaseSeconds {
    train: f64,
    run: f64,
    analyse: f64,
    total: f64,
}

fn phase(number: u32, title: &str) {
    eprintln!("predict: [{number}/4] {title}");
}

/// The phases' child processes, run one at a time, each in its own process group so that
/// a terminal's Ctrl-C reaches it once: SIGINT or SIGTERM to predict is passed on to the
/// running child, which finishes its files (train its checkpoints, launch its bag), and
/// predict then stops with an error that says how to continue.
struct Children {
    runtime: tokio::runtime::Runtime,
    signals: ShutdownSignals,
}

impl Children {
    fn new() -> Result<Self, Failure> {
        let runtime = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .context("starting the async runtime")?;
        let signals = runtime
            .block_on(async { ShutdownSignals::install() })
            .map_err(anyhow::Error::from)?;
        Ok(Self { runtime, signals })
    }

    /// Runs `boxpush ARGS`; its output goes to `log` if given (a failure then quotes the
    /// log's end), else to predict's own.
    fn run(&mut self, what: &str, args: &[String], log: Option<&Path>) -> Result<(), Failure> {
        let exe = std::env::current_exe().context("finding the boxpush executable")?;
        self.run_program(exe, what, args, log)
    }

    /// Runs `boxpush-node ARGS` (the launches: no libtorch to load, one launch a seed).
    fn run_node(&mut self, what: &str, args: &[String], log: Option<&Path>) -> Result<(), Failure> {
        let exe = super::node_program()?;
        self.run_program(exe, what, args, log)
    }

    fn run_program(
        &mut self,
        exe: PathBuf,
        what: &str,
        args: &[String],
        log: Option<&Path>,
    ) -> Result<(), Failure> {
        let mut command = tokio::process::Command::new(exe);
        command.args(args).process_group(0).kill_on_drop(true);
        if let Some(log) = log {
            let file = std::fs::File::create(log)
                .with_context(|| format!("creating {}", log.display()))?;
            let err = file.try_clone().context("sharing the log file")?;
            command.stdout(Stdio::from(file)).stderr(Stdio::from(err));
        }
        let Self { runtime, signals } = self;
        // tokio reaps children through the runtime's reactor.
        let mut child = {
            let _context = runtime.enter();
            command
                .spawn()
                .with_context(|| format!("starting {what}"))?
        };
        let outcome = runtime.block_on(async {
            tokio::select! {
                status = child.wait() => Ok(status),
                signal = signals.recv() => Err(signal),
            }
        });
        let status = match outcome {
            Ok(status) => status.with_context(|| format!("waiting for {what}"))?,
            Err(signal) => {
                if let Some(pid) = child.id() {
                    let number = match signal {
                        ShutdownSignal::Interrupt => "-INT",
                        ShutdownSignal::Terminate => "-TERM",
                    };
                    let _ = std::process::Command::new("kill")
                        .args([number, &pid.to_string()])
                        .status();
                }
                let _ = runtime.block_on(child.wait());
                return Err(Failure::from(anyhow!(
                    "{signal}: stopped during {what}; `boxpush predict --resume` with the same \
                     arguments continues from the trained seeds' checkpoints"
                )));
            }
        };
        if status.success() {
            return Ok(());
        }
        let Some(log) = log else {
            return Err(Failure::from(anyhow!("{what} failed ({status})")));
        };
        let text = std::fs::read_to_string(log).unwrap_or_default();
        let mut tail: Vec<&str> = text.lines().rev().take(5).collect();
        tail.reverse();
        let error = anyhow!(
            "{what} failed ({status}); its output is in {}:\n  {}",
            log.display(),
            tail.join("\n  ")
        );
        if status.code() == Some(i32::from(NEVER_CAME_UP_EXIT_CODE)) {
            return Err(Failure::node_never_came_up(error));
        }
        Err(Failure::from(error))
    }
}

pub fn run(args: PredictArgs) -> Result<(), Failure> {
    let started = Instant::now();
    let config_path = resolve_config(args.config);
    let config = load_config(&config_path)?;
    let seeds: Vec<u64> = if args.paper_scale {
        (0..u64::from(PAPER_SEEDS)).collect()
    } else {
        args.seeds
            .map_or_else(|| (0..u64::from(config.trainer().seeds)).collect(), |s| s.0)
    };
    if seeds.is_empty() || args.episodes == 0 {
        return Err(Failure::bad_input(anyhow!(
            "trainer.seeds in {} and --episodes must be at least 1",
            config_path.display()
        )));
    }
    let seed_list = format_list(&seeds);
    let domain_id = resolve_domain(args.domain_id)?;
    let stem = config_path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "config".into());
    let out = args.out.unwrap_or_else(|| {
        let name = if args.paper_scale {
            format!("{stem}_paper_scale")
        } else {
            stem.clone()
        };
        PathBuf::from("runs").join("predict").join(name)
    });
    let trainer = config.trainer().clone();
    let team = trainer.team_size;
    let config_arg = config_path.display().to_string();
    let mut seconds = PhaseSeconds::default();
    let mut children = Children::new()?;

    let clock = Instant::now();
    phase(
        1,
        &format!(
            "training a team of {team} on seeds {seed_list}, {} episodes each",
            trainer.episodes
        ),
    );
    let train_dir = out.join("train");
    children.run(
        "boxpush train",
        &[
            "train".into(),
            "--config".into(),
            config_arg.clone(),
            "--seeds".into(),
            seed_list.clone(),
            "--out-dir".into(),
            train_dir.display().to_string(),
            if args.resume {
                "--resume".into()
            } else {
                "--overwrite".into()
            },
        ],
        None,
    )?;
    seconds.train = clock.elapsed().as_secs_f64();

    phase(
        2,
        &format!(
            "keeping the seeds with a greedy score of at least {:.0} % (trainer.success_score)",
            100.0 * trainer.success_score
        ),
    );
    let mut scores = Vec::new();
    let mut kept = Vec::new();
    for &seed in &seeds {
        let dir = train_dir.join(format!("{stem}__team{team}__seed{seed}"));
        let path = dir.join(GREEDY_SCORE_JSON);
        let score = GreedyScoreFile::read(&path).map_err(|e| Failure::from(anyhow!(e)))?;
        let trained = score.trained;
        scores.push(SeedScore {
            seed,
            greedy_score: score.score,
            kept: trained,
        });
        if trained {
            kept.push((seed, dir));
        }
    }
    let kept_list: Vec<String> = kept.iter().map(|(s, _)| s.to_string()).collect();
    eprintln!(
        "predict:   kept {} of {} seeds: {}",
        kept.len(),
        seeds.len(),
        if kept.is_empty() {
            "none".to_owned()
        } else {
            kept_list.join(", ")
        }
    );
    if kept.is_empty() {
        return Err(Failure::from(anyhow!(
            "no seed reached trainer.success_score = {}; train longer or more seeds (see {})",
            trainer.success_score,
            train_dir.display()
        )));
    }

    let clock = Instant::now();
    phase(
        3,
        &format!(
            "running the {} kept teams through the ROS 2 node set (ROS domain {domain_id}), {} \
             greedy episodes each, recorded",
            kept.len(),
            args.episodes
        ),
    );
    let mut bags = Vec::new();
    for (i, (seed, dir)) in kept.iter().enumerate() {
        let run_dir = out.join("runs").join(format!("seed{seed}"));
        let one = Instant::now();
        for attempt in 1..=LAUNCH_ATTEMPTS {
            if run_dir.exists() {
                std::fs::remove_dir_all(&run_dir)
                    .with_context(|| format!("removing the earlier {}", run_dir.display()))?;
            }
            std::fs::create_dir_all(&run_dir)
                .with_context(|| format!("creating {}", run_dir.display()))?;
            let launched = children.run_node(
                &format!("boxpush launch (seed {seed})"),
                &[
                    "launch".into(),
                    "--weights".into(),
                    dir.display().to_string(),
                    "--episodes".into(),
                    args.episodes.to_string(),
                    "--seed".into(),
                    seed.to_string(),
                    "--record".into(),
                    "--no-analyst".into(),
                    "--domain-id".into(),
                    domain_id.to_string(),
                    "--out".into(),
                    run_dir.display().to_string(),
                    "--world-up-timeout-s".into(),
                    args.world_up_timeout_s.to_string(),
                ],
                Some(&run_dir.join("launch.log")),
            );
            // A team member that never got a state (RustDDS stuck) runs absent and
            // does not push: the recorded run is then not this team's, so run it again.
            let launched = launched.and_then(|()| full_team_ran(&run_dir));
            match launched {
                Ok(()) => break,
                Err(failure) if failure.team_incomplete && attempt < LAUNCH_ATTEMPTS => {
                    eprintln!(
                        "predict:   seed {seed}: {:#}; running it again ({}/{LAUNCH_ATTEMPTS})",
                        failure.error,
                        attempt + 1
                    );
                }
                // Nothing ran (the RustDDS start-up deadlock), so a new try loses nothing.
                // The next try replaces run_dir and its launch.log, so say here what it said.
                Err(failure) if failure.node_never_came_up && attempt < LAUNCH_ATTEMPTS => {
                    eprintln!(
                        "predict:   seed {seed}: the world never came up, so nothing ran; trying \
                         again ({}/{LAUNCH_ATTEMPTS}). {:#}",
                        attempt + 1,
                        failure.error
                    );
                }
                Err(failure) => return Err(failure),
            }
        }
        eprintln!(
            "predict:   seed {seed} ({}/{}): {} episodes through {} nodes in {:.1} s",
            i + 1,
            kept.len(),
            args.episodes,
            team + 2,
            one.elapsed().as_secs_f64()
        );
        bags.push(run_dir.join("bag").display().to_string());
    }
    seconds.run = clock.elapsed().as_secs_f64();

    let clock = Instant::now();
    phase(
        4,
        &format!(
            "analysing the {} bags together, with {} bootstrap resamples",
            bags.len(),
            args.bootstrap
        ),
    );
    let report_dir = out.join("report");
    let mut analyze = vec!["analyze".to_owned()];
    analyze.extend(bags.iter().cloned());
    analyze.extend([
        "--config".into(),
        config_arg.clone(),
        "--bootstrap".into(),
        args.bootstrap.to_string(),
        "--out-dir".into(),
        report_dir.display().to_string(),
    ]);
    children.run("boxpush analyze", &analyze, None)?;
    seconds.analyse = clock.elapsed().as_secs_f64();
    seconds.total = started.elapsed().as_secs_f64();

    let report_path = report_dir.join(REPORT_JSON);
    let report: ReportFile =
        boxpush_files::read_json(&report_path).map_err(|e| Failure::from(anyhow!(e)))?;
    let determined = report.threshold_determined;
    let stability: Option<ThresholdBootstrap> = if args.bootstrap > 0 && determined {
        Some(
            boxpush_files::read_json(&report_dir.join(BOOTSTRAP_JSON))
                .map_err(|e| Failure::from(anyhow!(e)))?,
        )
    } else {
        None
    };
    let stability_json = stability
        .as_ref()
        .and_then(|b| serde_json::to_value(b).ok())
        .unwrap_or(Value::Null);
    let paper = paper_comparison(&config).map_err(Failure::from)?;
    let summary = PredictSummary {
        config: config_arg,
        team_size: team,
        seeds_trained: u32::try_from(seeds.len()).unwrap_or(u32::MAX),
        training_episodes: trainer.episodes,
        success_score: trainer.success_score,
        seeds: &scores,
        kept_seeds: kept.iter().map(|(seed, _)| *seed).collect(),
        episodes_per_seed: args.episodes,
        runs_counted: report.counts.episodes_counted,
        repeats_folded: report.counts.repeats_folded,
        threshold_determined: determined,
        threshold_statement: report.threshold_statement.clone(),
        threshold_deg: match (determined, report.threshold_deg) {
            (false, _) => None,
            (true, Some(deg)) => Some(deg),
            (true, None) => {
                return Err(Failure::from(anyhow!(
                    "{}: threshold_determined is true but threshold_deg is null",
                    report_path.display()
                )))
            }
        },
        threshold_units: report.threshold_units.map(u64::from),
        optimal_team_size: report.optimal_team_size.map(|n| n as u64),
        bootstrap: &stability_json,
        stability: stability.as_ref(),
        paper_threshold_deg: paper.threshold_deg,
        optimum_at_paper_threshold: paper.optimum,
        phase_seconds: &seconds,
    };
    let json = serde_json::to_vec_pretty(&summary).context("encoding predict.json")?;
    let path = report_dir.join("predict.json");
    boxpush_files::write_bytes(&path, &json)
        .with_context(|| format!("writing {}", path.display()))?;
    let markdown = report_markdown(&stem, &summary, &report);
    let path = report_dir.join("report.md");
    boxpush_files::write_bytes(&path, markdown.as_bytes())
        .with_context(|| format!("writing {}", path.display()))?;
    match (summary.optimal_team_size, summary.threshold_deg) {
        (Some(optimum), Some(threshold_deg)) => println!(
            "predict: optimal team size {optimum} (threshold {threshold_deg} deg, measured from \
             {} runs of {} seeds); {}; report in {} ({:.0} s)",
            summary.runs_counted,
            kept.len(),
            spread_line(stability.as_ref(), &report, optimum),
            path.display(),
            seconds.total
        ),
        _ => println!(
            "predict: no optimal team size: {} ({} seeds kept); report in {} ({:.0} s)",
            summary.threshold_statement,
            kept.len(),
            path.display(),
            seconds.total
        ),
    }
    Ok(())
}

/// The optimum this config's `paper_threshold_deg` gives, for the report's comparison.
struct PaperComparison {
    threshold_deg: f64,
    optimum: usize,
}

fn paper_comparison(config: &TaskConfig) -> anyhow::Result<PaperComparison> {
    let entropy = config.entropy();
    let mut params = EntropyTableParams::from_config(
        entropy,
        config.world().unit_rotation_deg(),
        entropy.paper_threshold_deg,
    );
    // The argmax is of the exact entropy; the Monte Carlo part is not needed.
    params.samples = 1;
    let table =
        EntropyTable::compute(&params).context("the entropy table at the paper's threshold")?;
    Ok(PaperComparison {
        threshold_deg: entropy.paper_threshold_deg,
        optimum: table.optimal_team_size().team_size,
    })
}

/// "the bootstrap puts 52 % on 8 (also 2: 30 %, ...)" from bootstrap.json, and, when the
/// 95 % intervals on the per-run rates allow more than one threshold (report.json's
/// `threshold_range_note`), what the bootstrap cannot see: it only redraws these runs.
fn spread_line(
    stability: Option<&ThresholdBootstrap>,
    report: &ReportFile,
    optimum: u64,
) -> String {
    let Some(stability) = stability else {
        return "no bootstrap".to_owned();
    };
    let resamples = f64::from(stability.resamples).max(1.0);
    let mut entries: Vec<(u64, f64)> = stability
        .optimal_team_size
        .iter()
        .map(|(&size, &n)| (size as u64, f64::from(n)))
        .collect();
    entries.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
    let share = |n: f64| format!("{:.0} %", 100.0 * n / resamples);
    let at_optimum = entries
        .iter()
        .find(|(size, _)| *size == optimum)
        .map_or(0.0, |e| e.1);
    let others: Vec<String> = entries
        .iter()
        .filter(|(size, _)| *size != optimum)
        .map(|(size, n)| format!("{size}: {}", share(*n)))
        .collect();
    let caveat = match report.threshold_range_note.as_deref() {
        Some(note) => format!(
            ", but it redraws only these {} runs and cannot move a count no run shows: {note}",
            stability.runs
        ),
        None => String::new(),
    };
    format!(
        "the bootstrap over seeds and runs puts {} of its resamples on {optimum}{}{caveat}",
        share(at_optimum),
        if others.is_empty() {
            String::new()
        } else {
            format!(" (others: {})", others.join(", "))
        }
    )
}

fn report_markdown(stem: &str, s: &PredictSummary<'_>, report: &ReportFile) -> String {
    let mut md = String::new();
    let kept: Vec<String> = s.kept_seeds.iter().map(u64::to_string).collect();
    let rule = &report.threshold_rule;
    md.push_str(&format!("# Predicted optimal team size: {stem}\n\n"));
    let (Some(optimum), Some(threshold_deg), Some(threshold_units)) =
        (s.optimal_team_size, s.threshold_deg, s.threshold_units)
    else {
        md.push_str(&format!(
            "- **No optimal team size predicted: {}.** The rule names a threshold only from \
             enough runs that a rotation no run showed can be told from one beyond the limit \
             (`min_count_per_run` {} a run); with fewer, no effective entropy is computed.\n",
            s.threshold_statement,
            json_number(rule.min_count_per_run)
        ));
        push_counts(&mut md, report, |row| {
            rule.rates
                .get(row.magnitude_units.saturating_sub(1) as usize)
                .map_or(String::new(), |r| r.verdict.words().to_owned())
        });
        return md;
    };
    md.push_str(&format!(
        "- **Predicted optimal team size: {optimum}**, the argmax of effective entropy under \
         the measured threshold; {}.\n",
        spread_line(s.stability, report, optimum)
    ));
    md.push_str(&format!(
        "- **Rotation threshold measured from the runs: {threshold_deg} deg** \
         ({threshold_units} units), the largest magnitude with at least {} applied rotations \
         inside the learning region (`min_count_per_run` {} x {} runs); every larger one has \
         fewer ({} units: {}). {}.\n",
        json_number(rule.limit),
        json_number(rule.min_count_per_run),
        s.runs_counted,
        rule.first_beyond_units,
        rule.first_beyond_inside,
        report
            .threshold_range_note
            .as_deref()
            .unwrap_or("The 95 % intervals on the per-run rates allow no other threshold")
    ));
    md.push_str(&format!(
        "- **The paper** (Ji & Jin 2024) reports a threshold of 15 deg and an optimum of 5 \
         for strong agents (5 deg a push), 10 deg and 8-9 for weak ones (2.5 deg). This \
         config's `paper_threshold_deg`, {} deg, gives an optimum of {} with the same \
         entropy calculation.\n",
        s.paper_threshold_deg, s.optimum_at_paper_threshold
    ));
    md.push_str(&format!(
        "- **Data**: a team of {} trained on {} seeds ({} episodes each); seeds {} met \
         `trainer.success_score` = {}; each ran {} greedy episodes through the ROS 2 node set; \
         {} distinct runs counted ({} episodes were exact repeats of a run of their seed and \
         count once).\n",
        s.team_size,
        s.seeds_trained,
        s.training_episodes,
        kept.join(", "),
        s.success_score,
        s.episodes_per_seed,
        s.runs_counted,
        s.repeats_folded
    ));
    md.push_str(&format!(
        "- **Time**: {:.0} s in all: training {:.0} s, node-set runs {:.0} s, analysis {:.0} \
         s.\n\n",
        s.phase_seconds.total, s.phase_seconds.train, s.phase_seconds.run, s.phase_seconds.analyse
    ));

    md.push_str("## Effective entropy\n\n");
    md.push_str(&format!(
        "![effective entropy]({EFFECTIVE_ENTROPY_PNG})\n\n"
    ));
    md.push_str("| team size | effective entropy (bits) | total entropy (bits) |\n|---|---|---|\n");
    if let Some(entropy) = &report.entropy_report {
        for row in &entropy.rows {
            let bold = u64::from(row.team_size) == optimum;
            let ee = format!("{:.4}", row.effective_entropy_bits);
            md.push_str(&format!(
                "| {} | {} | {:.4} |\n",
                row.team_size,
                if bold { format!("**{ee}**") } else { ee },
                row.total_entropy_bits
            ));
        }
    }

    push_counts(&mut md, report, |row| {
        if u64::from(row.magnitude_units) <= threshold_units {
            "within".to_owned()
        } else {
            "beyond".to_owned()
        }
    });
    md
}

/// The counts table (its last column from `verdict`), the action maps and the closing line.
fn push_counts(md: &mut String, report: &ReportFile, verdict: impl Fn(&MagnitudeCount) -> String) {
    md.push_str("\n## Counts per rotation magnitude\n\n");
    md.push_str(
        "Applied rotations over the counted runs, by where the box centre was when it \
         turned.\n\n| units | degrees | inside the learning region | outside | |\n\
         |---|---|---|---|---|\n",
    );
    for row in &report.counts.rows {
        md.push_str(&format!(
            "| {} | {} | {} | {} | {} |\n",
            row.magnitude_units,
            json_number(row.degrees),
            row.inside,
            row.outside,
            verdict(row)
        ));
    }

    md.push_str("\n## Action maps\n\n");
    md.push_str(
        "Box centres where the team turned the box by each magnitude; the effective learning \
         region outlined (`analyst.action_map.learning_region`).\n\n",
    );
    for units in 1..=report.counts.largest_applied_units {
        let file = action_map_file_name(units);
        md.push_str(&format!("![{units} units]({file})\n"));
    }
    if !report.threshold_determined {
        md.push_str(
            "\nEvery number is in `predict.json` and `report.json` beside this file (the \
             rule's reading and the 95 % interval of each magnitude's rate per run under \
             `threshold_rule`); the counts in `action_map_counts.csv`.\n",
        );
        return;
    }
    md.push_str(
        "\nEvery number is in `predict.json` and `report.json` beside this file; the counts \
         in `action_map_counts.csv`, the entropy table in `entropy.csv`, the bootstrap's \
         tallies in `bootstrap.json`.\n",
    );
}

/// `x` as report.json writes it (serde_json: `5.0`, not Rust's `5`), so report.md quotes
/// the file's numbers exactly.
fn json_number(x: f64) -> String {
    serde_json::to_string(&x).unwrap_or_else(|_| x.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run_dir_with_world_log(text: Option<&str>) -> tempfile::TempDir {
        let dir = tempfile::tempdir().expect("tempdir");
        std::fs::create_dir_all(dir.path().join("logs")).expect("logs");
        if let Some(text) = text {
            std::fs::write(dir.path().join("logs/world.log"), text).expect("world.log");
        }
        dir
    }

    #[test]
    fn a_run_with_an_absent_agent_is_run_again_and_one_without_a_summary_fails() {
        let summary = |absent: u64| {
            format!(
                "box_world: 5 episodes (5 at the goal), 60 steps; {ABSENT_AGENT_STEPS}{absent}, \
                 dropped choices: late 0, future 0, duplicate 0, invalid region 0, unknown \
                 agent 0; 407.0 steps/s (episodes done)\n"
            )
        };
        let clean = run_dir_with_world_log(Some(&summary(0)));
        assert!(full_team_ran(clean.path()).is_ok());

        let absent = run_dir_with_world_log(Some(&summary(60)));
        let failure = full_team_ran(absent.path()).expect_err("an absent agent");
        assert!(failure.team_incomplete);
        assert!(format!("{:#}", failure.error).contains("60 absent agent-steps"));

        for dir in [
            run_dir_with_world_log(Some("INFO box_world is up\n")),
            run_dir_with_world_log(None),
        ] {
            let failure = full_team_ran(dir.path()).expect_err("no summary");
            assert!(!failure.team_incomplete, "nothing says a rerun would help");
            assert!(format!("{:#}", failure.error).contains("world.log"));
        }
    }
}
