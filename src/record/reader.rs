//! [`LogReader`]: the messages of a log, finished or not.
//!
//! The file is read record by record with its own framing (opcode, u64 length, body), so the
//! reader knows the offset of everything it reads, never allocates more than the file holds,
//! and stops cleanly where a crash cut the file: a record whose length runs past the end of the
//! file (or an all-zero tail) ends the iteration and is reported by [`LogReader::tail`]. Records
//! are parsed, and chunks decompressed (CRC checked), with every length bounded (`frame`).
//!
//! Damage is skipped, reported as an `Err` item, and reading goes on:
//! - a chunk or record whose framing is intact but whose content is not (bad CRC, bad
//!   compression, a field running past the record) is skipped as a whole;
//! - damaged framing (an opcode MCAP does not define, a length running past the end of the
//!   file, a chunk header that disagrees with its record length) makes the reader look for the
//!   next chunk, Data End or footer whose header is consistent and go on from there; the bytes in
//!   between are counted in [`LogTail::bytes_skipped`]. When there is none, the file ends there
//!   (the usual end of a file cut by a crash).

use std::borrow::Cow;
use std::collections::{BTreeMap, HashMap, VecDeque};
use std::fs::File;
use std::io::{BufReader, Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use mcap::records::op;

use super::frame::{self, ChunkInfo, Parsed, RECORD_HEADER_LEN};
use super::{PROFILE, RecordError};
use crate::msgs::schema::{RecordedSchema, SchemaMismatch, check_recorded};
use crate::msgs::{CodecError, Message, Topic};

/// A schema of the log.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct LogSchema {
    pub id: u16,
    pub name: String,
    pub encoding: String,
    pub data: Vec<u8>,
}

/// A channel of the log.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct LogChannel {
    pub id: u16,
    pub topic: String,
    pub message_encoding: String,
    pub metadata: BTreeMap<String, String>,
    pub schema: Option<Arc<LogSchema>>,
    /// On a contract topic with the contract's type: how its recorded schema reads with this
    /// version's definition (`msgs::schema`); `None` elsewhere.
    pub recorded: Option<Result<RecordedSchema, SchemaMismatch>>,
}

impl LogChannel {
    /// The ROS type (schema name), empty without a schema.
    pub fn ros_type(&self) -> &str {
        self.schema.as_ref().map_or("", |s| s.name.as_str())
    }
    /// The contract topic, if it is one.
    pub fn contract_topic(&self) -> Option<Topic> {
        Topic::from_ros_name(&self.topic)
    }

    /// `payload` as this version decodes it: completed when the channel's schema is an older
    /// prefix of today's; an error when its schema does not read as today's.
    pub fn payload<'a>(&self, payload: &'a [u8]) -> Result<Cow<'a, [u8]>, SchemaMismatch> {
        match &self.recorded {
            Some(Ok(r)) => Ok(r.complete(payload)),
            Some(Err(e)) => Err(e.clone()),
            None => Ok(Cow::Borrowed(payload)),
        }
    }
}

/// How channel `topic`'s recorded schema reads, for a contract topic with the contract's type.
fn recorded_schema(
    topic: &str,
    schema: Option<&LogSchema>,
) -> Option<Result<RecordedSchema, SchemaMismatch>> {
    let t = Topic::from_ros_name(topic)?;
    let s = schema.filter(|s| s.name == t.ros_type())?;
    Some(match std::str::from_utf8(&s.data) {
        Ok(text) => check_recorded(t, text),
        Err(e) => Err(SchemaMismatch {
            topic: topic.to_string(),
            ros_type: s.name.clone(),
            detail: format!("the log's schema is not UTF-8 text ({e})"),
        }),
    })
}

/// One message as recorded.
#[derive(Clone, Debug)]
pub struct LogMessage {
    pub channel: Arc<LogChannel>,
    pub sequence: u32,
    pub log_time: u64,
    pub publish_time: u64,
    /// The payload: CDR header + body.
    pub data: Vec<u8>,
    /// File offset of the record (or of the chunk) that holds it.
    pub offset: u64,
}

