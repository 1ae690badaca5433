//! Linear solves for Newton-Raphson and DC power flow on a fixed sparsity pattern. Small systems
//! use a dense in-place LU (cheaper than any sparse bookkeeping at that size); larger ones use the
//! static-pivot sparse LU of `sparse_lu` (symbolic analysis once per pattern, allocation-free
//! refactorisation). Should a static pivot be unusable, the solver switches for good to faer's
//! partial-pivoting sparse LU (COLAMD, its symbolic analysis also kept).

use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::sparse::linalg::lu::{
    LuRef, LuSymbolicParams, NumericLu, SymbolicLu, factorize_symbolic_lu,
};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMat};
use faer::{Conj, MatMut, Par};

use super::sparse_lu::{StaticLu, max_abs};

/// Largest system the dense path accepts (its solve uses a stack buffer of this size).
pub const DENSE_MAX: usize = 100;

/// Default size up to which systems are factorised densely. `benches/powerflow.rs`
/// (`sandbox14/ac_flat_{dense,sparse}_jacobian`) measured the static-pivot sparse LU faster than
/// the dense one already on the 14-bus Jacobian (22 unknowns: 12.2 µs against 14.2 µs per solve),
/// so only tiny systems stay dense.
pub const DEFAULT_DENSE_MAX: usize = 8;

#[derive(Debug, thiserror::Error)]
#[error("singular matrix")]
pub struct Singular;

pub enum LinearSolver {
    Dense(DenseLu),
    /// Static pivots; every solve is checked by its residual against the matrix kept in `values`.
    Static {
        lu: Box<StaticLu>,
        col_ptr: Vec<usize>,
        row_idx: Vec<usize>,
        values: Vec<f64>,
        rhs: Vec<f64>,
        residual: Vec<f64>,
        /// Whether a solve with the current factors passed the residual check. Backward
        /// stability belongs to the factors, not the right-hand side, so one check per
        /// factorisation suffices.
        verified: bool,
    },
    Pivoting(Box<SparseLu>),
}

impl LinearSolver {
    /// A solver for the CSC pattern (`col_ptr`, sorted `row_idx`) of an n×n matrix.
    pub fn new(n: usize, col_ptr: Vec<usize>, row_idx: Vec<usize>) -> LinearSolver {
        Self::with_threshold(n, col_ptr, row_idx, DEFAULT_DENSE_MAX)
    }

    pub fn with_threshold(
        n: usize,
        col_ptr: Vec<usize>,
        row_idx: Vec<usize>,
        dense_max: usize,
    ) -> LinearSolver {
        if n <= dense_max.min(DENSE_MAX) {
            return LinearSolver::Dense(DenseLu::new(n, col_ptr, row_idx));
        }
        match StaticLu::new(n, &col_ptr, &row_idx) {
            Some(lu) => LinearSolver::Static {
                lu: Box::new(lu),
                values: vec![0.0; row_idx.len()],
                rhs: vec![0.0; n],
                residual: vec![0.0; n],
                verified: false,
                col_ptr,
                row_idx,
            },
            None => match SparseLu::new(n, col_ptr.clone(), row_idx.clone()) {
                Some(s) => LinearSolver::Pivoting(Box::new(s)),
                None => LinearSolver::Dense(DenseLu::new(n, col_ptr, row_idx)),
            },
        }
    }

