//! `boxpush launch`: the whole node set as separate processes, supervised. It starts
//! `record` (with --record), `analyst`, one `agent` per team member and `world`, each a
//! `boxpush-node` subcommand (the node code without libtorch) with its own log file, waits for the world to finish its
//! episodes, then stops the rest with SIGINT. SIGINT or SIGTERM to launch is forwarded to
//! every node; a node that dies stops the run and makes launch exit non-zero, naming it.
//! `launch_scripts/` holds the same launch as a ROS 2 Python launch file and a shell script.

use std::path::{Path, PathBuf};
use std::process::{ExitStatus, Stdio};
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use anyhow::{anyhow, Context as _};
use boxpush_box_world::node::WORLD_UP_LINE;
use boxpush_node::{parse_domain_id, ShutdownSignals};
use clap::Args;
use tokio::process::{Child, Command};

use super::nodes::{config_for, resolve_domain, team_size, ModeArg};
use super::{load_config, Failure};

/// How long stopped nodes get to finish (bags, logs, the analyst's last report) before
/// they are killed.
const STOP_GRACE: Duration = Duration::from_secs(30);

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
}

/// Why the node set stopped before the world finished.
enum Stopped {
    /// A node exited or died: the message names it and its log.
    Unexpectedly(String),
    /// The world never printed [`WORLD_UP_LINE`]; it was killed.
    WorldNeverCameUp,
}

struct NodeProcess {
    name: String,
    log: PathBuf,
    child: Child,
    status: Option<ExitStatus>,
}

fn spawn(name: &str, args: &[String], logs: &Path) -> Result<NodeProcess, Failure> {
    // `boxpush-node`: the same node code without libtorch, whose start-up cost a launch
    // would otherwise pay once per node (docs/profile.md).
    let exe = super::node_program()?;
    let log = logs.join(format!("{name}.log"));
    let file = std::fs::File::create(&log)
        .with_context(|| format!("creating the log file {}", log.display()))?;
    let err = file
        .try_clone()
        .with_context(|| format!("opening {} twice", log.display()))?;
    let child = Command::new(exe)
        .args(args)
        .arg("--exit-with-parent")
        .stdin(Stdio::null())
        .stdout(file)
        .stderr(err)
        // Launch forwards SIGINT itself; a terminal's Ctrl-C must not reach them twice.
        .process_group(0)
        .kill_on_drop(true)
        .spawn()
        .with_context(|| format!("starting {name}"))?;
    Ok(NodeProcess {
        name: name.to_owned(),
        log,
        child,
        status: None,
    })
}

fn signal(process: &NodeProcess, signal: i32) {
    if process.status.is_some() {
        return;
    }
    if let Some(pid) = process.child.id() {
        // A child that has just exited may be gone already; nothing to do then.
        let _ = std::process::Command::new("kill")
            .arg(format!("-{signal}"))
            .arg(pid.to_string())
            .status();
    }
}

fn describe(status: ExitStatus) -> String {
    use std::os::unix::process::ExitStatusExt;
    match (status.code(), status.signal()) {
        (Some(code), _) => format!("exit status {code}"),
        (None, Some(sig)) => format!("signal {sig}"),
        _ => "an unknown status".to_owned(),
    }
}

/// Stops every running node with SIGINT, then SIGKILL after the grace period.
async fn stop_all(nodes: &mut [NodeProcess]) {
    for node in nodes.iter() {
        signal(node, 2);
    }
    let deadline = tokio::time::Instant::now() + STOP_GRACE;
    for node in nodes.iter_mut() {
        if node.status.is_some() {
            continue;
        }
        match tokio::time::timeout_at(deadline, node.child.wait()).await {
            Ok(Ok(status)) => node.status = Some(status),
            Ok(Err(err)) => tracing::warn!("waiting for {}: {err}", node.name),
            Err(_) => {
                eprintln!(
                    "launch: {} did not stop within {STOP_GRACE:?} of SIGINT; killing it",
                    node.name
                );
                let _ = node.child.kill().await;
                node.status = node.child.wait().await.ok();
            }
        }
    }
}

