//! The daemon's agent, shared by `run`, `sim`'s closed loop and `eval`: a live observation in, a
//! decision out. It restores the embedded environment to the observed state, masks illegal
//! actions (cooldowns, grid2op's limits), runs the ONNX policy (keeping the GTrXL history ring for
//! history models), simulates the top-k candidates on the embedded power flow (grid2op's
//! `simulate` semantics) and picks the best safe one. Baseline agents (do-nothing, reconnect-only,
//! greedy expert) go through the same code.
//!
//! This module owns the agent's types (options, brain, `Decision` and its `Reason`) and the wire
//! form of its actions and candidates (`grid_action`, `candidates`). Its jobs lie in submodules:
//! `model` loads a model and checks it and its memory sidecar, `decide` is the decision path,
//! `ranking` ranks the candidates and counts their attack exposure, `simulations` says where a
//! simulation comes from (the speculation worker or this thread). `Reason::code` is the one map
//! from a decision's reason to `msgs::reason`, held by the unit test below; the decisions
//! themselves by `tests/agent_speculation.rs` and `tests/node_daemon.rs` (the closed loop takes
//! the decisions `eval` takes).

use super::exposure::ExposureCheck;
use super::onnx::PolicyError;
use super::simulation::{SimKey, SimSummary};
use super::speculate::Speculator;
use crate::env::Env;
use crate::env::action_table::{ActionTable, CompiledTable, TableAction};
use crate::env::encoding::{ObsSpec, spec_for};
use crate::msgs::{self, GridAction, action_kind, reason};

mod decide;
mod lookahead;
mod model;
mod planner;
mod ranking;
mod simulations;

pub use model::{ModelPolicy, sidecar_path};
pub use planner::PlannerOptions;
pub use ranking::{Outcome, masked_softmax};

#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AgentOptions {
    /// Candidates simulated per decision (top-k by policy probability).
    pub top_k: usize,
    /// Rank the candidates by simulation and take the best safe one (the guard); without it the
    /// policy's argmax is taken (candidates are still simulated when `simulate` is on).
    pub guard: bool,
    /// Simulate the candidates at all (off for fast unguarded evaluation).
    pub simulate: bool,
    /// Below this max rho the grid is safe: do nothing (or reconnect), under the guard.
    pub safe_rho: f64,
    /// Above this max rho the greedy expert searches the whole table.
    pub greedy_rho: f64,
    /// Under the guard, when none of the top-k candidates keeps max rho below `safe_rho`,
    /// simulate the rest of the legal table too and take the best (slower, only in danger).
    pub fallback_full_search: bool,
    /// Under the guard, weigh each candidate's attack exposure (`policy::exposure`: the attackable
    /// lines whose loss alone would island an energised bus, a game over) right after overload, and
    /// act on an exposed grid even when it is safe by rho.
    pub attack_aware: bool,
    /// With `attack_aware`: simulate each attackable line's loss (N-1 over the attackable lines)
    /// for doing nothing and for the best few candidates, instead of the topological check alone:
    /// an outage that ends the game counts 2, one that leaves a line overloaded (max rho ≥ 1: it
    /// trips within 3 steps unless fixed) counts 1.
    pub attack_n1: bool,
    /// Simulate the previous decision's candidates on a second thread while the policy runs
    /// (`policy::speculate`); the decisions are the same either way, only faster.
    pub parallel_simulation: bool,
    /// Under the guard, on a grid safe by rho and not exposed to an attack (the decision is then
    /// do-nothing or a reconnection whatever the policy says), run only the history model's
    /// memory sidecar (`X.memory.onnx` beside `X.onnx`, `tools/train/memory_sidecar.py`) to
    /// append this step's ring entry: the same decisions and ring, without the full network.
    /// Such recommendations carry no critic value (NaN).
    pub memory_only_when_safe: bool,
    /// Under the guard, the greedy expert decides as a guarded model would, with the whole legal
    /// table as its candidates (`decide_greedy_guarded`): the best harmless reconnection on a safe
    /// grid, the attack exposure weighed (`attack_aware`, `attack_n1`), and on an exposed safe
    /// grid the entry that lowers the exposure. Off: greedy ranks by max rho alone, whatever the
    /// guard.
    pub greedy_guard: bool,
    /// The planner (`[agent.planner]`): under the guard, a model's critical decisions search the
    /// whole legal table and score candidates by their worst case over the attackable lines'
    /// outages, within a budget; a safe grid goes back to the reference topology when that does
    /// no harm. On by default; `config/guard.toml` turns it off.
    pub planner: PlannerOptions,
}

impl Default for AgentOptions {
    fn default() -> Self {
        AgentOptions {
            top_k: 8,
            guard: true,
            simulate: true,
            safe_rho: 0.95,
            greedy_rho: 0.95,
            fallback_full_search: true,
            attack_aware: true,
            attack_n1: true,
            parallel_simulation: true,
            memory_only_when_safe: true,
            greedy_guard: false,
            planner: PlannerOptions::default(),
        }
    }
}

