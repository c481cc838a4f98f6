//! [`BagReader`]: opens a bag directory (MCAP or sqlite3 storage), a bare `.mcap` file or a
//! bare `.db3` file, checks it is a boxpush bag, and iterates its messages in log-time order.
//!
//! Opening reads only what describes the bag (metadata.yaml, each MCAP file's record
//! structure and summary, each database's topic table), so it is quick however large the
//! bag; payloads are read chunk by chunk as the iteration reaches them, with at most the
//! chunks whose time ranges overlap in memory.

use std::cmp::Reverse;
use std::collections::{BTreeMap, BinaryHeap, HashMap, VecDeque};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use crate::error::{BagError, Result};
use crate::mcap_format::{
    self, decompress_chunk, op, parse_channel, parse_message, parse_schema, Block, ChannelRec,
    InnerRecords, Scan, ScanMode, SchemaRec, Source,
};
use crate::metadata::{BagMetadata, METADATA_FILE};
use crate::project::{BoxpushMessage, ProjectType};
use crate::sqlite::{self, SqliteFile, SqliteStream};

/// How strictly [`BagReader`] treats topics that are not boxpush's.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ReadOptions {
    /// `false` (the default): opening fails on a topic whose type is not a boxpush_msgs type,
    /// on a project topic with another type, on a type hash that differs from this build's,
    /// and on a bag without any project topic. `true`: such topics are listed in
    /// [`BagInfo::skipped_topics`] and left out of [`BagReader::decoded`], and messages that
    /// do not decode are counted and skipped instead of ending the iteration.
    pub partial: bool,
}

impl ReadOptions {
    /// Options that give partial results instead of failing on foreign topics.
    pub fn partial() -> Self {
        Self { partial: true }
    }
}

/// The storage a bag's files use.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StorageKind {
    /// MCAP files (Jazzy's default).
    Mcap,
    /// SQLite databases (`.db3`, rosbag2's older default).
    Sqlite3,
}

impl StorageKind {
    /// rosbag2's storage identifier: `mcap` or `sqlite3`.
    pub fn identifier(self) -> &'static str {
        match self {
            StorageKind::Mcap => "mcap",
            StorageKind::Sqlite3 => "sqlite3",
        }
    }
}

/// One topic of a bag.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TopicInfo {
    /// Topic name.
    pub name: String,
    /// ROS 2 type name.
    pub type_name: String,
    /// Serialization format (`cdr`).
    pub serialization_format: String,
    /// RIHS01 type hash as recorded; empty when the writer did not know it.
    pub type_description_hash: String,
    /// Messages on the topic.
    pub message_count: u64,
    /// The project type its messages decode as; `None` for a skipped (foreign) topic.
    pub project_type: Option<ProjectType>,
}

/// A topic [`ReadOptions::partial`] left out, and why.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SkippedTopic {
    /// Topic name.
    pub topic: String,
    /// Its type.
    pub type_name: String,
    /// Why it was skipped (the error strict reading would have given).
    pub reason: String,
}

/// What a bag holds.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BagInfo {
    /// The path opened.
    pub path: PathBuf,
    /// Storage of its files.
    pub storage: StorageKind,
    /// Its storage files.
    pub files: Vec<PathBuf>,
    /// Every topic, in the order the files list them.
    pub topics: Vec<TopicInfo>,
    /// Total messages.
    pub message_count: u64,
    /// Earliest log time, nanoseconds since the epoch; `None` for an empty bag.
    pub start_ns: Option<u64>,
    /// Latest log time; `None` for an empty bag.
    pub end_ns: Option<u64>,
    /// `ros_distro` from metadata.yaml, when there is one.
    pub ros_distro: Option<String>,
    /// Topics left out in partial mode.
    pub skipped_topics: Vec<SkippedTopic>,
}

impl BagInfo {
    /// Latest minus earliest log time (rosbag2's `duration`), 0 for an empty bag.
    pub fn duration_ns(&self) -> u64 {
        match (self.start_ns, self.end_ns) {
            (Some(start), Some(end)) => end.saturating_sub(start),
            _ => 0,
        }
    }
}

/// One message as stored: its topic, type, times and CDR payload.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BagMessage {
    /// Topic name.
    pub topic: Arc<str>,
    /// ROS 2 type name.
    pub type_name: Arc<str>,
    /// When the recorder received it, nanoseconds since the epoch (MCAP log time; the sqlite3
    /// `timestamp`).
    pub log_time_ns: u64,
    /// When it was published, if the storage says (MCAP publish time; equal to the log time
    /// for sqlite3).
    pub publish_time_ns: u64,
    /// The CDR payload, encapsulation header included.
    pub data: Vec<u8>,
    /// The storage file it came from.
    pub file: Arc<Path>,
    /// The project type of its topic, `None` for a foreign topic.
    pub project_type: Option<ProjectType>,
}

impl BagMessage {
    /// Decodes the payload as the topic's project type.
    pub fn decode(&self) -> Result<BoxpushMessage> {
        let Some(project_type) = self.project_type else {
            return Err(BagError::UnknownType {
                path: self.file.to_path_buf(),
                topic: self.topic.to_string(),
                type_name: self.type_name.to_string(),
            });
        };
        project_type
            .decode(&self.data)
            .map_err(|source| BagError::Decode {
                path: self.file.to_path_buf(),
                topic: self.topic.to_string(),
                log_time_ns: self.log_time_ns,
                source,
            })
    }
}

