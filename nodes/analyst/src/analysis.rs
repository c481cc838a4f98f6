//! From action maps to the predicted team size: the threshold rule, the
//! effective-entropy table under the measured threshold, the
//! `EntropyReport` message, and the files an analysis leaves behind. The
//! live analyst node and `boxpush analyze` both call [`analyse`] and
//! [`write_analysis`], so a bag analysed offline gives the numbers the node
//! published live.
//!
//! # The threshold rule
//!
//! Let `inside(m)` be the number of applied (not colliding) rotations of
//! magnitude m units (m = 1, 2, ...) whose box centre lay in the effective
//! learning region, over the runs that count (successful, repeats folded:
//! see [`crate::action_map`]); `R` the number of those runs; and the limit
//! `L = min_count_per_run x R` (the config's `min_count_per_run` > 0). The
//! limit grows with the data, so 10 seeds and the paper's 100 are judged by
//! one rule. Magnitudes never seen have `inside(m) = 0`.
//!
//! - The **first magnitude beyond the threshold** is the smallest m >= 1 with
//!   `inside(m) < L`. It always exists: past the largest magnitude seen the
//!   count is 0.
//! - The **threshold** is one unit less: `T = m - 1` units, i.e. the largest
//!   magnitude before the first one below the limit; in degrees, `T x unit`.
//!   Every magnitude from 1 to T occurred at least L times in the region.
//! - Magnitudes above the cut that reach L again are still beyond the
//!   threshold (the rule reads the maps from small to large rotations and
//!   stops at the first gap, as the paper reads its figures); they are
//!   listed in [`ThresholdDecision::above_limit_beyond_units`] because they
//!   usually mean too few episodes or a region off the bottleneck.
//! - If no rotation of 1 unit or more was counted at all, there is nothing
//!   to measure and the analysis fails with [`AnalysisError::NoRotations`];
//!   if rotations were counted but already 1 unit falls short of L (T would
//!   be 0), it fails with [`AnalysisError::NoMagnitudeMeetsLimit`]. Neither
//!   case makes up a threshold.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use boxpush_msgs::{EntropyReport, EntropyRow as EntropyRowMsg};
use serde::Serialize;

use crate::action_map::{ActionMaps, MagnitudeCounts, RejectedEvents};
use crate::entropy::{EntropyError, EntropyTable, EntropyTableParams, OptimalTeamSize};
use crate::params::{ActionMapParams, EntropyParams};
use crate::plot::{plot_action_map, plot_effective_entropy, FieldDrawing, LabelledPolygon};
use crate::report::{write_atomically, write_bytes_atomically, write_entropy_csv, OutputError};

/// The effective-entropy curve's file name.
pub const EFFECTIVE_ENTROPY_PNG: &str = "effective_entropy.png";

/// Header line of the counts CSV.
pub const ACTION_MAP_CSV_HEADER: &str =
    "magnitude_units,degrees,inside,outside,collided_inside,collided_outside";

/// Why no report could be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum AnalysisError {
    /// No applied rotation of 1 unit or more was counted.
    #[error(
        "no rotation to measure a threshold from: {events} rotation events counted ({zero} with \
         no turn, {collided} colliding), {excluded} left out of {episodes_excluded} episodes \
         that did not end in success{hint}"
    )]
    NoRotations {
        /// Events counted.
        events: u64,
        /// Of them, applied events with no turn.
        zero: u64,
        /// Of them, colliding events.
        collided: u64,
        /// Events left out (unsuccessful or unfinished episodes).
        excluded: u64,
        /// Episodes left out.
        episodes_excluded: u64,
        /// A hint on what to check, or "".
        hint: String,
    },
    /// Even 1 unit occurred fewer than the limit's times in the region, so
    /// the threshold would be 0.
    #[error(
        "no rotation magnitude reaches the limit of {limit} rotations inside the learning region \
         (min_count_per_run = {min_count_per_run} x {runs} runs; counts inside by magnitude: \
         {counts}); the region may miss where the box went"
    )]
    NoMagnitudeMeetsLimit {
        /// The limit, rotations.
        limit: f64,
        /// The config's limit per run.
        min_count_per_run: f64,
        /// Runs counted.
        runs: u64,
        /// "1 unit: 3, 2 units: 0, ..." for the message.
        counts: String,
    },
    /// The entropy table refused its parameters.
    #[error("the entropy table cannot be computed: {0}")]
    Entropy(#[from] EntropyError),
}

