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
//! see [`crate::action_map`]); `R` the number of those runs; `rate(m) =
//! inside(m) / R` its rate per run; and `L` the config's `min_count_per_run`
//! (> 0), the limit per run (as a count, `L x R`). The limit grows with the
//! data, so 10 seeds and the paper's 100 are judged by one rule. Magnitudes
//! never seen have `inside(m) = 0`.
//!
//! - The **threshold** T is the *largest* magnitude with `rate(m) >= L`; in
//!   degrees, `T x unit`. This is the paper's reading of its maps: the
//!   largest rotation that still occurs in the learning region, beyond which
//!   the maps are nearly blank. Every magnitude above T falls short of the
//!   limit, and T + 1 is the **first magnitude beyond the threshold**.
//! - Counts need not fall with the magnitude (3 0 2 4 1 1 2 for 1..7 units
//!   is a real profile of a few runs). A magnitude at or below T that falls
//!   short of the limit does not stop the rule; such gaps are listed in
//!   [`ThresholdDecision::below_limit_within_units`], because they usually
//!   mean too few runs or a region off the bottleneck.
//! - If no rotation of 1 unit or more was counted at all, there is nothing
//!   to measure and the analysis fails with [`AnalysisError::NoRotations`];
//!   if enough runs were counted but no magnitude reaches L (T would be 0),
//!   it fails with [`AnalysisError::NoMagnitudeMeetsLimit`]. Neither case
//!   makes up a threshold.
//!
//! # How sure the rule is
//!
//! Each magnitude's rate gets a 95 % interval `[low(m), high(m)]`:
//!
//! - `low(m)` counts runs, not rotations: the lower end of the Wilson score
//!   interval for the fraction of the R runs in which m occurred inside the
//!   region at least once ([`crate::action_map::MagnitudeCount::runs_inside`]).
//!   That fraction is never above the rate, so it is a lower bound for it
//!   too, and a turn one run repeats twenty times is one run's evidence.
//! - `high(m)` is the exact Poisson (Garwood) upper end for the count,
//!   divided by R. For a count of 0 it is `-ln(0.025) / R = 3.69 / R`
//!   ([`ZERO_COUNT_UPPER_95`]): a magnitude no run showed may still occur
//!   that often.
//!
//! A magnitude is **surely within** the limit when `low(m) >= L`, **surely
//! beyond** when `high(m) < L`, and **uncertain** otherwise. The threshold's
//! range is `[T_low, T_high]`: `T_low` the largest magnitude surely within
//! (0 if none), `T_high` the largest that is not surely beyond (unbounded
//! while a magnitude never seen is not surely beyond). The bootstrap over runs
//! ([`crate::bootstrap`]) cannot move a count that no run shows; this range
//! can, which is why a report states it beside the bootstrap's shares.
//!
//! # The minimum number of runs
//!
//! A threshold is named only from at least [`min_runs_for_threshold`]`(L)`
//! runs: the fewest R at which a magnitude never seen in the region is surely
//! beyond the limit, `3.69 / R < L`, i.e. `R = floor(3.69 / L) + 1`: 15 runs
//! at the configs' `L` = 0.25 ([`MIN_RUNS_AT_QUARTER_PER_RUN`]), 8 at 0.5,
//! 37 at 0.1. With fewer runs "beyond which the maps are nearly blank" cannot
//! be told from "not yet seen", whatever the counts: at 4 runs and L = 0.25
//! an unseen magnitude may occur up to 0.92 times a run. The decision then
//! says "threshold not determined", how many runs were counted, how many
//! are needed and how many more (a kept seed of a greedy team adds one
//! distinct run), and [`analyse`] names no threshold and no optimum
//! ([`AnalysisError::ThresholdNotDetermined`]).

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use boxpush_msgs::{EntropyReport, EntropyRow as EntropyRowMsg};
use serde::{Deserialize, Serialize};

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

/// The standard normal quantile of a two-sided 95 % interval.
pub const Z_95: f64 = 1.959_963_984_540_054;

/// The 95 % Garwood upper bound of a Poisson mean whose count was 0,
/// `-ln(0.025)`: with R runs and none showing a magnitude, its rate may still
/// be this / R.
pub const ZERO_COUNT_UPPER_95: f64 = 3.688_879_454_113_936;

/// [`min_runs_for_threshold`] at the configs' `min_count_per_run` of 0.25.
pub const MIN_RUNS_AT_QUARTER_PER_RUN: u64 = 15;

/// The fewest runs from which the rule names a threshold under a limit of
/// `min_count_per_run` a run: the smallest R with
/// `ZERO_COUNT_UPPER_95 / R < min_count_per_run`, so that a magnitude no run
/// showed is surely beyond the limit (see the module documentation). A limit
/// that is not a positive number needs more runs than can exist (`u64::MAX`).
pub fn min_runs_for_threshold(min_count_per_run: f64) -> u64 {
    if min_count_per_run.is_nan() || min_count_per_run <= 0.0 {
        return u64::MAX;
    }
    let bound = ZERO_COUNT_UPPER_95 / min_count_per_run;
    if bound >= 1e15 {
        return u64::MAX;
    }
    bound.floor() as u64 + 1
}

/// The project's one Wilson score interval, at 95 %: for a share `p` of `n` trials
/// (successes over runs, or seeds over a sweep's cells); (0, 1) when there was no trial.
/// It stays inside [0, 1] and is sensible at 0 % and 100 %, where the normal approximation
/// collapses to a point. For a mean of `n` values inside [0, 1] (the reconstruction's
/// greedy scores) it is conservative: their variance is at most p (1 - p), the Bernoulli
/// variance it assumes.
pub fn wilson_interval(p: f64, n: u64) -> (f64, f64) {
    if n == 0 {
        return (0.0, 1.0);
    }
    let n = n as f64;
    let z2 = Z_95 * Z_95;
    let denominator = 1.0 + z2 / n;
    let centre = (p + z2 / (2.0 * n)) / denominator;
    let half = Z_95 * (p * (1.0 - p) / n + z2 / (4.0 * n * n)).sqrt() / denominator;
    ((centre - half).max(0.0), (centre + half).min(1.0))
}

