//! Physical plausibility of a telemetry snapshot that already has the right lengths and finite
//! values: currents are not negative, each line's apparent power agrees with its voltage and
//! current, bus voltages are near their nominal value, and the generation covers the load and
//! the line losses. A snapshot that fails is rejected (reason codes below, counted in
//! `NodeStatus`) instead of being acted on: a zero current on a loaded line reads as rho 0.
//!
//! The daemon computes rho itself (a_or / thermal limit), so rho cannot disagree with a_or; the
//! checks are on what the wire carries. The limits are `[daemon.plausibility]` in the config;
//! their defaults leave a wide margin over what the environment's own AC power flow produces
//! (tests/node_plausibility.rs measures it over episodes with topology changes, line trips and
//! attacks).
//!
//! Reason codes: `negative_current` (a_or or a_ex below 0), `flow_mismatch` (on a connected
//! line, |S| = √(p_or² + q_or²) differs from √3·v_or·a_or/1000, kV·A → MVA, by more than the
//! tolerance; a loaded line reporting no current falls here), `disconnected_flow` (a line
//! reported out of service carries current or power), `voltage_out_of_range` (v_or of a
//! connected line or gen_v of a connected generator outside [voltage_min_pu, voltage_max_pu]
//! × the substation's nominal kV), `power_imbalance` (Σ gen_p − Σ load_p − Σ line losses
//! (p_or + p_ex) beyond the tolerance).

use serde::{Deserialize, Serialize};

use super::telemetry::Reject;
use crate::msgs::GridTelemetry;

/// The limits of the checks (config `[daemon.plausibility]`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Plausibility {
    /// Run the checks (off: only lengths, finite values and codes are checked).
    pub enabled: bool,
    /// A line end's |S| and √3·V·I may differ by this fraction of the larger of the two ...
    pub flow_tolerance: f64,
    /// ... plus this many MVA.
    pub flow_tolerance_mva: f64,
    /// A line out of service may carry at most this much current (A) and power (MW, MVAr).
    pub disconnected_tolerance: f64,
    /// Bounds of a bus voltage in per unit of its substation's nominal kV.
    pub voltage_min_pu: f64,
    pub voltage_max_pu: f64,
    /// Σ gen_p − Σ load_p − losses may be off by this fraction of Σ load_p ...
    pub balance_tolerance: f64,
    /// ... plus this many MW.
    pub balance_tolerance_mw: f64,
}

impl Default for Plausibility {
    fn default() -> Self {
        Plausibility {
            enabled: true,
            flow_tolerance: 0.05,
            flow_tolerance_mva: 1.0,
            disconnected_tolerance: 1.0,
            voltage_min_pu: 0.5,
            voltage_max_pu: 1.5,
            balance_tolerance: 0.05,
            balance_tolerance_mw: 5.0,
        }
    }
}

/// What the checks need to know about the grid, element order of `GridInfo`.
#[derive(Clone, Debug, Default)]
pub struct GridRatings {
    /// Nominal kV of each line's origin substation.
    pub line_or_kv: Vec<f64>,
    /// Nominal kV of each generator's substation.
    pub gen_kv: Vec<f64>,
    /// Each generator's position in topo_vect.
    pub gen_pos: Vec<usize>,
}

/// The figures the checks compare, worst over one snapshot's connected elements.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Margins {
    /// Largest |S − √3VI/1000| of a line origin (MVA), and largest as a fraction of the larger
    /// of the two.
    pub flow_abs_mva: f64,
    pub flow_rel: f64,
    /// Lowest and highest per-unit voltage (v_or, gen_v).
    pub v_min_pu: f64,
    pub v_max_pu: f64,
    /// Σ gen_p − Σ load_p − Σ (p_or + p_ex) (MW), and Σ load_p.
    pub imbalance_mw: f64,
    pub load_mw: f64,
}

fn reject(code: &'static str, detail: String) -> Reject {
    Reject { code, detail }
}

/// Apparent power at the origin from p/q and from v/a (MVA).
fn s_pair(t: &GridTelemetry, k: usize) -> (f64, f64) {
    let s_pq = t.p_or[k].hypot(t.q_or[k]);
    let s_vi = 3f64.sqrt() * t.v_or[k] * t.a_or[k] / 1000.0;
    (s_pq, s_vi)
}

