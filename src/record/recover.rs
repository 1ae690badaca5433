//! Recovery of unfinished logs (no summary/footer after a crash, possibly a cut-off last
//! record): every readable message is copied, with its channel, schema, times and sequence
//! number, into a new finished file.
//!
//! Where the result goes:
//! - [`recover`]`(x.mcap)` writes `x.recovered.mcap` beside it and leaves `x.mcap` alone.
//! - [`recover_to`] writes where it is told.
//! - [`recover_in_place`] replaces `x.mcap` by its recovered copy (as below, for one file).
//! - [`recover_dir`] (on start, before a recorder writes into the directory) replaces every
//!   unfinished `x.mcap` by its recovered copy and keeps the original bytes as
//!   `x.mcap.unfinished` (a hard link made before the swap, so `x.mcap` exists at every moment;
//!   an atomic rename puts the copy in place). Nothing is deleted: the `.unfinished` files are
//!   left for the operator. A log that cannot be recovered at all (not MCAP, empty, no readable
//!   header) is moved aside as `x.mcap.corrupt`, so that it is reported once and never stops a
//!   start; damaged chunks of a log that can be recovered are skipped and reported.
//!
//! Every copy is written to `<output>.recover-tmp`, fsynced, then renamed into place (and the
//! directory fsynced), so a crash during recovery leaves the original untouched and at worst a
//! stale `.recover-tmp`, which [`recover_dir`] removes.

use std::collections::{BTreeMap, HashSet};
use std::ffi::OsString;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use mcap::records::{MessageHeader, Metadata};

use super::reader::{LogChannel, LogReader};
use super::{EXTENSION, RECOVERY_METADATA_NAME, RecordError, is_finished, sync_dir, utc_iso};
use crate::msgs::now_ns;

const TMP_SUFFIX: &str = ".recover-tmp";
const KEPT_SUFFIX: &str = ".unfinished";
const CORRUPT_SUFFIX: &str = ".corrupt";
/// At most this many error messages are kept in a report (all are counted).
const MAX_ERRORS: usize = 50;

/// What a recovery salvaged.
#[derive(Clone, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct RecoverReport {
    pub input: PathBuf,
    /// The finished copy.
    pub output: PathBuf,
    /// Where the original bytes were kept ([`recover_dir`] only).
    pub original_kept: Option<PathBuf>,
    /// Messages copied.
    pub messages: u64,
    pub channels: usize,
    pub metadata_records: usize,
    /// The input already had its footer (then this was a plain copy).
    pub was_finished: bool,
    /// The input ends inside a record (a chunk cut off by the crash): `truncated_at` is where.
    pub truncated: bool,
    pub truncated_at: Option<u64>,
    /// Bytes of the input after the last readable record (not salvaged).
    pub bytes_not_read: u64,
    /// Damaged records skipped (their messages are lost).
    pub corrupt_records: u64,
    /// Bytes skipped over damaged framing before the end (see `LogTail::bytes_skipped`).
    pub bytes_skipped: u64,
    /// Why the input ended where it did, when it was not finished.
    pub tail_reason: Option<String>,
    /// The damaged records' errors (the first 50).
    pub errors: Vec<String>,
}

/// A file [`recover_dir`] could not recover.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize)]
pub struct FailedRecovery {
    pub path: PathBuf,
    pub error: String,
    /// Where [`recover_dir`] moved a file it cannot recover (`x.mcap.corrupt`); `None` when the
    /// failure was not the file's content (an I/O error) and the file was left where it is.
    pub moved_to: Option<PathBuf>,
}

/// What [`recover_dir`] did.
#[derive(Clone, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct DirRecovery {
    pub recovered: Vec<RecoverReport>,
    pub failed: Vec<FailedRecovery>,
    /// Finished `.mcap` files left as they were.
    pub finished: usize,
    /// Stale `.recover-tmp` files of an interrupted recovery, removed.
    pub stale_temps_removed: usize,
}

fn with_suffix(path: &Path, suffix: &str) -> PathBuf {
    let mut s: OsString = path.as_os_str().to_owned();
    s.push(suffix);
    PathBuf::from(s)
}

