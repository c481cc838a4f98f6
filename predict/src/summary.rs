//! `predict.json`: the run's own numbers beside report.json's full analysis, and the
//! line predict closes with.

use std::path::Path;

use anyhow::{anyhow, Context as _};
use boxpush_analyst::bootstrap::ThresholdBootstrap;
use boxpush_analyst::entropy::{EntropyTable, EntropyTableParams};
use boxpush_analyst::ReportFile;
use boxpush_config::TaskConfig;
use serde::Serialize;
use serde_json::Value;

use crate::keep::Selection;
use crate::{PhaseError, Request};

/// Seconds each phase took.
#[derive(Debug, Default, Clone, Serialize)]
pub struct PhaseSeconds {
    /// Phase 1.
    pub train: f64,
    /// Phase 3.
    pub run: f64,
    /// Phase 4.
    pub analyse: f64,
    /// From the start to the end of the analysis.
    pub total: f64,
}

/// `predict.json`.
#[derive(Debug, Serialize)]
pub struct PredictSummary {
    /// The config file, as the phases were given it.
    pub config: String,
    /// The team trained.
    pub team_size: u32,
    /// Seeds trained.
    pub seeds_trained: u32,
    /// Training episodes per seed.
    pub training_episodes: u32,
    /// The config's `trainer.success_score`.
    pub success_score: f64,
    /// Every seed's score.
    pub seeds: Vec<crate::keep::SeedScore>,
    /// The seeds kept.
    pub kept_seeds: Vec<u64>,
    /// Greedy episodes per kept seed.
    pub episodes_per_seed: u64,
    /// Distinct runs the analysis counted.
    pub runs_counted: u64,
    /// Episodes that repeated a run of their seed exactly, counted once.
    pub repeats_folded: u64,
    /// Whether the runs were enough to name a threshold; when not, the threshold and the
    /// optimum are `null` and `threshold_statement` says how many more runs are needed.
    pub threshold_determined: bool,
    /// report.json's statement of the threshold rule's decision.
    pub threshold_statement: String,
    /// The measured threshold, degrees.
    pub threshold_deg: Option<f64>,
    /// The measured threshold, units.
    pub threshold_units: Option<u64>,
    /// The predicted optimal team size.
    pub optimal_team_size: Option<u64>,
    /// bootstrap.json as a JSON value (keys in name order), as predict.json has always held it.
    pub bootstrap: Value,
    /// bootstrap.json, typed.
    #[serde(skip)]
    pub stability: Option<ThresholdBootstrap>,
    /// The config's `paper_threshold_deg`.
    pub paper_threshold_deg: f64,
    /// The optimum at the paper's threshold.
    pub optimum_at_paper_threshold: usize,
    /// Seconds per phase.
    pub phase_seconds: PhaseSeconds,
}

/// The optimum this config's `paper_threshold_deg` gives, for the report's comparison.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PaperComparison {
    /// The paper's threshold, degrees.
    pub threshold_deg: f64,
    /// The argmax of effective entropy under it.
    pub optimum: usize,
}

/// The optimum at the config's `paper_threshold_deg`, from the exact entropy.
pub fn paper_comparison(config: &TaskConfig) -> anyhow::Result<PaperComparison> {
    let entropy = config.entropy();
    let mut params = EntropyTableParams::from_config(
        entropy,
        config.world().unit_rotation_deg(),
        entropy.paper_threshold_deg,
    );
    // The argmax is of the exact entropy; the Monte Carlo part is not needed.
    params.samples = 1;
    let table =
        EntropyTable::compute(&params).context("the entropy table at the paper's threshold")?;
    Ok(PaperComparison {
        threshold_deg: entropy.paper_threshold_deg,
        optimum: table.optimal_team_size().team_size,
    })
}

/// Everything predict.json gathers, from the phases' results.
pub struct Gathered<'a> {
    /// The prediction.
    pub request: &'a Request,
    /// Phase 2's scores.
    pub selection: &'a Selection,
    /// report.json, read from `report_path`.
    pub report: &'a ReportFile,
    /// Where report.json was read from, for errors.
    pub report_path: &'a Path,
    /// bootstrap.json, when the bootstrap ran and the threshold was determined.
    pub stability: Option<ThresholdBootstrap>,
    /// The paper's threshold and its optimum.
    pub paper: PaperComparison,
    /// Seconds per phase.
    pub seconds: PhaseSeconds,
}

impl PredictSummary {
    /// predict.json's content. A report that says the threshold is determined but gives
    /// none is refused.
    pub fn new(g: Gathered<'_>) -> Result<Self, PhaseError> {
        let Gathered {
            request,
            selection,
            report,
            report_path,
            stability,
            paper,
            seconds,
        } = g;
        let trainer = request.config.trainer();
        let determined = report.threshold_determined;
        let threshold_deg = match (determined, report.threshold_deg) {
            (false, _) => None,
            (true, Some(deg)) => Some(deg),
            (true, None) => {
                return Err(PhaseError::from(anyhow!(
                    "{}: threshold_determined is true but threshold_deg is null",
                    report_path.display()
                )))
            }
        };
        Ok(Self {
            config: request.config_path.display().to_string(),
            team_size: trainer.team_size,
            seeds_trained: u32::try_from(request.seeds.len()).unwrap_or(u32::MAX),
            training_episodes: trainer.episodes,
            success_score: trainer.success_score,
            seeds: selection.scores.clone(),
            kept_seeds: selection.kept.iter().map(|k| k.seed).collect(),
            episodes_per_seed: request.episodes,
            runs_counted: report.counts.episodes_counted,
            repeats_folded: report.counts.repeats_folded,
            threshold_determined: determined,
            threshold_statement: report.threshold_statement.clone(),
            threshold_deg,
            threshold_units: report.threshold_units.map(u64::from),
            optimal_team_size: report.optimal_team_size.map(|n| n as u64),
            bootstrap: stability
                .as_ref()
                .and_then(|b| serde_json::to_value(b).ok())
                .unwrap_or(Value::Null),
            stability,
            paper_threshold_deg: paper.threshold_deg,
            optimum_at_paper_threshold: paper.optimum,
            phase_seconds: seconds,
        })
    }

