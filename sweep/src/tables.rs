//! The sweep's CSV tables, each one serde row type: `sweep.csv` (a row per cell),
//! `timing.csv` (a cell's seconds) and `summary.csv` (a row per team size). Numbers are
//! written in Rust's `Display` form, as these tables have always had them; the timing's
//! seconds to the millisecond.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::Context;
use serde::{Deserialize, Serialize, Serializer};

use crate::folder::{Cell, Cells};
use crate::summary::SizeSummary;

/// The cells' table.
pub const SWEEP_CSV: &str = "sweep.csv";
/// The cells' seconds.
pub const TIMING_CSV: &str = "timing.csv";
/// The table per team size.
pub const SUMMARY_CSV: &str = "summary.csv";

/// One row of `sweep.csv`: a cell's result, without its times (which differ from run
/// to run), so the table depends only on the settings and seeds.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct SweepCsvRow {
    /// Team size.
    pub team_size: usize,
    /// Training seed.
    pub seed: u64,
    /// Greedy runs scored.
    pub runs: u32,
    /// Greedy runs that reached the goal.
    pub successes: u32,
    /// Share of the greedy runs that reached the goal.
    #[serde(serialize_with = "boxpush_files::csv::shortest")]
    pub score: f64,
    /// Score at least the config's trainer.success_score (`true`/`false`).
    pub trained: bool,
    /// Training episodes run.
    pub episodes: usize,
    /// Share of the last 100 training episodes that reached the goal.
    #[serde(serialize_with = "boxpush_files::csv::shortest")]
    pub last100_success: f64,
    /// Gradient steps of the training.
    pub gradient_steps: u64,
}

impl From<&Cell> for SweepCsvRow {
    fn from(c: &Cell) -> Self {
        Self {
            team_size: c.team_size,
            seed: c.seed,
            runs: c.runs,
            successes: c.successes,
            score: c.score,
            trained: c.trained,
            episodes: c.episodes,
            last100_success: c.last100_success,
            gradient_steps: c.gradient_steps,
        }
    }
}

/// One row of `timing.csv`: a cell's seconds, to the millisecond.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TimingCsvRow {
    /// Team size.
    pub team_size: usize,
    /// Training seed.
    pub seed: u64,
    /// Wall seconds of training.
    #[serde(serialize_with = "milliseconds")]
    pub train_secs: f64,
    /// CPU seconds of the training thread.
    #[serde(serialize_with = "milliseconds")]
    pub train_cpu_secs: f64,
    /// Wall seconds of the greedy evaluation.
    #[serde(serialize_with = "milliseconds")]
    pub eval_secs: f64,
}

impl From<&Cell> for TimingCsvRow {
    fn from(c: &Cell) -> Self {
        Self {
            team_size: c.team_size,
            seed: c.seed,
            train_secs: c.train_secs,
            train_cpu_secs: c.train_cpu_secs,
            eval_secs: c.eval_secs,
        }
    }
}

/// Seconds with three decimals (`1.250`).
fn milliseconds<S: Serializer>(value: &f64, serializer: S) -> Result<S::Ok, S::Error> {
    serializer.collect_str(&format_args!("{value:.3}"))
}

/// One row of `summary.csv`: a team size's scores over its seeds.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct SummaryCsvRow {
    /// Team size.
    pub team_size: usize,
    /// Seeds scored.
    pub seeds: usize,
    /// Mean score over the seeds.
    #[serde(serialize_with = "boxpush_files::csv::shortest")]
    pub mean_score: f64,
    /// Lower end of the mean's Wilson 95 % interval over the seeds.
    #[serde(serialize_with = "boxpush_files::csv::shortest")]
    pub ci95_low: f64,
    /// Upper end of that interval.
    #[serde(serialize_with = "boxpush_files::csv::shortest")]
    pub ci95_high: f64,
    /// Seeds whose score reached the config's trainer.success_score.
    pub seeds_trained: usize,
    /// The lowest seed score.
    #[serde(serialize_with = "boxpush_files::csv::shortest")]
    pub min_score: f64,
    /// The highest seed score.
    #[serde(serialize_with = "boxpush_files::csv::shortest")]
    pub max_score: f64,
    /// The prediction's effective entropy at this size, empty where it has none.
    #[serde(serialize_with = "boxpush_files::csv::shortest_or_empty")]
    pub effective_entropy_bits: Option<f64>,
}

impl SummaryCsvRow {
    /// The row of `size`, with the effective entropy `entropy` gives it.
    pub fn new(size: &SizeSummary, entropy: &BTreeMap<usize, f64>) -> Self {
        Self {
            team_size: size.team_size,
            seeds: size.seeds,
            mean_score: size.mean_score,
            ci95_low: size.ci95_low,
            ci95_high: size.ci95_high,
            seeds_trained: size.seeds_trained,
            min_score: size.min_score,
            max_score: size.max_score,
            effective_entropy_bits: entropy.get(&size.team_size).copied(),
        }
    }
}

/// Writes `rows` to `dir`/`name`, the error naming the file.
fn write_table<T: Serialize + Default>(dir: &Path, name: &str, rows: &[T]) -> anyhow::Result<()> {
    let path = dir.join(name);
    boxpush_files::csv::write_csv(&path, rows)
        .with_context(|| format!("writing {}", path.display()))
}

