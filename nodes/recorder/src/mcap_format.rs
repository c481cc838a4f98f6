//! Reading MCAP records with our own bounds-checked parser.
//!
//! Writing uses the `mcap` crate; reading does not, because reading must never panic on any
//! input and mcap 0.26's record parser can (`parse_record` slices an attachment record at
//! `body.len() - 4` before checking its length), and its streaming reader sizes buffers from
//! lengths in the file. Here every length is checked against the bytes actually present
//! before it is used, chunks are decompressed with zstd or lz4 directly, with the output
//! capped at the size the chunk header claims, and only the records this crate needs are
//! parsed (header, schema, channel, message, chunk, message index, statistics, metadata,
//! footer); the MCAP spec says readers must skip records they do not know, and so we do.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufReader, Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

use crate::error::{BagError, Result};

/// The 8 bytes that open and close every MCAP file.
pub(crate) const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";

/// Record opcodes (MCAP spec, "Records").
pub(crate) mod op {
    pub const HEADER: u8 = 0x01;
    pub const FOOTER: u8 = 0x02;
    pub const SCHEMA: u8 = 0x03;
    pub const CHANNEL: u8 = 0x04;
    pub const MESSAGE: u8 = 0x05;
    pub const CHUNK: u8 = 0x06;
    pub const MESSAGE_INDEX: u8 = 0x07;
    pub const STATISTICS: u8 = 0x0B;
    pub const METADATA: u8 = 0x0C;
    pub const DATA_END: u8 = 0x0F;
}

/// Opcode and length prefix of every record.
const RECORD_PREFIX: u64 = 1 + 8;
/// Footer body: summary_start, summary_offset_start, summary_crc.
const FOOTER_BODY: u64 = 8 + 8 + 4;
/// The largest chunk (uncompressed) this reader decompresses. rosbag2 and the mcap crate
/// write chunks of about 1 MiB; the cap keeps a corrupted size field from asking for
/// gigabytes of memory.
pub(crate) const MAX_CHUNK_BYTES: u64 = 256 * 1024 * 1024;
/// Top-level records other than chunks and attachments larger than this are not loaded.
const MAX_RECORD_BYTES: u64 = 64 * 1024 * 1024;
/// Consecutive top-level messages (a file written without chunks) are read in blocks of
/// about this size.
const LOOSE_BLOCK_BYTES: u64 = 4 * 1024 * 1024;

/// A field parser over a byte slice: every read checks the bytes are there.
pub(crate) struct Cur<'a> {
    buf: &'a [u8],
    pos: usize,
}

impl<'a> Cur<'a> {
    pub(crate) fn new(buf: &'a [u8]) -> Self {
        Self { buf, pos: 0 }
    }

    fn take(&mut self, n: usize) -> Option<&'a [u8]> {
        let end = self.pos.checked_add(n)?;
        let bytes = self.buf.get(self.pos..end)?;
        self.pos = end;
        Some(bytes)
    }

    fn array<const N: usize>(&mut self) -> Option<[u8; N]> {
        self.take(N)?.try_into().ok()
    }

    pub(crate) fn u16(&mut self) -> Option<u16> {
        self.array().map(u16::from_le_bytes)
    }

    pub(crate) fn u32(&mut self) -> Option<u32> {
        self.array().map(u32::from_le_bytes)
    }

    pub(crate) fn u64(&mut self) -> Option<u64> {
        self.array().map(u64::from_le_bytes)
    }

    /// A u32-length-prefixed UTF-8 string; `Err(())` for invalid UTF-8, `None` when short.
    fn string(&mut self) -> Option<std::result::Result<String, ()>> {
        let len = usize::try_from(self.u32()?).ok()?;
        let bytes = self.take(len)?;
        Some(String::from_utf8(bytes.to_vec()).map_err(|_| ()))
    }

    fn bytes_u32(&mut self) -> Option<&'a [u8]> {
        let len = usize::try_from(self.u32()?).ok()?;
        self.take(len)
    }

    fn rest(&mut self) -> &'a [u8] {
        let rest = self.buf.get(self.pos..).unwrap_or(&[]);
        self.pos = self.buf.len();
        rest
    }
}

/// Why a record body could not be parsed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum ParseError {
    /// A field runs past the end of the record.
    Short,
    /// A string is not UTF-8.
    Utf8,
    /// A length field contradicts the record's length.
    BadLength,
}

impl ParseError {
    fn describe(self, what: &str) -> String {
        match self {
            ParseError::Short => format!("{what} record is shorter than its fields"),
            ParseError::Utf8 => format!("{what} record holds a string that is not UTF-8"),
            ParseError::BadLength => format!("{what} record has a length field that does not fit"),
        }
    }
}

type Parsed<T> = std::result::Result<T, ParseError>;

fn string(cur: &mut Cur) -> Parsed<String> {
    match cur.string() {
        Some(Ok(s)) => Ok(s),
        Some(Err(())) => Err(ParseError::Utf8),
        None => Err(ParseError::Short),
    }
}

