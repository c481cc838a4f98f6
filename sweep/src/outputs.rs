//! What a sweep folder shows of its cells: the cell tables always, and once the grid
//! is complete the summary, the figure and the verdict.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::{anyhow, Context};
use boxpush_analyst::sweep_plot::{
    plot_sweep, SweepEntropyCurve, SweepFigure, SweepReference, SweepScorePoint,
};
use boxpush_config::TaskConfig;

use crate::error::SweepError;
use crate::folder::{read_cells, write_json, Cells, Manifest, MANIFEST};
use crate::prediction::prediction;
use crate::summary::{summarise, SizeSummary};
use crate::tables::{write_cell_tables, write_summary};
use crate::verdict::{verdict, verdict_markdown, Verdict, INTERVAL};

/// The figure's file name.
pub const FIGURE: &str = "score_vs_team_size.png";
/// The verdict as markdown.
pub const VERDICT_MD: &str = "verdict.md";
/// The verdict as JSON.
pub const VERDICT_JSON: &str = "verdict.json";

/// What [`write_outputs`] found: the verdict (None while cells are missing) and the
/// missing cells.
#[derive(Debug)]
pub struct Outputs {
    /// The verdict, once every cell of the grid is there.
    pub verdict: Option<Verdict>,
    /// The cells of the grid not in the folder yet, team-major.
    pub missing: Vec<(usize, u64)>,
}

impl Outputs {
    /// An error while cells are missing, for a merge that should have had them all.
    pub fn require_complete(&self) -> Result<(), SweepError> {
        if self.verdict.is_some() {
            return Ok(());
        }
        Err(SweepError::Failed(anyhow!(
            "{} cell(s) are missing: run the shards that hold them, then merge again",
            self.missing.len()
        )))
    }
}

/// Reads the cells of `grid` in `dir` and writes the outputs of [`write_outputs`].
pub fn finish(
    dir: &Path,
    grid: &Manifest,
    predict_report: Option<&Path>,
    references: &[SweepReference],
) -> Result<Outputs, SweepError> {
    let cells = read_cells(dir, grid)?;
    write_outputs(dir, grid, &cells, predict_report, references)
}

/// Writes sweep.csv and timing.csv for the cells present and, when the grid
/// is complete, summary.csv, the figure and the verdict.
pub fn write_outputs(
    dir: &Path,
    grid: &Manifest,
    cells: &Cells,
    predict_report: Option<&Path>,
    references: &[SweepReference],
) -> Result<Outputs, SweepError> {
    write_cell_tables(dir, cells)?;
    let missing = grid.missing(cells);
    if !missing.is_empty() {
        return Ok(Outputs {
            verdict: None,
            missing,
        });
    }
    let config = TaskConfig::from_yaml(&grid.config_yaml, &dir.join(MANIFEST))
        .map_err(SweepError::bad_input)?;
    let prediction = prediction(predict_report, &grid.config_stem, &config)?;
    let sizes = summarise(grid, cells);
    let entropy: BTreeMap<usize, f64> = prediction.curve.iter().copied().collect();
    write_summary(dir, &sizes, &entropy)?;
    let v = verdict(grid, &sizes, prediction).ok_or_else(|| {
        SweepError::bad_input(anyhow!("{}: no team sizes", dir.join(MANIFEST).display()))
    })?;
    plot_sweep(&dir.join(FIGURE), &figure(grid, &sizes, &v, references))
        .context("drawing the figure")?;
    let path = dir.join(VERDICT_MD);
    boxpush_files::write_bytes(&path, verdict_markdown(grid, &sizes, &v).as_bytes())
        .with_context(|| format!("writing {}", path.display()))?;
    write_json(&dir.join(VERDICT_JSON), &v)?;
    Ok(Outputs {
        verdict: Some(v),
        missing,
    })
}

/// The score-against-team-size figure: the measured means with their intervals and
/// seed scores, the prediction's entropy curve and the references.
fn figure(
    grid: &Manifest,
    sizes: &[SizeSummary],
    v: &Verdict,
    references: &[SweepReference],
) -> SweepFigure {
    SweepFigure {
        title: format!(
            "{}: performance score against team size ({} seeds, {} greedy runs each)",
            grid.config_stem,
            grid.seeds.len(),
            grid.eval_runs
        ),
        scores: sizes
            .iter()
            .map(|s| SweepScorePoint {
                team_size: s.team_size,
                mean: s.mean_score,
                low: s.ci95_low,
                high: s.ci95_high,
                seed_scores: s.seed_scores.clone(),
            })
            .collect(),
        interval_label: INTERVAL.to_owned(),
        entropy: Some(SweepEntropyCurve {
            label: format!(
                "effective entropy, threshold {} deg{}",
                v.prediction.threshold_deg,
                if v.prediction.measured {
                    " (predict report)"
                } else {
                    " (paper's, not measured)"
                }
            ),
            points: v.prediction.curve.clone(),
            optimum: v.prediction.optimal_team_size,
        }),
        best: v.measured_best,
        references: references.to_vec(),
    }
}
