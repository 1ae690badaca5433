//! The iceoryx2 transport (`src/transport/iceoryx.rs`) between processes: another process of this
//! test binary (re-executed as a peer), an independent Python peer (iceoryx2's Python binding +
//! rosbags' CDR codec), no silent loss with a slow subscriber, recovery after a peer was killed
//! with SIGKILL, rejection of foreign schemas and bad CDR, and the latched grid description.
//! The in-process tests run in both receive modes: a receive thread, and tasks on a tokio runtime
//! woken by its reactor (what the daemon and simulator use).
//!
//! Every test uses its own service-name prefix, so the tests can run in parallel (and next to a
//! running daemon) without crossing.

use std::io::{BufRead, BufReader, Write};
use std::path::PathBuf;
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::mpsc as std_mpsc;
use std::time::{Duration, Instant};

use gridsentry::msgs::{
    Candidate, GridAction, GridInfo, GridTelemetry, Message, Recommendation, Time, Topic,
    action_kind, now_ns, reason,
};
use gridsentry::transport::iceoryx::{
    EVENT_MAX_LISTENERS, EVENT_MAX_NODES, EVENT_MAX_NOTIFIERS, FrameHeader, IceoryxOptions,
    IceoryxTransport, ReceiveMode, schema_hash, service_name, topic_qos,
};
use gridsentry::transport::{Inbound, Transport};
use tokio::sync::mpsc;

mod common;
use common::iceoryx_peer;

const PEER_ENV: &str = "GRIDSENTRY_ICEORYX_PEER";
const PREFIX_ENV: &str = "GRIDSENTRY_ICEORYX_PREFIX";
const COUNT_ENV: &str = "GRIDSENTRY_ICEORYX_COUNT";
const TAG_ENV: &str = "GRIDSENTRY_ICEORYX_TAG";

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// A service prefix no other test (or run) uses.
fn unique_prefix(test: &str) -> String {
    format!(
        "gstest/{test}/{}-{}/",
        std::process::id(),
        now_ns() % 1_000_000_000_000
    )
}

fn opts(prefix: &str, node: &str, publish: &[Topic], subscribe: &[Topic]) -> IceoryxOptions {
    opts_in(ReceiveMode::Thread, prefix, node, publish, subscribe)
}

fn opts_in(
    mode: ReceiveMode,
    prefix: &str,
    node: &str,
    publish: &[Topic],
    subscribe: &[Topic],
) -> IceoryxOptions {
    IceoryxOptions {
        service_prefix: prefix.to_string(),
        receive: mode,
        ..IceoryxOptions::new(node, publish, subscribe)
    }
}

/// The runtime that `ReceiveMode::Runtime` transports of these tests run their tasks on (the
/// daemon's shape: two workers, I/O and timers on); the test threads wait on the channels.
fn shared_runtime() -> &'static tokio::runtime::Runtime {
    static RT: std::sync::OnceLock<tokio::runtime::Runtime> = std::sync::OnceLock::new();
    RT.get_or_init(|| {
        tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .enable_all()
            .build()
            .expect("tokio runtime")
    })
}

fn start(o: IceoryxOptions, capacity: usize) -> (IceoryxTransport, mpsc::Receiver<Inbound>) {
    let (tx, rx) = mpsc::channel(capacity);
    let runtime = o.receive == ReceiveMode::Runtime;
    let _guard = runtime.then(|| shared_runtime().enter());
    let t = IceoryxTransport::start(o, tx).expect("iceoryx2 transport starts");
    assert_eq!(t.receives_on_runtime(), runtime);
    (t, rx)
}

/// Next inbound within `timeout` (the channel is a tokio one; waited on from a plain thread).
fn recv(rx: &mut mpsc::Receiver<Inbound>, timeout: Duration) -> Option<Inbound> {
    let deadline = Instant::now() + timeout;
    loop {
        match rx.try_recv() {
            Ok(v) => return Some(v),
            Err(mpsc::error::TryRecvError::Disconnected) => return None,
            Err(mpsc::error::TryRecvError::Empty) => {
                if Instant::now() >= deadline {
                    return None;
                }
                std::thread::sleep(Duration::from_micros(200));
            }
        }
    }
}

fn recv_ok(rx: &mut mpsc::Receiver<Inbound>, timeout: Duration) -> Option<(Inbound, Message)> {
    let inbound = recv(rx, timeout)?;
    let msg = match &inbound.result {
        Ok((m, bytes)) => {
            assert_eq!(
                bytes,
                &m.to_cdr().expect("re-encode"),
                "bytes are the CDR of the message"
            );
            m.clone()
        }
        Err(e) => panic!("sample rejected: {e}"),
    };
    Some((inbound, msg))
}

fn vec_f64(n: usize, f: impl Fn(usize) -> f64) -> Vec<f64> {
    (0..n).map(f).collect()
}

