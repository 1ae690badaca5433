//! Crash safety and recovery of the MCAP recorder (`src/record`): logs cut by a SIGKILL,
//! damaged or interrupted mid-swap are recovered, and what is flushed is never lost; the
//! recovered logs are read back by `mcap` and `rosbags` (`tools/tests/check_mcap_log.py`).
//!
//! The test binary re-runs itself as a writer child (`crash_writer_child`, active only with
//! `GRIDSENTRY_RECORD_CRASH_CHILD` set), which reports each completed flush on stdout; the
//! parent SIGKILLs it mid-run and checks that everything flushed is recovered.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

use gridsentry::cli::inspect;
use gridsentry::msgs::{Message, topics};
use gridsentry::record::{
    LogReader, RecordError, Recorder, RecorderConfig, RecorderHandle, is_finished, read_log,
    recover, recover_dir, summarize,
};
use serde_json::json;

mod common;

use common::record_messages::*;

const CHILD_ENV: &str = "GRIDSENTRY_RECORD_CRASH_CHILD";

fn scratch(name: &str) -> PathBuf {
    common::scratch("record_recovery", name)
}

/// Pseudo-random currents (xorshift): barely compressible, so the data written between two
/// flushes is larger than the writer's file buffer and reaches the file in pieces.
fn crash_a_or(step: u32) -> Vec<f64> {
    let mut x = 0x9e37_79b9_7f4a_7c15_u64 ^ u64::from(step);
    (0..300)
        .map(|_| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x >> 11) as f64 / (1u64 << 53) as f64 * 1000.0
        })
        .collect()
}

fn crash_message(step: u32) -> Message {
    let mut t = telemetry(step, T0 + u64::from(step) * 1_000_000, 300);
    t.a_or = crash_a_or(step);
    Message::Telemetry(t)
}

/// The writer child of `sigkill_mid_run_keeps_every_flushed_message` (a no-op in normal runs).
#[test]
fn crash_writer_child() {
    let Ok(dir) = std::env::var(CHILD_ENV) else {
        return;
    };
    let mut cfg = RecorderConfig::new(&dir);
    cfg.flush_interval = None;
    cfg.flush_bytes = None;
    cfg.rotate_bytes = None;
    cfg.chunk_size = 6 * 1024;
    cfg.sync_on_flush = false;
    let h = RecorderHandle::spawn(cfg, 100_000).unwrap();
    println!("FILE {}", h.current_file().unwrap().display());
    for step in 0..20_000u32 {
        let m = crash_message(step);
        assert!(h.record_message(&m, log_time(&m)));
        if (step + 1) % 25 == 0 {
            h.flush().unwrap();
            println!("FLUSHED {}", h.stats().messages_flushed);
        }
        std::thread::sleep(Duration::from_micros(300));
    }
    // Never finish the file: wait to be killed.
    std::thread::sleep(Duration::from_secs(60));
    std::process::abort();
}

