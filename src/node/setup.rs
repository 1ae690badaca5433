//! What the nodes and the commands share: loading the grid, the action table, the agent (a model
//! or a baseline) and the adversary from the configuration and flags.

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};

use super::core::DaemonCore;
use super::telemetry::{Expect, grid_info};
use crate::config::Config;
use crate::env::Env;
use crate::env::action_table::{ActionTable, TableOptions};
use crate::env::encoding::spec_for;
use crate::env::opponent::{AdversaryKind, DEFAULT_ATTACK_LINES, Opponent, Policy, Schedule};
use crate::env::split::{self, BadChronics, Split};
use crate::env::stored_tables;
use crate::env::weighted_opponent::dataset_opponent;
use crate::grid::dataset_features;
use crate::grid::grid2op;
use crate::policy::adversary::LearnedAdversary;
use crate::policy::agent::{Agent, AgentOptions, Brain};

/// The grid id of a dataset: its folder name.
pub fn grid_id(dataset: &Path) -> String {
    dataset
        .file_name()
        .map(|f| f.to_string_lossy().into_owned())
        .unwrap_or_else(|| dataset.display().to_string())
}

pub fn load_env(dataset: &Path) -> anyhow::Result<(Env, String)> {
    let ds = grid2op::load(dataset)?;
    Ok((Env::new(ds)?, grid_id(dataset)))
}

/// The agents' action table: the grid's stored reduced table (`env::stored_tables`, the 36- and
/// 118-bus grids) when it has one, else the default table of the environment (the bindings' default).
pub fn action_table(env: &Env) -> anyhow::Result<ActionTable> {
    match stored_tables::stored(&env.base.name, &env.layout, &env.gens, &env.storage) {
        Some(table) => Ok(table?),
        None => Ok(ActionTable::build(
            &env.base,
            &env.layout,
            &env.gens,
            &TableOptions::default(),
        )),
    }
}

/// The config's ONNX Runtime settings: applies `model.intra_threads` and `model.intra_spinning`
/// to the sessions made from now on and returns the configured library path, if any.
pub fn onnx_runtime(cfg: &Config) -> Option<PathBuf> {
    crate::policy::onnx::set_intra_threads(cfg.model.intra_threads);
    crate::policy::onnx::set_intra_spinning(cfg.model.intra_spinning);
    (!cfg.model.onnxruntime.is_empty()).then(|| PathBuf::from(&cfg.model.onnxruntime))
}

/// An agent: `model` is a .onnx file or do-nothing / reconnect / greedy.
pub fn agent(
    cfg: &Config,
    env: &Env,
    grid: &str,
    model: &str,
    opts: AgentOptions,
) -> anyhow::Result<Agent> {
    let table = action_table(env)?;
    let brain = match model {
        "do-nothing" | "donothing" => Brain::DoNothing,
        "reconnect" => Brain::Reconnect,
        "greedy" => Brain::Greedy,
        path => {
            let runtime = onnx_runtime(cfg);
            let policy = Agent::load_model(Path::new(path), env, grid, &table, runtime.as_deref())?;
            Brain::Model(Box::new(policy))
        }
    };
    let planning = opts.guard && opts.planner.enabled && matches!(brain, Brain::Model(_));
    let table = if planning && opts.planner.wide_table {
        planner_table(env, &table)?
    } else {
        table
    };
    Ok(Agent::new(env.clone(), grid, table, brain, opts))
}

/// `agent.planner.wide_table`: the grid's stored planner's table, which must begin with the
/// agents' table `policy` (the model's action space) entry for entry.
fn planner_table(env: &Env, policy: &ActionTable) -> anyhow::Result<ActionTable> {
    let grid = &env.base.name;
    let Some(wide) = stored_tables::stored_planner(env) else {
        anyhow::bail!(
            "agent.planner.wide_table is true, but grid {grid} has no planner's table \
             (data/tables/{grid}.planner.json, `gridsentry actions --planner`); set it to false"
        );
    };
    let wide = wide?;
    if !wide.starts_with(policy) {
        anyhow::bail!(
            "agent.planner.wide_table: data/tables/{grid}.planner.json does not begin with the \
             agents' table ({} entries, hash {}); rebuild it with `gridsentry actions --planner`",
            policy.len(),
            policy.hash()
        );
    }
    Ok(wide)
}

