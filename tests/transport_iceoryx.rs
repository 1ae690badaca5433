//! The iceoryx2 transport (`src/transport/iceoryx.rs`) between processes: another process of this
//! test binary (re-executed as a peer), an independent Python peer (iceoryx2's Python binding +
//! rosbags' CDR codec), and recovery after a peer was killed with SIGKILL. In one process:
//! `tests/transport_iceoryx_local.rs`.
//!
//! Every test uses its own service-name prefix, so the tests can run in parallel (and next to a
//! running daemon) without crossing.

use std::io::{BufRead, BufReader, Write};
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::mpsc as std_mpsc;
use std::time::{Duration, Instant};

use gridsentry::msgs::{GridTelemetry, Message, Recommendation, Time, Topic};
use gridsentry::transport::iceoryx::{
    EVENT_MAX_LISTENERS, EVENT_MAX_NODES, EVENT_MAX_NOTIFIERS, IceoryxTransport, service_name,
    topic_qos,
};
use gridsentry::transport::{Inbound, Transport};

mod common;
use common::iceoryx_local::*;
use common::iceoryx_peer;

const PEER_ENV: &str = "GRIDSENTRY_ICEORYX_PEER";
const PREFIX_ENV: &str = "GRIDSENTRY_ICEORYX_PREFIX";
const COUNT_ENV: &str = "GRIDSENTRY_ICEORYX_COUNT";
const TAG_ENV: &str = "GRIDSENTRY_ICEORYX_TAG";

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
        "msg_dir": common::root().join("msgs/msg"),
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
