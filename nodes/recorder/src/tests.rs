//! The crate's behaviour end to end, on bags written into temporary directories: round trips,
//! the exact metadata.yaml and MCAP layout, recovery, and errors on damaged or foreign input.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use boxpush_msgs::{
    to_cdr, BoxState, EntropyReport, EntropyRow, LockstepStatus, PushChoice, RosMessage,
    RotationEvent, ACTION_MAP_IMAGE_TOPIC, DIAGNOSTICS_TOPIC, ENTROPY_REPORT_TOPIC, MARKERS_TOPIC,
    PUSH_CHOICE_TOPIC, ROTATION_TOPIC, STATE_TOPIC, TF_TOPIC,
};
use serde_yaml_ng::Value;

use crate::mcap_format::{self, Ending, ScanMode};
use crate::*;

/// Where the EntropyRow samples go: a project type on a topic the nodes do not use.
const ROW_TOPIC: &str = "/test/entropy_row";
/// Log times start here (2024-01-01T00:00:00Z), as a recorder's wall clock would.
const T0: u64 = 1_704_067_200_000_000_000;

fn state(i: u32) -> BoxState {
    BoxState {
        episode: i / 10,
        step: i % 10,
        state: [
            1.0,
            0.0,
            0.0,
            1.0,
            0.0,
            1.0,
            0.0,
            0.0,
            f64::from(i) / 100.0 - 1.0,
        ],
        x_m: 0.1 * f64::from(i),
        y_m: -3.75,
        heading_deg: f64::from(i % 360),
        reward: -0.01,
        done: i % 10 == 9,
        success: i % 20 == 19,
    }
}

fn choice(i: u32) -> PushChoice {
    PushChoice {
        agent_id: i % 4,
        episode: i / 10,
        step: i % 10,
        region: PushChoice::REGIONS[(i % 6) as usize],
    }
}

fn rotation(i: u32) -> RotationEvent {
    RotationEvent {
        episode: i / 10,
        step: i % 10,
        rotation_deg: f64::from(i) * 2.5 - 10.0,
        box_x_m: 1e-300,
        box_y_m: f64::from(i),
        heading_deg: f64::from(i % 360),
        collided: i.is_multiple_of(3),
        team_size: 4,
        pushing_agents: 4 - i % 2,
    }
}

fn row(i: u32) -> EntropyRow {
    EntropyRow {
        team_size: i,
        total_entropy_bits: f64::from(i).log2(),
        effective_entropy_bits: 0.5 * f64::from(i),
        monte_carlo_effective_entropy_bits: 0.5 * f64::from(i) - 1e-3,
        monte_carlo_standard_error_bits: 2.5e-4,
    }
}

fn report(i: u32) -> EntropyReport {
    EntropyReport {
        unit_rotation_deg: 2.5,
        threshold_deg: 10.0,
        optimal_team_size: 4,
        episodes_analysed: u64::MAX - u64::from(i),
        rows: (1..=i % 5 + 1).map(row).collect(),
    }
}

fn diagnostics(i: u32) -> LockstepStatus {
    LockstepStatus {
        episode: i / 10,
        step: i % 10,
        team_size: 4,
        absent_agents: (0..i % 3).collect(),
        steps_total: u64::from(i),
        absent_total: u64::from(i / 2),
        late_choices: 1,
        future_choices: 2,
        duplicate_choices: 3,
        invalid_region_choices: 4,
        unknown_agent_choices: u64::MAX - u64::from(i),
    }
}

/// The sample bag's messages, in the order written: some log times go backwards, so the
/// reader's ordering is exercised.
fn samples(n: u32) -> Vec<(u64, BoxpushMessage)> {
    let mut out = Vec::new();
    for i in 0..n {
        let t = T0 + u64::from(i) * 1_000_000;
        out.push((t, BoxpushMessage::BoxState(state(i))));
        out.push((t + 10, BoxpushMessage::PushChoice(choice(i))));
        out.push((t + 20, BoxpushMessage::RotationEvent(rotation(i))));
        if i % 7 == 0 {
            // Written late, stamped early: like a report computed from earlier data.
            out.push((t + 5, BoxpushMessage::EntropyReport(report(i))));
            out.push((t + 5, BoxpushMessage::EntropyRow(row(i))));
        }
        if i % 5 == 2 {
            out.push((t + 30, BoxpushMessage::LockstepStatus(diagnostics(i))));
        }
    }
    out
}

fn topic_of(msg: &BoxpushMessage) -> &'static str {
    match msg {
        BoxpushMessage::BoxState(_) => STATE_TOPIC,
        BoxpushMessage::PushChoice(_) => PUSH_CHOICE_TOPIC,
        BoxpushMessage::RotationEvent(_) => ROTATION_TOPIC,
        BoxpushMessage::EntropyReport(_) => ENTROPY_REPORT_TOPIC,
        BoxpushMessage::EntropyRow(_) => ROW_TOPIC,
        BoxpushMessage::LockstepStatus(_) => DIAGNOSTICS_TOPIC,
        BoxpushMessage::MarkerArray(_) => MARKERS_TOPIC,
        BoxpushMessage::TFMessage(_) => TF_TOPIC,
        BoxpushMessage::Image(_) => ACTION_MAP_IMAGE_TOPIC,
    }
}

fn write_one(bag: &mut BagWriter, t: u64, msg: &BoxpushMessage) {
    let topic = topic_of(msg);
    match msg {
        BoxpushMessage::BoxState(m) => bag.write(topic, t, m),
        BoxpushMessage::PushChoice(m) => bag.write(topic, t, m),
        BoxpushMessage::RotationEvent(m) => bag.write(topic, t, m),
        BoxpushMessage::EntropyReport(m) => bag.write(topic, t, m),
        BoxpushMessage::EntropyRow(m) => bag.write(topic, t, m),
        BoxpushMessage::LockstepStatus(m) => bag.write(topic, t, m),
        BoxpushMessage::MarkerArray(m) => bag.write(topic, t, m),
        BoxpushMessage::TFMessage(m) => bag.write(topic, t, m),
        BoxpushMessage::Image(m) => bag.write(topic, t, m),
    }
    .unwrap();
}

fn write_bag(dir: &Path, messages: &[(u64, BoxpushMessage)], options: WriterOptions) -> BagSummary {
    let mut bag = BagWriter::create(dir, options).unwrap();
    bag.add_topic::<BoxState>(STATE_TOPIC, &[QosProfile::reliable_keep_last(10)])
        .unwrap();
    bag.add_topic::<EntropyReport>(
        ENTROPY_REPORT_TOPIC,
        &[QosProfile::reliable_keep_last(1).transient_local()],
    )
    .unwrap();
    for (t, msg) in messages {
        write_one(&mut bag, *t, msg);
    }
    bag.finish().unwrap()
}

