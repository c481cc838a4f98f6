//! The visualization topics in bags, read by independent readers: the world's markers
//! (`visualization_msgs/msg/MarkerArray`), `/tf` (`tf2_msgs/msg/TFMessage`) and the analyst's
//! images (`sensor_msgs/msg/Image`), beside boxpush_msgs' own topics.
//!
//! - A bag laid out as `boxpush record` lays it out (its topics declared by
//!   [`add_recorded_topics`]: full `ros2msg` schemas with every nested type, RIHS01 hashes,
//!   offered QoS), holding every recorded type, is read by Foxglove's own readers
//!   (`tests/foxglove/read_bag.mjs` under Node: @mcap/core's indexed reader with CRC checks
//!   and its stream reader, @foxglove/rosmsg's ros2msg parser, @foxglove/rosmsg2-serialization's
//!   MessageReader, whose MessageWriter must give our bytes back) and by Python rosbags
//!   (`tests/read_with_python.py`: AnyReader with the bag's schemas, its Jazzy typestore,
//!   mcap-ros2-support), and every value they decode must be the one written, bit for bit.
//! - Bags that rosbags' Writer produces with these types (MCAP and sqlite3 storage) read here
//!   to the values given to it, with rosbags' type hashes equal to ours.
//! - `record` itself, over DDS in this process (ROS domain 160; 160-169 are this file's):
//!   boxpush's own publishers on the four topics, the markers from two writers, the latched
//!   ones published before the recorder starts; the bag holds exactly what was sent, and
//!   Foxglove's readers decode all of it.
//!
//! Needs the Python venv and `tests/foxglove/node_modules`, which `scripts/test` installs;
//! fails (never skips) without them.
#![allow(clippy::unwrap_used)] // a test: unwrapping is the assertion

use std::collections::BTreeMap;
use std::ops::Not;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use boxpush_msgs::{
    to_cdr, BoxState, ColorRGBA, CompressedImage, Header, Image, Marker, MarkerArray, MeshFile,
    Point, Pose, Quaternion, RosMessage, RotationEvent, TFMessage, Time, Transform,
    TransformStamped, UVCoordinate, Vector3, ACTION_MAP_IMAGE_TOPIC, BOX_FRAME,
    ENTROPY_IMAGE_TOPIC, MARKERS_TOPIC, ROTATION_TOPIC, STATE_TOPIC, TF_TOPIC, WORLD_FRAME,
};
use boxpush_recorder::node::{add_recorded_topics, record, recorded_topics, RecorderOptions};
use boxpush_recorder::{
    recover, type_hash, BagReader, BagWriter, BoxpushMessage, ProjectType, StorageKind,
    WriterOptions,
};
use serde_json::{json, Value};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn python() -> PathBuf {
    let python = match std::env::var_os("BOXPUSH_PYTHON") {
        Some(path) => PathBuf::from(path),
        None => root().join(".venv/bin/python"),
    };
    assert!(
        python.exists(),
        "no Python at {}: run scripts/test (it installs the project venv with rosbags and \
         mcap-ros2-support), or point BOXPUSH_PYTHON at a python with rosbags==0.11.9 and \
         mcap-ros2-support==0.6.0",
        python.display()
    );
    python
}

/// Runs tests/foxglove/read_bag.mjs on `mcap` and returns its report.
fn read_with_foxglove(mcap: &Path, out_dir: &Path) -> Value {
    let folder = root().join("tests/foxglove");
    for package in [
        "@mcap/core",
        "@foxglove/rosmsg",
        "@foxglove/rosmsg2-serialization",
        "@foxglove/wasm-zstd",
        "@foxglove/crc",
    ] {
        let installed = folder
            .join("node_modules")
            .join(package)
            .join("package.json");
        assert!(
            installed.exists(),
            "{} is missing: run scripts/test, which installs Foxglove's readers there with \
             `npm ci` from tests/foxglove/package-lock.json (or run `npm ci` in tests/foxglove)",
            installed.display()
        );
    }
    let node = std::env::var_os("BOXPUSH_NODE").unwrap_or_else(|| "node".into());
    let report = out_dir.join("foxglove.json");
    let output = Command::new(&node)
        .arg(folder.join("read_bag.mjs"))
        .arg(mcap)
        .arg(&report)
        .output()
        .unwrap_or_else(|err| {
            panic!(
                "cannot run {node:?} (Node.js, which runs Foxglove's readers; set \
                 BOXPUSH_NODE to it): {err}"
            )
        });
    let stdout = String::from_utf8_lossy(&output.stdout);
    let stderr = String::from_utf8_lossy(&output.stderr);
    println!("{stdout}");
    eprintln!("{stderr}");
    assert!(
        output.status.success(),
        "read_bag.mjs failed ({}):\n{stderr}",
        output.status
    );
    serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap()
}

