//! The MCAP logs: the crash-safe recorder (and its background thread), the reader that also
//! takes unfinished files, recovery of unfinished files, and log summaries for `inspect`.
//!
//! File format (docs/spec/DESIGN.md §4 "MCAP", `docs/spec/interop-ros2-iceoryx2-mcap.md` §4–5):
//! header profile `ros2`; one schema per message type (`name` = `gridsentry_msgs/msg/X`,
//! encoding `ros2msg`, data = the `.msg` text with its dependency closure from [`crate::msgs`]);
//! one channel per topic (ROS name with its leading slash, message encoding `cdr`, metadata
//! `offered_qos_profiles` in rosbag2's Jazzy YAML and an empty `topic_type_hash`); messages with
//! `log_time` = receive/record time, `publish_time` = the message's stamp, a per-channel sequence
//! counter and `data` = the CDR payload including its 4-byte encapsulation header.
//!
//! Crash safety: the writer never seeks (`disable_seeking` + `NoSeek`), so only complete chunks
//! reach the file, and it flushes every `flush_interval` / `flush_bytes`: after a SIGKILL every
//! message written before the last flush is in the file. Such a file has no summary or footer;
//! [`LogReader`] reads it anyway and [`recover`] / [`recover_dir`] (`gridsentry recover`, and
//! every node that starts with `--record` on the directory) turn it into a finished one.
//!
//! Loss bound: a kill loses at most the messages handed to the recorder during the last flush
//! period before it — `flush_interval` (the node's `record.flush_ms`, 1 s by default), or less
//! when `flush_bytes` (1 MiB by default) of payload arrived sooner — plus any still waiting in the
//! [`RecorderHandle`]'s queue; with `sync_on_flush` (the default) the same holds for a power
//! loss. Everything recorded before that is in the file and recovery salvages it.
//!
//! - [`Recorder`]: one writer, rotation by size or time into `<prefix>-<UTC>-<index>.mcap`.
//! - [`RecorderHandle`]: a dedicated thread owning a [`Recorder`], fed without blocking.
//! - [`LogReader`] / [`read_log`]: messages of finished and unfinished files, errors with offsets;
//!   [`read_contract_messages`]: the decoded contract messages of a log (for `replay`).
//! - [`recover`], [`recover_to`], [`recover_in_place`], [`recover_dir`]: finished copies of
//!   unfinished files (`gridsentry recover`, and every node with `--record` on start).
//! - [`summarize`], [`LogSummary`]: what is in a log, as data (`gridsentry inspect` renders it).

mod background;
mod frame;
mod reader;
mod recover;
mod summary;
mod writer;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crate::msgs::Topic;

pub use background::{HandleStats, RecordSender, RecorderHandle};
pub use reader::{
    ContractLog, LogChannel, LogHeader, LogMessage, LogReader, LogSchema, LogTail, is_finished,
    read_contract_messages, read_log,
};
pub use recover::{
    DirRecovery, FailedRecovery, RecoverReport, recover, recover_dir, recover_in_place, recover_to,
};
pub use summary::{
    ChannelSummary, EventInfo, EventSummary, FileSummary, GridSummary, LogSummary, MetadataSummary,
    NodeStatusLast, RecommendationSummary, TelemetrySummary, summarize, summarize_files,
};
pub use writer::{LogCompression, Recorder, RecorderConfig, RecorderStats};

/// MCAP header profile of every log.
pub const PROFILE: &str = "ros2";
/// Schema encoding of every schema.
pub const SCHEMA_ENCODING: &str = "ros2msg";
/// Message encoding of every channel.
pub const MESSAGE_ENCODING: &str = "cdr";
/// Name of the Metadata record the recorder writes at the start of every file.
pub const METADATA_NAME: &str = "gridsentry";
/// Name of the Metadata record [`recover`] adds to a recovered file.
pub const RECOVERY_METADATA_NAME: &str = "gridsentry.recovery";
/// File extension of the logs.
pub const EXTENSION: &str = "mcap";

/// Everything that can go wrong writing, reading or recovering a log. Every variant that
/// concerns a file names it.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    #[error("{path}: {op}: {source}")]
    Io {
        path: PathBuf,
        op: &'static str,
        source: std::io::Error,
    },
    #[error("{path}: file is empty (0 bytes), not an MCAP log")]
    Empty { path: PathBuf },
    #[error("{path}: not an MCAP file: {detail}")]
    NotMcap { path: PathBuf, detail: String },
    #[error("{path}: MCAP profile is {found:?}, expected \"ros2\"")]
    WrongProfile { path: PathBuf, found: String },
    #[error("{path}: corrupt data at offset {offset}: {detail}")]
    Corrupt {
        path: PathBuf,
        offset: u64,
        detail: String,
    },
    #[error("{path}: MCAP writer: {source}")]
    Mcap {
        path: PathBuf,
        source: mcap::McapError,
    },
    #[error("encoding a message for the log: {0}")]
    Encode(#[from] crate::msgs::CodecError),
    #[error("{path}: {source}")]
    Schema {
        path: PathBuf,
        source: crate::msgs::schema::SchemaMismatch,
    },
    #[error("the recorder is closed")]
    Closed,
    #[error("recorder: {0}")]
    Other(String),
}

