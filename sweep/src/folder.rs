//! The files of a sweep folder that later runs read back: the manifest (`sweep.json`)
//! and one JSON file per finished cell, and how two folders' settings are compared.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context};
use serde::{Deserialize, Serialize};

/// The manifest's file name.
pub const MANIFEST: &str = "sweep.json";
/// Layout version of a sweep folder.
pub const FORMAT: u32 = 1;
/// The folder of the finished cells.
pub const CELLS: &str = "cells";

/// The grid and settings of a sweep folder (`sweep.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// Layout version of the folder.
    pub format: u32,
    /// Stem of the config file (names run folders and the default predict report).
    pub config_stem: String,
    /// The resolved config every cell trains with (its trainer.team_size is
    /// replaced by the cell's).
    pub config_yaml: String,
    /// Team sizes, ascending.
    pub teams: Vec<usize>,
    /// Seeds, ascending.
    pub seeds: Vec<u64>,
    /// Greedy runs per trained team.
    pub eval_runs: u32,
    /// Seed of the evaluation's initial regions.
    pub eval_seed: u64,
}

impl Manifest {
    /// Every cell of the grid, team-major (the order shards count in).
    pub fn cell_keys(&self) -> Vec<(usize, u64)> {
        self.teams
            .iter()
            .flat_map(|&t| self.seeds.iter().map(move |&s| (t, s)))
            .collect()
    }

    /// The cells of the grid that `cells` lacks, team-major.
    pub fn missing(&self, cells: &Cells) -> Vec<(usize, u64)> {
        self.cell_keys()
            .into_iter()
            .filter(|key| !cells.contains_key(key))
            .collect()
    }
}

/// One finished cell (`cells/team<N>__seed<S>.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Cell {
    /// Team size.
    pub team_size: usize,
    /// Training seed.
    pub seed: u64,
    /// Greedy runs scored.
    pub runs: u32,
    /// Greedy runs that reached the goal.
    pub successes: u32,
    /// Share of the greedy runs that reached the goal.
    pub score: f64,
    /// Score at least the config's trainer.success_score.
    pub trained: bool,
    /// Training episodes run.
    pub episodes: usize,
    /// Share of the last 100 training episodes that reached the goal.
    pub last100_success: f64,
    /// Gradient steps of the training.
    pub gradient_steps: u64,
    /// Seconds of training (over all sessions of a resumed cell).
    pub train_secs: f64,
    /// Seconds of the greedy evaluation.
    pub eval_secs: f64,
    /// CPU seconds of the training thread in the session that finished the
    /// cell (Linux `/proc/thread-self/schedstat`; 0 where unreadable): with
    /// other work on the machine, wall seconds overstate the cost, this does not.
    #[serde(default)]
    pub train_cpu_secs: f64,
}

impl Cell {
    /// Everything but the times, which differ from run to run.
    pub fn same_result(&self, other: &Cell) -> bool {
        let strip = |c: &Cell| Cell {
            train_secs: 0.0,
            eval_secs: 0.0,
            train_cpu_secs: 0.0,
            ..c.clone()
        };
        strip(self) == strip(other)
    }
}

/// A folder's cells by (team size, seed).
pub type Cells = BTreeMap<(usize, u64), Cell>;

/// Where the cell (team, seed) of the sweep in `dir` is kept.
pub fn cell_file(dir: &Path, team: usize, seed: u64) -> PathBuf {
    dir.join(CELLS)
        .join(format!("team{team:03}__seed{seed}.json"))
}

/// A sweep file (manifest or cell) as its type; errors name the file and the field.
pub(crate) fn read_json<T: for<'de> Deserialize<'de>>(path: &Path) -> anyhow::Result<T> {
    boxpush_files::read_json(path)
        .with_context(|| format!("{} is not a sweep file", path.display()))
}

/// `value` as pretty JSON with a final newline, written atomically.
pub(crate) fn write_json<T: Serialize>(path: &Path, value: &T) -> anyhow::Result<()> {
    let mut text = serde_json::to_string_pretty(value).context("serialising")?;
    text.push('\n');
    boxpush_files::write_bytes(path, text.as_bytes())
        .with_context(|| format!("writing {}", path.display()))
}

/// The cells of `grid` found in `dir`, by (team, seed).
pub fn read_cells(dir: &Path, grid: &Manifest) -> anyhow::Result<Cells> {
    let mut cells = BTreeMap::new();
    for (team, seed) in grid.cell_keys() {
        let path = cell_file(dir, team, seed);
        if !path.exists() {
            continue;
        }
        let cell: Cell = read_json(&path)?;
        if (cell.team_size, cell.seed) != (team, seed) || cell.runs != grid.eval_runs {
            bail!(
                "{} does not hold team {team}, seed {seed} with {} evaluation runs",
                path.display(),
                grid.eval_runs
            );
        }
        cells.insert((team, seed), cell);
    }
    Ok(cells)
}

