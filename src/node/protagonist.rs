//! The daemon's decision path as the learned adversary's protagonist
//! (`policy::adversary_env::Protagonist`): each step the environment's telemetry
//! (`telemetry_from_env`, as the simulator node publishes it) goes through the `DaemonCore` that
//! `gridsentry eval` decides with (`setup::eval_daemon`: the config's agent options and the guard
//! on, the attackable lines as its threat model), and the recommendation comes back through
//! `action_from_wire`, the way the simulator node applies it. So an adaptive attacker trains
//! against exactly the decisions `eval --guard` evaluates; `tools/tests/test_adversary_guarded.py`
//! holds the two together. The bindings' planner expert (`Env.expert_action` with an `expert`
//! config) labels states with `decide`'s table index.

use std::path::Path;

use super::core::{DaemonCore, action_from_wire};
use super::setup;
use super::telemetry::telemetry_from_env;
use crate::config::Config;
use crate::env::action_table::ActionTable;
use crate::env::{Action, Env};
use crate::policy::adversary_env::Protagonist;

pub struct DaemonProtagonist {
    core: DaemonCore,
    grid: String,
    seq: u64,
    /// Steps played as do-nothing because the snapshot or the action was refused.
    pub rejected: u64,
}

impl DaemonProtagonist {
    /// `model`: an ONNX path or do-nothing / reconnect / greedy; `config`: a gridsentry TOML
    /// (None: `Config::load`'s default, config/gridsentry.toml where the process runs, else the
    /// built-in defaults); `guard`: as `eval --guard`; `attackable`: the threat model's lines.
    pub fn new(
        env: &Env,
        grid: &str,
        model: &str,
        config: Option<&Path>,
        guard: bool,
        attackable: &[usize],
    ) -> anyhow::Result<DaemonProtagonist> {
        Self::with_config(&Config::load(config)?, env, grid, model, guard, attackable)
    }

    /// As `new`, with the configuration already loaded.
    pub fn with_config(
        cfg: &Config,
        env: &Env,
        grid: &str,
        model: &str,
        guard: bool,
        attackable: &[usize],
    ) -> anyhow::Result<DaemonProtagonist> {
        Ok(DaemonProtagonist {
            core: setup::eval_daemon(cfg, env, grid, model, guard, attackable)?,
            grid: grid.to_string(),
            seq: 0,
            rejected: 0,
        })
    }

    /// The action table its decisions index.
    pub fn table(&self) -> &ActionTable {
        &self.core.agent.table.table
    }

    /// The daemon's decision in `env`'s state as the simulator node under `eval` applies it: the
    /// recommendation's table index and action. A rejected snapshot or an action that does not
    /// apply is a do-nothing step, index 0 (counted in `rejected`).
    pub fn decide(&mut self, env: &Env) -> (usize, Action) {
        self.seq += 1;
        let telemetry = telemetry_from_env(env, &self.grid, self.seq);
        let applied = self
            .core
            .on_telemetry(&telemetry, crate::msgs::now_ns())
            .map_err(|r| r.detail)
            .and_then(|rec| {
                let action = action_from_wire(env, &rec.action)?;
                Ok((usize::try_from(rec.action.table_index).unwrap_or(0), action))
            });
        applied.unwrap_or_else(|_| {
            self.rejected += 1;
            (0, Action::do_nothing(&env.layout))
        })
    }
}

impl Protagonist for DaemonProtagonist {
    fn reset(&mut self) {
        self.core.agent.reset_history();
    }

    /// As the simulator node under `eval` (`decide`).
    fn act(&mut self, env: &Env) -> Result<Action, String> {
        Ok(self.decide(env).1)
    }

    fn rejected(&self) -> u64 {
        self.rejected
    }
}