impl LogMessage {
    pub fn topic(&self) -> &str {
        &self.channel.topic
    }
    pub fn ros_type(&self) -> &str {
        self.channel.ros_type()
    }
    /// Decodes the payload as the contract message of its topic.
    pub fn decode(&self) -> Result<Message, CodecError> {
        match self.channel.contract_topic() {
            Some(t) if t.ros_type() == self.ros_type() => {
                let data = self
                    .channel
                    .payload(&self.data)
                    .map_err(CodecError::Schema)?;
                Message::from_cdr(t, &data)
            }
            _ => Err(CodecError::Decode(format!(
                "topic {} with type {:?} is not a gridsentry topic",
                self.channel.topic,
                self.ros_type()
            ))),
        }
    }
}

/// The MCAP header.
#[derive(Clone, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct LogHeader {
    pub profile: String,
    pub library: String,
}

/// How the file ends (complete once the iterator has returned `None`).
#[derive(Clone, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct LogTail {
    /// A Data End record was read: the writer's `finish()` ran.
    pub data_end: bool,
    /// The file ends with a footer and the end magic.
    pub finished: bool,
    /// Offset where the readable data stops, if the file is cut off or damaged there (the bytes
    /// from here on were not read).
    pub truncated_at: Option<u64>,
    /// Why reading stopped before a footer (cut-off record, no Data End, …).
    pub reason: Option<String>,
    pub file_len: u64,
    /// Bytes skipped over damaged framing in the middle of the file (each skip is also an `Err`
    /// item), not counting the unreadable end from `truncated_at`.
    pub bytes_skipped: u64,
}

/// How far [`LogReader`] reads ahead when it looks for a record to resynchronize on.
const SCAN_BLOCK: usize = 1 << 20;
/// Bytes that decide whether a record start is plausible (a chunk header with a short name).
const SCAN_WINDOW: usize = 64;
/// Footer record (opcode, length, 20-byte body) + end magic.
const FOOTER_TAIL_LEN: u64 = RECORD_HEADER_LEN + 20 + 8;

fn op_name(op: u8) -> &'static str {
    match op {
        op::HEADER => "header",
        op::FOOTER => "footer",
        op::SCHEMA => "schema",
        op::CHANNEL => "channel",
        op::MESSAGE => "message",
        op::CHUNK => "chunk",
        op::MESSAGE_INDEX => "message index",
        op::CHUNK_INDEX => "chunk index",
        op::ATTACHMENT => "attachment",
        op::ATTACHMENT_INDEX => "attachment index",
        op::STATISTICS => "statistics",
        op::METADATA => "metadata",
        op::METADATA_INDEX => "metadata index",
        op::SUMMARY_OFFSET => "summary offset",
        op::DATA_END => "data end",
        _ => "unknown",
    }
}

/// Whether the file ends with a well-formed footer record and the MCAP end magic (the writer
/// finished it). Cheap: reads the last 37 bytes and the first 8.
pub fn is_finished(path: &Path) -> Result<bool, RecordError> {
    let mut f = File::open(path).map_err(|e| RecordError::io(path, "opening", e))?;
    let len = f
        .metadata()
        .map_err(|e| RecordError::io(path, "reading the file size", e))?
        .len();
    if len < 8 + FOOTER_TAIL_LEN {
        return Ok(false);
    }
    let mut head = [0u8; 8];
    f.read_exact(&mut head)
        .map_err(|e| RecordError::io(path, "reading", e))?;
    let mut tail = [0u8; FOOTER_TAIL_LEN as usize];
    f.seek(SeekFrom::Start(len - FOOTER_TAIL_LEN))
        .and_then(|_| f.read_exact(&mut tail))
        .map_err(|e| RecordError::io(path, "reading the footer", e))?;
    let footer_len = u64::from_le_bytes(tail[1..9].try_into().unwrap_or([0; 8]));
    Ok(head == mcap::MAGIC
        && tail[0] == op::FOOTER
        && footer_len == 20
        && &tail[29..] == mcap::MAGIC)
}

enum Frame {
    Record {
        offset: u64,
        op: u8,
        body: Vec<u8>,
    },
    End,
    /// The framing at `offset` is unreadable (`reason`); the caller resynchronizes.
    Damaged {
        offset: u64,
        reason: String,
    },
}

/// Opcodes the MCAP specification defines (0x01–0x0F).
fn known_opcode(op: u8) -> bool {
    (op::HEADER..=op::DATA_END).contains(&op)
}

