//! The daemon's decision path, shared by `run`, `sim`'s closed loop and `eval`: a live
//! observation in, a decision out. It restores the embedded environment to the observed state,
//! masks illegal actions (cooldowns, grid2op's limits), runs the ONNX policy (keeping the GTrXL
//! history ring for history models), simulates the top-k candidates on the embedded power flow
//! (grid2op's `simulate` semantics) and picks the best safe one. Baseline agents (do-nothing,
//! reconnect-only, greedy expert) go through the same code.

use std::time::Instant;

use super::exposure::ExposureCheck;
use super::onnx::PolicyError;
use super::simulation::{SimKey, SimSummary, max_rho, simulate_key};
use super::speculate::Speculator;
use crate::env::action_table::{ActionTable, CompiledTable, TableAction};
use crate::env::encoding::{ObsSpec, spec_for};
use crate::env::{Env, Observation};
use crate::msgs::{self, GridAction, action_kind, reason};

mod model;

pub use model::{ModelPolicy, sidecar_path};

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

/// The simulated outcome of one candidate.
#[derive(Clone, Debug, PartialEq)]
pub struct Outcome {
    pub index: usize,
    pub probability: f32,
    /// `f64::INFINITY` on a simulated game over.
    pub max_rho: f64,
    pub game_over: bool,
    /// How exposed the grid is to one attack right after this candidate: the attackable lines
    /// whose loss islands a bus (topological check) or, once simulated (`attack_n1`), 2 per
    /// outage that ends the game + 1 per outage that overloads a line (0 when the check is off).
    /// The simulated count stops as soon as the candidate cannot be chosen any more (it is then
    /// a lower bound, already above the chosen candidate's: see `Agent::simulate_outages`).
    pub exposed: u32,
    pub exception: String,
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

/// At most this many simulations are handed to the worker per decision (the guard's full-table
/// fallback asks for more than a policy evaluation lasts).
const MAX_SPECULATED: usize = 24;
/// Simulations still to run in one list from which the worker takes half (below this the
/// hand-off costs about what it saves).
const PARALLEL_BATCH_MIN: usize = 8;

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

    /// Hand the worker the previous decision's simulations (do-nothing first), for a policy that
    /// simulates, when `parallel_simulation` is on and the machine has a second core.
    fn start_speculation(&mut self, obs: &Observation, forecast: Option<[&[f64]; 4]>) {
        self.speculated.clear();
        self.collected = true;
        let previous = std::mem::take(&mut self.requested);
        let simulates = self.opts.simulate || self.opts.guard;
        if !(self.opts.parallel_simulation && simulates && matches!(self.brain, Brain::Model(_))) {
            return;
        }
        if self.speculator.is_none() {
            let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
            if cores < 2 {
                self.opts.parallel_simulation = false;
                return;
            }
            match Speculator::spawn(&self.env, &self.table.actions, &self.exposure) {
                Ok(s) => self.speculator = Some(s),
                Err(e) => {
                    tracing::warn!("no speculation worker ({e}): simulating on one thread");
                    self.opts.parallel_simulation = false;
                    return;
                }
            }
        }
        if self.speculator.as_ref().is_some_and(|s| !s.is_alive()) {
            self.speculator = None;
            self.opts.parallel_simulation = false;
            return;
        }
        let nothing = SimKey {
            index: 0,
            outage: None,
        };
        let mut keys = vec![nothing];
        keys.extend(
            previous
                .into_iter()
                .filter(|k| *k != nothing)
                .take(MAX_SPECULATED - 1),
        );
        let weigh = self.weighs_exposure();
        if let Some(s) = self.speculator.as_mut() {
            s.start(obs, forecast, &self.attackable, weigh, keys);
            self.collected = false;
        }
    }

    /// Take the worker's results for this decision, once (the first simulation asks for them).
    fn collect_speculation(&mut self) {
        if !self.collected {
            self.collected = true;
            if let Some(s) = self.speculator.as_mut() {
                self.speculated = s.collect();
            }
        }
    }

