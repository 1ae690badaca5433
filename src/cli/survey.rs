//! `gridsentry attack-survey`: which lines a one-line attack turns into an immediate blackout.
//! The paper (§4) kept out of the adversary's action space the lines "whose disconnection could
//! immediately cause a blackout"; this measures that, line by line: each line alone is attacked on
//! the paper's schedule (every 20 steps from step 20, 10 steps out) while an agent responds, and an
//! attack counts as a blackout when the game ends within `--within` steps of it.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;
use serde_json::json;

use super::eval::{EvalArgs, evaluate};
use crate::config::Config;
use crate::node::setup;

#[derive(Args, Debug)]
pub struct SurveyArgs {
    /// The responding agent: do-nothing, reconnect, greedy, or a protagonist .onnx model.
    #[arg(long, default_value = "greedy")]
    pub agent: String,
    /// Rank the policy's top-k candidates by simulation (ONNX agents).
    #[arg(long)]
    pub guard: bool,
    /// grid2op dataset folder.
    #[arg(long, default_value = "data/rte_case14_realistic")]
    pub dataset: PathBuf,
    /// The split whose episodes are attacked (never the test split when choosing lines).
    #[arg(long, default_value = "train")]
    pub split: String,
    /// Episodes of --split attacked per line (the first N).
    #[arg(long, default_value_t = 10)]
    pub episodes: usize,
    /// Episode length in steps (the paper: 864 = 3 days).
    #[arg(long, default_value_t = 864)]
    pub length: usize,
    /// Seed of the attacks (each episode adds its id).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// An attack is a blackout when the game ends at most this many steps after it.
    #[arg(long, default_value_t = 5)]
    pub within: usize,
    /// Lines whose attacks are blackouts at least this often are not attackable.
    #[arg(long, default_value_t = 0.5)]
    pub threshold: f64,
    /// Comma-separated line names to survey (default: every line of the grid).
    #[arg(long, value_delimiter = ',')]
    pub lines: Vec<String>,
    /// Configuration file (default: config/gridsentry.toml when present): the agent's settings
    /// and the configured sim.attack_lines the verdicts are checked against.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// One JSON object instead of the table.
    #[arg(long)]
    pub json: bool,
    /// No progress bar and no per-line results on stderr.
    #[arg(long)]
    pub quiet: bool,
}

/// Attacks and the blackouts among them, over an evaluation's episodes.
fn blackouts(rows: &[serde_json::Value], within: usize) -> (usize, usize) {
    let mut attacks = 0;
    let mut blackouts = 0;
    for row in rows {
        let starts: Vec<u64> = row["attack_log"]
            .as_array()
            .map(|log| log.iter().filter_map(|a| a[0].as_u64()).collect())
            .unwrap_or_default();
        attacks += starts.len();
        if let Some(end) = row["game_over_step"].as_u64()
            && starts
                .iter()
                .rev()
                .find(|&&s| s <= end)
                .is_some_and(|&s| end - s <= within as u64)
        {
            blackouts += 1;
        }
    }
    (attacks, blackouts)
}

