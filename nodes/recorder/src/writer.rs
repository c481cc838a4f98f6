//! [`BagWriter`]: writes a rosbag2 bag directory as Jazzy's `ros2 bag record` does with the
//! MCAP storage plugin.
//!
//! Layout and contents follow rosbag2 Jazzy (rosbag2_cpp SequentialWriter and
//! rosbag2_storage_mcap MCAPStorage): `<dir>/metadata.yaml` (version 9) and
//! `<dir>/<dir name>_0.mcap` with profile `ros2`, one schema per type named `pkg/msg/Type`
//! with encoding `ros2msg`, one channel per topic with message encoding `cdr` and the
//! metadata keys `offered_qos_profiles` and `topic_type_hash`, CDR payloads with their
//! encapsulation header, and at the end a `rosbag2` metadata record whose
//! `serialized_metadata` is the bag metadata as YAML. Unlike Jazzy's defaults (uncompressed,
//! no chunk CRCs) chunks are zstd-compressed and CRC-checked, which every reader accepts and
//! which lets recovery tell complete chunks from damaged ones.
//!
//! Crash safety: a provisional metadata.yaml is written when the bag is created, so a bag
//! directory whose writer died is recognisable ([`crate::BagReader`] says it is unfinished,
//! [`crate::recover()`] rewrites it), and the final one replaces it atomically in
//! [`BagWriter::finish`]. [`BagWriter::flush`] closes the current chunk and hands it to the
//! OS, bounding what a crash can lose.

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use boxpush_msgs::{to_cdr, RosMessage, CDR_BE_HEADER, CDR_LE_HEADER};
use serde_yaml_ng::Value;

use crate::error::{BagError, Result};
use crate::metadata::{
    qos_profiles_yaml, write_metadata_atomically, BagMetadataV9, FileInformation, Nanoseconds,
    QosProfile, SinceEpoch, TopicMetadataV9, TopicWithCount, METADATA_VERSION,
    RECORDING_MARKER_KEY, RECORDING_MARKER_VALUE, ROS_DISTRO,
};
use crate::type_hash::{rihs01_from_ros2msg_schema, type_hash};

/// Chunk compression.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ChunkCompression {
    /// zstd (the mcap crate's default; rosbag2's `zstd_fast` and `zstd_small` presets).
    #[default]
    Zstd,
    /// lz4.
    Lz4,
    /// None (rosbag2_storage_mcap's own default).
    None,
}

/// How [`BagWriter`] writes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct WriterOptions {
    /// Chunk compression.
    pub compression: ChunkCompression,
    /// Uncompressed bytes after which a chunk is closed. Smaller chunks lose less in a crash
    /// and compress worse. The default is the mcap crate's, 1 MiB.
    pub chunk_size_bytes: u64,
    /// `custom_data` for metadata.yaml (rosbag2's free-form string map), e.g. the run name.
    pub custom_data: BTreeMap<String, String>,
}

impl Default for WriterOptions {
    fn default() -> Self {
        Self {
            compression: ChunkCompression::Zstd,
            chunk_size_bytes: mcap::WriteOptions::DEFAULT_CHUNK_SIZE,
            custom_data: BTreeMap::new(),
        }
    }
}

/// One topic of a finished bag.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TopicSummary {
    /// Topic name.
    pub name: String,
    /// ROS 2 type name.
    pub type_name: String,
    /// Messages written.
    pub message_count: u64,
}

/// What [`BagWriter::finish`] wrote.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BagSummary {
    /// The bag directory.
    pub dir: PathBuf,
    /// The MCAP file in it.
    pub mcap_path: PathBuf,
    /// Messages written.
    pub message_count: u64,
    /// Topics in the order they were added.
    pub topics: Vec<TopicSummary>,
    /// Earliest log time written, nanoseconds since the epoch.
    pub start_ns: Option<u64>,
    /// Latest log time written.
    pub end_ns: Option<u64>,
}