/// `messages` in the order a reader must give them: by log time, ties in write order.
fn in_log_time_order(messages: &[(u64, BoxpushMessage)]) -> Vec<(u64, BoxpushMessage)> {
    let mut sorted = messages.to_vec();
    sorted.sort_by_key(|(t, _)| *t);
    sorted
}

fn read_back(path: &Path) -> Vec<(u64, String, BoxpushMessage)> {
    BagReader::open(path)
        .unwrap()
        .read_all()
        .unwrap()
        .into_iter()
        .map(|(m, d)| (m.log_time_ns, m.topic.to_string(), d))
        .collect()
}

fn expected(messages: &[(u64, BoxpushMessage)]) -> Vec<(u64, String, BoxpushMessage)> {
    in_log_time_order(messages)
        .into_iter()
        .map(|(t, m)| (t, topic_of(&m).to_owned(), m))
        .collect()
}

fn small_chunks() -> WriterOptions {
    WriterOptions {
        chunk_size_bytes: 2048,
        ..WriterOptions::default()
    }
}

#[test]
fn round_trip_of_all_six_types_in_log_time_order() {
    let tmp = tempfile::tempdir().unwrap();
    let messages = samples(60);
    for (name, options) in [
        ("zstd", small_chunks()),
        (
            "lz4",
            WriterOptions {
                compression: ChunkCompression::Lz4,
                ..small_chunks()
            },
        ),
        (
            "plain",
            WriterOptions {
                compression: ChunkCompression::None,
                ..WriterOptions::default()
            },
        ),
    ] {
        let dir = tmp.path().join(name);
        let summary = write_bag(&dir, &messages, options);
        assert_eq!(summary.message_count, messages.len() as u64);
        let want = expected(&messages);
        assert_eq!(read_back(&dir), want, "{name}: the bag directory");
        assert_eq!(
            read_back(&summary.mcap_path),
            want,
            "{name}: the bare MCAP file"
        );
        let types: BTreeSet<ProjectType> = want.iter().map(|(_, _, m)| m.project_type()).collect();
        assert_eq!(types.len(), 6, "{name}: every type is in the sample");
    }
}

#[test]
fn info_counts_topics_and_times() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    let messages = samples(30);
    let summary = write_bag(&dir, &messages, small_chunks());
    let reader = BagReader::open(&dir).unwrap();
    let info = reader.info();
    assert_eq!(info.storage, StorageKind::Mcap);
    assert_eq!(info.files, vec![dir.join("run_0.mcap")]);
    assert_eq!(info.message_count, messages.len() as u64);
    let start = messages.iter().map(|(t, _)| *t).min();
    let end = messages.iter().map(|(t, _)| *t).max();
    assert_eq!((info.start_ns, info.end_ns), (start, end));
    assert_eq!(info.duration_ns(), end.unwrap() - start.unwrap());
    assert_eq!(summary.duration_ns(), info.duration_ns());
    assert_eq!(info.ros_distro.as_deref(), Some("jazzy"));
    for topic in &info.topics {
        let count = messages
            .iter()
            .filter(|(_, m)| topic_of(m) == topic.name)
            .count() as u64;
        assert_eq!(topic.message_count, count, "{}", topic.name);
        let project_type = topic.project_type.unwrap();
        assert_eq!(topic.type_name, project_type.type_name());
        assert_eq!(topic.type_description_hash, project_type.type_hash());
        assert_eq!(topic.serialization_format, "cdr");
    }
    // Declared topics come first, in declaration order; the rest as first written.
    let names: Vec<&str> = info.topics.iter().map(|t| t.name.as_str()).collect();
    assert_eq!(
        names,
        [
            STATE_TOPIC,
            ENTROPY_REPORT_TOPIC,
            PUSH_CHOICE_TOPIC,
            ROTATION_TOPIC,
            ROW_TOPIC,
            DIAGNOSTICS_TOPIC
        ]
    );
}

fn keys(value: &Value) -> BTreeSet<String> {
    value
        .as_mapping()
        .unwrap()
        .keys()
        .map(|k| k.as_str().unwrap().to_owned())
        .collect()
}

fn set(names: &[&str]) -> BTreeSet<String> {
    names.iter().map(|s| (*s).to_owned()).collect()
}

/// The keys rosbag2 Jazzy's `convert<BagMetadata>::encode` writes (rosbag2_storage/yaml.hpp).
const JAZZY_KEYS: [&str; 12] = [
    "version",
    "storage_identifier",
    "duration",
    "starting_time",
    "message_count",
    "topics_with_message_count",
    "compression_format",
    "compression_mode",
    "relative_file_paths",
    "files",
    "custom_data",
    "ros_distro",
];

#[test]
fn metadata_yaml_has_exactly_jazzys_v9_keys() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run_7");
    let mut options = small_chunks();
    options
        .custom_data
        .insert("run".to_owned(), "strong__dqn__7".to_owned());
    let messages = samples(20);

    let mut bag = BagWriter::create(&dir, options.clone()).unwrap();
    bag.add_topic::<BoxState>(STATE_TOPIC, &[QosProfile::reliable_keep_last(10)])
        .unwrap();
    assert_provisional_metadata_is_marked(&dir);
    for (t, msg) in &messages {
        write_one(&mut bag, *t, msg);
    }
    bag.finish().unwrap();

    let text = std::fs::read_to_string(dir.join("metadata.yaml")).unwrap();
    let root: Value = serde_yaml_ng::from_str(&text).unwrap();
    assert_eq!(keys(&root), set(&["rosbag2_bagfile_information"]));
    let info = &root["rosbag2_bagfile_information"];
    assert_bag_information_has_jazzys_keys(info, &messages);
    let topics = info["topics_with_message_count"].as_sequence().unwrap();
    assert_topics_have_jazzys_keys(topics);
    assert_offered_qos_has_jazzys_keys(topics);
    assert_only_the_bag_files_are_left(&dir);
}

/// Provisional metadata: present from the start, valid, and marked.
fn assert_provisional_metadata_is_marked(dir: &Path) {
    let provisional: Value =
        serde_yaml_ng::from_str(&std::fs::read_to_string(dir.join("metadata.yaml")).unwrap())
            .unwrap();
    let info = &provisional["rosbag2_bagfile_information"];
    assert_eq!(keys(info), set(&JAZZY_KEYS));
    assert_eq!(info["custom_data"][RECORDING_MARKER_KEY], "recording");
    let err = BagReader::open(dir).unwrap_err();
    assert!(matches!(err, BagError::Unfinished { .. }), "{err}");
}