impl RecordError {
    pub(crate) fn io(path: &Path, op: &'static str, source: std::io::Error) -> RecordError {
        RecordError::Io {
            path: path.to_path_buf(),
            op,
            source,
        }
    }
    pub(crate) fn mcap(path: &Path, source: mcap::McapError) -> RecordError {
        RecordError::Mcap {
            path: path.to_path_buf(),
            source,
        }
    }
}

/// QoS a topic is offered with (what rosbag2 stores per channel).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TopicQos {
    pub depth: u32,
    pub reliable: bool,
    pub transient_local: bool,
}

/// The topics' QoS: reliable, keep-last 10, volatile; `grid_info` is latched (reliable,
/// transient local, keep-last 1).
pub fn topic_qos(topic: Topic) -> TopicQos {
    match topic {
        Topic::GridInfo => TopicQos {
            depth: 1,
            reliable: true,
            transient_local: true,
        },
        _ => TopicQos {
            depth: 10,
            reliable: true,
            transient_local: false,
        },
    }
}

/// `offered_qos_profiles` as rosbag2 (Jazzy, metadata version 9) writes it: a YAML list with one
/// profile, durations "infinite" (`sec: 9223372036, nsec: 854775807`).
pub fn offered_qos_profiles_yaml(topic: Topic) -> String {
    let q = topic_qos(topic);
    let inf = "    sec: 9223372036\n    nsec: 854775807\n";
    format!(
        "- history: keep_last\n  depth: {}\n  reliability: {}\n  durability: {}\n  deadline:\n{inf}  lifespan:\n{inf}  liveliness: automatic\n  liveliness_lease_duration:\n{inf}  avoid_ros_namespace_conventions: false",
        q.depth,
        if q.reliable {
            "reliable"
        } else {
            "best_effort"
        },
        if q.transient_local {
            "transient_local"
        } else {
            "volatile"
        },
    )
}

/// The channel metadata of a topic (`offered_qos_profiles`, `topic_type_hash`).
pub fn channel_metadata(topic: Topic) -> BTreeMap<String, String> {
    let mut m = BTreeMap::new();
    m.insert(
        "offered_qos_profiles".to_string(),
        offered_qos_profiles_yaml(topic),
    );
    m.insert("topic_type_hash".to_string(), String::new());
    m
}

/// Civil date (UTC) of a day count since 1970-01-01 (H. Hinnant's `civil_from_days`).
fn civil_from_days(z: i64) -> (i64, u32, u32) {
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let m = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    let y = yoe + era * 400 + i64::from(m <= 2);
    (y, m, d)
}

fn utc_parts(ns: u64) -> (i64, u32, u32, u64, u64, u64, u64) {
    let secs = ns / 1_000_000_000;
    let (y, m, d) = civil_from_days((secs / 86_400) as i64);
    let rem = secs % 86_400;
    (
        y,
        m,
        d,
        rem / 3600,
        (rem % 3600) / 60,
        rem % 60,
        ns % 1_000_000_000,
    )
}

/// `YYYYMMDDTHHMMSSZ` (file names).
pub fn utc_compact(ns: u64) -> String {
    let (y, mo, d, h, mi, s, _) = utc_parts(ns);
    format!("{y:04}{mo:02}{d:02}T{h:02}{mi:02}{s:02}Z")
}

/// `YYYY-MM-DDTHH:MM:SS.mmmZ` (reports, CSV).
pub fn utc_iso(ns: u64) -> String {
    let (y, mo, d, h, mi, s, sub) = utc_parts(ns);
    format!(
        "{y:04}-{mo:02}-{d:02}T{h:02}:{mi:02}:{s:02}.{:03}Z",
        sub / 1_000_000
    )
}

/// fsync a directory (so that a new or renamed entry survives power loss). Best effort on
/// platforms where directories cannot be opened.
pub(crate) fn sync_dir(dir: &Path) -> Result<(), RecordError> {
    let dir = if dir.as_os_str().is_empty() {
        Path::new(".")
    } else {
        dir
    };
    match std::fs::File::open(dir) {
        Ok(f) => f
            .sync_all()
            .map_err(|e| RecordError::io(dir, "syncing the directory", e)),
        Err(_) => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn utc_formatting() {
        assert_eq!(utc_compact(0), "19700101T000000Z");
        // 2024-02-29T23:59:58.123Z
        let ns = 1_709_251_198_123_000_000;
        assert_eq!(utc_iso(ns), "2024-02-29T23:59:58.123Z");
        assert_eq!(utc_compact(ns), "20240229T235958Z");
    }

    #[test]
    fn qos_yaml_shape() {
        let y = offered_qos_profiles_yaml(Topic::GridInfo);
        assert!(y.starts_with("- history: keep_last\n  depth: 1\n"));
        assert!(y.contains("durability: transient_local"));
        assert!(offered_qos_profiles_yaml(Topic::Telemetry).contains("durability: volatile"));
    }
}
