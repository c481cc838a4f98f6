//! The analyst's parameters, as they appear under `analyst: ros__parameters:`
//! in a task config: `entropy:` (the effective-entropy table) and
//! `action_map:` (the effective learning region and the threshold rule).

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

/// Settings of the effective-entropy calculation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EntropyParams {
    /// Team sizes 1..=max_team_size appear in the entropy table.
    pub max_team_size: u32,
    /// Team draws per team size for the Monte Carlo estimate.
    pub monte_carlo_samples: u64,
    /// Root seed of the Monte Carlo estimate.
    pub seed: u64,
    /// The paper's threshold for this task (Figs. 5 and 9), used by
    /// `boxpush entropy` when no threshold is given on the command line.
    /// The `predict` workflow measures its own threshold from data instead.
    pub paper_threshold_deg: f64,
}

/// Settings of the action maps and of the rule that reads the rotation
/// threshold off them (the analyst crate's `analysis` module has the rule itself).
///
/// Everything here is a plain number, boolean or array of doubles under
/// nested names, so the section stays a valid ROS 2 parameter file (ROS 2
/// parameters cannot be lists of maps).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ActionMapParams {
    /// The effective learning region: the union of these named shapes, in
    /// world-frame metres. Rotations whose box centre lies in it are the
    /// ones the threshold rule counts. The names label the shapes in the
    /// maps and in error messages.
    pub learning_region: BTreeMap<String, RegionShape>,
    /// The threshold rule's limit, per counted run: a rotation magnitude
    /// with fewer applied rotations inside the region than this many times
    /// the number of runs counted is beyond the threshold (paper Sec. 4.2:
    /// "a set limit"). Per run, so that 10 seeds and the paper's 100 are
    /// judged alike. Must be finite and above 0.
    pub min_count_per_run: f64,
    /// Repeats of a run count once: an episode whose rotation events are
    /// bit-identical to an earlier episode's from the same source (one bag,
    /// one trained team) adds nothing to the counts. A trained team run
    /// greedily repeats one trajectory, so without this 20 episodes of one
    /// seed weigh 20 times one run of another.
    pub distinct_runs_only: bool,
    /// Only episodes whose final `BoxState` says `success` go into the maps
    /// (the paper's maps "combine all successful box-pushing runs"); `false`
    /// counts every episode's rotations.
    pub successful_episodes_only: bool,
}

/// One named shape of the effective learning region, world frame, metres:
/// exactly one of the two fields.
///
/// In YAML: `lower_gap: {rectangle_m: [8.0, 12.0, 0.0, 5.0]}` or
/// `funnel: {polygon_m: [7.0, 0.0, 12.0, 0.0, 12.0, 3.0]}`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RegionShape {
    /// An axis-aligned rectangle `[x_min, x_max, y_min, y_max]`; its edges
    /// belong to it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rectangle_m: Option<Vec<f64>>,
    /// A simple polygon, its corners in order (either direction) as
    /// `[x0, y0, x1, y1, ...]`: at least 3 corners, not self-intersecting,
    /// non-zero area; points on its edges belong to it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub polygon_m: Option<Vec<f64>>,
}

impl RegionShape {
    /// A rectangle shape.
    pub fn rectangle(x_min_m: f64, x_max_m: f64, y_min_m: f64, y_max_m: f64) -> Self {
        Self {
            rectangle_m: Some(vec![x_min_m, x_max_m, y_min_m, y_max_m]),
            polygon_m: None,
        }
    }

    /// A polygon shape from its corners.
    pub fn polygon(corners_m: &[(f64, f64)]) -> Self {
        Self {
            rectangle_m: None,
            polygon_m: Some(corners_m.iter().flat_map(|&(x, y)| [x, y]).collect()),
        }
    }
}
