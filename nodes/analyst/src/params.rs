//! The analyst's parameters, as they appear under
//! `analyst: ros__parameters: entropy:` in a task config.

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
