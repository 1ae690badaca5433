//! grid2op's redispatching (spec §3.3) with its storage units and curtailment: target/actual
//! dispatch bookkeeping, the storage units' charge and power (grid2op 1.12.6
//! `Environment/dispatch/storageModule.py`, `StorageModule.compute`), the curtailment limits
//! (`curtailmentModule.py`, `CurtailmentModule.compute`) and the one balancing problem that makes
//! the dispatchable generators absorb all three (`DefaultRedispatchSolver.solve`, called from
//! `BaseEnv._make_redisp`): the weighted least-squares split of the power to compensate
//! (`dispatch_contributions`: the change of the storage units' power minus the change of the
//! curtailed MW) over the participating generators, built as grid2op builds it and solved by
//! the same SLSQP iterations as scipy's (`dispatch_split`, `slsqp`). grid2op's objective only
//! weights the generators already redispatched, so its optimum is not unique and the point
//! SLSQP stops at (often after a few iterations) is what grid2op plays: that point is
//! reproduced, not the exact optimum.
//! grid2op's defaults are the only storage parameters implemented (INIT_STORAGE_CAPACITY 0.5,
//! ACTIVATE_STORAGE_LOSS on, LIMIT_INFEASIBLE_CURTAILMENT_STORAGE_ACTION off; see
//! `dataset_params`).

use crate::env::dispatch_split::{self, GenInput, SolvedSplits};
use crate::grid::grid2op::GenCharacteristics;
use crate::grid::storage_charac::StorageCharacteristics;

const EPS_BOUND: f64 = 5e-5;

/// Hours per environment step (grid2op's `delta_time_seconds / 3600` on the 5-minute datasets).
const STEP_HOURS: f64 = 300.0 / 3600.0;
/// grid2op's `INIT_STORAGE_CAPACITY` default: the share of Emax a unit holds at reset.
const INIT_STORAGE_CAPACITY: f64 = 0.5;

#[derive(Debug, PartialEq)]
pub struct DispatchState {
    pub target: Vec<f64>,
    pub actual: Vec<f64>,
    pub already_modified: Vec<bool>,
    /// Chronic P of the previous step after curtailment (new_p(t−1)).
    pub prev_new_p: Vec<f64>,
    /// Energy in each storage unit (MWh).
    pub storage_charge: Vec<f64>,
    /// The charge before this step's action (restored when the action is cancelled).
    storage_prev_charge: Vec<f64>,
    /// Power each storage unit absorbs this step (MW, load convention; 0 when not acted on).
    pub storage_power: Vec<f64>,
    /// Σ storage power of the previous step, and this step's change of it: what the generators
    /// must add (grid2op's `_amount_storage_prev` / `_amount_storage`).
    amount_storage_prev: f64,
    amount_storage: f64,
    /// Curtailment limit per generator, ratio of Pmax (1 = not curtailed), kept until changed.
    pub curtail_limit: Vec<f64>,
    /// MW the curtailment removes from each generator this step (≥ 0; grid2op's
    /// `curtailment_mw`).
    pub curtailed_mw: Vec<f64>,
    /// MW the curtailment removes this step (≤ 0) and its change since the previous step
    /// (grid2op's `_sum_curtailment_mw_prev` / `_sum_curtailment_mw`).
    sum_curtailment_prev: f64,
    sum_curtailment: f64,
    /// How far the last `balance` was from infeasible: MW left between the generators' change
    /// (the chronic's increments and what storage and curtailment hand them) and the nearer of
    /// the ramp and Pmin/Pmax bounds of the generators that absorbed it; None when it had
    /// nothing to balance (or was infeasible).
    pub ramp_slack_mw: Option<f64>,
}

