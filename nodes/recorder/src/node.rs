//! The recorder node, `/boxpush/recorder`: subscribes to every boxpush topic over DDS
//! (ros2-client on RustDDS) and writes every message it receives into a bag through
//! [`BagWriter`]. This module is the only part of the crate that talks to DDS; it subscribes
//! and never publishes.
//!
//! - **Topics** ([`recorded_topics`]): the world's state, the team's choices, the rotation
//!   events, the analyst's entropy report and the world's lockstep diagnostics (boxpush_msgs
//!   types), then the visualization topics in standard ROS 2 types: the world's markers
//!   (`visualization_msgs/msg/MarkerArray`), `/tf` (`tf2_msgs/msg/TFMessage`) and the
//!   analyst's two images (`sensor_msgs/msg/Image`). Every topic is in the bag from the
//!   start, with its full `ros2msg` schema (nested types included) and its RIHS01 hash,
//!   whether or not anything arrives on it.
//! - **Domain:** the [`Context`] is built with the domain id given in [`RecorderOptions`]
//!   (ros2-client's `Context::new()` would always use 0 and ignores `ROS_DOMAIN_ID`);
//!   [`domain_id_from_env`] reads `ROS_DOMAIN_ID` the way rcl does (`boxpush_node`'s rule).
//! - **QoS:** one reader per topic, with the QoS of boxpush's own publishers on it
//!   (`boxpush_node::topic::qos`, from the intents in `boxpush_msgs::topics`) but a deeper
//!   history ([`subscription_qos`]). Every reader is reliable, and a reliable reader does not
//!   match a best-effort writer: a foreign best-effort publisher on a boxpush topic is not
//!   recorded (boxpush's own publishers are all reliable). The latched topics (the entropy
//!   report, the markers, the images) are read transient-local, so a recorder started late
//!   still gets their latest samples (both of the markers' writers' latest).
//! - **Times:** a message's log time is the wall clock (nanoseconds since the Unix epoch)
//!   when the recorder takes it from its reader, nudged forward by a nanosecond when the
//!   clock repeats or steps back, so that log-time order is exactly the order of arrival;
//!   its publish time is the DDS source timestamp the publisher stamped on it (the log time
//!   when the sample carries none).
//! - **Payloads:** each message is decoded as its boxpush_msgs type and re-encoded as
//!   little-endian plain CDR (ros2-client hands out decoded values only). For a
//!   little-endian publisher that is the same bytes up to padding. A sample that does not
//!   decode is not written: it is logged once per topic and counted in [`RecordSummary`].
//! - **Crash safety:** the bag is flushed every [`RecorderOptions::flush_interval`] (1 s by
//!   default), so a SIGKILL loses at most the chunk then open, which `boxpush bag recover`
//!   reports.
//! - **Stopping:** on the `stop` future (e.g. SIGINT or SIGTERM through
//!   `boxpush_node::ShutdownSignals`), after [`RecorderOptions::duration`], or at [`RecorderOptions::max_messages`]:
//!   the samples the readers already hold are drained into the bag (not past the message
//!   limit; after a requested stop, until the readers fall quiet, see [`SETTLE_QUIET`]), the bag is finished (metadata.yaml and the MCAP footer), then the readers, the
//!   spinner, the node and the context are dropped in that order so that DDS announces the
//!   departure to the peers.

use std::future::Future;
use std::path::PathBuf;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use boxpush_msgs::{
    to_cdr, BoxState, EntropyReport, Image, LockstepStatus, MarkerArray, PushChoice, RosMessage,
    RotationEvent, TFMessage, ACTION_MAP_IMAGE_TOPIC, DIAGNOSTICS_TOPIC, ENTROPY_IMAGE_TOPIC,
    ENTROPY_REPORT_TOPIC, MARKERS_TOPIC, PUSH_CHOICE_TOPIC, ROTATION_TOPIC, STATE_TOPIC, TF_TOPIC,
};
use boxpush_node::topic::latched;
use futures::stream::{self, LocalBoxStream, Stream, StreamExt};
use ros2_client::qos::History;
use ros2_client::{
    Context, ContextOptions, MessageInfo, MessageTypeName, Name, Node, NodeName, NodeOptions,
    QosProfile as RosQos, ReadError, ReadResult, Subscription,
};

pub use boxpush_node::{parse_domain_id, MAX_DOMAIN_ID};

use crate::error::BagError;
use crate::metadata::QosProfile;
use crate::writer::{BagSummary, BagWriter, WriterOptions};

