//! Between the environment and the wire: `GridInfo` from a grid, `GridTelemetry` from an
//! observation (what a simulator or a SCADA bridge publishes), and back — the validation that
//! every received snapshot passes before the daemon uses it (grid id, lengths, finite values,
//! busbar codes, then the physical checks of `node::plausibility`), with a short reason code
//! for the status counters. Sequence order, stamps and the input queue are `node::core`'s and
//! `node::run`'s; `node::core`'s module doc lists every reason code.

use super::plausibility::{self, GridRatings, Plausibility};
use crate::env::encoding::spec_for;
use crate::env::{Env, Observation};
use crate::msgs::{GridInfo, GridTelemetry, Time};

/// The static description of `env`'s grid, as published on `grid_info`.
pub fn grid_info(
    env: &Env,
    grid_id: &str,
    action_table_hash: &str,
    attackable: &[usize],
) -> GridInfo {
    let lay = &env.layout;
    let net = &env.base;
    let i32s = |v: &[usize]| v.iter().map(|&x| x as i32).collect::<Vec<i32>>();
    GridInfo {
        stamp: Time::now(),
        grid_id: grid_id.to_string(),
        obs_spec_hash: spec_for(grid_id, lay, &env.gens).hash(),
        action_table_hash: action_table_hash.to_string(),
        n_sub: lay.n_sub as u32,
        n_line: lay.n_line as u32,
        n_gen: lay.n_gen as u32,
        n_load: lay.n_load as u32,
        dim_topo: lay.dim_topo as u32,
        sub_names: net.substations.iter().map(|s| s.name.clone()).collect(),
        line_names: net.branches.iter().map(|b| b.name.clone()).collect(),
        gen_names: net.gens.iter().map(|g| g.name.clone()).collect(),
        load_names: net.loads.iter().map(|l| l.name.clone()).collect(),
        line_or_sub: net.branches.iter().map(|b| b.from_sub as i32).collect(),
        line_ex_sub: net.branches.iter().map(|b| b.to_sub as i32).collect(),
        gen_sub: net.gens.iter().map(|g| g.sub as i32).collect(),
        load_sub: net.loads.iter().map(|l| l.sub as i32).collect(),
        line_or_pos: i32s(&lay.line_or_pos),
        line_ex_pos: i32s(&lay.line_ex_pos),
        gen_pos: i32s(&lay.gen_pos),
        load_pos: i32s(&lay.load_pos),
        thermal_limits: env.thermal_limits.clone(),
        gen_pmin: env.gens.iter().map(|g| g.pmin_mw).collect(),
        gen_pmax: env.gens.iter().map(|g| g.pmax_mw).collect(),
        gen_max_ramp_up: env.gens.iter().map(|g| g.max_ramp_up).collect(),
        gen_max_ramp_down: env.gens.iter().map(|g| g.max_ramp_down).collect(),
        gen_redispatchable: env.gens.iter().map(|g| g.redispatchable()).collect(),
        attackable_lines: i32s(attackable),
        n_storage: lay.storage_pos.len() as u32,
        gen_renewable: env.gens.iter().map(|g| g.renewable()).collect(),
    }
}

