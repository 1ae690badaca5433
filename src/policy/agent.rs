//! The daemon's decision path, shared by `run`, `sim`'s closed loop and `eval`: a live
//! observation in, a decision out. It restores the embedded environment to the observed state,
//! masks illegal actions (cooldowns, grid2op's limits), runs the ONNX policy (keeping the GTrXL
//! history ring for history models), simulates the top-k candidates on the embedded power flow
//! (grid2op's `simulate` semantics) and picks the best safe one. Baseline agents (do-nothing,
//! reconnect-only, greedy expert) go through the same code.

use std::time::Instant;

use super::exposure::ExposureCheck;
use super::onnx::PolicyError;
use super::simulation::{SimKey, SimSummary, max_rho};
use super::speculate::Speculator;
use crate::env::action_table::{ActionTable, CompiledTable, TableAction};
use crate::env::encoding::{ObsSpec, spec_for};
use crate::env::{Env, Observation};
use crate::msgs::{self, GridAction, action_kind, reason};

mod model;
mod ranking;
mod simulations;

pub use model::{ModelPolicy, sidecar_path};
use ranking::rank;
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

#[derive(Clone, Debug, PartialEq)]
pub struct Decision {
    pub index: usize,
    pub reason: u8,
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
    speculated: Vec<(SimKey, SimSummary)>,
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
    /// Decisions for which only the memory sidecar ran (`memory_only_when_safe`): no logits.
    pub memory_only_decisions: u64,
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
        let compiled = CompiledTable::new(table, &env.layout, &env.gens);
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
            speculated: Vec::new(),
            collected: true,
            requested: Vec::new(),
            simulation_counts: SimulationCounts::default(),
            exposed_last: false,
            fatal_last: Vec::new(),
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

    /// Decide for one observed state. `forecast`: next-step injections (see `Env::restore_live`).
    pub fn decide(
        &mut self,
        obs: &Observation,
        forecast: Option<[&[f64]; 4]>,
    ) -> Result<Decision, AgentError> {
        self.start_speculation(obs, forecast);
        let decided = self.decide_here(obs, forecast);
        if !self.collected {
            // Nothing was simulated: let the worker stop without waiting for it.
            self.collected = true;
            if let Some(s) = self.speculator.as_mut() {
                s.cancel();
            }
        }
        decided
    }

    fn decide_here(
        &mut self,
        obs: &Observation,
        forecast: Option<[&[f64]; 4]>,
    ) -> Result<Decision, AgentError> {
        self.env
            .restore_live(obs, forecast)
            .map_err(|e| AgentError::State(e.to_string()))?;
        self.table.legal_mask(&self.env, &mut self.mask);
        let current = max_rho(obs);
        let mut decision = Decision {
            index: 0,
            reason: reason::SAFE,
            current_max_rho: current,
            simulated_max_rho: current,
            value: 0.0,
            candidates: Vec::new(),
            inference_us: 0,
            simulation_us: 0,
        };
        match &mut self.brain {
            Brain::DoNothing => {}
            Brain::Reconnect => {
                let sim = Instant::now();
                if let Some(best) = self.best_reconnection(current) {
                    decision.index = best.index;
                    decision.reason = reason::RECONNECT;
                    decision.simulated_max_rho = best.max_rho;
                    decision.candidates.push(best);
                }
                decision.simulation_us = sim.elapsed().as_micros() as u64;
            }
            Brain::Greedy => {
                if current > self.opts.greedy_rho {
                    let sim = Instant::now();
                    let all: Vec<(usize, f32)> = (0..self.table.len())
                        .filter(|&k| self.mask[k])
                        .map(|k| (k, 0.0))
                        .collect();
                    let mut outcomes = self.simulate_all(&all);
                    rank(&mut outcomes);
                    if let Some(best) = outcomes.first() {
                        decision.index = best.index;
                        decision.simulated_max_rho = best.max_rho;
                        decision.reason = reason::GUARD;
                    }
                    outcomes.truncate(self.opts.top_k.max(1));
                    decision.candidates = outcomes;
                    decision.simulation_us = sim.elapsed().as_micros() as u64;
                }
            }
            Brain::Model(_) => self.decide_with_model(obs, current, &mut decision)?,
        }
        Ok(decision)
    }

