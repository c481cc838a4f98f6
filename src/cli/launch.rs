//! `boxpush launch`: the whole node set as separate processes, supervised. It starts
//! `record` (with --record), `analyst`, one `agent` per team member and `world`, each a
//! `boxpush-node` subcommand (the node code without libtorch) with its own log file, waits for the world to finish its
//! episodes, then stops the rest with SIGINT. SIGINT or SIGTERM to launch is forwarded to
//! every node; a node that dies stops the run and makes launch exit non-zero, naming it.
//! The nodes are `boxpush_supervisor` children: if launch itself dies, even by SIGKILL,
//! each gets SIGTERM from the kernel and stops as cleanly.
//! `launch_scripts/` holds the same launch as a ROS 2 Python launch file and a shell script.

use std::path::{Path, PathBuf};
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use anyhow::{anyhow, Context as _};
use boxpush_box_world::node::WORLD_UP_LINE;
use boxpush_node::{parse_domain_id, ShutdownSignals};
use boxpush_supervisor::{describe, stop_all, Child};
use clap::Args;

use super::args::{config_for, resolve_domain, team_size, ModeArg};
use super::{load_config, Failure};

/// How long stopped nodes get to finish (bags, logs, the analyst's last report) before
/// they are killed.
const STOP_GRACE: Duration = Duration::from_secs(30);

/// How often launch looks for a node that exited and for the world's up line.
const WATCH_EVERY: Duration = Duration::from_millis(50);

/// Run the world, N agent processes and the analyst as separate ROS 2 nodes.
///
/// Every node is a child process of this one, running `boxpush-node world`, `boxpush-node
/// agent --id I` (one per agent), `boxpush-node analyst` and, with --record, `boxpush-node
/// record`, on one ROS domain: the same nodes as `boxpush world`, `agent`, `analyst` and
/// `record`, from a program that does not load libtorch, so they start in milliseconds. Each writes its log to OUT/logs/<node>.log. Launch waits for the world to finish
/// --episodes, then stops the others with SIGINT. Ctrl-C (SIGINT) or SIGTERM stops every
/// node cleanly. If a node exits on its own with an error or dies from a signal, launch
/// stops the rest and exits 1, naming it and its log.
///
/// To debug one agent, pass --manual-agent ID: launch starts the others and prints the
/// command that starts that one, to run by hand (e.g. under gdb); the world waits for it
/// up to the config's lockstep.startup_timeout_s.
#[derive(Debug, Args)]
pub struct LaunchArgs {
    /// Task config [default: DIR/config.yaml with --weights, else config/strong.yaml].
    #[arg(long)]
    config: Option<PathBuf>,
    /// Agents in the team [default: the config's trainer.team_size].
    #[arg(long)]
    team: Option<u32>,
    /// A `boxpush train` run folder with one agent_<i>.safetensors per agent.
    #[arg(long, value_name = "DIR")]
    weights: Option<PathBuf>,
    /// Greedy (needs --weights) or train.
    #[arg(long, value_enum, default_value_t = ModeArg::Greedy)]
    mode: ModeArg,
    /// Episodes the world runs; 0 runs until Ctrl-C.
    #[arg(long, default_value_t = 10)]
    episodes: u64,
    /// Seed of the world's initial regions and the agents' streams.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// The ROS 2 domain (0 to 232) [default: $ROS_DOMAIN_ID, else 0].
    #[arg(long, value_parser = parse_domain_id)]
    domain_id: Option<u16>,
    /// Record every topic into OUT/bag (a rosbag2 MCAP bag).
    #[arg(long)]
    record: bool,
    /// Leave out the analyst node.
    #[arg(long)]
    no_analyst: bool,
    /// Start the world without its RViz/Foxglove markers and /tf (its `publish_markers`
    /// parameter).
    #[arg(long)]
    no_markers: bool,
    /// Start the analyst without its action-map and entropy images (its `publish_images`
    /// parameter).
    #[arg(long)]
    no_images: bool,
    /// Episodes between two of the analyst's reports.
    #[arg(long, default_value_t = 10)]
    episodes_per_report: u64,
    /// Do not start agent ID; print its command to run by hand. Repeatable.
    #[arg(long, value_name = "ID")]
    manual_agent: Vec<u32>,
    /// Agents that publish their decisions on /team/agent_<id>/decision. Repeatable.
    #[arg(long, value_name = "ID")]
    publish_decisions: Vec<u32>,
    /// Output folder for logs, the bag and the world's step log [default:
    /// runs/launch/<config stem>__<unix seconds>].
    #[arg(long)]
    out: Option<PathBuf>,
    /// Seconds the world gets to create its topics before launch gives up (exit 3).
    #[arg(long, default_value_t = 30.0, hide = true)]
    world_up_timeout_s: f64,
    /// Have the world step nothing when the team is not whole at the end of the config's
    /// lockstep.startup_timeout_s, and exit 3 as for a world that never came up (`predict`
    /// sets it: its runs must be the whole team's).
    #[arg(long, hide = true)]
    whole_team: bool,
}

