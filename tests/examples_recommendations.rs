//! The subscriber examples (`examples/recommendations.rs`, `examples/python/recommendations_*.py`)
//! receive and decode the recommendations of a running `gridsentry demo`, over iceoryx2 and over
//! ROS 2 (DDS on loopback): every line they print is a recommendation the demo recorded in its
//! MCAP log, field for field. The Python ones decode with rosbags and Cyclone DDS, independently
//! of the Rust codec.

use std::collections::BTreeMap;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use gridsentry::msgs::{Message, Recommendation, action_kind, reason};
use gridsentry::record::read_contract_messages;
use serde_json::Value;

mod common;

use common::root;

/// Steps the demo plays, at this pace (steps/s): long enough for a subscriber that joins late.
const STEPS: u32 = 30;
const RATE: &str = "10";
/// What each example must receive (a late joiner may miss the first few).
const COUNT: usize = 10;

/// `target/<profile>/examples/recommendations`, which `cargo test` builds beside this test.
fn rust_example() -> PathBuf {
    let exe = std::env::current_exe().expect("test binary");
    let profile = exe
        .parent()
        .and_then(Path::parent)
        .expect("target/<profile>");
    let bin = profile.join("examples/recommendations");
    assert!(
        bin.exists(),
        "{} missing: cargo build --release --examples (cargo test --release builds it)",
        bin.display()
    );
    bin
}

fn python() -> PathBuf {
    common::venv_python("the Python examples need the project's .venv")
}

/// A DDS domain of this test run (1..=98, away from the other ROS 2 tests' 100..=232).
fn domain(slot: u32) -> String {
    (1 + (std::process::id() % 49) * 2 + slot).to_string()
}

fn scratch(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join("examples_recommendations")
        .join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("scratch dir");
    d
}

/// A running example: its stdout lines and its stderr lines, each through a channel.
struct Subscriber {
    child: Child,
    stdout: mpsc::Receiver<String>,
    stderr: mpsc::Receiver<String>,
}

