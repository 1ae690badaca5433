//! Power-flow results from bus voltages: branch flows and currents on both sides, rho against the
//! origin-side thermal limit, generator P/Q (the slack absorbs the losses; reactive power at a bus
//! with several voltage-controlling generators is shared as MATPOWER/PYPOWER do).

use num_complex::Complex64 as C;

use super::model::{BusModel, BusType};
use super::newton::NewtonOutcome;
use crate::grid::Network;

#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct BusVoltage {
    /// Electrical node (busbar 2 of sub s is s + n_sub).
    pub id: usize,
    pub vm_pu: f64,
    pub va_deg: f64,
    pub v_kv: f64,
}

#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct BranchFlow {
    pub id: usize,
    pub connected: bool,
    pub p_or_mw: f64,
    pub q_or_mvar: f64,
    pub a_or_a: f64,
    pub v_or_kv: f64,
    pub p_ex_mw: f64,
    pub q_ex_mvar: f64,
    pub a_ex_a: f64,
    pub v_ex_kv: f64,
    /// a_or / thermal limit; None where the data define no limit.
    pub rho: Option<f64>,
}

#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct GenOutput {
    pub id: usize,
    pub connected: bool,
    pub p_mw: f64,
    pub q_mvar: f64,
    pub v_kv: f64,
}

/// `Default` is an empty solution, for `ac_solution` / `dc_solution` to fill.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct Solution {
    pub converged: bool,
    pub iterations: usize,
    /// Largest power mismatch at the end (pu on the system base).
    pub max_mismatch: f64,
    pub buses: Vec<BusVoltage>,
    pub branches: Vec<BranchFlow>,
    pub gens: Vec<GenOutput>,
    /// Time spent inside the solver (Jacobian, factorisations, solves, mismatches), seconds.
    #[serde(skip)]
    pub solver_seconds: f64,
}

impl Solution {
    pub fn max_rho(&self) -> f64 {
        self.branches
            .iter()
            .filter_map(|b| b.rho)
            .fold(0.0, f64::max)
    }
}

/// Current in A from apparent power and voltage; NaN (serialised as null) when the voltage base
/// is unknown, 0 for a dead end.
fn current_a(s_mva: C, v_kv: f64) -> f64 {
    if v_kv.is_nan() {
        f64::NAN
    } else if v_kv > 0.0 {
        modulus(s_mva) / (3f64.sqrt() * v_kv) * 1000.0
    } else {
        0.0
    }
}

/// Scratch vectors of the results computation, kept by the engine between solves.
#[derive(Default)]
pub struct ResultsWork {
    /// Complex power injected per bus (MVA).
    s_inj: Vec<C>,
    gens: GenWork,
}

/// Scratch vectors of `generator_outputs`.
#[derive(Default)]
struct GenWork {
    load_at: Vec<C>,
    fixed_q: Vec<f64>,
    controlling: Vec<(usize, usize)>,
}

