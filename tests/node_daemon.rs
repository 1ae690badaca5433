//! The daemon's contract with its inputs and with the simulator:
//! - bad telemetry (NaN/inf, wrong lengths, unknown grid, duplicate / out-of-order sequence
//!   numbers, stale stamps) is rejected with a reason, counted in `NodeStatus`, and the daemon
//!   keeps serving; a corrupt model file and a bad config are clear start-up errors;
//! - closed loop: the same scenario, seed and agent give the same survival and the same actions
//!   in-process (`gridsentry eval`) and through iceoryx2 topics between two processes
//!   (`gridsentry sim --closed-loop` + `gridsentry run`);
//! - the demo prints its summary and leaves a log that `inspect` reads.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use gridsentry::config::Config;
use gridsentry::msgs::Time;
use gridsentry::node::core::DaemonCore;
use gridsentry::node::setup;
use gridsentry::node::telemetry::{Expect, grid_info, telemetry_from_env};
use gridsentry::policy::agent::{Agent, AgentOptions};
use serde_json::Value;

mod common;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}
fn sandbox() -> PathBuf {
    root().join("data/l2rpn_case14_sandbox")
}
fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_gridsentry")
}

fn daemon(model: &str) -> (DaemonCore, gridsentry::env::Env, String) {
    let (mut env, grid) = setup::load_env(&sandbox()).expect("dataset");
    let cfg = Config::default();
    let agent = setup::agent(&cfg, &env, &grid, model, AgentOptions::default()).expect("agent");
    let info = grid_info(&env, &grid, &agent.table.table.hash(), &[]);
    let core = DaemonCore::new(agent, info, Expect::of(&env, &grid), 5000);
    env.reset(0, 0, Some(50), 0).expect("reset");
    (core, env, grid)
}

#[test]
fn bad_telemetry_is_rejected_counted_and_the_daemon_keeps_serving() {
    let (mut core, env, grid) = daemon("greedy");
    let now = || gridsentry::msgs::now_ns();
    let good = telemetry_from_env(&env, &grid, 10);
    let rec = core
        .on_telemetry(&good, now())
        .expect("a valid snapshot gets a recommendation");
    assert_eq!(rec.telemetry_seq, 10);

    let mut cases: Vec<(&str, gridsentry::msgs::GridTelemetry)> = Vec::new();
    let mut t = telemetry_from_env(&env, &grid, 11);
    t.a_or[3] = f64::NAN;
    cases.push(("non_finite", t));
    let mut t = telemetry_from_env(&env, &grid, 12);
    t.load_p[0] = f64::INFINITY;
    cases.push(("non_finite", t));
    let mut t = telemetry_from_env(&env, &grid, 13);
    t.gen_p.pop();
    cases.push(("wrong_length", t));
    let mut t = telemetry_from_env(&env, &grid, 14);
    t.topo_vect.push(1);
    cases.push(("wrong_length", t));
    let mut t = telemetry_from_env(&env, &grid, 15);
    t.grid_id = "some_other_grid".into();
    cases.push(("unknown_grid", t));
    // A duplicate is the same message again; an out-of-order one was sent before the last one
    // used (a lower number stamped later is a restarted source: tests/node_input.rs).
    cases.push(("duplicate", good.clone()));
    let mut t = telemetry_from_env(&env, &grid, 3);
    t.stamp = Time::from_nanos(good.stamp.nanos() - 1_000_000);
    cases.push(("out_of_order", t));
    let mut t = telemetry_from_env(&env, &grid, 16);
    t.stamp = Time::from_nanos(now() - 60_000_000_000);
    cases.push(("stale", t));
    let mut t = telemetry_from_env(&env, &grid, 17);
    t.topo_vect[0] = 7;
    cases.push(("bad_value", t));
    for (code, t) in &cases {
        let err = core.on_telemetry(t, now()).expect_err(code);
        assert_eq!(err.code, *code, "{err}");
        assert!(!err.detail.is_empty());
    }
    let status = core.status("test", "running");
    assert_eq!(status.rejected, cases.len() as u64);
    assert_eq!(status.received, cases.len() as u64 + 1);
    assert!(
        status.reject_reasons.contains(&"non_finite: 2".to_string()),
        "{:?}",
        status.reject_reasons
    );
    assert!(status.reject_reasons.contains(&"stale: 1".to_string()));
    assert!(!status.last_error.is_empty());
    // Still serving: the next valid snapshot (a later sequence number) gets its recommendation.
    let next = telemetry_from_env(&env, &grid, 20);
    assert!(core.on_telemetry(&next, now()).is_ok());
    assert_eq!(core.status("test", "running").published, 2);
}

