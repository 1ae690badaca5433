//! Node assembly: a daemon or a simulator built from the configuration (its core, topics,
//! transports, recorder, tokio runtime and shutdown signals) and run until done or
//! SIGINT/SIGTERM. The `run`, `sim`, `demo` and `replay` commands and the tests call it; the
//! command layer only turns flags into a [`Config`] and prints the outcome.

use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::Context;
use tokio::sync::{mpsc, watch};

use super::core::{DaemonCore, SimCore};
use super::run::{Bus, EpisodeSpec, RecordFn, SimPacing, SimReport, run_daemon, run_sim};
use super::setup;
use super::telemetry::grid_info;
use crate::config::Config;
use crate::msgs::{NodeStatus, Topic};
use crate::record::{RecorderConfig, RecorderHandle};
use crate::transport::iceoryx::{IceoryxOptions, IceoryxTransport};
use crate::transport::ros2::{Ros2Options, Ros2Transport};
use crate::transport::{Inbound, Transport};

/// The recorder of one node (`None` when recording is off), after finishing any unfinished log
/// left in the record directory.
pub fn recorder(cfg: &Config, name: &str) -> anyhow::Result<Option<RecorderHandle>> {
    if !cfg.record.enabled {
        return Ok(None);
    }
    let mut rc = RecorderConfig::new(&cfg.record.dir);
    rc.prefix = name.to_string();
    rc.flush_interval = Some(Duration::from_millis(cfg.record.flush_ms));
    rc.rotate_bytes = (cfg.record.rotate_mib > 0).then_some(cfg.record.rotate_mib << 20);
    rc.rotate_interval =
        (cfg.record.rotate_s > 0).then(|| Duration::from_secs(cfg.record.rotate_s));
    rc.metadata.insert("config".into(), cfg.to_toml());
    let recovered = if cfg.record.dir.is_dir() {
        crate::record::recover_dir(&cfg.record.dir)
    } else {
        Ok(Default::default())
    };
    match recovered {
        Ok(r) if !r.recovered.is_empty() => {
            for rep in &r.recovered {
                tracing::warn!("recovered an unfinished log: {rep:?}");
            }
        }
        Ok(_) => {}
        Err(e) => tracing::warn!(
            "checking {} for unfinished logs: {e}",
            cfg.record.dir.display()
        ),
    }
    let handle = RecorderHandle::spawn(rc, 65536)
        .with_context(|| format!("starting the recorder in {}", cfg.record.dir.display()))?;
    Ok(Some(handle))
}

fn record_fn(h: &Option<Arc<RecorderHandle>>) -> Option<RecordFn> {
    h.as_ref().map(|h| {
        let h = Arc::clone(h);
        let f: RecordFn = Arc::new(move |topic: Topic, bytes: &[u8], log, publish| {
            h.record(topic, bytes.to_vec(), log, publish);
        });
        f
    })
}

/// One node's bus: the configured transports (subscribing on each) and the recorder, teed to
/// `tap`.
fn node_bus(
    cfg: &Config,
    node_name: &str,
    publish: &[Topic],
    subscribe: &[Topic],
    tx: &mpsc::Sender<Inbound>,
    rec: &Option<Arc<RecorderHandle>>,
    tap: Option<RecordFn>,
) -> anyhow::Result<Bus> {
    Ok(Bus {
        transports: transports(
            cfg,
            node_name,
            publish,
            subscribe,
            tx,
            cfg.transport.iceoryx2,
            cfg.transport.ros2,
            true,
        )?,
        record: crate::console::tee(record_fn(rec), tap),
    })
}