/// A telemetry message with contents that depend on `i` (stamp left at zero).
fn telemetry(i: u64, tag: &str) -> GridTelemetry {
    let k = i as f64;
    GridTelemetry {
        stamp: Time::default(),
        grid_id: "l2rpn_case14_sandbox".to_string(),
        seq: i,
        scenario: tag.to_string(),
        step: i as u32,
        a_or: vec_f64(20, |j| 100.0 + k + j as f64 * 0.125),
        p_or: vec_f64(20, |j| -(k * 0.5) + j as f64 / 3.0),
        q_or: vec_f64(20, |j| (j as f64 - 10.0) * 1e-3),
        v_or: vec_f64(20, |j| 138.0 + j as f64 * 1e-9),
        a_ex: vec_f64(20, |j| 99.5 + j as f64),
        p_ex: vec_f64(20, |j| k - j as f64),
        line_status: (0..20)
            .map(|j| !(j + i as usize).is_multiple_of(7))
            .collect(),
        topo_vect: (0..57)
            .map(|j| if j % 11 == 0 { -1 } else { 1 + j % 2 })
            .collect(),
        gen_p: vec_f64(6, |j| 50.0 + k + j as f64),
        gen_q: vec_f64(6, |j| -5.0 + j as f64),
        gen_v: vec_f64(6, |j| 142.1 + j as f64),
        load_p: vec_f64(11, |j| 21.7 + j as f64 + k * 1e-3),
        load_q: vec_f64(11, |j| 15.0 - j as f64),
        actual_dispatch: vec_f64(6, |_| 0.0),
        target_dispatch: vec_f64(6, |j| if j == 2 { 1.5 } else { 0.0 }),
        timestep_overflow: (0..20).map(|j| j % 3).collect(),
        time_before_cooldown_line: vec![0; 20],
        time_before_cooldown_sub: (0..14).map(|j| j % 4).collect(),
        time_next_maintenance: vec![-1; 20],
        duration_next_maintenance: vec![0; 20],
        load_p_forecast: vec_f64(11, |j| 22.0 + j as f64),
        load_q_forecast: vec_f64(11, |j| 15.5 - j as f64),
        gen_p_forecast: vec_f64(6, |j| 51.0 + j as f64),
        gen_v_forecast: vec_f64(6, |j| 142.0 + j as f64),
        storage_charge: Vec::new(),
        storage_power: Vec::new(),
        curtailment_limit: Vec::new(),
        curtailment_mw: Vec::new(),
        gen_p_delta: Vec::new(),
    }
}

fn action(i: u64) -> GridAction {
    GridAction {
        kind: action_kind::TOPOLOGY,
        table_index: i as i32 - 3,
        description: format!("sub {} → busbar 2 (ligne « {} »)", i % 14, i),
        set_bus: (0..57)
            .map(|j| if j as u64 == i % 57 { 2 } else { 0 })
            .collect(),
        set_line_status: vec![0; 20],
        redispatch: vec![0.0, -2.5, 0.0, 1.25, 0.0, 1e-7],
        set_storage: vec![0.0, -6.0, 12.0],
        curtail: vec![-1.0, 0.5, -1.0, 0.0, -1.0, 1.0],
        grid2op_json: format!(
            r#"{{"set_bus": {{"substations_id": [[{}, [2, 1]]]}}}}"#,
            i % 14
        ),
    }
}

/// A recommendation whose contents depend on `i` (stamp left at zero).
fn recommendation(i: u64) -> Recommendation {
    Recommendation {
        stamp: Time::default(),
        grid_id: "l2rpn_case14_sandbox".to_string(),
        telemetry_seq: i,
        step: i as u32,
        model_id: "gtrxl-case14-v3".to_string(),
        action: action(i),
        reason: reason::POLICY,
        current_max_rho: 0.97 + i as f64 * 1e-4,
        simulated_max_rho: 0.81,
        value: 12.3456 + i as f32,
        candidates: vec![
            Candidate {
                action: action(i),
                probability: 0.7,
                simulated_max_rho: 0.81,
                simulated_game_over: false,
                simulated_exception: String::new(),
            },
            Candidate {
                action: GridAction::default(),
                probability: 0.1,
                simulated_max_rho: 1.02,
                simulated_game_over: true,
                simulated_exception: "overflow on line 4".to_string(),
            },
        ],
        latency_us: 1234 + i,
        inference_us: 800,
        simulation_us: 400,
    }
}

fn percentile(sorted: &[u64], p: f64) -> u64 {
    if sorted.is_empty() {
        return 0;
    }
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
}

fn latency_summary(mut ns: Vec<u64>) -> String {
    ns.sort_unstable();
    format!(
        "n={} p50={:.1}us p90={:.1}us p99={:.1}us max={:.1}us",
        ns.len(),
        percentile(&ns, 0.5) as f64 / 1e3,
        percentile(&ns, 0.9) as f64 / 1e3,
        percentile(&ns, 0.99) as f64 / 1e3,
        ns.last().copied().unwrap_or(0) as f64 / 1e3
    )
}

// ---------------------------------------------------------------------------------------------
// Child processes: this test binary re-executed with PEER_ENV set runs `peer_process` only.

struct Peer {
    child: Child,
    stdin: Option<ChildStdin>,
    lines: std_mpsc::Receiver<String>,
    seen: Vec<String>,
}

impl Peer {
    fn spawn(role: &str, prefix: &str, count: usize, tag: &str) -> Peer {
        let exe = std::env::current_exe().expect("test binary path");
        let mut child = Command::new(exe)
            .args([
                "--exact",
                "peer_process",
                "--nocapture",
                "--test-threads",
                "1",
            ])
            .env(PEER_ENV, role)
            .env(PREFIX_ENV, prefix)
            .env(COUNT_ENV, count.to_string())
            .env(TAG_ENV, tag)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("spawn peer process");
        Peer::wrap(&mut child, role).with_child(child)
    }

    fn wrap(child: &mut Child, name: &str) -> PeerParts {
        let stdout = child.stdout.take().expect("stdout");
        let stdin = child.stdin.take();
        let (tx, rx) = std_mpsc::channel();
        let name = name.to_string();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines() {
                let Ok(line) = line else { break };
                eprintln!("[{name}] {line}");
                // The test harness of a re-executed peer prints `test peer_process ... ` without
                // a newline before the peer's first line: the peer marks its lines with `@@`.
                let line = match line.find(MARK) {
                    Some(at) => line[at + MARK.len()..].to_string(),
                    None => line,
                };
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        PeerParts { stdin, lines: rx }
    }

    /// Wait for a line starting with `prefix`; returns it.
    fn expect(&mut self, prefix: &str, timeout: Duration) -> String {
        let deadline = Instant::now() + timeout;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match self.lines.recv_timeout(left) {
                Ok(line) => {
                    if line.starts_with("FAIL ") {
                        panic!("peer failed: {line} (before: {:?})", self.seen);
                    }
                    let hit = line.starts_with(prefix);
                    self.seen.push(line.clone());
                    if hit {
                        return line;
                    }
                }
                Err(_) => panic!(
                    "no line starting with {prefix:?} from the peer within {timeout:?}; seen {:?}",
                    self.seen
                ),
            }
        }
    }

