//! `boxpush world` and `boxpush agent`: one ROS 2 node each, in this process. The nodes are
//! `boxpush_box_world::node` and `boxpush_agent::node`; this module resolves arguments, runs
//! one until it is done or stopped by SIGINT/SIGTERM, and prints its summary. `boxpush
//! launch` starts these same commands as child processes.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{anyhow, Context as _};
use boxpush_agent::node::{AgentNodeOptions, Mode};
use boxpush_agent::weights::{agent_file_name, load_agent};
use boxpush_agent::{Learner, StepRecord};
use boxpush_box_world::node::{WorldNodeOptions, WorldStop};
use boxpush_msgs::RotationEvent;
use boxpush_node::{parse_domain_id, ShutdownSignal, ShutdownSignals};
use boxpush_predict::ABSENT_AGENT_STEPS;
use clap::Args;

use super::args::{config_for, resolve_domain, team_size, ModeArg};
use super::{load_config, resolve_config, Failure};

/// Completes at SIGINT or SIGTERM. A node that `boxpush launch` started gets SIGTERM
/// when launch dies, however it dies (`boxpush_supervisor::die_with_parent`, in `main`).
async fn stopped(mut signals: ShutdownSignals) -> ShutdownSignal {
    signals.recv().await
}

/// One thread for an agent (ten of them share the machine); two for the world and the
/// analyst, so their spinners (parameter services, discovery) answer while the main loop
/// is busy.
fn runtime(threads: usize) -> Result<tokio::runtime::Runtime, Failure> {
    let mut builder = if threads <= 1 {
        tokio::runtime::Builder::new_current_thread()
    } else {
        let mut b = tokio::runtime::Builder::new_multi_thread();
        b.worker_threads(threads);
        b
    };
    builder
        .enable_all()
        .build()
        .context("starting the async runtime")
        .map_err(Failure::from)
}

/// Run the box_world node: the world in lockstep with the team over DDS.
///
/// Publishes /box_world/state each step, waits for one /team/push_choice per agent (up to
/// the config's lockstep.choice_timeout_ms; a missing agent does not push), steps the world
/// and publishes /box_world/rotation; absent agents and dropped choices go to
/// /box_world/diagnostics. Serves /box_world/reset. Its parameters are the config's
/// box_world section (`ros2 param list /box_world`). Stops after --episodes, or on SIGINT or
/// SIGTERM. The lockstep protocol is described in docs/lockstep.md.
#[derive(Debug, Args)]
pub struct WorldArgs {
    /// Task config (ROS 2 parameter file) [default: config/strong.yaml].
    #[arg(long)]
    config: Option<PathBuf>,
    /// Agents in the team (ids 0..N) [default: the config's trainer.team_size].
    #[arg(long)]
    team: Option<u32>,
    /// Episodes to run before stopping; 0 runs until stopped.
    #[arg(long, default_value_t = 0)]
    episodes: u64,
    /// Seed of the world's initial regions (as `boxpush eval --seed`).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// The ROS 2 domain (0 to 232) [default: $ROS_DOMAIN_ID, else 0].
    #[arg(long, value_parser = parse_domain_id)]
    domain_id: Option<u16>,
    /// Write every step (the format of `boxpush eval --step-log`) to this CSV at the end.
    #[arg(long)]
    step_log: Option<PathBuf>,
    /// Readers of /box_world/state besides the team (a recorder, an analyst) to wait for
    /// before the first step, as the team is waited for (set by `boxpush launch`).
    #[arg(long, default_value_t = 0, hide = true)]
    observers: usize,
    /// Start with the RViz/Foxglove markers on /box_world/markers and /tf off (the
    /// `publish_markers` parameter turns them on and off while the node runs).
    #[arg(long)]
    no_markers: bool,
    /// Step nothing and exit 3 when the team is not whole at the end of the config's
    /// lockstep.startup_timeout_s, instead of starting without the rest (set by `boxpush
    /// launch --whole-team`, which `predict` uses).
    #[arg(long, hide = true)]
    whole_team: bool,
}

