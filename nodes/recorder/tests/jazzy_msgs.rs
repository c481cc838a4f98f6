//! boxpush_msgs against real ROS 2 Jazzy: the types the Jazzy toolchain generates from
//! msgs/ (built by scripts/jazzy-env.sh with ament_cmake and rosidl_generate_interfaces),
//! and the standard types boxpush publishes for RViz and Foxglove as the Jazzy wheels ship
//! them (`builtin_interfaces` Time and Duration, `std_msgs` Header and ColorRGBA,
//! `geometry_msgs` Point, Vector3, Quaternion, Pose, Transform and TransformStamped,
//! `sensor_msgs` Image and CompressedImage, `visualization_msgs` Marker, MarkerArray,
//! UVCoordinate and MeshFile), serialized by rclpy 7.1.6 (`rclpy.serialization`), must give
//! our CDR bytes for every message and service part (every byte but the alignment padding,
//! which Fast CDR leaves unwritten, and the end of a fixed-size type, which rmw_fastrtps pads
//! to a multiple of 4 bytes), decode ours to the same
//! values, and their bytes must decode here; every RIHS01 hash the generators compute must be
//! the one we write into bag metadata ([`boxpush_recorder::type_hash`], which
//! `ProjectType::type_hash` and the bag writer use); and each standard type's definition text
//! must be its Jazzy .msg file without comments.
//!
//! `tf2_msgs/msg/TFMessage` is not here: no Jazzy wheel ships tf2_msgs. Its CDR and its hash
//! are checked by the independent readers instead (`tests/visualization.rs`: Foxglove's and
//! rosbags' decoders, rosbags' re-encoding and its RIHS01 hash from its Jazzy typestore); the
//! types it nests (TransformStamped and below) are checked here.
//!
//! Needs the Jazzy venv that `scripts/test` installs; fails (never skips) without it.
#![allow(clippy::unwrap_used)] // a test: unwrapping is the assertion

use std::collections::BTreeMap;
use std::fmt::Debug;
use std::path::{Path, PathBuf};
use std::process::Command;

