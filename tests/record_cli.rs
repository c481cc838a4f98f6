//! `boxpush record` against a real ROS 2 peer's DDS stack: Eclipse Cyclone DDS, driven from
//! Python by `tests/cyclone_publish.py`, publishes; the recorder (a separate process, as in
//! a run) records; the bag is read back with `boxpush_recorder::BagReader` and, once, with
//! Python rosbags and mcap-ros2-support (`nodes/recorder/tests/read_with_python.py`).
//!
//! ROS domain ids: every test has its own, so tests running in parallel never see each
//! other's traffic. Taken here: 61 (SIGINT), 62 (SIGTERM), 63 (SIGKILL and recovery),
//! 64 (`--duration-secs`, `ROS_DOMAIN_ID`), 65 (`--max-messages`, undecodable samples).
//! New DDS tests must pick other ids.
//!
//! No test waits unboundedly: every child process is waited for at most [`WAIT`] and is
//! killed by its guard when the test fails.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use boxpush_msgs::{
    to_cdr, BoxState, PushChoice, RosMessage, ACTION_MAP_IMAGE_TOPIC, DIAGNOSTICS_TOPIC,
    ENTROPY_IMAGE_TOPIC, ENTROPY_REPORT_TOPIC, MARKERS_TOPIC, PUSH_CHOICE_TOPIC, ROTATION_TOPIC,
    STATE_TOPIC, TF_TOPIC,
};
use boxpush_recorder::node::recorded_topics;
use boxpush_recorder::{BagError, BagMessage, BagMetadata, BagReader, BoxpushMessage};
use serde_json::{json, Value};

use crate::node_procs::{python, Running};
use crate::util::{root, text};

/// The longest any child process may take.
const WAIT: Duration = Duration::from_secs(30);
/// Messages per topic in the signal tests.
const N: u32 = 200;

/// Starts `boxpush record --domain-id <domain> --out <bag>` with `extra` arguments.
fn start_recorder(dir: &Path, domain: u16, bag: &Path, extra: &[&str]) -> Running {
    let mut command = Command::new(env!("CARGO_BIN_EXE_boxpush"));
    command
        .args(["record", "--domain-id", &domain.to_string(), "--out"])
        .arg(bag)
        .args(extra)
        .current_dir(dir)
        .env("RUST_LOG", "info,rustdds=warn,ros2_client=error");
    Running::spawn("recorder", command, dir)
}

/// Writes the publishing plan and starts tests/cyclone_publish.py on it.
fn start_publisher(dir: &Path, domain: u16, messages: Vec<Value>, interval_s: f64) -> Running {
    let plan = dir.join("plan.json");
    let body = json!({
        "domain_id": domain,
        "match_timeout_s": 20,
        "ack_timeout_s": 20,
        "interval_s": interval_s,
        "messages": messages,
    });
    std::fs::write(&plan, body.to_string()).expect("write plan");
    let mut command = Command::new(python());
    command
        .arg(root().join("tests/cyclone_publish.py"))
        .arg(&plan)
        .current_dir(dir);
    Running::spawn("publisher", command, dir)
}

/// The `i`th published state: every field distinct, with edge values (full-width integers,
/// negative zero, a subnormal, a huge float).
fn box_state(i: u32) -> BoxState {
    let f = f64::from(i);
    BoxState {
        episode: if i == 0 { u32::MAX } else { i / 50 },
        step: i % 50,
        state: [
            f64::from(i % 2),
            f64::from(i.is_multiple_of(3)),
            if i.is_multiple_of(4) { -0.0 } else { 0.0 },
            1.0,
            0.0,
            f64::from(i % 5 == 1),
            0.0,
            1.0,
            f / 100.0 - 1.0,
        ],
        x_m: 0.1 * f,
        y_m: if i == 7 { 5e-324 } else { -f / 3.0 },
        heading_deg: (f * 7.3) % 360.0,
        reward: if i == 11 { 1e300 } else { -0.01 * f },
        done: i % 50 == 49,
        success: i % 100 == 99,
    }
}