#[test]
fn sigkill_mid_run_keeps_every_flushed_message() {
    let dir = scratch("crash");
    let mut child = Command::new(std::env::current_exe().unwrap())
        .args([
            "crash_writer_child",
            "--exact",
            "--nocapture",
            "--test-threads=1",
        ])
        .env(CHILD_ENV, &dir)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let stdout = child.stdout.take().unwrap();
    let mut file = None;
    let mut flushed = Vec::new();
    let mut lines = BufReader::new(stdout).lines();
    while let Some(Ok(line)) = lines.next() {
        // libtest prints "test crash_writer_child ... " in front of the child's first line.
        if let Some(i) = line.find("FILE ") {
            file = Some(PathBuf::from(&line[i + 5..]));
        } else if let Some(n) = line.strip_prefix("FLUSHED ") {
            flushed.push(n.parse::<u64>().unwrap());
            if flushed.len() == 8 {
                // Let it write more than the file buffer holds (so chunks after the last flush
                // reach the file too, the last one possibly cut), then kill it mid-run.
                std::thread::sleep(Duration::from_millis(40));
                break;
            }
        }
    }
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    // The last flush the child reported before it died (more may have completed since).
    let mut last = *flushed.last().expect("the child reported no flush");
    while let Some(Ok(line)) = lines.next() {
        if let Some(n) = line.strip_prefix("FLUSHED ") {
            last = n.parse().unwrap();
        }
    }
    assert_eq!(flushed[..3], [25, 50, 75]);
    let file = file.unwrap();
    assert!(
        !is_finished(&file).unwrap(),
        "the killed writer left a footer?"
    );

    // Our reader takes the unfinished file as it is.
    let mut reader = LogReader::open(&file).unwrap();
    let steps: Vec<u32> = reader
        .by_ref()
        .map(|m| match m.unwrap().decode().unwrap() {
            Message::Telemetry(t) => {
                assert_eq!(Message::Telemetry(t.clone()), crash_message(t.step));
                t.step
            }
            other => panic!("unexpected {other:?}"),
        })
        .collect();
    let tail = reader.tail().clone();
    eprintln!(
        "killed writer: {last} flushed, {} read back, tail {:?}",
        steps.len(),
        tail.reason
    );
    assert!(!tail.finished && !tail.data_end);
    assert!(
        steps.len() as u64 >= last,
        "{} read, {last} flushed",
        steps.len()
    );
    assert_eq!(steps, (0..steps.len() as u32).collect::<Vec<_>>());

    // recover(): a finished copy beside it, the original untouched.
    let len_before = std::fs::metadata(&file).unwrap().len();
    let rep = recover(&file).unwrap();
    assert_eq!(rep.messages, steps.len() as u64);
    assert!(!rep.was_finished);
    assert_eq!(rep.truncated, tail.truncated_at.is_some());
    assert_eq!(rep.corrupt_records, 0, "{:?}", rep.errors);
    assert_eq!(rep.channels, 5);
    assert!(rep.output.to_string_lossy().ends_with(".recovered.mcap"));
    assert!(is_finished(&rep.output).unwrap());
    assert_eq!(std::fs::metadata(&file).unwrap().len(), len_before);
    let mut rr = read_log(&rep.output).unwrap();
    let recovered: Vec<_> = rr.by_ref().map(|m| m.unwrap()).collect();
    assert!(rr.tail().finished);
    assert_eq!(recovered.len(), steps.len());
    assert_eq!(
        recovered.iter().map(|m| m.sequence).collect::<Vec<_>>(),
        (1..=steps.len() as u32).collect::<Vec<_>>()
    );
    assert!(
        rr.metadata()
            .iter()
            .any(|(n, _)| n == "gridsentry.recovery")
    );
    python_check(
        std::slice::from_ref(&rep.output),
        json!({
            "min_counts": {topics::TELEMETRY: last},
            "counts": {topics::TELEMETRY: steps.len()},
            "consecutive": {topics::TELEMETRY: "step"},
            "sequences": true,
            "fields": [{"topic": topics::TELEMETRY, "index": 7, "field": "a_or[199]",
                        "value": crash_a_or(7)[199], "tol": 0.0}],
        }),
    );

    // recover_dir(): the unfinished file is replaced by its recovered copy, the original kept.
    let d = recover_dir(&dir).unwrap();
    assert_eq!(d.recovered.len(), 1, "{d:?}");
    assert_eq!(d.finished, 1); // the .recovered.mcap
    assert!(d.failed.is_empty());
    let kept = d.recovered[0].original_kept.clone().unwrap();
    assert!(kept.to_string_lossy().ends_with(".mcap.unfinished"));
    assert_eq!(std::fs::metadata(&kept).unwrap().len(), len_before);
    assert!(is_finished(&file).unwrap());
    assert_eq!(read_log(&file).unwrap().count(), steps.len());
    // Idempotent: nothing left to do.
    let again = recover_dir(&dir).unwrap();
    assert!(again.recovered.is_empty() && again.failed.is_empty());
    assert_eq!(again.finished, 2);
}

fn finished_log(dir: &Path) -> PathBuf {
    let mut cfg = RecorderConfig::new(dir);
    cfg.chunk_size = 2 * 1024;
    cfg.flush_bytes = Some(4 * 1024);
    cfg.sync_on_flush = false;
    let mut rec = Recorder::create(cfg).unwrap();
    for step in 0..60u32 {
        let m = Message::Telemetry(telemetry(step, T0 + 1_000_000 * u64::from(step), 8));
        rec.write_message(&m, log_time(&m)).unwrap();
    }
    rec.finish().unwrap().remove(0)
}

