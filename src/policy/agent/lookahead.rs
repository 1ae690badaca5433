//! The planner's look-ahead across the attack window (`agent.planner.lookahead_depth` > 1): in a
//! critical state, the best `beam_width` candidates of the one-step search (`Agent::plan`) are
//! each followed for `lookahead_depth` steps (`Env::lookahead_step`) and re-ordered by what the
//! best path after them reaches: the steps it survives, then the steps it ends overloaded (a
//! line overloaded 3 steps running trips). A tie keeps the one-step order, so the look-ahead
//! changes a decision only where it sees a game over or an overload that the first step does
//! not. It runs while an attackable line is under attack (out, with a status cooldown in the
//! telemetry): each path keeps that line out for the rest of the attack (its cooldown), as the
//! environment does. (Also following, on a grid not yet attacked, each candidate's worst outage
//! over its steps was measured worse: docs/RESULTS.md.) The steps after the first follow up with
//! doing nothing, the candidates themselves or a reconnection, and keep the `beam_width` best
//! paths per candidate. Injections: the first step's are the telemetry's forecast (its one
//! horizon), held for the steps after it (`Env::lookahead_step`); without forecasts, the
//! observed ones. Every step takes one simulation from the planner's budget; a look-ahead cut by
//! the budget ranks only the candidates it finished. The steps run on the decision thread from
//! the live state alone, so the decisions stay a pure function of the telemetry (held by
//! `tests/agent_speculation.rs`). The paths have no adversary: an attack that its opponent
//! re-applies every step (idf 2023's, status cooldown 1) is not kept on a line that a follow-up
//! reconnects, unlike the one-step scans (`Env::simulate_with_outage`).

use std::cmp::Ordering;

use super::Agent;
use super::ranking::Outcome;
use crate::env::action_table::TableAction;
use crate::env::{Env, EnvError, StepResult};
use crate::policy::simulation::max_rho;

/// Where one path of the look-ahead got to.
#[derive(Clone, Copy, Debug, PartialEq)]
struct PathScore {
    /// Steps stepped without a game over.
    survived: usize,
    /// Of those, the steps that ended with a line overloaded.
    overloaded: usize,
    /// Max rho after the last step survived.
    last_rho: f64,
    /// Whether its last step ended the game (the path goes no further).
    over: bool,
}

impl PathScore {
    const START: PathScore = PathScore {
        survived: 0,
        overloaded: 0,
        last_rho: 0.0,
        over: false,
    };

    /// The path one step further, to the step's result.
    fn then(self, result: &StepResult) -> PathScore {
        match &result.obs {
            Some(obs) => {
                let rho = max_rho(obs);
                PathScore {
                    survived: self.survived + 1,
                    overloaded: self.overloaded + usize::from(rho >= 1.0),
                    last_rho: rho,
                    over: false,
                }
            }
            _ => PathScore { over: true, ..self },
        }
    }

    /// What a candidate is chosen by: more steps survived, then fewer overloaded.
    fn choice(&self, other: &PathScore) -> Ordering {
        other
            .survived
            .cmp(&self.survived)
            .then(self.overloaded.cmp(&other.overloaded))
    }

    /// Which paths the beam keeps: `choice`, then the lower last max rho.
    fn beam(&self, other: &PathScore) -> Ordering {
        self.choice(other)
            .then(self.last_rho.total_cmp(&other.last_rho))
    }
}

/// The look-ahead's scratch environments, kept between decisions (each step copies a state into
/// one, without allocating once they exist): the paths of the current step and of the next.
#[derive(Default)]
pub(super) struct LookaheadScratch {
    paths: Vec<Option<Box<Env>>>,
    next: Vec<Option<Box<Env>>>,
}

/// Grow `pool` to at least `n` slots.
fn slots(pool: &mut Vec<Option<Box<Env>>>, n: usize) {
    if pool.len() < n {
        pool.resize_with(n, || None);
    }
}