    /// Whether a line starting with `prefix` arrived (non-blocking).
    fn poll(&mut self, prefix: &str) -> bool {
        while let Ok(line) = self.lines.try_recv() {
            if line.starts_with("FAIL ") {
                panic!("peer failed: {line}");
            }
            let hit = line.starts_with(prefix);
            self.seen.push(line);
            if hit {
                return true;
            }
        }
        false
    }

    /// Close its stdin (the signal to finish) and wait for a clean exit.
    fn finish(mut self, timeout: Duration) {
        drop(self.stdin.take());
        let deadline = Instant::now() + timeout;
        loop {
            match self.child.try_wait().expect("wait") {
                Some(status) => {
                    assert!(
                        status.success(),
                        "peer exited with {status}; output {:?}",
                        self.seen
                    );
                    return;
                }
                None if Instant::now() >= deadline => {
                    let _ = self.child.kill();
                    panic!(
                        "peer did not exit within {timeout:?}; output {:?}",
                        self.seen
                    );
                }
                None => std::thread::sleep(Duration::from_millis(10)),
            }
        }
    }

    fn sigkill(mut self) {
        self.child.kill().expect("SIGKILL the peer");
        let status = self.child.wait().expect("reap");
        assert!(!status.success());
    }
}

struct PeerParts {
    stdin: Option<ChildStdin>,
    lines: std_mpsc::Receiver<String>,
}

impl PeerParts {
    fn with_child(self, child: Child) -> Peer {
        Peer {
            child,
            stdin: self.stdin,
            lines: self.lines,
            seen: Vec::new(),
        }
    }
}

/// Set by the parent: stdin closed means "finish".
fn stdin_closed_flag() -> std::sync::Arc<std::sync::atomic::AtomicBool> {
    let flag = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let f = flag.clone();
    std::thread::spawn(move || {
        let mut sink = String::new();
        let _ = std::io::Read::read_to_string(&mut std::io::stdin(), &mut sink);
        f.store(true, std::sync::atomic::Ordering::SeqCst);
    });
    flag
}

/// Marks the peer's protocol lines in its stdout.
const MARK: &str = "@@";

fn say(line: &str) {
    let mut out = std::io::stdout().lock();
    let _ = writeln!(out, "{MARK}{line}");
    let _ = out.flush();
}

/// The peer side of the multi-process tests; a no-op in a normal test run.
#[test]
fn peer_process() {
    let Ok(role) = std::env::var(PEER_ENV) else {
        return;
    };
    let prefix = std::env::var(PREFIX_ENV).expect("prefix");
    let count: usize = std::env::var(COUNT_ENV)
        .expect("count")
        .parse()
        .expect("count");
    let tag = std::env::var(TAG_ENV).unwrap_or_default();
    let done = stdin_closed_flag();
    match role.as_str() {
        // Telemetry in, one recommendation out per telemetry.
        "echo" => {
            let (t, mut rx) = start(
                opts(
                    &prefix,
                    "peer_echo",
                    &[Topic::Recommendation],
                    &[Topic::Telemetry],
                ),
                1024,
            );
            say("READY");
            let mut lat = Vec::new();
            for k in 0..count as u64 {
                let (inbound, msg) =
                    recv_ok(&mut rx, Duration::from_secs(10)).expect("telemetry arrives");
                let Message::Telemetry(got) = msg else {
                    panic!("not telemetry: {msg:?}");
                };
                lat.push(inbound.received_ns.saturating_sub(got.stamp.nanos()));
                let mut want = telemetry(k, &tag);
                want.stamp = got.stamp;
                assert_eq!(got, want, "telemetry {k} intact and in order");
                let mut rec = recommendation(k);
                rec.stamp = Time::now();
                t.publish(&Message::Recommendation(rec))
                    .expect("publish recommendation");
            }
            say(&format!("RECEIVED {count}"));
            say(&format!(
                "LATENCY telemetry one-way {}",
                latency_summary(lat)
            ));
            while !done.load(std::sync::atomic::Ordering::SeqCst) {
                std::thread::sleep(Duration::from_millis(5));
            }
            let s = t.stats();
            say(&format!(
                "STATS published={} received={} dropped={}",
                s.published, s.received, s.dropped
            ));
            drop(t);
        }
        // Telemetry out every 2 ms (scenario = tag) until stdin closes; reports the first
        // recommendation it receives.
        "source" => {
            let (t, mut rx) = start(
                opts(
                    &prefix,
                    "peer_source",
                    &[Topic::Telemetry],
                    &[Topic::Recommendation],
                ),
                1024,
            );
            say("READY");
            let mut i = 0u64;
            let mut reported = false;
            while !done.load(std::sync::atomic::Ordering::SeqCst) {
                let mut m = telemetry(i, &tag);
                m.stamp = Time::now();
                t.publish(&Message::Telemetry(m))
                    .expect("publish telemetry");
                i += 1;
                while let Ok(inbound) = rx.try_recv() {
                    assert!(inbound.result.is_ok(), "{:?}", inbound.result.err());
                    if !reported {
                        say("GOT_REC");
                        reported = true;
                    }
                }
                std::thread::sleep(Duration::from_millis(2));
            }
        }
        other => panic!("unknown peer role {other}"),
    }
}

