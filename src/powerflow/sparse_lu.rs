//! Sparse LU with a static pivot order, for structurally symmetric matrices such as power-flow
//! Jacobians and DC B matrices. The symbolic phase (AMD ordering of A + Aᵀ, elimination tree, the
//! exact patterns of L and U) runs once per pattern; each numeric factorisation is a left-looking
//! pass over precomputed patterns with no allocation and no search — the same idea as KLU's
//! `klu_refactor`. A pivot that is zero or would grow the factors too much is reported, and the
//! caller falls back to a partial-pivoting factorisation.

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::sparse::SymbolicSparseColMatRef;
use faer::sparse::linalg::amd;

/// Element growth allowed before the static pivot order is declared unusable: |l_ij| and
/// |u_ij| / max|a| must stay below this.
const GROWTH_LIMIT: f64 = 1e8;

#[derive(Debug, PartialEq, Eq)]
pub enum StaticLuError {
    /// A pivot is zero, not finite, or too small for its column.
    BadPivot(usize),
}

#[derive(Clone)]
pub struct StaticLu {
    n: usize,
    /// perm[new] = old, iperm[old] = new.
    perm: Vec<usize>,
    /// Column j of the permuted matrix: (new row, index into the caller's values).
    a_col_ptr: Vec<usize>,
    a_rows: Vec<u32>,
    a_src: Vec<u32>,
    /// Entries of the pattern the values follow.
    nnz_a: usize,
    /// Strictly lower L by column (unit diagonal implied), rows ascending.
    l_col_ptr: Vec<usize>,
    l_rows: Vec<u32>,
    l_vals: Vec<f64>,
    /// Strictly upper U by column, rows ascending; diagonal apart.
    u_col_ptr: Vec<usize>,
    u_rows: Vec<u32>,
    u_vals: Vec<f64>,
    diag: Vec<f64>,
    work: Vec<f64>,
}

