//! The analyst turns observed or modelled team rotations into distributions,
//! entropies, thresholds and plots: the exact and Monte Carlo team-rotation
//! distributions of the uniform-region model, total and effective entropy
//! (paper Eq. 1 and Eq. 3) with the team size that maximises the latter, the
//! CSV tables behind them, and the paper's figures as PNG files. It only
//! reads and computes: it never publishes commands to the team and never
//! trains, so nothing it does can change what the agents learn.
//!
//! - [`entropy`]: distributions, entropies, [`EntropyTable`] and the optimum.
//! - [`params`]: [`EntropyParams`], the analyst's section of a task config.
//! - [`report`]: the entropy CSV and the atomic file writes every output uses.
//! - [`plot`]: Figs. 3(a), 3(b) and 7, a drawing of the task field, and a
//!   training run's learning curve.

pub mod entropy;
pub mod params;
pub mod plot;
pub mod report;

pub use entropy::{
    EntropyError, EntropyEstimate, EntropyRow, EntropyTable, EntropyTableParams,
    MonteCarloRotationCounts, OptimalTeamSize, RotationThreshold, RunnerUp,
    TeamRotationDistribution, MAX_ROTATION_RANGE_UNITS, MAX_TEAM_SIZE, PAPER_REGION_ROTATION_UNITS,
};
pub use params::EntropyParams;
pub use plot::{
    plot_effective_entropy, plot_field, plot_learning_curve, plot_rotation_distributions,
    plot_total_entropy, FieldDrawing, LabelledPolygon, LEARNING_CURVE_WINDOW,
};
pub use report::{write_bytes_atomically, write_entropy_csv, OutputError, ENTROPY_CSV_HEADER};
