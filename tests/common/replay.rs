//! Replaying a grid2op episode fixture step by step (`env_grid2op_track1`, `env_grid2op_icaps`,
//! `env_grid2op_wcci2022`):
//! the mismatch list with its tolerances, the comparisons of a step's outcome, opponent and
//! observation with grid2op's, the parameters check of a fixture's header, the grid2op action
//! of a step, and the loop over a fixture's steps.

use gridsentry::env::{Action, Env, Observation, Parameters, StepResult};
use gridsentry::grid::Network;
use gridsentry::grid::dataset_features::OpponentConfig;
use serde_json::Value;

use super::{bools, floats, ints, strings};

/// Tolerances of a replay: rho (abs), MW (abs), reward (abs).
pub struct Tol {
    pub rho: f64,
    pub mw: f64,
    pub reward: f64,
}

/// Do-nothing episodes: no redispatch, the flows agree to the power-flow tolerance.
pub const DO_NOTHING: Tol = Tol {
    rho: 1e-4,
    mw: 2e-3,
    reward: 2e-3,
};

/// The fixture header's line, generator and load names are the network's, in order.
pub fn assert_names(header: &Value, net: &Network) {
    let names = |kind: &str| strings(&header[kind]);
    let ours = |v: Vec<&String>| v.into_iter().cloned().collect::<Vec<_>>();
    assert_eq!(
        names("name_line"),
        ours(net.branches.iter().map(|b| &b.name).collect()),
        "powerline names"
    );
    assert_eq!(
        names("name_gen"),
        ours(net.gens.iter().map(|g| &g.name).collect()),
        "generator names"
    );
    assert_eq!(
        names("name_load"),
        ours(net.loads.iter().map(|l| &l.name).collect()),
        "load names"
    );
}

/// The opponent grid2op built (the fixture header's `opponent`) has the attacked lines,
/// cooldown, duration and budgets of the dataset's `config.py`, as read here.
pub fn assert_opponent_config(opp: &Value, config: &OpponentConfig) {
    assert_eq!(strings(&opp["lines_attacked"]), config.lines_attacked);
    assert_eq!(
        (
            opp["opponent_attack_cooldown"].as_u64(),
            opp["opponent_attack_duration"].as_u64(),
            opp["opponent_budget_per_ts"].as_f64(),
            opp["opponent_init_budget"].as_f64(),
        ),
        (
            Some(config.attack_cooldown as u64),
            Some(config.attack_duration as u64),
            // grid2op casts them to float32.
            Some(f64::from(config.budget_per_ts as f32)),
            Some(f64::from(config.init_budget as f32)),
        )
    );
}

/// Tolerances of an observation's float vectors.
pub struct ObsTol {
    pub rho: f64,
    pub gen_p: f64,
    /// `actual_dispatch` and `target_dispatch` (`None`: not compared).
    pub dispatch: Option<f64>,
}

impl ObsTol {
    /// rho and generator P compared, the dispatch not.
    pub fn without_dispatch(rho: f64, gen_p: f64) -> ObsTol {
        ObsTol {
            rho,
            gen_p,
            dispatch: None,
        }
    }
}

/// The integer observation vectors a fixture step holds (the wcci2022 fixtures: the first four).
pub const INT_KEYS: [&str; 6] = [
    "topo_vect",
    "timestep_overflow",
    "time_before_cooldown_line",
    "time_before_cooldown_sub",
    "time_next_maintenance",
    "duration_next_maintenance",
];

/// An observation's integer vector, by its name in the fixtures.
fn obs_ints<'a>(o: &'a Observation, key: &str) -> &'a [i32] {
    match key {
        "topo_vect" => &o.topo_vect,
        "timestep_overflow" => &o.timestep_overflow,
        "time_before_cooldown_line" => &o.time_before_cooldown_line,
        "time_before_cooldown_sub" => &o.time_before_cooldown_sub,
        "time_next_maintenance" => &o.time_next_maintenance,
        "duration_next_maintenance" => &o.duration_next_maintenance,
        _ => panic!("no integer observation field {key:?}"),
    }
}

/// Every difference found, and the largest rho and gen_p differences.
#[derive(Default)]
pub struct Mismatches {
    pub list: Vec<String>,
    pub max_rho: f64,
    pub max_gen_p: f64,
}

impl Mismatches {
    /// A fresh list that starts with the reset observation's rho against the fixture's t=0.
    pub fn from_reset(name: &str, t0: &Value, obs: &Observation, rho: f64) -> Mismatches {
        let mut m = Mismatches::default();
        m.max_rho = m.close(
            format!("{name} t=0 rho"),
            &floats(&t0["rho"]),
            &obs.rho,
            rho,
        );
        m
    }

    /// Each element within `abs` plus one millionth of the expected value; returns the largest
    /// difference.
    pub fn close(&mut self, what: String, expected: &[f64], got: &[f64], abs: f64) -> f64 {
        self.close_rel(what, expected, got, abs, 1e-6)
    }