impl Agent {
    /// Re-order the best `beam_width` surviving candidates of a critical state's ranked search
    /// (`outcomes`, best first) by their look-ahead (module doc); nothing when
    /// `lookahead_depth` is 1, no attack is in force, or fewer than two candidates survive.
    pub(super) fn look_ahead(&mut self, outcomes: &mut [Outcome]) {
        let (depth, width) = (
            self.opts.planner.lookahead_depth,
            self.opts.planner.beam_width,
        );
        if !self.planning() || depth < 2 || width < 2 {
            return;
        }
        let firsts = outcomes
            .iter()
            .take(width)
            .take_while(|o| !o.game_over)
            .count();
        if firsts < 2 {
            return;
        }
        let obs = self.env.observation();
        let under_attack = self.attackable.iter().any(|&l| {
            !obs.line_status.get(l).copied().unwrap_or(true)
                && obs.time_before_cooldown_line.get(l).copied().unwrap_or(0) > 0
        });
        if !under_attack {
            return;
        }
        let mut follow_ups: Vec<usize> = vec![0];
        for o in &outcomes[..firsts] {
            if !follow_ups.contains(&o.index) {
                follow_ups.push(o.index);
            }
        }
        for (k, a) in self.table.table.actions.iter().enumerate() {
            if self.mask[k]
                && matches!(a, TableAction::Reconnect { .. })
                && !follow_ups.contains(&k)
            {
                follow_ups.push(k);
            }
        }
        let mut scored: Vec<(Outcome, PathScore)> = Vec::with_capacity(firsts);
        for o in &outcomes[..firsts] {
            match self.best_path(o.index, &follow_ups) {
                Some(score) => scored.push((o.clone(), score)),
                None => break,
            }
        }
        if scored.len() < 2 {
            return;
        }
        // A stable sort: candidates the look-ahead cannot tell apart keep the one-step order.
        scored.sort_by(|a, b| a.1.choice(&b.1));
        for (slot, (o, _)) in outcomes.iter_mut().zip(scored) {
            *slot = o;
        }
    }

    /// The best path after table action `first`: each step follows every kept path with each of
    /// `follow_ups` and keeps the `beam_width` best. None when the budget runs out before the
    /// last step.
    fn best_path(&mut self, first: usize, follow_ups: &[usize]) -> Option<PathScore> {
        let (depth, width) = (
            self.opts.planner.lookahead_depth,
            self.opts.planner.beam_width,
        );
        if self.take_unkeyed_budget(1) == 0 {
            return None;
        }
        self.simulation_counts.lookahead += 1;
        let action = self.table.actions.get(first)?;
        slots(&mut self.lookahead.paths, 1);
        let result = self
            .env
            .lookahead_step(&mut self.lookahead.paths[0], action);
        let mut best = match &result {
            Ok(r) => PathScore::START.then(r),
            Err(_) => PathScore {
                over: true,
                ..PathScore::START
            },
        };
        recycle(&mut self.lookahead.paths[0], result);
        let mut kept: Vec<(usize, PathScore)> = vec![(0, best)];
        for _ in 1..depth {
            kept.retain(|(_, s)| !s.over);
            if kept.is_empty() {
                break;
            }
            let wanted = kept.len() * follow_ups.len();
            if self.take_unkeyed_budget(wanted) < wanted {
                return None;
            }
            self.simulation_counts.lookahead += wanted as u64;
            let scratch = &mut self.lookahead;
            slots(&mut scratch.next, wanted);
            let mut grown: Vec<(usize, PathScore)> = Vec::with_capacity(wanted);
            for &(from, score) in &kept {
                let Some(parent) = scratch.paths[from].as_deref() else {
                    continue;
                };
                for &k in follow_ups {
                    let Some(action) = self.table.actions.get(k) else {
                        continue;
                    };
                    let slot = grown.len();
                    let result = parent.lookahead_step(&mut scratch.next[slot], action);
                    let next = match &result {
                        Ok(r) => score.then(r),
                        Err(_) => PathScore {
                            over: true,
                            ..score
                        },
                    };
                    recycle(&mut scratch.next[slot], result);
                    grown.push((slot, next));
                }
            }
            grown.sort_by(|a, b| a.1.beam(&b.1));
            grown.truncate(width);
            std::mem::swap(&mut scratch.paths, &mut scratch.next);
            kept = grown;
            if let Some((_, s)) = kept.first()
                && s.beam(&best) == Ordering::Less
            {
                best = *s;
            }
        }
        Some(best)
    }
}

/// Hand a step's observation back to the environment that made it (its allocations are reused).
fn recycle(env: &mut Option<Box<Env>>, result: Result<StepResult, EnvError>) {
    if let (Some(env), Ok(r)) = (env.as_mut(), result) {
        env.recycle(r);
    }
}
