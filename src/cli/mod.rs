//! The command line: one module per subcommand. Each module's doc comments
//! are its `--help`; raw arguments are checked by clap, then each command
//! resolves its config file and paths before doing any work.

mod analyze;
mod args;
mod bag;
mod entropy;
mod eval;
mod field;
mod launch;
mod lists;
mod nodes;
mod param;
mod predict;
mod record;
mod render;
pub(crate) mod scene;
mod sweep;
mod train;

use std::path::{Path, PathBuf};

use boxpush_config::TaskConfig;
use clap::{Parser, Subcommand};

/// Train self-organizing box-pushing teams and predict their best size from
/// effective entropy (Ji & Jin, ASME JCISE 2024).
#[derive(Debug, Parser)]
#[command(name = "boxpush", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    Entropy(entropy::EntropyArgs),
    Field(field::FieldArgs),
    #[command(subcommand)]
    Bag(bag::BagCommand),
    Train(train::TrainArgs),
    Eval(eval::EvalArgs),
    Baseline(eval::BaselineArgs),
    Record(record::RecordArgs),
    Analyze(analyze::AnalyzeArgs),
    Render(render::RenderArgs),
    World(nodes::WorldArgs),
    Agent(nodes::AgentArgs),
    Analyst(nodes::AnalystArgs),
    Launch(launch::LaunchArgs),
    #[command(subcommand)]
    Param(param::ParamCommand),
    /// Start a new episode from a seed: calls the box_world node's /box_world/reset service.
    Reset(param::ResetArgs),
    Predict(predict::PredictArgs),
    Sweep(sweep::SweepArgs),
}

/// An error and how the process should exit because of it.
#[derive(Debug)]
pub struct Failure {
    /// What went wrong, with context.
    pub error: anyhow::Error,
    /// True when the user's input (arguments, config) was at fault.
    pub bad_input: bool,
    /// True when a node never came up (see [`launch`]'s start-up watchdog): nothing ran,
    /// and the same command can simply run again.
    pub node_never_came_up: bool,
}

impl Failure {
    /// The documented exit status: 2 for bad input, 3 when a node never came up, 1
    /// otherwise.
    pub fn exit_code(&self) -> u8 {
        if self.bad_input {
            2
        } else if self.node_never_came_up {
            NEVER_CAME_UP_EXIT_CODE
        } else {
            1
        }
    }

    /// A failure caused by the user's input.
    pub fn bad_input(error: impl Into<anyhow::Error>) -> Self {
        Self {
            error: error.into(),
            bad_input: true,
            node_never_came_up: false,
        }
    }

    /// A node that never came up; running again is safe.
    pub fn node_never_came_up(error: impl Into<anyhow::Error>) -> Self {
        Self {
            error: error.into(),
            bad_input: false,
            node_never_came_up: true,
        }
    }
}

/// Exit status of a command whose node never came up (`predict` reads it off `launch`).
pub const NEVER_CAME_UP_EXIT_CODE: u8 = boxpush_predict::NEVER_CAME_UP_EXIT_CODE;

impl From<boxpush_agent::AgentError> for Failure {
    /// Exit status 2 for a bad file (corrupt, mismatched or missing), 1 otherwise.
    fn from(error: boxpush_agent::AgentError) -> Self {
        if error.is_bad_input() {
            Failure::bad_input(error)
        } else {
            Failure::from(anyhow::Error::new(error))
        }
    }
}

impl From<boxpush_recorder::BagError> for Failure {
    /// Exit status 2 for a bad, foreign or damaged bag (the message names the file), 1
    /// otherwise.
    fn from(error: boxpush_recorder::BagError) -> Self {
        if error.is_bad_input() {
            Failure::bad_input(error)
        } else {
            Failure::from(anyhow::Error::new(error))
        }
    }
}

impl From<boxpush_analyst::offline::OfflineError> for Failure {
    /// Exit status 2 when the input is at fault (a bad bag, data the analysis refuses),
    /// 1 otherwise.
    fn from(error: boxpush_analyst::offline::OfflineError) -> Self {
        if error.is_bad_input() {
            Failure::bad_input(error)
        } else {
            Failure::from(anyhow::Error::new(error))
        }
    }
}