/// The threshold rule's decision and the numbers behind it (see the module
/// documentation for the rule).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ThresholdDecision {
    /// The config's limit per run.
    pub min_count_per_run: f64,
    /// Runs counted, R.
    pub runs_counted: u64,
    /// The limit L = min_count_per_run x R, rotations.
    pub limit: f64,
    /// The threshold T, whole units (>= 1).
    pub threshold_units: u32,
    /// T in degrees.
    pub threshold_deg: f64,
    /// The first magnitude beyond it, T + 1.
    pub first_beyond_units: u32,
    /// Applied rotations of T + 1 units inside the region (< L).
    pub first_beyond_inside: u64,
    /// The largest applied magnitude seen anywhere.
    pub largest_seen_units: u32,
    /// Magnitudes above T + 1 whose inside count reaches L anyway.
    pub above_limit_beyond_units: Vec<u32>,
}

/// Applies the threshold rule to `counts`.
pub fn decide_threshold(
    counts: &MagnitudeCounts,
    min_count_per_run: f64,
    unit_rotation_deg: f64,
) -> Result<ThresholdDecision, AnalysisError> {
    let runs = counts.episodes_counted;
    let limit = min_count_per_run * runs as f64;
    let below = |count: u64| (count as f64) < limit;
    if counts.largest_applied_units == 0 {
        let collided = counts
            .rows
            .iter()
            .map(|r| r.collided_inside + r.collided_outside)
            .sum();
        let hint = if counts.events_counted == 0 && counts.events_excluded > 0 {
            " (only episodes whose last state says success count; set \
             analyst.action_map.successful_episodes_only to false to count every episode)"
                .to_string()
        } else {
            String::new()
        };
        return Err(AnalysisError::NoRotations {
            events: counts.events_counted,
            zero: counts.zero_rotation_events,
            collided,
            excluded: counts.events_excluded,
            episodes_excluded: counts.episodes_excluded,
            hint,
        });
    }
    // The first m with inside(m) < L; inside(largest + 1) is 0 < L, so the
    // search always ends by then.
    let first_beyond = (1..=counts.largest_applied_units + 1)
        .find(|&m| below(counts.inside(m)))
        .unwrap_or(counts.largest_applied_units + 1);
    if first_beyond == 1 {
        let listed: Vec<String> = counts
            .rows
            .iter()
            .map(|r| {
                let unit = if r.magnitude_units == 1 {
                    "unit"
                } else {
                    "units"
                };
                format!("{} {unit}: {}", r.magnitude_units, r.inside)
            })
            .collect();
        return Err(AnalysisError::NoMagnitudeMeetsLimit {
            limit,
            min_count_per_run,
            runs,
            counts: listed.join(", "),
        });
    }
    let threshold_units = first_beyond - 1;
    let above_limit_beyond_units = counts
        .rows
        .iter()
        .filter(|r| r.magnitude_units > first_beyond && !below(r.inside))
        .map(|r| r.magnitude_units)
        .collect();
    Ok(ThresholdDecision {
        min_count_per_run,
        runs_counted: runs,
        limit,
        threshold_units,
        threshold_deg: f64::from(threshold_units) * unit_rotation_deg,
        first_beyond_units: first_beyond,
        first_beyond_inside: counts.inside(first_beyond),
        largest_seen_units: counts.largest_applied_units,
        above_limit_beyond_units,
    })
}

/// What an analysis found; [`AnalysisReport::message`] is what the analyst
/// node publishes on `/analyst/entropy_report`.
#[derive(Debug, Clone, PartialEq)]
pub struct AnalysisReport {
    /// One agent's unit rotation, degrees.
    pub unit_rotation_deg: f64,
    /// The counts per magnitude the threshold was read from.
    pub counts: MagnitudeCounts,
    /// The threshold and the numbers behind it.
    pub threshold: ThresholdDecision,
    /// Effective entropy per team size under the measured threshold.
    pub table: EntropyTable,
    /// The argmax of the exact effective entropy.
    pub optimal: OptimalTeamSize,
    /// The episodes behind the counts (episodes counted).
    pub episodes_analysed: u64,
    /// Episodes that ended (a done state), counted or not.
    pub episodes_ended: u64,
    /// Of them, successful.
    pub episodes_succeeded: u64,
    /// Events refused while accumulating.
    pub rejected: RejectedEvents,
    /// The action-map settings used.
    pub action_map: ActionMapParams,
    /// The entropy settings used.
    pub entropy: EntropyParams,
    /// The report message (rows exact and Monte Carlo, in team-size order).
    pub message: EntropyReport,
}

