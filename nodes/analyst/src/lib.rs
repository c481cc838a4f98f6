//! The analyst turns observed or modelled team rotations into distributions,
//! entropies, thresholds and plots: the exact and Monte Carlo team-rotation
//! distributions of the uniform-region model, total and effective entropy
//! (paper Eq. 1 and Eq. 3) with the team size that maximises the latter, the
//! CSV tables behind them, and the paper's figures as PNG files. It only
//! reads and computes: it never publishes commands to the team and never
//! trains, so nothing it does can change what the agents learn.
//!
//! - [`action_map`]: [`ActionMaps`], the accumulator the world's rotation
//!   events and states are fed to (live or from a bag), and the effective
//!   learning region.
//! - [`analysis`]: the threshold rule, [`analyse`] (maps to threshold,
//!   entropy table, optimum and the `EntropyReport` message) and
//!   [`write_analysis`] (maps, counts, tables, report.json): the one
//!   analysis the live node and `boxpush analyze` share.
//! - [`feed`]: [`feed::feed`], the one way a rotation event or state goes into the maps,
//!   live and offline (what is a repeat, what is refused).
//! - [`offline`]: offline bag analysis, `boxpush analyze`: bags read into the maps, then
//!   the same analysis, files and bootstrap.
//! - [`live`]: [`live::LiveAnalyst`], the analyst node's body without DDS (when a batch
//!   is due, what to do with each analysis).
//! - `node` (with the `ros` feature, the crate's one dependency on DDS and tokio): the
//!   analyst ROS 2 node, which feeds [`ActionMaps`] live and publishes [`analyse`]'s
//!   report after every batch of episodes.
//! - [`bootstrap`]: how stable the threshold and the predicted size are, by
//!   resampling episodes.
//! - [`entropy`]: distributions, entropies, [`EntropyTable`] and the optimum.
//! - [`params`]: [`EntropyParams`] and [`ActionMapParams`], the analyst's
//!   section of a task config.
//! - [`report`]: the entropy CSV and the atomic file writes every output uses.
//! - [`sweep_plot`]: the brute-force sweep's score-against-team-size figure.
//! - [`plot`]: Figs. 3(a), 3(b) and 7, a drawing of the task field, action
//!   maps on it (Figs. 5, 6, 9), and a training run's learning curve.
//! - [`render`]: recorded episodes animated on that field as a GIF; [`recording`]: the
//!   episodes a bag (or a step log's rows) holds, as its steps.

pub mod action_map;
pub mod analysis;
pub mod bootstrap;
pub mod entropy;
pub mod feed;
pub mod images;
pub mod live;
#[cfg(feature = "ros")]
pub mod node;
pub mod offline;
pub mod params;
pub mod plot;
pub mod recording;
pub mod render;
pub mod report;
pub mod sweep_plot;

pub use action_map::{
    ActionMapError, ActionMaps, EventError, LearningRegion, MagnitudeCount, MagnitudeCounts,
    MapEvent, RejectedEvents, MAX_MAGNITUDE_UNITS,
};
pub use analysis::{
    action_map_file_name, analyse, analyse_reusing, decide_threshold, min_runs_for_threshold,
    write_analysis, write_counts_csv, write_undetermined_analysis, AnalysisError, AnalysisReport,
    AnalysisSource, MagnitudeRate, RateVerdict, ReportFile, ThresholdDecision,
    UndeterminedAnalysis, WrittenFiles, ACTION_MAP_CSV_HEADER, REPORT_JSON,
};
pub use analysis::{wilson_interval, Z_95};
pub use entropy::{
    EntropyError, EntropyEstimate, EntropyRow, EntropyTable, EntropyTableParams,
    MonteCarloRotationCounts, OptimalTeamSize, RotationThreshold, RunnerUp,
    TeamRotationDistribution, MAX_ROTATION_RANGE_UNITS, MAX_TEAM_SIZE, PAPER_REGION_ROTATION_UNITS,
};
pub use params::{ActionMapParams, EntropyParams, RegionShape};
pub use plot::{
    plot_action_map, plot_effective_entropy, plot_field, plot_learning_curve,
    plot_rotation_distributions, plot_total_entropy, FieldDrawing, LabelledPolygon,
    LEARNING_CURVE_WINDOW,
};
pub use render::{render_gif, BoxShape, FrameLayout, RenderOptions, RenderStep};
pub use report::{write_entropy_csv, EntropyCsvRow, OutputError, ENTROPY_CSV, ENTROPY_CSV_HEADER};
