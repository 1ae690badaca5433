//! A power flow that fails must end the episode as grid2op does (game over, "Divergence of the
//! AC power flow"), never give an observation with NaN flows. The episode of
//! `tests/fixtures/env/divergence_realistic_000.jsonl` (the actions the closed loop applied on
//! chronic 000 from row 2592 with the random adversary, seed 155000468) reaches at step 89 a
//! state where grid2op's lightsim2grid and pandapower backends both diverge
//! (`tools/reference/check_divergence_state.py`); Newton's warm start there overflowed to NaN and
//! used to pass as converged, so steps 89–139 published NaN flows.

mod common;

use gridsentry::env::{Action, Env, Observation};
use gridsentry::grid::grid2op;
use gridsentry::node::setup::{self, AdversarySpec};
use gridsentry::powerflow::{AcOptions, Init, PowerFlow};
use serde_json::Value;

use common::root;

fn fixture() -> (Value, Vec<Value>) {
    common::read_jsonl_fixture("divergence_realistic_000")
}

/// Every number of the observation that the telemetry publishes is finite.
fn assert_finite(obs: &Observation, step: usize) {
    let fields: [(&str, &[f64]); 11] = [
        ("rho", &obs.rho),
        ("a_or", &obs.a_or),
        ("p_or", &obs.p_or),
        ("q_or", &obs.q_or),
        ("v_or", &obs.v_or),
        ("p_ex", &obs.p_ex),
        ("a_ex", &obs.a_ex),
        ("gen_p", &obs.gen_p),
        ("gen_q", &obs.gen_q),
        ("gen_v", &obs.gen_v),
        ("load_p", &obs.load_p),
    ];
    for (name, values) in fields {
        if let Some(i) = values.iter().position(|v| !v.is_finite()) {
            panic!("step {step}: {name}[{i}] = {}", values[i]);
        }
    }
}

#[test]
fn a_diverging_power_flow_ends_the_episode_without_a_nan_observation() {
    let (header, actions) = fixture();
    let dataset = root()
        .join("data")
        .join(header["dataset"].as_str().expect("dataset"));
    let ds = grid2op::load(&dataset).expect("dataset loads");
    let mut env = Env::new(ds).expect("env");
    let adv = &header["adversary"];
    let lines = common::string_list(&adv["attack_lines"], "attack_lines");
    let seed = header["seed"].as_u64().expect("seed");
    let grid = env.base.name.clone();
    let spec = AdversarySpec {
        kind: adv["kind"].as_str().expect("kind"),
        schedule: adv["schedule"].as_str().expect("schedule"),
        attack_duration: adv["attack_duration"].as_u64().map(|d| d as usize),
        lines: Some(&lines),
        seed,
        dataset: &dataset,
    };
    assert!(
        setup::adversary(&mut env, &grid, &spec, None)
            .expect("adversary")
            .is_none()
    );
    let chronic =
        setup::chronic_index(&env, header["chronic"].as_str().expect("chronic")).expect("chronic");
    let start = header["start"].as_u64().expect("start") as usize;
    let max_step = header["max_step"].as_u64().map(|m| m as usize);
    let obs = env.reset(chronic, start, max_step, seed).expect("reset");
    assert_finite(obs, 0);
    let divergence_step = header["divergence_step"].as_u64().expect("step") as usize;
    assert_eq!(
        actions.len(),
        divergence_step,
        "one action per step up to the divergence"
    );
    for (k, dict) in actions.iter().enumerate() {
        let step = k + 1;
        let action = Action::from_grid2op(dict, &env.layout, &env.base).expect("action parses");
        let r = env.step(&action).expect("step runs");
        match &r.obs {
            Some(obs) => {
                assert_finite(obs, step);
                assert!(!r.done, "step {step}: done before the divergence step");
            }
            None => {
                assert_eq!(
                    step, divergence_step,
                    "game over at step {step}: {:?}",
                    r.info
                );
                assert!(r.done);
                assert_eq!(r.info.exception, vec!["Divergence of the AC power flow"]);
                assert_eq!(r.score, 0.0);
                assert!(env.is_done());
                return;
            }
        }
    }
    panic!("no game over by step {divergence_step}: the divergence passed as a solved step");
}

/// The solver's own verdict: an iterate with NaN mismatches is not a converged one (`f64::max`
/// drops NaN operands, which made a NaN solve look converged with mismatch 0).
#[test]
fn newton_reports_nan_mismatches_as_not_converged() {
    let ds = grid2op::load(&root().join("data/rte_case14_realistic")).expect("dataset loads");
    let mut net = ds.network;
    net.loads[3].p_mw = f64::NAN;
    let topo = net.initial_topology.clone();
    let opts = AcOptions {
        init: Init::Flat,
        ..AcOptions::default()
    };
    let s = PowerFlow::new()
        .solve_ac(&net, &topo, &opts)
        .expect("solve runs");
    assert!(!s.converged, "NaN injection solved as converged: {s:?}");
    assert!(s.max_mismatch.is_nan(), "max mismatch {}", s.max_mismatch);
}