/// The analyst's learning region as outlines for the world's markers: one polygon per
/// shape, metres. A region the analyst would refuse is drawn as nothing (the analyst says
/// what is wrong with it).
fn learning_region_outlines(config: &boxpush_config::TaskConfig) -> Vec<Vec<(f64, f64)>> {
    let scenery = boxpush_box_world::scenery(config.world());
    boxpush_analyst::LearningRegion::new(
        &config.action_map().learning_region,
        scenery.width_m,
        scenery.height_m,
    )
    .map(|region| region.outlines().map(|(_, c)| c.to_vec()).collect())
    .unwrap_or_default()
}

pub fn run_world(args: WorldArgs) -> Result<(), Failure> {
    let config_path = resolve_config(args.config);
    let config = load_config(&config_path)?;
    let team_size = team_size(args.team, &config)?;
    let domain_id = resolve_domain(args.domain_id)?;
    let options = WorldNodeOptions {
        params: config.world().clone(),
        team_size: team_size as usize,
        seed: args.seed,
        episodes: (args.episodes > 0).then_some(args.episodes),
        domain_id,
        observers: args.observers,
        publish_markers: !args.no_markers,
        learning_region_m: learning_region_outlines(&config),
        whole_team: args.whole_team,
    };
    let mut steps = Vec::new();
    let mut on_step = |event: &RotationEvent| {
        steps.push(StepRecord {
            run: event.episode,
            step: event.step,
            box_x_m: event.box_x_m,
            box_y_m: event.box_y_m,
            heading_deg: event.heading_deg,
            rotation_deg: event.rotation_deg,
            collided: event.collided,
        })
    };
    let summary = runtime(2)?.block_on(async {
        let signals = ShutdownSignals::install()?;
        let stop = async move {
            let why = stopped(signals).await;
            tracing::info!("{why}: stopping box_world");
        };
        boxpush_box_world::node::run(options, stop, &mut on_step)
            .await
            .map_err(anyhow::Error::from)
    })?;
    let status = &summary.status;
    println!(
        "box_world: {} episodes ({} at the goal), {} steps; {ABSENT_AGENT_STEPS}{}, dropped \
         choices: late {}, future {}, duplicate {}, invalid region {}, unknown agent {}; {:.1} \
         steps/s ({})",
        summary.episodes,
        summary.successes,
        status.steps_total,
        status.absent_total,
        status.late_choices,
        status.future_choices,
        status.duplicate_choices,
        status.invalid_region_choices,
        status.unknown_agent_choices,
        status.steps_total as f64 / summary.stepping_secs.max(1e-9),
        match summary.stop {
            WorldStop::EpisodesDone => "episodes done",
            WorldStop::Stopped => "stopped by signal",
            WorldStop::TeamNotWhole => "the team was not whole",
        }
    );
    if summary.stop == WorldStop::TeamNotWhole {
        return Err(Failure::node_never_came_up(anyhow!(
            "the team of {team_size} was not whole after lockstep.startup_timeout_s = {} s \
             (an agent stuck in its DDS start-up, Atostek/RustDDS#440), so nothing was \
             stepped; run the same command again",
            config.world().lockstep.startup_timeout_s
        )));
    }
    if let Some(path) = &args.step_log {
        boxpush_files::csv::write_csv(path, &steps)
            .with_context(|| format!("writing the step log {}", path.display()))?;
    }
    Ok(())
}

/// Run one agent node, /team/agent_<id>, in this process.
///
/// Answers every /box_world/state with a /team/push_choice from its own Q-network. In
/// greedy mode it loads DIR/agent_<id>.safetensors from --weights (a `boxpush train` run
/// folder); in train mode it learns online (from --weights if given, else from a fresh
/// network). Its parameters (`ros2 param list /team/agent_<id>`): id, team_size,
/// weights_path and seed (read-only), and mode, epsilon and publish_decisions, which
/// `ros2 param set` changes while it runs. With publish_decisions it publishes its
/// Q-values and choice for every step on /team/agent_<id>/decision.
///
/// Start one agent by hand (e.g. under gdb or lldb) with the same arguments
/// `boxpush launch --manual-agent ID` prints, while launch runs the others.
#[derive(Debug, Args)]
pub struct AgentArgs {
    /// The agent's id within the team (0..team size).
    #[arg(long)]
    id: u32,
    /// Task config [default: DIR/config.yaml with --weights, else config/strong.yaml].
    #[arg(long)]
    config: Option<PathBuf>,
    /// Agents in the team [default: the config's trainer.team_size].
    #[arg(long)]
    team: Option<u32>,
    /// A `boxpush train` run folder holding agent_<id>.safetensors.
    #[arg(long, value_name = "DIR")]
    weights: Option<PathBuf>,
    /// Greedy (needs --weights) or train.
    #[arg(long, value_enum, default_value_t = ModeArg::Greedy)]
    mode: ModeArg,
    /// Exploration rate in [0, 1]; -1 follows the config's schedule in train mode (0 in
    /// greedy mode).
    #[arg(long, default_value_t = -1.0, allow_negative_numbers = true)]
    epsilon: f64,
    /// Root seed of the agent's random stream.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Publish Q-values and choice of every step on /team/agent_<id>/decision.
    #[arg(long)]
    publish_decisions: bool,
    /// The ROS 2 domain (0 to 232) [default: $ROS_DOMAIN_ID, else 0].
    #[arg(long, value_parser = parse_domain_id)]
    domain_id: Option<u16>,
    /// Where the agent writes its log [default: runs/agents/agent_<id>.log].
    #[arg(long)]
    log_file: Option<PathBuf>,
}

