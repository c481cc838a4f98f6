//! How stable the measured threshold and the predicted team size are: a bootstrap over
//! episodes (issue 6). The episodes behind the counts are drawn again with replacement,
//! as many as there were, the counts summed from the drawn episodes, and the threshold
//! rule ([`decide_threshold`]) and the entropy argmax applied to each resample.
//!
//! Episodes are the unit of resampling because steps within one run are not independent
//! (the box moves a little per step); when the runs come from several trained seeds, a
//! resample mixes seeds as the original data do. A resample that gives no threshold (too
//! few rotations drawn) is counted, not dropped silently.

use std::collections::BTreeMap;

use rand::Rng;
use rand_chacha::rand_core::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use crate::action_map::{ActionMaps, MagnitudeCount, MagnitudeCounts};
use crate::analysis::decide_threshold;
use crate::entropy::{EntropyError, EntropyTable, EntropyTableParams};
use crate::params::EntropyParams;

/// The bootstrap's outcome.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ThresholdBootstrap {
    /// Resamples drawn.
    pub resamples: u32,
    /// The seed of the resampling.
    pub seed: u64,
    /// Episodes in the data (and in each resample).
    pub episodes: usize,
    /// How often each threshold (whole units) came out.
    pub threshold_units: BTreeMap<u32, u32>,
    /// How often each predicted optimal team size came out.
    pub optimal_team_size: BTreeMap<usize, u32>,
    /// Resamples that gave no threshold.
    pub without_threshold: u32,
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

/// Per episode, applied rotations per magnitude: (inside, outside), index = units - 1.
fn per_episode(maps: &ActionMaps) -> Vec<Vec<(u64, u64)>> {
    let mut episodes: BTreeMap<u32, Vec<(u64, u64)>> = BTreeMap::new();
    for event in maps.counted_events() {
        let rows = episodes.entry(event.episode).or_default();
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
    episodes.into_values().collect()
}

fn counts_of(rows: &[(u64, u64)], unit_deg: f64) -> MagnitudeCounts {
    let largest = rows
        .iter()
        .rposition(|&(inside, outside)| inside + outside > 0)
        .map_or(0, |i| i as u32 + 1);
    MagnitudeCounts {
        rows: rows
            .iter()
            .enumerate()
            .map(|(i, &(inside, outside))| MagnitudeCount {
                magnitude_units: i as u32 + 1,
                degrees: (i as f64 + 1.0) * unit_deg,
                inside,
                outside,
                collided_inside: 0,
                collided_outside: 0,
            })
            .collect(),
        largest_applied_units: largest,
        zero_rotation_events: 0,
        events_counted: rows.iter().map(|&(a, b)| a + b).sum(),
        events_excluded: 0,
        episodes_counted: 0,
        episodes_excluded: 0,
    }
}

/// Draws `resamples` bootstrap resamples of the episodes in `maps` with the generator
/// seeded `seed`, and tallies each one's threshold and predicted optimum (the exact
/// effective entropy's argmax under `entropy`'s team sizes).
pub fn bootstrap_threshold(
    maps: &ActionMaps,
    entropy: &EntropyParams,
    resamples: u32,
    seed: u64,
) -> Result<ThresholdBootstrap, BootstrapError> {
    let episodes = per_episode(maps);
    if episodes.is_empty() {
        return Err(BootstrapError::NoEpisodes);
    }
    let unit = maps.unit_rotation_deg();
    let limit = maps.params().min_count_inside;
    let width = episodes.iter().map(Vec::len).max().unwrap_or(0);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut optimum_of: BTreeMap<u32, usize> = BTreeMap::new();
    let mut result = ThresholdBootstrap {
        resamples,
        seed,
        episodes: episodes.len(),
        threshold_units: BTreeMap::new(),
        optimal_team_size: BTreeMap::new(),
        without_threshold: 0,
    };
    let mut sum = vec![(0u64, 0u64); width];
    for _ in 0..resamples {
        sum.iter_mut().for_each(|s| *s = (0, 0));
        for _ in 0..episodes.len() {
            let drawn = &episodes[rng.random_range(0..episodes.len())];
            for (s, &(inside, outside)) in sum.iter_mut().zip(drawn) {
                s.0 += inside;
                s.1 += outside;
            }
        }
        // A resample with too few rotations for the rule is counted as such.
        let Ok(decision) = decide_threshold(&counts_of(&sum, unit), limit, unit) else {
            result.without_threshold += 1;
            continue;
        };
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

    /// Episodes, each with `inside[m - 1]` applied rotations of m units in the region.
    fn maps(episodes: &[&[u32]]) -> ActionMaps {
        let params = ActionMapParams {
            learning_region: [(
                "approach".to_string(),
                RegionShape::rectangle(7.0, 12.0, 0.0, 10.0),
            )]
            .into(),
            min_count_inside: 3,
            successful_episodes_only: true,
        };
        let mut maps = ActionMaps::new(5.0, &params, 24.0, 10.0).unwrap();
        for (episode, inside) in episodes.iter().enumerate() {
            let episode = episode as u32;
            let mut step = 0;
            for (i, &n) in inside.iter().enumerate() {
                for _ in 0..n {
                    maps.add_rotation(&RotationEvent {
                        episode,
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
            maps.add_state(&BoxState {
                episode,
                done: true,
                success: true,
                ..BoxState::default()
            });
        }
        maps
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
        assert_eq!(b.episodes, 6);
        assert_eq!(b.threshold_units, BTreeMap::from([(3, 200)]));
        assert_eq!(b.without_threshold, 0);
        assert_eq!(b.optimal_team_size.values().sum::<u32>(), 200);
        assert_eq!(b.threshold_share(3), 1.0);
        assert_eq!(b.optimal_team_size.len(), 1, "{:?}", b.optimal_team_size);
    }

    #[test]
    fn a_threshold_carried_by_one_episode_is_unstable_and_the_seed_fixes_the_draws() {
        // Only episode 0 turns 3 and 4 units: resamples without it stop at 2 units (about
        // 32% of them), with it once at 3 (42%), twice or more at 4 (26%).
        let maps = maps(&[&[3, 3, 3, 2], &[3, 3], &[3, 3], &[3, 3]]);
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
    fn no_counted_episode_is_an_error() {
        let maps = maps(&[]);
        assert!(matches!(
            bootstrap_threshold(&maps, &entropy(), 10, 0),
            Err(BootstrapError::NoEpisodes)
        ));
    }
}