/// Iterates over the messages of one log (see the module doc). Items are `Err` for damaged
/// records that could be skipped; a cut-off end is not an error (see [`LogReader::tail`]).
pub struct LogReader {
    path: PathBuf,
    file: BufReader<File>,
    file_len: u64,
    offset: u64,
    header: LogHeader,
    schemas: HashMap<u16, Arc<LogSchema>>,
    channels: BTreeMap<u16, Arc<LogChannel>>,
    metadata: Vec<(String, BTreeMap<String, String>)>,
    pending: VecDeque<Result<LogMessage, RecordError>>,
    tail: LogTail,
    corrupt_records: u64,
    done: bool,
}

/// Opens a log for reading: checks the magic, the header and the profile (`ros2`).
pub fn read_log(path: impl AsRef<Path>) -> Result<LogReader, RecordError> {
    LogReader::open(path)
}

impl LogReader {
    pub fn open(path: impl AsRef<Path>) -> Result<LogReader, RecordError> {
        let path = path.as_ref().to_path_buf();
        let file = File::open(&path).map_err(|e| RecordError::io(&path, "opening", e))?;
        let meta = file
            .metadata()
            .map_err(|e| RecordError::io(&path, "reading the file size", e))?;
        if meta.is_dir() {
            return Err(RecordError::NotMcap {
                path,
                detail: "it is a directory".into(),
            });
        }
        let file_len = meta.len();
        if file_len == 0 {
            return Err(RecordError::Empty { path });
        }
        let mut r = LogReader {
            path,
            file: BufReader::with_capacity(256 * 1024, file),
            file_len,
            offset: 0,
            header: LogHeader::default(),
            schemas: HashMap::new(),
            channels: BTreeMap::new(),
            metadata: Vec::new(),
            pending: VecDeque::new(),
            tail: LogTail {
                file_len,
                ..LogTail::default()
            },
            corrupt_records: 0,
            done: false,
        };
        let mut magic = vec![0u8; file_len.min(8) as usize];
        r.file
            .read_exact(&mut magic)
            .map_err(|e| RecordError::io(&r.path, "reading", e))?;
        if magic != mcap::MAGIC {
            let detail = if mcap::MAGIC.starts_with(&magic) {
                format!("only {file_len} bytes, cut off inside the MCAP magic")
            } else {
                format!(
                    "starts with {}, not the MCAP magic 89 4d 43 41 50 30 0d 0a",
                    magic
                        .iter()
                        .map(|b| format!("{b:02x}"))
                        .collect::<Vec<_>>()
                        .join(" ")
                )
            };
            return Err(RecordError::NotMcap {
                path: r.path,
                detail,
            });
        }
        r.offset = 8;
        match r.next_frame()? {
            Frame::Record { offset, op, body } if op == op::HEADER => match frame::parse(op, &body)
            {
                Ok(Parsed::Header { profile, library }) => {
                    r.header = LogHeader { profile, library }
                }
                other => {
                    let why = other.err().unwrap_or_default();
                    return Err(RecordError::Corrupt {
                        path: r.path,
                        offset,
                        detail: format!("unreadable header record: {why}"),
                    });
                }
            },
            Frame::Record { offset, op, .. } => {
                return Err(RecordError::Corrupt {
                    path: r.path,
                    offset,
                    detail: format!(
                        "expected the header record, found opcode {op:#04x} ({})",
                        op_name(op)
                    ),
                });
            }
            Frame::End => {
                return Err(RecordError::Corrupt {
                    path: r.path,
                    offset: 8,
                    detail: "the file ends after the magic, without a header record".into(),
                });
            }
            Frame::Damaged { offset, reason } => {
                return Err(RecordError::Corrupt {
                    path: r.path,
                    offset,
                    detail: format!("header record cut off: {reason}"),
                });
            }
        }
        if r.header.profile != PROFILE {
            return Err(RecordError::WrongProfile {
                path: r.path,
                found: r.header.profile,
            });
        }
        Ok(r)
    }

