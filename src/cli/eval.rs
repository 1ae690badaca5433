//! `gridsentry eval`: the paper's evaluation (Tables 1–2) through the daemon's own decision code:
//! each held-out episode is replayed by the simulator core, every snapshot goes through the
//! daemon core (validation, history, policy, guard) as it would over the topics, and the
//! recommendation is applied. Reports per-episode survival and reward (sum of the per-step [0, 1]
//! score), with mean ± std.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use clap::Args;
use serde_json::json;

use super::eval_trace::Trace;
use crate::config::Config;
use crate::env::split::BadChronics;
use crate::grid::grid2op;
use crate::node::core::SimCore;
use crate::node::setup;

#[derive(Args, Clone, Debug)]
pub struct EvalArgs {
    /// do-nothing, reconnect, greedy, or a protagonist .onnx model.
    #[arg(long, default_value = "do-nothing")]
    pub agent: String,
    /// Rank the policy's top-k candidates by simulation and take the best safe one (the greedy
    /// expert: only with `agent.greedy_guard`).
    #[arg(long)]
    pub guard: bool,
    /// none, random, dataset (the dataset's own opponent, from its config.py), or a learned
    /// adversary .onnx model.
    #[arg(long, default_value = "none")]
    pub adversary: String,
    /// Attack schedule: paper (every 20 steps from step 20) or grid2op.
    #[arg(long, default_value = "paper")]
    pub schedule: String,
    /// grid2op dataset folder.
    #[arg(long, default_value = "data/rte_case14_realistic")]
    pub dataset: PathBuf,
    /// The split whose episodes are evaluated: train, validation or test.
    #[arg(long, default_value = "test")]
    pub split: String,
    /// Number of episodes (the first N of the split, from `--first-episode`).
    #[arg(long, default_value_t = 30)]
    pub episodes: usize,
    /// How many of the split's episodes to pass over first, so that an evaluation can be run in
    /// shards: each episode's adversary seed is `--seed` plus its id, so the shards' rows are
    /// those of the whole run.
    #[arg(long, default_value_t = 0)]
    pub first_episode: usize,
    /// Episode length in steps (the paper: 864 = 3 days).
    #[arg(long, default_value_t = 864)]
    pub length: usize,
    /// Seed of the adversary (each episode adds its id).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Configuration file (default: config/gridsentry.toml when present): the agent's settings,
    /// sim.attack_lines and sim.attack_duration; the flags above have their own defaults.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// One JSON object instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Leave out chronics that cannot give episodes (a table missing, unreadable or without
    /// rows), listing each on stderr, instead of refusing the dataset; the split then changes.
    #[arg(long)]
    pub skip_bad_chronics: bool,
    /// No progress bar and no per-episode lines on stderr.
    #[arg(long)]
    pub quiet: bool,
    /// Write one JSON line per decision to this file: the recommendation (action, reason,
    /// simulated max rho) and what the step did (max rho after it, trips, game over).
    #[arg(long, value_name = "FILE.jsonl")]
    pub trace: Option<PathBuf>,
}

pub fn mean_std(v: &[f64]) -> (f64, f64) {
    if v.is_empty() {
        return (0.0, 0.0);
    }
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    let var = v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / n;
    (m, var.sqrt())
}

