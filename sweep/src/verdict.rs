//! The verdict: does the predicted optimum score as well as the best measured team
//! size, within the Wilson intervals over seeds; and its markdown (`verdict.md`).

use std::collections::BTreeMap;
use std::fmt::Write as _;

use boxpush_analyst::wilson_interval;
use serde::Serialize;

use crate::folder::Manifest;
use crate::prediction::Prediction;
use crate::summary::SizeSummary;

/// What the intervals are, for the figure and the verdict.
pub const INTERVAL: &str = "Wilson 95 % over seeds";

/// The prediction set beside the measured scores (`verdict.json`).
#[derive(Debug, Clone, Serialize)]
pub struct Verdict {
    /// The prediction judged.
    pub prediction: Prediction,
    /// What the intervals are.
    pub interval: &'static str,
    /// Seeds per team size.
    pub seeds: usize,
    /// Greedy runs per trained team.
    pub eval_runs: u32,
    /// The smallest team size with the highest mean score.
    pub measured_best: usize,
    /// Its mean score.
    pub measured_best_score: f64,
    /// Its interval.
    pub measured_best_ci95: (f64, f64),
    /// Every size with the highest mean score.
    pub tied_best: Vec<usize>,
    /// Sizes whose interval overlaps the best size's.
    pub indistinguishable_from_best: Vec<usize>,
    /// The predicted size's score, if it was swept.
    pub predicted_score: Option<f64>,
    /// The predicted size's interval, if it was swept.
    pub predicted_ci95: Option<(f64, f64)>,
    /// Best mean minus the predicted size's mean, score points (0..=1).
    pub score_gap: Option<f64>,
    /// |best - predicted|, team sizes.
    pub size_gap: usize,
    /// Predicted size within the best size's interval overlap.
    pub agree: Option<bool>,
    /// False when so few seeds were run that the intervals of 0 % and
    /// 100 % overlap (3 seeds or fewer at 95 %): then "agree" says nothing.
    pub decisive: bool,
    /// The verdict in one paragraph.
    pub summary: String,
}

/// Judges `prediction` against the summaries of `grid`'s team sizes; None when there
/// are none.
pub fn verdict(grid: &Manifest, sizes: &[SizeSummary], prediction: Prediction) -> Option<Verdict> {
    let top = sizes
        .iter()
        .map(|s| s.mean_score)
        .fold(f64::NEG_INFINITY, f64::max);
    let tied: Vec<usize> = sizes
        .iter()
        .filter(|s| s.mean_score == top)
        .map(|s| s.team_size)
        .collect();
    let best = sizes
        .iter()
        .find(|s| s.mean_score == top)
        .or_else(|| sizes.first())?
        .clone();
    let overlapping: Vec<usize> = sizes
        .iter()
        .filter(|s| s.ci95_high >= best.ci95_low)
        .map(|s| s.team_size)
        .collect();
    let predicted = prediction.optimal_team_size;
    let at = sizes.iter().find(|s| s.team_size == predicted);
    let agree = at.map(|_| overlapping.contains(&predicted));
    let seeds = sizes.iter().map(|s| s.seeds).min().unwrap_or(0);
    let decisive = wilson_interval(1.0, seeds as u64).0 > wilson_interval(0.0, seeds as u64).1;
    let pct = |x: f64| format!("{:.0} %", 100.0 * x);
    let ci = |s: &SizeSummary| format!("{}-{}", pct(s.ci95_low), pct(s.ci95_high));
    let summary = match at {
        None => format!(
            "predicted optimum {predicted} was not swept (team sizes {:?}); measured best {} \
             ({}, {INTERVAL} {}); cannot compare",
            grid.teams,
            best.team_size,
            pct(best.mean_score),
            ci(&best)
        ),
        Some(p) => format!(
            "predicted optimum {predicted} scores {} ({INTERVAL} {}); measured best {} scores {} \
             ({}){}; {}: the prediction is {} size(s) and {:.0} score points from the best",
            pct(p.mean_score),
            ci(p),
            best.team_size,
            pct(best.mean_score),
            ci(&best),
            if tied.len() > 1 {
                format!(" (tied at the top: {tied:?})")
            } else {
                String::new()
            },
            if overlapping.contains(&predicted) {
                "AGREE within the 95 % intervals"
            } else {
                "DISAGREE: the intervals do not overlap"
            },
            best.team_size.abs_diff(predicted),
            100.0 * (best.mean_score - p.mean_score)
        ),
    };
    let summary = if decisive {
        summary
    } else {
        format!(
            "{summary}. NOT DECISIVE: with {seeds} seed(s) per size even 0 % and 100 % have \
             overlapping intervals, so no size can be told from another; run at least 4 seeds"
        )
    };
    Some(Verdict {
        decisive,
        interval: INTERVAL,
        seeds: grid.seeds.len(),
        eval_runs: grid.eval_runs,
        measured_best: best.team_size,
        measured_best_score: best.mean_score,
        measured_best_ci95: (best.ci95_low, best.ci95_high),
        tied_best: tied,
        indistinguishable_from_best: overlapping,
        predicted_score: at.map(|s| s.mean_score),
        predicted_ci95: at.map(|s| (s.ci95_low, s.ci95_high)),
        score_gap: at.map(|s| best.mean_score - s.mean_score),
        size_gap: best.team_size.abs_diff(predicted),
        agree,
        summary,
        prediction,
    })
}