impl From<anyhow::Error> for Failure {
    fn from(error: anyhow::Error) -> Self {
        Self {
            error,
            bad_input: false,
            node_never_came_up: false,
        }
    }
}

/// Parses the command line and runs the subcommand.
pub fn run() -> Result<(), Failure> {
    let cli = Cli::parse();
    // An agent node writes its own log file besides stderr.
    let log_file = match &cli.command {
        Command::Agent(args) => Some(nodes::log_file_of(&args.log_file())?),
        _ => None,
    };
    init_tracing(log_file);
    match cli.command {
        Command::Entropy(args) => entropy::run(args),
        Command::Field(args) => field::run(args),
        Command::Bag(command) => bag::run(command),
        Command::Train(args) => train::run(args),
        Command::Eval(args) => eval::run(args),
        Command::Baseline(args) => eval::run_baseline(args),
        Command::Record(args) => record::run(args),
        Command::Analyze(args) => analyze::run(args),
        Command::Render(args) => render::run(args),
        Command::World(args) => nodes::run_world(args),
        Command::Agent(args) => nodes::run_agent(args),
        Command::Analyst(args) => nodes::run_analyst(args),
        Command::Launch(args) => launch::run(args),
        Command::Param(command) => param::run(command),
        Command::Reset(args) => param::run_reset(args),
        Command::Predict(args) => predict::run(args),
        Command::Sweep(args) => sweep::run(args),
    }
}

/// Logs to stderr and, when given, to `file` too: `RUST_LOG` filters, else info with
/// RustDDS and ros2-client at warn (they log every socket and match at info) except the
/// nodes' own rosout messages, and without ros2-client's warning that ROS_DISTRO is unset
/// (no ROS 2 install is needed).
/// `boxpush-node`: the node subcommands, in a program that does not load libtorch.
#[derive(Debug, Parser)]
#[command(
    name = "boxpush-node",
    version,
    about = "boxpush's ROS 2 nodes (world, agent, analyst, record) and their launcher in a \
             program that loads no libtorch",
    long_about = "boxpush's ROS 2 nodes (world, agent, analyst, record) and their launcher \
                  (launch) in a program that loads no libtorch. Each subcommand takes the \
                  arguments of the `boxpush` subcommand of the same name and runs the same \
                  code; `boxpush launch` starts its nodes from here, and `boxpush predict` \
                  its launches.\n\n\
                  Why a second program: nothing boxpush runs needs libtorch (the learner is \
                  plain Rust) except the floor of `boxpush-bench update`, yet libtorch's \
                  static initialisers run in every process that loads it, about 0.4 s of \
                  CPU each, and a launch of ten agents paid them twelve times \
                  (docs/profile.md)."
)]
struct NodeCli {
    #[command(subcommand)]
    command: NodeCommand,
}

#[derive(Debug, Subcommand)]
enum NodeCommand {
    World(nodes::WorldArgs),
    Agent(nodes::AgentArgs),
    Analyst(nodes::AnalystArgs),
    Record(record::RecordArgs),
    Launch(launch::LaunchArgs),
}

/// The program file of `boxpush`, which sits next to `boxpush-bench` in every build.
pub fn product_program() -> Result<PathBuf, Failure> {
    sibling_program("boxpush")
}

fn sibling_program(name: &str) -> Result<PathBuf, Failure> {
    let exe = std::env::current_exe()
        .map_err(|err| anyhow::anyhow!("finding the running executable: {err}"))?;
    let program = exe.with_file_name(name);
    if program.is_file() {
        Ok(program)
    } else {
        Err(Failure::from(anyhow::anyhow!(
            "{} is missing: build every program (`cargo build --release --bins`)",
            program.display()
        )))
    }
}

/// The program file of `boxpush-node`, which sits next to `boxpush` in every build.
pub fn node_program() -> Result<PathBuf, Failure> {
    sibling_program("boxpush-node")
}

