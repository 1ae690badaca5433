//! [`LogReader`]: the messages of a log, finished or not.
//!
//! The file is read record by record with its own framing (opcode, u64 length, body), so the
//! reader knows the offset of everything it reads, never allocates more than the file holds,
//! and stops cleanly where a crash cut the file: a record whose length runs past the end of the
//! file (or an all-zero tail) ends the iteration and is reported by [`LogReader::tail`]. Records
//! are parsed with `mcap::parse_record` and chunks decompressed (CRC checked) with
//! `mcap::read::ChunkReader`. A corrupt chunk whose framing is intact is reported as an
//! `Err` item and skipped; reading goes on with the next record.

use std::collections::{BTreeMap, HashMap, VecDeque};
use std::fs::File;
use std::io::{BufReader, Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use mcap::records::{Record, op};

use super::{PROFILE, RecordError};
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
            Some(t) if t.ros_type() == self.ros_type() => Message::from_cdr(t, &self.data),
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
}

const RECORD_HEADER_LEN: u64 = 9;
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
    Record { offset: u64, op: u8, body: Vec<u8> },
    End,
    Truncated { offset: u64, reason: String },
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
            Frame::Record { offset, op, body } if op == op::HEADER => {
                match mcap::parse_record(op, &body) {
                    Ok(Record::Header(h)) => {
                        r.header = LogHeader {
                            profile: h.profile,
                            library: h.library,
                        }
                    }
                    Ok(_) | Err(_) => {
                        return Err(RecordError::Corrupt {
                            path: r.path,
                            offset,
                            detail: "unreadable header record".into(),
                        });
                    }
                }
            }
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
            Frame::Truncated { offset, reason } => {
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
            return Ok(Frame::Truncated {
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
            return Ok(Frame::Truncated {
                offset,
                reason: "opcode 0 (zero-filled or garbage tail)".into(),
            });
        }
        let avail = remaining - RECORD_HEADER_LEN;
        if len > avail {
            return Ok(Frame::Truncated {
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

    fn add_channel(&mut self, c: mcap::records::Channel) -> Result<(), String> {
        let schema = if c.schema_id == 0 {
            None
        } else {
            match self.schemas.get(&c.schema_id) {
                Some(s) => Some(s.clone()),
                None => {
                    return Err(format!(
                        "channel {} ({}) refers to unknown schema {}",
                        c.id, c.topic, c.schema_id
                    ));
                }
            }
        };
        self.channels.entry(c.id).or_insert_with(|| {
            Arc::new(LogChannel {
                id: c.id,
                topic: c.topic,
                message_encoding: c.message_encoding,
                metadata: c.metadata,
                schema,
            })
        });
        Ok(())
    }

    /// Handles one record found at `offset` (top level or inside a chunk); messages go to `out`.
    fn handle(
        &mut self,
        offset: u64,
        record: Record<'_>,
        out: &mut Vec<LogMessage>,
    ) -> Result<(), String> {
        match record {
            Record::Schema { header, data } => {
                self.add_schema(header.id, header.name, header.encoding, &data);
            }
            Record::Channel(c) => self.add_channel(c)?,
            Record::Message { header, data } => {
                let Some(channel) = self.channels.get(&header.channel_id) else {
                    return Err(format!(
                        "message (sequence {}) on unknown channel {}",
                        header.sequence, header.channel_id
                    ));
                };
                out.push(LogMessage {
                    channel: channel.clone(),
                    sequence: header.sequence,
                    log_time: header.log_time,
                    publish_time: header.publish_time,
                    data: data.into_owned(),
                    offset,
                });
            }
            Record::Metadata(m) => self.metadata.push((m.name, m.metadata)),
            _ => {}
        }
        Ok(())
    }

    fn read_chunk(&mut self, offset: u64, body: &[u8]) -> Result<Vec<LogMessage>, String> {
        let (header, data) = match mcap::parse_record(op::CHUNK, body) {
            Ok(Record::Chunk { header, data }) => (header, data),
            Ok(_) => return Err("not a chunk".into()),
            Err(e) => return Err(format!("chunk header: {e}")),
        };
        let compression = header.compression.clone();
        let reader = mcap::read::ChunkReader::new(header, &data)
            .map_err(|e| format!("chunk ({compression:?}): {e}"))?;
        // Decode the whole chunk before taking anything from it: a CRC or decompression error
        // discards the chunk as a whole.
        let mut records = Vec::new();
        for rec in reader {
            records.push(rec.map_err(|e| format!("chunk ({compression:?}): {e}"))?);
        }
        let mut out = Vec::new();
        for rec in records {
            self.handle(offset, rec, &mut out)
                .map_err(|e| format!("in chunk: {e}"))?;
        }
        Ok(out)
    }

    /// Reads records until messages (or an error) are pending or the file ends.
    fn fill(&mut self) {
        while self.pending.is_empty() && !self.done {
            let frame = match self.next_frame() {
                Ok(f) => f,
                Err(e) => {
                    self.pending.push_back(Err(e));
                    self.tail.truncated_at = Some(self.offset);
                    self.tail.reason = Some("read error".into());
                    self.done = true;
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
                Frame::Truncated { offset, reason } => {
                    self.tail.truncated_at = Some(offset);
                    self.tail.reason = Some(format!("cut off at offset {offset}: {reason}"));
                    self.done = true;
                    return;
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
                    let res = match mcap::parse_record(op, &body) {
                        Ok(rec) => self.handle(offset, rec, &mut out),
                        Err(e) => Err(format!("{} record: {e}", op_name(op))),
                    };
                    match res {
                        Ok(()) => self.pending.extend(out.into_iter().map(Ok)),
                        Err(e) => {
                            let err = self.corrupt(offset, e);
                            self.pending.push_back(Err(err));
                        }
                    }
                }
                // Indexes, statistics, attachments, private records: nothing to read here.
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
