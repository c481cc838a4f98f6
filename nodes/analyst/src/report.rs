//! Files the analyst writes: the entropy CSV here (one row type, [`EntropyCsvRow`],
//! which `boxpush sweep` reads back), and the shared way every output (CSV or PNG)
//! reaches disk.
//!
//! Outputs go through `boxpush_files`: a reader (or a crashed run) only ever
//! sees the old file or the complete new one, never half a table.

use std::path::{Path, PathBuf};

use boxpush_files::AtomicWriteError;
use serde::{Deserialize, Serialize};

use crate::entropy::{EntropyRow, EntropyTable};

/// Header line of the entropy CSV: the field names of [`EntropyCsvRow`].
pub const ENTROPY_CSV_HEADER: &str = "team_size,total_entropy_bits,effective_entropy_bits,\
                                      mc_effective_entropy_bits,mc_standard_error_bits";

/// The entropy CSV's file name.
pub const ENTROPY_CSV: &str = "entropy.csv";

/// One row of `entropy.csv`: one team size's entropies, in bits. The analyst writes it
/// ([`write_entropy_csv`]); `boxpush sweep --predict-report` reads it back
/// (`boxpush_files::csv::read_csv`), so a renamed column fails naming the file and column.
///
/// Numbers are written in Rust's shortest round-trip form, so reading a field back as
/// `f64` gives exactly the value in the table.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct EntropyCsvRow {
    /// Team size n.
    pub team_size: usize,
    /// Exact total entropy H(n).
    #[serde(serialize_with = "boxpush_files::csv::shortest")]
    pub total_entropy_bits: f64,
    /// Exact effective entropy EE(n).
    #[serde(serialize_with = "boxpush_files::csv::shortest")]
    pub effective_entropy_bits: f64,
    /// Monte Carlo plug-in estimate of EE(n).
    #[serde(serialize_with = "boxpush_files::csv::shortest")]
    pub mc_effective_entropy_bits: f64,
    /// Delta-method standard error of the Monte Carlo estimate.
    #[serde(serialize_with = "boxpush_files::csv::shortest")]
    pub mc_standard_error_bits: f64,
}

impl From<&EntropyRow> for EntropyCsvRow {
    fn from(row: &EntropyRow) -> Self {
        Self {
            team_size: row.team_size,
            total_entropy_bits: row.total_entropy_bits,
            effective_entropy_bits: row.effective_entropy_bits,
            mc_effective_entropy_bits: row.mc_effective_entropy_bits,
            mc_standard_error_bits: row.mc_standard_error_bits,
        }
    }
}

/// Why an output file could not be written. Every variant names the file.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum OutputError {
    /// Creating, writing, syncing or renaming a file failed.
    #[error("could not write {}: {source}", path.display())]
    Io {
        /// The file that could not be written (its temporary file lives
        /// beside it and is gone by the time this error is seen).
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// The destination has no file name to write to (for example `..`).
    #[error("cannot write to {}: the path has no file name", path.display())]
    NoFileName {
        /// The rejected path.
        path: PathBuf,
    },
    /// Plotters failed to draw or encode the image.
    #[error("could not draw {}: {message}", path.display())]
    Plot {
        /// The image being drawn.
        path: PathBuf,
        /// Plotters' error, as text (its error type is generic over the
        /// backend, which would leak into this enum otherwise).
        message: String,
    },
    /// The picture asked for cannot be drawn from the given data.
    #[error("cannot draw {}: {reason}", path.display())]
    InvalidDrawing {
        /// The image that was not drawn.
        path: PathBuf,
        /// What is wrong with the data.
        reason: String,
    },
}

/// How the body of an atomic write failed; `write_atomically` turns it into
/// an `OutputError` naming the destination, which is the path the caller
/// knows, rather than the temporary file it never asked for.
pub(crate) enum WriteFailure {
    /// An I/O error while writing the temporary file.
    Io(std::io::Error),
    /// Plotters' error, as text.
    Plot(String),
}

impl From<std::io::Error> for WriteFailure {
    fn from(e: std::io::Error) -> Self {
        Self::Io(e)
    }
}

/// Writes `path` atomically through [`boxpush_files::write_with`]: `write` fills a
/// temporary file beside it (ending in `suffix`), which is then synced and renamed over
/// `path`. On any failure the temporary file is removed and `path` is left as it was.
pub(crate) fn write_atomically<F>(path: &Path, suffix: &str, write: F) -> Result<(), OutputError>
where
    F: FnOnce(&Path) -> Result<(), WriteFailure>,
{
    boxpush_files::write_with(path, suffix, write).map_err(|err| match err {
        AtomicWriteError::NoFileName { path } => OutputError::NoFileName { path },
        AtomicWriteError::Io { path, source }
        | AtomicWriteError::Write {
            path,
            source: WriteFailure::Io(source),
        } => OutputError::Io { path, source },
        AtomicWriteError::Write {
            path,
            source: WriteFailure::Plot(message),
        } => OutputError::Plot { path, message },
    })
}

