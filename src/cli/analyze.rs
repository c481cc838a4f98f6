//! `boxpush analyze`: the analyst's analysis of a recorded run. Offline bag
//! analysis is the analyst library's (`boxpush_analyst::offline`: the bags read
//! into the same `ActionMaps` the live analyst node fills, through the same
//! feed, then the same `analyse` and files); this module parses the arguments,
//! calls it and prints.

use std::path::{Path, PathBuf};

use anyhow::anyhow;
use boxpush_analyst::bootstrap::ThresholdBootstrap;
use boxpush_analyst::offline::{
    analyse_bags, read_bags, write_bag_analysis, write_bootstrap, BagAnalysis, BagsRead,
};
use boxpush_analyst::{action_map_file_name, ActionMaps, AnalysisReport};
use boxpush_config::TaskConfig;
use clap::Args;

use super::scene::field_drawing;
use super::{load_config, resolve_config, Failure};

/// Action maps, the rotation threshold and effective entropy from a bag.
///
/// Reads /box_world/rotation (RotationEvent) and /box_world/state
/// (BoxState) from a bag directory (MCAP or sqlite3 storage, as `boxpush
/// record`, `ros2 bag record` or Python rosbags write them) or a bare .mcap
/// or .db3 file, builds one action map per rotation magnitude, reads the
/// threshold off the counts inside the config's effective learning region
/// (analyst.action_map), and computes the effective entropy per team size
/// under it. Writes action_map_NNu.png, action_map_counts.csv, entropy.csv
/// and report.json (every number, with the EntropyReport message's fields)
/// to --out-dir, and prints the counts, the threshold and the optimum.
///
/// A damaged or foreign bag is refused (exit status 2, naming the file and
/// the byte offset or topic) unless --partial is given.
#[derive(Debug, Args)]
pub struct AnalyzeArgs {
    /// The bag directory, .mcap file or .db3 file; several bags (e.g. one per trained
    /// seed) are analysed together, each bag's episodes counted as episodes of their own.
    #[arg(required = true, num_args = 1..)]
    bags: Vec<PathBuf>,
    /// Task config (ROS 2 parameter file) the run used [default:
    /// config/strong.yaml]: the unit rotation, the field, the learning
    /// region, the threshold rule and the entropy table's settings.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Where to write the results [default: runs/analyze/<bag name>].
    #[arg(long)]
    out_dir: Option<PathBuf>,
    /// Give partial results instead of failing: skip topics of unknown
    /// types, messages that do not decode and damaged events, analyse what
    /// was read before a damaged part of the file, and read a file that is
    /// cut short from its complete chunks. report.json then says what was
    /// left out.
    #[arg(long)]
    partial: bool,
    /// Bootstrap resamples of the episodes that say how stable the threshold and the
    /// predicted team size are (written to bootstrap.json); 0 leaves it out.
    #[arg(long, default_value_t = 200)]
    bootstrap: u32,
    /// Seed of the bootstrap's resampling.
    #[arg(long, default_value_t = 0)]
    bootstrap_seed: u64,
}

/// The bag's name for the default output folder: a directory's name, a
/// file's name without its extension.
fn bag_name(bag: &Path) -> String {
    let name = if bag.is_dir() {
        bag.file_name()
    } else {
        bag.file_stem()
    };
    name.map(|n| n.to_string_lossy().into_owned())
        .filter(|n| !n.is_empty() && n != "." && n != "..")
        .unwrap_or_else(|| "bag".to_owned())
}

/// Empty action maps with the config's unit rotation, field and action-map settings.
fn action_maps(config: &TaskConfig, config_path: &Path) -> Result<ActionMaps, Failure> {
    let world = config.world();
    let (width_m, height_m) = world.field_size_m();
    ActionMaps::new(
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
    })
}