fn need<T>(value: Option<T>) -> Parsed<T> {
    value.ok_or(ParseError::Short)
}

fn string_map(cur: &mut Cur) -> Parsed<BTreeMap<String, String>> {
    let bytes = need(cur.bytes_u32())?;
    let mut inner = Cur::new(bytes);
    let mut map = BTreeMap::new();
    while inner.pos < bytes.len() {
        let key = string(&mut inner)?;
        let value = string(&mut inner)?;
        map.insert(key, value);
    }
    Ok(map)
}

/// An MCAP Header record.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct HeaderRec {
    pub profile: String,
    pub library: String,
}

pub(crate) fn parse_header(body: &[u8]) -> Parsed<HeaderRec> {
    let mut cur = Cur::new(body);
    Ok(HeaderRec {
        profile: string(&mut cur)?,
        library: string(&mut cur)?,
    })
}

/// An MCAP Schema record.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct SchemaRec {
    pub id: u16,
    pub name: String,
    pub encoding: String,
    pub data: Vec<u8>,
}

pub(crate) fn parse_schema(body: &[u8]) -> Parsed<SchemaRec> {
    let mut cur = Cur::new(body);
    Ok(SchemaRec {
        id: need(cur.u16())?,
        name: string(&mut cur)?,
        encoding: string(&mut cur)?,
        data: need(cur.bytes_u32())?.to_vec(),
    })
}

/// An MCAP Channel record.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct ChannelRec {
    pub id: u16,
    pub schema_id: u16,
    pub topic: String,
    pub message_encoding: String,
    pub metadata: BTreeMap<String, String>,
}

pub(crate) fn parse_channel(body: &[u8]) -> Parsed<ChannelRec> {
    let mut cur = Cur::new(body);
    Ok(ChannelRec {
        id: need(cur.u16())?,
        schema_id: need(cur.u16())?,
        topic: string(&mut cur)?,
        message_encoding: string(&mut cur)?,
        metadata: string_map(&mut cur)?,
    })
}

/// An MCAP Message record, borrowing its payload.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct MessageRec<'a> {
    pub channel_id: u16,
    pub sequence: u32,
    pub log_time: u64,
    pub publish_time: u64,
    pub data: &'a [u8],
}

pub(crate) fn parse_message(body: &[u8]) -> Parsed<MessageRec<'_>> {
    let mut cur = Cur::new(body);
    Ok(MessageRec {
        channel_id: need(cur.u16())?,
        sequence: need(cur.u32())?,
        log_time: need(cur.u64())?,
        publish_time: need(cur.u64())?,
        data: cur.rest(),
    })
}

/// The fixed part of an MCAP Chunk record, before its compressed records.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct ChunkHeader {
    pub message_start_time: u64,
    pub message_end_time: u64,
    pub uncompressed_size: u64,
    pub uncompressed_crc: u32,
    pub compression: String,
    pub compressed_size: u64,
    /// Bytes of the record body before the compressed records.
    pub header_len: u64,
}

/// Parses a chunk header from the first bytes of a chunk record's body.
pub(crate) fn parse_chunk_header(body: &[u8]) -> Parsed<ChunkHeader> {
    let mut cur = Cur::new(body);
    let message_start_time = need(cur.u64())?;
    let message_end_time = need(cur.u64())?;
    let uncompressed_size = need(cur.u64())?;
    let uncompressed_crc = need(cur.u32())?;
    let compression = string(&mut cur)?;
    let compressed_size = need(cur.u64())?;
    Ok(ChunkHeader {
        message_start_time,
        message_end_time,
        uncompressed_size,
        uncompressed_crc,
        compression,
        compressed_size,
        header_len: cur.pos as u64,
    })
}

/// The number of entries of an MCAP Message Index record (each names one message of the
/// chunk before it), with its channel.
pub(crate) fn parse_message_index_count(body: &[u8]) -> Parsed<(u16, u64)> {
    let mut cur = Cur::new(body);
    let channel_id = need(cur.u16())?;
    let entries = need(cur.bytes_u32())?;
    // Each entry is a log time and an offset: 16 bytes.
    if entries.len() % 16 != 0 {
        return Err(ParseError::BadLength);
    }
    Ok((channel_id, entries.len() as u64 / 16))
}

/// An MCAP Statistics record.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct StatisticsRec {
    pub message_count: u64,
    pub chunk_count: u32,
    pub message_start_time: u64,
    pub message_end_time: u64,
    pub channel_message_counts: BTreeMap<u16, u64>,
}