/// The 95 % Garwood (exact, two-sided) upper bound of a Poisson mean whose
/// count was `count`: the mean at which `P(X <= count)` is 0.025. Exact by
/// bisection up to 40, the Wilson-Hilferty approximation of
/// `chi2(0.975, 2 count + 2) / 2` above (relative error below 1e-4 there).
pub fn garwood_upper(count: u64) -> f64 {
    if count == 0 {
        return ZERO_COUNT_UPPER_95;
    }
    let k = count as f64;
    if count > 40 {
        let nu = 2.0 * k + 2.0;
        let a = 2.0 / (9.0 * nu);
        return 0.5 * nu * (1.0 - a + Z_95 * a.sqrt()).powi(3);
    }
    // P(X <= count) for a mean `mean`; the terms stay far from underflow for
    // the means searched here (below 80).
    let cdf = |mean: f64| {
        let mut term = (-mean).exp();
        let mut sum = term;
        for i in 1..=count {
            term *= mean / i as f64;
            sum += term;
        }
        sum
    };
    let (mut lo, mut hi) = (k, k + 10.0 * (k + 1.0).sqrt() + 10.0);
    for _ in 0..100 {
        let mid = 0.5 * (lo + hi);
        if cdf(mid) > 0.025 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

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
    /// Enough runs were counted, but no magnitude occurred the limit's
    /// times in the region, so the threshold would be 0.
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
    /// Fewer runs than [`min_runs_for_threshold`] were counted: the rule
    /// names no threshold, and so no optimum. The counts and the decision
    /// (with its intervals) are kept, for [`write_undetermined_analysis`].
    #[error("{}", .0.threshold.not_determined_message())]
    ThresholdNotDetermined(Box<UndeterminedAnalysis>),
    /// The entropy table refused its parameters.
    #[error("the entropy table cannot be computed: {0}")]
    Entropy(#[from] EntropyError),
}

/// Where a magnitude's per-run rate stands against the limit, at 95 %.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RateVerdict {
    /// The interval's lower end reaches the limit.
    SurelyWithin,
    /// The interval straddles the limit.
    Uncertain,
    /// The interval's upper end is below the limit.
    SurelyBeyond,
}

impl RateVerdict {
    /// "surely within", "uncertain", "surely beyond".
    pub fn words(self) -> &'static str {
        match self {
            Self::SurelyWithin => "surely within",
            Self::Uncertain => "uncertain",
            Self::SurelyBeyond => "surely beyond",
        }
    }
}

/// One magnitude's rate per run and its 95 % interval (see the module
/// documentation).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MagnitudeRate {
    /// The magnitude, whole units.
    pub magnitude_units: u32,
    /// Applied rotations inside the region.
    pub inside: u64,
    /// Runs with at least one of them.
    pub runs_inside: u64,
    /// `inside / R`.
    pub rate_per_run: f64,
    /// The interval's lower end: Wilson's on `runs_inside / R`.
    pub rate_low: f64,
    /// The interval's upper end: Garwood's on `inside`, over R.
    pub rate_high: f64,
    /// `rate_per_run >= min_count_per_run`.
    pub meets_limit: bool,
    /// Where the interval stands against the limit.
    pub verdict: RateVerdict,
}

/// The threshold rule's decision and the numbers behind it (see the module
/// documentation for the rule).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ThresholdDecision {
    /// The config's limit per run.
    pub min_count_per_run: f64,
    /// Runs counted, R.
    pub runs_counted: u64,
    /// The limit L = min_count_per_run x R, rotations.
    pub limit: f64,
    /// Whether a threshold is named: at least `runs_needed` runs counted.
    /// When not, the numbers below are what the rule reads off these runs,
    /// not a threshold.
    pub determined: bool,
    /// [`min_runs_for_threshold`] of the limit.
    pub runs_needed: u64,
    /// Runs still missing, `runs_needed - R` (0 when determined).
    pub more_runs_needed: u64,
    /// The threshold T, whole units: the largest magnitude meeting the
    /// limit (>= 1 when determined; 0 when none does, only when not).
    pub threshold_units: u32,
    /// T in degrees.
    pub threshold_deg: f64,
    /// The first magnitude beyond it, T + 1; every magnitude from it on is
    /// below the limit.
    pub first_beyond_units: u32,
    /// Applied rotations of T + 1 units inside the region (< L).
    pub first_beyond_inside: u64,
    /// The largest applied magnitude seen anywhere.
    pub largest_seen_units: u32,
    /// Magnitudes from 1 to T below the limit: gaps the rule looks past.
    pub below_limit_within_units: Vec<u32>,
    /// The threshold's 95 % range, lower end: the largest magnitude surely
    /// within the limit, 0 if none is.
    pub range_low_units: u32,
    /// The range's upper end: the largest magnitude not surely beyond the
    /// limit; `None` (unbounded) while a magnitude never seen is not surely
    /// beyond (fewer runs than `runs_needed`).
    pub range_high_units: Option<u32>,
    /// The upper end of the rate interval of a magnitude never seen in the
    /// region, `ZERO_COUNT_UPPER_95 / R`.
    pub unseen_rate_high: f64,
    /// Every magnitude 1..=largest seen: its rate and interval.
    pub rates: Vec<MagnitudeRate>,
}

impl ThresholdDecision {
    /// "threshold not determined: 4 runs counted, at least 15 needed (11 more
    /// runs, e.g. 11 more kept seeds)".
    pub fn not_determined_message(&self) -> String {
        let runs = |n: u64| if n == 1 { "run" } else { "runs" };
        let seeds = |n: u64| if n == 1 { "seed" } else { "seeds" };
        format!(
            "threshold not determined: {} {} counted, at least {} needed ({} more {}, e.g. {} \
             more kept {}: a greedy team gives one distinct run)",
            self.runs_counted,
            runs(self.runs_counted),
            self.runs_needed,
            self.more_runs_needed,
            runs(self.more_runs_needed),
            self.more_runs_needed,
            seeds(self.more_runs_needed),
        )
    }

    /// Whether the 95 % range holds one threshold only.
    pub fn range_is_one_value(&self) -> bool {
        self.range_high_units == Some(self.range_low_units)
    }

    /// "the 95 % intervals on the per-run rates allow a threshold from 3 to 5
    /// units (15 to 25 deg)"; `None` when the range is one value.
    pub fn range_note(&self, unit_rotation_deg: f64) -> Option<String> {
        if self.range_is_one_value() {
            return None;
        }
        let low = self.range_low_units;
        let deg = |u: u32| f64::from(u) * unit_rotation_deg;
        Some(match self.range_high_units {
            Some(high) => format!(
                "the 95 % intervals on the per-run rates allow a threshold from {low} to {high} \
                 units ({} to {} deg)",
                deg(low),
                deg(high)
            ),
            None => format!(
                "the 95 % intervals on the per-run rates allow a threshold of {low} units ({} \
                 deg) or any larger",
                deg(low)
            ),
        })
    }