/// Where a channel's (or database topic's) messages go in [`BagInfo::topics`].
type TopicIndex = usize;

/// One MCAP file, described.
#[derive(Debug)]
pub(crate) struct McapFile {
    pub path: Arc<Path>,
    pub blocks: Vec<Block>,
    /// Channel id → (topic index).
    pub channel_topics: BTreeMap<u16, TopicIndex>,
}

/// One storage file of the bag.
#[derive(Debug)]
enum StorageFile {
    Mcap(McapFile),
    Sqlite(SqliteFile),
}

/// A channel found in an MCAP file, with its schema's type name.
struct FoundChannel {
    id: u16,
    topic: String,
    type_name: String,
    encoding: String,
    type_hash: String,
    count: u64,
    start: Option<u64>,
    end: Option<u64>,
}

impl FoundChannel {
    /// A channel record with its message count and log-time span (the span
    /// only counts when there are messages).
    fn new(
        path: &Path,
        schemas: &BTreeMap<u16, SchemaRec>,
        channel: &ChannelRec,
        count: u64,
        (start, end): (u64, u64),
    ) -> Result<Self> {
        Ok(FoundChannel {
            id: channel.id,
            topic: channel.topic.clone(),
            type_name: schema_name(path, schemas, channel)?,
            encoding: channel.message_encoding.clone(),
            type_hash: channel
                .metadata
                .get("topic_type_hash")
                .cloned()
                .unwrap_or_default(),
            count,
            start: (count > 0).then_some(start),
            end: (count > 0).then_some(end),
        })
    }
}

/// A topic as gathered across files, before the project checks.
#[derive(Debug)]
pub(crate) struct FoundTopic {
    pub name: String,
    pub type_name: String,
    pub serialization_format: String,
    pub type_hash: String,
    pub count: u64,
}

/// Reads a boxpush bag. See the module documentation.
#[derive(Debug)]
pub struct BagReader {
    info: BagInfo,
    files: Vec<StorageFile>,
    options: ReadOptions,
}

impl BagReader {
    /// Opens a bag directory, a bare `.mcap` file or a bare `.db3` file, strictly
    /// ([`ReadOptions::default`]).
    pub fn open(path: impl AsRef<Path>) -> Result<Self> {
        Self::open_with(path, ReadOptions::default())
    }

    /// Opens a bag with the given options.
    pub fn open_with(path: impl AsRef<Path>, options: ReadOptions) -> Result<Self> {
        let path = path.as_ref();
        let Located {
            storage,
            paths,
            metadata,
        } = locate_storage_files(path)?;
        let (mut topics, times, files) = open_storage_files(storage, &paths)?;
        if let Some(metadata) = &metadata {
            fill_type_hashes_from_metadata(&mut topics, metadata);
        }
        let mut info = BagInfo {
            path: path.to_path_buf(),
            storage,
            files: paths,
            topics: Vec::new(),
            // Saturating: counts come from the files, and a damaged one may claim anything.
            message_count: topics
                .iter()
                .fold(0u64, |sum, t| sum.saturating_add(t.count)),
            start_ns: times.0,
            end_ns: times.1,
            ros_distro: metadata.map(|m| m.ros_distro),
            skipped_topics: Vec::new(),
        };
        add_checked_topics(&mut info, topics, options)?;
        require_a_project_topic(&info, options)?;
        Ok(Self {
            info,
            files,
            options,
        })
    }

    /// What the bag holds.
    pub fn info(&self) -> &BagInfo {
        &self.info
    }

    /// Every message of every topic (skipped ones included), in log-time order (ties in file
    /// order). Yields at most one error, then ends.
    pub fn messages(&self) -> Messages<'_> {
        Messages {
            reader: self,
            streams: None,
            names: self
                .info
                .topics
                .iter()
                .map(|t| (Arc::from(t.name.as_str()), Arc::from(t.type_name.as_str())))
                .collect(),
            done: false,
        }
    }

    /// The messages of the project's topics, decoded, in log-time order. Strictly, a message
    /// that does not decode ends the iteration with its error; in partial mode it is counted
    /// in [`Decoded::skipped_undecodable`] and skipped.
    pub fn decoded(&self) -> Decoded<'_> {
        Decoded {
            messages: self.messages(),
            partial: self.options.partial,
            skipped_undecodable: 0,
            first_decode_error: None,
        }
    }

    /// Every decoded message, collected; the first error ends it.
    pub fn read_all(&self) -> Result<Vec<(BagMessage, BoxpushMessage)>> {
        self.decoded().collect()
    }
}

/// A bag's storage files, and its metadata.yaml when it is a bag directory.
struct Located {
    storage: StorageKind,
    paths: Vec<PathBuf>,
    metadata: Option<BagMetadata>,
}

/// Which files make up the bag at `path`: those metadata.yaml lists, or the one file given.
fn locate_storage_files(path: &Path) -> Result<Located> {
    let file_type = std::fs::metadata(path).map_err(|err| BagError::io(path, "opening", err))?;
    if file_type.is_dir() {
        return locate_in_bag_directory(path);
    }
    let start = read_start(path)?;
    let storage = if start.starts_with(b"SQLite format 3\0") {
        StorageKind::Sqlite3
    } else {
        StorageKind::Mcap
    };
    Ok(Located {
        storage,
        paths: vec![path.to_path_buf()],
        metadata: None,
    })
}