/// Writes `bytes` to `path` atomically, an [`OutputError`] naming it if that fails.
pub(crate) fn write_bytes_atomically(path: &Path, bytes: &[u8]) -> Result<(), OutputError> {
    write_atomically(path, "", |temp| {
        std::fs::write(temp, bytes)?;
        Ok(())
    })
}

/// Writes `table` as CSV, one [`EntropyCsvRow`] per team size in ascending order,
/// atomically (see the module docs).
pub fn write_entropy_csv(table: &EntropyTable, path: &Path) -> Result<(), OutputError> {
    let rows: Vec<EntropyCsvRow> = table.rows().iter().map(EntropyCsvRow::from).collect();
    boxpush_files::csv::write_csv(path, &rows).map_err(|err| match err {
        AtomicWriteError::NoFileName { path } => OutputError::NoFileName { path },
        AtomicWriteError::Io { path, source } => OutputError::Io { path, source },
        // Rows of numbers always serialize; should one not, say so as a write failure.
        AtomicWriteError::Write { path, source } => OutputError::Io {
            path,
            source: std::io::Error::other(source),
        },
    })
}

#[cfg(test)]
// In a test a panic is the failure report, so unwrapping is the point.
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::entropy::EntropyTableParams;

    fn dir_entries(dir: &Path) -> Vec<String> {
        let mut names: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        names
    }

    #[test]
    fn csv_round_trips_and_leaves_no_temp_file() {
        let params = EntropyTableParams {
            samples: 2000,
            max_team: 12,
            ..EntropyTableParams::default()
        };
        let table = EntropyTable::compute(&params).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("entropy.csv");
        write_entropy_csv(&table, &path).unwrap();
        assert_eq!(dir_entries(dir.path()), vec!["entropy.csv".to_string()]);

        let text = std::fs::read_to_string(&path).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), params.max_team + 1);
        assert_eq!(
            lines[0],
            "team_size,total_entropy_bits,effective_entropy_bits,\
             mc_effective_entropy_bits,mc_standard_error_bits"
        );
        for (line, row) in lines[1..].iter().zip(table.rows()) {
            let fields: Vec<&str> = line.split(',').collect();
            assert_eq!(fields.len(), 5);
            assert_eq!(fields[0].parse::<usize>().unwrap(), row.team_size);
            let numbers: Vec<f64> = fields[1..].iter().map(|f| f.parse().unwrap()).collect();
            assert_eq!(
                numbers,
                vec![
                    row.total_entropy_bits,
                    row.effective_entropy_bits,
                    row.mc_effective_entropy_bits,
                    row.mc_standard_error_bits
                ]
            );
        }

        // Overwriting replaces the file rather than appending to it.
        write_entropy_csv(&table, &path).unwrap();
        assert_eq!(std::fs::read_to_string(&path).unwrap(), text);
    }

    #[test]
    fn the_header_is_the_row_types_and_the_rows_read_back_to_the_same_bits() {
        let header = boxpush_files::csv::header_line::<EntropyCsvRow>().unwrap();
        assert_eq!(header, format!("{ENTROPY_CSV_HEADER}\n").into_bytes());
        let table = EntropyTable::compute(&EntropyTableParams {
            samples: 500,
            max_team: 6,
            ..EntropyTableParams::default()
        })
        .unwrap();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(ENTROPY_CSV);
        write_entropy_csv(&table, &path).unwrap();
        let rows: Vec<EntropyCsvRow> = boxpush_files::csv::read_csv(&path).unwrap();
        let want: Vec<EntropyCsvRow> = table.rows().iter().map(EntropyCsvRow::from).collect();
        assert_eq!(rows, want);
    }

    #[test]
    fn a_renamed_column_fails_naming_the_file_and_the_column() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(ENTROPY_CSV);
        std::fs::write(
            &path,
            "team_size,total_entropy_bits,effective_entropy,mc_effective_entropy_bits,\
             mc_standard_error_bits\n1,1,1,1,0\n",
        )
        .unwrap();
        let err = boxpush_files::csv::read_csv::<EntropyCsvRow>(&path)
            .unwrap_err()
            .to_string();
        assert!(err.starts_with(&path.display().to_string()), "{err}");
        assert!(
            err.contains("missing field `effective_entropy_bits`"),
            "{err}"
        );
    }

    #[test]
    fn csv_errors_name_the_path() {
        let table = EntropyTable::compute(&EntropyTableParams {
            samples: 1,
            ..EntropyTableParams::default()
        })
        .unwrap();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("missing").join("entropy.csv");
        let err = write_entropy_csv(&table, &path).unwrap_err();
        assert!(matches!(err, OutputError::Io { .. }));
        assert!(err.to_string().contains("missing"), "{err}");
        assert!(dir_entries(dir.path()).is_empty());

        let err = write_entropy_csv(&table, Path::new("..")).unwrap_err();
        assert!(matches!(err, OutputError::NoFileName { .. }), "{err}");
        assert!(err.to_string().contains(".."), "{err}");
    }
}