/// Why the node set stopped before the world finished.
enum Stopped {
    /// A node exited or died: the message names it and its log.
    Unexpectedly(String),
    /// The world never printed [`WORLD_UP_LINE`]; it was killed.
    WorldNeverCameUp,
    /// The world (`--whole-team`) stepped nothing: its team was not whole.
    TeamNotWhole,
}

/// A launch, its arguments resolved and checked.
struct Plan {
    args: LaunchArgs,
    config_arg: String,
    team: u32,
    domain_id: u16,
    world_up_timeout: Duration,
    out: PathBuf,
    logs: PathBuf,
}

pub fn run(args: LaunchArgs) -> Result<(), Failure> {
    let plan = Plan::new(args)?;
    std::fs::create_dir_all(&plan.logs)
        .with_context(|| format!("creating the log folder {}", plan.logs.display()))?;
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("starting the async runtime")?;
    runtime.block_on(async {
        let mut signals = ShutdownSignals::install().map_err(anyhow::Error::from)?;
        let mut nodes: Vec<Child> = Vec::new();
        if let Err(failure) = plan.start_nodes(&mut nodes) {
            stop_nodes(&mut nodes).await;
            return Err(failure);
        }
        eprintln!(
            "launch: {} nodes on ROS domain {}; logs in {}",
            nodes.len(),
            plan.domain_id,
            plan.logs.display()
        );
        let outcome = watch(&mut nodes, &mut signals, plan.world_up_timeout).await;
        stop_nodes(&mut nodes).await;
        plan.conclude(outcome, &nodes)
    })
}

/// Stops every node still running: SIGINT, then SIGKILL after [`STOP_GRACE`].
async fn stop_nodes(nodes: &mut [Child]) {
    stop_all(nodes, STOP_GRACE, |node| {
        eprintln!(
            "launch: {} did not stop within {STOP_GRACE:?} of SIGINT; killing it",
            node.name()
        )
    })
    .await;
}

/// Waits for the world (the last node) to finish, a node to exit, or a signal; kills a
/// world that has not come up within `world_up_timeout`.
async fn watch(
    nodes: &mut [Child],
    signals: &mut ShutdownSignals,
    world_up_timeout: Duration,
) -> Result<(), Stopped> {
    let world = nodes.len() - 1;
    let world_up_deadline = tokio::time::Instant::now() + world_up_timeout;
    let mut world_up = false;
    loop {
        tokio::select! {
            signal = signals.recv() => {
                eprintln!("launch: {signal}: stopping every node");
                return Ok(());
            }
            () = tokio::time::sleep(WATCH_EVERY) => {}
        }
        let exited = nodes.iter_mut().position(|node| {
            let running = node.status().is_none();
            running && node.exited().is_some()
        });
        if !world_up {
            world_up = node_log(&nodes[world]).is_some_and(|text| text.contains(WORLD_UP_LINE));
            if !world_up && exited.is_none() && tokio::time::Instant::now() >= world_up_deadline {
                // Stuck in RustDDS (see WORLD_UP_LINE): SIGINT would go unanswered.
                nodes[world].kill().await;
                return Err(Stopped::WorldNeverCameUp);
            }
        }
        let Some(i) = exited else { continue };
        let status = nodes[i].status().unwrap_or_default();
        if i == world && status.success() {
            return Ok(());
        }
        if i == world && status.code() == Some(i32::from(super::NEVER_CAME_UP_EXIT_CODE)) {
            return Err(Stopped::TeamNotWhole);
        }
        return Err(Stopped::Unexpectedly(format!(
            "{} stopped unexpectedly ({}); see {}",
            nodes[i].name(),
            describe(status),
            log_name(&nodes[i])
        )));
    }
}