/// The recorder node's namespace.
pub const NODE_NAMESPACE: &str = "/boxpush";
/// The recorder node's name (fully qualified: `/boxpush/recorder`).
pub const NODE_NAME: &str = "recorder";
/// How often the bag is flushed by default: what a SIGKILL can lose at most.
pub const DEFAULT_FLUSH_INTERVAL: Duration = Duration::from_secs(1);
/// History depth of every recorder reader but the images': at least each topic's intended
/// depth (10, the team size of at most 20, 1000, 1, 100), so the reader's cache never
/// overwrites a sample while the recorder is busy flushing the bag.
pub const READER_DEPTH: usize = 1000;
/// History depth of the readers of the analyst's images: they come once per report (at
/// least seconds apart) but can be hundreds of kilobytes each, so a few are plenty and a
/// thousand would be a needless memory ceiling.
pub const IMAGE_READER_DEPTH: usize = 10;
/// The `custom_data` key of metadata.yaml under which the recorder notes its domain id.
pub const DOMAIN_ID_KEY: &str = "boxpush.domain_id";

/// How long teardown waits for the spinner task to end before abandoning it.
const SPINNER_STOP_TIMEOUT: Duration = Duration::from_secs(2);

/// Why a recording could not start or go on. Bad messages are not errors (they are counted
/// in [`RecordSummary`]); a failing bag file or DDS set-up is.
#[derive(Debug, thiserror::Error)]
pub enum RecorderError {
    /// `ROS_DOMAIN_ID` (or a given id) is not a domain id.
    #[error("ROS_DOMAIN_ID={value:?} is not a ROS domain id: {reason}")]
    InvalidDomainId {
        /// The value found.
        value: String,
        /// Why it is refused.
        reason: String,
    },
    /// DDS or ros2-client refused to create something.
    #[error("DDS: {action}")]
    Dds {
        /// What was being created, e.g. "creating the subscription to /box_world/state".
        action: String,
        /// ros2-client's error.
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// The SIGINT or SIGTERM handler could not be installed.
    #[error("installing the SIGINT and SIGTERM handlers")]
    Signals(#[source] std::io::Error),
    /// The bag could not be created, written or finished.
    #[error(transparent)]
    Bag(#[from] BagError),
}

impl RecorderError {
    fn dds(
        action: impl Into<String>,
        source: impl std::error::Error + Send + Sync + 'static,
    ) -> Self {
        RecorderError::Dds {
            action: action.into(),
            source: Box::new(source),
        }
    }

    /// True when the error is the caller's input at fault (a bad domain id, an existing or
    /// unusable bag path) rather than the system's.
    pub fn is_bad_input(&self) -> bool {
        match self {
            RecorderError::InvalidDomainId { .. } => true,
            RecorderError::Bag(err) => matches!(err, BagError::InvalidInput { .. }),
            RecorderError::Dds { .. } | RecorderError::Signals(_) => false,
        }
    }
}

/// The domain id from the environment, as rcl reads it (see
/// [`boxpush_node::domain_id_from_env`]).
pub fn domain_id_from_env() -> Result<u16, RecorderError> {
    boxpush_node::domain_id_from_env().map_err(|err| match err {
        boxpush_node::NodeError::InvalidDomainId { value, reason } => {
            RecorderError::InvalidDomainId { value, reason }
        }
        other => RecorderError::dds("reading ROS_DOMAIN_ID", other),
    })
}

/// What to record, where, and when to stop.
#[derive(Debug, Clone)]
pub struct RecorderOptions {
    /// The bag directory to create (it must not exist).
    pub bag_dir: PathBuf,
    /// The DDS domain (`ROS_DOMAIN_ID`) to join.
    pub domain_id: u16,
    /// Stop on its own after this long (counted from when the readers exist).
    pub duration: Option<Duration>,
    /// Stop on its own once this many messages are written.
    pub max_messages: Option<u64>,
    /// How often the bag is flushed to the OS.
    pub flush_interval: Duration,
    /// How the bag is written (the domain id is added to its `custom_data`).
    pub writer: WriterOptions,
}

impl RecorderOptions {
    /// Records into `bag_dir` on `domain_id` until stopped, flushing every second.
    pub fn new(bag_dir: impl Into<PathBuf>, domain_id: u16) -> Self {
        Self {
            bag_dir: bag_dir.into(),
            domain_id,
            duration: None,
            max_messages: None,
            flush_interval: DEFAULT_FLUSH_INTERVAL,
            writer: WriterOptions::default(),
        }
    }
}

/// Why a recording stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StopReason {
    /// SIGINT (Ctrl-C).
    Interrupt,
    /// SIGTERM.
    Terminate,
    /// [`RecorderOptions::duration`] elapsed.
    Duration,
    /// [`RecorderOptions::max_messages`] were written.
    MaxMessages,
    /// Every reader closed (DDS shut down under the recorder).
    ReadersClosed,
    /// The caller's stop future completed for another reason.
    Requested,
}

impl std::fmt::Display for StopReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            StopReason::Interrupt => "SIGINT",
            StopReason::Terminate => "SIGTERM",
            StopReason::Duration => "duration elapsed",
            StopReason::MaxMessages => "message limit reached",
            StopReason::ReadersClosed => "every reader closed",
            StopReason::Requested => "stop requested",
        })
    }
}