impl StaticLu {
    /// Symbolic analysis of the n×n CSC pattern (sorted rows). Entries of Aᵀ missing from A are
    /// treated as structural zeros, so any pattern works; symmetric ones waste nothing.
    pub fn new(n: usize, col_ptr: &[usize], row_idx: &[usize]) -> Option<StaticLu> {
        if n == 0 || col_ptr.len() != n + 1 {
            return None;
        }
        let pattern = SymbolicSparseColMatRef::new_checked(n, n, col_ptr, None, row_idx);
        let mut perm = vec![0usize; n];
        let mut iperm = vec![0usize; n];
        let mut mem = MemBuffer::new(amd::order_scratch::<usize>(n, row_idx.len()));
        amd::order(
            &mut perm,
            &mut iperm,
            pattern,
            amd::Control::default(),
            MemStack::new(&mut mem),
        )
        .ok()?;

        // Pattern of B = P (A + Aᵀ) Pᵀ, upper part per column (rows < j), and A's entries per new
        // column, both as flat column arrays (counted, then filled in A's order).
        let nnz = col_ptr[n];
        let mut upper_ptr = vec![0usize; n + 1];
        let mut a_col_ptr = vec![0usize; n + 1];
        for c in 0..n {
            for &r in &row_idx[col_ptr[c]..col_ptr[c + 1]] {
                let (nr, nc) = (iperm[r], iperm[c]);
                a_col_ptr[nc + 1] += 1;
                if nr != nc {
                    upper_ptr[nr.max(nc) + 1] += 1;
                }
            }
        }
        for j in 0..n {
            upper_ptr[j + 1] += upper_ptr[j];
            a_col_ptr[j + 1] += a_col_ptr[j];
        }
        let mut upper_rows = vec![0u32; upper_ptr[n]];
        let mut a_rows = vec![0u32; nnz];
        let mut a_src = vec![0u32; nnz];
        let mut upper_fill = upper_ptr[..n].to_vec();
        let mut a_fill = a_col_ptr[..n].to_vec();
        for c in 0..n {
            for (e, &r) in row_idx
                .iter()
                .enumerate()
                .take(col_ptr[c + 1])
                .skip(col_ptr[c])
            {
                let (nr, nc) = (iperm[r], iperm[c]);
                a_rows[a_fill[nc]] = nr as u32;
                a_src[a_fill[nc]] = e as u32;
                a_fill[nc] += 1;
                if nr != nc {
                    let (hi, lo) = (nr.max(nc), nr.min(nc));
                    upper_rows[upper_fill[hi]] = lo as u32;
                    upper_fill[hi] += 1;
                }
            }
        }
        let upper = |j: usize| &upper_rows[upper_ptr[j]..upper_ptr[j + 1]];
        // Elimination tree (Liu) over the upper pattern.
        const ROOT: usize = usize::MAX;
        let mut parent = vec![ROOT; n];
        let mut ancestor = vec![ROOT; n];
        for j in 0..n {
            for &i in upper(j) {
                let mut i = i as usize;
                while i != ROOT && i < j {
                    let next = ancestor[i];
                    ancestor[i] = j;
                    if next == ROOT {
                        parent[i] = j;
                        break;
                    }
                    i = next;
                }
            }
        }
        // Row patterns of L = column patterns of U: the etree reach of each column's upper entries.
        let mut mark = vec![usize::MAX; n];
        let mut u_col_ptr = Vec::with_capacity(n + 1);
        let mut u_rows: Vec<u32> = Vec::with_capacity(2 * upper_rows.len());
        u_col_ptr.push(0);
        for j in 0..n {
            mark[j] = j;
            let start = u_rows.len();
            for &i in upper(j) {
                let mut k = i as usize;
                while k != ROOT && mark[k] != j {
                    mark[k] = j;
                    u_rows.push(k as u32);
                    k = parent[k];
                }
            }
            u_rows[start..].sort_unstable();
            u_col_ptr.push(u_rows.len());
        }
        // L by column is the transpose of U's pattern.
        let mut l_count = vec![0usize; n];
        for &k in &u_rows {
            l_count[k as usize] += 1;
        }
        let mut l_col_ptr = Vec::with_capacity(n + 1);
        l_col_ptr.push(0);
        for k in 0..n {
            l_col_ptr.push(l_col_ptr[k] + l_count[k]);
        }
        let mut fill = l_col_ptr[..n].to_vec();
        let mut l_rows = vec![0u32; u_rows.len()];
        for j in 0..n {
            for &k in &u_rows[u_col_ptr[j]..u_col_ptr[j + 1]] {
                l_rows[fill[k as usize]] = j as u32;
                fill[k as usize] += 1;
            }
        }
        let nnz_l = l_rows.len();
        Some(StaticLu {
            n,
            perm,
            a_col_ptr,
            a_rows,
            a_src,
            nnz_a: row_idx.len(),
            l_col_ptr,
            l_rows,
            l_vals: vec![0.0; nnz_l],
            u_col_ptr,
            u_rows,
            u_vals: vec![0.0; nnz_l],
            diag: vec![0.0; n],
            work: vec![0.0; n],
        })
    }

    pub fn dim(&self) -> usize {
        self.n
    }

    /// Entries of L plus U (without the diagonal), a measure of fill.
    pub fn nnz_factors(&self) -> usize {
        self.l_rows.len() + self.u_rows.len()
    }