#[test]
fn bad_input_gives_clear_errors_and_partial_recovery() {
    let dir = scratch("bad_input");

    let not_mcap = dir.join("notes.mcap");
    std::fs::write(&not_mcap, b"PK\x03\x04 this is a zip file, not a log").unwrap();
    let e = read_log(&not_mcap).err().unwrap();
    assert!(matches!(e, RecordError::NotMcap { .. }), "{e}");
    let msg = e.to_string();
    assert!(
        msg.contains("notes.mcap")
            && msg.contains("not an MCAP file")
            && msg.contains("50 4b 03 04"),
        "{msg}"
    );
    assert!(matches!(
        recover(&not_mcap),
        Err(RecordError::NotMcap { .. })
    ));
    assert!(summarize(&not_mcap).is_err());

    let empty = dir.join("empty.mcap");
    std::fs::write(&empty, b"").unwrap();
    let e = read_log(&empty).err().unwrap();
    assert!(
        matches!(e, RecordError::Empty { .. }) && e.to_string().contains("empty.mcap"),
        "{e}"
    );

    let magic_only = dir.join("magic.mcap");
    std::fs::write(&magic_only, mcap::MAGIC).unwrap();
    let e = read_log(&magic_only).err().unwrap();
    assert!(matches!(e, RecordError::Corrupt { offset: 8, .. }), "{e}");

    let short = dir.join("short.mcap");
    std::fs::write(&short, &mcap::MAGIC[..5]).unwrap();
    let e = read_log(&short).err().unwrap();
    assert!(
        e.to_string().contains("cut off inside the MCAP magic"),
        "{e}"
    );

    let other_profile = dir.join("other.mcap");
    {
        let mut w = mcap::WriteOptions::new()
            .profile("x-custom")
            .create(std::io::BufWriter::new(
                std::fs::File::create(&other_profile).unwrap(),
            ))
            .unwrap();
        w.finish().unwrap();
    }
    let e = read_log(&other_profile).err().unwrap();
    assert!(
        matches!(&e, RecordError::WrongProfile { found, .. } if found == "x-custom"),
        "{e}"
    );

    // Truncated at many points: never a panic; what is read grows with the length; an
    // unreadable start is an error, anything after the header reads (and recovers) partially.
    let src_dir = scratch("bad_input_src");
    let good = finished_log(&src_dir);
    let bytes = std::fs::read(&good).unwrap();
    let total = read_log(&good).unwrap().count();
    assert_eq!(total, 60);
    let cut = dir.join("cut.mcap");
    let mut prev = 0;
    let mut partial_seen = false;
    let step = (bytes.len() / 97).max(1);
    for len in (0..bytes.len())
        .step_by(step)
        .chain([bytes.len() - 1, bytes.len() - 8])
    {
        std::fs::write(&cut, &bytes[..len]).unwrap();
        match read_log(&cut) {
            Err(e) => {
                assert!(len < 200, "cut at {len}: {e}");
                assert!(e.to_string().contains("cut.mcap"));
            }
            Ok(mut r) => {
                let n = r.by_ref().collect::<Result<Vec<_>, _>>().unwrap().len();
                assert!(
                    n >= prev || len >= bytes.len() - 8,
                    "cut at {len}: {n} < {prev}"
                );
                prev = n;
                assert!(!r.tail().finished, "cut at {len}");
                assert!(r.tail().reason.is_some());
                if n > 0 && n < total {
                    partial_seen = true;
                }
                if len >= bytes.len() - 8 {
                    assert_eq!(n, total);
                }
            }
        }
        assert!(!is_finished(&cut).unwrap());
    }
    assert!(partial_seen);
    // Recovery of a file cut inside a chunk.
    let mid = bytes.len() / 2;
    std::fs::write(&cut, &bytes[..mid]).unwrap();
    let n_mid = read_log(&cut).unwrap().count() as u64;
    let rep = recover(&cut).unwrap();
    assert!(
        rep.truncated && rep.truncated_at.is_some() && rep.bytes_not_read > 0,
        "{rep:?}"
    );
    assert_eq!(rep.messages, n_mid);
    assert!(n_mid > 0 && n_mid < 60);
    python_check(
        std::slice::from_ref(&rep.output),
        json!({"counts": {topics::TELEMETRY: n_mid}, "consecutive": {topics::TELEMETRY: "step"}}),
    );

    // A damaged chunk in the middle: reported with its offset, skipped, the rest still read.
    let offsets: Vec<u64> = {
        let mut v: Vec<u64> = read_log(&good)
            .unwrap()
            .map(|m| m.unwrap().offset)
            .collect();
        v.dedup();
        v
    };
    assert!(offsets.len() >= 4, "{offsets:?}");
    let victim = offsets[offsets.len() / 2];
    let mut damaged = bytes.clone();
    damaged[victim as usize + 9 + 60] ^= 0x5a;
    let bad = dir.join("damaged.mcap");
    std::fs::write(&bad, &damaged).unwrap();
    let mut r = read_log(&bad).unwrap();
    let items: Vec<_> = r.by_ref().collect();
    let errs: Vec<String> = items
        .iter()
        .filter_map(|i| i.as_ref().err().map(|e| e.to_string()))
        .collect();
    assert_eq!(errs.len(), 1, "{errs:?}");
    assert!(
        errs[0].contains(&format!("corrupt data at offset {victim}"))
            && errs[0].contains("damaged.mcap"),
        "{}",
        errs[0]
    );
    let ok = items.iter().filter(|i| i.is_ok()).count();
    assert!(ok > 0 && ok < total);
    assert!(r.tail().finished);
    assert_eq!(r.corrupt_records(), 1);
    let s = summarize(&bad).unwrap();
    assert_eq!(s.read_errors.len(), 1);
    assert_eq!(s.telemetry.messages, ok as u64);
    assert!(inspect::text::summary(&s).contains("read error:"));
    let rep = recover(&bad).unwrap();
    assert_eq!((rep.messages, rep.corrupt_records), (ok as u64, 1));
    assert!(rep.was_finished && !rep.truncated);

    // recover_dir: unrecoverable files are reported and moved aside as `.corrupt` (an
    // old log never stops a start, nor is it met again at the next one).
    let d = recover_dir(&dir).unwrap();
    let failed: Vec<String> = d
        .failed
        .iter()
        .map(|f| f.path.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    for f in ["notes.mcap", "empty.mcap", "magic.mcap", "short.mcap"] {
        assert!(failed.contains(&f.to_string()), "{f} not in {failed:?}");
        assert!(!dir.join(f).exists());
        assert!(dir.join(format!("{f}.corrupt")).exists());
    }
    let again = recover_dir(&dir).unwrap();
    assert!(again.failed.is_empty(), "{again:?}");
}

#[test]
fn recover_dir_completes_an_interrupted_swap() {
    let src_dir = scratch("swap_src");
    let good = finished_log(&src_dir);
    let bytes = std::fs::read(&good).unwrap();
    let dir = scratch("swap");
    // A crash between keeping the original and renaming the copy into place (the rename
    // fallback), and the temp file of a recovery that was interrupted. Cut in the data: the
    // summary section (each schema's text again) is more than a quarter of this small log.
    let kept = dir.join("a.mcap.unfinished");
    std::fs::write(&kept, &bytes[..bytes.len() / 2]).unwrap();
    std::fs::write(dir.join("b.mcap.recover-tmp"), b"half a copy").unwrap();
    let d = recover_dir(&dir).unwrap();
    assert_eq!(d.stale_temps_removed, 1);
    assert_eq!(d.recovered.len(), 1, "{d:?}");
    let r = &d.recovered[0];
    assert_eq!(r.output, dir.join("a.mcap"));
    assert_eq!(r.original_kept.as_deref(), Some(kept.as_path()));
    assert!(r.messages > 0 && r.messages < 60 && r.truncated, "{r:?}");
    assert!(is_finished(&dir.join("a.mcap")).unwrap());
    assert!(kept.exists() && !dir.join("b.mcap.recover-tmp").exists());
    let again = recover_dir(&dir).unwrap();
    assert_eq!((again.recovered.len(), again.finished), (0, 1));
}