/// The `i`th published push choice.
fn push_choice(i: u32) -> PushChoice {
    PushChoice {
        agent_id: if i == 0 { u32::MAX } else { i % 7 },
        episode: i / 50,
        step: i % 50,
        region: PushChoice::REGIONS[(i % 6) as usize],
    }
}

fn plan_entry(topic: &str, kind: &str, value: Value) -> Value {
    json!({"topic": topic, "kind": kind, "value": value})
}

/// States and push choices `0..n`, interleaved.
fn states_and_choices(n: u32) -> Vec<Value> {
    let mut messages = Vec::new();
    for i in 0..n {
        messages.push(plan_entry(
            STATE_TOPIC,
            "BoxState",
            serde_json::to_value(box_state(i)).expect("json"),
        ));
        messages.push(plan_entry(
            PUSH_CHOICE_TOPIC,
            "PushChoice",
            serde_json::to_value(push_choice(i)).expect("json"),
        ));
    }
    messages
}

/// Every message of a finished bag, in log-time order.
fn read_bag(bag: &Path) -> Vec<(BagMessage, BoxpushMessage)> {
    let reader = BagReader::open(bag).unwrap_or_else(|err| panic!("{}: {err}", bag.display()));
    reader
        .read_all()
        .unwrap_or_else(|err| panic!("{}: {err}", bag.display()))
}

/// The messages on `topic`, in bag order.
fn on_topic<'a>(
    messages: &'a [(BagMessage, BoxpushMessage)],
    topic: &'a str,
) -> impl Iterator<Item = &'a (BagMessage, BoxpushMessage)> + 'a {
    messages.iter().filter(move |(m, _)| &*m.topic == topic)
}

/// Checks that the bag's messages on the state and choice topics are exactly the first
/// `states` and `choices` published, in order and bit for bit, and nothing else.
fn assert_published_prefix(messages: &[(BagMessage, BoxpushMessage)], states: u32, choices: u32) {
    let mut got_states = 0;
    for (k, (m, decoded)) in on_topic(messages, STATE_TOPIC).enumerate() {
        let want = box_state(u32::try_from(k).expect("index"));
        assert_eq!(
            decoded,
            &BoxpushMessage::BoxState(want.clone()),
            "state {k}"
        );
        // Bit for bit (PartialEq takes -0.0 for 0.0): the recorder stores CDR re-encoded from
        // the decoded value, so equal bytes mean equal bits.
        assert_eq!(m.data, to_cdr(&want).expect("cdr"), "state {k} bytes");
        assert_eq!(&*m.type_name, BoxState::ros_type_name());
        got_states += 1;
    }
    let mut got_choices = 0;
    for (k, (m, decoded)) in on_topic(messages, PUSH_CHOICE_TOPIC).enumerate() {
        let want = push_choice(u32::try_from(k).expect("index"));
        assert_eq!(
            decoded,
            &BoxpushMessage::PushChoice(want.clone()),
            "choice {k}"
        );
        assert_eq!(m.data, to_cdr(&want).expect("cdr"), "choice {k} bytes");
        got_choices += 1;
    }
    assert_eq!((got_states, got_choices), (states, choices));
    assert_eq!(
        messages.len(),
        (states + choices) as usize,
        "only states and choices"
    );
}

/// Log times strictly increase (the recorder's arrival order), and each publish time is the
/// publisher's DDS source timestamp: a little before its log time.
fn assert_times(messages: &[(BagMessage, BoxpushMessage)]) {
    for pair in messages.windows(2) {
        assert!(pair[0].0.log_time_ns < pair[1].0.log_time_ns, "log times");
    }
    let mut earlier = 0;
    for (m, _) in messages {
        assert!(m.publish_time_ns <= m.log_time_ns, "published after logged");
        assert!(m.log_time_ns - m.publish_time_ns < 30_000_000_000, "stale");
        earlier += u64::from(m.publish_time_ns < m.log_time_ns);
    }
    assert!(
        earlier > 0 || messages.is_empty(),
        "publish times are the log times: no source timestamps"
    );
}

