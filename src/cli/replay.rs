//! `gridsentry replay LOG.mcap`: re-publish a recorded log on the topics at its own pace (or
//! faster), or re-run a model over the recorded telemetry and report where its recommendations
//! differ from the recorded ones.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::Context;
use clap::Args;
use serde_json::json;
use tokio::sync::mpsc;

use super::node::{NodeArgs, load_config};
use crate::msgs::{Message, Recommendation, Topic, reason};
use crate::node::assemble::{runtime, transports};
use crate::node::core::DaemonCore;
use crate::node::setup;
use crate::node::telemetry::{Expect, grid_info};
use crate::record::read_contract_messages;

#[derive(Args, Debug)]
pub struct ReplayArgs {
    /// The MCAP log (one file) to re-publish or compare.
    pub log: PathBuf,
    #[command(flatten)]
    pub node: NodeArgs,
    /// Re-run this model (or do-nothing / reconnect / greedy) over the recorded telemetry and
    /// compare its recommendations with the recorded ones, instead of re-publishing.
    #[arg(long = "compare-model")]
    pub compare_model: Option<String>,
    /// Pace multiplier when re-publishing (2 = twice as fast; 0 = as fast as possible).
    #[arg(long, default_value_t = 1.0)]
    pub speed: f64,
    /// Only re-publish these topics (default: all the contract's topics in the log).
    #[arg(long, value_delimiter = ',')]
    pub topics: Vec<String>,
    /// One JSON object instead of the text summary.
    #[arg(long)]
    pub json: bool,
    /// No progress bar on stderr.
    #[arg(long)]
    pub quiet: bool,
}

pub fn run(args: &ReplayArgs) -> anyhow::Result<ExitCode> {
    match &args.compare_model {
        Some(model) => compare(args, model),
        None => republish(args),
    }
}

/// The log's contract messages as (topic, log time, message), how many did not decode, and how
/// many damaged records were skipped (each logged).
type Decoded = (Vec<(Topic, u64, Message)>, usize, usize);

fn decoded(args: &ReplayArgs) -> anyhow::Result<Decoded> {
    let log = read_contract_messages(&args.log)?;
    Ok((log.messages, log.undecodable, log.damaged.len()))
}

fn compare(args: &ReplayArgs, model: &str) -> anyhow::Result<ExitCode> {
    let cfg = load_config(&args.node)?;
    let (messages, undecodable, damaged) = decoded(args)?;
    let (env, grid) = setup::load_env(&cfg.grid.dataset)?;
    let agent = setup::agent(&cfg, &env, &grid, model, cfg.agent.clone())?;
    let info = grid_info(&env, &grid, &agent.table.table.hash(), &[]);
    let mut core = DaemonCore::new(agent, info, Expect::of(&env, &grid), 0);
    let recorded: BTreeMap<u64, Recommendation> = messages
        .iter()
        .filter_map(|(_, _, m)| match m {
            Message::Recommendation(r) => Some((r.telemetry_seq, r.clone())),
            _ => None,
        })
        .collect();
    let telemetry: Vec<_> = messages
        .iter()
        .filter_map(|(_, log, m)| match m {
            Message::Telemetry(t) => Some((*log, t.clone())),
            _ => None,
        })
        .collect();
    let bar = super::progress_bar(Some(telemetry.len() as u64), "replay", args.quiet);
    let mut differences = Vec::new();
    let mut compared = 0;
    let mut rejected = 0;
    for (log_time, t) in &telemetry {
        bar.inc(1);
        let new = match core.on_telemetry(t, *log_time) {
            Ok(r) => r,
            Err(_) => {
                rejected += 1;
                continue;
            }
        };
        let Some(old) = recorded.get(&t.seq) else {
            continue;
        };
        compared += 1;
        if old.action.table_index != new.action.table_index {
            differences.push(json!({
                "telemetry_seq": t.seq,
                "step": t.step,
                "scenario": t.scenario,
                "current_max_rho": new.current_max_rho,
                "recorded": {"action": old.action.description, "table_index": old.action.table_index, "reason": reason::name(old.reason), "model": old.model_id, "simulated_max_rho": old.simulated_max_rho},
                "new": {"action": new.action.description, "table_index": new.action.table_index, "reason": reason::name(new.reason), "model": new.model_id, "simulated_max_rho": new.simulated_max_rho},
            }));
        }
    }
    bar.finish_and_clear();
    let out = json!({
        "log": args.log,
        "model": model,
        "telemetry": telemetry.len(),
        "compared": compared,
        "rejected": rejected,
        "undecodable": undecodable,
        "damaged_records": damaged,
        "different": differences.len(),
        "agreement": if compared > 0 { 1.0 - differences.len() as f64 / compared as f64 } else { 0.0 },
        "differences": differences,
    });
    if args.json {
        super::emit(&format!("{out}\n"));
    } else {
        super::emit(&format!(
            "{} telemetry snapshots, {} with a recorded recommendation: {} differ ({:.1}% agreement), {} rejected{}\n",
            telemetry.len(),
            compared,
            out["different"],
            100.0 * out["agreement"].as_f64().unwrap_or(0.0),
            rejected,
            damaged_note(damaged)
        ));
        for d in out["differences"].as_array().into_iter().flatten().take(50) {
            super::emit(&format!(
                "  seq {} step {}: recorded {} ({}), now {} ({})\n",
                d["telemetry_seq"],
                d["step"],
                d["recorded"]["action"],
                d["recorded"]["reason"],
                d["new"]["action"],
                d["new"]["reason"]
            ));
        }
    }
    Ok(ExitCode::SUCCESS)
}