// ---------------------------------------------------------------------------------------------

fn check_recommendation(inbound: Inbound, next: &mut u64, lat: &mut Vec<u64>) {
    let Ok((Message::Recommendation(got), _)) = &inbound.result else {
        panic!("unexpected {:?}", inbound.result);
    };
    lat.push(inbound.received_ns.saturating_sub(got.stamp.nanos()));
    let mut want = recommendation(*next);
    want.stamp = got.stamp;
    assert_eq!(got, &want, "recommendation {next} intact and in order");
    *next += 1;
}

/// Two processes: telemetry one way (all intact, in order), recommendations the other way.
#[test]
fn two_processes_telemetry_and_recommendations() {
    const N: usize = 300;
    let prefix = unique_prefix("two_proc");
    let (t, mut rx) = start(
        opts(
            &prefix,
            "parent",
            &[Topic::Telemetry],
            &[Topic::Recommendation],
        ),
        1024,
    );
    let mut peer = Peer::spawn("echo", &prefix, N, "two-proc");
    peer.expect("READY", Duration::from_secs(20));

    let mut lat = Vec::new();
    let mut next_rec = 0u64;
    for i in 0..N as u64 {
        let mut m = telemetry(i, "two-proc");
        m.stamp = Time::now();
        t.publish(&Message::Telemetry(m)).expect("publish");
        // Paced like a (fast) simulator: the latency is measured per message, not for a burst.
        std::thread::sleep(Duration::from_micros(500));
        while let Ok(inbound) = rx.try_recv() {
            check_recommendation(inbound, &mut next_rec, &mut lat);
        }
    }
    while next_rec < N as u64 {
        let inbound = recv(&mut rx, Duration::from_secs(10))
            .unwrap_or_else(|| panic!("only {next_rec} of {N} recommendations arrived"));
        check_recommendation(inbound, &mut next_rec, &mut lat);
    }
    assert!(
        recv(&mut rx, Duration::from_millis(100)).is_none(),
        "nothing extra"
    );
    peer.expect("RECEIVED", Duration::from_secs(10));
    let peer_lat = peer.expect("LATENCY", Duration::from_secs(5));
    drop(peer.stdin.take());
    let stats_line = peer.expect("STATS", Duration::from_secs(5));
    assert_eq!(
        stats_line,
        format!("STATS published={N} received={N} dropped=0"),
        "peer counters"
    );
    peer.finish(Duration::from_secs(10));

    let s = t.stats();
    assert_eq!(
        (s.published, s.received, s.dropped),
        (N as u64, N as u64, 0)
    );
    let d = t.iceoryx_stats();
    assert_eq!((d.delivery_failures, d.gaps, d.rejected), (0, 0, 0));
    eprintln!("{peer_lat}");
    eprintln!(
        "LATENCY recommendation one-way (peer publish -> parent receive thread) {}",
        latency_summary(lat)
    );
}

/// Python peer (iceoryx2's Python binding, rosbags as the independent CDR codec): it checks
/// every field of the recommendations Rust publishes, then publishes telemetry it encoded itself,
/// which Rust decodes (and re-encodes to the same bytes).
#[test]
fn python_peer_decodes_and_encodes() {
    const N: u64 = 12;
    let prefix = unique_prefix("python");
    let (t, mut rx) = start(
        opts(
            &prefix,
            "rust_side",
            &[Topic::Recommendation],
            &[Topic::Telemetry],
        ),
        1024,
    );

    let recs: Vec<Recommendation> = (0..N)
        .map(|i| {
            let mut r = recommendation(i);
            r.stamp = Time {
                sec: 1_700_000_000 + i as i32,
                nanosec: 123_456_789,
            };
            r
        })
        .collect();
    let tels: Vec<GridTelemetry> = (0..N)
        .map(|i| {
            let mut m = telemetry(1000 + i, "from-python");
            m.stamp = Time {
                sec: 1_700_000_100,
                nanosec: i as u32 * 1000,
            };
            m
        })
        .collect();
    let cfg = serde_json::json!({
        "msg_dir": root().join("msgs/msg"),
        "timeout_s": 15,
        "event": {"max_notifiers": EVENT_MAX_NOTIFIERS, "max_listeners": EVENT_MAX_LISTENERS,
                  "max_nodes": EVENT_MAX_NODES},
        "recv": {"service": service_name(&prefix, Topic::Recommendation),
                 "type": Topic::Recommendation.ros_type(),
                 "qos": iceoryx_peer::qos_json(topic_qos(Topic::Recommendation)),
                 "expected": recs},
        "send": {"service": service_name(&prefix, Topic::Telemetry),
                 "type": Topic::Telemetry.ros_type(),
                 "qos": iceoryx_peer::qos_json(topic_qos(Topic::Telemetry)),
                 "messages": tels},
    });
    let (mut child, cfg_path) = iceoryx_peer::spawn(&cfg, "peer");
    let mut peer = Peer::wrap(&mut child, "python").with_child(child);
    peer.expect("READY", Duration::from_secs(30));

    for r in &recs {
        t.publish(&Message::Recommendation(r.clone()))
            .expect("publish");
        std::thread::sleep(Duration::from_millis(1));
    }
    peer.expect(&format!("RECV_OK {N}"), Duration::from_secs(20));
    peer.expect(&format!("SENT {N}"), Duration::from_secs(20));
    for (k, want) in tels.iter().enumerate() {
        let inbound = recv(&mut rx, Duration::from_secs(10))
            .unwrap_or_else(|| panic!("telemetry {k} from Python did not arrive"));
        let (msg, bytes) = inbound.result.expect("Python's telemetry decodes");
        assert_eq!(
            msg,
            Message::Telemetry(want.clone()),
            "telemetry {k} from Python"
        );
        assert_eq!(
            bytes,
            msg.to_cdr().expect("encode"),
            "rosbags' CDR bytes equal ours (telemetry {k})"
        );
    }
    peer.finish(Duration::from_secs(10));
    let _ = std::fs::remove_file(&cfg_path);
    let d = t.iceoryx_stats();
    assert_eq!(d.published, N);
    assert_eq!(
        (d.received, d.gaps, d.rejected, d.delivery_failures),
        (N, 0, 0, 0)
    );
}

