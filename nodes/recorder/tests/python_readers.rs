//! Interop with independent implementations, both ways: Python rosbags (AnyReader, the
//! rosbag2 Reader) and mcap-ros2-support must read our bags to the values written, with the
//! metadata, QoS and type hashes rosbags expects; and bags that rosbags' Writer produces
//! (MCAP and sqlite3 storage) must read here to the values given to it.
//!
//! Needs the venv that `scripts/test` installs; fails (never skips) without it.
#![allow(clippy::unwrap_used)] // a test: unwrapping is the assertion

use std::path::{Path, PathBuf};
use std::process::Command;

use boxpush_msgs::{
    BoxState, EntropyReport, EntropyRow, LockstepStatus, PushChoice, RosMessage, RotationEvent,
    DIAGNOSTICS_TOPIC, ENTROPY_REPORT_TOPIC, PUSH_CHOICE_TOPIC, ROTATION_TOPIC, STATE_TOPIC,
};
use boxpush_recorder::{
    recover, BagReader, BagWriter, BoxpushMessage, QosProfile, StorageKind, WriterOptions,
};
use serde_json::{json, Value};

fn python() -> PathBuf {
    let python = match std::env::var_os("BOXPUSH_PYTHON") {
        Some(path) => PathBuf::from(path),
        None => Path::new(env!("CARGO_MANIFEST_DIR")).join("../../.venv/bin/python"),
    };
    assert!(
        python.exists(),
        "no Python at {} for the bag interop tests: run scripts/test (it installs the project \
         venv with rosbags and mcap-ros2-support), or point BOXPUSH_PYTHON at a python with \
         rosbags==0.11.9 and mcap-ros2-support==0.6.0",
        python.display()
    );
    python
}

/// Runs tests/read_with_python.py and returns its stdout; fails the test on a non-zero exit.
fn run_script(mode: &str, case_dir: &Path) -> String {
    let python = python();
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/read_with_python.py");
    let output = Command::new(&python)
        .arg(&script)
        .arg(mode)
        .arg(case_dir)
        .output()
        .unwrap_or_else(|err| panic!("cannot run {}: {err}", python.display()));
    let stdout = String::from_utf8_lossy(&output.stdout).into_owned();
    let stderr = String::from_utf8_lossy(&output.stderr);
    println!("{stdout}");
    eprintln!("{stderr}");
    assert!(
        output.status.success(),
        "read_with_python.py {mode} failed ({}):\n{stderr}",
        output.status
    );
    stdout
}

const ROW_TOPIC: &str = "/test/entropy_row";
const T0: u64 = 1_718_000_000_123_456_789;

/// (log time, topic, message) samples of all six types, with edge values: extreme integers,
/// negative zero, subnormal and huge floats.
fn samples() -> Vec<(u64, &'static str, BoxpushMessage)> {
    let mut out = Vec::new();
    for i in 0..24u32 {
        let t = T0 + u64::from(i) * 33_333_333;
        let f = f64::from(i);
        if i % 4 == 1 {
            out.push((
                t + 3,
                DIAGNOSTICS_TOPIC,
                BoxpushMessage::LockstepStatus(LockstepStatus {
                    episode: i / 5,
                    step: i % 5,
                    team_size: 3,
                    absent_agents: (0..i % 3).collect(),
                    steps_total: u64::from(i),
                    absent_total: u64::MAX - u64::from(i),
                    late_choices: 1,
                    future_choices: 0,
                    duplicate_choices: 2,
                    invalid_region_choices: 3,
                    unknown_agent_choices: 4,
                }),
            ));
        }
        out.push((
            t,
            STATE_TOPIC,
            BoxpushMessage::BoxState(BoxState {
                episode: u32::MAX - i,
                step: i,
                state: [1.0, 0.0, -0.0, 1.0, 0.0, 1.0, 0.0, 0.0, f / 24.0 - 1.0],
                x_m: 0.1 * f,
                y_m: -1e-310,
                heading_deg: 359.999_999_999,
                reward: if i == 3 { f64::MAX } else { -0.01 },
                done: i % 5 == 4,
                success: i == 19,
            }),
        ));
        out.push((
            t + 1,
            PUSH_CHOICE_TOPIC,
            BoxpushMessage::PushChoice(PushChoice {
                agent_id: i % 3,
                episode: i / 5,
                step: i % 5,
                region: PushChoice::REGIONS[(i % 6) as usize],
            }),
        ));
        out.push((
            t + 2,
            ROTATION_TOPIC,
            BoxpushMessage::RotationEvent(RotationEvent {
                episode: i / 5,
                step: i % 5,
                rotation_deg: -3.75 * f,
                box_x_m: 1e300,
                box_y_m: f.sqrt(),
                heading_deg: f64::from(i % 72) * 5.0,
                collided: i % 4 == 1,
                team_size: 3,
                pushing_agents: 3 - i % 2,
            }),
        ));
        if i % 6 == 0 {
            let rows: Vec<EntropyRow> = (1..=i / 6 + 1)
                .map(|n| EntropyRow {
                    team_size: n,
                    total_entropy_bits: f64::from(n).log2() + 0.1,
                    effective_entropy_bits: f64::from(n) * 0.3,
                    monte_carlo_effective_entropy_bits: f64::from(n) * 0.3 - 1e-3,
                    monte_carlo_standard_error_bits: 1.0 / f64::from(n * 1000),
                })
                .collect();
            out.push((
                t + 2,
                ROW_TOPIC,
                BoxpushMessage::EntropyRow(rows[0].clone()),
            ));
            out.push((
                t + 3,
                ENTROPY_REPORT_TOPIC,
                BoxpushMessage::EntropyReport(EntropyReport {
                    unit_rotation_deg: 2.5,
                    threshold_deg: 10.0,
                    optimal_team_size: 4,
                    episodes_analysed: u64::MAX - u64::from(i),
                    rows,
                }),
            ));
        }
    }
    out
}

