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

/// Benchmarks.
#[derive(Debug, Subcommand)]
pub enum BenchCommand {
    World(WorldBenchArgs),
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

pub fn run(command: BenchCommand) -> Result<(), Failure> {
    match command {
        BenchCommand::World(args) => world(args),
    }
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