fn republish(args: &ReplayArgs) -> anyhow::Result<ExitCode> {
    let cfg = load_config(&args.node)?;
    let (messages, undecodable, damaged) = decoded(args)?;
    // --console: the log being re-published, in the replay console (slider, play, step).
    let console = match &args.node.console {
        Some(addr) => {
            let c = crate::console::Console::replay(
                crate::console::parse_addr(addr)?,
                Some(&cfg.grid.dataset),
                messages.iter().map(|(_, _, m)| m.clone()).collect(),
            )?;
            eprintln!("operator console: {}", c.url());
            Some(c)
        }
        None => None,
    };
    let wanted: Vec<Topic> = if args.topics.is_empty() {
        Topic::ALL.to_vec()
    } else {
        args.topics
            .iter()
            .map(|t| {
                Topic::ALL
                    .into_iter()
                    .find(|x| x.short() == t || x.ros_name() == t)
                    .with_context(|| format!("--topics: no topic {t:?}"))
            })
            .collect::<anyhow::Result<_>>()?
    };
    let messages: Vec<_> = messages
        .into_iter()
        .filter(|(t, _, _)| wanted.contains(t))
        .collect();
    if !(args.speed.is_finite() && args.speed >= 0.0) {
        anyhow::bail!("--speed must be ≥ 0, got {}", args.speed);
    }
    let rt = runtime(&cfg)?;
    let published = rt.block_on(async {
        let (tx, _rx) = mpsc::channel(16);
        let ts = transports(
            &cfg,
            "gridsentry_replay",
            &wanted,
            &[],
            &tx,
            cfg.transport.iceoryx2,
            cfg.transport.ros2,
            true,
        )?;
        let bar = super::progress_bar(Some(messages.len() as u64), "replay", args.quiet);
        let started = Instant::now();
        // The file order need not be log-time order (inbound messages carry their receive time).
        let first = messages.iter().map(|(_, l, _)| *l).min().unwrap_or(0);
        let mut count = 0u64;
        for (_, log_time, msg) in &messages {
            if args.speed > 0.0 {
                let due = Duration::from_nanos(
                    (log_time.saturating_sub(first) as f64 / args.speed) as u64,
                );
                if let Some(wait) = due.checked_sub(started.elapsed()) {
                    tokio::time::sleep(wait).await;
                }
            }
            for t in &ts {
                if t.publish(msg).is_ok() {
                    count += 1;
                }
            }
            bar.inc(1);
        }
        bar.finish_and_clear();
        let names: Vec<String> = ts.iter().map(|t| t.name().to_string()).collect();
        anyhow::Ok((count, names))
    })?;
    let (published, names) = published;
    // `published` counts publications: each message once per transport.
    let out = json!({"log": args.log, "messages": messages.len(), "transports": names, "published": published, "undecodable": undecodable, "damaged_records": damaged});
    if args.json {
        super::emit(&format!("{out}\n"));
    } else {
        super::emit(&format!(
            "re-published {} messages of {} on {} ({} publications: each message once per transport; {} undecodable){}\n",
            messages.len(),
            args.log.display(),
            names.join(" + "),
            published,
            undecodable,
            damaged_note(damaged)
        ));
    }
    super::node::keep_serving(console);
    Ok(ExitCode::SUCCESS)
}

/// ", N damaged records skipped (their messages are missing)" when there were any.
fn damaged_note(damaged: usize) -> String {
    if damaged == 0 {
        String::new()
    } else {
        format!(", {damaged} damaged records of the log skipped (their messages are missing)")
    }
}
