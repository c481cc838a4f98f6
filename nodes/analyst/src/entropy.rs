//! Team-rotation distributions under the uniform-region model, and the total
//! and effective entropies computed from them (paper Sec. 3.2 and 4.2, Eq. 3).
//!
//! The model: every agent is, independently and with equal probability, in
//! one of the regions around the box, and each region adds a fixed whole
//! number of rotation units to the box. A team's rotation in a step is the
//! sum over its agents. Everything here works in whole units (an `i64`
//! index k) and only turns units into degrees at the edges, so deciding
//! whether a rotation is inside the threshold is an integer comparison and
//! cannot flip on a rounding error such as `3 * 0.1 > 0.3`.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::params::EntropyParams;

/// Rotation units per push region in the paper's box-pushing task, in region
/// order R1..R6: R1 and R3 turn the box by +1 unit, R2 and R4 by -1 unit, R5
/// and R6 push along the box's long axis and do not turn it. Under uniform
/// regions this gives P(+1) = P(-1) = P(0) = 1/3.
pub const PAPER_REGION_ROTATION_UNITS: [i32; 6] = [1, -1, 1, -1, 0, 0];

/// Largest team size the calculator accepts. An `EntropyTable` keeps every
/// row's distribution, so its memory grows with the square of this number.
pub const MAX_TEAM_SIZE: usize = 1000;

/// Largest team-rotation range, in units, that a distribution may span on
/// either side of 0 (team size times the largest per-region |units|). With
/// `MAX_TEAM_SIZE` this keeps a full table under about 80 MB.
pub const MAX_ROTATION_RANGE_UNITS: u64 = 10_000;

/// Relative tolerance for "the threshold is a whole number of units".
/// Loose enough for thresholds typed in decimal (10 / 2.5), tight enough to
/// reject a threshold that really falls between two rotations.
const MULTIPLE_RELATIVE_TOLERANCE: f64 = 1e-9;

/// Why an entropy calculation was refused. Every variant is an input the
/// caller can fix; the calculator never panics on bad input.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum EntropyError {
    /// The unit rotation was zero, negative, NaN or infinite.
    #[error("unit rotation must be a finite number of degrees greater than 0, got {unit_deg} deg")]
    InvalidUnit {
        /// The rejected unit rotation, degrees.
        unit_deg: f64,
    },
    /// The threshold was negative, NaN or infinite.
    #[error("threshold must be a finite number of degrees, at least 0, got {threshold_deg} deg")]
    InvalidThreshold {
        /// The rejected threshold, degrees.
        threshold_deg: f64,
    },
    /// The threshold falls between two possible team rotations.
    #[error("threshold {threshold_deg} deg is not a multiple of the unit rotation {unit_deg} deg")]
    ThresholdNotMultiple {
        /// The rejected threshold, degrees.
        threshold_deg: f64,
        /// The unit rotation it was checked against, degrees.
        unit_deg: f64,
    },
    /// A team size of 0 was asked for.
    #[error("team size must be at least 1, got {team_size}")]
    TeamSizeTooSmall {
        /// The rejected team size.
        team_size: usize,
    },
    /// A team size above `MAX_TEAM_SIZE` was asked for.
    #[error("team size must be at most {limit}, got {team_size}")]
    TeamSizeTooLarge {
        /// The rejected team size.
        team_size: usize,
        /// The largest accepted team size.
        limit: usize,
    },
    /// The team's rotation range would exceed `MAX_ROTATION_RANGE_UNITS`.
    #[error(
        "team rotation range of +/-{range_units} units (team size {team_size} x largest \
         per-region rotation {max_abs_units} units) exceeds the limit of {limit} units"
    )]
    RangeTooLarge {
        /// The team size asked for.
        team_size: usize,
        /// The largest |units| among the regions.
        max_abs_units: u64,
        /// team_size x max_abs_units.
        range_units: u64,
        /// The largest accepted range.
        limit: u64,
    },
    /// A Monte Carlo estimate was asked for with no samples.
    #[error("Monte Carlo needs at least 1 sample, got {samples}")]
    NoSamples {
        /// The rejected sample count.
        samples: u64,
    },
    /// The per-region rotation list was empty.
    #[error(
        "the per-region rotation list is empty; an agent needs at least one region to push from"
    )]
    NoRegions,
}

/// A validated pair of unit rotation and team action threshold.
///
/// A team rotation of k units is *effective* when |k x unit| <= threshold,
/// i.e. when |k| <= `threshold_units()`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RotationThreshold {
    unit_deg: f64,
    threshold_deg: f64,
    threshold_units: u64,
}