pub(crate) fn parse_statistics(body: &[u8]) -> Parsed<StatisticsRec> {
    let mut cur = Cur::new(body);
    let message_count = need(cur.u64())?;
    let _schema_count = need(cur.u16())?;
    let _channel_count = need(cur.u32())?;
    let _attachment_count = need(cur.u32())?;
    let _metadata_count = need(cur.u32())?;
    let chunk_count = need(cur.u32())?;
    let message_start_time = need(cur.u64())?;
    let message_end_time = need(cur.u64())?;
    let counts = need(cur.bytes_u32())?;
    if counts.len() % 10 != 0 {
        return Err(ParseError::BadLength);
    }
    let mut inner = Cur::new(counts);
    let mut channel_message_counts = BTreeMap::new();
    while inner.pos < counts.len() {
        channel_message_counts.insert(need(inner.u16())?, need(inner.u64())?);
    }
    Ok(StatisticsRec {
        message_count,
        chunk_count,
        message_start_time,
        message_end_time,
        channel_message_counts,
    })
}

/// An MCAP Metadata record.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct MetadataRec {
    pub name: String,
    pub metadata: BTreeMap<String, String>,
}

pub(crate) fn parse_metadata(body: &[u8]) -> Parsed<MetadataRec> {
    let mut cur = Cur::new(body);
    Ok(MetadataRec {
        name: string(&mut cur)?,
        metadata: string_map(&mut cur)?,
    })
}

/// Where a block of messages lies in the file: a chunk, or a run of top-level messages in a
/// file written without chunks.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct Block {
    /// Offset of the chunk record (or of the first loose record).
    pub offset: u64,
    /// Offset and length of the bytes to read: the compressed records of a chunk, or the
    /// loose records themselves.
    pub data_offset: u64,
    pub data_len: u64,
    /// The chunk header; `None` for loose records.
    pub chunk: Option<ChunkHeader>,
    /// Earliest and latest log time the block claims (for loose records: has).
    pub start_time: u64,
    pub end_time: u64,
    /// Messages the Message Index records after the chunk list, if any followed it.
    pub indexed_messages: Option<u64>,
}

/// How a file's record sequence ended.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) enum Ending {
    /// Footer and closing magic, nothing after.
    Complete,
    /// A record runs past the end of the file, or the file ends without a footer.
    Torn {
        /// Offset where the incomplete record (or the missing footer) starts.
        offset: u64,
        /// What is incomplete.
        detail: String,
        /// The opcode of the incomplete record, when its first byte is there.
        opcode: Option<u8>,
        /// The chunk that was being written, if the torn record is a chunk whose header
        /// survived (its sizes may still be the writer's placeholders).
        torn_chunk: Option<TornChunk>,
    },
}

/// A chunk record cut off by the end of the file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct TornChunk {
    pub offset: u64,
    pub compression: String,
    /// Offset of its first compressed byte; everything from there to the end of the file is
    /// what the writer had flushed of it.
    pub data_offset: u64,
}

/// Everything a linear scan of a file's top-level records found.
#[derive(Debug, Clone)]
pub(crate) struct Scan {
    pub path: PathBuf,
    pub file_len: u64,
    pub header: Option<HeaderRec>,
    /// Schemas and channels at top level (summary section, or unchunked data).
    pub schemas: BTreeMap<u16, SchemaRec>,
    pub channels: BTreeMap<u16, ChannelRec>,
    pub blocks: Vec<Block>,
    pub statistics: Option<StatisticsRec>,
    pub metadata: Vec<MetadataRec>,
    /// Whether a Data End record was seen (the data section ended).
    pub data_end: bool,
    pub ending: Ending,
}

/// How strictly to scan.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum ScanMode {
    /// Any damage is an error, and the file must end with footer and magic.
    Strict,
    /// Stop at the first record that is incomplete or unreadable and report where
    /// (recovery).
    Lenient,
}

/// Looks at a file's first bytes and says what it is, for "not a bag" errors.
pub(crate) fn describe_foreign_start(start: &[u8]) -> String {
    if start.is_empty() {
        return "the file is empty".to_owned();
    }
    if start.starts_with(b"\x89PNG\r\n\x1a\n") {
        return "it is a PNG image".to_owned();
    }
    if start.starts_with(b"SQLite format 3\0") {
        return "it is an SQLite database but not in a bag directory".to_owned();
    }
    if start.starts_with(b"#ROSBAG V2.0") {
        return "it is a ROS 1 bag".to_owned();
    }
    if start.starts_with(&MAGIC[..start.len().min(MAGIC.len())]) {
        return format!("it holds only {} bytes of the MCAP magic", start.len());
    }
    if std::str::from_utf8(start).is_ok() {
        return "it is a text file, not MCAP (no MCAP magic)".to_owned();
    }
    "it does not start with the MCAP magic".to_owned()
}

/// A file opened for positioned reads.
pub(crate) struct Source {
    path: PathBuf,
    reader: BufReader<File>,
    len: u64,
}

impl Source {
    pub(crate) fn open(path: &Path) -> Result<Self> {
        let file = File::open(path).map_err(|err| BagError::io(path, "opening", err))?;
        let len = file
            .metadata()
            .map_err(|err| BagError::io(path, "reading the size of", err))?
            .len();
        Ok(Self {
            path: path.to_path_buf(),
            reader: BufReader::new(file),
            len,
        })
    }