/// The one analysis both the live node and the offline path run: counts
/// from `maps`, the threshold rule, the entropy table under the measured
/// threshold (team sizes and Monte Carlo settings from `entropy`; its
/// `paper_threshold_deg` is not used), the optimum and the report message.
pub fn analyse(
    maps: &ActionMaps,
    entropy: &EntropyParams,
) -> Result<AnalysisReport, AnalysisError> {
    let unit = maps.unit_rotation_deg();
    let counts = maps.counts();
    let threshold = decide_threshold(&counts, maps.params().min_count_per_run, unit)?;
    let table = EntropyTable::compute(&EntropyTableParams::from_config(
        entropy,
        unit,
        threshold.threshold_deg,
    ))?;
    let optimal = table.optimal_team_size();
    let message = EntropyReport {
        unit_rotation_deg: unit,
        threshold_deg: threshold.threshold_deg,
        // Team sizes are at most MAX_TEAM_SIZE (1000).
        optimal_team_size: u32::try_from(optimal.team_size).unwrap_or(u32::MAX),
        episodes_analysed: counts.episodes_counted,
        rows: table
            .rows()
            .iter()
            .map(|r| EntropyRowMsg {
                team_size: u32::try_from(r.team_size).unwrap_or(u32::MAX),
                total_entropy_bits: r.total_entropy_bits,
                effective_entropy_bits: r.effective_entropy_bits,
                monte_carlo_effective_entropy_bits: r.mc_effective_entropy_bits,
                monte_carlo_standard_error_bits: r.mc_standard_error_bits,
            })
            .collect(),
    };
    Ok(AnalysisReport {
        unit_rotation_deg: unit,
        episodes_analysed: counts.episodes_counted,
        episodes_ended: maps.episodes_ended(),
        episodes_succeeded: maps.episodes_succeeded(),
        rejected: maps.rejected(),
        action_map: maps.params().clone(),
        entropy: entropy.clone(),
        counts,
        threshold,
        table,
        optimal,
        message,
    })
}

/// Where the analysed data came from, for report.json.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct AnalysisSource {
    /// What was analysed (a bag path, "live on /box_world/rotation", ...).
    pub description: String,
    /// Why the data were incomplete, when partial results were asked for
    /// and the input was damaged; `None` when everything was read.
    pub partial: Option<String>,
    /// Messages that were skipped (did not decode), partial mode only.
    pub skipped_messages: u64,
}

/// The files [`write_analysis`] wrote, in the order written.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct WrittenFiles {
    /// Every path.
    pub paths: Vec<PathBuf>,
}

/// The file name of the action map for `units`.
pub fn action_map_file_name(units: u32) -> String {
    format!("action_map_{units:02}u.png")
}

/// Writes an analysis into `dir` (which must exist), each file atomically:
///
/// - `action_map_<NN>u.png` for every magnitude 1..=largest applied: the
///   field (from `field`, which gives walls, obstacle, goal and box) with
///   the learning region outlined and the box centres of that magnitude's
///   applied rotations, inside the region in blue, outside in grey;
/// - `action_map_counts.csv` ([`ACTION_MAP_CSV_HEADER`]);
/// - `entropy.csv` (the existing entropy CSV, under the measured threshold);
/// - [`EFFECTIVE_ENTROPY_PNG`]: the effective-entropy curve under the measured
///   threshold, its argmax marked (like paper Fig. 7);
/// - `report.json`: every number of the report, the `EntropyReport` message
///   fields included.
pub fn write_analysis(
    dir: &Path,
    report: &AnalysisReport,
    maps: &ActionMaps,
    field: &FieldDrawing,
    source: &AnalysisSource,
) -> Result<WrittenFiles, OutputError> {
    let mut written = WrittenFiles::default();
    let mut drawing = field.clone();
    for (name, outline) in maps.region().outlines() {
        drawing.extra_polygons.push(LabelledPolygon {
            label: name.to_string(),
            corners_m: outline.to_vec(),
        });
    }
    // One pass sorts the counted events' centres by magnitude.
    let largest = report.counts.largest_applied_units;
    type Centres = Vec<(f64, f64)>;
    let mut by_magnitude: Vec<(Centres, Centres)> =
        vec![(Vec::new(), Vec::new()); largest as usize];
    for event in maps.counted_events().filter(|e| !e.collided) {
        if let Some((inside, outside)) = event
            .magnitude_units
            .checked_sub(1)
            .and_then(|i| by_magnitude.get_mut(i as usize))
        {
            let list = if event.inside { inside } else { outside };
            list.push((event.x_m, event.y_m));
        }
    }
    for (i, (inside, outside)) in by_magnitude.iter().enumerate() {
        let units = i as u32 + 1;
        let verdict = if units <= report.threshold.threshold_units {
            "within the threshold"
        } else {
            "beyond the threshold"
        };
        drawing.title = Some(format!(
            "Rotation {units} unit{} ({} deg): {} inside, {} outside the learning region ({verdict})",
            if units == 1 { "" } else { "s" },
            f64::from(units) * report.unit_rotation_deg,
            inside.len(),
            outside.len()
        ));
        let path = dir.join(action_map_file_name(units));
        plot_action_map(&path, &drawing, inside, outside)?;
        written.paths.push(path);
    }

    let path = dir.join("action_map_counts.csv");
    write_counts_csv(&report.counts, &path)?;
    written.paths.push(path);

    let path = dir.join("entropy.csv");
    write_entropy_csv(&report.table, &path)?;
    written.paths.push(path);

    let path = dir.join(EFFECTIVE_ENTROPY_PNG);
    plot_effective_entropy(&report.table, &path)?;
    written.paths.push(path);

    let path = dir.join("report.json");
    let json = serde_json::to_vec_pretty(&ReportJson::new(report, source)).map_err(|e| {
        OutputError::InvalidDrawing {
            path: path.clone(),
            reason: format!("cannot encode the report as JSON: {e}"),
        }
    })?;
    write_bytes_atomically(&path, &json)?;
    written.paths.push(path);
    Ok(written)
}

