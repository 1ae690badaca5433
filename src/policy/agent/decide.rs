//! The decision path: a live observation in, a `Decision` out (`Agent::decide`). Except for
//! do-nothing, the embedded environment is restored to the observed state and illegal actions
//! masked; the baselines decide
//! here (`decide_here`); a model's decision takes one of four paths (`decide_with_model`).
//! Contract: the decision is the same whichever path's shortcuts are enabled (the sidecar alone on
//! a safe grid, the speculation worker); held by `tests/agent_speculation.rs`, and the closed loop
//! over iceoryx2 takes the decisions `eval` takes (`tests/node_daemon.rs`).

use std::time::Instant;

use super::ranking::{Outcome, masked_softmax, rank};
use super::{Agent, AgentError, Brain, Decision, Reason};
use crate::env::Observation;
use crate::policy::simulation::max_rho;

/// The policy's view of one decision: probabilities over the table (0 where illegal), the legal
/// actions by decreasing probability, and the first of them.
struct PolicyChoice {
    probs: Vec<f32>,
    order: Vec<usize>,
    argmax: usize,
}

/// The live grid's exposure, when it was counted before the policy ran, and what counting took.
#[derive(Clone, Copy)]
struct ExposureChecked {
    exposed: u32,
    exposure_us: u64,
}

impl Agent {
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