/// Writes the recovered copy of `input` to `tmp` and fsyncs it.
fn write_recovered(input: &Path, tmp: &Path) -> Result<RecoverReport, RecordError> {
    let mut reader = LogReader::open(input)?;
    let file = File::create(tmp).map_err(|e| RecordError::io(tmp, "creating", e))?;
    let mk = |e| RecordError::mcap(tmp, e);
    let mut w = mcap::WriteOptions::new()
        .profile(reader.header().profile.clone())
        .library(format!(
            "gridsentry/{} recover {}",
            env!("CARGO_PKG_VERSION"),
            mcap::LIBRARY_IDENTIFIER
        ))
        .compression(Some(mcap::Compression::Zstd))
        .compression_threads(0)
        .create(BufWriter::with_capacity(256 * 1024, file))
        .map_err(mk)?;
    let mut schemas = HashSet::new();
    let mut channels = HashSet::new();
    let mut ensure = |w: &mut mcap::Writer<BufWriter<File>>, c: &LogChannel| {
        if channels.contains(&c.id) {
            return Ok(());
        }
        let sid = match &c.schema {
            Some(s) => {
                if schemas.insert(s.id) {
                    w.add_schema_with_id(s.id, &s.name, &s.encoding, &s.data)?;
                }
                s.id
            }
            None => 0,
        };
        w.add_channel_with_id(c.id, sid, &c.topic, &c.message_encoding, &c.metadata)?;
        channels.insert(c.id);
        Ok::<(), mcap::McapError>(())
    };
    let mut report = RecoverReport {
        input: input.to_path_buf(),
        ..RecoverReport::default()
    };
    for item in reader.by_ref() {
        match item {
            Ok(m) => {
                ensure(&mut w, &m.channel).map_err(mk)?;
                w.write_to_known_channel(
                    &MessageHeader {
                        channel_id: m.channel.id,
                        sequence: m.sequence,
                        log_time: m.log_time,
                        publish_time: m.publish_time,
                    },
                    &m.data,
                )
                .map_err(mk)?;
                report.messages += 1;
            }
            Err(e) => {
                if report.errors.len() < MAX_ERRORS {
                    report.errors.push(e.to_string());
                }
            }
        }
    }
    for c in reader.channels().values() {
        ensure(&mut w, c).map_err(mk)?;
    }
    for (name, entries) in reader.metadata() {
        w.write_metadata(&Metadata {
            name: name.clone(),
            metadata: entries.clone(),
        })
        .map_err(mk)?;
    }
    let tail = reader.tail().clone();
    report.channels = reader.channels().len();
    report.metadata_records = reader.metadata().len();
    report.was_finished = tail.finished;
    report.truncated = tail.truncated_at.is_some();
    report.truncated_at = tail.truncated_at;
    report.bytes_not_read = tail
        .truncated_at
        .map_or(0, |o| tail.file_len.saturating_sub(o));
    report.corrupt_records = reader.corrupt_records();
    report.bytes_skipped = tail.bytes_skipped;
    report.tail_reason = tail.reason.clone();
    let mut info = BTreeMap::new();
    info.insert("source".to_string(), input.display().to_string());
    info.insert("recovered_utc".to_string(), utc_iso(now_ns()));
    info.insert("messages".to_string(), report.messages.to_string());
    info.insert("source_finished".to_string(), tail.finished.to_string());
    info.insert(
        "truncated_at".to_string(),
        tail.truncated_at.map(|o| o.to_string()).unwrap_or_default(),
    );
    info.insert(
        "corrupt_records".to_string(),
        report.corrupt_records.to_string(),
    );
    w.write_metadata(&Metadata {
        name: RECOVERY_METADATA_NAME.into(),
        metadata: info,
    })
    .map_err(mk)?;
    w.finish().map_err(mk)?;
    let file = w
        .into_inner()
        .into_inner()
        .map_err(|e| RecordError::io(tmp, "flushing", e.into_error()))?;
    file.sync_all()
        .map_err(|e| RecordError::io(tmp, "syncing", e))?;
    Ok(report)
}

/// Recovers `input` into `output` (through `<output>.recover-tmp`, fsync, rename). `input` is
/// only read. Works on finished files too (a plain copy).
pub fn recover_to(
    input: impl AsRef<Path>,
    output: impl AsRef<Path>,
) -> Result<RecoverReport, RecordError> {
    let (input, output) = (input.as_ref(), output.as_ref());
    if input == output {
        return Err(RecordError::Other(format!(
            "{}: recovery output must differ from the input",
            input.display()
        )));
    }
    let tmp = with_suffix(output, TMP_SUFFIX);
    let mut report = match write_recovered(input, &tmp) {
        Ok(r) => r,
        Err(e) => {
            let _ = std::fs::remove_file(&tmp);
            return Err(e);
        }
    };
    std::fs::rename(&tmp, output).map_err(|e| RecordError::io(output, "renaming into place", e))?;
    sync_dir(output.parent().unwrap_or(Path::new(".")))?;
    report.output = output.to_path_buf();
    Ok(report)
}

/// Recovers `x.mcap` into `x.recovered.mcap` beside it; the input is left as it is.
pub fn recover(path: impl AsRef<Path>) -> Result<RecoverReport, RecordError> {
    let path = path.as_ref();
    let stem = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "log".into());
    let output = path.with_file_name(format!("{stem}.recovered.{EXTENSION}"));
    recover_to(path, output)
}

/// A free name `x.mcap<suffix>`, `x.mcap<suffix>-2`, …
fn free_name(path: &Path, kept_suffix: &str) -> PathBuf {
    let mut n = 1;
    loop {
        let suffix = if n == 1 {
            kept_suffix.to_string()
        } else {
            format!("{kept_suffix}-{n}")
        };
        let p = with_suffix(path, &suffix);
        if !p.exists() {
            return p;
        }
        n += 1;
    }
}

