//! Helpers for the tests that run ROS 2 nodes and other programs as processes
//! (`launch_cli`, `faults`, `record_cli`, `ros_interop`, `netns`, `launch_scripts`): a guard
//! that stops a child process when a test lets go of it, greedy weights for a small team,
//! the venv's Python, `boxpush launch` and the evaluator's reference trajectory, and readers
//! of the nodes' logs and summaries.

use std::fs::File;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use crate::util::{boxpush, config, root, text};

/// A child process, stopped when the test lets go of it: SIGTERM first (so `boxpush launch`
/// and launch_scripts/launch.sh stop their own children), SIGKILL if it is still there
/// after [`Running::GRACE`]. Its output goes to files (no pipe to fill up and block it).
pub struct Running {
    pub name: String,
    pub child: Child,
    stdout: PathBuf,
    stderr: PathBuf,
}

/// The longest any child process of a node-set test may take.
pub const WAIT: Duration = Duration::from_secs(60);

impl Running {
    /// How long a process gets to stop after SIGTERM before it is killed.
    pub const GRACE: Duration = Duration::from_secs(15);

    /// Starts `command` with stdout and stderr in `logs/<name>.stdout` and `.stderr`.
    pub fn spawn(name: &str, mut command: Command, logs: &Path) -> Self {
        let stdout = logs.join(format!("{name}.stdout"));
        let stderr = logs.join(format!("{name}.stderr"));
        let child = command
            .stdin(Stdio::null())
            .stdout(File::create(&stdout).expect("stdout file"))
            .stderr(File::create(&stderr).expect("stderr file"))
            .spawn()
            .unwrap_or_else(|err| panic!("cannot start {name}: {err}"));
        Self {
            name: name.to_owned(),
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

    /// Both streams, for failure messages.
    pub fn logs(&self) -> String {
        format!(
            "--- {} stdout:\n{}\n--- {} stderr:\n{}",
            self.name,
            self.stdout(),
            self.name,
            self.stderr()
        )
    }

    /// Waits at most `limit` for the process to exit; fails the test (the guard then stops
    /// it) if it does not.
    pub fn wait(&mut self, limit: Duration) -> ExitStatus {
        let start = Instant::now();
        loop {
            if let Some(status) = self.child.try_wait().expect("try_wait") {
                return status;
            }
            assert!(
                start.elapsed() < limit,
                "{} did not exit within {limit:?}\n{}",
                self.name,
                self.logs()
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// Waits until stdout has a line for which `found` holds; fails if the process exits
    /// first or `limit` passes.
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

    /// Sends `signal` (e.g. "TERM") with kill(1).
    pub fn signal(&self, signal: &str) {
        signal_pid(self.child.id(), signal);
    }
}

/// Sends `signal` to `pid` with kill(1); true when kill succeeded.
pub fn signal_pid(pid: u32, signal: &str) -> bool {
    Command::new("kill")
        .arg(format!("-{signal}"))
        .arg(pid.to_string())
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

impl Drop for Running {
    fn drop(&mut self) {
        if !matches!(self.child.try_wait(), Ok(None)) {
            return;
        }
        self.signal("TERM");
        let start = Instant::now();
        while start.elapsed() < Self::GRACE {
            if !matches!(self.child.try_wait(), Ok(None)) {
                return;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// The venv's Python, with cyclonedds (scripts/env.sh installs it).
pub fn python() -> PathBuf {
    let python = match std::env::var_os("BOXPUSH_PYTHON") {
        Some(path) => PathBuf::from(path),
        None => root().join(".venv/bin/python"),
    };
    assert!(
        python.exists(),
        "no Python at {}: source scripts/env.sh (it installs the venv with cyclonedds), or \
         point BOXPUSH_PYTHON at a python with cyclonedds==11.0.1",
        python.display()
    );
    python
}

/// The `boxpush` binary under test.
pub fn exe() -> &'static str {
    env!("CARGO_BIN_EXE_boxpush")
}

/// Trains a team of `team` for a few episodes (about a second) under `dir` and returns the
/// run folder (agent_<i>.safetensors and config.yaml): weights for greedy node runs.
pub fn greedy_weights(dir: &Path, team: u32) -> PathBuf {
    let out = dir.join("train");
    let output = Command::new(exe())
        .args(["train", "--config"])
        .arg(config("reconstruction.yaml"))
        .args([
            "--team",
            &team.to_string(),
            "--seeds",
            "0",
            "--episodes",
            "10",
        ])
        .args(["--eval-runs", "2", "--out-dir"])
        .arg(&out)
        .env("RUST_LOG", "warn")
        .output()
        .expect("boxpush train runs");
    assert!(
        output.status.success(),
        "boxpush train: {}\n{}",
        text(&output.stdout),
        text(&output.stderr)
    );
    let run = out.join(format!("reconstruction__team{team}__seed0"));
    for i in 0..team {
        assert!(run.join(format!("agent_{i}.safetensors")).exists());
    }
    run
}

/// One row of a step log (`boxpush eval --step-log`, `boxpush world --step-log`).
#[derive(Debug, Clone, PartialEq)]
pub struct StepRow {
    pub run: u32,
    pub step: u32,
    pub box_x_m: f64,
    pub box_y_m: f64,
    pub heading_deg: f64,
    pub rotation_deg: f64,
    pub collided: bool,
}

/// Parses a step log, checking its header.
pub fn read_step_log(path: &Path) -> Vec<StepRow> {
    let body = std::fs::read_to_string(path)
        .unwrap_or_else(|err| panic!("reading {}: {err}", path.display()));
    let mut lines = body.lines();
    assert_eq!(
        lines.next(),
        Some("run,step,box_x_m,box_y_m,heading_deg,rotation_deg,collided"),
        "{}",
        path.display()
    );
    lines
        .map(|line| {
            let f: Vec<&str> = line.split(',').collect();
            assert_eq!(f.len(), 7, "{line}");
            let num = |i: usize| -> f64 { f[i].parse().unwrap_or_else(|_| panic!("{line}")) };
            StepRow {
                run: f[0].parse().expect("run"),
                step: f[1].parse().expect("step"),
                box_x_m: num(2),
                box_y_m: num(3),
                heading_deg: num(4),
                rotation_deg: num(5),
                collided: f[6] == "1",
            }
        })
        .collect()
}

/// `boxpush eval --step-log`: the in-process reference trajectory.
pub fn evaluated_steps(dir: &Path, weights: &Path, runs: u32, seed: u64) -> String {
    let log = dir.join(format!("eval_{runs}_{seed}.csv"));
    let output = boxpush(
        dir,
        &[
            "eval",
            "--weights",
            weights.to_str().expect("utf-8 path"),
            "--runs",
            &runs.to_string(),
            "--seed",
            &seed.to_string(),
            "--step-log",
            log.to_str().expect("utf-8 path"),
        ],
    );
    assert!(output.status.success(), "eval: {}", text(&output.stderr));
    std::fs::read_to_string(log).expect("eval step log")
}

/// Starts `boxpush launch` greedily on `weights` with `extra` arguments; outputs in
/// `dir/launch`.
pub fn launch(
    dir: &Path,
    weights: &Path,
    episodes: u64,
    seed: u64,
    domain: u16,
    extra: &[&str],
) -> Running {
    let mut command = Command::new(env!("CARGO_BIN_EXE_boxpush"));
    command
        .args(["launch", "--no-analyst", "--weights"])
        .arg(weights)
        .args(["--episodes", &episodes.to_string()])
        .args(["--seed", &seed.to_string()])
        .args(["--domain-id", &domain.to_string()])
        .arg("--out")
        .arg(dir.join("launch"))
        .args(extra)
        .current_dir(dir)
        // The nodes' default log filter: the assertions read their rosout messages.
        .env_remove("RUST_LOG");
    Running::spawn("launch", command, dir)
}

pub fn node_log(dir: &Path, node: &str) -> String {
    let mut log = std::fs::read_to_string(dir.join("launch/logs").join(format!("{node}.log")))
        .unwrap_or_default();
    // Complete lines only: the node may be writing the last one as we read (a CI run
    // read "agent 3 sent no choice for episode 2 st").
    log.truncate(log.rfind('\n').map_or(0, |end| end + 1));
    log
}

/// Agent `id`'s summary line ("agent_<id>: N choices (M explored), ...").
pub fn agent_summary(dir: &Path, id: u32) -> String {
    let log = node_log(dir, &format!("agent_{id}"));
    log.lines()
        .find(|l| l.starts_with(&format!("agent_{id}: ")))
        .map(str::to_owned)
        .unwrap_or_else(|| panic!("agent_{id} printed no summary:\n{log}"))
}

/// The world's last summary line.
pub fn world_summary(dir: &Path) -> String {
    node_log(dir, "world")
        .lines()
        .rev()
        .find(|line| line.starts_with("box_world: "))
        .unwrap_or_else(|| panic!("no summary in the world's log:\n{}", node_log(dir, "world")))
        .to_owned()
}

/// The number after `label` in the world's summary, e.g. "absent agent-steps ".
pub fn count_after(summary: &str, label: &str) -> u64 {
    let rest = &summary[summary
        .find(label)
        .unwrap_or_else(|| panic!("`{label}` not in {summary}"))
        + label.len()..];
    rest.split(|c: char| !c.is_ascii_digit())
        .next()
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no number after `{label}` in {summary}"))
}

/// Waits until the world has started stepping (its start-up line is in its log).
pub fn wait_until_stepping(dir: &Path, launch: &mut Running) {
    let start = Instant::now();
    while !node_log(dir, "world").contains("box_world: team of") {
        if let Some(status) = launch.child.try_wait().expect("try_wait") {
            panic!("launch exited ({status}) early\n{}", launch.logs());
        }
        assert!(
            start.elapsed() < WAIT,
            "the world never started\n{}\nworld log:\n{}",
            launch.logs(),
            node_log(dir, "world")
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    std::thread::sleep(Duration::from_millis(500));
}

/// The pid of the `boxpush agent --id <id>` process on `domain`, from /proc.
pub fn agent_pid(id: u32, domain: u16) -> Option<u32> {
    node_pid(&["agent", "--id", &id.to_string()], domain)
}

/// The pid of the `boxpush` process whose arguments hold the run `wanted` and
/// `--domain-id <domain>`, from /proc.
pub fn node_pid(wanted: &[&str], domain: u16) -> Option<u32> {
    for entry in std::fs::read_dir("/proc").ok()?.flatten() {
        let Ok(pid) = entry.file_name().to_string_lossy().parse::<u32>() else {
            continue;
        };
        let Ok(cmdline) = std::fs::read(entry.path().join("cmdline")) else {
            continue;
        };
        let args: Vec<String> = cmdline
            .split(|&b| b == 0)
            .map(|a| String::from_utf8_lossy(a).into_owned())
            .collect();
        let has = |seq: &[&str]| {
            args.windows(seq.len())
                .any(|w| w.iter().zip(seq).all(|(a, b)| a == b))
        };
        if has(wanted) && has(&["--domain-id", &domain.to_string()]) {
            return Some(pid);
        }
    }
    None
}

/// Waits until `log()` contains `needle`.
pub fn wait_for_log(what: &str, log: impl Fn() -> String, needle: &str) {
    let start = Instant::now();
    while !log().contains(needle) {
        assert!(
            start.elapsed() < WAIT,
            "{what} never logged `{needle}`:\n{}",
            log()
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// Pids of the processes whose command line holds `--domain-id <domain>`.
pub fn processes_on_domain(domain: u16) -> Vec<u32> {
    let want = domain.to_string();
    let mut pids = Vec::new();
    for entry in std::fs::read_dir("/proc").expect("/proc").flatten() {
        let Ok(pid) = entry.file_name().to_string_lossy().parse::<u32>() else {
            continue;
        };
        let Ok(cmdline) = std::fs::read(entry.path().join("cmdline")) else {
            continue;
        };
        let args: Vec<&[u8]> = cmdline.split(|&b| b == 0).collect();
        if args
            .windows(2)
            .any(|w| w[0] == b"--domain-id" && w[1] == want.as_bytes())
        {
            pids.push(pid);
        }
    }
    pids
}
