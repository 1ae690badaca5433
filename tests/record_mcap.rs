//! The MCAP recorder, reader and summaries (`src/record`), held to independent readers: every
//! message of the logs written here is decoded by `mcap` + `mcap-ros2-support` and by `rosbags`
//! (`tools/tests/check_mcap_log.py`, from the project's `.venv`). Crash safety and recovery:
//! `tests/record_recovery.rs`.

use std::path::PathBuf;
use std::time::Duration;

use gridsentry::cli::inspect;
use gridsentry::msgs::{Message, Topic, event_kind, reason, topics};
use gridsentry::record::{
    Recorder, RecorderConfig, RecorderHandle, is_finished, read_log, summarize,
};
use serde_json::json;

mod common;

use common::record_messages::*;

fn scratch(name: &str) -> PathBuf {
    common::scratch("record_mcap", name)
}

#[test]
fn every_message_type_decodes_in_python_and_summarizes() {
    let dir = scratch("all_types");
    let msgs = episode();
    let handle = RecorderHandle::spawn(RecorderConfig::new(&dir), 1024).unwrap();
    let path = handle.current_file().unwrap();
    for m in &msgs {
        assert!(handle.record_message(m, log_time(m)));
    }
    let stats = handle.close().unwrap();
    assert_eq!(stats.written, msgs.len() as u64);
    assert_eq!(stats.messages_flushed, msgs.len() as u64);
    assert_eq!((stats.dropped_full, stats.write_errors), (0, 0));
    assert_eq!(stats.files, vec![path.clone()]);
    let name = path.file_name().unwrap().to_string_lossy().into_owned();
    assert!(
        name.starts_with("gridsentry-") && name.ends_with("-0.mcap"),
        "{name}"
    );
    assert!(is_finished(&path).unwrap());

    // Our reader: every message back, bit for bit, with its times and sequence.
    let mut reader = read_log(&path).unwrap();
    let back: Vec<_> = reader.by_ref().map(|m| m.unwrap()).collect();
    assert!(reader.tail().finished && reader.tail().truncated_at.is_none());
    assert_eq!(reader.channels().len(), 5);
    assert_eq!(back.len(), msgs.len());
    for (m, b) in msgs.iter().zip(&back) {
        assert_eq!(b.topic(), m.topic().ros_name());
        assert_eq!(b.ros_type(), m.topic().ros_type());
        assert_eq!(b.data, m.to_cdr().unwrap());
        assert_eq!(b.publish_time, m.stamp().nanos());
        assert_eq!(b.log_time, log_time(m));
        assert_eq!(&b.decode().unwrap(), m);
    }
    let tele: Vec<u32> = back
        .iter()
        .filter(|b| b.topic() == topics::TELEMETRY)
        .map(|b| b.sequence)
        .collect();
    assert_eq!(tele, (1..=6).collect::<Vec<_>>());

    // The independent readers.
    let t3 = telemetry(3, 0, N_LINE);
    let first_tele = msgs.iter().find(|m| m.topic() == Topic::Telemetry).unwrap();
    let expect = json!({
        "counts": {
            topics::GRID_INFO: count(&msgs, Topic::GridInfo),
            topics::TELEMETRY: count(&msgs, Topic::Telemetry),
            topics::RECOMMENDATION: count(&msgs, Topic::Recommendation),
            topics::EVENTS: count(&msgs, Topic::Events),
            topics::STATUS: count(&msgs, Topic::Status),
        },
        "types": {
            topics::GRID_INFO: "gridsentry_msgs/msg/GridInfo",
            topics::TELEMETRY: "gridsentry_msgs/msg/GridTelemetry",
            topics::RECOMMENDATION: "gridsentry_msgs/msg/Recommendation",
            topics::EVENTS: "gridsentry_msgs/msg/GridEvent",
            topics::STATUS: "gridsentry_msgs/msg/NodeStatus",
        },
        "qos": {
            topics::GRID_INFO: {"durability": "transient_local", "reliability": "reliable", "history": "keep_last", "depth": 1},
            topics::TELEMETRY: {"durability": "volatile", "reliability": "reliable", "history": "keep_last", "depth": 10},
            topics::EVENTS: {"durability": "volatile", "reliability": "reliable", "depth": 10},
        },
        "sequences": true,
        "consecutive": {topics::TELEMETRY: "step"},
        "fields": [
            {"topic": topics::GRID_INFO, "index": 0, "field": "line_names", "value": grid_info(0).line_names},
            {"topic": topics::GRID_INFO, "index": 0, "field": "thermal_limits", "value": grid_info(0).thermal_limits},
            {"topic": topics::GRID_INFO, "index": 0, "field": "n_storage", "value": 1},
            {"topic": topics::GRID_INFO, "index": 0, "field": "gen_renewable", "value": [false, true]},
            {"topic": topics::GRID_INFO, "index": 0, "field": "gen_redispatchable", "value": [true, false]},
            {"topic": topics::TELEMETRY, "index": 3, "field": "a_or", "value": t3.a_or, "tol": 1e-12},
            {"topic": topics::TELEMETRY, "index": 3, "field": "topo_vect[5]", "value": 2},
            {"topic": topics::TELEMETRY, "index": 3, "field": "curtailment_mw", "value": [0.0, 12.5]},
            {"topic": topics::TELEMETRY, "index": 3, "field": "gen_p_delta", "value": [-0.75, 0.0]},
            {"topic": topics::TELEMETRY, "index": 4, "field": "line_status", "value": [true, true, false, true, true, true]},
            {"topic": topics::TELEMETRY, "index": 0, "field": "_publish_time", "value": first_tele.stamp().nanos()},
            {"topic": topics::TELEMETRY, "index": 0, "field": "_log_time", "value": log_time(first_tele)},
            {"topic": topics::TELEMETRY, "index": 0, "field": "stamp.nanosec", "value": first_tele.stamp().nanosec},
            {"topic": topics::RECOMMENDATION, "index": 1, "field": "reason", "value": reason::POLICY},
            {"topic": topics::RECOMMENDATION, "index": 1, "field": "action.description", "value": "sub 1: busbar 2 for gen_1_1, load_1_0"},
            {"topic": topics::RECOMMENDATION, "index": 1, "field": "candidates[1].action.description", "value": "sub 1 split #1"},
            {"topic": topics::RECOMMENDATION, "index": 1, "field": "candidates[1].probability", "value": 0.3125, "tol": 1e-7},
            {"topic": topics::RECOMMENDATION, "index": 2, "field": "candidates[2].simulated_game_over", "value": true},
            {"topic": topics::RECOMMENDATION, "index": 2, "field": "action.set_line_status", "value": [0, 0, 1, 0, 0, 0]},
            {"topic": topics::RECOMMENDATION, "index": 1, "field": "latency_us", "value": 1820},
            {"topic": topics::EVENTS, "index": 1, "field": "kind", "value": event_kind::ADVERSARY_TRIP},
            {"topic": topics::EVENTS, "index": 1, "field": "line", "value": 2},
            {"topic": topics::EVENTS, "index": 1, "field": "duration", "value": 12},
            {"topic": topics::EVENTS, "index": 4, "field": "detail", "value": "islanded load_3_2"},
            {"topic": topics::STATUS, "index": 1, "field": "last_error", "value": "simulation diverged at step 5"},
            {"topic": topics::STATUS, "index": 1, "field": "latency_p99_us", "value": 2400.5},
        ],
    });
    let report = python_check(std::slice::from_ref(&path), expect);
    assert_eq!(report["messages"], msgs.len());

    // The summary.
    let s = summarize(&path).unwrap();
    assert_eq!(s.messages, msgs.len() as u64);
    assert_eq!(s.files.len(), 1);
    assert!(s.files[0].finished);
    assert_eq!(s.channels.len(), 5);
    let ch = |t: &str| s.channels.iter().find(|c| c.topic == t).unwrap();
    assert_eq!(ch(topics::TELEMETRY).messages, 6);
    assert_eq!(
        ch(topics::TELEMETRY).ros_type,
        "gridsentry_msgs/msg/GridTelemetry"
    );
    assert_eq!(ch(topics::EVENTS).messages, 6);
    assert_eq!(s.first_log_ns, Some(log_time(&msgs[0])));
    assert_eq!(s.last_log_ns, Some(log_time(msgs.last().unwrap())));
    assert!((s.span_s - (msgs.len() - 1) as f64 * 1e-3).abs() < 1e-9);
    assert_eq!(s.grid.as_ref().unwrap().n_line, N_LINE as u32);
    assert_eq!(s.telemetry.messages, 6);
    assert_eq!(
        (s.telemetry.first_step, s.telemetry.last_step),
        (Some(0), Some(5))
    );
    assert_eq!(s.telemetry.scenarios, vec!["0001"]);
    assert_eq!(s.telemetry.max_lines_out, 1);
    assert_eq!(s.telemetry.seq_gaps, 0);
    // Max rho: line 4 (175 A limit) at step 5: (100 + 4 * 13.25 + 7.5) / 175.
    let rho = (100.0 + 4.0 * 13.25 + 7.5) / 175.0;
    assert!((s.telemetry.max_rho.unwrap() - rho).abs() < 1e-12);
    assert_eq!(s.telemetry.max_rho_line.as_deref(), Some("2_3_4"));
    let attacks: Vec<_> = s
        .events
        .attacks
        .iter()
        .map(|a| (a.step, a.line, a.duration))
        .collect();
    assert_eq!(attacks, vec![(2, 2, 12), (4, 4, 12)]);
    assert_eq!(s.events.attacks[0].line_name.as_deref(), Some("1_2_2"));
    assert_eq!(s.events.protection_trips.len(), 1);
    assert_eq!(s.events.protection_trips[0].line, 1);
    assert_eq!(s.events.game_overs.len(), 1);
    assert_eq!(s.events.game_overs[0].step, 5);
    assert_eq!(
        (s.events.scenario_starts.len(), s.events.scenario_ends.len()),
        (1, 1)
    );
    assert_eq!(s.events.by_kind["adversary_trip"], 2);
    assert_eq!(s.recommendations.messages, 3);
    assert_eq!(s.recommendations.non_do_nothing, 2);
    for r in ["safe", "policy", "reconnect"] {
        assert_eq!(s.recommendations.by_reason[r], 1, "{r}");
    }
    assert_eq!(s.recommendations.latency_us_max, Some(1840));
    assert_eq!(s.recommendations.models, vec!["gtrxl-case14-v3"]);
    assert_eq!(s.node_status.len(), 1);
    let n = &s.node_status[0];
    assert_eq!((n.messages, n.last.received, n.last.published), (2, 6, 5));
    assert_eq!(n.last.last_error, "simulation diverged at step 5");
    assert!(s.decode_errors.is_empty() && s.read_errors.is_empty());
    assert!(
        s.metadata
            .iter()
            .any(|m| m.name == "gridsentry" && m.entries["file_index"] == "0")
    );

    // CSV: a header and one row per message, quoted where needed.
    let mut streamed = Vec::new();
    assert_eq!(
        inspect::csv::write(&[&path], &mut streamed).unwrap(),
        msgs.len() as u64
    );
    let csv = String::from_utf8(streamed).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines.len(), msgs.len() + 1);
    assert_eq!(
        lines[0],
        "log_time_ns,log_time_utc,topic,type,sequence,step,kind,description"
    );
    assert!(
        lines
            .iter()
            .any(|l| l.contains(",adversary_trip,") && l.contains("line 2 (1_2_2) for 12 steps"))
    );
    assert!(
        lines
            .iter()
            .any(|l| l.contains("\"sub 1: busbar 2 for gen_1_1, load_1_0 (topology)"))
    );
    let mut twice = Vec::new();
    let rows = inspect::csv::write(&[&path, &path], &mut twice).unwrap();
    assert_eq!(rows, 2 * msgs.len() as u64);
    assert_eq!(
        String::from_utf8(twice).unwrap().lines().count(),
        2 * msgs.len() + 1
    );

    // Text and JSON forms.
    let text = inspect::text::summary(&s);
    for needle in [
        "finished",
        "2 attacks, 1 protection trips, 1 game overs",
        "attack ",
        "step 2 line 2 (1_2_2)",
        "recommendations: 3",
        "simulation diverged",
    ] {
        assert!(text.contains(needle), "{needle:?} not in:\n{text}");
    }
    let j: serde_json::Value = serde_json::from_str(&inspect::summary_json(&s)).unwrap();
    assert_eq!(j["events"]["attacks"][1]["line"], 4);
    assert_eq!(j["recommendations"]["by_reason"]["policy"], 1);
}