/// Reads a bag directory's metadata.yaml and checks this reader can read what it describes.
fn locate_in_bag_directory(path: &Path) -> Result<Located> {
    let metadata_path = path.join(METADATA_FILE);
    if !metadata_path.exists() {
        return Err(BagError::NotABag {
            path: path.to_path_buf(),
            reason: format!(
                "the directory has no {METADATA_FILE} (to read a single storage file, give its \
                 path)"
            ),
        });
    }
    let metadata = BagMetadata::read(path)?;
    if metadata.is_provisional() {
        return Err(BagError::Unfinished {
            path: path.to_path_buf(),
        });
    }
    let storage = storage_of(&metadata)?;
    require_uncompressed(&metadata)?;
    let paths = listed_storage_files(path, &metadata)?;
    Ok(Located {
        storage,
        paths,
        metadata: Some(metadata),
    })
}

fn storage_of(metadata: &BagMetadata) -> Result<StorageKind> {
    match metadata.storage_identifier.as_str() {
        "mcap" => Ok(StorageKind::Mcap),
        "sqlite3" => Ok(StorageKind::Sqlite3),
        other => Err(BagError::unsupported(
            &metadata.path,
            format!("storage plugin {other:?} (this reader knows mcap and sqlite3)"),
        )),
    }
}

/// Whole-file compression is not read here (per-chunk MCAP compression is).
fn require_uncompressed(metadata: &BagMetadata) -> Result<()> {
    let mode = metadata.compression_mode.to_ascii_lowercase();
    if mode.is_empty() || mode == "none" {
        return Ok(());
    }
    Err(BagError::unsupported(
        &metadata.path,
        format!(
            "compression_mode {:?} with format {:?} (decompress the bag with `ros2 bag convert` \
             first)",
            metadata.compression_mode, metadata.compression_format
        ),
    ))
}

/// The storage files metadata.yaml lists, as paths in the bag directory `dir`.
fn listed_storage_files(dir: &Path, metadata: &BagMetadata) -> Result<Vec<PathBuf>> {
    if metadata.relative_file_paths.is_empty() {
        return Err(BagError::metadata(
            &metadata.path,
            "relative_file_paths lists no storage file",
        ));
    }
    let mut paths = Vec::new();
    for relative in &metadata.relative_file_paths {
        // Older rosbag2 versions wrote `<bag>/<file>`; the file always lies in the bag
        // directory, so only its name counts (as rosbag2 and rosbags do).
        let Some(name) = Path::new(relative).file_name() else {
            return Err(BagError::metadata(
                &metadata.path,
                format!("relative_file_paths has {relative:?}, which names no file"),
            ));
        };
        paths.push(dir.join(name));
    }
    Ok(paths)
}

/// Earliest and latest log time seen so far.
type TimeRange = (Option<u64>, Option<u64>);

/// Opens every storage file, gathering their topics (merged across files) and time range.
fn open_storage_files(
    storage: StorageKind,
    paths: &[PathBuf],
) -> Result<(Vec<FoundTopic>, TimeRange, Vec<StorageFile>)> {
    let mut topics: Vec<FoundTopic> = Vec::new();
    let mut times: TimeRange = (None, None);
    let mut files = Vec::new();
    for file in paths {
        files.push(match storage {
            StorageKind::Mcap => open_mcap_topics(file, &mut topics, &mut times)?,
            StorageKind::Sqlite3 => open_sqlite_topics(file, &mut topics, &mut times)?,
        });
    }
    Ok((topics, times, files))
}

fn open_mcap_topics(
    file: &Path,
    topics: &mut Vec<FoundTopic>,
    times: &mut TimeRange,
) -> Result<StorageFile> {
    let (mcap, channels) = open_mcap(file)?;
    let mut channel_topics = BTreeMap::new();
    for channel in channels {
        let index = merge_topic(
            topics,
            FoundTopic {
                name: channel.topic,
                type_name: channel.type_name,
                serialization_format: channel.encoding,
                type_hash: channel.type_hash,
                count: channel.count,
            },
        );
        channel_topics.insert(channel.id, index);
        *times = widen(*times, channel.start, channel.end);
    }
    Ok(StorageFile::Mcap(McapFile {
        channel_topics,
        ..mcap
    }))
}

fn open_sqlite_topics(
    file: &Path,
    topics: &mut Vec<FoundTopic>,
    times: &mut TimeRange,
) -> Result<StorageFile> {
    let mut db = SqliteFile::open(file)?;
    let mut topic_of_id = BTreeMap::new();
    for table_topic in db.take_topics() {
        let id = table_topic.id;
        let (start, end) = (table_topic.start, table_topic.end);
        let index = merge_topic(topics, table_topic.found);
        topic_of_id.insert(id, index);
        *times = widen(*times, start, end);
    }
    db.set_topic_indexes(topic_of_id);
    Ok(StorageFile::Sqlite(db))
}

