//! `gridsentry run` (the daemon), `sim` (the scenario replayer) and `demo` (both in one process,
//! closed loop): building the nodes from the configuration and flags, starting the transports
//! and the recorder, running until done or SIGINT/SIGTERM, and the summary.

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::time::Duration;

use anyhow::Context;
use clap::Args;
use serde_json::json;
use tokio::sync::{mpsc, watch};

use super::setup;
use crate::config::Config;
use crate::msgs::Topic;
use crate::node::core::{DaemonCore, SimCore};
use crate::node::run::{Bus, EpisodeSpec, RecordFn, SimPacing, run_daemon, run_sim};
use crate::node::telemetry::{Expect, grid_info};
use crate::record::{RecorderConfig, RecorderHandle};
use crate::transport::iceoryx::{IceoryxOptions, IceoryxTransport};
use crate::transport::ros2::{Ros2Options, Ros2Transport};
use crate::transport::{Inbound, Transport};

/// Flags shared by the node commands.
#[derive(Args, Debug, Clone)]
pub struct NodeArgs {
    /// Configuration file (default: config/gridsentry.toml when present).
    #[arg(long)]
    pub config: Option<PathBuf>,
    #[arg(long)]
    pub dataset: Option<PathBuf>,
    /// Protagonist .onnx, or do-nothing / reconnect / greedy.
    #[arg(long)]
    pub model: Option<String>,
    /// Also use ROS 2 (DDS on loopback unless the config says otherwise; ROS_DOMAIN_ID
    /// honoured). In `demo`, iceoryx2 keeps carrying the closed loop and ROS 2 mirrors every
    /// message; add --no-iceoryx2 to run the loop over ROS 2.
    #[arg(long)]
    pub ros2: bool,
    /// Do not use iceoryx2.
    #[arg(long)]
    pub no_iceoryx2: bool,
    /// Write the MCAP log into this directory.
    #[arg(long)]
    pub record: Option<PathBuf>,
    /// Do not record.
    #[arg(long)]
    pub no_record: bool,
    /// Prefix of the iceoryx2 service names.
    #[arg(long)]
    pub service_prefix: Option<String>,
}

#[derive(Args, Debug, Clone)]
pub struct SimArgs {
    /// none, random or a learned adversary .onnx.
    #[arg(long)]
    pub adversary: Option<String>,
    /// paper or grid2op.
    #[arg(long)]
    pub schedule: Option<String>,
    #[arg(long)]
    pub steps: Option<usize>,
    #[arg(long)]
    pub chronic: Option<String>,
    #[arg(long)]
    pub start: Option<usize>,
    #[arg(long)]
    pub seed: Option<u64>,
    /// Run this many consecutive episodes of `--split` instead of one scenario.
    #[arg(long)]
    pub episodes: Option<usize>,
    /// The split `--episodes` takes its episodes from (train, validation or test).
    #[arg(long, default_value = "test")]
    pub split: String,
}

#[derive(Args, Debug)]
pub struct RunArgs {
    #[command(flatten)]
    pub node: NodeArgs,
    /// Stop after this many seconds (default: until SIGINT/SIGTERM).
    #[arg(long)]
    pub duration: Option<f64>,
    /// Print the final status as JSON.
    #[arg(long)]
    pub json: bool,
}

#[derive(Args, Debug)]
pub struct SimCmdArgs {
    #[command(flatten)]
    pub node: NodeArgs,
    #[command(flatten)]
    pub sim: SimArgs,
    /// Apply the recommendations received (closed loop).
    #[arg(long)]
    pub closed_loop: bool,
    /// Open-loop pace, steps/s (0 = as fast as possible).
    #[arg(long)]
    pub rate: Option<f64>,
    #[arg(long)]
    pub json: bool,
}

#[derive(Args, Debug)]
pub struct DemoArgs {
    #[command(flatten)]
    pub node: NodeArgs,
    #[command(flatten)]
    pub sim: SimArgs,
    /// Print one JSON summary object.
    #[arg(long)]
    pub json: bool,
}

