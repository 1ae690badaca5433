//! Where the decision's simulations come from: the speculation worker of `policy::speculate`
//! when it has already run one, else this thread. A decision starts by handing the worker the
//! previous decision's simulations (`start_speculation`); its first simulation collects what the
//! worker finished (`collect_speculation`); a long list nobody has run yet is split between the
//! two threads (`share_with_worker`). The simulations asked for are remembered as the next
//! decision's speculation; a key asked for again in the same decision is answered from the
//! decision's memo (a simulation is a pure function of the live state and the key). The
//! planner's worst-case scoring is shared by candidate (`start_shared_scan`, `claim_rank`,
//! `end_shared_scan`; see `policy::speculate`). Contract:
//! the decisions, and every simulation's result, are the same
//! with `parallel_simulation` on and off; only the time differs. Held by
//! `tests/agent_speculation.rs`.

use super::ranking::{Outcome, outcome_of};
use super::{Agent, Brain};
use crate::env::Observation;
use crate::policy::simulation::{SimKey, SimSummary, simulate_key};
use crate::policy::speculate::{ResultsDropped, ScanEvent, ScanShared, Speculator};
use std::sync::Arc;

/// At most this many simulations are handed to the worker per decision (the guard's full-table
/// fallback asks for more than a policy evaluation lasts).
const MAX_SPECULATED: usize = 24;

/// Simulations still to run in one list from which the worker takes half (below this the
/// hand-off costs about what it saves).
const PARALLEL_BATCH_MIN: usize = 8;

/// While the decision thread waits for the worker's scan of a rank, it scans the next unclaimed
/// rank itself only when that rank is at most this many past the awaited one (further ahead,
/// the work may fall past the budget's end).
const SCAN_AHEAD: usize = 2;