    /// Numeric factorisation for `values` in the order of the pattern given to `new`.
    pub fn factor(&mut self, values: &[f64]) -> Result<(), StaticLuError> {
        if values.len() != self.nnz_a {
            return Err(StaticLuError::BadPivot(0));
        }
        let a_max = values.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let mut u_max: f64 = 0.0;
        let x = &mut self.work[..];
        for j in 0..self.n {
            let (a_lo, a_hi) = (self.a_col_ptr[j], self.a_col_ptr[j + 1]);
            for (&r, &e) in self.a_rows[a_lo..a_hi].iter().zip(&self.a_src[a_lo..a_hi]) {
                // SAFETY: rows come from `new` (a permutation of 0..n, and x.len() == n); the
                // source positions index the caller's pattern, whose length was checked above.
                unsafe {
                    *x.get_unchecked_mut(r as usize) += *values.get_unchecked(e as usize);
                }
            }
            let (u_lo, u_hi) = (self.u_col_ptr[j], self.u_col_ptr[j + 1]);
            for (&k, u) in self.u_rows[u_lo..u_hi]
                .iter()
                .zip(&mut self.u_vals[u_lo..u_hi])
            {
                let k = k as usize;
                // SAFETY: k < n = x.len() (rows of U come from `new`).
                let ukj = unsafe { std::mem::replace(x.get_unchecked_mut(k), 0.0) };
                *u = ukj;
                u_max = u_max.max(ukj.abs());
                if ukj != 0.0 {
                    let (lo, hi) = (self.l_col_ptr[k], self.l_col_ptr[k + 1]);
                    scatter_sub(x, &self.l_rows[lo..hi], &self.l_vals[lo..hi], ukj);
                }
            }
            let pivot = std::mem::replace(&mut x[j], 0.0);
            let (lo, hi) = (self.l_col_ptr[j], self.l_col_ptr[j + 1]);
            u_max = u_max.max(pivot.abs());
            if !pivot.is_finite() || pivot.abs() <= f64::EPSILON * a_max {
                for &i in &self.l_rows[lo..hi] {
                    x[i as usize] = 0.0;
                }
                return Err(StaticLuError::BadPivot(j));
            }
            let inv = 1.0 / pivot;
            let mut largest: f64 = 0.0;
            for (&i, l) in self.l_rows[lo..hi].iter().zip(&mut self.l_vals[lo..hi]) {
                // SAFETY: i < n = x.len() (rows of L come from `new`).
                let xi = unsafe { x.get_unchecked_mut(i as usize) };
                *l = *xi * inv;
                *xi = 0.0;
                largest = largest.max(l.abs());
            }
            self.diag[j] = pivot;
            if largest > GROWTH_LIMIT
                || !largest.is_finite()
                || u_max.is_nan()
                || u_max > GROWTH_LIMIT * a_max
            {
                return Err(StaticLuError::BadPivot(j));
            }
        }
        Ok(())
    }

    /// Overwrite `rhs` with A⁻¹ rhs (after a successful `factor`).
    pub fn solve_in_place(&mut self, rhs: &mut [f64]) {
        let n = self.n;
        let y = &mut self.work;
        for i in 0..n {
            y[i] = rhs[self.perm[i]];
        }
        for k in 0..n {
            let yk = y[k];
            if yk != 0.0 {
                let (lo, hi) = (self.l_col_ptr[k], self.l_col_ptr[k + 1]);
                scatter_sub(y, &self.l_rows[lo..hi], &self.l_vals[lo..hi], yk);
            }
        }
        for j in (0..n).rev() {
            let yj = y[j] / self.diag[j];
            y[j] = yj;
            if yj != 0.0 {
                let (lo, hi) = (self.u_col_ptr[j], self.u_col_ptr[j + 1]);
                scatter_sub(y, &self.u_rows[lo..hi], &self.u_vals[lo..hi], yj);
            }
        }
        for i in 0..n {
            rhs[self.perm[i]] = y[i];
            y[i] = 0.0;
        }
    }
}

/// `x[rows[t]] -= vals[t] * s` for every t: the inner kernel of factorisation and solves.
#[inline(always)]
fn scatter_sub(x: &mut [f64], rows: &[u32], vals: &[f64], s: f64) {
    debug_assert!(rows.iter().all(|&r| (r as usize) < x.len()));
    for (&i, &v) in rows.iter().zip(vals) {
        // SAFETY: the row indices of L and U are written only by `StaticLu::new`, which takes them
        // from a permutation of 0..n, and `x` is the factor's own work vector (length n, never
        // resized) or — in `solve_in_place` — the same vector; so `i < x.len()`.
        unsafe {
            *x.get_unchecked_mut(i as usize) -= v * s;
        }
    }
}