/// A storage file may not carry type hashes (Python rosbags' MCAP channels have none);
/// metadata.yaml lists them per topic.
fn fill_type_hashes_from_metadata(topics: &mut [FoundTopic], metadata: &BagMetadata) {
    for topic in topics.iter_mut().filter(|t| t.type_hash.is_empty()) {
        if let Some(listed) = metadata
            .topics
            .iter()
            .find(|m| m.name == topic.name && m.type_name == topic.type_name)
        {
            topic.type_hash = listed.type_description_hash.clone();
        }
    }
}

/// Adds each topic to `info` with the project type it decodes as; a topic the project cannot
/// decode fails the open, or in partial mode is listed as skipped.
fn add_checked_topics(
    info: &mut BagInfo,
    topics: Vec<FoundTopic>,
    options: ReadOptions,
) -> Result<()> {
    for topic in topics {
        let project_type = match check_topic(&info.path, &topic) {
            Ok(t) => Some(t),
            Err(err) if options.partial => {
                info.skipped_topics.push(SkippedTopic {
                    topic: topic.name.clone(),
                    type_name: topic.type_name.clone(),
                    reason: err.to_string(),
                });
                None
            }
            Err(err) => return Err(err),
        };
        info.topics.push(TopicInfo {
            name: topic.name,
            type_name: topic.type_name,
            serialization_format: topic.serialization_format,
            type_description_hash: topic.type_hash,
            message_count: topic.count,
            project_type,
        });
    }
    Ok(())
}

/// Outside partial mode a bag must hold at least one of the project's topics.
fn require_a_project_topic(info: &BagInfo, options: ReadOptions) -> Result<()> {
    let has_project_topic = info
        .topics
        .iter()
        .any(|t| t.project_type.is_some() && ProjectType::of_topic(&t.name).is_some());
    if has_project_topic || options.partial {
        return Ok(());
    }
    Err(BagError::NoProjectTopics {
        path: info.path.clone(),
        found: info.topics.iter().map(|t| t.name.clone()).collect(),
        expected: ProjectType::project_topics().join(", "),
    })
}

/// Reads up to 16 bytes of a file, for telling formats apart.
fn read_start(path: &Path) -> Result<Vec<u8>> {
    use std::io::Read;
    let mut file = std::fs::File::open(path).map_err(|err| BagError::io(path, "opening", err))?;
    let mut start = Vec::with_capacity(16);
    file.by_ref()
        .take(16)
        .read_to_end(&mut start)
        .map_err(|err| BagError::io(path, "reading", err))?;
    Ok(start)
}

fn widen(
    (start, end): (Option<u64>, Option<u64>),
    new_start: Option<u64>,
    new_end: Option<u64>,
) -> (Option<u64>, Option<u64>) {
    let min = |a: Option<u64>, b: Option<u64>| match (a, b) {
        (Some(a), Some(b)) => Some(a.min(b)),
        (a, b) => a.or(b),
    };
    let max = |a: Option<u64>, b: Option<u64>| match (a, b) {
        (Some(a), Some(b)) => Some(a.max(b)),
        (a, b) => a.or(b),
    };
    (min(start, new_start), max(end, new_end))
}

/// Adds `found` to `topics`, merging it into an entry with the same name and type (a topic
/// that spans several files, or several MCAP channels). Returns its index.
fn merge_topic(topics: &mut Vec<FoundTopic>, found: FoundTopic) -> TopicIndex {
    if let Some(index) = topics.iter().position(|t| {
        t.name == found.name
            && t.type_name == found.type_name
            && t.serialization_format == found.serialization_format
    }) {
        let topic = &mut topics[index];
        topic.count = topic.count.saturating_add(found.count);
        if topic.type_hash.is_empty() {
            topic.type_hash = found.type_hash;
        }
        index
    } else {
        topics.push(found);
        topics.len() - 1
    }
}

/// Whether a topic is one the project can decode, and as what.
fn check_topic(path: &Path, topic: &FoundTopic) -> Result<ProjectType> {
    if let Some(expected) = ProjectType::of_topic(&topic.name) {
        if expected.type_name() != topic.type_name {
            return Err(BagError::TopicTypeMismatch {
                path: path.to_path_buf(),
                topic: topic.name.clone(),
                expected: expected.type_name(),
                found: topic.type_name.clone(),
            });
        }
    }
    let Some(project_type) = ProjectType::from_type_name(&topic.type_name) else {
        return Err(BagError::UnknownType {
            path: path.to_path_buf(),
            topic: topic.name.clone(),
            type_name: topic.type_name.clone(),
        });
    };
    if topic.serialization_format != "cdr" {
        return Err(BagError::unsupported(
            path,
            format!(
                "topic {} is serialized as {:?}; boxpush decodes only cdr",
                topic.name, topic.serialization_format
            ),
        ));
    }
    let expected_hash = project_type.type_hash();
    if !topic.type_hash.is_empty() && topic.type_hash != expected_hash {
        return Err(BagError::TypeHashMismatch {
            path: path.to_path_buf(),
            topic: topic.name.clone(),
            type_name: topic.type_name.clone(),
            expected: expected_hash,
            found: topic.type_hash.clone(),
        });
    }
    Ok(project_type)
}