impl AgentArgs {
    /// The agent's log file.
    pub fn log_file(&self) -> PathBuf {
        self.log_file.clone().unwrap_or_else(|| {
            PathBuf::from("runs")
                .join("agents")
                .join(format!("agent_{}.log", self.id))
        })
    }
}

pub fn run_agent(args: AgentArgs) -> Result<(), Failure> {
    let config_path = config_for(args.config.as_ref(), args.weights.as_ref());
    let config = load_config(&config_path)?;
    let team_size = team_size(args.team, &config)?;
    if args.id >= team_size {
        return Err(Failure::bad_input(anyhow!(
            "--id {} is not in a team of {team_size} (ids 0..{})",
            args.id,
            team_size.saturating_sub(1)
        )));
    }
    if !(args.epsilon == -1.0 || (0.0..=1.0).contains(&args.epsilon)) {
        return Err(Failure::bad_input(anyhow!(
            "--epsilon must be within [0, 1], or -1 for the schedule; got {}",
            args.epsilon
        )));
    }
    let mode = match args.mode {
        ModeArg::Greedy => Mode::Greedy,
        ModeArg::Train => Mode::Train,
    };
    let agent = match &args.weights {
        Some(dir) => {
            let file = dir.join(agent_file_name(args.id as usize));
            let params = load_agent(&file, config.dqn(), &config_path).map_err(|err| {
                if err.is_bad_input() {
                    Failure::bad_input(err)
                } else {
                    Failure::from(anyhow::Error::new(err))
                }
            })?;
            Learner::from_params(config.dqn(), &params, args.seed, args.id as usize)
        }
        None if mode == Mode::Greedy => {
            return Err(Failure::bad_input(anyhow!(
                "greedy mode needs --weights DIR (a `boxpush train` run folder); use --mode \
                 train to learn from a fresh network"
            )))
        }
        None => Learner::new_random(config.dqn(), args.seed, args.id as usize),
    };
    let options = AgentNodeOptions {
        id: args.id,
        team_size,
        dqn: config.dqn().clone(),
        mode,
        epsilon: args.epsilon,
        weights_path: args.weights.clone(),
        seed: args.seed,
        planned_episodes: config.trainer().episodes,
        publish_decisions: args.publish_decisions,
        domain_id: resolve_domain(args.domain_id)?,
    };
    let summary = runtime(1)?.block_on(async {
        let signals = ShutdownSignals::install()?;
        let stop = async move {
            let why = stopped(signals).await;
            tracing::info!("{why}: stopping");
        };
        boxpush_agent::node::run(options, agent, stop)
            .await
            .map_err(anyhow::Error::from)
    })?;
    let mut line = String::new();
    let _ = write!(
        line,
        "agent_{}: {} choices ({} explored), {} stale states skipped",
        args.id, summary.choices, summary.explored, summary.skipped_states
    );
    if summary.transitions > 0 {
        let _ = write!(
            line,
            ", {} transitions learned, {} gradient steps",
            summary.transitions, summary.gradient_steps
        );
    }
    println!("{line}");
    tracing::info!("{line}");
    Ok(())
}