/// Writes the counts per magnitude as CSV ([`ACTION_MAP_CSV_HEADER`]).
pub fn write_counts_csv(counts: &MagnitudeCounts, path: &Path) -> Result<(), OutputError> {
    write_atomically(path, "", |temp| {
        let mut out = BufWriter::new(File::create(temp)?);
        writeln!(out, "{ACTION_MAP_CSV_HEADER}")?;
        for r in &counts.rows {
            writeln!(
                out,
                "{},{},{},{},{},{}",
                r.magnitude_units,
                r.degrees,
                r.inside,
                r.outside,
                r.collided_inside,
                r.collided_outside
            )?;
        }
        out.flush()?;
        Ok(())
    })
}

/// report.json's layout.
#[derive(Serialize)]
struct ReportJson<'a> {
    source: &'a AnalysisSource,
    unit_rotation_deg: f64,
    threshold_deg: f64,
    threshold_units: u32,
    optimal_team_size: usize,
    optimal_effective_entropy_bits: f64,
    runner_up: Option<crate::entropy::RunnerUp>,
    episodes_analysed: u64,
    episodes_ended: u64,
    episodes_succeeded: u64,
    threshold_rule: &'a ThresholdDecision,
    counts: &'a MagnitudeCounts,
    rejected_events: RejectedEvents,
    action_map: &'a ActionMapParams,
    entropy: &'a EntropyParams,
    entropy_report: &'a EntropyReport,
}

impl<'a> ReportJson<'a> {
    fn new(report: &'a AnalysisReport, source: &'a AnalysisSource) -> Self {
        Self {
            source,
            unit_rotation_deg: report.unit_rotation_deg,
            threshold_deg: report.threshold.threshold_deg,
            threshold_units: report.threshold.threshold_units,
            optimal_team_size: report.optimal.team_size,
            optimal_effective_entropy_bits: report.optimal.effective_entropy_bits,
            runner_up: report.optimal.runner_up,
            episodes_analysed: report.episodes_analysed,
            episodes_ended: report.episodes_ended,
            episodes_succeeded: report.episodes_succeeded,
            threshold_rule: &report.threshold,
            counts: &report.counts,
            rejected_events: report.rejected,
            action_map: &report.action_map,
            entropy: &report.entropy,
            entropy_report: &report.message,
        }
    }
}

