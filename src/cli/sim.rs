//! `gridsentry sim`: the scenario replayer (telemetry and events out, recommendations applied in
//! closed loop) as `node::assemble` builds it from the configuration and flags, and its summary.

use std::process::ExitCode;

use anyhow::Context;
use clap::Args;
use serde_json::json;

use super::node::{NodeArgs, SimArgs, apply_sim_args, load_config};
use crate::node::assemble;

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

pub fn run(args: &SimCmdArgs) -> anyhow::Result<ExitCode> {
    let mut cfg = load_config(&args.node)?;
    apply_sim_args(&mut cfg, &args.sim)?;
    cfg.sim.closed_loop = args.closed_loop;
    if let Some(r) = args.rate {
        cfg.sim.rate_hz = r;
        cfg.validate().context("--rate")?;
    }
    let (core, mut episodes) = assemble::sim_core(&cfg)?;
    if let Some(n) = args.sim.episodes {
        episodes = assemble::multi_episodes(&core, &cfg, &args.sim.split, n)?;
    }
    let (report, files) = assemble::serve_sim(&cfg, core, episodes)?;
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
