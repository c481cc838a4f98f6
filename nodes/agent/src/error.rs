//! What can go wrong in this crate. Every variant about a file names it.

use std::path::PathBuf;

use boxpush_box_world::{StepError, WorldError};
use boxpush_files::AtomicWriteError;

/// An error of the agent library.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum AgentError {
    /// A file or folder could not be read.
    #[error("cannot read {}: {source}", path.display())]
    Read {
        /// The file or folder.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// The file is not a complete safetensors file (truncated or corrupt).
    #[error("{} is not a readable safetensors file (truncated or corrupt?): {reason}", path.display())]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// What the reader found.
        reason: String,
    },
    /// The file is readable but does not fit what it is loaded into: tensor
    /// names, shapes or types, team size, config.
    #[error("{}: {reason}", path.display())]
    Mismatch {
        /// The file.
        path: PathBuf,
        /// What does not fit, and what was expected.
        reason: String,
    },
    /// A team member's weights file is missing.
    #[error("{} is missing: {reason}", path.display())]
    MissingFile {
        /// The file that should be there.
        path: PathBuf,
        /// Why it is expected.
        reason: String,
    },
    /// An output could not be written.
    #[error(transparent)]
    Output(#[from] AtomicWriteError<std::io::Error>),
    /// The box world refused its parameters or team.
    #[error("the box world refused: {0}")]
    World(#[from] WorldError),
    /// The runs given to one stack cannot share it (a bug in the caller).
    #[error("{0}")]
    Stack(String),
    /// The box world refused a step (a bug in the caller).
    #[error("the box world refused a step: {0}")]
    Step(#[from] StepError),
}

impl AgentError {
    /// Whether the user's input (a file, a config) is at fault, rather than
    /// the machine or this program.
    pub fn is_bad_input(&self) -> bool {
        matches!(
            self,
            AgentError::Corrupt { .. }
                | AgentError::Mismatch { .. }
                | AgentError::MissingFile { .. }
                | AgentError::World(_)
        )
    }
}