fn node_log(node: &Child) -> Option<String> {
    std::fs::read_to_string(node.log()?).ok()
}

fn log_name(node: &Child) -> String {
    node.log()
        .map_or_else(String::new, |p| p.display().to_string())
}

impl Plan {
    /// Resolves and checks the arguments: the config, the team and its weights, the
    /// agent ids named, the domain, the world's start-up time and the output folder.
    fn new(args: LaunchArgs) -> Result<Self, Failure> {
        let config_path = config_for(args.config.as_ref(), args.weights.as_ref());
        let config = load_config(&config_path)?;
        let team = team_size(args.team, &config)?;
        check_team_args(&args, team)?;
        let domain_id = resolve_domain(args.domain_id)?;
        let world_up_timeout = Duration::try_from_secs_f64(args.world_up_timeout_s)
            .ok()
            .filter(|t| !t.is_zero())
            .ok_or_else(|| {
                Failure::bad_input(anyhow!(
                    "--world-up-timeout-s {}: must be a number of seconds above 0",
                    args.world_up_timeout_s
                ))
            })?;
        let out = args
            .out
            .clone()
            .unwrap_or_else(|| default_out(&config_path));
        Ok(Self {
            config_arg: config_path.display().to_string(),
            team,
            domain_id,
            world_up_timeout,
            logs: out.join("logs"),
            out,
            args,
        })
    }

    /// `--config C --team N --domain-id D`, then `extra`.
    fn common(&self, extra: &[String]) -> Vec<String> {
        let mut v = vec![
            "--config".to_owned(),
            self.config_arg.clone(),
            "--team".to_owned(),
            self.team.to_string(),
            "--domain-id".to_owned(),
            self.domain_id.to_string(),
        ];
        v.extend_from_slice(extra);
        v
    }

    fn recorder_args(&self) -> Vec<String> {
        vec![
            "record".to_owned(),
            "--out".to_owned(),
            self.out.join("bag").display().to_string(),
            "--domain-id".to_owned(),
            self.domain_id.to_string(),
        ]
    }

    fn analyst_args(&self) -> Vec<String> {
        let mut v = vec![
            "analyst".to_owned(),
            "--config".to_owned(),
            self.config_arg.clone(),
            "--domain-id".to_owned(),
            self.domain_id.to_string(),
            "--episodes-per-report".to_owned(),
            self.args.episodes_per_report.to_string(),
            "--out-dir".to_owned(),
            self.out.join("analyst").display().to_string(),
        ];
        if self.args.no_images {
            v.push("--no-images".to_owned());
        }
        v
    }

    fn agent_args(&self, id: u32) -> Vec<String> {
        let args = &self.args;
        let mut v = vec!["agent".to_owned(), "--id".to_owned(), id.to_string()];
        v.extend(
            self.common(&[
                "--mode".to_owned(),
                match args.mode {
                    ModeArg::Greedy => "greedy",
                    ModeArg::Train => "train",
                }
                .to_owned(),
                "--seed".to_owned(),
                args.seed.to_string(),
                "--log-file".to_owned(),
                self.logs
                    .join(format!("agent_{id}.node.log"))
                    .display()
                    .to_string(),
            ]),
        );
        if let Some(dir) = &args.weights {
            v.push("--weights".to_owned());
            v.push(dir.display().to_string());
        }
        if args.publish_decisions.contains(&id) {
            v.push("--publish-decisions".to_owned());
        }
        v
    }

    fn world_args(&self) -> Vec<String> {
        let args = &self.args;
        let mut v = vec!["world".to_owned()];
        // The recorder and the analyst read the states too: the world waits for them
        // as for the team, so the bag and the live analysis miss no first step.
        let observers = usize::from(args.record) + usize::from(!args.no_analyst);
        v.extend(self.common(&[
            "--observers".to_owned(),
            observers.to_string(),
            "--episodes".to_owned(),
            args.episodes.to_string(),
            "--seed".to_owned(),
            args.seed.to_string(),
            "--step-log".to_owned(),
            self.out.join("steps.csv").display().to_string(),
        ]));
        if args.no_markers {
            v.push("--no-markers".to_owned());
        }
        if args.whole_team {
            v.push("--whole-team".to_owned());
        }
        v
    }