#[test]
fn rotation_by_size_and_time_gives_complete_files() {
    let dir = scratch("rotation");
    let mut cfg = RecorderConfig::new(&dir);
    cfg.prefix = "rot".into();
    cfg.chunk_size = 4 * 1024;
    cfg.flush_bytes = Some(8 * 1024);
    cfg.rotate_bytes = Some(24 * 1024);
    cfg.sync_on_flush = false;
    cfg.metadata
        .insert("config".into(), "{\"grid\": \"case14\"}".into());
    let mut rec = Recorder::create(cfg).unwrap();
    let gi = Message::GridInfo(grid_info(T0));
    rec.write_message(&gi, log_time(&gi)).unwrap();
    let n = 150u32;
    for step in 0..n {
        let m = Message::Telemetry(telemetry(step, T0 + 1_000_000 * u64::from(step + 1), 20));
        rec.write_message(&m, log_time(&m)).unwrap();
        if step % 50 == 10 {
            let e = Message::Event(event(
                event_kind::ADVERSARY_TRIP,
                step,
                T0 + 1_000_000 * u64::from(step + 1) + 1,
                3,
                12,
                "",
            ));
            rec.write_message(&e, log_time(&e)).unwrap();
        }
    }
    let files = rec.finish().unwrap();
    assert!(files.len() >= 3, "{} files", files.len());
    for (i, f) in files.iter().enumerate() {
        let name = f.file_name().unwrap().to_string_lossy().into_owned();
        assert!(
            name.starts_with("rot-") && name.ends_with(&format!("-{i}.mcap")),
            "{name}"
        );
        assert!(is_finished(f).unwrap(), "{name}");
        assert!(
            std::fs::metadata(f).unwrap().len() < 40 * 1024,
            "{name} too big"
        );
        let mut r = read_log(f).unwrap();
        let k = r.by_ref().collect::<Result<Vec<_>, _>>().unwrap().len();
        assert!(k > 0 && r.tail().finished);
        assert_eq!(r.channels().len(), 5, "channels re-registered in {name}");
        let meta = &r
            .metadata()
            .iter()
            .find(|(n, _)| n == "gridsentry")
            .unwrap()
            .1;
        assert_eq!(meta["file_index"], i.to_string());
        assert_eq!(meta["config"], "{\"grid\": \"case14\"}");
    }
    python_check(
        &files,
        json!({
            "counts": {topics::GRID_INFO: 1, topics::TELEMETRY: n, topics::EVENTS: 3},
            "consecutive": {topics::TELEMETRY: "step"},
            "sequences": true,
        }),
    );
    let s = summarize(&dir).unwrap();
    assert_eq!(s.files.len(), files.len());
    assert_eq!(s.messages, u64::from(n) + 4);
    assert_eq!(s.telemetry.messages, u64::from(n));
    assert_eq!(s.events.attacks.len(), 3);
    assert_eq!(s.events.attacks[0].line_name.as_deref(), Some("1_3_3"));

    // Time-based rotation.
    let dir = scratch("rotation_time");
    let mut cfg = RecorderConfig::new(&dir);
    cfg.rotate_bytes = None;
    cfg.rotate_interval = Some(Duration::from_millis(60));
    cfg.sync_on_flush = false;
    let mut rec = Recorder::create(cfg).unwrap();
    for step in 0..8u32 {
        let m = Message::Telemetry(telemetry(step, T0 + u64::from(step), 4));
        rec.write_message(&m, log_time(&m)).unwrap();
        std::thread::sleep(Duration::from_millis(25));
    }
    let files = rec.finish().unwrap();
    assert!(files.len() >= 2, "{files:?}");
    python_check(
        &files,
        json!({"counts": {topics::TELEMETRY: 8}, "sequences": true}),
    );
}

