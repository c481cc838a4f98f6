//! How stable the measured threshold and the predicted team size are: a two-level
//! bootstrap over sources (trained seeds) and the runs within them. Each resample draws
//! as many sources as there were, with replacement, and within each drawn source as many
//! of its runs as it had, with replacement; the counts are summed from the drawn runs, and
//! the threshold rule ([`decide_threshold`], its limit scaled by the runs drawn) and the
//! entropy argmax are applied to it.
//!
//! Runs, not steps, are the smallest unit because steps within one run are not
//! independent (the box moves a little per step); seeds are the outer unit because runs
//! of one trained team share its network and are not independent of each other either.
//! With one source (the live analyst, one bag) it is the plain bootstrap over runs. A
//! resample that gives no threshold (too few rotations drawn) is counted, not dropped
//! silently, and so is one that drew fewer runs than the rule's minimum (sources of
//! unequal size; [`crate::analysis::min_runs_for_threshold`]).
//!
//! What it cannot say: a resample only redraws the runs there are, so a magnitude no run
//! showed inside the region is 0 in every resample, and few runs that agree give 100 % on
//! one value. The shares are the spread *given* these runs, not a confidence; the rule's
//! 95 % range on the per-run rates ([`crate::analysis::ThresholdDecision::range_note`])
//! is, and [`ThresholdBootstrap::optimum_statement`] states the shares with it.

use std::collections::BTreeMap;

use rand::Rng;
use rand_chacha::rand_core::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::action_map::{ActionMaps, MagnitudeCount, MagnitudeCounts};
use crate::analysis::{decide_threshold, ThresholdDecision};
use crate::entropy::{EntropyError, EntropyTable, EntropyTableParams};
use crate::params::EntropyParams;

/// The file [`ThresholdBootstrap`] is written to by `boxpush analyze`.
pub const BOOTSTRAP_JSON: &str = "bootstrap.json";

/// The bootstrap's outcome: `bootstrap.json`, which `boxpush analyze` writes and `boxpush
/// predict` reads back (`boxpush_files::read_json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ThresholdBootstrap {
    /// Resamples drawn.
    pub resamples: u32,
    /// The seed of the resampling.
    pub seed: u64,
    /// Sources (trained seeds, bags) in the data, and drawn in each resample.
    pub sources: usize,
    /// Runs in the data (repeats folded); a resample draws as many from each drawn
    /// source as it holds.
    pub runs: usize,
    /// How often each threshold (whole units) came out.
    pub threshold_units: BTreeMap<u32, u32>,
    /// How often each predicted optimal team size came out.
    pub optimal_team_size: BTreeMap<usize, u32>,
    /// Resamples that gave no threshold.
    pub without_threshold: u32,
    /// Resamples that drew fewer runs than the rule's minimum, so named no threshold.
    pub undetermined: u32,
}

impl ThresholdBootstrap {
    /// The share of resamples that gave `units` as the threshold.
    pub fn threshold_share(&self, units: u32) -> f64 {
        f64::from(self.threshold_units.get(&units).copied().unwrap_or(0))
            / f64::from(self.resamples.max(1))
    }

    /// The share of resamples that predicted `team_size`.
    pub fn optimum_share(&self, team_size: usize) -> f64 {
        f64::from(self.optimal_team_size.get(&team_size).copied().unwrap_or(0))
            / f64::from(self.resamples.max(1))
    }

    /// "the bootstrap over seeds and runs puts 52 % of its resamples on 8 (others: 2: 30 %,
    /// ...)", qualified by `decision` (the whole data's): when the 95 % range on the
    /// per-run rates holds more than one threshold it is stated beside the shares, with
    /// what the bootstrap cannot see; when the data name no threshold, no share is stated
    /// at all.
    pub fn optimum_statement(
        &self,
        optimum: usize,
        decision: &ThresholdDecision,
        unit_rotation_deg: f64,
    ) -> String {
        if !decision.determined {
            return format!(
                "no bootstrap share is stated: {}",
                decision.not_determined_message()
            );
        }
        let share = |n: u32| {
            format!(
                "{:.0} %",
                100.0 * f64::from(n) / f64::from(self.resamples.max(1))
            )
        };
        let mut entries: Vec<(usize, u32)> = self
            .optimal_team_size
            .iter()
            .map(|(&k, &n)| (k, n))
            .collect();
        entries.sort_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(&b.0)));
        let others: Vec<String> = entries
            .iter()
            .filter(|(size, _)| *size != optimum)
            .map(|(size, n)| format!("{size}: {}", share(*n)))
            .collect();
        let mut line = format!(
            "the bootstrap over seeds and runs puts {} of its resamples on {optimum}{}",
            share(self.optimal_team_size.get(&optimum).copied().unwrap_or(0)),
            if others.is_empty() {
                String::new()
            } else {
                format!(" (others: {})", others.join(", "))
            }
        );
        if let Some(note) = decision.range_note(unit_rotation_deg) {
            line.push_str(&format!(
                ", but it redraws only these {} runs and cannot move a count no run shows: {note}",
                self.runs
            ));
        }
        line
    }
}

