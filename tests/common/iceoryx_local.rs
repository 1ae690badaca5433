//! The in-process side of the iceoryx2 transport tests (`tests/transport_iceoryx*.rs`): unique
//! service prefixes, transports started in either receive mode on one shared runtime, receiving
//! with a deadline, and messages whose contents depend on a counter.

use std::time::{Duration, Instant};

use gridsentry::msgs::{
    Candidate, GridAction, GridTelemetry, Message, Recommendation, Time, Topic, action_kind,
    now_ns, reason,
};
use gridsentry::transport::Inbound;
use gridsentry::transport::iceoryx::{IceoryxOptions, IceoryxTransport, ReceiveMode};
use tokio::sync::mpsc;

/// A service prefix no other test (or run) uses.
pub fn unique_prefix(test: &str) -> String {
    format!(
        "gstest/{test}/{}-{}/",
        std::process::id(),
        now_ns() % 1_000_000_000_000
    )
}

pub fn opts(prefix: &str, node: &str, publish: &[Topic], subscribe: &[Topic]) -> IceoryxOptions {
    opts_in(ReceiveMode::Thread, prefix, node, publish, subscribe)
}

pub fn opts_in(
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
pub fn shared_runtime() -> &'static tokio::runtime::Runtime {
    static RT: std::sync::OnceLock<tokio::runtime::Runtime> = std::sync::OnceLock::new();
    RT.get_or_init(|| {
        tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .enable_all()
            .build()
            .expect("tokio runtime")
    })
}

pub fn start(o: IceoryxOptions, capacity: usize) -> (IceoryxTransport, mpsc::Receiver<Inbound>) {
    let (tx, rx) = mpsc::channel(capacity);
    let runtime = o.receive == ReceiveMode::Runtime;
    let _guard = runtime.then(|| shared_runtime().enter());
    let t = IceoryxTransport::start(o, tx).expect("iceoryx2 transport starts");
    assert_eq!(t.receives_on_runtime(), runtime);
    (t, rx)
}

/// Next inbound within `timeout` (the channel is a tokio one; waited on from a plain thread).
pub fn recv(rx: &mut mpsc::Receiver<Inbound>, timeout: Duration) -> Option<Inbound> {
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

pub fn recv_ok(rx: &mut mpsc::Receiver<Inbound>, timeout: Duration) -> Option<(Inbound, Message)> {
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

pub fn vec_f64(n: usize, f: impl Fn(usize) -> f64) -> Vec<f64> {
    (0..n).map(f).collect()
}

/// A telemetry message with contents that depend on `i` (stamp left at zero).
pub fn telemetry(i: u64, tag: &str) -> GridTelemetry {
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

pub fn action(i: u64) -> GridAction {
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
pub fn recommendation(i: u64) -> Recommendation {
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
