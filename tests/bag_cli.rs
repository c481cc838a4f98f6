//! `boxpush bag info` and `boxpush bag recover`: what they print, and exit status 2 with the
//! file named for input that is not a usable bag.

use std::path::Path;

use boxpush_msgs::{PushChoice, RotationEvent, PUSH_CHOICE_TOPIC, ROTATION_TOPIC};
use boxpush_recorder::{BagWriter, WriterOptions};

use crate::util::{boxpush, text};

const T0: u64 = 1_704_067_200_000_000_000;

/// Writes `n` rotation events and push choices; leaves the bag unfinished (as a killed
/// recorder does: the writer is leaked, nothing after the last flush reaches the file) when
/// `finish` is false.
fn write_bag(dir: &Path, n: u32, finish: bool) {
    let mut bag = BagWriter::create(
        dir,
        WriterOptions {
            chunk_size_bytes: 1024,
            ..WriterOptions::default()
        },
    )
    .expect("create bag");
    for i in 0..n {
        let t = T0 + u64::from(i) * 1_000_000;
        let event = RotationEvent {
            episode: 0,
            step: i,
            rotation_deg: 2.5,
            box_x_m: 0.0,
            box_y_m: 0.0,
            heading_deg: 0.0,
            collided: false,
            team_size: 2,
            pushing_agents: 2,
        };
        bag.write(ROTATION_TOPIC, t, &event).expect("write");
        let choice = PushChoice {
            agent_id: i % 2,
            episode: 0,
            step: i,
            region: PushChoice::REGION_1,
        };
        bag.write(PUSH_CHOICE_TOPIC, t + 1, &choice).expect("write");
    }
    if finish {
        bag.finish().expect("finish");
    } else {
        bag.flush().expect("flush");
        std::mem::forget(bag);
    }
}

#[test]
fn info_prints_topics_counts_and_times() {
    let tmp = tempfile::tempdir().expect("tempdir");
    write_bag(&tmp.path().join("run"), 50, true);
    let output = boxpush(tmp.path(), &["bag", "info", "run", "--check"]);
    let stdout = text(&output.stdout);
    assert!(output.status.success(), "stderr: {}", text(&output.stderr));
    assert!(
        stdout.contains("storage:     mcap (run/run_0.mcap)"),
        "{stdout}"
    );
    assert!(stdout.contains("messages:    100"), "{stdout}");
    // The last message is at T0 + 49 ms + 1 ns.
    assert!(stdout.contains("duration:    0.049000001 s"), "{stdout}");
    assert!(
        stdout.contains("start:       2024-01-01T00:00:00.000000000Z"),
        "{stdout}"
    );
    assert!(
        stdout.contains("end:         2024-01-01T00:00:00.049000001Z"),
        "{stdout}"
    );
    let rotation = stdout
        .lines()
        .find(|l| l.trim_start().starts_with(ROTATION_TOPIC))
        .unwrap_or_else(|| panic!("{stdout}"));
    assert!(
        rotation.contains("boxpush_msgs/msg/RotationEvent"),
        "{rotation}"
    );
    assert!(rotation.trim_end().ends_with(" 50"), "{rotation}");
    assert!(stdout.contains("check:       all 100 messages"), "{stdout}");
}

#[test]
fn recover_rewrites_a_killed_recording_and_reports_the_loss() {
    let tmp = tempfile::tempdir().expect("tempdir");
    write_bag(&tmp.path().join("killed"), 60, false);

    let output = boxpush(tmp.path(), &["bag", "info", "killed"]);
    assert_eq!(output.status.code(), Some(2), "{}", text(&output.stdout));
    let stderr = text(&output.stderr);
    assert!(
        stderr.contains("killed: the bag was never finished"),
        "{stderr}"
    );
    assert!(stderr.contains("boxpush bag recover"), "{stderr}");

    let output = boxpush(tmp.path(), &["bag", "recover", "killed"]);
    let stdout = text(&output.stdout);
    assert!(output.status.success(), "stderr: {}", text(&output.stderr));
    assert!(
        stdout.contains("recovered 120 messages from killed into killed_recovered"),
        "{stdout}"
    );
    assert!(stdout.contains("unfinished at byte"), "{stdout}");
    assert!(
        stdout.contains("lost: none that can be counted"),
        "{stdout}"
    );
    assert!(stdout.contains("not yet flushed"), "{stdout}");
    let output = boxpush(tmp.path(), &["bag", "info", "killed_recovered"]);
    assert!(output.status.success(), "stderr: {}", text(&output.stderr));
    assert!(text(&output.stdout).contains("messages:    120"));

    // Never over an existing directory.
    let output = boxpush(
        tmp.path(),
        &["bag", "recover", "killed", "--out", "killed_recovered"],
    );
    assert_eq!(output.status.code(), Some(2));
    assert!(text(&output.stderr).contains("killed_recovered: already exists"));
}

#[test]
fn files_that_are_not_bags_exit_2_naming_the_file() {
    let tmp = tempfile::tempdir().expect("tempdir");
    std::fs::write(
        tmp.path().join("plot.png"),
        b"\x89PNG\r\n\x1a\n\0\0\0\rIHDR",
    )
    .expect("write");
    std::fs::write(tmp.path().join("notes.txt"), "not a bag\n").expect("write");
    for (args, needle) in [
        (
            vec!["bag", "info", "plot.png"],
            "plot.png: not a rosbag2 bag: it is a PNG image",
        ),
        (
            vec!["bag", "recover", "notes.txt"],
            "notes.txt: not a rosbag2 bag",
        ),
        (
            vec!["bag", "info", "absent"],
            "absent: opening: No such file",
        ),
    ] {
        let output = boxpush(tmp.path(), &args);
        assert_eq!(output.status.code(), Some(2), "{args:?}");
        let stderr = text(&output.stderr);
        assert!(stderr.contains(needle), "{args:?}: {stderr}");
    }
    assert!(
        !tmp.path().join("notes_recovered").exists(),
        "nothing is written"
    );
}
