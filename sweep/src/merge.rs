//! Combining the folders of several shards of one sweep into one folder: their
//! manifests must agree, a cell found in two folders must hold the same result, and
//! the destination must not hold another sweep.

use std::path::{Path, PathBuf};

use anyhow::{anyhow, Context};

use crate::error::SweepError;
use crate::folder::{
    cell_file, manifest_difference, read_cells, read_json, write_json, Cell, Cells, Manifest,
    CELLS, MANIFEST,
};

/// The sweep a merge wrote: its grid and every cell found.
#[derive(Debug)]
pub struct Merged {
    /// The shards' common grid and settings.
    pub grid: Manifest,
    /// The cells found in any shard.
    pub cells: Cells,
}

/// Checks that `shards` are folders of one sweep, and writes their manifest and every
/// cell they hold into `out` (which may be one of them).
pub fn merge_shards(shards: &[PathBuf], out: &Path) -> Result<Merged, SweepError> {
    let grid = common_grid(shards)?;
    let cells = gather_cells(shards, &grid)?;
    if out.join(MANIFEST).exists() {
        let old: Manifest = read_json(&out.join(MANIFEST)).map_err(SweepError::BadInput)?;
        if let Some(field) = manifest_difference(&old, &grid) {
            return Err(SweepError::bad_input(anyhow!(
                "{} holds another sweep ({field} differs)",
                out.display()
            )));
        }
    }
    std::fs::create_dir_all(out.join(CELLS))
        .with_context(|| format!("creating {}", out.display()))?;
    write_json(&out.join(MANIFEST), &grid)?;
    for ((team, seed), cell) in &cells {
        write_json(&cell_file(out, *team, *seed), cell)?;
    }
    Ok(Merged { grid, cells })
}

/// The manifest every shard folder has, or the first setting two of them differ in.
fn common_grid(shards: &[PathBuf]) -> Result<Manifest, SweepError> {
    let mut grid: Option<(&PathBuf, Manifest)> = None;
    for dir in shards {
        let manifest: Manifest = read_json(&dir.join(MANIFEST))
            .with_context(|| format!("{} is not a sweep folder", dir.display()))
            .map_err(SweepError::BadInput)?;
        match &grid {
            None => grid = Some((dir, manifest)),
            Some((first, g)) => {
                if let Some(field) = manifest_difference(g, &manifest) {
                    return Err(SweepError::bad_input(anyhow!(
                        "{} and {} are not shards of one sweep: {field} differs",
                        first.display(),
                        dir.display()
                    )));
                }
            }
        }
    }
    grid.map(|(_, g)| g)
        .ok_or_else(|| SweepError::bad_input(anyhow!("no shard folder given")))
}

/// The cells of `grid` in any of `shards`; one found twice must hold the same result.
fn gather_cells(shards: &[PathBuf], grid: &Manifest) -> Result<Cells, SweepError> {
    let mut cells: std::collections::BTreeMap<(usize, u64), (&PathBuf, Cell)> = Default::default();
    for dir in shards {
        for (key, cell) in read_cells(dir, grid).map_err(SweepError::BadInput)? {
            if let Some((other, existing)) = cells.get(&key) {
                if !existing.same_result(&cell) {
                    return Err(SweepError::bad_input(anyhow!(
                        "team {} seed {}: {} and {} disagree",
                        key.0,
                        key.1,
                        other.display(),
                        dir.display()
                    )));
                }
                continue;
            }
            cells.insert(key, (dir, cell));
        }
    }
    Ok(cells.into_iter().map(|(k, (_, c))| (k, c)).collect())
}

#[cfg(test)]
// In a test a panic is the failure report, so unwrapping is the point.
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::folder::tests::{cell, grid};

    /// A shard folder of `grid` holding `cells`.
    fn shard(root: &Path, name: &str, grid: &Manifest, cells: &[Cell]) -> PathBuf {
        let dir = root.join(name);
        std::fs::create_dir_all(dir.join(CELLS)).unwrap();
        write_json(&dir.join(MANIFEST), grid).unwrap();
        for c in cells {
            write_json(&cell_file(&dir, c.team_size, c.seed), c).unwrap();
        }
        dir
    }

    #[test]
    fn shards_merge_into_one_folder() {
        let tmp = tempfile::tempdir().unwrap();
        let a = shard(
            tmp.path(),
            "a",
            &grid(),
            &[cell(1, 0, 0.5), cell(2, 1, 1.0)],
        );
        let b = shard(
            tmp.path(),
            "b",
            &grid(),
            &[cell(2, 1, 1.0), cell(3, 0, 0.0)],
        );
        let out = tmp.path().join("m");
        let merged = merge_shards(&[a, b], &out).unwrap();
        assert_eq!(merged.grid, grid());
        assert_eq!(merged.cells.len(), 3);
        assert_eq!(read_cells(&out, &grid()).unwrap(), merged.cells);
    }

    #[test]
    fn shards_of_other_sweeps_or_disagreeing_cells_are_refused() {
        let tmp = tempfile::tempdir().unwrap();
        let a = shard(tmp.path(), "a", &grid(), &[cell(1, 0, 0.5)]);
        let other = Manifest {
            eval_seed: 9,
            ..grid()
        };
        let b = shard(tmp.path(), "b", &other, &[]);
        let out = tmp.path().join("m");
        let err = merge_shards(&[a.clone(), b], &out).unwrap_err();
        assert!(err.is_bad_input());
        assert!(err.to_string().contains("--eval-seed differs"), "{err}");
        let c = shard(tmp.path(), "c", &grid(), &[cell(1, 0, 0.75)]);
        let err = merge_shards(&[a.clone(), c], &out).unwrap_err().to_string();
        assert!(
            err.contains("team 1 seed 0:") && err.contains("disagree"),
            "{err}"
        );
        assert!(!out.exists());
        let err = merge_shards(&[], &out).unwrap_err().to_string();
        assert_eq!(err, "no shard folder given");
        // Into a folder holding another sweep.
        let held = shard(tmp.path(), "held", &other, &[]);
        let err = merge_shards(&[a], &held).unwrap_err().to_string();
        assert!(
            err.contains("holds another sweep (--eval-seed differs)"),
            "{err}"
        );
    }
}