impl BagSummary {
    /// Latest minus earliest log time (rosbag2's `duration`).
    pub fn duration_ns(&self) -> u64 {
        match (self.start_ns, self.end_ns) {
            (Some(start), Some(end)) => end.saturating_sub(start),
            _ => 0,
        }
    }
}

/// A topic to add: its type, schema and what to store about its publishers.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct TopicSpec {
    pub topic: String,
    pub type_name: String,
    pub schema_text: String,
    /// The channel's `offered_qos_profiles` text (YAML), and its value for metadata.yaml.
    pub qos_text: String,
    pub qos_value: Value,
    pub type_hash: String,
}

impl TopicSpec {
    pub(crate) fn new(
        topic: &str,
        type_name: &str,
        schema_text: &str,
        qos: &[QosProfile],
        type_hash: String,
    ) -> Self {
        Self {
            topic: topic.to_owned(),
            type_name: type_name.to_owned(),
            schema_text: schema_text.to_owned(),
            qos_text: qos_profiles_yaml(qos),
            qos_value: serde_yaml_ng::to_value(qos).unwrap_or(Value::Sequence(Vec::new())),
            type_hash,
        }
    }

    /// A topic whose QoS comes as the YAML text another bag's channel stored (recovery).
    pub(crate) fn with_qos_text(mut self, qos_text: &str) -> Self {
        let value: Value = serde_yaml_ng::from_str(qos_text).unwrap_or(Value::Null);
        // metadata.yaml v9 needs a sequence; a text that is not one (or v8 integer-policy
        // profiles, which Jazzy would also refuse to replay as v9) becomes `[]` there, while
        // the channel keeps the original text.
        self.qos_value = match value {
            Value::Sequence(items) => Value::Sequence(items),
            _ => Value::Sequence(Vec::new()),
        };
        self.qos_text = qos_text.to_owned();
        self
    }
}

struct TopicState {
    spec: TopicSpec,
    channel_id: u16,
    count: u64,
}

struct Open {
    writer: mcap::Writer<BufWriter<File>>,
    topics: Vec<TopicState>,
    by_name: HashMap<String, usize>,
    /// Type name → (schema id, schema text).
    schemas: HashMap<String, (u16, String)>,
    start_ns: Option<u64>,
    end_ns: Option<u64>,
    count: u64,
}

/// Writes one bag directory. Create it with [`BagWriter::create`], add messages with
/// [`BagWriter::write`], end it with [`BagWriter::finish`]. Dropping an unfinished writer
/// finishes the bag as a last resort and can only log errors, so call `finish`.
pub struct BagWriter {
    dir: PathBuf,
    mcap_path: PathBuf,
    file_name: String,
    options: WriterOptions,
    open: Option<Open>,
}

impl std::fmt::Debug for BagWriter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("BagWriter")
            .field("dir", &self.dir)
            .field("mcap_path", &self.mcap_path)
            .field("finished", &self.open.is_none())
            .finish()
    }
}

