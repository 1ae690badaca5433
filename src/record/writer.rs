//! [`Recorder`]: one crash-safe MCAP writer with periodic flushes and rotation. What a kill can
//! lose (the last flush period) is stated in the [`super`] module doc.

use std::collections::BTreeMap;
use std::fs::{File, OpenOptions};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use mcap::records::{MessageHeader, Metadata};
use mcap::write::NoSeek;

use super::{
    EXTENSION, MESSAGE_ENCODING, METADATA_NAME, PROFILE, RecordError, SCHEMA_ENCODING,
    channel_metadata, sync_dir, utc_compact,
};
use crate::msgs::{Message, Topic, now_ns};

/// Chunk compression.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LogCompression {
    Zstd,
    Lz4,
    None,
}

/// How and where the recorder writes.
#[derive(Clone, Debug)]
pub struct RecorderConfig {
    /// Directory of the log files (created if missing).
    pub dir: PathBuf,
    /// File names are `<prefix>-<UTC YYYYMMDDTHHMMSSZ>-<index>.mcap`.
    pub prefix: String,
    pub compression: LogCompression,
    /// Target uncompressed chunk size; a chunk also ends at every flush.
    pub chunk_size: u64,
    /// Flush (close the open chunk, write it out) when this much time has passed since the last
    /// flush and something is pending. `None`: no time-based flush.
    pub flush_interval: Option<Duration>,
    /// Flush when this many payload bytes were written since the last flush. `None`: no
    /// size-based flush.
    pub flush_bytes: Option<u64>,
    /// `fdatasync` the file at every flush (survives power loss, not only process death).
    pub sync_on_flush: bool,
    /// Start a new file when the current one reaches about this size (compressed bytes on disk
    /// plus the payload not flushed yet). `None`: no size-based rotation.
    pub rotate_bytes: Option<u64>,
    /// Start a new file when the current one is this old. `None`: no time-based rotation.
    pub rotate_interval: Option<Duration>,
    /// Entries of the `gridsentry` Metadata record written at the start of every file (e.g. the
    /// run's configuration); the recorder adds `gridsentry.version`, `file_index`, `started_utc`.
    pub metadata: BTreeMap<String, String>,
}

impl RecorderConfig {
    /// Defaults: prefix `gridsentry`, zstd, 1 MiB chunks, flush every 1 s or 1 MiB, fsync at
    /// flush, rotation at 256 MiB, no time-based rotation.
    pub fn new(dir: impl Into<PathBuf>) -> RecorderConfig {
        RecorderConfig {
            dir: dir.into(),
            prefix: "gridsentry".to_string(),
            compression: LogCompression::Zstd,
            chunk_size: 1 << 20,
            flush_interval: Some(Duration::from_secs(1)),
            flush_bytes: Some(1 << 20),
            sync_on_flush: true,
            rotate_bytes: Some(256 << 20),
            rotate_interval: None,
            metadata: BTreeMap::new(),
        }
    }
}

/// Counters of one recorder (all files together).
#[derive(Clone, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct RecorderStats {
    /// Messages written (handed to the MCAP writer).
    pub messages: u64,
    /// Messages written before the last completed flush (or file close): these are in the files
    /// even if the process dies now.
    pub messages_flushed: u64,
    /// Payload bytes written.
    pub bytes: u64,
    pub flushes: u64,
    /// Files opened.
    pub files: u64,
}

/// A `Write` that counts what reaches the file.
struct FileSink {
    inner: BufWriter<File>,
    written: Arc<AtomicU64>,
}

impl Write for FileSink {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let n = self.inner.write(buf)?;
        self.written.fetch_add(n as u64, Ordering::Relaxed);
        Ok(n)
    }
    fn write_all(&mut self, buf: &[u8]) -> std::io::Result<()> {
        self.inner.write_all(buf)?;
        self.written.fetch_add(buf.len() as u64, Ordering::Relaxed);
        Ok(())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.inner.flush()
    }
}

type McapWriter = mcap::Writer<NoSeek<FileSink>>;

struct OpenFile {
    writer: McapWriter,
    path: PathBuf,
    /// A second handle on the file, for fsync.
    sync: File,
    written: Arc<AtomicU64>,
    opened: Instant,
    channels: [u16; 5],
    messages: u64,
}

