//! `boxpush analyze`: the analyst's analysis of a recorded run. Reads the
//! world's rotation events and states from a bag in log-time order into the
//! same `ActionMaps` the live analyst node fills, runs the same `analyse`
//! and writes the same files with `write_analysis`; this module only opens
//! the bag, decodes, and prints.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{anyhow, Context};
use boxpush_analyst::bootstrap::{bootstrap_threshold, BOOTSTRAP_JSON};
use boxpush_analyst::{
    action_map_file_name, analyse, write_analysis, ActionMaps, AnalysisReport, AnalysisSource,
    EventError, FieldDrawing, LabelledPolygon,
};
use boxpush_config::TaskConfig;
use boxpush_msgs::{from_cdr, BoxState, RotationEvent, ROTATION_TOPIC, STATE_TOPIC};
use boxpush_recorder::{recover, BagError, BagMessage, BagReader, ProjectType, ReadOptions};
use clap::Args;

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

/// What reading the bags found besides the maps.
#[derive(Debug, Default)]
struct ReadStats {
    messages: u64,
    rotations: u64,
    states: u64,
    skipped: u64,
    first_skipped: Option<String>,
    stopped_early: Option<String>,
}

impl ReadStats {
    /// Adds another bag's figures (the first skip and early stop are kept).
    fn add(&mut self, other: ReadStats) {
        self.messages += other.messages;
        self.rotations += other.rotations;
        self.states += other.states;
        self.skipped += other.skipped;
        if self.first_skipped.is_none() {
            self.first_skipped = other.first_skipped;
        }
        if self.stopped_early.is_none() {
            self.stopped_early = other.stopped_early;
        }
    }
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

/// A bag error as a CLI failure: a bad, foreign or damaged bag is the
/// user's input (exit status 2).
pub(super) fn bag_failure(err: BagError) -> Failure {
    if err.is_bad_input() {
        Failure::bad_input(err)
    } else {
        Failure::from(anyhow::Error::from(err))
    }
}

/// An error with its causes on one line.
fn chain(err: impl Into<anyhow::Error>) -> String {
    format!("{:#}", err.into())
}

pub fn run(args: AnalyzeArgs) -> Result<(), Failure> {
    let config_path = resolve_config(args.config);
    let config = load_config(&config_path)?;
    let world = config.world();
    let (width_m, height_m) = world.field_size_m();
    let mut maps = ActionMaps::new(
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
    })?;

    let options = if args.partial {
        ReadOptions::partial()
    } else {
        ReadOptions::default()
    };
    // `_recovered` holds the temporary copies damaged bags are read from.
    let mut _recovered = Vec::new();
    let mut recovery_notes = Vec::new();
    let mut stats = ReadStats::default();
    let mut read_s = 0.0;
    for bag in &args.bags {
        let (reader, recovered, recovery_note) = open_bag(bag, options, args.partial)?;
        _recovered.push(recovered);
        recovery_notes.extend(recovery_note);
        check_topics(&reader, &config, &config_path)?;
        reserve_for_bag(&mut maps, &reader);
        // Every bag is a source of its own (one trained team: repeats of a run within it
        // fold), its episodes after the previous bags' (a run numbers its own from 0).
        let episode_offset = maps.begin_source();
        let started = Instant::now();
        let bag_stats = read_into(&reader, &mut maps, args.partial, episode_offset)?;
        read_s += started.elapsed().as_secs_f64();
        stats.add(bag_stats);
    }
    let bag_list = args
        .bags
        .iter()
        .map(|b| b.display().to_string())
        .collect::<Vec<_>>()
        .join(", ");

    // Too few runs is not bad input: the counts and the rule's reading are written, with
    // "threshold not determined" instead of a threshold and an optimum.
    let analysis = match analyse(&maps, config.entropy()) {
        Ok(report) => Ok(report),
        Err(boxpush_analyst::AnalysisError::ThresholdNotDetermined(undetermined)) => {
            Err(undetermined)
        }
        Err(e) => return Err(Failure::bad_input(anyhow!("{bag_list}: {e}"))),
    };

