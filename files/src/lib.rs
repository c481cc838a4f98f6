//! The one way boxpush writes a file: into a temporary file beside the destination,
//! synced, then renamed over it, and the directory synced. A reader, or a run that
//! crashes or is killed halfway, sees the old file or the complete new one, never half
//! of one. The temporary file sits in the destination's folder because a rename is
//! atomic only within one file system; it is created with the permissions a plain
//! `File::create` would give (0666 less the umask), so outputs stay readable by others.
//!
//! Every crate that writes results (weights, checkpoints, tables, figures, bag
//! metadata) goes through [`write_with`] or [`write_bytes`]. A JSON file that one phase
//! writes and another reads (`greedy_score.json`, `report.json`, `bootstrap.json`) is one
//! Rust type, read back by [`read_json`]: a missing, misspelt or mistyped field is an
//! error naming the file and the field, never a silent default. A CSV table one phase
//! hands another is a serde row type too, read and written through [`csv`].

pub mod csv;

use std::fs::{File, Permissions};
use std::io::Write;
use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};

/// Why a file could not be written atomically. Names the destination.
#[derive(Debug, thiserror::Error)]
pub enum AtomicWriteError<E> {
    /// The destination has no file name to write to (for example `..`).
    #[error("cannot write to {}: the path has no file name", path.display())]
    NoFileName {
        /// The rejected path.
        path: PathBuf,
    },
    /// Creating, syncing or renaming the temporary file failed.
    #[error("could not write {}: {source}", path.display())]
    Io {
        /// The destination.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// The caller's writer failed; nothing was renamed.
    #[error("could not write {}: {source}", path.display())]
    Write {
        /// The destination.
        path: PathBuf,
        /// The writer's error.
        source: E,
    },
}

/// Why a JSON file could not be read as the type asked for. Names the file and, for a
/// field that is missing, unknown or of the wrong type, where in the file it is.
#[derive(Debug, thiserror::Error)]
pub enum ReadJsonError {
    /// The file could not be read.
    #[error("cannot read {}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// The file is not the JSON of that type.
    #[error("{}: {reason}", path.display())]
    Invalid {
        /// The file.
        path: PathBuf,
        /// What is wrong and where, e.g. "at `counts`: missing field `rows` at line 40
        /// column 3".
        reason: String,
    },
}

/// Reads `path` as JSON of type `T`.
pub fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T, ReadJsonError> {
    let bytes = std::fs::read(path).map_err(|source| ReadJsonError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let mut deserializer = serde_json::Deserializer::from_slice(&bytes);
    serde_path_to_error::deserialize(&mut deserializer).map_err(|err| {
        let at = err.path().to_string();
        let reason = if at == "." {
            err.inner().to_string()
        } else {
            format!("at `{at}`: {}", err.inner())
        };
        ReadJsonError::Invalid {
            path: path.to_path_buf(),
            reason,
        }
    })
}

/// Writes `path` atomically: `write` fills the temporary file at the path it is given
/// (opening it itself), which ends in `suffix` (".png": some writers pick a format by
/// the name). On any failure the temporary file is removed and `path` is untouched.
pub fn write_with<E, F>(path: &Path, suffix: &str, write: F) -> Result<(), AtomicWriteError<E>>
where
    F: FnOnce(&Path) -> Result<(), E>,
{
    let (dir, name) = split(path)?;
    let io = |source| AtomicWriteError::Io {
        path: path.to_path_buf(),
        source,
    };
    let temp = tempfile::Builder::new()
        .prefix(&format!(".{name}."))
        .suffix(&format!(".tmp{suffix}"))
        .permissions(Permissions::from_mode(0o666))
        .tempfile_in(dir)
        .map_err(io)?;
    write(temp.path()).map_err(|source| AtomicWriteError::Write {
        path: path.to_path_buf(),
        source,
    })?;
    // Reopened: the writer may have replaced the file rather than written through our
    // handle. Synced before the rename, so the new name never points at data that
    // never reached the disk.
    File::open(temp.path())
        .and_then(|f| f.sync_all())
        .map_err(io)?;
    temp.persist(path).map_err(|e| io(e.error))?;
    // The rename is durable only once the folder is synced; a folder that cannot be
    // opened for that (some file systems) still got the rename.
    if let Ok(folder) = File::open(dir) {
        let _ = folder.sync_all();
    }
    Ok(())
}

/// Writes `bytes` to `path` atomically.
pub fn write_bytes(path: &Path, bytes: &[u8]) -> Result<(), AtomicWriteError<std::io::Error>> {
    write_with(path, "", |temp| {
        let mut file = std::fs::OpenOptions::new()
            .write(true)
            .truncate(true)
            .open(temp)?;
        file.write_all(bytes)
    })
}

fn split<E>(path: &Path) -> Result<(&Path, String), AtomicWriteError<E>> {
    let no_name = || AtomicWriteError::NoFileName {
        path: path.to_path_buf(),
    };
    let name = path.file_name().ok_or_else(no_name)?;
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    Ok((dir, name.to_string_lossy().into_owned()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn entries(dir: &Path) -> Vec<String> {
        let mut names: Vec<String> = std::fs::read_dir(dir)
            .expect("read_dir")
            .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        names
    }

    #[test]
    fn a_write_replaces_the_file_and_leaves_nothing_else() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("table.csv");
        write_bytes(&path, b"old, longer than the new one\n").expect("first write");
        write_bytes(&path, b"new\n").expect("second write");
        assert_eq!(std::fs::read(&path).expect("read"), b"new\n");
        assert_eq!(entries(dir.path()), ["table.csv"]);
    }

    #[test]
    fn a_failing_writer_leaves_the_old_file_and_no_temporary_one() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("fig.png");
        write_bytes(&path, b"old").expect("first write");
        let err = write_with(&path, ".png", |temp| {
            assert!(
                temp.to_string_lossy().ends_with(".png"),
                "{}",
                temp.display()
            );
            std::fs::write(temp, b"half")?;
            Err(std::io::Error::other("the plot failed"))
        })
        .expect_err("the writer failed");
        assert!(err.to_string().contains("fig.png"), "{err}");
        assert!(err.to_string().contains("the plot failed"), "{err}");
        assert_eq!(std::fs::read(&path).expect("read"), b"old");
        assert_eq!(entries(dir.path()), ["fig.png"]);
    }

    #[test]
    fn errors_name_the_destination() {
        let dir = tempfile::tempdir().expect("tempdir");
        let missing = dir.path().join("missing").join("entropy.csv");
        let err = write_bytes(&missing, b"x").expect_err("no such folder");
        assert!(matches!(err, AtomicWriteError::Io { .. }), "{err}");
        assert!(err.to_string().contains("missing"), "{err}");
        let err = write_bytes(Path::new(".."), b"x").expect_err("no file name");
        assert!(matches!(err, AtomicWriteError::NoFileName { .. }), "{err}");
    }

    #[derive(Debug, PartialEq, serde::Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Inner {
        rows: Vec<u32>,
    }

    #[derive(Debug, PartialEq, serde::Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Outer {
        seed: u64,
        counts: Inner,
    }