/// A slow subscriber with a small queue: losses are counted on both sides (never silent), and a
/// subscriber that keeps up, or a publisher allowed to wait, loses nothing and counts zero.
#[test]
fn no_silent_loss_with_a_slow_subscriber() {
    no_silent_loss(ReceiveMode::Thread);
}

#[test]
fn no_silent_loss_with_a_slow_subscriber_runtime_receive() {
    no_silent_loss(ReceiveMode::Runtime);
}

fn no_silent_loss(mode: ReceiveMode) {
    const N: u64 = 50;

    // 1. Loss: queue of 2, channel of 1 that nobody reads yet, publisher does not wait.
    let prefix = unique_prefix("slow");
    let (a, _a_rx) = start(
        IceoryxOptions {
            send_timeout: Duration::ZERO,
            ..opts_in(mode, &prefix, "fast_pub", &[Topic::Telemetry], &[])
        },
        1,
    );
    let (b, mut b_rx) = start(
        IceoryxOptions {
            subscriber_buffer_size: Some(2),
            ..opts_in(mode, &prefix, "slow_sub", &[], &[Topic::Telemetry])
        },
        1,
    );
    for i in 0..N {
        a.publish(&Message::Telemetry(telemetry(i, "slow")))
            .expect("publish never fails");
    }
    let mut seqs = Vec::new();
    while let Some((_, Message::Telemetry(m))) = recv_ok(&mut b_rx, Duration::from_millis(300)) {
        seqs.push(m.seq);
    }
    // A final sample that gets through makes a trailing loss visible as a gap too.
    a.publish(&Message::Telemetry(telemetry(N, "slow")))
        .expect("publish");
    let (_, last) = recv_ok(&mut b_rx, Duration::from_secs(2)).expect("marker arrives");
    let Message::Telemetry(last) = last else {
        panic!("telemetry expected")
    };
    seqs.push(last.seq);
    assert!(seqs.windows(2).all(|w| w[0] < w[1]), "in order: {seqs:?}");
    let (sa, sb) = (a.iceoryx_stats(), b.iceoryx_stats());
    eprintln!("loss case: publisher {sa:?}\n subscriber {sb:?}\n received seqs {seqs:?}");
    assert_eq!(sa.published, N + 1);
    assert!(sa.delivery_failures > 0, "a full queue must be reported");
    assert_eq!(sb.received as usize, seqs.len());
    // Every sample is received or reported lost by both sides: no silent loss. The subscriber's
    // count is exact. The publisher's may exceed the real losses: iceoryx2 can call the
    // backpressure handler for a sample that reaches the queue after all, when the subscriber
    // frees a slot at that moment (thread mode under load: 47 failures for 46 gaps in 2 of 20
    // runs; with the receive task draining concurrently, 48 for 46 in a CI run). Such a sample
    // is one of those received, so over-reporting is bounded by them; under-reporting never.
    let losses = N + 1 - sb.received;
    assert_eq!(
        sb.gaps, losses,
        "the subscriber counts every missing sample"
    );
    assert!(
        (losses..=losses + sb.received).contains(&sa.delivery_failures),
        "the publisher reports every loss: {} failures for {losses} losses and {} received",
        sa.delivery_failures,
        sb.received
    );
    assert!(a.stats().dropped > 0 && b.stats().dropped > 0);
    drop((a, b));

    // 2. No loss: the queue (64) holds everything until the subscriber reads.
    let prefix = unique_prefix("fast");
    let (c, _c_rx) = start(
        IceoryxOptions {
            send_timeout: Duration::ZERO,
            ..opts_in(mode, &prefix, "pub", &[Topic::Telemetry], &[])
        },
        1,
    );
    let (d, mut d_rx) = start(opts_in(mode, &prefix, "sub", &[], &[Topic::Telemetry]), 256);
    for i in 0..N {
        c.publish(&Message::Telemetry(telemetry(i, "fast")))
            .expect("publish");
    }
    for i in 0..N {
        let (_, m) = recv_ok(&mut d_rx, Duration::from_secs(2)).expect("arrives");
        assert_eq!(m, Message::Telemetry(telemetry(i, "fast")));
    }
    let (sc, sd) = (c.iceoryx_stats(), d.iceoryx_stats());
    assert_eq!((sc.published, sc.delivery_failures), (N, 0));
    assert_eq!((sd.received, sd.gaps), (N, 0));
    assert_eq!((c.stats().dropped, d.stats().dropped), (0, 0));
    drop((c, d));

    // 3. Back-pressure: queue of 2, a reader that takes 2 ms per sample, a publisher allowed to
    //    wait 1 s for room: slower, but nothing lost.
    let prefix = unique_prefix("wait");
    let (e, _e_rx) = start(
        IceoryxOptions {
            send_timeout: Duration::from_secs(1),
            ..opts_in(mode, &prefix, "pub", &[Topic::Telemetry], &[])
        },
        1,
    );
    let (f, mut f_rx) = start(
        IceoryxOptions {
            subscriber_buffer_size: Some(2),
            ..opts_in(mode, &prefix, "sub", &[], &[Topic::Telemetry])
        },
        1,
    );
    let reader = std::thread::spawn(move || {
        let mut n = 0;
        while let Some((_, m)) = recv_ok(&mut f_rx, Duration::from_secs(2)) {
            assert_eq!(m, Message::Telemetry(telemetry(n, "wait")));
            n += 1;
            std::thread::sleep(Duration::from_millis(2));
            if n == 30 {
                break;
            }
        }
        n
    });
    let t0 = Instant::now();
    for i in 0..30 {
        e.publish(&Message::Telemetry(telemetry(i, "wait")))
            .expect("publish");
    }
    let waited = t0.elapsed();
    assert_eq!(reader.join().expect("reader"), 30);
    let (se, sf) = (e.iceoryx_stats(), f.iceoryx_stats());
    assert_eq!((se.published, se.delivery_failures), (30, 0));
    assert_eq!((sf.received, sf.gaps), (30, 0));
    assert!(
        waited >= Duration::from_millis(20),
        "the publisher waited ({waited:?})"
    );
}