    /// One line: "threshold 20 deg (4 units); 95 % range 3 to 5 units" or
    /// the not-determined message.
    pub fn statement(&self, unit_rotation_deg: f64) -> String {
        if !self.determined {
            return self.not_determined_message();
        }
        let range = match self.range_note(unit_rotation_deg) {
            Some(note) => format!("; {note}"),
            None => format!(
                "; the 95 % intervals on the per-run rates allow no other ({} {} surely \
                 within the limit, every larger one surely beyond)",
                self.threshold_units,
                if self.threshold_units == 1 {
                    "unit is"
                } else {
                    "units are"
                }
            ),
        };
        format!(
            "threshold {} deg ({} units){range}",
            self.threshold_deg, self.threshold_units
        )
    }
}

/// Applies the threshold rule to `counts`: the rule itself, the intervals,
/// and whether enough runs were counted (see the module documentation). An
/// `Ok` decision may be not `determined`; [`analyse`] turns that into
/// [`AnalysisError::ThresholdNotDetermined`].
pub fn decide_threshold(
    counts: &MagnitudeCounts,
    min_count_per_run: f64,
    unit_rotation_deg: f64,
) -> Result<ThresholdDecision, AnalysisError> {
    let runs = counts.episodes_counted;
    let limit = min_count_per_run * runs as f64;
    if counts.largest_applied_units == 0 {
        return Err(no_rotations(counts));
    }
    let runs_needed = min_runs_for_threshold(min_count_per_run);
    let determined = runs >= runs_needed;
    // The largest m with inside(m) >= L; past the largest seen every count
    // is 0 < L.
    let threshold_units = (1..=counts.largest_applied_units)
        .rev()
        .find(|&m| !below_limit(counts.inside(m), limit))
        .unwrap_or(0);
    if determined && threshold_units == 0 {
        return Err(no_magnitude_meets_limit(counts, limit, min_count_per_run));
    }
    let rates: Vec<MagnitudeRate> = (1..=counts.largest_applied_units)
        .map(|m| magnitude_rate(counts, m, min_count_per_run, limit))
        .collect();
    let unseen_rate_high = if runs == 0 {
        f64::INFINITY
    } else {
        ZERO_COUNT_UPPER_95 / runs as f64
    };
    let range_low_units = rates
        .iter()
        .rev()
        .find(|r| r.verdict == RateVerdict::SurelyWithin)
        .map_or(0, |r| r.magnitude_units);
    let range_high_units = (unseen_rate_high < min_count_per_run).then(|| {
        rates
            .iter()
            .rev()
            .find(|r| r.verdict != RateVerdict::SurelyBeyond)
            .map_or(0, |r| r.magnitude_units)
    });
    let below_limit_within_units = rates
        .iter()
        .filter(|r| r.magnitude_units < threshold_units && !r.meets_limit)
        .map(|r| r.magnitude_units)
        .collect();
    let first_beyond_units = threshold_units + 1;
    Ok(ThresholdDecision {
        min_count_per_run,
        runs_counted: runs,
        limit,
        determined,
        runs_needed,
        more_runs_needed: runs_needed.saturating_sub(runs),
        threshold_units,
        threshold_deg: f64::from(threshold_units) * unit_rotation_deg,
        first_beyond_units,
        first_beyond_inside: counts.inside(first_beyond_units),
        largest_seen_units: counts.largest_applied_units,
        below_limit_within_units,
        range_low_units,
        range_high_units,
        unseen_rate_high,
        rates,
    })
}

/// Whether `count` falls short of the limit L.
fn below_limit(count: u64, limit: f64) -> bool {
    (count as f64) < limit
}

/// No event rotated the box: how many there were, and why they did not count.
fn no_rotations(counts: &MagnitudeCounts) -> AnalysisError {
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
    AnalysisError::NoRotations {
        events: counts.events_counted,
        zero: counts.zero_rotation_events,
        collided,
        excluded: counts.events_excluded,
        episodes_excluded: counts.episodes_excluded,
        hint,
    }
}

/// Enough runs, yet no magnitude was inside `limit` times: lists each one's count.
fn no_magnitude_meets_limit(
    counts: &MagnitudeCounts,
    limit: f64,
    min_count_per_run: f64,
) -> AnalysisError {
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
    AnalysisError::NoMagnitudeMeetsLimit {
        limit,
        min_count_per_run,
        runs: counts.episodes_counted,
        counts: listed.join(", "),
    }
}

/// Magnitude `m`'s per-run rate inside the action map, its 95 % interval and
/// what the interval says about the limit.
fn magnitude_rate(
    counts: &MagnitudeCounts,
    m: u32,
    min_count_per_run: f64,
    limit: f64,
) -> MagnitudeRate {
    let runs = counts.episodes_counted;
    let (inside, runs_inside) = counts
        .row(m)
        .map_or((0, 0), |r| (r.inside, r.runs_inside.min(r.inside)));
    let rate_low = if runs == 0 {
        0.0
    } else {
        wilson_interval(runs_inside.min(runs) as f64 / runs as f64, runs).0
    };
    let rate_high = if runs == 0 {
        f64::INFINITY
    } else {
        garwood_upper(inside) / runs as f64
    };
    let verdict = if rate_low >= min_count_per_run {
        RateVerdict::SurelyWithin
    } else if rate_high < min_count_per_run {
        RateVerdict::SurelyBeyond
    } else {
        RateVerdict::Uncertain
    };
    MagnitudeRate {
        magnitude_units: m,
        inside,
        runs_inside,
        rate_per_run: if runs == 0 {
            0.0
        } else {
            inside as f64 / runs as f64
        },
        rate_low,
        rate_high,
        meets_limit: !below_limit(inside, limit),
        verdict,
    }
}