/// Replaces `path` by its recovered copy, keeping the original as `path.unfinished` (what
/// [`recover_dir`] does to each unfinished file).
pub fn recover_in_place(path: &Path) -> Result<RecoverReport, RecordError> {
    let tmp = with_suffix(path, TMP_SUFFIX);
    let mut report = match write_recovered(path, &tmp) {
        Ok(r) => r,
        Err(e) => {
            let _ = std::fs::remove_file(&tmp);
            return Err(e);
        }
    };
    let kept = free_name(path, KEPT_SUFFIX);
    let dir = path.parent().unwrap_or(Path::new("."));
    if std::fs::hard_link(path, &kept).is_ok() {
        sync_dir(dir)?;
        std::fs::rename(&tmp, path)
            .map_err(|e| RecordError::io(path, "renaming the recovered copy into place", e))?;
    } else {
        // No hard links here: two renames (a crash between them leaves `x.mcap.unfinished`
        // without `x.mcap`, which the next recover_dir picks up).
        std::fs::rename(path, &kept)
            .map_err(|e| RecordError::io(path, "keeping the original", e))?;
        std::fs::rename(&tmp, path)
            .map_err(|e| RecordError::io(path, "renaming the recovered copy into place", e))?;
    }
    sync_dir(dir)?;
    report.output = path.to_path_buf();
    report.original_kept = Some(kept);
    Ok(report)
}

/// Whether a recovery failed because of what is in the file (rather than an I/O error).
fn content_error(e: &RecordError) -> bool {
    matches!(
        e,
        RecordError::NotMcap { .. }
            | RecordError::Empty { .. }
            | RecordError::WrongProfile { .. }
            | RecordError::Corrupt { .. }
    )
}

/// A failed recovery of `path`: a file whose content is the reason is moved aside as
/// `path.corrupt` (so that the next start does not meet it again); either way it is logged.
fn failed(path: PathBuf, e: &RecordError) -> FailedRecovery {
    let mut moved_to = None;
    if content_error(e) {
        let target = free_name(&path, CORRUPT_SUFFIX);
        match std::fs::rename(&path, &target) {
            Ok(()) => moved_to = Some(target),
            Err(re) => tracing::warn!(
                path = %path.display(),
                "could not move an unrecoverable log aside: {re}"
            ),
        }
    }
    match &moved_to {
        Some(t) => tracing::warn!(
            path = %path.display(),
            moved_to = %t.display(),
            "cannot recover this log ({e}); moved it aside"
        ),
        None => tracing::warn!(path = %path.display(), "cannot recover this log: {e}"),
    }
    FailedRecovery {
        path,
        error: e.to_string(),
        moved_to,
    }
}

/// Recovery on start: every `.mcap` file in `dir` (not recursive) without a valid footer and end
/// magic is recovered in place (see the module doc). Files that cannot be recovered (not MCAP,
/// empty, no header) are reported and moved aside as `x.mcap.corrupt`. Call it before a recorder
/// starts writing into `dir`: a file being written is unfinished too. Only listing `dir` can
/// fail; what happens to each file is in the result (and logged).
pub fn recover_dir(dir: impl AsRef<Path>) -> Result<DirRecovery, RecordError> {
    let dir = dir.as_ref();
    let mut out = DirRecovery::default();
    let entries = std::fs::read_dir(dir).map_err(|e| RecordError::io(dir, "listing", e))?;
    let mut logs = Vec::new();
    let mut kept = Vec::new();
    for entry in entries {
        let entry = entry.map_err(|e| RecordError::io(dir, "listing", e))?;
        let path = entry.path();
        // Names that are not UTF-8 are not ours.
        let Some(name) = entry.file_name().to_str().map(str::to_owned) else {
            continue;
        };
        if !path.is_file() {
            continue;
        }
        if name.ends_with(TMP_SUFFIX) {
            match std::fs::remove_file(&path) {
                Ok(()) => out.stale_temps_removed += 1,
                Err(e) => tracing::warn!(
                    path = %path.display(),
                    "could not remove a stale recovery file: {e}"
                ),
            }
        } else if name.ends_with(&format!(".{EXTENSION}")) {
            logs.push(path);
        } else if name.ends_with(&format!(".{EXTENSION}{KEPT_SUFFIX}")) {
            let base = dir.join(&name[..name.len() - KEPT_SUFFIX.len()]);
            kept.push((path, base));
        }
    }
    logs.sort();
    kept.sort();
    for path in logs {
        match is_finished(&path) {
            Ok(true) => out.finished += 1,
            Ok(false) => match recover_in_place(&path) {
                Ok(r) => {
                    tracing::warn!(
                        path = %path.display(),
                        messages = r.messages,
                        truncated = r.truncated,
                        corrupt_records = r.corrupt_records,
                        "recovered an unfinished log"
                    );
                    out.recovered.push(r)
                }
                Err(e) => out.failed.push(failed(path, &e)),
            },
            Err(e) => out.failed.push(failed(path, &e)),
        }
    }
    // An original kept by an interrupted swap whose log is missing: recover it again.
    for (path, base) in kept {
        if base.exists() {
            continue;
        }
        match recover_to(&path, &base) {
            Ok(mut r) => {
                r.original_kept = Some(path);
                out.recovered.push(r);
            }
            Err(e) => out.failed.push(failed(path, &e)),
        }
    }
    Ok(out)
}
