//! Tables one phase writes and another reads (`entropy.csv`, the sweep's `summary.csv`,
//! a step log), each one serde row type, written and read with the `csv` crate. A
//! missing or renamed column, or a field that does not parse, is an error naming the
//! file, the line and the column, never a silent default.
//!
//! Numbers keep the look the files have always had: `csv` writes an `f64` through
//! `ryu` (`1.0`), but our tables were written with Rust's `Display` (`1`), which is
//! also the shortest text that reads back to the same bits. A row field that must keep
//! that look says `#[serde(serialize_with = "boxpush_files::csv::shortest")]`; a
//! flag written as `0`/`1` says `#[serde(with = "boxpush_files::csv::digit")]`.

use std::path::{Path, PathBuf};

use serde::de::DeserializeOwned;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

use crate::AtomicWriteError;

/// Why a CSV file could not be read as rows of the type asked for.
#[derive(Debug, thiserror::Error)]
pub enum ReadCsvError {
    /// The file could not be read.
    #[error("cannot read {}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// The file is not a table of that row type.
    #[error("{}: {reason}", path.display())]
    Invalid {
        /// The file.
        path: PathBuf,
        /// What is wrong and where, e.g. "line 3, column `score`: invalid float literal".
        reason: String,
    },
}

/// Reads `path` as a CSV table with a header line, one `T` per row; columns are matched
/// to `T`'s fields by name.
pub fn read_csv<T: DeserializeOwned>(path: &Path) -> Result<Vec<T>, ReadCsvError> {
    let bytes = std::fs::read(path).map_err(|source| ReadCsvError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse_csv(&bytes).map_err(|reason| ReadCsvError::Invalid {
        path: path.to_path_buf(),
        reason,
    })
}

/// Parses CSV text with a header line into rows of `T`; the error says where
/// (line and column name) and what is wrong, for the caller to prefix with the source.
pub fn parse_csv<T: DeserializeOwned>(bytes: &[u8]) -> Result<Vec<T>, String> {
    let mut reader = ::csv::ReaderBuilder::new()
        .has_headers(true)
        .from_reader(bytes);
    let headers = reader.headers().map_err(describe_plain)?.clone();
    if headers.is_empty() || headers.iter().all(str::is_empty) {
        return Err("no header line".to_owned());
    }
    reader
        .deserialize()
        .map(|row| row.map_err(|e| describe(&e, &headers)))
        .collect()
}

fn describe_plain(err: ::csv::Error) -> String {
    describe(&err, &::csv::StringRecord::new())
}

fn describe(err: &::csv::Error, headers: &::csv::StringRecord) -> String {
    let line = err
        .position()
        .map_or_else(String::new, |p| format!("line {}", p.line()));
    match err.kind() {
        ::csv::ErrorKind::Deserialize { err, .. } => {
            let column = err
                .field()
                .and_then(|i| headers.get(i as usize))
                .map_or_else(String::new, |name| format!(", column `{name}`"));
            format!("{line}{column}: {}", err.kind())
        }
        ::csv::ErrorKind::UnequalLengths {
            expected_len, len, ..
        } => format!("{line}: {len} fields where the header has {expected_len}"),
        _ if line.is_empty() => err.to_string(),
        _ => format!("{line}: {err}"),
    }
}

/// Writes `rows` to `path` as CSV with a header line (the field names of `T`, written
/// even when there are no rows), atomically (see the crate docs).
pub fn write_csv<T: Serialize + Default>(
    path: &Path,
    rows: &[T],
) -> Result<(), AtomicWriteError<::csv::Error>> {
    let bytes = to_csv(rows).map_err(|source| AtomicWriteError::Write {
        path: path.to_path_buf(),
        source,
    })?;
    crate::write_bytes(path, &bytes).map_err(|e| match e {
        AtomicWriteError::NoFileName { path } => AtomicWriteError::NoFileName { path },
        AtomicWriteError::Io { path, source } | AtomicWriteError::Write { path, source } => {
            AtomicWriteError::Io { path, source }
        }
    })
}

/// `rows` as CSV text with a header line, each record ending in `\n`.
pub fn to_csv<T: Serialize + Default>(rows: &[T]) -> Result<Vec<u8>, ::csv::Error> {
    let mut out = header_line::<T>()?;
    let mut writer = ::csv::WriterBuilder::new()
        .has_headers(false)
        .terminator(::csv::Terminator::Any(b'\n'))
        .from_writer(&mut out);
    for row in rows {
        writer.serialize(row)?;
    }
    writer.flush()?;
    drop(writer);
    Ok(out)
}

/// The header line of a table of `T`: its field names, from a default row, so that a
/// table with no rows still says what its columns are.
pub fn header_line<T: Serialize + Default>() -> Result<Vec<u8>, ::csv::Error> {
    let mut probe = ::csv::WriterBuilder::new()
        .has_headers(true)
        .terminator(::csv::Terminator::Any(b'\n'))
        .from_writer(Vec::new());
    probe.serialize(T::default())?;
    let bytes = probe
        .into_inner()
        .map_err(|e| ::csv::Error::from(e.into_error()))?;
    let end = bytes
        .iter()
        .position(|&b| b == b'\n')
        .map_or(bytes.len(), |i| i + 1);
    Ok(bytes[..end].to_vec())
}

/// Serializes an `f64` as Rust's `Display` writes it: the shortest text that reads back
/// to the same bits, without a trailing `.0` (`1`, `0.25`, `NaN`).
pub fn shortest<S: Serializer>(value: &f64, serializer: S) -> Result<S::Ok, S::Error> {
    serializer.collect_str(value)
}

/// Serializes an optional `f64` as [`shortest`] does, `None` as an empty field.
pub fn shortest_or_empty<S: Serializer>(
    value: &Option<f64>,
    serializer: S,
) -> Result<S::Ok, S::Error> {
    match value {
        Some(v) => serializer.collect_str(v),
        None => serializer.serialize_str(""),
    }
}

/// A flag written as `0` or `1` (and read back only from those).
pub mod digit {
    use super::{Deserialize, Deserializer, Serializer};

    /// Writes `false` as `0`, `true` as `1`.
    pub fn serialize<S: Serializer>(value: &bool, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.serialize_u8(u8::from(*value))
    }

    /// Reads `0` as `false`, `1` as `true`; anything else is an error.
    pub fn deserialize<'de, D: Deserializer<'de>>(deserializer: D) -> Result<bool, D::Error> {
        match u8::deserialize(deserializer)? {
            0 => Ok(false),
            1 => Ok(true),
            n => Err(serde::de::Error::custom(format!(
                "expected 0 or 1, found {n}"
            ))),
        }
    }
}

#[cfg(test)]
// In a test a panic is the failure report, so unwrapping is the point.
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[derive(Debug, Default, PartialEq, Serialize, Deserialize)]
    struct Row {
        team_size: u32,
        #[serde(serialize_with = "shortest")]
        score: f64,
        #[serde(with = "digit")]
        success: bool,
        #[serde(serialize_with = "shortest_or_empty")]
        entropy_bits: Option<f64>,
    }

    fn rows() -> Vec<Row> {
        vec![
            Row {
                team_size: 1,
                score: 1.0,
                success: true,
                entropy_bits: Some(0.1 + 0.2),
            },
            Row {
                team_size: 2,
                score: 0.25,
                success: false,
                entropy_bits: None,
            },
        ]
    }

    #[test]
    fn numbers_keep_their_display_form_and_read_back_to_the_same_bits() {
        let text = to_csv(&rows()).unwrap();
        assert_eq!(
            String::from_utf8(text.clone()).unwrap(),
            "team_size,score,success,entropy_bits\n1,1,1,0.30000000000000004\n2,0.25,0,\n"
        );
        assert_eq!(parse_csv::<Row>(&text).unwrap(), rows());
    }

    #[test]
    fn an_empty_table_still_has_its_header() {
        assert_eq!(
            to_csv::<Row>(&[]).unwrap(),
            b"team_size,score,success,entropy_bits\n"
        );
    }

    #[test]
    fn a_renamed_column_is_named_in_the_error() {
        let text = b"team_size,scor,success,entropy_bits\n1,1,1,\n";
        let err = parse_csv::<Row>(text).unwrap_err();
        assert!(err.contains("missing field `score`"), "{err}");
    }

    #[test]
    fn a_bad_field_names_its_line_and_column() {
        let text = b"team_size,score,success,entropy_bits\n1,1,1,\n2,high,0,\n";
        let err = parse_csv::<Row>(text).unwrap_err();
        assert!(err.starts_with("line 3, column `score`:"), "{err}");
        let text = b"team_size,score,success,entropy_bits\n1,1,2,\n";
        let err = parse_csv::<Row>(text).unwrap_err();
        // A field's own check (here a flag's) reaches us without its column; the line
        // and the value still say where.
        assert!(
            err.starts_with("line 2") && err.contains("expected 0 or 1, found 2"),
            "{err}"
        );
        let text = b"team_size,score,success,entropy_bits\n1,1\n";
        let err = parse_csv::<Row>(text).unwrap_err();
        assert!(
            err.contains("line 2: 2 fields where the header has 4"),
            "{err}"
        );
    }

    #[test]
    fn write_and_read_name_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("summary.csv");
        write_csv(&path, &rows()).unwrap();
        assert_eq!(read_csv::<Row>(&path).unwrap(), rows());
        std::fs::write(&path, "team_size\n1\n").unwrap();
        let err = read_csv::<Row>(&path).unwrap_err().to_string();
        assert!(err.starts_with(&path.display().to_string()), "{err}");
        assert!(err.contains("missing field"), "{err}");
        let missing = dir.path().join("absent.csv");
        let err = read_csv::<Row>(&missing).unwrap_err().to_string();
        assert!(err.contains("absent.csv"), "{err}");
    }
}