    /// Restore the observed state, mask the illegal actions (neither for do-nothing), and decide:
    /// the baselines here, a model in `decide_with_model`.
    fn decide_here(
        &mut self,
        obs: &Observation,
        forecast: Option<[&[f64]; 4]>,
    ) -> Result<Decision, AgentError> {
        let current = max_rho(obs);
        self.last_critical = current > self.opts.planner.critical_rho;
        let mut decision = Decision {
            index: 0,
            reason: Reason::Safe,
            current_max_rho: current,
            simulated_max_rho: current,
            value: 0.0,
            candidates: Vec::new(),
            inference_us: 0,
            simulation_us: 0,
        };
        if matches!(self.brain, Brain::DoNothing) {
            // Doing nothing needs neither the restored state (a power flow) nor the legal mask.
            return Ok(decision);
        }
        self.env
            .restore_live(obs, forecast)
            .map_err(|e| AgentError::State(e.to_string()))?;
        self.table.legal_mask(&self.env, &mut self.mask);
        self.start_budget();
        match &mut self.brain {
            Brain::DoNothing => {}
            Brain::Reconnect => {
                let sim = Instant::now();
                if let Some(best) = self.best_reconnection(current) {
                    decision.index = best.index;
                    decision.reason = Reason::Reconnect;
                    decision.simulated_max_rho = best.max_rho;
                    decision.candidates.push(best);
                }
                decision.simulation_us = sim.elapsed().as_micros() as u64;
            }
            Brain::Greedy if self.opts.guard && self.opts.greedy_guard => {
                self.decide_greedy_guarded(obs, current, &mut decision);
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
                        decision.reason = Reason::Guard;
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

    /// A model's decision, on one of four paths: on a safe grid not exposed to an attack (and,
    /// under the planner, not critical by rho), with `memory_only_when_safe` and a memory sidecar,
    /// the sidecar alone (`decide_by_sidecar_only`); otherwise the policy runs, and then, on a
    /// grid safe by rho under the guard (exposed or not), `decide_on_safe_grid`, else
    /// `decide_by_planner` under the planner and `decide_by_ranking` without it. A search the
    /// planner's budget cut gives the reason `BudgetExhausted`.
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
        // A planner searches a critical state with the policy's logits, exposed or not.
        let critical_by_rho = self.planning() && current > self.opts.planner.critical_rho;
        let mut checked = None;
        if safe
            && !critical_by_rho
            && self.opts.memory_only_when_safe
            && (!aware || !self.exposed_last)
            && matches!(&self.brain, Brain::Model(p) if p.has_sidecar())
        {
            let sim = Instant::now();
            let exposed = self.exposure_now(obs, aware);
            let exposure_us = sim.elapsed().as_micros() as u64;
            self.exposed_last = exposed > 0;
            if exposed == 0 {
                return self.decide_by_sidecar_only(current, decision, exposure_us);
            }
            checked = Some(ExposureChecked {
                exposed,
                exposure_us,
            });
        }
        let Some(choice) = self.run_policy(decision)? else {
            return Ok(());
        };
        if !self.opts.simulate && !self.opts.guard {
            return Ok(());
        }
        if safe {
            self.decide_on_safe_grid(obs, current, decision, &choice, aware, checked);
        } else if self.planning() {
            self.decide_by_planner(obs, current, decision, &choice, aware);
        } else {
            self.decide_by_ranking(obs, decision, &choice, aware);
        }
        if self.budget_exhausted() {
            decision.reason = Reason::BudgetExhausted;
        }
        Ok(())
    }

    /// A safe grid not exposed to an attack, with a memory sidecar: only the sidecar runs, to
    /// append this step's ring entry (no logits, no critic value), and the decision is the one
    /// `finish_safe` makes.
    fn decide_by_sidecar_only(
        &mut self,
        current: f64,
        decision: &mut Decision,
        exposure_us: u64,
    ) -> Result<(), AgentError> {
        let Brain::Model(policy) = &mut self.brain else {
            return Ok(());
        };
        let started = Instant::now();
        policy.advance_memory(&self.encoded)?;
        decision.inference_us = started.elapsed().as_micros() as u64;
        decision.value = f32::NAN;
        self.simulation_counts.memory_only_decisions += 1;
        self.finish_safe(current, decision, Instant::now(), exposure_us);
        Ok(())
    }

    /// Run the policy network on the encoded observation: the decision takes its argmax over the
    /// legal actions (reason `Policy`) and its critic value. None when the brain is no model.
    fn run_policy(&mut self, decision: &mut Decision) -> Result<Option<PolicyChoice>, AgentError> {
        let Brain::Model(policy) = &mut self.brain else {
            return Ok(None);
        };
        let started = Instant::now();
        let out = policy.evaluate(&self.encoded)?;
        decision.inference_us = started.elapsed().as_micros() as u64;
        decision.value = out.value;
        let mut probs = masked_softmax(&out.logits, &self.mask);
        // The planner's wider table (`wide_table`) goes on past the policy's action space: its
        // other entries have no logit, probability 0.
        probs.resize(self.mask.len(), 0.0);
        let mut order: Vec<usize> = (0..probs.len()).filter(|&k| self.mask[k]).collect();
        order.sort_by(|&a, &b| probs[b].total_cmp(&probs[a]).then(a.cmp(&b)));
        let argmax = order.first().copied().unwrap_or(0);
        decision.index = argmax;
        decision.reason = Reason::Policy;
        Ok(Some(PolicyChoice {
            probs,
            order,
            argmax,
        }))
    }

    /// A safe grid under the guard: do nothing or the best harmless reconnection (`finish_safe`),
    /// unless the grid is exposed to an attack and one of the policy's top-k candidates (or a
    /// remedy) keeps it safe with fewer exposed lines: then that candidate (reason `Guard`).
    fn decide_on_safe_grid(
        &mut self,
        obs: &Observation,
        current: f64,
        decision: &mut Decision,
        choice: &PolicyChoice,
        aware: bool,
        checked: Option<ExposureChecked>,
    ) {
        let sim = Instant::now();
        decision.index = 0;
        decision.reason = Reason::Safe;
        let (exposed_now, exposure_us) = match checked {
            Some(c) => (c.exposed, c.exposure_us),
            None => (self.exposure_now(obs, aware), 0),
        };
        self.exposed_last = exposed_now > 0;
        self.last_critical = self.is_critical(current, exposed_now);
        if self.planning() && self.last_critical {
            let outcomes = self.plan(obs, &choice.probs, &choice.order, true, true);
            let nothing = outcomes.iter().find(|o| o.index == 0);
            if let Some(best) = outcomes.first()
                && self.preventive_gain(best, nothing)
            {
                decision.index = best.index;
                decision.reason = Reason::Guard;
                decision.simulated_max_rho = best.max_rho;
                decision.candidates = outcomes;
                decision.candidates.truncate(self.opts.top_k.max(1) + 1);
                decision.simulation_us = exposure_us + sim.elapsed().as_micros() as u64;
                return;
            }
        } else if exposed_now > 0 {
            let probs = &choice.probs;
            let mut picks: Vec<(usize, f32)> = choice
                .order
                .iter()
                .filter(|&&k| k != 0)
                .take(self.opts.top_k.max(1))
                .map(|&k| (k, probs[k]))
                .collect();
            self.add_remedies(obs, probs, &mut picks);
            if let Some(outcomes) = self.guarding(&picks, exposed_now) {
                decision.index = outcomes[0].index;
                decision.reason = Reason::Guard;
                decision.simulated_max_rho = outcomes[0].max_rho;
                decision.candidates = outcomes;
                decision.simulation_us = exposure_us + sim.elapsed().as_micros() as u64;
                return;
            }
        }
        self.finish_safe(current, decision, sim, exposure_us);
    }

    /// A grid not safe by rho (or no guard, with `simulate`): the policy's top-k candidates and
    /// doing nothing (and the remedies, on an exposed grid) are simulated and ranked, the rest of
    /// the legal table too when none is safe (`fallback_full_search`). Under the guard the best
    /// ranked one is taken (reason `Policy` when it is the argmax, `Guard` when not,
    /// `NoSafeAction` when every candidate ends the game); without it the argmax stays.
    fn decide_by_ranking(
        &mut self,
        obs: &Observation,
        decision: &mut Decision,
        choice: &PolicyChoice,
        aware: bool,
    ) {
        let sim = Instant::now();
        let (probs, argmax) = (&choice.probs, choice.argmax);
        let mut picks: Vec<(usize, f32)> = choice
            .order
            .iter()
            .take(self.opts.top_k.max(1))
            .map(|&k| (k, probs[k]))
            .collect();
        if !picks.iter().any(|(k, _)| *k == 0) {
            picks.push((0, probs.first().copied().unwrap_or(0.0)));
        }
        let exposed = if aware { self.exposure_of(obs) } else { 0 };
        self.last_critical |= exposed > 0;
        if exposed > 0 {
            self.add_remedies(obs, probs, &mut picks);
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
            take_best(decision, &outcomes, argmax);
        }
        if let Some(o) = outcomes.iter().find(|o| o.index == decision.index) {
            decision.simulated_max_rho = o.max_rho;
        }
        decision.candidates = outcomes;
    }

    /// A grid not safe by rho, under the planner: its search (`plan`: the whole legal table when
    /// the state is critical or no top-k candidate is safe, the survivors scored by their
    /// outages), and the best ranked candidate is taken (reason `Policy` when it is the argmax,
    /// `Guard` when not, `NoSafeAction` when every candidate ends the game).
    fn decide_by_planner(
        &mut self,
        obs: &Observation,
        current: f64,
        decision: &mut Decision,
        choice: &PolicyChoice,
        aware: bool,
    ) {
        let sim = Instant::now();
        let exposed_now = self.exposure_now(obs, aware);
        self.last_critical = self.is_critical(current, exposed_now);
        let mut outcomes = self.plan(obs, &choice.probs, &choice.order, true, self.last_critical);
        decision.simulation_us = sim.elapsed().as_micros() as u64;
        take_best(decision, &outcomes, choice.argmax);
        if let Some(o) = outcomes.iter().find(|o| o.index == decision.index) {
            decision.simulated_max_rho = o.max_rho;
        }
        outcomes.truncate(self.opts.top_k.max(1) + 1);
        decision.candidates = outcomes;
    }

    /// The greedy expert under the guard (`greedy_guard`): above `greedy_rho` every legal entry
    /// is simulated and ranked as the guard ranks (N-1 exposure of the best few under
    /// `attack_n1`); below it, on a grid exposed to an attack, the entry that keeps it safe with
    /// fewer exposed lines, else the best harmless reconnection or nothing.
    fn decide_greedy_guarded(&mut self, obs: &Observation, current: f64, decision: &mut Decision) {
        let sim = Instant::now();
        let aware = self.weighs_exposure();
        let all: Vec<(usize, f32)> = (0..self.table.len())
            .filter(|&k| self.mask[k])
            .map(|k| (k, 0.0))
            .collect();
        if current > self.opts.greedy_rho {
            let mut outcomes = self.simulate_all(&all);
            rank(&mut outcomes);
            if aware {
                self.simulate_outages(&mut outcomes, None);
            }
            match outcomes.first() {
                Some(best) if !best.game_over => {
                    decision.index = best.index;
                    decision.simulated_max_rho = best.max_rho;
                    decision.reason = Reason::Guard;
                }
                _ => decision.reason = Reason::NoSafeAction,
            }
            outcomes.truncate(self.opts.top_k.max(1));
            decision.candidates = outcomes;
            decision.simulation_us = sim.elapsed().as_micros() as u64;
            return;
        }
        let exposed_now = self.exposure_now(obs, aware);
        self.exposed_last = exposed_now > 0;
        if exposed_now > 0 {
            let picks: Vec<(usize, f32)> = all.into_iter().filter(|&(k, _)| k != 0).collect();
            if let Some(mut outcomes) = self.guarding(&picks, exposed_now) {
                decision.index = outcomes[0].index;
                decision.reason = Reason::Guard;
                decision.simulated_max_rho = outcomes[0].max_rho;
                outcomes.truncate(self.opts.top_k.max(1));
                decision.candidates = outcomes;
                decision.simulation_us = sim.elapsed().as_micros() as u64;
                return;
            }
        }
        self.finish_safe(current, decision, sim, 0);
        if decision.index == 0 {
            self.recover_reference(obs, current, decision, sim);
        }
    }

    /// The candidates `picks` simulated, ranked and weighed by their exposure to outages, best
    /// first, when the best one ends no game, stays below `safe_rho` and is less exposed than the
    /// grid now (`exposed_now`); `None` otherwise.
    fn guarding(&mut self, picks: &[(usize, f32)], exposed_now: u32) -> Option<Vec<Outcome>> {
        let mut outcomes = self.simulate_all(picks);
        rank(&mut outcomes);
        self.simulate_outages(&mut outcomes, Some(exposed_now));
        let best = outcomes.first()?;
        let guards =
            !best.game_over && best.max_rho < self.opts.safe_rho && best.exposed < exposed_now;
        guards.then_some(outcomes)
    }

    /// On a safe grid with nothing else to do (`decide_greedy_guarded`): merge a split substation
    /// back onto busbar 1 when the simulation keeps the grid safe, no more loaded than
    /// max(current, `safe_rho` − 0.1) and not exposed to an attack (`unexposed_merge`), the
    /// lowest simulated max rho first (the 2020 winners' "back to the reference topology").
    fn recover_reference(
        &mut self,
        obs: &Observation,
        current: f64,
        decision: &mut Decision,
        sim: Instant,
    ) {
        let picks = self.reference_merges(&obs.topo_vect);
        if picks.is_empty() {
            return;
        }
        let mut outcomes = self.simulate_all(&picks);
        rank(&mut outcomes);
        let bound = current.max(self.opts.safe_rho - 0.1);
        if let Some(best) = self.unexposed_merge(&outcomes, bound, false) {
            decision.index = best.index;
            decision.reason = Reason::Guard;
            decision.simulated_max_rho = best.max_rho;
            decision.candidates = outcomes;
        }
        decision.simulation_us = sim.elapsed().as_micros() as u64;
    }

    /// The end of a decision on a safe grid: do nothing, or the best harmless reconnection, or
    /// under the planner on a grid not exposed, the merge back to the reference topology.
    fn finish_safe(
        &mut self,
        current: f64,
        decision: &mut Decision,
        sim: Instant,
        earlier_simulation_us: u64,
    ) {
        decision.index = 0;
        decision.reason = Reason::Safe;
        if let Some(best) = self.best_reconnection(current) {
            decision.index = best.index;
            decision.reason = Reason::Reconnect;
            decision.simulated_max_rho = best.max_rho;
            decision.candidates.push(best);
        } else if !self.exposed_last
            && let Some(merge) = self.reference_recovery()
        {
            decision.index = merge.index;
            decision.reason = Reason::Guard;
            decision.simulated_max_rho = merge.max_rho;
            decision.candidates.push(merge);
        }
        decision.simulation_us = earlier_simulation_us + sim.elapsed().as_micros() as u64;
    }
}

/// The best ranked candidate becomes the decision: reason `Policy` when it is the policy's
/// `argmax`, `Guard` when not, `NoSafeAction` (the decision left as it is) when it ends the game.
fn take_best(decision: &mut Decision, ranked: &[Outcome], argmax: usize) {
    match ranked.first() {
        Some(best) if !best.game_over => {
            decision.index = best.index;
            decision.simulated_max_rho = best.max_rho;
            decision.reason = if best.index == argmax {
                Reason::Policy
            } else {
                Reason::Guard
            };
        }
        _ => decision.reason = Reason::NoSafeAction,
    }
}