/// One evaluation pass: every chosen episode of the split through the simulator and daemon cores.
/// `lines` overrides the configured attackable lines; `progress` prints a line per episode.
pub fn evaluate(
    cfg: &Config,
    args: &EvalArgs,
    lines: Option<&[String]>,
    progress: bool,
) -> anyhow::Result<Evaluation> {
    let mut trace = args.trace.as_deref().map(Trace::create).transpose()?;
    let (env, grid) = setup::load_env(&args.dataset)?;
    if env.chronics.is_empty() {
        return Err(grid2op::no_chronics(&args.dataset).into());
    }
    let mut sim_env = env.clone();
    let runtime = setup::onnx_runtime(cfg);
    let spec = setup::AdversarySpec {
        kind: &args.adversary,
        schedule: &args.schedule,
        attack_duration: Some(cfg.sim.attack_duration),
        lines: Some(lines.unwrap_or(&cfg.sim.attack_lines)),
        seed: args.seed,
        dataset: &args.dataset,
    };
    let learned = setup::adversary(&mut sim_env, &grid, &spec, runtime.as_deref())?;
    // The threat model the daemon guards against is the configured one, attack or not (as `sim`
    // publishes it in grid_info), so the no-attack column runs the same guard as the others.
    let attackable = match &sim_env.opponent {
        Some(o) => o.lines.clone(),
        None => setup::attack_lines(&env, &args.dataset, spec.lines)?,
    };
    let mut daemon = setup::eval_daemon(cfg, &env, &grid, &args.agent, args.guard, &attackable)?;
    let info = daemon.info.clone();
    let line_names = info.line_names.clone();
    let mut sim = SimCore::new(sim_env, &grid, info, learned);
    let bad = if args.skip_bad_chronics {
        BadChronics::Skip
    } else {
        BadChronics::Fail
    };
    let episodes = setup::split_episodes_with(&env, &args.split, args.length, bad)
        .with_context(|| args.dataset.display().to_string())?;
    let in_split = episodes.len();
    if args.first_episode > 0 && args.first_episode >= in_split {
        anyhow::bail!(
            "--first-episode {}: the {} split has {in_split} episodes of {} steps",
            args.first_episode,
            args.split,
            args.length
        );
    }
    let chosen: Vec<_> = episodes
        .into_iter()
        .skip(args.first_episode)
        .take(args.episodes)
        .collect();
    if chosen.len() < args.episodes {
        eprintln!(
            "note: the {} split has only {} episodes of {} steps from episode {}",
            args.split,
            chosen.len(),
            args.length,
            args.first_episode
        );
    }
    let bar = super::progress_bar(Some(chosen.len() as u64), "eval", args.quiet);
    let mut rows = Vec::new();
    let mut latencies = DecisionLatencies::default();
    for (k, ep) in chosen.iter().enumerate() {
        bar.set_message(format!("{} row {}", ep.chronic_name, ep.start));
        let seed = args.seed.wrapping_add(ep.id as u64);
        let mut pending = sim
            .start(ep.chronic, ep.start, Some(ep.length), seed)
            .with_context(|| format!("episode {} (chronic {})", ep.id, ep.chronic_name))?;
        loop {
            let tel = pending.iter().find_map(|m| match m {
                crate::msgs::Message::Telemetry(t) => Some(t.clone()),
                _ => None,
            });
            let Some(tel) = tel else { break };
            let decision = daemon.on_telemetry(&tel, crate::msgs::now_ns());
            let rec = decision.as_ref().ok();
            if let Some(r) = rec {
                latencies.note(r.latency_us, daemon.agent.last_critical, r.reason);
            }
            let step = sim.step(rec)?;
            if let Some(trace) = trace.as_mut() {
                let decided = decision.as_ref().map_err(|e| format!("{e:#}"));
                let final_obs = step.result.as_ref().and_then(|r| r.obs.as_ref());
                let grid = &daemon.info;
                trace.decision(grid, ep.id, tel.step, decided, &step.messages, final_obs)?;
            }
            pending = step.messages;
            if step.done {
                break;
            }
        }
        let t = &sim.totals;
        bar.inc(1);
        if progress && !args.quiet {
            bar.suspend(|| {
                eprintln!(
                    "episode {}/{} (id {}, {} row {}): {} of {} steps, reward {:.1}{}",
                    k + 1,
                    chosen.len(),
                    ep.id,
                    ep.chronic_name,
                    ep.start,
                    t.steps_survived,
                    t.max_steps,
                    t.reward,
                    if t.game_over {
                        format!(" — game over: {}", t.game_over_reason)
                    } else {
                        String::new()
                    }
                )
            });
        }
        let attack_log: Vec<serde_json::Value> = t
            .attack_log
            .iter()
            .map(|&(step, line)| json!([step, line_names.get(line).map_or("?", |s| s.as_str())]))
            .collect();
        rows.push(json!({
            "id": ep.id,
            "chronic": ep.chronic_name,
            "start": ep.start,
            "seed": seed,
            "steps": t.steps_survived,
            "reward": t.reward,
            "attacks": t.attacks,
            "attack_log": attack_log,
            "actions_applied": t.actions_applied,
            "game_over": t.game_over_reason,
            "game_over_step": t.game_over_step,
            "actions": t.actions,
        }));
    }
    bar.finish_and_clear();
    if let Some(trace) = trace {
        trace.finish()?;
    }
    let attack_lines = attackable
        .iter()
        .map(|&l| env.base.branches[l].name.clone())
        .collect();
    Ok(Evaluation {
        rows,
        grid,
        attack_lines,
        simulations: daemon.agent.simulation_counts,
        latencies,
    })
}

