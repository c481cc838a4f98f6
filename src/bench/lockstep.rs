//! `boxpush-bench lockstep`: the node set's lockstep (`boxpush launch`, greedy, N agent
//! processes) against the bare ros2-client exchange of the same shape, in one run.
//!
//! The bare exchange is `boxpush-bench exchange` (hidden): one leader process publishes a
//! `BoxState` per step on `/box_world/state` and waits for one `PushChoice` per follower on
//! `/team/push_choice` before the next step; N follower processes answer every state. Same
//! messages, topics and QoS (`boxpush_node::topic`), same discovery wait, same publish, on a
//! domain of its own, with no world, no network and no logging in the loop.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context as _};
use boxpush_msgs::{BoxState, PushChoice, PUSH_CHOICE_TOPIC, STATE_TOPIC};
use boxpush_node::{parse_domain_id, topic, RosNode, ShutdownSignals};
use clap::{Args, ValueEnum};

use crate::cli::{load_config, resolve_config, Failure};

/// Lockstep steps per second with N agent processes, greedy, against the bare ros2-client
/// exchange of the same shape (one process publishes a state, N processes answer, the next
/// state waits for all N), and the lockstep with the world's markers and /tf against
/// without them, measured in rotating repeats in one run. Prints every repeat, the medians
/// and the ratios real / bare and markers on / off. Build with --release (scripts/bench-lockstep
/// does).
#[derive(Debug, Args)]
pub struct LockstepBenchArgs {
    /// Task config (ROS 2 parameter file) [default: config/strong.yaml].
    #[arg(long)]
    config: Option<PathBuf>,
    /// Agent processes (and bare followers).
    #[arg(long, default_value_t = 10)]
    agents: u32,
    /// Steps per repeat of the bare exchange; the real run does as many episodes as cover
    /// them.
    #[arg(long, default_value_t = 3000)]
    steps: u32,
    /// Repeats of each; the medians are reported.
    #[arg(long, default_value_t = 5)]
    repeats: usize,
    /// A `boxpush train` run folder for a team of --agents [default: a team trained for 10
    /// episodes, in a temporary folder].
    #[arg(long, value_name = "DIR")]
    weights: Option<PathBuf>,
    /// The bare exchange's ROS domain; the real run uses the next one.
    #[arg(long, default_value_t = 150, value_parser = parse_domain_id)]
    domain_id: u16,
    /// Keep the run folders (logs, step logs) here [default: a temporary folder].
    #[arg(long)]
    out: Option<PathBuf>,
    /// Record both lockstep runs (`launch --record`): the recorder subscribes to the
    /// markers and `/tf`, so the world builds and sends them every step, as with a viewer
    /// (without this nobody watches and the world only keeps the trace).
    #[arg(long)]
    watched: bool,
}

/// Which side of the bare exchange this process is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Role {
    /// Publishes the states and waits for every follower's answer.
    Leader,
    /// Answers every state.
    Follower,
}

/// One process of the bare exchange.
#[derive(Debug, Args)]
pub struct ExchangeArgs {
    #[arg(long, value_enum)]
    role: Role,
    /// Followers the leader waits for.
    #[arg(long, default_value_t = 10)]
    agents: u32,
    /// The follower's id.
    #[arg(long, default_value_t = 0)]
    id: u32,
    /// Steps the leader runs.
    #[arg(long, default_value_t = 3000)]
    steps: u32,
    #[arg(long, value_parser = parse_domain_id)]
    domain_id: u16,
    /// A follower that also computes the agent's greedy Q-values (as `boxpush agent`
    /// does, from DIR/agent_<id>.safetensors) before answering: the agent's decision cost
    /// without the rest of the agent node.
    #[arg(long, value_name = "DIR")]
    q_values_from: Option<PathBuf>,
    /// With --q-values-from: compute the greedy choice with a plain-Rust forward pass of
    /// the same weights instead of libtorch, and count the states where the two disagree.
    #[arg(long)]
    plain_forward: bool,
}

/// A greedy policy evaluated in plain Rust from an agent's weights (PyTorch `[out, in]`
/// layout: hidden layers, then the advantage head, then the value head when dueling).
struct PlainPolicy {
    layers: Vec<(Vec<f32>, Vec<f32>)>,
    dueling: bool,
}