/// Start the configured transports for one node. With `ros2_subscribe` false, ROS 2 only
/// publishes (a mirror of the node's output beside iceoryx2, so that ROS 2 tools see the traffic
/// without the node receiving it twice).
#[allow(clippy::too_many_arguments)]
pub fn transports(
    cfg: &Config,
    node_name: &str,
    publish: &[Topic],
    subscribe: &[Topic],
    tx: &mpsc::Sender<Inbound>,
    use_iceoryx: bool,
    use_ros2: bool,
    ros2_subscribe: bool,
) -> anyhow::Result<Vec<Arc<dyn Transport>>> {
    let mut out: Vec<Arc<dyn Transport>> = Vec::new();
    if use_iceoryx {
        let mut o = IceoryxOptions::new(node_name, publish, subscribe);
        o.service_prefix = cfg.transport.iceoryx2_options.service_prefix.clone();
        o.receive = cfg.transport.iceoryx2_options.receive;
        let iox = &cfg.transport.iceoryx2_options;
        o.root_path = (!iox.root_path.is_empty()).then(|| std::path::PathBuf::from(&iox.root_path));
        o.file_prefix = (!iox.file_prefix.is_empty()).then(|| iox.file_prefix.clone());
        out.push(Arc::new(IceoryxTransport::start(o, tx.clone())?));
    }
    if use_ros2 {
        let mut o = Ros2Options::new(node_name);
        o.domain_id = match cfg.transport.ros2_options.domain_id {
            -1 => None,
            d => Some(d as u16),
        };
        o.loopback_only = cfg.transport.ros2_options.loopback_only;
        o.publish = publish.to_vec();
        o.subscribe = if ros2_subscribe {
            subscribe.to_vec()
        } else {
            Vec::new()
        };
        out.push(Arc::new(Ros2Transport::start(o, tx.clone())?));
    }
    if out.is_empty() {
        anyhow::bail!("no transport enabled (transport.iceoryx2 and transport.ros2 are both off)");
    }
    Ok(out)
}

const DAEMON_PUB: [Topic; 3] = [Topic::Recommendation, Topic::Status, Topic::GridInfo];
const DAEMON_SUB: [Topic; 3] = [Topic::Telemetry, Topic::GridInfo, Topic::Events];
const SIM_PUB: [Topic; 3] = [Topic::GridInfo, Topic::Telemetry, Topic::Events];
const SIM_SUB: [Topic; 2] = [Topic::Recommendation, Topic::Status];

/// The simulator's core (grid, adversary) and the one episode `sim.*` names.
pub fn sim_core(cfg: &Config) -> anyhow::Result<(SimCore, Vec<EpisodeSpec>)> {
    let (mut env, grid) = setup::load_env(&cfg.grid.dataset)?;
    let table = setup::action_table(&env)?;
    let runtime = setup::onnx_runtime(cfg);
    let spec = setup::AdversarySpec {
        kind: &cfg.sim.adversary,
        schedule: &cfg.sim.schedule,
        attack_duration: Some(cfg.sim.attack_duration),
        lines: Some(&cfg.sim.attack_lines),
        seed: cfg.sim.seed,
        dataset: &cfg.grid.dataset,
    };
    let learned = setup::adversary(&mut env, &grid, &spec, runtime.as_deref())?;
    let attackable = match &env.opponent {
        Some(o) => o.lines.clone(),
        None => setup::attack_lines(&env, &cfg.grid.dataset, Some(&cfg.sim.attack_lines))?,
    };
    let info = grid_info(&env, &grid, &table.hash(), &attackable);
    let episodes = if cfg.sim.chronic.is_empty() {
        let eps = scenario_episodes(&env, "test", cfg.sim.steps)?;
        vec![EpisodeSpec {
            chronic: eps[0].chronic,
            start: eps[0].start.saturating_add(cfg.sim.start),
            max_steps: Some(cfg.sim.steps),
            seed: cfg.sim.seed,
        }]
    } else {
        vec![EpisodeSpec {
            chronic: setup::chronic_index(&env, &cfg.sim.chronic)?,
            start: cfg.sim.start,
            max_steps: Some(cfg.sim.steps),
            seed: cfg.sim.seed,
        }]
    };
    Ok((SimCore::new(env, &grid, info, learned), episodes))
}

/// `n` consecutive episodes of `split` (cycled with other seeds past the split's end).
/// The split's episodes that `sim` and `demo` play: cut at the split's own length
/// ([`setup::EPISODE_LENGTH`]), so that `--steps` stops the same scenario early; a dataset whose
/// chronics are shorter than that is cut at `steps`.
fn scenario_episodes(
    env: &crate::env::Env,
    split: &str,
    steps: usize,
) -> anyhow::Result<Vec<crate::env::split::Episode>> {
    setup::split_episodes(env, split, setup::EPISODE_LENGTH)
        .or_else(|_| setup::split_episodes(env, split, steps))
}

pub fn multi_episodes(
    sim: &SimCore,
    cfg: &Config,
    split: &str,
    n: usize,
) -> anyhow::Result<Vec<EpisodeSpec>> {
    let eps = scenario_episodes(&sim.env, split, cfg.sim.steps)?;
    // More episodes than the split holds: cycle through them again with other seeds.
    Ok((0..n)
        .map(|k| {
            let e = &eps[k % eps.len()];
            let round = (k / eps.len()) as u64;
            EpisodeSpec {
                chronic: e.chronic,
                start: e.start,
                max_steps: Some(cfg.sim.steps),
                seed: cfg
                    .sim
                    .seed
                    .wrapping_add(e.id as u64)
                    .wrapping_add(round * 1_000_003),
            }
        })
        .collect())
}

