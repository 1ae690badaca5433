//! The ROS 2 transport (`src/transport/ros2.rs`) against an independent peer, Eclipse Cyclone
//! DDS through Python (`tools/tests/cyclone_peer.py`, types parsed from `msgs/msg/*.msg`), in
//! both directions, over real DDS on the loopback interface.
//!
//! Network safety: every participant is loopback-only (`Ros2Options::loopback_only`, Cyclone via
//! `tools/tests/cyclone_loopback.xml`), each test has its own DDS domain derived from the process
//! id (100..212), and message counts are bounded. Each test is capped at 30 s.

use std::io::{BufRead, BufReader, Write};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use gridsentry::msgs::{self, GridTelemetry, Message, Recommendation, RosMessage, Topic};
use gridsentry::transport::Transport;
use tokio::sync::mpsc;

mod common;
use common::ros2_local::*;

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
        let python = common::root().join(".venv/bin/python");
        assert!(
            python.exists(),
            "{} missing: the Cyclone DDS peer needs the project's .venv with cyclonedds 11.0.1",
            python.display()
        );
        let config = common::root().join("tools/tests/cyclone_loopback.xml");
        let mut child = Command::new(python)
            .arg(common::root().join("tools/tests/cyclone_peer.py"))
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
