//! The MCAP recorder, reader, recovery and summaries (`src/record`), held to independent
//! readers: every message of the logs written here is decoded by `mcap` + `mcap-ros2-support`
//! and by `rosbags` (`tools/tests/check_mcap_log.py`, from the project's `.venv`).
//!
//! Crash safety: the test binary re-runs itself as a writer child (`crash_writer_child`, active
//! only with `GRIDSENTRY_RECORD_CRASH_CHILD` set), which reports each completed flush on
//! stdout; the parent SIGKILLs it mid-run and checks that everything flushed is recovered.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

use gridsentry::cli::inspect;
use gridsentry::msgs::{
    Candidate, GridAction, GridEvent, GridInfo, GridTelemetry, Message, NodeStatus, Recommendation,
    Time, Topic, action_kind, event_kind, reason, topics,
};
use gridsentry::record::{
    LogReader, RecordError, Recorder, RecorderConfig, RecorderHandle, is_finished, read_log,
    recover, recover_dir, summarize,
};
use serde_json::json;

mod common;

const CHILD_ENV: &str = "GRIDSENTRY_RECORD_CRASH_CHILD";
const T0: u64 = 1_700_000_000_000_000_000;
const N_LINE: usize = 6;

fn scratch(name: &str) -> PathBuf {
    common::scratch("record_mcap", name)
}

