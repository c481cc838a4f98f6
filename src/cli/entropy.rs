//! `boxpush entropy`: the team-rotation distribution, total entropy and
//! effective entropy for every team size under the paper's uniform-region
//! model, exactly and by Monte Carlo, and the team size that maximises
//! effective entropy.

use std::path::PathBuf;

use anyhow::Context;
use boxpush_analyst::{
    plot_effective_entropy, plot_rotation_distributions, plot_total_entropy, write_entropy_csv,
    EntropyTable, EntropyTableParams,
};
use clap::Args;

use super::{default_out_dir, load_config, resolve_config, Failure};

/// Effective entropy per team size, and its argmax (the predicted team size).
///
/// Every agent is, independently and uniformly, in one of the six push
/// regions; the team's rotation is the sum of the agents' rotations. Total
/// entropy sums -p log2 p over all team rotations; effective entropy only
/// over rotations within the threshold, without renormalising (paper Eq. 3).
/// Values come from the config's `analyst` section and the world's unit
/// rotation unless given here. Writes entropy.csv, the figures
/// fig3a_rotation_distribution.png, fig3b_total_entropy.png,
/// fig7_effective_entropy.png, and the config used, to --out-dir.
#[derive(Debug, Args)]
pub struct EntropyArgs {
    /// Task config (ROS 2 parameter file) [default: config/strong.yaml].
    #[arg(long)]
    config: Option<PathBuf>,
    /// Rotation of one agent's push, degrees [default: the config's
    /// box_world push.unit_rotation_deg].
    #[arg(long)]
    unit_deg: Option<f64>,
    /// Largest effective team rotation, degrees; a multiple of the unit
    /// [default: the config's analyst entropy.paper_threshold_deg].
    #[arg(long)]
    threshold_deg: Option<f64>,
    /// Largest team size in the table [default: the config's max_team_size].
    #[arg(long)]
    max_team: Option<usize>,
    /// Monte Carlo team draws per team size [default: from the config].
    #[arg(long)]
    samples: Option<u64>,
    /// Root seed of the Monte Carlo estimate [default: from the config].
    #[arg(long)]
    seed: Option<u64>,
    /// Where to write the CSV and plots [default: runs/entropy/<config stem>].
    #[arg(long)]
    out_dir: Option<PathBuf>,
}

/// Team sizes drawn in the distribution figure, like the paper's Fig. 3(a).
const DISTRIBUTION_FIGURE_SIZES: std::ops::RangeInclusive<usize> = 2..=10;

pub fn run(args: EntropyArgs) -> Result<(), Failure> {
    // Resolve and validate everything before any output exists.
    let config_path = resolve_config(args.config);
    let config = load_config(&config_path)?;
    let unit_deg = args.unit_deg.unwrap_or(config.world().unit_rotation_deg());
    let threshold_deg = args
        .threshold_deg
        .unwrap_or(config.entropy().paper_threshold_deg);
    let mut params = EntropyTableParams::from_config(config.entropy(), unit_deg, threshold_deg);
    if let Some(max_team) = args.max_team {
        params.max_team = max_team;
    }
    if let Some(samples) = args.samples {
        params.samples = samples;
    }
    if let Some(seed) = args.seed {
        params.root_seed = seed;
    }
    params.validate().map_err(Failure::bad_input)?;
    let out_dir = args
        .out_dir
        .unwrap_or_else(|| default_out_dir("entropy", &config_path));

    let table = EntropyTable::compute(&params).map_err(Failure::bad_input)?;
    print_table(&table);

    std::fs::create_dir_all(&out_dir).with_context(|| format!("creating {}", out_dir.display()))?;
    write_entropy_csv(&table, &out_dir.join("entropy.csv")).context("writing the table")?;
    let sizes: Vec<usize> = DISTRIBUTION_FIGURE_SIZES
        .filter(|&size| size <= params.max_team)
        .collect();
    plot_rotation_distributions(
        &table,
        &sizes,
        &out_dir.join("fig3a_rotation_distribution.png"),
    )
    .context("plotting the distributions")?;
    plot_total_entropy(&table, &out_dir.join("fig3b_total_entropy.png"))
        .context("plotting total entropy")?;
    plot_effective_entropy(&table, &out_dir.join("fig7_effective_entropy.png"))
        .context("plotting effective entropy")?;
    boxpush_files::write_bytes(&out_dir.join("config.yaml"), config.to_yaml().as_bytes())
        .context("saving the config used")?;
    println!("wrote {}", out_dir.display());
    Ok(())
}

fn print_table(table: &EntropyTable) {
    let params = table.params();
    println!(
        "unit rotation {} deg, threshold {} deg, {} Monte Carlo draws per size (seed {})",
        params.unit_deg, params.threshold_deg, params.samples, params.root_seed
    );
    println!(
        "{:>9}  {:>12}  {:>14}  {:>26}",
        "team_size", "total_bits", "effective_bits", "monte_carlo_effective_bits"
    );
    for row in table.rows() {
        println!(
            "{:>9}  {:>12.6}  {:>14.6}  {:>16.6} ± {:<8.6}",
            row.team_size,
            row.total_entropy_bits,
            row.effective_entropy_bits,
            row.mc_effective_entropy_bits,
            row.mc_standard_error_bits
        );
    }
    let optimum = table.optimal_team_size();
    match optimum.runner_up {
        Some(runner_up) => println!(
            "optimal team size: {} (effective entropy {:.6} bits; runner-up {} is {:.6} bits lower)",
            optimum.team_size, optimum.effective_entropy_bits, runner_up.team_size, runner_up.gap_bits
        ),
        None => println!(
            "optimal team size: {} (effective entropy {:.6} bits)",
            optimum.team_size, optimum.effective_entropy_bits
        ),
    }
}
