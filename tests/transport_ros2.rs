//! The ROS 2 transport (`src/transport/ros2.rs`) over real DDS on the loopback interface:
//! two participants in one process, two processes (this test binary re-executed as the peer), a
//! late joiner on the latched `grid_info`, and `gridsentry demo --ros2`'s mirror. With an
//! independent peer (Eclipse Cyclone DDS): `tests/transport_ros2_cyclone.rs`.
//!
//! Network safety: every participant is loopback-only (`Ros2Options::loopback_only`), each test
//! has its own DDS domain derived from the process id (100..212), and message counts are bounded.
//! Each test is capped at 30 s.
//!
//! Discovery takes 1–3 s, and samples written before the two sides have matched may be lost, so
//! every exchange first waits for matching, then repeats a probe message until the receiver has
//! seen one, and only then sends the messages it checks.

use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use gridsentry::msgs::{
    self, GridEvent, GridInfo, GridTelemetry, Message, Recommendation, RosMessage, Time, Topic,
    event_kind,
};
use gridsentry::transport::Transport;
use gridsentry::transport::ros2::{
    self, MAX_DOMAIN_ID, Ros2Options, Ros2Transport, parse_domain_id, qos_for, type_name,
};
use tokio::sync::mpsc;

mod common;
use common::ros2_local::*;

// Two-process test: the child is this binary, run with these variables.
const CHILD_DOMAIN_ENV: &str = "GRIDSENTRY_ROS2_CHILD_DOMAIN";
const CHILD_TAG_ENV: &str = "GRIDSENTRY_ROS2_CHILD_TAG";
const TWO_PROCESS_COUNT: u64 = 20;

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
