//! AC Newton-Raphson in polar form (MATPOWER's formulation). The Jacobian's sparsity pattern and
//! the map from every Ybus entry to its (up to four) Jacobian slots are built once per pattern;
//! each iteration only refills values and refactorises numerically (`linsolve`).

use num_complex::Complex64 as C;

use super::linsolve::LinearSolver;
use super::model::BusModel;

const NONE: u32 = u32::MAX;

/// Everything that depends only on the sparsity pattern of Ybus and the bus types.
pub struct NewtonPattern {
    ybus_col_ptr: Vec<usize>,
    ybus_row_idx: Vec<usize>,
    pq: Vec<usize>,
    slack: usize,
    /// Jacobian slots of each Ybus entry: dP/dθ, dP/d|V|, dQ/dθ, dQ/d|V|.
    slots: Vec<[u32; 4]>,
    npvpq: usize,
    /// Unknown index of θ per bus and of |V| per bus (NONE where not an unknown).
    theta_var: Vec<u32>,
    vm_var: Vec<u32>,
    jac_values: Vec<f64>,
    solver: LinearSolver,
    dense_max: usize,
}

impl NewtonPattern {
    pub fn matches(&self, model: &BusModel, dense_max: usize) -> bool {
        self.dense_max == dense_max
            && self.slack == model.slack
            && self.pq == model.pq
            && self.ybus_col_ptr == model.ybus.col_ptr
            && self.ybus_row_idx == model.ybus.row_idx
    }

    pub fn new(model: &BusModel, dense_max: usize) -> NewtonPattern {
        let nb = model.n_bus();
        let npvpq = model.pvpq.len();
        let npq = model.pq.len();
        let mut theta_var = vec![NONE; nb];
        let mut vm_var = vec![NONE; nb];
        for (k, &b) in model.pvpq.iter().enumerate() {
            theta_var[b] = k as u32;
        }
        for (k, &b) in model.pq.iter().enumerate() {
            vm_var[b] = (npvpq + k) as u32;
        }
        let n = npvpq + npq;
        let y = &model.ybus;
        let mut slots = vec![[NONE; 4]; y.row_idx.len()];
        let mut col_ptr = Vec::with_capacity(n + 1);
        let mut row_idx = Vec::new();
        col_ptr.push(0);
        // θ columns then |V| columns; inside a column P rows (sorted) then Q rows (sorted).
        for (block, buses) in [(0usize, &model.pvpq), (1usize, &model.pq)] {
            for &k in buses.iter() {
                for (row_block, vars) in [(0usize, &theta_var), (1usize, &vm_var)] {
                    for e in y.col_ptr[k]..y.col_ptr[k + 1] {
                        let i = y.row_idx[e];
                        if vars[i] != NONE {
                            slots[e][row_block * 2 + block] = row_idx.len() as u32;
                            row_idx.push(vars[i] as usize);
                        }
                    }
                }
                col_ptr.push(row_idx.len());
            }
        }
        let nnz = row_idx.len();
        NewtonPattern {
            ybus_col_ptr: y.col_ptr.clone(),
            ybus_row_idx: y.row_idx.clone(),
            pq: model.pq.clone(),
            slack: model.slack,
            slots,
            npvpq,
            theta_var,
            vm_var,
            jac_values: vec![0.0; nnz],
            solver: LinearSolver::with_threshold(n, col_ptr, row_idx, dense_max),
            dense_max,
        }
    }

    /// A copy for another topology with the same pattern (its symbolic analysis is the expensive
    /// part of a first solve); None once the solver pivots (see `LinearSolver::try_clone`).
    pub fn try_clone(&self) -> Option<NewtonPattern> {
        Some(NewtonPattern {
            ybus_col_ptr: self.ybus_col_ptr.clone(),
            ybus_row_idx: self.ybus_row_idx.clone(),
            pq: self.pq.clone(),
            slack: self.slack,
            slots: self.slots.clone(),
            npvpq: self.npvpq,
            theta_var: self.theta_var.clone(),
            vm_var: self.vm_var.clone(),
            jac_values: self.jac_values.clone(),
            solver: self.solver.try_clone()?,
            dense_max: self.dense_max,
        })
    }

