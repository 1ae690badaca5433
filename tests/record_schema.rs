//! Logs written by an older version of the messages (`msgs::schema`): each channel's recorded
//! schema text is read against today's definition. A `Recommendation` channel recorded before
//! `GridAction` gained `set_storage` and `curtail` in the middle is refused by the reader
//! (`read_log`'s decode, `read_contract_messages` for `replay` and the console, `summarize` for
//! `inspect`), naming the topic, the type and the first differing field; a `GridTelemetry` /
//! `GridInfo` channel recorded before fields were appended at their end decodes with those
//! fields empty (msgs/README.md). The old logs are written here with the `mcap` crate, old
//! schema text and old payload layout.

mod common;

use std::path::Path;

use gridsentry::msgs::{
    GridInfo, GridTelemetry, Message, RosMessage, Time, Topic, from_cdr, to_cdr, topics,
};
use gridsentry::record::{
    PROFILE, RecordError, channel_metadata, read_contract_messages, read_log, summarize,
};
use serde::Serialize;

/// `text` without the lines declaring `fields` (and the comment lines just above them).
fn without_fields(text: &str, fields: &[&str]) -> String {
    let lines: Vec<&str> = text.lines().collect();
    let mut keep = vec![true; lines.len()];
    for (k, l) in lines.iter().enumerate() {
        if fields
            .iter()
            .any(|f| l.split_whitespace().nth(1) == Some(f))
        {
            keep[k] = false;
            let mut j = k;
            while j > 0 && lines[j - 1].starts_with('#') {
                j -= 1;
                keep[j] = false;
            }
        }
    }
    let mut out: String = lines
        .iter()
        .zip(&keep)
        .filter(|(_, k)| **k)
        .map(|(l, _)| format!("{l}\n"))
        .collect();
    if !text.ends_with('\n') {
        out.pop();
    }
    assert_ne!(out, text, "{fields:?} not found");
    out
}

/// A log with one channel per (topic, schema text), each with its payloads.
fn write_log(path: &Path, channels: &[(Topic, String, Vec<Vec<u8>>)]) {
    let file = std::fs::File::create(path).expect("create");
    let mut w = mcap::WriteOptions::new()
        .profile(PROFILE)
        .create(std::io::BufWriter::new(file))
        .expect("writer");
    for (topic, schema, payloads) in channels {
        let sid = w
            .add_schema(&topic.ros_type(), "ros2msg", schema.as_bytes())
            .expect("schema");
        let cid = w
            .add_channel(sid, topic.ros_name(), "cdr", &channel_metadata(*topic))
            .expect("channel");
        for (k, p) in payloads.iter().enumerate() {
            let header = mcap::records::MessageHeader {
                channel_id: cid,
                sequence: k as u32 + 1,
                log_time: 1_000 + k as u64,
                publish_time: 1_000 + k as u64,
            };
            w.write_to_known_channel(&header, p).expect("message");
        }
    }
    w.finish().expect("finish");
}

/// `GridAction` before `set_storage` and `curtail` (inserted before `grid2op_json`).
#[derive(Serialize)]
struct OldGridAction {
    kind: u8,
    table_index: i32,
    description: String,
    set_bus: Vec<i32>,
    set_line_status: Vec<i32>,
    redispatch: Vec<f64>,
    grid2op_json: String,
}

#[derive(Serialize)]
struct OldRecommendation {
    stamp: Time,
    grid_id: String,
    telemetry_seq: u64,
    step: u32,
    model_id: String,
    action: OldGridAction,
    reason: u8,
    current_max_rho: f64,
    simulated_max_rho: f64,
    value: f32,
    candidates: Vec<()>,
    latency_us: u64,
    inference_us: u64,
    simulation_us: u64,
}

fn old_recommendation() -> Vec<u8> {
    to_cdr(&OldRecommendation {
        stamp: Time { sec: 1, nanosec: 2 },
        grid_id: "l2rpn_case14_sandbox".into(),
        telemetry_seq: 7,
        step: 7,
        model_id: "greedy".into(),
        action: OldGridAction {
            kind: 3,
            table_index: 12,
            description: "redispatch gen 1 +5 MW".into(),
            set_bus: vec![],
            set_line_status: vec![],
            redispatch: vec![0.0, 5.0],
            grid2op_json: "{\"redispatch\":[[1,5.0]]}".into(),
        },
        reason: 1,
        current_max_rho: 0.9,
        simulated_max_rho: 0.8,
        value: 0.5,
        candidates: vec![],
        latency_us: 100,
        inference_us: 50,
        simulation_us: 40,
    })
    .expect("encode")
}