/// The log file a command writes besides stderr, if it has one.
pub fn log_file_of(path: &Path) -> Result<std::fs::File, Failure> {
    if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent)
            .with_context(|| format!("creating the log folder {}", parent.display()))?;
    }
    std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(path)
        .with_context(|| format!("opening the log file {}", path.display()))
        .map_err(Failure::from)
}

/// Run the analyst node: action maps and the effective-entropy report, live.
///
/// Subscribes to /box_world/rotation and /box_world/state, feeds every message to the
/// same analysis `boxpush analyze` runs on a bag, and after every --episodes-per-report
/// episodes publishes the report (threshold from the data, effective entropy per team
/// size, the predicted optimal team size) on /analyst/entropy_report. On SIGINT or SIGTERM
/// it writes the analysis of everything it received to --out-dir: action maps, counts,
/// entropy table and report.json, as `boxpush analyze` does.
#[derive(Debug, Args)]
pub struct AnalystArgs {
    /// Task config [default: config/strong.yaml].
    #[arg(long)]
    config: Option<PathBuf>,
    /// Episodes between two published reports.
    #[arg(long, default_value_t = 10)]
    episodes_per_report: u64,
    /// Where the final analysis goes [default: runs/analyst/<config stem>].
    #[arg(long)]
    out_dir: Option<PathBuf>,
    /// The ROS 2 domain (0 to 232) [default: $ROS_DOMAIN_ID, else 0].
    #[arg(long, value_parser = parse_domain_id)]
    domain_id: Option<u16>,
    /// Start without the action-map and effective-entropy images on /analyst/action_maps
    /// and /analyst/effective_entropy (the `publish_images` parameter turns them on and off
    /// while the node runs).
    #[arg(long)]
    no_images: bool,
}

pub fn run_analyst(args: AnalystArgs) -> Result<(), Failure> {
    let config_path = resolve_config(args.config);
    let config = load_config(&config_path)?;
    let world = config.world();
    let (width_m, height_m) = world.field_size_m();
    let maps = boxpush_analyst::ActionMaps::new(
        world.unit_rotation_deg(),
        config.action_map(),
        width_m,
        height_m,
    )
    .map_err(|e| {
        Failure::bad_input(anyhow!(
            "{}: analyst.action_map: {e}",
            config_path.display()
        ))
    })?;
    if args.episodes_per_report == 0 {
        return Err(Failure::bad_input(anyhow!(
            "--episodes-per-report must be at least 1"
        )));
    }
    let out_dir = args
        .out_dir
        .clone()
        .unwrap_or_else(|| super::default_out_dir("analyst", &config_path));
    let options = boxpush_analyst::node::AnalystNodeOptions {
        episodes_per_report: args.episodes_per_report,
        entropy: config.entropy().clone(),
        domain_id: resolve_domain(args.domain_id)?,
        field: Some(super::scene::field_drawing(&config)),
        publish_images: !args.no_images,
    };
    let summary = runtime(2)?.block_on(async {
        let signals = ShutdownSignals::install()?;
        let stop = async move {
            let why = stopped(signals).await;
            tracing::info!("{why}: stopping the analyst");
        };
        boxpush_analyst::node::run(options, maps, stop)
            .await
            .map_err(anyhow::Error::from)
    })?;
    let received = format!(
        "analyst: {} rotation events and {} states received ({} refused), {} episodes ended, \
         {} reports published",
        summary.maps.events().len(),
        summary.maps.states(),
        summary.refused_events,
        summary.maps.episodes_ended(),
        summary.reports_published
    );
    println!("{received}");
    match &summary.report {
        Ok(report) => {
            std::fs::create_dir_all(&out_dir)
                .with_context(|| format!("creating {}", out_dir.display()))?;
            let source = boxpush_analyst::AnalysisSource {
                description: format!("live on {}", boxpush_msgs::ROTATION_TOPIC),
                partial: None,
                skipped_messages: 0,
            };
            boxpush_analyst::write_analysis(
                &out_dir,
                report,
                &summary.maps,
                &super::scene::field_drawing(&config),
                &source,
            )
            .context("writing the analysis")?;
            println!(
                "analyst: threshold {} deg, optimal team size {}; wrote {}",
                report.message.threshold_deg,
                report.message.optimal_team_size,
                out_dir.display()
            );
        }
        // Not a failure of the node: a short or unsuccessful run gives no threshold.
        Err(why) => println!("analyst: no analysis written: {why}"),
    }
    Ok(())
}