/// One recorded topic.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordedTopic {
    /// The ROS 2 topic name.
    pub topic: &'static str,
    /// Its ROS 2 type name.
    pub type_name: String,
    /// The QoS the recorder's reader requests (see [`subscription_qos`]).
    pub subscription_qos: RosQos,
    /// The profile boxpush's publishers offer on it by the project's intent, stored in the
    /// bag as the topic's `offered_qos_profiles` (what `ros2 bag play` publishes with).
    pub offered_qos: QosProfile,
}

/// Every topic the recorder subscribes to, in the order the bag lists them: boxpush_msgs'
/// topics first (their channel ids and metadata entries as in bags of earlier builds), then
/// the visualization topics.
pub fn recorded_topics() -> Vec<RecordedTopic> {
    let topic = |topic: &'static str, type_name: String, depth: u64| RecordedTopic {
        topic,
        type_name,
        subscription_qos: subscription_qos(topic),
        offered_qos: offered_qos(topic, depth),
    };
    // The offered depths of the first five are the intents' numbers as earlier bags store
    // them (the choices': the largest team the configs train, 20); the visualization topics'
    // are those of boxpush's publishers on them (`boxpush_node::topic::depth`).
    let depth = |topic: &str| boxpush_node::topic::depth(topic) as u64;
    vec![
        topic(STATE_TOPIC, BoxState::ros_type_name(), 10),
        topic(PUSH_CHOICE_TOPIC, PushChoice::ros_type_name(), 20),
        topic(ROTATION_TOPIC, RotationEvent::ros_type_name(), 1000),
        topic(ENTROPY_REPORT_TOPIC, EntropyReport::ros_type_name(), 1),
        topic(DIAGNOSTICS_TOPIC, LockstepStatus::ros_type_name(), 100),
        topic(
            MARKERS_TOPIC,
            MarkerArray::ros_type_name(),
            depth(MARKERS_TOPIC),
        ),
        topic(TF_TOPIC, TFMessage::ros_type_name(), depth(TF_TOPIC)),
        topic(
            ACTION_MAP_IMAGE_TOPIC,
            Image::ros_type_name(),
            depth(ACTION_MAP_IMAGE_TOPIC),
        ),
        topic(
            ENTROPY_IMAGE_TOPIC,
            Image::ros_type_name(),
            depth(ENTROPY_IMAGE_TOPIC),
        ),
    ]
}

/// Declares every topic of [`recorded_topics`] in `bag`, in its order, each with its type's
/// full `ros2msg` schema text (nested types included), its RIHS01 hash and its offered QoS:
/// what [`record`] does before the first sample arrives. Tests use it to write bags laid
/// out as the recorder's.
pub fn add_recorded_topics(bag: &mut BagWriter) -> Result<(), BagError> {
    let plan = recorded_topics();
    let qos = |i: usize| [plan[i].offered_qos.clone()];
    bag.add_topic::<BoxState>(plan[0].topic, &qos(0))?;
    bag.add_topic::<PushChoice>(plan[1].topic, &qos(1))?;
    bag.add_topic::<RotationEvent>(plan[2].topic, &qos(2))?;
    bag.add_topic::<EntropyReport>(plan[3].topic, &qos(3))?;
    bag.add_topic::<LockstepStatus>(plan[4].topic, &qos(4))?;
    bag.add_topic::<MarkerArray>(plan[5].topic, &qos(5))?;
    bag.add_topic::<TFMessage>(plan[6].topic, &qos(6))?;
    bag.add_topic::<Image>(plan[7].topic, &qos(7))?;
    bag.add_topic::<Image>(plan[8].topic, &qos(8))
}

