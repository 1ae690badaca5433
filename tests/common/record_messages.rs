//! The message fixtures of the MCAP recorder tests (`tests/record_mcap.rs`,
//! `tests/record_recovery.rs`): one short episode of every message type on a 4-substation grid,
//! with the checker that reads their logs back with `mcap` + `mcap-ros2-support` and `rosbags`.

use std::path::PathBuf;

use gridsentry::msgs::{
    Candidate, GridAction, GridEvent, GridInfo, GridTelemetry, Message, NodeStatus, Recommendation,
    Time, Topic, action_kind, event_kind, reason,
};

pub const T0: u64 = 1_700_000_000_000_000_000;
pub const N_LINE: usize = 6;

/// Runs the Python checker on `logs`; panics with its stderr unless it exits 0.
pub fn python_check(logs: &[PathBuf], expect: serde_json::Value) -> serde_json::Value {
    let out = super::check_mcap_log(logs, &expect);
    assert!(
        out.status.success(),
        "check_mcap_log.py failed ({}):\n{}{}",
        out.status,
        String::from_utf8_lossy(&out.stderr),
        String::from_utf8_lossy(&out.stdout)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

pub fn stamp(ns: u64) -> Time {
    Time::from_nanos(ns)
}

pub fn grid_info(ns: u64) -> GridInfo {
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

pub fn telemetry(step: u32, ns: u64, n_line: usize) -> GridTelemetry {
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

pub fn action(kind: u8, index: i32, description: &str) -> GridAction {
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

pub fn recommendation(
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

pub fn event(kind: u8, step: u32, ns: u64, line: i32, duration: u32, detail: &str) -> GridEvent {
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

pub fn status(ns: u64, received: u64, last_error: &str) -> NodeStatus {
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
pub fn episode() -> Vec<Message> {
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
pub fn log_time(m: &Message) -> u64 {
    m.stamp().nanos() + 250_000
}

pub fn count(msgs: &[Message], t: Topic) -> usize {
    msgs.iter().filter(|m| m.topic() == t).count()
}