    pub(crate) fn len(&self) -> u64 {
        self.len
    }

    /// Reads `len` bytes at `offset`; the caller has checked they lie within the file.
    pub(crate) fn read_at(&mut self, offset: u64, len: u64) -> Result<Vec<u8>> {
        let len_usize = usize::try_from(len)
            .map_err(|_| BagError::corrupt(&self.path, offset, "a length larger than memory"))?;
        let mut buf = vec![0; len_usize];
        self.reader
            .seek(SeekFrom::Start(offset))
            .and_then(|_| self.reader.read_exact(&mut buf))
            .map_err(|err| {
                if err.kind() == std::io::ErrorKind::UnexpectedEof {
                    // The file shrank since we measured it: someone is still writing it.
                    BagError::truncated(&self.path, offset, "the file shrank while being read")
                } else {
                    BagError::io(&self.path, "reading", err)
                }
            })?;
        Ok(buf)
    }
}

/// Scans a file's top-level records from start to end. In strict mode any damage is an error;
/// in lenient mode the scan stops at the first incomplete or unreadable record and says where
/// in [`Scan::ending`]. A file without the MCAP magic is never a bag: [`BagError::NotABag`].
pub(crate) fn scan(path: &Path, mode: ScanMode) -> Result<Scan> {
    let mut scanner = Scanner::open(path, mode)?;
    match scanner.walk_records() {
        Ok(()) => Ok(scanner.scan),
        Err(halt) => scanner.stop(halt),
    }
}

/// Why a scan stopped before a complete footer.
enum Halt {
    /// The file ends (or is cut) at `at`.
    Torn {
        at: u64,
        detail: String,
        opcode: Option<u8>,
        torn_chunk: Option<TornChunk>,
    },
    /// The record at `at` is not what the format allows.
    Corrupt { at: u64, detail: String },
    /// Reading the file failed: an error in either mode.
    Failed(BagError),
}

impl From<BagError> for Halt {
    fn from(err: BagError) -> Self {
        Halt::Failed(err)
    }
}

impl Halt {
    fn torn(at: u64, detail: String) -> Self {
        Halt::Torn {
            at,
            detail,
            opcode: None,
            torn_chunk: None,
        }
    }
}

type Step<T = ()> = std::result::Result<T, Halt>;

/// A top-level record's opcode, length and where it lies, its whole length inside the file.
struct RecordAt {
    offset: u64,
    opcode: u8,
    len: u64,
    body_offset: u64,
    end: u64,
}

/// The state of a scan in progress: what was found so far and where the next record starts.
struct Scanner<'p> {
    path: &'p Path,
    mode: ScanMode,
    src: Source,
    scan: Scan,
    offset: u64,
    /// A run of loose top-level messages being gathered into a block.
    loose: Option<Block>,
    /// Messages counted by the Message Index records after the latest chunk.
    after_chunk: Option<usize>,
}

impl<'p> Scanner<'p> {
    /// Opens the file and checks its opening magic.
    fn open(path: &'p Path, mode: ScanMode) -> Result<Self> {
        let mut src = Source::open(path)?;
        let file_len = src.len();
        let start = src.read_at(0, file_len.min(16))?;
        if !start.starts_with(MAGIC) {
            return Err(BagError::NotABag {
                path: path.to_path_buf(),
                reason: describe_foreign_start(&start),
            });
        }
        let scan = Scan {
            path: path.to_path_buf(),
            file_len,
            header: None,
            schemas: BTreeMap::new(),
            channels: BTreeMap::new(),
            blocks: Vec::new(),
            statistics: None,
            metadata: Vec::new(),
            data_end: false,
            ending: Ending::Torn {
                offset: MAGIC.len() as u64,
                detail: "the file ends before the MCAP header record".to_owned(),
                opcode: None,
                torn_chunk: None,
            },
        };
        Ok(Self {
            path,
            mode,
            src,
            scan,
            offset: MAGIC.len() as u64,
            loose: None,
            after_chunk: None,
        })
    }

    /// Strict mode refuses the file; lenient mode keeps what was found and says where it
    /// ends.
    fn stop(mut self, halt: Halt) -> Result<Scan> {
        let (at, detail, opcode, torn_chunk) = match halt {
            Halt::Failed(err) => return Err(err),
            Halt::Corrupt { at, detail } if self.mode == ScanMode::Strict => {
                return Err(BagError::corrupt(self.path, at, detail));
            }
            Halt::Corrupt { at, detail } => {
                (at, format!("unreadable record: {detail}"), None, None)
            }
            Halt::Torn { at, detail, .. } if self.mode == ScanMode::Strict => {
                return Err(BagError::truncated(self.path, at, detail));
            }
            Halt::Torn {
                at,
                detail,
                opcode,
                torn_chunk,
            } => (at, detail, opcode, torn_chunk),
        };
        self.flush_loose();
        self.scan.ending = Ending::Torn {
            offset: at,
            detail,
            opcode,
            torn_chunk,
        };
        Ok(self.scan)
    }

