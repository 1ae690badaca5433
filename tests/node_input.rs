//! What the daemon does with hostile, broken or overwhelming input: the sequence
//! contract of `node::core` (a restarted simulator is followed, one absurd sequence number
//! does not shut the stream out), stamps far in the future, physically impossible snapshots,
//! one WARN line per reason and second however many are rejected, and a flood of telemetry
//! that does not delay a fresh snapshot.

use std::io::Write;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use gridsentry::config::Config;
use gridsentry::env::Env;
use gridsentry::msgs::{GridTelemetry, Message, Recommendation, Time, Topic, now_ns};
use gridsentry::node::core::{DaemonCore, SimCore};
use gridsentry::node::run::{Bus, RecordFn, run_daemon};
use gridsentry::node::setup;
use gridsentry::node::telemetry::{Expect, grid_info, telemetry_from_env};
use gridsentry::policy::agent::AgentOptions;
use gridsentry::transport::{Inbound, Source};

fn sandbox() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("data/l2rpn_case14_sandbox")
}

fn daemon_with(model: &str, opts: AgentOptions) -> (DaemonCore, Env, String) {
    let (mut env, grid) = setup::load_env(&sandbox()).expect("dataset");
    let cfg = Config::default();
    let agent = setup::agent(&cfg, &env, &grid, model, opts).expect("agent");
    let info = grid_info(&env, &grid, &agent.table.table.hash(), &[]);
    let mut core = DaemonCore::new(agent, info, Expect::of(&env, &grid), 5000);
    core.configure(&cfg.daemon);
    env.reset(0, 0, Some(50), 0).expect("reset");
    (core, env, grid)
}

fn daemon() -> (DaemonCore, Env, String) {
    daemon_with("greedy", AgentOptions::default())
}

/// A snapshot of `env` numbered `seq`, stamped `offset_ms` after now.
fn snapshot(env: &Env, grid: &str, seq: u64, offset_ms: i64) -> GridTelemetry {
    let mut t = telemetry_from_env(env, grid, seq);
    t.stamp = Time::from_nanos(now_ns().saturating_add_signed(offset_ms * 1_000_000));
    t
}

fn reasons(core: &DaemonCore) -> Vec<String> {
    core.status("test", "running").reject_reasons
}

#[test]
fn a_restarted_simulator_gets_recommendations_again() {
    let (mut core, env0, grid0) = daemon();
    let (env, grid) = setup::load_env(&sandbox()).expect("dataset");
    let info = core.info.clone();
    let mut sim = SimCore::new(env, &grid, info.clone(), None);
    let mut answered = 0;
    let mut run = |sim: &mut SimCore, core: &mut DaemonCore, steps: usize| {
        let mut pending = sim.start(0, 0, Some(20), 0).expect("start");
        let mut first_seq = None;
        for _ in 0..steps {
            let t = pending
                .iter()
                .find_map(|m| match m {
                    Message::Telemetry(t) => Some(t.clone()),
                    _ => None,
                })
                .expect("telemetry");
            first_seq.get_or_insert(t.seq);
            let rec = core.on_telemetry(&t, now_ns());
            if let Err(r) = &rec {
                panic!("seq {}: {r}", t.seq);
            }
            answered += 1;
            pending = sim.step(rec.ok().as_ref()).expect("step").messages;
        }
        first_seq
    };
    assert_eq!(run(&mut sim, &mut core, 8), Some(1));
    // The simulator process restarts: a new SimCore numbers from 1 again.
    let (env, grid) = setup::load_env(&sandbox()).expect("dataset");
    let mut restarted = SimCore::new(env, &grid, info, None);
    assert_eq!(run(&mut restarted, &mut core, 8), Some(1));
    assert_eq!(answered, 16);
    assert_eq!(core.status("t", "running").rejected, 0);
    // A real out-of-order snapshot (a lower number, sent before the last one) is still refused.
    let old = snapshot(&env0, &grid0, 3, -500);
    let err = core.on_telemetry(&old, now_ns()).expect_err("older");
    assert_eq!(err.code, "out_of_order", "{err}");
}