/// Doing nothing decides from the snapshot alone: over an episode the agent solves no power flow
/// (it restores no state to simulate from), and every recommendation is do-nothing, reason
/// safe, with the max rho of the simulator's own state.
#[test]
fn a_do_nothing_decision_solves_no_power_flow() {
    use gridsentry::msgs::{Message, action_kind, reason};
    let (mut core, _, grid) = daemon("do-nothing");
    let (env, _) = setup::load_env(&sandbox()).expect("dataset");
    let mut sim = gridsentry::node::core::SimCore::new(env, &grid, core.info.clone(), None);
    let mut pending = sim.start(0, 0, Some(30), 0).expect("start");
    let mut decisions = 0;
    while let Some(t) = pending.iter().find_map(|m| match m {
        Message::Telemetry(t) => Some(t.clone()),
        _ => None,
    }) {
        let rec = core
            .on_telemetry(&t, gridsentry::msgs::now_ns())
            .expect("recommendation");
        let rho = sim
            .env
            .observation()
            .rho
            .iter()
            .copied()
            .fold(0.0, f64::max);
        assert_eq!(rec.action.kind, action_kind::DO_NOTHING, "step {}", t.step);
        assert_eq!(rec.reason, reason::SAFE, "step {}", t.step);
        assert!((rec.current_max_rho - rho).abs() < 1e-9, "step {}", t.step);
        decisions += 1;
        let step = sim.step(Some(&rec)).expect("step");
        if step.done {
            break;
        }
        pending = step.messages;
    }
    assert!(decisions >= 30, "{decisions} decisions");
    let stats = core.agent.env().solver_stats();
    assert_eq!((stats.ac_solves, stats.dc_solves), (0, 0));
}