    /// Reads records until the footer and its closing magic.
    fn walk_records(&mut self) -> Step {
        loop {
            let record = self.next_record()?;
            if record.opcode != op::MESSAGE_INDEX {
                self.after_chunk = None;
            }
            if record.opcode != op::MESSAGE {
                self.flush_loose();
            }
            match record.opcode {
                op::HEADER => self.read_header(&record)?,
                op::CHUNK => self.read_chunk(&record)?,
                op::MESSAGE_INDEX => self.read_message_index(&record)?,
                op::MESSAGE => self.read_message(&record)?,
                op::SCHEMA | op::CHANNEL | op::STATISTICS | op::METADATA => {
                    self.read_small_record(&record)?
                }
                op::DATA_END => self.scan.data_end = true,
                op::FOOTER => return self.read_footer(&record),
                // Chunk, metadata and attachment indexes, attachments, summary offsets and
                // unknown records: not needed here, and skipped as the spec asks.
                _ => {}
            }
            self.offset = record.end;
        }
    }

    fn flush_loose(&mut self) {
        if let Some(block) = self.loose.take() {
            self.scan.blocks.push(block);
        }
    }

    /// The prefix of the record at the current offset, checked to lie within the file.
    fn next_record(&mut self) -> Step<RecordAt> {
        let (offset, file_len) = (self.offset, self.scan.file_len);
        if offset == file_len {
            return Err(Halt::torn(
                offset,
                "the file ends without the MCAP footer (its writer never finished it)".to_owned(),
            ));
        }
        if file_len - offset < RECORD_PREFIX {
            return Err(Halt::torn(
                offset,
                format!(
                    "{} bytes where a record starts (a record needs at least {RECORD_PREFIX})",
                    file_len - offset
                ),
            ));
        }
        let prefix = self.src.read_at(offset, RECORD_PREFIX)?;
        let opcode = prefix[0];
        let mut len_bytes = [0u8; 8];
        len_bytes.copy_from_slice(&prefix[1..9]);
        let len = u64::from_le_bytes(len_bytes);
        let body_offset = offset + RECORD_PREFIX;
        let end = body_offset.checked_add(len).filter(|&end| end <= file_len);
        if self.scan.header.is_none() && opcode != op::HEADER {
            return Err(Halt::Corrupt {
                at: offset,
                detail: format!("the first record has opcode {opcode:#04x}, not the MCAP header"),
            });
        }
        let Some(end) = end else {
            return Err(self.record_past_the_end(offset, opcode, len, body_offset)?);
        };
        Ok(RecordAt {
            offset,
            opcode,
            len,
            body_offset,
            end,
        })
    }

    /// Describes a record that runs past the end of the file (and, for a chunk, what of it
    /// the writer had flushed).
    fn record_past_the_end(
        &mut self,
        offset: u64,
        opcode: u8,
        len: u64,
        body_offset: u64,
    ) -> Result<Halt> {
        let file_len = self.scan.file_len;
        let torn_chunk = if opcode == op::CHUNK {
            let available = (file_len - body_offset).min(4096);
            let head = self.src.read_at(body_offset, available)?;
            // A torn chunk still has the writer's placeholder sizes: only the
            // compression name is trustworthy.
            parse_chunk_header(&head).ok().map(|header| TornChunk {
                offset,
                compression: header.compression,
                data_offset: body_offset + header.header_len,
            })
        } else {
            None
        };
        let what = record_name(opcode);
        let detail = if len == u64::MAX && opcode == op::CHUNK {
            "a chunk the writer had started but not finished (its length is still the \
             placeholder)"
                .to_owned()
        } else {
            format!(
                "a {what} record of {len} bytes, but only {} bytes follow",
                file_len - body_offset
            )
        };
        Ok(Halt::Torn {
            at: offset,
            detail,
            opcode: Some(opcode),
            torn_chunk,
        })
    }

    fn read_header(&mut self, record: &RecordAt) -> Step {
        if self.scan.header.is_some() {
            return Err(corrupt(
                record.offset,
                "a second MCAP header record".to_owned(),
            ));
        }
        let body = self
            .src
            .read_at(record.body_offset, record.len.min(MAX_RECORD_BYTES))?;
        let header =
            parse_header(&body).map_err(|err| corrupt(record.offset, err.describe("header")))?;
        self.scan.header = Some(header);
        Ok(())
    }