/// A schema's type name, or "" for a channel without schema.
fn schema_name(
    path: &Path,
    schemas: &BTreeMap<u16, SchemaRec>,
    channel: &ChannelRec,
) -> Result<String> {
    if channel.schema_id == 0 {
        return Ok(String::new());
    }
    schemas
        .get(&channel.schema_id)
        .map(|schema| schema.name.clone())
        .ok_or_else(|| {
            BagError::corrupt(
                path,
                0,
                format!(
                    "channel {} ({}) names schema {}, which the file does not define",
                    channel.id, channel.topic, channel.schema_id
                ),
            )
        })
}

/// Scans an MCAP file strictly and describes its channels. Uses the summary (statistics,
/// schemas, channels) when the file has one; otherwise reads every chunk once.
fn open_mcap(path: &Path) -> Result<(McapFile, Vec<FoundChannel>)> {
    let scan = mcap_format::scan(path, ScanMode::Strict)?;
    let path_arc: Arc<Path> = Arc::from(path);
    let summary_complete = scan.statistics.as_ref().is_some_and(|stats| {
        stats.message_count == 0
            || scan
                .channels
                .keys()
                .all(|id| stats.channel_message_counts.contains_key(id))
                && !scan.channels.is_empty()
    });
    let mut channels = Vec::new();
    if summary_complete {
        let Some(stats) = scan.statistics.as_ref() else {
            return Err(BagError::corrupt(path, 0, "statistics vanished"));
        };
        let counted = stats
            .channel_message_counts
            .values()
            .fold(0u64, |sum, n| sum.saturating_add(*n));
        if counted != stats.message_count {
            return Err(BagError::corrupt(
                path,
                0,
                format!(
                    "statistics count {} messages in all but {counted} per channel",
                    stats.message_count
                ),
            ));
        }
        for channel in scan.channels.values() {
            let count = stats
                .channel_message_counts
                .get(&channel.id)
                .copied()
                .unwrap_or(0);
            channels.push(FoundChannel::new(
                path,
                &scan.schemas,
                channel,
                count,
                (stats.message_start_time, stats.message_end_time),
            )?);
        }
        for id in stats.channel_message_counts.keys() {
            if !scan.channels.contains_key(id) {
                return Err(BagError::corrupt(
                    path,
                    0,
                    format!("statistics count messages on channel {id}, which no record defines"),
                ));
            }
        }
    } else {
        channels = full_pass(path, &scan)?;
    }
    Ok((
        McapFile {
            path: path_arc,
            blocks: scan.blocks,
            channel_topics: BTreeMap::new(),
        },
        channels,
    ))
}

/// Reads every block of a file without a (complete) summary, gathering channels, counts and
/// times.
fn full_pass(path: &Path, scan: &Scan) -> Result<Vec<FoundChannel>> {
    let mut schemas = scan.schemas.clone();
    let mut channels = scan.channels.clone();
    let mut stats: BTreeMap<u16, (u64, u64, u64)> = BTreeMap::new();
    let mut src = Source::open(path)?;
    for block in &scan.blocks {
        let bytes = read_block_bytes(&mut src, path, block)?;
        for record in InnerRecords::new(&bytes) {
            let record = record.map_err(|at| {
                BagError::corrupt(
                    path,
                    block.offset,
                    format!("chunk record at {at} runs past the chunk"),
                )
            })?;
            match record.opcode {
                op::SCHEMA => {
                    let schema = parse_schema(record.body).map_err(|_| {
                        BagError::corrupt(path, block.offset, "bad schema record in chunk")
                    })?;
                    schemas.insert(schema.id, schema);
                }
                op::CHANNEL => {
                    let channel = parse_channel(record.body).map_err(|_| {
                        BagError::corrupt(path, block.offset, "bad channel record in chunk")
                    })?;
                    channels.insert(channel.id, channel);
                }
                op::MESSAGE => {
                    let message = parse_message(record.body).map_err(|_| {
                        BagError::corrupt(path, block.offset, "bad message record in chunk")
                    })?;
                    let entry = stats.entry(message.channel_id).or_insert((0, u64::MAX, 0));
                    entry.0 += 1;
                    entry.1 = entry.1.min(message.log_time);
                    entry.2 = entry.2.max(message.log_time);
                }
                _ => {}
            }
        }
    }
    let mut found = Vec::new();
    for channel in channels.values() {
        let (count, start, end) = stats.get(&channel.id).copied().unwrap_or((0, 0, 0));
        found.push(FoundChannel::new(
            path,
            &schemas,
            channel,
            count,
            (start, end),
        )?);
    }
    if let Some(id) = stats.keys().find(|id| !channels.contains_key(id)) {
        return Err(BagError::corrupt(
            path,
            0,
            format!("messages on channel {id}, which no channel record defines"),
        ));
    }
    Ok(found)
}

/// The records of a block: a chunk decompressed and checked, or loose records as they are.
pub(crate) fn read_block_bytes(src: &mut Source, path: &Path, block: &Block) -> Result<Vec<u8>> {
    let compressed = src.read_at(block.data_offset, block.data_len)?;
    match &block.chunk {
        Some(header) => decompress_chunk(path, block.offset, header, &compressed),
        None => Ok(compressed),
    }
}