/// `verdict.md`: the verdict, the prediction and a row per team size.
pub fn verdict_markdown(grid: &Manifest, sizes: &[SizeSummary], v: &Verdict) -> String {
    let mut md = String::new();
    let _ = writeln!(md, "# Sweep verdict: {}\n", grid.config_stem);
    let _ = writeln!(md, "{}\n", v.summary);
    let _ = writeln!(
        md,
        "- prediction: optimum **{}** at threshold {} deg, from {}",
        v.prediction.optimal_team_size, v.prediction.threshold_deg, v.prediction.source
    );
    let _ = writeln!(
        md,
        "- measured best: **{}** ({:.0} %, {} {:.0}-{:.0} %); tied at the top: {:?}; \
         intervals overlapping the best's: {:?}",
        v.measured_best,
        100.0 * v.measured_best_score,
        INTERVAL,
        100.0 * v.measured_best_ci95.0,
        100.0 * v.measured_best_ci95.1,
        v.tied_best,
        v.indistinguishable_from_best
    );
    let _ = writeln!(
        md,
        "- {} seeds per size ({:?}), {} greedy runs per trained team (eval seed {})\n",
        grid.seeds.len(),
        grid.seeds,
        grid.eval_runs,
        grid.eval_seed
    );
    let ee: BTreeMap<usize, f64> = v.prediction.curve.iter().copied().collect();
    let _ = writeln!(
        md,
        "| team size | mean score | 95 % interval | seeds >= success_score | seed scores | EE (bits) |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|");
    for s in sizes {
        let seeds: Vec<String> = s
            .seed_scores
            .iter()
            .map(|x| format!("{:.0}", 100.0 * x))
            .collect();
        let _ = writeln!(
            md,
            "| {}{} | {:.0} % | {:.0}-{:.0} % | {} of {} | {} | {} |",
            s.team_size,
            if s.team_size == v.prediction.optimal_team_size {
                " (predicted)"
            } else if s.team_size == v.measured_best {
                " (best)"
            } else {
                ""
            },
            100.0 * s.mean_score,
            100.0 * s.ci95_low,
            100.0 * s.ci95_high,
            s.seeds_trained,
            s.seeds,
            seeds.join(" "),
            ee.get(&s.team_size)
                .map_or_else(|| "-".to_owned(), |b| format!("{b:.4}"))
        );
    }
    md
}