pub fn run(args: AnalyzeArgs) -> Result<(), Failure> {
    let config_path = resolve_config(args.config);
    let config = load_config(&config_path)?;
    let mut maps = action_maps(&config, &config_path)?;
    let read =
        read_bags(&args.bags, &mut maps, args.partial, &config_path).map_err(Failure::from)?;
    // Too few runs is not bad input: the counts and the rule's reading are written, with
    // "threshold not determined" instead of a threshold and an optimum.
    let analysis = analyse_bags(&maps, config.entropy(), &read).map_err(Failure::from)?;
    let out_dir = args.out_dir.unwrap_or_else(|| {
        PathBuf::from("runs")
            .join("analyze")
            .join(bag_name(&args.bags[0]))
    });
    let source = read.source();
    let written = write_bag_analysis(&out_dir, &analysis, &maps, &field_drawing(&config), &source)
        .map_err(Failure::from)?;
    print_summary(
        &read,
        &maps,
        &Shown::of(&analysis),
        &out_dir,
        written.paths.len(),
    );
    if args.bootstrap > 0 {
        match &analysis {
            BagAnalysis::Report(report) => {
                let stability = write_bootstrap(
                    &out_dir,
                    &maps,
                    config.entropy(),
                    args.bootstrap,
                    args.bootstrap_seed,
                )
                .map_err(Failure::from)?;
                print_stability(&stability, report, args.bootstrap);
            }
            BagAnalysis::Undetermined(_) => {
                println!("stability:  no bootstrap: there is no threshold to resample");
            }
        }
    }
    if let Some(reason) = &source.partial {
        eprintln!("boxpush: warning: partial results (--partial): {reason}");
    }
    Ok(())
}

/// How stable the threshold and the optimum are over the bootstrap's resamples.
fn print_stability(stability: &ThresholdBootstrap, report: &AnalysisReport, resamples: u32) {
    let shares = |tally: Vec<(String, u32)>| -> String {
        tally
            .into_iter()
            .map(|(k, n)| format!("{k}: {:.0}%", 100.0 * f64::from(n) / f64::from(resamples)))
            .collect::<Vec<_>>()
            .join(", ")
    };
    println!(
        "stability:  over {} bootstrap resamples of the {} bag(s) and their {} runs: \
         threshold {}; optimum {}{}",
        stability.resamples,
        stability.sources,
        stability.runs,
        shares(
            stability
                .threshold_units
                .iter()
                .map(|(u, n)| (format!("{u} units"), *n))
                .collect()
        ),
        shares(
            stability
                .optimal_team_size
                .iter()
                .map(|(t, n)| (format!("{t} agents"), *n))
                .collect()
        ),
        if stability.without_threshold > 0 {
            format!(
                "; {} resamples gave no threshold",
                stability.without_threshold
            )
        } else {
            String::new()
        }
    );
    if stability.undetermined > 0 {
        println!(
            "            {} resamples drew too few runs to name a threshold",
            stability.undetermined
        );
    }
    // The shares only redraw these runs; the rates' intervals say what they cannot.
    if let Some(note) = report.threshold.range_note(report.unit_rotation_deg) {
        println!("            but the bootstrap cannot move a count no run shows: {note}");
    }
}

/// What [`print_summary`] shows, from a report or from an analysis whose threshold is not
/// determined (no optimum).
struct Shown<'a> {
    counts: &'a boxpush_analyst::MagnitudeCounts,
    threshold: &'a boxpush_analyst::ThresholdDecision,
    unit_rotation_deg: f64,
    ended: u64,
    succeeded: u64,
    duplicates: u64,
    optimal: Option<&'a boxpush_analyst::OptimalTeamSize>,
}

impl<'a> Shown<'a> {
    fn of(analysis: &'a BagAnalysis) -> Self {
        match analysis {
            BagAnalysis::Report(report) => Shown {
                counts: &report.counts,
                threshold: &report.threshold,
                unit_rotation_deg: report.unit_rotation_deg,
                ended: report.episodes_ended,
                succeeded: report.episodes_succeeded,
                duplicates: report.rejected.duplicate,
                optimal: Some(&report.optimal),
            },
            BagAnalysis::Undetermined(undetermined) => Shown {
                counts: &undetermined.counts,
                threshold: &undetermined.threshold,
                unit_rotation_deg: undetermined.unit_rotation_deg,
                ended: undetermined.episodes_ended,
                succeeded: undetermined.episodes_succeeded,
                duplicates: undetermined.rejected.duplicate,
                optimal: None,
            },
        }
    }
}

/// What was read and what went into the counts, the table of counts per magnitude, the
/// threshold, the optimum and the files written.
fn print_summary(
    read: &BagsRead,
    maps: &ActionMaps,
    report: &Shown<'_>,
    out_dir: &Path,
    files: usize,
) {
    print_read(read, maps, report);
    print_counts_table(report);
    print_threshold(report);
    print_optimum_and_files(report, out_dir, files);
}