fn assert_bag_information_has_jazzys_keys(info: &Value, messages: &[(u64, BoxpushMessage)]) {
    assert_eq!(keys(info), set(&JAZZY_KEYS));
    assert_eq!(info["version"], 9);
    assert_eq!(info["storage_identifier"], "mcap");
    assert_eq!(info["ros_distro"], "jazzy");
    assert_eq!(info["compression_format"], "");
    assert_eq!(info["compression_mode"], "");
    assert_eq!(info["message_count"], messages.len() as u64);
    let start = messages.iter().map(|(t, _)| *t).min().unwrap();
    let end = messages.iter().map(|(t, _)| *t).max().unwrap();
    assert_eq!(keys(&info["duration"]), set(&["nanoseconds"]));
    assert_eq!(info["duration"]["nanoseconds"], end - start);
    assert_eq!(
        keys(&info["starting_time"]),
        set(&["nanoseconds_since_epoch"])
    );
    assert_eq!(info["starting_time"]["nanoseconds_since_epoch"], start);
    assert_eq!(info["relative_file_paths"][0], "run_7_0.mcap");
    assert_eq!(
        keys(&info["custom_data"]),
        set(&["run"]),
        "the recording marker is gone"
    );
    let file = &info["files"][0];
    assert_eq!(
        keys(file),
        set(&["path", "starting_time", "duration", "message_count"])
    );
    assert_eq!(file["path"], "run_7_0.mcap");
    assert_eq!(file["message_count"], messages.len() as u64);
}

fn assert_topics_have_jazzys_keys(topics: &[Value]) {
    assert_eq!(topics.len(), 6);
    for topic in topics {
        assert_eq!(keys(topic), set(&["topic_metadata", "message_count"]));
        let meta = &topic["topic_metadata"];
        assert_eq!(
            keys(meta),
            set(&[
                "name",
                "type",
                "serialization_format",
                "offered_qos_profiles",
                "type_description_hash"
            ])
        );
        assert_eq!(meta["serialization_format"], "cdr");
        let project_type = ProjectType::from_type_name(meta["type"].as_str().unwrap()).unwrap();
        assert_eq!(
            meta["type_description_hash"],
            project_type.type_hash().as_str()
        );
        // v9: a sequence, not a string.
        assert!(meta["offered_qos_profiles"].is_sequence(), "{meta:?}");
    }
}

fn assert_offered_qos_has_jazzys_keys(topics: &[Value]) {
    let state = &topics[0]["topic_metadata"];
    assert_eq!(state["name"], STATE_TOPIC);
    let qos = &state["offered_qos_profiles"][0];
    assert_eq!(
        keys(qos),
        set(&[
            "history",
            "depth",
            "reliability",
            "durability",
            "deadline",
            "lifespan",
            "liveliness",
            "liveliness_lease_duration",
            "avoid_ros_namespace_conventions"
        ])
    );
    assert_eq!(qos["history"], "keep_last");
    assert_eq!(qos["depth"], 10);
    assert_eq!(qos["reliability"], "reliable");
    assert_eq!(qos["durability"], "volatile");
    assert_eq!(qos["deadline"]["sec"], 9_223_372_036u64);
    assert_eq!(qos["deadline"]["nsec"], 854_775_807u64);
    // A topic written without declaring it offers no profiles.
    assert_eq!(
        topics[2]["topic_metadata"]["offered_qos_profiles"],
        Value::Sequence(vec![])
    );
}

/// The temporary file of the atomic write is gone.
fn assert_only_the_bag_files_are_left(dir: &Path) {
    let names: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(
        names.iter().collect::<BTreeSet<_>>(),
        ["metadata.yaml".to_owned(), "run_7_0.mcap".to_owned()]
            .iter()
            .collect()
    );
}

#[test]
fn mcap_file_has_rosbag2s_records() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    let messages = samples(40);
    let summary = write_bag(&dir, &messages, small_chunks());
    let bytes = std::fs::read(&summary.mcap_path).unwrap();

    let scan = mcap_format::scan(&summary.mcap_path, ScanMode::Strict).unwrap();
    let header = scan.header.as_ref().unwrap();
    assert_eq!(header.profile, "ros2");
    assert_eq!(scan.ending, Ending::Complete);
    assert!(scan.blocks.len() > 3, "small chunks give several chunks");
    for block in &scan.blocks {
        let chunk = block.chunk.as_ref().unwrap();
        assert_eq!(chunk.compression, "zstd");
        assert_ne!(chunk.uncompressed_crc, 0, "chunk CRCs are on");
    }
    // Message indexes follow the chunks (rosbags finds messages through them). The first
    // chunk may hold only the schemas and channels of topics declared before any message.
    let indexed: u64 = scan.blocks.iter().filter_map(|b| b.indexed_messages).sum();
    assert_eq!(indexed, messages.len() as u64);
    // The summary repeats schemas and channels, with statistics.
    let stats = scan.statistics.as_ref().unwrap();
    assert_eq!(stats.message_count, messages.len() as u64);
    assert_eq!(stats.chunk_count as usize, scan.blocks.len());
    let ids: Vec<u16> = scan.channels.keys().copied().collect();
    assert_eq!(ids, [1, 2, 3, 4, 5, 6], "channel ids start at 1");
    for channel in scan.channels.values() {
        assert_eq!(channel.message_encoding, "cdr");
        assert_eq!(
            channel.metadata.keys().collect::<Vec<_>>(),
            ["offered_qos_profiles", "topic_type_hash"]
        );
        let schema = &scan.schemas[&channel.schema_id];
        assert_eq!(schema.encoding, "ros2msg");
        let project_type =
            ProjectType::from_type_name(&schema.name).unwrap_or_else(|| panic!("{}", schema.name));
        assert_eq!(
            channel.metadata["topic_type_hash"],
            project_type.type_hash()
        );
    }
    let report_schema = scan
        .schemas
        .values()
        .find(|s| s.name == "boxpush_msgs/msg/EntropyReport")
        .unwrap();
    assert_eq!(report_schema.data, EntropyReport::schema_text().as_bytes());
    let state_channel = scan
        .channels
        .values()
        .find(|c| c.topic == STATE_TOPIC)
        .unwrap();
    assert!(
        state_channel.metadata["offered_qos_profiles"].starts_with("- history: keep_last\n"),
        "{:?}",
        state_channel.metadata
    );
    let row_channel = scan
        .channels
        .values()
        .find(|c| c.topic == ROW_TOPIC)
        .unwrap();
    assert_eq!(row_channel.metadata["offered_qos_profiles"], "[]");
    // The rosbag2 metadata record, as rosbag2_storage_mcap writes it.
    let rosbag2 = scan.metadata.iter().find(|m| m.name == "rosbag2").unwrap();
    let serialized: Value =
        serde_yaml_ng::from_str(&rosbag2.metadata["serialized_metadata"]).unwrap();
    assert_eq!(keys(&serialized), set(&JAZZY_KEYS));
    assert_eq!(serialized["message_count"], messages.len() as u64);

    // An independent reader, the mcap crate itself, agrees on every payload.
    let stream: Vec<_> = mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| m.unwrap())
        .collect();
    assert_eq!(stream.len(), messages.len());
    let mcap_summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    assert_eq!(
        mcap_summary.stats.unwrap().message_count,
        messages.len() as u64
    );
    let mut written: Vec<Vec<u8>> = messages
        .iter()
        .map(|(_, m)| match m {
            BoxpushMessage::BoxState(m) => to_cdr(m),
            BoxpushMessage::PushChoice(m) => to_cdr(m),
            BoxpushMessage::RotationEvent(m) => to_cdr(m),
            BoxpushMessage::EntropyReport(m) => to_cdr(m),
            BoxpushMessage::EntropyRow(m) => to_cdr(m),
            BoxpushMessage::LockstepStatus(m) => to_cdr(m),
            BoxpushMessage::MarkerArray(m) => to_cdr(m),
            BoxpushMessage::TFMessage(m) => to_cdr(m),
            BoxpushMessage::Image(m) => to_cdr(m),
        })
        .map(|b| b.unwrap())
        .collect();
    let mut read: Vec<Vec<u8>> = stream.iter().map(|m| m.data.to_vec()).collect();
    written.sort();
    read.sort();
    assert_eq!(read, written);
    assert!(stream.iter().all(|m| m.data[..4] == [0, 1, 0, 0]));
}