#[cfg(test)]
// In a test a panic is the failure report, so unwrapping is the point.
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::folder::tests::{cell, grid};
    use crate::folder::Cells;
    use crate::summary::summarise;

    fn prediction(optimum: usize) -> Prediction {
        Prediction {
            source: "predict report (measured threshold)".to_owned(),
            report_dir: "report".to_owned(),
            measured: true,
            threshold_deg: 10.0,
            optimal_team_size: optimum,
            curve: vec![(1, 1.5), (2, 2.0), (3, 1.75)],
        }
    }

    /// `grid` over `seeds` seeds, each team size scoring `scores[size - 1]` on every seed.
    fn judged(
        seeds: u64,
        scores: [f64; 3],
        optimum: usize,
    ) -> (Manifest, Vec<SizeSummary>, Verdict) {
        let grid = Manifest {
            seeds: (0..seeds).collect(),
            ..grid()
        };
        let cells: Cells = grid
            .cell_keys()
            .into_iter()
            .map(|(t, s)| ((t, s), cell(t, s, scores[t - 1])))
            .collect();
        let sizes = summarise(&grid, &cells);
        let v = verdict(&grid, &sizes, prediction(optimum)).unwrap();
        (grid, sizes, v)
    }

    #[test]
    fn a_prediction_at_the_best_size_agrees() {
        let (_, _, v) = judged(8, [0.25, 1.0, 0.5], 2);
        assert_eq!((v.measured_best, v.size_gap), (2, 0));
        assert_eq!(v.agree, Some(true));
        assert!(v.decisive);
        assert_eq!(v.score_gap, Some(0.0));
        assert!(
            v.summary.contains("AGREE within the 95 % intervals"),
            "{}",
            v.summary
        );
    }

    #[test]
    fn a_prediction_far_below_the_best_disagrees() {
        let (_, _, v) = judged(20, [0.0, 1.0, 1.0], 1);
        assert_eq!(v.tied_best, vec![2, 3]);
        assert_eq!(v.measured_best, 2);
        assert_eq!(v.indistinguishable_from_best, vec![2, 3]);
        assert_eq!(v.agree, Some(false));
        assert!(v.summary.contains("DISAGREE"), "{}", v.summary);
        assert!(
            v.summary.contains("(tied at the top: [2, 3])"),
            "{}",
            v.summary
        );
        assert!(
            v.summary.contains("1 size(s) and 100 score points"),
            "{}",
            v.summary
        );
    }

    #[test]
    fn few_seeds_or_an_unswept_optimum_decide_nothing() {
        let (_, _, v) = judged(3, [0.0, 1.0, 0.5], 2);
        assert!(!v.decisive);
        assert!(
            v.summary.contains("NOT DECISIVE: with 3 seed(s)"),
            "{}",
            v.summary
        );
        let (_, _, v) = judged(4, [0.0, 1.0, 0.5], 7);
        assert!(v.decisive);
        assert_eq!((v.agree, v.predicted_score), (None, None));
        assert!(
            v.summary.contains("predicted optimum 7 was not swept"),
            "{}",
            v.summary
        );
        let empty = Manifest {
            teams: Vec::new(),
            ..grid()
        };
        assert!(verdict(&empty, &[], prediction(1)).is_none());
    }

    #[test]
    fn the_markdown_has_a_row_per_size_marking_the_prediction_and_the_best() {
        let (grid, sizes, v) = judged(4, [0.25, 1.0, 0.5], 3);
        let md = verdict_markdown(&grid, &sizes, &v);
        assert!(md.starts_with("# Sweep verdict: tiny\n\n"), "{md}");
        assert!(md.contains("| 2 (best) | 100 % |"), "{md}");
        assert!(md.contains("| 3 (predicted) | 50 % |"), "{md}");
        assert!(md.contains("| 4 of 4 | 50 50 50 50 | 1.7500 |"), "{md}");
        assert!(
            md.contains("- 4 seeds per size ([0, 1, 2, 3]), 4 greedy runs"),
            "{md}"
        );
    }
}