impl BagWriter {
    /// Creates the bag directory `dir` (which must not exist yet; its parent is created if
    /// needed) with a provisional metadata.yaml and an MCAP file named, as rosbag2 names it,
    /// `<dir name>_0.mcap`.
    pub fn create(dir: impl AsRef<Path>, options: WriterOptions) -> Result<Self> {
        let dir = dir.as_ref().to_path_buf();
        let Some(name) = dir.file_name().and_then(|n| n.to_str()).map(str::to_owned) else {
            return Err(BagError::invalid_input(
                &dir,
                "a bag directory needs a UTF-8 final path component to name its MCAP file",
            ));
        };
        if options.custom_data.contains_key(RECORDING_MARKER_KEY) {
            return Err(BagError::invalid_input(
                &dir,
                format!("custom_data key {RECORDING_MARKER_KEY} is reserved for the recorder"),
            ));
        }
        if let Some(parent) = dir.parent().filter(|p| !p.as_os_str().is_empty()) {
            std::fs::create_dir_all(parent)
                .map_err(|err| BagError::io(parent, "creating the parent directory", err))?;
        }
        // create_dir (not _all) fails on an existing directory: never overwrite a bag.
        std::fs::create_dir(&dir).map_err(|err| {
            if err.kind() == std::io::ErrorKind::AlreadyExists {
                BagError::invalid_input(&dir, "already exists; a bag is never overwritten")
            } else {
                BagError::io(&dir, "creating the bag directory", err)
            }
        })?;
        let file_name = format!("{name}_0.mcap");
        let mcap_path = dir.join(&file_name);
        let file = File::create_new(&mcap_path)
            .map_err(|err| BagError::io(&mcap_path, "creating", err))?;
        let compression = match options.compression {
            ChunkCompression::Zstd => Some(mcap::Compression::Zstd),
            ChunkCompression::Lz4 => Some(mcap::Compression::Lz4),
            ChunkCompression::None => None,
        };
        let writer = mcap::WriteOptions::new()
            .profile("ros2")
            .library(format!(
                "boxpush_recorder {} (mcap-rs)",
                env!("CARGO_PKG_VERSION")
            ))
            .compression(compression)
            .chunk_size(Some(options.chunk_size_bytes.max(1)))
            // One thread: the recorder shares its machine with the nodes it records.
            .compression_threads(0)
            .create(BufWriter::new(file))
            .map_err(|source| BagError::McapWrite {
                path: mcap_path.clone(),
                source,
            })?;
        let bag = Self {
            dir,
            mcap_path,
            file_name,
            options,
            open: Some(Open {
                writer,
                topics: Vec::new(),
                by_name: HashMap::new(),
                schemas: HashMap::new(),
                start_ns: None,
                end_ns: None,
                count: 0,
            }),
        };
        let provisional = bag.metadata(true).to_file_text().map_err(|err| {
            BagError::invalid_input(
                &bag.dir,
                format!("cannot express the metadata as YAML: {err}"),
            )
        })?;
        write_metadata_atomically(&bag.dir, &provisional)?;
        Ok(bag)
    }

    /// The bag directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The MCAP file being written.
    pub fn mcap_path(&self) -> &Path {
        &self.mcap_path
    }

    /// Messages written so far.
    pub fn message_count(&self) -> u64 {
        self.open.as_ref().map_or(0, |open| open.count)
    }

    /// Declares `topic` with message type `T` and the QoS profiles its publishers offer (what
    /// metadata.yaml and the channel record store; `&[]` when unknown). Optional: writing to
    /// a topic not declared declares it with no profiles. Declaring a topic again with the
    /// same type is a no-op; with another type, an error.
    pub fn add_topic<T: RosMessage>(&mut self, topic: &str, qos: &[QosProfile]) -> Result<()> {
        self.add_spec(TopicSpec::new(
            topic,
            &T::ros_type_name(),
            &T::schema_text(),
            qos,
            type_hash::<T>(),
        ))
        .map(|_| ())
    }

    /// Like [`BagWriter::add_topic`] for a type this crate does not know: its name
    /// (`pkg/msg/Type`) and complete `ros2msg` schema text. Its type hash is computed from the
    /// schema when the schema parses, else left empty (as Jazzy leaves it when unknown).
    pub fn add_raw_topic(
        &mut self,
        topic: &str,
        type_name: &str,
        schema_text: &str,
        qos: &[QosProfile],
    ) -> Result<()> {
        let hash = rihs01_from_ros2msg_schema(type_name, schema_text).unwrap_or_default();
        self.add_spec(TopicSpec::new(topic, type_name, schema_text, qos, hash))
            .map(|_| ())
    }

