//! The shared side of the ROS 2 transport tests (`tests/transport_ros2*.rs`): a DDS domain
//! and tag per test and process, realistic deterministic messages, transports started
//! loopback-only, and waiting for matching and a probe before the messages a test checks.

use std::time::{Duration, Instant};

use gridsentry::msgs::{
    Candidate, GridAction, GridInfo, GridTelemetry, Message, Recommendation, Time, Topic,
    action_kind, reason,
};
use gridsentry::transport::ros2::{Ros2Options, Ros2Transport};
use gridsentry::transport::{Inbound, Transport};
use tokio::sync::mpsc;

pub const TEST_CAP: Duration = Duration::from_secs(30);
pub const MATCH_TIMEOUT: Duration = Duration::from_secs(15);
pub const PROBE: &str = "probe";
pub const N_LINE: usize = 20;
pub const N_GEN: usize = 6;
pub const N_LOAD: usize = 11;
pub const N_SUB: usize = 14;
pub const DIM_TOPO: usize = 2 * N_LINE + N_GEN + N_LOAD;

/// A domain per test (slot 0..7) and per process, in 100..212.
pub fn test_domain(slot: u16) -> u16 {
    assert!(slot < 7);
    100 + (std::process::id() % 16) as u16 * 7 + slot
}

/// A tag that tells this run's messages from anything else on the domain.
pub fn run_tag(test: &str) -> String {
    format!("{test}-{}", std::process::id())
}

// ---------------------------------------------------------------------------------------------
// Realistic, deterministic messages
// ---------------------------------------------------------------------------------------------

/// splitmix64: deterministic values that are not round numbers.
pub struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn unit(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }
    fn vec(&mut self, n: usize, lo: f64, hi: f64) -> Vec<f64> {
        (0..n).map(|_| self.range(lo, hi)).collect()
    }
    fn ints(&mut self, n: usize, lo: i32, hi: i32) -> Vec<i32> {
        (0..n)
            .map(|_| lo + (self.next() % (hi - lo + 1) as u64) as i32)
            .collect()
    }
}

pub fn telemetry(grid_id: &str, seq: u64) -> GridTelemetry {
    let mut r = Rng(seq.wrapping_mul(7919) + 17);
    let line_status: Vec<bool> = (0..N_LINE).map(|i| i != (seq as usize % N_LINE)).collect();
    let mut topo_vect = r.ints(DIM_TOPO, 1, 2);
    topo_vect[(seq as usize * 3) % DIM_TOPO] = -1;
    let p_or = r.vec(N_LINE, -150.0, 150.0);
    GridTelemetry {
        stamp: Time {
            sec: 1_700_000_000 + seq as i32,
            nanosec: (seq as u32 * 1_234_567) % 1_000_000_000,
        },
        grid_id: grid_id.to_string(),
        seq,
        scenario: format!("2019-01-{:02}_l2rpn_case14", 1 + seq % 28),
        step: 288 + seq as u32,
        a_or: r.vec(N_LINE, 50.0, 900.0),
        p_ex: p_or.iter().map(|p| -p * 0.98).collect(),
        p_or,
        q_or: r.vec(N_LINE, -40.0, 40.0),
        v_or: (0..N_LINE)
            .map(|i| [142.1, 22.0, 14.3][i % 3] * r.range(0.95, 1.05))
            .collect(),
        a_ex: r.vec(N_LINE, 50.0, 900.0),
        line_status,
        topo_vect,
        gen_p: r.vec(N_GEN, 0.0, 120.0),
        gen_q: r.vec(N_GEN, -30.0, 60.0),
        gen_v: r.vec(N_GEN, 13.0, 145.0),
        load_p: r.vec(N_LOAD, 1.0, 40.0),
        load_q: r.vec(N_LOAD, 0.5, 20.0),
        actual_dispatch: r.vec(N_GEN, -5.0, 5.0),
        target_dispatch: r.vec(N_GEN, -5.0, 5.0),
        timestep_overflow: r.ints(N_LINE, 0, 3),
        time_before_cooldown_line: r.ints(N_LINE, 0, 3),
        time_before_cooldown_sub: r.ints(N_SUB, 0, 3),
        time_next_maintenance: r.ints(N_LINE, -1, 2000),
        duration_next_maintenance: r.ints(N_LINE, 0, 96),
        load_p_forecast: r.vec(N_LOAD, 1.0, 40.0),
        load_q_forecast: r.vec(N_LOAD, 0.5, 20.0),
        gen_p_forecast: r.vec(N_GEN, 0.0, 120.0),
        gen_v_forecast: Vec::new(),
        storage_charge: Vec::new(),
        storage_power: Vec::new(),
        curtailment_limit: Vec::new(),
        curtailment_mw: Vec::new(),
        gen_p_delta: Vec::new(),
    }
}

