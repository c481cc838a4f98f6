//! [`recover`]: rewrites what survives of a bag whose writer died (SIGKILL, power loss, a
//! full disk) into a new, valid bag.
//!
//! A killed MCAP writer leaves the file without summary, footer or closing magic, usually
//! with the chunk it was filling cut off: the mcap crate writes a chunk's header with
//! placeholder sizes, streams the compressed records after it, and only fills in the header
//! (sizes, CRC) when the chunk is closed. Recovery reads the records from the start, keeps
//! every complete chunk whose CRC and size check out (and loose messages of a file written
//! without chunks), and writes them, with their channels' QoS and type hash, through
//! [`BagWriter`] into a fresh bag directory.
//!
//! What was lost is reported as honestly as the file allows: a damaged complete chunk is
//! followed by Message Index records that say how many messages it held; the torn chunk
//! has no index and placeholder sizes, so its count comes from decoding as much of its
//! compressed prefix as is on disk, and messages the writer still held in memory when it
//! died cannot be counted by anyone.

use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};

use crate::error::{BagError, Result};
use crate::mcap_format::{
    self, decode_prefix, op, parse_channel, parse_message, parse_schema, ChannelRec, Ending,
    InnerRecords, ScanMode, SchemaRec, Source, TornChunk,
};
use crate::metadata::{BagMetadata, METADATA_FILE, RECORDING_MARKER_KEY};
use crate::reader::read_block_bytes;
use crate::type_hash::rihs01_from_ros2msg_schema;
use crate::writer::{BagSummary, BagWriter, TopicSpec, WriterOptions};

/// The custom_data key a recovered bag carries: the path it was recovered from.
pub const RECOVERED_FROM_KEY: &str = "boxpush.recovered_from";

/// A complete chunk that could not be used.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DamagedChunk {
    /// Offset of the chunk record.
    pub offset: u64,
    /// What was wrong (CRC mismatch, bad compression, ...).
    pub reason: String,
    /// Messages it held, from the Message Index records after it; `None` when none followed.
    pub messages_lost: Option<u64>,
}

/// The incomplete record a dead writer left at the end of a file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TornTail {
    /// Offset of the incomplete record (or of the missing footer).
    pub offset: u64,
    /// What is incomplete.
    pub detail: String,
    /// For a torn chunk: how many complete message records the part of it on disk holds
    /// (decoded but not recovered, because nothing can verify them); `None` when it could
    /// not be decoded at all.
    pub messages_in_torn_chunk: Option<u64>,
    /// True when the torn record is a chunk.
    pub is_chunk: bool,
}

/// What recovery found in one MCAP file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FileRecovery {
    /// The file.
    pub path: PathBuf,
    /// True when the file had its footer: it was finished, and nothing was lost to a crash.
    pub was_complete: bool,
    /// Complete chunks kept.
    pub chunks_kept: u64,
    /// Complete chunks that failed their checks.
    pub damaged_chunks: Vec<DamagedChunk>,
    /// Where the file ends early, if it does.
    pub torn_tail: Option<TornTail>,
    /// Messages rewritten from this file.
    pub messages_recovered: u64,
    /// Messages read intact but not rewritten, with why (their channel was defined in a
    /// damaged chunk, or is not CDR, or has no usable schema).
    pub messages_unusable: u64,
    /// The first reason a message was unusable.
    pub unusable_reason: Option<String>,
    /// Messages in a torn message record (a file written without chunks).
    pub torn_messages: u64,
}

/// How many messages recovery could not save.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LostMessages {
    /// Messages known to be lost: in damaged chunks (per their indexes), read but unusable,
    /// or readable in the torn chunk but unverifiable.
    pub counted: u64,
    /// The writer stopped before finishing a file: whatever it had not yet flushed to disk is
    /// gone without a trace, so more may be lost than counted.
    pub writer_stopped_early: bool,
    /// A chunk was cut off and none of its messages could be counted (its header still has
    /// the writer's placeholder sizes and its compressed prefix does not decode).
    pub torn_chunk_uncounted: bool,
    /// Damaged chunks with no Message Index records after them to count their messages.
    pub damaged_chunks_uncounted: u64,
}

impl LostMessages {
    /// True when more messages may be lost than [`LostMessages::counted`].
    pub fn may_be_more(&self) -> bool {
        self.writer_stopped_early || self.torn_chunk_uncounted || self.damaged_chunks_uncounted > 0
    }
}