/// Runs the Python checker on `logs`; panics with its stderr unless it exits 0.
fn python_check(logs: &[PathBuf], expect: serde_json::Value) -> serde_json::Value {
    let out = common::check_mcap_log(logs, &expect);
    assert!(
        out.status.success(),
        "check_mcap_log.py failed ({}):\n{}{}",
        out.status,
        String::from_utf8_lossy(&out.stderr),
        String::from_utf8_lossy(&out.stdout)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

fn stamp(ns: u64) -> Time {
    Time::from_nanos(ns)
}

fn grid_info(ns: u64) -> GridInfo {
    GridInfo {
        stamp: stamp(ns),
        grid_id: "l2rpn_case14_sandbox".into(),
        obs_spec_hash: "obs-3f2a".into(),
        action_table_hash: "act-91bc".into(),
        n_sub: 4,
        n_line: N_LINE as u32,
        n_gen: 2,
        n_load: 3,
        dim_topo: 17,
        sub_names: (0..4).map(|i| format!("sub_{i}")).collect(),
        line_names: ["0_1_0", "0_2_1", "1_2_2", "1_3_3", "2_3_4", "0_3_5"]
            .map(String::from)
            .to_vec(),
        gen_names: vec!["gen_0_0".into(), "gen_1_1".into()],
        load_names: vec!["load_1_0".into(), "load_2_1".into(), "load_3_2".into()],
        line_or_sub: vec![0, 0, 1, 1, 2, 0],
        line_ex_sub: vec![1, 2, 2, 3, 3, 3],
        gen_sub: vec![0, 1],
        load_sub: vec![1, 2, 3],
        line_or_pos: vec![0, 1, 0, 1, 0, 2],
        line_ex_pos: vec![2, 1, 2, 0, 1, 2],
        gen_pos: vec![3, 3],
        load_pos: vec![4, 3, 3],
        thermal_limits: vec![541.0, 450.0, 375.0, 636.0, 175.0, 285.0],
        gen_pmin: vec![0.0, 0.0],
        gen_pmax: vec![140.0, 120.0],
        gen_max_ramp_up: vec![5.0, 10.0],
        gen_max_ramp_down: vec![5.0, 10.0],
        gen_redispatchable: vec![true, false],
        attackable_lines: vec![1, 2, 4],
        n_storage: 1,
        gen_renewable: vec![false, true],
    }
}

fn telemetry(step: u32, ns: u64, n_line: usize) -> GridTelemetry {
    let s = f64::from(step);
    let a_or: Vec<f64> = (0..n_line)
        .map(|l| 100.0 + 13.25 * l as f64 + 1.5 * s)
        .collect();
    let out = if step >= 4 { Some(2) } else { None };
    GridTelemetry {
        stamp: stamp(ns),
        grid_id: "l2rpn_case14_sandbox".into(),
        seq: u64::from(step),
        scenario: "0001".into(),
        step,
        a_or: a_or
            .iter()
            .enumerate()
            .map(|(l, a)| if Some(l) == out { 0.0 } else { *a })
            .collect(),
        p_or: (0..n_line).map(|l| 40.0 - l as f64 + 0.1 * s).collect(),
        q_or: (0..n_line).map(|l| -3.0 + 0.5 * l as f64).collect(),
        v_or: vec![142.1; n_line],
        a_ex: a_or.iter().map(|a| a * 0.99).collect(),
        p_ex: (0..n_line).map(|l| -39.5 + l as f64).collect(),
        line_status: (0..n_line).map(|l| Some(l) != out).collect(),
        topo_vect: (0..17)
            .map(|i| if i == 5 && step >= 3 { 2 } else { 1 })
            .collect(),
        gen_p: vec![81.4 + s, 79.9],
        gen_q: vec![12.0, -4.25],
        gen_v: vec![142.1, 141.6],
        load_p: vec![21.7, 94.2, 47.8 + 0.5 * s],
        load_q: vec![12.7, 19.0, -3.9],
        actual_dispatch: vec![0.0, 1.5],
        target_dispatch: vec![0.0, 1.5],
        timestep_overflow: vec![0, 0, 1, 0, 0, 0][..n_line.min(6)].to_vec(),
        time_before_cooldown_line: vec![0; n_line],
        time_before_cooldown_sub: vec![0, 0, 3, 0],
        time_next_maintenance: vec![-1; n_line],
        duration_next_maintenance: vec![0; n_line],
        load_p_forecast: vec![21.9, 94.0, 48.1],
        load_q_forecast: vec![12.8, 19.1, -3.8],
        gen_p_forecast: vec![82.0, 80.0],
        gen_v_forecast: vec![142.1, 141.6],
        storage_charge: vec![3.5],
        storage_power: vec![-1.25],
        curtailment_limit: vec![1.0, 0.5],
        curtailment_mw: vec![0.0, 12.5],
        gen_p_delta: vec![-0.75, 0.0],
    }
}

fn action(kind: u8, index: i32, description: &str) -> GridAction {
    GridAction {
        kind,
        table_index: index,
        description: description.into(),
        set_bus: if kind == action_kind::TOPOLOGY {
            vec![0, 0, 0, 0, 0, 2, 2, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0]
        } else {
            vec![]
        },
        set_line_status: if kind == action_kind::RECONNECT {
            vec![0, 0, 1, 0, 0, 0]
        } else {
            vec![]
        },
        redispatch: vec![],
        set_storage: vec![],
        curtail: vec![],
        grid2op_json: if kind == action_kind::DO_NOTHING {
            "{}".into()
        } else {
            format!("{{\"table_index\": {index}}}")
        },
    }
}

fn recommendation(
    step: u32,
    ns: u64,
    reason_: u8,
    act: GridAction,
    n_cand: usize,
) -> Recommendation {
    let candidates = (0..n_cand)
        .map(|k| Candidate {
            action: if k == 0 {
                act.clone()
            } else {
                action(
                    action_kind::TOPOLOGY,
                    40 + k as i32,
                    &format!("sub 1 split #{k}"),
                )
            },
            probability: 0.625 / (k as f32 + 1.0),
            simulated_max_rho: 0.81 + 0.07 * k as f64,
            simulated_game_over: k == 2,
            simulated_exception: String::new(),
        })
        .collect();
    Recommendation {
        stamp: stamp(ns),
        grid_id: "l2rpn_case14_sandbox".into(),
        telemetry_seq: u64::from(step),
        step,
        model_id: "gtrxl-case14-v3".into(),
        action: act,
        reason: reason_,
        current_max_rho: 0.97,
        simulated_max_rho: 0.81,
        value: 12.5,
        candidates,
        latency_us: 1800 + u64::from(step) * 10,
        inference_us: 350,
        simulation_us: 1200,
    }
}

fn event(kind: u8, step: u32, ns: u64, line: i32, duration: u32, detail: &str) -> GridEvent {
    GridEvent {
        stamp: stamp(ns),
        grid_id: "l2rpn_case14_sandbox".into(),
        kind,
        scenario: "0001".into(),
        step,
        line,
        duration,
        detail: detail.into(),
    }
}

fn status(ns: u64, received: u64, last_error: &str) -> NodeStatus {
    NodeStatus {
        stamp: stamp(ns),
        node: "gridsentry_daemon".into(),
        state: "running".into(),
        uptime_ms: 4000 + received,
        received,
        rejected: 1,
        published: received - 1,
        dropped: 0,
        latency_p50_us: 1750.0,
        latency_p99_us: 2400.5,
        latency_max_us: 3100.0,
        reject_reasons: vec!["stale telemetry".into()],
        last_error: last_error.into(),
    }
}

/// A short episode with every message type, in log order.
fn episode() -> Vec<Message> {
    let mut v = Vec::new();
    let mut ns = T0;
    let mut tick = || {
        ns += 1_000_000;
        ns
    };
    v.push(Message::GridInfo(grid_info(tick())));
    v.push(Message::Event(event(
        event_kind::SCENARIO_START,
        0,
        tick(),
        -1,
        0,
        "chronic 0001",
    )));
    let adversary_trip = |step, stamp, line| {
        Message::Event(event(
            event_kind::ADVERSARY_TRIP,
            step,
            stamp,
            line,
            12,
            "learned adversary",
        ))
    };
    for step in 0..6u32 {
        v.push(Message::Telemetry(telemetry(step, tick(), N_LINE)));
        match step {
            1 => v.push(Message::Recommendation(recommendation(
                step,
                tick(),
                reason::SAFE,
                action(action_kind::DO_NOTHING, 0, "do nothing"),
                1,
            ))),
            2 => {
                v.push(adversary_trip(2, tick(), 2));
                v.push(Message::Recommendation(recommendation(
                    step,
                    tick(),
                    reason::POLICY,
                    action(
                        action_kind::TOPOLOGY,
                        17,
                        "sub 1: busbar 2 for gen_1_1, load_1_0",
                    ),
                    2,
                )));
            }
            3 => {
                v.push(Message::Event(event(
                    event_kind::PROTECTION_TRIP,
                    3,
                    tick(),
                    1,
                    3,
                    "overflow 2 steps",
                )));
                v.push(Message::Status(status(tick(), 4, "")));
            }
            4 => {
                v.push(adversary_trip(4, tick(), 4));
                v.push(Message::Recommendation(recommendation(
                    step,
                    tick(),
                    reason::RECONNECT,
                    action(action_kind::RECONNECT, 120, "reconnect 1_2_2"),
                    3,
                )));
            }
            5 => {
                v.push(Message::Event(event(
                    event_kind::GAME_OVER,
                    5,
                    tick(),
                    -1,
                    0,
                    "islanded load_3_2",
                )));
                v.push(Message::Event(event(
                    event_kind::SCENARIO_END,
                    5,
                    tick(),
                    -1,
                    0,
                    "",
                )));
                v.push(Message::Status(status(
                    tick(),
                    6,
                    "simulation diverged at step 5",
                )));
            }
            _ => {}
        }
    }
    v
}

/// Log time of a message: 250 µs after its stamp.
fn log_time(m: &Message) -> u64 {
    m.stamp().nanos() + 250_000
}

fn count(msgs: &[Message], t: Topic) -> usize {
    msgs.iter().filter(|m| m.topic() == t).count()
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
