//! Kraft's SLSQP as scipy 1.17.1 runs it (`scipy/optimize/__slsqp.c`, `__slsqp_body`, driven
//! by `_minimize_slsqp` in `_slsqp_py.py`), for problems with linear constraints and no
//! bounds on x (what grid2op's `DefaultRedispatchSolver` passes to `minimize`): the QP
//! subproblem with the BFGS matrix B (solved exactly, `dual_qp`), the augmented problem when
//! the linearisation is inconsistent, the L1 merit function and its penalty update, the
//! inexact Armijo line search, Powell's damped BFGS update on scipy's packed LDLᵀ factors
//! (`ldl_update`, ported), the stop tests and the iteration count. A quirk of scipy's C port is
//! kept: the `badlin` flag is a local of the reverse-communication body, so it only blocks the
//! stop test made in the same call as the QP (after a line search it is always clear).

pub mod dual_qp;

use dual_qp::{Constraints, QpError};

/// A linear constraint row: `sign` × (`normal`·x − `bound`), = 0 (equality) or ≥ 0.
pub struct LinearRow {
    pub normal: Vec<f64>,
    pub bound: f64,
    pub sign: f64,
}

/// The problem: minimise `objective` subject to `rows` (the first `n_eq` equalities).
pub struct Problem<'a> {
    pub objective: &'a dyn Fn(&[f64]) -> f64,
    pub gradient: &'a dyn Fn(&[f64]) -> Vec<f64>,
    pub rows: Vec<LinearRow>,
    pub n_eq: usize,
}

#[derive(Debug, Clone, PartialEq)]
pub struct SlsqpResult {
    pub x: Vec<f64>,
    /// scipy's `nit`.
    pub nit: usize,
    /// scipy's exit mode (0: success, 4: incompatible, 8: positive directional derivative,
    /// 9: iteration limit, ...).
    pub mode: i32,
}

impl SlsqpResult {
    pub fn success(&self) -> bool {
        self.mode == 0
    }
}

/// The packed unit-lower LDLᵀ factors of B, column by column, D on the diagonal slots.
struct Ldl {
    n: usize,
    a: Vec<f64>,
}

impl Ldl {
    fn identity(n: usize) -> Ldl {
        let mut a = vec![0.0; n * (n + 1) / 2];
        let mut j = 0;
        for i in 0..n {
            a[j] = 1.0;
            j += n - i;
        }
        Ldl { n, a }
    }

    /// Index of L[i][k] (i ≥ k) in the packed array.
    fn at(&self, i: usize, k: usize) -> usize {
        k * self.n - k * (k + 1) / 2 + i
    }

    /// The Cholesky factor L √D, dense.
    fn cholesky(&self) -> Vec<Vec<f64>> {
        let n = self.n;
        let mut c = vec![vec![0.0; n]; n];
        for k in 0..n {
            let dk = self.a[self.at(k, k)].sqrt();
            c[k][k] = dk;
            for (i, row) in c.iter_mut().enumerate().skip(k + 1) {
                row[k] = self.a[self.at(i, k)] * dk;
            }
        }
        c
    }

    /// B s = L D Lᵀ s (scipy's dtpmv, scaling, dtpmv).
    fn times(&self, s: &[f64]) -> Vec<f64> {
        let n = self.n;
        let mut v: Vec<f64> = (0..n)
            .map(|k| {
                s[k] + (k + 1..n)
                    .map(|i| self.a[self.at(i, k)] * s[i])
                    .sum::<f64>()
            })
            .collect();
        for (k, vk) in v.iter_mut().enumerate() {
            *vk *= self.a[self.at(k, k)];
        }
        (0..n)
            .map(|i| v[i] + (0..i).map(|k| self.a[self.at(i, k)] * v[k]).sum::<f64>())
            .collect()
    }