/// The node's tokio runtime (`transport.runtime_threads` workers).
pub fn runtime(cfg: &Config) -> anyhow::Result<tokio::runtime::Runtime> {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(cfg.transport.runtime_threads)
        .enable_all()
        .build()
        .context("starting the tokio runtime")
}

/// A watch channel that turns true on SIGINT or SIGTERM.
pub fn shutdown_on_signals() -> (watch::Sender<bool>, watch::Receiver<bool>) {
    let (tx, rx) = watch::channel(false);
    let signal_tx = tx.clone();
    tokio::spawn(async move {
        let mut term =
            match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
                Ok(s) => s,
                Err(e) => {
                    tracing::warn!("cannot watch SIGTERM: {e}");
                    return;
                }
            };
        tokio::select! {
            _ = tokio::signal::ctrl_c() => {}
            _ = term.recv() => {}
        }
        tracing::info!("signal received: shutting down");
        let _ = signal_tx.send(true);
    });
    (tx, rx)
}

/// Close the recorder (if any) and list the files it wrote.
pub fn close_recorder(h: Option<Arc<RecorderHandle>>) -> Vec<PathBuf> {
    let Some(h) = h else { return vec![] };
    match Arc::try_unwrap(h) {
        Ok(h) => match h.close() {
            Ok(stats) => stats.files,
            Err(e) => {
                eprintln!("error: closing the log: {e}");
                vec![]
            }
        },
        Err(h) => h.files(),
    }
}

/// Run the daemon of `cfg` until SIGINT/SIGTERM or, with `stop_after`, that long; `tap` (the
/// operator console's feed) sees every message the recorder sees. `on_start`
/// sees the daemon once its transports are up (the command prints its banner there). Returns
/// the daemon's last status and the log files it wrote.
pub fn serve_daemon(
    cfg: &Config,
    stop_after: Option<Duration>,
    tap: Option<RecordFn>,
    on_start: impl FnOnce(&DaemonCore, &Bus),
) -> anyhow::Result<(NodeStatus, Vec<PathBuf>)> {
    let mut core = setup::daemon_core(cfg)?;
    let rec = recorder(cfg, "gridsentry-run")?.map(Arc::new);
    let rt = runtime(cfg)?;
    let status = rt.block_on(async {
        let (tx, mut rx) = mpsc::channel(1024);
        let bus = node_bus(
            cfg,
            &cfg.daemon.node_name,
            &DAEMON_PUB,
            &DAEMON_SUB,
            &tx,
            &rec,
            tap,
        )?;
        let (stop_tx, stop_rx) = shutdown_on_signals();
        if let Some(d) = stop_after {
            let t = stop_tx.clone();
            tokio::spawn(async move {
                tokio::time::sleep(d).await;
                let _ = t.send(true);
            });
        }
        on_start(&core, &bus);
        // A task, not this thread's block_on: the receive tasks then wake it on their worker.
        let period = Duration::from_millis(cfg.daemon.status_period_ms);
        let node = cfg.daemon.node_name.clone();
        let daemon = tokio::spawn(async move {
            run_daemon(&mut core, &bus, &mut rx, stop_rx, period, &node).await;
            core
        });
        let core = daemon.await.context("the daemon task failed")?;
        anyhow::Ok(core.status(&cfg.daemon.node_name, "stopped"))
    })?;
    Ok((status, close_recorder(rec)))
}