/// Offsets of the chunk records of a finished file.
fn chunk_offsets(path: &Path) -> Vec<(u64, u64)> {
    mcap_format::scan(path, ScanMode::Strict)
        .unwrap()
        .blocks
        .iter()
        .map(|b| (b.offset, b.data_offset + b.data_len))
        .collect()
}

fn copy_truncated(from: &Path, to: &Path, len: u64) {
    let bytes = std::fs::read(from).unwrap();
    std::fs::write(to, &bytes[..len as usize]).unwrap();
}

/// Messages recovered, as (log time, topic, value), in log-time order.
fn recovered_messages(report: &RecoveryReport) -> Vec<(u64, String, BoxpushMessage)> {
    read_back(&report.output.dir)
}

#[test]
fn recovery_after_a_cut_in_the_middle_of_a_chunk() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    let messages = samples(80);
    let summary = write_bag(&dir, &messages, small_chunks());
    let chunks = chunk_offsets(&summary.mcap_path);
    assert!(chunks.len() >= 4);
    // Cut inside the fourth chunk: three complete chunks survive.
    let (start, end) = chunks[3];
    let cut = tmp.path().join("cut.mcap");
    copy_truncated(&summary.mcap_path, &cut, (start + end) / 2);

    let err = BagReader::open(&cut).unwrap_err();
    assert!(
        matches!(err, BagError::Truncated { offset, .. } if offset == start),
        "{err}"
    );
    assert!(err.to_string().contains("cut.mcap"), "{err}");

    let report = recover(&cut, tmp.path().join("out")).unwrap();
    let file = &report.files[0];
    assert!(!file.was_complete);
    assert_eq!(file.chunks_kept, 3);
    assert!(file.damaged_chunks.is_empty());
    let tail = file.torn_tail.as_ref().unwrap();
    assert_eq!(tail.offset, start);
    assert!(tail.is_chunk);
    // The recovered messages are exactly the first chunks' messages, in order.
    let got = recovered_messages(&report);
    let written_order: Vec<(u64, String, BoxpushMessage)> = messages
        .iter()
        .map(|(t, m)| (*t, topic_of(m).to_owned(), m.clone()))
        .collect();
    let mut prefix = written_order[..got.len()].to_vec();
    prefix.sort_by_key(|(t, _, _)| *t);
    assert_eq!(got, prefix);
    assert_eq!(report.messages_recovered(), got.len() as u64);
    // A 2 kB chunk is a single zstd block, which does not decode until complete: the torn
    // chunk's messages cannot be counted, and the report says so.
    let lost = report.lost();
    assert!(lost.writer_stopped_early);
    assert!(lost.torn_chunk_uncounted);
    assert_eq!(tail.messages_in_torn_chunk, None);
    assert_eq!(lost.counted, 0);
    assert!(
        lost.to_string()
            .contains("at most the chunk that was being written"),
        "{lost}"
    );
    // Recovery records where the bag came from.
    let out = BagMetadata::read(&report.output.dir).unwrap();
    assert_eq!(
        out.custom_data.get(RECOVERED_FROM_KEY).map(String::as_str),
        Some(cut.display().to_string().as_str())
    );
    // The recovered bag has its topics' QoS and hashes back.
    let state = out.topics.iter().find(|t| t.name == STATE_TOPIC).unwrap();
    assert_eq!(
        state.type_description_hash,
        ProjectType::BoxState.type_hash()
    );
    let text = std::fs::read_to_string(report.output.dir.join("metadata.yaml")).unwrap();
    assert!(text.contains("depth: 10"), "{text}");
}

#[test]
fn recovery_counts_the_messages_readable_in_a_torn_uncompressed_chunk() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    let messages = samples(60);
    let options = WriterOptions {
        compression: ChunkCompression::None,
        ..small_chunks()
    };
    let summary = write_bag(&dir, &messages, options);
    let chunks = chunk_offsets(&summary.mcap_path);
    let (start, end) = chunks[3];
    let cut = tmp.path().join("cut.mcap");
    copy_truncated(&summary.mcap_path, &cut, (start + end) / 2);
    let report = recover(&cut, tmp.path().join("out")).unwrap();
    let tail = report.files[0].torn_tail.as_ref().unwrap();
    let in_chunk = tail.messages_in_torn_chunk.unwrap();
    // Half of a 2 kB chunk of messages of 40 to 300 bytes.
    assert!(in_chunk >= 2, "{in_chunk}");
    let lost = report.lost();
    assert_eq!(lost.counted, in_chunk);
    assert!(!lost.torn_chunk_uncounted);
    assert!(
        lost.to_string()
            .starts_with(&format!("at least {in_chunk},")),
        "{lost}"
    );
    // Those messages were really there, after the recovered ones.
    assert!(report.messages_recovered() + in_chunk < messages.len() as u64);
    assert_eq!(
        recovered_messages(&report).len() as u64,
        report.messages_recovered()
    );
}