/// [`read_block_bytes`] into a buffer kept between blocks. A zstd chunk (what `boxpush
/// record` and rosbag2 write) is decompressed in one call into room for exactly the size its
/// header claims, with the CRC checked, instead of through the stream decoder into a growing
/// buffer; anything else, and any chunk that does not check out this way, goes through
/// [`decompress_chunk`], so errors read the same.
fn read_block_into(
    src: &mut Source,
    path: &Path,
    block: &Block,
    zstd: &mut Option<zstd::bulk::Decompressor<'static>>,
    out: &mut Vec<u8>,
) -> Result<()> {
    let compressed = src.read_at(block.data_offset, block.data_len)?;
    let Some(header) = &block.chunk else {
        *out = compressed;
        return Ok(());
    };
    if header.compression == "zstd" && header.uncompressed_size <= mcap_format::MAX_CHUNK_BYTES {
        if zstd.is_none() {
            *zstd = zstd::bulk::Decompressor::new().ok();
        }
        if let (Some(decompressor), Ok(size)) = (zstd, usize::try_from(header.uncompressed_size)) {
            out.clear();
            out.reserve(size);
            let whole =
                matches!(decompressor.decompress_to_buffer(&compressed, out), Ok(n) if n == size);
            if whole
                && (header.uncompressed_crc == 0 || crc32fast::hash(out) == header.uncompressed_crc)
            {
                return Ok(());
            }
        }
    }
    *out = decompress_chunk(path, block.offset, header, &compressed)?;
    Ok(())
}

/// A message read from storage, before its topic is attached.
struct RawMessage {
    topic: TopicIndex,
    log_time: u64,
    publish_time: u64,
    data: Vec<u8>,
}

/// A message of a block, checked, with where its payload lies in the block's bytes.
#[derive(Debug, Clone, Copy)]
struct BlockEntry {
    topic: TopicIndex,
    log_time: u64,
    publish_time: u64,
    start: usize,
    end: usize,
}

/// Log-time-ordered messages of one MCAP file.
///
/// A block whose messages are in log-time order and that no other block overlaps in time
/// (what a recorder writes: chunks one after the other) is served straight from its bytes,
/// in order (a run); otherwise the open blocks' messages are merged through a heap. Both
/// give the same order: log time, then block (in start-time order), then place in the block.
struct McapStream<'a> {
    file: &'a McapFile,
    src: Option<Source>,
    /// Blocks not opened yet, by start time.
    pending: VecDeque<(usize, &'a Block)>,
    /// Messages of opened blocks: block sequence number → messages and how many are left.
    open: HashMap<usize, (Vec<Option<RawMessage>>, usize)>,
    heap: BinaryHeap<Reverse<(u64, usize, usize)>>,
    /// The block being served as a run: its bytes, its messages and the next to give.
    run_bytes: Vec<u8>,
    run: Vec<BlockEntry>,
    run_next: usize,
    /// Bytes of a block being opened (kept to reuse the allocation).
    scratch: Vec<u8>,
    zstd: Option<zstd::bulk::Decompressor<'static>>,
}

impl<'a> McapStream<'a> {
    fn new(file: &'a McapFile) -> Self {
        let mut pending: Vec<(usize, &Block)> = file.blocks.iter().enumerate().collect();
        pending.sort_by_key(|(seq, block)| (block.start_time, *seq));
        Self {
            file,
            src: None,
            pending: pending.into(),
            open: HashMap::new(),
            heap: BinaryHeap::new(),
            run_bytes: Vec::new(),
            run: Vec::new(),
            run_next: 0,
            scratch: Vec::new(),
            zstd: None,
        }
    }

    /// Reads, decompresses and checks every message record of a block into `entries`
    /// (cleared first); returns whether they are in log-time order.
    fn read_block(
        &mut self,
        block: &Block,
        bytes: &mut Vec<u8>,
        entries: &mut Vec<BlockEntry>,
    ) -> Result<bool> {
        let path = &*self.file.path;
        let src = match &mut self.src {
            Some(src) => src,
            None => self.src.insert(Source::open(path)?),
        };
        read_block_into(src, path, block, &mut self.zstd, bytes)?;
        entries.clear();
        let mut sorted = true;
        let mut last_time = 0;
        // Payloads are kept as ranges of `bytes`: each is a subslice of it.
        let base = bytes.as_ptr() as usize;
        for record in InnerRecords::new(bytes) {
            let record = record.map_err(|at| {
                BagError::corrupt(
                    path,
                    block.offset,
                    format!("record at byte {at} of the chunk runs past its end"),
                )
            })?;
            if record.opcode != op::MESSAGE {
                continue;
            }
            let message = parse_message(record.body).map_err(|_| {
                BagError::corrupt(
                    path,
                    block.offset,
                    format!(
                        "the message record at byte {} of the chunk is too short",
                        record.at
                    ),
                )
            })?;
            if message.log_time < block.start_time || message.log_time > block.end_time {
                return Err(BagError::corrupt(
                    path,
                    block.offset,
                    format!(
                        "message log time {} lies outside the chunk's range {}..={}",
                        message.log_time, block.start_time, block.end_time
                    ),
                ));
            }
            let Some(&topic) = self.file.channel_topics.get(&message.channel_id) else {
                return Err(BagError::corrupt(
                    path,
                    block.offset,
                    format!(
                        "message on channel {}, which no channel record defines",
                        message.channel_id
                    ),
                ));
            };
            sorted &= message.log_time >= last_time;
            last_time = message.log_time;
            let start = message.data.as_ptr() as usize - base;
            entries.push(BlockEntry {
                topic,
                log_time: message.log_time,
                publish_time: message.publish_time,
                start,
                end: start + message.data.len(),
            });
        }
        Ok(sorted)
    }

