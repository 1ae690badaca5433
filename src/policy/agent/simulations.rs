//! Where the decision's simulations come from: the speculation worker of `policy::speculate`
//! when it has already run one, else this thread. A decision starts by handing the worker the
//! previous decision's simulations (`start_speculation`); its first simulation collects what the
//! worker finished (`collect_speculation`); a long list nobody has run yet is split between the
//! two threads (`share_with_worker`). The simulations asked for are remembered as the next
//! decision's speculation; a key asked for again in the same decision is answered from the
//! decision's memo (a simulation is a pure function of the live state and the key). Contract:
//! the decisions, and every simulation's result, are the same
//! with `parallel_simulation` on and off; only the time differs. Held by
//! `tests/agent_speculation.rs`.

use super::ranking::{Outcome, outcome_of};
use super::{Agent, Brain};
use crate::env::Observation;
use crate::policy::simulation::{SimKey, SimSummary, simulate_key};
use crate::policy::speculate::Speculator;

/// At most this many simulations are handed to the worker per decision (the guard's full-table
/// fallback asks for more than a policy evaluation lasts).
const MAX_SPECULATED: usize = 24;

/// Simulations still to run in one list from which the worker takes half (below this the
/// hand-off costs about what it saves).
const PARALLEL_BATCH_MIN: usize = 8;

impl Agent {
    /// Hand the worker the previous decision's simulations (do-nothing first), for a policy that
    /// simulates, when `parallel_simulation` is on and the machine has a second core.
    pub(super) fn start_speculation(&mut self, obs: &Observation, forecast: Option<[&[f64]; 4]>) {
        self.speculated.clear();
        self.memo.clear();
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
    pub(super) fn simulation(&mut self, key: SimKey) -> SimSummary {
        if !self.requested.contains(&key) {
            self.requested.push(key);
        }
        self.collect_speculation();
        self.simulation_counts.run += 1;
        if let Some((_, found)) = self.speculated.iter().find(|(k, _)| *k == key) {
            self.simulation_counts.speculated += 1;
            return found.clone();
        }
        if let Some(found) = self.memo.get(&key) {
            return found.clone();
        }
        let weigh = self.weighs_exposure() && key.outage.is_none();
        let exposure = weigh.then_some((&mut self.exposure, self.attackable.as_slice()));
        let summary = simulate_key(&mut self.env, &self.table.actions, key, exposure);
        self.memo.insert(key, summary.clone());
        summary
    }

    pub(super) fn simulate_all(&mut self, picks: &[(usize, f32)]) -> Vec<Outcome> {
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
            if !missing.contains(&k)
                && !self.memo.contains_key(&k)
                && !self.speculated.iter().any(|(s, _)| *s == k)
            {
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
}