    /// LDLᵀ + σ z zᵀ (Fletcher and Powell's composite-t method, scipy's `ldl_update`); z and
    /// w are scratch.
    fn update(&mut self, z: &mut [f64], sigma: f64, w: &mut [f64]) {
        let n = self.n;
        let a = &mut self.a;
        let mut ij = 0usize;
        if sigma == 0.0 {
            return;
        }
        let mut t = 1.0 / sigma;
        if sigma <= 0.0 {
            w.copy_from_slice(z);
            for i in 0..n {
                let v = w[i];
                t += v * v / a[ij];
                for wj in w.iter_mut().take(n).skip(i + 1) {
                    ij += 1;
                    *wj -= v * a[ij];
                }
                ij += 1;
            }
            if t >= 0.0 {
                t = f64::EPSILON / sigma;
            }
            for i in 0..n {
                let j = n - i - 1;
                ij -= i + 1;
                let u = w[j];
                w[j] = t;
                t -= u * u / a[ij];
            }
        }
        for i in 0..n {
            let v = z[i];
            let delta = v / a[ij];
            let tp = if sigma < 0.0 { w[i] } else { t + delta * v };
            let alpha = tp / t;
            a[ij] *= alpha;
            if i == n - 1 {
                return;
            }
            let beta = delta / tp;
            if alpha <= 4.0 {
                for zj in z.iter_mut().take(n).skip(i + 1) {
                    ij += 1;
                    *zj -= v * a[ij];
                    a[ij] += beta * *zj;
                }
            } else {
                let gamma = t / tp;
                for zj in z.iter_mut().take(n).skip(i + 1) {
                    ij += 1;
                    let u = a[ij];
                    a[ij] = gamma * u + beta * *zj;
                    *zj -= v * u;
                }
            }
            ij += 1;
            t = tp;
        }
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

fn norm(a: &[f64]) -> f64 {
    dot(a, a).sqrt()
}

impl Problem<'_> {
    fn constraints(&self, x: &[f64]) -> Vec<f64> {
        self.rows
            .iter()
            .map(|r| r.sign * (dot(&r.normal, x) - r.bound))
            .collect()
    }

    /// Σ_j weight_j × violation_j (|d| for the equalities, max(−d, 0) for the others).
    fn violation(&self, d: &[f64], weights: Option<&[f64]>) -> f64 {
        d.iter()
            .enumerate()
            .map(|(j, &dj)| {
                let eq = if j < self.n_eq { dj } else { 0.0 };
                weights.map_or(1.0, |w| w[j]) * (-dj).max(eq)
            })
            .sum()
    }

    fn signed_normals(&self) -> Vec<Vec<f64>> {
        self.rows
            .iter()
            .map(|r| r.normal.iter().map(|v| r.sign * v).collect())
            .collect()
    }

    /// The search direction and the multipliers: the QP, and when it is inconsistent the
    /// augmented one (scipy's loop with ρ = 100, 1000, ...). Returns (s, mult, h4, badlin),
    /// or the exit mode.
    fn search_direction(
        &self,
        ldl: &Ldl,
        g: &[f64],
        normals: &[Vec<f64>],
        d: &[f64],
    ) -> Result<(Vec<f64>, Vec<f64>, f64, bool), i32> {
        let chol = ldl.cholesky();
        let cons = Constraints {
            rows: normals,
            rhs: d,
            n_eq: self.n_eq,
        };
        match dual_qp::solve(&chol, g, &cons) {
            Ok(sol) => return Ok((sol.s, sol.multipliers, 1.0, false)),
            Err(QpError::DependentEqualities) => return Err(6),
            Err(QpError::IterationLimit) => return Err(3),
            Err(QpError::Inconsistent) => {}
        }
        // Augmented: variable ζ ∈ [0, 1] with weight ρ² in the objective; the equalities
        // become C s − d ζ = −d, the inequalities C s + max(−d, 0) ζ ≥ −d.
        let n = g.len();
        let m = normals.len();
        let mut rows: Vec<Vec<f64>> = normals
            .iter()
            .zip(d)
            .enumerate()
            .map(|(j, (row, &dj))| {
                let mut r = row.clone();
                r.push(if j < self.n_eq { -dj } else { (-dj).max(0.0) });
                r
            })
            .collect();
        let mut rhs: Vec<f64> = d.to_vec();
        dual_qp::push_box_rows(&mut rows, &mut rhs, n + 1, n, 0.0, 1.0);
        let mut g_aug = g.to_vec();
        g_aug.push(0.0);
        let mut rho = 100.0;
        for _ in 0..=5 {
            let mut chol_aug: Vec<Vec<f64>> = chol
                .iter()
                .map(|r| {
                    let mut r = r.clone();
                    r.push(0.0);
                    r
                })
                .collect();
            let mut last = vec![0.0; n + 1];
            last[n] = rho;
            chol_aug.push(last);
            let cons = Constraints {
                rows: &rows,
                rhs: &rhs,
                n_eq: self.n_eq,
            };
            match dual_qp::solve(&chol_aug, &g_aug, &cons) {
                Ok(sol) => {
                    let zeta = sol.s[n].clamp(0.0, 1.0);
                    let mut s = sol.s;
                    s.truncate(n);
                    let mut mult = sol.multipliers;
                    mult.truncate(m);
                    return Ok((s, mult, 1.0 - zeta, true));
                }
                Err(QpError::DependentEqualities) => return Err(6),
                Err(QpError::IterationLimit) => return Err(3),
                Err(QpError::Inconsistent) => rho *= 10.0,
            }
        }
        Err(4)
    }
}

/// scipy's RESET_BFGS: B back to the identity, unless it was reset five times already (then
/// true: the run ends with the relaxed stop test).
fn reset_exhausted(reset: &mut usize, ldl: &mut Ldl) -> bool {
    *reset += 1;
    if *reset > 5 {
        return true;
    }
    *ldl = Ldl::identity(ldl.n);
    false
}

/// scipy's `minimize(fun, x0, jac=grad, method="SLSQP", constraints=..., options={"ftol":
/// acc, "maxiter": maxiter})` without bounds.
pub fn minimize(problem: &Problem<'_>, x0: &[f64], acc: f64, maxiter: usize) -> SlsqpResult {
    let n = x0.len();
    let m = problem.rows.len();
    let acc = acc.abs();
    let tol = 10.0 * acc;
    let normals = problem.signed_normals();
    let mut x = x0.to_vec();
    let mut f = (problem.objective)(&x);
    let mut g = (problem.gradient)(&x);
    let mut d = problem.constraints(&x);
    let mut s = vec![0.0; n];
    let mut mu = vec![0.0; m];
    let mut iter = 0usize;
    let mut reset = 1usize;
    let mut ldl = Ldl::identity(n);
    let done = |x: Vec<f64>, iter: usize, mode: i32| SlsqpResult { x, nit: iter, mode };
    // LABEL255 of scipy: the relaxed stop test after five resets of B.
    let relaxed = |f: f64, f0: f64, s: &[f64], d: &[f64], badlin: bool| {
        let ok = (((f - f0).abs() < tol) || norm(s) < tol)
            && problem.violation(d, None) < tol
            && !badlin
            && !f.is_nan();
        if ok { 0 } else { 8 }
    };
    loop {
        if iter >= maxiter {
            return done(x, iter, 9);
        }
        iter += 1;
        let (dir, mult, h4, badlin) = match problem.search_direction(&ldl, &g, &normals, &d) {
            Ok(v) => v,
            Err(mode) => return done(x, iter, mode),
        };
        s = dir;
        // Lagrangian gradient at x (kept for the BFGS update).
        let lagrangian: Vec<f64> = (0..n)
            .map(|i| g[i] - (0..m).map(|j| normals[j][i] * mult[j]).sum::<f64>())
            .collect();
        let f0 = f;
        let x_start = x.clone();
        let gs = dot(&g, &s);
        let mut h1 = gs.abs();
        let h2 = problem.violation(&d, None);
        for j in 0..m {
            let h3 = mult[j].abs();
            mu[j] = h3.max((mu[j] + h3) / 2.0);
            h1 += h3 * d[j].abs();
        }
        if h1 < acc && h2 < acc && !badlin && !f.is_nan() {
            return done(x, iter, 0);
        }
        let penalty = problem.violation(&d, Some(&mu));
        let t0 = f + penalty;
        let mut h3 = gs - penalty * h4;
        if h3 >= 0.0 {
            if reset_exhausted(&mut reset, &mut ldl) {
                return done(x, iter, relaxed(f, f0, &s, &d, badlin));
            }
            continue;
        }
        let mut line = 0;
        let mut alpha = 1.0;
        loop {
            line += 1;
            h3 *= alpha;
            for si in s.iter_mut() {
                *si *= alpha;
            }
            x = x_start.iter().zip(&s).map(|(a, b)| a + b).collect();
            f = (problem.objective)(&x);
            d = problem.constraints(&x);
            let h1 = f + problem.violation(&d, Some(&mu)) - t0;
            if h1 <= h3 / 10.0 || line > 10 {
                break;
            }
            alpha = (h3 / (2.0 * (h3 - h1))).max(0.1);
        }
        if ((f - f0).abs() < acc || norm(&s) < acc)
            && problem.violation(&d, None) < acc
            && !f.is_nan()
        {
            return done(x, iter, 0);
        }
        g = (problem.gradient)(&x);
        let mut u: Vec<f64> = (0..n)
            .map(|i| g[i] - (0..m).map(|j| normals[j][i] * mult[j]).sum::<f64>() - lagrangian[i])
            .collect();
        let mut v = ldl.times(&s);
        let mut h1 = dot(&s, &u);
        let h2 = dot(&s, &v);
        let h3 = 0.2 * h2;
        if h1 < h3 {
            let h4 = (h2 - h3) / (h2 - h1);
            h1 = h3;
            for (ui, vi) in u.iter_mut().zip(&v) {
                *ui = h4 * *ui + (1.0 - h4) * vi;
            }
        }
        if h1 == 0.0 || h2 == 0.0 {
            if reset_exhausted(&mut reset, &mut ldl) {
                return done(x, iter, relaxed(f, f0, &s, &d, false));
            }
            continue;
        }
        ldl.update(&mut u, 1.0 / h1, &mut v);
        ldl.update(&mut v, -1.0 / h2, &mut u);
    }
}