/// Who decides.
pub enum Brain {
    DoNothing,
    /// Reconnect a disconnected line when legal and not harmful, else do nothing.
    Reconnect,
    /// Simulate every legal action when max rho exceeds `greedy_rho`; take the best.
    Greedy,
    Model(Box<ModelPolicy>),
}

#[derive(Debug, thiserror::Error)]
pub enum AgentError {
    #[error(transparent)]
    Policy(#[from] PolicyError),
    #[error("{0}")]
    State(String),
}

/// Why a decision takes its action. On the wire it is `Recommendation.reason`, whose codes and
/// names are `msgs::reason`'s: `code` maps one to the other where the node builds the message.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Reason {
    /// Do nothing: the grid is safe, or the agent found nothing to do.
    Safe,
    /// The policy's argmax (under the guard: it is also the best-ranked candidate).
    Policy,
    /// A candidate chosen by simulation instead of the policy's argmax: the guard's best-ranked
    /// one, the one that lowers a safe grid's attack exposure, or the greedy expert's best.
    Guard,
    /// A harmless reconnection of a disconnected line on a safe grid.
    Reconnect,
    /// Under the guard, every candidate simulated ends the game: the policy's argmax stays.
    NoSafeAction,
    /// The planner ran out of its budget (`agent.planner.max_simulations` or `max_ms`) before its
    /// search was complete: the best candidate found so far (the argmax when none survives; on a
    /// safe grid, doing nothing or a reconnection when none found is better).
    BudgetExhausted,
}

impl Reason {
    /// The `Recommendation.reason` code (`msgs::reason`).
    pub fn code(self) -> u8 {
        match self {
            Reason::Safe => reason::SAFE,
            Reason::Policy => reason::POLICY,
            Reason::Guard => reason::GUARD,
            Reason::Reconnect => reason::RECONNECT,
            Reason::NoSafeAction => reason::NO_SAFE_ACTION,
            Reason::BudgetExhausted => reason::BUDGET_EXHAUSTED,
        }
    }
}

#[derive(Clone, Debug, PartialEq)]
pub struct Decision {
    pub index: usize,
    pub reason: Reason,
    pub current_max_rho: f64,
    pub simulated_max_rho: f64,
    /// The critic's value; NaN when only the memory sidecar ran (`memory_only_when_safe`).
    pub value: f32,
    pub candidates: Vec<Outcome>,
    pub inference_us: u64,
    pub simulation_us: u64,
}

pub struct Agent {
    pub brain: Brain,
    pub opts: AgentOptions,
    env: Env,
    pub table: CompiledTable,
    pub spec: ObsSpec,
    encoded: Vec<f32>,
    mask: Vec<bool>,
    /// Lines the adversary may attack (GridInfo.attackable_lines), for the exposure check.
    pub attackable: Vec<usize>,
    exposure: ExposureCheck,
    /// The speculation worker (started at the first decision that simulates, when enabled).
    speculator: Option<Speculator>,
    /// Simulations the worker finished for the current decision.
    speculated: std::collections::HashMap<SimKey, SimSummary>,
    /// The planner's worst-case scoring shared with the worker, while one runs.
    shared_scan: Option<simulations::SharedScan>,
    /// Whether the current decision has collected the worker's results.
    collected: bool,
    /// The simulations the current decision asked for, in order: the next one's speculation.
    requested: Vec<SimKey>,
    /// Simulations run for decisions, and how many of them the worker had already run.
    pub simulation_counts: SimulationCounts,
    /// Whether the last decision on a safe grid found it exposed to an attack.
    exposed_last: bool,
    /// The attackable lines whose loss was fatal (game over or overload) when doing nothing, at
    /// the last exact count: a bounded count (`simulated_exposure`) tries them first.
    fatal_last: Vec<usize>,
    /// This decision's simulations by key: a key asked for twice is simulated once.
    memo: std::collections::HashMap<SimKey, SimSummary>,
    /// The planner's budget for the current decision.
    budget: planner::Budget,
    /// The planner's look-ahead environments, reused from one decision to the next.
    lookahead: lookahead::LookaheadScratch,
    /// Whether the last decision's state was critical (`PlannerOptions::critical_rho`, or exposed
    /// to an attack), whether or not the planner is on: for latency reports.
    pub last_critical: bool,
}

/// The decision path's simulations since the agent was made.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct SimulationCounts {
    /// Simulations the decisions used.
    pub run: u64,
    /// Of those, the ones the speculation worker had already run.
    pub speculated: u64,
    /// Of those, the ones the worker ran as its half of a long list (the full-table search),
    /// while the decision thread ran the other half.
    pub shared: u64,
    /// Outage simulations the worker ran for the planner's worst-case scoring, of candidates it
    /// claimed while the decision thread scored others (not all used: the worker's scans stop
    /// on a count that can lag the decision thread's).
    pub outages_by_worker: u64,
    /// Outage simulations the decision thread ran ahead, for candidates it had not reached,
    /// while the worker scanned the one it was scoring (not all used either).
    pub outages_ahead: u64,
    /// Decisions for which only the memory sidecar ran (`memory_only_when_safe`): no logits.
    pub memory_only_decisions: u64,
    /// Steps the planner's look-ahead simulated (`agent.planner.lookahead_depth`), not in `run`.
    pub lookahead: u64,
}