/// A telemetry snapshot of `env`'s current observation, with the scenario's forecast of the
/// next step.
pub fn telemetry_from_env(env: &Env, grid_id: &str, seq: u64) -> GridTelemetry {
    let o = env.observation();
    let forecast = env.next_injections();
    let [flp, flq, fgp, fgv] = forecast.unwrap_or_default();
    GridTelemetry {
        stamp: Time::now(),
        grid_id: grid_id.to_string(),
        seq,
        scenario: env.scenario_name().unwrap_or_default().to_string(),
        step: o.step as u32,
        a_or: o.a_or.clone(),
        p_or: o.p_or.clone(),
        q_or: o.q_or.clone(),
        v_or: o.v_or.clone(),
        a_ex: o.a_ex.clone(),
        p_ex: o.p_ex.clone(),
        line_status: o.line_status.clone(),
        topo_vect: o.topo_vect.clone(),
        gen_p: o.gen_p.clone(),
        gen_q: o.gen_q.clone(),
        gen_v: o.gen_v.clone(),
        load_p: o.load_p.clone(),
        load_q: o.load_q.clone(),
        actual_dispatch: o.actual_dispatch.clone(),
        target_dispatch: o.target_dispatch.clone(),
        timestep_overflow: o.timestep_overflow.clone(),
        time_before_cooldown_line: o.time_before_cooldown_line.clone(),
        time_before_cooldown_sub: o.time_before_cooldown_sub.clone(),
        time_next_maintenance: o.time_next_maintenance.clone(),
        duration_next_maintenance: o.duration_next_maintenance.clone(),
        load_p_forecast: flp,
        load_q_forecast: flq,
        gen_p_forecast: fgp,
        gen_v_forecast: fgv,
        storage_charge: o.storage_charge.clone(),
        storage_power: o.storage_power.clone(),
        curtailment_limit: o.curtailment_limit.clone(),
        curtailment_mw: o.curtailment_mw.clone(),
        gen_p_delta: o.gen_p_delta.clone(),
    }
}

/// Why a snapshot was rejected: a short code (the status counter key) and the detail.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Reject {
    pub code: &'static str,
    pub detail: String,
}

impl std::fmt::Display for Reject {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {}", self.code, self.detail)
    }
}

fn reject(code: &'static str, detail: String) -> Reject {
    Reject { code, detail }
}

/// The element counts a snapshot must have.
#[derive(Clone, Debug)]
pub struct Expect {
    pub grid_id: String,
    pub n_line: usize,
    pub n_gen: usize,
    pub n_load: usize,
    pub n_sub: usize,
    pub dim_topo: usize,
    pub n_storage: usize,
    pub thermal_limits: Vec<f64>,
    /// Nominal voltages for the plausibility checks.
    pub ratings: GridRatings,
    pub plausibility: Plausibility,
}

impl Expect {
    pub fn of(env: &Env, grid_id: &str) -> Expect {
        let l = &env.layout;
        Expect {
            grid_id: grid_id.to_string(),
            n_line: l.n_line,
            n_gen: l.n_gen,
            n_load: l.n_load,
            n_sub: l.n_sub,
            dim_topo: l.dim_topo,
            n_storage: l.storage_pos.len(),
            thermal_limits: env.thermal_limits.clone(),
            ratings: GridRatings {
                line_or_kv: env
                    .base
                    .branches
                    .iter()
                    .map(|b| env.base.substations[b.from_sub].vn_kv)
                    .collect(),
                gen_kv: env
                    .base
                    .gens
                    .iter()
                    .map(|g| env.base.substations[g.sub].vn_kv)
                    .collect(),
                gen_pos: l.gen_pos.clone(),
            },
            plausibility: Plausibility::default(),
        }
    }
}

/// How far below 0 a snapshot's curtailed MW may be: grid2op's `curtailment_mw` is the chronic's
/// P minus the P the backend returns, both float32 (and scaled by Pmax and back), so an
/// uncurtailed renewable may show some ulps of negative curtailment: 0.01 MW is over a hundred
/// float32 ulps of a 1,000 MW unit, and still far below any curtailment that matters.
const CURTAILMENT_MW_SLACK: f64 = 1e-2;

/// An array a snapshot may leave empty: otherwise `n` finite values.
fn check_optional(name: &str, v: &[f64], n: usize) -> Result<(), Reject> {
    if !v.is_empty() && v.len() != n {
        return Err(reject(
            "wrong_length",
            format!("{name} has {} values, the grid has {n}", v.len()),
        ));
    }
    match v.iter().position(|x| !x.is_finite()) {
        Some(k) => Err(reject("non_finite", format!("{name}[{k}] is {}", v[k]))),
        None => Ok(()),
    }
}