    let out_dir = args.out_dir.unwrap_or_else(|| {
        PathBuf::from("runs")
            .join("analyze")
            .join(bag_name(&args.bags[0]))
    });
    std::fs::create_dir_all(&out_dir).with_context(|| format!("creating {}", out_dir.display()))?;
    let skipped = stats
        .first_skipped
        .as_ref()
        .map(|first| format!("{} messages skipped; the first: {first}", stats.skipped));
    let notes: Vec<String> = recovery_notes
        .into_iter()
        .chain([stats.stopped_early.clone(), skipped].into_iter().flatten())
        .collect();
    let partial = (!notes.is_empty()).then(|| notes.join("; "));
    let source = AnalysisSource {
        description: bag_list.clone(),
        partial,
        skipped_messages: stats.skipped,
    };
    let report: AnalysisReport = match analysis {
        Ok(report) => report,
        Err(undetermined) => {
            let written = boxpush_analyst::write_undetermined_analysis(
                &out_dir,
                &undetermined,
                &maps,
                &field_drawing(&config),
                &source,
            )
            .context("writing the analysis")?;
            let shown = Shown {
                counts: &undetermined.counts,
                threshold: &undetermined.threshold,
                unit_rotation_deg: undetermined.unit_rotation_deg,
                ended: undetermined.episodes_ended,
                succeeded: undetermined.episodes_succeeded,
                duplicates: undetermined.rejected.duplicate,
                optimal: None,
            };
            print_summary(
                &bag_list,
                &stats,
                read_s,
                &maps,
                &shown,
                &out_dir,
                written.paths.len(),
            );
            if args.bootstrap > 0 {
                println!("stability:  no bootstrap: there is no threshold to resample");
            }
            if let Some(reason) = &source.partial {
                eprintln!("boxpush: warning: partial results (--partial): {reason}");
            }
            return Ok(());
        }
    };
    let written = write_analysis(&out_dir, &report, &maps, &field_drawing(&config), &source)
        .context("writing the analysis")?;
    let shown = Shown {
        counts: &report.counts,
        threshold: &report.threshold,
        unit_rotation_deg: report.unit_rotation_deg,
        ended: report.episodes_ended,
        succeeded: report.episodes_succeeded,
        duplicates: report.rejected.duplicate,
        optimal: Some(&report.optimal),
    };
    print_summary(
        &bag_list,
        &stats,
        read_s,
        &maps,
        &shown,
        &out_dir,
        written.paths.len(),
    );
    if args.bootstrap > 0 {
        let stability =
            bootstrap_threshold(&maps, config.entropy(), args.bootstrap, args.bootstrap_seed)
                .context("the bootstrap of the threshold")?;
        let json = serde_json::to_vec_pretty(&stability).context("encoding bootstrap.json")?;
        let path = out_dir.join(BOOTSTRAP_JSON);
        boxpush_files::write_bytes(&path, &json)
            .with_context(|| format!("writing {}", path.display()))?;
        let shares = |tally: Vec<(String, u32)>| -> String {
            tally
                .into_iter()
                .map(|(k, n)| {
                    format!(
                        "{k}: {:.0}%",
                        100.0 * f64::from(n) / f64::from(args.bootstrap)
                    )
                })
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
    if let Some(reason) = &source.partial {
        eprintln!("boxpush: warning: partial results (--partial): {reason}");
    }
    Ok(())
}

/// Opens the bag. With --partial, a file that cannot even be opened because
/// it is cut short or damaged (a recorder killed mid-write, a torn copy) is
/// first rewritten from its readable chunks by `boxpush bag recover`'s
/// library into a temporary bag, which is then analysed; the note says what
/// was lost.
pub(super) fn open_bag(
    bag: &Path,
    options: ReadOptions,
    partial: bool,
) -> Result<(BagReader, Option<tempfile::TempDir>, Option<String>), Failure> {
    let err = match BagReader::open_with(bag, options) {
        Ok(reader) => return Ok((reader, None, None)),
        Err(err) => err,
    };
    let damaged = matches!(
        err,
        BagError::Truncated { .. } | BagError::Corrupt { .. } | BagError::Unfinished { .. }
    );
    if !(partial && damaged) {
        return Err(bag_failure(err));
    }
    let temp = tempfile::tempdir().context("creating a folder for the recovered bag")?;
    let recovered = temp.path().join("recovered");
    // If even recovery fails, the original error says best what is wrong.
    let Ok(report) = recover(bag, &recovered) else {
        return Err(bag_failure(err));
    };
    let reader = BagReader::open_with(&recovered, options).map_err(bag_failure)?;
    let lost = report.lost();
    let lost_note = if lost.counted > 0 {
        format!(", {} messages lost", lost.counted)
    } else {
        String::new()
    };
    let note = format!(
        "{}; analysed the {} messages of its complete chunks{lost_note}",
        chain(err),
        report.messages_recovered(),
    );
    Ok((reader, Some(temp), Some(note)))
}

/// The bag must have the rotation topic, and the state topic when only
/// successful episodes count; anything else would give an empty or
/// meaningless analysis.
fn check_topics(
    reader: &BagReader,
    config: &TaskConfig,
    config_path: &Path,
) -> Result<(), Failure> {
    let info = reader.info();
    let has = |topic: &str, kind: ProjectType| {
        info.topics
            .iter()
            .any(|t| t.name == topic && t.project_type == Some(kind))
    };
    let found = || {
        let names: Vec<&str> = info.topics.iter().map(|t| t.name.as_str()).collect();
        if names.is_empty() {
            "no topics".to_owned()
        } else {
            names.join(", ")
        }
    };
    if !has(ROTATION_TOPIC, ProjectType::RotationEvent) {
        return Err(Failure::bad_input(anyhow!(
            "{}: no {ROTATION_TOPIC} topic of type {} to analyse (found {}); record the world's \
             rotation events",
            info.path.display(),
            ProjectType::RotationEvent.type_name(),
            found()
        )));
    }
    if config.action_map().successful_episodes_only && !has(STATE_TOPIC, ProjectType::BoxState) {
        return Err(Failure::bad_input(anyhow!(
            "{}: no {STATE_TOPIC} topic of type {} (found {}), which says which episodes \
             succeeded; analyst.action_map.successful_episodes_only is true in {}",
            info.path.display(),
            ProjectType::BoxState.type_name(),
            found(),
            config_path.display()
        )));
    }
    Ok(())
}

/// Makes room for the bag's rotation events up front, so the read loop
/// does not reallocate. The count comes from the file and a damaged one may
/// claim anything, so it is capped by what the files could hold (a
/// RotationEvent takes well over 32 bytes on disk).
fn reserve_for_bag(maps: &mut ActionMaps, reader: &BagReader) {
    let info = reader.info();
    let claimed = info
        .topics
        .iter()
        .filter(|t| t.name == ROTATION_TOPIC)
        .map(|t| t.message_count)
        .sum::<u64>();
    let file_bytes: u64 = info
        .files
        .iter()
        .filter_map(|f| std::fs::metadata(f).ok())
        .map(|m| m.len())
        .sum();
    let events = claimed.min(file_bytes / 32);
    maps.reserve(usize::try_from(events).unwrap_or(0));
}

/// Where a message is, for errors: file, topic, log time and its place in
/// the bag.
pub(super) fn locate(message: &BagMessage, index: u64) -> String {
    format!(
        "{}: topic {}: message {index} (log time {} ns)",
        message.file.display(),
        message.topic,
        message.log_time_ns
    )
}

/// The read loop: every message in log-time order, the rotation events and
/// states decoded straight from their CDR and fed to `maps`; other topics
/// are passed over without decoding.
fn read_into(
    reader: &BagReader,
    maps: &mut ActionMaps,
    partial: bool,
    episode_offset: u32,
) -> Result<ReadStats, Failure> {
    let mut stats = ReadStats::default();
    for item in reader.messages() {
        let message = match item {
            Ok(message) => message,
            Err(err) if partial => {
                stats.stopped_early = Some(format!(
                    "stopped after {} messages: {}",
                    stats.messages,
                    chain(err)
                ));
                break;
            }
            Err(err) => return Err(bag_failure(err)),
        };
        let index = stats.messages;
        stats.messages += 1;
        // Only the project's own topics: a RotationEvent recorded under
        // another name is someone else's data.
        let problem = match message.project_type {
            Some(ProjectType::RotationEvent) if &*message.topic == ROTATION_TOPIC => {
                stats.rotations += 1;
                match from_cdr::<RotationEvent>(&message.data) {
                    Ok(mut event) => {
                        event.episode = event.episode.saturating_add(episode_offset);
                        match maps.add_rotation(&event) {
                            // Counted by the maps and reported; a repeat is not
                            // damage.
                            Ok(()) | Err(EventError::Duplicate { .. }) => None,
                            Err(err) => Some(err.to_string()),
                        }
                    }
                    Err(err) => Some(format!("does not decode: {err}")),
                }
            }
            Some(ProjectType::BoxState) if &*message.topic == STATE_TOPIC => {
                stats.states += 1;
                match from_cdr::<BoxState>(&message.data) {
                    Ok(mut state) => {
                        state.episode = state.episode.saturating_add(episode_offset);
                        maps.add_state(&state);
                        None
                    }
                    Err(err) => Some(format!("does not decode: {err}")),
                }
            }
            _ => None,
        };
        if let Some(problem) = problem {
            let at = format!("{}: {problem}", locate(&message, index));
            if !partial {
                return Err(Failure::bad_input(anyhow!(
                    "{at} (--partial skips such messages)"
                )));
            }
            stats.skipped += 1;
            stats.first_skipped.get_or_insert(at);
        }
    }
    Ok(stats)
}

/// A wall segment drawn as a rectangle `thickness` wide (a polygon needs
/// three corners).
fn wall_outline([x0, y0, x1, y1]: [f64; 4], thickness: f64) -> Vec<(f64, f64)> {
    let (dx, dy) = (x1 - x0, y1 - y0);
    let length = dx.hypot(dy).max(f64::MIN_POSITIVE);
    let (nx, ny) = (
        -dy / length * thickness / 2.0,
        dx / length * thickness / 2.0,
    );
    vec![
        (x0 + nx, y0 + ny),
        (x1 + nx, y1 + ny),
        (x1 - nx, y1 - ny),
        (x0 - nx, y0 - ny),
    ]
}

/// The config's field, as the action maps draw it: its walls (the authors'
/// world has inner ones), the obstacle, the finish line, the goal and the box
/// at its start pose.
pub(super) fn field_drawing(config: &TaskConfig) -> FieldDrawing {
    let scenery = boxpush_box_world::scenery(config.world());
    FieldDrawing {
        title: None,
        width_m: scenery.width_m,
        height_m: scenery.height_m,
        disc_centre_m: scenery.disc_centre_m,
        disc_radius_m: scenery.disc_radius_m,
        finish_x_m: scenery.finish_x_m,
        goal_m: scenery.goal_m,
        box_corners_m: scenery.start_box_m,
        extra_polygons: scenery
            .walls_m
            .iter()
            .map(|w| LabelledPolygon {
                label: String::new(),
                corners_m: wall_outline(*w, scenery.width_m / 600.0),
            })
            .collect(),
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

fn print_summary(
    bag: &str,
    stats: &ReadStats,
    read_s: f64,
    maps: &ActionMaps,
    report: &Shown<'_>,
    out_dir: &Path,
    files: usize,
) {
    let rate = if read_s > 0.0 {
        format!(", {:.0} messages/s", stats.messages as f64 / read_s)
    } else {
        String::new()
    };
    println!(
        "bag:        {} ({} messages read in {read_s:.2} s{rate})",
        bag, stats.messages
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
    println!(
        "magnitude   degrees   inside  outside  collided   runs  per run  95 % interval  rate"
    );
    let threshold = report.threshold;
    for row in &counts.rows {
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
    let maps_written = counts.largest_applied_units;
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