#[test]
fn a_channel_whose_schema_changed_in_the_middle_is_refused_naming_the_field() {
    let dir = common::scratch("record_schema", "middle");
    let path = dir.join("old.mcap");
    let old_schema = without_fields(
        &gridsentry::msgs::Recommendation::schema(),
        &["set_storage", "curtail"],
    );
    write_log(
        &path,
        &[(
            Topic::Recommendation,
            old_schema,
            vec![old_recommendation()],
        )],
    );
    // The message's bytes alone do not say it is old: today's decoder would read the old
    // grid2op_json string's length as set_storage's and go astray.
    let want = format!(
        "topic {} (gridsentry_msgs/msg/Recommendation): the log's schema differs from this \
         version's: field action.set_storage is `string action.grid2op_json` in the log, \
         `float64[] action.set_storage` in this version",
        topics::RECOMMENDATION
    );
    let m = read_log(&path)
        .expect("a log")
        .next()
        .expect("a message")
        .expect("readable");
    let e = m.decode().expect_err("refused").to_string();
    assert!(e.starts_with(&want), "{e}");

    // replay and the console's log replay stop with the error, naming the file.
    let e = read_contract_messages(&path).expect_err("refused");
    assert!(matches!(e, RecordError::Schema { .. }), "{e:?}");
    let e = e.to_string();
    assert!(e.contains("old.mcap") && e.contains(&want), "{e}");

    // inspect shows the channel, its message, and why it is not decoded.
    let s = summarize(&path).expect("summary");
    let ch = s
        .channels
        .iter()
        .find(|c| c.topic == topics::RECOMMENDATION)
        .expect("the channel");
    assert_eq!((ch.messages, ch.decode_errors), (1, 1));
    assert!(
        ch.schema_error
            .as_deref()
            .is_some_and(|e| e.starts_with(&want)),
        "{ch:?}"
    );
}

#[test]
fn a_channel_recorded_before_fields_were_appended_decodes_them_empty() {
    let dir = common::scratch("record_schema", "appended");
    let path = dir.join("old.mcap");
    let t = GridTelemetry {
        grid_id: "l2rpn_wcci_2022_dev".into(),
        seq: 3,
        step: 3,
        a_or: vec![1.0, 2.0],
        gen_p: vec![10.0, 20.0, 30.0],
        storage_charge: vec![4.0],
        curtailment_limit: vec![1.0, 0.5, 1.0],
        ..Default::default()
    };
    let today = to_cdr(&t).expect("encode");
    // The old payload is today's without the appended fields' bytes: two empty sequences
    // (4 bytes each, already aligned after a sequence of f64).
    let old_telemetry = today[..today.len() - 8].to_vec();
    // GridInfo before n_storage and gen_renewable: a u32 and an empty sequence, 8 bytes.
    let info = GridInfo {
        grid_id: "l2rpn_wcci_2022_dev".into(),
        n_gen: 3,
        gen_redispatchable: vec![true, false, true],
        attackable_lines: vec![4, 9],
        n_storage: 0,
        ..Default::default()
    };
    let today_info = to_cdr(&info).expect("encode");
    let old_info = today_info[..today_info.len() - 8].to_vec();
    write_log(
        &path,
        &[
            (
                Topic::Telemetry,
                without_fields(&GridTelemetry::schema(), &["curtailment_mw", "gen_p_delta"]),
                vec![old_telemetry.clone()],
            ),
            (
                Topic::GridInfo,
                without_fields(&GridInfo::schema(), &["n_storage", "gen_renewable"]),
                vec![old_info.clone()],
            ),
        ],
    );
    // Without the check, today's decoder refuses the old payloads (it runs out of bytes).
    assert!(from_cdr::<GridTelemetry>(&old_telemetry).is_err());
    assert!(from_cdr::<GridInfo>(&old_info).is_err());

    let got: Vec<Message> = read_log(&path)
        .expect("a log")
        .map(|m| m.expect("readable").decode().expect("decodes"))
        .collect();
    assert_eq!(
        got,
        vec![
            Message::Telemetry(t.clone()),
            Message::GridInfo(info.clone())
        ]
    );
    let log = read_contract_messages(&path).expect("replays");
    assert_eq!(log.undecodable, 0);
    assert_eq!(log.messages.len(), 2);
    let s = summarize(&path).expect("summary");
    assert!(s.channels.iter().all(|c| c.schema_error.is_none()));
}

/// A contract topic whose channel carries a schema of another type is not checked against
/// today's definition, so `replay`'s reader must not decode it as today's either, even where the
/// bytes would parse (here today's layout): its messages are counted undecodable, as `decode`
/// refuses them.
#[test]
fn a_contract_topic_recorded_under_another_schema_name_is_not_replayed() {
    let dir = common::scratch("record_schema", "renamed");
    let path = dir.join("renamed.mcap");
    let file = std::fs::File::create(&path).expect("create");
    let mut w = mcap::WriteOptions::new()
        .profile(PROFILE)
        .create(std::io::BufWriter::new(file))
        .expect("writer");
    let schema = gridsentry::msgs::Recommendation::schema();
    let sid = w
        .add_schema(
            "legacy_msgs/msg/Recommendation",
            "ros2msg",
            schema.as_bytes(),
        )
        .expect("schema");
    let cid = w
        .add_channel(
            sid,
            Topic::Recommendation.ros_name(),
            "cdr",
            &channel_metadata(Topic::Recommendation),
        )
        .expect("channel");
    let header = mcap::records::MessageHeader {
        channel_id: cid,
        sequence: 1,
        log_time: 1_000,
        publish_time: 1_000,
    };
    let payload = to_cdr(&gridsentry::msgs::Recommendation::default()).expect("encode");
    w.write_to_known_channel(&header, &payload)
        .expect("message");
    w.finish().expect("finish");

    let log = read_contract_messages(&path).expect("a log");
    assert!(log.messages.is_empty(), "{:?}", log.messages);
    assert_eq!(log.undecodable, 1);
}
