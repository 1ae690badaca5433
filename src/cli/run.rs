//! `gridsentry run`: the daemon (telemetry in, recommendations out) as `node::assemble` builds
//! it from the configuration and flags, until SIGINT/SIGTERM or `--duration`, and its summary.

use std::process::ExitCode;
use std::time::Duration;

use clap::Args;
use serde_json::json;

use super::node::{NodeArgs, live_console, load_config, log_text};
use crate::node::assemble;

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

pub fn run(args: &RunArgs) -> anyhow::Result<ExitCode> {
    let cfg = load_config(&args.node)?;
    // Before any thread starts, so that the daemon's threads inherit it.
    crate::realtime::enter(cfg.daemon.realtime_priority)?;
    let stop_after = args
        .duration
        .map(|d| {
            Duration::try_from_secs_f64(d)
                .map_err(|e| anyhow::anyhow!("--duration {d}: {e} (seconds, ≥ 0)"))
        })
        .transpose()?;
    let console = live_console(&args.node, &cfg)?;
    let tap = console.as_ref().and_then(|c| c.record_fn());
    let (status, files) = assemble::serve_daemon(&cfg, stop_after, tap, |core, bus| {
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
    })?;
    if args.json {
        super::emit(&format!(
            "{}\n",
            json!({"status": status_json(&status), "mcap": files})
        ));
    } else {
        super::emit(&format!(
            "stopped: {} received, {} rejected, {} published; log: {}\n",
            status.received,
            status.rejected,
            status.published,
            log_text(&files)
        ));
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
