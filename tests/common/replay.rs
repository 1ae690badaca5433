//! Replaying a grid2op episode fixture step by step (`env_grid2op_track1`, `env_grid2op_icaps`,
//! `env_grid2op_wcci2022`):
//! the mismatch list with its tolerances, the parameters check of a fixture's header, and the
//! grid2op action of a step.

use gridsentry::env::{Action, Env, Parameters};
use serde_json::Value;

/// Every difference found, and the largest rho and gen_p differences.
#[derive(Default)]
pub struct Mismatches {
    pub list: Vec<String>,
    pub max_rho: f64,
    pub max_gen_p: f64,
}

impl Mismatches {
    pub fn close(&mut self, what: String, expected: &[f64], got: &[f64], abs: f64) -> f64 {
        if expected.len() != got.len() {
            self.list.push(format!(
                "{what}: length {} vs {}",
                expected.len(),
                got.len()
            ));
            return f64::INFINITY;
        }
        let mut worst = 0.0f64;
        for (i, (e, g)) in expected.iter().zip(got).enumerate() {
            let d = (e - g).abs();
            worst = worst.max(d);
            // A NaN difference is not within the tolerance.
            let within = d <= abs + 1e-6 * e.abs();
            if !within {
                self.list
                    .push(format!("{what}[{i}]: expected {e}, got {g}"));
            }
        }
        worst
    }
    pub fn equal<T: PartialEq + std::fmt::Debug>(&mut self, what: String, expected: T, got: T) {
        if expected != got {
            self.list
                .push(format!("{what}: expected {expected:?}, got {got:?}"));
        }
    }
    pub fn assert_none(&self) {
        assert!(
            self.list.is_empty(),
            "{} mismatches:\n{}",
            self.list.len(),
            self.list.join("\n")
        );
    }
}

/// The fixture header's grid2op parameters are the environment's; `source` says where the
/// dataset's come from (in the failure message).
pub fn assert_parameters(header: &Value, params: &Parameters, source: &str) {
    let p = &header["parameters"];
    assert_eq!(
        (
            p["NB_TIMESTEP_OVERFLOW_ALLOWED"].as_i64(),
            p["NB_TIMESTEP_RECONNECTION"].as_i64(),
            p["NB_TIMESTEP_COOLDOWN_LINE"].as_i64(),
            p["NB_TIMESTEP_COOLDOWN_SUB"].as_i64(),
            p["MAX_SUB_CHANGED"].as_u64(),
            p["MAX_LINE_STATUS_CHANGED"].as_u64(),
            p["HARD_OVERFLOW_THRESHOLD"].as_f64(),
            p["SOFT_OVERFLOW_THRESHOLD"].as_f64(),
            p["NO_OVERFLOW_DISCONNECTION"].as_bool(),
        ),
        (
            Some(i64::from(params.nb_timestep_overflow_allowed)),
            Some(i64::from(params.nb_timestep_reconnection)),
            Some(i64::from(params.nb_timestep_cooldown_line)),
            Some(i64::from(params.nb_timestep_cooldown_sub)),
            Some(params.max_sub_changed as u64),
            Some(params.max_line_status_changed as u64),
            Some(params.hard_overflow_threshold),
            Some(params.soft_overflow_threshold),
            Some(params.no_overflow_disconnection),
        ),
        "{source}"
    );
}

/// The action grid2op recorded at step `t` of fixture `name`, as ours (a refusal is a failure).
pub fn grid2op_action(s: &Value, env: &Env, name: &str, t: u64) -> Action {
    Action::from_grid2op(&s["action"], &env.layout, &env.base).unwrap_or_else(|e| {
        panic!(
            "{name} t={t}: grid2op built {} but we refuse it: {e}",
            s["action"]
        )
    })
}

/// `grid2op_action` also accepting `set_storage` and `curtail`
/// (`Action::from_grid2op_unverified`).
pub fn grid2op_action_unverified(s: &Value, env: &Env, name: &str, t: u64) -> Action {
    Action::from_grid2op_unverified(&s["action"], &env.layout, &env.base).unwrap_or_else(|e| {
        panic!(
            "{name} t={t}: grid2op built {} but we refuse it: {e}",
            s["action"]
        )
    })
}