impl Agent {
    /// An agent over `env`'s grid with `table` (the model's action table).
    pub fn new(
        env: Env,
        grid: &str,
        table: ActionTable,
        brain: Brain,
        opts: AgentOptions,
    ) -> Agent {
        let mut env = env;
        // Simulations on the worker and here must give the same bits (`policy::speculate`).
        env.set_history_free_power_flow(true);
        let compiled = CompiledTable::new(table, &env.layout, &env.gens, &env.storage);
        let spec = spec_for(grid, &env.layout, &env.gens);
        let exposure = ExposureCheck::new(&env.base);
        let n = compiled.len();
        Agent {
            brain,
            opts,
            encoded: vec![0.0; spec.size],
            mask: vec![false; n],
            env,
            table: compiled,
            spec,
            attackable: Vec::new(),
            exposure,
            speculator: None,
            speculated: std::collections::HashMap::new(),
            shared_scan: None,
            collected: true,
            requested: Vec::new(),
            simulation_counts: SimulationCounts::default(),
            exposed_last: false,
            fatal_last: Vec::new(),
            memo: std::collections::HashMap::new(),
            budget: planner::Budget::default(),
            lookahead: lookahead::LookaheadScratch::default(),
            last_critical: false,
        }
    }

    pub fn model_id(&self) -> &str {
        match &self.brain {
            Brain::DoNothing => "do-nothing",
            Brain::Reconnect => "reconnect",
            Brain::Greedy => "greedy",
            Brain::Model(m) => &m.model_id,
        }
    }

    /// Forget the history (scenario start, discontinuity).
    pub fn reset_history(&mut self) {
        if let Brain::Model(m) = &mut self.brain {
            m.reset_history();
        }
    }

    pub fn grid_layout(&self) -> &crate::env::layout::TopoLayout {
        &self.env.layout
    }
    pub fn env(&self) -> &Env {
        &self.env
    }

    /// The wire form of table entry `index`.
    pub fn grid_action(&self, index: usize) -> GridAction {
        let Some(entry) = self.table.table.actions.get(index) else {
            return GridAction {
                kind: action_kind::DO_NOTHING,
                table_index: -1,
                description: "do nothing".into(),
                grid2op_json: "{}".into(),
                ..Default::default()
            };
        };
        let action = &self.table.actions[index];
        let kind = match entry {
            TableAction::DoNothing => action_kind::DO_NOTHING,
            TableAction::SetSubstation { .. } => action_kind::TOPOLOGY,
            TableAction::Reconnect { .. } => action_kind::RECONNECT,
            TableAction::Redispatch { .. } => action_kind::REDISPATCH,
            TableAction::Storage { .. } => action_kind::STORAGE,
            TableAction::Curtail { .. } => action_kind::CURTAIL,
        };
        let description = entry.describe(&self.env.base);
        let touched = |used: bool, v: &[f64]| if used { v.to_vec() } else { vec![] };
        GridAction {
            kind,
            table_index: index as i32,
            description,
            set_bus: if action.set_bus.iter().any(|&b| b != 0) {
                action.set_bus.clone()
            } else {
                vec![]
            },
            set_line_status: if action.set_line_status.iter().any(|&s| s != 0) {
                action.set_line_status.clone()
            } else {
                vec![]
            },
            redispatch: touched(
                action.redispatch.iter().any(|&d| d != 0.0),
                &action.redispatch,
            ),
            set_storage: touched(action.modifies_storage(), &action.set_storage),
            curtail: touched(action.modifies_curtailment(), &action.curtail),
            grid2op_json: entry.to_grid2op().to_string(),
        }
    }

    /// The wire form of the candidates of a decision.
    pub fn candidates(&self, d: &Decision) -> Vec<msgs::Candidate> {
        d.candidates
            .iter()
            .map(|o| msgs::Candidate {
                action: self.grid_action(o.index),
                probability: o.probability,
                simulated_max_rho: finite_or_max(o.max_rho),
                simulated_game_over: o.game_over,
                simulated_exception: o.exception.clone(),
            })
            .collect()
    }
}

/// CDR has no trouble with infinities, but JSON consumers do: report a game over as f64::MAX.
pub fn finite_or_max(x: f64) -> f64 {
    if x.is_finite() { x } else { f64::MAX }
}

#[cfg(test)]
mod tests {
    use super::Reason;
    use crate::msgs::reason;

    /// Each reason has its own wire code, named as `msgs::reason` names it.
    #[test]
    fn each_reason_has_its_own_wire_code() {
        let all = [
            Reason::Safe,
            Reason::Policy,
            Reason::Guard,
            Reason::Reconnect,
            Reason::NoSafeAction,
            Reason::BudgetExhausted,
        ];
        let names: Vec<&str> = all.iter().map(|r| reason::name(r.code())).collect();
        assert_eq!(
            names,
            [
                "safe",
                "policy",
                "guard",
                "reconnect",
                "no_safe_action",
                "budget_exhausted"
            ]
        );
    }
}