/// Run the simulator of `cfg` over `episodes` (open loop, or closed loop with
/// `sim.closed_loop`); `tap` sees every message the recorder sees. Returns its report and the
/// log files it wrote.
pub fn serve_sim(
    cfg: &Config,
    mut core: SimCore,
    episodes: Vec<EpisodeSpec>,
    tap: Option<RecordFn>,
) -> anyhow::Result<(SimReport, Vec<PathBuf>)> {
    let rec = recorder(cfg, "gridsentry-sim")?.map(Arc::new);
    let rt = runtime(cfg)?;
    let report = rt.block_on(async {
        let (tx, mut rx) = mpsc::channel(1024);
        let bus = node_bus(cfg, &cfg.sim.node_name, &SIM_PUB, &SIM_SUB, &tx, &rec, tap)?;
        let (_stop_tx, stop_rx) = shutdown_on_signals();
        let pacing = SimPacing {
            closed_loop: cfg.sim.closed_loop,
            timeout: Duration::from_millis(cfg.sim.timeout_ms),
            rate_hz: cfg.sim.rate_hz,
            wait_for_daemon: Duration::from_secs(if cfg.sim.closed_loop { 15 } else { 0 }),
        };
        // A task, not this thread's block_on: the receive tasks then wake it on their worker.
        let sim = tokio::spawn(async move {
            run_sim(&mut core, &bus, &mut rx, &pacing, &episodes, stop_rx).await
        });
        let r = sim.await.context("the simulator task failed")??;
        anyhow::Ok(r)
    })?;
    Ok((report, close_recorder(rec)))
}

/// A finished closed-loop demo.
pub struct DemoRun {
    pub report: SimReport,
    /// The daemon after it stopped (its status, counters and timing sums).
    pub daemon: DaemonCore,
    pub files: Vec<PathBuf>,
    /// From the start of the nodes to the log closed.
    pub wall: Duration,
}

/// The closed loop in one process: `daemon` and `sim` over iceoryx2 when it is on (`--ros2`
/// then also publishes every message of both nodes on ROS 2 for ROS 2 tools), or over ROS 2
/// with iceoryx2 off. The simulator plays `episodes` at `rate_hz` steps/s (0: as fast as the
/// loop goes); the daemon stops after it. `tap` sees every message the recorder sees.
pub fn serve_demo(
    cfg: &Config,
    mut daemon: DaemonCore,
    mut sim: SimCore,
    episodes: Vec<EpisodeSpec>,
    tap: Option<RecordFn>,
    rate_hz: f64,
) -> anyhow::Result<DemoRun> {
    let rec = recorder(cfg, "gridsentry-demo")?.map(Arc::new);
    let rt = runtime(cfg)?;
    let ros2 = cfg.transport.ros2;
    let ice = cfg.transport.iceoryx2;
    let ros2_loop = ros2 && !ice;
    let started = Instant::now();
    let (report, daemon) = rt.block_on(async {
        let (dtx, mut drx) = mpsc::channel(1024);
        let (stx, mut srx) = mpsc::channel(1024);
        let dts = transports(
            cfg,
            &cfg.daemon.node_name,
            &DAEMON_PUB,
            &DAEMON_SUB,
            &dtx,
            ice,
            ros2,
            ros2_loop,
        )?;
        let sts = transports(
            cfg,
            &cfg.sim.node_name,
            &SIM_PUB,
            &SIM_SUB,
            &stx,
            ice,
            ros2,
            ros2_loop,
        )?;
        let dbus = Bus {
            transports: dts,
            record: crate::console::tee(record_fn(&rec), tap),
        };
        let sbus = Bus {
            transports: sts,
            record: None,
        };
        let (stop_tx, stop_rx) = shutdown_on_signals();
        let status_every = Duration::from_millis(cfg.daemon.status_period_ms);
        let node = cfg.daemon.node_name.clone();
        let daemon_stop = stop_rx.clone();
        let daemon_task = tokio::spawn(async move {
            run_daemon(
                &mut daemon,
                &dbus,
                &mut drx,
                daemon_stop,
                status_every,
                &node,
            )
            .await;
            daemon
        });
        let pacing = SimPacing {
            closed_loop: true,
            timeout: Duration::from_millis(cfg.sim.timeout_ms),
            rate_hz,
            wait_for_daemon: Duration::from_secs(20),
        };
        // The simulator runs as a task too (not on this thread's block_on): a recommendation's
        // receive task then wakes it on the same worker, without waking another thread.
        let sim_task = tokio::spawn(async move {
            run_sim(&mut sim, &sbus, &mut srx, &pacing, &episodes, stop_rx).await
        });
        let report = sim_task.await.context("the simulator task failed")?;
        // Let the last recommendation and events reach the daemon's log.
        tokio::time::sleep(Duration::from_millis(100)).await;
        let _ = stop_tx.send(true);
        let daemon = daemon_task.await.context("the daemon task failed")?;
        anyhow::Ok((report?, daemon))
    })?;
    let files = close_recorder(rec);
    Ok(DemoRun {
        report,
        daemon,
        files,
        wall: started.elapsed(),
    })
}