/// A worst-case scoring shared with the worker: what the two threads share, the ranks whose
/// shared scan is over (the worker's, and those this thread scanned ahead), and the candidate the
/// decision thread is scoring when it was claimed before (its rank and table index). The scan
/// job runs while the speculator has a job to receive (`Speculator::job_running`).
pub(super) struct SharedScan {
    shared: Arc<ScanShared>,
    scanned: std::collections::HashSet<usize>,
    claimed: Option<(usize, usize)>,
}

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
                self.speculated = s.collect().into_iter().collect();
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
        if key.outage.is_some() {
            self.await_scanned(key);
        }
        if let Some(found) = self.speculated.get(&key) {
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
                outcome_of(index, probability, summary, self.ramp_margin_mw())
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
                && !self.speculated.contains_key(&k)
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

    /// Share the worst-case scoring of `candidates` (table indices in rank order) with the
    /// worker from rank 2 on, the decision thread scoring rank 1 next (rank 0, scored first,
    /// may reorder the outages: `outage_order`). Needs the worker, more than two candidates and
    /// a budget left; otherwise the decision thread scores alone.
    pub(super) fn start_shared_scan(&mut self, candidates: &[usize]) {
        if !self.opts.parallel_simulation || candidates.len() <= 2 || self.shared_scan.is_some() {
            return;
        }
        let left = self.simulations_left();
        let outages = self.outage_order();
        if left == 0 || outages.is_empty() {
            return;
        }
        self.collect_speculation();
        let Some(s) = self.speculator.as_mut() else {
            return;
        };
        if let Some(shared) = s.start_scan(candidates.to_vec(), outages, 2, left) {
            self.shared_scan = Some(SharedScan {
                shared,
                scanned: std::collections::HashSet::new(),
                claimed: None,
            });
        }
    }

    /// The decision thread starts scoring rank `rank` (table index `index`, its count stopped
    /// at `stop`): publish the stop, and claim the rank, or note that it was claimed before (by
    /// the worker, or by this thread scanning ahead): its outages are then awaited
    /// (`await_scanned`).
    pub(super) fn claim_rank(&mut self, rank: usize, index: usize, stop: Option<u32>) {
        if let Some(scan) = self.shared_scan.as_mut() {
            scan.shared.record_decided_stop(stop);
            scan.claimed = scan.shared.claimed_before(rank).then_some((rank, index));
        }
    }

    /// Rank `rank`'s complete fatal count, counted on the decision thread, for the worker's
    /// stopping rule.
    pub(super) fn record_complete_count(&self, rank: usize, fatal: u32) {
        if let Some(scan) = &self.shared_scan {
            scan.shared.record_complete(rank, fatal);
        }
    }

    /// Stop the shared scoring: the worker stops after its simulation under way, and what it
    /// sent lands among the decision's speculated simulations.
    pub(super) fn end_shared_scan(&mut self) {
        if self.shared_scan.take().is_none() {
            return;
        }
        if let Some(s) = self.speculator.as_mut() {
            let done = s.collect();
            self.simulation_counts.outages_by_worker += done.len() as u64;
            self.speculated.extend(done);
        }
    }

    /// During a shared scoring: take what the worker sent; for an outage of a candidate claimed
    /// before and not yet scanned, scan the next unclaimed candidate here meanwhile (its results
    /// in the decision's memo) while it is at most `SCAN_AHEAD` ranks past the awaited one, else
    /// wait for the worker, until the outage is simulated or the candidate's scan is over (the
    /// caller then simulates what is missing).
    fn await_scanned(&mut self, key: SimKey) {
        loop {
            self.take_scan_events(false);
            let Some(scan) = self.shared_scan.as_ref() else {
                return;
            };
            let awaited = scan.claimed.filter(|&(rank, index)| {
                index == key.index
                    && !scan.scanned.contains(&rank)
                    && !self.speculated.contains_key(&key)
                    && !self.memo.contains_key(&key)
            });
            let Some((rank, _)) = awaited else {
                return;
            };
            if !self
                .speculator
                .as_ref()
                .is_some_and(Speculator::job_running)
            {
                return;
            }
            if scan.shared.next_unclaimed() <= rank + SCAN_AHEAD && self.scan_ahead() {
                continue;
            }
            self.take_scan_events(true);
        }
    }

    /// Scan the next unclaimed candidate of the shared scoring here, its results in the memo:
    /// false when every rank is claimed.
    fn scan_ahead(&mut self) -> bool {
        let Some(scan) = self.shared_scan.as_ref() else {
            return false;
        };
        let shared = Arc::clone(&scan.shared);
        let mut left = self.simulations_left();
        let deadline = self.budget.deadline(self.opts.planner.max_ms);
        let timed_out = || std::time::Instant::now() >= deadline;
        let memo = &mut self.memo;
        let ahead = &mut self.simulation_counts.outages_ahead;
        let mut keep = |k, summary| {
            *ahead += 1;
            memo.insert(k, summary);
            Ok::<(), ResultsDropped>(())
        };
        let claimed = shared
            .scan_next(
                &mut self.env,
                &self.table.actions,
                &timed_out,
                &mut left,
                &mut keep,
            )
            .ok()
            .flatten();
        match (claimed, self.shared_scan.as_mut()) {
            (Some(rank), Some(scan)) => {
                scan.scanned.insert(rank);
                true
            }
            _ => false,
        }
    }

    /// Take the worker's scan events: all that have arrived, or (`block`) at least one.
    fn take_scan_events(&mut self, block: bool) {
        let mut block = block;
        loop {
            let (Some(scan), Some(s)) = (self.shared_scan.as_mut(), self.speculator.as_mut())
            else {
                return;
            };
            match s.next_scan_event(block) {
                ScanEvent::Outage(k, summary) => {
                    self.simulation_counts.outages_by_worker += 1;
                    self.speculated.insert(k, summary);
                }
                ScanEvent::CandidateScanned(rank) => {
                    scan.scanned.insert(rank);
                }
                ScanEvent::Finished | ScanEvent::Pending => return,
            }
            block = false;
        }
    }
}