fn type_and_value(msg: &BoxpushMessage) -> (String, Value) {
    let (type_name, value) = match msg {
        BoxpushMessage::BoxState(m) => (BoxState::ros_type_name(), serde_json::to_value(m)),
        BoxpushMessage::PushChoice(m) => (PushChoice::ros_type_name(), serde_json::to_value(m)),
        BoxpushMessage::RotationEvent(m) => {
            (RotationEvent::ros_type_name(), serde_json::to_value(m))
        }
        BoxpushMessage::EntropyRow(m) => (EntropyRow::ros_type_name(), serde_json::to_value(m)),
        BoxpushMessage::EntropyReport(m) => {
            (EntropyReport::ros_type_name(), serde_json::to_value(m))
        }
        BoxpushMessage::LockstepStatus(m) => {
            (LockstepStatus::ros_type_name(), serde_json::to_value(m))
        }
        // tests/visualization.rs has the standard types.
        other => panic!("no sample of {other:?} here"),
    };
    (type_name, value.unwrap())
}

fn messages_json(samples: &[(u64, &str, BoxpushMessage)]) -> Vec<Value> {
    samples
        .iter()
        .map(|(t, topic, msg)| {
            let (type_name, value) = type_and_value(msg);
            json!({"topic": topic, "type": type_name, "log_time_ns": t, "value": value})
        })
        .collect()
}

fn write_one(bag: &mut BagWriter, t: u64, topic: &str, msg: &BoxpushMessage) {
    match msg {
        BoxpushMessage::BoxState(m) => bag.write(topic, t, m),
        BoxpushMessage::PushChoice(m) => bag.write(topic, t, m),
        BoxpushMessage::RotationEvent(m) => bag.write(topic, t, m),
        BoxpushMessage::EntropyRow(m) => bag.write(topic, t, m),
        BoxpushMessage::EntropyReport(m) => bag.write(topic, t, m),
        BoxpushMessage::LockstepStatus(m) => bag.write(topic, t, m),
        other => panic!("no sample of {other:?} here"),
    }
    .unwrap();
}