/// Writes `sweep.csv` and `timing.csv` for `cells`.
pub(crate) fn write_cell_tables(dir: &Path, cells: &Cells) -> anyhow::Result<()> {
    let rows: Vec<SweepCsvRow> = cells.values().map(SweepCsvRow::from).collect();
    write_table(dir, SWEEP_CSV, &rows)?;
    let rows: Vec<TimingCsvRow> = cells.values().map(TimingCsvRow::from).collect();
    write_table(dir, TIMING_CSV, &rows)
}

/// Writes `summary.csv` for `sizes`, with the effective entropy of `entropy`.
pub(crate) fn write_summary(
    dir: &Path,
    sizes: &[SizeSummary],
    entropy: &BTreeMap<usize, f64>,
) -> anyhow::Result<()> {
    let rows: Vec<SummaryCsvRow> = sizes
        .iter()
        .map(|s| SummaryCsvRow::new(s, entropy))
        .collect();
    write_table(dir, SUMMARY_CSV, &rows)
}

#[cfg(test)]
// In a test a panic is the failure report, so unwrapping is the point.
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::folder::tests::{cell, grid};
    use crate::summary::summarise;
    use boxpush_files::csv::read_csv;

    fn cells() -> Cells {
        grid()
            .cell_keys()
            .into_iter()
            .map(|(t, s)| ((t, s), cell(t, s, 0.25 * t as f64)))
            .collect()
    }

    fn read(path: &Path) -> String {
        std::fs::read_to_string(path).unwrap()
    }

    #[test]
    fn the_cell_tables_keep_their_columns_and_numbers() {
        let dir = tempfile::tempdir().unwrap();
        write_cell_tables(dir.path(), &cells()).unwrap();
        let sweep = read(&dir.path().join(SWEEP_CSV));
        let mut lines = sweep.lines();
        assert_eq!(
            lines.next(),
            Some(
                "team_size,seed,runs,successes,score,trained,episodes,last100_success,\
                 gradient_steps"
            )
        );
        assert_eq!(lines.next(), Some("1,0,4,1,0.25,false,6,0.5,12"));
        assert_eq!(lines.last(), Some("3,1,4,3,0.75,true,6,0.5,12"));
        let timing = read(&dir.path().join(TIMING_CSV));
        assert!(
            timing.starts_with(
                "team_size,seed,train_secs,train_cpu_secs,eval_secs\n1,0,1.250,1.000,0.500\n"
            ),
            "{timing}"
        );
        let rows: Vec<SweepCsvRow> = read_csv(&dir.path().join(SWEEP_CSV)).unwrap();
        assert_eq!(rows.len(), 6);
        assert_eq!(rows[5], SweepCsvRow::from(&cell(3, 1, 0.75)));
        let rows: Vec<TimingCsvRow> = read_csv(&dir.path().join(TIMING_CSV)).unwrap();
        assert_eq!(rows[0], TimingCsvRow::from(&cell(1, 0, 0.25)));
    }

    #[test]
    fn the_summary_leaves_a_size_without_entropy_empty() {
        let dir = tempfile::tempdir().unwrap();
        let sizes = summarise(&grid(), &cells());
        let entropy = BTreeMap::from([(1, 1.5), (2, 2.0)]);
        write_summary(dir.path(), &sizes, &entropy).unwrap();
        let path = dir.path().join(SUMMARY_CSV);
        let text = read(&path);
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(
            lines[0],
            "team_size,seeds,mean_score,ci95_low,ci95_high,seeds_trained,min_score,max_score,\
             effective_entropy_bits"
        );
        assert!(lines[2].starts_with("2,2,0.5,") && lines[2].ends_with(",2,0.5,0.5,2"));
        assert!(lines[3].ends_with(",0.75,0.75,"), "{}", lines[3]);
        let rows: Vec<SummaryCsvRow> = read_csv(&path).unwrap();
        assert_eq!(rows[0], SummaryCsvRow::new(&sizes[0], &entropy));
        assert_eq!(rows[2].effective_entropy_bits, None);
    }

    /// Each table read back with a column renamed fails naming the file and the column.
    #[test]
    fn a_renamed_column_is_named_with_the_file() {
        let dir = tempfile::tempdir().unwrap();
        write_cell_tables(dir.path(), &cells()).unwrap();
        write_summary(dir.path(), &summarise(&grid(), &cells()), &BTreeMap::new()).unwrap();
        let rename = |name: &str, column: &str| {
            let path = dir.path().join(name);
            let text = read(&path).replacen(column, "renamed", 1);
            std::fs::write(&path, text).unwrap();
            path
        };
        let check = |path: &Path, err: String, column: &str| {
            assert!(err.starts_with(&path.display().to_string()), "{err}");
            assert!(err.contains(&format!("missing field `{column}`")), "{err}");
        };
        let path = rename(SWEEP_CSV, "last100_success");
        let err = read_csv::<SweepCsvRow>(&path).unwrap_err().to_string();
        check(&path, err, "last100_success");
        let path = rename(TIMING_CSV, "eval_secs");
        let err = read_csv::<TimingCsvRow>(&path).unwrap_err().to_string();
        check(&path, err, "eval_secs");
        let path = rename(SUMMARY_CSV, "ci95_high");
        let err = read_csv::<SummaryCsvRow>(&path).unwrap_err().to_string();
        check(&path, err, "ci95_high");
    }
}
