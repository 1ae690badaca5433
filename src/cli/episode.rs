//! `gridsentry episode`: run one episode of the L2RPN environment from the command line, with a
//! simple agent or a scripted action log (one grid2op action dict per line, JSON Lines), printing
//! one JSON line per step (or a readable summary).

use std::io::BufRead;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, bail};
use serde_json::{Value, json};

use crate::env::{Action, Env, StepResult};
use crate::grid::grid2op;

#[derive(clap::Args)]
pub struct EpisodeArgs {
    /// grid2op dataset folder.
    #[arg(long, default_value = "data/l2rpn_case14_sandbox")]
    dataset: PathBuf,
    /// Scenario folder name under chronics/ (default: the first).
    #[arg(long)]
    chronic: Option<String>,
    /// Row of the chronic the episode starts on.
    #[arg(long, default_value_t = 0)]
    start: usize,
    /// Stop after this many steps (default: the end of the chronic or a game over).
    #[arg(long)]
    max_steps: Option<usize>,
    /// Built-in agent used where no scripted action is given.
    #[arg(long, default_value = "do-nothing", value_parser = ["do-nothing", "reconnect"])]
    agent: String,
    /// Scripted actions: one grid2op action dict per line (line k = step k+1); `{}` = do nothing.
    /// Repeat the flag to run several episodes in turn in one environment (each from the same
    /// chronic and start, reset between them): JSON lines then carry the episode's index, and
    /// the summary ends with the total env.step time.
    #[arg(long, value_name = "FILE.jsonl")]
    actions: Vec<PathBuf>,
    /// Adversary: none, random (uniform over the connected attackable lines), dataset (the
    /// dataset's own opponent, from its config.py), or a learned adversary ONNX file (it attacks
    /// its best-scoring connected line).
    #[arg(long, default_value = "none")]
    adversary: String,
    /// When the adversary attacks: paper (every 20 steps from step 20) or grid2op (budget 0.5/step,
    /// cooldown 288, as rte_case14_opponent).
    #[arg(long, default_value = "paper", value_parser = ["paper", "grid2op"])]
    schedule: String,
    /// Steps an attacked line stays out (paper schedule: 10; grid2op schedule: 48).
    #[arg(long)]
    attack_duration: Option<usize>,
    /// Attackable lines by name, comma-separated (default: the dataset's).
    #[arg(long, value_delimiter = ',')]
    attack_lines: Option<Vec<String>>,
    /// Seed of the episode (the adversary's draws).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// One JSON object per step.
    #[arg(long)]
    json: bool,
}

fn step_line(r: &StepResult, action: &Value) -> Value {
    let mut out = json!({
        "step": r.obs.as_ref().map(|o| o.step),
        "action": action,
        "reward": r.reward,
        "reward_l2rpn": r.reward_l2rpn,
        "score": r.score,
        "done": r.done,
        "exception": r.info.exception,
        "is_illegal": r.info.is_illegal,
        "is_ambiguous": r.info.is_ambiguous,
        "failed_redispatching": r.info.failed_redispatching,
        "disc_lines": r.info.disc_lines,
        "opponent_attack_line": attacked_lines(&r.info.opponent_attacks),
        "opponent_attack_duration": r.info.opponent_attack_duration,
    });
    if let (Some(o), Some(map)) = (&r.obs, out.as_object_mut()) {
        let fields = json!({
            "rho": o.rho, "a_or": o.a_or, "line_status": o.line_status, "topo_vect": o.topo_vect,
            "gen_p": o.gen_p, "actual_dispatch": o.actual_dispatch, "target_dispatch": o.target_dispatch,
            "timestep_overflow": o.timestep_overflow,
            "time_before_cooldown_line": o.time_before_cooldown_line,
            "time_before_cooldown_sub": o.time_before_cooldown_sub,
        });
        if let Some(f) = fields.as_object() {
            map.extend(f.clone());
        }
    }
    out
}