/// Check a snapshot and turn it into the environment's observation (rho from a_or and the
/// thermal limits). Forecast arrays must be empty or complete; the physical checks of
/// `node::plausibility` come last.
pub fn validate(t: &GridTelemetry, want: &Expect) -> Result<Observation, Reject> {
    if t.grid_id != want.grid_id {
        return Err(reject(
            "unknown_grid",
            format!(
                "grid id {:?}, this daemon serves {:?}",
                t.grid_id, want.grid_id
            ),
        ));
    }
    let f64s: [(&str, &[f64], usize); 11] = [
        ("a_or", &t.a_or, want.n_line),
        ("p_or", &t.p_or, want.n_line),
        ("q_or", &t.q_or, want.n_line),
        ("v_or", &t.v_or, want.n_line),
        ("a_ex", &t.a_ex, want.n_line),
        ("p_ex", &t.p_ex, want.n_line),
        ("gen_p", &t.gen_p, want.n_gen),
        ("gen_q", &t.gen_q, want.n_gen),
        ("gen_v", &t.gen_v, want.n_gen),
        ("load_p", &t.load_p, want.n_load),
        ("load_q", &t.load_q, want.n_load),
    ];
    let more: [(&str, &[f64], usize); 2] = [
        ("actual_dispatch", &t.actual_dispatch, want.n_gen),
        ("target_dispatch", &t.target_dispatch, want.n_gen),
    ];
    for (name, v, n) in f64s.iter().chain(more.iter()) {
        if v.len() != *n {
            return Err(reject(
                "wrong_length",
                format!("{name} has {} values, the grid has {n}", v.len()),
            ));
        }
        if let Some(k) = v.iter().position(|x| !x.is_finite()) {
            return Err(reject("non_finite", format!("{name}[{k}] is {}", v[k])));
        }
    }
    let forecasts: [(&str, &[f64], usize); 4] = [
        ("load_p_forecast", &t.load_p_forecast, want.n_load),
        ("load_q_forecast", &t.load_q_forecast, want.n_load),
        ("gen_p_forecast", &t.gen_p_forecast, want.n_gen),
        ("gen_v_forecast", &t.gen_v_forecast, want.n_gen),
    ];
    let given = forecasts.iter().filter(|(_, v, _)| !v.is_empty()).count();
    if given != 0 && given != forecasts.len() {
        return Err(reject(
            "wrong_length",
            "forecasts must be all empty or all given".into(),
        ));
    }
    for (name, v, n) in &forecasts {
        check_optional(name, v, *n)?;
    }
    // Storage, curtailment and setpoint state: empty (not measured: the daemon's simulations
    // then start from every unit's initial charge, no curtailment and the measured P as the
    // setpoints) or complete.
    let state: [(&str, &[f64], usize, f64, f64); 5] = [
        (
            "storage_charge",
            &t.storage_charge,
            want.n_storage,
            0.0,
            f64::MAX,
        ),
        (
            "storage_power",
            &t.storage_power,
            want.n_storage,
            f64::MIN,
            f64::MAX,
        ),
        (
            "curtailment_limit",
            &t.curtailment_limit,
            want.n_gen,
            0.0,
            1.0,
        ),
        (
            "curtailment_mw",
            &t.curtailment_mw,
            want.n_gen,
            -CURTAILMENT_MW_SLACK,
            f64::MAX,
        ),
        (
            "gen_p_delta",
            &t.gen_p_delta,
            want.n_gen,
            f64::MIN,
            f64::MAX,
        ),
    ];
    for (name, v, n, lo, hi) in &state {
        check_optional(name, v, *n)?;
        if let Some(k) = v.iter().position(|x| x < lo || x > hi) {
            return Err(reject(
                "bad_value",
                format!("{name}[{k}] is {}, outside [{lo}, {hi}]", v[k]),
            ));
        }
    }
    let ints: [(&str, &[i32], usize); 6] = [
        ("topo_vect", &t.topo_vect, want.dim_topo),
        ("timestep_overflow", &t.timestep_overflow, want.n_line),
        (
            "time_before_cooldown_line",
            &t.time_before_cooldown_line,
            want.n_line,
        ),
        (
            "time_before_cooldown_sub",
            &t.time_before_cooldown_sub,
            want.n_sub,
        ),
        (
            "time_next_maintenance",
            &t.time_next_maintenance,
            want.n_line,
        ),
        (
            "duration_next_maintenance",
            &t.duration_next_maintenance,
            want.n_line,
        ),
    ];
    for (name, v, n) in &ints {
        if v.len() != *n {
            return Err(reject(
                "wrong_length",
                format!("{name} has {} values, the grid has {n}", v.len()),
            ));
        }
    }
    if t.line_status.len() != want.n_line {
        return Err(reject(
            "wrong_length",
            format!(
                "line_status has {} values, the grid has {}",
                t.line_status.len(),
                want.n_line
            ),
        ));
    }
    if let Some(k) = t.topo_vect.iter().position(|b| ![-1, 1, 2].contains(b)) {
        return Err(reject(
            "bad_value",
            format!("topo_vect[{k}] is {} (expected 1, 2 or -1)", t.topo_vect[k]),
        ));
    }
    for (name, v) in [
        ("timestep_overflow", &t.timestep_overflow),
        ("time_before_cooldown_line", &t.time_before_cooldown_line),
        ("time_before_cooldown_sub", &t.time_before_cooldown_sub),
    ] {
        if let Some(k) = v.iter().position(|&x| x < 0) {
            return Err(reject(
                "bad_value",
                format!("{name}[{k}] is negative ({})", v[k]),
            ));
        }
    }
    plausibility::check(t, &want.ratings, &want.plausibility)?;
    let rho = t
        .a_or
        .iter()
        .zip(&want.thermal_limits)
        .map(|(a, tl)| a / tl)
        .collect();
    Ok(Observation {
        step: t.step as usize,
        rho,
        a_or: t.a_or.clone(),
        p_or: t.p_or.clone(),
        q_or: t.q_or.clone(),
        v_or: t.v_or.clone(),
        p_ex: t.p_ex.clone(),
        a_ex: t.a_ex.clone(),
        line_status: t.line_status.clone(),
        topo_vect: t.topo_vect.clone(),
        gen_p: t.gen_p.clone(),
        gen_q: t.gen_q.clone(),
        gen_v: t.gen_v.clone(),
        load_p: t.load_p.clone(),
        load_q: t.load_q.clone(),
        actual_dispatch: t.actual_dispatch.clone(),
        target_dispatch: t.target_dispatch.clone(),
        timestep_overflow: t.timestep_overflow.clone(),
        time_before_cooldown_line: t.time_before_cooldown_line.clone(),
        time_before_cooldown_sub: t.time_before_cooldown_sub.clone(),
        time_next_maintenance: t.time_next_maintenance.clone(),
        duration_next_maintenance: t.duration_next_maintenance.clone(),
        storage_charge: t.storage_charge.clone(),
        storage_power: t.storage_power.clone(),
        curtailment_limit: t.curtailment_limit.clone(),
        curtailment_mw: t.curtailment_mw.clone(),
        gen_p_delta: t.gen_p_delta.clone(),
    })
}

/// The forecast arrays of a validated snapshot, if it carries them.
pub fn forecast_of(t: &GridTelemetry) -> Option<[&[f64]; 4]> {
    if t.load_p_forecast.is_empty() {
        None
    } else {
        Some([
            &t.load_p_forecast,
            &t.load_q_forecast,
            &t.gen_p_forecast,
            &t.gen_v_forecast,
        ])
    }
}
