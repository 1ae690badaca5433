//! The greedy expert's choice in an environment's current state (`Env.expert_action()`, the
//! label of `tools/train/imitate_greedy.py`): the table index `gridsentry eval --agent greedy`
//! would apply there. It is the daemon's own decision code (`policy::agent`, `Brain::Greedy`,
//! unguarded, the default options), fed as `eval` feeds it: the state becomes a telemetry
//! snapshot (`node::telemetry::telemetry_from_env`, with the scenario's forecast of the next
//! step), the snapshot is validated into an observation, and the agent decides on that.
//!
//! With an `expert` config (`{"model": ..., "config": ..., "guard": true}`) the expert is the
//! daemon core `gridsentry eval --agent MODEL [--guard] --config CONFIG` decides with instead
//! (`DaemonExpert`: `node::protagonist::DaemonProtagonist`, the planner when the config turns it
//! on). A history (GTrXL) model's ring must see every step of the episode, as the daemon's does:
//! the env asks it on every step it plays (`Core::step_id`, label cached per step) and resets it
//! with the episode.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use gridsentry::config::Config;
use gridsentry::env::Env;
use gridsentry::env::action_table::ActionTable;
use gridsentry::node::protagonist::DaemonProtagonist;
use gridsentry::node::setup;
use gridsentry::node::telemetry::{Expect, forecast_of, telemetry_from_env, validate};
use gridsentry::policy::adversary_env::Protagonist;
use gridsentry::policy::agent::{Agent, AgentOptions, Brain};

/// The greedy agent over one environment's grid and action table.
pub struct Expert {
    agent: Agent,
    expect: Expect,
    grid: String,
    seq: u64,
}

impl Expert {
    /// An expert for `env`'s grid with `table` (the env's action table: the indices it returns
    /// are that table's). The agent's own environment is a copy of `env` without its opponent,
    /// as `eval` gives the agent the dataset's environment and the opponent to the simulator.
    pub fn new(env: &Env, table: &ActionTable) -> Expert {
        let mut own = env.clone();
        own.opponent = None;
        let grid = env.base.name.clone();
        let opts = AgentOptions {
            guard: false,
            simulate: false,
            // Same decisions with or without the speculation worker (`policy::speculate`); the
            // bindings keep to the calling thread.
            parallel_simulation: false,
            ..AgentOptions::default()
        };
        let agent = Agent::new(own, &grid, table.clone(), Brain::Greedy, opts);
        Expert {
            agent,
            expect: Expect::of(env, &grid),
            grid,
            seq: 0,
        }
    }

    /// The index the greedy agent chooses in `env`'s current state (0, do nothing, below
    /// `agent.greedy_rho`). Err when the state fails the daemon's validation of a snapshot (the
    /// CLI would then apply nothing) or the decision fails.
    pub fn choose(&mut self, env: &Env) -> Result<usize, String> {
        self.seq += 1;
        let snapshot = telemetry_from_env(env, &self.grid, self.seq);
        let obs = validate(&snapshot, &self.expect).map_err(|r| {
            format!("expert_action: the current state fails the daemon's snapshot validation ({r})")
        })?;
        let decision = self
            .agent
            .decide(&obs, forecast_of(&snapshot))
            .map_err(|e| format!("expert_action: {e}"))?;
        Ok(decision.index)
    }
}

/// The `expert` config key: the daemon `eval` runs with `--agent model [--guard] --config config`.
#[derive(Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct ExpertSpec {
    pub model: String,
    /// A gridsentry TOML (None: `Config::load`'s default, as `eval` without `--config`).
    pub config: Option<String>,
    /// `eval --guard` (default true: the guard, with the planner where the config enables it).
    pub guard: Option<bool>,
}

impl ExpertSpec {
    /// `model` (a file path, or do-nothing / reconnect / greedy) and `config` made absolute
    /// against `cwd`, so that a pickled config rebuilds the same expert elsewhere.
    pub fn normalised(mut self, cwd: &Path) -> ExpertSpec {
        let abs = |p: &str| {
            let p = PathBuf::from(p);
            if p.is_absolute() { p } else { cwd.join(p) }
        };
        if self.model.ends_with(".onnx") {
            self.model = abs(&self.model).to_string_lossy().into_owned();
        }
        self.config = self.config.map(|c| abs(&c).to_string_lossy().into_owned());
        self
    }
}

/// The guarded daemon as an expert: one `DaemonProtagonist` per env, stepped on every state of
/// the episode, and the label of the state it last decided (asked twice, it decides once).
pub struct DaemonExpert {
    daemon: DaemonProtagonist,
    /// (episode, step) of the last decision and its table index.
    last: Option<(u64, usize, usize)>,
}

impl DaemonExpert {
    /// The daemon `eval` builds for `spec` over `env`'s grid (its own copy of `env`, without the
    /// opponent, as `eval` gives it the dataset's environment); the attackable lines it guards
    /// against are the config's `sim.attack_lines` (the dataset's default when empty), as
    /// `eval`'s. Its table must be `table` (the labels index the env's table).
    pub fn new(
        env: &Env,
        dataset: &Path,
        table: &ActionTable,
        spec: &ExpertSpec,
    ) -> Result<DaemonExpert, String> {
        let mut own = env.clone();
        own.opponent = None;
        let config = spec.config.as_deref().map(Path::new);
        // The threat model as `eval` takes it from the config the daemon is built with.
        let cfg =
            Config::load(config).map_err(|e| format!("config[\"expert\"][\"config\"]: {e:#}"))?;
        let attackable = setup::attack_lines(&own, dataset, Some(&cfg.sim.attack_lines))
            .map_err(|e| format!("config[\"expert\"]: {e:#}"))?;
        let grid = own.base.name.clone();
        let guard = spec.guard.unwrap_or(true);
        let daemon =
            DaemonProtagonist::with_config(&cfg, &own, &grid, &spec.model, guard, &attackable)
                .map_err(|e| format!("config[\"expert\"][\"model\"]: {e:#}"))?;
        let (theirs, ours) = (daemon.table(), table);
        if theirs.hash() != ours.hash() {
            return Err(format!(
                "config[\"expert\"]: the daemon decides over an action table of {} entries (hash \
                 {}), the env's has {} (hash {}): its labels would index another table (a config \
                 with agent.planner.wide_table, or another grid's model?)",
                theirs.len(),
                theirs.hash(),
                ours.len(),
                ours.hash()
            ));
        }
        Ok(DaemonExpert { daemon, last: None })
    }

    /// A new episode: the daemon forgets its history (as at a scenario start).
    pub fn reset(&mut self) {
        self.daemon.reset();
        self.last = None;
    }

    /// The table index the daemon applies in `env`'s state at `step` of `episode`.
    pub fn choose(&mut self, env: &Env, episode: u64, step: usize) -> usize {
        if let Some((e, s, index)) = self.last
            && (e, s) == (episode, step)
        {
            return index;
        }
        let (index, _) = self.daemon.decide(env);
        self.last = Some((episode, step, index));
        index
    }

    /// Steps it played as do-nothing because the daemon refused the snapshot or the action.
    pub fn rejected(&self) -> u64 {
        self.daemon.rejected()
    }
}