/// The bags, their messages and what of them counted.
fn print_read(read: &BagsRead, maps: &ActionMaps, report: &Shown<'_>) {
    let (stats, read_s) = (&read.stats, read.read_s);
    let rate = if read_s > 0.0 {
        format!(", {:.0} messages/s", stats.messages as f64 / read_s)
    } else {
        String::new()
    };
    println!(
        "bag:        {} ({} messages read in {read_s:.2} s{rate})",
        read.description, stats.messages
    );
    println!(
        "read:       {} rotation events, {} states; {} episodes ended, {} successful",
        stats.rotations, stats.states, report.ended, report.succeeded
    );
    let counts = report.counts;
    let only = if maps.params().successful_episodes_only {
        " (successful episodes only)"
    } else {
        ""
    };
    let folded = if maps.params().distinct_runs_only {
        format!(
            "; {} episodes left out as repeats of a run of their bag",
            counts.repeats_folded
        )
    } else {
        String::new()
    };
    println!(
        "counted:    {} events of {} runs from {} bag(s){only}{folded}; {} events left out, {} \
         with no turn",
        counts.events_counted,
        counts.episodes_counted,
        counts.sources,
        counts.events_excluded,
        counts.zero_rotation_events
    );
    if report.duplicates > 0 {
        println!(
            "dropped:    {} repeated rotation events (same episode and step)",
            report.duplicates
        );
    }
}

/// One row per magnitude: the counts, and the per-run rate where the rule judged one.
fn print_counts_table(report: &Shown<'_>) {
    println!(
        "magnitude   degrees   inside  outside  collided   runs  per run  95 % interval  rate"
    );
    let threshold = report.threshold;
    for row in &report.counts.rows {
        let rate = threshold
            .rates
            .iter()
            .find(|r| r.magnitude_units == row.magnitude_units);
        let rate = rate.map_or(String::new(), |r| {
            format!(
                " {:>6} {:>8.2}  {:>5.2} .. {:<5.2}  {}",
                r.runs_inside,
                r.rate_per_run,
                r.rate_low,
                r.rate_high,
                r.verdict.words()
            )
        });
        let mark = if threshold.determined && row.magnitude_units == threshold.threshold_units {
            "  <- threshold"
        } else {
            ""
        };
        println!(
            "{:>9} {:>9} {:>8} {:>8} {:>9}{rate}{mark}",
            row.magnitude_units,
            row.degrees,
            row.inside,
            row.outside,
            row.collided_inside + row.collided_outside
        );
    }
}

/// The threshold (or the rule's reading when there is none), its confidence and notes.
fn print_threshold(report: &Shown<'_>) {
    let threshold = report.threshold;
    if !threshold.determined {
        println!("threshold:  {}", threshold.not_determined_message());
        println!(
            "reading:    on these runs the rule would give {} units (the largest magnitude with \
             at least {} applied rotations inside the learning region); not a threshold",
            threshold.threshold_units, threshold.limit
        );
    } else {
        println!(
            "threshold:  {} deg ({} units): the largest magnitude with at least {} applied \
             rotations inside the learning region (min_count_per_run {} x {} runs); every \
             larger one has fewer ({} units: {})",
            threshold.threshold_deg,
            threshold.threshold_units,
            threshold.limit,
            threshold.min_count_per_run,
            threshold.runs_counted,
            threshold.first_beyond_units,
            threshold.first_beyond_inside
        );
    }
    match threshold.range_note(report.unit_rotation_deg) {
        Some(note) => println!("confidence: {note}"),
        None => {
            println!("confidence: the 95 % intervals on the per-run rates allow no other threshold")
        }
    }
    if !threshold.below_limit_within_units.is_empty() {
        println!(
            "note:       magnitudes {:?} fall short of the limit below the threshold (too few \
             runs, or a region off the bottleneck?)",
            threshold.below_limit_within_units
        );
    }
}

/// The optimal team size, if any, and the files written.
fn print_optimum_and_files(report: &Shown<'_>, out_dir: &Path, files: usize) {
    match report.optimal {
        Some(optimal) => match &optimal.runner_up {
            Some(r) => println!(
                "optimum:    team size {} (EE {:.4} bits; n = {} is {:.4} bits lower)",
                optimal.team_size, optimal.effective_entropy_bits, r.team_size, r.gap_bits
            ),
            None => println!(
                "optimum:    team size {} (EE {:.4} bits)",
                optimal.team_size, optimal.effective_entropy_bits
            ),
        },
        None => println!("optimum:    none: without a threshold there is no effective entropy"),
    }
    let maps_written = report.counts.largest_applied_units;
    let last = if maps_written > 1 {
        format!(" .. {}", action_map_file_name(maps_written))
    } else {
        String::new()
    };
    let entropy_files = if report.optimal.is_some() {
        " entropy.csv, effective_entropy.png,"
    } else {
        ""
    };
    println!(
        "wrote:      {} ({files} files: {}{last}, action_map_counts.csv,{entropy_files} report.json)",
        out_dir.display(),
        action_map_file_name(1)
    );
}