    fn open_block(&mut self, seq: usize, block: &Block) -> Result<()> {
        let mut bytes = std::mem::take(&mut self.scratch);
        let mut entries = std::mem::take(&mut self.run);
        let sorted = self.read_block(block, &mut bytes, &mut entries);
        let sorted = match sorted {
            Ok(sorted) => sorted,
            Err(err) => {
                self.scratch = bytes;
                self.run = entries;
                return Err(err);
            }
        };
        // Nothing else open, and the next block starts after this one ends: serve it as a
        // run (the run before it is over, or this block would not be due yet).
        let alone = self.heap.is_empty()
            && self
                .pending
                .front()
                .is_none_or(|(_, next)| next.start_time > block.end_time);
        if sorted && alone {
            self.scratch = std::mem::replace(&mut self.run_bytes, bytes);
            self.run = entries;
            self.run_next = 0;
            return Ok(());
        }
        let messages: Vec<Option<RawMessage>> = entries
            .iter()
            .enumerate()
            .map(|(index, e)| {
                self.heap.push(Reverse((e.log_time, seq, index)));
                Some(RawMessage {
                    topic: e.topic,
                    log_time: e.log_time,
                    publish_time: e.publish_time,
                    data: bytes[e.start..e.end].to_vec(),
                })
            })
            .collect();
        entries.clear();
        self.run = entries;
        self.run_next = 0;
        self.scratch = bytes;
        let count = messages.len();
        if count > 0 {
            self.open.insert(seq, (messages, count));
        }
        Ok(())
    }

    fn next(&mut self) -> Option<Result<RawMessage>> {
        loop {
            if let Some(e) = self.run.get(self.run_next) {
                self.run_next += 1;
                return Some(Ok(RawMessage {
                    topic: e.topic,
                    log_time: e.log_time,
                    publish_time: e.publish_time,
                    data: self.run_bytes[e.start..e.end].to_vec(),
                }));
            }
            let next_block_due = match (self.pending.front(), self.heap.peek()) {
                (Some(_), None) => true,
                (Some((_, block)), Some(Reverse((time, _, _)))) => block.start_time <= *time,
                (None, _) => false,
            };
            if next_block_due {
                let Some((seq, block)) = self.pending.pop_front() else {
                    continue;
                };
                if let Err(err) = self.open_block(seq, block) {
                    self.pending.clear();
                    self.heap.clear();
                    return Some(Err(err));
                }
                continue;
            }
            let Reverse((_, seq, index)) = self.heap.pop()?;
            let Some((messages, remaining)) = self.open.get_mut(&seq) else {
                continue;
            };
            let message = messages.get_mut(index).and_then(Option::take);
            *remaining -= 1;
            if *remaining == 0 {
                self.open.remove(&seq);
            }
            if let Some(message) = message {
                return Some(Ok(message));
            }
        }
    }
}

enum Stream<'a> {
    Mcap(McapStream<'a>),
    Sqlite(SqliteStream<'a>),
}

impl Stream<'_> {
    fn next(&mut self) -> Option<Result<RawMessage>> {
        match self {
            Stream::Mcap(stream) => stream.next(),
            Stream::Sqlite(stream) => stream.next().map(|item| {
                item.map(|m| RawMessage {
                    topic: m.topic,
                    log_time: m.timestamp,
                    publish_time: m.timestamp,
                    data: m.data,
                })
            }),
        }
    }

    fn path(&self) -> Arc<Path> {
        match self {
            Stream::Mcap(stream) => stream.file.path.clone(),
            Stream::Sqlite(stream) => stream.path(),
        }
    }
}

/// Iterator over a bag's messages in log-time order; see [`BagReader::messages`].
pub struct Messages<'a> {
    reader: &'a BagReader,
    /// Each file's stream with its next message, once started.
    streams: Option<Vec<(Stream<'a>, Option<RawMessage>)>>,
    /// Each topic's name and type, shared by its messages.
    names: Vec<(Arc<str>, Arc<str>)>,
    done: bool,
}

impl Iterator for Messages<'_> {
    type Item = Result<BagMessage>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.done {
            return None;
        }
        let reader = self.reader;
        if self.streams.is_none() {
            let mut streams = Vec::new();
            for file in &reader.files {
                let mut stream = match file {
                    StorageFile::Mcap(file) => Stream::Mcap(McapStream::new(file)),
                    StorageFile::Sqlite(file) => Stream::Sqlite(sqlite::stream(file)),
                };
                let head = match stream.next() {
                    Some(Ok(message)) => Some(message),
                    Some(Err(err)) => {
                        self.done = true;
                        return Some(Err(err));
                    }
                    None => None,
                };
                streams.push((stream, head));
            }
            self.streams = Some(streams);
        }
        let streams = self.streams.as_mut()?;
        let (index, _) = streams
            .iter()
            .enumerate()
            .filter_map(|(i, (_, head))| head.as_ref().map(|m| (i, m.log_time)))
            .min_by_key(|&(i, time)| (time, i))?;
        let (stream, head) = &mut streams[index];
        let message = head.take()?;
        match stream.next() {
            Some(Ok(next)) => *head = Some(next),
            Some(Err(err)) => {
                self.done = true;
                return Some(Err(err));
            }
            None => {}
        }
        let topic = &reader.info.topics[message.topic];
        let (name, type_name) = &self.names[message.topic];
        Some(Ok(BagMessage {
            topic: name.clone(),
            type_name: type_name.clone(),
            log_time_ns: message.log_time,
            publish_time_ns: message.publish_time,
            data: message.data,
            file: stream.path(),
            project_type: topic.project_type,
        }))
    }
}