    pub fn path(&self) -> &Path {
        &self.path
    }
    pub fn header(&self) -> &LogHeader {
        &self.header
    }
    /// How the file ends; final once the iterator has returned `None`.
    pub fn tail(&self) -> &LogTail {
        &self.tail
    }
    /// Channels seen so far, by id.
    pub fn channels(&self) -> &BTreeMap<u16, Arc<LogChannel>> {
        &self.channels
    }
    /// Metadata records seen so far (name, entries).
    pub fn metadata(&self) -> &[(String, BTreeMap<String, String>)] {
        &self.metadata
    }
    /// Damaged records skipped so far (each was reported as an `Err` item).
    pub fn corrupt_records(&self) -> u64 {
        self.corrupt_records
    }

    fn next_frame(&mut self) -> Result<Frame, RecordError> {
        let offset = self.offset;
        let remaining = self.file_len.saturating_sub(offset);
        if remaining == 0 {
            return Ok(Frame::End);
        }
        if remaining < RECORD_HEADER_LEN {
            return Ok(Frame::Damaged {
                offset,
                reason: format!("record header cut off ({remaining} of 9 bytes)"),
            });
        }
        let mut head = [0u8; 9];
        self.file
            .read_exact(&mut head)
            .map_err(|e| RecordError::io(&self.path, "reading", e))?;
        let op = head[0];
        let len = u64::from_le_bytes(head[1..9].try_into().unwrap_or([0; 8]));
        if op == 0 {
            return Ok(Frame::Damaged {
                offset,
                reason: "opcode 0 (zero-filled or garbage tail)".into(),
            });
        }
        if !known_opcode(op) {
            return Ok(Frame::Damaged {
                offset,
                reason: format!("opcode {op:#04x} is not an MCAP record"),
            });
        }
        let avail = remaining - RECORD_HEADER_LEN;
        if len > avail {
            return Ok(Frame::Damaged {
                offset,
                reason: format!(
                    "{} record declares {len} bytes, only {avail} left in the file",
                    op_name(op)
                ),
            });
        }
        let mut body = vec![0u8; len as usize];
        self.file
            .read_exact(&mut body)
            .map_err(|e| RecordError::io(&self.path, "reading", e))?;
        self.offset = offset + RECORD_HEADER_LEN + len;
        Ok(Frame::Record { offset, op, body })
    }

    fn corrupt(&mut self, offset: u64, detail: String) -> RecordError {
        self.corrupt_records += 1;
        RecordError::Corrupt {
            path: self.path.clone(),
            offset,
            detail,
        }
    }

    fn add_schema(&mut self, id: u16, name: String, encoding: String, data: &[u8]) {
        self.schemas.entry(id).or_insert_with(|| {
            Arc::new(LogSchema {
                id,
                name,
                encoding,
                data: data.to_vec(),
            })
        });
    }

    fn add_channel(
        &mut self,
        id: u16,
        schema_id: u16,
        topic: String,
        message_encoding: String,
        metadata: BTreeMap<String, String>,
    ) -> Result<(), String> {
        let schema = if schema_id == 0 {
            None
        } else {
            match self.schemas.get(&schema_id) {
                Some(s) => Some(s.clone()),
                None => {
                    return Err(format!(
                        "channel {id} ({topic}) refers to unknown schema {schema_id}"
                    ));
                }
            }
        };
        self.channels.entry(id).or_insert_with(|| {
            let recorded = recorded_schema(&topic, schema.as_deref());
            Arc::new(LogChannel {
                id,
                topic,
                message_encoding,
                metadata,
                schema,
                recorded,
            })
        });
        Ok(())
    }

    /// Handles one record found at `offset` (top level or inside a chunk); messages go to `out`.
    fn handle(
        &mut self,
        offset: u64,
        opcode: u8,
        body: &[u8],
        out: &mut Vec<LogMessage>,
    ) -> Result<(), String> {
        match frame::parse(opcode, body)? {
            Parsed::Schema {
                id,
                name,
                encoding,
                data,
            } => self.add_schema(id, name, encoding, data),
            Parsed::Channel {
                id,
                schema_id,
                topic,
                message_encoding,
                metadata,
            } => self.add_channel(id, schema_id, topic, message_encoding, metadata)?,
            Parsed::Message {
                channel_id,
                sequence,
                log_time,
                publish_time,
                data,
            } => {
                let Some(channel) = self.channels.get(&channel_id) else {
                    return Err(format!(
                        "message (sequence {sequence}) on unknown channel {channel_id}"
                    ));
                };
                out.push(LogMessage {
                    channel: channel.clone(),
                    sequence,
                    log_time,
                    publish_time,
                    data: data.to_vec(),
                    offset,
                });
            }
            Parsed::Metadata { name, entries } => self.metadata.push((name, entries)),
            Parsed::Header { .. } | Parsed::Other => {}
        }
        Ok(())
    }