pub fn action(r: &mut Rng, kind: u8, index: i32) -> GridAction {
    let mut a = GridAction {
        kind,
        table_index: index,
        description: String::new(),
        set_bus: Vec::new(),
        set_line_status: Vec::new(),
        redispatch: Vec::new(),
        set_storage: Vec::new(),
        curtail: Vec::new(),
        grid2op_json: "{}".to_string(),
    };
    match kind {
        action_kind::TOPOLOGY => {
            a.set_bus = vec![0; DIM_TOPO];
            for p in r.ints(4, 0, DIM_TOPO as i32 - 1) {
                a.set_bus[p as usize] = 1 + (p % 2);
            }
            a.description = format!("set_bus sub {} (Überlast → ligne {index})", index % 14);
            a.grid2op_json = format!(
                r#"{{"set_bus": {{"substations_id": [[{}, {:?}]]}}}}"#,
                index % 14,
                &a.set_bus[..4]
            );
        }
        action_kind::RECONNECT => {
            a.set_line_status = vec![0; N_LINE];
            a.set_line_status[index as usize % N_LINE] = 1;
            a.description = format!("reconnect line {}", index as usize % N_LINE);
        }
        action_kind::REDISPATCH => {
            a.redispatch = r.vec(N_GEN, -2.5, 2.5);
            a.redispatch[0] = -0.0;
            a.description = "redispatch".to_string();
        }
        action_kind::STORAGE => {
            a.set_storage = r.vec(3, -12.0, 12.0);
            a.description = "storage 1 discharge 6.0 MW".to_string();
        }
        action_kind::CURTAIL => {
            a.curtail = vec![-1.0; N_GEN];
            a.curtail[index as usize % N_GEN] = 0.5;
            a.description = format!("curtail gen {} to 50 %", index as usize % N_GEN);
        }
        _ => a.description = "do nothing".to_string(),
    }
    a
}

pub fn recommendation(grid_id: &str, telemetry_seq: u64) -> Recommendation {
    let mut r = Rng(telemetry_seq ^ 0xA5A5_0000);
    let n_candidates = (telemetry_seq % 4) as usize; // 0..=3, so also an empty list
    let candidates: Vec<Candidate> = (0..n_candidates)
        .map(|i| Candidate {
            action: action(
                &mut r,
                ((i as u64 + telemetry_seq) % 6) as u8,
                10 * i as i32 + 3,
            ),
            probability: [0.1f32, 0.25, 1.0 / 3.0][i % 3],
            simulated_max_rho: r.range(0.3, 1.4),
            simulated_game_over: i == 2,
            simulated_exception: if i == 2 {
                "game over: islanded load 7".to_string()
            } else {
                String::new()
            },
        })
        .collect();
    Recommendation {
        stamp: Time {
            sec: 1_700_000_100 + telemetry_seq as i32,
            nanosec: 999_999_999 - telemetry_seq as u32,
        },
        grid_id: grid_id.to_string(),
        telemetry_seq,
        step: 288 + telemetry_seq as u32,
        model_id: "gtrxl-case14-3f2a9c".to_string(),
        action: action(&mut r, action_kind::TOPOLOGY, telemetry_seq as i32),
        reason: if telemetry_seq.is_multiple_of(2) {
            reason::POLICY
        } else {
            reason::GUARD
        },
        current_max_rho: r.range(0.8, 1.2),
        simulated_max_rho: 1e-300 + r.range(0.5, 0.99),
        value: -12.375 + telemetry_seq as f32 * 0.1,
        candidates,
        latency_us: u64::MAX - telemetry_seq,
        inference_us: 812 + telemetry_seq,
        simulation_us: 4_302,
    }
}

/// What the two-process child answers to a telemetry.
pub fn answer(t: &GridTelemetry) -> Recommendation {
    let mut rec = recommendation(&t.grid_id, t.seq);
    rec.step = t.step;
    rec.current_max_rho = t.a_or.iter().fold(0.0, |m: f64, x| m.max(*x)) / 1000.0;
    rec
}

pub fn grid_info(grid_id: &str) -> GridInfo {
    let mut r = Rng(42);
    GridInfo {
        stamp: Time::now(),
        grid_id: grid_id.to_string(),
        obs_spec_hash: "sha256:0f1e2d3c".to_string(),
        action_table_hash: "sha256:a1b2c3d4".to_string(),
        n_sub: N_SUB as u32,
        n_line: N_LINE as u32,
        n_gen: N_GEN as u32,
        n_load: N_LOAD as u32,
        dim_topo: DIM_TOPO as u32,
        sub_names: (0..N_SUB).map(|i| format!("sub_{i}")).collect(),
        line_names: (0..N_LINE)
            .map(|i| format!("{}_{}_{i}", i % 14, (i + 3) % 14))
            .collect(),
        gen_names: (0..N_GEN).map(|i| format!("gen_{i}")).collect(),
        load_names: (0..N_LOAD).map(|i| format!("load_{i}")).collect(),
        line_or_sub: r.ints(N_LINE, 0, 13),
        line_ex_sub: r.ints(N_LINE, 0, 13),
        gen_sub: r.ints(N_GEN, 0, 13),
        load_sub: r.ints(N_LOAD, 0, 13),
        line_or_pos: r.ints(N_LINE, 0, DIM_TOPO as i32 - 1),
        line_ex_pos: r.ints(N_LINE, 0, DIM_TOPO as i32 - 1),
        gen_pos: r.ints(N_GEN, 0, DIM_TOPO as i32 - 1),
        load_pos: r.ints(N_LOAD, 0, DIM_TOPO as i32 - 1),
        thermal_limits: r.vec(N_LINE, 200.0, 1000.0),
        gen_pmin: vec![0.0; N_GEN],
        gen_pmax: r.vec(N_GEN, 50.0, 150.0),
        gen_max_ramp_up: r.vec(N_GEN, 0.0, 10.0),
        gen_max_ramp_down: r.vec(N_GEN, 0.0, 10.0),
        gen_redispatchable: (0..N_GEN).map(|i| i % 3 != 2).collect(),
        attackable_lines: vec![0, 2, 5, 7, 11],
        n_storage: 2,
        gen_renewable: (0..N_GEN).map(|i| i % 3 == 0).collect(),
    }
}

