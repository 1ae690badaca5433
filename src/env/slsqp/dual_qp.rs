//! The QP subproblem of SLSQP, min ½ sᵀBs + gᵀs subject to E s = f and G s ≥ h, with B given
//! by its Cholesky factor (B positive definite, so the solution is unique): Goldfarb and
//! Idnani's dual active-set method ("A numerically stable dual method for solving strictly
//! convex quadratic programs", Math. Programming 27, 1983), as in Di Gaspero's QuadProg++.
//! scipy reaches the same solution through LSQ → LSEI → LSI → LDP → NNLS; this route needs no
//! feasible start and reports an inconsistent constraint set, as LDP does (mode 4).

/// The subproblem's data: `rows[j]`·s + `rhs[j]` = 0 for j < `n_eq`, ≥ 0 after.
pub struct Constraints<'a> {
    pub rows: &'a [Vec<f64>],
    pub rhs: &'a [f64],
    pub n_eq: usize,
}

#[derive(Debug, PartialEq)]
pub enum QpError {
    /// No s meets the constraints (scipy's mode 4, "Inequality constraints incompatible").
    Inconsistent,
    /// The equality rows are linearly dependent (scipy's mode 6).
    DependentEqualities,
    /// The active-set iterations did not end within their bound (scipy's mode 3, "more than 3*n
    /// iterations in LSQ subproblem"); exact arithmetic never gets here, rounding might cycle.
    IterationLimit,
}

/// Solution s and multipliers λ (one per constraint, ≥ 0 for the inequalities) with
/// B s + g = Σ λ_j rows[j].
pub struct QpSolution {
    pub s: Vec<f64>,
    pub multipliers: Vec<f64>,
}

const EPS: f64 = f64::EPSILON;

