//! A writer killed with a real SIGKILL, in a real child process, is recovered.
//!
//! The child is this test binary itself, re-run with an environment variable that makes
//! `child_writer` write messages without end: it flushes (closes a chunk and hands it to
//! the OS) every 100 messages up to 500, reporting each flush on stdout, then goes on writing
//! without flushing, closing 64 kB chunks as they fill. The parent waits for the last report,
//! lets the child run a little longer, and kills it with SIGKILL (`Child::kill`) at whatever
//! point it has reached, usually inside a chunk. It then checks that the bag reads as
//! unfinished and that recovery gets back at least every message flushed before the kill, as
//! an exact prefix of what the child wrote.
#![cfg(unix)]
#![allow(clippy::unwrap_used)] // a test: unwrapping is the assertion

use std::io::{BufRead, BufReader, Write};
use std::os::unix::process::ExitStatusExt;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use boxpush_msgs::{BoxState, STATE_TOPIC};
use boxpush_recorder::{recover, BagError, BagReader, BagWriter, BoxpushMessage, WriterOptions};

const CHILD_ENV: &str = "BOXPUSH_RECORDER_SIGKILL_CHILD";
const FLUSH_EVERY: u32 = 100;
const KILL_AFTER_FLUSHED: u32 = 500;
const T0: u64 = 1_718_000_000_000_000_000;

fn state(i: u32) -> BoxState {
    BoxState {
        episode: i / 200,
        step: i % 200,
        state: [
            0.0,
            1.0,
            0.0,
            0.0,
            1.0,
            0.0,
            0.0,
            0.0,
            f64::from(i % 360) / 180.0 - 1.0,
        ],
        x_m: f64::from(i) * 1e-3,
        y_m: -f64::from(i) * 1e-3,
        heading_deg: f64::from(i % 360),
        reward: -0.01,
        done: i % 200 == 199,
        success: false,
    }
}

/// The child's work; in a normal test run (no environment variable) it does nothing.
#[test]
fn child_writer() {
    let Some(dir) = std::env::var_os(CHILD_ENV) else {
        return;
    };
    let mut bag = BagWriter::create(
        &dir,
        WriterOptions {
            chunk_size_bytes: 64 * 1024,
            ..WriterOptions::default()
        },
    )
    .unwrap();
    let started = Instant::now();
    let mut stdout = std::io::stdout();
    for i in 0.. {
        bag.write(STATE_TOPIC, T0 + u64::from(i) * 1000, &state(i))
            .unwrap();
        let written = i + 1;
        if written % FLUSH_EVERY == 0 && written <= KILL_AFTER_FLUSHED {
            bag.flush().unwrap();
            writeln!(stdout, "flushed {written}").unwrap();
            stdout.flush().unwrap();
        }
        // Never outlive a parent that failed to kill us.
        if started.elapsed() > Duration::from_secs(60) {
            break;
        }
    }
    bag.finish().unwrap();
}

#[test]
fn a_sigkilled_writer_is_recovered() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("killed");
    let mut child = Command::new(std::env::current_exe().unwrap())
        .args(["--exact", "child_writer", "--nocapture", "--test-threads=1"])
        .env(CHILD_ENV, &dir)
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let stdout = child.stdout.take().unwrap();
    let mut flushed = 0;
    for line in BufReader::new(stdout).lines() {
        let line = line.unwrap();
        if let Some(n) = line.strip_prefix("flushed ") {
            flushed = n.parse::<u32>().unwrap();
            if flushed >= KILL_AFTER_FLUSHED {
                break;
            }
        }
    }
    assert!(
        flushed >= KILL_AFTER_FLUSHED,
        "the child stopped reporting at {flushed}"
    );
    // Let it write on into unflushed chunks.
    std::thread::sleep(Duration::from_millis(100));
    // Child::kill sends SIGKILL: no destructor, no finish(), no flush of user-space buffers.
    child.kill().unwrap();
    let status = child.wait().unwrap();
    assert_eq!(
        status.signal(),
        Some(9),
        "the child died of SIGKILL: {status}"
    );

    let err = BagReader::open(&dir).unwrap_err();
    assert!(matches!(err, BagError::Unfinished { .. }), "{err}");

    let report = recover(&dir, tmp.path().join("recovered")).unwrap();
    let file = &report.files[0];
    assert!(!file.was_complete, "the killed file has no footer");
    assert!(file.torn_tail.is_some());
    assert!(report.lost().writer_stopped_early);
    let recovered = report.messages_recovered();
    println!(
        "flushed {flushed} before SIGKILL; recovered {recovered}; lost {}; torn tail: {:?}",
        report.lost(),
        file.torn_tail
    );
    assert!(
        recovered >= u64::from(flushed),
        "recovered {recovered} of the {flushed} messages flushed before the kill"
    );
    let messages = BagReader::open(&report.output.dir)
        .unwrap()
        .read_all()
        .unwrap();
    assert_eq!(messages.len() as u64, recovered);
    for (i, (message, decoded)) in messages.iter().enumerate() {
        let i = i as u32;
        assert_eq!(message.log_time_ns, T0 + u64::from(i) * 1000);
        assert_eq!(decoded, &BoxpushMessage::BoxState(state(i)), "message {i}");
    }
}