// ---------------------------------------------------------------------------------------------
// Helpers
// ---------------------------------------------------------------------------------------------

pub fn start(
    domain: u16,
    node: &str,
    publish: &[Topic],
    subscribe: &[Topic],
) -> (Ros2Transport, mpsc::Receiver<Inbound>) {
    let (tx, rx) = mpsc::channel(256);
    let opts = Ros2Options {
        domain_id: Some(domain),
        publish: publish.to_vec(),
        subscribe: subscribe.to_vec(),
        ..Ros2Options::new(node)
    };
    let t = Ros2Transport::start(opts, tx).expect("ros2 transport starts");
    assert!(t.node_name().ends_with(node));
    assert_eq!(t.domain_id(), domain);
    (t, rx)
}

/// The next decoded message from `rx`, within `timeout`. Undecodable samples fail the test.
pub async fn recv(
    rx: &mut mpsc::Receiver<Inbound>,
    timeout: Duration,
) -> Option<(Message, Vec<u8>)> {
    match tokio::time::timeout(timeout, rx.recv()).await {
        Ok(Some(inbound)) => {
            assert_eq!(inbound.source.transport, "ros2");
            assert!(
                inbound.source.publisher.is_some(),
                "a DDS sample names its writer"
            );
            assert!(inbound.received_ns > 0);
            let (msg, bytes) = inbound.result.expect("sample decodes");
            assert_eq!(msg.topic(), inbound.topic);
            Some((msg, bytes))
        }
        Ok(None) => panic!("receive channel closed"),
        Err(_) => None,
    }
}

pub fn grid_id_of(msg: &Message) -> &str {
    match msg {
        Message::GridInfo(m) => &m.grid_id,
        Message::Telemetry(m) => &m.grid_id,
        Message::Recommendation(m) => &m.grid_id,
        Message::Event(m) => &m.grid_id,
        Message::Status(m) => &m.node,
    }
}

/// Publish `probe` every 100 ms until `rx` delivers a message for which `seen` holds.
pub async fn probe_until(
    publisher: &Ros2Transport,
    probe: &Message,
    rx: &mut mpsc::Receiver<Inbound>,
    seen: impl Fn(&Message) -> bool,
) -> u64 {
    let deadline = Instant::now() + MATCH_TIMEOUT;
    let mut sent = 0;
    loop {
        assert!(Instant::now() < deadline, "probe never arrived");
        // Before matching a reliable write may time out; that is what the probe loop absorbs.
        if publisher.publish(probe).is_ok() {
            sent += 1;
        }
        // (No let-chains: the crate's MSRV is 1.85.)
        if recv(rx, Duration::from_millis(100))
            .await
            .is_some_and(|(msg, _)| seen(&msg))
        {
            return sent;
        }
    }
}

/// Collect `n` messages tagged `tag` (probes and other runs' messages skipped).
pub async fn collect(
    rx: &mut mpsc::Receiver<Inbound>,
    tag: &str,
    n: usize,
) -> Vec<(Message, Vec<u8>)> {
    let deadline = Instant::now() + MATCH_TIMEOUT;
    let mut out = Vec::new();
    while out.len() < n {
        let left = deadline.saturating_duration_since(Instant::now());
        let Some((msg, bytes)) = recv(rx, left).await else {
            panic!("received {} of {n} messages tagged {tag}", out.len());
        };
        if grid_id_of(&msg) == tag {
            out.push((msg, bytes));
        }
    }
    out
}

pub async fn matched(t: &Ros2Transport, topic: Topic, publishes: bool) {
    let ok = if publishes {
        t.wait_for_subscribers(topic, 1, MATCH_TIMEOUT).await
    } else {
        t.wait_for_publishers(topic, 1, MATCH_TIMEOUT).await
    };
    assert!(ok, "{}: no match on {}", t.node_name(), topic.ros_name());
}

pub async fn capped<F: std::future::Future<Output = ()>>(name: &str, f: F) {
    let t0 = Instant::now();
    tokio::time::timeout(TEST_CAP, f)
        .await
        .unwrap_or_else(|_| panic!("{name} ran past {TEST_CAP:?}"));
    eprintln!("{name}: {:.2} s", t0.elapsed().as_secs_f64());
}

// ---------------------------------------------------------------------------------------------
// Tests
// ---------------------------------------------------------------------------------------------
