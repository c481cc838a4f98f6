//! Files the analyst writes: the entropy CSV here, and the shared way every
//! output (CSV or PNG) reaches disk.
//!
//! Outputs go through `boxpush_files`: a reader (or a crashed run) only ever
//! sees the old file or the complete new one, never half a table.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use boxpush_files::AtomicWriteError;

use crate::entropy::EntropyTable;

/// Header line of the entropy CSV.
pub const ENTROPY_CSV_HEADER: &str = "team_size,total_entropy_bits,effective_entropy_bits,\
                                      mc_effective_entropy_bits,mc_standard_error_bits";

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

/// Writes `table` as CSV with the columns of `ENTROPY_CSV_HEADER`, one row
/// per team size in ascending order, atomically (see the module docs).
///
/// Numbers are written with Rust's shortest round-trip formatting, so
/// parsing a field back as `f64` gives exactly the value in the table.
pub fn write_entropy_csv(table: &EntropyTable, path: &Path) -> Result<(), OutputError> {
    write_atomically(path, "", |temp| {
        let mut out = BufWriter::new(File::create(temp)?);
        writeln!(out, "{ENTROPY_CSV_HEADER}")?;
        for row in table.rows() {
            writeln!(
                out,
                "{},{},{},{},{}",
                row.team_size,
                row.total_entropy_bits,
                row.effective_entropy_bits,
                row.mc_effective_entropy_bits,
                row.mc_standard_error_bits
            )?;
        }
        out.flush()?;
        Ok(())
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