/// The profile stored as `topic`'s `offered_qos_profiles`: reliable keep-last `depth`,
/// transient-local where the topic is latched, rmw's defaults elsewhere.
fn offered_qos(topic: &str, depth: u64) -> QosProfile {
    let profile = QosProfile::reliable_keep_last(depth);
    if latched(topic) {
        profile.transient_local()
    } else {
        profile
    }
}

/// The QoS of the recorder's reader on `topic`: that of boxpush's own publishers and
/// subscriptions on it (`boxpush_node::topic::qos`: reliable; transient-local for the
/// latched topics, so a recorder started late still gets their latest samples, volatile
/// elsewhere; infinite deadline, lifespan and lease, automatic liveliness, which match every
/// writer), with a deeper history: keep-last [`READER_DEPTH`] ([`IMAGE_READER_DEPTH`] for the
/// images), so nothing is overwritten in the reader's cache while the recorder flushes.
///
/// DDS does not match a reliable reader with a best-effort writer, so best-effort
/// publishers (not boxpush's) go unrecorded rather than recorded with silent gaps; a
/// volatile reader matches volatile and transient-local writers alike.
pub fn subscription_qos(topic: &str) -> RosQos {
    let depth = match topic {
        ACTION_MAP_IMAGE_TOPIC | ENTROPY_IMAGE_TOPIC => IMAGE_READER_DEPTH,
        _ => READER_DEPTH,
    };
    RosQos {
        history: History::KeepLast { depth },
        ..boxpush_node::topic::qos(topic)
    }
}

/// What was recorded on one topic.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TopicReport {
    /// The topic.
    pub topic: String,
    /// Its ROS 2 type name.
    pub type_name: String,
    /// Messages written to the bag.
    pub written: u64,
    /// Samples that did not decode as the topic's type (not written).
    pub undecodable: u64,
    /// Other read failures reported by DDS.
    pub read_errors: u64,
    /// The first failure, if any.
    pub first_error: Option<String>,
}

/// What [`record`] did.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RecordSummary {
    /// The finished bag.
    pub bag: BagSummary,
    /// Why recording stopped.
    pub stop: StopReason,
    /// How long the readers existed.
    pub elapsed: Duration,
    /// Per topic, in the order of [`recorded_topics`].
    pub topics: Vec<TopicReport>,
}

impl RecordSummary {
    /// Samples received but not written (undecodable or failed reads), over all topics.
    pub fn rejected(&self) -> u64 {
        self.topics
            .iter()
            .map(|t| t.undecodable + t.read_errors)
            .sum()
    }
}

/// A sample, re-encoded for the bag.
struct Sample {
    cdr: Vec<u8>,
    source_ns: Option<u64>,
}

/// Why a sample could not be recorded.
enum Rejection {
    Undecodable(String),
    Read(String),
    Closed,
}

enum Event {
    Sample(usize, Result<Sample, Rejection>),
    Ended(usize),
}

fn to_sample<T: RosMessage>(result: ReadResult<(T, MessageInfo)>) -> Result<Sample, Rejection> {
    match result {
        Ok((msg, info)) => Ok(Sample {
            cdr: to_cdr(&msg).map_err(|err| Rejection::Read(format!("re-encoding: {err}")))?,
            source_ns: info
                .source_timestamp()
                .and_then(|t| u64::try_from(t.to_nanos()).ok()),
        }),
        Err(ReadError::Deserialization { reason }) => Err(Rejection::Undecodable(reason)),
        Err(ReadError::Closed) => Err(Rejection::Closed),
        Err(other) => Err(Rejection::Read(other.to_string())),
    }
}

/// A reader's samples as events, ending with [`Event::Ended`] when the reader closes.
fn events<'a, T: RosMessage + 'static>(
    index: usize,
    samples: impl Stream<Item = ReadResult<(T, MessageInfo)>> + 'a,
) -> LocalBoxStream<'a, Event> {
    samples
        .map(to_sample)
        .take_while(|s| std::future::ready(!matches!(s, Err(Rejection::Closed))))
        .map(move |s| Event::Sample(index, s))
        .chain(stream::once(std::future::ready(Event::Ended(index))))
        .boxed_local()
}

/// Nanoseconds since the Unix epoch now (0 before the epoch).
fn unix_now_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX))
        .unwrap_or(0)
}

/// The log time of the next message: `now`, or one nanosecond after the previous one if the
/// clock has not moved on (or stepped back).
fn next_log_time(previous: Option<u64>, now: u64) -> u64 {
    match previous {
        Some(previous) => now.max(previous.saturating_add(1)),
        None => now,
    }
}

struct TopicState {
    report: TopicReport,
    schema_text: String,
    ended: bool,
}

