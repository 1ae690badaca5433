//! `gridsentry demo`: the simulator and the daemon in one process, closed loop, as
//! `node::assemble` builds them from the configuration and flags, and its summary.

use std::process::ExitCode;

use clap::Args;
use serde_json::json;

use super::node::{
    NodeArgs, SimArgs, apply_sim_args, attacks_text, episode_line, keep_serving, live_console,
    load_config, log_text, scenarios_of,
};
use crate::node::assemble;

#[derive(Args, Debug)]
pub struct DemoArgs {
    #[command(flatten)]
    pub node: NodeArgs,
    #[command(flatten)]
    pub sim: SimArgs,
    /// Steps per second, so that a person can follow the loop (default: 5 with --console, else
    /// as fast as it goes; 0 = as fast as it goes).
    #[arg(long)]
    pub rate: Option<f64>,
    /// Print one JSON summary object.
    #[arg(long)]
    pub json: bool,
}

/// The demo's pace with `--console` and no `--rate`.
pub const CONSOLE_RATE_HZ: f64 = 5.0;

pub fn run(args: &DemoArgs) -> anyhow::Result<ExitCode> {
    let mut cfg = load_config(&args.node)?;
    apply_sim_args(&mut cfg, &args.sim)?;
    cfg.sim.closed_loop = true;
    // Before any thread starts, so that the loop's threads inherit it.
    crate::realtime::enter(cfg.daemon.realtime_priority)?;
    if args.node.service_prefix.is_none() {
        // One demo's services never meet another's.
        cfg.transport.iceoryx2_options.service_prefix = format!("demo{}/", std::process::id());
    }
    let daemon = crate::node::setup::daemon_core(&cfg)?;
    let (sim, mut episodes) = assemble::sim_core(&cfg)?;
    if let Some(n) = args.sim.episodes {
        episodes = assemble::multi_episodes(&sim, &cfg, &args.sim.split, n)?;
    }
    let scenarios = scenarios_of(&sim, &episodes);
    let rate_hz = match args.rate {
        Some(r) if !(r.is_finite() && r >= 0.0 && (r == 0.0 || r >= 1e-3)) => {
            anyhow::bail!(
                "--rate {r}: steps per second must be 0 (as fast as it goes) or at least 0.001"
            )
        }
        Some(r) => r,
        None if args.node.console.is_some() => CONSOLE_RATE_HZ,
        None => 0.0,
    };
    let console = live_console(&args.node, &cfg)?;
    let tap = console.as_ref().and_then(|c| c.record_fn());
    // iceoryx2 carries the closed loop when it is on; `--ros2` then also publishes every
    // message of both nodes on ROS 2 (telemetry, events, recommendations, status) for ROS 2
    // tools. With `--no-iceoryx2 --ros2` the loop itself runs over ROS 2.
    let ros2 = cfg.transport.ros2;
    let ice = cfg.transport.iceoryx2;
    let assemble::DemoRun {
        report,
        daemon,
        files,
        wall,
    } = assemble::serve_demo(&cfg, daemon, sim, episodes, tap, rate_hz)?;
    let per = |x: u64| {
        if daemon.published > 0 {
            x as f64 / daemon.published as f64
        } else {
            0.0
        }
    };
    let timing = json!({
        "mean_daemon_us": per(daemon.total_latency_us),
        "mean_inference_us": per(daemon.total_inference_us),
        "mean_simulation_us": per(daemon.total_simulation_us),
        "inference_share": if daemon.total_latency_us > 0 { daemon.total_inference_us as f64 / daemon.total_latency_us as f64 } else { 0.0 },
        "simulations": daemon.agent.simulation_counts,
    });
    let status = daemon.status(&cfg.daemon.node_name, "stopped");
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
        "scenarios": scenarios,
        "model": cfg.model.path,
        "adversary": cfg.sim.adversary,
        "transport": match (ice, ros2) {
            (true, true) => "iceoryx2 (+ ros2 mirror)",
            (false, true) => "ros2",
            _ => "iceoryx2",
        },
        "wall_s": wall.as_secs_f64(),
        "mcap": files.first(),
    });
    if args.json {
        super::emit(&format!("{out}\n"));
    } else {
        let n = report.episodes.len();
        let mut text = String::new();
        if n > 1 {
            for (k, e) in report.episodes.iter().enumerate() {
                text += &episode_line(k, n, &scenarios, e, &cfg.sim.adversary);
            }
        }
        let survived = report.episodes.iter().filter(|e| !e.game_over).count();
        let ending = match (n, totals.game_over) {
            (1, true) => format!("game over: {}", totals.game_over_reason),
            (1, false) => "survived".into(),
            _ => format!("{survived} of {n} episodes survived"),
        };
        text += &format!(
            "gridsentry demo{}: {} of {} steps survived ({ending}), {}, {} recommendations, {} actions applied, {} rejected\n\
             round trip telemetry → recommendation: p50 {:.0} µs, p99 {:.0} µs, max {:.0} µs over {}, {} timeouts\n\
             log: {}\n",
            if n > 1 {
                format!(", total of {n} episodes")
            } else {
                String::new()
            },
            out["steps_survived"],
            out["max_steps"],
            attacks_text(out["attacks"].as_u64().unwrap_or(0), &cfg.sim.adversary),
            out["recommendations"],
            out["actions_applied"],
            out["rejected"],
            p50,
            p99,
            max,
            out["transport"].as_str().unwrap_or(""),
            report.timeouts,
            log_text(&files),
        );
        super::emit(&text);
    }
    keep_serving(console);
    Ok(ExitCode::SUCCESS)
}