/// The dataset's default attackable lines: on the 14-bus grids `DEFAULT_ATTACK_LINES` (the
/// paper's five), on another grid the lines of the opponent its `config.py` declares.
pub fn default_attack_lines(env: &Env, dataset: &Path) -> anyhow::Result<Vec<String>> {
    if env.layout.n_sub == 14 {
        return Ok(DEFAULT_ATTACK_LINES.iter().map(|s| s.to_string()).collect());
    }
    match dataset_features::opponent(dataset)? {
        Some(config) if !config.lines_attacked.is_empty() => Ok(config.lines_attacked),
        _ => bail!(
            "attack lines: {} has {} substations and its config.py declares no opponent, so it \
             has no default attackable lines: name them (sim.attack_lines, --attack-lines)",
            dataset.display(),
            env.layout.n_sub
        ),
    }
}

/// The attackable lines (names → indices): `names`, or the dataset's default when none or empty.
pub fn attack_lines(
    env: &Env,
    dataset: &Path,
    names: Option<&[String]>,
) -> anyhow::Result<Vec<usize>> {
    let names: Vec<String> = match names {
        Some(v) if !v.is_empty() => v.to_vec(),
        _ => default_attack_lines(env, dataset)?,
    };
    names
        .iter()
        .map(|n| {
            env.base.branch_index(n).with_context(|| {
                format!(
                    "attack lines: {} has no powerline named {n:?} (sim.attack_lines, \
                     --attack-lines: name lines of this grid, or leave them unset for the \
                     dataset's default)",
                    dataset.display()
                )
            })
        })
        .collect()
}

/// Which adversary to install and how it attacks.
pub struct AdversarySpec<'a> {
    /// none, random, dataset or a learned adversary's .onnx file (`AdversaryKind`).
    pub kind: &'a str,
    /// paper or grid2op (not for the dataset's own opponent, which has its own).
    pub schedule: &'a str,
    pub attack_duration: Option<usize>,
    /// Attackable line names (default: the dataset's, `default_attack_lines`).
    pub lines: Option<&'a [String]>,
    pub seed: u64,
    /// The dataset folder (its config.py declares its own opponent).
    pub dataset: &'a Path,
}

/// Install the adversary `a.kind` on `env`; a learned one is returned (its scores pick the line
/// among the attackable connected ones).
pub fn adversary(
    env: &mut Env,
    grid: &str,
    a: &AdversarySpec<'_>,
    runtime: Option<&Path>,
) -> anyhow::Result<Option<LearnedAdversary>> {
    let (spec, schedule, attack_duration, lines, seed) =
        (a.kind, a.schedule, a.attack_duration, a.lines, a.seed);
    let kind = AdversaryKind::parse(spec)?;
    match kind {
        AdversaryKind::None => {
            env.opponent = None;
            return Ok(None);
        }
        AdversaryKind::Dataset => {
            env.opponent = Some(own_opponent(env, a)?);
            return Ok(None);
        }
        AdversaryKind::Random | AdversaryKind::Learned(_) => {}
    }
    let lines = attack_lines(env, a.dataset, lines)?;
    let schedule = Schedule::named(schedule, attack_duration)?;
    let learned = if let AdversaryKind::Learned(spec) = kind {
        let obs_spec = spec_for(grid, &env.layout, &env.gens);
        Some(LearnedAdversary::load(
            Path::new(spec),
            obs_spec,
            lines.clone(),
            runtime,
        )?)
    } else {
        None
    };
    if let Some(trained) = learned.as_ref().and_then(LearnedAdversary::trained_lines) {
        let configured: Vec<&str> = lines
            .iter()
            .map(|&l| env.base.branches[l].name.as_str())
            .collect();
        if trained != configured.join(",") {
            bail!(
                "adversary {spec}: trained against the attackable lines [{trained}], the configured ones are [{}] (sim.attack_lines)",
                configured.join(",")
            );
        }
    }
    env.opponent = Some(Opponent::new(lines, schedule, Policy::Random, seed));
    Ok(learned)
}

/// The dataset's own opponent (`--adversary dataset`), seeded with `a.seed`. Configured attack
/// lines must be the opponent's own, in its order.
fn own_opponent(env: &Env, a: &AdversarySpec<'_>) -> anyhow::Result<Opponent> {
    let shown = a.dataset.display();
    let config = dataset_features::opponent(a.dataset)?.with_context(|| {
        format!("adversary dataset: {shown} declares no opponent in its config.py")
    })?;
    if let Some(names) = a.lines
        && !names.is_empty()
        && names != config.lines_attacked.as_slice()
    {
        bail!(
            "adversary dataset: the opponent of {shown} attacks [{}], the configured attack lines \
             are [{}] (leave sim.attack_lines / --attack-lines unset with this adversary)",
            config.lines_attacked.join(","),
            names.join(",")
        );
    }
    dataset_opponent(&config, &env.base, a.seed)
        .with_context(|| format!("adversary dataset: {shown}"))
}