use boxpush_msgs::{
    from_cdr, to_cdr, AgentDecision, BoxState, ColorRGBA, CompressedImage, Duration, EntropyReport,
    EntropyRow, Header, Image, LockstepStatus, Marker, MarkerArray, MeshFile, Point, Pose,
    PushChoice, Quaternion, ResetWorldRequest, ResetWorldResponse, RosMessage, RotationEvent, Time,
    Transform, TransformStamped, UVCoordinate, Vector3, PACKAGE_NAME,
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
/// the alignment padding in them and whether rmw_fastrtps pads the end.
type CheckBack = Box<dyn Fn(&Path, &[usize], bool)>;

/// One sample value, written as CDR and JSON; checked back once the script has run.
struct Case {
    name: String,
    ros_type: String,
    our_hash: String,
    /// The definition text of a standard (not boxpush_msgs) type.
    standard_definition: Option<&'static str>,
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
        standard_definition: (T::PACKAGE != PACKAGE_NAME).then(T::definition),
        check_back: Box::new(move |dir, padding, end_padded| {
            let path = dir.join(format!("{label}.rclpy.cdr"));
            let theirs =
                std::fs::read(&path).unwrap_or_else(|err| panic!("{}: {err}", path.display()));
            assert_eq!(
                from_cdr::<T>(&theirs).unwrap(),
                msg,
                "{label}: rclpy's bytes decode here to another value"
            );
            // rmw_fastrtps ends the payload of a fixed-size type (no string or sequence in
            // it) on a multiple of 4 bytes, that of any other type after its last field; we
            // always end after the last field. Both are valid CDR of the same value.
            let length = if end_padded {
                ours.len().next_multiple_of(4)
            } else {
                ours.len()
            };
            assert_eq!(theirs.len(), length, "{label}: rclpy's length");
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

// fn-length: table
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
    .into_iter()
    .chain(standard_cases(d))
    .collect()
}

fn header(frame_id: &str) -> Header {
    Header {
        stamp: Time {
            sec: 1_718_000_000,
            nanosec: 999_999_999,
        },
        frame_id: frame_id.to_owned(),
    }
}

/// A marker that fills every field, with edge values: a float32 with no exact decimal form,
/// negative zero, a subnormal float32, extreme integers, non-ASCII text, strings whose
/// lengths leave each following field at another alignment.
fn full_marker() -> Marker {
    Marker {
        header: header("wörld"),
        ns: "box".to_owned(),
        id: i32::MIN,
        type_: Marker::TRIANGLE_LIST,
        action: Marker::DELETEALL,
        pose: Pose {
            position: Point {
                x: 1e300,
                y: -0.0,
                z: 5e-324,
            },
            orientation: Quaternion::from_yaw_deg(37.5),
        },
        scale: Vector3 {
            x: 0.1,
            y: 0.2,
            z: 0.3,
        },
        color: ColorRGBA {
            r: 0.1,
            g: -0.0,
            b: f32::from_bits(1),
            a: 1e38,
        },
        lifetime: Duration {
            sec: -1,
            nanosec: u32::MAX,
        },
        frame_locked: true,
        points: (0..3)
            .map(|i| Point {
                x: f64::from(i),
                y: f64::from(i) / 3.0,
                z: -1.5,
            })
            .collect(),
        colors: vec![
            ColorRGBA {
                r: 1.0,
                g: 0.5,
                b: 0.25,
                a: 0.75,
            };
            3
        ],
        texture_resource: "embedded://t".to_owned(),
        texture: CompressedImage {
            header: header("c"),
            format: "png".to_owned(),
            data: vec![0x89, b'P', b'N', b'G', 0, 255, 7],
        },
        uv_coordinates: vec![
            UVCoordinate { u: 0.0, v: 1.0 },
            UVCoordinate { u: 0.3, v: 0.7 },
        ],
        text: "step 3, θ = 5°".to_owned(),
        mesh_resource: "embedded://m".to_owned(),
        mesh_file: MeshFile {
            filename: "m.stl".to_owned(),
            data: (0..=255).collect(),
        },
        mesh_use_embedded_materials: true,
    }
}

/// The standard types, each on its own and nested in the next.
fn standard_cases(d: &Path) -> Vec<Case> {
    let marker = full_marker();
    let image = Image {
        header: header("analyst"),
        height: 3,
        width: 5,
        encoding: Image::RGB8.to_owned(),
        is_bigendian: 0,
        step: 15,
        // 45 bytes: the payload ends off a multiple of 4.
        data: (0..45u8).map(|i| i.wrapping_mul(37)).collect(),
    };
    vec![
        case(
            d,
            "",
            Time {
                sec: i32::MIN,
                nanosec: 1,
            },
        ),
        case(
            d,
            "",
            Duration {
                sec: i32::MAX,
                nanosec: 999_999_999,
            },
        ),
        case(d, "", header("world")),
        case(d, "_empty", Header::default()),
        case(d, "", marker.color),
        case(d, "", marker.pose.position),
        case(d, "", marker.scale),
        case(d, "", marker.pose.orientation),
        case(d, "", marker.pose),
        case(
            d,
            "",
            Transform {
                translation: Vector3 {
                    x: 3.25,
                    y: -0.0,
                    z: 0.0,
                },
                rotation: Quaternion::from_yaw_deg(-90.0),
            },
        ),
        case(
            d,
            "",
            TransformStamped {
                header: header("world"),
                child_frame_id: "box".to_owned(),
                transform: Transform {
                    translation: Vector3 {
                        x: 1.0,
                        y: 2.0,
                        z: 0.0,
                    },
                    rotation: Quaternion::from_yaw_deg(352.5),
                },
            },
        ),
        case(d, "", marker.uv_coordinates[1]),
        case(d, "", marker.mesh_file.clone()),
        case(d, "", marker.texture.clone()),
        case(d, "", image),
        case(d, "_empty", Image::default()),
        case(d, "", marker.clone()),
        case(d, "_default", Marker::default()),
        case(
            d,
            "",
            MarkerArray {
                markers: vec![
                    marker.clone(),
                    Marker {
                        id: 2,
                        type_: Marker::CUBE,
                        ..Marker::default()
                    },
                    Marker {
                        ns: "odd".to_owned(),
                        text: "x".to_owned(),
                        ..marker
                    },
                ],
            },
        ),
        case(d, "_empty", MarkerArray::default()),
    ]
}

/// A definition text as lines with single spaces, for comparing texts that may differ in
/// spacing only.
fn normalized(text: &str) -> Vec<String> {
    text.lines()
        .map(|line| line.split_whitespace().collect::<Vec<_>>().join(" "))
        .filter(|line| !line.is_empty())
        .collect()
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
        let end_padded = found["end_padded"].as_bool().unwrap();
        (c.check_back)(d, &padding, end_padded);
    }

    // Every boxpush_msgs type the generators hashed, messages and service parts alike,
    // except the service itself and its _Event message (service introspection, which we
    // neither offer nor record). The .json files also list the types those nest.
    let theirs: BTreeMap<String, String> =
        serde_json::from_value(report["hashes"].clone()).unwrap();
    let ours: BTreeMap<String, String> = cases
        .iter()
        .filter(|c| c.standard_definition.is_none())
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

    // The standard types: each one's hash as its package's type description file (or that
    // of a type nesting it) lists it, and its definition text as its .msg file.
    let definitions: BTreeMap<String, String> =
        serde_json::from_value(report["definitions"].clone()).unwrap();
    let mut standard = 0;
    for c in cases.iter().filter(|c| c.standard_definition.is_some()) {
        let theirs_hash = theirs
            .get(&c.ros_type)
            .unwrap_or_else(|| panic!("{}: no Jazzy hash in {theirs:?}", c.ros_type));
        assert_eq!(
            &c.our_hash, theirs_hash,
            "{}: our RIHS01 hash differs from the Jazzy wheel's",
            c.ros_type
        );
        let text = c.standard_definition.unwrap();
        assert_eq!(
            normalized(text),
            normalized(&definitions[&c.ros_type]),
            "{}: our definition text is not the Jazzy .msg file's",
            c.ros_type
        );
        standard += 1;
    }
    // 16 types (Time to MarkerArray), some in two cases.
    let types: std::collections::BTreeSet<&str> = cases
        .iter()
        .filter(|c| c.standard_definition.is_some())
        .map(|c| c.ros_type.as_str())
        .collect();
    assert_eq!((types.len(), standard), (16, 20), "{types:?}");
}