pub(crate) fn load_config(node: &NodeArgs) -> anyhow::Result<Config> {
    let mut cfg = Config::load(node.config.as_deref())?;
    if let Some(d) = &node.dataset {
        cfg.grid.dataset = d.clone();
    }
    if let Some(m) = &node.model {
        cfg.model.path = m.clone();
    }
    if node.ros2 {
        cfg.transport.ros2 = true;
    }
    if node.no_iceoryx2 {
        cfg.transport.iceoryx2 = false;
    }
    if let Some(d) = &node.record {
        cfg.record.enabled = true;
        cfg.record.dir = d.clone();
    }
    if node.no_record {
        cfg.record.enabled = false;
    }
    if let Some(p) = &node.service_prefix {
        cfg.transport.iceoryx2_options.service_prefix = p.clone();
    }
    cfg.validate()?;
    Ok(cfg)
}

fn apply_sim_args(cfg: &mut Config, sim: &SimArgs) -> anyhow::Result<()> {
    if let Some(a) = &sim.adversary {
        cfg.sim.adversary = a.clone();
    }
    if let Some(s) = &sim.schedule {
        cfg.sim.schedule = s.clone();
    }
    if let Some(n) = sim.steps {
        cfg.sim.steps = n;
    }
    if let Some(c) = &sim.chronic {
        cfg.sim.chronic = c.clone();
    }
    if let Some(s) = sim.start {
        cfg.sim.start = s;
    }
    if let Some(s) = sim.seed {
        cfg.sim.seed = s;
    }
    cfg.validate()
}