/// Peers killed with SIGKILL mid-run (five in a row, more than the 4 publishers the telemetry
/// service allows): each next peer starts fine, and both directions work afterwards.
#[test]
fn peer_killed_with_sigkill_then_new_peer_works() {
    let prefix = unique_prefix("sigkill");
    let (t, mut rx) = start(
        opts(
            &prefix,
            "survivor",
            &[Topic::Recommendation],
            &[Topic::Telemetry],
        ),
        4096,
    );
    let rec_i = std::cell::Cell::new(0u64);
    let publish_rec = |t: &IceoryxTransport| {
        let mut r = recommendation(rec_i.get());
        r.stamp = Time::now();
        rec_i.set(rec_i.get() + 1);
        t.publish(&Message::Recommendation(r))
            .expect("publish recommendation");
    };
    // Wait for telemetry from the peer tagged `tag`, answering with recommendations.
    let mut wait_for_tag = |t: &IceoryxTransport, tag: &str, peer: &mut Peer, need_rec: bool| {
        let deadline = Instant::now() + Duration::from_secs(10);
        let mut got_tel = false;
        let mut got_rec = !need_rec;
        while !(got_tel && got_rec) {
            assert!(
                Instant::now() < deadline,
                "peer {tag}: telemetry {got_tel}, rec {got_rec}"
            );
            if let Some(inbound) = recv(&mut rx, Duration::from_millis(5)) {
                match inbound.result {
                    Ok((Message::Telemetry(m), _)) => got_tel |= m.scenario == tag,
                    other => panic!("unexpected {other:?}"),
                }
            }
            publish_rec(t);
            got_rec = got_rec || peer.poll("GOT_REC");
        }
    };

    for k in 0..5 {
        let tag = format!("killed-{k}");
        let mut peer = Peer::spawn("source", &prefix, 0, &tag);
        peer.expect("READY", Duration::from_secs(20));
        wait_for_tag(&t, &tag, &mut peer, false);
        peer.sigkill();
    }
    // The dead peers' recommendation queues (64) fill up; publishing keeps working (each
    // sample costs at most `send_timeout` per full queue) until their resources are removed (by
    // this transport's periodic cleanup or by any node created meanwhile).
    for _ in 0..80 {
        publish_rec(&t);
    }
    std::thread::sleep(Duration::from_millis(1500));
    for _ in 0..80 {
        publish_rec(&t);
    }
    let failures_before = t.iceoryx_stats().delivery_failures;
    let mut peer = Peer::spawn("source", &prefix, 0, "final");
    peer.expect("READY", Duration::from_secs(20));
    wait_for_tag(&t, "final", &mut peer, true);
    peer.finish(Duration::from_secs(10));
    assert_eq!(
        t.iceoryx_stats().delivery_failures,
        failures_before,
        "the dead subscribers are gone: no more failed deliveries"
    );

    // A new transport in this process starts fine on the same services too.
    let (t2, _rx2) = start(opts(&prefix, "newcomer", &[Topic::Telemetry], &[]), 16);
    t2.publish(&Message::Telemetry(telemetry(7, "newcomer")))
        .expect("publish");
    let deadline = Instant::now() + Duration::from_secs(5);
    loop {
        let inbound = recv(&mut rx, deadline.saturating_duration_since(Instant::now()))
            .expect("newcomer's telemetry arrives");
        if let Ok((Message::Telemetry(m), _)) = inbound.result
            && m.scenario == "newcomer"
        {
            break;
        }
    }
    eprintln!("survivor after the kills: {:?}", t.iceoryx_stats());
}

/// A peer built from other `.msg` files (other schema hash) and a sample that is not valid CDR
/// are forwarded as errors with the reason; the next good sample decodes.
#[test]
fn foreign_schema_and_bad_cdr_are_rejected() {
    foreign_schema_and_bad_cdr(ReceiveMode::Thread);
}

#[test]
fn foreign_schema_and_bad_cdr_are_rejected_runtime_receive() {
    foreign_schema_and_bad_cdr(ReceiveMode::Runtime);
}