clone_reusing!(DispatchState {
    target,
    actual,
    already_modified,
    prev_new_p,
    storage_charge,
    storage_prev_charge,
    storage_power,
    amount_storage_prev,
    amount_storage,
    curtail_limit,
    curtailed_mw,
    sum_curtailment_prev,
    sum_curtailment,
    ramp_slack_mw,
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

/// Whether a curtailment limit is in force (grid2op's `abs(limit - 1) >= 1e-7`).
fn is_curtailed(limit: f64) -> bool {
    (limit - 1.0).abs() >= 1e-7
}

impl DispatchState {
    /// The state at reset (grid2op's `StorageModule.reset`, `CurtailmentModule.reset`): each
    /// storage unit at INIT_STORAGE_CAPACITY × Emax plus one step of its loss, no curtailment.
    pub fn new(n_gen: usize, storage: &[StorageCharacteristics]) -> DispatchState {
        let charge: Vec<f64> = storage
            .iter()
            .map(|s| INIT_STORAGE_CAPACITY * s.emax_mwh + s.loss_mw * STEP_HOURS)
            .collect();
        DispatchState {
            target: vec![0.0; n_gen],
            actual: vec![0.0; n_gen],
            already_modified: vec![false; n_gen],
            prev_new_p: vec![0.0; n_gen],
            storage_prev_charge: charge.clone(),
            storage_charge: charge,
            storage_power: vec![0.0; storage.len()],
            amount_storage_prev: 0.0,
            amount_storage: 0.0,
            curtail_limit: vec![1.0; n_gen],
            curtailed_mw: vec![0.0; n_gen],
            sum_curtailment_prev: 0.0,
            sum_curtailment: 0.0,
            ramp_slack_mw: None,
        }
    }

    /// A live state's redispatch (`Env::restore_live`): the targets and actual dispatch it
    /// observed, and which generators grid2op counts as redispatched (`already_modified_gen`,
    /// which weighs them in the balancing's objective and makes a new redispatch add to their
    /// target): those with a target (`|target| ≥ 1e-7`, grid2op's own test of one). grid2op keeps
    /// the flag once set, so an observation cannot tell two cases: a generator redispatched back
    /// to a target of exactly 0, and one first redispatched by a refused action while its actual
    /// dispatch was exactly 0 (its target is then 0 again, `apply_action`).
    pub fn restore_redispatch(&mut self, target: &[f64], actual: &[f64]) {
        self.target.clone_from_slice(target);
        self.actual.clone_from_slice(actual);
        for (m, t) in self.already_modified.iter_mut().zip(target) {
            *m = t.abs() >= 1e-7;
        }
    }

    /// A live state's storage units (`Env::restore_live`): their charge and the power they took
    /// in the observed step, from which the next step's change of storage power is measured.
    pub fn restore_storage(&mut self, charge: &[f64], power: &[f64]) {
        self.storage_charge.clone_from_slice(charge);
        self.storage_prev_charge.clone_from_slice(charge);
        self.storage_power.clone_from_slice(power);
        self.amount_storage_prev = power.iter().sum();
    }

    /// A live state's curtailment (`Env::restore_live`): the limits in force and the MW they
    /// removed from each generator in the observed step (empty: not measured, taken as none),
    /// from which the next step's change of curtailed MW is measured (grid2op's
    /// `sum_curtailment_mw_prev`: the sum over the curtailed generators of P after the limit
    /// minus P before it).
    pub fn restore_curtailment(&mut self, limit: &[f64], removed_mw: &[f64]) {
        self.curtail_limit.clone_from_slice(limit);
        self.curtailed_mw.iter_mut().for_each(|x| *x = 0.0);
        self.sum_curtailment_prev = 0.0;
        if removed_mw.len() == limit.len() {
            self.curtailed_mw.clone_from_slice(removed_mw);
            self.sum_curtailment_prev = -limit
                .iter()
                .zip(removed_mw)
                .filter(|(l, _)| is_curtailed(**l))
                .map(|(_, mw)| mw)
                .sum::<f64>();
        }
    }

    /// This step's storage action (MW per unit, load convention), as grid2op's
    /// `StorageModule.compute`: the charge moves by p × Δt × efficiency (charging efficiency
    /// when charging, 1 / discharging efficiency when discharging), is clipped to [Emin, Emax]
    /// with the power cut to what the clipped charge allows, and the losses are withdrawn.
    pub fn apply_storage(&mut self, action: &[f64], storage: &[StorageCharacteristics]) {
        self.storage_prev_charge.clone_from(&self.storage_charge);
        self.storage_power.iter_mut().for_each(|p| *p = 0.0);
        let acted = |p: f64| p.is_finite() && p.abs() >= 1e-7;
        if action.iter().any(|&p| acted(p)) {
            for (k, (&p, c)) in action.iter().zip(storage).enumerate() {
                if !acted(p) {
                    continue;
                }
                let efficiency = if p > 0.0 {
                    c.charging_efficiency
                } else if p < 0.0 {
                    1.0 / c.discharging_efficiency
                } else {
                    1.0
                };
                self.storage_charge[k] += p * STEP_HOURS * efficiency;
                self.storage_power[k] = p;
            }
            for (k, c) in storage.iter().enumerate() {
                if self.storage_charge[k] > c.emax_mwh {
                    let delta = self.storage_charge[k] - c.emax_mwh;
                    self.storage_power[k] -= delta / STEP_HOURS / c.charging_efficiency;
                    self.storage_charge[k] = c.emax_mwh;
                }
            }
            for (k, c) in storage.iter().enumerate() {
                if self.storage_charge[k] < c.emin_mwh {
                    let delta = self.storage_charge[k] - c.emin_mwh;
                    self.storage_power[k] -= delta / STEP_HOURS * c.discharging_efficiency;
                    self.storage_charge[k] = c.emin_mwh;
                }
            }
            self.amount_storage = self.storage_power.iter().sum();
        } else {
            self.amount_storage = 0.0;
        }
        let now = self.amount_storage;
        self.amount_storage -= self.amount_storage_prev;
        self.amount_storage_prev = now;
        self.withdraw_storage_losses(storage);
    }

    /// What grid2op does to the storage units when the redispatch of the action is invalid
    /// (`BaseEnv._aux_apply_redisp`): the charge goes back to its value before the action and
    /// loses one step of losses, the power to compensate drops the action's storage power; the
    /// units' power itself is left as the action set it.
    fn cancel_storage(&mut self, storage: &[StorageCharacteristics]) {
        self.storage_charge.clone_from(&self.storage_prev_charge);
        self.amount_storage -= self.amount_storage_prev;
        self.withdraw_storage_losses(storage);
    }

    fn withdraw_storage_losses(&mut self, storage: &[StorageCharacteristics]) {
        for (charge, c) in self.storage_charge.iter_mut().zip(storage) {
            *charge = (*charge - c.loss_mw * STEP_HOURS).max(0.0);
        }
    }

    /// This step's curtailment (`CurtailmentModule.compute`): the action's limits (−1 = keep)
    /// on the renewable generators, then every curtailed generator's chronic P capped at
    /// limit × Pmax. Returns the chronic P `new_p` after curtailment when some generator is
    /// curtailed (`None`: `new_p` as it is).
    pub fn apply_curtailment(
        &mut self,
        action: &[f64],
        new_p: &[f64],
        gens: &[GenCharacteristics],
    ) -> Option<Vec<f64>> {
        let modifies = action.iter().any(|&r| r != -1.0);
        if !(modifies || self.curtail_limit.iter().any(|&l| is_curtailed(l))) {
            self.sum_curtailment = -self.sum_curtailment_prev;
            self.sum_curtailment_prev = 0.0;
            self.curtailed_mw.iter_mut().for_each(|x| *x = 0.0);
            return None;
        }
        for (g, &r) in action.iter().enumerate() {
            if r != -1.0 && gens[g].renewable() {
                self.curtail_limit[g] = r;
            }
        }
        let mut removed = 0.0;
        let mut limited = Vec::with_capacity(new_p.len());
        for (g, &p) in new_p.iter().enumerate() {
            let after = self.curtailed_p(g, p, gens);
            removed += after - p;
            self.curtailed_mw[g] = p - after;
            limited.push(after);
        }
        self.sum_curtailment = removed - self.sum_curtailment_prev;
        self.sum_curtailment_prev = removed;
        Some(limited)
    }

    /// The chronic P of generator `g` after its curtailment limit.
    pub fn curtailed_p(&self, g: usize, p: f64, gens: &[GenCharacteristics]) -> f64 {
        let limit = self.curtail_limit[g];
        if is_curtailed(limit) {
            p.min(gens[g].pmax_mw * limit)
        } else {
            p
        }
    }

    /// What the dispatchable generators must produce on top of the chronics this step, per
    /// source (grid2op's `dispatch_contributions`): storage, curtailment.
    fn contributions(&self) -> [f64; 2] {
        [self.amount_storage, -self.sum_curtailment]
    }

    /// Apply the agent's redispatch δ to the targets (grid2op's `_get_already_modified_gen`): a
    /// generator already redispatched adds δ to its target, one redispatched for the first time
    /// (|δ| > 1e-7 in float32, as grid2op compares its float32 action) starts from its actual
    /// dispatch and counts as redispatched from then on. A target outside ±(Pmax − Pmin)
    /// refuses the redispatch as grid2op's `_prepare_redisp` does: δ is subtracted again, so a
    /// generator redispatched for the first time keeps its actual dispatch as target and stays
    /// counted as redispatched (the balancing then weighs it, and its next redispatch adds to
    /// that target); this step's storage action is cancelled.
    pub fn apply_action(
        &mut self,
        delta: &[f64],
        gens: &[GenCharacteristics],
        storage: &[StorageCharacteristics],
    ) -> DispatchOutcome {
        // grid2op's float32 targets (when the split follows SLSQP).
        let float32 = self.follows_slsqp();
        let add = |a: f64, b: f64| {
            if float32 {
                f64::from(a as f32 + b as f32)
            } else {
                a + b
            }
        };
        for (g, &d) in delta.iter().enumerate() {
            if self.already_modified[g] {
                if d != 0.0 {
                    self.target[g] = add(self.target[g], d);
                }
            } else if (d as f32).abs() > 1e-7_f32 {
                self.already_modified[g] = true;
                self.target[g] = add(self.actual[g], d);
            }
        }
        let Some((g, span)) = gens.iter().enumerate().find_map(|(g, c)| {
            let span = c.pmax_mw - c.pmin_mw;
            (self.target[g] > span || self.target[g] < -span).then_some((g, span))
        }) else {
            return DispatchOutcome::Ok;
        };
        let msg = format!(
            "target dispatch {} MW of generator {g} is outside [{}, {span}]",
            self.target[g], -span
        );
        // `_target_dispatch -= redispatch`, over every generator; the flags stay as set.
        for (t, &d) in self.target.iter_mut().zip(delta) {
            if d != 0.0 {
                *t = add(*t, -d);
            }
        }
        if !storage.is_empty() {
            self.cancel_storage(storage);
        }
        DispatchOutcome::InvalidTarget(msg)
    }

    /// Update `actual` for this step's chronic setpoints `new_p` (after curtailment), the
    /// generators also absorbing the change of storage power and of curtailed MW.
    /// `solved` keeps the last splits solved (the same result for the same problem).
    pub fn balance(
        &mut self,
        new_p: &[f64],
        gens: &[GenCharacteristics],
        solved: &mut SolvedSplits,
    ) -> DispatchOutcome {
        let outcome = self.balance_within_ramps(new_p, gens, solved);
        if matches!(outcome, DispatchOutcome::Infeasible(_)) {
            self.ramp_slack_mw = None;
        }
        outcome
    }

    fn balance_within_ramps(
        &mut self,
        new_p: &[f64],
        gens: &[GenCharacteristics],
        solved: &mut SolvedSplits,
    ) -> DispatchOutcome {
        let n = new_p.len();
        let sum_actual: f64 = self.actual.iter().sum();
        let max_gap = (0..n)
            .map(|g| (self.actual[g] - self.target[g]).abs())
            .fold(0.0, f64::max);
        let contributions = self.contributions();
        let compensate: f64 = contributions.iter().sum();
        self.ramp_slack_mw = None;
        if sum_actual.abs() < TOL && max_gap < TOL && contributions.iter().all(|c| c.abs() < TOL) {
            self.prev_new_p.copy_from_slice(new_p);
            return DispatchOutcome::Ok;
        }
        let incr: Vec<f64> = (0..n).map(|g| new_p[g] - self.prev_new_p[g]).collect();
        let dispatchable = |g: usize| gens[g].redispatchable();
        let participates = |g: usize| {
            dispatchable(g)
                && (new_p[g] > 0.0
                    || self.actual[g].abs() >= 1e-7
                    || self.target[g] != self.actual[g])
        };
        let bounds = |set: &[usize]| {
            let s: f64 = set.iter().map(|&g| incr[g]).sum::<f64>() + compensate;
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
            (s, up, down)
        };
        let feasible = |(s, up, down): (f64, f64, f64)| s <= up && s >= down;
        let mut set: Vec<usize> = (0..n).filter(|&g| participates(g)).collect();
        let mut found = bounds(&set);
        if !feasible(found) {
            set = (0..n).filter(|&g| dispatchable(g)).collect();
            found = bounds(&set);
            if !feasible(found) {
                return DispatchOutcome::Infeasible(
                    "no redispatch balances the chronic ramps".into(),
                );
            }
        }
        let (total, up, down) = found;
        self.ramp_slack_mw = Some((up - total).min(total - down));
        if set.is_empty() {
            self.prev_new_p.copy_from_slice(new_p);
            return DispatchOutcome::Ok;
        }
        if !self.follows_slsqp() {
            return self.exact_split(&set, new_p, &incr, compensate, gens);
        }
        // grid2op's DefaultRedispatchSolver: its float32 inputs, scaling and x0, scipy's SLSQP.
        let f32_of = |v: f64| v as f32;
        let inputs: Vec<GenInput> = set
            .iter()
            .map(|&g| GenInput {
                target: f32_of(self.target[g]),
                actual: f32_of(self.actual[g]),
                modified: self.already_modified[g],
                new_p: f32_of(new_p[g]),
                // new_p − (gen_activeprod_t_redisp − actual), the middle term stored as
                // float32(new_p(t−1) + actual) by grid2op.
                incr: f32_of(new_p[g])
                    - ((f32_of(self.prev_new_p[g]) + f32_of(self.actual[g]))
                        - f32_of(self.actual[g])),
                pmin: f32_of(gens[g].pmin_mw),
                pmax: f32_of(gens[g].pmax_mw),
                ramp_up: f32_of(gens[g].max_ramp_up),
                ramp_down: f32_of(gens[g].max_ramp_down),
            })
            .collect();
        let scale_x = f64::from(
            self.actual
                .iter()
                .map(|&a| f32_of(a).abs())
                .fold(0.0f32, f32::max)
                .max(1.0),
        );
        let any_started = (0..n).any(|g| f32_of(self.target[g]).abs() >= 1e-7)
            || self.already_modified.iter().any(|&m| m);
        // grid2op's float32 contributions, summed in float64 (`total_power_to_compensate`).
        let to_compensate =
            f64::from(f32_of(contributions[0])) - f64::from(f32_of(-contributions[1]));
        let problem = dispatch_split::build(&inputs, scale_x, any_started, to_compensate);
        let res = solved.solve(&problem);
        if !problem.accepts(&res) {
            return DispatchOutcome::Infeasible(format!(
                "the redispatch solver (SLSQP) stopped with exit mode {} after {} iterations",
                res.mode, res.nit
            ));
        }
        for (k, &g) in set.iter().enumerate() {
            self.actual[g] =
                f64::from((f64::from(f32_of(self.actual[g])) + res.x[k] * scale_x) as f32);
        }
        self.prev_new_p.copy_from_slice(new_p);
        DispatchOutcome::Ok
    }

    /// Whether the split follows grid2op's SLSQP iterations: on a grid with storage units, or
    /// once curtailment has been used; otherwise `exact_split`.
    fn follows_slsqp(&self) -> bool {
        !self.storage_charge.is_empty()
            || self.sum_curtailment != 0.0
            || self.sum_curtailment_prev != 0.0
            || self.curtail_limit.iter().any(|&l| l != 1.0)
    }

    /// Without storage units nor curtailment (the 14- and 36-bus grids) the split is the exact
    /// weighted optimum: grid2op's SLSQP path reproduces grid2op's dispatch there too, but the
    /// committed fixtures of those grids were matched with this one and it stays bit for bit.
    fn exact_split(
        &mut self,
        set: &[usize],
        new_p: &[f64],
        incr: &[f64],
        compensate: f64,
        gens: &[GenCharacteristics],
    ) -> DispatchOutcome {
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
        if lo.iter().sum::<f64>() > compensate
            || hi.iter().sum::<f64>() < compensate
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
        let x = weighted_projection(&aim, &weights, &lo, &hi, compensate);
        for (k, &g) in set.iter().enumerate() {
            self.actual[g] += x[k];
        }
        self.prev_new_p.copy_from_slice(new_p);
        DispatchOutcome::Ok
    }
}

/// argmin Σ c_i (x_i − z_i)² subject to Σx = total and lo ≤ x ≤ hi (assumed feasible):
/// x_i = clip(z_i − λ / c_i), with λ found by bisection.
fn weighted_projection(z: &[f64], c: &[f64], lo: &[f64], hi: &[f64], total: f64) -> Vec<f64> {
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
        if at(mid).iter().sum::<f64>() > total {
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
            0.0,
        );
        assert!((x.iter().sum::<f64>()).abs() < 1e-9);
        assert!((x[0] - 4.90005).abs() < 1e-9);
        assert!(
            (x[1] + 1.950025).abs() < 1e-6 && (x[2] + 2.950025).abs() < 1e-6,
            "{x:?}"
        );
    }

    fn thermal(pmax_mw: f64, ramp: f64) -> GenCharacteristics {
        GenCharacteristics {
            name: String::new(),
            kind: "thermal".into(),
            pmin_mw: 0.0,
            pmax_mw,
            max_ramp_up: ramp,
            max_ramp_down: ramp,
            min_up_time: 0.0,
            min_down_time: 0.0,
            marginal_cost: 0.0,
            startup_cost: 0.0,
            shutdown_cost: 0.0,
        }
    }

    /// Two thermal units at 50 MW with ramps of 5 MW, +2 / −2 MW of a +3 / −3 MW redispatch: the
    /// chronic asking them for 7 MW more leaves 10 − 7 = 3 MW of ramp (by hand: up to
    /// min(100 − 52, 5) + min(100 − 48, 5) = 10, down to −10); 10 MW more leaves exactly 0, 11 MW
    /// more is infeasible, and a state with nothing to balance has no slack to report.
    #[test]
    fn the_ramp_slack_is_the_distance_to_infeasible() {
        let gens = [thermal(100.0, 5.0), thermal(100.0, 5.0)];
        let mut solved = SolvedSplits::default();
        let start = |state: &mut DispatchState| {
            state.prev_new_p = vec![50.0, 50.0];
            state.actual = vec![2.0, -2.0];
            state.target = vec![3.0, -3.0];
            state.already_modified = vec![true, true];
        };
        let mut state = DispatchState::new(2, &[]);
        start(&mut state);
        assert_eq!(
            state.balance(&[53.0, 54.0], &gens, &mut solved),
            DispatchOutcome::Ok
        );
        let slack = state.ramp_slack_mw.expect("a slack");
        assert!((slack - 3.0).abs() < 1e-9, "{slack}");
        let mut state = DispatchState::new(2, &[]);
        start(&mut state);
        assert_eq!(
            state.balance(&[55.0, 55.0], &gens, &mut solved),
            DispatchOutcome::Ok
        );
        assert_eq!(state.ramp_slack_mw, Some(0.0));
        let mut state = DispatchState::new(2, &[]);
        start(&mut state);
        assert!(matches!(
            state.balance(&[55.0, 56.0], &gens, &mut solved),
            DispatchOutcome::Infeasible(_)
        ));
        assert_eq!(state.ramp_slack_mw, None);
        let mut idle = DispatchState::new(2, &[]);
        assert_eq!(
            idle.balance(&[60.0, 60.0], &gens, &mut solved),
            DispatchOutcome::Ok
        );
        assert_eq!(idle.ramp_slack_mw, None);
    }
}