    fn decide_with_model(
        &mut self,
        obs: &Observation,
        current: f64,
        decision: &mut Decision,
    ) -> Result<(), AgentError> {
        self.spec
            .encode(obs, &mut self.encoded)
            .map_err(|m| AgentError::State(format!("encoding the observation: {m}")))?;
        let aware = self.weighs_exposure();
        let safe = self.opts.guard && current < self.opts.safe_rho;
        // On a safe grid the decision needs the logits only when the grid is exposed to an
        // attack. When the last safe grid was not exposed (always, without the exposure check),
        // check that first, and if this one is not either, append the ring entry with the
        // sidecar alone. Otherwise the network runs first, as its inference then hides the
        // exposure's simulations on the speculation worker. The decision is the same either way.
        let mut exposed_now = None;
        let mut exposure_us = 0;
        if safe
            && self.opts.memory_only_when_safe
            && (!aware || !self.exposed_last)
            && matches!(&self.brain, Brain::Model(p) if p.has_sidecar())
        {
            let sim = Instant::now();
            let exposed = self.exposure_now(obs, aware);
            exposure_us = sim.elapsed().as_micros() as u64;
            exposed_now = Some(exposed);
            self.exposed_last = exposed > 0;
            if exposed == 0 {
                let Brain::Model(policy) = &mut self.brain else {
                    return Ok(());
                };
                let started = Instant::now();
                policy.advance_memory(&self.encoded)?;
                decision.inference_us = started.elapsed().as_micros() as u64;
                decision.value = f32::NAN;
                self.simulation_counts.memory_only_decisions += 1;
                self.finish_safe(current, decision, Instant::now(), exposure_us);
                return Ok(());
            }
        }
        let Brain::Model(policy) = &mut self.brain else {
            return Ok(());
        };
        let started = Instant::now();
        let out = policy.evaluate(&self.encoded)?;
        decision.inference_us = started.elapsed().as_micros() as u64;
        decision.value = out.value;
        let probs = masked_softmax(&out.logits, &self.mask);
        let mut order: Vec<usize> = (0..probs.len()).filter(|&k| self.mask[k]).collect();
        order.sort_by(|&a, &b| probs[b].total_cmp(&probs[a]).then(a.cmp(&b)));
        let argmax = order.first().copied().unwrap_or(0);
        decision.index = argmax;
        decision.reason = reason::POLICY;
        if !self.opts.simulate && !self.opts.guard {
            return Ok(());
        }
        let sim = Instant::now();
        if safe {
            decision.index = 0;
            decision.reason = reason::SAFE;
            let exposed_now = match exposed_now {
                Some(e) => e,
                None => self.exposure_now(obs, aware),
            };
            self.exposed_last = exposed_now > 0;
            if exposed_now > 0 {
                let mut picks: Vec<(usize, f32)> = order
                    .iter()
                    .filter(|&&k| k != 0)
                    .take(self.opts.top_k.max(1))
                    .map(|&k| (k, probs[k]))
                    .collect();
                self.add_remedies(obs, &probs, &mut picks);
                let mut outcomes = self.simulate_all(&picks);
                rank(&mut outcomes);
                self.simulate_outages(&mut outcomes, Some(exposed_now));
                if let Some(best) = outcomes.first()
                    && !best.game_over
                    && best.max_rho < self.opts.safe_rho
                    && best.exposed < exposed_now
                {
                    decision.index = best.index;
                    decision.reason = reason::GUARD;
                    decision.simulated_max_rho = best.max_rho;
                    decision.candidates = outcomes;
                    decision.simulation_us = exposure_us + sim.elapsed().as_micros() as u64;
                    return Ok(());
                }
            }
            self.finish_safe(current, decision, sim, exposure_us);
            return Ok(());
        }
        let mut picks: Vec<(usize, f32)> = order
            .iter()
            .take(self.opts.top_k.max(1))
            .map(|&k| (k, probs[k]))
            .collect();
        if !picks.iter().any(|(k, _)| *k == 0) {
            picks.push((0, probs.first().copied().unwrap_or(0.0)));
        }
        if aware && self.exposure_of(obs) > 0 {
            self.add_remedies(obs, &probs, &mut picks);
        }
        let mut outcomes = self.simulate_all(&picks);
        rank(&mut outcomes);
        let unsafe_best = outcomes
            .first()
            .is_none_or(|b| b.game_over || b.max_rho >= self.opts.safe_rho);
        if self.opts.guard && self.opts.fallback_full_search && unsafe_best {
            let rest: Vec<(usize, f32)> = (0..probs.len())
                .filter(|&k| self.mask[k] && !picks.iter().any(|(p, _)| *p == k))
                .map(|k| (k, probs[k]))
                .collect();
            let more = self.simulate_all(&rest);
            outcomes.extend(more);
            rank(&mut outcomes);
            outcomes.truncate(self.opts.top_k.max(1) + 1);
        }
        if aware {
            self.simulate_outages(&mut outcomes, None);
        }
        decision.simulation_us = sim.elapsed().as_micros() as u64;
        if self.opts.guard {
            match outcomes.first() {
                Some(best) if !best.game_over => {
                    decision.index = best.index;
                    decision.simulated_max_rho = best.max_rho;
                    decision.reason = if best.index == argmax {
                        reason::POLICY
                    } else {
                        reason::GUARD
                    };
                }
                _ => decision.reason = reason::NO_SAFE_ACTION,
            }
        }
        if let Some(o) = outcomes.iter().find(|o| o.index == decision.index) {
            decision.simulated_max_rho = o.max_rho;
        }
        decision.candidates = outcomes;
        Ok(())
    }