    /// Each element within `abs + rel * |expected|`; returns the largest difference.
    pub fn close_rel(
        &mut self,
        what: String,
        expected: &[f64],
        got: &[f64],
        abs: f64,
        rel: f64,
    ) -> f64 {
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
            let within = d <= abs + rel * e.abs();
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
    /// `done`, the game over (grid2op's exception without an observation) and the reward.
    pub fn outcome(&mut self, at: &dyn Fn(&str) -> String, s: &Value, r: &StepResult, reward: f64) {
        self.equal(at("done"), s["done"].as_bool().expect("done"), r.done);
        let game_over = !s["exception"].as_array().is_none_or(Vec::is_empty) && s["rho"].is_null();
        self.equal(at("game over"), game_over, r.obs.is_none());
        self.close(
            at("reward"),
            &[s["reward"].as_f64().expect("reward")],
            &[r.reward],
            reward,
        );
    }

    /// The `is_illegal`, `is_ambiguous` and `failed_redispatching` flags (absent = false).
    pub fn flags(&mut self, at: &dyn Fn(&str) -> String, s: &Value, r: &StepResult) {
        for (key, got) in [
            ("is_illegal", r.info.is_illegal),
            ("is_ambiguous", r.info.is_ambiguous),
            ("failed_redispatching", r.info.failed_redispatching),
        ] {
            self.equal(at(key), s[key].as_bool().unwrap_or(false), got);
        }
    }

    /// The opponent's attacked line and duration, and its budget when `budget` is given; returns
    /// the attacked lines grid2op recorded.
    pub fn opponent(
        &mut self,
        at: &dyn Fn(&str) -> String,
        s: &Value,
        r: &StepResult,
        budget: Option<f64>,
    ) -> Vec<usize> {
        let expected: Vec<usize> = ints(&s["opponent_attack_line"])
            .iter()
            .map(|&l| l as usize)
            .collect();
        // grid2op's mask of attacked lines, as ascending ids.
        let mut ours: Vec<usize> = r.info.opponent_attacks.iter().map(|a| a.line).collect();
        ours.sort_unstable();
        self.equal(at("opponent_attack_line"), expected.clone(), ours);

        self.equal(
            at("opponent_attack_duration"),
            s["opponent_attack_duration"].as_u64().unwrap_or(0) as usize,
            r.info.opponent_attack_duration,
        );
        if let Some(budget) = budget {
            self.close(
                at("opponent budget"),
                &[s["opponent_budget"].as_f64().expect("budget")],
                &[budget],
                1e-6,
            );
        }
        expected
    }

    /// The lines disconnected this step, when grid2op recorded them and the episode goes on.
    pub fn disc_lines(&mut self, at: &dyn Fn(&str) -> String, s: &Value, r: &StepResult) {
        if !s["disc_lines"].is_null() && r.obs.is_some() {
            self.equal(
                at("disc_lines"),
                ints(&s["disc_lines"]),
                r.info.disc_lines.iter().map(|&d| i64::from(d)).collect(),
            );
        }
    }

    /// rho and gen_p (their largest differences kept), the dispatch vectors, line_status and the
    /// integer vectors named in `int_keys` of a step's observation.
    pub fn observation(
        &mut self,
        at: &dyn Fn(&str) -> String,
        s: &Value,
        o: &Observation,
        tol: &ObsTol,
        int_keys: &[&str],
    ) {
        let d = self.close(at("rho"), &floats(&s["rho"]), &o.rho, tol.rho);
        self.max_rho = self.max_rho.max(d);
        let d = self.close(at("gen_p"), &floats(&s["gen_p"]), &o.gen_p, tol.gen_p);
        self.max_gen_p = self.max_gen_p.max(d);
        if let Some(dispatch) = tol.dispatch {
            for (key, got) in [
                ("actual_dispatch", &o.actual_dispatch),
                ("target_dispatch", &o.target_dispatch),
            ] {
                self.close(at(key), &floats(&s[key]), got, dispatch);
            }
        }
        self.discrete(at, s, o, int_keys);
    }

    /// A step's storage units (charge within `charge_mwh`, power within `power_mw`) and
    /// curtailment limits (grid2op's float32 ratios against the action's float64 values, within
    /// 1e-6); returns the largest charge difference.
    pub fn storage_and_curtailment(
        &mut self,
        at: &dyn Fn(&str) -> String,
        s: &Value,
        o: &Observation,
        charge_mwh: f64,
        power_mw: f64,
    ) -> f64 {
        let charge = self.close(
            at("storage_charge"),
            &floats(&s["storage_charge"]),
            &o.storage_charge,
            charge_mwh,
        );
        self.close(
            at("storage_power"),
            &floats(&s["storage_power"]),
            &o.storage_power,
            power_mw,
        );
        self.close(
            at("curtailment_limit"),
            &floats(&s["curtailment_limit"]),
            &o.curtailment_limit,
            1e-6,
        );
        charge
    }

    /// line_status and the integer vectors named in `int_keys` of a step's observation.
    pub fn discrete(
        &mut self,
        at: &dyn Fn(&str) -> String,
        s: &Value,
        o: &Observation,
        int_keys: &[&str],
    ) {
        self.equal(
            at("line_status"),
            bools(&s["line_status"]),
            o.line_status.clone(),
        );
        for &key in int_keys {
            self.equal(
                at(key),
                ints(&s[key]),
                obs_ints(o, key).iter().map(|&v| i64::from(v)).collect(),
            );
        }
    }

    /// Replays the fixture steps after t=0 in `env`: `step(self, env, s, t, at, action)` with each
    /// step's number, grid2op action (`parse`) and labeller; stops at a step our episode is already over for (a
    /// mismatch) and once more than 30 mismatches are listed.
    pub fn replay(
        &mut self,
        env: &mut Env,
        name: &str,
        steps: &[Value],
        parse: fn(&Value, &Env, &str, u64) -> Action,
        mut step: impl FnMut(&mut Mismatches, &mut Env, &Value, u64, At, Action),
    ) {
        for s in &steps[1..] {
            let t = s["step"].as_u64().expect("step");
            let at = |f: &str| format!("{name} t={t} {f}");
            if env.is_done() {
                self.list.push(at("our episode is already over"));
                break;
            }
            let action = parse(s, env, name, t);
            step(self, env, s, t, &at, action);
            if self.list.len() > 30 {
                break;
            }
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

/// The labeller of a step's mismatches: `at("rho")` is `"{name} t={t} rho"`.
pub type At<'a> = &'a dyn Fn(&str) -> String;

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