/// Writes the topics into MCAP files (see the module doc for the format and crash safety).
/// Not thread-safe by itself; [`super::RecorderHandle`] puts it on its own thread.
pub struct Recorder {
    config: RecorderConfig,
    file: Option<OpenFile>,
    next_index: u32,
    files: Vec<PathBuf>,
    sequences: [u32; 5],
    stats: RecorderStats,
    last_flush: Instant,
    bytes_since_flush: u64,
    messages_since_flush: u64,
    /// After a write error the file is dropped; a new one is tried no sooner than this.
    retry_at: Option<Instant>,
}

fn topic_index(t: Topic) -> usize {
    t as usize
}

impl Recorder {
    /// Creates the directory if needed and opens the first file.
    pub fn create(config: RecorderConfig) -> Result<Recorder, RecordError> {
        if config.chunk_size == 0 {
            return Err(RecordError::Other("chunk_size must be > 0".into()));
        }
        std::fs::create_dir_all(&config.dir)
            .map_err(|e| RecordError::io(&config.dir, "creating the log directory", e))?;
        let mut r = Recorder {
            config,
            file: None,
            next_index: 0,
            files: Vec::new(),
            sequences: [0; 5],
            stats: RecorderStats::default(),
            last_flush: Instant::now(),
            bytes_since_flush: 0,
            messages_since_flush: 0,
            retry_at: None,
        };
        r.open_next()?;
        Ok(r)
    }

    pub fn config(&self) -> &RecorderConfig {
        &self.config
    }

    /// The file being written (`None` after [`Recorder::finish`] or a write failure).
    pub fn current_path(&self) -> Option<&Path> {
        self.file.as_ref().map(|f| f.path.as_path())
    }

    /// Every file this recorder opened, in order.
    pub fn files(&self) -> &[PathBuf] {
        &self.files
    }

    pub fn stats(&self) -> &RecorderStats {
        &self.stats
    }