impl RotationThreshold {
    /// Checks that `unit_deg` is finite and > 0 and that `threshold_deg` is
    /// finite, >= 0 and a whole number of units (within a relative 1e-9).
    pub fn new(unit_deg: f64, threshold_deg: f64) -> Result<Self, EntropyError> {
        if !(unit_deg.is_finite() && unit_deg > 0.0) {
            return Err(EntropyError::InvalidUnit { unit_deg });
        }
        if !(threshold_deg.is_finite() && threshold_deg >= 0.0) {
            return Err(EntropyError::InvalidThreshold { threshold_deg });
        }
        let ratio = threshold_deg / unit_deg;
        // A tiny unit with a huge threshold can overflow the ratio; no team
        // the calculator accepts could reach such a threshold anyway, but
        // saying so is clearer than guessing.
        if !ratio.is_finite() {
            return Err(EntropyError::ThresholdNotMultiple {
                threshold_deg,
                unit_deg,
            });
        }
        let nearest = ratio.round();
        if (ratio - nearest).abs() > MULTIPLE_RELATIVE_TOLERANCE * nearest.max(1.0) {
            return Err(EntropyError::ThresholdNotMultiple {
                threshold_deg,
                unit_deg,
            });
        }
        Ok(Self {
            unit_deg,
            threshold_deg,
            // `as` saturates, and a saturated threshold still means "every
            // rotation any accepted team can make is effective".
            threshold_units: nearest as u64,
        })
    }

    /// One agent's unit rotation, degrees.
    pub fn unit_deg(&self) -> f64 {
        self.unit_deg
    }

    /// The team action threshold, degrees.
    pub fn threshold_deg(&self) -> f64 {
        self.threshold_deg
    }

    /// The threshold as a whole number of units.
    pub fn threshold_units(&self) -> u64 {
        self.threshold_units
    }

    /// Whether a team rotation of `units` is within the threshold.
    pub fn is_effective(&self, units: i64) -> bool {
        units.unsigned_abs() <= self.threshold_units
    }
}

/// The contribution of one outcome to an entropy, -p log2 p, with the usual
/// convention that an impossible outcome contributes nothing.
fn neg_p_log2_p(p: f64) -> f64 {
    if p > 0.0 {
        -p * p.log2()
    } else {
        0.0
    }
}

/// Checks a region list and a team size together and returns the half-width
/// of the team's rotation range in units.
fn check_team(region_units: &[i32], team_size: usize) -> Result<u64, EntropyError> {
    let max_abs_units = region_units
        .iter()
        .map(|u| u64::from(u.unsigned_abs()))
        .max()
        .ok_or(EntropyError::NoRegions)?;
    if team_size < 1 {
        return Err(EntropyError::TeamSizeTooSmall { team_size });
    }
    if team_size > MAX_TEAM_SIZE {
        return Err(EntropyError::TeamSizeTooLarge {
            team_size,
            limit: MAX_TEAM_SIZE,
        });
    }
    // team_size <= 1000 and |units| < 2^31, so this cannot overflow.
    let range_units = team_size as u64 * max_abs_units;
    if range_units > MAX_ROTATION_RANGE_UNITS {
        return Err(EntropyError::RangeTooLarge {
            team_size,
            max_abs_units,
            range_units,
            limit: MAX_ROTATION_RANGE_UNITS,
        });
    }
    Ok(range_units)
}

/// Index of rotation `units` in a vector spanning `-range..=range`.
/// Callers only pass units inside the range.
fn index_of(units: i64, range_units: u64) -> usize {
    (units + range_units as i64) as usize
}

/// Probability of each team rotation k (in units) for one team size, over
/// the symmetric support k in [-n x max|u|, n x max|u|]. Rotations the
/// regions cannot produce are kept with probability 0 so that every team
/// size of one model shares the same indexing.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TeamRotationDistribution {
    team_size: usize,
    range_units: u64,
    probabilities: Vec<f64>,
}

impl TeamRotationDistribution {
    /// One agent's rotation distribution: each region is equally likely, so
    /// a rotation's probability is the share of regions that produce it.
    pub fn agent(region_units: &[i32]) -> Result<Self, EntropyError> {
        let range_units = check_team(region_units, 1)?;
        let mut probabilities = vec![0.0; 2 * range_units as usize + 1];
        let share = 1.0 / region_units.len() as f64;
        for &u in region_units {
            probabilities[index_of(i64::from(u), range_units)] += share;
        }
        Ok(Self {
            team_size: 1,
            range_units,
            probabilities,
        })
    }