    fn read_chunk(&mut self, offset: u64, body: &[u8]) -> Result<Vec<LogMessage>, String> {
        let info = ChunkInfo::parse(body)?;
        // Decode the whole chunk before taking anything from it: a CRC or decompression error
        // discards the chunk as a whole.
        let mut records: Vec<(u8, Vec<u8>)> = Vec::new();
        frame::chunk_records(body, &info, |opcode, data| {
            records.push((opcode, data.to_vec()));
            Ok(())
        })?;
        let mut out = Vec::new();
        for (opcode, data) in records {
            self.handle(offset, opcode, &data, &mut out)
                .map_err(|e| format!("in chunk: {e}"))?;
        }
        Ok(out)
    }

    /// After damaged framing at `offset`: the next offset after it where a plausible record
    /// starts (see `frame::plausible_record_start`), if any. Reads the rest of the file in
    /// blocks of [`SCAN_BLOCK`] bytes at most.
    fn find_resync(&mut self, offset: u64) -> Result<Option<u64>, RecordError> {
        let mut start = offset + 1;
        let mut buf = Vec::new();
        while start < self.file_len {
            let len = (self.file_len - start).min((SCAN_BLOCK + SCAN_WINDOW) as u64) as usize;
            buf.resize(len, 0);
            self.file
                .seek(SeekFrom::Start(start))
                .and_then(|_| self.file.read_exact(&mut buf))
                .map_err(|e| RecordError::io(&self.path, "reading", e))?;
            // Candidates in this block; the window overlap covers those near its end.
            let last = if start + len as u64 >= self.file_len {
                len
            } else {
                SCAN_BLOCK
            };
            for i in 0..last {
                let at = start + i as u64;
                let window = &buf[i..len.min(i + SCAN_WINDOW)];
                if frame::plausible_record_start(window, self.file_len - at) {
                    return Ok(Some(at));
                }
            }
            start += last as u64;
        }
        Ok(None)
    }

    /// Damaged framing at `offset`: goes on at the next plausible record (reporting the skipped
    /// bytes as a corrupt record), or ends the file there.
    fn resync(&mut self, offset: u64, reason: String) {
        match self.find_resync(offset) {
            Ok(Some(next)) => {
                let skipped = next - offset;
                self.tail.bytes_skipped += skipped;
                let err = self.corrupt(
                    offset,
                    format!(
                        "{reason}; skipped {skipped} bytes to the next readable record at offset \
                         {next}"
                    ),
                );
                self.pending.push_back(Err(err));
                if let Err(e) = self.file.seek(SeekFrom::Start(next)) {
                    self.pending
                        .push_back(Err(RecordError::io(&self.path, "seeking", e)));
                    self.end_at(next, "read error".into());
                } else {
                    self.offset = next;
                }
            }
            Ok(None) => self.end_at(offset, format!("cut off at offset {offset}: {reason}")),
            Err(e) => {
                self.pending.push_back(Err(e));
                self.end_at(offset, "read error".into());
            }
        }
    }

    fn end_at(&mut self, offset: u64, reason: String) {
        self.tail.truncated_at = Some(offset);
        self.tail.reason = Some(reason);
        self.done = true;
    }

