//! `report.md`: the prediction for a reader, from predict.json's and report.json's
//! numbers (quoted as the files write them).

use boxpush_analyst::action_map::MagnitudeCount;
use boxpush_analyst::analysis::{action_map_file_name, EFFECTIVE_ENTROPY_PNG};
use boxpush_analyst::ReportFile;

use crate::summary::{spread_line, PredictSummary};

/// report.md for the config `stem`.
pub fn report_markdown(stem: &str, s: &PredictSummary, report: &ReportFile) -> String {
    let mut md = String::new();
    let kept: Vec<String> = s.kept_seeds.iter().map(u64::to_string).collect();
    let rule = &report.threshold_rule;
    md.push_str(&format!("# Predicted optimal team size: {stem}\n\n"));
    let (Some(optimum), Some(threshold_deg), Some(threshold_units)) =
        (s.optimal_team_size, s.threshold_deg, s.threshold_units)
    else {
        md.push_str(&format!(
            "- **No optimal team size predicted: {}.** The rule names a threshold only from \
             enough runs that a rotation no run showed can be told from one beyond the limit \
             (`min_count_per_run` {} a run); with fewer, no effective entropy is computed.\n",
            s.threshold_statement,
            json_number(rule.min_count_per_run)
        ));
        push_counts(&mut md, report, |row| {
            rule.rates
                .get(row.magnitude_units.saturating_sub(1) as usize)
                .map_or(String::new(), |r| r.verdict.words().to_owned())
        });
        return md;
    };
    md.push_str(&format!(
        "- **Predicted optimal team size: {optimum}**, the argmax of effective entropy under \
         the measured threshold; {}.\n",
        spread_line(s.stability.as_ref(), report, optimum)
    ));
    md.push_str(&format!(
        "- **Rotation threshold measured from the runs: {threshold_deg} deg** \
         ({threshold_units} units), the largest magnitude with at least {} applied rotations \
         inside the learning region (`min_count_per_run` {} x {} runs); every larger one has \
         fewer ({} units: {}). {}.\n",
        json_number(rule.limit),
        json_number(rule.min_count_per_run),
        s.runs_counted,
        rule.first_beyond_units,
        rule.first_beyond_inside,
        report
            .threshold_range_note
            .as_deref()
            .unwrap_or("The 95 % intervals on the per-run rates allow no other threshold")
    ));
    md.push_str(&format!(
        "- **The paper** (Ji & Jin 2024) reports a threshold of 15 deg and an optimum of 5 \
         for strong agents (5 deg a push), 10 deg and 8-9 for weak ones (2.5 deg). This \
         config's `paper_threshold_deg`, {} deg, gives an optimum of {} with the same \
         entropy calculation.\n",
        s.paper_threshold_deg, s.optimum_at_paper_threshold
    ));
    md.push_str(&format!(
        "- **Data**: a team of {} trained on {} seeds ({} episodes each); seeds {} met \
         `trainer.success_score` = {}; each ran {} greedy episodes through the ROS 2 node set; \
         {} distinct runs counted ({} episodes were exact repeats of a run of their seed and \
         count once).\n",
        s.team_size,
        s.seeds_trained,
        s.training_episodes,
        kept.join(", "),
        s.success_score,
        s.episodes_per_seed,
        s.runs_counted,
        s.repeats_folded
    ));
    md.push_str(&format!(
        "- **Time**: {:.0} s in all: training {:.0} s, node-set runs {:.0} s, analysis {:.0} \
         s.\n\n",
        s.phase_seconds.total, s.phase_seconds.train, s.phase_seconds.run, s.phase_seconds.analyse
    ));

    md.push_str("## Effective entropy\n\n");
    md.push_str(&format!(
        "![effective entropy]({EFFECTIVE_ENTROPY_PNG})\n\n"
    ));
    md.push_str("| team size | effective entropy (bits) | total entropy (bits) |\n|---|---|---|\n");
    if let Some(entropy) = &report.entropy_report {
        for row in &entropy.rows {
            let bold = u64::from(row.team_size) == optimum;
            let ee = format!("{:.4}", row.effective_entropy_bits);
            md.push_str(&format!(
                "| {} | {} | {:.4} |\n",
                row.team_size,
                if bold { format!("**{ee}**") } else { ee },
                row.total_entropy_bits
            ));
        }
    }

    push_counts(&mut md, report, |row| {
        if u64::from(row.magnitude_units) <= threshold_units {
            "within".to_owned()
        } else {
            "beyond".to_owned()
        }
    });
    md
}

