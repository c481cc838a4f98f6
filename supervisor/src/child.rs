//! The supervisor's side: starting children, signalling them, waiting for them and
//! stopping them.

use std::future::Future;
use std::os::unix::process::ExitStatusExt as _;
use std::path::{Path, PathBuf};
use std::process::{ExitStatus, Stdio};
use std::time::Duration;

use nix::sys::signal::{kill, Signal};
use nix::unistd::Pid;

use crate::PARENT_PID_ENV;

/// Why a child could not be started.
#[derive(Debug, thiserror::Error)]
pub enum SpawnError {
    /// Its log file could not be created.
    #[error("creating the log file {}: {source}", path.display())]
    Log {
        /// The log file.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// The program could not be started.
    #[error("starting {name}: {source}")]
    Start {
        /// The child's name.
        name: String,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
}

/// One supervised child process. It runs in a process group of its own, with stdin
/// closed, and is killed if this value is dropped while it runs.
#[derive(Debug)]
pub struct Child {
    name: String,
    log: Option<PathBuf>,
    process: tokio::process::Child,
    status: Option<ExitStatus>,
}

/// How waiting for a child ended.
#[derive(Debug)]
pub enum Waited<S> {
    /// The child exited on its own.
    Exited(ExitStatus),
    /// The stop came first; the child was given `signal` and has exited since.
    Stopped(S),
}

impl Child {
    /// Starts `program ARGS` as `name`, its stdout and stderr into `log` (created anew)
    /// if given, else into this process's own. Must be called inside a tokio runtime,
    /// from the thread that lives as long as the child should (`PR_SET_PDEATHSIG`
    /// follows the thread that started a child).
    pub fn spawn(
        name: &str,
        program: &Path,
        args: &[String],
        log: Option<&Path>,
    ) -> Result<Self, SpawnError> {
        let mut command = tokio::process::Command::new(program);
        command
            .args(args)
            .env(PARENT_PID_ENV, std::process::id().to_string())
            .stdin(Stdio::null())
            // A terminal's Ctrl-C must not reach the children twice: the supervisor
            // passes it on.
            .process_group(0)
            .kill_on_drop(true);
        if let Some(path) = log {
            let log_error = |source| SpawnError::Log {
                path: path.to_path_buf(),
                source,
            };
            let file = std::fs::File::create(path).map_err(log_error)?;
            let err = file.try_clone().map_err(log_error)?;
            command.stdout(file).stderr(err);
        }
        let process = command.spawn().map_err(|source| SpawnError::Start {
            name: name.to_owned(),
            source,
        })?;
        Ok(Self {
            name: name.to_owned(),
            log: log.map(Path::to_path_buf),
            process,
            status: None,
        })
    }

    /// The name it was started as.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Its log file, if its output goes to one.
    pub fn log(&self) -> Option<&Path> {
        self.log.as_deref()
    }

    /// How it exited, once it has and this supervisor has seen it.
    pub fn status(&self) -> Option<ExitStatus> {
        self.status
    }

    /// Sends `signal` to it, unless it has exited; a child that has just exited may be
    /// gone already, and then there is nothing to do.
    pub fn signal(&self, signal: Signal) {
        if self.status.is_some() {
            return;
        }
        if let Some(pid) = self.process.id().and_then(|id| i32::try_from(id).ok()) {
            let _ = kill(Pid::from_raw(pid), signal);
        }
    }

    /// Its exit status if it has exited by now, without waiting.
    pub fn exited(&mut self) -> Option<ExitStatus> {
        if self.status.is_none() {
            if let Ok(Some(status)) = self.process.try_wait() {
                self.status = Some(status);
            }
        }
        self.status
    }

    /// Waits for it to exit.
    pub async fn wait(&mut self) -> std::io::Result<ExitStatus> {
        if let Some(status) = self.status {
            return Ok(status);
        }
        let status = self.process.wait().await?;
        self.status = Some(status);
        Ok(status)
    }

    /// Waits for it to exit, or for `stop`, whichever comes first; at a stop it is given
    /// the signal `stop` names and waited for.
    pub async fn wait_or_pass_on<S>(
        &mut self,
        stop: impl Future<Output = S>,
        signal_of: impl Fn(&S) -> Signal,
    ) -> std::io::Result<Waited<S>> {
        let stopped = tokio::select! {
            status = self.process.wait() => {
                let status = status?;
                self.status = Some(status);
                return Ok(Waited::Exited(status));
            }
            stop = stop => stop,
        };
        self.signal(signal_of(&stopped));
        // A child that cannot be waited for is gone as far as this supervisor can tell.
        let _ = self.wait().await;
        Ok(Waited::Stopped(stopped))
    }

    /// Kills it (SIGKILL) and waits for it.
    pub async fn kill(&mut self) {
        if self.status.is_some() {
            return;
        }
        let _ = self.process.kill().await;
        self.status = self.process.wait().await.ok();
    }
}

/// Stops every running child with SIGINT, then kills those still running after `grace`,
/// telling `overdue` about each before it is killed.
pub async fn stop_all(children: &mut [Child], grace: Duration, mut overdue: impl FnMut(&Child)) {
    for child in children.iter() {
        child.signal(Signal::SIGINT);
    }
    let deadline = tokio::time::Instant::now() + grace;
    for child in children.iter_mut() {
        if child.status.is_some() {
            continue;
        }
        match tokio::time::timeout_at(deadline, child.process.wait()).await {
            Ok(Ok(status)) => child.status = Some(status),
            // Not waitable: leave its status unknown.
            Ok(Err(_)) => {}
            Err(_) => {
                overdue(child);
                child.kill().await;
            }
        }
    }
}

/// "exit status 1", "signal 9": how a child ended, for a message.
pub fn describe(status: ExitStatus) -> String {
    match (status.code(), status.signal()) {
        (Some(code), _) => format!("exit status {code}"),
        (None, Some(sig)) => format!("signal {sig}"),
        _ => "an unknown status".to_owned(),
    }
}

#[cfg(test)]
// In a test a panic is the failure report, so unwrapping is the point.
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn runtime() -> tokio::runtime::Runtime {
        tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .unwrap()
    }

    fn sh(name: &str, script: &str, log: Option<&Path>) -> Child {
        let args = ["-c".to_owned(), script.to_owned()];
        Child::spawn(name, Path::new("/bin/sh"), &args, log).unwrap()
    }

    #[test]
    fn a_child_is_told_who_supervises_it_and_its_output_goes_to_its_log() {
        let dir = tempfile::tempdir().unwrap();
        let log = dir.path().join("child.log");
        let status = runtime().block_on(async {
            let mut child = sh(
                "echo",
                &format!("echo ${PARENT_PID_ENV}; exit 3"),
                Some(&log),
            );
            child.wait().await.unwrap()
        });
        assert_eq!(describe(status), "exit status 3");
        let text = std::fs::read_to_string(&log).unwrap();
        assert_eq!(text.trim(), std::process::id().to_string());
    }

    /// Waits until the child's log says `ready`, so its signal handling is set up.
    async fn ready(log: &Path) {
        for _ in 0..200 {
            if std::fs::read_to_string(log).is_ok_and(|t| t.contains("ready")) {
                return;
            }
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
        panic!("{} never said ready", log.display());
    }

    #[test]
    fn stop_all_interrupts_and_kills_only_the_overdue() {
        let dir = tempfile::tempdir().unwrap();
        let (polite_log, deaf_log) = (dir.path().join("polite.log"), dir.path().join("deaf.log"));
        let mut overdue = Vec::new();
        let statuses = runtime().block_on(async {
            // A shell started in the background inherits SIGINT ignored and cannot undo
            // it (POSIX), so the polite child restores the default itself, as our nodes
            // do by handling SIGINT.
            let polite = "import signal, time\n\
                          signal.signal(signal.SIGINT, signal.SIG_DFL)\n\
                          print('ready', flush=True)\n\
                          time.sleep(30)";
            let mut children = vec![
                Child::spawn(
                    "polite",
                    Path::new("python3"),
                    &["-c".to_owned(), polite.to_owned()],
                    Some(&polite_log),
                )
                .unwrap(),
                sh(
                    "deaf",
                    "trap '' INT; echo ready; exec sleep 30",
                    Some(&deaf_log),
                ),
                sh("done", "exit 0", None),
            ];
            ready(&polite_log).await;
            ready(&deaf_log).await;
            stop_all(&mut children, Duration::from_millis(500), |c| {
                overdue.push(c.name().to_owned())
            })
            .await;
            children
                .iter()
                .map(|c| c.status().map(describe))
                .collect::<Vec<_>>()
        });
        assert_eq!(overdue, ["deaf"]);
        assert_eq!(
            statuses,
            [
                Some("signal 2".to_owned()),
                Some("signal 9".to_owned()),
                Some("exit status 0".to_owned())
            ]
        );
    }

    #[test]
    fn a_stop_is_passed_on_as_its_signal() {
        let waited = runtime().block_on(async {
            let mut child = sh("sleeper", "exec sleep 30", None);
            let stop = async {
                tokio::time::sleep(Duration::from_millis(100)).await;
                "terminate"
            };
            let waited = child
                .wait_or_pass_on(stop, |_| Signal::SIGTERM)
                .await
                .unwrap();
            (waited, child.status().map(describe))
        });
        assert!(
            matches!(waited.0, Waited::Stopped("terminate")),
            "{waited:?}"
        );
        assert_eq!(waited.1.as_deref(), Some("signal 15"));
    }

    #[test]
    fn a_child_that_cannot_start_is_named() {
        let _runtime = runtime();
        let _context = _runtime.enter();
        let err = Child::spawn("ghost", Path::new("/nonexistent/ghost"), &[], None).unwrap_err();
        assert!(err.to_string().starts_with("starting ghost: "), "{err}");
        let err = Child::spawn(
            "ghost",
            Path::new("/bin/true"),
            &[],
            Some(Path::new("/nonexistent/dir/ghost.log")),
        )
        .unwrap_err();
        assert!(
            err.to_string()
                .starts_with("creating the log file /nonexistent/dir/ghost.log"),
            "{err}"
        );
    }
}
