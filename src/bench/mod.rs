//! `boxpush-bench`: throughput measurements, a program of their own (never timed tests,
//! and not part of the product `boxpush`), so they can be repeated on a quiet machine and
//! reported as medians beside a peer measured in the same run. They live beside the
//! command line, not in it: only `src/bin/boxpush-bench.rs` reaches this module.

use std::hint::black_box;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use boxpush_box_world::{random_regions, BoxWorld, Region};
use clap::{Args, Parser, Subcommand};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::cli::{load_config, resolve_config, Failure};

mod lockstep;
pub use lockstep::{ExchangeArgs, LockstepBenchArgs};

/// Throughput benchmarks of boxpush, as medians of repeats on this machine (never timed
/// tests): a program of their own, so the product `boxpush` neither ships them nor links
/// libtorch (the update benchmark's yardstick).
#[derive(Debug, Parser)]
#[command(name = "boxpush-bench", version, long_about = None)]
struct BenchCli {
    #[command(subcommand)]
    command: BenchCommand,
}

/// `boxpush-bench`'s main.
pub fn run_bench() -> Result<(), Failure> {
    let cli = BenchCli::parse();
    crate::cli::init_tracing(None);
    run(cli.command)
}

/// Benchmarks.
#[derive(Debug, Subcommand)]
pub enum BenchCommand {
    World(WorldBenchArgs),
    Update(UpdateBenchArgs),
    Lockstep(LockstepBenchArgs),
    Render(RenderBenchArgs),
    /// One side of the bare exchange that `bench lockstep` measures against.
    #[command(hide = true)]
    Exchange(ExchangeArgs),
}

/// Box-world steps per second on one core, agents choosing regions
/// uniformly at random, episodes reset as they end. Prints every repeat and
/// the median. Build with --release (scripts/boxpush-bench does).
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

/// The DQN update's cost per agent, against a FLOP floor. For each team
/// size, a learner of one member (one team) and one of `--stack` members
/// (as a sweep or `predict` stacks its seeds) on one thread: each stack
/// update is one full step of every agent of every member (sample its own
/// minibatch from its member's own full replay memory of random transitions
/// (`replay_capacity` of the config, so that the stack's memories weigh on
/// the caches as in training),
/// target, gather, Huber loss, Adam, target sync). The floor is the FLOP
/// count of the update's matrix products (from the layer specs) at the
/// sgemm rate that libtorch's `mm` reaches in this process, on this core,
/// under its pinned MKL (`MKL_CBWR=COMPATIBLE,STRICT`, see
/// `boxpush_agent::cpu::pin_kernels`), sampled between the repeats. Network
/// sizes, dueling head, gamma and target sync come from the config. Prints
/// every repeat and a table of medians. Build with --release (scripts/boxpush
/// does).
#[derive(Debug, Args)]
pub struct UpdateBenchArgs {
    /// Task config (ROS 2 parameter file) [default: config/strong.yaml].
    #[arg(long)]
    config: Option<PathBuf>,
    /// Team sizes, comma-separated (`--team 20` times one size).
    #[arg(long, alias = "team", value_delimiter = ',', default_values_t = [1, 5, 10, 20])]
    teams: Vec<usize>,
    /// Members of the full stack; every team size is timed at stack 1 and
    /// at this stack. The default is the 10 seeds a sweep or predict stacks.
    #[arg(long, default_value_t = 10)]
    stack: usize,
    /// Minibatch per agent.
    #[arg(long, default_value_t = 32)]
    batch: usize,
    /// Agent updates per repeat, rounded up to whole stack updates (one
    /// stack update is team x stack agent updates).
    #[arg(long, default_value_t = 20_000)]
    agent_updates: u64,
    /// Repeats; medians are reported.
    #[arg(long, default_value_t = 7)]
    repeats: usize,
    /// Seed of the networks and the transitions (member m uses seed + m).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Skip the sgemm samples and the floor (for a profile of the updates
    /// alone, e.g. under `perf record`).
    #[arg(long)]
    no_floor: bool,
}