/// The counts table (its last column from `verdict`), the action maps and the closing line.
fn push_counts(md: &mut String, report: &ReportFile, verdict: impl Fn(&MagnitudeCount) -> String) {
    md.push_str("\n## Counts per rotation magnitude\n\n");
    md.push_str(
        "Applied rotations over the counted runs, by where the box centre was when it \
         turned.\n\n| units | degrees | inside the learning region | outside | |\n\
         |---|---|---|---|---|\n",
    );
    for row in &report.counts.rows {
        md.push_str(&format!(
            "| {} | {} | {} | {} | {} |\n",
            row.magnitude_units,
            json_number(row.degrees),
            row.inside,
            row.outside,
            verdict(row)
        ));
    }

    md.push_str("\n## Action maps\n\n");
    md.push_str(
        "Box centres where the team turned the box by each magnitude; the effective learning \
         region outlined (`analyst.action_map.learning_region`).\n\n",
    );
    for units in 1..=report.counts.largest_applied_units {
        let file = action_map_file_name(units);
        md.push_str(&format!("![{units} units]({file})\n"));
    }
    if !report.threshold_determined {
        md.push_str(
            "\nEvery number is in `predict.json` and `report.json` beside this file (the \
             rule's reading and the 95 % interval of each magnitude's rate per run under \
             `threshold_rule`); the counts in `action_map_counts.csv`.\n",
        );
        return;
    }
    md.push_str(
        "\nEvery number is in `predict.json` and `report.json` beside this file; the counts \
         in `action_map_counts.csv`, the entropy table in `entropy.csv`, the bootstrap's \
         tallies in `bootstrap.json`.\n",
    );
}

/// `x` as report.json writes it (serde_json: `5.0`, not Rust's `5`), so report.md quotes
/// the file's numbers exactly.
fn json_number(x: f64) -> String {
    serde_json::to_string(&x).unwrap_or_else(|_| x.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::summary::PhaseSeconds;

    /// A real run's report.json (strong, 10 seeds, too few runs for a threshold) and the
    /// report.md predict wrote from it.
    const REPORT_JSON: &str = include_str!("testdata/undetermined_report.json");
    const REPORT_MD: &str = include_str!("testdata/undetermined_report.md");

    fn summary_of(report: &ReportFile) -> PredictSummary {
        PredictSummary {
            config: "config/strong.yaml".into(),
            team_size: 10,
            seeds_trained: 10,
            training_episodes: 8000,
            success_score: 1.0,
            seeds: Vec::new(),
            kept_seeds: (0..10).collect(),
            episodes_per_seed: 5,
            runs_counted: report.counts.episodes_counted,
            repeats_folded: report.counts.repeats_folded,
            threshold_determined: false,
            threshold_statement: report.threshold_statement.clone(),
            threshold_deg: None,
            threshold_units: None,
            optimal_team_size: None,
            bootstrap: serde_json::Value::Null,
            stability: None,
            paper_threshold_deg: 15.0,
            optimum_at_paper_threshold: 5,
            phase_seconds: PhaseSeconds::default(),
        }
    }

    #[test]
    fn an_undetermined_threshold_gives_the_report_predict_has_always_written() {
        let report: ReportFile = serde_json::from_str(REPORT_JSON).expect("report.json");
        let md = report_markdown("strong", &summary_of(&report), &report);
        assert_eq!(md, REPORT_MD);
    }

    #[test]
    fn numbers_are_quoted_as_the_json_writes_them() {
        assert_eq!(json_number(5.0), "5.0");
        assert_eq!(json_number(0.25), "0.25");
    }
}
