//! The decision path: a live observation in, a `Decision` out (`Agent::decide`). The embedded
//! environment is restored to the observed state and illegal actions masked; the baselines decide
//! here (`decide_here`); a model's decision takes one of three paths (`decide_with_model`).
//! Contract: the decision is the same whichever path's shortcuts are enabled (the sidecar alone on
//! a safe grid, the speculation worker); held by `tests/agent_speculation.rs`, and the closed loop
//! over iceoryx2 takes the decisions `eval` takes (`tests/node_daemon.rs`).

use std::time::Instant;

use super::ranking::{masked_softmax, rank};
use super::{Agent, AgentError, Brain, Decision};
use crate::env::Observation;
use crate::msgs::reason;
use crate::policy::simulation::max_rho;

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
}
