//! The log commands as a user runs them (issue 30): `gridsentry inspect --csv LOG | head -1`
//! ends quietly with success (defect 13).

use std::path::{Path, PathBuf};
use std::process::Command;

use gridsentry::msgs::{GridTelemetry, Message, Time};
use gridsentry::record::{Recorder, RecorderConfig};

fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_gridsentry")
}

fn scratch(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join("record_cli")
        .join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A finished log of `n` telemetry messages (its CSV is far larger than a pipe's buffer).
fn telemetry_log(dir: &Path, n: u32) -> PathBuf {
    let mut cfg = RecorderConfig::new(dir);
    cfg.sync_on_flush = false;
    let mut rec = Recorder::create(cfg).unwrap();
    for step in 0..n {
        let ns = 1_700_000_000_000_000_000 + u64::from(step) * 5_000_000;
        let t = Message::Telemetry(GridTelemetry {
            stamp: Time::from_nanos(ns),
            scenario: "0001".into(),
            step,
            seq: u64::from(step),
            ..GridTelemetry::default()
        });
        rec.write_message(&t, ns).unwrap();
    }
    rec.finish().unwrap().remove(0)
}

#[test]
fn inspect_csv_into_a_closed_pipe_exits_quietly() {
    let log = telemetry_log(&scratch("csv_pipe"), 20_000);
    // As a shell runs it; pipefail makes the pipeline's status inspect's.
    let out = Command::new("bash")
        .arg("-c")
        .arg(r#"set -o pipefail; "$0" inspect --csv "$1" | head -1"#)
        .arg(bin())
        .arg(&log)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{:?}: {stderr}", out.status);
    assert!(stderr.is_empty(), "{stderr}");
    assert_eq!(
        String::from_utf8_lossy(&out.stdout),
        "log_time_ns,log_time_utc,topic,type,sequence,step,kind,description\n"
    );
    // The whole CSV, for comparison: every message, then the same header.
    let full = Command::new(bin())
        .args(["inspect", "--csv"])
        .arg(&log)
        .output()
        .unwrap();
    assert!(full.status.success());
    assert_eq!(
        String::from_utf8_lossy(&full.stdout).lines().count(),
        20_001
    );
    // An output that cannot be written for another reason is still an error.
    let out = Command::new("bash")
        .arg("-c")
        .arg(r#""$0" inspect --csv "$1" > /dev/full"#)
        .arg(bin())
        .arg(&log)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1), "{out:?}");
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("No space left on device"),
        "{out:?}"
    );
}
