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
    ///
    /// The loops index without bounds checks. Sound because of invariants that `new` establishes
    /// and nothing changes afterwards (the index arrays are private and never written again):
    /// `a_col_ptr`, `u_col_ptr`, `l_col_ptr` have n + 1 non-decreasing entries ending at the
    /// lengths of `a_rows`/`a_src`, `u_rows`/`u_vals`, `l_rows`/`l_vals`; every row index is < n;
    /// every `a_src` entry is < `nnz_a`, which `values.len()` is checked against; `work` and
    /// `diag` have n entries.
    pub fn factor(&mut self, values: &[f64]) -> Result<(), StaticLuError> {
        if values.len() != self.nnz_a {
            return Err(StaticLuError::BadPivot(0));
        }
        let a_max = max_abs(values);
        let mut u_max: f64 = 0.0;
        let StaticLu {
            n,
            a_col_ptr,
            a_rows,
            a_src,
            l_col_ptr,
            l_rows,
            l_vals,
            u_col_ptr,
            u_rows,
            u_vals,
            diag,
            work,
            ..
        } = self;
        let n = *n;
        let x = &mut work[..n];
        // SAFETY (every `get_unchecked` below): the invariants in this function's doc comment.
        unsafe {
            for j in 0..n {
                for t in *a_col_ptr.get_unchecked(j)..*a_col_ptr.get_unchecked(j + 1) {
                    let r = *a_rows.get_unchecked(t) as usize;
                    *x.get_unchecked_mut(r) +=
                        *values.get_unchecked(*a_src.get_unchecked(t) as usize);
                }
                for t in *u_col_ptr.get_unchecked(j)..*u_col_ptr.get_unchecked(j + 1) {
                    let k = *u_rows.get_unchecked(t) as usize;
                    let ukj = std::mem::replace(x.get_unchecked_mut(k), 0.0);
                    *u_vals.get_unchecked_mut(t) = ukj;
                    // u_max is never NaN, so this is u_max.max(|ukj|) (a NaN is ignored alike).
                    if ukj.abs() > u_max {
                        u_max = ukj.abs();
                    }
                    if ukj != 0.0 {
                        for s in *l_col_ptr.get_unchecked(k)..*l_col_ptr.get_unchecked(k + 1) {
                            let i = *l_rows.get_unchecked(s) as usize;
                            *x.get_unchecked_mut(i) -= *l_vals.get_unchecked(s) * ukj;
                        }
                    }
                }
                let pivot = std::mem::replace(x.get_unchecked_mut(j), 0.0);
                let (lo, hi) = (*l_col_ptr.get_unchecked(j), *l_col_ptr.get_unchecked(j + 1));
                if pivot.abs() > u_max {
                    u_max = pivot.abs();
                }
                if !pivot.is_finite() || pivot.abs() <= f64::EPSILON * a_max {
                    for s in lo..hi {
                        *x.get_unchecked_mut(*l_rows.get_unchecked(s) as usize) = 0.0;
                    }
                    return Err(StaticLuError::BadPivot(j));
                }
                let inv = 1.0 / pivot;
                let mut largest: f64 = 0.0;
                for s in lo..hi {
                    let xi = x.get_unchecked_mut(*l_rows.get_unchecked(s) as usize);
                    let l = *xi * inv;
                    *l_vals.get_unchecked_mut(s) = l;
                    *xi = 0.0;
                    if l.abs() > largest {
                        largest = l.abs();
                    }
                }
                *diag.get_unchecked_mut(j) = pivot;
                if largest > GROWTH_LIMIT || !largest.is_finite() || u_max > GROWTH_LIMIT * a_max {
                    return Err(StaticLuError::BadPivot(j));
                }
            }
        }
        Ok(())
    }

    /// Overwrite `rhs[..n]` with A⁻¹ rhs (after a successful `factor`).
    pub fn solve_in_place(&mut self, rhs: &mut [f64]) {
        let n = self.n;
        let rhs = &mut rhs[..n];
        let StaticLu {
            perm,
            l_col_ptr,
            l_rows,
            l_vals,
            u_col_ptr,
            u_rows,
            u_vals,
            diag,
            work,
            ..
        } = self;
        let y = &mut work[..n];
        // SAFETY: the invariants of `factor`'s doc comment, `perm` a permutation of 0..n (from
        // `new`), and rhs.len() == n (sliced).
        unsafe {
            for i in 0..n {
                *y.get_unchecked_mut(i) = *rhs.get_unchecked(*perm.get_unchecked(i));
            }
            for k in 0..n {
                let yk = *y.get_unchecked(k);
                if yk != 0.0 {
                    for s in *l_col_ptr.get_unchecked(k)..*l_col_ptr.get_unchecked(k + 1) {
                        let i = *l_rows.get_unchecked(s) as usize;
                        *y.get_unchecked_mut(i) -= *l_vals.get_unchecked(s) * yk;
                    }
                }
            }
            for j in (0..n).rev() {
                let yj = *y.get_unchecked(j) / *diag.get_unchecked(j);
                *y.get_unchecked_mut(j) = yj;
                if yj != 0.0 {
                    for s in *u_col_ptr.get_unchecked(j)..*u_col_ptr.get_unchecked(j + 1) {
                        let i = *u_rows.get_unchecked(s) as usize;
                        *y.get_unchecked_mut(i) -= *u_vals.get_unchecked(s) * yj;
                    }
                }
            }
            for i in 0..n {
                *rhs.get_unchecked_mut(*perm.get_unchecked(i)) = *y.get_unchecked(i);
                *y.get_unchecked_mut(i) = 0.0;
            }
        }
    }
}

/// max |v| over `values`, NaNs ignored (as `f64::max` does), in four independent lanes.
pub(super) fn max_abs(values: &[f64]) -> f64 {
    let mut lanes = [0.0f64; 4];
    let mut chunks = values.chunks_exact(4);
    for c in &mut chunks {
        for (m, v) in lanes.iter_mut().zip(c) {
            let a = v.abs();
            *m = if a > *m { a } else { *m };
        }
    }
    let mut m = lanes.into_iter().fold(0.0f64, f64::max);
    for v in chunks.remainder() {
        m = m.max(v.abs());
    }
    m
}
