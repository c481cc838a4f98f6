//! Helpers shared by the integration tests.

use std::fs::File;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Output, Stdio};
use std::time::{Duration, Instant};

/// The checkout's root, where `config/` lives.
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// A path under `config/`.
pub fn config(name: &str) -> PathBuf {
    root().join("config").join(name)
}

/// Runs the built `boxpush` binary with `args` in `cwd`.
pub fn boxpush(cwd: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_boxpush"))
        .args(args)
        .current_dir(cwd)
        .env("RUST_LOG", "warn")
        .output()
        .expect("the boxpush binary runs")
}

/// The text of a stream, for assertions and failure messages.
pub fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

/// Writes `config/strong.yaml` with one line replaced into `dir`, returning
/// the new file's path. Panics if `from` is not in the file, so a test can
/// never silently check an unmodified config.
pub fn strong_config_with(dir: &Path, from: &str, to: &str) -> PathBuf {
    let original = std::fs::read_to_string(config("strong.yaml")).expect("strong.yaml");
    assert!(original.contains(from), "`{from}` is not in strong.yaml");
    let path = dir.join("bad.yaml");
    std::fs::write(&path, original.replacen(from, to, 1)).expect("write config");
    path
}

/// A child process that is killed when the test lets go of it; its output goes to files (no
/// pipe to fill up and block it).
pub struct Running {
    pub name: &'static str,
    pub child: Child,
    stdout: PathBuf,
    stderr: PathBuf,
}

impl Running {
    pub fn spawn(name: &'static str, mut command: Command, logs: &Path) -> Self {
        let stdout = logs.join(format!("{name}.stdout"));
        let stderr = logs.join(format!("{name}.stderr"));
        let child = command
            .stdin(Stdio::null())
            .stdout(File::create(&stdout).expect("stdout file"))
            .stderr(File::create(&stderr).expect("stderr file"))
            .spawn()
            .unwrap_or_else(|err| panic!("cannot start {name}: {err}"));
        Self {
            name,
            child,
            stdout,
            stderr,
        }
    }

    pub fn stdout(&self) -> String {
        std::fs::read_to_string(&self.stdout).unwrap_or_default()
    }

    pub fn stderr(&self) -> String {
        std::fs::read_to_string(&self.stderr).unwrap_or_default()
    }

    pub fn logs(&self) -> String {
        format!(
            "{} stdout:\n{}\n{} stderr:\n{}",
            self.name,
            self.stdout(),
            self.name,
            self.stderr()
        )
    }

    /// Waits at most `limit` for the process to exit; fails the test (and kills it) if it
    /// does not.
    pub fn wait(&mut self, limit: Duration) -> ExitStatus {
        let start = Instant::now();
        loop {
            if let Some(status) = self.child.try_wait().expect("try_wait") {
                return status;
            }
            if start.elapsed() > limit {
                let _ = self.child.kill();
                let _ = self.child.wait();
                panic!(
                    "{} did not exit within {limit:?}\n{}",
                    self.name,
                    self.logs()
                );
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// Waits until the process's stdout has a line for which `found` holds.
    pub fn wait_for_line(&mut self, limit: Duration, found: impl Fn(&str) -> bool) {
        let start = Instant::now();
        while !self.stdout().lines().any(&found) {
            if let Some(status) = self.child.try_wait().expect("try_wait") {
                panic!("{} exited ({status}) early\n{}", self.name, self.logs());
            }
            assert!(
                start.elapsed() < limit,
                "{} did not print the line awaited within {limit:?}\n{}",
                self.name,
                self.logs()
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// Sends `signal` (e.g. "INT") with kill(1).
    pub fn signal(&self, signal: &str) {
        let status = Command::new("kill")
            .arg(format!("-{signal}"))
            .arg(self.child.id().to_string())
            .status()
            .expect("kill(1) runs");
        assert!(status.success(), "kill -{signal} {}", self.child.id());
    }
}

impl Drop for Running {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// The venv's Python (with cyclonedds and rosbags), or `BOXPUSH_PYTHON`.
pub fn python() -> PathBuf {
    let python = match std::env::var_os("BOXPUSH_PYTHON") {
        Some(path) => PathBuf::from(path),
        None => root().join(".venv/bin/python"),
    };
    assert!(
        python.exists(),
        "no Python at {}: source scripts/env.sh (it installs the venv with cyclonedds and \
         rosbags), or point BOXPUSH_PYTHON at a python with cyclonedds==11.0.1",
        python.display()
    );
    python
}