    /// Writes one message of a project type at `log_time_ns` (nanoseconds since the epoch;
    /// also used as its publish time).
    pub fn write<T: RosMessage>(&mut self, topic: &str, log_time_ns: u64, msg: &T) -> Result<()> {
        let cdr = to_cdr(msg).map_err(|err| {
            BagError::invalid_input(
                &self.mcap_path,
                format!("encoding a message for {topic}: {err}"),
            )
        })?;
        let index = match self.open.as_ref().and_then(|open| open.by_name.get(topic)) {
            Some(&index) => index,
            None => self.add_spec(TopicSpec::new(
                topic,
                &T::ros_type_name(),
                &T::schema_text(),
                &[],
                type_hash::<T>(),
            ))?,
        };
        self.check_type(index, &T::ros_type_name(), &T::schema_text())?;
        self.write_at(index, &cdr, log_time_ns, log_time_ns)
    }

    /// Writes an already-encoded message: `cdr` must start with a CDR encapsulation header.
    /// The topic is declared on first use with `type_name` and `schema_text`.
    pub fn write_raw(
        &mut self,
        topic: &str,
        type_name: &str,
        schema_text: &str,
        cdr: &[u8],
        log_time_ns: u64,
    ) -> Result<()> {
        self.write_raw_timed(topic, type_name, schema_text, cdr, log_time_ns, log_time_ns)
    }

    /// [`BagWriter::write_raw`] with a publish time distinct from the log time (rosbag2
    /// stores the sender's timestamp there).
    pub fn write_raw_timed(
        &mut self,
        topic: &str,
        type_name: &str,
        schema_text: &str,
        cdr: &[u8],
        log_time_ns: u64,
        publish_time_ns: u64,
    ) -> Result<()> {
        let index = match self.open.as_ref().and_then(|open| open.by_name.get(topic)) {
            Some(&index) => index,
            None => {
                let hash = rihs01_from_ros2msg_schema(type_name, schema_text).unwrap_or_default();
                self.add_spec(TopicSpec::new(topic, type_name, schema_text, &[], hash))?
            }
        };
        self.check_type(index, type_name, schema_text)?;
        self.write_at(index, cdr, log_time_ns, publish_time_ns)
    }

    /// Closes the current chunk and hands everything written so far to the OS, so that a
    /// crash after this loses nothing before it. Costs a little compression; a recorder calls
    /// it every second or so, not per message.
    pub fn flush(&mut self) -> Result<()> {
        let path = self.mcap_path.clone();
        let open = self.open_mut()?;
        open.writer
            .flush()
            .map_err(|source| BagError::McapWrite { path, source })
    }

    /// Finishes the bag: the MCAP summary, footer and `rosbag2` metadata record, the file
    /// synced to disk, then metadata.yaml replaced atomically by the final one.
    pub fn finish(mut self) -> Result<BagSummary> {
        self.finish_inner()
    }

    fn finish_inner(&mut self) -> Result<BagSummary> {
        let metadata = self.metadata(false);
        let yaml_err = |err: serde_yaml_ng::Error| {
            BagError::invalid_input(
                &self.dir,
                format!("cannot express the metadata as YAML: {err}"),
            )
        };
        let file_text = metadata.to_file_text().map_err(yaml_err)?;
        let serialized = metadata.to_serialized_metadata().map_err(yaml_err)?;
        let path = self.mcap_path.clone();
        let Some(mut open) = self.open.take() else {
            return Err(BagError::invalid_input(
                &self.dir,
                "the bag was already finished",
            ));
        };
        let mcap_err = |source| BagError::McapWrite {
            path: path.clone(),
            source,
        };
        open.writer
            .write_metadata(&mcap::records::Metadata {
                name: "rosbag2".to_owned(),
                metadata: BTreeMap::from([("serialized_metadata".to_owned(), serialized)]),
            })
            .map_err(mcap_err)?;
        open.writer.finish().map_err(mcap_err)?;
        let file = open
            .writer
            .into_inner()
            .into_inner()
            .map_err(|err| BagError::io(&path, "flushing", err.into_error()))?;
        file.sync_all()
            .map_err(|err| BagError::io(&path, "syncing", err))?;
        write_metadata_atomically(&self.dir, &file_text)?;
        Ok(BagSummary {
            dir: self.dir.clone(),
            mcap_path: self.mcap_path.clone(),
            message_count: open.count,
            topics: open
                .topics
                .iter()
                .map(|t| TopicSummary {
                    name: t.spec.topic.clone(),
                    type_name: t.spec.type_name.clone(),
                    message_count: t.count,
                })
                .collect(),
            start_ns: open.start_ns,
            end_ns: open.end_ns,
        })
    }