    /// The end of a decision on a safe grid: do nothing, or the best harmless reconnection.
    fn finish_safe(
        &mut self,
        current: f64,
        decision: &mut Decision,
        sim: Instant,
        earlier_simulation_us: u64,
    ) {
        decision.index = 0;
        decision.reason = reason::SAFE;
        if let Some(best) = self.best_reconnection(current) {
            decision.index = best.index;
            decision.reason = reason::RECONNECT;
            decision.simulated_max_rho = best.max_rho;
            decision.candidates.push(best);
        }
        decision.simulation_us = earlier_simulation_us + sim.elapsed().as_micros() as u64;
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
        let (kind, description) = match entry {
            TableAction::DoNothing => (action_kind::DO_NOTHING, "do nothing".to_string()),
            TableAction::SetSubstation { sub, buses } => (
                action_kind::TOPOLOGY,
                format!("substation {sub}: busbars {buses:?}"),
            ),
            TableAction::Reconnect { line } => (
                action_kind::RECONNECT,
                format!(
                    "reconnect line {line} ({})",
                    self.env
                        .base
                        .branches
                        .get(*line)
                        .map_or("", |b| b.name.as_str())
                ),
            ),
            TableAction::Redispatch { generator, mw } => (
                action_kind::REDISPATCH,
                format!("redispatch generator {generator} by {mw:+} MW"),
            ),
        };
        let touched_bus = action.set_bus.iter().any(|&b| b != 0);
        let touched_line = action.set_line_status.iter().any(|&s| s != 0);
        let touched_gen = action.redispatch.iter().any(|&d| d != 0.0);
        GridAction {
            kind,
            table_index: index as i32,
            description,
            set_bus: if touched_bus {
                action.set_bus.clone()
            } else {
                vec![]
            },
            set_line_status: if touched_line {
                action.set_line_status.clone()
            } else {
                vec![]
            },
            redispatch: if touched_gen {
                action.redispatch.clone()
            } else {
                vec![]
            },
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