impl fmt::Display for LostMessages {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if !self.may_be_more() {
            return match self.counted {
                0 => write!(f, "none"),
                n => write!(f, "{n}"),
            };
        }
        match self.counted {
            0 => write!(f, "none that can be counted")?,
            n => write!(f, "at least {n}")?,
        }
        if self.damaged_chunks_uncounted > 0 {
            write!(
                f,
                ", plus the messages of {} damaged chunk(s) with no index to count them by",
                self.damaged_chunks_uncounted
            )?;
        }
        if self.torn_chunk_uncounted {
            write!(
                f,
                ", plus at most the chunk that was being written when the writer stopped (its \
                 header does not say how many messages it held)"
            )?;
        }
        if self.writer_stopped_early {
            write!(
                f,
                ", plus any messages the writer had not yet flushed to disk (they leave no \
                 trace to count)"
            )?;
        }
        Ok(())
    }
}

/// What [`recover`] did.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RecoveryReport {
    /// The bag directory or file recovered from.
    pub source: PathBuf,
    /// Per MCAP file.
    pub files: Vec<FileRecovery>,
    /// The bag written.
    pub output: BagSummary,
}

impl RecoveryReport {
    /// Messages in the recovered bag.
    pub fn messages_recovered(&self) -> u64 {
        self.output.message_count
    }

    /// What was lost.
    pub fn lost(&self) -> LostMessages {
        let mut lost = LostMessages {
            counted: 0,
            writer_stopped_early: false,
            torn_chunk_uncounted: false,
            damaged_chunks_uncounted: 0,
        };
        for file in &self.files {
            lost.counted += file.messages_unusable + file.torn_messages;
            for chunk in &file.damaged_chunks {
                match chunk.messages_lost {
                    Some(n) => lost.counted += n,
                    None => lost.damaged_chunks_uncounted += 1,
                }
            }
            if let Some(tail) = &file.torn_tail {
                lost.writer_stopped_early = true;
                match tail.messages_in_torn_chunk {
                    Some(n) => lost.counted += n,
                    None if tail.is_chunk => lost.torn_chunk_uncounted = true,
                    None => {}
                }
            }
        }
        lost
    }

    /// True when every source file was finished and undamaged: nothing was lost.
    pub fn source_was_intact(&self) -> bool {
        self.files
            .iter()
            .all(|f| f.was_complete && f.damaged_chunks.is_empty() && f.messages_unusable == 0)
    }
}

/// Where `boxpush bag recover` writes when not told: `<source>_recovered` next to the source
/// (for a file, next to it and named after its stem).
pub fn default_recovery_dir(source: &Path) -> PathBuf {
    let stem = if source.is_dir() {
        source.file_name()
    } else {
        source.file_stem()
    }
    .map(|s| s.to_string_lossy().into_owned())
    .unwrap_or_else(|| "bag".to_owned());
    source
        .parent()
        .unwrap_or(Path::new(""))
        .join(format!("{stem}_recovered"))
}

/// Recovers the bag directory or MCAP file `source` into the new bag directory `out_dir`
/// (which must not exist). See the module documentation.
pub fn recover(source: impl AsRef<Path>, out_dir: impl AsRef<Path>) -> Result<RecoveryReport> {
    let source = source.as_ref();
    let out_dir = out_dir.as_ref();
    let meta = std::fs::metadata(source).map_err(|err| BagError::io(source, "opening", err))?;
    let mut custom_data = BTreeMap::new();
    let files = if meta.is_dir() {
        source_files(source, &mut custom_data)?
    } else {
        vec![source.to_path_buf()]
    };
    custom_data.remove(RECORDING_MARKER_KEY);
    custom_data.insert(RECOVERED_FROM_KEY.to_owned(), source.display().to_string());
    // Scan everything before creating the output, so a foreign file writes nothing.
    let mut scans = Vec::new();
    for file in &files {
        scans.push(mcap_format::scan(file, ScanMode::Lenient)?);
    }
    if out_dir.exists() {
        return Err(BagError::invalid_input(
            out_dir,
            "already exists; recovery writes a new bag and never overwrites one",
        ));
    }
    let mut writer = BagWriter::create(
        out_dir,
        WriterOptions {
            custom_data,
            ..WriterOptions::default()
        },
    )?;
    let mut reports = Vec::new();
    for scan in &scans {
        reports.push(recover_file(scan, &mut writer)?);
    }
    let output = writer.finish()?;
    Ok(RecoveryReport {
        source: source.to_path_buf(),
        files: reports,
        output,
    })
}

