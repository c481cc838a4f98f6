//! How a phase fails, and whether running it again could help.

/// What kind of failure a [`PhaseError`] is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ErrorKind {
    /// The user's input (arguments, config) was at fault.
    BadInput,
    /// A node never came up: nothing ran, and the same command can simply run again.
    NeverCameUp,
    /// A run finished with a team member absent: its outputs are not the team's, and
    /// the same run can run again.
    TeamIncomplete,
    /// Anything else.
    Failed,
}

/// A phase's failure: what went wrong, with context, and its kind.
#[derive(Debug)]
pub struct PhaseError {
    /// What kind of failure it is.
    pub kind: ErrorKind,
    /// What went wrong.
    pub error: anyhow::Error,
}

impl PhaseError {
    /// A failure of this kind.
    pub fn new(kind: ErrorKind, error: impl Into<anyhow::Error>) -> Self {
        Self {
            kind,
            error: error.into(),
        }
    }
}

impl From<anyhow::Error> for PhaseError {
    fn from(error: anyhow::Error) -> Self {
        Self::new(ErrorKind::Failed, error)
    }
}