/// Why the bootstrap could not run.
#[derive(Debug, thiserror::Error)]
pub enum BootstrapError {
    /// No episode's events go into the counts.
    #[error("no counted episode to resample")]
    NoEpisodes,
    /// The entropy table for a resampled threshold could not be computed.
    #[error(transparent)]
    Entropy(#[from] EntropyError),
}

/// Per run, applied rotations per magnitude: (inside, outside), index = units - 1.
type RunRows = Vec<(u64, u64)>;

/// Summed over drawn runs, per magnitude: (inside, outside, runs with one inside).
type SumRows = Vec<(u64, u64, u64)>;

/// Per source, in source order, its runs' rows.
fn per_source(maps: &ActionMaps) -> Vec<Vec<RunRows>> {
    let runs = maps.counted_runs();
    let mut episodes: BTreeMap<u32, RunRows> =
        runs.source_of.keys().map(|&e| (e, Vec::new())).collect();
    // `runs` already says which episodes count; `counted_events` would work it out again.
    for event in maps.events() {
        let Some(rows) = episodes.get_mut(&event.episode) else {
            continue;
        };
        if event.collided || event.magnitude_units == 0 {
            continue;
        }
        let i = event.magnitude_units as usize - 1;
        if rows.len() <= i {
            rows.resize(i + 1, (0, 0));
        }
        if event.inside {
            rows[i].0 += 1;
        } else {
            rows[i].1 += 1;
        }
    }
    let mut sources: BTreeMap<u32, Vec<RunRows>> = BTreeMap::new();
    for (episode, rows) in episodes {
        if let Some(&source) = runs.source_of.get(&episode) {
            sources.entry(source).or_default().push(rows);
        }
    }
    sources.into_values().collect()
}

fn counts_of(rows: &SumRows, unit_deg: f64, runs: u64) -> MagnitudeCounts {
    let largest = rows
        .iter()
        .rposition(|&(inside, outside, _)| inside + outside > 0)
        .map_or(0, |i| i as u32 + 1);
    MagnitudeCounts {
        rows: rows
            .iter()
            .enumerate()
            .map(|(i, &(inside, outside, runs_inside))| MagnitudeCount {
                magnitude_units: i as u32 + 1,
                degrees: (i as f64 + 1.0) * unit_deg,
                inside,
                runs_inside,
                outside,
                collided_inside: 0,
                collided_outside: 0,
            })
            .collect(),
        largest_applied_units: largest,
        zero_rotation_events: 0,
        events_counted: rows.iter().map(|&(a, b, _)| a + b).sum(),
        events_excluded: 0,
        episodes_counted: runs,
        episodes_excluded: 0,
        repeats_folded: 0,
        sources: 0,
    }
}

/// Draws `resamples` bootstrap resamples of the sources and runs in `maps` with the
/// generator seeded `seed`, and tallies each one's threshold and predicted optimum (the
/// exact effective entropy's argmax under `entropy`'s team sizes).
pub fn bootstrap_threshold(
    maps: &ActionMaps,
    entropy: &EntropyParams,
    resamples: u32,
    seed: u64,
) -> Result<ThresholdBootstrap, BootstrapError> {
    let sources = per_source(maps);
    if sources.is_empty() {
        return Err(BootstrapError::NoEpisodes);
    }
    let unit = maps.unit_rotation_deg();
    let per_run = maps.params().min_count_per_run;
    let width = sources.iter().flatten().map(Vec::len).max().unwrap_or(0);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut optimum_of: BTreeMap<u32, usize> = BTreeMap::new();
    let mut result = ThresholdBootstrap {
        resamples,
        seed,
        sources: sources.len(),
        runs: sources.iter().map(Vec::len).sum(),
        threshold_units: BTreeMap::new(),
        optimal_team_size: BTreeMap::new(),
        without_threshold: 0,
        undetermined: 0,
    };
    let mut sum: SumRows = vec![(0, 0, 0); width];
    for _ in 0..resamples {
        sum.iter_mut().for_each(|s| *s = (0, 0, 0));
        let mut runs_drawn = 0u64;
        for _ in 0..sources.len() {
            let runs = &sources[rng.random_range(0..sources.len())];
            for _ in 0..runs.len() {
                let drawn = &runs[rng.random_range(0..runs.len())];
                for (s, &(inside, outside)) in sum.iter_mut().zip(drawn) {
                    s.0 += inside;
                    s.1 += outside;
                    s.2 += u64::from(inside > 0);
                }
            }
            runs_drawn += runs.len() as u64;
        }
        // A resample with too few rotations for the rule is counted as such.
        let counts = counts_of(&sum, unit, runs_drawn);
        let Ok(decision) = decide_threshold(&counts, per_run, unit) else {
            result.without_threshold += 1;
            continue;
        };
        if !decision.determined {
            result.undetermined += 1;
            continue;
        }
        let units = decision.threshold_units;
        *result.threshold_units.entry(units).or_default() += 1;
        let optimum = match optimum_of.get(&units) {
            Some(&n) => n,
            None => {
                // The argmax is of the exact entropy; the Monte Carlo part is not needed.
                let mut params =
                    EntropyTableParams::from_config(entropy, unit, decision.threshold_deg);
                params.samples = 1;
                let n = EntropyTable::compute(&params)?
                    .optimal_team_size()
                    .team_size;
                optimum_of.insert(units, n);
                n
            }
        };
        *result.optimal_team_size.entry(optimum).or_default() += 1;
    }
    Ok(result)
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::params::{ActionMapParams, RegionShape};
    use boxpush_msgs::{BoxState, RotationEvent};

    fn params(min_count_per_run: f64, distinct_runs_only: bool) -> ActionMapParams {
        ActionMapParams {
            learning_region: [(
                "approach".to_string(),
                RegionShape::rectangle(7.0, 12.0, 0.0, 10.0),
            )]
            .into(),
            min_count_per_run,
            successful_episodes_only: true,
            distinct_runs_only,
        }
    }

    /// Episodes of one source, each with `inside[m - 1]` applied rotations of m units in
    /// the region; every episode counts (repeats are not folded), and the limit is 0.75 a
    /// run (5 runs needed).
    fn maps(episodes: &[&[u32]]) -> ActionMaps {
        maps_at(0.75, episodes)
    }

    /// [`maps`] under a limit of `min_count_per_run` a run.
    fn maps_at(min_count_per_run: f64, episodes: &[&[u32]]) -> ActionMaps {
        let mut maps = ActionMaps::new(5.0, &params(min_count_per_run, false), 24.0, 10.0).unwrap();
        add(&mut maps, episodes, 9.0);
        maps
    }

    /// Adds `episodes` as a new source, centres at x = `x_m` plus a little per episode.
    fn add(maps: &mut ActionMaps, episodes: &[&[u32]], x_m: f64) {
        let first = maps.begin_source();
        for (episode, inside) in episodes.iter().enumerate() {
            let x_m = x_m + 0.01 * episode as f64;
            let episode = first + episode as u32;
            let mut step = 0;
            for (i, &n) in inside.iter().enumerate() {
                for _ in 0..n {
                    maps.add_rotation(&RotationEvent {
                        episode,
                        step,
                        rotation_deg: 5.0 * (i + 1) as f64,
                        box_x_m: x_m,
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
    }

    fn entropy() -> EntropyParams {
        EntropyParams {
            max_team_size: 12,
            monte_carlo_samples: 2000,
            seed: 0,
            paper_threshold_deg: 15.0,
        }
    }

    #[test]
    fn identical_episodes_give_one_threshold_every_time() {
        // No episode turns 4 units: every resample stops at 3.
        let episode: &[u32] = &[5, 4, 3];
        let maps = maps(&[episode; 6]);
        let b = bootstrap_threshold(&maps, &entropy(), 200, 1).unwrap();
        assert_eq!((b.sources, b.runs), (1, 6));
        assert_eq!(b.threshold_units, BTreeMap::from([(3, 200)]));
        assert_eq!(b.without_threshold, 0);
        assert_eq!(b.optimal_team_size.values().sum::<u32>(), 200);
        assert_eq!(b.threshold_share(3), 1.0);
        assert_eq!(b.optimal_team_size.len(), 1, "{:?}", b.optimal_team_size);

        // 100 % of the resamples on one value, from 6 runs: the statement says what the
        // rates' intervals allow beside it. 6 of 6 runs is at least 0.61 a run, below the
        // limit of 0.75, so no magnitude is surely within.
        let decision = decide_threshold(&maps.counts(), 0.75, 5.0).unwrap();
        assert!(decision.determined);
        assert_eq!(
            (decision.range_low_units, decision.range_high_units),
            (0, Some(3))
        );
        let optimum = *b.optimal_team_size.keys().next().unwrap();
        let line = b.optimum_statement(optimum, &decision, 5.0);
        assert!(line.contains("puts 100 % of its resamples on"), "{line}");
        assert!(
            line.ends_with(
                "but it redraws only these 6 runs and cannot move a count no run shows: the 95 \
                 % intervals on the per-run rates allow a threshold from 0 to 3 units (0 to 15 \
                 deg)"
            ),
            "{line}"
        );
    }

    #[test]
    fn four_runs_name_no_threshold_in_any_resample() {
        // The case: 4 runs at 0.25 a run (15 needed). Every resample draws 4 runs,
        // so none names a threshold, and no share is stated.
        let maps = maps_at(
            0.25,
            &[
                &[1, 0, 1, 2, 0, 0, 1],
                &[1, 0, 0, 1, 1],
                &[1, 0, 1, 0, 0, 1, 1],
                &[0, 0, 0, 1],
            ],
        );
        let b = bootstrap_threshold(&maps, &entropy(), 100, 5).unwrap();
        assert_eq!((b.undetermined, b.without_threshold), (100, 0));
        assert!(b.threshold_units.is_empty() && b.optimal_team_size.is_empty());
        let decision = decide_threshold(&maps.counts(), 0.25, 5.0).unwrap();
        let line = b.optimum_statement(1, &decision, 5.0);
        assert!(
            line.starts_with(
                "no bootstrap share is stated: threshold not determined: 4 runs counted, at \
                 least 15 needed (11 more runs"
            ),
            "{line}"
        );
        assert!(!line.contains('%'), "{line}");
    }

    #[test]
    fn a_threshold_carried_by_one_episode_is_unstable_and_the_seed_fixes_the_draws() {
        // Only episode 0 turns 3 and 4 units: with a limit of 1 a run (4 runs needed, 4
        // rotations), resamples without it stop at 2 units (about 32% of them), with it
        // once at 3 (42%), twice or more at 4 (26%).
        let maps = maps_at(1.0, &[&[4, 4, 4, 3], &[4, 4], &[4, 4], &[4, 4]]);
        let b = bootstrap_threshold(&maps, &entropy(), 400, 7).unwrap();
        assert!(b.threshold_share(2) > 0.2, "{:?}", b.threshold_units);
        assert!(b.threshold_share(3) > 0.2, "{:?}", b.threshold_units);
        assert!(b.threshold_share(4) > 0.1, "{:?}", b.threshold_units);
        assert_eq!(
            b.threshold_units.values().sum::<u32>() + b.without_threshold,
            400
        );
        assert_eq!(b, bootstrap_threshold(&maps, &entropy(), 400, 7).unwrap());
        assert_ne!(
            b.threshold_units,
            bootstrap_threshold(&maps, &entropy(), 400, 8)
                .unwrap()
                .threshold_units
        );
    }

    #[test]
    fn seeds_are_drawn_whole_and_repeats_are_one_run() {
        // Seed A's three runs each turn 4 units twice in the region, seed B's never: with
        // a limit of 0.65 x 6 runs = 3.9 (6 runs needed), the data give 4 units; a
        // resample with only B drawn (a quarter of them) gives 3. Drawing runs across
        // seeds would almost never leave every A run out.
        let mut maps = ActionMaps::new(5.0, &params(0.65, true), 24.0, 10.0).unwrap();
        let (turns_4, turns_3): (&[u32], &[u32]) = (&[2, 2, 2, 2], &[2, 2, 2]);
        add(&mut maps, &[turns_4; 3], 9.0);
        add(&mut maps, &[turns_3; 3], 10.0);
        let b = bootstrap_threshold(&maps, &entropy(), 400, 3).unwrap();
        assert_eq!((b.sources, b.runs), (2, 6));
        assert_eq!(b.without_threshold, 0);
        assert!(
            (0.15..0.35).contains(&b.threshold_share(3)),
            "{:?}",
            b.threshold_units
        );
        assert!(b.threshold_share(4) > 0.6, "{:?}", b.threshold_units);

        // Ten copies of one run are one run.
        let mut maps = ActionMaps::new(5.0, &params(0.5, true), 24.0, 10.0).unwrap();
        let first = maps.begin_source();
        for episode in first..first + 10 {
            for (step, deg) in [(0, 5.0), (1, 5.0), (2, 10.0)] {
                maps.add_rotation(&RotationEvent {
                    episode,
                    step,
                    rotation_deg: deg,
                    box_x_m: 9.0,
                    box_y_m: 2.0,
                    ..RotationEvent::default()
                })
                .unwrap();
            }
            maps.add_state(&BoxState {
                episode,
                done: true,
                success: true,
                ..BoxState::default()
            });
        }
        let b = bootstrap_threshold(&maps, &entropy(), 50, 3).unwrap();
        assert_eq!((b.sources, b.runs), (1, 1));
        // One run is too few at 0.5 a run (8 needed): no resample names a threshold.
        assert_eq!((b.undetermined, b.without_threshold), (50, 0));
        assert!(b.threshold_units.is_empty());
    }

    #[test]
    fn no_counted_episode_is_an_error() {
        let maps = maps(&[]);
        assert!(matches!(
            bootstrap_threshold(&maps, &entropy(), 10, 0),
            Err(BootstrapError::NoEpisodes)
        ));
    }
}
