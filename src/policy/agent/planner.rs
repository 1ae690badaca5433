//! The planner (`agent.planner`): how a model's decision under the guard searches when it
//! matters. In a critical state (max rho above `critical_rho`, or the grid exposed to an attack on
//! one of its attackable lines) it simulates every legal action of the table, not only the
//! policy's top-k, and scores the candidates that survive without overload by their worst case
//! over the attackable lines' outages (one simulation per candidate × outage, each from the live
//! state on the environment's reused scratch copy, `Env::simulate_with_outage`), not only the
//! best four. In a normal state the top-k are simulated, and the whole table only when none of
//! them is safe. A search stops at its budget (`max_simulations`, counted as the distinct
//! simulations the decision asked for, and `max_ms`): the decision then takes the best candidate
//! scored so far and says so (`Reason::BudgetExhausted`). On a safe grid that is not exposed, a
//! split substation is merged back onto busbar 1 when the simulation says that does no harm
//! (`recover_reference`). With `ramp_margin_mw` > 0, a candidate whose simulated step balances the
//! generators with less than that to spare ranks after the others (`ranking::rank`). With
//! `lookahead_depth` > 1, a critical state's best candidates are
//! followed over the next steps (`lookahead`); with `wide_table`, the searches run over the
//! grid's wider planner's table (`env::stored_tables`). Contract: with `max_ms` not reached, the decisions are a pure function
//! of the telemetry (and of the decisions before, through the history ring), the same with and
//! without the speculation worker and the memory sidecar: held by `tests/agent_speculation.rs`.

use std::time::Instant;

use super::ranking::{Outcome, bounded_counts, rank};
use super::{Agent, Brain};
use crate::env::Observation;

/// `[agent.planner]` in the configuration (ranges checked by `Config::validate`).
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlannerOptions {
    /// Plan (under the guard, for a model; on by default). Off (`config/guard.toml`): the guard
    /// decides as without this section.
    pub enabled: bool,
    /// Above this max rho the state is critical (so is a grid exposed to an attack): the whole
    /// legal table is searched and every surviving candidate scored by its outages.
    pub critical_rho: f64,
    /// On a grid safe by rho, a candidate replaces doing nothing when it has fewer fatal outages,
    /// or as many and a worst case lower by more than this (in rho).
    pub preventive_margin: f64,
    /// Simulations one decision may ask for (distinct candidate and candidate × outage keys).
    pub max_simulations: usize,
    /// Milliseconds one decision's search may take (checked between simulations).
    pub max_ms: u64,
    /// On a safe grid not exposed to an attack, with nothing to reconnect: merge a split
    /// substation back onto busbar 1 when its simulation is no more loaded than doing nothing's
    /// and no more exposed to the attackable lines' outages.
    pub recover_reference: bool,
    /// Steps the look-ahead follows a critical state's best candidates over (`lookahead`): 1 is
    /// no look-ahead, the one-step search alone.
    pub lookahead_depth: usize,
    /// Candidates the look-ahead follows (the best of the one-step search), and the paths it
    /// keeps per candidate from one step to the next.
    pub beam_width: usize,
    /// Search the grid's stored planner's table (`data/tables/<grid>.planner.json`): the agents'
    /// table, whose entries keep their indexes (the policy's action space is unchanged), followed
    /// by more bus splits and redispatch steps, which only the searches simulate. A start-up
    /// error on a grid without one.
    pub wide_table: bool,
    /// A candidate whose simulated step balances the generators with fewer MW than this to
    /// spare before their ramps or limits ranks after the ones with more, just below overload
    /// (in `ranking::rank` only: the full-table escalation, the preventive comparison and the
    /// look-ahead's order do not weigh it): the simulation runs on the telemetry's forecast,
    /// and a forecast error that size can make the real step's balancing infeasible, a game
    /// over (0: off).
    pub ramp_margin_mw: f64,
}

impl Default for PlannerOptions {
    fn default() -> Self {
        PlannerOptions {
            enabled: true,
            critical_rho: 0.9,
            preventive_margin: 0.05,
            max_simulations: 2000,
            max_ms: 200,
            recover_reference: true,
            lookahead_depth: 1,
            beam_width: 3,
            wide_table: false,
            ramp_margin_mw: 0.0,
        }
    }
}

/// One decision's budget: when it started, how many simulations it had asked for then, and
/// whether a search stopped at the budget.
#[derive(Clone, Copy, Debug)]
pub(super) struct Budget {
    started: Instant,
    exhausted: bool,
    /// Simulations taken outside the decision's keyed ones (the look-ahead's steps).
    unkeyed: usize,
}

impl Budget {
    /// When a decision with this `max_ms` runs out of time.
    pub(super) fn deadline(&self, max_ms: u64) -> Instant {
        self.started + std::time::Duration::from_millis(max_ms)
    }
}