    fn open_mut(&mut self) -> Result<&mut Open> {
        let dir = &self.dir;
        self.open
            .as_mut()
            .ok_or_else(|| BagError::invalid_input(dir, "the bag was already finished"))
    }

    /// Adds a topic (and its schema on first use of the type); returns its index.
    pub(crate) fn add_spec(&mut self, spec: TopicSpec) -> Result<usize> {
        let path = self.mcap_path.clone();
        if spec.topic.is_empty() {
            return Err(BagError::invalid_input(
                &path,
                "a topic name cannot be empty",
            ));
        }
        if spec.type_name.split('/').count() != 3 || spec.type_name.split('/').any(str::is_empty) {
            return Err(BagError::invalid_input(
                &path,
                format!(
                    "topic {}: type {:?} is not a ROS 2 type name (pkg/msg/Type)",
                    spec.topic, spec.type_name
                ),
            ));
        }
        let open = self.open_mut()?;
        if let Some(&index) = open.by_name.get(&spec.topic) {
            let existing = &open.topics[index].spec;
            if existing.type_name != spec.type_name {
                return Err(BagError::invalid_input(
                    &path,
                    format!(
                        "topic {} already carries {}, not {}",
                        spec.topic, existing.type_name, spec.type_name
                    ),
                ));
            }
            return Ok(index);
        }
        let mcap_err = |source| BagError::McapWrite {
            path: path.clone(),
            source,
        };
        let schema_id = match open.schemas.get(&spec.type_name) {
            Some((id, text)) => {
                if *text != spec.schema_text {
                    return Err(BagError::invalid_input(
                        &path,
                        format!(
                            "type {} was added with another schema text before",
                            spec.type_name
                        ),
                    ));
                }
                *id
            }
            None => {
                let id = open
                    .writer
                    .add_schema(&spec.type_name, "ros2msg", spec.schema_text.as_bytes())
                    .map_err(mcap_err)?;
                open.schemas
                    .insert(spec.type_name.clone(), (id, spec.schema_text.clone()));
                id
            }
        };
        let metadata = BTreeMap::from([
            ("offered_qos_profiles".to_owned(), spec.qos_text.clone()),
            ("topic_type_hash".to_owned(), spec.type_hash.clone()),
        ]);
        // The mcap crate numbers channels from 1; Python rosbags skips channel 0.
        let channel_id = open
            .writer
            .add_channel(schema_id, &spec.topic, "cdr", &metadata)
            .map_err(mcap_err)?;
        open.by_name.insert(spec.topic.clone(), open.topics.len());
        open.topics.push(TopicState {
            spec,
            channel_id,
            count: 0,
        });
        Ok(open.topics.len() - 1)
    }

    fn check_type(&mut self, index: usize, type_name: &str, schema_text: &str) -> Result<()> {
        let path = self.mcap_path.clone();
        let open = self.open_mut()?;
        let spec = &open.topics[index].spec;
        if spec.type_name != type_name {
            return Err(BagError::invalid_input(
                &path,
                format!(
                    "topic {} carries {}, not {type_name}",
                    spec.topic, spec.type_name
                ),
            ));
        }
        if spec.schema_text != schema_text {
            return Err(BagError::invalid_input(
                &path,
                format!(
                    "topic {}: the schema text differs from the one it was added with",
                    spec.topic
                ),
            ));
        }
        Ok(())
    }

