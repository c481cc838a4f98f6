//! `boxpush predict`: the paper's method as one command. This module resolves the
//! arguments and hands the phases to `boxpush_predict`, which runs each as a `boxpush`
//! child process (train, keep the seeds that learned, `launch --record` each kept team,
//! `analyze` the bags together) and writes `report.md` and `predict.json`.

use std::path::PathBuf;

use anyhow::Context as _;
use boxpush_node::parse_domain_id;
use boxpush_predict::plan::{check_counts, default_out, seeds_to_train};
use boxpush_predict::{ErrorKind, PhaseError, Programs, Request};
use clap::Args;

use super::args::resolve_domain;
use super::lists::{format_list, parse_seeds, SeedList};
use super::{load_config, resolve_config, Failure};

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

impl From<PhaseError> for Failure {
    fn from(failure: PhaseError) -> Self {
        match failure.kind {
            ErrorKind::BadInput => Failure::bad_input(failure.error),
            ErrorKind::NeverCameUp => Failure::node_never_came_up(failure.error),
            // Past its last try: a plain failure.
            ErrorKind::TeamIncomplete | ErrorKind::Failed => Failure::from(failure.error),
        }
    }
}

pub fn run(args: PredictArgs) -> Result<(), Failure> {
    let config_path = resolve_config(args.config);
    let config = load_config(&config_path)?;
    let seeds = seeds_to_train(
        args.paper_scale,
        args.seeds.map(|s| s.0),
        config.trainer().seeds,
    );
    check_counts(&seeds, args.episodes, &config_path)?;
    let domain_id = resolve_domain(args.domain_id)?;
    let request = Request {
        out: args
            .out
            .unwrap_or_else(|| default_out(&config_path, args.paper_scale)),
        seed_list: format_list(&seeds),
        seeds,
        config_path,
        config,
        episodes: args.episodes,
        resume: args.resume,
        bootstrap: args.bootstrap,
        domain_id,
        world_up_timeout_s: args.world_up_timeout_s,
    };
    let programs = Programs {
        boxpush: std::env::current_exe().context("finding the boxpush executable")?,
        node: super::node_program()?,
    };
    let outcome = boxpush_predict::run(&request, &programs)?;
    println!("{}", outcome.closing_line());
    Ok(())
}