    /// The exact distribution for `team_size` independent agents: the
    /// n-fold convolution of the agent distribution with itself.
    pub fn exact(region_units: &[i32], team_size: usize) -> Result<Self, EntropyError> {
        check_team(region_units, team_size)?;
        let agent = Self::agent(region_units)?;
        let mut team = agent.clone();
        for _ in 1..team_size {
            team = team.add_agent(&agent);
        }
        Ok(team)
    }

    /// The distribution of this team plus one more agent drawn from
    /// `agent`. Building a table row by row this way costs one convolution
    /// per size instead of n.
    fn add_agent(&self, agent: &Self) -> Self {
        let range_units = self.range_units + agent.range_units;
        let mut probabilities = vec![0.0; 2 * range_units as usize + 1];
        for (i, &p) in self.probabilities.iter().enumerate() {
            if p == 0.0 {
                continue;
            }
            for (j, &q) in agent.probabilities.iter().enumerate() {
                // Offsets add because both supports start at -range.
                probabilities[i + j] += p * q;
            }
        }
        Self {
            team_size: self.team_size + 1,
            range_units,
            probabilities,
        }
    }

    /// Team size n.
    pub fn team_size(&self) -> usize {
        self.team_size
    }

    /// Half-width of the support in units: k runs over `-range..=range`.
    pub fn range_units(&self) -> u64 {
        self.range_units
    }

    /// Probabilities in order of k from `-range_units()` to `range_units()`.
    pub fn probabilities(&self) -> &[f64] {
        &self.probabilities
    }

    /// Probability of a team rotation of `units`; 0 outside the support.
    pub fn probability(&self, units: i64) -> f64 {
        if units.unsigned_abs() > self.range_units {
            return 0.0;
        }
        self.probabilities
            .get(index_of(units, self.range_units))
            .copied()
            .unwrap_or(0.0)
    }

    /// Pairs (k in units, probability), k ascending.
    pub fn iter(&self) -> impl Iterator<Item = (i64, f64)> + '_ {
        let first = -(self.range_units as i64);
        self.probabilities
            .iter()
            .enumerate()
            .map(move |(i, &p)| (first + i as i64, p))
    }

    /// Total entropy H(n) = -sum over all k of p log2 p, bits (paper Eq. 1).
    pub fn total_entropy_bits(&self) -> f64 {
        self.probabilities.iter().map(|&p| neg_p_log2_p(p)).sum()
    }

    /// Effective entropy EE(n) = -sum over effective k of p log2 p, bits
    /// (paper Eq. 3). The probabilities are deliberately not renormalised:
    /// the mass beyond the threshold is what makes EE fall for big teams.
    pub fn effective_entropy_bits(&self, threshold: &RotationThreshold) -> f64 {
        self.iter()
            .filter(|&(k, _)| threshold.is_effective(k))
            .map(|(_, p)| neg_p_log2_p(p))
            .sum()
    }
}

/// A plug-in entropy estimate and its delta-method standard error, bits.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct EntropyEstimate {
    /// The estimate, bits.
    pub bits: f64,
    /// Its standard error, bits.
    pub standard_error_bits: f64,
}

/// Counts of each team rotation in a seeded Monte Carlo run of the
/// uniform-region model, the way the paper estimated its distributions.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MonteCarloRotationCounts {
    team_size: usize,
    range_units: u64,
    samples: u64,
    counts: Vec<u64>,
}

impl MonteCarloRotationCounts {
    /// Draws `samples` teams of `team_size` agents, each agent in a region
    /// chosen uniformly at random, and counts each team rotation.
    ///
    /// The generator is ChaCha8 keyed by `root_seed` on stream `team_size`,
    /// so every team size has its own reproducible sequence: rerunning one
    /// size alone gives the same counts as it had inside a full table, and
    /// no two (root seed, size) pairs share a stream, as `seed + size`
    /// would (root 1 / size 2 against root 2 / size 1).
    pub fn sample(
        region_units: &[i32],
        team_size: usize,
        samples: u64,
        root_seed: u64,
    ) -> Result<Self, EntropyError> {
        let range_units = check_team(region_units, team_size)?;
        if samples < 1 {
            return Err(EntropyError::NoSamples { samples });
        }
        let mut rng = team_rng(root_seed, team_size);
        let mut counts = vec![0u64; 2 * range_units as usize + 1];
        for _ in 0..samples {
            let mut units = 0i64;
            for _ in 0..team_size {
                let region = rng.random_range(0..region_units.len());
                units += region_units.get(region).copied().map_or(0, i64::from);
            }
            if let Some(count) = counts.get_mut(index_of(units, range_units)) {
                *count += 1;
            }
        }
        Ok(Self {
            team_size,
            range_units,
            samples,
            counts,
        })
    }

    /// Team size n.
    pub fn team_size(&self) -> usize {
        self.team_size
    }