#[test]
fn one_absurd_sequence_number_does_not_block_the_stream() {
    let (mut core, env, grid) = daemon();
    for seq in 1..=3 {
        core.on_telemetry(&snapshot(&env, &grid, seq, 0), now_ns())
            .expect("in order");
    }
    let hostile = snapshot(&env, &grid, u64::MAX, 0);
    let err = core.on_telemetry(&hostile, now_ns()).expect_err("jump");
    assert_eq!(err.code, "seq_jump", "{err}");
    for seq in 4..=10 {
        let rec = core
            .on_telemetry(&snapshot(&env, &grid, seq, 0), now_ns())
            .unwrap_or_else(|r| panic!("seq {seq} after the hostile one: {r}"));
        assert_eq!(rec.telemetry_seq, seq);
    }
    let status = core.status("test", "running");
    assert_eq!(status.published, 10);
    assert_eq!(status.rejected, 1);
    assert_eq!(status.dropped, 0);
    assert!(status.reject_reasons.contains(&"seq_jump: 1".into()));

    // A source whose numbering really jumped is followed again after seq_resync consistent
    // snapshots (3 by default): the first two are refused, the third accepted.
    let far = 10 + 5_000_000;
    for k in 0..3 {
        let r = core.on_telemetry(&snapshot(&env, &grid, far + k, 0), now_ns());
        assert_eq!(r.is_ok(), k == 2, "{k}: {:?}", r.err());
        std::thread::sleep(Duration::from_millis(2));
    }
    assert!(
        core.on_telemetry(&snapshot(&env, &grid, far + 3, 0), now_ns())
            .is_ok()
    );
    // Interleaved with the real stream, hostile jumps never add up to a resync.
    for seq in far + 4..far + 10 {
        let j = snapshot(&env, &grid, u64::MAX - seq, 0);
        assert_eq!(
            core.on_telemetry(&j, now_ns()).expect_err("j").code,
            "seq_jump"
        );
        assert!(
            core.on_telemetry(&snapshot(&env, &grid, seq, 0), now_ns())
                .is_ok()
        );
    }
}

#[test]
fn stamps_far_in_the_future_are_rejected() {
    let (mut core, env, grid) = daemon();
    let mut t = snapshot(&env, &grid, 1, 0);
    t.stamp = Time {
        sec: i32::MAX,
        nanosec: 0,
    };
    let err = core.on_telemetry(&t, now_ns()).expect_err("2038");
    assert_eq!(err.code, "future_stamp", "{err}");
    let err = core
        .on_telemetry(&snapshot(&env, &grid, 2, 60_000), now_ns())
        .expect_err("a minute ahead");
    assert_eq!(err.code, "future_stamp", "{err}");
    // Within the skew (5 s by default) is a clock difference, not an attack.
    core.on_telemetry(&snapshot(&env, &grid, 3, 1000), now_ns())
        .expect("1 s ahead");
    // The far-future ones moved nothing: the next snapshot is in order.
    core.on_telemetry(&snapshot(&env, &grid, 4, 1000), now_ns())
        .expect("next");
    assert!(reasons(&core).contains(&"future_stamp: 2".into()));
}

#[test]
fn impossible_snapshots_are_rejected_with_their_reason() {
    let (mut core, env, grid) = daemon();
    let good = snapshot(&env, &grid, 1, 0);
    let loaded = (0..good.p_or.len())
        .max_by(|&a, &b| good.p_or[a].abs().total_cmp(&good.p_or[b].abs()))
        .expect("a line");
    assert!(good.p_or[loaded].abs() > 10.0);
    let gen_on = (0..good.gen_p.len())
        .find(|&g| good.gen_v[g] > 0.0)
        .expect("a generator");
    let mut cases: Vec<(&str, GridTelemetry)> = Vec::new();
    let mut t = good.clone();
    t.a_or[loaded] = -t.a_or[loaded];
    cases.push(("negative_current", t));
    let mut t = good.clone();
    t.a_or[loaded] = 0.0;
    cases.push(("flow_mismatch", t));
    let mut t = good.clone();
    t.a_or[loaded] *= 0.5;
    cases.push(("flow_mismatch", t));
    let mut t = good.clone();
    t.gen_v[gen_on] = 0.0;
    cases.push(("voltage_out_of_range", t));
    let mut t = good.clone();
    t.v_or[loaded] *= 3.0;
    t.a_or[loaded] /= 3.0;
    cases.push(("voltage_out_of_range", t));
    let mut t = good.clone();
    for p in &mut t.gen_p {
        *p *= 1.5;
    }
    cases.push(("power_imbalance", t));
    let mut t = good.clone();
    t.line_status[loaded] = false;
    cases.push(("disconnected_flow", t));
    for (k, (code, t)) in cases.iter_mut().enumerate() {
        t.seq = 10 + k as u64;
        let err = core.on_telemetry(t, now_ns()).expect_err(code);
        assert_eq!(err.code, *code, "{err}");
        assert!(!err.detail.is_empty());
    }
    let r = reasons(&core);
    for code in [
        "negative_current",
        "voltage_out_of_range",
        "power_imbalance",
    ] {
        assert!(r.iter().any(|x| x.starts_with(code)), "{code}: {r:?}");
    }
    assert!(r.contains(&"flow_mismatch: 2".into()), "{r:?}");
    // The real snapshot is accepted, and the checks are configurable: off, zero current on a
    // loaded line goes through again.
    let mut t = good.clone();
    t.seq = 100;
    core.on_telemetry(&t, now_ns()).expect("the real snapshot");
    core.expect.plausibility.enabled = false;
    let mut t = good.clone();
    t.seq = 101;
    t.a_or[loaded] = 0.0;
    core.on_telemetry(&t, now_ns()).expect("checks off");
}