/// grid2op's RecoPowerlineAgent: reconnect a disconnected line whose cooldown is over (the first).
pub fn reconnect_action(env: &Env) -> Value {
    let o = env.observation();
    match (0..o.line_status.len())
        .find(|&l| !o.line_status[l] && o.time_before_cooldown_line[l] == 0)
    {
        Some(l) => json!({"set_line_status": [[l, 1]]}),
        None => json!({}),
    }
}

/// One action log, read whole: (line number, action dict) per step.
fn read_actions(path: &std::path::Path) -> anyhow::Result<Vec<(usize, Value)>> {
    let file =
        std::fs::File::open(path).with_context(|| format!("{}: cannot open", path.display()))?;
    std::io::BufReader::new(file)
        .lines()
        .enumerate()
        .filter(|(_, l)| l.as_ref().map_or(true, |s| !s.trim().is_empty()))
        .map(|(i, l)| {
            let text =
                l.with_context(|| format!("{}: line {}: cannot read", path.display(), i + 1))?;
            let v: Value = serde_json::from_str(&text)
                .with_context(|| format!("{}: line {}: not JSON", path.display(), i + 1))?;
            Ok((i + 1, v))
        })
        .collect()
}

/// What one episode gave.
struct Outcome {
    total: f64,
    score: f64,
    survived: usize,
    last: Option<StepResult>,
    env_seconds: f64,
    loop_seconds: f64,
}

impl Outcome {
    /// Steps run: the survived ones plus the game-over step, if any.
    fn steps(&self) -> usize {
        self.survived + usize::from(self.last.as_ref().is_some_and(|r| r.obs.is_none()))
    }
}

/// Run one episode (the environment already reset); with `episode`, each JSON line names it.
fn run_episode(
    env: &mut Env,
    args: &EpisodeArgs,
    scripted: &[(usize, Value)],
    learned: &mut Option<crate::policy::adversary::LearnedAdversary>,
    episode: Option<usize>,
    out: &mut String,
) -> anyhow::Result<Outcome> {
    let mut o = Outcome {
        total: 0.0,
        score: 0.0,
        survived: 0,
        last: None,
        env_seconds: 0.0,
        loop_seconds: 0.0,
    };
    let loop_started = std::time::Instant::now();
    for k in 0.. {
        let action_value = match scripted.get(k) {
            Some((_, v)) => v.clone(),
            None if args.agent == "reconnect" => reconnect_action(env),
            None => json!({}),
        };
        let action = Action::from_grid2op(&action_value, &env.layout, &env.base).map_err(|e| {
            let at = scripted
                .get(k)
                .map(|(line, _)| format!(" (actions file line {line})"))
                .unwrap_or_default();
            anyhow::anyhow!("step {}{at}: {e}", k + 1)
        })?;
        let scores = match learned.as_mut() {
            Some(adv) => Some(adv.scores(env.observation())?),
            None => None,
        };
        let stepped = std::time::Instant::now();
        let r = match (&*learned, &scores) {
            (Some(adv), Some(sc)) => {
                let mut choose = |candidates: &[usize]| adv.pick(sc, candidates);
                env.step_with(&action, Some(&mut choose))?
            }
            _ => env.step(&action)?,
        };
        o.env_seconds += stepped.elapsed().as_secs_f64();
        if args.json {
            let mut line = step_line(&r, &action_value);
            if let (Some(i), Some(map)) = (episode, line.as_object_mut()) {
                map.insert("episode".into(), json!(i));
            }
            out.push_str(&line.to_string());
            out.push('\n');
            if out.len() > 1 << 16 {
                super::emit(out);
                out.clear();
            }
        }
        o.total += r.reward;
        o.score += r.score;
        if r.obs.is_some() {
            o.survived += 1;
        }
        let done = r.done;
        if let Some(previous) = o.last.replace(r) {
            env.recycle(previous);
        }
        if done {
            break;
        }
    }
    o.loop_seconds = loop_started.elapsed().as_secs_f64();
    Ok(o)
}

