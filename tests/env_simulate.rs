//! `Env::simulate` against grid2op's `obs.simulate` (forecast injections, same rules, no
//! opponent, state untouched), fixture from `tools/reference/make_simulate_fixture.py`. The same
//! records are also simulated on a second environment restored from the first one's observation
//! and forecast (`restore_live`, the daemon's path), one candidate after another as the guard does.
//! On the 118-bus grid, the daemon's simulation from grid2op's own observation (its telemetry)
//! after a redispatch, a curtailment and a storage setpoint.

mod common;

use std::path::PathBuf;

use gridsentry::env::{Action, Env};
use gridsentry::grid::grid2op;
use gridsentry::msgs::GridTelemetry;
use gridsentry::node::telemetry::{Expect, forecast_of, validate};
use serde_json::Value;

use common::floats;

#[test]
fn simulate_matches_grid2op() {
    check_fixture("data/l2rpn_case14_sandbox", "simulate_sandbox_0000.json");
}

/// Every unitary topology of rte_case14_realistic at three states, simulated back to back.
#[test]
fn simulated_topologies_match_grid2op() {
    check_fixture(
        "data/rte_case14_realistic",
        "simulate_realistic_000_topologies.json",
    );
}

fn check_fixture(dataset: &str, fixture_name: &str) {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(root.join("tests/fixtures/env").join(fixture_name))
        .expect("fixture");
    let fixture: Value = serde_json::from_str(&text).expect("json");
    let mut env = Env::new(grid2op::load(&root.join(dataset)).expect("dataset")).expect("env");
    env.reset(0, 0, None, 0).expect("reset");
    let mut live = Env::new(grid2op::load(&root.join(dataset)).expect("dataset")).expect("env");
    let mut failures = vec![];
    let mut t_now = 0;
    for rec in fixture["records"].as_array().expect("records") {
        let t = rec["t"].as_u64().expect("t") as usize;
        while t_now < t {
            env.step(&Action::do_nothing(&env.layout)).expect("advance");
            t_now += 1;
        }
        let before = env.observation().clone();
        let action = Action::from_grid2op(&rec["action"], &env.layout, &env.base).expect("action");
        let r = env.simulate(&action).expect("simulate");
        assert_eq!(
            env.observation(),
            &before,
            "simulate must not change the env"
        );
        let [lp, lq, gp, gv] = env.next_injections().expect("forecast");
        live.restore_live(&before, Some([&lp, &lq, &gp, &gv]))
            .expect("restore_live");
        let r_live = live.simulate(&action).expect("simulate (live)");
        for (path, r) in [("", r), (" [live]", r_live)] {
            let label = format!("t={t} action={}{path}", rec["action"]);
            if rec["done"].as_bool() != Some(r.done) {
                failures.push(format!("{label}: done {} vs {}", rec["done"], r.done));
                continue;
            }
            let reward_diff = (rec["reward"].as_f64().unwrap_or(f64::NAN) - r.reward).abs();
            if reward_diff.is_nan() || reward_diff > 2e-3 {
                failures.push(format!("{label}: reward {} vs {}", rec["reward"], r.reward));
            }
            if let Some(o) = &r.obs {
                for (name, want, got, tol) in [
                    ("rho", floats(&rec["rho"]), o.rho.clone(), 1e-4),
                    ("gen_p", floats(&rec["gen_p"]), o.gen_p.clone(), 2e-3),
                    (
                        "actual_dispatch",
                        floats(&rec["actual_dispatch"]),
                        o.actual_dispatch.clone(),
                        1e-2,
                    ),
                ] {
                    if want.len() != got.len() {
                        failures.push(format!(
                            "{label}: {name} has {} reference values, {} here",
                            want.len(),
                            got.len()
                        ));
                    }
                    for (i, (w, g)) in want.iter().zip(&got).enumerate() {
                        if (w - g).abs() > tol {
                            failures.push(format!("{label}: {name}[{i}] {w} vs {g}"));
                        }
                    }
                }
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// The daemon inside grid2op (`tools/grid2op_agent.py`): each grid2op observation becomes a
/// telemetry snapshot, validated into the live state the simulator restores. After a redispatch
/// (and then a curtailment, a storage setpoint) grid2op's `obs.simulate` balances every later
/// step with the redispatched generator weighed in its objective; a daemon that restored it as
/// never redispatched split the balancing otherwise: up to 4.5 MW off on a generator and 0.025
/// in rho on this fixture's candidates.
#[test]
fn simulation_from_grid2op_telemetry_matches_obs_simulate_after_a_redispatch() {
    let name = "simulate_live_wcci2022_0";
    let (header, states) = common::read_bz2_fixture("wcci2022", name);
    let grid = header["dataset"].as_str().expect("dataset");
    let mut live = Env::new(common::dataset(grid)).expect("env");
    let expect = Expect::of(&live, grid);
    let mut failures = vec![];
    for state in &states {
        let t = state["t"].as_u64().expect("t");
        let telemetry: GridTelemetry =
            serde_json::from_value(state["telemetry"].clone()).expect("telemetry");
        let obs = validate(&telemetry, &expect).expect("grid2op's observation validates");
        for rec in state["records"].as_array().expect("records") {
            live.restore_live(&obs, forecast_of(&telemetry))
                .expect("restore_live");
            let action =
                Action::from_grid2op(&rec["action"], &live.layout, &live.base).expect("action");
            let r = live.simulate(&action).expect("simulate");
            let label = format!("t={t} action={}", rec["action"]);
            if rec["done"].as_bool() != Some(r.done) {
                failures.push(format!("{label}: done {} vs {}", rec["done"], r.done));
                continue;
            }
            let Some(o) = &r.obs else { continue };
            for (field, want, got, tol) in [
                ("rho", floats(&rec["rho"]), &o.rho, 1e-5),
                ("gen_p", floats(&rec["gen_p"]), &o.gen_p, 1e-3),
                (
                    "actual_dispatch",
                    floats(&rec["actual_dispatch"]),
                    &o.actual_dispatch,
                    1e-3,
                ),
            ] {
                let worst = want
                    .iter()
                    .zip(got)
                    .map(|(w, g)| (w - g).abs())
                    .fold(0.0, f64::max);
                if want.len() != got.len() || worst > tol {
                    failures.push(format!(
                        "{label}: {field} off by up to {worst:.2e} ({} values, {} here)",
                        want.len(),
                        got.len()
                    ));
                }
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// The guard's N-1 check: a line forced out in the simulated step (as the adversary would trip it)
/// predicts the same next state as the agent disconnecting it, the action whose simulation is
/// checked against grid2op's `obs.simulate` above (`set_line_status`).
#[test]
fn simulated_outage_is_the_line_disconnection() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let ds = grid2op::load(&root.join("data/rte_case14_realistic")).expect("dataset");
    let mut env = Env::new(ds).expect("env");
    env.reset(0, 0, None, 0).expect("reset");
    let nothing = Action::do_nothing(&env.layout);
    for _ in 0..5 {
        env.step(&nothing).expect("step");
    }
    let (mut fatal, mut survived) = (0, 0);
    for line in 0..env.layout.n_line {
        let mut cut = Action::do_nothing(&env.layout);
        cut.set_line_status[line] = -1;
        let by_agent = env.simulate(&cut).expect("simulate");
        let by_outage = env
            .simulate_with_outage(&nothing, Some(line))
            .expect("simulate with outage");
        assert!(!by_agent.info.is_illegal, "line {line}");
        assert_eq!(by_agent.done, by_outage.done, "line {line}");
        match (&by_agent.obs, &by_outage.obs) {
            (Some(a), Some(b)) => {
                survived += 1;
                assert_eq!(a.line_status, b.line_status, "line {line}");
                assert_eq!(a.topo_vect, b.topo_vect, "line {line}");
                for (x, y) in a.rho.iter().zip(&b.rho) {
                    assert!((x - y).abs() < 1e-9, "line {line}: rho {x} vs {y}");
                }
            }
            (None, None) => fatal += 1,
            _ => panic!("line {line}: one simulation ends the game, the other does not"),
        }
    }
    // Some outages are fatal on this grid (radial lines), most are not.
    assert!(
        fatal > 0 && survived > 10,
        "{fatal} fatal, {survived} survived"
    );
    // The live state is untouched.
    assert_eq!(env.current_step(), 5);
}

/// rte_case14_realistic five steps in, `line` disconnected by the agent at the first step and
/// its status cooldown over: an action may reconnect it.
fn case14_with_line_out(line: usize) -> Env {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let ds = grid2op::load(&root.join("data/rte_case14_realistic")).expect("dataset");
    let mut env = Env::new(ds).expect("env");
    env.reset(0, 0, None, 0).expect("reset");
    let mut cut = Action::do_nothing(&env.layout);
    cut.set_line_status[line] = -1;
    env.step(&cut).expect("cut");
    let nothing = Action::do_nothing(&env.layout);
    for _ in 0..4 {
        env.step(&nothing).expect("step");
    }
    env
}

/// An attack in force goes on whatever the agent does: an outage simulated on a line that the
/// action reconnects (a bus set at one of its ends, or its status set) keeps the line out, the
/// next state being the one of doing nothing. Before, the line was tripped only if connected
/// before the action, so a reconnection under a continuing attack (grid2op's multi-area opponent
/// re-applies its attacks every step) was predicted to hold.
#[test]
fn simulated_outage_holds_against_a_reconnection() {
    let line = 5;
    let mut env = case14_with_line_out(line);
    let nothing = Action::do_nothing(&env.layout);
    assert!(!env.observation().line_status[line]);
    let mut by_bus = Action::do_nothing(&env.layout);
    by_bus.set_bus[env.layout.line_or_pos[line]] = 1;
    let mut by_status = Action::do_nothing(&env.layout);
    by_status.set_line_status[line] = 1;
    let idle = env.simulate(&nothing).expect("simulate doing nothing");
    let idle = idle.obs.expect("doing nothing survives");
    for (name, action) in [("set_bus", &by_bus), ("set_line_status", &by_status)] {
        let free = env.simulate(action).expect("simulate");
        assert!(!free.info.is_illegal, "{name}");
        assert!(
            free.obs.expect("survives").line_status[line],
            "{name} reconnects"
        );
        let attacked = env
            .simulate_with_outage(action, Some(line))
            .expect("simulate with outage");
        let attacked = attacked.obs.expect("survives");
        assert!(!attacked.line_status[line], "{name}: the attack holds");
        assert_eq!(attacked.line_status, idle.line_status, "{name}");
        assert_eq!(attacked.topo_vect, idle.topo_vect, "{name}");
        for (x, y) in attacked.rho.iter().zip(&idle.rho) {
            assert!((x - y).abs() < 1e-9, "{name}: rho {x} vs {y}");
        }
    }
}

/// `Action::reconnects` (which outages an outage scan simulates) says what `Env::step` does to a
/// disconnected line: true exactly for the legal actions after which the line is connected.
#[test]
fn reconnects_is_what_the_step_does_to_a_disconnected_line() {
    let line = 5;
    let mut env = case14_with_line_out(line);
    let (or, ex) = (env.layout.line_or_pos[line], env.layout.line_ex_pos[line]);
    let variant = |edit: &dyn Fn(&mut Action)| {
        let mut a = Action::do_nothing(&env.layout);
        edit(&mut a);
        a
    };
    let cases = [
        ("nothing", variant(&|_| {})),
        ("origin bus 1", variant(&|a| a.set_bus[or] = 1)),
        ("extremity bus 2", variant(&|a| a.set_bus[ex] = 2)),
        ("status 1", variant(&|a| a.set_line_status[line] = 1)),
        (
            "status changed",
            variant(&|a| a.change_line_status[line] = true),
        ),
        ("origin bus changed", variant(&|a| a.change_bus[or] = true)),
        (
            "status 1, extremity -1",
            variant(&|a| {
                a.set_line_status[line] = 1;
                a.set_bus[ex] = -1;
            }),
        ),
    ];
    let mut checked = 0;
    for (name, action) in &cases {
        let step = env.simulate(action).expect("simulate");
        if step.info.is_illegal || step.info.is_ambiguous {
            continue;
        }
        let connected = step.obs.expect("survives").line_status[line];
        assert_eq!(action.reconnects(&env.layout, line), connected, "{name}");
        checked += 1;
    }
    assert!(checked >= 5, "{checked} legal cases");
}

/// A scenario decoded on another thread (`scenario_loader`, the simulator's prefetch of its next
/// episode) and adopted is what `reset` then uses: the episode is step for step the one of an
/// environment that decoded the chronic itself. A chronic in memory needs no job; a bad index is
/// an error.
#[test]
fn a_prefetched_scenario_gives_the_same_episode() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let dataset = root.join("data/rte_case14_realistic");
    let mut prefetched = Env::new(grid2op::load(&dataset).expect("dataset")).expect("env");
    let mut plain = Env::new(grid2op::load(&dataset).expect("dataset")).expect("env");
    prefetched.reset(0, 0, Some(5), 0).expect("reset");
    let job = prefetched
        .scenario_loader(1)
        .expect("chronic 1 exists")
        .expect("chronic 1 is not in memory yet");
    let scenario = std::thread::spawn(job)
        .join()
        .expect("loader thread")
        .expect("chronic 1 decodes");
    prefetched.adopt_scenario(scenario);
    assert!(
        prefetched.scenario_loader(1).expect("index").is_none(),
        "an adopted scenario needs no second job"
    );
    assert!(prefetched.scenario_loader(0).expect("index").is_none());
    let err = prefetched
        .scenario_loader(999)
        .err()
        .expect("index out of range");
    assert!(err.to_string().contains("out of range"), "{err}");

    let a = prefetched
        .reset(1, 100, Some(50), 7)
        .expect("reset")
        .clone();
    let b = plain.reset(1, 100, Some(50), 7).expect("reset").clone();
    assert_eq!(a.rho, b.rho);
    let nothing = Action::do_nothing(&prefetched.layout);
    for t in 0..50 {
        let ra = prefetched.step(&nothing).expect("step");
        let rb = plain.step(&nothing).expect("step");
        let rho = |r: &gridsentry::env::StepResult| r.obs.as_ref().map(|o| o.rho.clone());
        assert_eq!(rho(&ra), rho(&rb), "step {t}");
        assert_eq!(ra.reward, rb.reward, "step {t}");
        assert_eq!(ra.done, rb.done, "step {t}");
        if ra.done {
            break;
        }
    }
}