#[test]
fn recovery_after_losing_the_summary_and_footer() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    let messages = samples(50);
    let summary = write_bag(&dir, &messages, small_chunks());
    let chunks = chunk_offsets(&summary.mcap_path);
    // Keep everything before the Data End record (chunks, message indexes, the rosbag2
    // metadata record); drop it and the summary, footer and magic after it.
    let bytes = std::fs::read(&summary.mcap_path).unwrap();
    let mut cut_at = 8;
    while bytes[cut_at] != mcap_format::op::DATA_END {
        let len = u64::from_le_bytes(bytes[cut_at + 1..cut_at + 9].try_into().unwrap());
        cut_at += 9 + len as usize;
    }
    let bare = tmp.path().join("no_summary");
    std::fs::create_dir(&bare).unwrap();
    std::fs::copy(dir.join("metadata.yaml"), bare.join("metadata.yaml")).unwrap();
    copy_truncated(&summary.mcap_path, &bare.join("run_0.mcap"), cut_at as u64);

    let err = BagReader::open(&bare).unwrap_err();
    assert!(matches!(err, BagError::Truncated { .. }), "{err}");
    assert!(err.to_string().contains("without the MCAP footer"), "{err}");

    let report = recover(&bare, tmp.path().join("out")).unwrap();
    assert_eq!(report.messages_recovered(), messages.len() as u64);
    assert_eq!(recovered_messages(&report), expected(&messages));
    let file = &report.files[0];
    assert_eq!(file.chunks_kept as usize, chunks.len());
    let tail = file.torn_tail.as_ref().unwrap();
    assert_eq!(tail.offset, cut_at as u64);
    assert!(!tail.is_chunk);
    assert_eq!(report.lost().counted, 0);
    assert!(report.lost().writer_stopped_early);
}

#[test]
fn recovery_of_a_finished_bag_loses_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    let messages = samples(25);
    write_bag(&dir, &messages, small_chunks());
    let out = default_recovery_dir(&dir);
    assert_eq!(out, tmp.path().join("run_recovered"));
    let report = recover(&dir, &out).unwrap();
    assert!(report.source_was_intact());
    assert_eq!(report.lost().to_string(), "none");
    assert_eq!(recovered_messages(&report), expected(&messages));
    // Never over an existing bag.
    let err = recover(&dir, &out).unwrap_err();
    assert!(err.to_string().contains("already exists"), "{err}");
}

#[test]
fn a_writer_that_dies_unflushed_loses_only_what_it_had_not_flushed() {
    // What a SIGKILL leaves, simulated in-process: the writer is leaked with mem::forget, so
    // neither it nor its BufWriter runs Drop, and bytes still in user-space buffers never
    // reach the file. (tests/sigkill.rs does the same with a real child process and a real
    // SIGKILL.)
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("crashed");
    let messages = samples(40);
    let mut bag = BagWriter::create(&dir, small_chunks()).unwrap();
    let flushed = 70;
    for (t, msg) in &messages[..flushed] {
        write_one(&mut bag, *t, msg);
    }
    bag.flush().unwrap();
    for (t, msg) in &messages[flushed..] {
        write_one(&mut bag, *t, msg);
    }
    let mcap_path = bag.mcap_path().to_path_buf();
    std::mem::forget(bag);

    let err = BagReader::open(&dir).unwrap_err();
    assert!(matches!(err, BagError::Unfinished { .. }), "{err}");
    assert!(err.to_string().contains("bag recover"), "{err}");
    let err = BagReader::open(&mcap_path).unwrap_err();
    assert!(matches!(err, BagError::Truncated { .. }), "{err}");

    let report = recover(&dir, tmp.path().join("out")).unwrap();
    let got = recovered_messages(&report);
    assert!(
        got.len() >= flushed,
        "everything flushed survives: {} < {flushed}",
        got.len()
    );
    let mut prefix: Vec<(u64, String, BoxpushMessage)> = messages[..got.len()]
        .iter()
        .map(|(t, m)| (*t, topic_of(m).to_owned(), m.clone()))
        .collect();
    prefix.sort_by_key(|(t, _, _)| *t);
    assert_eq!(got, prefix);
    assert!(report.lost().writer_stopped_early);
    assert!(report.lost().to_string().contains("not yet flushed"));
}

#[test]
fn dropping_an_unfinished_writer_still_finishes_the_bag() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("dropped");
    let messages = samples(5);
    {
        let mut bag = BagWriter::create(&dir, WriterOptions::default()).unwrap();
        for (t, msg) in &messages {
            write_one(&mut bag, *t, msg);
        }
    }
    assert_eq!(read_back(&dir), expected(&messages));
}

#[test]
fn writer_refuses_what_a_bag_cannot_hold() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    let mut bag = BagWriter::create(&dir, WriterOptions::default()).unwrap();
    bag.write(STATE_TOPIC, T0, &state(1)).unwrap();
    let err = bag.write(STATE_TOPIC, T0, &choice(1)).unwrap_err();
    assert!(
        err.to_string()
            .contains("carries boxpush_msgs/msg/BoxState, not"),
        "{err}"
    );
    let err = bag
        .write_raw("/raw", "pkg/msg/T", "uint8 a\n", &[1, 2, 3, 4, 5], T0)
        .unwrap_err();
    assert!(
        err.to_string().contains("CDR encapsulation header"),
        "{err}"
    );
    let err = bag
        .write_raw("/raw2", "NotAType", "uint8 a\n", &[0, 1, 0, 0, 5], T0)
        .unwrap_err();
    assert!(err.to_string().contains("not a ROS 2 type name"), "{err}");
    let err = bag
        .write_raw("/raw3", "pkg/msg/T", "uint16 other\n", &[0, 1, 0, 0, 5], T0)
        .and_then(|()| bag.write_raw("/raw4", "pkg/msg/T", "uint8 a\n", &[0, 1, 0, 0, 5], T0))
        .unwrap_err();
    assert!(err.to_string().contains("another schema text"), "{err}");
    bag.finish().unwrap();
    let err = BagWriter::create(&dir, WriterOptions::default()).unwrap_err();
    assert!(err.to_string().contains("already exists"), "{err}");
    assert!(
        err.to_string().contains(&dir.display().to_string()),
        "{err}"
    );
}

