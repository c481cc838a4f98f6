//! Why a sweep stopped, and whose fault it was: the command line exits with status 2
//! for the user's input and 1 otherwise.

/// A sweep's error: the message (with its context chain) and who is at fault.
#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    /// The user's input is at fault: the arguments, the config, a report, a reference
    /// table or a sweep folder that does not fit.
    #[error("{0:#}")]
    BadInput(anyhow::Error),
    /// Anything else (a file that could not be written, a cell that failed to train).
    #[error("{0:#}")]
    Failed(anyhow::Error),
}

impl SweepError {
    /// An error caused by the user's input.
    pub fn bad_input(error: impl Into<anyhow::Error>) -> Self {
        Self::BadInput(error.into())
    }

    /// True when the user's input is at fault.
    pub fn is_bad_input(&self) -> bool {
        matches!(self, Self::BadInput(_))
    }

    /// The message and its context chain.
    pub fn into_error(self) -> anyhow::Error {
        match self {
            Self::BadInput(error) | Self::Failed(error) => error,
        }
    }
}

impl From<anyhow::Error> for SweepError {
    fn from(error: anyhow::Error) -> Self {
        Self::Failed(error)
    }
}