/// What an analysis found; [`AnalysisReport::message`] is what the analyst
/// node publishes on `/analyst/entropy_report`. Only a determined threshold
/// gives one (see [`UndeterminedAnalysis`] for the other case).
#[derive(Debug, Clone, PartialEq)]
pub struct AnalysisReport {
    /// One agent's unit rotation, degrees.
    pub unit_rotation_deg: f64,
    /// The counts per magnitude the threshold was read from.
    pub counts: MagnitudeCounts,
    /// The threshold and the numbers behind it (`determined`).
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

/// An analysis from too few runs to name a threshold: the counts and the
/// rule's reading with its intervals, but no threshold, entropy table or
/// optimum ([`AnalysisError::ThresholdNotDetermined`]).
#[derive(Debug, Clone, PartialEq)]
pub struct UndeterminedAnalysis {
    /// One agent's unit rotation, degrees.
    pub unit_rotation_deg: f64,
    /// The counts per magnitude.
    pub counts: MagnitudeCounts,
    /// The rule's decision, not `determined`.
    pub threshold: ThresholdDecision,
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
}

/// The one analysis both the live node and the offline path run: counts
/// from `maps`, the threshold rule, the entropy table under the measured
/// threshold (team sizes and Monte Carlo settings from `entropy`; its
/// `paper_threshold_deg` is not used), the optimum and the report message.
/// With fewer runs than [`min_runs_for_threshold`] it computes no table and
/// fails with [`AnalysisError::ThresholdNotDetermined`], which carries the
/// counts and the rule's reading.
pub fn analyse(
    maps: &ActionMaps,
    entropy: &EntropyParams,
) -> Result<AnalysisReport, AnalysisError> {
    analyse_reusing(maps, entropy, None)
}

/// [`analyse`], taking the entropy table from `previous` when it was computed for the same
/// settings and threshold. The table does not depend on the data, only on them, and its
/// Monte Carlo estimate is seeded, so the result is the same bit for bit; a live analyst
/// that reports every few episodes then pays for the estimate only when the threshold moves
/// (it is most of an analysis: seconds per report, and at the stop, docs/jazzy.md).
pub fn analyse_reusing(
    maps: &ActionMaps,
    entropy: &EntropyParams,
    previous: Option<&AnalysisReport>,
) -> Result<AnalysisReport, AnalysisError> {
    let unit = maps.unit_rotation_deg();
    let counts = maps.counts();
    let threshold = decide_threshold(&counts, maps.params().min_count_per_run, unit)?;
    if !threshold.determined {
        return Err(AnalysisError::ThresholdNotDetermined(Box::new(
            UndeterminedAnalysis {
                unit_rotation_deg: unit,
                counts,
                threshold,
                episodes_ended: maps.episodes_ended(),
                episodes_succeeded: maps.episodes_succeeded(),
                rejected: maps.rejected(),
                action_map: maps.params().clone(),
                entropy: entropy.clone(),
            },
        )));
    }
    let params = EntropyTableParams::from_config(entropy, unit, threshold.threshold_deg);
    let table = match previous {
        Some(report) if *report.table.params() == params => report.table.clone(),
        _ => EntropyTable::compute(&params)?,
    };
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
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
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
///   fields included, and `threshold_determined: true`.
pub fn write_analysis(
    dir: &Path,
    report: &AnalysisReport,
    maps: &ActionMaps,
    field: &FieldDrawing,
    source: &AnalysisSource,
) -> Result<WrittenFiles, OutputError> {
    let mut written = write_maps_and_counts(
        dir,
        &report.counts,
        &report.threshold,
        report.unit_rotation_deg,
        maps,
        field,
    )?;

    let path = dir.join("entropy.csv");
    write_entropy_csv(&report.table, &path)?;
    written.paths.push(path);

    let path = dir.join(EFFECTIVE_ENTROPY_PNG);
    plot_effective_entropy(&report.table, &path)?;
    written.paths.push(path);

    let path = dir.join(REPORT_JSON);
    write_report_json(&path, &ReportFile::new(report, source))?;
    written.paths.push(path);
    Ok(written)
}

/// Writes what an analysis from too few runs has into `dir` (which must
/// exist): the action maps and `action_map_counts.csv` as
/// [`write_analysis`] does, and `report.json` with `threshold_determined:
/// false`, `runs_needed`, `more_runs_needed`, the rule's reading and its
/// intervals under `threshold_rule`, and `null` for the threshold and the
/// optimum. No entropy table or curve is written: there is no threshold to
/// compute them under.
pub fn write_undetermined_analysis(
    dir: &Path,
    analysis: &UndeterminedAnalysis,
    maps: &ActionMaps,
    field: &FieldDrawing,
    source: &AnalysisSource,
) -> Result<WrittenFiles, OutputError> {
    let mut written = write_maps_and_counts(
        dir,
        &analysis.counts,
        &analysis.threshold,
        analysis.unit_rotation_deg,
        maps,
        field,
    )?;
    let path = dir.join(REPORT_JSON);
    write_report_json(&path, &ReportFile::undetermined(analysis, source))?;
    written.paths.push(path);
    Ok(written)
}

/// The action maps and the counts CSV.
pub(crate) fn write_maps_and_counts(
    dir: &Path,
    counts: &MagnitudeCounts,
    threshold: &ThresholdDecision,
    unit_rotation_deg: f64,
    maps: &ActionMaps,
    field: &FieldDrawing,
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
    let largest = counts.largest_applied_units;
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
        let verdict = if !threshold.determined {
            "threshold not determined"
        } else if units <= threshold.threshold_units {
            "within the threshold"
        } else {
            "beyond the threshold"
        };
        drawing.title = Some(format!(
            "Rotation {units} unit{} ({} deg): {} inside, {} outside the learning region ({verdict})",
            if units == 1 { "" } else { "s" },
            f64::from(units) * unit_rotation_deg,
            inside.len(),
            outside.len()
        ));
        let path = dir.join(action_map_file_name(units));
        plot_action_map(&path, &drawing, inside, outside)?;
        written.paths.push(path);
    }

    let path = dir.join("action_map_counts.csv");
    write_counts_csv(counts, &path)?;
    written.paths.push(path);
    Ok(written)
}

fn write_report_json(path: &Path, json: &ReportFile) -> Result<(), OutputError> {
    let bytes = serde_json::to_vec_pretty(json).map_err(|e| OutputError::InvalidDrawing {
        path: path.to_path_buf(),
        reason: format!("cannot encode the report as JSON: {e}"),
    })?;
    write_bytes_atomically(path, &bytes)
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

/// The file [`ReportFile`] is written to.
pub const REPORT_JSON: &str = "report.json";

/// `report.json`: every number of an analysis, which [`write_analysis`] and
/// [`write_undetermined_analysis`] write and `boxpush predict` and `boxpush sweep` read back
/// (`boxpush_files::read_json`: a missing or renamed field is an error naming the file and
/// the field). The threshold and optimum fields are `null` when the threshold is not
/// determined.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReportFile {
    /// Where the data came from.
    pub source: AnalysisSource,
    /// Degrees of one unit rotation.
    pub unit_rotation_deg: f64,
    /// Whether the runs were enough to name a threshold.
    pub threshold_determined: bool,
    /// The one-line statement ([`ThresholdDecision::statement`]).
    pub threshold_statement: String,
    /// [`ThresholdDecision::range_note`]: `null` when the 95 % range is one
    /// threshold.
    pub threshold_range_note: Option<String>,
    /// Runs the rule needs before it names a threshold.
    pub runs_needed: u64,
    /// Runs still missing (0 when determined).
    pub more_runs_needed: u64,
    /// The measured threshold, degrees.
    pub threshold_deg: Option<f64>,
    /// The measured threshold, whole units.
    pub threshold_units: Option<u32>,
    /// The argmax of effective entropy under the threshold.
    pub optimal_team_size: Option<usize>,
    /// Its effective entropy, bits.
    pub optimal_effective_entropy_bits: Option<f64>,
    /// The second-best size.
    pub runner_up: Option<crate::entropy::RunnerUp>,
    /// Runs counted.
    pub episodes_analysed: u64,
    /// Episodes that ended in the data.
    pub episodes_ended: u64,
    /// Of them, episodes that reached the goal.
    pub episodes_succeeded: u64,
    /// The threshold rule's decision and the numbers behind it.
    pub threshold_rule: ThresholdDecision,
    /// The counts per magnitude.
    pub counts: MagnitudeCounts,
    /// Events refused, by reason.
    pub rejected_events: RejectedEvents,
    /// The action map's settings.
    pub action_map: ActionMapParams,
    /// The entropy table's settings.
    pub entropy: EntropyParams,
    /// The `EntropyReport` message published live; `null` when not determined.
    pub entropy_report: Option<EntropyReport>,
}

impl ReportFile {
    /// The file of a determined analysis.
    pub fn new(report: &AnalysisReport, source: &AnalysisSource) -> Self {
        Self {
            source: source.clone(),
            unit_rotation_deg: report.unit_rotation_deg,
            threshold_determined: true,
            threshold_statement: report.threshold.statement(report.unit_rotation_deg),
            threshold_range_note: report.threshold.range_note(report.unit_rotation_deg),
            runs_needed: report.threshold.runs_needed,
            more_runs_needed: report.threshold.more_runs_needed,
            threshold_deg: Some(report.threshold.threshold_deg),
            threshold_units: Some(report.threshold.threshold_units),
            optimal_team_size: Some(report.optimal.team_size),
            optimal_effective_entropy_bits: Some(report.optimal.effective_entropy_bits),
            runner_up: report.optimal.runner_up,
            episodes_analysed: report.episodes_analysed,
            episodes_ended: report.episodes_ended,
            episodes_succeeded: report.episodes_succeeded,
            threshold_rule: report.threshold.clone(),
            counts: report.counts.clone(),
            rejected_events: report.rejected,
            action_map: report.action_map.clone(),
            entropy: report.entropy.clone(),
            entropy_report: Some(report.message.clone()),
        }
    }