#[test]
fn foreign_topics_are_errors_unless_partial_results_are_asked_for() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("mixed");
    let mut bag = BagWriter::create(&dir, WriterOptions::default()).unwrap();
    bag.write(STATE_TOPIC, T0, &state(1)).unwrap();
    bag.write_raw(
        "/chatter",
        "std_msgs/msg/String",
        "string data\n",
        &[0, 1, 0, 0, 3, 0, 0, 0, b'h', b'i', 0],
        T0 + 1,
    )
    .unwrap();
    bag.write(STATE_TOPIC, T0 + 2, &state(2)).unwrap();
    bag.finish().unwrap();

    let err = BagReader::open(&dir).unwrap_err();
    match &err {
        BagError::UnknownType {
            topic, type_name, ..
        } => {
            assert_eq!(topic, "/chatter");
            assert_eq!(type_name, "std_msgs/msg/String");
        }
        other => panic!("{other}"),
    }
    assert!(err.to_string().contains("mixed"), "{err}");

    let reader = BagReader::open_with(&dir, ReadOptions::partial()).unwrap();
    let info = reader.info();
    assert_eq!(info.message_count, 3);
    assert_eq!(info.skipped_topics.len(), 1);
    assert_eq!(info.skipped_topics[0].topic, "/chatter");
    let decoded = reader.read_all().unwrap();
    assert_eq!(decoded.len(), 2);
    assert_eq!(decoded[1].1, BoxpushMessage::BoxState(state(2)));
    // Raw iteration still sees the foreign message.
    let raw: Vec<BagMessage> = reader.messages().map(|m| m.unwrap()).collect();
    assert_eq!(raw.len(), 3);
    assert_eq!(&*raw[1].topic, "/chatter");
    assert!(raw[1].decode().is_err());
}

#[test]
fn bags_without_project_topics_or_with_wrong_types_are_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let only_rows = tmp.path().join("only_rows");
    let mut bag = BagWriter::create(&only_rows, WriterOptions::default()).unwrap();
    bag.write(ROW_TOPIC, T0, &row(1)).unwrap();
    bag.finish().unwrap();
    let err = BagReader::open(&only_rows).unwrap_err();
    assert!(matches!(err, BagError::NoProjectTopics { .. }), "{err}");
    assert!(err.to_string().contains(ROW_TOPIC), "{err}");
    assert!(err.to_string().contains(STATE_TOPIC), "{err}");
    assert!(BagReader::open_with(&only_rows, ReadOptions::partial()).is_ok());

    let wrong = tmp.path().join("wrong");
    let mut bag = BagWriter::create(&wrong, WriterOptions::default()).unwrap();
    bag.write(STATE_TOPIC, T0, &choice(1)).unwrap();
    bag.finish().unwrap();
    let err = BagReader::open(&wrong).unwrap_err();
    assert!(
        matches!(&err, BagError::TopicTypeMismatch { topic, .. } if topic == STATE_TOPIC),
        "{err}"
    );

    // A project type recorded under another definition (a different hash).
    let changed = tmp.path().join("changed");
    let mut bag = BagWriter::create(&changed, WriterOptions::default()).unwrap();
    let other_definition = "uint32 episode\nuint32 step\nfloat32 x\n";
    bag.write_raw(
        STATE_TOPIC,
        "boxpush_msgs/msg/BoxState",
        other_definition,
        &to_cdr(&state(1)).unwrap(),
        T0,
    )
    .unwrap();
    bag.finish().unwrap();
    let err = BagReader::open(&changed).unwrap_err();
    assert!(matches!(err, BagError::TypeHashMismatch { .. }), "{err}");
}

#[test]
fn non_bags_are_named_errors() {
    let tmp = tempfile::tempdir().unwrap();
    let png = tmp.path().join("plot.png");
    std::fs::write(&png, b"\x89PNG\r\n\x1a\n\0\0\0\rIHDR").unwrap();
    let text = tmp.path().join("notes.mcap");
    std::fs::write(&text, "these are notes\n").unwrap();
    let empty = tmp.path().join("empty.mcap");
    std::fs::write(&empty, b"").unwrap();
    let plain_dir = tmp.path().join("plain_dir");
    std::fs::create_dir(&plain_dir).unwrap();
    for (path, needle) in [
        (&png, "PNG"),
        (&text, "text file"),
        (&empty, "empty"),
        (&plain_dir, "metadata.yaml"),
    ] {
        let err = BagReader::open(path).unwrap_err();
        assert!(matches!(err, BagError::NotABag { .. }), "{err}");
        let message = err.to_string();
        assert!(message.contains(&path.display().to_string()), "{message}");
        assert!(message.contains(needle), "{message}");
        assert!(err.is_bad_input());
        assert!(recover(path, tmp.path().join("never")).is_err());
        assert!(
            !tmp.path().join("never").exists(),
            "no output for a non-bag"
        );
    }
    let missing = tmp.path().join("missing");
    let err = BagReader::open(&missing).unwrap_err();
    assert!(err.to_string().contains("missing"), "{err}");
    assert!(err.is_bad_input());
}

#[test]
fn bad_metadata_yaml_is_named() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    write_bag(&dir, &samples(3), WriterOptions::default());
    let path = dir.join("metadata.yaml");
    let good = std::fs::read_to_string(&path).unwrap();

    std::fs::write(&path, good.replace("version: 9", "version: 42")).unwrap();
    let err = BagReader::open(&dir).unwrap_err();
    assert!(
        matches!(err, BagError::UnsupportedVersion { version: 42, .. }),
        "{err}"
    );
    assert!(err.to_string().contains("metadata.yaml"), "{err}");

    std::fs::write(&path, good.replace("  ros_distro: jazzy\n", "")).unwrap();
    let err = BagReader::open(&dir).unwrap_err();
    assert!(
        err.to_string()
            .contains("missing key rosbag2_bagfile_information.ros_distro"),
        "{err}"
    );

    std::fs::write(
        &path,
        good.replace("storage_identifier: mcap", "storage_identifier: hdf5"),
    )
    .unwrap();
    let err = BagReader::open(&dir).unwrap_err();
    assert!(matches!(err, BagError::Unsupported { .. }), "{err}");

    std::fs::write(&path, good.replace("run_0.mcap", "gone_0.mcap")).unwrap();
    let err = BagReader::open(&dir).unwrap_err();
    assert!(err.to_string().contains("gone_0.mcap"), "{err}");
    assert!(err.is_bad_input());
}

#[test]
fn corrupted_chunks_are_named_with_their_offset() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    let messages = samples(40);
    let summary = write_bag(&dir, &messages, small_chunks());
    let (start, end) = chunk_offsets(&summary.mcap_path)[2];
    let mut bytes = std::fs::read(&summary.mcap_path).unwrap();
    bytes[(end - 3) as usize] ^= 0x55;
    let broken = tmp.path().join("broken.mcap");
    std::fs::write(&broken, &bytes).unwrap();

    // Opening reads only the structure; the damage shows when the chunk is read.
    let reader = BagReader::open(&broken).unwrap();
    let result: Result<Vec<_>> = reader.decoded().collect();
    let err = result.unwrap_err();
    assert!(
        matches!(err, BagError::Corrupt { offset, .. } if offset == start),
        "{err}"
    );
    let message = err.to_string();
    assert!(message.contains("broken.mcap"), "{message}");
    assert!(message.contains(&format!("byte {start}")), "{message}");

    // Recovery skips that chunk and counts its messages from its index.
    let report = recover(&broken, tmp.path().join("out")).unwrap();
    let file = &report.files[0];
    assert_eq!(file.damaged_chunks.len(), 1);
    assert_eq!(file.damaged_chunks[0].offset, start);
    let lost = file.damaged_chunks[0].messages_lost.unwrap();
    assert!(lost > 0);
    assert_eq!(report.messages_recovered() + lost, messages.len() as u64);
    assert_eq!(report.lost().to_string(), lost.to_string());
}

