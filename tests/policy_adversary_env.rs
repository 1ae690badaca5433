//! The adversary's training environment: decisions only at the paper's attack times, the
//! attacked line is the adversary's choice, reward = −(protagonist score until the next decision)
//! plus a bonus on game over; bad actions and mismatched models are errors.

use std::path::PathBuf;

use gridsentry::env::Env;
use gridsentry::env::action_table::{ActionTable, TableOptions};
use gridsentry::grid::grid2op;
use gridsentry::policy::adversary_env::AdversaryEnv;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn make(bonus: f64) -> AdversaryEnv {
    let ds = grid2op::load(&root().join("data/l2rpn_case14_sandbox")).expect("sandbox");
    let env = Env::new(ds).expect("env");
    let table = ActionTable::build(&env.base, &env.layout, &env.gens, &TableOptions::default());
    let lines = vec![3, 4, 15, 12, 13, 14];
    AdversaryEnv::new(
        env,
        &root().join("tests/fixtures/policy/protagonist_linear.onnx"),
        table,
        lines,
        (20, 20, 10),
        bonus,
    )
    .expect("adversary env")
}

#[test]
fn decisions_follow_the_schedule_and_rewards_oppose_the_protagonist() {
    let mut adv = make(5.0);
    let obs = adv.reset(0, 0, None, 0).expect("reset");
    assert_eq!(obs.len(), adv.spec.size);
    assert_eq!(
        adv.env.current_step(),
        19,
        "the first decision is for step 20"
    );
    assert_eq!(adv.n_actions(), 7);
    let none = adv.step(6).expect("no attack");
    assert_eq!(none.attacked, None);
    assert_eq!(none.steps, 20);
    assert!(
        none.reward < 0.0 && none.reward >= -20.0,
        "minus a score in [0, 1] per step: {}",
        none.reward
    );
    let hit = adv.step(1).expect("attack line 4");
    // the attack step is recorded whether or not the game then ends
    assert_eq!(hit.attacked, Some(4));
    if !hit.game_over {
        assert_eq!(hit.steps, 20);
    }
    let mut total_steps = 40;
    let mut last = hit;
    while !last.done {
        last = adv.step(0).expect("attack line 3");
        total_steps += last.steps;
    }
    if last.game_over {
        assert!(
            last.reward > -20.0 + 5.0 - 1e-9,
            "the bonus is added on game over: {}",
            last.reward
        );
    } else {
        assert_eq!(total_steps + 19, 575);
    }
    assert!(
        adv.step(0).is_err(),
        "stepping a finished episode is an error"
    );
}

#[test]
fn bad_adversary_input_is_an_error() {
    let mut adv = make(0.0);
    adv.reset(0, 0, None, 0).expect("reset");
    assert!(adv.step(7).is_err(), "action out of range");
    let ds = grid2op::load(&root().join("data/l2rpn_case14_sandbox")).expect("sandbox");
    let env = Env::new(ds).expect("env");
    let other = ActionTable::build(
        &env.base,
        &env.layout,
        &env.gens,
        &TableOptions {
            add_alone_line: true,
            ..Default::default()
        },
    );
    let err = AdversaryEnv::new(
        env,
        &root().join("tests/fixtures/policy/protagonist_linear.onnx"),
        other,
        vec![3],
        (20, 20, 10),
        0.0,
    )
    .err()
    .expect("table hash mismatch");
    assert!(
        err.to_string().contains("gridsentry.action_table is"),
        "{err}"
    );
}