#[test]
fn rosbags_and_mcap_ros2_read_our_bags() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run_interop");
    let samples = samples();
    let mut bag = BagWriter::create(
        &dir,
        WriterOptions {
            // Several chunks, so readers must follow chunk and message indexes.
            chunk_size_bytes: 4096,
            ..WriterOptions::default()
        },
    )
    .unwrap();
    bag.add_topic::<BoxState>(STATE_TOPIC, &[QosProfile::reliable_keep_last(10)])
        .unwrap();
    bag.add_topic::<RotationEvent>(ROTATION_TOPIC, &[QosProfile::reliable_keep_last(1000)])
        .unwrap();
    bag.add_topic::<EntropyReport>(
        ENTROPY_REPORT_TOPIC,
        &[QosProfile::reliable_keep_last(1).transient_local()],
    )
    .unwrap();
    for (t, topic, msg) in &samples {
        write_one(&mut bag, *t, topic, msg);
    }
    let summary = bag.finish().unwrap();
    let case = json!({
        "bag_dir": dir,
        "mcap": summary.mcap_path,
        "messages": messages_json(&samples),
        "qos_depth": {STATE_TOPIC: 10, ROTATION_TOPIC: 1000, ENTROPY_REPORT_TOPIC: 1},
    });
    std::fs::write(
        tmp.path().join("expected.json"),
        serde_json::to_string_pretty(&case).unwrap(),
    )
    .unwrap();
    let stdout = run_script("read", tmp.path());
    for check in [
        "ok AnyReader directory",
        "ok AnyReader mcap file",
        "ok Reader metadata and type hashes",
        "ok mcap_ros2 DecoderFactory",
        "ok mcap_ros2 read_ros2_messages",
    ] {
        assert!(
            stdout.lines().any(|l| l.starts_with(check)),
            "read_with_python.py did not report `{check}`:\n{stdout}"
        );
    }
}

#[test]
fn we_read_bags_that_rosbags_writes() {
    let tmp = tempfile::tempdir().unwrap();
    let samples = samples();
    std::fs::write(
        tmp.path().join("input.json"),
        serde_json::to_string_pretty(&json!({"messages": messages_json(&samples)})).unwrap(),
    )
    .unwrap();
    run_script("write", tmp.path());
    // Our reader orders equal log times by file order, and rosbags wrote in sample order.
    let mut want: Vec<(u64, String, BoxpushMessage)> = samples
        .iter()
        .map(|(t, topic, m)| (*t, (*topic).to_owned(), m.clone()))
        .collect();
    want.sort_by_key(|(t, _, _)| *t);
    for (dir, storage, file) in [
        ("bag_mcap", StorageKind::Mcap, "bag_mcap.mcap"),
        ("bag_sqlite3", StorageKind::Sqlite3, "bag_sqlite3.db3"),
    ] {
        let dir = tmp.path().join(dir);
        // The directory (through rosbags' metadata.yaml), then the bare storage file.
        for path in [dir.clone(), dir.join(file)] {
            // Strict opening also checks that the RIHS01 hashes rosbags recorded equal ours.
            let reader = BagReader::open(&path).unwrap_or_else(|err| panic!("{err}"));
            let info = reader.info();
            assert_eq!(info.storage, storage, "{}", path.display());
            assert_eq!(info.message_count, samples.len() as u64);
            assert_eq!(info.topics.len(), 6);
            // rosbags' MCAP channels carry no topic_type_hash; its metadata.yaml and its
            // sqlite3 topics table do.
            let hashes_recorded = path.is_dir() || storage == StorageKind::Sqlite3;
            for topic in &info.topics {
                let project_type = topic.project_type.unwrap();
                assert_eq!(
                    topic.type_description_hash,
                    if hashes_recorded {
                        project_type.type_hash()
                    } else {
                        String::new()
                    },
                    "{}: rosbags' hash of {}",
                    path.display(),
                    topic.type_name
                );
            }
            if path.is_dir() {
                assert_eq!(info.ros_distro.as_deref(), Some("rosbags"));
            }
            let got: Vec<(u64, String, BoxpushMessage)> = reader
                .read_all()
                .unwrap_or_else(|err| panic!("{err}"))
                .into_iter()
                .map(|(m, d)| (m.log_time_ns, m.topic.to_string(), d))
                .collect();
            assert_eq!(got, want, "{}", path.display());
        }
    }
    // Recovering rosbags' MCAP bag (a finished one) gives the same messages, and supplies
    // the type hashes its channels lack from their schemas.
    let report = recover(tmp.path().join("bag_mcap"), tmp.path().join("again")).unwrap();
    assert!(report.source_was_intact());
    let reader = BagReader::open(&report.output.dir).unwrap();
    for topic in &reader.info().topics {
        assert_eq!(
            topic.type_description_hash,
            topic.project_type.unwrap().type_hash()
        );
    }
    let got: Vec<(u64, String, BoxpushMessage)> = reader
        .read_all()
        .unwrap()
        .into_iter()
        .map(|(m, d)| (m.log_time_ns, m.topic.to_string(), d))
        .collect();
    assert_eq!(got, want);
}