/// Seconds `boxpush render` takes to animate `--steps` steps: a random team's
/// episodes in the config's world (as many as the steps need, each agent's
/// region drawn uniformly every step, the regions' counts drawn as from a
/// bag), rendered to a GIF in a temporary folder, `--width` px wide. Prints
/// every repeat and the median. Build with --release (scripts/boxpush-bench does).
#[derive(Debug, Args)]
pub struct RenderBenchArgs {
    /// Task config (ROS 2 parameter file) [default: config/strong.yaml].
    #[arg(long)]
    config: Option<PathBuf>,
    /// Team size.
    #[arg(long, default_value_t = 5)]
    team: usize,
    /// Steps (frames) per render.
    #[arg(long, default_value_t = 150)]
    steps: usize,
    /// Frame width, pixels (`boxpush render --width`).
    #[arg(long, default_value_t = 640)]
    width: u32,
    /// Repeats; the median is reported.
    #[arg(long, default_value_t = 5)]
    repeats: usize,
    /// Seed of the world and of the random regions.
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

fn run(command: BenchCommand) -> Result<(), Failure> {
    match command {
        BenchCommand::World(args) => world(args),
        BenchCommand::Update(args) => update(args),
        BenchCommand::Lockstep(args) => lockstep::run(args),
        BenchCommand::Render(args) => render(args),
        BenchCommand::Exchange(args) => lockstep::exchange(args),
    }
}

/// Side of the square matrices of the sgemm floor.
pub const GEMM_SIZE: usize = 512;
/// `mm` calls per sgemm sample.
pub const GEMM_CALLS: u32 = 16;

/// The floor's yardstick: libtorch's `mm` on two fixed `GEMM_SIZE` x
/// `GEMM_SIZE` float32 matrices. The `boxpush-bench` program supplies it
/// (`src/bin/boxpush-bench.rs`), the one place that links libtorch, so that this library,
/// and with it `boxpush` and `boxpush-node`, never loads libtorch.
pub trait Sgemm {
    /// One sample: GFLOP/s of `GEMM_CALLS` products.
    fn sample(&mut self) -> f64;
}

/// Makes the yardstick from the two operands, row-major.
pub type SgemmMaker = fn(a: &[f32], b: &[f32]) -> Box<dyn Sgemm>;

static SGEMM: std::sync::OnceLock<SgemmMaker> = std::sync::OnceLock::new();

/// Gives `boxpush-bench update` its yardstick (once, before [`run_bench`]).
pub fn provide_sgemm(maker: SgemmMaker) {
    let _ = SGEMM.set(maker);
}

/// FLOP of one agent's update at minibatch `batch`, counting the matrix
/// products only (2 FLOP per multiply-add): per sample, the online and the
/// target forward pass, the weight gradients of every layer and the input
/// gradients of every layer but the first. Biases, the loss, Adam and the
/// sampling are left out; they are the update's overhead over the floor.
fn flop_per_agent_update(specs: &[boxpush_agent::LayerSpec], batch: usize) -> u64 {
    let macs = |spec: &boxpush_agent::LayerSpec| (spec.fan_in * spec.fan_out) as u64;
    let all: u64 = specs.iter().map(macs).sum();
    let first = specs.first().map_or(0, macs);
    2 * batch as u64 * (3 * all + (all - first))
}

/// The median of `values` (sorted in place).
fn median(values: &mut [f64]) -> f64 {
    values.sort_by(f64::total_cmp);
    values[values.len() / 2]
}

/// A full replay memory of `rows` random transitions for `team`.
fn random_replay(team: usize, rows: usize, rng: &mut ChaCha8Rng) -> boxpush_agent::TeamReplay {
    use rand::Rng;
    let mut replay = boxpush_agent::TeamReplay::new(rows, team);
    let mut state = [0.0f32; 9];
    let mut next = [0.0f32; 9];
    let mut actions = vec![0u8; team];
    for _ in 0..rows {
        for v in state.iter_mut().chain(next.iter_mut()) {
            *v = rng.random_range(-1.0..1.0);
        }
        for a in actions.iter_mut() {
            *a = rng.random_range(0..6);
        }
        let reward = rng.random_range(-1.0..1.0);
        replay.push(&state, &actions, reward, &next, rng.random_bool(0.05));
    }
    replay
}

/// One (team, stack) case's medians.
struct UpdateCase {
    team: usize,
    stack: usize,
    micros_per_agent: f64,
}

fn update(args: UpdateBenchArgs) -> Result<(), Failure> {
    let config_path = resolve_config(args.config.clone());
    let config = load_config(&config_path)?;
    if args.repeats == 0
        || args.agent_updates == 0
        || args.stack == 0
        || args.batch == 0
        || args.teams.is_empty()
        || args.teams.contains(&0)
    {
        return Err(Failure::bad_input(anyhow::anyhow!(
            "--teams, --stack, --batch, --agent-updates and --repeats must be at least 1"
        )));
    }
    let mut dqn = config.dqn().clone();
    dqn.batch_size = args.batch;
    let flop = flop_per_agent_update(&boxpush_agent::layer_specs(&dqn), args.batch);
    print_update_setup(&args, &dqn, flop);
    let mut floor = GemmFloor::new(&args)?;

    let mut stacks = vec![1];
    if args.stack > 1 {
        stacks.push(args.stack);
    }
    let mut cases = Vec::new();
    for &team in &args.teams {
        for &stack in &stacks {
            cases.push(measure_update(&args, &dqn, team, stack, &mut floor));
        }
    }
    let floor_micros = floor.micros_per_update(flop);
    print_update_table(&cases, flop, floor_micros);
    Ok(())
}

/// Says what is measured: the network, the update's settings, its FLOP, the floor's set-up.
fn print_update_setup(args: &UpdateBenchArgs, dqn: &boxpush_agent::DqnConfig, flop: u64) {
    let layers: Vec<String> = boxpush_agent::layer_specs(dqn)
        .iter()
        .map(|s| format!("{} {}x{}", s.name, s.fan_in, s.fan_out))
        .collect();
    println!(
        "DQN update: hidden {:?}, dueling {}, batch {} per agent from a full memory of {} transitions per member, gamma {}, target sync every {} steps, 1 thread, kernels {}",
        dqn.hidden_sizes,
        dqn.dueling,
        args.batch,
        dqn.replay_capacity,
        dqn.gamma,
        dqn.target_update_steps,
        boxpush_agent::cpu::simd_level().label()
    );
    println!(
        "layers [{}]; FLOP per agent update (matrix products, 2 per multiply-add: online + target forward, weight grads, input grads but the first layer's) = {flop}",
        layers.join(", ")
    );
    if !args.no_floor {
        println!(
            "floor: libtorch mm {GEMM_SIZE}x{GEMM_SIZE} float32, 1 thread, this process's pinned MKL (MKL_CBWR={}, ATEN_CPU_CAPABILITY={}), {GEMM_CALLS} calls per sample, one sample before each repeat",
            std::env::var("MKL_CBWR").unwrap_or_else(|_| "unset".into()),
            std::env::var("ATEN_CPU_CAPABILITY").unwrap_or_else(|_| "unset".into()),
        );
    }
}

/// The peer every update is measured against in the same run: libtorch's matrix product,
/// sampled once before each repeat so that both see the same machine load.
struct GemmFloor {
    sgemm: Option<Box<dyn Sgemm>>,
    rates: Vec<f64>,
}

impl GemmFloor {
    fn new(args: &UpdateBenchArgs) -> Result<Self, Failure> {
        // The floor's operands, from our own generator (not libtorch's).
        let mut gemm_rng = ChaCha8Rng::seed_from_u64(args.seed);
        let mut operand = || -> Vec<f32> {
            use rand::Rng;
            (0..GEMM_SIZE * GEMM_SIZE)
                .map(|_| gemm_rng.random_range(-1.0..1.0))
                .collect()
        };
        let (a, b) = (operand(), operand());
        let mut sgemm = match (args.no_floor, SGEMM.get()) {
            (true, _) => None,
            (false, Some(make)) => Some(make(&a, &b)),
            (false, None) => {
                return Err(Failure::from(anyhow::anyhow!(
                    "this program has no libtorch to measure the floor with; run `boxpush-bench \
                     update`, or pass --no-floor"
                )))
            }
        };
        if let Some(sgemm) = sgemm.as_mut() {
            let _ = sgemm.sample(); // warm-up
        }
        Ok(Self {
            sgemm,
            rates: Vec::new(),
        })
    }