pub fn run(args: LaunchArgs) -> Result<(), Failure> {
    let config_path = config_for(args.config.as_ref(), args.weights.as_ref());
    let config = load_config(&config_path)?;
    let team = team_size(args.team, &config)?;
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
    let out = args.out.clone().unwrap_or_else(|| {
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
    });
    let logs = out.join("logs");
    std::fs::create_dir_all(&logs)
        .with_context(|| format!("creating the log folder {}", logs.display()))?;

    let config_arg = config_path.display().to_string();
    let common = |extra: &[String]| -> Vec<String> {
        let mut v = vec![
            "--config".to_owned(),
            config_arg.clone(),
            "--team".to_owned(),
            team.to_string(),
            "--domain-id".to_owned(),
            domain_id.to_string(),
        ];
        v.extend_from_slice(extra);
        v
    };
    let agent_args = |id: u32| -> Vec<String> {
        let mut v = vec!["agent".to_owned(), "--id".to_owned(), id.to_string()];
        v.extend(common(&[
            "--mode".to_owned(),
            match args.mode {
                ModeArg::Greedy => "greedy",
                ModeArg::Train => "train",
            }
            .to_owned(),
            "--seed".to_owned(),
            args.seed.to_string(),
            "--log-file".to_owned(),
            logs.join(format!("agent_{id}.node.log"))
                .display()
                .to_string(),
        ]));
        if let Some(dir) = &args.weights {
            v.push("--weights".to_owned());
            v.push(dir.display().to_string());
        }
        if args.publish_decisions.contains(&id) {
            v.push("--publish-decisions".to_owned());
        }
        v
    };

    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("starting the async runtime")?;
    runtime.block_on(async {
        let mut signals = ShutdownSignals::install().map_err(anyhow::Error::from)?;
        let mut nodes: Vec<NodeProcess> = Vec::new();
        let started = (|| -> Result<(), Failure> {
            if args.record {
                let v = vec![
                    "record".to_owned(),
                    "--out".to_owned(),
                    out.join("bag").display().to_string(),
                    "--domain-id".to_owned(),
                    domain_id.to_string(),
                ];
                nodes.push(spawn("recorder", &v, &logs)?);
            }
            if !args.no_analyst {
                let mut v = vec![
                    "analyst".to_owned(),
                    "--config".to_owned(),
                    config_arg.clone(),
                    "--domain-id".to_owned(),
                    domain_id.to_string(),
                    "--episodes-per-report".to_owned(),
                    args.episodes_per_report.to_string(),
                    "--out-dir".to_owned(),
                    out.join("analyst").display().to_string(),
                ];
                if args.no_images {
                    v.push("--no-images".to_owned());
                }
                nodes.push(spawn("analyst", &v, &logs)?);
            }
            for id in 0..team {
                if args.manual_agent.contains(&id) {
                    eprintln!(
                        "launch: agent {id} is yours to start; run:\n  {} {}",
                        super::node_program()
                            .map(|p| p.display().to_string())
                            .unwrap_or_else(|_| "boxpush-node".into()),
                        agent_args(id).join(" ")
                    );
                    continue;
                }
                nodes.push(spawn(&format!("agent_{id}"), &agent_args(id), &logs)?);
            }
            let mut v = vec!["world".to_owned()];
            // The recorder and the analyst read the states too: the world waits for them
            // as for the team, so the bag and the live analysis miss no first step.
            let observers = usize::from(args.record) + usize::from(!args.no_analyst);
            v.extend(common(&[
                "--observers".to_owned(),
                observers.to_string(),
                "--episodes".to_owned(),
                args.episodes.to_string(),
                "--seed".to_owned(),
                args.seed.to_string(),
                "--step-log".to_owned(),
                out.join("steps.csv").display().to_string(),
            ]));
            if args.no_markers {
                v.push("--no-markers".to_owned());
            }
            nodes.push(spawn("world", &v, &logs)?);
            Ok(())
        })();
        if let Err(failure) = started {
            stop_all(&mut nodes).await;
            return Err(failure);
        }
        eprintln!(
            "launch: {} nodes on ROS domain {domain_id}; logs in {}",
            nodes.len(),
            logs.display()
        );
        let world = nodes.len() - 1;
        let world_up_deadline = tokio::time::Instant::now() + world_up_timeout;
        let mut world_up = false;
        // Wait for the world to finish, a node to exit, or a signal.
        let outcome: Result<(), Stopped> = loop {
            tokio::select! {
                signal = signals.recv() => {
                    eprintln!("launch: {signal}: stopping every node");
                    break Ok(());
                }
                () = tokio::time::sleep(Duration::from_millis(50)) => {}
            }
            let mut exited = None;
            for (i, node) in nodes.iter_mut().enumerate() {
                if node.status.is_none() {
                    if let Ok(Some(status)) = node.child.try_wait() {
                        node.status = Some(status);
                        exited = Some(i);
                        break;
                    }
                }
            }
            if !world_up {
                world_up = std::fs::read_to_string(&nodes[world].log)
                    .is_ok_and(|text| text.contains(WORLD_UP_LINE));
                if !world_up && exited.is_none() && tokio::time::Instant::now() >= world_up_deadline
                {
                    // Stuck in RustDDS (see WORLD_UP_LINE): SIGINT would go unanswered.
                    let _ = nodes[world].child.kill().await;
                    nodes[world].status = nodes[world].child.wait().await.ok();
                    break Err(Stopped::WorldNeverCameUp);
                }
            }
            let Some(i) = exited else { continue };
            let (node, status) = (&nodes[i], nodes[i].status.unwrap_or_default());
            if i == world && status.success() {
                break Ok(());
            }
            break Err(Stopped::Unexpectedly(format!(
                "{} stopped unexpectedly ({}); see {}",
                node.name,
                describe(status),
                node.log.display()
            )));
        };
        stop_all(&mut nodes).await;
        let mut failed: Vec<String> = Vec::new();
        for node in &nodes {
            match node.status {
                Some(status) if status.success() => {}
                Some(status) => failed.push(format!(
                    "{} ({}; see {})",
                    node.name,
                    describe(status),
                    node.log.display()
                )),
                None => failed.push(format!("{} (status unknown)", node.name)),
            }
        }
        match outcome {
            Err(Stopped::WorldNeverCameUp) => Err(Failure::node_never_came_up(anyhow!(
                "the world did not create its topics within {world_up_timeout:?} (no \"{WORLD_UP_LINE}\" \
                 in {}), so nothing ran: RustDDS 0.15.1 can deadlock while a node creates its \
                 endpoints during heavy discovery (Atostek/RustDDS#440); run the same command again",
                nodes[world].log.display()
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
                    out.display()
                );
                Ok(())
            }
        }
    })
}