/// Append the rows x_i + `lower` ≥ 0 and −x_i + `upper` ≥ 0 (n variables).
pub fn push_box_rows(
    rows: &mut Vec<Vec<f64>>,
    rhs: &mut Vec<f64>,
    n: usize,
    i: usize,
    lower: f64,
    upper: f64,
) {
    let mut e = vec![0.0; n];
    e[i] = 1.0;
    rows.push(e.clone());
    rhs.push(lower);
    e[i] = -1.0;
    rows.push(e);
    rhs.push(upper);
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// Working state: J = L⁻ᵀ Q (columns 0..active span the active normals), R upper triangular.
struct Factors {
    n: usize,
    j: Vec<Vec<f64>>,
    r: Vec<Vec<f64>>,
    r_norm: f64,
    active: Vec<usize>,
    u: Vec<f64>,
}

impl Factors {
    fn d_of(&self, normal: &[f64]) -> Vec<f64> {
        (0..self.n)
            .map(|i| (0..self.n).map(|k| self.j[k][i] * normal[k]).sum())
            .collect()
    }

    /// Primal step direction z and dual step direction r for the normal whose d is given.
    fn directions(&self, d: &[f64]) -> (Vec<f64>, Vec<f64>) {
        let iq = self.active.len();
        let z: Vec<f64> = (0..self.n)
            .map(|i| (iq..self.n).map(|k| self.j[i][k] * d[k]).sum())
            .collect();
        let mut r = vec![0.0; iq];
        for i in (0..iq).rev() {
            let tail: f64 = (i + 1..iq).map(|k| self.r[i][k] * r[k]).sum();
            r[i] = (d[i] - tail) / self.r[i][i];
        }
        (z, r)
    }

    /// Append a constraint whose d = Jᵀ n is given; false when it depends on the active ones.
    fn add(&mut self, mut d: Vec<f64>, index: usize, multiplier: f64) -> bool {
        let iq = self.active.len();
        // No free dimension left (n active already, or n = 0): dependent by definition.
        if iq >= self.n {
            return false;
        }
        for k in (iq + 1..self.n).rev() {
            let (mut cc, mut ss) = (d[k - 1], d[k]);
            let h = cc.hypot(ss);
            if h == 0.0 {
                continue;
            }
            d[k] = 0.0;
            ss /= h;
            cc /= h;
            if cc < 0.0 {
                cc = -cc;
                ss = -ss;
                d[k - 1] = -h;
            } else {
                d[k - 1] = h;
            }
            let xny = ss / (1.0 + cc);
            for row in self.j.iter_mut() {
                let (t1, t2) = (row[k - 1], row[k]);
                row[k - 1] = t1 * cc + t2 * ss;
                row[k] = xny * (t1 + row[k - 1]) - t2;
            }
        }
        if d[iq].abs() <= EPS * self.r_norm {
            return false;
        }
        for (i, &di) in d.iter().enumerate().take(iq + 1) {
            self.r[i][iq] = di;
        }
        self.r_norm = self.r_norm.max(d[iq].abs());
        self.active.push(index);
        self.u.push(multiplier);
        true
    }

    /// Drop the active constraint at position `pos` and restore R's triangular form.
    fn drop_at(&mut self, pos: usize) {
        let iq = self.active.len();
        self.active.remove(pos);
        self.u.remove(pos);
        for row in self.r.iter_mut() {
            for k in pos..iq - 1 {
                row[k] = row[k + 1];
            }
            row[iq - 1] = 0.0;
        }
        let iq = iq - 1;
        for k in pos..iq {
            let (mut cc, mut ss) = (self.r[k][k], self.r[k + 1][k]);
            let h = cc.hypot(ss);
            if h == 0.0 {
                continue;
            }
            cc /= h;
            ss /= h;
            self.r[k + 1][k] = 0.0;
            if cc < 0.0 {
                self.r[k][k] = -h;
                cc = -cc;
                ss = -ss;
            } else {
                self.r[k][k] = h;
            }
            let xny = ss / (1.0 + cc);
            for c in k + 1..iq {
                let (t1, t2) = (self.r[k][c], self.r[k + 1][c]);
                self.r[k][c] = t1 * cc + t2 * ss;
                self.r[k + 1][c] = xny * (t1 + self.r[k][c]) - t2;
            }
            for row in self.j.iter_mut() {
                let (t1, t2) = (row[k], row[k + 1]);
                row[k] = t1 * cc + t2 * ss;
                row[k + 1] = xny * (row[k] + t1) - t2;
            }
        }
    }
}

/// Solve the QP; `chol` is the lower Cholesky factor L of B (B = L Lᵀ), dense n × n.
pub fn solve(chol: &[Vec<f64>], g: &[f64], cons: &Constraints<'_>) -> Result<QpSolution, QpError> {
    let n = g.len();
    let m = cons.rows.len();
    // J = L⁻ᵀ: solve Lᵀ J = I column by column (J upper triangular).
    let mut j = vec![vec![0.0; n]; n];
    for c in 0..n {
        for i in (0..=c).rev() {
            let e = if i == c { 1.0 } else { 0.0 };
            let tail: f64 = (i + 1..=c).map(|k| chol[k][i] * j[k][c]).sum();
            j[i][c] = (e - tail) / chol[i][i];
        }
    }
    let trace_b: f64 = chol.iter().map(|row| dot(row, row)).sum();
    let trace_j: f64 = (0..n).map(|i| j[i][i]).sum();
    // Unconstrained minimum x = −B⁻¹ g = −J Jᵀ g.
    let jt_g: Vec<f64> = (0..n)
        .map(|i| (0..n).map(|k| j[k][i] * g[k]).sum())
        .collect();
    let mut x: Vec<f64> = (0..n).map(|i| -dot(&j[i], &jt_g)).collect();
    let mut f = Factors {
        n,
        j,
        r: vec![vec![0.0; n]; n],
        r_norm: 1.0,
        active: Vec::with_capacity(n),
        u: Vec::with_capacity(n),
    };
    let value = |row: usize, x: &[f64]| dot(&cons.rows[row], x) + cons.rhs[row];

    for e in 0..cons.n_eq {
        let normal = &cons.rows[e];
        let d = f.d_of(normal);
        let (z, r) = f.directions(&d);
        let zn = dot(&z, normal);
        let t2 = if dot(&z, &z).abs() > EPS {
            -value(e, &x) / zn
        } else {
            0.0
        };
        for (xi, zi) in x.iter_mut().zip(&z) {
            *xi += t2 * zi;
        }
        for (uk, rk) in f.u.iter_mut().zip(&r) {
            *uk -= t2 * rk;
        }
        if !f.add(d, e, t2) {
            return Err(QpError::DependentEqualities);
        }
    }

    let mut excluded = vec![false; m];
    // Each pass adds or excludes one constraint; drops in between can revisit one, so the bound
    // is generous: it only stops a cycle that rounding could cause.
    let mut passes = 0usize;
    loop {
        passes += 1;
        if passes > 10 * (m + n) + 10 {
            return Err(QpError::IterationLimit);
        }
        let slack: Vec<f64> = (0..m).map(|i| value(i, &x)).collect();
        let psi: f64 = (cons.n_eq..m).map(|i| slack[i].min(0.0)).sum();
        if psi.abs() <= (m as f64) * EPS * trace_b * trace_j * 100.0 {
            break;
        }
        let saved = (
            x.clone(),
            f.active.clone(),
            f.u.clone(),
            f.j.clone(),
            f.r.clone(),
        );
        // The most violated inequality not active nor excluded.
        let mut worst: Option<(usize, f64)> = None;
        for i in cons.n_eq..m {
            if slack[i] < worst.map_or(0.0, |w| w.1) && !excluded[i] && !f.active.contains(&i) {
                worst = Some((i, slack[i]));
            }
        }
        let Some((p, _)) = worst else { break };
        let normal = &cons.rows[p];
        let mut u_new = 0.0;
        let mut s_p = slack[p];
        loop {
            let d = f.d_of(normal);
            let (z, r) = f.directions(&d);
            // Partial step: the largest dual step keeping the active inequalities' u ≥ 0.
            let mut t1 = f64::INFINITY;
            let mut leave = None;
            for k in 0..f.active.len() {
                if f.active[k] >= cons.n_eq && r[k] > 0.0 && f.u[k] / r[k] < t1 {
                    t1 = f.u[k] / r[k];
                    leave = Some(k);
                }
            }
            let zz = dot(&z, &z);
            let t2 = if zz.abs() > EPS {
                -s_p / dot(&z, normal)
            } else {
                f64::INFINITY
            };
            let t = t1.min(t2);
            if t.is_infinite() {
                return Err(QpError::Inconsistent);
            }
            for (uk, rk) in f.u.iter_mut().zip(&r) {
                *uk -= t * rk;
            }
            u_new += t;
            if t2.is_infinite() {
                if let Some(k) = leave {
                    f.drop_at(k);
                }
                continue;
            }
            for (xi, zi) in x.iter_mut().zip(&z) {
                *xi += t * zi;
            }
            if t == t2 {
                if !f.add(d, p, u_new) {
                    // Dependent on the active set: restore and leave this constraint out.
                    excluded[p] = true;
                    (x, f.active, f.u, f.j, f.r) = saved;
                }
                break;
            }
            if let Some(k) = leave {
                f.drop_at(k);
            }
            s_p = value(p, &x);
        }
    }
    let mut multipliers = vec![0.0; m];
    for (&a, &u) in f.active.iter().zip(&f.u) {
        multipliers[a] = u;
    }
    Ok(QpSolution { s: x, multipliers })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// KKT conditions of the solution: feasibility, B s + g = Σ λ rows, λ ≥ 0 on the
    /// inequalities, complementarity.
    fn check_kkt(b: &[Vec<f64>], g: &[f64], cons: &Constraints<'_>, sol: &QpSolution) {
        let n = g.len();
        for i in 0..n {
            let lhs = dot(&b[i], &sol.s) + g[i];
            let rhs: f64 = (0..cons.rows.len())
                .map(|j| sol.multipliers[j] * cons.rows[j][i])
                .sum();
            assert!(
                (lhs - rhs).abs() < 1e-10,
                "stationarity {i}: {lhs} vs {rhs}"
            );
        }
        for (j, row) in cons.rows.iter().enumerate() {
            let v = dot(row, &sol.s) + cons.rhs[j];
            if j < cons.n_eq {
                assert!(v.abs() < 1e-10);
            } else {
                assert!(v > -1e-10 && sol.multipliers[j] >= 0.0);
                assert!((v * sol.multipliers[j]).abs() < 1e-10);
            }
        }
    }

    #[test]
    fn box_and_sum_constraint_meets_kkt() {
        // B = [[2, 1, 0], [1, 2, 1], [0, 1, 3]].
        let b = vec![
            vec![2.0, 1.0, 0.0],
            vec![1.0, 2.0, 1.0],
            vec![0.0, 1.0, 3.0],
        ];
        let mut chol = vec![vec![0.0; 3]; 3];
        for i in 0..3 {
            for k in 0..=i {
                let s: f64 = (0..k).map(|l| chol[i][l] * chol[k][l]).sum();
                chol[i][k] = if i == k {
                    (b[i][i] - s).sqrt()
                } else {
                    (b[i][k] - s) / chol[k][k]
                };
            }
        }
        let g = [1.0, -4.0, 2.0];
        let mut rows = vec![vec![1.0, 1.0, 1.0]];
        let mut rhs = vec![-1.5];
        for i in 0..3 {
            push_box_rows(&mut rows, &mut rhs, 3, i, 0.2, 0.6);
        }
        let cons = Constraints {
            rows: &rows,
            rhs: &rhs,
            n_eq: 1,
        };
        let sol = solve(&chol, &g, &cons).expect("feasible");
        check_kkt(&b, &g, &cons, &sol);
        rhs[0] = -5.0;
        let cons = Constraints {
            rows: &rows,
            rhs: &rhs,
            n_eq: 1,
        };
        assert!(matches!(
            solve(&chol, &g, &cons),
            Err(QpError::Inconsistent)
        ));
    }

    #[test]
    fn more_equalities_than_variables_are_dependent_not_a_panic() {
        // n = 0 with the sum row, and n = 1 with two equalities: no free dimension is left.
        let rows: Vec<Vec<f64>> = vec![vec![]];
        let cons = Constraints {
            rows: &rows,
            rhs: &[0.5],
            n_eq: 1,
        };
        assert!(matches!(
            solve(&[], &[], &cons),
            Err(QpError::DependentEqualities)
        ));
        let rows = vec![vec![1.0], vec![2.0]];
        let cons = Constraints {
            rows: &rows,
            rhs: &[-1.0, -1.0],
            n_eq: 2,
        };
        assert!(matches!(
            solve(&[vec![1.0]], &[0.0], &cons),
            Err(QpError::DependentEqualities)
        ));
    }
}
