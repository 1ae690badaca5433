//! grid2op 1.12.6's `DefaultRedispatchSolver.solve` (Environment/dispatch/
//! defaultRedispatchSolver.py): the problem it hands to scipy's SLSQP for the participating
//! generators, with its float32 casts (grid2op's state is float32, the solver works in
//! float64), its scaling (`scale_x`, `scale_objective` rounded to 4 decimals), its starting
//! point x0, and its fallback when SLSQP reports a failure (the constraints met within
//! `tol_poly` are accepted). The SLSQP itself is `crate::env::slsqp`.

use crate::env::slsqp::{self, LinearRow, Problem, SlsqpResult};

/// grid2op's `epsilon_poly` and `tol_poly` defaults, as float32.
pub const EPSILON_POLY: f32 = 1e-4;
pub const TOL_POLY: f32 = 1e-2;

/// The problem in grid2op's scaled variables, as `minimize` receives it.
#[derive(Debug, Clone, PartialEq)]
pub struct SplitProblem {
    /// Objective weight of each participating generator (normalised to sum 1).
    pub weights: Vec<f64>,
    /// Generators in the objective (`already_modified_gen_me`).
    pub steered: Vec<bool>,
    /// Target of each steered generator, in order (`target_vals_me_optim`).
    pub targets: Vec<f64>,
    pub scale_objective: f64,
    /// Σx must equal this (`power_to_compensate / scale_x`).
    pub total: f64,
    /// The box constraint's bounds (`(min_disp − ε/2) / scale_x`, `(max_disp + ε/2) / scale_x`).
    pub lo: Vec<f64>,
    pub hi: Vec<f64>,
    pub x0: Vec<f64>,
    pub ftol: f64,
}

/// numpy's pairwise sum of a float64 array (`np.sum`: 8 accumulators per block of ≤ 128).
pub fn numpy_sum(a: &[f64]) -> f64 {
    let n = a.len();
    if n < 8 {
        let mut res = 0.0;
        for &v in a {
            res += v;
        }
        res
    } else if n <= 128 {
        let mut r = [0.0f64; 8];
        r.copy_from_slice(&a[..8]);
        let full = n - n % 8;
        for i in (8..full).step_by(8) {
            for (k, rk) in r.iter_mut().enumerate() {
                *rk += a[i + k];
            }
        }
        let mut res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
        for &v in &a[full..] {
            res += v;
        }
        res
    } else {
        let mut half = n / 2;
        half -= half % 8;
        numpy_sum(&a[..half]) + numpy_sum(&a[half..])
    }
}

impl SplitProblem {
    fn objective(&self, x: &[f64]) -> f64 {
        let terms: Vec<f64> = x
            .iter()
            .zip(&self.weights)
            .zip(&self.steered)
            .filter(|(_, s)| **s)
            .zip(&self.targets)
            .map(|((xw, _), t)| {
                let q = (xw.0 - t) * (xw.0 - t);
                xw.1 * q
            })
            .collect();
        numpy_sum(&terms) / self.scale_objective
    }

    fn gradient(&self, x: &[f64]) -> Vec<f64> {
        let mut g = vec![0.0; x.len()];
        let mut t = self.targets.iter();
        for (i, gi) in g.iter_mut().enumerate() {
            if self.steered[i] {
                let target = t.next().copied().unwrap_or(0.0);
                *gi = 2.0 * self.weights[i] * (x[i] - target) / self.scale_objective;
            }
        }
        g
    }

    /// scipy's rows for grid2op's two `LinearConstraint`s: Σx = total, then for the box
    /// (lo < hi) every lower bound, then every upper bound; a box row with lo = hi is an
    /// equality, after the sum.
    fn rows(&self) -> (Vec<LinearRow>, usize) {
        let n = self.x0.len();
        let unit = |i: usize| {
            let mut e = vec![0.0; n];
            e[i] = 1.0;
            e
        };
        let mut rows = vec![LinearRow {
            normal: vec![1.0; n],
            bound: self.total,
            sign: 1.0,
        }];
        let fixed = |i: usize| self.lo[i] == self.hi[i];
        for i in (0..n).filter(|&i| fixed(i)) {
            rows.push(LinearRow {
                normal: unit(i),
                bound: self.lo[i],
                sign: 1.0,
            });
        }
        let n_eq = rows.len();
        for i in (0..n).filter(|&i| !fixed(i) && self.lo[i] != f64::NEG_INFINITY) {
            rows.push(LinearRow {
                normal: unit(i),
                bound: self.lo[i],
                sign: 1.0,
            });
        }
        for i in (0..n).filter(|&i| !fixed(i) && self.hi[i] != f64::INFINITY) {
            rows.push(LinearRow {
                normal: unit(i),
                bound: self.hi[i],
                sign: -1.0,
            });
        }
        (rows, n_eq)
    }