#[test]
fn a_corrupt_model_file_and_a_bad_config_are_clear_errors() {
    let dir = std::env::temp_dir().join(format!("gridsentry-badmodel-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let bad = dir.join("broken.onnx");
    std::fs::write(&bad, b"this is not an onnx model").expect("write");
    let (env, grid) = setup::load_env(&sandbox()).expect("dataset");
    let table = setup::action_table(&env).expect("the action table");
    let err = Agent::load_model(&bad, &env, &grid, &table, None)
        .err()
        .expect("refused");
    let msg = err.to_string();
    assert!(
        msg.contains("broken.onnx") && msg.contains("not a loadable ONNX model"),
        "{msg}"
    );
    // A model built for another observation spec is refused at start-up, naming the hash.
    let adv = root().join("tests/fixtures/policy/adversary_linear.onnx");
    let msg = Agent::load_model(&adv, &env, &grid, &table, None)
        .err()
        .expect("refused")
        .to_string();
    assert!(msg.contains("adversary_linear.onnx"), "{msg}");

    let cfg = dir.join("bad.toml");
    std::fs::write(&cfg, "[agent]\ntop_k = 0\n").expect("write");
    let out = Command::new(bin())
        .args(["demo", "--config"])
        .arg(&cfg)
        .output()
        .expect("run");
    common::assert_refused(&out, &["bad.toml", "agent.top_k"]);
    // agent.top_k within the config's range but above this grid's action table.
    std::fs::write(&cfg, "[agent]\ntop_k = 500\n").expect("write");
    let out = Command::new(bin())
        .args(["demo", "--no-record", "--model", "greedy", "--config"])
        .arg(&cfg)
        .output()
        .expect("run");
    common::assert_refused(&out, &["agent.top_k", "action table"]);
    std::fs::remove_dir_all(&dir).ok();
}

fn json_out(cmd: &mut Command) -> Value {
    let out = cmd.output().expect("run gridsentry");
    assert!(
        out.status.success(),
        "{:?} failed: {}",
        cmd,
        String::from_utf8_lossy(&out.stderr)
    );
    common::json_of_stdout(&String::from_utf8_lossy(&out.stdout))
}

/// Run `gridsentry eval` on the first test episode, then the same episode as `sim --closed-loop`
/// + `run` in two processes over iceoryx2, and compare.
fn closed_loop_matches_eval(dataset: &Path, agent: &str, extra_eval: &[&str], length: usize) {
    let tmp = std::env::temp_dir().join(format!(
        "gridsentry-loop-{}-{}",
        std::process::id(),
        agent.replace('/', "_")
    ));
    std::fs::create_dir_all(&tmp).expect("dir");
    let len = length.to_string();
    let eval = json_out(
        Command::new(bin())
            .args([
                "eval",
                "--agent",
                agent,
                "--adversary",
                "random",
                "--dataset",
            ])
            .arg(dataset)
            .args(extra_eval)
            .args([
                "--split",
                "test",
                "--episodes",
                "1",
                "--length",
                &len,
                "--seed",
                "3",
                "--json",
            ]),
    );
    let ep = &eval["episodes"][0];
    let prefix = format!("loop{}{}/", std::process::id(), agent.len());
    let mut run = Command::new(bin());
    run.args([
        "run",
        "--model",
        agent,
        "--no-record",
        "--duration",
        "120",
        "--service-prefix",
        &prefix,
        "--dataset",
    ])
    .arg(dataset);
    if !extra_eval.contains(&"--guard") {
        // eval without --guard takes the policy's argmax; so must the daemon.
        let cfg = tmp.join("noguard.toml");
        std::fs::write(&cfg, "[agent]\nguard = false\nsimulate = false\n").expect("config");
        run.arg("--config").arg(cfg);
    }
    let mut daemon = run
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("start the daemon");
    let sim = json_out(
        Command::new(bin())
            .args([
                "sim",
                "--closed-loop",
                "--adversary",
                "random",
                "--service-prefix",
                &prefix,
                "--json",
                "--dataset",
            ])
            .arg(dataset)
            .arg("--record")
            .arg(&tmp)
            .args(["--chronic", ep["chronic"].as_str().expect("chronic")])
            .args(["--start", &ep["start"].to_string()])
            .args(["--steps", &len])
            .args(["--seed", &ep["seed"].to_string()]),
    );
    let _ = daemon.kill();
    let _ = daemon.wait();
    let got = &sim["episodes"][0];
    assert_eq!(sim["timeouts"], 0, "{sim}");
    assert_eq!(got["steps_survived"], ep["steps"], "eval {ep} vs sim {got}");
    assert!(
        ep["actions"].as_array().is_some_and(|a| !a.is_empty()),
        "the model acts in this episode (else comparing actions proves nothing): {ep}"
    );
    assert_eq!(got["actions"], ep["actions"], "eval {ep} vs sim {got}");
    assert_eq!(got["attacks"], ep["attacks"]);
    assert!(
        (got["reward"].as_f64().expect("reward") - ep["reward"].as_f64().expect("reward")).abs()
            < 1e-9
    );
    std::fs::remove_dir_all(&tmp).ok();
}

#[test]
fn closed_loop_over_iceoryx2_matches_in_process_eval_greedy_guard() {
    closed_loop_matches_eval(&sandbox(), "greedy", &["--guard"], 120);
}

#[test]
fn closed_loop_over_iceoryx2_matches_in_process_eval_gtrxl_model() {
    let model = root().join("models/tppo.onnx");
    closed_loop_matches_eval(
        &root().join("data/rte_case14_realistic"),
        model.to_str().expect("path"),
        &[],
        200,
    );
}

#[test]
fn demo_prints_its_summary_and_its_log_is_inspectable() {
    let tmp = std::env::temp_dir().join(format!("gridsentry-demo-{}", std::process::id()));
    let summary = json_out(
        Command::new(bin())
            .args([
                "demo",
                "--model",
                "greedy",
                "--steps",
                "60",
                "--json",
                "--dataset",
            ])
            .arg(sandbox())
            .arg("--record")
            .arg(&tmp)
            .args(["--chronic", "0000"]),
    );
    for key in [
        "steps_survived",
        "attacks",
        "recommendations",
        "actions_applied",
        "rejected",
        "latency_us",
        "mcap",
    ] {
        assert!(summary.get(key).is_some(), "{key} missing in {summary}");
    }
    let survived = summary["steps_survived"].as_u64().expect("steps");
    assert!(survived >= 1);
    let mcap = PathBuf::from(summary["mcap"].as_str().expect("mcap path"));
    assert!(mcap.is_file());
    let inspect = json_out(Command::new(bin()).arg("inspect").arg(&mcap).arg("--json"));
    let text = inspect.to_string();
    assert!(
        text.contains("/gridsentry/recommendation") && text.contains("/gridsentry/telemetry"),
        "{text}"
    );
    // Every telemetry snapshot and recommendation of the summary is in the log, and the Python
    // readers count each channel as `inspect` does.
    let counts: serde_json::Map<String, Value> = inspect["channels"]
        .as_array()
        .expect("channels")
        .iter()
        .map(|c| {
            (
                c["topic"].as_str().expect("topic").to_string(),
                c["messages"].clone(),
            )
        })
        .collect();
    assert_eq!(
        counts.get("/gridsentry/recommendation"),
        Some(&summary["recommendations"]),
        "{inspect}"
    );
    assert_eq!(
        counts.get("/gridsentry/telemetry").and_then(Value::as_u64),
        Some(survived),
        "{inspect}"
    );
    let attacks = summary["attacks"].as_u64().expect("attacks");
    assert!(
        counts
            .get("/gridsentry/events")
            .and_then(Value::as_u64)
            .is_some_and(|n| n >= attacks),
        "{inspect}"
    );
    check_with_python(&mcap, &serde_json::json!({ "counts": counts }));
    std::fs::remove_dir_all(&tmp).ok();
}

/// The demo's log decodes completely with the mcap + mcap-ros2-support readers and rosbags, and
/// meets `expect` (tools/tests/check_mcap_log.py's --expect).
fn check_with_python(mcap: &Path, expect: &Value) {
    let out = common::check_mcap_log(&[mcap], expect);
    assert!(
        out.status.success(),
        "check_mcap_log.py: {}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn a_daemon_killed_with_sigkill_leaves_a_recoverable_log() {
    let tmp = std::env::temp_dir().join(format!("gridsentry-kill-{}", std::process::id()));
    let log = common::sigkilled_demo_log(&tmp);
    let report = gridsentry::record::recover(&log).expect("recover");
    assert!(report.messages > 0, "{report:?}");
    let recovered = report.output.clone();
    let summary = gridsentry::record::summarize(&recovered).expect("summary");
    assert_eq!(summary.messages, report.messages);
    // The Python readers find every recovered message, channel by channel.
    let counts: serde_json::Map<String, Value> = summary
        .channels
        .iter()
        .map(|c| (c.topic.clone(), Value::from(c.messages)))
        .collect();
    assert_eq!(
        counts.values().filter_map(Value::as_u64).sum::<u64>(),
        report.messages
    );
    check_with_python(&recovered, &serde_json::json!({ "counts": counts }));
    std::fs::remove_dir_all(&tmp).ok();
}

/// A learned adversary records the attackable lines it was trained on; a configuration with
/// another list (here: the same lines in another order) is a clear error, not a silent remapping
/// of its scores onto other lines.
#[test]
fn learned_adversary_on_other_attack_lines_is_an_error() {
    let dir = std::env::temp_dir().join(format!("gs-attack-lines-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let cfg = dir.join("reordered.toml");
    std::fs::write(
        &cfg,
        "[sim]\nattack_lines = [\"11_12_13\", \"1_3_3\", \"1_4_4\", \"3_6_15\", \"9_10_12\"]\n",
    )
    .expect("write config");
    let adversary = root().join("models/adversary_test.onnx");
    let run = |config: Option<&Path>| {
        let mut cmd = Command::new(bin());
        cmd.args(["eval", "--agent", "do-nothing", "--episodes", "1", "--json"])
            .arg("--adversary")
            .arg(&adversary)
            .arg("--dataset")
            .arg(root().join("data/rte_case14_realistic"));
        if let Some(c) = config {
            cmd.arg("--config").arg(c);
        }
        cmd.output().expect("run gridsentry eval")
    };
    let out = run(Some(&cfg));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success(),
        "a reordered line list must be refused"
    );
    assert!(
        err.contains("trained against the attackable lines"),
        "{err}"
    );
    assert!(err.contains("sim.attack_lines"), "{err}");
    let ok = run(None);
    assert!(
        ok.status.success(),
        "the default list is the one the shipped adversary was trained on: {}",
        String::from_utf8_lossy(&ok.stderr)
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// `demo --ros2` at the default log filter (no `RUST_LOG`, no `IOX2_LOG_LEVEL`), and with
/// `RUST_LOG=debug`: stderr, and the summary line.
fn demo_ros2_stderr(rust_log: Option<&str>) -> String {
    let mut cmd = Command::new(bin());
    cmd.args([
        "demo",
        "--ros2",
        "--model",
        "greedy",
        "--steps",
        "60",
        "--no-record",
    ])
    .arg("--dataset")
    .arg(sandbox())
    .args(["--chronic", "0000"])
    .env_remove("RUST_LOG")
    .env_remove("IOX2_LOG_LEVEL")
    // A DDS domain of its own (tests/transport_ros2.rs uses 100..212 by process id).
    .env("ROS_DOMAIN_ID", (150 + std::process::id() % 60).to_string());
    if let Some(level) = rust_log {
        cmd.env("RUST_LOG", level);
    }
    let out = cmd.output().expect("run demo");
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(out.status.success(), "{stderr}");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("60 recommendations"), "{stdout}");
    stderr
}

#[test]
fn demo_over_ros2_keeps_stderr_quiet_unless_asked() {
    // Before: ≈ 140 KB of RustDDS WARN/ERROR lines for 60 steps (`No locators for
    // RtpsReaderProxy`, `leave_multicast_group: AddrNotAvailable`), and iceoryx2's warnings,
    // among them a several-KB `Lost chunk` port dump.
    let quiet = demo_ros2_stderr(None);
    eprintln!("default filter: {} bytes of stderr", quiet.len());
    assert!(quiet.len() < 2048, "{} bytes:\n{quiet}", quiet.len());
    for noise in [
        "RtpsReaderProxy",
        "leave_multicast_group",
        "Lost chunk",
        "rustdds",
    ] {
        assert!(!quiet.contains(noise), "{noise}:\n{quiet}");
    }
    // RUST_LOG still reaches the third-party detail.
    let detailed = demo_ros2_stderr(Some("debug"));
    eprintln!("RUST_LOG=debug: {} bytes of stderr", detailed.len());
    assert!(
        detailed.contains("rustdds"),
        "{}",
        &detailed[..detailed.len().min(4000)]
    );
    assert!(detailed.len() > 100 * quiet.len().max(1000));
}
