//! grid2op's redispatching (spec §3.3): target/actual dispatch bookkeeping and the balancing
//! problem. grid2op solves a weighted least-squares problem with SLSQP from a starting point x0;
//! here the same problem (separable weights, one sum constraint, bounds) is solved exactly by
//! bisection on the multiplier of the sum constraint, with the generators outside the objective
//! pulled towards x0 by a vanishing weight (what SLSQP does with them in practice).

use crate::grid::grid2op::GenCharacteristics;

#[derive(Debug, PartialEq)]
pub struct DispatchState {
    pub target: Vec<f64>,
    pub actual: Vec<f64>,
    pub already_modified: Vec<bool>,
    /// Chronic P of the previous step (new_p(t−1)).
    pub prev_new_p: Vec<f64>,
}

clone_reusing!(DispatchState {
    target,
    actual,
    already_modified,
    prev_new_p,
});

#[derive(Debug, PartialEq)]
pub enum DispatchOutcome {
    Ok,
    /// The target left [Pmin − Pmax, Pmax − Pmin]: the action is cancelled.
    InvalidTarget(String),
    /// No dispatch can balance the grid within ramps and limits: game over.
    Infeasible(String),
}

const TOL: f64 = 0.01;
const EPS_BOUND: f64 = 5e-5;

impl DispatchState {
    pub fn new(n_gen: usize) -> DispatchState {
        DispatchState {
            target: vec![0.0; n_gen],
            actual: vec![0.0; n_gen],
            already_modified: vec![false; n_gen],
            prev_new_p: vec![0.0; n_gen],
        }
    }

    /// Apply the agent's redispatch δ to the targets; an invalid target undoes the change.
    pub fn apply_action(&mut self, delta: &[f64], gens: &[GenCharacteristics]) -> DispatchOutcome {
        let saved = (self.target.clone(), self.already_modified.clone());
        for (g, &d) in delta.iter().enumerate() {
            if d == 0.0 {
                continue;
            }
            if self.already_modified[g] {
                self.target[g] += d;
            } else {
                self.target[g] = self.actual[g] + d;
                self.already_modified[g] = true;
            }
        }
        for (g, c) in gens.iter().enumerate() {
            let span = c.pmax_mw - c.pmin_mw;
            if self.target[g] > span || self.target[g] < -span {
                let msg = format!(
                    "target dispatch {} MW of generator {g} is outside [{}, {}]",
                    self.target[g], -span, span
                );
                self.target = saved.0;
                self.already_modified = saved.1;
                return DispatchOutcome::InvalidTarget(msg);
            }
        }
        DispatchOutcome::Ok
    }