    /// Which kind of factorisation is in use: "dense", "static-sparse" or "pivoting-sparse".
    pub fn kind(&self) -> &'static str {
        match self {
            LinearSolver::Dense(_) => "dense",
            LinearSolver::Static { .. } => "static-sparse",
            LinearSolver::Pivoting(_) => "pivoting-sparse",
        }
    }

    /// A copy with the same symbolic analysis, for another matrix of this pattern; None for faer's
    /// partial-pivoting LU (its workspace cannot be copied), which is rebuilt instead.
    pub fn try_clone(&self) -> Option<LinearSolver> {
        match self {
            LinearSolver::Dense(d) => Some(LinearSolver::Dense(d.clone())),
            LinearSolver::Static {
                lu,
                col_ptr,
                row_idx,
                values,
                rhs,
                residual,
                verified,
            } => Some(LinearSolver::Static {
                lu: lu.clone(),
                col_ptr: col_ptr.clone(),
                row_idx: row_idx.clone(),
                values: values.clone(),
                rhs: rhs.clone(),
                residual: residual.clone(),
                verified: *verified,
            }),
            LinearSolver::Pivoting(_) => None,
        }
    }

    /// Entries stored in the factors (L + U, or n² for the dense path); None for faer's LU.
    pub fn factor_nnz(&self) -> Option<usize> {
        match self {
            LinearSolver::Dense(d) => Some(d.n * d.n),
            LinearSolver::Static { lu, .. } => Some(lu.nnz_factors() + lu.dim()),
            LinearSolver::Pivoting(_) => None,
        }
    }

    /// Numeric factorisation of the matrix with these values (in pattern order).
    pub fn factor(&mut self, values: &[f64]) -> Result<(), Singular> {
        match self {
            LinearSolver::Dense(d) => d.factor(values),
            LinearSolver::Pivoting(s) => s.factor(values),
            LinearSolver::Static {
                lu,
                values: kept,
                verified,
                ..
            } => {
                if lu.factor(values).is_ok() {
                    kept.copy_from_slice(values);
                    *verified = false;
                    return Ok(());
                }
                self.switch_to_pivoting(values)
            }
        }
    }

    /// Use partial pivoting from now on (the next `factor` builds it). Returns false when the
    /// solver already pivots (dense or faer).
    pub fn force_pivoting(&mut self) -> bool {
        let LinearSolver::Static {
            col_ptr, row_idx, ..
        } = self
        else {
            return false;
        };
        let n = col_ptr.len() - 1;
        match SparseLu::new(n, std::mem::take(col_ptr), std::mem::take(row_idx)) {
            Some(p) => {
                *self = LinearSolver::Pivoting(Box::new(p));
                true
            }
            None => false,
        }
    }

    /// Whether the current static-pivot factors are accurate: a solve with them (right-hand side
    /// of ones) passes the residual check. A Newton that diverged with accurate factors took the
    /// steps partial pivoting would have taken, so retrying it with pivoting cannot help. False
    /// for the other kinds (they pivot already).
    pub fn static_factors_accurate(&mut self) -> bool {
        let LinearSolver::Static {
            lu,
            col_ptr,
            row_idx,
            values,
            rhs: b,
            residual,
            ..
        } = self
        else {
            return false;
        };
        b.iter_mut().for_each(|v| *v = 1.0);
        let mut x = b.clone();
        lu.solve_in_place(&mut x);
        residual_ok(col_ptr, row_idx, values, &x, b, residual)
    }

    /// Check the residual again on the next `solve_in_place` (the static-pivot path checks only
    /// the first solve after each factorisation).
    pub fn recheck(&mut self) {
        if let LinearSolver::Static { verified, .. } = self {
            *verified = false;
        }
    }

    /// Like `solve_in_place` but without the residual check of the static-pivot path, for callers
    /// that verify the result themselves (Newton's mismatch).
    pub fn solve_in_place_unverified(&mut self, rhs: &mut [f64]) {
        match self {
            LinearSolver::Static { lu, .. } => lu.solve_in_place(rhs),
            other => other.solve_in_place(rhs),
        }
    }

    /// Replace the static-pivot factorisation by faer's partial-pivoting one, for good.
    fn switch_to_pivoting(&mut self, values: &[f64]) -> Result<(), Singular> {
        let LinearSolver::Static {
            col_ptr, row_idx, ..
        } = self
        else {
            return self.factor(values);
        };
        let n = col_ptr.len() - 1;
        let mut pivoting =
            SparseLu::new(n, std::mem::take(col_ptr), std::mem::take(row_idx)).ok_or(Singular)?;
        let result = pivoting.factor(values);
        *self = LinearSolver::Pivoting(Box::new(pivoting));
        result
    }

    /// Overwrite `rhs` with the solution of A x = rhs (after `factor`).
    pub fn solve_in_place(&mut self, rhs: &mut [f64]) {
        match self {
            LinearSolver::Dense(d) => d.solve_in_place(rhs),
            LinearSolver::Static {
                lu,
                col_ptr,
                row_idx,
                values,
                rhs: b,
                residual,
                verified,
            } => {
                if *verified {
                    lu.solve_in_place(rhs);
                    return;
                }
                b.copy_from_slice(rhs);
                lu.solve_in_place(rhs);
                if residual_ok(col_ptr, row_idx, values, rhs, b, residual) {
                    *verified = true;
                    return;
                }
                let (values, b) = (std::mem::take(values), std::mem::take(b));
                let sw = self.switch_to_pivoting(&values);
                if sw.is_ok() {
                    rhs.copy_from_slice(&b);
                    self.solve_in_place(rhs);
                } else {
                    rhs.iter_mut().for_each(|v| *v = f64::NAN);
                }
            }
            LinearSolver::Pivoting(s) => s.solve_in_place(rhs),
        }
    }
}

