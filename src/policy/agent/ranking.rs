//! Candidate ranking: what a simulated candidate scores (`Outcome`, from its `SimSummary`), the
//! order the guard takes them in (`rank`: no game over, then no overload, then no balancing tight
//! on ramps, then the fewest exposed attackable lines, then the lowest simulated max rho, then
//! the policy's preference), the policy's probabilities over the legal actions
//! (`masked_softmax`), and the attack exposure the ranking weighs: the topological check of
//! `policy::exposure`, or under `attack_n1` the simulated loss of each attackable line, counted
//! only as far as a candidate can still come first (`simulate_outages`, `bounded_counts`). The
//! candidates that can remove an exposure (`add_remedies`) and the best harmless reconnection
//! (`best_reconnection`) are chosen here too.
//! Contract: a stopped count ranks the same candidate first as a full count, held by the unit
//! test `stopped_exposure_counts_rank_the_same_candidate_first` below; the exposure check itself
//! by `tests/policy_exposure.rs`.

use super::{Agent, Brain};
use crate::env::Observation;
use crate::env::action_table::TableAction;
use crate::policy::simulation::{SimKey, SimSummary, outage_applies, outage_hit};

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
    /// The planner's worst case: the highest max rho over the simulated outages of the attackable
    /// lines (`f64::INFINITY` when one ends the game); 0 when they were not scored this way.
    pub worst_rho: f64,
    /// The predicted step balanced its generators with less than the planner's
    /// `ramp_margin_mw` to spare: an error in the forecast it was simulated on may make the real
    /// step's balancing infeasible (grid2op's ImpossibleRedispatching, a game over).
    pub ramp_tight: bool,
    pub exception: String,
}