    fn open_next(&mut self) -> Result<(), RecordError> {
        let cfg = &self.config;
        let stamp = utc_compact(now_ns());
        let (path, file) = loop {
            let path = cfg.dir.join(format!(
                "{}-{stamp}-{}.{EXTENSION}",
                cfg.prefix, self.next_index
            ));
            match OpenOptions::new().write(true).create_new(true).open(&path) {
                Ok(f) => break (path, f),
                // Same second and index as an earlier run: take the next index.
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                    self.next_index += 1;
                }
                Err(e) => return Err(RecordError::io(&path, "creating the log file", e)),
            }
        };
        let index = self.next_index;
        self.next_index += 1;
        let sync = file
            .try_clone()
            .map_err(|e| RecordError::io(&path, "duplicating the file handle", e))?;
        let written = Arc::new(AtomicU64::new(0));
        let sink = FileSink {
            inner: BufWriter::with_capacity(64 * 1024, file),
            written: written.clone(),
        };
        let compression = match cfg.compression {
            LogCompression::Zstd => Some(mcap::Compression::Zstd),
            LogCompression::Lz4 => Some(mcap::Compression::Lz4),
            LogCompression::None => None,
        };
        let mk = |e| RecordError::mcap(&path, e);
        let mut writer = mcap::WriteOptions::new()
            .profile(PROFILE)
            .library(format!(
                "gridsentry/{} {}",
                env!("CARGO_PKG_VERSION"),
                mcap::LIBRARY_IDENTIFIER
            ))
            .compression(compression)
            .chunk_size(Some(cfg.chunk_size))
            .disable_seeking(true)
            .compression_threads(0)
            .create(NoSeek::new(sink))
            .map_err(mk)?;
        let mut channels = [0u16; 5];
        for topic in Topic::ALL {
            let sid = writer
                .add_schema(
                    &topic.ros_type(),
                    SCHEMA_ENCODING,
                    topic.schema().as_bytes(),
                )
                .map_err(mk)?;
            channels[topic_index(topic)] = writer
                .add_channel(
                    sid,
                    topic.ros_name(),
                    MESSAGE_ENCODING,
                    &channel_metadata(topic),
                )
                .map_err(mk)?;
        }
        let mut meta = cfg.metadata.clone();
        meta.insert(
            "gridsentry.version".into(),
            env!("CARGO_PKG_VERSION").into(),
        );
        meta.insert("file_index".into(), index.to_string());
        meta.insert("started_utc".into(), stamp);
        // Ends the chunk holding schemas and channels; the flush below puts it on disk.
        writer
            .write_metadata(&Metadata {
                name: METADATA_NAME.into(),
                metadata: meta,
            })
            .map_err(mk)?;
        writer.flush().map_err(mk)?;
        if cfg.sync_on_flush {
            sync.sync_data()
                .map_err(|e| RecordError::io(&path, "syncing the log file", e))?;
            sync_dir(&cfg.dir)?;
        }
        tracing::info!(path = %path.display(), "recording to a new MCAP file");
        self.files.push(path.clone());
        self.stats.files += 1;
        self.file = Some(OpenFile {
            writer,
            path,
            sync,
            written,
            opened: Instant::now(),
            channels,
            messages: 0,
        });
        self.last_flush = Instant::now();
        Ok(())
    }

    /// Finishes the current file (summary, footer, fsync). Leaves `self.file` empty.
    fn close_current(&mut self) -> Result<(), RecordError> {
        let Some(mut f) = self.file.take() else {
            return Ok(());
        };
        f.writer
            .finish()
            .map_err(|e| RecordError::mcap(&f.path, e))?;
        let sink = f.writer.into_inner().into_inner();
        let file = sink
            .inner
            .into_inner()
            .map_err(|e| RecordError::io(&f.path, "flushing the log file", e.into_error()))?;
        file.sync_all()
            .map_err(|e| RecordError::io(&f.path, "syncing the log file", e))?;
        self.stats.messages_flushed = self.stats.messages;
        self.bytes_since_flush = 0;
        self.messages_since_flush = 0;
        tracing::info!(path = %f.path.display(), messages = f.messages, "finished MCAP file");
        Ok(())
    }

    /// Makes sure a file is open (after a failure: a new one, at most one try per second).
    fn ensure_open(&mut self) -> Result<(), RecordError> {
        if self.file.is_some() {
            return Ok(());
        }
        if let Some(t) = self.retry_at
            && Instant::now() < t
        {
            return Err(RecordError::Other(
                "no log file open (the last one failed; retrying shortly)".into(),
            ));
        }
        match self.open_next() {
            Ok(()) => {
                self.retry_at = None;
                Ok(())
            }
            Err(e) => {
                self.retry_at = Some(Instant::now() + Duration::from_secs(1));
                Err(e)
            }
        }
    }

    fn fail(&mut self, e: RecordError) -> RecordError {
        // The MCAP writer refuses everything after a failed write: drop this file (it stays on
        // disk, unfinished, for recovery) and try a new one later.
        if let Some(f) = self.file.take() {
            tracing::error!(path = %f.path.display(), error = %e, "log file failed; starting a new one");
        }
        self.retry_at = Some(Instant::now() + Duration::from_secs(1));
        e
    }

    /// Writes one message. `data` is the CDR payload (header + body), `log_time_ns` when it was
    /// received, `publish_time_ns` its own stamp. Flushes and rotates when due.
    pub fn write(
        &mut self,
        topic: Topic,
        data: &[u8],
        log_time_ns: u64,
        publish_time_ns: u64,
    ) -> Result<(), RecordError> {
        self.rotate_if_due(data.len() as u64)?;
        self.ensure_open()?;
        let i = topic_index(topic);
        let seq = self.sequences[i].wrapping_add(1);
        let res = match self.file.as_mut() {
            Some(f) => f
                .writer
                .write_to_known_channel(
                    &MessageHeader {
                        channel_id: f.channels[i],
                        sequence: seq,
                        log_time: log_time_ns,
                        publish_time: publish_time_ns,
                    },
                    data,
                )
                .map_err(|e| RecordError::mcap(&f.path, e)),
            None => Err(RecordError::Other("no log file open".into())),
        };
        if let Err(e) = res {
            return Err(self.fail(e));
        }
        self.sequences[i] = seq;
        if let Some(f) = self.file.as_mut() {
            f.messages += 1;
        }
        self.stats.messages += 1;
        self.stats.bytes += data.len() as u64;
        self.bytes_since_flush += data.len() as u64;
        self.messages_since_flush += 1;
        if self
            .config
            .flush_bytes
            .is_some_and(|b| self.bytes_since_flush >= b)
        {
            self.flush()?;
        } else {
            self.tick()?;
        }
        Ok(())
    }

    /// Encodes and writes a message of the contract; `publish_time` is its stamp.
    pub fn write_message(&mut self, msg: &Message, log_time_ns: u64) -> Result<(), RecordError> {
        let data = msg.to_cdr()?;
        self.write(msg.topic(), &data, log_time_ns, msg.stamp().nanos())
    }

    /// Closes the open chunk and pushes it to the file (and fsyncs if configured): everything
    /// written so far survives the process dying.
    pub fn flush(&mut self) -> Result<(), RecordError> {
        self.last_flush = Instant::now();
        if self.messages_since_flush == 0 {
            return Ok(());
        }
        let sync = self.config.sync_on_flush;
        let res = match self.file.as_mut() {
            Some(f) => f
                .writer
                .flush()
                .map_err(|e| RecordError::mcap(&f.path, e))
                .and_then(|()| {
                    if sync {
                        f.sync
                            .sync_data()
                            .map_err(|e| RecordError::io(&f.path, "syncing the log file", e))
                    } else {
                        Ok(())
                    }
                }),
            None => Ok(()),
        };
        if let Err(e) = res {
            return Err(self.fail(e));
        }
        self.stats.flushes += 1;
        self.stats.messages_flushed = self.stats.messages;
        self.bytes_since_flush = 0;
        self.messages_since_flush = 0;
        Ok(())
    }

    /// Time-driven work: the periodic flush and time-based rotation. Call it when idle (the
    /// background thread does, at [`Recorder::next_deadline`]).
    pub fn tick(&mut self) -> Result<(), RecordError> {
        if self.messages_since_flush > 0
            && self
                .config
                .flush_interval
                .is_some_and(|d| self.last_flush.elapsed() >= d)
        {
            self.flush()?;
        }
        if let (Some(f), Some(d)) = (&self.file, self.config.rotate_interval)
            && f.messages > 0
            && f.opened.elapsed() >= d
        {
            self.rotate()?;
        }
        Ok(())
    }

    /// When [`Recorder::tick`] has something to do next (`None`: nothing timed is pending).
    pub fn next_deadline(&self) -> Option<Instant> {
        let flush = match self.config.flush_interval {
            Some(d) if self.messages_since_flush > 0 => self.last_flush.checked_add(d),
            _ => None,
        };
        let rotate = match (&self.file, self.config.rotate_interval) {
            (Some(f), Some(d)) if f.messages > 0 => f.opened.checked_add(d),
            _ => None,
        };
        match (flush, rotate) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        }
    }

    fn rotate_if_due(&mut self, incoming: u64) -> Result<(), RecordError> {
        let (Some(limit), Some(f)) = (self.config.rotate_bytes, &self.file) else {
            return Ok(());
        };
        let size = f.written.load(Ordering::Relaxed) + self.bytes_since_flush + incoming;
        if f.messages > 0 && size > limit {
            self.rotate()?;
        }
        Ok(())
    }

    /// Finishes the current file and starts the next one; returns the new file's path.
    pub fn rotate(&mut self) -> Result<PathBuf, RecordError> {
        let closed = self.close_current();
        if let Err(e) = closed {
            // The old file stays unfinished on disk (recoverable); carry on with a new one.
            tracing::error!(error = %e, "finishing the log file failed");
        }
        self.open_next()?;
        Ok(self
            .file
            .as_ref()
            .map(|f| f.path.clone())
            .unwrap_or_default())
    }

    /// Writes a Metadata record into the current file (ends the open chunk and pushes both to
    /// the file).
    pub fn write_metadata(
        &mut self,
        name: &str,
        entries: BTreeMap<String, String>,
    ) -> Result<(), RecordError> {
        self.ensure_open()?;
        let res = match self.file.as_mut() {
            Some(f) => f
                .writer
                .write_metadata(&Metadata {
                    name: name.into(),
                    metadata: entries,
                })
                .and_then(|()| f.writer.flush())
                .map_err(|e| RecordError::mcap(&f.path, e)),
            None => Ok(()),
        };
        res.map_err(|e| self.fail(e))
    }

    /// Finishes the current file; returns every file written.
    pub fn finish(mut self) -> Result<Vec<PathBuf>, RecordError> {
        self.close_current()?;
        Ok(std::mem::take(&mut self.files))
    }
}

impl Drop for Recorder {
    fn drop(&mut self) {
        if let Err(e) = self.close_current() {
            tracing::error!(error = %e, "finishing the log file on drop failed");
        }
    }
}
