//! boxpush_msgs against real ROS 2 Jazzy: the types the Jazzy toolchain generates from
//! msgs/ (built by scripts/jazzy-env.sh with ament_cmake and rosidl_generate_interfaces),
//! serialized by rclpy 7.1.6 (`rclpy.serialization`), must give our CDR bytes for every
//! message and service part (every byte but the alignment padding, which Fast CDR leaves
//! unwritten, and the end padded to 4 bytes), decode ours to the same values, and their
//! bytes must decode here; and every RIHS01 hash the generators compute must be the one we write into bag
//! metadata ([`boxpush_recorder::type_hash`], which `ProjectType::type_hash` and the bag
//! writer use).
//!
//! Needs the Jazzy venv that `scripts/test` installs; fails (never skips) without it.
#![allow(clippy::unwrap_used)] // a test: unwrapping is the assertion

use std::collections::BTreeMap;
use std::fmt::Debug;
use std::path::{Path, PathBuf};
use std::process::Command;

use boxpush_msgs::{
    from_cdr, to_cdr, AgentDecision, BoxState, EntropyReport, EntropyRow, LockstepStatus,
    PushChoice, ResetWorldRequest, ResetWorldResponse, RosMessage, RotationEvent,
};
use boxpush_recorder::type_hash;
use serde_json::Value;

fn jazzy_python() -> PathBuf {
    let python = match std::env::var_os("BOXPUSH_JAZZY_PYTHON") {
        Some(path) => PathBuf::from(path),
        None => Path::new(env!("CARGO_MANIFEST_DIR")).join("../../.venv-jazzy/bin/jazzy-python"),
    };
    assert!(
        python.exists(),
        "no ROS 2 Jazzy Python at {}: run scripts/test (scripts/jazzy-env.sh installs the \
         Jazzy wheels and builds msgs/ with them), or point BOXPUSH_JAZZY_PYTHON at it",
        python.display()
    );
    python
}

/// Decodes rclpy's bytes of one case and holds them against ours, given the positions of
/// the alignment padding in them.
type CheckBack = Box<dyn Fn(&Path, &[usize])>;

/// One sample value, written as CDR and JSON; checked back once the script has run.
struct Case {
    name: String,
    ros_type: String,
    our_hash: String,
    check_back: CheckBack,
}

fn case<T: RosMessage + PartialEq + Debug + 'static>(dir: &Path, label: &str, msg: T) -> Case {
    let name = format!("{}{label}", T::NAME);
    let ours = to_cdr(&msg).unwrap();
    std::fs::write(dir.join(format!("{name}.cdr")), &ours).unwrap();
    std::fs::write(
        dir.join(format!("{name}.json")),
        serde_json::to_string(&msg).unwrap(),
    )
    .unwrap();
    let label = name.clone();
    Case {
        name,
        ros_type: T::ros_type_name(),
        our_hash: type_hash::<T>(),
        check_back: Box::new(move |dir, padding| {
            let path = dir.join(format!("{label}.rclpy.cdr"));
            let theirs =
                std::fs::read(&path).unwrap_or_else(|err| panic!("{}: {err}", path.display()));
            assert_eq!(
                from_cdr::<T>(&theirs).unwrap(),
                msg,
                "{label}: rclpy's bytes decode here to another value"
            );
            // rmw_fastrtps ends a payload on a multiple of 4 bytes; we end it after the
            // last field. Both are valid CDR of the same value.
            assert_eq!(
                theirs.len(),
                ours.len().next_multiple_of(4),
                "{label}: rclpy's length"
            );
            // Fast CDR leaves alignment padding unwritten, so only our zeros are checked
            // there; every other byte must be rclpy's.
            for (i, &byte) in theirs.iter().enumerate() {
                if padding.contains(&i) {
                    assert_eq!(ours.get(i).copied().unwrap_or(0), 0, "{label}: padding {i}");
                } else {
                    assert_eq!(
                        Some(byte),
                        ours.get(i).copied(),
                        "{label}: byte {i} differs from rclpy's serialize_message\n\
                         ours:   {ours:02x?}\nrclpy's: {theirs:02x?}\npadding {padding:?}"
                    );
                }
            }
        }),
    }
}