    /// Update `actual` for this step's chronic setpoints `new_p`.
    pub fn balance(&mut self, new_p: &[f64], gens: &[GenCharacteristics]) -> DispatchOutcome {
        let n = new_p.len();
        let sum_actual: f64 = self.actual.iter().sum();
        let max_gap = (0..n)
            .map(|g| (self.actual[g] - self.target[g]).abs())
            .fold(0.0, f64::max);
        if sum_actual.abs() < TOL && max_gap < TOL {
            self.prev_new_p.copy_from_slice(new_p);
            return DispatchOutcome::Ok;
        }
        let incr: Vec<f64> = (0..n).map(|g| new_p[g] - self.prev_new_p[g]).collect();
        let dispatchable = |g: usize| gens[g].redispatchable();
        let participates = |g: usize| {
            dispatchable(g)
                && (new_p[g] > 0.0 || self.actual[g] != 0.0 || self.target[g] != self.actual[g])
        };
        let feasible = |set: &[usize]| {
            let s: f64 = set.iter().map(|&g| incr[g]).sum();
            let up: f64 = set
                .iter()
                .map(|&g| {
                    (gens[g].pmax_mw - (self.prev_new_p[g] + self.actual[g]))
                        .min(gens[g].max_ramp_up)
                })
                .sum();
            let down: f64 = set
                .iter()
                .map(|&g| {
                    (gens[g].pmin_mw - (self.prev_new_p[g] + self.actual[g]))
                        .max(-gens[g].max_ramp_down)
                })
                .sum();
            s <= up && s >= down
        };
        let mut set: Vec<usize> = (0..n).filter(|&g| participates(g)).collect();
        if !feasible(&set) {
            set = (0..n).filter(|&g| dispatchable(g)).collect();
            if !feasible(&set) {
                return DispatchOutcome::Infeasible(
                    "no redispatch balances the chronic ramps".into(),
                );
            }
        }
        if set.is_empty() {
            self.prev_new_p.copy_from_slice(new_p);
            return DispatchOutcome::Ok;
        }
        let lo: Vec<f64> = set
            .iter()
            .map(|&g| {
                (gens[g].pmin_mw - (new_p[g] + self.actual[g]))
                    .max(-gens[g].max_ramp_down - incr[g])
                    - EPS_BOUND
            })
            .collect();
        let hi: Vec<f64> = set
            .iter()
            .map(|&g| {
                (gens[g].pmax_mw - (new_p[g] + self.actual[g])).min(gens[g].max_ramp_up - incr[g])
                    + EPS_BOUND
            })
            .collect();
        if lo.iter().sum::<f64>() > 0.0
            || hi.iter().sum::<f64>() < 0.0
            || lo.iter().zip(&hi).any(|(l, h)| l > h)
        {
            return DispatchOutcome::Infeasible(
                "the balancing problem has no solution within ramps and limits".into(),
            );
        }
        // grid2op's objective: Σ over the steered generators (already modified; all participants
        // when none is) of w_i (x_i − (target_i − actual_i))², w_i ∝ 1/(ramp_up + ramp_down).
        // The others are free; SLSQP leaves them as close to its starting point x0 as the
        // constraints allow, modelled by a vanishing weight towards x0.
        let any_modified = set.iter().any(|&g| self.already_modified[g]);
        let steered: Vec<bool> = set
            .iter()
            .map(|&g| !any_modified || self.already_modified[g])
            .collect();
        let ramp_sum = |g: usize| gens[g].max_ramp_up + gens[g].max_ramp_down + 1e-4;
        let started: Vec<bool> = set
            .iter()
            .map(|&g| self.target[g] != 0.0 || self.already_modified[g])
            .collect();
        let mut x0: Vec<f64> = set
            .iter()
            .zip(&started)
            .map(|(&g, &s)| {
                if s {
                    self.target[g] - self.actual[g]
                } else {
                    0.0
                }
            })
            .collect();
        let total: f64 = x0.iter().sum();
        let free_weight: f64 = set
            .iter()
            .zip(&started)
            .filter(|(_, s)| !**s)
            .map(|(&g, _)| ramp_sum(g))
            .sum();
        if free_weight > 0.0 {
            for (k, (&g, &s)) in set.iter().zip(&started).enumerate() {
                if !s {
                    x0[k] = -total * ramp_sum(g) / free_weight;
                }
            }
        }
        let weights: Vec<f64> = set
            .iter()
            .zip(&steered)
            .map(|(&g, &s)| if s { 1.0 / ramp_sum(g) } else { 1e-9 })
            .collect();
        let aim: Vec<f64> = set
            .iter()
            .zip(&steered)
            .enumerate()
            .map(|(k, (&g, &s))| {
                if s {
                    self.target[g] - self.actual[g]
                } else {
                    x0[k]
                }
            })
            .collect();
        let x = weighted_projection(&aim, &weights, &lo, &hi);
        for (k, &g) in set.iter().enumerate() {
            self.actual[g] += x[k];
        }
        self.prev_new_p.copy_from_slice(new_p);
        DispatchOutcome::Ok
    }
}

/// argmin Σ c_i (x_i − z_i)² subject to Σx = 0 and lo ≤ x ≤ hi (assumed feasible):
/// x_i = clip(z_i − λ / c_i), with λ found by bisection.
fn weighted_projection(z: &[f64], c: &[f64], lo: &[f64], hi: &[f64]) -> Vec<f64> {
    let at = |lambda: f64| -> Vec<f64> {
        z.iter()
            .zip(c)
            .zip(lo.iter().zip(hi))
            .map(|((&zi, &ci), (&l, &h))| (zi - lambda / ci).clamp(l, h))
            .collect()
    };
    let span = z
        .iter()
        .chain(lo)
        .chain(hi)
        .fold(0.0f64, |m, v| m.max(v.abs()))
        * 2.0
        + 1.0;
    let c_max = c.iter().copied().fold(0.0f64, f64::max);
    let (mut a, mut b) = (-span * c_max, span * c_max);
    for _ in 0..300 {
        let mid = 0.5 * (a + b);
        if at(mid).iter().sum::<f64>() > 0.0 {
            a = mid;
        } else {
            b = mid;
        }
    }
    at(0.5 * (a + b))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn projection_respects_sum_and_bounds() {
        let x = weighted_projection(
            &[5.0, -2.0, -3.0],
            &[1.0, 1.0, 1.0],
            &[-10.0, -10.0, -10.0],
            &[4.90005, 10.0, 15.0],
        );
        assert!((x.iter().sum::<f64>()).abs() < 1e-9);
        assert!((x[0] - 4.90005).abs() < 1e-9);
        assert!(
            (x[1] + 1.950025).abs() < 1e-6 && (x[2] + 2.950025).abs() < 1e-6,
            "{x:?}"
        );
    }
}