/// The bag and the counters, fed one sample at a time.
struct Recording {
    bag: BagWriter,
    topics: Vec<TopicState>,
    last_log_ns: Option<u64>,
    written: u64,
    max_messages: Option<u64>,
}

impl Recording {
    fn is_full(&self) -> bool {
        self.max_messages.is_some_and(|max| self.written >= max)
    }

    fn all_ended(&self) -> bool {
        self.topics.iter().all(|t| t.ended)
    }

    fn handle(&mut self, index: usize, sample: Result<Sample, Rejection>) -> Result<(), BagError> {
        match sample {
            Ok(sample) => {
                if self.is_full() {
                    return Ok(());
                }
                let log_ns = next_log_time(self.last_log_ns, unix_now_ns());
                let topic = &mut self.topics[index];
                self.bag.write_raw_timed(
                    &topic.report.topic,
                    &topic.report.type_name,
                    &topic.schema_text,
                    &sample.cdr,
                    log_ns,
                    sample.source_ns.unwrap_or(log_ns),
                )?;
                self.last_log_ns = Some(log_ns);
                topic.report.written += 1;
                self.written += 1;
            }
            Err(Rejection::Closed) => self.ended(index),
            Err(Rejection::Undecodable(reason)) => {
                let report = &mut self.topics[index].report;
                report.undecodable += 1;
                Self::note_failure(report, "does not decode", reason);
            }
            Err(Rejection::Read(reason)) => {
                let report = &mut self.topics[index].report;
                report.read_errors += 1;
                Self::note_failure(report, "could not be read", reason);
            }
        }
        Ok(())
    }

    /// Logs the first failure of a topic; later ones are only counted.
    fn note_failure(report: &mut TopicReport, what: &str, reason: String) {
        if report.first_error.is_none() {
            tracing::warn!(
                topic = %report.topic,
                "a sample {what} as {}: {reason} (not recorded; further failures on this topic \
                 are counted, not logged)",
                report.type_name
            );
            report.first_error = Some(reason);
        } else {
            tracing::debug!(topic = %report.topic, "a sample {what}: {reason}");
        }
    }

    fn ended(&mut self, index: usize) {
        let topic = &mut self.topics[index];
        if !topic.ended {
            tracing::warn!(topic = %topic.report.topic, "the reader closed; no more messages on this topic");
            topic.ended = true;
        }
    }

    /// Takes what `subscription` already holds, without waiting (up to the message limit).
    fn drain<T: RosMessage + 'static>(
        &mut self,
        index: usize,
        subscription: &Subscription<T>,
    ) -> Result<(), BagError> {
        // Bounded: a reader that keeps failing cannot hold the shutdown up.
        for _ in 0..READER_DEPTH * 4 {
            if self.is_full() {
                break;
            }
            match subscription.take() {
                Ok(Some(sample)) => self.handle(index, to_sample(Ok(sample)))?,
                Ok(None) => break,
                Err(err) => {
                    let closed = matches!(err, ReadError::Closed);
                    self.handle(index, to_sample::<T>(Err(err)))?;
                    if closed {
                        break;
                    }
                }
            }
        }
        Ok(())
    }
}

/// The recorder's readers, one per topic of [`recorded_topics`], in its order.
struct Readers {
    state: Subscription<BoxState>,
    push_choice: Subscription<PushChoice>,
    rotation: Subscription<RotationEvent>,
    entropy_report: Subscription<EntropyReport>,
    diagnostics: Subscription<LockstepStatus>,
    markers: Subscription<MarkerArray>,
    tf: Subscription<TFMessage>,
    action_maps: Subscription<Image>,
    entropy_image: Subscription<Image>,
}

fn subscribe<T: RosMessage + 'static>(
    node: &mut Node,
    topic: &RecordedTopic,
) -> Result<Subscription<T>, RecorderError> {
    let name = Name::parse(topic.topic)
        .map_err(|err| RecorderError::dds(format!("naming topic {}", topic.topic), err))?;
    let dds_topic = node
        .create_topic(
            &name,
            MessageTypeName::new(T::PACKAGE, T::NAME),
            &topic.subscription_qos,
        )
        .map_err(|err| RecorderError::dds(format!("creating topic {}", topic.topic), err))?;
    node.create_subscription::<T>(&dds_topic, Some(topic.subscription_qos.clone()))
        .map_err(|err| {
            RecorderError::dds(format!("creating the subscription to {}", topic.topic), err)
        })
}