    fn read_chunk(&mut self, record: &RecordAt) -> Step {
        let (offset, len) = (record.offset, record.len);
        let head = self.src.read_at(record.body_offset, len.min(4096))?;
        let header =
            parse_chunk_header(&head).map_err(|err| corrupt(offset, err.describe("chunk")))?;
        if header
            .header_len
            .checked_add(header.compressed_size)
            .is_none_or(|needed| needed > len)
        {
            return Err(corrupt(
                offset,
                format!(
                    "chunk claims {} compressed bytes, but its record holds only {}",
                    header.compressed_size,
                    len.saturating_sub(header.header_len)
                ),
            ));
        }
        if header.message_start_time > header.message_end_time {
            return Err(corrupt(
                offset,
                "chunk's message start time is after its end time".to_owned(),
            ));
        }
        self.scan.blocks.push(Block {
            offset,
            data_offset: record.body_offset + header.header_len,
            data_len: header.compressed_size,
            start_time: header.message_start_time,
            end_time: header.message_end_time,
            chunk: Some(header),
            indexed_messages: None,
        });
        self.after_chunk = Some(self.scan.blocks.len() - 1);
        Ok(())
    }

    /// Adds the count of a Message Index record to the chunk it follows.
    fn read_message_index(&mut self, record: &RecordAt) -> Step {
        let Some(index) = self.after_chunk else {
            return Ok(());
        };
        let body = self
            .src
            .read_at(record.body_offset, record.len.min(MAX_RECORD_BYTES))?;
        let (_, count) = parse_message_index_count(&body)
            .map_err(|err| corrupt(record.offset, err.describe("message index")))?;
        let block = &mut self.scan.blocks[index];
        block.indexed_messages = Some(block.indexed_messages.unwrap_or(0) + count);
        Ok(())
    }

    /// Gathers a top-level message into the current loose block, or starts a new one.
    fn read_message(&mut self, record: &RecordAt) -> Step {
        let offset = record.offset;
        let body = self
            .src
            .read_at(record.body_offset, record.len.min(2 + 4 + 8 + 8))?;
        let mut cur = Cur::new(&body);
        let (Some(_channel), Some(_seq), Some(log_time)) = (cur.u16(), cur.u32(), cur.u64()) else {
            return Err(corrupt(offset, ParseError::Short.describe("message")));
        };
        let record_len = record.end - offset;
        match &mut self.loose {
            Some(block) if block.data_len + record_len <= LOOSE_BLOCK_BYTES => {
                block.data_len += record_len;
                block.start_time = block.start_time.min(log_time);
                block.end_time = block.end_time.max(log_time);
            }
            _ => {
                self.flush_loose();
                self.loose = Some(Block {
                    offset,
                    data_offset: offset,
                    data_len: record_len,
                    chunk: None,
                    start_time: log_time,
                    end_time: log_time,
                    indexed_messages: None,
                });
            }
        }
        Ok(())
    }

    /// A schema, channel, statistics or metadata record, loaded whole.
    fn read_small_record(&mut self, record: &RecordAt) -> Step {
        let (offset, len, opcode) = (record.offset, record.len, record.opcode);
        if len > MAX_RECORD_BYTES {
            return Err(corrupt(
                offset,
                format!("a {} record of {len} bytes", record_name(opcode)),
            ));
        }
        let body = self.src.read_at(record.body_offset, len)?;
        let what = record_name(opcode);
        let scan = &mut self.scan;
        let parsed = match opcode {
            op::SCHEMA => parse_schema(&body).map(|schema| {
                scan.schemas.insert(schema.id, schema);
            }),
            op::CHANNEL => parse_channel(&body).map(|channel| {
                scan.channels.insert(channel.id, channel);
            }),
            op::STATISTICS => parse_statistics(&body).map(|stats| {
                scan.statistics = Some(stats);
            }),
            _ => parse_metadata(&body).map(|metadata| scan.metadata.push(metadata)),
        };
        parsed.map_err(|err| corrupt(offset, err.describe(what)))
    }

    /// Checks the footer, the summary CRC and the closing magic; the scan is then complete.
    fn read_footer(&mut self, record: &RecordAt) -> Step {
        let (offset, len, end) = (record.offset, record.len, record.end);
        if len != FOOTER_BODY {
            return Err(corrupt(
                offset,
                format!("footer record of {len} bytes, not {FOOTER_BODY}"),
            ));
        }
        let body = self.src.read_at(record.body_offset, len)?;
        let mut cur = Cur::new(&body);
        let (Some(summary_start), Some(_summary_offset_start), Some(summary_crc)) =
            (cur.u64(), cur.u64(), cur.u32())
        else {
            return Err(corrupt(offset, ParseError::Short.describe("footer")));
        };
        if summary_start != 0 && summary_crc != 0 {
            self.check_summary_crc(offset, end, summary_start, summary_crc)?;
        }
        self.check_closing_magic(end)?;
        self.scan.ending = Ending::Complete;
        Ok(())
    }