impl Default for Budget {
    fn default() -> Self {
        Budget {
            started: Instant::now(),
            exhausted: false,
            unkeyed: 0,
        }
    }
}

/// Simulations asked for between two checks of the time budget in a long list.
const TIME_CHECK_EVERY: usize = 16;

impl Agent {
    /// Whether the planner decides: a model under the guard with `agent.planner.enabled`.
    pub(super) fn planning(&self) -> bool {
        self.opts.guard && self.opts.planner.enabled && matches!(self.brain, Brain::Model(_))
    }

    /// The balancing margin candidates are ranked by: the planner's `ramp_margin_mw` while it
    /// decides, else 0 (no candidate is tight).
    pub(super) fn ramp_margin_mw(&self) -> f64 {
        if self.planning() {
            self.opts.planner.ramp_margin_mw
        } else {
            0.0
        }
    }

    /// Whether the decision has run past its `max_ms`.
    pub(super) fn out_of_time(&self) -> bool {
        Instant::now() >= self.budget.deadline(self.opts.planner.max_ms)
    }

    /// Start the current decision's budget.
    pub(super) fn start_budget(&mut self) {
        self.budget = Budget::default();
    }

    /// Whether a search of the current decision stopped at the budget.
    pub(super) fn budget_exhausted(&self) -> bool {
        self.budget.exhausted
    }

    /// How many of `wanted` more simulations the budget allows (all when the planner is off);
    /// fewer marks the decision's budget exhausted.
    pub(super) fn take_budget(&mut self, wanted: usize) -> usize {
        if !self.planning() || wanted == 0 {
            return wanted;
        }
        let left = if self.out_of_time() {
            0
        } else {
            self.simulations_left()
        };
        if left < wanted {
            self.budget.exhausted = true;
        }
        left.min(wanted)
    }

    /// Simulations the planner's budget still allows this decision (time apart).
    pub(super) fn simulations_left(&self) -> usize {
        self.opts
            .planner
            .max_simulations
            .saturating_sub(self.requested.len() + self.budget.unkeyed)
    }

    /// `take_budget` for simulations that have no key (the look-ahead's steps): those allowed
    /// are counted as taken.
    pub(super) fn take_unkeyed_budget(&mut self, wanted: usize) -> usize {
        let allowed = self.take_budget(wanted);
        self.budget.unkeyed += allowed;
        allowed
    }

    /// Whether the state is critical for the planner: max rho above `critical_rho`, or exposed.
    pub(super) fn is_critical(&self, current: f64, exposed_now: u32) -> bool {
        current > self.opts.planner.critical_rho || exposed_now > 0
    }

    /// Simulate `picks` (no outage) in order while the budget allows, checking the time between
    /// slices; the outcomes of those simulated.
    fn simulate_within_budget(&mut self, picks: &[(usize, f32)]) -> Vec<Outcome> {
        let mut outcomes = Vec::with_capacity(picks.len());
        let mut rest = picks;
        while !rest.is_empty() {
            let slice = &rest[..rest.len().min(TIME_CHECK_EVERY)];
            let allowed = self.take_budget(slice.len());
            outcomes.extend(self.simulate_all(&slice[..allowed]));
            if allowed < slice.len() {
                break;
            }
            rest = &rest[slice.len()..];
        }
        outcomes
    }

    /// The planner's search: the policy's top-k (with doing nothing when `with_nothing`) and the
    /// remedies of an exposed grid, the rest of the legal table too when `critical` or when none
    /// of them is safe, ranked; then, under `attack_n1`, the candidates that survive without
    /// overload scored by their outages (`score_worst_case`). Best first.
    pub(super) fn plan(
        &mut self,
        obs: &Observation,
        probs: &[f32],
        order: &[usize],
        with_nothing: bool,
        critical: bool,
    ) -> Vec<Outcome> {
        let mut picks: Vec<(usize, f32)> = order
            .iter()
            .filter(|&&k| with_nothing || k != 0)
            .take(self.opts.top_k.max(1))
            .map(|&k| (k, probs[k]))
            .collect();
        if with_nothing && !picks.iter().any(|(k, _)| *k == 0) {
            picks.push((0, probs.first().copied().unwrap_or(0.0)));
        }
        let aware = self.weighs_exposure();
        if aware && critical {
            self.add_remedies(obs, probs, &mut picks);
        }
        let mut outcomes = self.simulate_within_budget(&picks);
        rank(&mut outcomes);
        let unsafe_best = outcomes
            .first()
            .is_none_or(|b| b.game_over || b.max_rho >= self.opts.safe_rho);
        if critical || unsafe_best {
            let rest: Vec<(usize, f32)> = order
                .iter()
                .filter(|&&k| (with_nothing || k != 0) && !picks.iter().any(|(p, _)| *p == k))
                .map(|&k| (k, probs[k]))
                .collect();
            outcomes.extend(self.simulate_within_budget(&rest));
            rank(&mut outcomes);
        }
        if aware && self.opts.attack_n1 {
            self.score_worst_case(&mut outcomes);
        }
        if critical {
            self.look_ahead(&mut outcomes);
        }
        outcomes
    }