/// Runs the recorder, publishes `N` states and `N` choices from Cyclone DDS, stops the
/// recorder with `signal` and checks the bag; returns the temporary directory and the bag.
fn record_and_stop(domain: u16, signal: &str) -> (tempfile::TempDir, PathBuf) {
    let tmp = tempfile::tempdir().expect("tempdir");
    let bag = tmp.path().join("bag");
    let mut recorder = start_recorder(tmp.path(), domain, &bag, &[]);
    let mut publisher = start_publisher(tmp.path(), domain, states_and_choices(N), 0.0);
    let status = publisher.wait(WAIT);
    let published = publisher.stdout();
    assert!(
        status.success() && published.contains("acked\n") && !published.contains("not acked"),
        "{status}\n{}\n{}",
        publisher.logs(),
        recorder.logs()
    );
    recorder.signal(signal);
    let status = recorder.wait(WAIT);
    let stdout = recorder.stdout();
    assert!(status.success(), "{status}\n{}", recorder.logs());
    assert!(
        stdout.contains(&format!(
            "recorded {} messages into {}",
            2 * N,
            bag.display()
        )),
        "{stdout}"
    );
    assert!(stdout.contains(&format!("(stop: SIG{signal})")), "{stdout}");
    let state_line = stdout
        .lines()
        .find(|l| l.trim_start().starts_with(STATE_TOPIC))
        .unwrap_or_else(|| panic!("{stdout}"));
    assert!(
        state_line.trim_end().ends_with(&format!(" {N}")),
        "{state_line}"
    );

    let messages = read_bag(&bag);
    assert_published_prefix(&messages, N, N);
    assert_times(&messages);
    let reader = BagReader::open(&bag).expect("bag");
    let topics: Vec<&str> = reader
        .info()
        .topics
        .iter()
        .map(|t| t.name.as_str())
        .collect();
    assert_eq!(
        topics,
        [
            STATE_TOPIC,
            PUSH_CHOICE_TOPIC,
            ROTATION_TOPIC,
            ENTROPY_REPORT_TOPIC,
            DIAGNOSTICS_TOPIC,
            MARKERS_TOPIC,
            TF_TOPIC,
            ACTION_MAP_IMAGE_TOPIC,
            ENTROPY_IMAGE_TOPIC,
        ]
    );
    (tmp, bag)
}

#[test]
fn sigint_finishes_a_bag_of_everything_cyclone_published() {
    let (tmp, bag) = record_and_stop(61, "INT");

    // Python rosbags (AnyReader, the rosbag2 Reader: metadata, QoS, type hashes) and
    // mcap-ros2-support read the same values.
    let reader = BagReader::open(&bag).expect("bag");
    let mcap = reader.info().files[0].clone();
    let messages: Vec<Value> = read_bag(&bag)
        .iter()
        .map(|(m, decoded)| {
            let value = match decoded {
                BoxpushMessage::BoxState(v) => serde_json::to_value(v),
                BoxpushMessage::PushChoice(v) => serde_json::to_value(v),
                other => panic!("unexpected {other:?}"),
            }
            .expect("json");
            json!({"topic": &*m.topic, "type": &*m.type_name, "log_time_ns": m.log_time_ns,
                   "value": value})
        })
        .collect();
    let depths: serde_json::Map<String, Value> = recorded_topics()
        .iter()
        .map(|t| (t.topic.to_owned(), json!(t.offered_qos.depth)))
        .collect();
    let case = tmp.path().join("case");
    std::fs::create_dir(&case).expect("case dir");
    std::fs::write(
        case.join("expected.json"),
        json!({"bag_dir": bag, "mcap": mcap, "messages": messages, "qos_depth": depths})
            .to_string(),
    )
    .expect("expected.json");
    let mut command = Command::new(python());
    command
        .arg(root().join("nodes/recorder/tests/read_with_python.py"))
        .arg("read")
        .arg(&case);
    let mut checker = Running::spawn("read_with_python", command, tmp.path());
    let status = checker.wait(WAIT);
    assert!(status.success(), "{status}\n{}", checker.logs());
    let stdout = checker.stdout();
    for check in [
        "ok AnyReader directory (400 messages)",
        "ok AnyReader mcap file (400 messages)",
        "ok Reader metadata and type hashes",
        "ok mcap_ros2 DecoderFactory (400 messages)",
        "ok mcap_ros2 read_ros2_messages (400 messages)",
    ] {
        assert!(stdout.contains(check), "no `{check}`:\n{}", checker.logs());
    }
}

