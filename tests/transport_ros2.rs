//! The ROS 2 transport (`src/transport/ros2.rs`) over real DDS on the loopback interface:
//! two participants in one process, two processes (this test binary re-executed as the peer), a
//! late joiner on the latched `grid_info`, and an independent peer, Eclipse Cyclone DDS through
//! Python (`tools/tests/cyclone_peer.py`, types parsed from `msgs/msg/*.msg`), in both directions.
//!
//! Network safety: every participant is loopback-only (`Ros2Options::loopback_only`, Cyclone via
//! `tools/tests/cyclone_loopback.xml`), each test has its own DDS domain derived from the process
//! id (100..200), and message counts are bounded. Each test is capped at 30 s.
//!
//! Discovery takes 1–3 s, and samples written before the two sides have matched may be lost, so
//! every exchange first waits for matching, then repeats a probe message until the receiver has
//! seen one, and only then sends the messages it checks.

use std::io::{BufRead, BufReader, Write};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use gridsentry::msgs::{
    self, Candidate, GridAction, GridEvent, GridInfo, GridTelemetry, Message, Recommendation,
    RosMessage, Time, Topic, action_kind, event_kind, reason,
};
use gridsentry::transport::ros2::{
    self, MAX_DOMAIN_ID, Ros2Options, Ros2Transport, parse_domain_id, qos_for, type_name,
};
use gridsentry::transport::{Inbound, Transport};
use tokio::sync::mpsc;

const TEST_CAP: Duration = Duration::from_secs(30);
const MATCH_TIMEOUT: Duration = Duration::from_secs(15);
const PROBE: &str = "probe";
const N_LINE: usize = 20;
const N_GEN: usize = 6;
const N_LOAD: usize = 11;
const N_SUB: usize = 14;
const DIM_TOPO: usize = 2 * N_LINE + N_GEN + N_LOAD;

// Two-process test: the child is this binary, run with these variables.
const CHILD_DOMAIN_ENV: &str = "GRIDSENTRY_ROS2_CHILD_DOMAIN";
const CHILD_TAG_ENV: &str = "GRIDSENTRY_ROS2_CHILD_TAG";
const TWO_PROCESS_COUNT: u64 = 20;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// A domain per test (slot 0..7) and per process, in 100..212.
fn test_domain(slot: u16) -> u16 {
    assert!(slot < 7);
    100 + (std::process::id() % 16) as u16 * 7 + slot
}

/// A tag that tells this run's messages from anything else on the domain.
fn run_tag(test: &str) -> String {
    format!("{test}-{}", std::process::id())
}

// ---------------------------------------------------------------------------------------------
// Realistic, deterministic messages
// ---------------------------------------------------------------------------------------------

/// splitmix64: deterministic values that are not round numbers.
struct Rng(u64);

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

