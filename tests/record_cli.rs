//! The log commands as a user runs them: `gridsentry recover` makes a SIGKILLed recording
//! readable by the `mcap` Python reader and rosbags without starting a node; `gridsentry inspect
//! --csv LOG | head -1` ends quietly with success.

use std::path::{Path, PathBuf};
use std::process::Command;

use gridsentry::msgs::{GridTelemetry, Message, Time};
use gridsentry::record::{Recorder, RecorderConfig};

mod common;

fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_gridsentry")
}

fn scratch(name: &str) -> PathBuf {
    common::scratch("record_cli", name)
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

fn json(cmd: &mut Command) -> (bool, serde_json::Value) {
    let out = cmd.output().unwrap();
    let v = serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!(
            "{cmd:?}: {e}\n{}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        )
    });
    (out.status.success(), v)
}

/// tools/tests/check_mcap_log.py (mcap `make_reader` + mcap-ros2-support, and rosbags) on `log`.
fn python_check(log: &Path, expect: &serde_json::Value) -> std::process::Output {
    common::check_mcap_log(&[log], expect)
}

#[test]
fn recover_makes_a_sigkilled_recording_readable_by_mcap_and_rosbags() {
    let dir = scratch("sigkill");
    let log = common::sigkilled_demo_log(&dir);
    let killed = std::fs::read(&log).unwrap();

    // As the kill left it, the indexed mcap reader does not take it.
    let before = python_check(&log, &serde_json::json!({}));
    assert!(!before.status.success(), "{before:?}");

    let (ok, rep) = json(Command::new(bin()).arg("recover").arg(&dir).arg("--json"));
    assert!(ok, "{rep}");
    let recovered = rep["recovered"].as_array().unwrap();
    assert_eq!(recovered.len(), 1, "{rep}");
    let r = &recovered[0];
    assert_eq!(r["output"], log.to_string_lossy().as_ref(), "{rep}");
    let messages = r["messages"].as_u64().unwrap();
    assert!(messages > 0 && r["channels"] == 5, "{rep}");
    assert!(
        r["bytes_not_read"].is_u64() && r["bytes_skipped"] == 0,
        "{rep}"
    );
    let kept = PathBuf::from(r["original_kept"].as_str().unwrap());
    assert_eq!(std::fs::read(&kept).unwrap(), killed);

    // Now both Python readers decode every message, channel by channel as inspect counts them.
    let (ok, summary) = json(Command::new(bin()).arg("inspect").arg(&log).arg("--json"));
    assert!(ok && summary["files"][0]["finished"] == true, "{summary}");
    let counts: serde_json::Map<String, serde_json::Value> = summary["channels"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| {
            (
                c["topic"].as_str().unwrap().to_string(),
                c["messages"].clone(),
            )
        })
        .collect();
    let total: u64 = counts.values().filter_map(|v| v.as_u64()).sum();
    assert_eq!(total, messages);
    let after = python_check(
        &log,
        &serde_json::json!({ "counts": counts, "sequences": true }),
    );
    assert!(
        after.status.success(),
        "{}{}",
        String::from_utf8_lossy(&after.stdout),
        String::from_utf8_lossy(&after.stderr)
    );

    // Again: nothing left to do, success. The text form says so.
    let out = Command::new(bin())
        .arg("recover")
        .arg(&dir)
        .output()
        .unwrap();
    assert!(out.status.success());
    assert!(
        String::from_utf8_lossy(&out.stdout).contains("0 recovered, 1 already finished"),
        "{out:?}"
    );

    // One file, into --output: the input untouched; the text names what was recovered.
    let copy = dir.join("copy.mcap");
    let out = Command::new(bin())
        .arg("recover")
        .arg(&kept)
        .arg("--output")
        .arg(&copy)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{out:?}");
    assert!(
        text.contains(&format!(
            "recovered {}: {messages} messages on 5 channels",
            copy.display()
        )),
        "{text}"
    );
    assert_eq!(std::fs::read(&kept).unwrap(), killed);
    assert!(
        python_check(&copy, &serde_json::json!({ "counts": counts }))
            .status
            .success()
    );

    // Nothing could be done: a file that is not a log is an error naming it, exit 1.
    let junk = scratch("sigkill_junk").join("junk.mcap");
    std::fs::write(&junk, b"not a log").unwrap();
    let out = Command::new(bin())
        .arg("recover")
        .arg(&junk)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1), "{out:?}");
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("junk.mcap: not an MCAP file"),
        "{out:?}"
    );
    // In a directory the same file is moved aside, and as nothing was recovered: exit 1.
    let (ok, rep) = json(
        Command::new(bin())
            .arg("recover")
            .arg(junk.parent().unwrap())
            .arg("--json"),
    );
    assert!(!ok, "{rep}");
    assert_eq!(
        rep["failed"][0]["moved_to"],
        format!("{}.corrupt", junk.display()),
        "{rep}"
    );
}
