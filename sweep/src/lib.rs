//! The brute-force sweep: every team size trained over many seeds, each cell's greedy
//! score summarised per size, and the prediction judged against that summary (paper,
//! Figs. 8 and 11). `boxpush sweep` parses its arguments, prints and shows progress;
//! everything else is here.
//!
//! A sweep is a grid of cells, one per (team size, seed). An output folder holds:
//!
//! - `sweep.json` ([`Manifest`]): the grid and the settings (config text, evaluation
//!   runs and seed): a later run into the same folder must have the same settings (its
//!   grid may differ: cells it shares with the folder are reused);
//! - `cells/team<N>__seed<S>.json` ([`Cell`]): one finished cell each, written
//!   atomically; a cell with a file is never trained again (resume);
//! - `runs/<config stem>__team<N>__seed<S>/`: the cell's training run (agent weights,
//!   episodes.csv, config.yaml; the checkpoint only while the cell is unfinished, so a
//!   killed cell continues from its last checkpoint);
//! - `sweep.csv` (one [`SweepCsvRow`] per cell; depends only on the settings and seeds),
//!   `timing.csv` ([`TimingCsvRow`], seconds per cell), and, once every cell of the grid
//!   is there, `summary.csv` ([`SummaryCsvRow`] per team size),
//!   `score_vs_team_size.png` and `verdict.md` / `verdict.json` ([`Verdict`]).
//!
//! A shard ([`Shard`]) runs cell k of the grid (team-major order) when k mod n = i;
//! shards may share one folder or each have its own, and [`merge_shards`] combines
//! folders.
//!
//! The steps, in the order `boxpush sweep` calls them: [`plan`] checks the folder,
//! writes its manifest and lays out the stacks still to train; [`Plan::run`] trains
//! them, reporting through [`Progress`]; [`finish`] writes the tables, the figure and
//! the verdict from the cells in the folder.

mod error;
mod folder;
mod merge;
mod outputs;
mod prediction;
mod references;
mod run;
mod summary;
mod tables;
mod verdict;

pub use error::SweepError;
pub use folder::{
    cell_file, manifest_difference, read_cells, Cell, Cells, Manifest, CELLS, FORMAT, MANIFEST,
};
pub use merge::{merge_shards, Merged};
pub use outputs::{finish, write_outputs, Outputs, FIGURE, VERDICT_JSON, VERDICT_MD};
pub use prediction::{check_predict_report, default_report_dir, read_report, Prediction};
pub use references::read_references;
pub use run::{plan, CellFailure, Plan, Progress, Session, Settings, Shard};
pub use summary::{summarise, SizeSummary};
pub use tables::{SummaryCsvRow, SweepCsvRow, TimingCsvRow, SUMMARY_CSV, SWEEP_CSV, TIMING_CSV};
pub use verdict::{verdict, verdict_markdown, Verdict, INTERVAL};