/// A writer that keeps what the log subscriber writes.
#[derive(Clone, Default)]
struct Captured(Arc<Mutex<Vec<u8>>>);
impl Write for Captured {
    fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
        self.0.lock().expect("lock").extend_from_slice(b);
        Ok(b.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

#[test]
fn a_rejection_flood_logs_one_line_per_reason_and_second() {
    let (mut core, env, grid) = daemon();
    let out = Captured::default();
    let writer = out.clone();
    let subscriber = tracing_subscriber::fmt()
        .with_writer(move || writer.clone())
        .with_ansi(false)
        .finish();
    let n = 5000;
    tracing::subscriber::with_default(subscriber, || {
        let mut bad = snapshot(&env, &grid, 1, 0);
        bad.a_or[0] = f64::NAN;
        let started = Instant::now();
        for k in 0..n {
            bad.seq = 1 + k;
            assert!(core.on_telemetry(&bad, now_ns()).is_err());
        }
        let mut other = snapshot(&env, &grid, 1, 0);
        other.grid_id = "elsewhere".into();
        assert!(core.on_telemetry(&other, now_ns()).is_err());
        assert!(
            started.elapsed() < Duration::from_millis(900),
            "too slow to test"
        );
        std::thread::sleep(Duration::from_millis(1100));
        core.flush_reject_log();
    });
    let text = String::from_utf8(out.0.lock().expect("lock").clone()).expect("utf8");
    let lines: Vec<&str> = text.lines().filter(|l| l.contains("rejected")).collect();
    assert_eq!(lines.len(), 3, "{lines:#?}");
    assert!(lines[0].contains("non_finite"), "{}", lines[0]);
    assert!(lines[1].contains("unknown_grid"), "{}", lines[1]);
    assert!(
        lines[2].contains(&format!("rejected {} inputs (non_finite)", n - 1)),
        "{}",
        lines[2]
    );
    assert!(reasons(&core).contains(&format!("non_finite: {n}")));
}

#[test]
fn a_flood_of_telemetry_does_not_delay_a_fresh_snapshot() {
    // Every decision searches the whole action table (greedy above rho 0): slow decisions.
    let opts = AgentOptions {
        greedy_rho: 1e-6,
        ..AgentOptions::default()
    };
    let (mut core, env, grid) = daemon_with("greedy", opts);
    let started = Instant::now();
    for seq in 1..=3 {
        core.on_telemetry(&snapshot(&env, &grid, seq, 0), now_ns())
            .expect("warm-up");
    }
    let decision = started.elapsed() / 3;
    let flood = 150u64;
    let fresh_seq = 1000 + flood + 1;
    let answered: Arc<Mutex<Option<Instant>>> = Arc::default();
    let seen = Arc::clone(&answered);
    let record: RecordFn = Arc::new(move |topic, bytes: &[u8], _, _| {
        if topic == Topic::Recommendation
            && let Ok(Message::Recommendation(Recommendation { telemetry_seq, .. })) =
                Message::from_cdr(topic, bytes)
            && telemetry_seq == fresh_seq
        {
            *seen.lock().expect("lock") = Some(Instant::now());
        }
    });
    let bus = Bus {
        transports: vec![],
        record: Some(record),
    };
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .expect("runtime");
    let inbound = |t: GridTelemetry| {
        let m = Message::Telemetry(t);
        let bytes = m.to_cdr().expect("cdr");
        Inbound {
            topic: Topic::Telemetry,
            source: Source::UNKNOWN,
            received_ns: now_ns(),
            result: Ok((m, bytes)),
        }
    };
    let (tx, mut rx) = tokio::sync::mpsc::channel(1024);
    for seq in 1001..=1000 + flood {
        tx.try_send(inbound(snapshot(&env, &grid, seq, 0)))
            .expect("room");
    }
    let sent = Instant::now();
    tx.try_send(inbound(snapshot(&env, &grid, fresh_seq, 0)))
        .expect("room");
    drop(tx);
    let (_stop_tx, stop_rx) = tokio::sync::watch::channel(false);
    rt.block_on(run_daemon(
        &mut core,
        &bus,
        &mut rx,
        stop_rx,
        Duration::from_secs(60),
        "test",
    ));
    let at = answered
        .lock()
        .expect("lock")
        .expect("the fresh snapshot got its recommendation");
    let delay = at - sent;
    let status = core.status("test", "stopped");
    let superseded = status
        .reject_reasons
        .iter()
        .find_map(|r| r.strip_prefix("superseded: "))
        .and_then(|n| n.parse::<u64>().ok())
        .unwrap_or(0);
    println!(
        "one decision {decision:?}; the fresh snapshot answered after {delay:?}; {superseded} superseded"
    );
    // The default queue holds 4 snapshots: the fresh one waits for at most those decisions
    // (and the one under way), not for the 150 of the flood.
    let queue = core.input_queue as u32;
    assert!(
        delay < decision * 12 + Duration::from_millis(50),
        "delay {delay:?} with decisions of {decision:?}"
    );
    assert_eq!(superseded, flood + 1 - u64::from(queue));
    assert_eq!(status.published, 3 + u64::from(queue));
    assert_eq!(status.received, 3 + flood + 1);
}