/// Iterator over decoded project messages; see [`BagReader::decoded`].
pub struct Decoded<'a> {
    messages: Messages<'a>,
    partial: bool,
    skipped_undecodable: u64,
    first_decode_error: Option<BagError>,
}

impl Decoded<'_> {
    /// Messages skipped so far because they did not decode (partial mode only).
    pub fn skipped_undecodable(&self) -> u64 {
        self.skipped_undecodable
    }

    /// The first decode error skipped in partial mode, for the log.
    pub fn first_decode_error(&self) -> Option<&BagError> {
        self.first_decode_error.as_ref()
    }
}

impl Iterator for Decoded<'_> {
    type Item = Result<(BagMessage, BoxpushMessage)>;

    fn next(&mut self) -> Option<Self::Item> {
        loop {
            let message = match self.messages.next()? {
                Ok(message) => message,
                Err(err) => return Some(Err(err)),
            };
            if message.project_type.is_none() {
                continue; // a skipped topic (partial mode)
            }
            match message.decode() {
                Ok(decoded) => return Some(Ok((message, decoded))),
                Err(err) if self.partial => {
                    self.skipped_undecodable += 1;
                    if self.first_decode_error.is_none() {
                        self.first_decode_error = Some(err);
                    }
                }
                Err(err) => {
                    self.messages.done = true;
                    return Some(Err(err));
                }
            }
        }
    }
}

#[cfg(test)]
// In a test a panic is the failure report, so unwrapping is the point.
#[allow(clippy::unwrap_used)]
mod order_tests {
    use boxpush_msgs::{RotationEvent, ROTATION_TOPIC};

    use super::*;
    use crate::writer::{BagWriter, ChunkCompression, WriterOptions};

    /// Writes one event per log time (event `i` has episode `i`) in chunks of a few
    /// messages, so that chunks overlap wherever the times go back, and reads them back as
    /// (log time, episode) in the reader's order.
    fn read_back(times: &[u64], compression: ChunkCompression) -> Vec<(u64, u32)> {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("bag");
        let options = WriterOptions {
            compression,
            chunk_size_bytes: 400,
            ..WriterOptions::default()
        };
        let mut writer = BagWriter::create(&path, options).unwrap();
        for (i, &t) in times.iter().enumerate() {
            let event = RotationEvent {
                episode: i as u32,
                rotation_deg: 5.0,
                team_size: 1,
                pushing_agents: 1,
                ..RotationEvent::default()
            };
            writer.write(ROTATION_TOPIC, t, &event).unwrap();
        }
        writer.finish().unwrap();
        let reader = BagReader::open(&path).unwrap();
        assert!(
            reader.files.iter().any(|f| match f {
                StorageFile::Mcap(m) => m.blocks.len() > 3,
                StorageFile::Sqlite(_) => false,
            }),
            "the bag should have several chunks"
        );
        reader
            .messages()
            .map(|m| {
                let m = m.unwrap();
                let Ok(BoxpushMessage::RotationEvent(e)) = m.decode() else {
                    panic!("not a rotation event");
                };
                (m.log_time_ns, e.episode)
            })
            .collect()
    }

    /// Log-time order, ties in the order written.
    fn expected(times: &[u64]) -> Vec<(u64, u32)> {
        let mut want: Vec<(u64, u32)> = times
            .iter()
            .enumerate()
            .map(|(i, &t)| (t, i as u32))
            .collect();
        want.sort_by_key(|&(t, _)| t);
        want
    }

    #[test]
    fn chunks_in_order_overlapping_or_tied_all_read_in_log_time_order() {
        let n = 300u64;
        let cases: Vec<(&str, Vec<u64>)> = vec![
            ("increasing", (0..n).map(|i| 1000 + 10 * i).collect()),
            ("ties across chunks", (0..n).map(|i| 1000 + i / 7).collect()),
            (
                "going back",
                (0..n).map(|i| 1000 + (i * 7919) % 257).collect(),
            ),
            (
                "in order, then back, then in order",
                (0..n)
                    .map(|i| if i < 150 { 5000 + i } else { 4000 + 3 * i })
                    .collect(),
            ),
            (
                "each chunk backwards, chunks apart",
                (0..n).map(|i| 1000 + 100 * (i / 3) + (2 - i % 3)).collect(),
            ),
        ];
        for compression in [ChunkCompression::Zstd, ChunkCompression::None] {
            for (name, times) in &cases {
                assert_eq!(
                    read_back(times, compression),
                    expected(times),
                    "{name}, {compression:?}"
                );
            }
        }
    }
}