/// Records every boxpush topic into `options.bag_dir` until `stop` completes (its output
/// is the reason reported), the duration elapses or the message limit is reached; then
/// finishes the bag and leaves the DDS domain cleanly. Must run inside a tokio runtime with
/// time enabled; the future is not `Send` (run it with `block_on`).
pub async fn record<F>(options: RecorderOptions, stop: F) -> Result<RecordSummary, RecorderError>
where
    F: Future<Output = StopReason>,
{
    let plan = recorded_topics();
    let mut recording = open_recording(&options, &plan)?;
    let participant = match Participant::join(options.domain_id, &plan).await {
        Ok(participant) => participant,
        Err(err) => return Err(abandon(recording, err)),
    };
    tracing::info!(
        bag = %options.bag_dir.display(),
        domain_id = options.domain_id,
        "{NODE_NAMESPACE}/{NODE_NAME} recording {} topics",
        plan.len()
    );

    let started = tokio::time::Instant::now();
    let readers = &participant.readers;
    let outcome = record_until_stopped(&mut recording, readers, &options, stop).await;
    // What was sent before the stop: record it too (up to the message limit).
    let outcome = match outcome {
        Ok(StopReason::Requested) => settle(&mut recording, readers)
            .await
            .map(|()| StopReason::Requested),
        other => other.and_then(|reason| drain_all(&mut recording, readers).map(|()| reason)),
    };
    let elapsed = started.elapsed();
    let topics: Vec<TopicReport> = recording.topics.iter().map(|t| t.report.clone()).collect();
    // Finish the bag before leaving DDS: the data is safe even if teardown hangs.
    let finished = outcome.and_then(|reason| recording.bag.finish().map(|bag| (reason, bag)));
    participant.leave().await;
    let (stop, bag) = finished?;
    tracing::info!(
        bag = %bag.dir.display(),
        messages = bag.message_count,
        "recording stopped ({stop})"
    );
    Ok(RecordSummary {
        bag,
        stop,
        elapsed,
        topics,
    })
}

/// Creates the bag, with every recorded topic declared, and the per-topic counters.
fn open_recording(
    options: &RecorderOptions,
    plan: &[RecordedTopic],
) -> Result<Recording, RecorderError> {
    let mut writer_options = options.writer.clone();
    writer_options
        .custom_data
        .insert(DOMAIN_ID_KEY.to_owned(), options.domain_id.to_string());
    let mut bag = BagWriter::create(&options.bag_dir, writer_options)?;
    add_recorded_topics(&mut bag)?;
    let schemas = [
        BoxState::schema_text(),
        PushChoice::schema_text(),
        RotationEvent::schema_text(),
        EntropyReport::schema_text(),
        LockstepStatus::schema_text(),
        MarkerArray::schema_text(),
        TFMessage::schema_text(),
        Image::schema_text(),
        Image::schema_text(),
    ];
    Ok(Recording {
        bag,
        topics: plan
            .iter()
            .zip(schemas)
            .map(|(topic, schema_text)| TopicState {
                report: TopicReport {
                    topic: topic.topic.to_owned(),
                    type_name: topic.type_name.clone(),
                    written: 0,
                    undecodable: 0,
                    read_errors: 0,
                    first_error: None,
                },
                schema_text,
                ended: false,
            })
            .collect(),
        last_log_ns: None,
        written: 0,
        max_messages: options.max_messages,
    })
}

/// A failed start leaves a valid, empty bag behind (finished here rather than by the
/// writer's Drop, which could only log).
fn abandon(recording: Recording, err: RecorderError) -> RecorderError {
    if let Err(bag_err) = recording.bag.finish() {
        tracing::warn!("finishing the empty bag: {bag_err}");
    }
    err
}

/// The recorder's presence in the DDS domain: its node, the node's spinner and the readers.
struct Participant {
    context: Context,
    node: Node,
    spin_task: tokio::task::JoinHandle<ros2_client::CreateResult<()>>,
    readers: Readers,
}

impl Participant {
    /// Joins DDS domain `domain_id` as the recorder node and subscribes to `plan`'s topics.
    async fn join(domain_id: u16, plan: &[RecordedTopic]) -> Result<Self, RecorderError> {
        let context = Context::with_options(ContextOptions::new().domain_id(domain_id))
            .map_err(|err| RecorderError::dds(format!("joining DDS domain {domain_id}"), err))?;
        let mut node = NodeName::new(NODE_NAMESPACE, NODE_NAME)
            .map_err(|err| RecorderError::dds("naming the node", err))
            .and_then(|name| {
                context
                    .new_node(name, NodeOptions::new())
                    .map_err(|err| RecorderError::dds("creating the node", err))
            })?;
        // Started right after the node, as ros2-client's maintainers advise: graph events and
        // parameter services need it.
        let spinner = node
            .spinner()
            .map_err(|err| RecorderError::dds("creating the node's spinner", err))?;
        let spin_task = tokio::spawn(spinner.spin());
        match subscribe_all(&mut node, plan) {
            Ok(readers) => Ok(Self {
                context,
                node,
                spin_task,
                readers,
            }),
            Err(err) => {
                leave_domain(node, context, spin_task).await;
                Err(err)
            }
        }
    }

