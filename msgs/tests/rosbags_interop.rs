//! Interop with an independent implementation: Python `rosbags` (in the project venv) must
//! parse every interface file and schema text, decode our CDR bytes to the same values, and
//! its own encoding must decode here to the same messages, byte for byte.
//!
//! Needs the venv that `scripts/test` installs; fails (never skips) without it.
#![allow(clippy::unwrap_used)] // a test: unwrapping is the assertion

use std::fmt::Debug;
use std::path::{Path, PathBuf};
use std::process::Command;

use boxpush_msgs::{
    from_cdr, to_cdr, AgentDecision, BoxState, EntropyReport, EntropyRow, LockstepStatus,
    PushChoice, ResetWorldRequest, ResetWorldResponse, RosMessage, RotationEvent,
};

fn python() -> PathBuf {
    let python = match std::env::var_os("BOXPUSH_PYTHON") {
        Some(path) => PathBuf::from(path),
        None => Path::new(env!("CARGO_MANIFEST_DIR")).join("../.venv/bin/python"),
    };
    assert!(
        python.exists(),
        "no Python at {} for the rosbags interop test: run scripts/test (it installs the \
         project venv with rosbags), or point BOXPUSH_PYTHON at a python with rosbags==0.11.9",
        python.display()
    );
    python
}

/// One sample value: written as CDR, JSON and schema text, checked back after the script ran.
struct Case {
    name: &'static str,
    ros_type: String,
    /// Decodes rosbags' re-encoding and compares it with the sample and our bytes.
    check_back: Box<dyn Fn()>,
}

fn case<T: RosMessage + PartialEq + Debug + 'static>(dir: &Path, msg: T) -> Case {
    let name = T::NAME;
    let ours = to_cdr(&msg).unwrap();
    std::fs::write(dir.join(format!("{name}.cdr")), &ours).unwrap();
    std::fs::write(
        dir.join(format!("{name}.json")),
        serde_json::to_string_pretty(&msg).unwrap(),
    )
    .unwrap();
    std::fs::write(dir.join(format!("{name}.schema.txt")), T::schema_text()).unwrap();
    let dir = dir.to_path_buf();
    Case {
        name,
        ros_type: T::ros_type_name(),
        check_back: Box::new(move || {
            let path = dir.join(format!("{name}.rosbags.cdr"));
            let theirs =
                std::fs::read(&path).unwrap_or_else(|err| panic!("{}: {err}", path.display()));
            assert_eq!(
                from_cdr::<T>(&theirs).unwrap(),
                msg,
                "{name} from rosbags' bytes"
            );
            assert_eq!(
                theirs, ours,
                "{name}: rosbags encodes other bytes than to_cdr"
            );
        }),
    }
}

#[test]
fn rosbags_decodes_our_bytes_and_schemas() {
    let python = python();
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let cases = cases(d);
    write_manifest(d, &cases);
    let stdout = run_rosbags_check(&python, d);
    for c in &cases {
        for line in [format!("ok {}", c.name), format!("ok schema {}", c.name)] {
            assert!(
                stdout
                    .lines()
                    .any(|l| l == line || l.starts_with(&format!("{line} "))),
                "rosbags_check.py did not report `{line}`:\n{stdout}"
            );
        }
        (c.check_back)();
    }
}

/// One value of every boxpush_msgs type, written under `d`.
// fn-length: table
fn cases(d: &Path) -> Vec<Case> {
    vec![
        case(
            d,
            BoxState {
                episode: 41,
                step: 199,
                state: [1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 1.0, -0.375],
                x_m: 0.1,
                y_m: -3.75,
                heading_deg: 292.5,
                reward: -0.1,
                done: true,
                success: false,
            },
        ),
        case(
            d,
            PushChoice {
                agent_id: 9,
                episode: 41,
                step: 199,
                region: PushChoice::REGION_6,
            },
        ),
        case(
            d,
            RotationEvent {
                episode: 41,
                step: 199,
                rotation_deg: -3.75,
                box_x_m: 0.1,
                box_y_m: 1e-300,
                heading_deg: 359.5,
                collided: true,
                team_size: 7,
                pushing_agents: 5,
            },
        ),
        case(
            d,
            AgentDecision {
                agent_id: 3,
                episode: 41,
                step: 199,
                q_values: [0.5, -1.25, 3.0, f64::MIN_POSITIVE, -0.0, 7.0],
                region: PushChoice::REGION_3,
                explored: true,
                epsilon: 0.05,
            },
        ),
        case(
            d,
            LockstepStatus {
                episode: 41,
                step: 199,
                team_size: 10,
                absent_agents: vec![2, 7],
                steps_total: 1000,
                absent_total: 12,
                late_choices: 1,
                future_choices: 2,
                duplicate_choices: 3,
                invalid_region_choices: 4,
                unknown_agent_choices: u64::MAX,
            },
        ),
        case(
            d,
            EntropyRow {
                team_size: 3,
                total_entropy_bits: 1.584_962_500_721_156,
                effective_entropy_bits: 0.1,
                monte_carlo_effective_entropy_bits: 0.099_9,
                monte_carlo_standard_error_bits: 2.5e-4,
            },
        ),
        case(
            d,
            EntropyReport {
                unit_rotation_deg: 0.1,
                threshold_deg: -3.75,
                optimal_team_size: 4,
                episodes_analysed: u64::MAX - 2,
                rows: (1..=4)
                    .map(|n| EntropyRow {
                        team_size: n,
                        total_entropy_bits: f64::from(n).log2() + 0.1,
                        effective_entropy_bits: f64::from(n) * 0.3,
                        monte_carlo_effective_entropy_bits: f64::from(n) * 0.3 - 1e-3,
                        monte_carlo_standard_error_bits: 1.0 / f64::from(n * 1000),
                    })
                    .collect(),
            },
        ),
        case(
            d,
            ResetWorldRequest {
                seed: 0xdead_beef_cafe_f00d,
            },
        ),
        case(
            d,
            ResetWorldResponse {
                accepted: true,
                episode: 42,
            },
        ),
    ]
}

/// What rosbags_check.py reads: each case's name, type and files.
fn write_manifest(d: &Path, cases: &[Case]) {
    let manifest: Vec<serde_json::Value> = cases
        .iter()
        .map(|c| {
            serde_json::json!({
                "name": c.name,
                "ros_type": c.ros_type,
                "cdr": format!("{}.cdr", c.name),
                "json": format!("{}.json", c.name),
                "schema": format!("{}.schema.txt", c.name),
            })
        })
        .collect();
    std::fs::write(
        d.join("manifest.json"),
        serde_json::to_string_pretty(&manifest).unwrap(),
    )
    .unwrap();
}

/// Runs rosbags_check.py on `d`, which must succeed; returns what it printed.
fn run_rosbags_check(python: &Path, d: &Path) -> String {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/rosbags_check.py");
    let output = Command::new(python)
        .arg(&script)
        .arg(d)
        .output()
        .unwrap_or_else(|err| panic!("cannot run {}: {err}", python.display()));
    let stdout = String::from_utf8_lossy(&output.stdout);
    let stderr = String::from_utf8_lossy(&output.stderr);
    println!("{stdout}");
    eprintln!("{stderr}");
    assert!(
        output.status.success(),
        "rosbags_check.py failed ({}):\n{stderr}",
        output.status
    );
    stdout.into_owned()
}