    /// Half-width of the support in units, as in `TeamRotationDistribution`.
    pub fn range_units(&self) -> u64 {
        self.range_units
    }

    /// Number of teams drawn.
    pub fn samples(&self) -> u64 {
        self.samples
    }

    /// Counts in order of k from `-range_units()` to `range_units()`.
    pub fn counts(&self) -> &[u64] {
        &self.counts
    }

    /// The empirical distribution, counts / samples.
    pub fn to_distribution(&self) -> TeamRotationDistribution {
        let n = self.samples as f64;
        TeamRotationDistribution {
            team_size: self.team_size,
            range_units: self.range_units,
            probabilities: self.counts.iter().map(|&c| c as f64 / n).collect(),
        }
    }

    /// Plug-in effective entropy from the empirical frequencies, with its
    /// standard error by the delta method: with g_k = -(log2 p_k + 1/ln 2)
    /// for effective k (0 otherwise), Var = (sum g^2 p - (sum g p)^2) / N.
    ///
    /// The first-order error vanishes where the effective part is uniform
    /// and complete (one agent, wide threshold), so the standard error is
    /// then ~0 although the estimate still has a small second-order bias.
    pub fn effective_entropy_bits(&self, threshold: &RotationThreshold) -> EntropyEstimate {
        let empirical = self.to_distribution();
        let bits = empirical.effective_entropy_bits(threshold);
        let mut mean_g = 0.0;
        let mut mean_g2 = 0.0;
        for (k, p) in empirical.iter() {
            if p > 0.0 && threshold.is_effective(k) {
                let g = -(p.log2() + std::f64::consts::LOG2_E);
                mean_g += g * p;
                mean_g2 += g * g * p;
            }
        }
        // Rounding can push a true zero variance a hair below 0.
        let variance = ((mean_g2 - mean_g * mean_g) / self.samples as f64).max(0.0);
        EntropyEstimate {
            bits,
            standard_error_bits: variance.sqrt(),
        }
    }
}

/// The generator for one team size of one root seed (see
/// `MonteCarloRotationCounts::sample`).
fn team_rng(root_seed: u64, team_size: usize) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(root_seed);
    rng.set_stream(team_size as u64);
    rng
}

/// Everything an entropy table depends on. Defaults are the paper's strong
/// agents (unit 5 deg, threshold 15 deg, team sizes 1..=10).
///
/// This is not the config section (that is [`EntropyParams`], which holds
/// no unit rotation or threshold): the unit comes from the world's push
/// parameters and the threshold from the paper or from measured action
/// maps, so `from_config` brings the three together.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EntropyTableParams {
    /// One agent's unit rotation, degrees (paper: 5 strong, 2.5 weak).
    pub unit_deg: f64,
    /// Team action threshold, degrees; a whole number of units (paper: 15
    /// strong, 10 weak).
    pub threshold_deg: f64,
    /// Largest team size in the table; rows are 1..=max_team.
    pub max_team: usize,
    /// Monte Carlo team draws per team size.
    pub samples: u64,
    /// Root seed of the Monte Carlo generators.
    pub root_seed: u64,
    /// Rotation units added by each push region, in region order
    /// (default `PAPER_REGION_ROTATION_UNITS`).
    pub region_units: Vec<i32>,
}

impl Default for EntropyTableParams {
    fn default() -> Self {
        Self {
            unit_deg: 5.0,
            threshold_deg: 15.0,
            max_team: 10,
            samples: 100_000,
            root_seed: 0,
            region_units: PAPER_REGION_ROTATION_UNITS.to_vec(),
        }
    }
}

impl EntropyTableParams {
    /// Combines the analyst's config section with the world's unit
    /// rotation and a threshold (the config's `paper_threshold_deg`, or one
    /// measured from rotation maps). The per-region units are the paper's.
    /// Nothing is checked here; `EntropyTable::compute` checks everything.
    pub fn from_config(config: &EntropyParams, unit_deg: f64, threshold_deg: f64) -> Self {
        Self {
            unit_deg,
            threshold_deg,
            // u32 always fits in usize on the 32- and 64-bit targets Rust
            // supports for this workspace; a huge value is then refused by
            // the MAX_TEAM_SIZE check rather than truncated.
            max_team: usize::try_from(config.max_team_size).unwrap_or(usize::MAX),
            samples: config.monte_carlo_samples,
            root_seed: config.seed,
            region_units: PAPER_REGION_ROTATION_UNITS.to_vec(),
        }
    }

    /// The paper's weak-agent verification case (Sec. 4.3): unit 2.5 deg,
    /// threshold 10 deg, team sizes 1..=20.
    pub fn paper_weak() -> Self {
        Self {
            unit_deg: 2.5,
            threshold_deg: 10.0,
            max_team: 20,
            ..Self::default()
        }
    }