impl PlainPolicy {
    fn greedy(&self, state: &[f32; 9]) -> u8 {
        let affine = |(w, b): &(Vec<f32>, Vec<f32>), x: &[f32]| -> Vec<f32> {
            b.iter()
                .enumerate()
                .map(|(o, bias)| {
                    let row = &w[o * x.len()..(o + 1) * x.len()];
                    bias + row.iter().zip(x).map(|(w, x)| w * x).sum::<f32>()
                })
                .collect()
        };
        let heads = if self.dueling { 2 } else { 1 };
        let hidden = self.layers.len() - heads;
        let mut x = state.to_vec();
        for layer in &self.layers[..hidden] {
            x = affine(layer, &x).into_iter().map(|v| v.max(0.0)).collect();
        }
        let mut q = affine(&self.layers[hidden], &x);
        if self.dueling {
            let value = affine(&self.layers[hidden + 1], &x)[0];
            let mean = q.iter().sum::<f32>() / q.len() as f32;
            for v in &mut q {
                *v = value + *v - mean;
            }
        }
        let mut best = 0;
        for (i, v) in q.iter().enumerate() {
            if *v > q[best] {
                best = i;
            }
        }
        best as u8
    }
}

/// How long the leader waits for the followers to be discovered.
const DISCOVERY_TIMEOUT: Duration = Duration::from_secs(60);
/// How long the leader waits for one step's answers before it gives up.
const ANSWER_TIMEOUT: Duration = Duration::from_secs(5);
/// How long any benchmark process may run.
const PROCESS_TIMEOUT: Duration = Duration::from_secs(300);

fn runtime() -> Result<tokio::runtime::Runtime, Failure> {
    tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("starting the async runtime")
        .map_err(Failure::from)
}

/// The episode number of the leader's last state, which tells the followers to stop. A
/// follower answers every other state that is not `done`, as an agent does, so it can also
/// serve a real `boxpush world` (to measure the world's side alone).
const STOP_EPISODE: u32 = u32::MAX;

fn state(step: u32, done: bool) -> BoxState {
    BoxState {
        episode: if done { STOP_EPISODE } else { 0 },
        step,
        state: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -1.0],
        x_m: 4.0,
        y_m: 5.0,
        heading_deg: 0.0,
        reward: -0.5,
        done,
        success: false,
    }
}

/// Runs one side of the bare exchange.
pub fn exchange(args: ExchangeArgs) -> Result<(), Failure> {
    runtime()?.block_on(async {
        let mut signals = ShutdownSignals::install().map_err(anyhow::Error::from)?;
        let stop = async move {
            signals.recv().await;
        };
        match args.role {
            Role::Leader => leader(&args, stop).await,
            Role::Follower => follower(&args, stop).await,
        }
        .map_err(Failure::from)
    })
}