fn foreign_schema_and_bad_cdr(mode: ReceiveMode) {
    use iceoryx2::prelude::*;
    let prefix = unique_prefix("reject");
    let (t, mut rx) = start(opts_in(mode, &prefix, "sub", &[], &[Topic::Telemetry]), 16);

    // A raw iceoryx2 publisher (the single-threaded `ipc` variant, as other tools would use).
    let q = topic_qos(Topic::Telemetry);
    let node = NodeBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .expect("node");
    let name = ServiceName::new(&service_name(&prefix, Topic::Telemetry)).expect("name");
    let svc = node
        .service_builder(&name)
        .publish_subscribe::<[u8]>()
        .user_header::<FrameHeader>()
        .enable_safe_overflow(q.enable_safe_overflow)
        .subscriber_max_buffer_size(q.subscriber_max_buffer_size)
        .history_size(q.history_size)
        .max_publishers(q.max_publishers)
        .max_subscribers(q.max_subscribers)
        .max_nodes(q.max_nodes)
        .subscriber_max_borrowed_samples(q.subscriber_max_borrowed_samples)
        .open_or_create()
        .expect("open the service");
    let publisher = svc
        .publisher_builder()
        .initial_max_slice_len(8192)
        .create()
        .expect("publisher");
    let ev = node
        .service_builder(&name)
        .event()
        .max_notifiers(EVENT_MAX_NOTIFIERS)
        .max_listeners(EVENT_MAX_LISTENERS)
        .max_nodes(EVENT_MAX_NODES)
        .open_or_create()
        .expect("event service");
    let notifier = ev.notifier_builder().create().expect("notifier");
    let good = Message::Telemetry(telemetry(1, "raw"))
        .to_cdr()
        .expect("cdr");
    let ours = schema_hash(Topic::Telemetry);
    let send = |seq: u64, hash: u64, bytes: &[u8]| {
        let mut s = publisher.loan_slice_uninit(bytes.len()).expect("loan");
        *s.user_header_mut() = FrameHeader {
            seq,
            publish_ns: now_ns(),
            schema_hash: hash,
        };
        s.write_from_slice(bytes).send().expect("send");
        notifier.notify().expect("notify");
    };
    send(0, ours ^ 1, &good);
    send(1, ours, &[0x00, 0x01, 0x00, 0x00, 0xff, 0xff, 0xff, 0x7f]);
    send(2, ours, &good);

    let a = recv(&mut rx, Duration::from_secs(2)).expect("first");
    let e = a.result.expect_err("foreign schema rejected");
    assert!(e.contains("schema hash mismatch"), "{e}");
    let b = recv(&mut rx, Duration::from_secs(2)).expect("second");
    let e = b.result.expect_err("bad CDR rejected");
    assert!(e.contains("undecodable"), "{e}");
    let c = recv(&mut rx, Duration::from_secs(2)).expect("third");
    let (m, bytes) = c.result.expect("good sample decodes");
    assert_eq!(m, Message::Telemetry(telemetry(1, "raw")));
    assert_eq!(bytes, good);
    let s = t.iceoryx_stats();
    assert_eq!((s.received, s.rejected, s.gaps), (3, 2, 0));
}

/// `grid_info` is latched: a subscriber that starts after the publish still gets it.
#[test]
fn late_subscriber_gets_grid_info() {
    late_subscriber(ReceiveMode::Thread);
}

#[test]
fn late_subscriber_gets_grid_info_runtime_receive() {
    late_subscriber(ReceiveMode::Runtime);
}

fn late_subscriber(mode: ReceiveMode) {
    let prefix = unique_prefix("latched");
    let (p, _p_rx) = start(opts_in(mode, &prefix, "sim", &[Topic::GridInfo], &[]), 4);
    let info = GridInfo {
        stamp: Time { sec: 5, nanosec: 6 },
        grid_id: "l2rpn_case14_sandbox".to_string(),
        n_sub: 14,
        n_line: 20,
        sub_names: (0..14).map(|i| format!("sub_{i}")).collect(),
        thermal_limits: vec_f64(20, |j| 300.0 + j as f64),
        gen_redispatchable: vec![true, false, true, false, false, true],
        ..GridInfo::default()
    };
    p.publish(&Message::GridInfo(info.clone()))
        .expect("publish");
    std::thread::sleep(Duration::from_millis(100));
    let (s, mut rx) = start(opts_in(mode, &prefix, "daemon", &[], &[Topic::GridInfo]), 4);
    let (_, m) = recv_ok(&mut rx, Duration::from_secs(3)).expect("history delivers grid_info");
    assert_eq!(m, Message::GridInfo(info));
    assert!(
        recv(&mut rx, Duration::from_millis(150)).is_none(),
        "exactly once"
    );
    assert_eq!(s.stats().dropped, 0);
}

/// Publishing a topic the transport was not started for is an error, not a silent no-op; a
/// transport starts and stops quickly.
#[test]
fn unconfigured_topic_is_an_error_and_drop_is_prompt() {
    unconfigured_topic_and_drop(ReceiveMode::Thread);
}

#[test]
fn unconfigured_topic_is_an_error_and_drop_is_prompt_runtime_receive() {
    unconfigured_topic_and_drop(ReceiveMode::Runtime);
}

fn unconfigured_topic_and_drop(mode: ReceiveMode) {
    let prefix = unique_prefix("misc");
    let (t, _rx) = start(
        opts_in(
            mode,
            &prefix,
            "only_status",
            &[Topic::Status],
            &[Topic::Events],
        ),
        4,
    );
    let err = t
        .publish(&Message::Telemetry(telemetry(0, "x")))
        .expect_err("telemetry is not configured");
    assert!(err.to_string().contains("not configured"), "{err}");
    assert_eq!(t.name(), "iceoryx2");
    let t0 = Instant::now();
    drop(t);
    assert!(
        t0.elapsed() < Duration::from_secs(1),
        "drop took {:?}",
        t0.elapsed()
    );
}