/// Runs tests/read_with_python.py `mode` on `case_dir` and returns its stdout.
fn run_python(mode: &str, case_dir: &Path) -> String {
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

const T0: u64 = 1_718_000_000_123_456_789;
/// Steps in the sample run.
const STEPS: u32 = 12;

fn header(frame_id: &str, t: u64) -> Header {
    Header {
        stamp: Time::from_nanos(t),
        frame_id: frame_id.to_owned(),
    }
}

fn color(r: f32, g: f32, b: f32, a: f32) -> ColorRGBA {
    ColorRGBA { r, g, b, a }
}

fn point(x: f64, y: f64) -> Point {
    Point { x, y, z: 0.0 }
}

/// The scenery, as the world sends it once: walls, the obstacle, the finish line with a
/// colour per point, a label, a marker that fills every field (texture, mesh), and a
/// DELETEALL.
fn scenery(t: u64) -> MarkerArray {
    let base = Marker {
        header: header(WORLD_FRAME, t),
        ns: "scenery".to_owned(),
        color: color(0.5, 0.5, 0.5, 1.0),
        ..Marker::default()
    };
    MarkerArray {
        markers: vec![
            Marker {
                action: Marker::DELETEALL,
                ..base.clone()
            },
            Marker {
                id: 1,
                type_: Marker::CUBE,
                pose: Pose {
                    position: Point {
                        x: 3.0,
                        y: -0.0,
                        z: 0.05,
                    },
                    orientation: Quaternion::default(),
                },
                scale: Vector3 {
                    x: 6.0,
                    y: 0.1,
                    z: 0.1,
                },
                ..base.clone()
            },
            Marker {
                id: 2,
                type_: Marker::CYLINDER,
                pose: Pose {
                    position: point(2.25, 1.0 / 3.0),
                    orientation: Quaternion::from_yaw_deg(30.0),
                },
                scale: Vector3 {
                    x: 0.8,
                    y: 0.8,
                    z: 0.2,
                },
                color: color(0.9, 0.1, 0.1, 0.7),
                ..base.clone()
            },
            Marker {
                id: 3,
                type_: Marker::LINE_STRIP,
                scale: Vector3 {
                    x: 0.02,
                    y: 0.0,
                    z: 0.0,
                },
                points: vec![point(5.5, 0.0), point(5.5, 2.0), point(5.5, 4.0)],
                colors: vec![
                    color(0.0, 1.0, 0.0, 1.0),
                    color(0.1, 0.2, 0.3, 0.4),
                    color(-0.0, f32::from_bits(1), 1e38, 1.0),
                ],
                ..base.clone()
            },
            Marker {
                id: 4,
                type_: Marker::TEXT_VIEW_FACING,
                pose: Pose {
                    position: Point {
                        x: 5.5,
                        y: 4.2,
                        z: 0.3,
                    },
                    orientation: Quaternion::default(),
                },
                scale: Vector3 {
                    x: 0.0,
                    y: 0.0,
                    z: 0.25,
                },
                text: "finish: θ ≥ 5°".to_owned(),
                ..base.clone()
            },
            Marker {
                id: i32::MAX,
                ns: "every field".to_owned(),
                type_: Marker::MESH_RESOURCE,
                frame_locked: true,
                lifetime: boxpush_msgs::Duration {
                    sec: i32::MIN,
                    nanosec: u32::MAX,
                },
                texture_resource: "embedded://texture".to_owned(),
                texture: CompressedImage {
                    header: header("texture", t),
                    format: "png".to_owned(),
                    data: vec![0x89, b'P', b'N', b'G', 0x0d, 0x0a, 0x1a],
                },
                uv_coordinates: vec![
                    UVCoordinate { u: 0.0, v: 1.0 },
                    UVCoordinate { u: 0.3, v: 0.7 },
                ],
                mesh_resource: "embedded://mesh".to_owned(),
                mesh_file: MeshFile {
                    filename: "box.stl".to_owned(),
                    data: (0..=255).collect(),
                },
                mesh_use_embedded_materials: true,
                ..base
            },
        ],
    }
}

/// The box's pose after step `i`.
fn box_pose(i: u32) -> (f64, f64, f64) {
    let f = f64::from(i);
    (0.5 + 0.1 * f, 2.0 + f.sqrt() / 10.0, 7.5 * f)
}

/// The moving parts after step `i`: the box, the agents at their regions and the trace.
fn moving_parts(i: u32, t: u64) -> MarkerArray {
    let (x, y, yaw) = box_pose(i);
    let base = Marker {
        header: header(WORLD_FRAME, t),
        ns: "moving".to_owned(),
        action: Marker::ADD,
        ..Marker::default()
    };
    MarkerArray {
        markers: vec![
            Marker {
                id: 0,
                type_: Marker::CUBE,
                pose: Pose {
                    position: point(x, y),
                    orientation: Quaternion::from_yaw_deg(yaw),
                },
                scale: Vector3 {
                    x: 0.4,
                    y: 0.3,
                    z: 0.2,
                },
                color: color(0.8, 0.6, 0.2, 1.0),
                ..base.clone()
            },
            Marker {
                id: 1,
                type_: Marker::SPHERE_LIST,
                header: header(BOX_FRAME, t),
                scale: Vector3 {
                    x: 0.1,
                    y: 0.1,
                    z: 0.1,
                },
                points: (0..i % 4 + 1)
                    .map(|k| point(-0.25, f64::from(k) * 0.1 - 0.15))
                    .collect(),
                color: color(0.2, 0.4, 1.0, 1.0),
                ..base.clone()
            },
            Marker {
                id: 2,
                type_: Marker::LINE_STRIP,
                scale: Vector3 {
                    x: 0.01,
                    y: 0.0,
                    z: 0.0,
                },
                points: (0..=i)
                    .map(|k| {
                        let (x, y, _) = box_pose(k);
                        point(x, y)
                    })
                    .collect(),
                color: color(0.0, 0.0, 0.0, 0.5),
                ..base
            },
        ],
    }
}

fn transform(i: u32, t: u64) -> TFMessage {
    let (x, y, yaw) = box_pose(i);
    TFMessage {
        transforms: vec![TransformStamped {
            header: header(WORLD_FRAME, t),
            child_frame_id: BOX_FRAME.to_owned(),
            transform: Transform {
                translation: Vector3 { x, y, z: 0.0 },
                rotation: Quaternion::from_yaw_deg(yaw),
            },
        }],
    }
}

/// An rgb8 image whose every pixel differs from its neighbours.
fn image(width: u32, height: u32, seed: u32, t: u64) -> Image {
    Image {
        header: header("analyst", t),
        height,
        width,
        encoding: Image::RGB8.to_owned(),
        is_bigendian: 0,
        step: width * 3,
        data: (0..width * height * 3)
            .map(|k| (k.wrapping_mul(2_654_435_761).wrapping_add(seed) >> 24) as u8)
            .collect(),
    }
}

fn box_state(i: u32) -> BoxState {
    let (x, y, heading) = box_pose(i);
    BoxState {
        episode: 0,
        step: i,
        state: [1.0, 0.0, -0.0, 1.0, 0.0, 0.0, 1.0, 0.0, f64::from(i) / 24.0],
        x_m: x,
        y_m: y,
        heading_deg: heading,
        reward: -0.01,
        done: i == STEPS - 1,
        success: false,
    }
}

fn rotation(i: u32) -> RotationEvent {
    RotationEvent {
        episode: 0,
        step: i,
        rotation_deg: 7.5,
        box_x_m: box_pose(i).0,
        box_y_m: box_pose(i).1,
        heading_deg: box_pose(i + 1).2,
        collided: false,
        team_size: 3,
        pushing_agents: 2,
    }
}

/// (log time, topic, message) of a short run: the scenery once, then per step the state, the
/// rotation, the moving parts and the box's transform; the analyst's images twice, the
/// second pair larger than a chunk (57,600 and 30,000 bytes) and 97 px wide (rows of 291
/// bytes: the payload ends off a multiple of 4).
fn samples() -> Vec<(u64, &'static str, BoxpushMessage)> {
    let mut out = vec![(T0, MARKERS_TOPIC, BoxpushMessage::MarkerArray(scenery(T0)))];
    for i in 0..STEPS {
        let t = T0 + 1_000 + u64::from(i) * 33_333_333;
        out.push((t, STATE_TOPIC, BoxpushMessage::BoxState(box_state(i))));
        out.push((
            t + 1,
            ROTATION_TOPIC,
            BoxpushMessage::RotationEvent(rotation(i)),
        ));
        out.push((
            t + 2,
            MARKERS_TOPIC,
            BoxpushMessage::MarkerArray(moving_parts(i, t)),
        ));
        out.push((t + 2, TF_TOPIC, BoxpushMessage::TFMessage(transform(i, t))));
        if i == 5 || i == STEPS - 1 {
            let big = i == STEPS - 1;
            let (w, h) = if big { (97, 103) } else { (4, 3) };
            out.push((
                t + 3,
                ACTION_MAP_IMAGE_TOPIC,
                BoxpushMessage::Image(image(w, h, i, t)),
            ));
            let (w, h) = if big { (160, 120) } else { (1, 1) };
            out.push((
                t + 3,
                ENTROPY_IMAGE_TOPIC,
                BoxpushMessage::Image(image(w, h, i + 100, t)),
            ));
        }
    }
    // An empty array (no markers) is a valid message too.
    out.push((
        T0 + 1_000_000_000,
        MARKERS_TOPIC,
        BoxpushMessage::MarkerArray(MarkerArray::default()),
    ));
    out
}

fn type_and_value(msg: &BoxpushMessage) -> (String, Value) {
    let (type_name, value) = match msg {
        BoxpushMessage::BoxState(m) => (BoxState::ros_type_name(), serde_json::to_value(m)),
        BoxpushMessage::RotationEvent(m) => {
            (RotationEvent::ros_type_name(), serde_json::to_value(m))
        }
        BoxpushMessage::MarkerArray(m) => (MarkerArray::ros_type_name(), serde_json::to_value(m)),
        BoxpushMessage::TFMessage(m) => (TFMessage::ros_type_name(), serde_json::to_value(m)),
        BoxpushMessage::Image(m) => (Image::ros_type_name(), serde_json::to_value(m)),
        other => panic!("no sample of {other:?}"),
    };
    (type_name, value.unwrap())
}

fn cdr(msg: &BoxpushMessage) -> Vec<u8> {
    match msg {
        BoxpushMessage::BoxState(m) => to_cdr(m),
        BoxpushMessage::RotationEvent(m) => to_cdr(m),
        BoxpushMessage::MarkerArray(m) => to_cdr(m),
        BoxpushMessage::TFMessage(m) => to_cdr(m),
        BoxpushMessage::Image(m) => to_cdr(m),
        other => panic!("no sample of {other:?}"),
    }
    .unwrap()
}

fn write_one(bag: &mut BagWriter, t: u64, topic: &str, msg: &BoxpushMessage) {
    match msg {
        BoxpushMessage::BoxState(m) => bag.write(topic, t, m),
        BoxpushMessage::RotationEvent(m) => bag.write(topic, t, m),
        BoxpushMessage::MarkerArray(m) => bag.write(topic, t, m),
        BoxpushMessage::TFMessage(m) => bag.write(topic, t, m),
        BoxpushMessage::Image(m) => bag.write(topic, t, m),
        other => panic!("no sample of {other:?}"),
    }
    .unwrap();
}

/// The samples in a bag laid out as the recorder's (every recorded topic declared up front),
/// in 16 KiB zstd chunks so that readers must follow the chunk indexes and meet messages
/// larger than a chunk.
fn write_recorder_bag(dir: &Path, samples: &[(u64, &str, BoxpushMessage)]) -> PathBuf {
    let mut bag = BagWriter::create(
        dir,
        WriterOptions {
            chunk_size_bytes: 16 * 1024,
            ..WriterOptions::default()
        },
    )
    .unwrap();
    add_recorded_topics(&mut bag).unwrap();
    for (t, topic, msg) in samples {
        write_one(&mut bag, *t, topic, msg);
    }
    bag.finish().unwrap().mcap_path
}

/// A value as read_bag.mjs writes it: floats as "f64:" and their bits in hex, integers as
/// decimal text.
fn canonical(value: &Value) -> Value {
    match value {
        Value::Number(n) if n.is_f64() => {
            Value::String(format!("f64:{:016x}", n.as_f64().unwrap().to_bits()))
        }
        Value::Number(n) => Value::String(n.to_string()),
        Value::Array(items) => Value::Array(items.iter().map(canonical).collect()),
        Value::Object(map) => {
            Value::Object(map.iter().map(|(k, v)| (k.clone(), canonical(v))).collect())
        }
        other => other.clone(),
    }
}

/// Messages as (log time, topic, schema, canonical value), sorted, for comparing readers that
/// order messages with equal log times their own way.
fn sorted_messages(items: impl IntoIterator<Item = (u64, String, String, Value)>) -> Vec<String> {
    let mut out: Vec<String> = items
        .into_iter()
        .map(|(t, topic, schema, value)| format!("{t:020} {topic} {schema} {value}"))
        .collect();
    out.sort();
    out
}

fn expected_messages(samples: &[(u64, &str, BoxpushMessage)]) -> Vec<String> {
    sorted_messages(samples.iter().map(|(t, topic, msg)| {
        let (type_name, value) = type_and_value(msg);
        (*t, (*topic).to_owned(), type_name, canonical(&value))
    }))
}

fn foxglove_messages(report: &Value) -> Vec<String> {
    sorted_messages(report["messages"].as_array().unwrap().iter().map(|m| {
        (
            m["log_time"].as_str().unwrap().parse().unwrap(),
            m["topic"].as_str().unwrap().to_owned(),
            m["schema"].as_str().unwrap().to_owned(),
            m["value"].clone(),
        )
    }))
}

/// Checks Foxglove's report of a bag the recorder's topic plan laid out: its channels are the
/// recorder's, with the schemas and hashes of their types, and it decoded exactly `want`.
fn check_foxglove_report(report: &Value, want: &[(u64, &str, BoxpushMessage)]) {
    assert_eq!(report["profile"], "ros2");
    let plan = recorded_topics();
    let channels = report["channels"].as_array().unwrap();
    assert_eq!(channels.len(), plan.len(), "{channels:?}");
    for (channel, topic) in channels.iter().zip(&plan) {
        assert_eq!(channel["topic"], topic.topic);
        assert_eq!(channel["schema"], topic.type_name.as_str());
        assert_eq!(channel["schema_encoding"], "ros2msg");
        assert_eq!(channel["message_encoding"], "cdr");
        let project_type = ProjectType::of_topic(topic.topic).unwrap();
        assert_eq!(
            channel["metadata"]["topic_type_hash"],
            project_type.type_hash().as_str(),
            "{}",
            topic.topic
        );
    }
    let mut counts: BTreeMap<String, u64> = plan.iter().map(|t| (t.topic.to_owned(), 0)).collect();
    for (_, topic, _) in want {
        *counts.get_mut(*topic).unwrap() += 1;
    }
    let theirs: BTreeMap<String, u64> = serde_json::from_value(report["counts"].clone()).unwrap();
    assert_eq!(theirs, counts, "messages per topic");
    assert_eq!(report["stream_reader_messages"], want.len());
    // MessageWriter gave our bytes back for every message but those with a non-ASCII
    // string, which it cannot write (read_bag.mjs says why).
    let non_ascii = want
        .iter()
        .filter(|(_, _, m)| type_and_value(m).1.to_string().is_ascii().not())
        .count();
    assert_eq!(
        (
            report["reencoded"].as_u64(),
            report["not_reencoded"].as_u64()
        ),
        (
            Some((want.len() - non_ascii) as u64),
            Some(non_ascii as u64)
        )
    );
    let got = foxglove_messages(report);
    let expected = expected_messages(want);
    assert_eq!(got.len(), expected.len());
    for (g, e) in got.iter().zip(&expected) {
        assert_eq!(
            g,
            e,
            "Foxglove decoded another value (first 300 characters: {} against {})",
            &g[..g.len().min(300)],
            &e[..e.len().min(300)]
        );
    }
}

#[test]
fn foxglove_decodes_every_message_of_a_bag_of_every_recorded_type() {
    let tmp = tempfile::tempdir().unwrap();
    let samples = samples();
    let mcap = write_recorder_bag(&tmp.path().join("bag"), &samples);
    let report = read_with_foxglove(&mcap, tmp.path());
    check_foxglove_report(&report, &samples);

    // A few values, read straight from Foxglove's decoding.
    let messages = report["messages"].as_array().unwrap();
    let scenery = &messages[0];
    assert_eq!(scenery["topic"], MARKERS_TOPIC);
    assert_eq!(scenery["log_time"], T0.to_string());
    let markers = scenery["value"]["markers"].as_array().unwrap();
    assert_eq!(markers.len(), 6);
    assert_eq!(markers[0]["action"], Marker::DELETEALL.to_string());
    assert_eq!(markers[4]["text"], "finish: θ ≥ 5°");
    assert_eq!(markers[3]["points"].as_array().unwrap().len(), 3);
    // The float32 0.1 as Foxglove reads it: the double nearest to 0.1f32.
    assert_eq!(
        markers[3]["colors"][1]["r"],
        format!("f64:{:016x}", f64::from(0.1f32).to_bits())
    );
    assert_eq!(markers[5]["mesh_file"]["data"][255], "255");
    assert_eq!(markers[5]["header"]["stamp"]["sec"], "1718000000");
    let tf = messages.iter().find(|m| m["topic"] == TF_TOPIC).unwrap();
    assert_eq!(tf["value"]["transforms"][0]["child_frame_id"], BOX_FRAME);
    assert_eq!(
        tf["value"]["transforms"][0]["header"]["frame_id"],
        WORLD_FRAME
    );
    let big = messages
        .iter()
        .rfind(|m| m["topic"] == ENTROPY_IMAGE_TOPIC)
        .unwrap();
    assert_eq!(big["value"]["encoding"], "rgb8");
    assert_eq!(
        (
            big["value"]["width"].as_str(),
            big["value"]["height"].as_str(),
            big["value"]["step"].as_str()
        ),
        (Some("160"), Some("120"), Some("480"))
    );
    assert_eq!(
        big["value"]["data"].as_array().unwrap().len(),
        160 * 120 * 3
    );
}

#[test]
fn rosbags_reads_the_same_bag_with_its_jazzy_types() {
    let tmp = tempfile::tempdir().unwrap();
    let samples = samples();
    let dir = tmp.path().join("bag");
    let mcap = write_recorder_bag(&dir, &samples);
    let messages: Vec<Value> = samples
        .iter()
        .map(|(t, topic, msg)| {
            let (type_name, value) = type_and_value(msg);
            json!({"topic": topic, "type": type_name, "log_time_ns": t, "value": value})
        })
        .collect();
    let depths: serde_json::Map<String, Value> = recorded_topics()
        .iter()
        .map(|t| (t.topic.to_owned(), json!(t.offered_qos.depth)))
        .collect();
    std::fs::write(
        tmp.path().join("expected.json"),
        json!({"bag_dir": dir, "mcap": mcap, "messages": messages, "qos_depth": depths})
            .to_string(),
    )
    .unwrap();
    let stdout = run_python("read", tmp.path());
    let n = samples.len();
    for check in [
        format!("ok AnyReader directory ({n} messages)"),
        format!("ok AnyReader mcap file ({n} messages)"),
        "ok Reader metadata and type hashes".to_owned(),
        format!("ok rosbags Jazzy typestore ({n} messages)"),
        format!("ok mcap_ros2 DecoderFactory ({n} messages)"),
        format!("ok mcap_ros2 read_ros2_messages ({n} messages)"),
    ] {
        assert!(
            stdout.lines().any(|l| l == check),
            "read_with_python.py did not report `{check}`:\n{stdout}"
        );
    }
}

#[test]
fn we_read_visualization_bags_that_rosbags_writes() {
    let tmp = tempfile::tempdir().unwrap();
    let samples = samples();
    let messages: Vec<Value> = samples
        .iter()
        .map(|(t, topic, msg)| {
            let (type_name, value) = type_and_value(msg);
            json!({"topic": topic, "type": type_name, "log_time_ns": t, "value": value})
        })
        .collect();
    std::fs::write(
        tmp.path().join("input.json"),
        json!({ "messages": messages }).to_string(),
    )
    .unwrap();
    run_python("write", tmp.path());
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
        for path in [dir.clone(), dir.join(file)] {
            // Strict opening: every topic is a project topic, and every hash rosbags
            // recorded (metadata.yaml, the sqlite3 topics table) is ours.
            let reader = BagReader::open(&path).unwrap_or_else(|err| panic!("{err}"));
            let info = reader.info();
            assert_eq!(info.storage, storage);
            assert_eq!(info.message_count, samples.len() as u64);
            let hashes_recorded = path.is_dir() || storage == StorageKind::Sqlite3;
            for topic in &info.topics {
                let project_type = topic.project_type.unwrap();
                if hashes_recorded {
                    assert_eq!(
                        topic.type_description_hash,
                        project_type.type_hash(),
                        "{}: rosbags' hash of {}",
                        path.display(),
                        topic.type_name
                    );
                }
            }
            let got: Vec<(u64, String, BoxpushMessage)> = reader
                .read_all()
                .unwrap_or_else(|err| panic!("{err}"))
                .into_iter()
                .map(|(m, d)| {
                    assert_eq!(m.data, cdr(&d), "{}: rosbags' bytes are not ours", m.topic);
                    (m.log_time_ns, m.topic.to_string(), d)
                })
                .collect();
            assert_eq!(got, want, "{}", path.display());
        }
    }
    // The hashes of the standard types as rosbags computes them from its own definitions.
    let reader = BagReader::open(tmp.path().join("bag_sqlite3")).unwrap();
    let hash = |type_name: &str| {
        reader
            .info()
            .topics
            .iter()
            .find(|t| t.type_name == type_name)
            .map(|t| t.type_description_hash.clone())
            .unwrap()
    };
    assert_eq!(hash(&TFMessage::ros_type_name()), type_hash::<TFMessage>());
    assert_eq!(
        hash(&MarkerArray::ros_type_name()),
        type_hash::<MarkerArray>()
    );
    assert_eq!(hash(&Image::ros_type_name()), type_hash::<Image>());

    // Recovering rosbags' MCAP bag computes the hashes its channels lack from rosbags' own
    // schema texts (its msgdef of each type, constants and defaults included): ours again.
    let report = recover(tmp.path().join("bag_mcap"), tmp.path().join("again")).unwrap();
    assert!(report.source_was_intact());
    let reader = BagReader::open(&report.output.dir).unwrap();
    for topic in &reader.info().topics {
        assert_eq!(
            topic.type_description_hash,
            topic.project_type.unwrap().type_hash(),
            "{}",
            topic.name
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

/// ROS domain of the DDS test.
const DOMAIN: u16 = 160;

/// `record` over DDS, in this process: boxpush's publishers (`boxpush_node::topic`, the QoS
/// box_world and the analyst use) on the four visualization topics.
#[test]
fn record_takes_every_visualization_topic_over_dds_latched_ones_from_before_it_started() {
    let tmp = tempfile::tempdir().unwrap();
    let bag = tmp.path().join("bag");
    let early = published_before_the_recorder(T0);
    let late = published_after_the_recorder(T0);
    let total = (early.len() + late.len()) as u64;

    let summary = publish_while_recording(&bag, &early, &late, total);
    assert_eq!(
        summary.stop,
        boxpush_recorder::node::StopReason::MaxMessages,
        "{summary:?}"
    );
    assert_eq!(summary.rejected(), 0, "{summary:?}");

    let reader = BagReader::open(&bag).unwrap();
    let got = reader.read_all().unwrap();
    assert_bag_holds_what_was_published(&reader, &got, &early, &late, total);

    // Foxglove decodes every message the recorder wrote, to the values published.
    let report = read_with_foxglove(&reader.info().files[0], tmp.path());
    let recorded: Vec<(u64, &str, BoxpushMessage)> = got
        .iter()
        .map(|(m, d)| (m.log_time_ns, &*m.topic, d.clone()))
        .collect();
    check_foxglove_report(&report, &recorded);
}

/// Published before the recorder starts, all latched: the scenery (one writer), the first
/// moving parts (a second writer) and both images.
fn published_before_the_recorder(t: u64) -> [(&'static str, BoxpushMessage); 4] {
    [
        (MARKERS_TOPIC, BoxpushMessage::MarkerArray(scenery(t))),
        (
            MARKERS_TOPIC,
            BoxpushMessage::MarkerArray(moving_parts(0, t)),
        ),
        (
            ACTION_MAP_IMAGE_TOPIC,
            BoxpushMessage::Image(image(97, 103, 1, t)),
        ),
        (
            ENTROPY_IMAGE_TOPIC,
            BoxpushMessage::Image(image(160, 120, 2, t)),
        ),
    ]
}

/// Published once the recorder's readers matched: more moving parts and the transforms.
fn published_after_the_recorder(t: u64) -> Vec<(&'static str, BoxpushMessage)> {
    (1..=STEPS)
        .flat_map(|i| {
            [
                (
                    MARKERS_TOPIC,
                    BoxpushMessage::MarkerArray(moving_parts(i, t)),
                ),
                (TF_TOPIC, BoxpushMessage::TFMessage(transform(i, t))),
            ]
        })
        .collect()
}

/// Publishes `early`, then records into `bag` while publishing `late`, until the recorder
/// holds `total` messages.
fn publish_while_recording(
    bag: &Path,
    early: &[(&str, BoxpushMessage); 4],
    late: &[(&str, BoxpushMessage)],
    total: u64,
) -> boxpush_recorder::node::RecordSummary {
    use boxpush_node::topic::publisher;
    use ros2_client::{Context, ContextOptions, NodeName, NodeOptions};

    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    runtime.block_on(async {
        let context =
            Context::with_options(ContextOptions::new().domain_id(DOMAIN)).expect("DDS domain");
        let mut node = context
            .new_node(
                NodeName::new("/test", "visualization_publisher").unwrap(),
                NodeOptions::new(),
            )
            .unwrap();
        let spinner = tokio::spawn(node.spinner().unwrap().spin());
        let scenery_writer = publisher::<MarkerArray>(&mut node, MARKERS_TOPIC).unwrap();
        let moving_writer = publisher::<MarkerArray>(&mut node, MARKERS_TOPIC).unwrap();
        let tf_writer = publisher::<TFMessage>(&mut node, TF_TOPIC).unwrap();
        let action_map_writer = publisher::<Image>(&mut node, ACTION_MAP_IMAGE_TOPIC).unwrap();
        let entropy_writer = publisher::<Image>(&mut node, ENTROPY_IMAGE_TOPIC).unwrap();
        let markers = |m: &BoxpushMessage| match m {
            BoxpushMessage::MarkerArray(m) => m.clone(),
            other => panic!("{other:?}"),
        };
        let picture = |m: &BoxpushMessage| match m {
            BoxpushMessage::Image(m) => m.clone(),
            other => panic!("{other:?}"),
        };
        // With no reader matched, a reliable writer keeps the sample for late joiners.
        scenery_writer.publish(markers(&early[0].1)).unwrap();
        moving_writer.publish(markers(&early[1].1)).unwrap();
        action_map_writer.publish(picture(&early[2].1)).unwrap();
        entropy_writer.publish(picture(&early[3].1)).unwrap();

        let options = RecorderOptions {
            // A backstop: the recorder stops by itself once it holds every message.
            duration: Some(Duration::from_secs(30)),
            max_messages: Some(total),
            ..RecorderOptions::new(bag, DOMAIN)
        };
        let recording = record(options, std::future::pending());
        let publishing = async {
            publish_once_matched(&node, &moving_writer, &tf_writer, late).await;
            std::future::pending::<()>().await;
        };
        let summary = tokio::select! {
            summary = recording => summary.expect("recording"),
            () = publishing => unreachable!(),
        };
        drop((
            scenery_writer,
            moving_writer,
            tf_writer,
            action_map_writer,
            entropy_writer,
        ));
        drop(node);
        let _ = tokio::time::timeout(Duration::from_secs(2), spinner).await;
        summary
    })
}

/// Waits for the recorder's readers, then publishes `late` in order.
async fn publish_once_matched(
    node: &ros2_client::Node,
    moving_writer: &ros2_client::Publisher<MarkerArray>,
    tf_writer: &ros2_client::Publisher<TFMessage>,
    late: &[(&str, BoxpushMessage)],
) {
    use boxpush_node::topic::publish;

    // The volatile /tf needs the recorder's reader matched first.
    tokio::time::timeout(
        Duration::from_secs(30),
        futures::future::join(
            moving_writer.wait_for_subscription(node),
            tf_writer.wait_for_subscription(node),
        ),
    )
    .await
    .expect("the recorder's readers match within 30 s");
    for (topic, message) in late {
        let sent = match message {
            BoxpushMessage::MarkerArray(m) => publish(moving_writer, topic, m.clone()).await,
            BoxpushMessage::TFMessage(m) => publish(tf_writer, topic, m.clone()).await,
            other => panic!("{other:?}"),
        };
        assert!(sent.unwrap(), "{topic}: not taken");
    }
}

/// The bag holds exactly what was published: latched samples first, then the rest in order
/// on each topic (the recorder's log time is its order of arrival).
fn assert_bag_holds_what_was_published(
    reader: &BagReader,
    got: &[(boxpush_recorder::BagMessage, BoxpushMessage)],
    early: &[(&str, BoxpushMessage); 4],
    late: &[(&str, BoxpushMessage)],
    total: u64,
) {
    assert_eq!(got.len() as u64, total);
    let on = |topic: &str| -> Vec<BoxpushMessage> {
        got.iter()
            .filter(|(m, _)| &*m.topic == topic)
            .map(|(_, d)| d.clone())
            .collect()
    };
    let mut want_markers: Vec<BoxpushMessage> = vec![early[0].1.clone(), early[1].1.clone()];
    let got_markers = on(MARKERS_TOPIC);
    // The two latched ones come in either order (two writers), before the live ones.
    if got_markers.first() == Some(&early[1].1) {
        want_markers.swap(0, 1);
    }
    want_markers.extend(
        late.iter()
            .filter(|(topic, _)| *topic == MARKERS_TOPIC)
            .map(|(_, m)| m.clone()),
    );
    assert_eq!(got_markers, want_markers, "markers");
    let want_tf: Vec<BoxpushMessage> = late
        .iter()
        .filter(|(topic, _)| *topic == TF_TOPIC)
        .map(|(_, m)| m.clone())
        .collect();
    assert_eq!(on(TF_TOPIC), want_tf, "/tf");
    assert_eq!(on(ACTION_MAP_IMAGE_TOPIC), vec![early[2].1.clone()]);
    assert_eq!(on(ENTROPY_IMAGE_TOPIC), vec![early[3].1.clone()]);
    for topic in &reader.info().topics {
        let project_type = ProjectType::of_topic(&topic.name).unwrap();
        assert_eq!(topic.type_description_hash, project_type.type_hash());
    }
}