/// `boxpush-node`'s main.
pub fn run_node() -> Result<(), Failure> {
    let cli = NodeCli::parse();
    let log_file = match &cli.command {
        NodeCommand::Agent(args) => Some(nodes::log_file_of(&args.log_file())?),
        _ => None,
    };
    init_tracing(log_file);
    match cli.command {
        NodeCommand::World(args) => nodes::run_world(args),
        NodeCommand::Agent(args) => nodes::run_agent(args),
        NodeCommand::Analyst(args) => nodes::run_analyst(args),
        NodeCommand::Record(args) => record::run(args),
        NodeCommand::Launch(args) => launch::run(args),
    }
}

pub(crate) fn init_tracing(file: Option<std::fs::File>) {
    use tracing_subscriber::layer::SubscriberExt as _;
    use tracing_subscriber::util::SubscriberInitExt as _;
    // An empty RUST_LOG means "not set", not "log nothing".
    let filter = || match std::env::var("RUST_LOG") {
        Ok(spec) if !spec.trim().is_empty() => tracing_subscriber::EnvFilter::new(spec),
        _ => tracing_subscriber::EnvFilter::new(
            "info,rustdds=warn,ros2_client=warn,ros2_client::rosout=info,\
             ros2_client::distributions=error",
        ),
    };
    let stderr = tracing_subscriber::fmt::layer().with_writer(std::io::stderr);
    let file = file.map(|file| {
        tracing_subscriber::fmt::layer()
            .with_ansi(false)
            .with_writer(std::sync::Mutex::new(file))
    });
    tracing_subscriber::registry()
        .with(filter())
        .with(stderr)
        .with(file)
        .init();
}

/// The config every command uses when `--config` is not given, relative to
/// the current folder or, failing that, to this checkout.
pub const DEFAULT_CONFIG: &str = "config/strong.yaml";

/// The `--config` a command runs with: the one given, else the default from
/// the current folder if it has one, else the default of this checkout (so
/// `boxpush` works from any folder).
pub fn resolve_config(given: Option<PathBuf>) -> PathBuf {
    given.unwrap_or_else(|| {
        let local = PathBuf::from(DEFAULT_CONFIG);
        if local.exists() {
            local
        } else {
            Path::new(env!("CARGO_MANIFEST_DIR")).join(DEFAULT_CONFIG)
        }
    })
}

/// Loads a task config; a bad file is the user's input at fault.
pub fn load_config(path: &Path) -> Result<TaskConfig, Failure> {
    TaskConfig::load(path).map_err(Failure::bad_input)
}

/// The memory this machine has free for new work (`MemAvailable`), if it
/// says.
fn available_memory_bytes() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024)
}

/// Refuses, before any training, `jobs` stacks of `stack` teams that would
/// not fit in this machine's available memory, with the estimate
/// ([`boxpush_agent::trainer::estimate_stack_bytes`]).
pub fn check_stack_memory(
    dqn: &boxpush_agent::DqnConfig,
    trainer: &boxpush_agent::TrainerParams,
    stack: usize,
    jobs: usize,
) -> Result<(), Failure> {
    let per_stack = boxpush_agent::trainer::estimate_stack_bytes(dqn, trainer, stack);
    let need = per_stack.saturating_mul(jobs.max(1) as u64);
    let Some(available) = available_memory_bytes() else {
        return Ok(());
    };
    if need > available {
        let gib = |b: u64| b as f64 / (1u64 << 30) as f64;
        return Err(Failure::bad_input(anyhow::anyhow!(
            "training would need about {:.1} GiB ({} job(s) x a stack of {stack} team(s) of {} \
             agents, {:.2} GiB each: networks, Adam state, replay of {} transitions and update \
             buffers), but only {:.1} GiB is available; use fewer agents, a smaller --stack or \
             fewer --jobs",
            gib(need),
            jobs.max(1),
            trainer.team_size,
            gib(per_stack),
            dqn.replay_capacity,
            gib(available)
        )));
    }
    Ok(())
}

/// `runs/<command>/<config stem>`, the default output folder of a command.
pub fn default_out_dir(command: &str, config: &Path) -> PathBuf {
    let stem = config
        .file_stem()
        .map(|stem| stem.to_string_lossy().into_owned())
        .unwrap_or_else(|| "config".to_owned());
    PathBuf::from("runs").join(command).join(stem)
}