    /// `minimize(target, x0, method="SLSQP", jac=jac, constraints=[sum, box],
    /// options={"ftol": ftol, ...})` (maxiter 100, scipy's default).
    pub fn solve(&self) -> SlsqpResult {
        let (rows, n_eq) = self.rows();
        let objective = |x: &[f64]| self.objective(x);
        let gradient = |x: &[f64]| self.gradient(x);
        let problem = Problem {
            objective: &objective,
            gradient: &gradient,
            rows,
            n_eq,
        };
        slsqp::minimize(&problem, &self.x0, self.ftol, 100)
    }

    /// grid2op's verdict on a result: SLSQP's success, or every constraint met within
    /// `tol_poly` (scaled units).
    pub fn accepts(&self, res: &SlsqpResult) -> bool {
        if res.success() {
            return true;
        }
        let tol = f64::from(TOL_POLY);
        let sum: f64 = res.x.iter().sum();
        let sum_ok = sum - self.total >= -tol && sum - self.total <= tol;
        sum_ok
            && res
                .x
                .iter()
                .zip(self.lo.iter().zip(&self.hi))
                .all(|(&x, (&l, &h))| x - l >= -tol && x - h <= tol)
    }
}

/// The last problems solved and their results. A step's split is a pure function of its
/// problem, and the simulations of one decision mostly hand the same one (every candidate that
/// changes only the topology), so a problem met again takes the result found for it: the same
/// bits as solving it again.
#[derive(Clone, Debug, Default)]
pub struct SolvedSplits {
    recent: std::collections::VecDeque<(SplitProblem, SlsqpResult)>,
}

/// How many problems `SolvedSplits` keeps.
const SOLVED_KEPT: usize = 4;

impl SolvedSplits {
    /// `problem.solve()`, or the result kept for a problem with the same bits.
    pub fn solve(&mut self, problem: &SplitProblem) -> SlsqpResult {
        let found = self.recent.iter().position(|(p, _)| same_bits(p, problem));
        if let Some(hit) = found.and_then(|k| self.recent.remove(k)) {
            let res = hit.1.clone();
            self.recent.push_front(hit);
            return res;
        }
        let res = problem.solve();
        if self.recent.len() == SOLVED_KEPT {
            self.recent.pop_back();
        }
        self.recent.push_front((problem.clone(), res.clone()));
        res
    }
}

/// Whether two problems have the same bits in every field (so that -0.0 and 0.0 differ).
fn same_bits(a: &SplitProblem, b: &SplitProblem) -> bool {
    let SplitProblem {
        weights,
        steered,
        targets,
        scale_objective,
        total,
        lo,
        hi,
        x0,
        ftol,
    } = a;
    let bits = |x: &[f64], y: &[f64]| {
        x.len() == y.len() && x.iter().zip(y).all(|(u, v)| u.to_bits() == v.to_bits())
    };
    *steered == b.steered
        && bits(weights, &b.weights)
        && bits(targets, &b.targets)
        && bits(lo, &b.lo)
        && bits(hi, &b.hi)
        && bits(x0, &b.x0)
        && bits(
            &[*scale_objective, *total, *ftol],
            &[b.scale_objective, b.total, b.ftol],
        )
}

/// One generator's inputs as grid2op holds them (float32 state, float32 characteristics).
pub struct GenInput {
    pub target: f32,
    pub actual: f32,
    pub modified: bool,
    pub new_p: f32,
    /// Chronic increase since the previous step (`incr_in_chronics`).
    pub incr: f32,
    pub pmin: f32,
    pub pmax: f32,
    pub ramp_up: f32,
    pub ramp_down: f32,
}