/// The length of the fixed split's episodes (the paper's 3 days at 5 minutes): the default of
/// every `--length`, and the cut of the scenarios `sim` and `demo` play.
pub const EPISODE_LENGTH: usize = 864;

/// The episodes of a split (`length`-step episodes of the fixed split, `env::split`); a chronic
/// that cannot give episodes is an error.
pub fn split_episodes(
    env: &Env,
    split_name: &str,
    length: usize,
) -> anyhow::Result<Vec<split::Episode>> {
    split_episodes_with(env, split_name, length, BadChronics::Fail)
}

/// [`split_episodes`], with `bad` saying whether bad chronics are skipped; each skipped one is
/// listed on stderr with the reason.
pub fn split_episodes_with(
    env: &Env,
    split_name: &str,
    length: usize,
    bad: BadChronics,
) -> anyhow::Result<Vec<split::Episode>> {
    let which = Split::parse(split_name)
        .with_context(|| format!("split {split_name:?}: expected train, validation or test"))?;
    let list = split::episodes(&env.chronics, length, bad)?;
    report_skipped(&list.skipped);
    let eps: Vec<split::Episode> = list
        .episodes
        .into_iter()
        .filter(|e| e.split == which)
        .collect();
    if eps.is_empty() {
        bail!(
            "no {split_name} episode of {length} steps in {} ({} chronics, each cut into episodes \
             of {length} steps from row 0; a chronic shorter than that has none)",
            env.base.name,
            env.chronics.len()
        );
    }
    Ok(eps)
}

/// One stderr line per chronic that `--skip-bad-chronics` left out of the split.
pub fn report_skipped(skipped: &[split::SkippedChronic]) {
    for s in skipped {
        eprintln!(
            "warning: skipped chronic {} (index {}): {}",
            s.name, s.chronic, s.reason
        );
    }
    if !skipped.is_empty() {
        eprintln!(
            "warning: {} chronic(s) skipped: the episodes are numbered without them, so this split \
             differs from the whole dataset's",
            skipped.len()
        );
    }
}

/// Chronic index of a folder name (empty = the first test-split episode's chronic).
pub fn chronic_index(env: &Env, name: &str) -> anyhow::Result<usize> {
    if name.is_empty() {
        return Ok(0);
    }
    env.chronics
        .iter()
        .position(|p| p.file_name().is_some_and(|f| f == name))
        .with_context(|| {
            format!(
                "no chronic named {name:?} ({} in the dataset)",
                env.chronics.len()
            )
        })
}

/// The daemon core that `eval` decides with, and the adaptive attacker's protagonist
/// (`node::protagonist`) too, so that an attacker trains against the decisions `eval` evaluates:
/// `model` through [`agent`] with the config's agent options, the guard and its simulations on
/// when `guard`, `attackable` the threat model its grid info declares, the input rules at their
/// defaults and no age limit (the snapshots come from the environment, not over the wire).
pub fn eval_daemon(
    cfg: &Config,
    env: &Env,
    grid: &str,
    model: &str,
    guard: bool,
    attackable: &[usize],
) -> anyhow::Result<DaemonCore> {
    let opts = AgentOptions {
        guard,
        simulate: guard,
        ..cfg.agent.clone()
    };
    let agent = agent(cfg, env, grid, model, opts)?;
    let info = grid_info(env, grid, &agent.table.table.hash(), attackable);
    Ok(DaemonCore::new(agent, info, Expect::of(env, grid), 0))
}

/// The daemon's core as `run` builds it from the configuration: grid, agent (`model.path` with
/// the `[agent]` options), action table, attackable lines, the checks of its telemetry and the
/// `[daemon]` input rules. `demo` and the Python bindings' `Advisor` build theirs here too.
pub fn daemon_core(cfg: &Config) -> anyhow::Result<DaemonCore> {
    let (env, grid) = load_env(&cfg.grid.dataset)?;
    let agent = agent(cfg, &env, &grid, &cfg.model.path, cfg.agent.clone())?;
    let attackable = attack_lines(&env, &cfg.grid.dataset, Some(&cfg.sim.attack_lines))?;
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