    /// The file of an analysis whose threshold is not determined.
    pub fn undetermined(analysis: &UndeterminedAnalysis, source: &AnalysisSource) -> Self {
        Self {
            source: source.clone(),
            unit_rotation_deg: analysis.unit_rotation_deg,
            threshold_determined: false,
            threshold_statement: analysis.threshold.statement(analysis.unit_rotation_deg),
            threshold_range_note: analysis.threshold.range_note(analysis.unit_rotation_deg),
            runs_needed: analysis.threshold.runs_needed,
            more_runs_needed: analysis.threshold.more_runs_needed,
            threshold_deg: None,
            threshold_units: None,
            optimal_team_size: None,
            optimal_effective_entropy_bits: None,
            runner_up: None,
            episodes_analysed: analysis.counts.episodes_counted,
            episodes_ended: analysis.episodes_ended,
            episodes_succeeded: analysis.episodes_succeeded,
            threshold_rule: analysis.threshold.clone(),
            counts: analysis.counts.clone(),
            rejected_events: analysis.rejected,
            action_map: analysis.action_map.clone(),
            entropy: analysis.entropy.clone(),
            entropy_report: None,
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

    /// Counts over one run.
    fn counts(inside: &[u64]) -> MagnitudeCounts {
        counts_over(inside, 1)
    }

    /// Counts over `runs` runs, each rotation in another run as far as they go.
    fn counts_over(inside: &[u64], runs: u64) -> MagnitudeCounts {
        let rows: Vec<MagnitudeCount> = inside
            .iter()
            .enumerate()
            .map(|(i, &n)| MagnitudeCount {
                magnitude_units: i as u32 + 1,
                degrees: 5.0 * (i + 1) as f64,
                inside: n,
                runs_inside: n.min(runs),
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
            episodes_counted: runs,
            episodes_excluded: 0,
            repeats_folded: 0,
            sources: 1,
        }
    }

    #[test]
    fn threshold_is_the_largest_magnitude_meeting_the_limit() {
        // A limit of 5 a run needs one run (3.69 < 5): these are determined.
        assert_eq!(min_runs_for_threshold(5.0), 1);
        let d = decide_threshold(&counts(&[50, 20, 9, 0, 4]), 5.0, 5.0).unwrap();
        assert!(d.determined);
        assert_eq!(d.threshold_units, 3);
        assert_eq!(d.threshold_deg, 15.0);
        assert_eq!(d.first_beyond_units, 4);
        assert_eq!(d.first_beyond_inside, 0);
        assert_eq!(d.largest_seen_units, 5);
        assert!(d.below_limit_within_units.is_empty());

        // A count exactly at the limit is within; one below is beyond.
        let d = decide_threshold(&counts(&[5, 4]), 5.0, 2.5).unwrap();
        assert_eq!((d.threshold_units, d.threshold_deg), (1, 2.5));
        assert_eq!(d.first_beyond_inside, 4);

        // Every magnitude seen meets the limit: the threshold is the
        // largest seen, and the first beyond is one more (count 0).
        let d = decide_threshold(&counts(&[9, 9, 9]), 5.0, 5.0).unwrap();
        assert_eq!((d.threshold_units, d.first_beyond_units), (3, 4));

        // A gap below a magnitude that reaches the limit no longer stops
        // the rule. The first-gap rule gave 1 unit here (it stopped at 2
        // units' 1) and listed 3 and 5 as "beyond but above the limit"; the
        // paper's reading is the largest rotation still occurring in the
        // region, 5 units, and the gaps at 2 and 4 are listed instead.
        let d = decide_threshold(&counts(&[9, 1, 9, 0, 7]), 5.0, 5.0).unwrap();
        assert_eq!(d.threshold_units, 5);
        assert_eq!((d.first_beyond_units, d.first_beyond_inside), (6, 0));
        assert_eq!(d.below_limit_within_units, vec![2, 4]);
    }

    #[test]
    fn the_minimum_of_runs_follows_from_a_zero_counts_upper_bound() {
        assert_eq!(min_runs_for_threshold(0.25), MIN_RUNS_AT_QUARTER_PER_RUN);
        assert_eq!(MIN_RUNS_AT_QUARTER_PER_RUN, 15);
        assert_eq!(min_runs_for_threshold(0.5), 8);
        assert_eq!(min_runs_for_threshold(0.1), 37);
        assert_eq!(min_runs_for_threshold(0.0), u64::MAX);
        assert_eq!(min_runs_for_threshold(f64::NAN), u64::MAX);
        assert_eq!(min_runs_for_threshold(-1.0), u64::MAX);
        // At the minimum a never-seen magnitude is surely beyond, one run
        // fewer it is not.
        assert_eq!(ZERO_COUNT_UPPER_95, garwood_upper(0));
        assert!((ZERO_COUNT_UPPER_95 - 0.025f64.ln().abs()).abs() < 1e-12);
        let unseen = |runs: u64| {
            decide_threshold(&counts_over(&[100], runs), 0.25, 5.0)
                .unwrap()
                .range_high_units
        };
        assert_eq!((unseen(14), unseen(15)), (None, Some(1)));
    }

    #[test]
    fn the_intervals_match_published_values() {
        // Garwood upper ends, chi2(0.975, 2k + 2) / 2.
        for (k, want) in [
            (0, 3.688_879),
            (1, 5.571_643),
            (2, 7.224_688),
            (5, 11.668_34),
            (10, 18.390_36),
            (40, 54.468_65),
            (50, 65.918_77),
            (200, 229.721_98),
        ] {
            let got = garwood_upper(k);
            assert!((got - want).abs() / want < 1e-4, "k = {k}: {got} vs {want}");
        }
        // Wilson: 0 of 4 and 5 of 10.
        let (lo, hi) = wilson_interval(0.0, 4);
        assert_eq!(lo, 0.0);
        assert!((hi - 0.489_9).abs() < 1e-4, "{hi}");
        let (lo, hi) = wilson_interval(0.5, 10);
        assert!((lo - 0.236_6).abs() < 1e-4 && (hi - 0.763_4).abs() < 1e-4);
        assert_eq!(wilson_interval(0.0, 0), (0.0, 1.0));
        // Known values (Newcombe 1998, Table I): 81/263 -> 0.2553..0.3662.
        let (lo, hi) = wilson_interval(81.0 / 263.0, 263);
        assert!(
            (lo - 0.2553).abs() < 5e-4 && (hi - 0.3662).abs() < 5e-4,
            "{lo} {hi}"
        );
        // 0/100 and 100/100: one end at the bound, the other 3.7 % away.
        let (lo, hi) = wilson_interval(0.0, 100);
        assert!(lo.abs() < 1e-12 && (hi - 0.0370).abs() < 5e-4, "{lo} {hi}");
        let (lo, hi) = wilson_interval(1.0, 100);
        assert!(
            (lo - 0.9630).abs() < 5e-4 && (hi - 1.0).abs() < 1e-12,
            "{lo} {hi}"
        );
        // 10 of 10 seeds: the lower end is 72.2 %; three seeds cannot separate 0 % from
        // 100 %, four can (the sweep's "decisive").
        let (lo, hi) = wilson_interval(1.0, 10);
        assert!(
            (lo - 0.7225).abs() < 5e-4 && (hi - 1.0).abs() < 1e-12,
            "{lo} {hi}"
        );
        assert!(wilson_interval(1.0, 3).0 < wilson_interval(0.0, 3).1);
        assert!(wilson_interval(1.0, 4).0 > wilson_interval(0.0, 4).1);
    }

    /// The issue's profile: 1..7 units inside 3 0 2 4 1 1 2, over 4 runs.
    const ISSUE_PROFILE: [u64; 7] = [3, 0, 2, 4, 1, 1, 2];

    #[test]
    fn a_non_monotone_profile_from_four_runs_is_not_determined() {
        let d = decide_threshold(&counts_over(&ISSUE_PROFILE, 4), 0.25, 5.0).unwrap();
        assert!(!d.determined);
        assert_eq!(
            (d.runs_counted, d.runs_needed, d.more_runs_needed),
            (4, 15, 11)
        );
        // The rule's reading is 7 units (the first-gap rule said 1), but it
        // is not named as a threshold.
        assert_eq!(d.threshold_units, 7);
        assert_eq!(d.below_limit_within_units, vec![2]);
        assert_eq!(
            d.not_determined_message(),
            "threshold not determined: 4 runs counted, at least 15 needed (11 more runs, e.g. \
             11 more kept seeds: a greedy team gives one distinct run)"
        );
        assert_eq!(d.statement(5.0), d.not_determined_message());
        let e = AnalysisError::ThresholdNotDetermined(Box::new(UndeterminedAnalysis {
            unit_rotation_deg: 5.0,
            counts: counts_over(&ISSUE_PROFILE, 4),
            threshold: d,
            episodes_ended: 4,
            episodes_succeeded: 4,
            rejected: RejectedEvents::default(),
            action_map: ActionMapParams {
                learning_region: Default::default(),
                min_count_per_run: 0.25,
                successful_episodes_only: true,
                distinct_runs_only: true,
            },
            entropy: entropy_params(),
        }));
        assert!(
            e.to_string()
                .starts_with("threshold not determined: 4 runs"),
            "{e}"
        );
    }

    #[test]
    fn four_runs_never_read_as_certain() {
        // Whatever 4 runs show, an unseen magnitude may occur up to 0.92
        // times a run: no zero count is surely beyond, and the range is
        // open above.
        for profile in [&ISSUE_PROFILE[..], &[40, 0, 0, 0, 0, 1], &[100, 50, 20]] {
            let d = decide_threshold(&counts_over(profile, 4), 0.25, 5.0).unwrap();
            assert!(!d.determined, "{profile:?}");
            assert_eq!(d.range_high_units, None, "{profile:?}");
            assert!(d.unseen_rate_high > 0.9, "{}", d.unseen_rate_high);
            assert!(!d.range_is_one_value());
            let note = d.range_note(5.0).unwrap();
            assert!(note.contains("or any larger"), "{note}");
            for r in d.rates.iter().filter(|r| r.inside == 0) {
                assert_eq!(r.verdict, RateVerdict::Uncertain, "{r:?}");
            }
        }
        // 4 units in all 4 runs is at least 0.51 a run, surely within: the
        // range is 4 units or more, and the statement says so.
        let d = decide_threshold(&counts_over(&ISSUE_PROFILE, 4), 0.25, 5.0).unwrap();
        assert_eq!((d.range_low_units, d.range_high_units), (4, None));
        assert_eq!(
            d.range_note(5.0).unwrap(),
            "the 95 % intervals on the per-run rates allow a threshold of 4 units (20 deg) or \
             any larger"
        );
    }

    #[test]
    fn a_non_monotone_profile_from_enough_runs_gives_the_largest_occurring() {
        // The issue's shape, 4 times the counts over 16 runs: the limit is
        // 4, and 7 units (8 rotations) still occurs in the region; the gap
        // at 2 units does not stop the rule.
        let profile: Vec<u64> = ISSUE_PROFILE.iter().map(|n| 4 * n).collect();
        let d = decide_threshold(&counts_over(&profile, 16), 0.25, 5.0).unwrap();
        assert!(d.determined);
        assert_eq!(d.more_runs_needed, 0);
        assert_eq!((d.threshold_units, d.threshold_deg), (7, 35.0));
        assert_eq!((d.first_beyond_units, d.first_beyond_inside), (8, 0));
        assert_eq!(d.below_limit_within_units, vec![2]);
        // 8 of 16 runs turn 7 units: surely within; an unseen 8 units is
        // surely beyond (3.69 / 16 = 0.23 < 0.25).
        assert_eq!(d.rates[6].verdict, RateVerdict::SurelyWithin);
        assert_eq!((d.range_low_units, d.range_high_units), (7, Some(7)));
        assert!(d.statement(5.0).starts_with("threshold 35 deg (7 units)"));
        // 12 runs are not enough yet: 3 more.
        let profile: Vec<u64> = ISSUE_PROFILE.iter().map(|n| 3 * n).collect();
        let d = decide_threshold(&counts_over(&profile, 12), 0.25, 5.0).unwrap();
        assert!(!d.determined);
        assert_eq!((d.threshold_units, d.more_runs_needed), (7, 3));
    }

    #[test]
    fn too_few_runs_say_how_many_more_are_needed() {
        let d = decide_threshold(&counts_over(&[20, 10, 5], 10), 0.25, 5.0).unwrap();
        assert!(!d.determined);
        assert_eq!((d.runs_needed, d.more_runs_needed), (15, 5));
        assert!(
            d.not_determined_message().starts_with(
                "threshold not determined: 10 runs counted, at least 15 needed (5 more runs"
            ),
            "{}",
            d.not_determined_message()
        );
        // One run short of 8 at a limit of 0.5 a run: "1 more run".
        let d = decide_threshold(&counts_over(&[20, 10, 5], 7), 0.5, 5.0).unwrap();
        assert!(d
            .not_determined_message()
            .contains("(1 more run, e.g. 1 more kept seed:"));
        // Too few runs and no magnitude meeting the limit: not determined
        // (more runs is the advice), not an error.
        let d = decide_threshold(&counts_over(&[1], 10), 0.25, 5.0).unwrap();
        assert_eq!((d.determined, d.threshold_units), (false, 0));
    }

    #[test]
    fn a_clear_monotone_profile_from_many_runs_is_tight() {
        // 100 runs, limit 25: 4 units (60 rotations in 60 runs) is surely
        // within, 5 units (3) surely beyond; the range is the one value.
        let d = decide_threshold(&counts_over(&[300, 150, 80, 60, 3, 1], 100), 0.25, 5.0).unwrap();
        assert!(d.determined);
        assert_eq!(d.threshold_units, 4);
        assert_eq!(
            d.rates.iter().map(|r| r.verdict).collect::<Vec<_>>(),
            [
                RateVerdict::SurelyWithin,
                RateVerdict::SurelyWithin,
                RateVerdict::SurelyWithin,
                RateVerdict::SurelyWithin,
                RateVerdict::SurelyBeyond,
                RateVerdict::SurelyBeyond
            ]
        );
        assert_eq!((d.range_low_units, d.range_high_units), (4, Some(4)));
        assert!(d.range_is_one_value());
        assert_eq!(d.range_note(5.0), None);
        for r in &d.rates {
            assert!(
                r.rate_low <= r.rate_per_run && r.rate_per_run <= r.rate_high,
                "{r:?}"
            );
        }
        // A border case in between is uncertain and widens the range.
        let d = decide_threshold(&counts_over(&[300, 150, 80, 60, 20, 1], 100), 0.25, 5.0).unwrap();
        assert_eq!(d.threshold_units, 4);
        assert_eq!(d.rates[4].verdict, RateVerdict::Uncertain);
        assert_eq!((d.range_low_units, d.range_high_units), (4, Some(5)));
        assert_eq!(
            d.range_note(5.0).unwrap(),
            "the 95 % intervals on the per-run rates allow a threshold from 4 to 5 units (20 to \
             25 deg)"
        );
        // One run repeating a turn many times is one run's evidence.
        let mut c = counts_over(&[300, 150, 80, 60, 40], 100);
        c.rows[4].runs_inside = 1;
        let d = decide_threshold(&c, 0.25, 5.0).unwrap();
        assert_eq!(d.threshold_units, 5);
        assert_eq!(d.rates[4].verdict, RateVerdict::Uncertain);
        assert_eq!(d.range_low_units, 4);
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
        // A fractional limit: 0.3 x 15 = 4.5, so 4 is below and 5 is not
        // (0.3 needs 13 runs).
        let mut c = counts(&[5, 4]);
        c.episodes_counted = 15;
        let d = decide_threshold(&c, 0.3, 5.0).map(|d| (d.determined, d.threshold_units));
        assert_eq!(d, Ok((true, 1)));
    }

    #[test]
    fn no_data_is_an_error_not_a_threshold() {
        let mut empty = counts(&[]);
        empty.events_counted = 0;
        let e = decide_threshold(&empty, 5.0, 5.0).unwrap_err();
        assert!(matches!(e, AnalysisError::NoRotations { .. }), "{e}");
        assert!(e.to_string().contains("no rotation to measure"), "{e}");

        // (Under the first-gap rule [4, 9] was the example; now 9 >= 5 gives 2.)
        let e = decide_threshold(&counts(&[4, 3]), 5.0, 5.0).unwrap_err();
        assert_eq!(
            e.to_string(),
            "no rotation magnitude reaches the limit of 5 rotations inside the learning region \
             (min_count_per_run = 5 x 1 runs; counts inside by magnitude: 1 unit: 4, 2 units: \
             3); the region may miss where the box went"
        );
    }

    fn maps_with(per_magnitude_inside: &[u32], outside_big: u32) -> ActionMaps {
        let params = ActionMapParams {
            learning_region: [(
                "approach".to_string(),
                RegionShape::rectangle(7.0, 12.0, 0.0, 10.0),
            )]
            .into(),
            // 4 a run: one run is enough (3.69 < 4).
            min_count_per_run: 4.0,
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
        // 3 units (15 deg) is the largest magnitude with >= 4 inside; big
        // rotations far from the gaps do not count.
        let maps = maps_with(&[10, 6, 4, 2], 20);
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

        // A stricter limit moves the threshold: 2 units with L = 5.
        let mut maps = maps_with(&[10, 6, 4, 2], 0);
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
        let maps = maps_with(&[10, 6, 4, 2], 2);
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
        assert_eq!(json["threshold_determined"], true);
        assert_eq!(json["threshold_units"], 3);
        assert_eq!(json["more_runs_needed"], 0);
        // One type writes and reads the file; a renamed field is an error naming it.
        let path = dir.path().join(REPORT_JSON);
        let back: ReportFile = boxpush_files::read_json(&path).unwrap();
        assert_eq!(back, ReportFile::new(&report, &AnalysisSource::default()));
        let text = std::fs::read_to_string(&path).unwrap();
        std::fs::write(
            &path,
            text.replace("\"first_beyond_inside\"", "\"first_beyond\""),
        )
        .unwrap();
        let err = boxpush_files::read_json::<ReportFile>(&path)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains(REPORT_JSON)
                && err.contains("at `threshold_rule.first_beyond`")
                && err.contains("`first_beyond`"),
            "{err}"
        );
    }

    #[test]
    fn too_few_runs_give_no_threshold_and_no_optimum() {
        // Four successful runs of the issue's profile at 0.25 a run.
        let params = ActionMapParams {
            learning_region: [(
                "approach".to_string(),
                RegionShape::rectangle(7.0, 12.0, 0.0, 10.0),
            )]
            .into(),
            min_count_per_run: 0.25,
            successful_episodes_only: true,
            distinct_runs_only: false,
        };
        let mut maps = ActionMaps::new(5.0, &params, 24.0, 10.0).unwrap();
        // Which run turns which magnitude how often (inside the region).
        let runs: [&[(u32, u32)]; 4] = [
            &[(1, 1), (3, 1), (4, 2), (7, 1)],
            &[(1, 1), (4, 1), (5, 1)],
            &[(1, 1), (3, 1), (6, 1), (7, 1)],
            &[(4, 1)],
        ];
        for (episode, turns) in runs.iter().enumerate() {
            let episode = episode as u32;
            let mut step = 0;
            for &(units, n) in turns.iter() {
                for _ in 0..n {
                    maps.add_rotation(&RotationEvent {
                        episode,
                        step,
                        rotation_deg: 5.0 * f64::from(units),
                        box_x_m: 9.0,
                        box_y_m: 2.0,
                        ..RotationEvent::default()
                    })
                    .unwrap();
                    step += 1;
                }
            }
            maps.add_state(&BoxState {
                episode,
                done: true,
                success: true,
                ..BoxState::default()
            });
        }
        let counts = maps.counts();
        let inside: Vec<u64> = counts.rows.iter().map(|r| r.inside).collect();
        assert_eq!(inside, ISSUE_PROFILE);
        let runs_inside: Vec<u64> = counts.rows.iter().map(|r| r.runs_inside).collect();
        assert_eq!(runs_inside, [3, 0, 2, 3, 1, 1, 2]);

        let AnalysisError::ThresholdNotDetermined(analysis) =
            analyse(&maps, &entropy_params()).unwrap_err()
        else {
            panic!("not the not-determined error");
        };
        assert_eq!(analysis.threshold.more_runs_needed, 11);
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
        let written = write_undetermined_analysis(
            dir.path(),
            &analysis,
            &maps,
            &field,
            &AnalysisSource::default(),
        )
        .unwrap();
        // 7 maps, the counts and report.json; no entropy table or curve.
        assert_eq!(written.paths.len(), 7 + 2);
        assert!(!dir.path().join("entropy.csv").exists());
        assert!(!dir.path().join(EFFECTIVE_ENTROPY_PNG).exists());
        let json: serde_json::Value =
            serde_json::from_slice(&std::fs::read(dir.path().join("report.json")).unwrap())
                .unwrap();
        assert_eq!(json["threshold_determined"], false);
        assert_eq!(json["runs_needed"], 15);
        assert_eq!(json["more_runs_needed"], 11);
        assert!(json["threshold_deg"].is_null() && json["threshold_units"].is_null());
        assert!(json["optimal_team_size"].is_null() && json["entropy_report"].is_null());
        assert_eq!(json["threshold_rule"]["threshold_units"], 7);
        assert!(json["threshold_rule"]["range_high_units"].is_null());
        assert_eq!(json["threshold_rule"]["rates"][1]["verdict"], "uncertain");
        assert!(json["threshold_statement"]
            .as_str()
            .unwrap()
            .starts_with("threshold not determined: 4 runs counted, at least 15 needed"));
        let back: ReportFile = boxpush_files::read_json(&dir.path().join(REPORT_JSON)).unwrap();
        assert_eq!(
            back,
            ReportFile::undetermined(&analysis, &AnalysisSource::default())
        );
    }
}
