//! [`RecorderHandle`]: a [`Recorder`] on its own thread, fed through a bounded channel.
//!
//! [`RecordSender::record`] never blocks (a full queue drops the message and counts it), so it
//! is safe from tokio tasks and real-time paths. The thread flushes on its timer (the
//! recorder's `flush_interval`), rotates, and finishes the file on [`RecorderHandle::close`] or
//! when the handle is dropped.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError, SyncSender, TrySendError};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use super::RecordError;
use super::writer::{Recorder, RecorderConfig};
use crate::msgs::{Message, Topic};

enum Command {
    Record {
        topic: Topic,
        data: Vec<u8>,
        log_time: u64,
        publish_time: u64,
    },
    Flush(mpsc::Sender<Result<(), String>>),
    Rotate(mpsc::Sender<Result<PathBuf, String>>),
    Close,
}

#[derive(Default)]
struct Shared {
    queued: AtomicU64,
    written: AtomicU64,
    dropped_full: AtomicU64,
    dropped_closed: AtomicU64,
    write_errors: AtomicU64,
    flushes: AtomicU64,
    messages_flushed: AtomicU64,
    closed: AtomicBool,
    current: Mutex<Option<PathBuf>>,
    files: Mutex<Vec<PathBuf>>,
    last_error: Mutex<Option<String>>,
}

impl Shared {
    fn set_error(&self, e: &RecordError) {
        self.write_errors.fetch_add(1, Ordering::Relaxed);
        tracing::warn!(error = %e, "recorder");
        if let Ok(mut g) = self.last_error.lock() {
            *g = Some(e.to_string());
        }
    }
    fn publish(&self, r: &Recorder) {
        let st = r.stats();
        self.messages_flushed
            .store(st.messages_flushed, Ordering::Relaxed);
        self.flushes.store(st.flushes, Ordering::Relaxed);
        if let Ok(mut g) = self.current.lock() {
            *g = r.current_path().map(|p| p.to_path_buf());
        }
        if let Ok(mut g) = self.files.lock()
            && g.len() != r.files().len()
        {
            *g = r.files().to_vec();
        }
    }
}

/// Counters of a background recorder.
#[derive(Clone, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct HandleStats {
    /// Messages accepted into the queue.
    pub queued: u64,
    /// Messages written to the log.
    pub written: u64,
    /// Messages dropped because the queue was full.
    pub dropped_full: u64,
    /// Messages offered after close.
    pub dropped_closed: u64,
    /// Failed writes, flushes or rotations (each also logged).
    pub write_errors: u64,
    pub flushes: u64,
    /// Messages written before the last completed flush: on disk even if the process dies now.
    pub messages_flushed: u64,
    pub current_file: Option<PathBuf>,
    pub files: Vec<PathBuf>,
    pub last_error: Option<String>,
}

/// A cheap, cloneable, non-blocking way into a background recorder.
#[derive(Clone)]
pub struct RecordSender {
    tx: SyncSender<Command>,
    shared: Arc<Shared>,
}

impl RecordSender {
    /// Queues one message (CDR payload with header; times in ns since the UNIX epoch). Never
    /// blocks: returns `false` and counts a drop when the queue is full or the recorder closed.
    pub fn record(
        &self,
        topic: Topic,
        data: Vec<u8>,
        log_time_ns: u64,
        publish_time_ns: u64,
    ) -> bool {
        if self.shared.closed.load(Ordering::Relaxed) {
            self.shared.dropped_closed.fetch_add(1, Ordering::Relaxed);
            return false;
        }
        match self.tx.try_send(Command::Record {
            topic,
            data,
            log_time: log_time_ns,
            publish_time: publish_time_ns,
        }) {
            Ok(()) => {
                self.shared.queued.fetch_add(1, Ordering::Relaxed);
                true
            }
            Err(TrySendError::Full(_)) => {
                self.shared.dropped_full.fetch_add(1, Ordering::Relaxed);
                false
            }
            Err(TrySendError::Disconnected(_)) => {
                self.shared.dropped_closed.fetch_add(1, Ordering::Relaxed);
                false
            }
        }
    }

    /// Encodes and queues a message of the contract (`publish_time` = its stamp).
    pub fn record_message(&self, msg: &Message, log_time_ns: u64) -> bool {
        match msg.to_cdr() {
            Ok(data) => self.record(msg.topic(), data, log_time_ns, msg.stamp().nanos()),
            Err(e) => {
                self.shared.set_error(&RecordError::Encode(e));
                false
            }
        }
    }

    pub fn stats(&self) -> HandleStats {
        let s = &self.shared;
        HandleStats {
            queued: s.queued.load(Ordering::Relaxed),
            written: s.written.load(Ordering::Relaxed),
            dropped_full: s.dropped_full.load(Ordering::Relaxed),
            dropped_closed: s.dropped_closed.load(Ordering::Relaxed),
            write_errors: s.write_errors.load(Ordering::Relaxed),
            flushes: s.flushes.load(Ordering::Relaxed),
            messages_flushed: s.messages_flushed.load(Ordering::Relaxed),
            current_file: s.current.lock().ok().and_then(|g| g.clone()),
            files: s.files.lock().map(|g| g.clone()).unwrap_or_default(),
            last_error: s.last_error.lock().ok().and_then(|g| g.clone()),
        }
    }
}

/// Owns the recorder thread. Dropping it closes the recorder (drains the queue, finishes the
/// file) and waits for the thread.
pub struct RecorderHandle {
    sender: RecordSender,
    thread: Option<JoinHandle<Result<(), RecordError>>>,
}

