//! [`BagError`]: every way writing, reading or recovering a bag can fail. Each variant names
//! the file it is about, and the byte offset or topic where that makes sense, so a message
//! printed to a user says where to look.

use std::path::{Path, PathBuf};

use boxpush_msgs::MsgError;

/// Why a bag could not be written, read or recovered.
#[derive(Debug, thiserror::Error)]
pub enum BagError {
    /// The file system refused an operation on `path`. (Like every variant with a source,
    /// the message leaves the source out: print the chain, e.g. with anyhow's `{:#}`.)
    #[error("{}: {action}", path.display())]
    Io {
        /// The file or directory concerned.
        path: PathBuf,
        /// What was being done, e.g. "reading" or "creating the bag directory".
        action: &'static str,
        /// The underlying error.
        source: std::io::Error,
    },

    /// `path` is neither a bag directory, an MCAP file nor a sqlite3 bag file.
    #[error("{}: not a rosbag2 bag: {reason}", path.display())]
    NotABag {
        /// The path given.
        path: PathBuf,
        /// What was found instead.
        reason: String,
    },

    /// The file ends in the middle of a record: it was cut short, typically because the writer
    /// was killed before it finished the file.
    #[error(
        "{}: truncated at byte {offset}: {detail} (if its writer was killed, \
         `boxpush bag recover` rewrites the complete part)",
        path.display()
    )]
    Truncated {
        /// The file.
        path: PathBuf,
        /// Offset of the record (or field) that is incomplete.
        offset: u64,
        /// What was being read.
        detail: String,
    },

    /// The bytes at `offset` are not what the format allows: a CRC mismatch, an impossible
    /// length, bad magic, invalid UTF-8 in a name.
    #[error("{}: corrupted at byte {offset}: {detail}", path.display())]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// Offset of the record (or field) that is wrong.
        offset: u64,
        /// What is wrong.
        detail: String,
    },

    /// `metadata.yaml` cannot be parsed, lacks a key, or has a value of the wrong type.
    #[error("{}: invalid bag metadata: {detail}", path.display())]
    Metadata {
        /// The metadata file.
        path: PathBuf,
        /// What is wrong, naming the key (e.g. `rosbag2_bagfile_information.files[0].path`).
        detail: String,
    },

    /// `metadata.yaml` has a version this crate does not read.
    #[error(
        "{}: rosbag2 metadata version {version} is not supported (this reader takes versions \
         {min} to {max}; Jazzy writes 9)",
        path.display()
    )]
    UnsupportedVersion {
        /// The metadata file.
        path: PathBuf,
        /// The version found.
        version: i64,
        /// Oldest version read.
        min: i64,
        /// Newest version read.
        max: i64,
    },

    /// The bag uses a feature this crate does not implement (file compression, a chunk codec
    /// other than zstd or lz4, a serialization format other than CDR, another storage plugin).
    #[error("{}: unsupported: {detail}", path.display())]
    Unsupported {
        /// The file concerned.
        path: PathBuf,
        /// What is not supported.
        detail: String,
    },

    /// The bag directory's metadata.yaml is the provisional one written when recording started:
    /// the writer never finished the bag.
    #[error(
        "{}: the bag was never finished (its metadata.yaml is the provisional one written when \
         recording started); `boxpush bag recover` rewrites what was recorded",
        path.display()
    )]
    Unfinished {
        /// The bag directory.
        path: PathBuf,
    },

    /// None of boxpush's topics is in the bag.
    #[error(
        "{}: no boxpush topic in this bag (expected at least one of {expected}; found {})",
        path.display(),
        if found.is_empty() { "no topics".to_owned() } else { found.join(", ") }
    )]
    NoProjectTopics {
        /// The bag.
        path: PathBuf,
        /// The topics the bag has.
        found: Vec<String>,
        /// The project topics, comma-separated.
        expected: String,
    },

    /// A topic's type is not one of boxpush_msgs' message types.
    #[error(
        "{}: topic {topic} has type {type_name}, which is not a boxpush_msgs message (read \
         with partial results to skip it)",
        path.display()
    )]
    UnknownType {
        /// The bag or file.
        path: PathBuf,
        /// The topic.
        topic: String,
        /// Its type.
        type_name: String,
    },

    /// One of boxpush's topics carries a type other than the one the project publishes on it.
    #[error("{}: topic {topic} has type {found}, but boxpush publishes {expected} there", path.display())]
    TopicTypeMismatch {
        /// The bag or file.
        path: PathBuf,
        /// The topic.
        topic: String,
        /// The type boxpush publishes on it.
        expected: String,
        /// The type recorded.
        found: String,
    },

    /// The recorded type hash of a boxpush type differs from this build's: the bag was
    /// recorded with another definition of the message.
    #[error(
        "{}: topic {topic} ({type_name}) was recorded with type hash {found}, but this build's \
         definition hashes to {expected}: the message definition changed",
        path.display()
    )]
    TypeHashMismatch {
        /// The bag or file.
        path: PathBuf,
        /// The topic.
        topic: String,
        /// Its type.
        type_name: String,
        /// This build's RIHS01 hash.
        expected: String,
        /// The recorded hash.
        found: String,
    },

    /// A message's CDR payload does not decode as its type.
    #[error("{}: the message on {topic} at log time {log_time_ns} ns does not decode", path.display())]
    Decode {
        /// The file holding the message.
        path: PathBuf,
        /// Its topic.
        topic: String,
        /// Its log time.
        log_time_ns: u64,
        /// Why decoding failed.
        source: MsgError,
    },

    /// SQLite could not read a `.db3` file.
    #[error("{}: SQLite cannot read the database", path.display())]
    Sqlite {
        /// The database file.
        path: PathBuf,
        /// SQLite's error.
        source: rusqlite::Error,
    },

    /// The MCAP writer failed.
    #[error("{}: writing MCAP failed", path.display())]
    McapWrite {
        /// The MCAP file being written.
        path: PathBuf,
        /// The writer's error.
        source: mcap::McapError,
    },

    /// A caller asked the writer for something a bag cannot hold (a topic re-registered with
    /// another type, a payload without a CDR header, an existing output directory).
    #[error("{}: {detail}", path.display())]
    InvalidInput {
        /// The bag being written.
        path: PathBuf,
        /// What was wrong.
        detail: String,
    },
}