#[test]
fn background_queue_counts_drops_and_closes() {
    let dir = scratch("drops");
    let mut cfg = RecorderConfig::new(&dir);
    cfg.flush_bytes = Some(1); // flush (and fsync) after every message: a slow consumer
    let h = RecorderHandle::spawn(cfg, 2).unwrap();
    let sender = h.sender();
    let data = Message::Telemetry(telemetry(0, T0, N_LINE))
        .to_cdr()
        .unwrap();
    let offered = 3000;
    let t = std::time::Instant::now();
    for i in 0..offered {
        sender.record(Topic::Telemetry, data.clone(), T0 + i, T0 + i);
    }
    assert!(t.elapsed() < Duration::from_secs(2), "record() blocked");
    let st = h.close().unwrap();
    assert_eq!(st.queued + st.dropped_full, offered);
    assert_eq!(st.written, st.queued);
    assert_eq!(st.messages_flushed, st.written);
    assert!(st.current_file.is_none());
    // After close: refused and counted.
    assert!(!sender.record(Topic::Telemetry, data, T0, T0));
    assert_eq!(sender.stats().dropped_closed, 1);
    let n = read_log(&st.files[0])
        .unwrap()
        .collect::<Result<Vec<_>, _>>()
        .unwrap()
        .len() as u64;
    assert_eq!(n, st.written);
    eprintln!("queued {} dropped {}", st.queued, st.dropped_full);
}