pub fn run(args: &SurveyArgs) -> anyhow::Result<ExitCode> {
    let cfg = Config::load(args.config.as_deref())?;
    let (env, grid) = setup::load_env(&args.dataset)?;
    let all: Vec<String> = env.base.branches.iter().map(|b| b.name.clone()).collect();
    let lines = if args.lines.is_empty() {
        all.clone()
    } else {
        for l in &args.lines {
            if !all.contains(l) {
                anyhow::bail!("--lines: {grid} has no line named {l:?}");
            }
        }
        args.lines.clone()
    };
    let eval = EvalArgs {
        agent: args.agent.clone(),
        guard: args.guard,
        adversary: "random".into(),
        schedule: "paper".into(),
        dataset: args.dataset.clone(),
        split: args.split.clone(),
        episodes: args.episodes,
        first_episode: 0,
        length: args.length,
        seed: args.seed,
        config: args.config.clone(),
        json: true,
        skip_bad_chronics: false,
        quiet: true,
        trace: None,
    };
    let started = std::time::Instant::now();
    let mut out = Vec::new();
    let bar = super::progress_bar(Some(lines.len() as u64), "attack-survey", args.quiet);
    for line in &lines {
        bar.set_message(line.clone());
        let rows = evaluate(&cfg, &eval, Some(std::slice::from_ref(line)), false)?.rows;
        let (attacks, blacked) = blackouts(&rows, args.within);
        let steps: Vec<f64> = rows.iter().filter_map(|r| r["steps"].as_f64()).collect();
        let (steps_mean, _) = super::eval::mean_std(&steps);
        let rate = if attacks == 0 {
            None
        } else {
            Some(blacked as f64 / attacks as f64)
        };
        let attackable = rate.is_some_and(|r| r < args.threshold);
        bar.inc(1);
        if !args.json && !args.quiet {
            bar.suspend(|| {
                eprintln!(
                    "{line}: {attacks} attacks, {blacked} blackouts, {steps_mean:.1} steps survived"
                )
            });
        }
        out.push(json!({
            "line": line,
            "episodes": rows.len(),
            "attacks": attacks,
            "blackouts": blacked,
            "blackout_rate": rate,
            "steps_mean": steps_mean,
            "attackable": attackable,
        }));
    }
    bar.finish_and_clear();
    let verdict = |name: &str| {
        out.iter()
            .find(|r| r["line"] == name)
            .and_then(|r| r["attackable"].as_bool())
    };
    let configured: Vec<serde_json::Value> =
        setup::attack_lines(&env, &args.dataset, Some(&cfg.sim.attack_lines))?
            .iter()
            .map(|&l| env.base.branches[l].name.as_str())
            .map(|l| json!({"line": l, "attackable": verdict(l)}))
            .collect();
    if args.json {
        let summary = json!({
            "agent": args.agent,
            "guard": args.guard,
            "dataset": grid,
            "split": args.split,
            "episodes": args.episodes,
            "length": args.length,
            "seed": args.seed,
            "within": args.within,
            "threshold": args.threshold,
            "lines": out,
            "configured_attack_lines": configured,
            "wall_s": started.elapsed().as_secs_f64(),
        });
        super::emit(&format!("{summary}\n"));
        return Ok(ExitCode::SUCCESS);
    }
    let mut text = format!(
        "one-line attacks on the paper's schedule, {} responding, {} {} episodes of {} steps; blackout = game over within {} steps of an attack\n\n| line | attacks | blackouts | rate | steps survived | attackable (rate < {}) |\n|---|---|---|---|---|---|\n",
        args.agent, args.episodes, args.split, args.length, args.within, args.threshold
    );
    for r in &out {
        text += &format!(
            "| {} | {} | {} | {} | {:.1} | {} |\n",
            r["line"].as_str().unwrap_or("?"),
            r["attacks"],
            r["blackouts"],
            r["blackout_rate"]
                .as_f64()
                .map_or("–".to_string(), |x| format!("{x:.2}")),
            r["steps_mean"].as_f64().unwrap_or(0.0),
            if r["attackable"] == true { "yes" } else { "no" }
        );
    }
    text += "\nconfigured sim.attack_lines: ";
    let shown: Vec<String> = configured
        .iter()
        .map(|c| {
            let name = c["line"].as_str().unwrap_or("?");
            match c["attackable"].as_bool() {
                Some(true) => name.to_string(),
                Some(false) => format!("{name} (NOT attackable by this rule)"),
                None => format!("{name} (not surveyed)"),
            }
        })
        .collect();
    text += &shown.join(", ");
    text += "\n";
    super::emit(&text);
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_blackout_is_a_game_over_soon_after_the_latest_attack() {
        let rows = vec![
            // Game over 2 steps after the second attack.
            json!({"attack_log": [[20, "a"], [40, "a"]], "game_over_step": 42}),
            // Game over 15 steps after the attack: not a blackout of it.
            json!({"attack_log": [[20, "a"]], "game_over_step": 35}),
            // Survived.
            json!({"attack_log": [[20, "a"], [40, "a"], [60, "a"]], "game_over_step": null}),
            // Game over before any attack.
            json!({"attack_log": [], "game_over_step": 10}),
        ];
        assert_eq!(blackouts(&rows, 5), (6, 1));
        assert_eq!(blackouts(&rows, 15), (6, 2));
    }
}