/// The MCAP files of a bag directory: those its metadata.yaml (final or provisional) lists, or,
/// when that is unreadable, every `.mcap` file in it.
fn source_files(dir: &Path, custom_data: &mut BTreeMap<String, String>) -> Result<Vec<PathBuf>> {
    if let Ok(metadata) = BagMetadata::read(dir) {
        if metadata.storage_identifier == "sqlite3" {
            return Err(BagError::unsupported(
                &metadata.path,
                "recovering sqlite3 bags (SQLite keeps its own journal; open the bag directly)",
            ));
        }
        custom_data.extend(metadata.custom_data.clone());
        let listed: Vec<PathBuf> = metadata
            .relative_file_paths
            .iter()
            .filter_map(|p| Path::new(p).file_name())
            .map(|name| dir.join(name))
            .filter(|p| p.exists())
            .collect();
        if !listed.is_empty() {
            return Ok(listed);
        }
    }
    let mut found: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|err| BagError::io(dir, "listing", err))?
        .filter_map(|entry| entry.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == "mcap") && p.is_file())
        .collect();
    found.sort();
    if found.is_empty() {
        return Err(BagError::NotABag {
            path: dir.to_path_buf(),
            reason: format!("no .mcap file in the directory (and no usable {METADATA_FILE})"),
        });
    }
    Ok(found)
}

fn recover_file(scan: &mcap_format::Scan, writer: &mut BagWriter) -> Result<FileRecovery> {
    let path = scan.path.as_path();
    let mut report = FileRecovery {
        path: path.to_path_buf(),
        was_complete: scan.ending == Ending::Complete,
        chunks_kept: 0,
        damaged_chunks: Vec::new(),
        torn_tail: None,
        messages_recovered: 0,
        messages_unusable: 0,
        unusable_reason: None,
        torn_messages: 0,
    };
    let mut known = KnownChannels {
        schemas: scan.schemas.clone(),
        channels: scan.channels.clone(),
        outputs: BTreeMap::new(),
    };
    let mut src = Source::open(path)?;
    for block in &scan.blocks {
        let bytes = match read_block_bytes(&mut src, path, block) {
            Ok(bytes) => bytes,
            Err(err @ (BagError::Corrupt { .. } | BagError::Unsupported { .. })) => {
                report.damaged_chunks.push(DamagedChunk {
                    offset: block.offset,
                    reason: err.to_string(),
                    messages_lost: block.indexed_messages,
                });
                continue;
            }
            Err(err) => return Err(err),
        };
        let Some(messages) = known.read_block_records(&bytes) else {
            // A chunk that passed its CRC but whose records do not parse: written wrongly.
            report.damaged_chunks.push(DamagedChunk {
                offset: block.offset,
                reason: "its records do not parse".to_owned(),
                messages_lost: block.indexed_messages,
            });
            continue;
        };
        if block.chunk.is_some() {
            report.chunks_kept += 1;
        }
        for message in messages {
            known.rewrite(writer, message, &mut report)?;
        }
    }
    if let Ending::Torn {
        offset,
        detail,
        opcode,
        torn_chunk,
    } = &scan.ending
    {
        let mut tail = TornTail {
            offset: *offset,
            detail: detail.clone(),
            messages_in_torn_chunk: None,
            is_chunk: *opcode == Some(op::CHUNK),
        };
        if let Some(chunk) = torn_chunk {
            tail.messages_in_torn_chunk = count_torn_chunk_messages(&mut src, scan, chunk)?;
        }
        if *opcode == Some(op::MESSAGE) {
            report.torn_messages = 1;
        }
        report.torn_tail = Some(tail);
    }
    Ok(report)
}

/// A message read from a block, to be rewritten.
struct ReadMessage {
    channel_id: u16,
    log_time: u64,
    publish_time: u64,
    data: Vec<u8>,
}

/// The schemas and channels one file has defined so far, and what became of each channel in
/// the output.
struct KnownChannels {
    schemas: BTreeMap<u16, SchemaRec>,
    channels: BTreeMap<u16, ChannelRec>,
    /// Channel id → the output topic's name, or why its messages cannot be written.
    outputs: BTreeMap<u16, std::result::Result<String, String>>,
}

impl KnownChannels {
    /// Reads a block's records: schemas and channels are learnt (even from a block that
    /// turns out damaged, as far as it parses), messages returned. `None` when a record does
    /// not parse.
    fn read_block_records(&mut self, bytes: &[u8]) -> Option<Vec<ReadMessage>> {
        let mut messages = Vec::new();
        for record in InnerRecords::new(bytes) {
            let record = record.ok()?;
            match record.opcode {
                op::SCHEMA => {
                    let schema = parse_schema(record.body).ok()?;
                    self.schemas.insert(schema.id, schema);
                }
                op::CHANNEL => {
                    let channel = parse_channel(record.body).ok()?;
                    self.outputs.remove(&channel.id);
                    self.channels.insert(channel.id, channel);
                }
                op::MESSAGE => {
                    let message = parse_message(record.body).ok()?;
                    messages.push(ReadMessage {
                        channel_id: message.channel_id,
                        log_time: message.log_time,
                        publish_time: message.publish_time,
                        data: message.data.to_vec(),
                    });
                }
                _ => {}
            }
        }
        Some(messages)
    }