#[test]
fn sigterm_finishes_a_bag_of_everything_cyclone_published() {
    record_and_stop(62, "TERM");
}

#[test]
fn sigkill_leaves_a_bag_that_recovers_to_a_prefix_of_what_was_published() {
    const DOMAIN: u16 = 63;
    let tmp = tempfile::tempdir().expect("tempdir");
    let bag = tmp.path().join("bag");
    let mut recorder = start_recorder(tmp.path(), DOMAIN, &bag, &[]);
    // About 1,000 messages a second for several seconds: still publishing at the kill.
    let total: u32 = 5000;
    let mut publisher = start_publisher(tmp.path(), DOMAIN, states_and_choices(total), 0.001);
    let before: u32 = 1200;
    publisher.wait_for_line(WAIT, |l| {
        l.strip_prefix("published ")
            .and_then(|n| n.parse::<u32>().ok())
            .is_some_and(|n| n >= before)
    });
    // Two flush intervals after `before` messages were published, they are on disk.
    std::thread::sleep(Duration::from_secs(2));
    recorder.child.kill().expect("SIGKILL the recorder");
    let status = recorder.wait(WAIT);
    assert_eq!(status.code(), None, "killed by a signal: {status}");
    let published_at_kill: u32 = publisher
        .stdout()
        .lines()
        .filter_map(|l| l.strip_prefix("published ")?.parse().ok())
        .max()
        .unwrap_or(0);
    assert!(
        published_at_kill < 2 * total,
        "the publisher had finished: the kill was not mid-recording"
    );
    drop(publisher);

    assert!(
        matches!(BagReader::open(&bag), Err(BagError::Unfinished { .. })),
        "a killed recording is unfinished"
    );
    let output = Command::new(env!("CARGO_BIN_EXE_boxpush"))
        .args(["bag", "recover", "bag", "--out", "recovered"])
        .current_dir(tmp.path())
        .env("RUST_LOG", "warn")
        .output()
        .expect("boxpush bag recover runs");
    let stdout = text(&output.stdout);
    assert!(
        output.status.success(),
        "{stdout}\n{}",
        text(&output.stderr)
    );
    let recovered = read_bag(&tmp.path().join("recovered"));
    let states = on_topic(&recovered, STATE_TOPIC).count() as u32;
    let choices = on_topic(&recovered, PUSH_CHOICE_TOPIC).count() as u32;
    assert_published_prefix(&recovered, states, choices);
    assert_times(&recovered);
    let kept = states + choices;
    assert!(
        kept >= before,
        "only {kept} messages recovered, but {before} were published 2 s before the kill: \
         the recorder lost more than the last flush interval\n{stdout}"
    );
    assert!(
        stdout.contains(&format!(
            "recovered {kept} messages from bag into recovered"
        )),
        "{stdout}"
    );
    // What recovery counts as lost is at most the chunk being written, i.e. what arrived
    // after the last flush: never more than was published.
    let lost = stdout
        .lines()
        .find_map(|l| l.strip_prefix("lost: "))
        .unwrap_or_else(|| panic!("no `lost:` line\n{stdout}"));
    let counted: u32 = lost
        .strip_prefix("at least ")
        .and_then(|rest| rest.split([',', ' ']).next())
        .and_then(|n| n.parse().ok())
        .unwrap_or(0);
    assert!(
        lost.contains("not yet flushed") || lost.contains("at most the chunk"),
        "{lost}"
    );
    assert!(
        kept + counted <= published_at_kill + 100,
        "{kept} recovered + {counted} lost > {published_at_kill} published\n{stdout}"
    );
}