fn run(mut rec: Recorder, rx: Receiver<Command>, shared: Arc<Shared>) -> Result<(), RecordError> {
    // Below a node at real-time priority: its queue absorbs a late write, a decision would not.
    #[cfg(feature = "daemon")]
    crate::realtime::normal();
    let idle = Duration::from_millis(500);
    let handle = |rec: &mut Recorder, cmd: Command| -> bool {
        match cmd {
            Command::Record {
                topic,
                data,
                log_time,
                publish_time,
            } => match rec.write(topic, &data, log_time, publish_time) {
                Ok(()) => {
                    shared.written.fetch_add(1, Ordering::Relaxed);
                }
                Err(e) => shared.set_error(&e),
            },
            Command::Flush(ack) => {
                let r = rec.flush();
                if let Err(e) = &r {
                    shared.set_error(e);
                }
                shared.publish(rec);
                let _ = ack.send(r.map_err(|e| e.to_string()));
            }
            Command::Rotate(ack) => {
                let r = rec.rotate();
                if let Err(e) = &r {
                    shared.set_error(e);
                }
                shared.publish(rec);
                let _ = ack.send(r.map_err(|e| e.to_string()));
            }
            Command::Close => return false,
        }
        true
    };
    loop {
        let timeout = rec
            .next_deadline()
            .map_or(idle, |d| d.saturating_duration_since(Instant::now()))
            .min(idle);
        match rx.recv_timeout(timeout) {
            Ok(cmd) => {
                if !handle(&mut rec, cmd) {
                    break;
                }
            }
            Err(RecvTimeoutError::Timeout) => {
                if let Err(e) = rec.tick() {
                    shared.set_error(&e);
                }
            }
            Err(RecvTimeoutError::Disconnected) => break,
        }
        shared.publish(&rec);
    }
    shared.closed.store(true, Ordering::Relaxed);
    // Whatever was queued before the close was seen.
    while let Ok(cmd) = rx.try_recv() {
        handle(&mut rec, cmd);
    }
    shared.publish(&rec);
    let total = rec.stats().messages;
    let res = rec.finish().map(|_| ());
    match &res {
        Ok(()) => shared.messages_flushed.store(total, Ordering::Relaxed),
        Err(e) => shared.set_error(e),
    }
    if let Ok(mut g) = shared.current.lock() {
        *g = None;
    }
    res
}

impl RecorderHandle {
    /// Opens the first file on the caller's thread (so configuration and disk errors show here),
    /// then starts the recorder thread with a queue of `capacity` messages.
    pub fn spawn(config: RecorderConfig, capacity: usize) -> Result<RecorderHandle, RecordError> {
        let rec = Recorder::create(config)?;
        let shared = Arc::new(Shared::default());
        shared.publish(&rec);
        let (tx, rx) = mpsc::sync_channel(capacity.max(1));
        let sh = shared.clone();
        let thread = std::thread::Builder::new()
            .name("gridsentry-recorder".into())
            .spawn(move || run(rec, rx, sh))
            .map_err(|e| RecordError::Other(format!("starting the recorder thread: {e}")))?;
        Ok(RecorderHandle {
            sender: RecordSender { tx, shared },
            thread: Some(thread),
        })
    }

    /// A cloneable sender for other threads and tasks.
    pub fn sender(&self) -> RecordSender {
        self.sender.clone()
    }

    /// See [`RecordSender::record`] (never blocks).
    pub fn record(
        &self,
        topic: Topic,
        data: Vec<u8>,
        log_time_ns: u64,
        publish_time_ns: u64,
    ) -> bool {
        self.sender
            .record(topic, data, log_time_ns, publish_time_ns)
    }

    /// See [`RecordSender::record_message`] (never blocks).
    pub fn record_message(&self, msg: &Message, log_time_ns: u64) -> bool {
        self.sender.record_message(msg, log_time_ns)
    }

    pub fn stats(&self) -> HandleStats {
        self.sender.stats()
    }

    /// The file being written now.
    pub fn current_file(&self) -> Option<PathBuf> {
        self.stats().current_file
    }

    /// Every file written so far, in order.
    pub fn files(&self) -> Vec<PathBuf> {
        self.stats().files
    }

    fn request<T>(
        &self,
        make: impl FnOnce(mpsc::Sender<Result<T, String>>) -> Command,
    ) -> Result<T, RecordError> {
        let (ack_tx, ack_rx) = mpsc::channel();
        self.sender
            .tx
            .send(make(ack_tx))
            .map_err(|_| RecordError::Closed)?;
        ack_rx
            .recv()
            .map_err(|_| RecordError::Closed)?
            .map_err(RecordError::Other)
    }

    /// Flushes everything queued before this call and waits for it (blocks; not for hot
    /// paths).
    pub fn flush(&self) -> Result<(), RecordError> {
        self.request(Command::Flush)
    }

    /// Finishes the current file and starts a new one after everything queued before (blocks).
    pub fn rotate(&self) -> Result<PathBuf, RecordError> {
        self.request(Command::Rotate)
    }

    /// Drains the queue, finishes the file and stops the thread; returns the final counters.
    pub fn close(mut self) -> Result<HandleStats, RecordError> {
        let res = self.shutdown();
        let stats = self.stats();
        res.map(|()| stats)
    }

    fn shutdown(&mut self) -> Result<(), RecordError> {
        let Some(thread) = self.thread.take() else {
            return Ok(());
        };
        // Blocks only while the queue is full, i.e. until the thread has made room.
        let _ = self.sender.tx.send(Command::Close);
        match thread.join() {
            Ok(r) => r,
            Err(_) => Err(RecordError::Other("the recorder thread panicked".into())),
        }
    }
}

impl Drop for RecorderHandle {
    fn drop(&mut self) {
        if let Err(e) = self.shutdown() {
            tracing::error!(error = %e, "closing the recorder");
        }
    }
}
