//! The prediction a sweep is judged against: the optimum and effective-entropy curve
//! of a predict report folder (`report.json` and `entropy.csv`, as `boxpush predict`
//! or `boxpush analyze` write them), or, without one, the curve at the config's paper
//! threshold, labelled as not measured.

use std::path::{Path, PathBuf};

use anyhow::{anyhow, bail, Context};
use boxpush_analyst::{
    EntropyCsvRow, EntropyTable, EntropyTableParams, ReportFile, ENTROPY_CSV, REPORT_JSON,
};
use boxpush_config::TaskConfig;
use serde::Serialize;

use crate::error::SweepError;

/// The predicted curve and optimum, and where they came from.
#[derive(Debug, Clone, Serialize)]
pub struct Prediction {
    /// "predict report" or "paper threshold (not measured)".
    pub source: String,
    /// The report folder read, or the one looked for.
    pub report_dir: String,
    /// Whether the threshold was measured (a report was read).
    pub measured: bool,
    /// The rotation threshold, degrees.
    pub threshold_deg: f64,
    /// The team size with the highest effective entropy.
    pub optimal_team_size: usize,
    /// (team size, effective entropy bits).
    #[serde(skip)]
    pub curve: Vec<(usize, f64)>,
}

/// `runs/predict/<config stem>/report`, where `boxpush predict` leaves its report.
pub fn default_report_dir(stem: &str) -> PathBuf {
    PathBuf::from("runs/predict").join(stem).join("report")
}

/// Reads a predict report folder's report.json and entropy.csv.
pub fn read_report(dir: &Path) -> anyhow::Result<Prediction> {
    let path = dir.join(REPORT_JSON);
    let report: ReportFile = boxpush_files::read_json(&path)?;
    let (Some(optimal), Some(threshold)) = (report.optimal_team_size, report.threshold_deg) else {
        bail!(
            "{}: no prediction to compare: {}",
            path.display(),
            report.threshold_statement
        );
    };
    let curve = read_entropy_curve(&dir.join(ENTROPY_CSV))?;
    Ok(Prediction {
        source: "predict report (measured threshold)".to_owned(),
        report_dir: dir.display().to_string(),
        measured: true,
        threshold_deg: threshold,
        optimal_team_size: optimal,
        curve,
    })
}

/// The effective-entropy curve of an `entropy.csv`: (team size, bits) per row.
fn read_entropy_curve(path: &Path) -> anyhow::Result<Vec<(usize, f64)>> {
    let rows: Vec<EntropyCsvRow> = boxpush_files::csv::read_csv(path)?;
    let mut curve = Vec::with_capacity(rows.len());
    for (i, row) in rows.iter().enumerate() {
        if !row.effective_entropy_bits.is_finite() {
            return Err(anyhow!(
                "{} line {}: effective_entropy_bits `{}` is not a finite number",
                path.display(),
                i + 2,
                row.effective_entropy_bits
            ));
        }
        curve.push((row.team_size, row.effective_entropy_bits));
    }
    if curve.is_empty() {
        bail!("{} has no rows", path.display());
    }
    Ok(curve)
}

/// Refuses an unreadable `--predict-report` before any training.
pub fn check_predict_report(dir: &Path) -> Result<(), SweepError> {
    given_report(dir).map(|_| ())
}

fn given_report(dir: &Path) -> Result<Prediction, SweepError> {
    read_report(dir)
        .with_context(|| format!("--predict-report {}", dir.display()))
        .map_err(SweepError::BadInput)
}

/// The prediction: the given report (which must be readable), else the
/// default report if there is one, else the entropy curve at the config's
/// paper threshold, labelled as such.
pub fn prediction(
    given: Option<&Path>,
    stem: &str,
    config: &TaskConfig,
) -> Result<Prediction, SweepError> {
    if let Some(dir) = given {
        return given_report(dir);
    }
    let default = default_report_dir(stem);
    if default.join(REPORT_JSON).exists() {
        return Ok(read_report(&default)?);
    }
    let threshold = config.entropy().paper_threshold_deg;
    let params = EntropyTableParams::from_config(
        config.entropy(),
        config.world().unit_rotation_deg(),
        threshold,
    );
    let table = EntropyTable::compute(&params).map_err(SweepError::bad_input)?;
    Ok(Prediction {
        source: format!(
            "paper threshold {threshold} deg from the config (NOT measured: no predict report \
             at {})",
            default.display()
        ),
        report_dir: default.display().to_string(),
        measured: false,
        threshold_deg: threshold,
        optimal_team_size: table.optimal_team_size().team_size,
        curve: table
            .rows()
            .iter()
            .map(|r| (r.team_size, r.effective_entropy_bits))
            .collect(),
    })
}

#[cfg(test)]
// In a test a panic is the failure report, so unwrapping is the point.
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    const HEADER: &str = "team_size,total_entropy_bits,effective_entropy_bits,\
                          mc_effective_entropy_bits,mc_standard_error_bits\n";

    /// `text` as an entropy.csv, read as a curve.
    fn curve(text: &str) -> anyhow::Result<Vec<(usize, f64)>> {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(ENTROPY_CSV);
        std::fs::write(&path, text).unwrap();
        read_entropy_curve(&path)
    }

    #[test]
    fn the_curve_is_the_effective_entropy_column() {
        let text = format!("{HEADER}1,1.5,1.5,1.4,0\n2,2.2,2,2.1,0\n");
        assert_eq!(curve(&text).unwrap(), vec![(1, 1.5), (2, 2.0)]);
    }

    #[test]
    fn a_renamed_entropy_column_names_the_file_and_the_column() {
        let text = HEADER.replace("effective_entropy_bits,mc", "ee_bits,mc") + "1,1,1,1,0\n";
        let err = format!("{:#}", curve(&text).unwrap_err());
        assert!(err.contains(ENTROPY_CSV), "{err}");
        assert!(
            err.contains("missing field `effective_entropy_bits`"),
            "{err}"
        );
    }

    #[test]
    fn an_empty_or_unfinite_curve_is_refused() {
        let err = curve(HEADER).unwrap_err().to_string();
        assert!(err.contains("has no rows"), "{err}");
        let err = curve(&format!("{HEADER}1,1,NaN,1,0\n"))
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("line 2: effective_entropy_bits `NaN`"),
            "{err}"
        );
        let err = format!(
            "{:#}",
            curve(&format!("{HEADER}1,1,high,1,0\n")).unwrap_err()
        );
        assert!(
            err.contains("line 2, column `effective_entropy_bits`"),
            "{err}"
        );
    }

    #[test]
    fn a_missing_report_is_bad_input_named_by_its_flag() {
        let dir = tempfile::tempdir().unwrap();
        let err = check_predict_report(&dir.path().join("none")).unwrap_err();
        assert!(err.is_bad_input());
        assert!(err.to_string().starts_with("--predict-report"), "{err}");
    }
}