/// `config/iceoryx2.toml` parses (iceoryx2 ignores unknown keys, so the values are checked).
#[test]
fn shipped_iceoryx2_config_is_valid() {
    use iceoryx2::prelude::*;
    let path = root().join("config/iceoryx2.toml");
    let fp = FilePath::new(path.to_string_lossy().as_bytes()).expect("path");
    let c = Config::from_file(&fp).expect("config/iceoryx2.toml loads");
    let d = &c.defaults.publish_subscribe;
    let q = topic_qos(Topic::Telemetry);
    assert!(!d.enable_safe_overflow);
    assert_eq!(d.max_publishers, q.max_publishers);
    assert_eq!(d.max_subscribers, q.max_subscribers);
    assert_eq!(d.subscriber_max_buffer_size, q.subscriber_max_buffer_size);
    assert_eq!(
        d.subscriber_max_borrowed_samples,
        q.subscriber_max_borrowed_samples
    );
    assert_eq!(d.backpressure_strategy, BackpressureStrategy::DiscardData);
    assert_eq!(c.defaults.event.max_notifiers, EVENT_MAX_NOTIFIERS);
    assert_eq!(c.defaults.event.max_listeners, EVENT_MAX_LISTENERS);
    assert!(c.global.node.cleanup_dead_nodes_on_creation);
    assert!(c.global.service.cleanup_dead_nodes_on_open);
    assert_eq!(c.global.prefix, Config::default().global.prefix);
    // And through the transport's own option.
    let (tx, _rx) = mpsc::channel(1);
    let o = IceoryxOptions {
        config_file: Some(path),
        ..opts(
            &unique_prefix("config"),
            "cfg",
            &[Topic::Status],
            &[Topic::Status],
        )
    };
    IceoryxTransport::start(o, tx).expect("starts with the config file");
}

/// `ReceiveMode::Auto` follows the caller (tasks inside a tokio runtime, a thread outside);
/// `Runtime` without a usable runtime is a clear error, not a panic or a silent thread.
#[test]
fn receive_modes_follow_the_runtime() {
    let prefix = unique_prefix("modes");
    let auto = |node: &str| opts_in(ReceiveMode::Auto, &prefix, node, &[], &[Topic::Status]);
    let (tx, _rx) = mpsc::channel(4);
    let outside = IceoryxTransport::start(auto("outside"), tx.clone()).expect("starts");
    assert!(!outside.receives_on_runtime());
    let inside = {
        let _guard = shared_runtime().enter();
        IceoryxTransport::start(auto("inside"), tx.clone()).expect("starts")
    };
    assert!(inside.receives_on_runtime());

    let runtime = |node: &str| opts_in(ReceiveMode::Runtime, &prefix, node, &[], &[Topic::Status]);
    let err = IceoryxTransport::start(runtime("no_rt"), tx.clone()).expect_err("no runtime");
    assert!(err.to_string().contains("needs a tokio runtime"), "{err}");
    let no_io = tokio::runtime::Builder::new_current_thread()
        .enable_time()
        .build()
        .expect("runtime without I/O");
    let err = {
        let _guard = no_io.enter();
        IceoryxTransport::start(runtime("no_io"), tx).expect_err("no I/O driver")
    };
    assert!(err.to_string().contains("no I/O driver"), "{err}");
}

/// The demo's shape on one runtime, woken by the reactor alone (the housekeeping tick that would
/// pick up a missed wake-up is set to an hour): a "daemon" task answers each telemetry with a
/// recommendation, the "simulator" waits for each answer before the next telemetry. Every round
/// trip completes, in order, with nothing dropped, gapped or rejected on either side.
#[test]
fn closed_loop_on_one_runtime_needs_no_tick() {
    const N: u64 = 2000;
    let prefix = unique_prefix("loop");
    let hour = Duration::from_secs(3600);
    let o = |node: &str, publish: &[Topic], subscribe: &[Topic]| IceoryxOptions {
        tick: hour,
        ..opts_in(ReceiveMode::Runtime, &prefix, node, publish, subscribe)
    };
    let rt = shared_runtime();
    let _guard = rt.enter();
    let (dtx, mut drx) = mpsc::channel(16);
    let daemon = std::sync::Arc::new(
        IceoryxTransport::start(
            o("daemon", &[Topic::Recommendation], &[Topic::Telemetry]),
            dtx,
        )
        .expect("daemon transport"),
    );
    let (stx, mut srx) = mpsc::channel(16);
    let sim = IceoryxTransport::start(o("sim", &[Topic::Telemetry], &[Topic::Recommendation]), stx)
        .expect("sim transport");
    let d = daemon.clone();
    let answering = rt.spawn(async move {
        let mut answered = 0u64;
        while let Some(inbound) = drx.recv().await {
            let Ok((Message::Telemetry(t), _)) = inbound.result else {
                panic!("telemetry expected: {:?}", inbound.result.err());
            };
            d.publish(&Message::Recommendation(recommendation(t.seq)))
                .expect("publish recommendation");
            answered += 1;
            if answered == N {
                break;
            }
        }
        answered
    });
    rt.block_on(async {
        // The daemon's subscriber must exist before the first telemetry (no history on it).
        tokio::time::sleep(Duration::from_millis(100)).await;
        for i in 0..N {
            sim.publish(&Message::Telemetry(telemetry(i, "loop")))
                .expect("publish telemetry");
            let inbound = tokio::time::timeout(Duration::from_secs(2), srx.recv())
                .await
                .unwrap_or_else(|_| panic!("no answer to telemetry {i} within 2 s"))
                .expect("channel open");
            let Ok((Message::Recommendation(r), _)) = inbound.result else {
                panic!("recommendation expected: {:?}", inbound.result.err());
            };
            assert_eq!(r, recommendation(i));
        }
    });
    assert_eq!(rt.block_on(answering).expect("daemon task"), N);
    let (sd, ss) = (daemon.iceoryx_stats(), sim.iceoryx_stats());
    assert_eq!(
        (sd.received, sd.published, sd.gaps, sd.rejected),
        (N, N, 0, 0)
    );
    assert_eq!(
        (ss.received, ss.published, ss.gaps, ss.rejected),
        (N, N, 0, 0)
    );
    assert_eq!((daemon.stats().dropped, sim.stats().dropped), (0, 0));
}
