//! Telemetry from several publishers at once (issue 30, defect 2). The daemon keeps the
//! sequence state of each source apart (`node::sequence`: the iceoryx2 publisher port id, the
//! DDS writer GUID), so two live publishers that interleave, one numbering from 1 and one from
//! far beyond `daemon.seq_window`, each get a recommendation for every snapshot, over real
//! iceoryx2 and over ROS 2 on loopback; a publisher that restarts (a new port) numbering from 1
//! again is followed at once. With one sequence state for all publishers (before), every
//! snapshot of the second publisher was refused as `seq_jump`.
//!
//! Network safety: ROS 2 participants are loopback-only (the default) on a domain derived from
//! the process id; iceoryx2 services carry a prefix of their own.

use std::collections::BTreeSet;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};

use gridsentry::config::Config;
use gridsentry::env::Env;
use gridsentry::msgs::{Message, Topic, now_ns};
use gridsentry::node::core::DaemonCore;
use gridsentry::node::run::{Bus, run_daemon};
use gridsentry::node::setup;
use gridsentry::node::telemetry::{Expect, grid_info, telemetry_from_env};
use gridsentry::policy::agent::AgentOptions;
use gridsentry::transport::iceoryx::{IceoryxOptions, IceoryxTransport};
use gridsentry::transport::ros2::{Ros2Options, Ros2Transport};
use gridsentry::transport::{Inbound, Transport};
use tokio::sync::mpsc;

/// Snapshots per publisher and round.
const SNAPSHOTS: u64 = 12;
/// Where the second publisher numbers from: far beyond `daemon.seq_window` (10^6 by default)
/// from the first.
const FAR: u64 = 50_000_001;

fn sandbox() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("data/l2rpn_case14_sandbox")
}

fn daemon() -> (DaemonCore, Env, String) {
    let (mut env, grid) = setup::load_env(&sandbox()).expect("dataset");
    let cfg = Config::default();
    let agent = setup::agent(&cfg, &env, &grid, "greedy", AgentOptions::default()).expect("agent");
    let info = grid_info(&env, &grid, &agent.table.table.hash(), &[]);
    let mut core = DaemonCore::new(agent, info, Expect::of(&env, &grid), 5000);
    core.configure(&cfg.daemon);
    env.reset(0, 0, Some(50), 0).expect("reset");
    (core, env, grid)
}

/// A publisher of telemetry that also hears the recommendations.
struct Peer {
    transport: Arc<dyn Transport>,
    rx: mpsc::Receiver<Inbound>,
    /// Telemetry sequence numbers recommended for (by anyone's telemetry).
    answered: BTreeSet<u64>,
}

impl Peer {
    fn drain(&mut self) {
        while let Ok(inbound) = self.rx.try_recv() {
            if let Ok((Message::Recommendation(r), _)) = inbound.result {
                self.answered.insert(r.telemetry_seq);
            }
        }
    }
}