/// Build grid2op's problem for the participating generators `gens` (`scale_x` from the
/// largest |actual dispatch| of all generators, `any_started`: some generator of the grid has
/// a target ≠ 0 or was redispatched) and the power to compensate.
pub fn build(gens: &[GenInput], scale_x: f64, any_started: bool, compensate: f64) -> SplitProblem {
    let eps = EPSILON_POLY;
    let target_vals: Vec<f32> = gens.iter().map(|g| g.target - g.actual).collect();
    let coeffs: Vec<f64> = gens
        .iter()
        .map(|g| f64::from(1.0f32 / (g.ramp_up + g.ramp_down + eps)))
        .collect();
    let wsum = numpy_sum(&coeffs);
    let weights: Vec<f64> = coeffs.iter().map(|c| c / wsum).collect();
    let mut steered: Vec<bool> = gens.iter().map(|g| g.modified).collect();
    if !steered.iter().any(|&s| s) {
        steered.iter_mut().for_each(|s| *s = true);
    }
    let scale32 = scale_x as f32;
    let targets: Vec<f64> = target_vals
        .iter()
        .zip(&steered)
        .filter(|(_, s)| **s)
        .map(|(&t, _)| f64::from(t / scale32))
        .collect();
    let abs_sum = numpy_sum(&targets.iter().map(|t| t.abs()).collect::<Vec<_>>());
    let scale_objective = round4((0.5 * abs_sum * abs_sum).max(1.0));
    let added = f64::from(0.5f32 * eps);
    let lo: Vec<f64> = gens
        .iter()
        .map(|g| {
            let th = g.new_p + g.actual;
            let min_disp = (g.pmin - th).max(-g.ramp_down - g.incr);
            (f64::from(min_disp) - added) / scale_x
        })
        .collect();
    let hi: Vec<f64> = gens
        .iter()
        .map(|g| {
            let th = g.new_p + g.actual;
            let max_disp = (g.pmax - th).min(g.ramp_up - g.incr);
            (f64::from(max_disp) + added) / scale_x
        })
        .collect();
    let mut x0 = vec![0.0; gens.len()];
    if any_started {
        for (i, g) in gens.iter().enumerate() {
            if g.target.abs() >= 1e-7 || g.modified {
                x0[i] = f64::from((g.target - g.actual) / scale32);
            }
        }
        let adjust: Vec<usize> = (0..gens.len()).filter(|&i| x0[i].abs() <= 1e-7).collect();
        if !adjust.is_empty() {
            let init_sum = numpy_sum(&x0);
            let inv: Vec<f64> = adjust.iter().map(|&i| 1.0 / weights[i]).collect();
            let mut denom = numpy_sum(&inv);
            if denom <= 1e-2 {
                denom = 1.0;
            }
            for &i in &adjust {
                x0[i] = -init_sum / (weights[i] * denom);
            }
        }
    } else {
        for (x, g) in x0.iter_mut().zip(gens) {
            *x -= f64::from(g.actual / scale32);
        }
    }
    let ftol = f64::from(eps / scale32).max(1e-6);
    SplitProblem {
        weights,
        steered,
        targets,
        scale_objective,
        total: compensate / scale_x,
        lo,
        hi,
        x0,
        ftol,
    }
}

/// `np.round(v, decimals=4)` (multiply, round half to even, divide).
fn round4(v: f64) -> f64 {
    (v * 1e4).round_ties_even() / 1e4
}

#[cfg(test)]
mod tests {
    use super::*;

    fn problem(x0: f64) -> SplitProblem {
        SplitProblem {
            weights: vec![0.25, 0.75],
            steered: vec![true, true],
            targets: vec![0.4, -0.1],
            scale_objective: 1.0,
            total: 0.3,
            lo: vec![-1.0, -1.0],
            hi: vec![1.0, 1.0],
            x0: vec![x0, 0.0],
            ftol: 1e-6,
        }
    }

    #[test]
    fn a_problem_met_again_takes_its_result_and_a_different_one_is_solved() {
        let mut solved = SolvedSplits::default();
        let (a, b) = (problem(0.0), problem(0.5));
        assert_eq!(solved.solve(&a), a.solve());
        assert_eq!(solved.solve(&b), b.solve());
        assert_eq!(solved.solve(&a), a.solve());
        assert_eq!(solved.recent.len(), 2);
        // -0.0 == 0.0 but the bits differ: solved again, not taken from the kept one.
        solved.solve(&problem(-0.0));
        assert_eq!(solved.recent.len(), 3);
        for x in 1..=SOLVED_KEPT {
            solved.solve(&problem(x as f64 / 10.0));
        }
        assert_eq!(solved.recent.len(), SOLVED_KEPT);
    }
}