#[test]
fn duration_stops_on_its_own_and_domain_comes_from_the_environment() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let mut command = Command::new(env!("CARGO_BIN_EXE_boxpush"));
    command
        .args(["record", "--duration-secs", "0.5", "--out", "quiet"])
        .current_dir(tmp.path())
        .env("ROS_DOMAIN_ID", "64")
        .env("RUST_LOG", "warn");
    let mut recorder = Running::spawn("recorder", command, tmp.path());
    let status = recorder.wait(WAIT);
    assert!(status.success(), "{status}\n{}", recorder.logs());
    let stdout = recorder.stdout();
    assert!(
        stdout.contains("recorded 0 messages into quiet in "),
        "{stdout}"
    );
    assert!(stdout.contains("(stop: duration elapsed)"), "{stdout}");
    let bag = tmp.path().join("quiet");
    assert!(read_bag(&bag).is_empty());
    let metadata = BagMetadata::read(&bag).expect("metadata.yaml");
    assert_eq!(
        metadata
            .custom_data
            .get(boxpush_recorder::node::DOMAIN_ID_KEY)
            .map(String::as_str),
        Some("64")
    );
    assert_eq!(metadata.topics.len(), recorded_topics().len());

    // A ROS_DOMAIN_ID that is no domain id is refused before anything is written.
    let output = Command::new(env!("CARGO_BIN_EXE_boxpush"))
        .args(["record", "--duration-secs", "0.5", "--out", "never"])
        .current_dir(tmp.path())
        .env("ROS_DOMAIN_ID", "999")
        .output()
        .expect("boxpush runs");
    assert_eq!(output.status.code(), Some(2));
    assert!(
        text(&output.stderr).contains("ROS_DOMAIN_ID=\"999\""),
        "{}",
        text(&output.stderr)
    );
    assert!(!tmp.path().join("never").exists());
}

#[test]
fn max_messages_stops_on_its_own_and_undecodable_samples_are_counted() {
    const DOMAIN: u16 = 65;
    let tmp = tempfile::tempdir().expect("tempdir");
    let bag = tmp.path().join("bag");
    let mut recorder = start_recorder(tmp.path(), DOMAIN, &bag, &["--max-messages", "20"]);
    // Five rotation events that are not RotationEvents (one uint32 under its type name),
    // then 30 push choices.
    let mut messages: Vec<Value> = (0..5)
        .map(|i| plan_entry(ROTATION_TOPIC, "Truncated", json!({"episode": i})))
        .collect();
    messages.extend((0..30).map(|i| {
        plan_entry(
            PUSH_CHOICE_TOPIC,
            "PushChoice",
            serde_json::to_value(push_choice(i)).expect("json"),
        )
    }));
    let mut publisher = start_publisher(tmp.path(), DOMAIN, messages, 0.01);
    let status = recorder.wait(WAIT);
    let stdout = recorder.stdout();
    let stderr = recorder.stderr();
    // Exit status 1: the bag is finished, but not everything received could be recorded.
    assert_eq!(status.code(), Some(1), "{}", recorder.logs());
    assert!(
        stdout.contains("recorded 20 messages into") && stdout.contains("message limit reached"),
        "{stdout}"
    );
    let rotation = stdout
        .lines()
        .find(|l| l.trim_start().starts_with(ROTATION_TOPIC))
        .unwrap_or_else(|| panic!("{stdout}"));
    assert!(rotation.contains("undecodable: 5"), "{rotation}");
    assert_eq!(
        stderr.matches("does not decode").count(),
        1,
        "logged once per topic:\n{stderr}"
    );
    assert!(
        stderr.contains("5 received messages could not be recorded"),
        "{stderr}"
    );
    let messages = read_bag(&bag);
    assert_published_prefix(&messages, 0, 20);
    assert_times(&messages);
    assert!(publisher.wait(WAIT).success(), "{}", publisher.logs());
}