    /// Checks every field and returns the validated threshold.
    pub fn validate(&self) -> Result<RotationThreshold, EntropyError> {
        let threshold = RotationThreshold::new(self.unit_deg, self.threshold_deg)?;
        check_team(&self.region_units, self.max_team)?;
        if self.samples < 1 {
            return Err(EntropyError::NoSamples {
                samples: self.samples,
            });
        }
        Ok(threshold)
    }
}

/// One team size's entropies, exact and Monte Carlo.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EntropyRow {
    /// Team size n.
    pub team_size: usize,
    /// Exact total entropy H(n), bits.
    pub total_entropy_bits: f64,
    /// Exact effective entropy EE(n), bits.
    pub effective_entropy_bits: f64,
    /// Monte Carlo plug-in estimate of EE(n), bits.
    pub mc_effective_entropy_bits: f64,
    /// Delta-method standard error of the Monte Carlo estimate, bits.
    pub mc_standard_error_bits: f64,
    /// The exact team-rotation distribution behind the row.
    pub distribution: TeamRotationDistribution,
}

/// The best team size and how clearly it wins.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct OptimalTeamSize {
    /// The team size with the largest exact effective entropy.
    pub team_size: usize,
    /// Its exact effective entropy, bits.
    pub effective_entropy_bits: f64,
    /// The second-best team size; `None` when the table has one row.
    pub runner_up: Option<RunnerUp>,
}

/// The second-best team size in an `EntropyTable`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunnerUp {
    /// The team size.
    pub team_size: usize,
    /// Its exact effective entropy, bits.
    pub effective_entropy_bits: f64,
    /// Best EE minus this EE, bits (>= 0).
    pub gap_bits: f64,
}

/// Entropies for team sizes 1..=max_team under one threshold.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EntropyTable {
    params: EntropyTableParams,
    threshold: RotationThreshold,
    rows: Vec<EntropyRow>,
}

impl EntropyTable {
    /// Validates `params` and computes every row: exact distributions by
    /// convolution, plus a Monte Carlo estimate per size.
    pub fn compute(params: &EntropyTableParams) -> Result<Self, EntropyError> {
        let threshold = params.validate()?;
        let agent = TeamRotationDistribution::agent(&params.region_units)?;
        let mut rows = Vec::with_capacity(params.max_team);
        let mut exact = agent.clone();
        for team_size in 1..=params.max_team {
            if team_size > 1 {
                exact = exact.add_agent(&agent);
            }
            let mc = MonteCarloRotationCounts::sample(
                &params.region_units,
                team_size,
                params.samples,
                params.root_seed,
            )?
            .effective_entropy_bits(&threshold);
            rows.push(EntropyRow {
                team_size,
                total_entropy_bits: exact.total_entropy_bits(),
                effective_entropy_bits: exact.effective_entropy_bits(&threshold),
                mc_effective_entropy_bits: mc.bits,
                mc_standard_error_bits: mc.standard_error_bits,
                distribution: exact.clone(),
            });
        }
        Ok(Self {
            params: params.clone(),
            threshold,
            rows,
        })
    }

    /// The parameters the table was computed from.
    pub fn params(&self) -> &EntropyTableParams {
        &self.params
    }

    /// The validated unit rotation and threshold.
    pub fn threshold(&self) -> &RotationThreshold {
        &self.threshold
    }

    /// Rows for team sizes 1..=max_team, in order; never empty.
    pub fn rows(&self) -> &[EntropyRow] {
        &self.rows
    }

    /// The row for `team_size`, if the table has it.
    pub fn row(&self, team_size: usize) -> Option<&EntropyRow> {
        team_size.checked_sub(1).and_then(|i| self.rows.get(i))
    }

    /// The argmax of the exact effective entropy, and the runner-up.
    ///
    /// Ties go to the smaller team (the cheaper one to train and run); a tie
    /// means exactly equal f64 values, so near-ties are decided by the last
    /// bits, and `RunnerUp::gap_bits` is there to show how close it was.
    pub fn optimal_team_size(&self) -> OptimalTeamSize {
        // Ranking by (EE descending, size ascending) gives both the winner
        // and the runner-up under the same tie rule.
        let mut ranked: Vec<&EntropyRow> = self.rows.iter().collect();
        ranked.sort_by(|a, b| {
            b.effective_entropy_bits
                .total_cmp(&a.effective_entropy_bits)
                .then(a.team_size.cmp(&b.team_size))
        });
        // `compute` refuses max_team = 0, so there is always a first row;
        // the fallback only keeps this function total.
        let (team_size, best_bits) = ranked
            .first()
            .map_or((0, 0.0), |r| (r.team_size, r.effective_entropy_bits));
        OptimalTeamSize {
            team_size,
            effective_entropy_bits: best_bits,
            runner_up: ranked.get(1).map(|r| RunnerUp {
                team_size: r.team_size,
                effective_entropy_bits: r.effective_entropy_bits,
                gap_bits: best_bits - r.effective_entropy_bits,
            }),
        }
    }
}