fn cases(d: &Path) -> Vec<Case> {
    vec![
        case(
            d,
            "",
            BoxState {
                episode: u32::MAX,
                step: 7,
                state: [
                    0.0,
                    1.0,
                    1.0,
                    0.0,
                    1.0,
                    0.0,
                    0.0,
                    1.0,
                    0.958_333_333_333_333_4,
                ],
                x_m: -0.0,
                y_m: 12.5,
                heading_deg: 352.5,
                reward: f64::MIN_POSITIVE,
                done: false,
                success: true,
            },
        ),
        case(
            d,
            "",
            PushChoice {
                agent_id: 0,
                episode: 3,
                step: u32::MAX,
                region: PushChoice::REGION_1,
            },
        ),
        case(
            d,
            "",
            RotationEvent {
                episode: 2,
                step: 0,
                rotation_deg: 7.5,
                box_x_m: -1e300,
                box_y_m: 4.25,
                heading_deg: 0.0,
                collided: false,
                team_size: 20,
                pushing_agents: 19,
            },
        ),
        case(
            d,
            "",
            AgentDecision {
                agent_id: 19,
                episode: 1,
                step: 2,
                q_values: [-3.5, 0.0, 1e-310, 2.0, f64::MAX, -0.25],
                region: PushChoice::REGION_5,
                explored: false,
                epsilon: 1.0,
            },
        ),
        case(
            d,
            "",
            LockstepStatus {
                episode: 5,
                step: 99,
                team_size: 3,
                absent_agents: vec![0, 1, 2],
                steps_total: u64::MAX,
                absent_total: 1,
                late_choices: 0,
                future_choices: 7,
                duplicate_choices: 0,
                invalid_region_choices: 9,
                unknown_agent_choices: 1,
            },
        ),
        // An empty sequence: only its length is written.
        case(
            d,
            "_empty",
            LockstepStatus {
                episode: 0,
                step: 0,
                team_size: 1,
                absent_agents: vec![],
                steps_total: 0,
                absent_total: 0,
                late_choices: 0,
                future_choices: 0,
                duplicate_choices: 0,
                invalid_region_choices: 0,
                unknown_agent_choices: 0,
            },
        ),
        case(
            d,
            "",
            EntropyRow {
                team_size: 10,
                total_entropy_bits: std::f64::consts::LOG2_10,
                effective_entropy_bits: 0.0,
                monte_carlo_effective_entropy_bits: -0.0,
                monte_carlo_standard_error_bits: 1e-9,
            },
        ),
        case(
            d,
            "",
            EntropyReport {
                unit_rotation_deg: 5.0,
                threshold_deg: 12.5,
                optimal_team_size: 3,
                episodes_analysed: 1232,
                rows: (1..=5)
                    .map(|n| EntropyRow {
                        team_size: n,
                        total_entropy_bits: f64::from(n).sqrt(),
                        effective_entropy_bits: f64::from(n) / 7.0,
                        monte_carlo_effective_entropy_bits: f64::from(n) / 7.0 + 1e-4,
                        monte_carlo_standard_error_bits: 1.0 / f64::from(n * 3),
                    })
                    .collect(),
            },
        ),
        // A nested sequence with no element.
        case(
            d,
            "_empty",
            EntropyReport {
                unit_rotation_deg: 0.0,
                threshold_deg: 0.0,
                optimal_team_size: 0,
                episodes_analysed: 0,
                rows: vec![],
            },
        ),
        case(d, "", ResetWorldRequest { seed: u64::MAX }),
        case(
            d,
            "",
            ResetWorldResponse {
                accepted: false,
                episode: 17,
            },
        ),
    ]
}

#[test]
fn rclpy_on_jazzy_serializes_every_type_to_our_bytes_and_hashes_it_as_our_bags_do() {
    let python = jazzy_python();
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let cases = cases(d);
    let manifest: Vec<Value> = cases
        .iter()
        .map(|c| {
            serde_json::json!({"name": c.name, "ros_type": c.ros_type,
                               "cdr": format!("{}.cdr", c.name), "json": format!("{}.json", c.name)})
        })
        .collect();
    std::fs::write(
        d.join("manifest.json"),
        serde_json::to_string(&manifest).unwrap(),
    )
    .unwrap();

    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/jazzy_msgs.py");
    let output = Command::new(&python)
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
        "jazzy_msgs.py failed ({}):\n{stderr}",
        output.status
    );
    let report: Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("report.json")).unwrap()).unwrap();

    for c in &cases {
        let found = &report["cases"][&c.name];
        assert_eq!(
            found["problems"],
            serde_json::json!([]),
            "{}: rclpy decodes our bytes to other values",
            c.name
        );
        let padding: Vec<usize> = serde_json::from_value(found["padding"].clone()).unwrap();
        (c.check_back)(d, &padding);
    }

    // Every boxpush_msgs type the generators hashed, messages and service parts alike,
    // except the service itself and its _Event message (service introspection, which we
    // neither offer nor record). The .json files also list the types those nest.
    let theirs: BTreeMap<String, String> =
        serde_json::from_value(report["hashes"].clone()).unwrap();
    let ours: BTreeMap<String, String> = cases
        .iter()
        .map(|c| (c.ros_type.clone(), c.our_hash.clone()))
        .collect();
    let generated: BTreeMap<String, String> = theirs
        .iter()
        .filter(|(name, _)| {
            name.starts_with("boxpush_msgs/")
                && name.as_str() != "boxpush_msgs/srv/ResetWorld"
                && !name.ends_with("_Event")
        })
        .map(|(n, h)| (n.clone(), h.clone()))
        .collect();
    assert_eq!(
        generated.keys().collect::<Vec<_>>(),
        ours.keys().collect::<Vec<_>>(),
        "the generated types are the ones this test covers: {theirs:?}"
    );
    for (name, hash) in &generated {
        assert!(
            hash.starts_with("RIHS01_") && hash.len() == 71,
            "{name}: {hash}"
        );
        assert_eq!(
            &ours[name], hash,
            "{name}: our RIHS01 hash differs from the Jazzy generators'"
        );
    }
}