/// The AC results for voltages `v` (`angles`: their `arg`; `ibus`: Ybus·v), written into `out`
/// (its vectors are reused).
#[allow(clippy::too_many_arguments)]
pub fn ac_solution(
    net: &Network,
    model: &BusModel,
    v: &[C],
    angles: &[f64],
    ibus: &[C],
    outcome: NewtonOutcome,
    solver_seconds: f64,
    work: &mut ResultsWork,
    out: &mut Solution,
) {
    let base = net.base_mva;
    bus_voltages(model, v, angles, &mut out.buses);
    out.branches.clear();
    out.branches
        .extend(net.branches.iter().enumerate().map(|(i, br)| {
            let mut flow = BranchFlow {
                id: i,
                ..Default::default()
            };
            let Some((f, t)) = model.branch_buses[i] else {
                flow.rho = br.thermal_limit_a.map(|_| 0.0);
                return flow;
            };
            let [yff, yft, ytf, ytt] = model.branch_y[i];
            let i_f = yff * v[f] + yft * v[t];
            let i_t = ytf * v[f] + ytt * v[t];
            let s_f = v[f] * i_f.conj() * base;
            let s_t = v[t] * i_t.conj() * base;
            flow.connected = true;
            flow.p_or_mw = s_f.re;
            flow.q_or_mvar = s_f.im;
            flow.p_ex_mw = s_t.re;
            flow.q_ex_mvar = s_t.im;
            flow.v_or_kv = modulus(v[f]) * model.vn_kv[f];
            flow.v_ex_kv = modulus(v[t]) * model.vn_kv[t];
            flow.a_or_a = current_a(s_f, flow.v_or_kv);
            flow.a_ex_a = current_a(s_t, flow.v_ex_kv);
            flow.rho = br.thermal_limit_a.map(|l| flow.a_or_a / l);
            flow
        }));

    // Injected power per bus from the solution.
    work.s_inj.clear();
    work.s_inj
        .extend(v.iter().zip(ibus).map(|(vi, ii)| vi * ii.conj() * base));
    generator_outputs(net, model, v, &work.s_inj, &mut work.gens, &mut out.gens);
    out.converged = outcome.converged;
    out.iterations = outcome.iterations;
    out.max_mismatch = outcome.max_mismatch;
    out.solver_seconds = solver_seconds;
}

/// The DC results for angles `theta`, written into `out` (its vectors are reused).
pub fn dc_solution(
    net: &Network,
    model: &BusModel,
    theta: &[f64],
    solver_seconds: f64,
    work: &mut ResultsWork,
    out: &mut Solution,
) {
    let base = net.base_mva;
    let v: Vec<C> = theta.iter().map(|&t| C::from_polar(1.0, t)).collect();
    let angles: Vec<f64> = v.iter().map(|x| x.arg()).collect();
    bus_voltages(model, &v, &angles, &mut out.buses);
    let mut p_inj = vec![0.0; model.n_bus()];
    out.branches.clear();
    out.branches
        .extend(net.branches.iter().enumerate().map(|(i, br)| {
            let mut flow = BranchFlow {
                id: i,
                ..Default::default()
            };
            let Some((f, t)) = model.branch_buses[i] else {
                flow.rho = br.thermal_limit_a.map(|_| 0.0);
                return flow;
            };
            let b = 1.0 / (br.x_pu * br.tap);
            let p = b * (theta[f] - theta[t] - br.shift_deg.to_radians()) * base;
            p_inj[f] += p;
            p_inj[t] -= p;
            flow.connected = true;
            flow.p_or_mw = p;
            flow.p_ex_mw = -p;
            flow.v_or_kv = model.vn_kv[f];
            flow.v_ex_kv = model.vn_kv[t];
            flow.a_or_a = current_a(C::new(p, 0.0), flow.v_or_kv);
            flow.a_ex_a = flow.a_or_a;
            flow.rho = br.thermal_limit_a.map(|l| flow.a_or_a / l);
            flow
        }));
    for (i, s) in net.shunts.iter().enumerate() {
        if let Some(b) = model.shunt_bus[i] {
            p_inj[b] += s.p_mw;
        }
    }
    let s_inj: Vec<C> = p_inj.iter().map(|&p| C::new(p, 0.0)).collect();
    generator_outputs(net, model, &v, &s_inj, &mut work.gens, &mut out.gens);
    for g in &mut out.gens {
        g.q_mvar = 0.0;
    }
    out.converged = true;
    out.iterations = 1;
    out.max_mismatch = 0.0;
    out.solver_seconds = solver_seconds;
}

fn bus_voltages(model: &BusModel, v: &[C], angles: &[f64], out: &mut Vec<BusVoltage>) {
    out.clear();
    out.extend(
        model
            .node_of_bus
            .iter()
            .enumerate()
            .map(|(b, &node)| BusVoltage {
                id: node,
                vm_pu: modulus(v[b]),
                va_deg: angles[b].to_degrees(),
                v_kv: modulus(v[b]) * model.vn_kv[b],
            }),
    );
}