#[cfg(test)]
// In a test a panic is the failure report, so unwrapping is the point.
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::action_map::MagnitudeCount;
    use crate::params::RegionShape;
    use boxpush_msgs::{BoxState, RotationEvent};

    fn counts(inside: &[u64]) -> MagnitudeCounts {
        let rows: Vec<MagnitudeCount> = inside
            .iter()
            .enumerate()
            .map(|(i, &n)| MagnitudeCount {
                magnitude_units: i as u32 + 1,
                degrees: 5.0 * (i + 1) as f64,
                inside: n,
                outside: 1,
                collided_inside: 0,
                collided_outside: 0,
            })
            .collect();
        MagnitudeCounts {
            largest_applied_units: rows.len() as u32,
            rows,
            zero_rotation_events: 0,
            events_counted: 1,
            events_excluded: 0,
            episodes_counted: 1,
            episodes_excluded: 0,
            repeats_folded: 0,
            sources: 1,
        }
    }

    #[test]
    fn threshold_is_the_magnitude_before_the_first_below_the_limit() {
        let d = decide_threshold(&counts(&[50, 20, 9, 0, 4]), 5.0, 5.0).unwrap();
        assert_eq!(d.threshold_units, 3);
        assert_eq!(d.threshold_deg, 15.0);
        assert_eq!(d.first_beyond_units, 4);
        assert_eq!(d.first_beyond_inside, 0);
        assert_eq!(d.largest_seen_units, 5);
        assert!(d.above_limit_beyond_units.is_empty());

        // A count exactly at the limit is within; one below is beyond.
        let d = decide_threshold(&counts(&[5, 4]), 5.0, 2.5).unwrap();
        assert_eq!((d.threshold_units, d.threshold_deg), (1, 2.5));
        assert_eq!(d.first_beyond_inside, 4);

        // Every magnitude seen meets the limit: the threshold is the
        // largest seen, and the first beyond is one more (count 0).
        let d = decide_threshold(&counts(&[9, 9, 9]), 5.0, 5.0).unwrap();
        assert_eq!((d.threshold_units, d.first_beyond_units), (3, 4));

        // A magnitude past the gap that reaches the limit again stays
        // beyond, and is listed.
        let d = decide_threshold(&counts(&[9, 1, 9, 0, 7]), 5.0, 5.0).unwrap();
        assert_eq!(d.threshold_units, 1);
        assert_eq!(d.above_limit_beyond_units, vec![3, 5]);
    }

    #[test]
    fn the_limit_is_per_run() {
        // 0.5 a run over 10 runs is a limit of 5 rotations; over 20 runs, 10.
        let mut c = counts(&[50, 20, 9, 4]);
        c.episodes_counted = 10;
        let d = decide_threshold(&c, 0.5, 5.0).unwrap();
        assert_eq!((d.limit, d.runs_counted, d.threshold_units), (5.0, 10, 3));
        c.episodes_counted = 20;
        let d = decide_threshold(&c, 0.5, 5.0).unwrap();
        assert_eq!((d.limit, d.threshold_units), (10.0, 2));
        // A fractional limit: 0.25 x 10 = 2.5, so 2 is below and 3 is not.
        let mut c = counts(&[3, 2]);
        c.episodes_counted = 10;
        let d = decide_threshold(&c, 0.25, 5.0).map(|d| d.threshold_units);
        assert_eq!(d, Ok(1));
    }

    #[test]
    fn no_data_is_an_error_not_a_threshold() {
        let mut empty = counts(&[]);
        empty.events_counted = 0;
        let e = decide_threshold(&empty, 5.0, 5.0).unwrap_err();
        assert!(matches!(e, AnalysisError::NoRotations { .. }), "{e}");
        assert!(e.to_string().contains("no rotation to measure"), "{e}");

        let e = decide_threshold(&counts(&[4, 9]), 5.0, 5.0).unwrap_err();
        assert_eq!(
            e.to_string(),
            "no rotation magnitude reaches the limit of 5 rotations inside the learning region \
             (min_count_per_run = 5 x 1 runs; counts inside by magnitude: 1 unit: 4, 2 units: \
             9); the region may miss where the box went"
        );
    }

    fn maps_with(per_magnitude_inside: &[u32], outside_big: u32) -> ActionMaps {
        let params = ActionMapParams {
            learning_region: [(
                "approach".to_string(),
                RegionShape::rectangle(7.0, 12.0, 0.0, 10.0),
            )]
            .into(),
            min_count_per_run: 3.0,
            successful_episodes_only: true,
            distinct_runs_only: true,
        };
        let mut maps = ActionMaps::new(5.0, &params, 24.0, 10.0).unwrap();
        let mut step = 0;
        for (i, &n) in per_magnitude_inside.iter().enumerate() {
            for _ in 0..n {
                maps.add_rotation(&RotationEvent {
                    episode: 0,
                    step,
                    rotation_deg: 5.0 * (i + 1) as f64,
                    box_x_m: 9.0,
                    box_y_m: 2.0,
                    ..RotationEvent::default()
                })
                .unwrap();
                step += 1;
            }
        }
        for _ in 0..outside_big {
            maps.add_rotation(&RotationEvent {
                episode: 0,
                step,
                rotation_deg: -40.0,
                box_x_m: 3.0,
                box_y_m: 5.0,
                ..RotationEvent::default()
            })
            .unwrap();
            step += 1;
        }
        maps.add_state(&BoxState {
            episode: 0,
            done: true,
            success: true,
            ..BoxState::default()
        });
        maps
    }

    fn entropy_params() -> EntropyParams {
        EntropyParams {
            max_team_size: 12,
            monte_carlo_samples: 2000,
            seed: 0,
            paper_threshold_deg: 15.0,
        }
    }

    #[test]
    fn report_uses_the_measured_threshold() {
        // 3 units (15 deg) is the last magnitude with >= 3 inside; big
        // rotations far from the gaps do not count.
        let maps = maps_with(&[10, 6, 3, 2], 20);
        let report = analyse(&maps, &entropy_params()).unwrap();
        assert_eq!(report.threshold.threshold_units, 3);
        assert_eq!(report.message.threshold_deg, 15.0);
        assert_eq!(report.optimal.team_size, 5);
        assert_eq!(report.message.optimal_team_size, 5);
        assert_eq!(report.message.episodes_analysed, 1);
        assert_eq!(report.message.rows.len(), 12);
        assert_eq!(report.counts.largest_applied_units, 8);
        let direct = EntropyTable::compute(&EntropyTableParams::from_config(
            &entropy_params(),
            5.0,
            15.0,
        ))
        .unwrap();
        for (row, msg) in direct.rows().iter().zip(&report.message.rows) {
            assert_eq!(row.effective_entropy_bits, msg.effective_entropy_bits);
            assert_eq!(
                row.mc_effective_entropy_bits,
                msg.monte_carlo_effective_entropy_bits
            );
        }

        // A looser limit moves the threshold: 2 units with L = 5.
        let mut maps = maps_with(&[10, 6, 3, 2], 0);
        let mut params = maps.params().clone();
        params.min_count_per_run = 5.0;
        let events: Vec<_> = maps.events().to_vec();
        maps = ActionMaps::new(5.0, &params, 24.0, 10.0).unwrap();
        for e in events {
            maps.add_rotation(&RotationEvent {
                episode: e.episode,
                step: e.step,
                rotation_deg: 5.0 * f64::from(e.magnitude_units),
                box_x_m: e.x_m,
                box_y_m: e.y_m,
                ..RotationEvent::default()
            })
            .unwrap();
        }
        maps.add_state(&BoxState {
            episode: 0,
            done: true,
            success: true,
            ..BoxState::default()
        });
        assert_eq!(
            analyse(&maps, &entropy_params())
                .unwrap()
                .threshold
                .threshold_deg,
            10.0
        );
    }

    #[test]
    fn outputs_are_written() {
        let maps = maps_with(&[10, 6, 3, 2], 2);
        let report = analyse(&maps, &entropy_params()).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let field = FieldDrawing {
            title: None,
            width_m: 24.0,
            height_m: 10.0,
            disc_centre_m: (12.0, 5.0),
            disc_radius_m: 2.0,
            finish_x_m: 21.0,
            goal_m: (21.0, 5.0),
            box_corners_m: [(3.5, 3.0), (4.5, 3.0), (4.5, 7.0), (3.5, 7.0)],
            extra_polygons: vec![],
        };
        let written = write_analysis(
            dir.path(),
            &report,
            &maps,
            &field,
            &AnalysisSource::default(),
        )
        .unwrap();
        // Magnitudes 1..=8 (the far-off 40 deg events) get a map each.
        assert_eq!(written.paths.len(), 8 + 4);
        assert!(dir.path().join("action_map_08u.png").exists());
        let csv = std::fs::read_to_string(dir.path().join("action_map_counts.csv")).unwrap();
        let lines: Vec<&str> = csv.lines().collect();
        assert_eq!(lines[0], ACTION_MAP_CSV_HEADER);
        assert_eq!(lines[1], "1,5,10,0,0,0");
        assert_eq!(lines[8], "8,40,0,2,0,0");
        let json: serde_json::Value =
            serde_json::from_slice(&std::fs::read(dir.path().join("report.json")).unwrap())
                .unwrap();
        assert_eq!(json["threshold_deg"], 15.0);
        assert_eq!(json["entropy_report"]["optimal_team_size"], 5);
        assert_eq!(json["threshold_rule"]["first_beyond_inside"], 2);
    }
}