    /// The summary CRC covers the summary section and the footer up to the CRC field.
    fn check_summary_crc(
        &mut self,
        footer_offset: u64,
        footer_end: u64,
        summary_start: u64,
        summary_crc: u32,
    ) -> Step {
        if summary_start > footer_offset {
            return Err(corrupt(
                footer_offset,
                "footer's summary start lies after the footer".to_owned(),
            ));
        }
        let covered = self
            .src
            .read_at(summary_start, footer_end - 4 - summary_start)?;
        let calculated = crc32fast::hash(&covered);
        if calculated != summary_crc {
            return Err(corrupt(
                summary_start,
                format!(
                    "summary section CRC mismatch (stored {summary_crc:#010x}, \
                     computed {calculated:#010x})"
                ),
            ));
        }
        Ok(())
    }

    /// The magic after the footer, and (strictly) nothing after it.
    fn check_closing_magic(&mut self, footer_end: u64) -> Step {
        let rest = self.scan.file_len - footer_end;
        if rest < MAGIC.len() as u64 {
            return Err(Halt::torn(
                footer_end,
                "the file ends inside the closing MCAP magic".to_owned(),
            ));
        }
        let magic = self.src.read_at(footer_end, MAGIC.len() as u64)?;
        if magic != MAGIC {
            return Err(corrupt(
                footer_end,
                "the footer is not followed by the MCAP magic".to_owned(),
            ));
        }
        if rest > MAGIC.len() as u64 && self.mode == ScanMode::Strict {
            return Err(corrupt(
                footer_end + MAGIC.len() as u64,
                format!("{} bytes after the closing MCAP magic", rest - 8),
            ));
        }
        Ok(())
    }
}

fn corrupt(at: u64, detail: String) -> Halt {
    Halt::Corrupt { at, detail }
}

/// A record's name for messages.
pub(crate) fn record_name(opcode: u8) -> &'static str {
    match opcode {
        op::HEADER => "header",
        op::FOOTER => "footer",
        op::SCHEMA => "schema",
        op::CHANNEL => "channel",
        op::MESSAGE => "message",
        op::CHUNK => "chunk",
        op::MESSAGE_INDEX => "message index",
        0x08 => "chunk index",
        0x09 => "attachment",
        0x0A => "attachment index",
        op::STATISTICS => "statistics",
        op::METADATA => "metadata",
        0x0D => "metadata index",
        0x0E => "summary offset",
        op::DATA_END => "data end",
        _ => "unknown",
    }
}

/// Decompresses a chunk's records (`compressed` is what the file holds) and checks its
/// uncompressed size and, when the writer stored one, its CRC.
pub(crate) fn decompress_chunk(
    path: &Path,
    offset: u64,
    header: &ChunkHeader,
    compressed: &[u8],
) -> Result<Vec<u8>> {
    if header.uncompressed_size > MAX_CHUNK_BYTES {
        return Err(BagError::corrupt(
            path,
            offset,
            format!(
                "chunk claims {} bytes uncompressed, more than this reader's limit of {} bytes",
                header.uncompressed_size, MAX_CHUNK_BYTES
            ),
        ));
    }
    let out = decode_stream(
        path,
        &header.compression,
        compressed,
        header.uncompressed_size,
    )
    .map_err(|err| match err {
        DecodeError::Unsupported(err) => err,
        DecodeError::Corrupt(detail) => BagError::corrupt(path, offset, detail),
    })?;
    if out.len() as u64 != header.uncompressed_size {
        return Err(BagError::corrupt(
            path,
            offset,
            format!(
                "chunk decompresses to {} bytes, but its header says {}",
                out.len(),
                header.uncompressed_size
            ),
        ));
    }
    if header.uncompressed_crc != 0 {
        let calculated = crc32fast::hash(&out);
        if calculated != header.uncompressed_crc {
            return Err(BagError::corrupt(
                path,
                offset,
                format!(
                    "chunk CRC mismatch (stored {:#010x}, computed {calculated:#010x})",
                    header.uncompressed_crc
                ),
            ));
        }
    }
    Ok(out)
}

pub(crate) enum DecodeError {
    Unsupported(BagError),
    Corrupt(String),
}

/// Decodes `data` with the chunk codec `compression`, producing at most `limit` + 1 bytes
/// (one more than expected, so an overlong chunk shows up as a size mismatch).
fn decode_stream(
    path: &Path,
    compression: &str,
    data: &[u8],
    limit: u64,
) -> std::result::Result<Vec<u8>, DecodeError> {
    let cap = limit.saturating_add(1);
    let mut out = Vec::new();
    let result = match compression {
        "" => {
            out.extend_from_slice(
                &data[..data.len().min(usize::try_from(cap).unwrap_or(usize::MAX))],
            );
            Ok(0)
        }
        "zstd" => zstd::stream::read::Decoder::with_buffer(data)
            .and_then(|decoder| decoder.take(cap).read_to_end(&mut out)),
        "lz4" => {
            lz4::Decoder::new(data).and_then(|decoder| decoder.take(cap).read_to_end(&mut out))
        }
        other => {
            return Err(DecodeError::Unsupported(BagError::unsupported(
                path,
                format!("chunk compression {other:?} (this reader knows zstd and lz4)"),
            )))
        }
    };
    result.map(|_| out).map_err(|err| {
        DecodeError::Corrupt(format!("chunk does not decompress ({compression}): {err}"))
    })
}