/// Publish `SNAPSHOTS` snapshots from each peer, interleaved, peer `k` numbering from
/// `first[k]`; then wait until each peer heard a recommendation for each of its own.
async fn interleave(env: &Env, grid: &str, peers: &mut [&mut Peer], first: &[u64]) {
    for k in 0..SNAPSHOTS {
        for (p, peer) in peers.iter_mut().enumerate() {
            let t = telemetry_from_env(env, grid, first[p] + k);
            peer.transport
                .publish(&Message::Telemetry(t))
                .expect("publish telemetry");
            tokio::time::sleep(Duration::from_millis(15)).await;
        }
    }
    let deadline = Instant::now() + Duration::from_secs(15);
    loop {
        let mut missing = Vec::new();
        for (p, peer) in peers.iter_mut().enumerate() {
            peer.drain();
            let own: Vec<u64> = (first[p]..first[p] + SNAPSHOTS)
                .filter(|s| !peer.answered.contains(s))
                .collect();
            if !own.is_empty() {
                missing.push((p, own));
            }
        }
        if missing.is_empty() {
            return;
        }
        assert!(
            Instant::now() < deadline,
            "no recommendation for (publisher, telemetry seqs): {missing:?}"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

/// The daemon running on its own task until `stop` is sent; returns it for its status.
struct Running {
    stop: tokio::sync::watch::Sender<bool>,
    task: tokio::task::JoinHandle<DaemonCore>,
}

fn serve(
    mut core: DaemonCore,
    transports: Vec<Arc<dyn Transport>>,
    mut rx: mpsc::Receiver<Inbound>,
) -> Running {
    let (stop, stop_rx) = tokio::sync::watch::channel(false);
    let task = tokio::spawn(async move {
        let bus = Bus {
            transports,
            record: None,
        };
        run_daemon(
            &mut core,
            &bus,
            &mut rx,
            stop_rx,
            Duration::from_millis(200),
            "node-sources",
        )
        .await;
        core
    });
    Running { stop, task }
}

impl Running {
    async fn finish(self) -> DaemonCore {
        let _ = self.stop.send(true);
        self.task.await.expect("daemon task")
    }
}

/// No snapshot of either publisher was judged by the other's numbering.
fn assert_no_sequence_rejections(core: &DaemonCore) {
    let status = core.status("t", "stopped");
    for r in &status.reject_reasons {
        for code in ["seq_jump", "out_of_order", "duplicate"] {
            assert!(!r.starts_with(code), "{r} ({:?})", status.reject_reasons);
        }
    }
}

fn runtime() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .expect("runtime")
}

#[test]
fn interleaved_iceoryx2_publishers_each_get_their_recommendations() {
    let (core, env, grid) = daemon();
    let prefix = format!(
        "gstest/node_sources/{}-{}/",
        std::process::id(),
        now_ns() % 1_000_000_000_000
    );
    let opts = |node: &str, publish: &[Topic], subscribe: &[Topic]| IceoryxOptions {
        service_prefix: prefix.clone(),
        ..IceoryxOptions::new(node, publish, subscribe)
    };
    runtime().block_on(async {
        let (tx, rx) = mpsc::channel(1024);
        let daemon_transport: Arc<dyn Transport> = Arc::new(
            IceoryxTransport::start(
                opts(
                    "daemon",
                    &[Topic::Recommendation, Topic::Status, Topic::GridInfo],
                    &[Topic::Telemetry],
                ),
                tx,
            )
            .expect("daemon transport"),
        );
        let running = serve(core, vec![daemon_transport], rx);
        let peer = |name: &str| {
            let (tx, rx) = mpsc::channel(1024);
            let t = IceoryxTransport::start(
                opts(name, &[Topic::Telemetry], &[Topic::Recommendation]),
                tx,
            )
            .expect("publisher transport");
            Peer {
                transport: Arc::new(t),
                rx,
                answered: BTreeSet::new(),
            }
        };
        let mut sim = peer("simulator");
        let mut bridge = peer("bridge");
        interleave(&env, &grid, &mut [&mut sim, &mut bridge], &[1, FAR]).await;
        interleave(
            &env,
            &grid,
            &mut [&mut sim, &mut bridge],
            &[1 + SNAPSHOTS, FAR + SNAPSHOTS],
        )
        .await;
        // The simulator restarts (a new process: a new publisher port) and numbers from 1
        // again, still interleaved with the bridge.
        drop(sim);
        let mut restarted = peer("simulator-restarted");
        interleave(
            &env,
            &grid,
            &mut [&mut restarted, &mut bridge],
            &[1, FAR + 2 * SNAPSHOTS],
        )
        .await;
        let core = running.finish().await;
        assert_no_sequence_rejections(&core);
        let status = core.status("t", "stopped");
        assert_eq!(status.rejected, 0, "{:?}", status.reject_reasons);
        assert_eq!(status.published, 6 * SNAPSHOTS);
        assert_eq!(core.sequences.sources(), 3);
    });
}

/// A domain of its own (100..=212, as tests/transport_ros2.rs, offset from its slots).
fn test_domain() -> u16 {
    100 + ((std::process::id() + 57) % 113) as u16
}

#[test]
fn interleaved_ros2_publishers_each_get_their_recommendations() {
    let (core, env, grid) = daemon();
    let domain = test_domain();
    let start = |node: &str, publish: &[Topic], subscribe: &[Topic], tx| {
        let opts = Ros2Options {
            domain_id: Some(domain),
            publish: publish.to_vec(),
            subscribe: subscribe.to_vec(),
            ..Ros2Options::new(node)
        };
        Ros2Transport::start(opts, tx).expect("ros2 transport starts")
    };
    runtime().block_on(async {
        let (tx, rx) = mpsc::channel(1024);
        let daemon_transport = Arc::new(start(
            "gs_sources_daemon",
            &[Topic::Recommendation, Topic::Status, Topic::GridInfo],
            &[Topic::Telemetry],
            tx,
        ));
        let peer = |name: &str| {
            let (tx, rx) = mpsc::channel(1024);
            let t = Arc::new(start(
                name,
                &[Topic::Telemetry],
                &[Topic::Recommendation],
                tx,
            ));
            (t, rx)
        };
        let (sim_t, sim_rx) = peer("gs_sources_sim");
        let (bridge_t, bridge_rx) = peer("gs_sources_bridge");
        let wait = Duration::from_secs(20);
        assert!(
            daemon_transport
                .wait_for_publishers(Topic::Telemetry, 2, wait)
                .await,
            "the daemon matched both telemetry writers"
        );
        for t in [&sim_t, &bridge_t] {
            assert!(t.wait_for_subscribers(Topic::Telemetry, 1, wait).await);
            assert!(t.wait_for_publishers(Topic::Recommendation, 1, wait).await);
        }
        // Matching is reported by each side on its own; let both sides settle.
        tokio::time::sleep(Duration::from_millis(500)).await;
        let running = serve(core, vec![daemon_transport as Arc<dyn Transport>], rx);
        let mut sim = Peer {
            transport: sim_t,
            rx: sim_rx,
            answered: BTreeSet::new(),
        };
        let mut bridge = Peer {
            transport: bridge_t,
            rx: bridge_rx,
            answered: BTreeSet::new(),
        };
        interleave(&env, &grid, &mut [&mut sim, &mut bridge], &[1, FAR]).await;
        let core = running.finish().await;
        assert_no_sequence_rejections(&core);
        assert!(core.sequences.sources() >= 2);
    });
}