    /// Heap bytes held, roughly (for bounding caches of patterns).
    pub fn approx_bytes(&self) -> usize {
        let (n, jac, factor) = self.sizes();
        let factor = factor.unwrap_or(4 * jac);
        // Ybus pattern + slots; Jacobian values, rows, kept values; factor rows and values;
        // per-unknown vectors.
        self.ybus_row_idx.len() * 24 + jac * 24 + factor * 12 + n * 64
    }

    /// Hash of what `matches` compares, to find a pattern for a model without comparing all.
    pub fn key_of(model: &BusModel, dense_max: usize) -> u64 {
        use std::hash::{Hash, Hasher};
        let mut h = std::collections::hash_map::DefaultHasher::new();
        (
            dense_max,
            model.slack,
            &model.pq,
            &model.ybus.col_ptr,
            &model.ybus.row_idx,
        )
            .hash(&mut h);
        h.finish()
    }

    pub fn dense_max(&self) -> usize {
        self.dense_max
    }

    /// (unknowns, Jacobian entries, factor entries)
    pub fn sizes(&self) -> (usize, usize, Option<usize>) {
        (
            self.npvpq + self.pq.len(),
            self.jac_values.len(),
            self.solver.factor_nnz(),
        )
    }

    pub fn solver_kind(&self) -> &'static str {
        self.solver.kind()
    }

    /// See [`LinearSolver::static_factors_accurate`].
    pub fn static_factors_accurate(&mut self) -> bool {
        self.solver.static_factors_accurate()
    }

    /// Switch the linear solver to partial pivoting for good; false if it already pivots.
    pub fn force_pivoting(&mut self) -> bool {
        self.solver.force_pivoting()
    }
}

/// Work buffers reused across solves.
#[derive(Default)]
pub struct NewtonWork {
    /// Ybus·V: after `solve` returns, of the voltages it wrote (every exit follows the mismatch
    /// evaluation of the current iterate, or leaves it unchanged).
    ibus: Vec<C>,
    rhs: Vec<f64>,
    vm: Vec<f64>,
    va: Vec<f64>,
}

impl NewtonWork {
    /// Ybus·V of the voltages the last `solve` returned.
    pub fn bus_currents(&self) -> &[C] {
        &self.ibus
    }
}

pub struct NewtonOutcome {
    pub converged: bool,
    pub iterations: usize,
    /// Largest |mismatch| over the equations at the end (pu).
    pub max_mismatch: f64,
}

