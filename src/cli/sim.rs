//! `gridsentry sim`: the scenario replayer (telemetry and events out, recommendations applied in
//! closed loop) as `node::assemble` builds it from the configuration and flags, and its summary.

use std::process::ExitCode;

use anyhow::Context;
use clap::Args;
use serde_json::json;

use super::node::{
    NodeArgs, SimArgs, apply_sim_args, episode_line, keep_serving, live_console, load_config,
    log_text, scenarios_of,
};
use crate::node::assemble;

#[derive(Args, Debug)]
pub struct SimCmdArgs {
    #[command(flatten)]
    pub node: NodeArgs,
    #[command(flatten)]
    pub sim: SimArgs,
    /// Apply the recommendations received (closed loop; default: the config's
    /// sim.closed_loop).
    #[arg(long, conflicts_with = "open_loop")]
    pub closed_loop: bool,
    /// Do not wait for recommendations (open loop), whatever the config's sim.closed_loop says.
    #[arg(long)]
    pub open_loop: bool,
    /// Pace, steps/s, in either loop (0 = as fast as possible; default: the config's
    /// sim.rate_hz).
    #[arg(long)]
    pub rate: Option<f64>,
    /// Print one JSON summary object.
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: &SimCmdArgs) -> anyhow::Result<ExitCode> {
    let mut cfg = load_config(&args.node)?;
    apply_sim_args(&mut cfg, &args.sim)?;
    if args.closed_loop {
        cfg.sim.closed_loop = true;
    }
    if args.open_loop {
        cfg.sim.closed_loop = false;
    }
    if let Some(r) = args.rate {
        cfg.sim.rate_hz = r;
        cfg.validate().context("--rate")?;
    }
    let (core, mut episodes) = assemble::sim_core(&cfg)?;
    if let Some(n) = args.sim.episodes {
        episodes = assemble::multi_episodes(&core, &cfg, &args.sim.split, n)?;
    }
    let scenarios = scenarios_of(&core, &episodes);
    let console = live_console(&args.node, &cfg)?;
    let tap = console.as_ref().and_then(|c| c.record_fn());
    let (report, files) = assemble::serve_sim(&cfg, core, episodes, tap)?;
    let (p50, p99, max) = report.latency();
    let out = json!({
        "episodes": report.episodes,
        "scenarios": scenarios,
        "closed_loop": cfg.sim.closed_loop,
        "timeouts": report.timeouts,
        "latency_us": {"p50": p50, "p99": p99, "max": max},
        "wall_s": report.wall_s,
        "mcap": files,
    });
    if args.json {
        super::emit(&format!("{out}\n"));
    } else {
        let mut text = String::new();
        for (k, e) in report.episodes.iter().enumerate() {
            text += &episode_line(k, report.episodes.len(), &scenarios, e, &cfg.sim.adversary);
        }
        text += &if cfg.sim.closed_loop {
            format!(
                "closed loop: {} timeouts (steps that went on without a recommendation after \
                 sim.timeout_ms = {} ms)\n",
                report.timeouts, cfg.sim.timeout_ms
            )
        } else {
            "open loop: recommendations not applied\n".to_string()
        };
        text += &format!("log: {}\n", log_text(&files));
        super::emit(&text);
    }
    keep_serving(console);
    Ok(ExitCode::SUCCESS)
}