/// Generator P and Q from bus injections (MW/MVAr): the slack takes what the bus needs beyond the
/// other elements there; at PV/slack buses the reactive power is split first equally, then in
/// proportion to the generators' reactive ranges when those are finite and not all equal (PYPOWER's
/// `pfsoln`).
fn generator_outputs(
    net: &Network,
    model: &BusModel,
    v: &[C],
    s_inj: &[C],
    work: &mut GenWork,
    out: &mut Vec<GenOutput>,
) {
    let nb = model.n_bus();
    let load_at = &mut work.load_at;
    load_at.clear();
    load_at.resize(nb, C::new(0.0, 0.0));
    for (i, l) in net.loads.iter().enumerate() {
        if let Some(b) = model.load_bus[i] {
            load_at[b] += C::new(l.p_mw, l.q_mvar);
        }
    }
    for (i, st) in net.storages.iter().enumerate() {
        if let Some(b) = model.storage_bus[i] {
            load_at[b] += C::new(st.p_mw, 0.0);
        }
    }
    let controls = |gi: usize| -> Option<usize> {
        let b = model.gen_bus[gi]?;
        (model.bus_type[b] != BusType::Pq && net.gens[gi].voltage_control).then_some(b)
    };
    // Fixed contributions of generators that do not control the voltage at their bus, and the
    // controlling ones as (bus, generator), grouped by bus in generator order (a stable sort).
    let fixed_q = &mut work.fixed_q;
    fixed_q.clear();
    fixed_q.resize(nb, 0.0);
    let controlling = &mut work.controlling;
    controlling.clear();
    for (gi, g) in net.gens.iter().enumerate() {
        match (model.gen_bus[gi], controls(gi)) {
            (Some(_), Some(b)) => controlling.push((b, gi)),
            (Some(b), None) => fixed_q[b] += g.q_mvar,
            _ => {}
        }
    }
    controlling.sort_by_key(|&(b, _)| b);
    out.clear();
    out.extend(net.gens.iter().enumerate().map(|(gi, g)| {
        let mut o = GenOutput {
            id: gi,
            ..Default::default()
        };
        if let Some(b) = model.gen_bus[gi] {
            o.connected = true;
            o.p_mw = g.p_mw;
            o.q_mvar = g.q_mvar;
            o.v_kv = modulus(v[b]) * model.vn_kv[b];
        }
        o
    }));
    // Slack active power: the slack generator takes the rest of its bus's injection.
    let slack = model.slack;
    let other_p: f64 = net
        .gens
        .iter()
        .enumerate()
        .filter(|(gi, g)| model.gen_bus[*gi] == Some(slack) && !g.is_slack)
        .map(|(_, g)| g.p_mw)
        .sum();
    if let Some(si) = net.gens.iter().position(|g| g.is_slack) {
        out[si].p_mw = s_inj[slack].re + load_at[slack].re - other_p;
    }
    for gens in controlling.chunk_by(|a, b| a.0 == b.0) {
        let b = gens[0].0;
        let total = s_inj[b].im + load_at[b].im - fixed_q[b];
        let n = gens.len() as f64;
        let (qmin, qmax): (f64, f64) = gens.iter().fold((0.0, 0.0), |(lo, hi), &(_, gi)| {
            (lo + net.gens[gi].qmin_mvar, hi + net.gens[gi].qmax_mvar)
        });
        let proportional = gens.len() > 1 && qmin.is_finite() && qmax.is_finite() && qmin != qmax;
        for &(_, gi) in gens {
            out[gi].q_mvar = if proportional {
                let g = &net.gens[gi];
                g.qmin_mvar
                    + (total - qmin) / (qmax - qmin + f64::EPSILON) * (g.qmax_mvar - g.qmin_mvar)
            } else {
                total / n
            };
        }
    }
}

/// |z| without `hypot`'s overflow guard (power-flow values are far from the f64 limits).
#[inline]
fn modulus(z: C) -> f64 {
    (z.re * z.re + z.im * z.im).sqrt()
}