/// Whether x solves A x = b to working accuracy: ‖b − A x‖∞ ≤ 1e-9 (‖A‖₁‖x‖∞ + ‖b‖∞).
/// `work` (length n) is overwritten.
fn residual_ok(
    col_ptr: &[usize],
    row_idx: &[usize],
    values: &[f64],
    x: &[f64],
    b: &[f64],
    work: &mut [f64],
) -> bool {
    if x.iter().any(|v| !v.is_finite()) {
        return false;
    }
    let r = work;
    r.copy_from_slice(b);
    let mut a_norm: f64 = 0.0;
    for c in 0..b.len() {
        let xc = x[c];
        let mut col_sum = 0.0;
        for e in col_ptr[c]..col_ptr[c + 1] {
            r[row_idx[e]] -= values[e] * xc;
            col_sum += values[e].abs();
        }
        a_norm = a_norm.max(col_sum);
    }
    let res = max_abs(r);
    res.is_finite() && res <= 1e-9 * (a_norm * max_abs(x) + max_abs(b))
}

/// Dense LU with partial pivoting, column-major, factor stored in place.
#[derive(Clone)]
pub struct DenseLu {
    n: usize,
    col_ptr: Vec<usize>,
    row_idx: Vec<usize>,
    lu: Vec<f64>,
    perm: Vec<usize>,
}

impl DenseLu {
    fn new(n: usize, col_ptr: Vec<usize>, row_idx: Vec<usize>) -> DenseLu {
        DenseLu {
            n,
            col_ptr,
            row_idx,
            lu: vec![0.0; n * n],
            perm: (0..n).collect(),
        }
    }

    fn factor(&mut self, values: &[f64]) -> Result<(), Singular> {
        let n = self.n;
        let a = &mut self.lu;
        a.iter_mut().for_each(|v| *v = 0.0);
        for c in 0..n {
            for e in self.col_ptr[c]..self.col_ptr[c + 1] {
                a[self.row_idx[e] + c * n] = values[e];
            }
        }
        for (i, p) in self.perm.iter_mut().enumerate() {
            *p = i;
        }
        // Right-looking LU with row pivoting; L (unit) below, U on and above the diagonal.
        for k in 0..n {
            let col = k * n;
            let mut piv = k;
            let mut best = a[col + k].abs();
            for i in k + 1..n {
                let v = a[col + i].abs();
                if v > best {
                    best = v;
                    piv = i;
                }
            }
            if best == 0.0 || !best.is_finite() {
                return Err(Singular);
            }
            if piv != k {
                self.perm.swap(k, piv);
                for c in 0..n {
                    a.swap(c * n + k, c * n + piv);
                }
            }
            let inv = 1.0 / a[col + k];
            for i in k + 1..n {
                a[col + i] *= inv;
            }
            for c in k + 1..n {
                let ukc = a[c * n + k];
                if ukc == 0.0 {
                    continue;
                }
                let (left, right) = a.split_at_mut(c * n);
                let lcol = &left[col + k + 1..col + n];
                let target = &mut right[k + 1..n];
                for (t, l) in target.iter_mut().zip(lcol) {
                    *t -= l * ukc;
                }
            }
        }
        Ok(())
    }

    fn solve_in_place(&mut self, rhs: &mut [f64]) {
        let n = self.n;
        let a = &self.lu;
        // Apply the row permutation: y = P b. `perm[k]` is the original row now at position k.
        let mut tmp = [0.0f64; DENSE_MAX];
        let y = &mut tmp[..n];
        for k in 0..n {
            y[k] = rhs[self.perm[k]];
        }
        for c in 0..n {
            let yc = y[c];
            if yc != 0.0 {
                for i in c + 1..n {
                    y[i] -= a[c * n + i] * yc;
                }
            }
        }
        for c in (0..n).rev() {
            y[c] /= a[c * n + c];
            let yc = y[c];
            if yc != 0.0 {
                for i in 0..c {
                    y[i] -= a[c * n + i] * yc;
                }
            }
        }
        rhs[..n].copy_from_slice(y);
    }
}

/// faer sparse LU with a reusable symbolic analysis.
pub struct SparseLu {
    n: usize,
    pattern: SymbolicSparseColMat<usize>,
    symbolic: SymbolicLu<usize>,
    numeric: NumericLu<usize, f64>,
    mem: MemBuffer,
}

