//! DC power flow (MATPOWER's `makeBdc`/`dcpf`): B θ = P with b = 1/(x·τ) per branch, phase shifts
//! as injections, shunt conductances as loads. The reduced B (slack removed) is factorised once and
//! kept while its values are unchanged, so a change of injections costs one solve.

use num_complex::Complex64 as C;

use super::linsolve::{LinearSolver, Singular};
use super::model::BusModel;
use crate::grid::Network;

#[derive(Default)]
pub struct DcSolver {
    /// Reduced B pattern and values of the current factorisation.
    col_ptr: Vec<usize>,
    row_idx: Vec<usize>,
    values: Vec<f64>,
    slack: usize,
    n_bus: usize,
    solver: Option<LinearSolver>,
    /// What the kept factorisation was built from: energised branch ends and their (x, τ).
    /// When both are unchanged, `prepare` costs one comparison pass and no allocation.
    built_from: Vec<Option<(usize, usize)>>,
    built_x_tap: Vec<(f64, f64)>,
    rhs: Vec<f64>,
    p: Vec<f64>,
    theta: Vec<f64>,
}

/// The DC susceptance of branch `i`.
fn branch_b(net: &Network, i: usize) -> f64 {
    let br = &net.branches[i];
    1.0 / (br.x_pu * br.tap)
}

impl DcSolver {
    /// Forget what earlier solves left (`PowerFlow::set_history_free`): drop a factorisation
    /// that has switched to partial pivoting (the next `prepare` builds a static-pivot one
    /// again), and have the next solve check its residual as the first one after a
    /// factorisation does.
    pub fn forget_history(&mut self) {
        if self
            .solver
            .as_ref()
            .is_some_and(|s| s.kind() == "pivoting-sparse")
        {
            self.solver = None;
        }
        if let Some(s) = self.solver.as_mut() {
            s.recheck();
        }
    }

    /// Build the reduced B for this model; refactorise only if it differs from the kept one.
    /// Returns whether a factorisation happened.
    pub fn prepare(&mut self, net: &Network, model: &BusModel) -> Result<bool, Singular> {
        let nb = model.n_bus();
        let unchanged = self.solver.is_some()
            && self.slack == model.slack
            && self.n_bus == nb
            && self.built_from == model.branch_buses
            && self.built_x_tap.len() == net.branches.len()
            && self
                .built_x_tap
                .iter()
                .zip(&net.branches)
                .all(|(&(x, tap), br)| x == br.x_pu && tap == br.tap);
        if unchanged {
            return Ok(false);
        }
        let mut var = vec![usize::MAX; nb];
        for (k, &b) in model.pvpq.iter().enumerate() {
            var[b] = k;
        }
        // Reduced B has the pattern of Ybus without the slack row/column.
        let y = &model.ybus;
        let mut col_ptr = Vec::with_capacity(model.pvpq.len() + 1);
        let mut row_idx = Vec::with_capacity(y.row_idx.len());
        let mut position = vec![usize::MAX; y.row_idx.len()];
        col_ptr.push(0);
        for &k in &model.pvpq {
            for e in y.col_ptr[k]..y.col_ptr[k + 1] {
                let r = y.row_idx[e];
                if var[r] != usize::MAX {
                    position[e] = row_idx.len();
                    row_idx.push(var[r]);
                }
            }
            col_ptr.push(row_idx.len());
        }
        let mut values = vec![0.0; row_idx.len()];
        let entry = |col: usize, row: usize| -> Option<usize> {
            let range = y.col_ptr[col]..y.col_ptr[col + 1];
            let found = y.row_idx[range.clone()].binary_search(&row).ok()?;
            let p = position[range.start + found];
            (p != usize::MAX).then_some(p)
        };
        for (i, bb) in model.branch_buses.iter().enumerate() {
            let Some((f, t)) = *bb else { continue };
            let b = branch_b(net, i);
            for (col, row, val) in [(f, f, b), (t, t, b), (t, f, -b), (f, t, -b)] {
                if let Some(p) = entry(col, row) {
                    values[p] += val;
                }
            }
        }
        let same = self.solver.is_some()
            && self.slack == model.slack
            && self.n_bus == nb
            && self.col_ptr == col_ptr
            && self.row_idx == row_idx
            && self.values == values;
        if same {
            self.remember_build(net, model);
            return Ok(false);
        }
        let mut solver = LinearSolver::new(model.pvpq.len(), col_ptr.clone(), row_idx.clone());
        if let Err(e) = solver.factor(&values) {
            // Nothing kept describes this model now: the next `prepare` must rebuild.
            self.solver = None;
            return Err(e);
        }
        self.remember_build(net, model);
        self.col_ptr = col_ptr;
        self.row_idx = row_idx;
        self.values = values;
        self.slack = model.slack;
        self.n_bus = nb;
        self.solver = Some(solver);
        Ok(true)
    }

    /// The branch buses and reactances the kept factorisation was built from.
    fn remember_build(&mut self, net: &Network, model: &BusModel) {
        self.built_from.clone_from(&model.branch_buses);
        self.built_x_tap.clear();
        self.built_x_tap
            .extend(net.branches.iter().map(|br| (br.x_pu, br.tap)));
    }

    /// Bus angles (radians) for these injections; `prepare` must have been called for `model`.
    pub fn solve(&mut self, net: &Network, model: &BusModel, sbus: &[C]) -> &[f64] {
        let nb = model.n_bus();
        injections(net, model, sbus, &mut self.p);
        let p = &self.p;
        let theta_ref = model.slack_angle;
        self.rhs.clear();
        self.rhs.extend(model.pvpq.iter().map(|&b| p[b]));
        // Move the slack's known angle to the right-hand side: − B[pvpq, slack]·θ_ref.
        let branches = if theta_ref == 0.0 {
            &[][..]
        } else {
            &model.branch_buses[..]
        };
        for (i, bb) in branches.iter().enumerate() {
            let Some((f, t)) = *bb else { continue };
            let b = branch_b(net, i);
            if f == model.slack && t != model.slack {
                let k = model.pvpq.binary_search(&t).unwrap_or(usize::MAX);
                if k != usize::MAX {
                    self.rhs[k] += b * theta_ref;
                }
            }
            if t == model.slack && f != model.slack {
                let k = model.pvpq.binary_search(&f).unwrap_or(usize::MAX);
                if k != usize::MAX {
                    self.rhs[k] += b * theta_ref;
                }
            }
        }
        if let Some(solver) = self.solver.as_mut() {
            solver.solve_in_place(&mut self.rhs);
        }
        self.theta.clear();
        self.theta.resize(nb, theta_ref);
        for (k, &b) in model.pvpq.iter().enumerate() {
            self.theta[b] = self.rhs[k];
        }
        &self.theta
    }
}

/// Net active injection per bus for the DC model: generation − load − shunt conductance − the
/// phase-shifter equivalent injections, in pu.
pub fn injections(net: &Network, model: &BusModel, sbus: &[C], p: &mut Vec<f64>) {
    p.clear();
    p.extend(sbus.iter().map(|s| s.re));
    for (i, s) in net.shunts.iter().enumerate() {
        if let Some(b) = model.shunt_bus[i] {
            p[b] -= s.p_mw / net.base_mva;
        }
    }
    for (i, bb) in model.branch_buses.iter().enumerate() {
        let Some((f, t)) = *bb else { continue };
        let shift = net.branches[i].shift_deg.to_radians();
        if shift != 0.0 {
            let pf = -branch_b(net, i) * shift;
            p[f] -= pf;
            p[t] += pf;
        }
    }
}