    async fn leave(self) {
        drop(self.readers);
        leave_domain(self.node, self.context, self.spin_task).await;
    }
}

fn subscribe_all(node: &mut Node, plan: &[RecordedTopic]) -> Result<Readers, RecorderError> {
    Ok(Readers {
        state: subscribe(node, &plan[0])?,
        push_choice: subscribe(node, &plan[1])?,
        rotation: subscribe(node, &plan[2])?,
        entropy_report: subscribe(node, &plan[3])?,
        diagnostics: subscribe(node, &plan[4])?,
        markers: subscribe(node, &plan[5])?,
        tf: subscribe(node, &plan[6])?,
        action_maps: subscribe(node, &plan[7])?,
        entropy_image: subscribe(node, &plan[8])?,
    })
}

async fn record_until_stopped<F>(
    recording: &mut Recording,
    readers: &Readers,
    options: &RecorderOptions,
    stop: F,
) -> Result<StopReason, BagError>
where
    F: Future<Output = StopReason>,
{
    let mut events = stream::select_all([
        events(0, readers.state.async_stream()),
        events(1, readers.push_choice.async_stream()),
        events(2, readers.rotation.async_stream()),
        events(3, readers.entropy_report.async_stream()),
        events(4, readers.diagnostics.async_stream()),
        events(5, readers.markers.async_stream()),
        events(6, readers.tf.async_stream()),
        events(7, readers.action_maps.async_stream()),
        events(8, readers.entropy_image.async_stream()),
    ]);
    let flush_every = options.flush_interval.max(Duration::from_millis(1));
    let mut flush =
        tokio::time::interval_at(tokio::time::Instant::now() + flush_every, flush_every);
    flush.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let deadline = async {
        match options.duration {
            Some(duration) => tokio::time::sleep(duration).await,
            None => std::future::pending().await,
        }
    };
    tokio::pin!(stop, deadline);
    loop {
        if recording.is_full() {
            return Ok(StopReason::MaxMessages);
        }
        if recording.all_ended() {
            return Ok(StopReason::ReadersClosed);
        }
        tokio::select! {
            reason = &mut stop => return Ok(reason),
            () = &mut deadline => return Ok(StopReason::Duration),
            _ = flush.tick() => recording.bag.flush()?,
            event = events.next() => match event {
                Some(Event::Sample(index, sample)) => recording.handle(index, sample)?,
                Some(Event::Ended(index)) => recording.ended(index),
                None => return Ok(StopReason::ReadersClosed),
            },
        }
    }
}

/// After a requested stop, how long the readers must take nothing before the bag is
/// finished. A stop often comes just as the last samples are sent (`boxpush launch` stops
/// every node when the world ends), and on a busy host they may still sit in the socket or
/// in RustDDS's queue, not yet in the readers: a bag drained at once then lacked the last
/// steps' rotation events. Samples already sent arrive within milliseconds.
pub const SETTLE_QUIET: Duration = Duration::from_millis(200);
/// The most a requested stop waits for the readers to fall quiet: a team that goes on
/// publishing is cut here.
pub const SETTLE_LIMIT: Duration = Duration::from_secs(1);

