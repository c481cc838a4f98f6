//! The phases' child processes, run one at a time through the supervisor: SIGINT or
//! SIGTERM to predict is passed on to the running child, which finishes its files
//! (train its checkpoints, launch its bag), and predict then stops with an error that
//! says how to continue.

use std::path::Path;

use anyhow::{anyhow, Context as _};
use boxpush_node::{ShutdownSignal, ShutdownSignals};
use boxpush_supervisor::{Child, Signal, Waited};

use crate::{ErrorKind, PhaseError, NEVER_CAME_UP_EXIT_CODE};

/// Lines of a failed child's log quoted in the error.
const LOG_TAIL_LINES: usize = 5;

pub(crate) struct Children {
    runtime: tokio::runtime::Runtime,
    signals: ShutdownSignals,
}

impl Children {
    pub(crate) fn new() -> Result<Self, PhaseError> {
        let runtime = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .context("starting the async runtime")?;
        let signals = runtime
            .block_on(async { ShutdownSignals::install() })
            .map_err(anyhow::Error::from)?;
        Ok(Self { runtime, signals })
    }

    /// Runs `program ARGS` as `what`; its output goes to `log` if given (a failure then
    /// quotes the log's end), else to predict's own.
    pub(crate) fn run(
        &mut self,
        program: &Path,
        what: &str,
        args: &[String],
        log: Option<&Path>,
    ) -> Result<(), PhaseError> {
        let Self { runtime, signals } = self;
        let waited = runtime.block_on(async {
            let mut child = Child::spawn(what, program, args, log).map_err(anyhow::Error::from)?;
            let waited = child
                .wait_or_pass_on(signals.recv(), |signal| match signal {
                    ShutdownSignal::Interrupt => Signal::SIGINT,
                    ShutdownSignal::Terminate => Signal::SIGTERM,
                })
                .await
                .with_context(|| format!("waiting for {what}"))?;
            Ok::<_, anyhow::Error>(waited)
        })?;
        let status = match waited {
            Waited::Exited(status) => status,
            Waited::Stopped(signal) => {
                return Err(PhaseError::from(anyhow!(
                    "{signal}: stopped during {what}; `boxpush predict --resume` with the same \
                     arguments continues from the trained seeds' checkpoints"
                )))
            }
        };
        if status.success() {
            return Ok(());
        }
        let Some(log) = log else {
            return Err(PhaseError::from(anyhow!("{what} failed ({status})")));
        };
        let error = anyhow!(
            "{what} failed ({status}); its output is in {}:\n  {}",
            log.display(),
            log_tail(log).join("\n  ")
        );
        let kind = if status.code() == Some(i32::from(NEVER_CAME_UP_EXIT_CODE)) {
            ErrorKind::NeverCameUp
        } else {
            ErrorKind::Failed
        };
        Err(PhaseError::new(kind, error))
    }
}

/// The last lines of `log`, in order (none if it cannot be read).
fn log_tail(log: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(log).unwrap_or_default();
    let mut tail: Vec<String> = text
        .lines()
        .rev()
        .take(LOG_TAIL_LINES)
        .map(str::to_owned)
        .collect();
    tail.reverse();
    tail
}