#[test]
fn sqlite3_bags_as_rosbag2_lays_them_out_are_read() {
    // The table layout of rosbag2's sqlite3 storage (as Python rosbags' Writer creates it;
    // tests/python_readers.rs reads a bag rosbags itself wrote).
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("db");
    std::fs::create_dir(&dir).unwrap();
    let db_path = dir.join("db.db3");
    let conn = rusqlite::Connection::open(&db_path).unwrap();
    conn.execute_batch(
        "CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT NOT NULL, type TEXT NOT NULL,
           serialization_format TEXT NOT NULL, offered_qos_profiles TEXT NOT NULL,
           type_description_hash TEXT NOT NULL);
         CREATE TABLE messages(id INTEGER PRIMARY KEY, topic_id INTEGER NOT NULL,
           timestamp INTEGER NOT NULL, data BLOB NOT NULL);",
    )
    .unwrap();
    conn.execute(
        "INSERT INTO topics VALUES (1, ?1, ?2, 'cdr', '', ?3)",
        (
            STATE_TOPIC,
            BoxState::ros_type_name(),
            ProjectType::BoxState.type_hash(),
        ),
    )
    .unwrap();
    conn.execute(
        "INSERT INTO topics VALUES (2, ?1, ?2, 'cdr', '', '')",
        (ROTATION_TOPIC, RotationEvent::ros_type_name()),
    )
    .unwrap();
    // Inserted out of time order, more rows than one page.
    let n = 5000u32;
    conn.execute_batch("BEGIN").unwrap();
    for i in (0..n).rev() {
        let (topic, data) = if i.is_multiple_of(2) {
            (1, to_cdr(&state(i)).unwrap())
        } else {
            (2, to_cdr(&rotation(i)).unwrap())
        };
        conn.execute(
            "INSERT INTO messages (topic_id, timestamp, data) VALUES (?1, ?2, ?3)",
            (topic, (T0 + u64::from(i / 2)) as i64, data),
        )
        .unwrap();
    }
    conn.execute_batch("COMMIT").unwrap();
    drop(conn);
    std::fs::write(
        dir.join("metadata.yaml"),
        format!(
            "rosbag2_bagfile_information:\n  version: 9\n  storage_identifier: sqlite3\n  \
             duration:\n    nanoseconds: 0\n  starting_time:\n    nanoseconds_since_epoch: 0\n  \
             message_count: {n}\n  topics_with_message_count: []\n  compression_format: ''\n  \
             compression_mode: ''\n  relative_file_paths:\n  - db.db3\n  files: []\n  \
             custom_data: ~\n  ros_distro: rosbags\n"
        ),
    )
    .unwrap();
    for path in [&dir, &db_path] {
        let reader = BagReader::open(path).unwrap();
        let info = reader.info();
        assert_eq!(info.storage, StorageKind::Sqlite3);
        assert_eq!(info.message_count, u64::from(n));
        assert_eq!(info.start_ns, Some(T0));
        assert_eq!(info.end_ns, Some(T0 + u64::from(n / 2 - 1)));
        let got = reader.read_all().unwrap();
        assert_eq!(got.len(), n as usize);
        // Equal timestamps come in insertion (id) order: i odd was inserted before i - 1.
        for (k, (message, decoded)) in got.iter().enumerate() {
            let i = (k as u32 / 2) * 2 + 1 - (k as u32 % 2);
            assert_eq!(message.log_time_ns, T0 + u64::from(i / 2));
            let want = if i.is_multiple_of(2) {
                BoxpushMessage::BoxState(state(i))
            } else {
                BoxpushMessage::RotationEvent(rotation(i))
            };
            assert_eq!(decoded, &want, "message {k}");
        }
    }
    // An SQLite database that is not a bag.
    let other = tmp.path().join("other.db3");
    rusqlite::Connection::open(&other)
        .unwrap()
        .execute_batch("CREATE TABLE t(x)")
        .unwrap();
    let err = BagReader::open(&other).unwrap_err();
    assert!(matches!(err, BagError::NotABag { .. }), "{err}");
    assert!(err.to_string().contains("other.db3"), "{err}");
}

#[test]
fn absurd_statistics_do_not_overflow() {
    // A file whose (unchecked) summary claims u64::MAX messages per channel.
    let tmp = tempfile::tempdir().unwrap();
    let summary = write_bag(
        &tmp.path().join("run"),
        &samples(3),
        WriterOptions::default(),
    );
    let mut bytes = std::fs::read(&summary.mcap_path).unwrap();
    let mut at = 8;
    while bytes[at] != mcap_format::op::STATISTICS {
        let len = u64::from_le_bytes(bytes[at + 1..at + 9].try_into().unwrap());
        at += 9 + len as usize;
    }
    // Statistics: counts (8), schema count (2), channel, attachment, metadata, chunk counts
    // (4 each), start and end (8 each), then the map's byte length (4) and its entries of a
    // u16 channel id and a u64 count.
    let map_len_at = at + 9 + 8 + 2 + 4 * 4 + 8 + 8;
    let map_len = u32::from_le_bytes(bytes[map_len_at..map_len_at + 4].try_into().unwrap());
    for entry in 0..map_len as usize / 10 {
        let count_at = map_len_at + 4 + entry * 10 + 2;
        bytes[count_at..count_at + 8].fill(0xff);
    }
    let crc_at = bytes.len() - 12;
    bytes[crc_at..crc_at + 4].fill(0);
    let absurd = tmp.path().join("absurd.mcap");
    std::fs::write(&absurd, &bytes).unwrap();
    let err = BagReader::open(&absurd).unwrap_err();
    assert!(err.to_string().contains("statistics count"), "{err}");
}

/// A tiny deterministic generator for the damage test (no dependency needed for it).
struct XorShift(u64);

impl XorShift {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }

    fn below(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }
}