fn telemetry(grid_id: &str, seq: u64) -> GridTelemetry {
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

fn action(r: &mut Rng, kind: u8, index: i32) -> GridAction {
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

fn recommendation(grid_id: &str, telemetry_seq: u64) -> Recommendation {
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
fn answer(t: &GridTelemetry) -> Recommendation {
    let mut rec = recommendation(&t.grid_id, t.seq);
    rec.step = t.step;
    rec.current_max_rho = t.a_or.iter().fold(0.0, |m: f64, x| m.max(*x)) / 1000.0;
    rec
}

fn grid_info(grid_id: &str) -> GridInfo {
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

fn start(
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
async fn recv(rx: &mut mpsc::Receiver<Inbound>, timeout: Duration) -> Option<(Message, Vec<u8>)> {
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

fn grid_id_of(msg: &Message) -> &str {
    match msg {
        Message::GridInfo(m) => &m.grid_id,
        Message::Telemetry(m) => &m.grid_id,
        Message::Recommendation(m) => &m.grid_id,
        Message::Event(m) => &m.grid_id,
        Message::Status(m) => &m.node,
    }
}

/// Publish `probe` every 100 ms until `rx` delivers a message for which `seen` holds.
async fn probe_until(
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
async fn collect(rx: &mut mpsc::Receiver<Inbound>, tag: &str, n: usize) -> Vec<(Message, Vec<u8>)> {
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

async fn matched(t: &Ros2Transport, topic: Topic, publishes: bool) {
    let ok = if publishes {
        t.wait_for_subscribers(topic, 1, MATCH_TIMEOUT).await
    } else {
        t.wait_for_publishers(topic, 1, MATCH_TIMEOUT).await
    };
    assert!(ok, "{}: no match on {}", t.node_name(), topic.ros_name());
}

async fn capped<F: std::future::Future<Output = ()>>(name: &str, f: F) {
    let t0 = Instant::now();
    tokio::time::timeout(TEST_CAP, f)
        .await
        .unwrap_or_else(|_| panic!("{name} ran past {TEST_CAP:?}"));
    eprintln!("{name}: {:.2} s", t0.elapsed().as_secs_f64());
}

// ---------------------------------------------------------------------------------------------
// Tests
// ---------------------------------------------------------------------------------------------

#[test]
fn names_qos_and_domain_ids() {
    for topic in Topic::ALL {
        let name = ros2::topic_name(topic).expect("absolute name");
        assert!(name.is_absolute());
        assert_eq!(name.to_string(), topic.ros_name());
        let dds = type_name(topic).dds_msg_type();
        let expected = match topic {
            Topic::GridInfo => GridInfo::dds_type(),
            Topic::Telemetry => GridTelemetry::dds_type(),
            Topic::Recommendation => Recommendation::dds_type(),
            Topic::Events => GridEvent::dds_type(),
            Topic::Status => msgs::NodeStatus::dds_type(),
        };
        assert_eq!(dds, expected);
        let q = qos_for(topic, Duration::from_millis(50));
        assert!(matches!(
            q.reliability,
            ros2_client::qos::Reliability::Reliable { .. }
        ));
        let (durability, depth) = if topic == Topic::GridInfo {
            (ros2_client::qos::Durability::TransientLocal, 1)
        } else {
            (ros2_client::qos::Durability::Volatile, 10)
        };
        assert_eq!(q.durability, durability);
        assert_eq!(q.history, ros2_client::qos::History::KeepLast { depth });
    }
    assert_eq!(parse_domain_id("").unwrap(), 0);
    assert_eq!(parse_domain_id(" 42 ").unwrap(), 42);
    assert_eq!(parse_domain_id("232").unwrap(), MAX_DOMAIN_ID);
    for bad in ["233", "-1", "x", "1.5", "70000"] {
        let e = parse_domain_id(bad).expect_err(bad).to_string();
        assert!(e.contains("ROS_DOMAIN_ID"), "{e}");
    }
}

#[test]
fn start_outside_a_runtime_is_an_error() {
    let (tx, _rx) = mpsc::channel(1);
    let e = Ros2Transport::start(Ros2Options::new("no_runtime"), tx)
        .err()
        .expect("needs a runtime");
    assert!(e.to_string().contains("tokio runtime"), "{e}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn in_process_telemetry_and_recommendations() {
    capped("in_process_telemetry_and_recommendations", async {
        let domain = test_domain(0);
        let tag = run_tag("in_process");
        let (a, mut a_rx) = start(
            domain,
            "sim_a",
            &[Topic::Telemetry],
            &[Topic::Recommendation],
        );
        let (b, mut b_rx) = start(
            domain,
            "node_b",
            &[Topic::Recommendation],
            &[Topic::Telemetry],
        );
        matched(&a, Topic::Telemetry, true).await;
        matched(&b, Topic::Telemetry, false).await;
        matched(&b, Topic::Recommendation, true).await;
        matched(&a, Topic::Recommendation, false).await;

        // Telemetry A -> B.
        let probe = Message::Telemetry(telemetry(PROBE, 0));
        let probes_a = probe_until(&a, &probe, &mut b_rx, |m| grid_id_of(m) == PROBE).await;
        let sent: Vec<GridTelemetry> = (1..=20).map(|s| telemetry(&tag, s)).collect();
        for t in &sent {
            a.publish(&Message::Telemetry(t.clone()))
                .expect("publish telemetry");
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
        let got = collect(&mut b_rx, &tag, sent.len()).await;
        for (t, (msg, bytes)) in sent.iter().zip(&got) {
            assert_eq!(msg, &Message::Telemetry(t.clone()), "telemetry {}", t.seq);
            assert_eq!(bytes, &msgs::to_cdr(t).unwrap());
        }

        // Recommendations B -> A.
        let probe = Message::Recommendation(recommendation(PROBE, 0));
        let probes_b = probe_until(&b, &probe, &mut a_rx, |m| grid_id_of(m) == PROBE).await;
        let sent: Vec<Recommendation> = (1..=20).map(|s| recommendation(&tag, s)).collect();
        for r in &sent {
            b.publish_async(&Message::Recommendation(r.clone()))
                .await
                .expect("publish recommendation");
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
        let got = collect(&mut a_rx, &tag, sent.len()).await;
        for (r, (msg, bytes)) in sent.iter().zip(&got) {
            assert_eq!(
                msg,
                &Message::Recommendation(r.clone()),
                "recommendation {}",
                r.telemetry_seq
            );
            assert_eq!(bytes, &msgs::to_cdr(r).unwrap());
        }

        // A transport refuses what it does not publish, and counts what it does.
        let e = a
            .publish(&Message::Recommendation(recommendation(&tag, 99)))
            .expect_err("A does not publish recommendations");
        assert!(e.to_string().contains("/gridsentry/recommendation"), "{e}");
        let (sa, sb) = (a.stats(), b.stats());
        assert_eq!(sa.published, probes_a + 20);
        assert_eq!(sb.published, probes_b + 20);
        assert!(sb.received >= 21 && sa.received >= 21, "{sa:?} {sb:?}");
        assert_eq!((sa.dropped, sb.dropped), (0, 0));
        assert_eq!(a.name(), "ros2");
    })
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn two_processes_telemetry_and_recommendations() {
    if let Ok(domain) = std::env::var(CHILD_DOMAIN_ENV) {
        let tag = std::env::var(CHILD_TAG_ENV).expect("child tag");
        let domain: u16 = domain.parse().expect("child domain");
        capped("two_processes child", two_process_child(domain, tag)).await;
        return;
    }
    capped("two_processes_telemetry_and_recommendations", async {
        let domain = test_domain(1);
        let tag = run_tag("two_processes");
        let (a, mut rx) = start(
            domain,
            "sim_parent",
            &[Topic::Telemetry, Topic::Events],
            &[Topic::Recommendation],
        );
        let child = Command::new(std::env::current_exe().expect("test binary"))
            .args([
                "--exact",
                "two_processes_telemetry_and_recommendations",
                "--nocapture",
                "--test-threads=1",
            ])
            .env(CHILD_DOMAIN_ENV, domain.to_string())
            .env(CHILD_TAG_ENV, &tag)
            .stdin(Stdio::null())
            .spawn()
            .expect("spawn child");
        let mut child = KillOnDrop(child);

        matched(&a, Topic::Telemetry, true).await;
        matched(&a, Topic::Recommendation, false).await;
        let probe = Message::Telemetry(telemetry(PROBE, 0));
        probe_until(&a, &probe, &mut rx, |m| grid_id_of(m) == PROBE).await;
        let sent: Vec<GridTelemetry> = (1..=TWO_PROCESS_COUNT)
            .map(|s| telemetry(&tag, s))
            .collect();
        for t in &sent {
            a.publish(&Message::Telemetry(t.clone()))
                .expect("publish telemetry");
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
        let got = collect(&mut rx, &tag, sent.len()).await;
        for (t, (msg, _)) in sent.iter().zip(&got) {
            assert_eq!(
                msg,
                &Message::Recommendation(answer(t)),
                "answer to {}",
                t.seq
            );
        }

        // Tell the child to stop (repeated until it is gone), then check how it ended.
        let end = Message::Event(GridEvent {
            stamp: Time::now(),
            grid_id: tag.clone(),
            kind: event_kind::SCENARIO_END,
            scenario: "two_processes".to_string(),
            step: TWO_PROCESS_COUNT as u32,
            line: -1,
            duration: 0,
            detail: "parent done".to_string(),
        });
        let deadline = Instant::now() + Duration::from_secs(10);
        let status = loop {
            if let Some(status) = child.0.try_wait().expect("child status") {
                break status;
            }
            assert!(Instant::now() < deadline, "child did not exit");
            let _ = a.publish(&end);
            tokio::time::sleep(Duration::from_millis(200)).await;
        };
        assert!(status.success(), "child failed: {status}");
        assert_eq!(a.stats().dropped, 0);
    })
    .await;
}

struct KillOnDrop(Child);

impl Drop for KillOnDrop {
    fn drop(&mut self) {
        if let Ok(None) = self.0.try_wait() {
            let _ = self.0.kill();
            let _ = self.0.wait();
        }
    }
}

/// The peer process: answers every telemetry (probes too) with a recommendation, checks the
/// telemetry it got, and ends at the parent's SCENARIO_END event.
async fn two_process_child(domain: u16, tag: String) {
    let (b, mut rx) = start(
        domain,
        "node_child",
        &[Topic::Recommendation],
        &[Topic::Telemetry, Topic::Events],
    );
    let mut seen = std::collections::BTreeSet::new();
    loop {
        let Some((msg, bytes)) = recv(&mut rx, Duration::from_secs(25)).await else {
            panic!(
                "child: nothing from the parent for 25 s ({} telemetry seen)",
                seen.len()
            );
        };
        match msg {
            Message::Telemetry(t) if t.grid_id == tag || t.grid_id == PROBE => {
                if t.grid_id == tag {
                    assert_eq!(t, telemetry(&tag, t.seq), "child: telemetry {}", t.seq);
                    assert_eq!(bytes, msgs::to_cdr(&t).unwrap());
                    seen.insert(t.seq);
                }
                b.publish(&Message::Recommendation(answer(&t)))
                    .expect("child publishes");
            }
            Message::Event(e) if e.grid_id == tag && e.kind == event_kind::SCENARIO_END => break,
            _ => {}
        }
    }
    let want: std::collections::BTreeSet<u64> = (1..=TWO_PROCESS_COUNT).collect();
    assert_eq!(seen, want, "child: telemetry sequence numbers");
    assert_eq!(b.stats().dropped, 0);
    eprintln!("child: answered {} telemetry messages", seen.len());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn late_joiner_receives_grid_info() {
    capped("late_joiner_receives_grid_info", async {
        let domain = test_domain(2);
        let tag = run_tag("late_joiner");
        let (a, _a_rx) = start(domain, "info_pub", &[Topic::GridInfo], &[]);
        let info = grid_info(&tag);
        // Published while nobody listens: kept by the transient-local writer.
        a.publish(&Message::GridInfo(info.clone()))
            .expect("publish grid_info");
        assert_eq!(a.matched_subscribers(Topic::GridInfo), 0);
        tokio::time::sleep(Duration::from_millis(500)).await;

        let (b, mut b_rx) = start(domain, "info_late", &[], &[Topic::GridInfo]);
        let got = collect(&mut b_rx, &tag, 1).await;
        assert_eq!(got[0].0, Message::GridInfo(info.clone()));
        assert_eq!(got[0].1, msgs::to_cdr(&info).unwrap());
        assert_eq!(a.stats().published, 1);
        assert!(b.matched_publishers(Topic::GridInfo) >= 1);
    })
    .await;
}

// ---------------------------------------------------------------------------------------------
// Cyclone DDS (Python) peer
// ---------------------------------------------------------------------------------------------

struct Peer {
    child: Child,
    stdin: Option<std::process::ChildStdin>,
    lines: mpsc::UnboundedReceiver<String>,
    log: Vec<String>,
}

impl Peer {
    fn spawn(domain: u16, args: &[&str]) -> Peer {
        let python = root().join(".venv/bin/python");
        assert!(
            python.exists(),
            "{} missing: the Cyclone DDS peer needs the project's .venv with cyclonedds 11.0.1",
            python.display()
        );
        let config = root().join("tools/tests/cyclone_loopback.xml");
        let mut child = Command::new(python)
            .arg(root().join("tools/tests/cyclone_peer.py"))
            .args(args)
            .env("ROS_DOMAIN_ID", domain.to_string())
            .env("CYCLONEDDS_URI", format!("file://{}", config.display()))
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("spawn cyclone_peer.py");
        let stdout = child.stdout.take().expect("stdout");
        let (tx, lines) = mpsc::unbounded_channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        let stdin = child.stdin.take();
        Peer {
            child,
            stdin,
            lines,
            log: Vec::new(),
        }
    }

    /// The next stdout line within `timeout` (None at EOF or timeout).
    async fn line(&mut self, timeout: Duration) -> Option<String> {
        let line = tokio::time::timeout(timeout, self.lines.recv())
            .await
            .ok()??;
        self.log.push(line.clone());
        Some(line)
    }

    /// Wait for a line starting with `prefix`; any other line is kept in the log.
    async fn expect(&mut self, prefix: &str, timeout: Duration) -> String {
        let deadline = Instant::now() + timeout;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match self.line(left).await {
                Some(l) if l.starts_with(prefix) => return l,
                Some(_) => {}
                None => panic!(
                    "cyclone peer: no {prefix:?} line (its stderr is above); stdout: {:#?}",
                    self.log
                ),
            }
        }
    }

    fn send(&mut self, line: &str) {
        if let Some(stdin) = self.stdin.as_mut() {
            let _ = writeln!(stdin, "{line}");
            let _ = stdin.flush();
        }
    }

    async fn wait(mut self, timeout: Duration) -> (std::process::ExitStatus, Vec<String>) {
        drop(self.stdin.take());
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(status) = self.child.try_wait().expect("peer status") {
                while let Some(l) = self.line(Duration::from_millis(200)).await {
                    let _ = l;
                }
                return (status, self.log.clone());
            }
            if Instant::now() > deadline {
                let _ = self.child.kill();
                let _ = self.child.wait();
                panic!("cyclone peer did not exit; output: {:#?}", self.log);
            }
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    }
}

impl Drop for Peer {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

fn temp_json<T: serde::Serialize>(name: &str, value: &T) -> PathBuf {
    let path = std::env::temp_dir().join(format!("gridsentry_{name}_{}.json", std::process::id()));
    std::fs::write(&path, serde_json::to_string(value).expect("json")).expect("write temp json");
    path
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn cyclone_reader_checks_recommendations() {
    capped("cyclone_reader_checks_recommendations", async {
        let domain = test_domain(3);
        let tag = run_tag("cyclone_reader");
        let sent: Vec<Recommendation> = (1..=8).map(|s| recommendation(&tag, s)).collect();
        let expected = temp_json("cyclone_expected", &sent);
        let (a, _rx) = start(domain, "rec_pub", &[Topic::Recommendation], &[]);
        let mut peer = Peer::spawn(
            domain,
            &[
                "sub",
                "--topic",
                Topic::Recommendation.short(),
                "--type",
                Recommendation::NAME,
                "--expected",
                expected.to_str().expect("utf-8 path"),
                "--ignore-grid-id",
                PROBE,
                "--timeout",
                "25",
            ],
        );
        let ready = peer.expect("READY", Duration::from_secs(15)).await;
        assert_eq!(
            ready,
            format!(
                "READY rt/gridsentry/recommendation {}",
                Recommendation::dds_type()
            )
        );
        matched(&a, Topic::Recommendation, true).await;
        // Probe until the reader has seen a sample.
        let probe = Message::Recommendation(recommendation(PROBE, 0));
        let deadline = Instant::now() + MATCH_TIMEOUT;
        loop {
            assert!(
                Instant::now() < deadline,
                "cyclone reader never saw a probe"
            );
            let _ = a.publish(&probe);
            if peer.line(Duration::from_millis(150)).await.as_deref() == Some("FIRST") {
                break;
            }
        }
        for r in &sent {
            a.publish(&Message::Recommendation(r.clone()))
                .expect("publish");
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
        let (status, log) = peer.wait(Duration::from_secs(20)).await;
        let _ = std::fs::remove_file(&expected);
        let ok = log.iter().find(|l| l.starts_with("OK "));
        assert!(
            status.success() && ok.is_some(),
            "cyclone reader: {status}, {log:#?}"
        );
        eprintln!("cyclone reader: {}", ok.unwrap());
        assert_eq!(a.stats().dropped, 0);
    })
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn cyclone_writer_telemetry_decodes() {
    capped("cyclone_writer_telemetry_decodes", async {
        let domain = test_domain(4);
        let tag = run_tag("cyclone_writer");
        let sent: Vec<GridTelemetry> = (1..=8).map(|s| telemetry(&tag, s)).collect();
        let data = temp_json("cyclone_data", &sent);
        let (b, mut rx) = start(domain, "tel_sub", &[], &[Topic::Telemetry]);
        let mut peer = Peer::spawn(
            domain,
            &[
                "pub",
                "--topic",
                Topic::Telemetry.short(),
                "--type",
                GridTelemetry::NAME,
                "--data",
                data.to_str().expect("utf-8 path"),
                "--probe-grid-id",
                PROBE,
                "--timeout",
                "25",
            ],
        );
        peer.expect("READY", Duration::from_secs(15)).await;
        // The writer probes once it has matched; answer GO at the first probe.
        let deadline = Instant::now() + MATCH_TIMEOUT;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            let (msg, _) = recv(&mut rx, left)
                .await
                .expect("a probe from the Cyclone writer");
            if grid_id_of(&msg) == PROBE {
                break;
            }
        }
        peer.send("GO");
        let got = collect(&mut rx, &tag, sent.len()).await;
        peer.expect("SENT", Duration::from_secs(10)).await;
        assert!(b.matched_publishers(Topic::Telemetry) >= 1);
        peer.send("DONE");
        let (status, log) = peer.wait(Duration::from_secs(15)).await;
        let _ = std::fs::remove_file(&data);
        assert!(status.success(), "cyclone writer: {status}, {log:#?}");
        let cyclone_cdr: Vec<Vec<u8>> = log
            .iter()
            .filter_map(|l| l.strip_prefix("CDR "))
            .map(|rest| {
                let hex = rest.split_once(' ').expect("CDR i hex").1;
                (0..hex.len())
                    .step_by(2)
                    .map(|i| u8::from_str_radix(&hex[i..i + 2], 16).expect("hex"))
                    .collect()
            })
            .collect();
        assert_eq!(cyclone_cdr.len(), sent.len(), "{log:#?}");
        for ((t, (msg, bytes)), theirs) in sent.iter().zip(&got).zip(&cyclone_cdr) {
            assert_eq!(msg, &Message::Telemetry(t.clone()), "telemetry {}", t.seq);
            let ours = msgs::to_cdr(t).unwrap();
            assert_eq!(bytes, &ours);
            assert_eq!(
                theirs, &ours,
                "Cyclone and cdr-encoding bytes of telemetry {}",
                t.seq
            );
        }
        assert_eq!(b.stats().dropped, 0);
    })
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn cyclone_writer_with_another_contract_is_reported() {
    capped("cyclone_writer_with_another_contract_is_reported", async {
        let domain = test_domain(5);
        let tag = run_tag("cyclone_bad_writer");
        let data = temp_json("cyclone_bad", &vec![telemetry(&tag, 1)]);
        let (b, mut rx) = start(domain, "tel_sub_bad", &[], &[Topic::Telemetry]);
        // Same topic and type name, but only stamp, grid_id and seq: every sample is short.
        let mut peer = Peer::spawn(
            domain,
            &[
                "pub",
                "--topic",
                Topic::Telemetry.short(),
                "--type",
                GridTelemetry::NAME,
                "--data",
                data.to_str().expect("utf-8 path"),
                "--fields",
                "3",
                "--timeout",
                "25",
            ],
        );
        peer.expect("READY", Duration::from_secs(15)).await;
        let inbound = tokio::time::timeout(MATCH_TIMEOUT, rx.recv())
            .await
            .expect("a sample from the Cyclone writer")
            .expect("channel open");
        assert_eq!(inbound.topic, Topic::Telemetry);
        let reason = inbound.result.expect_err("a short sample does not decode");
        assert!(reason.contains("/gridsentry/telemetry"), "{reason}");
        eprintln!("rejected as: {reason}");
        peer.send("GO");
        peer.expect("SENT", Duration::from_secs(10)).await;
        peer.send("DONE");
        let (status, log) = peer.wait(Duration::from_secs(15)).await;
        let _ = std::fs::remove_file(&data);
        assert!(status.success(), "cyclone writer: {status}, {log:#?}");
        let stats = b.stats();
        assert!(stats.received >= 1 && stats.dropped == 0, "{stats:?}");
    })
    .await;
}

/// `gridsentry demo --ros2` runs its closed loop over iceoryx2 and also publishes both nodes'
/// traffic on ROS 2: a ROS 2 participant on the same (loopback) domain receives the demo's
/// telemetry and a recommendation for each of its steps.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn demo_mirrors_its_traffic_on_ros2() {
    capped("demo_mirrors_its_traffic_on_ros2", async {
        let domain = test_domain(6);
        let (listener, mut rx) = start(
            domain,
            "demo_listener",
            &[],
            &[Topic::Telemetry, Topic::Recommendation],
        );
        let steps = 12;
        let bin = PathBuf::from(env!("CARGO_BIN_EXE_gridsentry"));
        let child = Command::new(bin)
            .args([
                "demo",
                "--ros2",
                "--no-record",
                "--json",
                "--adversary",
                "none",
            ])
            .args(["--steps", &steps.to_string()])
            .env("ROS_DOMAIN_ID", domain.to_string())
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .expect("spawn gridsentry demo");
        let (mut telemetry, mut recommendations) = (0, 0);
        let deadline = Instant::now() + Duration::from_secs(20);
        while (telemetry < steps || recommendations < steps) && Instant::now() < deadline {
            match recv(&mut rx, Duration::from_millis(500)).await {
                Some((Message::Telemetry(_), _)) => telemetry += 1,
                Some((Message::Recommendation(_), _)) => recommendations += 1,
                _ => {}
            }
        }
        let out = child.wait_with_output().expect("demo exits");
        assert!(out.status.success(), "demo failed");
        let summary: serde_json::Value =
            serde_json::from_slice(out.stdout.trim_ascii()).expect("demo --json summary");
        assert_eq!(summary["transport"], "iceoryx2 (+ ros2 mirror)");
        assert_eq!(summary["steps_survived"], steps);
        // Reliable keep-last-10: a subscriber that matched late may miss the first few.
        assert!(
            telemetry >= steps - 4,
            "telemetry over ROS 2: {telemetry} of {steps}"
        );
        assert!(
            recommendations >= steps - 4,
            "recommendations over ROS 2: {recommendations} of {steps}"
        );
        drop(listener);
    })
    .await;
}