#[cfg(test)]
// In a test a panic is the failure report, so unwrapping is the point.
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    const UNITS: &[i32] = &PAPER_REGION_ROTATION_UNITS;

    fn params(
        unit_deg: f64,
        threshold_deg: f64,
        max_team: usize,
        samples: u64,
    ) -> EntropyTableParams {
        EntropyTableParams {
            unit_deg,
            threshold_deg,
            max_team,
            samples,
            ..EntropyTableParams::default()
        }
    }

    fn assert_close(actual: &[f64], expected: &[f64], tol: f64) {
        assert_eq!(actual.len(), expected.len(), "{actual:?} vs {expected:?}");
        for (a, e) in actual.iter().zip(expected) {
            assert!((a - e).abs() <= tol, "{actual:?} vs {expected:?}");
        }
    }

    #[test]
    fn one_agent_is_a_third_each() {
        let d = TeamRotationDistribution::agent(UNITS).unwrap();
        assert_eq!(d.range_units(), 1);
        assert_close(d.probabilities(), &[1.0 / 3.0; 3], 1e-15);
        let exact1 = TeamRotationDistribution::exact(UNITS, 1).unwrap();
        assert_eq!(exact1, d);
    }

    #[test]
    fn two_agents_are_1_2_3_2_1_over_9() {
        let d = TeamRotationDistribution::exact(UNITS, 2).unwrap();
        let expected: Vec<f64> = [1.0, 2.0, 3.0, 2.0, 1.0].iter().map(|c| c / 9.0).collect();
        assert_close(d.probabilities(), &expected, 1e-15);
        assert_eq!(d.probability(-2), d.probabilities()[0]);
        assert_eq!(d.probability(3), 0.0);
        let ks: Vec<i64> = d.iter().map(|(k, _)| k).collect();
        assert_eq!(ks, vec![-2, -1, 0, 1, 2]);
    }

    #[test]
    fn distributions_sum_to_one() {
        let table = EntropyTable::compute(&params(5.0, 15.0, 40, 1)).unwrap();
        for row in table.rows() {
            let sum: f64 = row.distribution.probabilities().iter().sum();
            assert!(
                (sum - 1.0).abs() < 1e-12,
                "n={} sums to {sum}",
                row.team_size
            );
            assert_eq!(row.distribution.team_size(), row.team_size);
            assert_eq!(row.distribution.range_units(), row.team_size as u64);
        }
        let big = TeamRotationDistribution::exact(UNITS, MAX_TEAM_SIZE).unwrap();
        let sum: f64 = big.probabilities().iter().sum();
        assert!((sum - 1.0).abs() < 1e-12, "n=1000 sums to {sum}");
    }

    #[test]
    fn other_region_layouts_are_derived_from_the_slice() {
        // Two regions turning +2 and one idle: P(+2) = 2/3, P(0) = 1/3.
        let d = TeamRotationDistribution::agent(&[2, 0, 2]).unwrap();
        assert_close(
            d.probabilities(),
            &[0.0, 0.0, 1.0 / 3.0, 0.0, 2.0 / 3.0],
            1e-15,
        );
        let d2 = TeamRotationDistribution::exact(&[2, 0, 2], 2).unwrap();
        assert!((d2.probability(4) - 4.0 / 9.0).abs() < 1e-15);
        assert!((d2.probability(2) - 4.0 / 9.0).abs() < 1e-15);
        assert!((d2.probability(0) - 1.0 / 9.0).abs() < 1e-15);
    }

    #[test]
    fn strong_agents_peak_at_five() {
        let table = EntropyTable::compute(&params(5.0, 15.0, 10, 1)).unwrap();
        let best = table.optimal_team_size();
        assert_eq!(best.team_size, 5);
        let runner_up = best.runner_up.unwrap();
        assert_eq!(runner_up.team_size, 6);
        assert!(runner_up.gap_bits > 0.0);
        let ee5 = table.row(5).unwrap().effective_entropy_bits;
        assert!(
            (ee5 - 2.615_024_953_160_295_6).abs() < 1e-12,
            "EE(5) = {ee5}"
        );
    }

    #[test]
    fn weak_agents_peak_at_eight_with_nine_close() {
        let table = EntropyTable::compute(&params(2.5, 10.0, 20, 1)).unwrap();
        let best = table.optimal_team_size();
        assert_eq!(best.team_size, 8);
        let ee8 = table.row(8).unwrap().effective_entropy_bits;
        let ee9 = table.row(9).unwrap().effective_entropy_bits;
        assert!(
            ee8 - ee9 > 0.0 && ee8 - ee9 < 0.002,
            "EE(8)-EE(9) = {}",
            ee8 - ee9
        );
        let runner_up = best.runner_up.unwrap();
        assert_eq!(runner_up.team_size, 9);
        assert!((runner_up.gap_bits - (ee8 - ee9)).abs() < 1e-15);
    }

    #[test]
    fn effective_equals_total_while_every_rotation_is_effective() {
        for (unit, threshold) in [(5.0, 15.0), (2.5, 10.0), (1.0, 7.0)] {
            let table = EntropyTable::compute(&params(unit, threshold, 12, 1)).unwrap();
            for row in table.rows() {
                let n = row.team_size as f64;
                if n * unit <= threshold {
                    assert_eq!(row.effective_entropy_bits, row.total_entropy_bits);
                } else {
                    assert!(row.effective_entropy_bits < row.total_entropy_bits);
                }
            }
        }
    }

    #[test]
    fn single_agent_peaks_trivially_without_runner_up() {
        let table = EntropyTable::compute(&params(5.0, 0.0, 1, 1)).unwrap();
        let best = table.optimal_team_size();
        assert_eq!(best.team_size, 1);
        assert!(best.runner_up.is_none());
        // Only k = 0 is effective: EE = -1/3 log2 1/3.
        let expected = (3.0f64).log2() / 3.0;
        assert!((best.effective_entropy_bits - expected).abs() < 1e-15);
    }

    #[test]
    fn ties_go_to_the_smaller_team() {
        // Threshold 0 with regions that never turn: every team always makes
        // rotation 0, so EE is 0 for every size.
        let p = EntropyTableParams {
            region_units: vec![0, 0],
            threshold_deg: 0.0,
            max_team: 4,
            samples: 1,
            ..EntropyTableParams::default()
        };
        let best = EntropyTable::compute(&p).unwrap().optimal_team_size();
        assert_eq!(best.team_size, 1);
        let runner_up = best.runner_up.unwrap();
        assert_eq!(runner_up.team_size, 2);
        assert_eq!(runner_up.gap_bits, 0.0);
    }

    #[test]
    fn monte_carlo_agrees_with_exact_within_four_standard_errors() {
        // n = 1 is left out: its effective part is uniform, where the delta
        // method's standard error is 0 and any sampling noise would "fail".
        for (unit, threshold, sizes) in [(5.0, 15.0, [2, 5, 8]), (2.5, 10.0, [3, 8, 12])] {
            let threshold = RotationThreshold::new(unit, threshold).unwrap();
            for n in sizes {
                let exact = TeamRotationDistribution::exact(UNITS, n)
                    .unwrap()
                    .effective_entropy_bits(&threshold);
                let mc = MonteCarloRotationCounts::sample(UNITS, n, 50_000, 7)
                    .unwrap()
                    .effective_entropy_bits(&threshold);
                assert!(mc.standard_error_bits > 0.0);
                assert!(
                    mc.standard_error_bits < 0.02,
                    "SE {}",
                    mc.standard_error_bits
                );
                assert!(
                    (mc.bits - exact).abs() <= 4.0 * mc.standard_error_bits,
                    "n={n}: MC {} +/- {} vs exact {exact}",
                    mc.bits,
                    mc.standard_error_bits
                );
            }
        }
    }

    #[test]
    fn monte_carlo_counts_add_up_and_stay_in_range() {
        let mc = MonteCarloRotationCounts::sample(UNITS, 4, 1000, 3).unwrap();
        assert_eq!(mc.counts().len(), 9);
        assert_eq!(mc.counts().iter().sum::<u64>(), 1000);
        assert_eq!(mc.samples(), 1000);
        let sum: f64 = mc.to_distribution().probabilities().iter().sum();
        assert!((sum - 1.0).abs() < 1e-12);
    }

    #[test]
    fn same_seed_same_counts_other_seed_other_counts() {
        let a = MonteCarloRotationCounts::sample(UNITS, 6, 5000, 42).unwrap();
        let b = MonteCarloRotationCounts::sample(UNITS, 6, 5000, 42).unwrap();
        let c = MonteCarloRotationCounts::sample(UNITS, 6, 5000, 43).unwrap();
        assert_eq!(a, b);
        assert_ne!(a.counts(), c.counts());

        // A size sampled on its own matches the same size inside a table,
        // bit for bit.
        let p = EntropyTableParams {
            samples: 5000,
            root_seed: 42,
            ..EntropyTableParams::default()
        };
        let table = EntropyTable::compute(&p).unwrap();
        let t = RotationThreshold::new(p.unit_deg, p.threshold_deg).unwrap();
        let alone = a.effective_entropy_bits(&t);
        let row = table.row(6).unwrap();
        assert_eq!(
            row.mc_effective_entropy_bits.to_bits(),
            alone.bits.to_bits()
        );
        assert_eq!(
            row.mc_standard_error_bits.to_bits(),
            alone.standard_error_bits.to_bits()
        );
        let again = EntropyTable::compute(&p).unwrap();
        assert_eq!(table, again);
    }

    #[test]
    fn bad_inputs_are_refused_with_clear_messages() {
        let err = |p: EntropyTableParams| EntropyTable::compute(&p).unwrap_err();

        let e = err(params(5.0, 12.0, 10, 1));
        assert_eq!(
            e,
            EntropyError::ThresholdNotMultiple {
                threshold_deg: 12.0,
                unit_deg: 5.0
            }
        );
        assert_eq!(
            e.to_string(),
            "threshold 12 deg is not a multiple of the unit rotation 5 deg"
        );

        let e = err(params(5.0, 15.0, 0, 1));
        assert_eq!(e, EntropyError::TeamSizeTooSmall { team_size: 0 });
        assert_eq!(e.to_string(), "team size must be at least 1, got 0");

        for unit in [0.0, -5.0, f64::NAN, f64::INFINITY] {
            assert!(matches!(
                err(params(unit, 15.0, 10, 1)),
                EntropyError::InvalidUnit { .. }
            ));
        }
        for threshold in [-5.0, f64::NAN, f64::INFINITY] {
            assert!(matches!(
                err(params(5.0, threshold, 10, 1)),
                EntropyError::InvalidThreshold { .. }
            ));
        }
        assert!(err(params(0.0, 15.0, 10, 1))
            .to_string()
            .contains("got 0 deg"));

        let e = err(params(5.0, 15.0, 10, 0));
        assert_eq!(e, EntropyError::NoSamples { samples: 0 });
        assert_eq!(e.to_string(), "Monte Carlo needs at least 1 sample, got 0");

        let e = err(params(5.0, 15.0, MAX_TEAM_SIZE + 1, 1));
        assert_eq!(
            e,
            EntropyError::TeamSizeTooLarge {
                team_size: 1001,
                limit: MAX_TEAM_SIZE
            }
        );
        assert_eq!(e.to_string(), "team size must be at most 1000, got 1001");

        let e = err(EntropyTableParams {
            region_units: vec![],
            ..EntropyTableParams::default()
        });
        assert_eq!(e, EntropyError::NoRegions);

        let e = err(EntropyTableParams {
            region_units: vec![100, -100],
            max_team: 101,
            ..EntropyTableParams::default()
        });
        assert!(matches!(
            e,
            EntropyError::RangeTooLarge {
                range_units: 10_100,
                ..
            }
        ));

        assert!(matches!(
            TeamRotationDistribution::exact(UNITS, 0),
            Err(EntropyError::TeamSizeTooSmall { team_size: 0 })
        ));
        assert!(matches!(
            MonteCarloRotationCounts::sample(UNITS, 3, 0, 1),
            Err(EntropyError::NoSamples { samples: 0 })
        ));
    }

    #[test]
    fn config_section_maps_onto_table_params() {
        let config = EntropyParams {
            max_team_size: 20,
            monte_carlo_samples: 1234,
            seed: 9,
            paper_threshold_deg: 10.0,
        };
        let p = EntropyTableParams::from_config(&config, 2.5, config.paper_threshold_deg);
        assert_eq!(
            p,
            EntropyTableParams {
                samples: 1234,
                root_seed: 9,
                ..EntropyTableParams::paper_weak()
            }
        );
    }

    #[test]
    fn decimal_thresholds_count_as_multiples() {
        // 0.3 / 0.1 is 2.9999999999999996 in f64; it must still be 3 units.
        let t = RotationThreshold::new(0.1, 0.3).unwrap();
        assert_eq!(t.threshold_units(), 3);
        assert!(t.is_effective(-3) && !t.is_effective(4));
        assert_eq!(
            RotationThreshold::new(2.5, 10.0).unwrap().threshold_units(),
            4
        );
        assert_eq!(
            RotationThreshold::new(5.0, 0.0).unwrap().threshold_units(),
            0
        );
        assert!(RotationThreshold::new(2.5, 10.1).is_err());
    }
}