/// Drains the readers until they stay quiet for [`SETTLE_QUIET`] (at most [`SETTLE_LIMIT`]).
async fn settle(recording: &mut Recording, readers: &Readers) -> Result<(), BagError> {
    let started = tokio::time::Instant::now();
    let mut quiet_since = started;
    loop {
        let before = recording.written;
        drain_all(recording, readers)?;
        let now = tokio::time::Instant::now();
        if recording.written > before {
            quiet_since = now;
        }
        if recording.is_full() || now - quiet_since >= SETTLE_QUIET || now - started >= SETTLE_LIMIT
        {
            return Ok(());
        }
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
}

fn drain_all(recording: &mut Recording, readers: &Readers) -> Result<(), BagError> {
    recording.drain(0, &readers.state)?;
    recording.drain(1, &readers.push_choice)?;
    recording.drain(2, &readers.rotation)?;
    recording.drain(3, &readers.entropy_report)?;
    recording.drain(4, &readers.diagnostics)?;
    recording.drain(5, &readers.markers)?;
    recording.drain(6, &readers.tf)?;
    recording.drain(7, &readers.action_maps)?;
    recording.drain(8, &readers.entropy_image)
}

/// Drops the node (which tells the spinner to stop and withdraws the node from the ROS graph),
/// waits for the spinner, which holds a handle to the context, then drops the context, so
/// that RustDDS tells the peers the participant is gone (instead of letting its lease run
/// out).
async fn leave_domain(
    node: Node,
    context: Context,
    spin_task: tokio::task::JoinHandle<ros2_client::CreateResult<()>>,
) {
    drop(node);
    let abort = spin_task.abort_handle();
    match tokio::time::timeout(SPINNER_STOP_TIMEOUT, spin_task).await {
        Ok(Ok(Ok(()))) => {}
        Ok(Ok(Err(err))) => tracing::warn!("the node's spinner failed: {err}"),
        Ok(Err(err)) => tracing::warn!("the node's spinner task failed: {err}"),
        Err(_) => {
            tracing::warn!(
                "the node's spinner did not stop within {SPINNER_STOP_TIMEOUT:?}; abandoning it"
            );
            abort.abort();
        }
    }
    drop(context);
}

#[cfg(test)]
mod tests {
    use super::*;
    use ros2_client::qos::{Durability, Liveliness, Reliability};

    #[test]
    fn log_times_strictly_increase() {
        assert_eq!(next_log_time(None, 5), 5);
        assert_eq!(next_log_time(Some(5), 9), 9);
        assert_eq!(next_log_time(Some(9), 9), 10);
        assert_eq!(next_log_time(Some(9), 3), 10);
        assert_eq!(next_log_time(Some(u64::MAX), 3), u64::MAX);
    }

    #[test]
    fn domain_ids_are_checked() {
        assert_eq!(parse_domain_id("0"), Ok(0));
        assert_eq!(parse_domain_id(" 61 "), Ok(61));
        assert_eq!(parse_domain_id("232"), Ok(232));
        for bad in ["233", "-1", "x", "", "1.5", "70000"] {
            assert!(parse_domain_id(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn dds_type_names_are_the_messages_own() {
        fn check<T: RosMessage>() {
            assert_eq!(
                MessageTypeName::new(T::PACKAGE, T::NAME).dds_msg_type(),
                T::dds_type_name()
            );
        }
        check::<BoxState>();
        check::<PushChoice>();
        check::<RotationEvent>();
        check::<EntropyReport>();
        check::<MarkerArray>();
        check::<TFMessage>();
        check::<Image>();
    }

    #[test]
    fn readers_follow_the_topic_intents() {
        let topics = recorded_topics();
        let names: Vec<&str> = topics.iter().map(|t| t.topic).collect();
        assert_eq!(
            names,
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
        for topic in &topics {
            let qos = &topic.subscription_qos;
            assert!(matches!(qos.reliability, Reliability::Reliable { .. }));
            let History::KeepLast { depth } = qos.history else {
                panic!("{}: keep-all", topic.topic);
            };
            assert!(depth as u64 >= topic.offered_qos.depth, "{}", topic.topic);
            assert_eq!(topic.offered_qos.reliability, "reliable");
            let transient = matches!(
                topic.topic,
                ENTROPY_REPORT_TOPIC | MARKERS_TOPIC | ACTION_MAP_IMAGE_TOPIC | ENTROPY_IMAGE_TOPIC
            );
            assert_eq!(qos.durability == Durability::TransientLocal, transient);
            // Everything but the depth is what boxpush's publishers offer.
            assert_eq!(
                RosQos {
                    history: boxpush_node::topic::qos(topic.topic).history,
                    ..qos.clone()
                },
                boxpush_node::topic::qos(topic.topic),
                "{}",
                topic.topic
            );
            assert_eq!(topic.offered_qos.durability == "transient_local", transient);
            assert_eq!(qos.deadline, None);
            assert_eq!(qos.liveliness, Liveliness::Automatic);
            if topic.type_name == Image::ros_type_name() {
                assert_eq!(depth, IMAGE_READER_DEPTH, "{}", topic.topic);
            }
            assert_eq!(
                crate::ProjectType::of_topic(topic.topic).map(|t| t.type_name()),
                Some(topic.type_name.clone())
            );
        }
    }
}