/// A candidate's outcome from its simulation; `ramp_margin_mw` > 0 marks the ones whose balancing
/// had less than that to spare (0: none).
pub(super) fn outcome_of(
    index: usize,
    probability: f32,
    sim: SimSummary,
    ramp_margin_mw: f64,
) -> Outcome {
    match sim {
        SimSummary::Done {
            max_rho,
            illegal,
            ambiguous,
            mut exception,
            exposed,
            ramp_slack_mw,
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
                worst_rho: 0.0,
                ramp_tight: ramp_slack_mw.is_some_and(|s| s < ramp_margin_mw),
                exception,
            }
        }
        SimSummary::Failed(e) => Outcome {
            index,
            probability,
            max_rho: f64::INFINITY,
            game_over: true,
            exposed: 0,
            worst_rho: 0.0,
            ramp_tight: false,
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

/// Candidates (best ranked first) whose attacks are simulated under `attack_n1`.
const N1_SHORTLIST: usize = 4;

/// Safest first: no game over, then no overload (max rho below 1), then a balancing not tight on
/// ramps (the planner's `ramp_margin_mw`; none is tight without it), then the fewest exposed
/// attackable lines, then the lowest worst case over their outages (the planner's; 0 for all
/// candidates otherwise), then lowest simulated max rho, then the policy's preference.
pub(super) fn rank(outcomes: &mut [Outcome]) {
    outcomes.sort_by(|a, b| {
        a.game_over
            .cmp(&b.game_over)
            .then((a.max_rho >= 1.0).cmp(&(b.max_rho >= 1.0)))
            .then(a.ramp_tight.cmp(&b.ramp_tight))
            .then(a.exposed.cmp(&b.exposed))
            .then(a.worst_rho.total_cmp(&b.worst_rho))
            .then(a.max_rho.total_cmp(&b.max_rho))
            .then(b.probability.total_cmp(&a.probability))
            .then(a.index.cmp(&b.index))
    });
}

/// The exposure counts of `n` candidates in turn, each stopped (`count(k, stop)` may return any
/// value in [stop, its full count] once it reaches `stop`) where it can no longer have the lowest
/// count: at `ceiling`, or one above the lowest full count so far (a tie may still win on the
/// ranking's later keys). Every candidate whose full count is the lowest, and below `ceiling`,
/// is counted in full, and every other one ends above that lowest count.
pub(super) fn bounded_counts(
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

impl Agent {
    /// The legal table actions that `keep` accepts, as candidates without a probability.
    pub(super) fn masked_picks(&self, keep: impl Fn(&TableAction) -> bool) -> Vec<(usize, f32)> {
        self.table
            .table
            .actions
            .iter()
            .enumerate()
            .filter(|(k, a)| self.mask[*k] && keep(a))
            .map(|(k, _)| (k, 0.0))
            .collect()
    }

    /// The legal merges of a split substation back onto busbar 1: the actions setting every
    /// element of a substation that has one on busbar 2 in `topo_vect` to busbar 1.
    pub(super) fn reference_merges(&self, topo_vect: &[i32]) -> Vec<(usize, f32)> {
        let layout = &self.env.layout;
        self.masked_picks(|a| {
            matches!(a, TableAction::SetSubstation { sub, buses }
                if buses.iter().all(|&b| b == 1)
                    && layout.sub_positions(*sub).any(|p| topo_vect.get(p).copied() == Some(2)))
        })
    }

    /// The legal reconnection whose simulation gives the lowest max rho, if it keeps the grid
    /// below max(current, safe_rho) and does not end the game.
    pub(super) fn best_reconnection(&mut self, current: f64) -> Option<Outcome> {
        let picks = self.masked_picks(|a| matches!(a, TableAction::Reconnect { .. }));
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

    /// Whether the guard weighs attack exposure: a policy (or the greedy expert with
    /// `greedy_guard`) under the guard with `attack_aware` and lines to attack (the other
    /// baselines rank by max rho alone).
    pub(super) fn weighs_exposure(&self) -> bool {
        self.opts.guard
            && self.opts.attack_aware
            && !self.attackable.is_empty()
            && match self.brain {
                Brain::Model(_) => true,
                Brain::Greedy => self.opts.greedy_guard,
                _ => false,
            }
    }

    /// How exposed the live grid is to one attack if nothing is done (0 when not weighed).
    pub(super) fn exposure_now(&mut self, obs: &Observation, aware: bool) -> u32 {
        match (aware, self.opts.attack_n1) {
            (false, _) => 0,
            (true, true) => self.simulated_exposure(0, None),
            (true, false) => self.exposure_of(obs),
        }
    }

    /// Attackable lines exposed in `obs`, when the guard weighs exposure (else 0).
    pub(super) fn exposure_of(&mut self, obs: &Observation) -> u32 {
        if !self.weighs_exposure() {
            return 0;
        }
        self.exposure.count(&self.env.layout, obs, &self.attackable)
    }

    /// The simulated exposure of table action `index` to the loss of each attackable line
    /// connected now or reconnected by the action, in the same step: 2 per game over, 1 per
    /// overload (see `attack_n1`). Doing nothing reconnects nothing, so a reconnection or a
    /// re-merge that brings a line back is also scored against losing it again.
    /// With `stop_at`, the count stops once it reaches that value (the caller needs no more than
    /// "at least `stop_at`"); the lines that were fatal when doing nothing are simulated first,
    /// as they are the likeliest to be fatal again.
    fn simulated_exposure(&mut self, index: usize, stop_at: Option<u32>) -> u32 {
        self.outage_scan(index, stop_at, false)
            .map_or(0, |(fatal, _)| fatal)
    }

    /// The attackable lines in the order an outage scan simulates them: those connected now and
    /// fatal when doing nothing was last counted in full first, then the other connected ones,
    /// then those disconnected now (simulated only for a candidate that reconnects them:
    /// `outage_applies`).
    pub(super) fn outage_order(&self) -> Vec<usize> {
        let connected = |l: &usize| {
            self.env
                .observation()
                .line_status
                .get(*l)
                .copied()
                .unwrap_or(false)
        };
        let fatal_before = |l: &usize| self.fatal_last.contains(l);
        let mut order: Vec<usize> = self
            .attackable
            .iter()
            .copied()
            .filter(|l| fatal_before(l) && connected(l))
            .collect();
        order.extend(
            self.attackable
                .iter()
                .copied()
                .filter(|l| !fatal_before(l) && connected(l)),
        );
        order.extend(self.attackable.iter().copied().filter(|l| !connected(l)));
        order
    }

    /// `simulated_exposure`, and the worst case of the outages simulated (the highest max rho,
    /// infinite for a game over). With `budgeted`, each simulation takes one from the planner's
    /// budget, and the scan gives None when the budget runs out before it is complete.
    pub(super) fn outage_scan(
        &mut self,
        index: usize,
        stop_at: Option<u32>,
        budgeted: bool,
    ) -> Option<(u32, f64)> {
        // Only an exact count of doing nothing sets the order of the next counts.
        let record = index == 0 && stop_at.is_none();
        let mut fatal_lines = Vec::new();
        let mut fatal = 0;
        let mut worst: f64 = 0.0;
        let action = self.table.actions.get(index);
        let lines: Vec<usize> = (self.outage_order().into_iter())
            .filter(|&line| action.is_none_or(|a| outage_applies(&self.env, a, line)))
            .collect();
        for line in lines {
            if stop_at.is_some_and(|s| fatal >= s) {
                break;
            }
            let key = SimKey {
                index,
                outage: Some(line),
            };
            if budgeted && self.take_budget(1) == 0 {
                return None;
            }
            let (hit, rho) = outage_hit(&self.simulation(key));
            worst = worst.max(rho);
            fatal += hit;
            if record && hit > 0 {
                fatal_lines.push(line);
            }
        }
        if record {
            self.fatal_last = fatal_lines;
        }
        Some((fatal, worst))
    }

    /// With `attack_n1`: replace the topological exposure of the best few ranked candidates that
    /// survive without overload by their simulated fatal attacks, and rank again. A count stops
    /// once its candidate can no longer come first: at `ceiling` (a decision that takes a
    /// candidate only below it) or one above the lowest count so far (a tie may still win on max
    /// rho). The candidates with the lowest exposure are thus counted in full and ranked exactly
    /// as with every count complete: the same one comes first.
    pub(super) fn simulate_outages(&mut self, outcomes: &mut [Outcome], ceiling: Option<u32>) {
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
    pub(super) fn add_remedies(
        &self,
        obs: &Observation,
        probs: &[f32],
        picks: &mut Vec<(usize, f32)>,
    ) {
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
            worst_rho: 0.0,
            ramp_tight: false,
            exception: String::new(),
        }
    }

    /// A balancing tight on ramps comes after a safe one, however low its rho and exposure, and
    /// before an overload; only a positive margin marks a simulated slack as tight.
    #[test]
    fn tight_ramps_rank_between_safe_and_overloaded() {
        let tight = Outcome {
            ramp_tight: true,
            ..outcome(1, 0, 0.2)
        };
        let mut outcomes = vec![outcome(2, 0, 1.2), tight, outcome(3, 3, 0.95)];
        rank(&mut outcomes);
        let order: Vec<usize> = outcomes.iter().map(|o| o.index).collect();
        assert_eq!(order, [3, 1, 2]);
        let done = |slack| SimSummary::Done {
            max_rho: Some(0.5),
            illegal: false,
            ambiguous: false,
            exception: String::new(),
            exposed: 0,
            ramp_slack_mw: slack,
        };
        assert!(outcome_of(0, 0.0, done(Some(19.9)), 20.0).ramp_tight);
        assert!(!outcome_of(0, 0.0, done(Some(20.0)), 20.0).ramp_tight);
        assert!(!outcome_of(0, 0.0, done(None), 20.0).ramp_tight);
        assert!(!outcome_of(0, 0.0, done(Some(0.0)), 0.0).ramp_tight);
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