    fn sample(&mut self) {
        if let Some(sgemm) = self.sgemm.as_mut() {
            self.rates.push(sgemm.sample());
        }
    }

    /// The floor in microseconds per agent update (`flop` at the median rate), printed
    /// with the spread of the samples; `None` when not measured.
    fn micros_per_update(&mut self, flop: u64) -> Option<f64> {
        if self.rates.is_empty() {
            println!("floor: not measured (--no-floor)");
            return None;
        }
        let (lowest, highest) = (
            self.rates.iter().copied().fold(f64::INFINITY, f64::min),
            self.rates.iter().copied().fold(0.0, f64::max),
        );
        let rate = median(&mut self.rates);
        println!(
            "sgemm (pinned MKL, COMPATIBLE): median {rate:.2} GFLOP/s over {} samples (lowest {lowest:.2}, highest {highest:.2})",
            self.rates.len()
        );
        let floor = flop as f64 / (rate * 1e3);
        println!("floor: {flop} FLOP / {rate:.2} GFLOP/s = {floor:.2} us per agent update");
        Some(floor)
    }
}

/// Times `args.repeats` repeats of `stack` members' updates of a `team`-agent team from
/// full random memories, the floor sampled before each repeat; prints each repeat.
fn measure_update(
    args: &UpdateBenchArgs,
    dqn: &boxpush_agent::DqnConfig,
    team: usize,
    stack: usize,
    floor: &mut GemmFloor,
) -> UpdateCase {
    use boxpush_agent::{rng::team_rngs, Learner, TeamWeights};
    let members: Vec<(TeamWeights, Vec<ChaCha8Rng>)> = (0..stack)
        .map(|m| {
            let seed = args.seed.wrapping_add(m as u64);
            let weights = TeamWeights::new_random(dqn, &mut team_rngs(seed, team));
            (weights, team_rngs(seed, team))
        })
        .collect();
    let mut learner = Learner::stacked(dqn, members);
    for m in 0..stack {
        let mut rng = ChaCha8Rng::seed_from_u64(args.seed.wrapping_add(1));
        rng.set_stream(m as u64);
        *learner.replay_mut(m) = random_replay(team, dqn.replay_capacity, &mut rng);
    }
    let everyone: Vec<usize> = (0..stack).collect();
    let step = |learner: &mut Learner| {
        let _ = black_box(learner.update(&everyone));
    };
    let per_update = (team * stack) as u64;
    let updates = args.agent_updates.div_ceil(per_update);
    // Warm-up: first calls allocate; a tenth of a repeat.
    for _ in 0..updates.div_ceil(10) {
        step(&mut learner);
    }
    let mut micros = Vec::with_capacity(args.repeats);
    for _ in 0..args.repeats {
        floor.sample();
        let started = Instant::now();
        for _ in 0..updates {
            step(&mut learner);
        }
        let elapsed = started.elapsed().as_secs_f64();
        micros.push(elapsed * 1e6 / (updates * per_update) as f64);
    }
    let shown: Vec<String> = micros.iter().map(|m| format!("{m:.2}")).collect();
    println!(
        "team {team}, stack {stack}: {updates} stack updates per repeat; us per agent update: {}",
        shown.join(" ")
    );
    UpdateCase {
        team,
        stack,
        micros_per_agent: median(&mut micros),
    }
}

fn print_update_table(cases: &[UpdateCase], flop: u64, floor_micros: Option<f64>) {
    println!();
    println!("| team | stack | median us / agent update | agent updates/s | FLOP / agent update | GFLOP/s | x floor |");
    println!("|---:|---:|---:|---:|---:|---:|---:|");
    for case in cases {
        let gflops = flop as f64 / (case.micros_per_agent * 1e3);
        let ratio = floor_micros.map_or_else(
            || "-".to_owned(),
            |floor| format!("{:.2}", case.micros_per_agent / floor),
        );
        println!(
            "| {} | {} | {:.2} | {:.0} | {} | {:.2} | {ratio} |",
            case.team,
            case.stack,
            case.micros_per_agent,
            1e6 / case.micros_per_agent,
            flop,
            gflops,
        );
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

fn render(args: RenderBenchArgs) -> Result<(), Failure> {
    use boxpush_analyst::{render_gif, BoxShape, RenderOptions, RenderStep};

    let config_path = resolve_config(args.config);
    let config = load_config(&config_path)?;
    if args.repeats == 0 || args.steps == 0 || args.team == 0 {
        return Err(Failure::bad_input(anyhow::anyhow!(
            "--team, --steps and --repeats must be at least 1"
        )));
    }
    let params = config.world().clone();
    let unit_deg = params.unit_rotation_deg();
    let mut world = BoxWorld::new(params, args.team, args.seed).map_err(Failure::bad_input)?;
    let mut rng = ChaCha8Rng::seed_from_u64(args.seed.wrapping_add(1));
    let mut regions = vec![Region::R1; args.team];
    let mut steps = Vec::with_capacity(args.steps);
    let mut episode = 0;
    world.reset();
    while steps.len() < args.steps {
        random_regions(&mut rng, &mut regions);
        let pose = world.pose();
        let step = world.step_index();
        let outcome = world.step(&regions).context("stepping the world")?;
        let mut counts = [0u32; 6];
        for r in &regions {
            counts[usize::from(r.index() - 1)] += 1;
        }
        steps.push(RenderStep {
            episode,
            step,
            centre_m: (pose.x_m, pose.y_m),
            heading_deg: pose.heading_deg,
            rotation_deg: f64::from(outcome.rotation_units) * unit_deg,
            collided: outcome.collided,
            agents_per_region: Some(counts),
        });
        if outcome.done {
            episode += 1;
            world.reset();
        }
    }
    let (box_x, box_y) = config.world().box_size_m();
    let options = RenderOptions {
        width_px: args.width,
        fps: 10,
        box_shape: BoxShape {
            half_x_m: box_x / 2.0,
            half_y_m: box_y / 2.0,
        },
    };
    let field = crate::cli::scene::field_drawing(&config);
    let dir = tempfile::tempdir().context("creating a temporary folder")?;
    let out = dir.path().join("bench.gif");
    println!(
        "render: {} steps of {} random-team episode(s) of {} agents on the field of {}, {} px \
         wide, 1 thread",
        args.steps,
        steps.last().map_or(0, |s| s.episode + 1),
        args.team,
        config_path.display(),
        args.width
    );
    let mut secs = Vec::with_capacity(args.repeats);
    for repeat in 0..args.repeats {
        let started = Instant::now();
        render_gif(&out, &field, &steps, &options, &mut |_| {}).context("rendering")?;
        let s = started.elapsed().as_secs_f64();
        let bytes = std::fs::metadata(&out).map_or(0, |m| m.len());
        println!(
            "repeat {repeat}: {s:.2} s ({:.1} ms per frame, {:.0} kB)",
            1000.0 * s / args.steps as f64,
            bytes as f64 / 1000.0
        );
        secs.push(s);
    }
    println!(
        "median: {:.2} s for {} steps over {} repeats",
        median(&mut secs),
        args.steps,
        args.repeats
    );
    Ok(())
}