/// Decodes as much of a torn chunk's compressed bytes as the codec gives before the data
/// runs out, for counting what the chunk held.
pub(crate) fn decode_prefix(compression: &str, data: &[u8]) -> Vec<u8> {
    let mut out = Vec::new();
    let mut buf = [0u8; 64 * 1024];
    let cap = MAX_CHUNK_BYTES as usize;
    let mut pump = |reader: &mut dyn Read| {
        while out.len() < cap {
            match reader.read(&mut buf) {
                Ok(0) | Err(_) => break,
                Ok(n) => out.extend_from_slice(&buf[..n]),
            }
        }
    };
    match compression {
        "" => return data.to_vec(),
        "zstd" => {
            if let Ok(mut decoder) = zstd::stream::read::Decoder::with_buffer(data) {
                pump(&mut decoder);
            }
        }
        "lz4" => {
            if let Ok(mut decoder) = lz4::Decoder::new(data) {
                pump(&mut decoder);
            }
        }
        _ => {}
    }
    out
}

/// One record inside a chunk (or a run of loose records).
pub(crate) struct InnerRecord<'a> {
    /// Offset of the record within the block's bytes.
    pub at: u64,
    pub opcode: u8,
    pub body: &'a [u8],
}

/// Walks the records in a decompressed chunk. Yields `Err(at)` once, with the offset of a
/// record that runs past the end, and stops.
pub(crate) struct InnerRecords<'a> {
    buf: &'a [u8],
    pos: usize,
    failed: bool,
}

impl<'a> InnerRecords<'a> {
    pub(crate) fn new(buf: &'a [u8]) -> Self {
        Self {
            buf,
            pos: 0,
            failed: false,
        }
    }
}

impl<'a> Iterator for InnerRecords<'a> {
    type Item = std::result::Result<InnerRecord<'a>, u64>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.failed || self.pos >= self.buf.len() {
            return None;
        }
        let at = self.pos;
        let mut cur = Cur::new(&self.buf[at..]);
        let record = (|| {
            let opcode = *cur.take(1)?.first()?;
            let len = usize::try_from(cur.u64()?).ok()?;
            let body = cur.take(len)?;
            Some((opcode, body))
        })();
        match record {
            Some((opcode, body)) => {
                self.pos = at + RECORD_PREFIX as usize + body.len();
                Some(Ok(InnerRecord {
                    at: at as u64,
                    opcode,
                    body,
                }))
            }
            None => {
                self.failed = true;
                Some(Err(at as u64))
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cursor_never_reads_past_the_end() {
        let mut cur = Cur::new(&[1, 0, 0]);
        assert_eq!(cur.u16(), Some(1));
        assert_eq!(cur.u16(), None);
        let mut cur = Cur::new(&[5, 0, 0, 0, b'a']);
        assert_eq!(cur.string(), None);
        let mut cur = Cur::new(&[0xff, 0xff, 0xff, 0xff]);
        assert_eq!(cur.bytes_u32(), None);
    }

    #[test]
    fn short_records_are_errors_not_panics() {
        for len in 0..40 {
            let body = vec![0xffu8; len];
            let _ = parse_header(&body);
            let _ = parse_schema(&body);
            let _ = parse_channel(&body);
            let _ = parse_message(&body);
            let _ = parse_chunk_header(&body);
            let _ = parse_statistics(&body);
            let _ = parse_metadata(&body);
            let _ = parse_message_index_count(&body);
        }
        assert_eq!(parse_header(&[1, 0, 0, 0]), Err(ParseError::Short));
        assert_eq!(
            parse_header(&[1, 0, 0, 0, 0xff, 0, 0, 0, 0]),
            Err(ParseError::Utf8)
        );
    }

    #[test]
    fn inner_records_stop_at_a_torn_record() {
        let mut buf = vec![op::MESSAGE];
        buf.extend_from_slice(&2u64.to_le_bytes());
        buf.extend_from_slice(&[7, 7]);
        buf.push(op::MESSAGE);
        buf.extend_from_slice(&100u64.to_le_bytes());
        let records: Vec<_> = InnerRecords::new(&buf).collect();
        assert_eq!(records.len(), 2);
        assert!(matches!(&records[0], Ok(r) if r.body == [7, 7]));
        assert!(matches!(records[1], Err(11)));
    }

    #[test]
    fn foreign_files_are_described() {
        assert!(describe_foreign_start(b"\x89PNG\r\n\x1a\n....").contains("PNG"));
        assert!(describe_foreign_start(b"hello world").contains("text"));
        assert!(describe_foreign_start(b"").contains("empty"));
        assert!(describe_foreign_start(b"\x89MCA").contains("only 4 bytes"));
    }
}
