//! Published scores to draw over the measured ones (`--reference`, e.g.
//! docs/results/authors_success_rate.csv): a CSV whose first column is the team size
//! and each further column one series of scores in 0..=1, named by its header (`_`
//! read as a space); `#` lines and blank lines are skipped, fields are trimmed and
//! quotes are plain characters, so that each line of the file is one row.

use std::path::Path;

use anyhow::{anyhow, bail, Context};
use boxpush_analyst::sweep_plot::SweepReference;
use serde::{Deserialize, Deserializer};

use crate::error::SweepError;

/// One row of a reference table: a team size, then one score per series.
#[derive(Debug, PartialEq, Deserialize)]
struct ReferenceRow(TeamSize, Vec<Score>);

/// A team size: a whole number >= 1.
#[derive(Debug, PartialEq)]
struct TeamSize(usize);

/// A score: a number in 0..=1.
#[derive(Debug, PartialEq)]
struct Score(f64);

impl<'de> Deserialize<'de> for TeamSize {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let text = String::deserialize(deserializer)?;
        let text = text.trim();
        text.parse()
            .ok()
            .filter(|&n| n >= 1)
            .map(TeamSize)
            .ok_or_else(|| {
                serde::de::Error::custom(format!("team size `{text}` is not a whole number >= 1"))
            })
    }
}

impl<'de> Deserialize<'de> for Score {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let text = String::deserialize(deserializer)?;
        let text = text.trim();
        text.parse()
            .ok()
            .filter(|v: &f64| (0.0..=1.0).contains(v))
            .map(Score)
            .ok_or_else(|| {
                serde::de::Error::custom(format!("score `{text}` is not a number in 0..1"))
            })
    }
}

/// Reads a `--reference` CSV (see the module docs) as one series per score column.
pub fn read_references(path: &Path) -> Result<Vec<SweepReference>, SweepError> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("--reference {}: cannot read", path.display()))
        .map_err(SweepError::BadInput)?;
    parse_references(&text)
        .map_err(|e| SweepError::BadInput(anyhow!("--reference {}{e}", path.display())))
}

/// The lines of `text` that are neither blank nor comments, with their line numbers.
fn table_lines(text: &str) -> Vec<(usize, &str)> {
    text.lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty() && !l.trim_start().starts_with('#'))
        .map(|(i, l)| (i + 1, l))
        .collect()
}

/// The series of a reference table; an error starts with `: ` or ` line N: `, for the
/// file's name to go before it.
fn parse_references(text: &str) -> anyhow::Result<Vec<SweepReference>> {
    let lines = table_lines(text);
    let table: Vec<&str> = lines.iter().map(|&(_, l)| l).collect();
    let table = table.join("\n");
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(true)
        .quoting(false)
        .flexible(true)
        .from_reader(table.as_bytes());
    let header = reader.headers().map_err(|e| anyhow!(": {e}"))?.clone();
    if header.is_empty() {
        bail!(": no header line");
    }
    let names: Vec<&str> = header.iter().map(str::trim).skip(1).collect();
    if names.is_empty() {
        bail!(": the header needs a team-size column and at least one series");
    }
    let mut series: Vec<SweepReference> = names
        .iter()
        .map(|n| SweepReference {
            label: n.replace('_', " "),
            points: Vec::new(),
        })
        .collect();
    // Without quoting, each record is one line: the k-th follows the header.
    for (record, &(line, _)) in reader.records().zip(lines.iter().skip(1)) {
        let record = record.map_err(|e| anyhow!(" line {line}: {e}"))?;
        if record.len() != header.len() {
            bail!(
                " line {line}: {} fields, the header has {}",
                record.len(),
                header.len()
            );
        }
        let ReferenceRow(team, scores) = record.deserialize(None).map_err(|e| match e.kind() {
            csv::ErrorKind::Deserialize { err, .. } => anyhow!(" line {line}: {}", err.kind()),
            _ => anyhow!(" line {line}: {e}"),
        })?;
        for (s, score) in series.iter_mut().zip(scores) {
            s.points.push((team.0, score.0));
        }
    }
    Ok(series)
}

#[cfg(test)]
// In a test a panic is the failure report, so unwrapping is the point.
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn err(text: &str) -> String {
        parse_references(text).unwrap_err().to_string()
    }

    #[test]
    fn columns_are_series_named_by_the_header() {
        let text = "# published\n\n  # indented comment\nagents, series_a ,b\n1,0.25, 0.5\r\n\
                    3,1,0\n";
        let series = parse_references(text).unwrap();
        assert_eq!(series.len(), 2);
        assert_eq!(series[0].label, "series a");
        assert_eq!(series[0].points, vec![(1, 0.25), (3, 1.0)]);
        assert_eq!(series[1].label, "b");
        assert_eq!(series[1].points, vec![(1, 0.5), (3, 0.0)]);
    }

    #[test]
    fn a_bad_row_is_named_by_its_line_in_the_file() {
        assert_eq!(
            err("agents,published\n1,0.3\n# gap\n2,1.7\n"),
            " line 4: score `1.7` is not a number in 0..1"
        );
        assert_eq!(
            err("agents,a,b\n1,0.3\n"),
            " line 2: 2 fields, the header has 3"
        );
        assert_eq!(
            err("agents,a\n0,0.3\n"),
            " line 2: team size `0` is not a whole number >= 1"
        );
        assert_eq!(
            err("agents,a\n\"1\",0.3\n"),
            " line 2: team size `\"1\"` is not a whole number >= 1"
        );
    }

    #[test]
    fn a_header_without_series_is_refused() {
        assert_eq!(err("# only\n\n"), ": no header line");
        assert_eq!(
            err("agents\n1\n"),
            ": the header needs a team-size column and at least one series"
        );
    }

    #[test]
    fn errors_name_the_flag_and_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("ref.csv");
        std::fs::write(&path, "agents,a\n1,2\n").unwrap();
        let e = read_references(&path).unwrap_err();
        assert!(e.is_bad_input());
        let want = format!("--reference {} line 2: score `2`", path.display());
        assert!(e.to_string().starts_with(&want), "{e}");
        let e = read_references(&dir.path().join("none.csv")).unwrap_err();
        assert!(e.to_string().contains("none.csv: cannot read"), "{e}");
    }
}