pub fn run(args: &EpisodeArgs) -> anyhow::Result<ExitCode> {
    let ds = grid2op::load(&args.dataset)?;
    if ds.chronics.is_empty() {
        return Err(grid2op::no_chronics(&args.dataset).into());
    }
    let chronic = match &args.chronic {
        Some(name) => ds
            .chronics
            .iter()
            .position(|p| p.file_name().is_some_and(|f| f == name.as_str()))
            .with_context(|| {
                format!(
                    "{}: no chronic named {name:?} ({} under chronics/)",
                    args.dataset.display(),
                    ds.chronics.len()
                )
            })?,
        None => 0,
    };
    let chronic_name = ds.chronics[chronic]
        .file_name()
        .map(|f| f.to_string_lossy().into_owned())
        .unwrap_or_default();
    let mut env = Env::new(ds)?;
    let grid = env.base.name.clone();
    let spec = crate::node::setup::AdversarySpec {
        kind: &args.adversary,
        schedule: &args.schedule,
        attack_duration: args.attack_duration,
        lines: args.attack_lines.as_deref(),
        seed: args.seed,
        dataset: &args.dataset,
    };
    let mut learned = crate::node::setup::adversary(&mut env, &grid, &spec, None)?;
    // Every log is read (and so checked) before the first step.
    let logs: Vec<Vec<(usize, Value)>> = if args.actions.is_empty() {
        vec![vec![]]
    } else {
        args.actions
            .iter()
            .map(|p| read_actions(p))
            .collect::<anyhow::Result<_>>()?
    };
    let several = logs.len() > 1;
    let mut out = String::new();
    let (mut env_seconds, mut steps) = (0.0, 0);
    for (i, scripted) in logs.iter().enumerate() {
        // With several logs, errors and summaries name the episode.
        let label = match args.actions.get(i) {
            Some(p) if several => Some(format!("episode {i} ({})", p.display())),
            _ => None,
        };
        env.reset(chronic, args.start, args.max_steps, args.seed)
            .with_context(|| format!("chronic {chronic_name}"))?;
        let o = run_episode(
            &mut env,
            args,
            scripted,
            &mut learned,
            several.then_some(i),
            &mut out,
        )
        .map_err(|e| match &label {
            Some(l) => e.context(l.clone()),
            None => e,
        })?;
        let Some(last) = o.last.as_ref() else {
            bail!("the episode has no step");
        };
        env_seconds += o.env_seconds;
        steps += o.steps();
        if !args.json {
            let ending = match last.obs {
                None => format!("game over: {}", last.info.exception.join("; ")),
                Some(_) => "completed".to_string(),
            };
            let which = label
                .as_deref()
                .map(|l| format!(" {l}"))
                .unwrap_or_default();
            super::emit(&format!(
                "{} chronic {chronic_name}{which}: survived {} of {} steps ({ending}); Σ reward {:.2}, \
                 Σ score {:.2}; env.step {:.3} ms for {} steps ({:.0} steps/s), loop {:.3} ms\n",
                args.dataset.display(),
                o.survived,
                env.max_step(),
                o.total,
                o.score,
                o.env_seconds * 1e3,
                o.steps(),
                o.steps() as f64 / o.env_seconds.max(1e-12),
                o.loop_seconds * 1e3,
            ));
        }
    }
    if args.json {
        super::emit(&out);
    } else if several {
        super::emit(&format!(
            "{} episodes: env.step {:.3} ms for {steps} steps ({:.0} steps/s)\n",
            logs.len(),
            env_seconds * 1e3,
            steps as f64 / env_seconds.max(1e-12),
        ));
    }
    if !args.json {
        let st = env.solver_stats();
        super::emit(&format!(
            "power flow: {} AC solves, {} Newton iterations, {} symbolic analyses, {} pivoting retries; \
             {} solves did not converge ({} of the iterations)\n",
            st.ac_solves,
            st.ac_iterations,
            st.ac_symbolic_analyses,
            st.pivoting_retries,
            st.ac_unconverged_solves,
            st.ac_unconverged_iterations
        ));
    }
    Ok(ExitCode::SUCCESS)
}

/// grid2op's mask of attacked lines, as the ids it sets (ascending).
fn attacked_lines(attacks: &[crate::env::opponent::Attack]) -> Vec<usize> {
    let mut lines: Vec<usize> = attacks.iter().map(|a| a.line).collect();
    lines.sort_unstable();
    lines
}