/// Opens and fully iterates `path`, strictly and partially; whatever the outcome, it must
/// not panic. Returns whether strict reading succeeded.
fn open_and_iterate(path: &Path) -> bool {
    let strict = BagReader::open(path).and_then(|r| r.read_all().map(|_| ()));
    if let Ok(reader) = BagReader::open_with(path, ReadOptions::partial()) {
        let _ = reader.info().duration_ns();
        // The iteration ends after its first error, so flattening skips nothing else.
        for message in reader.messages().flatten() {
            let _ = message.decode();
        }
    }
    if let Err(err) = &strict {
        // Every error names a path.
        assert!(!err.path().as_os_str().is_empty(), "{err}");
    }
    strict.is_ok()
}

fn damage_inputs(tmp: &Path) -> Vec<(String, PathBuf)> {
    let mut inputs = Vec::new();
    let messages = samples(12);
    let zstd = tmp.join("zstd");
    let zstd_summary = write_bag(
        &zstd,
        &messages,
        WriterOptions {
            chunk_size_bytes: 512,
            ..WriterOptions::default()
        },
    );
    inputs.push(("zstd".to_owned(), zstd_summary.mcap_path));
    // Uncompressed chunks with their CRCs zeroed (as Jazzy writes them: noChunkCRC), so
    // flipped bytes reach the record parser instead of failing the CRC.
    let plain = tmp.join("plain");
    let plain_summary = write_bag(
        &plain,
        &messages,
        WriterOptions {
            chunk_size_bytes: 512,
            compression: ChunkCompression::None,
            ..WriterOptions::default()
        },
    );
    let scan = mcap_format::scan(&plain_summary.mcap_path, ScanMode::Strict).unwrap();
    let mut bytes = std::fs::read(&plain_summary.mcap_path).unwrap();
    for block in &scan.blocks {
        // The CRC sits after the start time, end time and uncompressed size.
        let crc_at = (block.offset + 9 + 24) as usize;
        bytes[crc_at..crc_at + 4].fill(0);
    }
    // The summary CRC (the 4 bytes before the closing magic) zeroed too, so flips in the
    // summary reach its parser.
    let footer_crc = bytes.len() - 8 - 4;
    bytes[footer_crc..footer_crc + 4].fill(0);
    let no_crc = tmp.join("no_crc.mcap");
    std::fs::write(&no_crc, &bytes).unwrap();
    assert!(open_and_iterate(&no_crc), "zeroed CRCs are valid MCAP");
    inputs.push(("no_crc".to_owned(), no_crc));
    inputs
}

#[test]
fn damaged_input_never_panics() {
    let tmp = tempfile::tempdir().unwrap();
    let mut rng = XorShift(0x9e37_79b9_7f4a_7c15);
    let victim = tmp.path().join("victim.mcap");
    for (name, path) in damage_inputs(tmp.path()) {
        let bytes = std::fs::read(&path).unwrap();
        assert!(open_and_iterate(&path), "{name}: the undamaged file reads");
        // Truncations at 600 offsets spread over the file (every offset of a small one).
        let step = (bytes.len() / 600).max(1);
        for len in (0..bytes.len()).step_by(step) {
            std::fs::write(&victim, &bytes[..len]).unwrap();
            let ok = std::panic::catch_unwind(|| open_and_iterate(&victim))
                .unwrap_or_else(|_| panic!("{name}: panicked on a truncation to {len} bytes"));
            assert!(
                !ok,
                "{name}: a truncation to {len} bytes read as a complete bag"
            );
        }
        // Random flips of 1 to 4 bytes.
        for round in 0..600 {
            let mut damaged = bytes.clone();
            let flips = 1 + rng.below(4);
            let mut at = Vec::new();
            for _ in 0..flips {
                let i = rng.below(damaged.len());
                damaged[i] ^= 1 << rng.below(8);
                at.push(i);
            }
            std::fs::write(&victim, &damaged).unwrap();
            std::panic::catch_unwind(|| open_and_iterate(&victim))
                .unwrap_or_else(|_| panic!("{name}: panicked on round {round}, flips at {at:?}"));
            // Recovery, too, takes any input (on a twentieth of the rounds: it writes a bag).
            if round % 20 != 0 {
                continue;
            }
            let out = tmp.path().join(format!("recovered_{name}_{round}"));
            std::panic::catch_unwind(|| {
                let _ = recover(&victim, &out);
            })
            .unwrap_or_else(|_| {
                panic!("{name}: recovery panicked on round {round}, flips at {at:?}")
            });
            let _ = std::fs::remove_dir_all(&out);
        }
    }
    // A damaged sqlite3 database: SQLite reports corruption as errors.
    let db = tmp.path().join("db.db3");
    let conn = rusqlite::Connection::open(&db).unwrap();
    conn.execute_batch(
        "CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT, type TEXT,
           serialization_format TEXT, offered_qos_profiles TEXT, type_description_hash TEXT);
         CREATE TABLE messages(id INTEGER PRIMARY KEY, topic_id INTEGER, timestamp INTEGER,
           data BLOB);",
    )
    .unwrap();
    conn.execute(
        "INSERT INTO topics VALUES (1, ?1, ?2, 'cdr', '', '')",
        (STATE_TOPIC, BoxState::ros_type_name()),
    )
    .unwrap();
    for i in 0..50u32 {
        conn.execute(
            "INSERT INTO messages (topic_id, timestamp, data) VALUES (1, ?1, ?2)",
            (i64::from(i), to_cdr(&state(i)).unwrap()),
        )
        .unwrap();
    }
    drop(conn);
    let good_db = std::fs::read(&db).unwrap();
    assert!(open_and_iterate(&db));
    let db_victim = tmp.path().join("victim.db3");
    for round in 0..300 {
        let mut damaged = good_db.clone();
        let i = rng.below(damaged.len());
        damaged[i] ^= 1 << rng.below(8);
        let damaged = if round % 3 == 0 {
            damaged[..rng.below(damaged.len())].to_vec()
        } else {
            damaged
        };
        std::fs::write(&db_victim, &damaged).unwrap();
        std::panic::catch_unwind(|| open_and_iterate(&db_victim))
            .unwrap_or_else(|_| panic!("sqlite3 round {round} (byte {i}) panicked"));
    }
    // A damaged metadata.yaml, too.
    let dir = tmp.path().join("zstd");
    let good = std::fs::read(dir.join("metadata.yaml")).unwrap();
    for round in 0..200 {
        let mut damaged = good.clone();
        let i = rng.below(damaged.len());
        damaged[i] ^= 1 << rng.below(8);
        std::fs::write(dir.join("metadata.yaml"), &damaged).unwrap();
        std::panic::catch_unwind(|| open_and_iterate(&dir))
            .unwrap_or_else(|_| panic!("metadata.yaml round {round} (byte {i}) panicked"));
    }
}