    /// Reads records until messages (or an error) are pending or the file ends.
    fn fill(&mut self) {
        while self.pending.is_empty() && !self.done {
            let frame = match self.next_frame() {
                Ok(f) => f,
                Err(e) => {
                    self.pending.push_back(Err(e));
                    self.end_at(self.offset, "read error".into());
                    return;
                }
            };
            let (offset, op, body) = match frame {
                Frame::Record { offset, op, body } => (offset, op, body),
                Frame::End => {
                    if !self.tail.finished {
                        self.tail.reason = Some(if self.tail.data_end {
                            "the file ends after the data section, without a footer".into()
                        } else {
                            "the file ends without a Data End record (the writer did not finish)"
                                .into()
                        });
                    }
                    self.done = true;
                    return;
                }
                Frame::Damaged { offset, reason } => {
                    self.resync(offset, reason);
                    continue;
                }
            };
            // After the Data End record: the summary section (it repeats schemas and channels).
            if self.tail.data_end {
                if op == op::FOOTER {
                    self.check_end_magic(offset);
                    self.done = true;
                    return;
                }
                continue;
            }
            match op {
                op::CHUNK => match self.read_chunk(offset, &body) {
                    Ok(msgs) => self.pending.extend(msgs.into_iter().map(Ok)),
                    // A chunk that does not fill its record exactly: its length is damaged, so
                    // the next record is not where it says.
                    Err(e) if ChunkInfo::parse(&body).is_err() => {
                        self.resync(offset, format!("chunk record: {e}"));
                    }
                    Err(e) => {
                        let err = self.corrupt(offset, e);
                        self.pending.push_back(Err(err));
                    }
                },
                op::DATA_END => self.tail.data_end = true,
                op::FOOTER => {
                    self.check_end_magic(offset);
                    self.done = true;
                    return;
                }
                op::SCHEMA | op::CHANNEL | op::MESSAGE | op::METADATA => {
                    let mut out = Vec::new();
                    match self.handle(offset, op, &body, &mut out) {
                        Ok(()) => self.pending.extend(out.into_iter().map(Ok)),
                        Err(e) => {
                            let err = self.corrupt(offset, e);
                            self.pending.push_back(Err(err));
                        }
                    }
                }
                // Indexes, statistics, attachments: nothing to read here.
                _ => {}
            }
        }
    }

    fn check_end_magic(&mut self, footer_offset: u64) {
        let remaining = self.file_len.saturating_sub(self.offset);
        let mut magic = [0u8; 8];
        let ok = remaining == 8 && self.file.read_exact(&mut magic).is_ok() && magic == mcap::MAGIC;
        if ok {
            self.tail.finished = true;
            self.tail.reason = None;
        } else {
            self.tail.reason = Some(format!(
                "footer at offset {footer_offset} is not followed by exactly the end magic ({remaining} bytes left)"
            ));
        }
    }
}

impl Iterator for LogReader {
    type Item = Result<LogMessage, RecordError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.pending.is_empty() {
            self.fill();
        }
        self.pending.pop_front()
    }
}

/// The contract messages of a log (what `replay` re-publishes or re-runs), in file order, and
/// what could not be used.
#[derive(Debug, Default)]
pub struct ContractLog {
    /// (topic, log time, message).
    pub messages: Vec<(Topic, u64, Message)>,
    /// Messages on a contract topic whose payload did not decode (each logged).
    pub undecodable: usize,
    /// Damaged records that were skipped (each logged): their messages are missing.
    pub damaged: Vec<String>,
    pub tail: LogTail,
}

/// Reads the contract messages of one log; damaged records and undecodable payloads are
/// counted and logged, not fatal. An error when the file cannot be opened as a log, and when a
/// contract channel's recorded schema does not read as this version's (`msgs::schema`: its
/// messages would misdecode).
pub fn read_contract_messages(path: impl AsRef<Path>) -> Result<ContractLog, RecordError> {
    let path = path.as_ref();
    let mut reader = LogReader::open(path)?;
    let mut out = ContractLog::default();
    for item in reader.by_ref() {
        let m = match item {
            Ok(m) => m,
            Err(e) => {
                tracing::warn!("skipping a damaged record: {e}");
                out.damaged.push(e.to_string());
                continue;
            }
        };
        let Some(topic) = m.channel.contract_topic() else {
            continue;
        };
        match m.decode() {
            Ok(msg) => out.messages.push((topic, m.log_time, msg)),
            Err(CodecError::Schema(source)) => {
                return Err(RecordError::Schema {
                    path: path.to_path_buf(),
                    source,
                });
            }
            Err(e) => {
                out.undecodable += 1;
                tracing::warn!(
                    "{}: message {} on {}: {e}",
                    path.display(),
                    m.sequence,
                    topic.ros_name()
                );
            }
        }
    }
    out.tail = reader.tail().clone();
    Ok(out)
}