    /// The line predict closes with: the optimum and its spread, or why there is none.
    pub fn closing_line(&self, report: &ReportFile, report_md: &Path) -> String {
        let kept = self.kept_seeds.len();
        match (self.optimal_team_size, self.threshold_deg) {
            (Some(optimum), Some(threshold_deg)) => format!(
                "predict: optimal team size {optimum} (threshold {threshold_deg} deg, measured \
                 from {} runs of {kept} seeds); {}; report in {} ({:.0} s)",
                self.runs_counted,
                spread_line(self.stability.as_ref(), report, optimum),
                report_md.display(),
                self.phase_seconds.total
            ),
            _ => format!(
                "predict: no optimal team size: {} ({kept} seeds kept); report in {} ({:.0} s)",
                self.threshold_statement,
                report_md.display(),
                self.phase_seconds.total
            ),
        }
    }
}

/// "the bootstrap puts 52 % on 8 (also 2: 30 %, ...)" from bootstrap.json, and, when the
/// 95 % intervals on the per-run rates allow more than one threshold (report.json's
/// `threshold_range_note`), what the bootstrap cannot see: it only redraws these runs.
pub fn spread_line(
    stability: Option<&ThresholdBootstrap>,
    report: &ReportFile,
    optimum: u64,
) -> String {
    let Some(stability) = stability else {
        return "no bootstrap".to_owned();
    };
    let resamples = f64::from(stability.resamples).max(1.0);
    let mut entries: Vec<(u64, f64)> = stability
        .optimal_team_size
        .iter()
        .map(|(&size, &n)| (size as u64, f64::from(n)))
        .collect();
    entries.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
    let share = |n: f64| format!("{:.0} %", 100.0 * n / resamples);
    let at_optimum = entries
        .iter()
        .find(|(size, _)| *size == optimum)
        .map_or(0.0, |e| e.1);
    let others: Vec<String> = entries
        .iter()
        .filter(|(size, _)| *size != optimum)
        .map(|(size, n)| format!("{size}: {}", share(*n)))
        .collect();
    let caveat = match report.threshold_range_note.as_deref() {
        Some(note) => format!(
            ", but it redraws only these {} runs and cannot move a count no run shows: {note}",
            stability.runs
        ),
        None => String::new(),
    };
    format!(
        "the bootstrap over seeds and runs puts {} of its resamples on {optimum}{}{caveat}",
        share(at_optimum),
        if others.is_empty() {
            String::new()
        } else {
            format!(" (others: {})", others.join(", "))
        }
    )
}

#[cfg(test)]
mod tests {
    use std::path::PathBuf;

    use super::*;

    const REPORT_JSON: &str = include_str!("testdata/undetermined_report.json");

    fn request() -> Request {
        let config_path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/strong.yaml");
        Request {
            config: TaskConfig::load(&config_path).expect("config/strong.yaml"),
            config_path: PathBuf::from("config/strong.yaml"),
            seeds: vec![0, 1],
            seed_list: "0..1".into(),
            episodes: 5,
            resume: false,
            bootstrap: 0,
            domain_id: 0,
            out: PathBuf::from("out"),
            world_up_timeout_s: 10.0,
        }
    }

    fn gathered<'a>(
        request: &'a Request,
        selection: &'a Selection,
        report: &'a ReportFile,
    ) -> Gathered<'a> {
        Gathered {
            request,
            selection,
            report,
            report_path: Path::new("out/report/report.json"),
            stability: None,
            paper: PaperComparison {
                threshold_deg: 15.0,
                optimum: 5,
            },
            seconds: PhaseSeconds::default(),
        }
    }

    #[test]
    fn an_undetermined_threshold_gives_no_optimum_and_says_why() {
        let request = request();
        let report: ReportFile = serde_json::from_str(REPORT_JSON).expect("report.json");
        let summary = PredictSummary::new(gathered(&request, &Selection::default(), &report))
            .expect("summary");
        assert_eq!(
            (summary.threshold_deg, summary.optimal_team_size),
            (None, None)
        );
        assert_eq!(summary.bootstrap, Value::Null);
        let line = summary.closing_line(&report, Path::new("out/report/report.md"));
        assert!(
            line.starts_with("predict: no optimal team size: threshold not determined")
                && line.ends_with("(0 seeds kept); report in out/report/report.md (0 s)"),
            "{line}"
        );
        assert_eq!(spread_line(None, &report, 5), "no bootstrap");
    }

    #[test]
    fn a_report_determined_without_its_threshold_is_refused_naming_the_file() {
        let request = request();
        let mut report: ReportFile = serde_json::from_str(REPORT_JSON).expect("report.json");
        report.threshold_determined = true;
        let err = PredictSummary::new(gathered(&request, &Selection::default(), &report))
            .expect_err("refused");
        assert_eq!(
            err.error.to_string(),
            "out/report/report.json: threshold_determined is true but threshold_deg is null"
        );
    }
}