/// Solve from the polar start (`vm0`, `va0`); the solution is written to `v`.
#[allow(clippy::too_many_arguments)]
pub fn solve(
    model: &BusModel,
    pattern: &mut NewtonPattern,
    sbus: &[C],
    vm0: &[f64],
    va0: &[f64],
    v: &mut Vec<C>,
    tol: f64,
    max_iter: usize,
    work: &mut NewtonWork,
) -> NewtonOutcome {
    let nb = model.n_bus();
    let y = &model.ybus;
    let nunk = pattern.npvpq + pattern.pq.len();
    work.ibus.resize(nb, C::new(0.0, 0.0));
    work.rhs.resize(nunk, 0.0);
    work.vm.clear();
    work.vm.extend_from_slice(vm0);
    work.va.clear();
    work.va.extend_from_slice(va0);
    v.clear();
    v.extend(vm0.iter().zip(va0).map(|(&m, &a)| C::from_polar(m, a)));
    assert!(
        v.len() == nb && pattern.theta_var.len() == nb && pattern.vm_var.len() == nb,
        "Newton start or pattern does not match the model's {nb} buses"
    );

    let mut iterations = 0;
    loop {
        // Mismatch F = [ΔP(pvpq); ΔQ(pq)] with ΔS = V·conj(Y V) − S.
        y.mul_vec(v, &mut work.ibus);
        let mut max_mis: f64 = 0.0;
        // `f64::max` drops a NaN operand, so NaN mismatches (an iterate that overflowed) would
        // leave `max_mis` small and pass as converged: they are counted on their own.
        let mut nan_mismatch = false;
        let per_bus = v
            .iter()
            .zip(&work.ibus)
            .zip(&sbus[..nb])
            .zip(pattern.theta_var.iter().zip(&pattern.vm_var));
        for (((&vi, ii), &si), (&tv, &vv)) in per_bus {
            let mis = vi * ii.conj() - si;
            if tv != NONE {
                work.rhs[tv as usize] = mis.re;
                max_mis = max_mis.max(mis.re.abs());
                nan_mismatch |= mis.re.is_nan();
            }
            if vv != NONE {
                work.rhs[vv as usize] = mis.im;
                max_mis = max_mis.max(mis.im.abs());
                nan_mismatch |= mis.im.is_nan();
            }
        }
        if nan_mismatch {
            max_mis = f64::NAN;
        }
        if !max_mis.is_finite() {
            return NewtonOutcome {
                converged: false,
                iterations,
                max_mismatch: max_mis,
            };
        }
        if max_mis < tol {
            return NewtonOutcome {
                converged: true,
                iterations,
                max_mismatch: max_mis,
            };
        }
        if iterations >= max_iter {
            return NewtonOutcome {
                converged: false,
                iterations,
                max_mismatch: max_mis,
            };
        }
        iterations += 1;

        fill_jacobian(model, pattern, v, &work.ibus, &work.vm);
        if pattern.solver.factor(&pattern.jac_values).is_err() {
            return NewtonOutcome {
                converged: false,
                iterations,
                max_mismatch: max_mis,
            };
        }
        // Newton verifies its own steps through the mismatch; an unusable static pivot order
        // shows up as non-convergence, which the caller retries with pivoting.
        pattern.solver.solve_in_place_unverified(&mut work.rhs);

        let per_bus = v
            .iter_mut()
            .zip(work.va.iter_mut().zip(work.vm.iter_mut()))
            .zip(pattern.theta_var.iter().zip(&pattern.vm_var));
        for ((vi, (va, vm)), (&tv, &vv)) in per_bus {
            if tv != NONE {
                *va -= work.rhs[tv as usize];
            }
            if vv != NONE {
                *vm -= work.rhs[vv as usize];
            }
            let (s, c) = va.sin_cos();
            *vi = C::new(*vm * c, *vm * s);
        }
    }
}

fn fill_jacobian(model: &BusModel, p: &mut NewtonPattern, v: &[C], ibus: &[C], vm: &[f64]) {
    let y = &model.ybus;
    let jac = &mut p.jac_values;
    for k in 0..model.n_bus() {
        let vk = v[k];
        let inv_vm_k = 1.0 / vm[k];
        for e in y.col_ptr[k]..y.col_ptr[k + 1] {
            let slots = p.slots[e];
            if slots == [NONE; 4] {
                continue;
            }
            let i = y.row_idx[e];
            let a = v[i] * (y.values[e] * vk).conj();
            // dS_i/dθ_k = −j·a, dS_i/d|V_k| = a/|V_k| off the diagonal.
            let mut ds_dth = C::new(a.im, -a.re);
            let mut ds_dvm = a * inv_vm_k;
            if i == k {
                let vi_ic = v[i] * ibus[i].conj();
                ds_dth += C::new(-vi_ic.im, vi_ic.re);
                ds_dvm += ibus[i].conj() * v[i] * inv_vm_k;
            }
            let vals = [ds_dth.re, ds_dvm.re, ds_dth.im, ds_dvm.im];
            for (slot, val) in slots.iter().zip(vals) {
                if *slot != NONE {
                    jac[*slot as usize] = val;
                }
            }
        }
    }
}