impl BagError {
    /// The file or directory the error is about.
    pub fn path(&self) -> &Path {
        match self {
            BagError::Io { path, .. }
            | BagError::NotABag { path, .. }
            | BagError::Truncated { path, .. }
            | BagError::Corrupt { path, .. }
            | BagError::Metadata { path, .. }
            | BagError::UnsupportedVersion { path, .. }
            | BagError::Unsupported { path, .. }
            | BagError::Unfinished { path }
            | BagError::NoProjectTopics { path, .. }
            | BagError::UnknownType { path, .. }
            | BagError::TopicTypeMismatch { path, .. }
            | BagError::TypeHashMismatch { path, .. }
            | BagError::Decode { path, .. }
            | BagError::Sqlite { path, .. }
            | BagError::McapWrite { path, .. }
            | BagError::InvalidInput { path, .. } => path,
        }
    }

    /// True when the error is the input's fault (a bad, foreign, truncated or corrupted bag)
    /// rather than the system's (I/O, SQLite internals, the writer): the CLI maps these to its
    /// bad-input exit status.
    pub fn is_bad_input(&self) -> bool {
        match self {
            // A path that does not exist is the user's typo; other I/O failures are the system's.
            BagError::Io { source, .. } => source.kind() == std::io::ErrorKind::NotFound,
            BagError::McapWrite { .. } => false,
            BagError::Sqlite { source, .. } => matches!(
                source,
                rusqlite::Error::SqliteFailure(failure, _)
                    if matches!(
                        failure.code,
                        rusqlite::ErrorCode::NotADatabase | rusqlite::ErrorCode::DatabaseCorrupt
                    )
            ),
            _ => true,
        }
    }

    pub(crate) fn io(path: &Path, action: &'static str, source: std::io::Error) -> Self {
        BagError::Io {
            path: path.to_path_buf(),
            action,
            source,
        }
    }

    pub(crate) fn corrupt(path: &Path, offset: u64, detail: impl Into<String>) -> Self {
        BagError::Corrupt {
            path: path.to_path_buf(),
            offset,
            detail: detail.into(),
        }
    }

    pub(crate) fn truncated(path: &Path, offset: u64, detail: impl Into<String>) -> Self {
        BagError::Truncated {
            path: path.to_path_buf(),
            offset,
            detail: detail.into(),
        }
    }

    pub(crate) fn metadata(path: &Path, detail: impl Into<String>) -> Self {
        BagError::Metadata {
            path: path.to_path_buf(),
            detail: detail.into(),
        }
    }

    pub(crate) fn unsupported(path: &Path, detail: impl Into<String>) -> Self {
        BagError::Unsupported {
            path: path.to_path_buf(),
            detail: detail.into(),
        }
    }

    pub(crate) fn invalid_input(path: &Path, detail: impl Into<String>) -> Self {
        BagError::InvalidInput {
            path: path.to_path_buf(),
            detail: detail.into(),
        }
    }
}

/// Shorthand for results whose error is a [`BagError`].
pub type Result<T, E = BagError> = std::result::Result<T, E>;