async fn leader(
    args: &ExchangeArgs,
    stop: impl std::future::Future<Output = ()>,
) -> anyhow::Result<()> {
    let n = args.agents as usize;
    let mut ros = RosNode::start(
        args.domain_id,
        "/bench",
        "exchange_leader",
        boxpush_node::NodeParameters::new(),
    )?;
    let node = ros.node_mut();
    let states = topic::publisher::<BoxState>(node, STATE_TOPIC)?;
    let choices = topic::subscription::<PushChoice>(node, PUSH_CHOICE_TOPIC)?;
    let mut stop = std::pin::pin!(stop);
    let result: anyhow::Result<f64> = async {
        // The world's start-up rule: every follower's publisher and reader discovered, then
        // 200 ms for them to match our writer.
        let started = Instant::now();
        loop {
            let writers = ros.node().publisher_count(PUSH_CHOICE_TOPIC);
            let readers = states.get_subscription_count(ros.node());
            if writers >= n && readers >= n {
                tokio::time::sleep(Duration::from_millis(200)).await;
                break;
            }
            if started.elapsed() > DISCOVERY_TIMEOUT {
                bail!("only {writers} of {n} followers discovered in {DISCOVERY_TIMEOUT:?}");
            }
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
        let mut answered = vec![false; n];
        let started = Instant::now();
        for step in 0..args.steps {
            if !topic::publish(&states, STATE_TOPIC, state(step, false)).await? {
                bail!("DDS did not take state {step}");
            }
            answered.fill(false);
            let mut count = 0;
            while count < n {
                let answer = tokio::select! {
                    biased;
                    () = &mut stop => bail!("stopped by a signal"),
                    answer = tokio::time::timeout(ANSWER_TIMEOUT, choices.async_take()) => answer,
                };
                let (choice, _) = answer
                    .map_err(|_| {
                        anyhow!("step {step}: {count} of {n} answers in {ANSWER_TIMEOUT:?}")
                    })?
                    .map_err(|err| anyhow!("reading an answer: {err}"))?;
                let id = choice.agent_id as usize;
                if choice.step == step && id < n && !answered[id] {
                    answered[id] = true;
                    count += 1;
                }
            }
        }
        let secs = started.elapsed().as_secs_f64();
        // Tells the followers to stop.
        topic::publish(&states, STATE_TOPIC, state(args.steps, true)).await?;
        tokio::time::sleep(Duration::from_millis(200)).await;
        Ok(secs)
    }
    .await;
    drop((states, choices));
    ros.shutdown().await;
    let secs = result?;
    println!(
        "exchange: {} steps with {n} followers in {secs:.3} s: {:.1} steps/s",
        args.steps,
        f64::from(args.steps) / secs
    );
    Ok(())
}

async fn follower(
    args: &ExchangeArgs,
    stop: impl std::future::Future<Output = ()>,
) -> anyhow::Result<()> {
    let agent = match &args.q_values_from {
        Some(dir) => {
            let config_path = dir.join("config.yaml");
            let config = load_config(&config_path).map_err(|f| f.error)?;
            let file = dir.join(boxpush_agent::weights::agent_file_name(args.id as usize));
            let params = boxpush_agent::weights::load_agent(&file, config.dqn(), &config_path)?;
            let plain = args.plain_forward.then(|| PlainPolicy {
                layers: params.layers.clone(),
                dueling: config.dqn().dueling,
            });
            Some((
                boxpush_agent::Learner::from_params(config.dqn(), &params, 0, args.id as usize),
                plain,
            ))
        }
        None => None,
    };
    let mut ros = RosNode::start(
        args.domain_id,
        "/bench",
        &format!("exchange_follower_{}", args.id),
        boxpush_node::NodeParameters::new(),
    )?;
    let node = ros.node_mut();
    // As an agent does: the state reader before the choice publisher.
    let states = topic::subscription::<BoxState>(node, STATE_TOPIC)?;
    let choices = topic::publisher::<PushChoice>(node, PUSH_CHOICE_TOPIC)?;
    let mut stop = std::pin::pin!(stop);
    let (mut checked, mut compared, mut mismatches) = (0u64, 0u32, 0u32);
    let result: anyhow::Result<()> = async {
        loop {
            let sample = tokio::select! {
                biased;
                () = &mut stop => return Ok(()),
                sample = states.async_take() => sample,
            };
            let Ok((mut state, _)) = sample else { continue };
            while let Ok(Some((newer, _))) = states.take() {
                state = newer;
            }
            if state.done {
                if state.episode == STOP_EPISODE {
                    return Ok(());
                }
                continue;
            }
            let observation = state.state.map(|v| v as f32);
            let region = match &agent {
                Some((_, Some(plain))) => {
                    let action = plain.greedy(&observation);
                    checked += 1;
                    if checked % 16 == 0 {
                        // Now and then, the learner's own forward pass on the same state.
                        let torch = agent
                            .as_ref()
                            .map(|(a, _)| a.greedy_action(0, &observation))
                            .unwrap_or_default();
                        mismatches += u32::from(torch != action);
                        compared += 1;
                    }
                    action + 1
                }
                Some((learner, None)) => learner.greedy_action(0, &observation) + 1,
                None => 1,
            };
            let choice = PushChoice {
                agent_id: args.id,
                episode: state.episode,
                step: state.step,
                region,
            };
            if !topic::publish(&choices, PUSH_CHOICE_TOPIC, choice).await? {
                bail!("DDS did not take the answer to step {}", state.step);
            }
        }
    }
    .await;
    drop((states, choices));
    ros.shutdown().await;
    if args.plain_forward {
        println!("follower {}: plain forward and the learner's forward disagreed on {mismatches} of {compared} states", args.id);
    }
    result
}

/// A child process killed if the benchmark lets go of it early.
struct Proc(Child);

impl Drop for Proc {
    fn drop(&mut self) {
        if let Ok(None) = self.0.try_wait() {
            let _ = self.0.kill();
            let _ = self.0.wait();
        }
    }
}

/// Which program a child runs: this one (`boxpush-bench exchange`), or the product
/// `boxpush` beside it (`train`, `launch`: what the benchmark times).
#[derive(Clone, Copy)]
enum Program {
    Bench,
    Boxpush,
}

fn spawn(program: Program, args: &[String], log: &Path) -> anyhow::Result<Proc> {
    let exe = match program {
        Program::Bench => {
            std::env::current_exe().context("finding the boxpush-bench executable")?
        }
        Program::Boxpush => crate::cli::product_program().map_err(|f| f.error)?,
    };
    let file = std::fs::File::create(log).with_context(|| format!("creating {}", log.display()))?;
    let child = Command::new(exe)
        .args(args)
        .stdin(Stdio::null())
        .stdout(file.try_clone()?)
        .stderr(file)
        .env("RUST_LOG", "warn,rustdds=error,ros2_client=error")
        .spawn()
        .context("starting a benchmark process")?;
    Ok(Proc(child))
}

fn wait(proc: &mut Proc, what: &str, log: &Path) -> anyhow::Result<()> {
    let started = Instant::now();
    loop {
        if let Some(status) = proc.0.try_wait()? {
            if status.success() {
                return Ok(());
            }
            bail!("{what} failed ({status}); see {}", log.display());
        }
        if started.elapsed() > PROCESS_TIMEOUT {
            bail!("{what} ran past {PROCESS_TIMEOUT:?}; see {}", log.display());
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// The number just before `unit` in `line` (e.g. "1234.5 steps/s").
fn number_before(line: &str, unit: &str) -> Option<f64> {
    let head = &line[..line.find(unit)?];
    head.trim_end().rsplit(' ').next()?.parse().ok()
}

fn bare_once(args: &LockstepBenchArgs, dir: &Path) -> anyhow::Result<f64> {
    std::fs::create_dir_all(dir)?;
    let s = |v: &str| v.to_owned();
    let domain = args.domain_id.to_string();
    let mut followers = Vec::new();
    for id in 0..args.agents {
        let log = dir.join(format!("follower_{id}.log"));
        let argv = [
            s("exchange"),
            s("--role"),
            s("follower"),
            s("--id"),
            id.to_string(),
            s("--domain-id"),
            domain.clone(),
        ];
        followers.push((spawn(Program::Bench, &argv, &log)?, log));
    }
    let log = dir.join("leader.log");
    let argv = [
        s("exchange"),
        s("--role"),
        s("leader"),
        s("--agents"),
        args.agents.to_string(),
        s("--steps"),
        args.steps.to_string(),
        s("--domain-id"),
        domain,
    ];
    let mut leader = spawn(Program::Bench, &argv, &log)?;
    wait(&mut leader, "the exchange leader", &log)?;
    for (id, (follower, log)) in followers.iter_mut().enumerate() {
        wait(follower, &format!("exchange follower {id}"), log)?;
    }
    let text = std::fs::read_to_string(&log)?;
    text.lines()
        .find(|l| l.starts_with("exchange: "))
        .and_then(|l| number_before(l, "steps/s"))
        .ok_or_else(|| anyhow!("no rate in {}", log.display()))
}

fn real_once(
    args: &LockstepBenchArgs,
    weights: &Path,
    episodes: u64,
    markers: bool,
    dir: &Path,
) -> anyhow::Result<(f64, String)> {
    let log = dir.with_extension("log");
    let s = |v: &str| v.to_owned();
    let mut argv = vec![
        s("launch"),
        s("--weights"),
        weights.display().to_string(),
        s("--team"),
        args.agents.to_string(),
        s("--episodes"),
        episodes.to_string(),
        s("--seed"),
        s("0"),
        s("--domain-id"),
        (args.domain_id + 1).to_string(),
        s("--no-analyst"),
        s("--out"),
        dir.display().to_string(),
    ];
    if !markers {
        argv.push(s("--no-markers"));
    }
    if args.watched {
        argv.push(s("--record"));
    }
    let mut launch = spawn(Program::Boxpush, &argv, &log)?;
    wait(&mut launch, "boxpush launch", &log)?;
    let world_log = dir.join("logs").join("world.log");
    let text = std::fs::read_to_string(&world_log)
        .with_context(|| format!("reading {}", world_log.display()))?;
    let summary = text
        .lines()
        .find(|l| l.starts_with("box_world: "))
        .ok_or_else(|| anyhow!("no summary in {}", world_log.display()))?
        .to_owned();
    if !summary.contains("absent agent-steps 0,") {
        bail!("agents were absent, so the run waited on timeouts: {summary}");
    }
    let rate =
        number_before(&summary, "steps/s").ok_or_else(|| anyhow!("no rate in: {summary}"))?;
    Ok((rate, summary))
}

fn median(values: &[f64]) -> f64 {
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    if v.len() % 2 == 1 {
        v[v.len() / 2]
    } else {
        (v[v.len() / 2 - 1] + v[v.len() / 2]) / 2.0
    }
}

/// Runs the benchmark.
pub fn run(args: LockstepBenchArgs) -> Result<(), Failure> {
    if args.agents == 0 || args.steps == 0 || args.repeats == 0 {
        return Err(Failure::bad_input(anyhow!(
            "--agents, --steps and --repeats must be at least 1"
        )));
    }
    if args.domain_id >= boxpush_node::MAX_DOMAIN_ID {
        return Err(Failure::bad_input(anyhow!(
            "--domain-id must leave room for the next domain (at most {})",
            boxpush_node::MAX_DOMAIN_ID - 1
        )));
    }
    let config_path = resolve_config(args.config.clone());
    let config = load_config(&config_path)?;
    let max_steps = u64::from(config.world().max_steps()).max(1);
    let tmp = tempfile::tempdir().context("creating a temporary folder")?;
    let out = args.out.clone().unwrap_or_else(|| tmp.path().to_path_buf());
    let weights = match &args.weights {
        Some(dir) => dir.clone(),
        None => {
            let train_out = out.join("train");
            let s = |v: &str| v.to_owned();
            let argv = [
                s("train"),
                s("--config"),
                config_path.display().to_string(),
                s("--team"),
                args.agents.to_string(),
                s("--seeds"),
                s("0"),
                s("--episodes"),
                s("10"),
                s("--eval-runs"),
                s("1"),
                s("--out-dir"),
                train_out.display().to_string(),
            ];
            std::fs::create_dir_all(&out).context("creating the output folder")?;
            let log = out.join("train.log");
            let mut train = spawn(Program::Boxpush, &argv, &log)?;
            wait(&mut train, "boxpush train", &log)?;
            let stem = config_path
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default();
            train_out.join(format!("{stem}__team{}__seed0", args.agents))
        }
    };
    // Episodes of greedy pushing that cover --steps (a team that reaches the goal early runs
    // shorter episodes; the rate is per step either way).
    let episodes = u64::from(args.steps).div_ceil(max_steps);
    println!(
        "lockstep, {} agent processes, greedy ({} episodes of at most {max_steps} steps), \
         against the bare ros2-client exchange ({} steps), {} alternating repeats{}",
        args.agents,
        episodes,
        args.steps,
        args.repeats,
        if args.watched {
            "; both lockstep runs recorded (the markers and /tf watched)"
        } else {
            ""
        }
    );
    // Three arms, in a rotating order so that none always runs first: the bare exchange,
    // the lockstep with the world's markers and /tf (the default), and without them.
    let (mut bare, mut real, mut plain) = (Vec::new(), Vec::new(), Vec::new());
    for repeat in 0..args.repeats {
        for arm in 0..3 {
            match (arm + repeat) % 3 {
                0 => {
                    let rate = bare_once(&args, &out.join(format!("bare_{repeat}")))?;
                    println!("repeat {repeat}: bare exchange {rate:.1} steps/s");
                    bare.push(rate);
                }
                which => {
                    let markers = which == 1;
                    let label = if markers { "markers" } else { "no_markers" };
                    let (rate, summary) = real_once(
                        &args,
                        &weights,
                        episodes,
                        markers,
                        &out.join(format!("real_{label}_{repeat}")),
                    )?;
                    println!(
                        "repeat {repeat}: lockstep ({}) {rate:.1} steps/s ({summary})",
                        if markers { "markers on" } else { "markers off" }
                    );
                    if markers { &mut real } else { &mut plain }.push(rate);
                }
            }
        }
    }
    let (bare_median, real_median, plain_median) = (median(&bare), median(&real), median(&plain));
    println!(
        "median: lockstep {real_median:.1} steps/s, bare exchange {bare_median:.1} steps/s, \
         ratio lockstep/bare {:.3} over {} repeats",
        real_median / bare_median,
        args.repeats
    );
    println!(
        "median: lockstep with markers {real_median:.1} steps/s, without {plain_median:.1} \
         steps/s, ratio markers on/off {:.3}",
        real_median / plain_median
    );
    drop(tmp);
    Ok(())
}