    /// One simulation for the current decision: the worker's result if it has it, else run here.
    fn simulation(&mut self, key: SimKey) -> SimSummary {
        if !self.requested.contains(&key) {
            self.requested.push(key);
        }
        self.collect_speculation();
        self.simulation_counts.run += 1;
        if let Some((_, found)) = self.speculated.iter().find(|(k, _)| *k == key) {
            self.simulation_counts.speculated += 1;
            return found.clone();
        }
        let weigh = self.weighs_exposure() && key.outage.is_none();
        let exposure = weigh.then_some((&mut self.exposure, self.attackable.as_slice()));
        simulate_key(&mut self.env, &self.table.actions, key, exposure)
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

    /// How exposed the live grid is to one attack if nothing is done (0 when not weighed).
    fn exposure_now(&mut self, obs: &Observation, aware: bool) -> u32 {
        match (aware, self.opts.attack_n1) {
            (false, _) => 0,
            (true, true) => self.simulated_exposure(0, None),
            (true, false) => self.exposure_of(obs),
        }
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

    /// Whether the guard weighs attack exposure: a policy under the guard with `attack_aware` and
    /// lines to attack (the baselines, greedy and reconnect, rank by max rho alone).
    fn weighs_exposure(&self) -> bool {
        self.opts.guard
            && self.opts.attack_aware
            && !self.attackable.is_empty()
            && matches!(self.brain, Brain::Model(_))
    }

    /// Attackable lines exposed in `obs`, when the guard weighs exposure (else 0).
    fn exposure_of(&mut self, obs: &Observation) -> u32 {
        if !self.weighs_exposure() {
            return 0;
        }
        self.exposure.count(&self.env.layout, obs, &self.attackable)
    }

    /// The simulated exposure of table action `index` to the loss of each attackable line
    /// connected now, in the same step: 2 per game over, 1 per overload (see `attack_n1`).
    /// With `stop_at`, the count stops once it reaches that value (the caller needs no more than
    /// "at least `stop_at`"); the lines that were fatal when doing nothing are simulated first,
    /// as they are the likeliest to be fatal again.
    fn simulated_exposure(&mut self, index: usize, stop_at: Option<u32>) -> u32 {
        let fatal_before = |l: &usize| self.fatal_last.contains(l);
        let mut order: Vec<usize> = self
            .attackable
            .iter()
            .copied()
            .filter(fatal_before)
            .collect();
        order.extend(self.attackable.iter().copied().filter(|l| !fatal_before(l)));
        // Only an exact count of doing nothing sets the order of the next counts.
        let record = index == 0 && stop_at.is_none();
        let mut fatal_lines = Vec::new();
        let mut fatal = 0;
        for line in order {
            if stop_at.is_some_and(|s| fatal >= s) {
                break;
            }
            if !self
                .env
                .observation()
                .line_status
                .get(line)
                .copied()
                .unwrap_or(false)
            {
                continue;
            }
            let key = SimKey {
                index,
                outage: Some(line),
            };
            let hit = match self.simulation(key) {
                // An overload the outage causes trips its line within 3 steps unless fixed.
                SimSummary::Done {
                    max_rho: Some(m), ..
                } if m >= 1.0 => 1,
                SimSummary::Done {
                    max_rho: Some(_), ..
                } => 0,
                SimSummary::Done { max_rho: None, .. } | SimSummary::Failed(_) => 2,
            };
            fatal += hit;
            if record && hit > 0 {
                fatal_lines.push(line);
            }
        }
        if record {
            self.fatal_last = fatal_lines;
        }
        fatal
    }

    /// With `attack_n1`: replace the topological exposure of the best few ranked candidates that
    /// survive without overload by their simulated fatal attacks, and rank again. A count stops
    /// once its candidate can no longer come first: at `ceiling` (a decision that takes a
    /// candidate only below it) or one above the lowest count so far (a tie may still win on max
    /// rho). The candidates with the lowest exposure are thus counted in full and ranked exactly
    /// as with every count complete: the same one comes first.
    fn simulate_outages(&mut self, outcomes: &mut [Outcome], ceiling: Option<u32>) {
        if !self.opts.attack_n1 {
            return;
        }
        let shortlist = outcomes
            .iter()
            .take_while(|o| !o.game_over && o.max_rho < 1.0)
            .count()
            .min(N1_SHORTLIST);
        let indices: Vec<usize> = outcomes[..shortlist].iter().map(|o| o.index).collect();
        let counts = bounded_counts(shortlist, ceiling, |k, stop| {
            self.simulated_exposure(indices[k], stop)
        });
        for (o, exposed) in outcomes.iter_mut().zip(counts) {
            o.exposed = exposed;
        }
        rank(&mut outcomes[..shortlist]);
    }

    /// Candidates that can remove an exposure, added to `picks` when legal and not there yet: the
    /// line reconnections, and re-merging every split substation onto busbar 1.
    fn add_remedies(&self, obs: &Observation, probs: &[f32], picks: &mut Vec<(usize, f32)>) {
        let layout = &self.env.layout;
        for (k, a) in self.table.table.actions.iter().enumerate() {
            let remedy = match a {
                TableAction::Reconnect { .. } => true,
                TableAction::SetSubstation { sub, buses } => {
                    buses.iter().all(|&b| b == 1)
                        && layout
                            .sub_positions(*sub)
                            .any(|p| obs.topo_vect.get(p).copied() == Some(2))
                }
                _ => false,
            };
            if remedy && self.mask[k] && !picks.iter().any(|(p, _)| *p == k) {
                picks.push((k, probs.get(k).copied().unwrap_or(0.0)));
            }
        }
    }

    fn simulate_all(&mut self, picks: &[(usize, f32)]) -> Vec<Outcome> {
        let key = |index| SimKey {
            index,
            outage: None,
        };
        let mut here = self.share_with_worker(picks.iter().map(|&(k, _)| key(k)));
        picks
            .iter()
            .map(|&(index, probability)| {
                let summary = match here.iter().position(|(k, _)| *k == key(index)) {
                    Some(p) => here.swap_remove(p).1,
                    None => self.simulation(key(index)),
                };
                outcome_of(index, probability, summary)
            })
            .collect()
    }

    /// For a long list (the full-table search), split the simulations nobody has run yet between
    /// this thread and the speculation worker: the worker takes every second one (from the same
    /// live state, so the same results), this thread runs the others, which it returns; the
    /// worker's land among the speculated ones. A short list, or no worker: nothing to do here.
    fn share_with_worker(
        &mut self,
        keys: impl Iterator<Item = SimKey>,
    ) -> Vec<(SimKey, SimSummary)> {
        if !self.opts.parallel_simulation || self.speculator.is_none() {
            return Vec::new();
        }
        self.collect_speculation();
        let mut missing: Vec<SimKey> = Vec::new();
        for k in keys {
            if !missing.contains(&k) && !self.speculated.iter().any(|(s, _)| *s == k) {
                missing.push(k);
            }
        }
        if missing.len() < PARALLEL_BATCH_MIN {
            return Vec::new();
        }
        let theirs: Vec<SimKey> = missing.iter().copied().skip(1).step_by(2).collect();
        let started = self
            .speculator
            .as_mut()
            .is_some_and(|s| s.start_batch(theirs));
        if !started {
            return Vec::new();
        }
        let mine: Vec<(SimKey, SimSummary)> = missing
            .iter()
            .copied()
            .step_by(2)
            .map(|k| (k, self.simulation(k)))
            .collect();
        if let Some(s) = self.speculator.as_mut() {
            let done = s.finish();
            self.simulation_counts.shared += done.len() as u64;
            self.speculated.extend(done);
        }
        mine
    }

    /// The legal reconnection whose simulation gives the lowest max rho, if it keeps the grid
    /// below max(current, safe_rho) and does not end the game.
    fn best_reconnection(&mut self, current: f64) -> Option<Outcome> {
        let picks: Vec<(usize, f32)> = self
            .table
            .table
            .actions
            .iter()
            .enumerate()
            .filter(|(k, a)| matches!(a, TableAction::Reconnect { .. }) && self.mask[*k])
            .map(|(k, _)| (k, 0.0))
            .collect();
        if picks.is_empty() {
            return None;
        }
        let mut outcomes = self.simulate_all(&picks);
        rank(&mut outcomes);
        let limit = current.max(self.opts.safe_rho);
        outcomes
            .into_iter()
            .next()
            .filter(|o| !o.game_over && o.max_rho <= limit)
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

/// A candidate's outcome from its simulation.
fn outcome_of(index: usize, probability: f32, sim: SimSummary) -> Outcome {
    match sim {
        SimSummary::Done {
            max_rho,
            illegal,
            ambiguous,
            mut exception,
            exposed,
        } => {
            if illegal && exception.is_empty() {
                exception = "illegal".into();
            }
            Outcome {
                index,
                probability,
                max_rho: match max_rho {
                    Some(m) if !illegal && !ambiguous => m,
                    _ => f64::INFINITY,
                },
                game_over: max_rho.is_none(),
                exposed,
                exception,
            }
        }
        SimSummary::Failed(e) => Outcome {
            index,
            probability,
            max_rho: f64::INFINITY,
            game_over: true,
            exposed: 0,
            exception: e,
        },
    }
}

/// Softmax over the legal entries; illegal ones get probability 0.
pub fn masked_softmax(logits: &[f32], mask: &[bool]) -> Vec<f32> {
    let max = logits
        .iter()
        .zip(mask)
        .filter(|(_, m)| **m)
        .map(|(l, _)| *l)
        .fold(f32::NEG_INFINITY, f32::max);
    let mut p: Vec<f32> = logits
        .iter()
        .zip(mask)
        .map(|(l, m)| {
            if *m && l.is_finite() {
                (l - max).exp()
            } else {
                0.0
            }
        })
        .collect();
    let sum: f32 = p.iter().sum();
    if sum > 0.0 {
        p.iter_mut().for_each(|x| *x /= sum);
    }
    p
}

/// The exposure counts of `n` candidates in turn, each stopped (`count(k, stop)` may return any
/// value in [stop, its full count] once it reaches `stop`) where it can no longer have the lowest
/// count: at `ceiling`, or one above the lowest full count so far (a tie may still win on the
/// ranking's later keys). Every candidate whose full count is the lowest, and below `ceiling`,
/// is counted in full, and every other one ends above that lowest count.
fn bounded_counts(
    n: usize,
    ceiling: Option<u32>,
    mut count: impl FnMut(usize, Option<u32>) -> u32,
) -> Vec<u32> {
    let mut lowest: Option<u32> = None;
    (0..n)
        .map(|k| {
            let stop = match (ceiling, lowest) {
                (Some(c), Some(l)) => Some(c.min(l + 1)),
                (c, l) => c.or(l.map(|l| l + 1)),
            };
            let exposed = count(k, stop);
            if stop.is_none_or(|s| exposed < s) {
                lowest = Some(lowest.map_or(exposed, |l| l.min(exposed)));
            }
            exposed
        })
        .collect()
}

/// Candidates (best ranked first) whose attacks are simulated under `attack_n1`.
const N1_SHORTLIST: usize = 4;

/// Safest first: no game over, then no overload (max rho below 1), then the fewest exposed
/// attackable lines, then lowest simulated max rho, then the policy's preference.
fn rank(outcomes: &mut [Outcome]) {
    outcomes.sort_by(|a, b| {
        a.game_over
            .cmp(&b.game_over)
            .then((a.max_rho >= 1.0).cmp(&(b.max_rho >= 1.0)))
            .then(a.exposed.cmp(&b.exposed))
            .then(a.max_rho.total_cmp(&b.max_rho))
            .then(b.probability.total_cmp(&a.probability))
            .then(a.index.cmp(&b.index))
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    fn outcome(index: usize, exposed: u32, max_rho: f64) -> Outcome {
        Outcome {
            index,
            probability: 0.0,
            max_rho,
            game_over: false,
            exposed,
            exception: String::new(),
        }
    }

    /// Stopped counts pick the same first candidate as full counts, with and without a ceiling,
    /// whatever value a stopped count returns in [stop, full]: random cases from a fixed LCG.
    #[test]
    fn stopped_exposure_counts_rank_the_same_candidate_first() {
        let mut state: u64 = 0x9E37_79B9_7F4A_7C15;
        let mut next = |m: u64| {
            state = state
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            (state >> 33) % m
        };
        for case in 0..20_000 {
            let n = 1 + next(N1_SHORTLIST as u64) as usize;
            let full: Vec<u32> = (0..n).map(|_| next(7) as u32).collect();
            let rho: Vec<f64> = (0..n).map(|_| 0.5 + next(4) as f64 * 0.1).collect();
            let ceiling = (next(2) == 0).then(|| 1 + next(4) as u32);
            let stopped = bounded_counts(n, ceiling, |k, stop| match stop {
                Some(s) if full[k] >= s => s + next(u64::from(full[k] - s) + 1) as u32,
                _ => full[k],
            });
            let ranked = |counts: &[u32]| {
                let mut o: Vec<Outcome> = (0..n).map(|k| outcome(k, counts[k], rho[k])).collect();
                rank(&mut o);
                o.remove(0)
            };
            let (a, b) = (ranked(&full), ranked(&stopped));
            match ceiling {
                None => assert_eq!((a.index, a.exposed), (b.index, b.exposed), "case {case}"),
                Some(c) => {
                    assert_eq!(a.exposed < c, b.exposed < c, "case {case}");
                    if a.exposed < c {
                        assert_eq!((a.index, a.exposed), (b.index, b.exposed), "case {case}");
                    }
                }
            }
        }
    }
}