impl SparseLu {
    fn new(n: usize, col_ptr: Vec<usize>, row_idx: Vec<usize>) -> Option<SparseLu> {
        let pattern = SymbolicSparseColMat::new_checked(n, n, col_ptr, None, row_idx);
        let symbolic = factorize_symbolic_lu(pattern.as_ref(), LuSymbolicParams::default()).ok()?;
        let req = StackReq::any_of(&[
            symbolic.factorize_numeric_lu_scratch::<f64>(Par::Seq, Default::default()),
            symbolic.solve_in_place_scratch::<f64>(1, Par::Seq),
        ]);
        Some(SparseLu {
            n,
            pattern,
            symbolic,
            numeric: NumericLu::new(),
            mem: MemBuffer::new(req),
        })
    }

    fn factor(&mut self, values: &[f64]) -> Result<(), Singular> {
        let a = SparseColMatRef::new(self.pattern.as_ref(), values);
        self.symbolic
            .factorize_numeric_lu(
                &mut self.numeric,
                a,
                Par::Seq,
                MemStack::new(&mut self.mem),
                Default::default(),
            )
            .map(|_| ())
            .map_err(|_| Singular)
    }

    fn solve_in_place(&mut self, rhs: &mut [f64]) {
        // SAFETY-free: `new_unchecked` only skips the check that `numeric` was produced from
        // `symbolic`, which `factor` guarantees (it is the only writer of `numeric`).
        let lu = LuRef::new_unchecked(&self.symbolic, &self.numeric);
        lu.solve_in_place_with_conj(
            Conj::No,
            MatMut::from_column_major_slice_mut(&mut rhs[..self.n], self.n, 1),
            Par::Seq,
            MemStack::new(&mut self.mem),
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A well-conditioned nonsymmetric tridiagonal-plus-corner matrix in CSC form.
    fn matrix(n: usize) -> (Vec<usize>, Vec<usize>, Vec<f64>) {
        let mut cp = vec![0];
        let mut ri = vec![];
        let mut v = vec![];
        for c in 0..n {
            let mut col = vec![];
            if c > 0 {
                col.push((c - 1, -1.0 - 0.1 * (c % 5) as f64));
            }
            col.push((c, 4.0 + (c % 3) as f64));
            if c + 1 < n {
                col.push((c + 1, -0.5));
            }
            if c == n - 1 && n > 2 {
                col.insert(0, (0, 0.3));
            }
            col.sort_by_key(|x| x.0);
            for (r, x) in col {
                ri.push(r);
                v.push(x);
            }
            cp.push(ri.len());
        }
        (cp, ri, v)
    }

    fn check(threshold: usize, n: usize) {
        let (cp, ri, v) = matrix(n);
        let x_true: Vec<f64> = (0..n).map(|i| 1.0 + i as f64 * 0.01).collect();
        let mut b = vec![0.0; n];
        for c in 0..n {
            for e in cp[c]..cp[c + 1] {
                b[ri[e]] += v[e] * x_true[c];
            }
        }
        let mut s = LinearSolver::with_threshold(n, cp, ri, threshold);
        s.factor(&v).expect("nonsingular");
        s.solve_in_place(&mut b);
        for (x, t) in b.iter().zip(&x_true) {
            assert!((x - t).abs() < 1e-12, "{x} vs {t}");
        }
    }

    #[test]
    fn dense_and_sparse_solve_the_same_system() {
        check(DENSE_MAX, 40);
        check(DEFAULT_DENSE_MAX, DEFAULT_DENSE_MAX);
        check(0, 40);
        check(0, 500);
    }

    #[test]
    fn zero_pivot_falls_back_to_partial_pivoting() {
        // [[0, 1], [1, 0]] has no usable static pivot.
        let mut s = LinearSolver::with_threshold(2, vec![0, 1, 2], vec![1, 0], 0);
        assert_eq!(s.kind(), "static-sparse");
        s.factor(&[1.0, 1.0]).expect("nonsingular");
        assert_eq!(s.kind(), "pivoting-sparse");
        let mut b = [2.0, 3.0];
        s.solve_in_place(&mut b);
        assert!(
            (b[0] - 3.0).abs() < 1e-14 && (b[1] - 2.0).abs() < 1e-14,
            "{b:?}"
        );
    }

    #[test]
    fn singular_is_reported() {
        let mut s = LinearSolver::with_threshold(2, vec![0, 1, 2], vec![0, 1], DENSE_MAX);
        assert!(s.factor(&[1.0, 0.0]).is_err());
    }
}
