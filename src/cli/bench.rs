//! `boxpush bench`: throughput measurements that belong in the README, run
//! as a subcommand (never as timed tests) so they can be repeated on a quiet
//! machine and reported as medians.

use std::hint::black_box;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use boxpush_box_world::{random_regions, BoxWorld, Region};
use clap::{Args, Subcommand};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::{load_config, resolve_config, Failure};

mod lockstep;
pub use lockstep::{ExchangeArgs, LockstepBenchArgs};

/// Benchmarks.
#[derive(Debug, Subcommand)]
pub enum BenchCommand {
    World(WorldBenchArgs),
    Update(UpdateBenchArgs),
    Lockstep(LockstepBenchArgs),
    /// One side of the bare exchange that `bench lockstep` measures against.
    #[command(hide = true)]
    Exchange(ExchangeArgs),
}

/// Box-world steps per second on one core, agents choosing regions
/// uniformly at random, episodes reset as they end. Prints every repeat and
/// the median. Build with --release (scripts/boxpush does).
#[derive(Debug, Args)]
pub struct WorldBenchArgs {
    /// Task config (ROS 2 parameter file) [default: config/strong.yaml].
    #[arg(long)]
    config: Option<PathBuf>,
    /// Team size.
    #[arg(long, default_value_t = 10)]
    team: usize,
    /// Steps per repeat.
    #[arg(long, default_value_t = 20_000_000)]
    steps: u64,
    /// Repeats; the median is reported.
    #[arg(long, default_value_t = 7)]
    repeats: usize,
    /// Seed of the world and of the random actions.
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

/// DQN gradient updates per second for a stacked team on one libtorch
/// thread: each update is one full step of every agent (sample its own
/// minibatch, target under no_grad, gather, Huber loss, Adam, target sync),
/// from a replay memory of random transitions. Network sizes, dueling head,
/// gamma and target sync come from the config. Prints every repeat and the
/// median. Build with --release (scripts/boxpush does).
#[derive(Debug, Args)]
pub struct UpdateBenchArgs {
    /// Task config (ROS 2 parameter file) [default: config/strong.yaml].
    #[arg(long)]
    config: Option<PathBuf>,
    /// Team size (agents stacked in one network).
    #[arg(long, default_value_t = 10)]
    team: usize,
    /// Minibatch per agent.
    #[arg(long, default_value_t = 32)]
    batch: usize,
    /// Team updates per repeat.
    #[arg(long, default_value_t = 2_000)]
    updates: u32,
    /// Repeats; the median is reported.
    #[arg(long, default_value_t = 7)]
    repeats: usize,
    /// Seed of the networks and the transitions.
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

pub fn run(command: BenchCommand) -> Result<(), Failure> {
    match command {
        BenchCommand::World(args) => world(args),
        BenchCommand::Update(args) => update(args),
        BenchCommand::Lockstep(args) => lockstep::run(args),
        BenchCommand::Exchange(args) => lockstep::exchange(args),
    }
}

/// Transitions in the benchmark's replay memory.
const BENCH_REPLAY_ROWS: usize = 10_000;

fn update(args: UpdateBenchArgs) -> Result<(), Failure> {
    use boxpush_agent::{rng::team_rngs, TeamLearner, TeamQNetwork, TeamReplay};
    use rand::Rng;

    let config_path = resolve_config(args.config);
    let config = load_config(&config_path)?;
    if args.repeats == 0 || args.updates == 0 || args.team == 0 || args.batch == 0 {
        return Err(Failure::bad_input(anyhow::anyhow!(
            "--team, --batch, --updates and --repeats must be at least 1"
        )));
    }
    tch::set_num_threads(1);
    let mut dqn = config.dqn().clone();
    dqn.batch_size = args.batch;
    let mut rngs = team_rngs(args.seed, args.team);
    let online = TeamQNetwork::new_random(&dqn, &mut rngs, true);
    let mut learner = TeamLearner::new(&dqn, online);
    let mut replay = TeamReplay::new(BENCH_REPLAY_ROWS, args.team);
    let mut data_rng = ChaCha8Rng::seed_from_u64(args.seed.wrapping_add(1));
    let mut state = [0.0f32; 9];
    let mut next = [0.0f32; 9];
    let mut actions = vec![0u8; args.team];
    for _ in 0..BENCH_REPLAY_ROWS {
        for v in state.iter_mut().chain(next.iter_mut()) {
            *v = data_rng.random_range(-1.0..1.0);
        }
        for a in actions.iter_mut() {
            *a = data_rng.random_range(0..6);
        }
        let reward = data_rng.random_range(-1.0..1.0);
        replay.push(&state, &actions, reward, &next, data_rng.random_bool(0.05));
    }
    println!(
        "DQN update, {} agents stacked, batch {} per agent, hidden {:?}, dueling {}, 1 thread",
        args.team, args.batch, dqn.hidden_sizes, dqn.dueling
    );
    // Warm-up: first calls allocate and pick kernels.
    for _ in 0..50 {
        let _ = black_box(learner.update(&replay, &mut rngs));
    }
    let mut rates = Vec::with_capacity(args.repeats);
    for repeat in 0..args.repeats {
        let started = Instant::now();
        for _ in 0..args.updates {
            let _ = black_box(learner.update(&replay, &mut rngs));
        }
        let rate = f64::from(args.updates) / started.elapsed().as_secs_f64();
        println!(
            "repeat {repeat}: {rate:.0} team updates/s ({:.0} agent updates/s, {:.3} ms per team update)",
            rate * args.team as f64,
            1e3 / rate
        );
        rates.push(rate);
    }
    rates.sort_by(f64::total_cmp);
    let median = rates[rates.len() / 2];
    println!(
        "median: {median:.0} team updates/s ({:.0} agent updates/s) over {} repeats",
        median * args.team as f64,
        args.repeats
    );
    Ok(())
}

fn world(args: WorldBenchArgs) -> Result<(), Failure> {
    let config_path = resolve_config(args.config);
    let config = load_config(&config_path)?;
    if args.repeats == 0 || args.steps == 0 {
        return Err(Failure::bad_input(anyhow::anyhow!(
            "--steps and --repeats must be at least 1"
        )));
    }
    let mut world =
        BoxWorld::new(config.world().clone(), args.team, args.seed).map_err(Failure::bad_input)?;
    // Its own stream, so the actions are not correlated with the world's draws.
    let mut actions_rng = ChaCha8Rng::seed_from_u64(args.seed.wrapping_add(1));
    let mut actions = vec![Region::R1; args.team];
    let mut rates = Vec::with_capacity(args.repeats);
    println!(
        "box world, {} agents, random regions, {} steps per repeat, 1 thread",
        args.team, args.steps
    );
    for repeat in 0..args.repeats {
        world.reset();
        let mut episodes = 0u64;
        let mut successes = 0u64;
        let started = Instant::now();
        for _ in 0..args.steps {
            random_regions(&mut actions_rng, &mut actions);
            let outcome = world.step(&actions).context("stepping the world")?;
            if outcome.done {
                episodes += 1;
                successes += u64::from(outcome.success);
                world.reset();
            }
            black_box(&outcome);
        }
        let secs = started.elapsed().as_secs_f64();
        let rate = args.steps as f64 / secs;
        println!(
            "repeat {repeat}: {:.2} M steps/s ({episodes} episodes, {successes} reached the goal)",
            rate / 1e6
        );
        rates.push(rate);
    }
    rates.sort_by(f64::total_cmp);
    let median = rates[rates.len() / 2];
    println!(
        "median: {:.2} M steps/s over {} repeats",
        median / 1e6,
        args.repeats
    );
    Ok(())
}