    fn write_at(
        &mut self,
        index: usize,
        cdr: &[u8],
        log_time_ns: u64,
        publish_time_ns: u64,
    ) -> Result<()> {
        let path = self.mcap_path.clone();
        let plain_cdr =
            cdr.len() >= 4 && (cdr[..2] == CDR_LE_HEADER[..2] || cdr[..2] == CDR_BE_HEADER[..2]);
        let open = self.open_mut()?;
        if !plain_cdr {
            return Err(BagError::invalid_input(
                &path,
                format!(
                    "message for {}: the payload does not start with a plain CDR encapsulation \
                     header (00 01 or 00 00)",
                    open.topics[index].spec.topic
                ),
            ));
        }
        let topic = &mut open.topics[index];
        open.writer
            .write_to_known_channel(
                &mcap::records::MessageHeader {
                    channel_id: topic.channel_id,
                    // rosbag2_storage_mcap writes 0 here too.
                    sequence: 0,
                    log_time: log_time_ns,
                    publish_time: publish_time_ns,
                },
                cdr,
            )
            .map_err(|source| BagError::McapWrite { path, source })?;
        topic.count += 1;
        open.count += 1;
        open.start_ns = Some(open.start_ns.map_or(log_time_ns, |t| t.min(log_time_ns)));
        open.end_ns = Some(open.end_ns.map_or(log_time_ns, |t| t.max(log_time_ns)));
        Ok(())
    }

    /// The metadata as it stands; `provisional` marks it as the one written at creation.
    fn metadata(&self, provisional: bool) -> BagMetadataV9 {
        let (topics, count, start, end) = match &self.open {
            Some(open) => (
                open.topics.as_slice(),
                open.count,
                open.start_ns,
                open.end_ns,
            ),
            None => (&[][..], 0, None, None),
        };
        let start_ns = start.unwrap_or(0);
        let duration = Nanoseconds {
            nanoseconds: end.unwrap_or(start_ns).saturating_sub(start_ns),
        };
        let starting_time = SinceEpoch {
            nanoseconds_since_epoch: start_ns,
        };
        let mut custom_data = self.options.custom_data.clone();
        if provisional {
            custom_data.insert(
                RECORDING_MARKER_KEY.to_owned(),
                RECORDING_MARKER_VALUE.to_owned(),
            );
        }
        BagMetadataV9 {
            version: METADATA_VERSION,
            storage_identifier: "mcap".to_owned(),
            duration,
            starting_time,
            message_count: count,
            topics_with_message_count: topics
                .iter()
                .map(|t| TopicWithCount {
                    topic_metadata: TopicMetadataV9 {
                        name: t.spec.topic.clone(),
                        type_name: t.spec.type_name.clone(),
                        serialization_format: "cdr".to_owned(),
                        offered_qos_profiles: t.spec.qos_value.clone(),
                        type_description_hash: t.spec.type_hash.clone(),
                    },
                    message_count: t.count,
                })
                .collect(),
            compression_format: String::new(),
            compression_mode: String::new(),
            relative_file_paths: vec![self.file_name.clone()],
            files: vec![FileInformation {
                path: self.file_name.clone(),
                starting_time,
                duration,
                message_count: count,
            }],
            custom_data,
            ros_distro: ROS_DISTRO.to_owned(),
        }
    }
}

impl Drop for BagWriter {
    fn drop(&mut self) {
        if self.open.is_some() {
            tracing::warn!(
                bag = %self.dir.display(),
                "bag writer dropped without finish(); finishing the bag now"
            );
            if let Err(err) = self.finish_inner() {
                tracing::error!(bag = %self.dir.display(), "finishing the dropped bag failed: {err}");
            }
        }
    }
}