    /// Writes one message to its channel's output topic (declared on its first message), or
    /// counts it unusable.
    fn rewrite(
        &mut self,
        writer: &mut BagWriter,
        message: ReadMessage,
        report: &mut FileRecovery,
    ) -> Result<()> {
        let channel_id = message.channel_id;
        let target = match self.outputs.get(&channel_id) {
            Some(target) => target.clone(),
            None => {
                let target = declare(
                    writer,
                    &self.schemas,
                    self.channels.get(&channel_id),
                    channel_id,
                )?;
                self.outputs.insert(channel_id, target.clone());
                target
            }
        };
        let topic = match target {
            Ok(topic) => topic,
            Err(reason) => {
                report.messages_unusable += 1;
                report.unusable_reason.get_or_insert(reason);
                return Ok(());
            }
        };
        let (type_name, schema) = self
            .channels
            .get(&channel_id)
            .and_then(|c| self.schemas.get(&c.schema_id))
            .map(|s| {
                (
                    s.name.clone(),
                    String::from_utf8_lossy(&s.data).into_owned(),
                )
            })
            .unwrap_or_default();
        let written = writer.write_raw_timed(
            &topic,
            &type_name,
            &schema,
            &message.data,
            message.log_time,
            message.publish_time,
        );
        match written {
            Ok(()) => report.messages_recovered += 1,
            // The message itself is bad (e.g. no CDR header): skip it, keep going.
            Err(BagError::InvalidInput { detail, .. }) => {
                report.messages_unusable += 1;
                report.unusable_reason.get_or_insert(detail);
            }
            Err(err) => return Err(err),
        }
        Ok(())
    }
}

/// How many complete message records the on-disk part of a torn chunk holds; `None` when
/// none of it decodes.
fn count_torn_chunk_messages(
    src: &mut Source,
    scan: &mcap_format::Scan,
    chunk: &TornChunk,
) -> Result<Option<u64>> {
    let on_disk = src.read_at(chunk.data_offset, scan.file_len - chunk.data_offset)?;
    let decoded = decode_prefix(&chunk.compression, &on_disk);
    let complete = InnerRecords::new(&decoded)
        .map_while(std::result::Result::ok)
        .filter(|r| r.opcode == op::MESSAGE && parse_message(r.body).is_ok())
        .count() as u64;
    Ok((!decoded.is_empty()).then_some(complete))
}

/// Declares the output topic for a source channel. `Ok(Err(reason))` says why its messages
/// cannot be written; `Err` is a failure of the output itself.
fn declare(
    writer: &mut BagWriter,
    schemas: &BTreeMap<u16, SchemaRec>,
    channel: Option<&ChannelRec>,
    channel_id: u16,
) -> Result<std::result::Result<String, String>> {
    let Some(channel) = channel else {
        return Ok(Err(format!(
            "channel {channel_id} was defined in a part of the file that was lost"
        )));
    };
    if channel.message_encoding != "cdr" {
        return Ok(Err(format!(
            "channel {} ({}) is encoded as {:?}, not cdr",
            channel.id, channel.topic, channel.message_encoding
        )));
    }
    let Some(schema) = schemas.get(&channel.schema_id) else {
        return Ok(Err(format!(
            "channel {} ({}) has no schema the file still holds",
            channel.id, channel.topic
        )));
    };
    let schema_text = String::from_utf8_lossy(&schema.data);
    // Keep the recorded hash; a writer that stored none (Python rosbags' MCAP channels) gets
    // the one its ros2msg schema gives.
    let type_hash = channel
        .metadata
        .get("topic_type_hash")
        .filter(|hash| !hash.is_empty())
        .cloned()
        .or_else(|| {
            (schema.encoding == "ros2msg")
                .then(|| rihs01_from_ros2msg_schema(&schema.name, &schema_text))
                .flatten()
        })
        .unwrap_or_default();
    let spec = TopicSpec::new(&channel.topic, &schema.name, &schema_text, &[], type_hash)
        .with_qos_text(
            channel
                .metadata
                .get("offered_qos_profiles")
                .map_or("[]", String::as_str),
        );
    match writer.add_spec(spec) {
        Ok(_) => Ok(Ok(channel.topic.clone())),
        Err(BagError::InvalidInput { detail, .. }) => Ok(Err(detail)),
        Err(err) => Err(err),
    }
}