    #[test]
    fn json_reads_as_its_type_and_a_bad_field_is_named_with_its_file() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("report.json");
        let read = |text: &str| {
            std::fs::write(&path, text).expect("write");
            read_json::<Outer>(&path)
        };
        assert_eq!(
            read(r#"{"seed": 3, "counts": {"rows": [1, 2]}}"#).expect("reads"),
            Outer {
                seed: 3,
                counts: Inner { rows: vec![1, 2] }
            }
        );
        for (text, words) in [
            (
                r#"{"seed": 3, "counts": {"rowz": [1]}}"#,
                "at `counts.rowz`: unknown field `rowz`",
            ),
            (
                r#"{"seed": 3, "counts": {}}"#,
                "at `counts`: missing field `rows`",
            ),
            (
                r#"{"seed": "3", "counts": {"rows": []}}"#,
                "at `seed`: invalid type",
            ),
            (r#"{"counts": {"rows": []}}"#, "missing field `seed`"),
            ("not json", "expected"),
        ] {
            let err = read(text).expect_err(text).to_string();
            assert!(
                err.contains("report.json") && err.contains(words),
                "{text}: {err}"
            );
        }
        let err = read_json::<Outer>(&dir.path().join("gone.json")).expect_err("no file");
        assert!(matches!(err, ReadJsonError::Io { .. }), "{err}");
    }

    #[test]
    fn outputs_get_the_permissions_of_a_plain_create() {
        let dir = tempfile::tempdir().expect("tempdir");
        let plain = dir.path().join("plain");
        File::create(&plain).expect("create");
        let atomic = dir.path().join("atomic");
        write_bytes(&atomic, b"x").expect("write");
        let mode = |p: &Path| std::fs::metadata(p).expect("metadata").permissions().mode() & 0o777;
        assert_eq!(mode(&atomic), mode(&plain));
    }
}