    /// Score the ranked candidates that survive without overload by their outages, in rank
    /// order: fatal outages (2 per game over, 1 per overload) and the worst max rho over them,
    /// each count stopped once its candidate cannot come first (`bounded_counts`), and rank them
    /// again. The worker scores candidates beside the decision thread (`start_shared_scan`):
    /// the same counts, only sooner. When the budget runs out, only the candidates scored
    /// before are ranked (ahead of the others, as they were).
    fn score_worst_case(&mut self, outcomes: &mut [Outcome]) {
        let shortlist = outcomes
            .iter()
            .take_while(|o| !o.game_over && o.max_rho < 1.0)
            .count();
        let indices: Vec<usize> = outcomes[..shortlist].iter().map(|o| o.index).collect();
        let mut worst = vec![0.0; shortlist];
        let mut scored = shortlist;
        let counts = bounded_counts(shortlist, None, |k, stop| {
            if scored < shortlist {
                return 0;
            }
            if k == 1 {
                self.start_shared_scan(&indices);
            }
            self.claim_rank(k, indices[k], stop);
            match self.outage_scan(indices[k], stop, true) {
                Some((fatal, w)) => {
                    worst[k] = w;
                    if stop.is_none_or(|s| fatal < s) {
                        self.record_complete_count(k, fatal);
                    }
                    fatal
                }
                None => {
                    scored = k;
                    0
                }
            }
        });
        self.end_shared_scan();
        for ((o, exposed), w) in outcomes[..scored].iter_mut().zip(counts).zip(worst) {
            o.exposed = exposed;
            o.worst_rho = w;
        }
        rank(&mut outcomes[..scored]);
    }

    /// On a safe grid: whether `best` should replace doing nothing (`nothing`, None when it was
    /// not simulated): it survives below `safe_rho`, and it is safer than doing nothing by the
    /// ranking's first keys, or as exposed with a worst case lower by `preventive_margin`.
    pub(super) fn preventive_gain(&self, best: &Outcome, nothing: Option<&Outcome>) -> bool {
        if best.index == 0 || best.game_over || best.max_rho >= self.opts.safe_rho {
            return false;
        }
        let Some(n) = nothing else { return true };
        let class = |o: &Outcome| (o.game_over, o.max_rho >= 1.0);
        if class(best) != class(n) {
            return class(best) < class(n);
        }
        best.exposed < n.exposed
            || (best.exposed == n.exposed
                && n.exposed > 0
                && best.worst_rho + self.opts.planner.preventive_margin < n.worst_rho)
    }

    /// `recover_reference`: on a safe grid not exposed to an attack, the merge of a split
    /// substation onto busbar 1 whose simulation is the least loaded, when it ends no game, is no
    /// more loaded than doing nothing, and (when the exposure is weighed) exposed to no outage.
    pub(super) fn reference_recovery(&mut self) -> Option<Outcome> {
        if !(self.planning() && self.opts.planner.recover_reference) {
            return None;
        }
        let picks = self.reference_merges(&self.env.observation().topo_vect);
        if picks.is_empty() {
            return None;
        }
        let mut with_nothing = picks.clone();
        with_nothing.push((0, 0.0));
        let mut outcomes = self.simulate_within_budget(&with_nothing);
        let nothing = outcomes.iter().position(|o| o.index == 0)?;
        let nothing = outcomes.swap_remove(nothing);
        if nothing.game_over {
            return None;
        }
        rank(&mut outcomes);
        self.unexposed_merge(&outcomes, nothing.max_rho, true)
    }

    /// The first of the ranked merges `ranked` (best first, stopping at the first that ends the
    /// game or is loaded above `bound`) that, when the exposure is weighed, leaves no attackable
    /// line exposed: topologically, or under `attack_n1` no simulated outage that overloads or
    /// ends the game. A merge back to the reference topology must not undo the split that the
    /// guard made to remove an exposure (it would split again at the next step). With
    /// `budgeted`, the outage simulations take from the planner's budget and None comes back
    /// when it runs out.
    pub(super) fn unexposed_merge(
        &mut self,
        ranked: &[Outcome],
        bound: f64,
        budgeted: bool,
    ) -> Option<Outcome> {
        let aware = self.weighs_exposure();
        for o in ranked {
            if o.game_over || o.max_rho > bound {
                break;
            }
            if !aware {
                return Some(o.clone());
            }
            if !self.opts.attack_n1 {
                if o.exposed == 0 {
                    return Some(o.clone());
                }
                continue;
            }
            match self.outage_scan(o.index, Some(1), budgeted) {
                Some((0, _)) => return Some(o.clone()),
                Some(_) => continue,
                None => return None,
            }
        }
        None
    }
}