fn recorder(cfg: &Config, name: &str) -> anyhow::Result<Option<RecorderHandle>> {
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

/// Start the configured transports for one node. With `ros2_subscribe` false, ROS 2 only
/// publishes (a mirror of the node's output beside iceoryx2, so that ROS 2 tools see the traffic
/// without the node receiving it twice).
#[allow(clippy::too_many_arguments)]
pub(crate) fn transports(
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

fn daemon_core(cfg: &Config) -> anyhow::Result<DaemonCore> {
    let (env, grid) = setup::load_env(&cfg.grid.dataset)?;
    let agent = setup::agent(cfg, &env, &grid, &cfg.model.path, cfg.agent.clone())?;
    let attackable = setup::attack_lines(&env, &cfg.grid.dataset, Some(&cfg.sim.attack_lines))?;
    let table_len = agent.table.table.len();
    if cfg.agent.top_k > table_len {
        anyhow::bail!(
            "agent.top_k is {}; this grid's action table has {table_len} actions, so it must be between 1 and {table_len}",
            cfg.agent.top_k
        );
    }
    let info = grid_info(&env, &grid, &agent.table.table.hash(), &attackable);
    let mut core = DaemonCore::new(agent, info, Expect::of(&env, &grid), cfg.daemon.max_age_ms);
    core.configure(&cfg.daemon);
    Ok(core)
}

fn sim_core(cfg: &Config) -> anyhow::Result<(SimCore, Vec<EpisodeSpec>)> {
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
        let eps = setup::split_episodes(&env, "test", cfg.sim.steps)
            .or_else(|_| setup::split_episodes(&env, "test", 864))?;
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

fn multi_episodes(
    sim: &SimCore,
    cfg: &Config,
    split: &str,
    n: usize,
) -> anyhow::Result<Vec<EpisodeSpec>> {
    let eps = setup::split_episodes(&sim.env, split, cfg.sim.steps)?;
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

pub(crate) fn runtime(cfg: &Config) -> anyhow::Result<tokio::runtime::Runtime> {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(cfg.transport.runtime_threads)
        .enable_all()
        .build()
        .context("starting the tokio runtime")
}

/// A watch channel that turns true on SIGINT or SIGTERM.
fn shutdown_on_signals() -> (watch::Sender<bool>, watch::Receiver<bool>) {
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

fn close_recorder(h: Option<Arc<RecorderHandle>>) -> Vec<PathBuf> {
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

pub fn run_daemon_cmd(args: &RunArgs) -> anyhow::Result<ExitCode> {
    let cfg = load_config(&args.node)?;
    let mut core = daemon_core(&cfg)?;
    let rec = recorder(&cfg, "gridsentry-run")?.map(Arc::new);
    let rt = runtime(&cfg)?;
    let status = rt.block_on(async {
        let (tx, mut rx) = mpsc::channel(1024);
        let ts = transports(
            &cfg,
            &cfg.daemon.node_name,
            &DAEMON_PUB,
            &DAEMON_SUB,
            &tx,
            cfg.transport.iceoryx2,
            cfg.transport.ros2,
            true,
        )?;
        let bus = Bus {
            transports: ts,
            record: record_fn(&rec),
        };
        let (stop_tx, stop_rx) = shutdown_on_signals();
        if let Some(d) = args.duration {
            let d = Duration::try_from_secs_f64(d)
                .map_err(|e| anyhow::anyhow!("--duration {d}: {e} (seconds, ≥ 0)"))?;
            let t = stop_tx.clone();
            tokio::spawn(async move {
                tokio::time::sleep(d).await;
                let _ = t.send(true);
            });
        }
        eprintln!(
            "gridsentry daemon {} serving {} with {} on {}",
            cfg.daemon.node_name,
            core.info.grid_id,
            core.agent.model_id(),
            bus.transports
                .iter()
                .map(|t| t.name())
                .collect::<Vec<_>>()
                .join(" + ")
        );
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
    let files = close_recorder(rec);
    if args.json {
        super::emit(&format!(
            "{}\n",
            json!({"status": status_json(&status), "mcap": files})
        ));
    } else {
        eprintln!(
            "stopped: {} received, {} rejected, {} published; log: {:?}",
            status.received, status.rejected, status.published, files
        );
    }
    Ok(ExitCode::SUCCESS)
}

fn status_json(s: &crate::msgs::NodeStatus) -> serde_json::Value {
    json!({
        "received": s.received, "rejected": s.rejected, "published": s.published,
        "dropped": s.dropped, "reject_reasons": s.reject_reasons, "last_error": s.last_error,
        "latency_us": {"p50": s.latency_p50_us, "p99": s.latency_p99_us, "max": s.latency_max_us},
    })
}

pub fn run_sim_cmd(args: &SimCmdArgs) -> anyhow::Result<ExitCode> {
    let mut cfg = load_config(&args.node)?;
    apply_sim_args(&mut cfg, &args.sim)?;
    cfg.sim.closed_loop = args.closed_loop;
    if let Some(r) = args.rate {
        cfg.sim.rate_hz = r;
        cfg.validate().context("--rate")?;
    }
    let (mut core, mut episodes) = sim_core(&cfg)?;
    if let Some(n) = args.sim.episodes {
        episodes = multi_episodes(&core, &cfg, &args.sim.split, n)?;
    }
    let rec = recorder(&cfg, "gridsentry-sim")?.map(Arc::new);
    let rt = runtime(&cfg)?;
    let report = rt.block_on(async {
        let (tx, mut rx) = mpsc::channel(1024);
        let ts = transports(
            &cfg,
            &cfg.sim.node_name,
            &SIM_PUB,
            &SIM_SUB,
            &tx,
            cfg.transport.iceoryx2,
            cfg.transport.ros2,
            true,
        )?;
        let bus = Bus {
            transports: ts,
            record: record_fn(&rec),
        };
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
    let files = close_recorder(rec);
    let (p50, p99, max) = report.latency();
    let out = json!({
        "episodes": report.episodes,
        "timeouts": report.timeouts,
        "latency_us": {"p50": p50, "p99": p99, "max": max},
        "wall_s": report.wall_s,
        "mcap": files,
    });
    if args.json {
        super::emit(&format!("{out}\n"));
    } else {
        for e in &report.episodes {
            eprintln!(
                "{} of {} steps survived, {} attacks, {} actions applied, reward {:.1}",
                e.steps_survived, e.max_steps, e.attacks, e.actions_applied, e.reward
            );
        }
        eprintln!("log: {files:?}");
    }
    Ok(ExitCode::SUCCESS)
}

pub fn run_demo(args: &DemoArgs) -> anyhow::Result<ExitCode> {
    let mut cfg = load_config(&args.node)?;
    apply_sim_args(&mut cfg, &args.sim)?;
    cfg.sim.closed_loop = true;
    if args.node.service_prefix.is_none() {
        // One demo's services never meet another's.
        cfg.transport.iceoryx2_options.service_prefix = format!("demo{}/", std::process::id());
    }
    let mut daemon = daemon_core(&cfg)?;
    let (mut sim, mut episodes) = sim_core(&cfg)?;
    if let Some(n) = args.sim.episodes {
        episodes = multi_episodes(&sim, &cfg, &args.sim.split, n)?;
    }
    let rec = recorder(&cfg, "gridsentry-demo")?.map(Arc::new);
    let rt = runtime(&cfg)?;
    // iceoryx2 carries the closed loop when it is on; `--ros2` then also publishes every
    // message of both nodes on ROS 2 (telemetry, events, recommendations, status) for ROS 2
    // tools. With `--no-iceoryx2 --ros2` the loop itself runs over ROS 2.
    let ros2 = cfg.transport.ros2;
    let ice = cfg.transport.iceoryx2;
    let ros2_loop = ros2 && !ice;
    let started = std::time::Instant::now();
    let (report, status, timing) = rt.block_on(async {
        let (dtx, mut drx) = mpsc::channel(1024);
        let (stx, mut srx) = mpsc::channel(1024);
        let dts = transports(
            &cfg,
            &cfg.daemon.node_name,
            &DAEMON_PUB,
            &DAEMON_SUB,
            &dtx,
            ice,
            ros2,
            ros2_loop,
        )?;
        let sts = transports(
            &cfg,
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
            record: record_fn(&rec),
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
            rate_hz: 0.0,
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
        let per = |x: u64| if daemon.published > 0 { x as f64 / daemon.published as f64 } else { 0.0 };
        let timing = json!({
            "mean_daemon_us": per(daemon.total_latency_us),
            "mean_inference_us": per(daemon.total_inference_us),
            "mean_simulation_us": per(daemon.total_simulation_us),
            "inference_share": if daemon.total_latency_us > 0 { daemon.total_inference_us as f64 / daemon.total_latency_us as f64 } else { 0.0 },
            "simulations": daemon.agent.simulation_counts,
        });
        anyhow::Ok((report?, daemon.status(&cfg.daemon.node_name, "stopped"), timing))
    })?;
    let files = close_recorder(rec);
    let (p50, p99, max) = report.latency();
    let totals = report.episodes.first().cloned().unwrap_or_default();
    let steps: usize = report.episodes.iter().map(|e| e.steps_survived).sum();
    let out = json!({
        "steps_survived": steps,
        "max_steps": report.episodes.iter().map(|e| e.max_steps).sum::<usize>(),
        "attacks": report.episodes.iter().map(|e| e.attacks).sum::<usize>(),
        "recommendations": status.published,
        "actions_applied": report.episodes.iter().map(|e| e.actions_applied).sum::<usize>(),
        "rejected": status.rejected + report.episodes.iter().map(|e| e.actions_rejected).sum::<usize>() as u64,
        "latency_us": {"p50": p50, "p99": p99, "max": max},
        "daemon_latency_us": {"p50": status.latency_p50_us, "p99": status.latency_p99_us, "max": status.latency_max_us},
        "timing": timing,
        "steps_per_s": if report.wall_s > 0.0 { report.round_trip_us.len() as f64 / report.wall_s } else { 0.0 },
        "timeouts": report.timeouts,
        "reward": report.episodes.iter().map(|e| e.reward).sum::<f64>(),
        "game_over": totals.game_over_reason,
        "episodes": report.episodes.len(),
        "model": cfg.model.path,
        "adversary": cfg.sim.adversary,
        "transport": match (ice, ros2) {
            (true, true) => "iceoryx2 (+ ros2 mirror)",
            (false, true) => "ros2",
            _ => "iceoryx2",
        },
        "wall_s": started.elapsed().as_secs_f64(),
        "mcap": files.first(),
    });
    if args.json {
        super::emit(&format!("{out}\n"));
    } else {
        super::emit(&format!(
            "gridsentry demo: {} of {} steps survived ({}), {} attacks by the {} adversary, {} recommendations, {} actions applied, {} rejected\n\
             round trip telemetry → recommendation: p50 {:.0} µs, p99 {:.0} µs, max {:.0} µs over {}\n\
             log: {}\n",
            out["steps_survived"],
            out["max_steps"],
            if totals.game_over {
                format!("game over: {}", totals.game_over_reason)
            } else {
                "survived".into()
            },
            out["attacks"],
            cfg.sim.adversary,
            out["recommendations"],
            out["actions_applied"],
            out["rejected"],
            p50,
            p99,
            max,
            out["transport"].as_str().unwrap_or(""),
            files
                .first()
                .map(|p| p.display().to_string())
                .unwrap_or_else(|| "(not recorded)".into()),
        ));
    }
    Ok(ExitCode::SUCCESS)
}