/// The decisions' latencies (telemetry in, recommendation out, in microseconds): all of them and
/// those in critical states (`PlannerOptions::critical_rho`, or a grid exposed to an attack); and
/// how many decisions gave each reason.
#[derive(Default)]
pub struct DecisionLatencies {
    all: Vec<u64>,
    critical: Vec<u64>,
    pub reasons: std::collections::BTreeMap<&'static str, u64>,
}

impl DecisionLatencies {
    fn note(&mut self, us: u64, critical: bool, reason: u8) {
        self.all.push(us);
        if critical {
            self.critical.push(us);
        }
        *self
            .reasons
            .entry(crate::msgs::reason::name(reason))
            .or_default() += 1;
    }

    /// `{"all": {n, p50, p99, max}, "critical": {...}}` (nearest-rank percentiles; 0 when empty).
    pub fn to_json(&self) -> serde_json::Value {
        let summary = |v: &[u64]| {
            let mut v = v.to_vec();
            v.sort_unstable();
            let rank = |q: f64| {
                let k = ((q * v.len() as f64).ceil() as usize).clamp(1, v.len().max(1));
                v.get(k - 1).copied().unwrap_or(0)
            };
            json!({"n": v.len(), "p50": rank(0.5), "p99": rank(0.99), "max": v.last().copied().unwrap_or(0)})
        };
        json!({"all": summary(&self.all), "critical": summary(&self.critical)})
    }
}

/// What `evaluate` returns: one JSON row per episode, the grid id, the attackable lines in force.
pub struct Evaluation {
    pub rows: Vec<serde_json::Value>,
    pub grid: String,
    pub attack_lines: Vec<String>,
    /// The decision path's simulations, and how many the speculation worker had run.
    pub simulations: crate::policy::agent::SimulationCounts,
    pub latencies: DecisionLatencies,
}

pub fn run(args: &EvalArgs) -> anyhow::Result<ExitCode> {
    let cfg = Config::load(args.config.as_deref())?;
    let started = std::time::Instant::now();
    let Evaluation {
        rows,
        grid,
        attack_lines,
        simulations,
        latencies,
    } = evaluate(&cfg, args, None, !args.json)?;
    let steps: Vec<f64> = rows.iter().filter_map(|r| r["steps"].as_f64()).collect();
    let rewards: Vec<f64> = rows.iter().filter_map(|r| r["reward"].as_f64()).collect();
    let (sm, ss) = mean_std(&steps);
    let (rm, rs) = mean_std(&rewards);
    let out = json!({
        "agent": args.agent,
        "guard": args.guard,
        "adversary": args.adversary,
        "schedule": match crate::env::opponent::AdversaryKind::parse(&args.adversary) {
            Ok(crate::env::opponent::AdversaryKind::Dataset) => "dataset",
            _ => args.schedule.as_str(),
        },
        "attack_lines": attack_lines,
        "dataset": grid,
        "split": args.split,
        "length": args.length,
        "seed": args.seed,
        "first_episode": args.first_episode,
        "episodes": rows,
        "steps_mean": sm,
        "steps_std": ss,
        "reward_mean": rm,
        "reward_std": rs,
        "wall_s": started.elapsed().as_secs_f64(),
        "simulations": simulations,
        "decision_us": latencies.to_json(),
        "reasons": latencies.reasons,
    });
    if args.json {
        super::emit(&format!("{out}\n"));
    } else {
        super::emit(&format!(
            "| agent | adversary | episodes | steps survived | reward |\n|---|---|---|---|---|\n| {}{} | {} | {} | {:.1} ± {:.1} | {:.1} ± {:.1} |\n",
            args.agent,
            if args.guard { " (guarded)" } else { "" },
            args.adversary,
            rows.len(),
            sm,
            ss,
            rm,
            rs
        ));
    }
    Ok(ExitCode::SUCCESS)
}
