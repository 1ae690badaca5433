//! grid2op 1.12.6's ambiguity rules for a redispatch on a generator that is not dispatchable,
//! against `tests/fixtures/env/tiny_redispatch_ambiguity.json` (made by
//! `tools/reference/make_tiny_redispatch_fixture.py`): such a delta is ambiguous only when
//! |delta| >= 1e-7 (float32), and every generator's delta is checked against its ramps. The
//! fixture's grid is l2rpn_case14_sandbox with the wind generator 2 given ramps of 5 MW (on the
//! shipped grids wind and solar have ramps of 0, so the ramp rule refuses them any delta); the
//! same edit is made here to the loaded characteristics. Each case is one step from a reset.

mod common;

use gridsentry::env::{Action, Env};
use gridsentry::grid::grid2op;
use serde_json::Value;

use common::root;

#[test]
fn tiny_redispatch_on_a_non_dispatchable_generator_is_ambiguous_as_grid2op() {
    let path = root().join("tests/fixtures/env/tiny_redispatch_ambiguity.json");
    let text = std::fs::read_to_string(&path).expect("fixture reads");
    let fx: Value = serde_json::from_str(&text).expect("fixture parses");
    let dataset = fx["dataset"].as_str().expect("dataset");
    let mut ds = grid2op::load(&root().join("data").join(dataset)).expect("dataset loads");
    let edits = fx["edits"].as_object().expect("edits");
    for (g, ramps) in edits {
        let g: usize = g.parse().expect("generator index");
        let c = &mut ds.gen_characteristics[g];
        c.max_ramp_up = ramps[0].as_f64().expect("ramp up");
        c.max_ramp_down = ramps[1].as_f64().expect("ramp down");
    }
    let floats = |k: &str| -> Vec<f64> {
        fx[k]
            .as_array()
            .expect(k)
            .iter()
            .map(|v| v.as_f64().expect(k))
            .collect()
    };
    let ups: Vec<f64> = ds
        .gen_characteristics
        .iter()
        .map(|c| c.max_ramp_up)
        .collect();
    let downs: Vec<f64> = ds
        .gen_characteristics
        .iter()
        .map(|c| c.max_ramp_down)
        .collect();
    assert_eq!(
        ups,
        floats("gen_max_ramp_up"),
        "ramps up as grid2op read them"
    );
    assert_eq!(
        downs,
        floats("gen_max_ramp_down"),
        "ramps down as grid2op read them"
    );
    let redispatchable: Vec<Value> = ds
        .gen_characteristics
        .iter()
        .map(|c| Value::Bool(c.redispatchable()))
        .collect();
    assert_eq!(
        &redispatchable,
        fx["gen_redispatchable"].as_array().expect("flags")
    );

    let mut env = Env::new(ds).expect("env");
    let cases = fx["cases"].as_array().expect("cases");
    let mut wrong = vec![];
    for case in cases {
        let action = Action::from_grid2op(&case["action"], &env.layout, &env.base)
            .expect("grid2op built this action");
        let ambiguous = action
            .check_ambiguous(&env.layout, &env.gens, &env.storage)
            .is_err();
        env.reset(0, 0, None, 0).expect("reset");
        let r = env.step(&action).expect("step runs");
        let want = (
            case["ambiguous"].as_bool().expect("ambiguous"),
            case["step_is_ambiguous"]
                .as_bool()
                .expect("step_is_ambiguous"),
        );
        if (ambiguous, r.info.is_ambiguous) != want {
            wrong.push(format!(
                "{}: check_ambiguous {ambiguous}, step {} (grid2op {want:?})",
                case["action"], r.info.is_ambiguous
            ));
        }
    }
    assert!(
        wrong.is_empty(),
        "{} of {} cases:\n{}",
        wrong.len(),
        cases.len(),
        wrong.join("\n")
    );
}