fn lines_of(r: impl std::io::Read + Send + 'static) -> mpsc::Receiver<String> {
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(r).lines().map_while(Result::ok) {
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    rx
}

impl Subscriber {
    fn spawn(cmd: &mut Command) -> Subscriber {
        let mut child = cmd
            .current_dir(root())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("spawn the example");
        let stdout = lines_of(child.stdout.take().expect("stdout"));
        let stderr = lines_of(child.stderr.take().expect("stderr"));
        Subscriber {
            child,
            stdout,
            stderr,
        }
    }

    /// Waits for the example to say it subscribed.
    fn subscribed(&self) {
        let deadline = Instant::now() + Duration::from_secs(30);
        while let Some(left) = deadline.checked_duration_since(Instant::now()) {
            match self.stderr.recv_timeout(left) {
                Ok(line) if line.starts_with("subscribed to ") => return,
                Ok(_) => {}
                Err(_) => break,
            }
        }
        panic!("the example did not subscribe within 30 s");
    }

    /// The first `COUNT` lines, then the example's exit.
    fn received(mut self) -> Vec<Value> {
        let deadline = Instant::now() + Duration::from_secs(60);
        let mut lines = Vec::new();
        while lines.len() < COUNT {
            let left = deadline.saturating_duration_since(Instant::now());
            let Ok(line) = self.stdout.recv_timeout(left) else {
                let err: Vec<String> = self.stderr.try_iter().collect();
                panic!(
                    "{} of {COUNT} recommendations; stderr:\n{}",
                    lines.len(),
                    err.join("\n")
                );
            };
            lines.push(serde_json::from_str(&line).unwrap_or_else(|e| panic!("{e}: {line}")));
        }
        let status = self.child.wait().expect("the example exits");
        assert!(status.success(), "the example exited with {status}");
        lines
    }
}

impl Drop for Subscriber {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Runs `gridsentry demo` (recorded in `dir`) to its end; returns the recorded recommendations
/// by telemetry sequence number.
fn demo(dir: &Path, extra: &[&str], envs: &[(&str, &str)]) -> BTreeMap<u64, Recommendation> {
    let out = Command::new(env!("CARGO_BIN_EXE_gridsentry"))
        .current_dir(root())
        .args(["demo", "--adversary", "none", "--rate", RATE, "--json"])
        .args(["--steps", &STEPS.to_string()])
        .arg("--record")
        .arg(dir)
        .args(extra)
        .envs(envs.iter().copied())
        .output()
        .expect("run gridsentry demo");
    common::assert_ran(&out, "demo");
    let log = common::mcap_in(dir).expect("an MCAP log");
    let recorded = read_contract_messages(&log).expect("the demo's log");
    let by_seq: BTreeMap<u64, Recommendation> = recorded
        .messages
        .into_iter()
        .filter_map(|(_, _, m)| match m {
            Message::Recommendation(r) => Some((r.telemetry_seq, r)),
            _ => None,
        })
        .collect();
    assert_eq!(by_seq.len(), STEPS as usize, "recommendations recorded");
    by_seq
}

/// Every received line is the recorded recommendation of its telemetry, field for field.
fn assert_recorded(lines: &[Value], recorded: &BTreeMap<u64, Recommendation>) {
    let mut seen = Vec::new();
    for l in lines {
        let seq = l["telemetry_seq"].as_u64().expect("telemetry_seq");
        let r = recorded
            .get(&seq)
            .unwrap_or_else(|| panic!("no recorded recommendation for {l}"));
        let expected = [
            ("step", Value::from(r.step)),
            ("stamp_ns", Value::from(r.stamp.nanos())),
            ("model_id", Value::from(r.model_id.as_str())),
            ("reason", Value::from(reason::name(r.reason))),
            ("action", Value::from(action_kind::name(r.action.kind))),
            ("table_index", Value::from(r.action.table_index)),
            ("description", Value::from(r.action.description.as_str())),
            ("candidates", Value::from(r.candidates.len())),
            ("latency_us", Value::from(r.latency_us)),
        ];
        for (key, want) in expected {
            assert_eq!(l[key], want, "{key} of {l}");
        }
        for (key, want) in [
            ("current_max_rho", r.current_max_rho),
            ("simulated_max_rho", r.simulated_max_rho),
        ] {
            let got = l[key].as_f64().unwrap_or(f64::NAN);
            assert_eq!(got.to_bits(), want.to_bits(), "{key} of {l}: {want}");
        }
        seen.push(seq);
    }
    let mut sorted = seen.clone();
    sorted.dedup();
    assert_eq!(sorted.len(), seen.len(), "a recommendation printed twice");
    assert!(seen.is_sorted(), "recommendations out of order: {seen:?}");
}

#[test]
fn rust_example_over_iceoryx2() {
    let prefix = format!("examples-rust-{}/", std::process::id());
    let sub = Subscriber::spawn(Command::new(rust_example()).args([
        "--service-prefix",
        &prefix,
        "--count",
        &COUNT.to_string(),
    ]));
    sub.subscribed();
    let recorded = demo(
        &scratch("rust_iceoryx2"),
        &["--service-prefix", &prefix],
        &[],
    );
    let lines = sub.received();
    // Subscribed before the demo started: it misses none.
    let first = recorded.values().next().map(|r| r.step);
    assert_eq!(lines[0]["step"].as_u64(), first.map(u64::from));
    assert_recorded(&lines, &recorded);
}

/// `example` (given the domain) receives the recommendations of a demo that mirrors its
/// traffic on ROS 2, on a domain of this test run.
fn over_ros2(slot: u32, tag: &str, example: &mut Command) {
    let domain = domain(slot);
    let sub = Subscriber::spawn(example.env("ROS_DOMAIN_ID", &domain));
    sub.subscribed();
    let prefix = format!("examples-{tag}-{}/", std::process::id());
    let recorded = demo(
        &scratch(tag),
        &["--ros2", "--service-prefix", &prefix],
        &[("ROS_DOMAIN_ID", &domain)],
    );
    assert_recorded(&sub.received(), &recorded);
}

#[test]
fn rust_example_over_ros2() {
    over_ros2(
        0,
        "rust_ros2",
        Command::new(rust_example()).args(["--ros2", "--count", &COUNT.to_string()]),
    );
}

#[test]
fn python_example_over_iceoryx2() {
    let prefix = format!("examples-py-{}/", std::process::id());
    // It opens the daemon's services once they exist, so it starts first and waits.
    let sub = Subscriber::spawn(
        Command::new(python())
            .arg("examples/python/recommendations_iceoryx2.py")
            .args(["--service-prefix", &prefix, "--count", &COUNT.to_string()]),
    );
    let recorded = demo(
        &scratch("python_iceoryx2"),
        &["--service-prefix", &prefix],
        &[],
    );
    assert_recorded(&sub.received(), &recorded);
}

#[test]
fn python_example_over_ros2() {
    over_ros2(
        1,
        "python_ros2",
        Command::new(python())
            .arg("examples/python/recommendations_ros2.py")
            .args(["--count", &COUNT.to_string()]),
    );
}