/// The raw figures the checks compare (for measuring margins on real data). Lengths must have
/// been checked.
pub fn margins(t: &GridTelemetry, g: &GridRatings) -> Margins {
    let mut m = Margins {
        v_min_pu: f64::INFINITY,
        v_max_pu: f64::NEG_INFINITY,
        ..Margins::default()
    };
    for k in 0..t.a_or.len() {
        if !t.line_status[k] {
            continue;
        }
        let (a, b) = s_pair(t, k);
        let diff = (a - b).abs();
        m.flow_abs_mva = m.flow_abs_mva.max(diff);
        if a.max(b) > 0.0 {
            m.flow_rel = m.flow_rel.max(diff / a.max(b));
        }
        let pu = t.v_or[k] / g.line_or_kv[k];
        m.v_min_pu = m.v_min_pu.min(pu);
        m.v_max_pu = m.v_max_pu.max(pu);
    }
    for (k, &pos) in g.gen_pos.iter().enumerate() {
        if t.topo_vect[pos] > 0 {
            let pu = t.gen_v[k] / g.gen_kv[k];
            m.v_min_pu = m.v_min_pu.min(pu);
            m.v_max_pu = m.v_max_pu.max(pu);
        }
    }
    let generation: f64 = t.gen_p.iter().sum();
    let load: f64 = t.load_p.iter().sum();
    let losses: f64 = t.p_or.iter().zip(&t.p_ex).map(|(o, e)| o + e).sum();
    m.imbalance_mw = generation - load - losses;
    m.load_mw = load;
    m
}

/// Check a snapshot whose lengths and finiteness `telemetry::validate` has checked.
pub fn check(t: &GridTelemetry, g: &GridRatings, p: &Plausibility) -> Result<(), Reject> {
    if !p.enabled {
        return Ok(());
    }
    for (name, v) in [("a_or", &t.a_or), ("a_ex", &t.a_ex)] {
        if let Some(k) = v.iter().position(|&x| x < 0.0) {
            return Err(reject(
                "negative_current",
                format!("{name}[{k}] is {} A", v[k]),
            ));
        }
    }
    for k in 0..t.a_or.len() {
        if t.line_status[k] {
            let (s_pq, s_vi) = s_pair(t, k);
            let allowed = p.flow_tolerance_mva + p.flow_tolerance * s_pq.max(s_vi);
            if (s_pq - s_vi).abs() > allowed {
                return Err(reject(
                    "flow_mismatch",
                    format!(
                        "line {k}: p_or {} MW, q_or {} MVAr give |S| {s_pq:.3} MVA, but v_or {} kV and a_or {} A give {s_vi:.3} MVA (tolerance {allowed:.3})",
                        t.p_or[k], t.q_or[k], t.v_or[k], t.a_or[k]
                    ),
                ));
            }
        } else {
            let tol = p.disconnected_tolerance;
            let carried = [t.a_or[k], t.a_ex[k], t.p_or[k], t.q_or[k], t.p_ex[k]];
            if carried.iter().any(|x| x.abs() > tol) {
                return Err(reject(
                    "disconnected_flow",
                    format!(
                        "line {k} is out of service but a_or {} A, a_ex {} A, p_or {} MW, q_or {} MVAr, p_ex {} MW",
                        t.a_or[k], t.a_ex[k], t.p_or[k], t.q_or[k], t.p_ex[k]
                    ),
                ));
            }
        }
    }
    let bounds = p.voltage_min_pu..=p.voltage_max_pu;
    for k in 0..t.v_or.len() {
        let pu = t.v_or[k] / g.line_or_kv[k];
        if t.line_status[k] && !bounds.contains(&pu) {
            return Err(reject(
                "voltage_out_of_range",
                format!(
                    "v_or[{k}] is {} kV = {pu:.3} pu of {} kV (allowed {}..{} pu)",
                    t.v_or[k], g.line_or_kv[k], p.voltage_min_pu, p.voltage_max_pu
                ),
            ));
        }
    }
    for (k, &pos) in g.gen_pos.iter().enumerate() {
        let pu = t.gen_v[k] / g.gen_kv[k];
        if t.topo_vect[pos] > 0 && !bounds.contains(&pu) {
            return Err(reject(
                "voltage_out_of_range",
                format!(
                    "gen_v[{k}] of a connected generator is {} kV = {pu:.3} pu of {} kV (allowed {}..{} pu)",
                    t.gen_v[k], g.gen_kv[k], p.voltage_min_pu, p.voltage_max_pu
                ),
            ));
        }
    }
    let m = margins(t, g);
    let allowed = p.balance_tolerance_mw + p.balance_tolerance * m.load_mw.abs();
    if m.imbalance_mw.abs() > allowed {
        return Err(reject(
            "power_imbalance",
            format!(
                "generation {:.3} MW − load {:.3} MW − line losses leaves {:.3} MW (tolerance {allowed:.3} MW)",
                t.gen_p.iter().sum::<f64>(),
                m.load_mw,
                m.imbalance_mw
            ),
        ));
    }
    Ok(())
}