    /// Starts the recorder, the analyst, the agents (but those started by hand) and,
    /// last, the world, each `boxpush-node` with its log in OUT/logs/<node>.log.
    fn start_nodes(&self, nodes: &mut Vec<Child>) -> Result<(), Failure> {
        // `boxpush-node`: the same node code without libtorch, whose start-up cost a
        // launch would otherwise pay once per node (docs/profile.md).
        let program = super::node_program()?;
        let mut spawn = |name: &str, args: Vec<String>| -> Result<(), Failure> {
            let log = self.logs.join(format!("{name}.log"));
            let child =
                Child::spawn(name, &program, &args, Some(&log)).map_err(anyhow::Error::from)?;
            nodes.push(child);
            Ok(())
        };
        if self.args.record {
            spawn("recorder", self.recorder_args())?;
        }
        if !self.args.no_analyst {
            spawn("analyst", self.analyst_args())?;
        }
        for id in 0..self.team {
            if self.args.manual_agent.contains(&id) {
                eprintln!(
                    "launch: agent {id} is yours to start; run:\n  {} {}",
                    program.display(),
                    self.agent_args(id).join(" ")
                );
                continue;
            }
            spawn(&format!("agent_{id}"), self.agent_args(id))?;
        }
        spawn("world", self.world_args())
    }

    /// Launch's result from how the watch ended and how each node stopped.
    fn conclude(&self, outcome: Result<(), Stopped>, nodes: &[Child]) -> Result<(), Failure> {
        let failed: Vec<String> = nodes
            .iter()
            .filter_map(|node| match node.status() {
                Some(status) if status.success() => None,
                Some(status) => Some(format!(
                    "{} ({}; see {})",
                    node.name(),
                    describe(status),
                    log_name(node)
                )),
                None => Some(format!("{} (status unknown)", node.name())),
            })
            .collect();
        match outcome {
            Err(Stopped::WorldNeverCameUp) => Err(Failure::node_never_came_up(anyhow!(
                "the world did not create its topics within {:?} (no \"{WORLD_UP_LINE}\" \
                 in {}), so nothing ran: RustDDS 0.15.1 can deadlock while a node creates its \
                 endpoints during heavy discovery (Atostek/RustDDS#440); run the same command again",
                self.world_up_timeout,
                nodes.last().map_or_else(String::new, log_name)
            ))),
            Err(Stopped::TeamNotWhole) => Err(Failure::node_never_came_up(anyhow!(
                "the world's team was not whole when its start-up wait ended, so nothing ran \
                 (see {}): an agent can stay stuck in its DDS start-up \
                 (Atostek/RustDDS#440); run the same command again",
                nodes.last().map_or_else(String::new, log_name)
            ))),
            Err(Stopped::Unexpectedly(first)) => Err(Failure::from(anyhow!(
                "{first}{}",
                if failed.len() > 1 {
                    format!("; not clean either: {}", failed.join(", "))
                } else {
                    String::new()
                }
            ))),
            Ok(()) if !failed.is_empty() => Err(Failure::from(anyhow!(
                "nodes that did not stop cleanly: {}",
                failed.join(", ")
            ))),
            Ok(()) => {
                println!(
                    "launch: all {} nodes stopped cleanly; outputs in {}",
                    nodes.len(),
                    self.out.display()
                );
                Ok(())
            }
        }
    }
}

/// Refuses greedy mode without a weight file per agent, and agent ids not in the team.
fn check_team_args(args: &LaunchArgs, team: u32) -> Result<(), Failure> {
    if args.mode == ModeArg::Greedy {
        let Some(dir) = &args.weights else {
            return Err(Failure::bad_input(anyhow!(
                "greedy mode needs --weights DIR (a `boxpush train` run folder)"
            )));
        };
        for id in 0..team {
            let file = dir.join(boxpush_agent::agent_file_name(id as usize));
            if !file.exists() {
                return Err(Failure::bad_input(anyhow!(
                    "{} is missing: --weights must hold one file per agent of the team of {team}",
                    file.display()
                )));
            }
        }
    }
    for &id in args.manual_agent.iter().chain(&args.publish_decisions) {
        if id >= team {
            return Err(Failure::bad_input(anyhow!(
                "agent {id} is not in the team of {team} (ids 0..{})",
                team - 1
            )));
        }
    }
    Ok(())
}

/// runs/launch/<config stem>__<unix seconds>.
fn default_out(config_path: &Path) -> PathBuf {
    let stem = config_path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "config".into());
    let secs = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    PathBuf::from("runs")
        .join("launch")
        .join(format!("{stem}__{secs}"))
}