/// Names the first field in which two manifests differ.
pub fn manifest_difference(a: &Manifest, b: &Manifest) -> Option<&'static str> {
    if a.format != b.format {
        Some("the folder format")
    } else if a.config_yaml != b.config_yaml {
        Some("the config (or --episodes)")
    } else if a.teams != b.teams {
        Some("--teams")
    } else if a.seeds != b.seeds {
        Some("--seeds")
    } else if a.eval_runs != b.eval_runs {
        Some("--eval-runs")
    } else if a.eval_seed != b.eval_seed {
        Some("--eval-seed")
    } else if a.config_stem != b.config_stem {
        Some("the config file's name")
    } else {
        None
    }
}

#[cfg(test)]
// In a test a panic is the failure report, so unwrapping is the point.
#[allow(clippy::unwrap_used)]
pub(crate) mod tests {
    use super::*;

    /// A grid of team sizes 1..=3 over seeds 0 and 1.
    pub(crate) fn grid() -> Manifest {
        Manifest {
            format: FORMAT,
            config_stem: "tiny".to_owned(),
            config_yaml: "config: 1\n".to_owned(),
            teams: vec![1, 2, 3],
            seeds: vec![0, 1],
            eval_runs: 4,
            eval_seed: 0,
        }
    }

    /// A finished cell with `score`, trained when it is at least a half.
    pub(crate) fn cell(team_size: usize, seed: u64, score: f64) -> Cell {
        Cell {
            team_size,
            seed,
            runs: 4,
            successes: (score * 4.0) as u32,
            score,
            trained: score >= 0.5,
            episodes: 6,
            last100_success: 0.5,
            gradient_steps: 12,
            train_secs: 1.25,
            eval_secs: 0.5,
            train_cpu_secs: 1.0,
        }
    }

    #[test]
    fn the_first_differing_setting_is_named() {
        let a = grid();
        assert_eq!(manifest_difference(&a, &a.clone()), None);
        let b = Manifest {
            eval_seed: 3,
            ..a.clone()
        };
        assert_eq!(manifest_difference(&a, &b), Some("--eval-seed"));
        let c = Manifest {
            teams: vec![1],
            eval_seed: 3,
            ..a.clone()
        };
        assert_eq!(manifest_difference(&a, &c), Some("--teams"));
        let d = Manifest {
            config_yaml: String::new(),
            config_stem: "other".to_owned(),
            ..a.clone()
        };
        assert_eq!(
            manifest_difference(&a, &d),
            Some("the config (or --episodes)")
        );
        let e = Manifest {
            config_stem: "other".to_owned(),
            ..a
        };
        assert_eq!(
            manifest_difference(&grid(), &e),
            Some("the config file's name")
        );
    }

    #[test]
    fn times_do_not_make_cells_differ() {
        let a = cell(2, 1, 0.75);
        let b = Cell {
            train_secs: 9.0,
            eval_secs: 9.0,
            train_cpu_secs: 9.0,
            ..a.clone()
        };
        assert!(a.same_result(&b));
        assert!(!a.same_result(&Cell { score: 0.5, ..b }));
    }

    #[test]
    fn cells_are_read_back_and_a_wrong_one_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::create_dir_all(dir.path().join(CELLS)).unwrap();
        let grid = grid();
        write_json(&cell_file(dir.path(), 2, 1), &cell(2, 1, 0.75)).unwrap();
        let cells = read_cells(dir.path(), &grid).unwrap();
        assert_eq!(cells.keys().copied().collect::<Vec<_>>(), vec![(2, 1)]);
        assert_eq!(grid.missing(&cells).len(), 5);
        assert_eq!(grid.cell_keys()[1], (1, 1));
        write_json(&cell_file(dir.path(), 3, 0), &cell(2, 0, 0.75)).unwrap();
        let err = read_cells(dir.path(), &grid).unwrap_err().to_string();
        assert!(err.contains("does not hold team 3, seed 0"), "{err}");
    }

    #[test]
    fn a_cell_with_a_missing_field_names_the_file_and_the_field() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("cell.json");
        let mut json = serde_json::to_value(cell(1, 0, 1.0)).unwrap();
        json.as_object_mut().unwrap().remove("successes");
        std::fs::write(&path, json.to_string()).unwrap();
        let err = format!("{:#}", read_json::<Cell>(&path).unwrap_err());
        assert!(err.contains("cell.json"), "{err}");
        assert!(err.contains("successes"), "{err}");
    }
}
