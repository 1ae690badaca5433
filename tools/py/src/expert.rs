//! The greedy expert's choice in an environment's current state (`Env.expert_action()`, the
//! label of `tools/train/imitate_greedy.py`): the table index `gridsentry eval --agent greedy`
//! would apply there. It is the daemon's own decision code (`policy::agent`, `Brain::Greedy`,
//! unguarded, the default options), fed as `eval` feeds it: the state becomes a telemetry
//! snapshot (`node::telemetry::telemetry_from_env`, with the scenario's forecast of the next
//! step), the snapshot is validated into an observation, and the agent decides on that.

use gridsentry::env::Env;
use gridsentry::env::action_table::ActionTable;
use gridsentry::node::telemetry::{Expect, forecast_of, telemetry_from_env, validate};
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
