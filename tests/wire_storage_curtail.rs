//! Storage and curtailment recommendations on the wire (`GridAction.set_storage`, `curtail`):
//! an agent's table entries on the 118-bus grid, recorded to MCAP, decode in the `mcap` Python
//! reader and in rosbags (`tools/tests/check_mcap_log.py`) with the values the entries set, and
//! come back through our reader as the same environment action (`node::core::action_from_wire`,
//! what the simulator node applies); malformed vectors are refused naming the field.

mod common;

use gridsentry::env::Env;
use gridsentry::env::Observation;
use gridsentry::env::action_table::{ActionTable, TableAction};
use gridsentry::msgs::{GridAction, Message, Recommendation, Time, action_kind, reason, topics};
use gridsentry::msgs::{GridTelemetry, from_cdr, to_cdr};
use gridsentry::node::core::action_from_wire;
use gridsentry::node::telemetry::{Expect, forecast_of, grid_info, telemetry_from_env, validate};
use gridsentry::policy::agent::{Agent, AgentOptions, Brain};
use gridsentry::record::{RecorderConfig, RecorderHandle, read_log};
use serde_json::json;

use common::dataset;

const GRID: &str = "l2rpn_wcci_2022_dev";

#[test]
fn storage_and_curtail_recommendations_survive_the_wire() {
    let env = Env::new(dataset(GRID)).expect("env");
    let renewable = env
        .gens
        .iter()
        .position(|g| g.renewable())
        .expect("a renewable generator");
    let (n_gen, n_storage) = (env.layout.n_gen, env.layout.storage_pos.len());
    let entries = vec![
        TableAction::DoNothing,
        TableAction::Storage { unit: 3, mw: -6.0 },
        TableAction::Curtail {
            generator: renewable,
            ratio: 0.5,
        },
    ];
    let expected: Vec<_> = entries.iter().map(|e| e.to_action(&env.layout)).collect();
    let table = ActionTable {
        version: 1,
        grid: GRID.into(),
        actions: entries,
    };
    let agent = Agent::new(
        env.clone(),
        GRID,
        table,
        Brain::Greedy,
        AgentOptions::default(),
    );
    let storage = agent.grid_action(1);
    let curtail = agent.grid_action(2);
    assert_eq!(storage.kind, action_kind::STORAGE);
    assert_eq!(storage.description, "storage 3 discharge 6.0 MW");
    assert_eq!(curtail.kind, action_kind::CURTAIL);
    assert_eq!(
        curtail.description,
        format!("curtail gen {renewable} to 50 %")
    );

    let dir = common::scratch("wire_storage_curtail", "log");
    let handle = RecorderHandle::spawn(RecorderConfig::new(&dir), 16).expect("recorder");
    let path = handle.current_file().expect("a log file");
    // The grid's description, with the lengths a subscriber checks set_storage and curtail by.
    let info = grid_info(&env, GRID, &agent.table.table.hash(), &[]);
    assert!(handle.record_message(&Message::GridInfo(info), 1_699_999_999_000_000_000));
    let msgs: Vec<Message> = [&storage, &curtail]
        .iter()
        .enumerate()
        .map(|(k, a)| {
            Message::Recommendation(Recommendation {
                stamp: Time::from_nanos(1_700_000_000_000_000_000 + k as u64 * 1_000_000),
                grid_id: GRID.into(),
                telemetry_seq: k as u64,
                step: k as u32,
                model_id: "greedy".into(),
                action: (*a).clone(),
                reason: reason::POLICY,
                ..Default::default()
            })
        })
        .collect();
    for (k, m) in msgs.iter().enumerate() {
        assert!(handle.record_message(m, 1_700_000_000_000_000_000 + k as u64));
    }
    handle.close().expect("close");

    let mut storage_wire = vec![0.0; n_storage];
    storage_wire[3] = -6.0;
    let mut curtail_wire = vec![-1.0; n_gen];
    curtail_wire[renewable] = 0.5;
    let rec = topics::RECOMMENDATION;
    let gi = topics::GRID_INFO;
    // grid2op's own flags and storage units (the wcci 2022 fixtures' header, written by
    // tools/reference/make_wcci2022_fixtures.py).
    let (header, _) = common::read_bz2_fixture("wcci2022", "dn_wcci2022_0");
    let n_storage_g2op = header["name_storage"]
        .as_array()
        .expect("name_storage")
        .len();
    assert_eq!(n_storage_g2op, n_storage);
    let expect = json!({
        "counts": {rec: 2, gi: 1},
        "types": {rec: "gridsentry_msgs/msg/Recommendation", gi: "gridsentry_msgs/msg/GridInfo"},
        "fields": [
            {"topic": gi, "index": 0, "field": "n_storage", "value": n_storage_g2op},
            {"topic": gi, "index": 0, "field": "gen_renewable", "value": header["gen_renewable"]},
            {"topic": gi, "index": 0, "field": "n_gen", "value": n_gen},
            {"topic": rec, "index": 0, "field": "action.kind", "value": action_kind::STORAGE},
            {"topic": rec, "index": 0, "field": "action.set_storage", "value": storage_wire},
            {"topic": rec, "index": 0, "field": "action.curtail", "value": []},
            {"topic": rec, "index": 0, "field": "action.grid2op_json", "value": "{\"set_storage\":[[3,-6.0]]}"},
            {"topic": rec, "index": 1, "field": "action.kind", "value": action_kind::CURTAIL},
            {"topic": rec, "index": 1, "field": "action.curtail", "value": curtail_wire},
            {"topic": rec, "index": 1, "field": "action.set_storage", "value": []},
            {"topic": rec, "index": 1, "field": "action.description", "value": curtail.description},
        ],
    });
    let out = common::check_mcap_log(std::slice::from_ref(&path), &expect);
    assert!(
        out.status.success(),
        "check_mcap_log.py failed:\n{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );

    let back: Vec<GridAction> = read_log(&path)
        .expect("our reader")
        .filter_map(|m| match m.expect("a message").decode().expect("decodes") {
            Message::Recommendation(r) => Some(r.action),
            Message::GridInfo(_) => None,
            other => panic!("unexpected {other:?}"),
        })
        .collect();
    assert_eq!(back, vec![storage.clone(), curtail.clone()]);
    for (wire, want) in back.iter().zip(&expected[1..]) {
        assert_eq!(&action_from_wire(&env, wire).expect("fits the grid"), want);
    }

    // Malformed vectors are refused, naming the field.
    let with = |f: &dyn Fn(&mut GridAction)| {
        let mut a = curtail.clone();
        f(&mut a);
        action_from_wire(&env, &a).expect_err("refused")
    };
    let e = with(&|a| a.curtail[renewable] = 1.5);
    assert!(e.contains("curtail value 1.5"), "{e}");
    let e = with(&|a| a.curtail.truncate(3));
    assert!(e.contains("curtail has 3 entries, the grid 62"), "{e}");
    let e = with(&|a| a.set_storage = vec![f64::NAN; n_storage]);
    assert!(e.contains("set_storage value NaN is not finite"), "{e}");
    let e = with(&|a| a.set_storage = vec![0.0; n_storage + 1]);
    assert!(e.contains("set_storage has 8 entries, the grid 7"), "{e}");
    // grid2op's ambiguity rules (`_is_storage_ambiguous`, `_is_curtailment_ambiguous`): past the
    // unit's power, or a curtailment of a generator that is not renewable.
    let too_much = env.storage[3].max_p_absorb_mw * 2.0;
    let e = with(&|a| {
        a.set_storage = vec![0.0; n_storage];
        a.set_storage[3] = too_much;
    });
    assert!(e.contains("exceeds its max_p_absorb"), "{e}");
    let thermal = env
        .gens
        .iter()
        .position(|g| !g.renewable())
        .expect("a dispatchable generator");
    let e = with(&|a| a.curtail[thermal] = 0.5);
    assert!(
        e.contains(&format!("curtail on non-renewable generator {thermal}")),
        "{e}"
    );
}

/// The daemon sees the grid's storage and curtailment state in its telemetry: after charging a
/// unit and curtailing a renewable, the snapshot that crosses the wire (CDR) restores an
/// environment (`Env::restore_live`, the daemon's simulator) whose simulation of a discharge
/// gives the simulator's own result. Before the telemetry carried the state, the daemon
/// simulated from every unit's initial charge and no curtailment.
#[test]
fn the_daemon_simulates_from_the_telemetrys_storage_and_curtailment_state() {
    let mut env = Env::new(dataset(GRID)).expect("env");
    env.reset(0, 0, None, 0).expect("reset");
    let renewable = env
        .gens
        .iter()
        .position(|g| g.renewable() && g.pmax_mw > 10.0)
        .expect("a renewable generator");
    let unit = 3;
    let charge = TableAction::Storage {
        unit,
        mw: env.storage[unit].max_p_absorb_mw,
    }
    .to_action(&env.layout);
    let curtail = TableAction::Curtail {
        generator: renewable,
        ratio: 0.0,
    }
    .to_action(&env.layout);
    let before = env.observation().storage_charge[unit];
    for action in [&charge, &charge, &charge] {
        let r = env.step(action).expect("step");
        assert!(!r.done && !r.info.is_ambiguous, "{:?}", r.info);
    }
    let obs = env.observation().clone();
    assert!(obs.storage_charge[unit] > before + 0.1, "the unit charged");

    let (_, seen, mut daemon) = the_daemon_from_the_wire(&env, 7);
    assert_eq!(seen.storage_charge, obs.storage_charge);
    assert_eq!(seen.curtailment_limit, obs.curtailment_limit);

    let discharge = TableAction::Storage {
        unit,
        mw: -env.storage[unit].max_p_prod_mw,
    }
    .to_action(&env.layout);
    let want = env.clone().simulate(&discharge).expect("simulate");
    let got = daemon.simulate(&discharge).expect("simulate");
    assert!(
        got.obs.is_some(),
        "daemon: {:?}; sim: {:?}",
        got.info,
        want.info
    );
    let (want, got) = (
        want.obs.expect("no game over"),
        got.obs.expect("no game over"),
    );
    for k in 0..want.storage_charge.len() {
        let d = (want.storage_charge[k] - got.storage_charge[k]).abs();
        assert!(
            d < 1e-9,
            "unit {k}: charge {} vs {}",
            got.storage_charge[k],
            want.storage_charge[k]
        );
    }
    for (k, (g, w)) in got.gen_p.iter().zip(&want.gen_p).enumerate() {
        assert!((g - w).abs() < 1e-6, "generator {k}: {g} vs {w} MW");
    }

    // The curtailment limits in force cross the wire too.
    env.step(&curtail).expect("step");
    let t = telemetry_from_env(&env, GRID, 8);
    let seen = validate(&t, &Expect::of(&env, GRID)).expect("valid");
    assert_eq!(seen.curtailment_limit[renewable], 0.0);
    assert_eq!(seen.curtailment_limit, env.observation().curtailment_limit);

    // A snapshot with a state that does not fit the grid is refused, naming the field.
    let mut bad = t.clone();
    bad.storage_charge.pop();
    let e = validate(&bad, &Expect::of(&env, GRID)).expect_err("refused");
    assert_eq!(e.code, "wrong_length", "{e:?}");
    assert!(e.detail.contains("storage_charge"), "{e:?}");
    let mut bad = t.clone();
    bad.curtailment_limit[0] = 1.5;
    let e = validate(&bad, &Expect::of(&env, GRID)).expect_err("refused");
    assert!(e.detail.contains("curtailment_limit[0]"), "{e:?}");
}

/// With a curtailment in force, the MW it removed in the observed step cross the wire
/// (`GridTelemetry.curtailment_mw`) and the daemon's simulation of the next step balances only
/// the change of curtailed MW, as the simulator does: generator P within 1e-6 MW. Before the
/// telemetry carried them, the daemon took the whole curtailment as new and made the
/// dispatchable generators compensate it a second time.
#[test]
fn the_daemon_simulates_the_next_step_under_a_standing_curtailment() {
    use gridsentry::env::Action;

    let (mut env, generator) = reset_with_its_largest_renewable();
    let obs = env.observation().clone();
    let ratio = 0.5 * obs.gen_p[generator] / env.gens[generator].pmax_mw;
    assert!(obs.gen_p[generator] > 10.0, "{} MW", obs.gen_p[generator]);
    let curtail = TableAction::Curtail { generator, ratio }.to_action(&env.layout);
    let nothing = Action::do_nothing(&env.layout);
    for action in [&curtail, &nothing] {
        let r = env.step(action).expect("step");
        assert!(!r.done && !r.info.is_ambiguous, "{:?}", r.info);
    }
    let obs = env.observation().clone();
    assert!(
        obs.curtailment_mw[generator] > 5.0,
        "the limit removes {} MW",
        obs.curtailment_mw[generator]
    );

    let (t, seen, mut daemon) = the_daemon_from_the_wire(&env, 9);
    assert_eq!(t.curtailment_mw, obs.curtailment_mw);
    assert_eq!(seen.curtailment_mw, obs.curtailment_mw);

    let want = env.clone().simulate(&nothing).expect("simulate");
    let got = daemon.simulate(&nothing).expect("simulate");
    let (want, got) = (
        want.obs.expect("the simulator: no game over"),
        got.obs.expect("the daemon: no game over"),
    );
    for (k, (g, w)) in got.gen_p.iter().zip(&want.gen_p).enumerate() {
        assert!((g - w).abs() < 1e-6, "generator {k}: {g} vs {w} MW");
    }
    for (k, (g, w)) in got
        .curtailment_mw
        .iter()
        .zip(&want.curtailment_mw)
        .enumerate()
    {
        assert!(
            (g - w).abs() < 1e-6,
            "generator {k}: curtailed {g} vs {w} MW"
        );
    }

    // A negative curtailment beyond float noise is refused, naming the field.
    let mut bad = t.clone();
    bad.curtailment_mw[generator] = -1.0;
    let e = validate(&bad, &Expect::of(&env, GRID)).expect_err("refused");
    assert_eq!(e.code, "bad_value", "{e:?}");
    assert!(
        e.detail.contains(&format!("curtailment_mw[{generator}]")),
        "{e:?}"
    );
}

/// Lifting a standing curtailment, the guard's recommendation that ended the guarded model's
/// wcci 2022 week episodes in `ImpossibleRedispatching` within 6 to 38 steps while the daemon
/// did not know the MW the limit removed: the daemon's simulation from the telemetry predicts
/// the simulator's outcome, game over or not, with generator P within 1e-6 MW. Without the
/// telemetry's `curtailment_mw` and `gen_p_delta` it predicts here an infeasible redispatch
/// where the simulator's step balances.
#[test]
fn the_daemon_simulates_lifting_a_standing_curtailment_as_the_simulator_steps_it() {
    use gridsentry::env::Action;

    let (mut env, generator) = reset_with_its_largest_renewable();
    let curtail = |ratio| TableAction::Curtail { generator, ratio }.to_action(&env.layout);
    let (cut, lift) = (curtail(0.0), curtail(1.0));
    let nothing = Action::do_nothing(&env.layout);
    for action in [&cut, &nothing, &nothing] {
        let r = env.step(action).expect("step");
        assert!(!r.done && !r.info.is_ambiguous, "{:?}", r.info);
    }
    let removed = env.observation().curtailment_mw[generator];
    assert!(removed > 10.0, "the limit removes {removed} MW");

    let (_, _, mut daemon) = the_daemon_from_the_wire(&env, 10);
    let want = env.clone().simulate(&lift).expect("simulate");
    let got = daemon.simulate(&lift).expect("simulate");
    assert_eq!(
        got.obs.is_some(),
        want.obs.is_some(),
        "daemon: {:?}; simulator: {:?}",
        got.info.exception,
        want.info.exception
    );
    assert_eq!(got.info.exception, want.info.exception);
    if let (Some(want), Some(got)) = (want.obs, got.obs) {
        for (k, (g, w)) in got.gen_p.iter().zip(&want.gen_p).enumerate() {
            assert!((g - w).abs() < 1e-6, "generator {k}: {g} vs {w} MW");
        }
        assert!(got.curtailment_mw[generator].abs() < 1e-9);
    }
}

/// The grid at the first row of its first scenario, and its renewable generator producing most.
fn reset_with_its_largest_renewable() -> (Env, usize) {
    let mut env = Env::new(dataset(GRID)).expect("env");
    env.reset(0, 0, None, 0).expect("reset");
    let obs = env.observation();
    let generator = (0..env.gens.len())
        .filter(|&g| env.gens[g].renewable())
        .max_by(|&a, &b| obs.gen_p[a].total_cmp(&obs.gen_p[b]))
        .expect("a renewable generator");
    (env, generator)
}

/// What the daemon makes of `env`'s state: its telemetry (snapshot `seq`) through a CDR round
/// trip, the validated observation, and an env restored from it with the telemetry's forecast.
fn the_daemon_from_the_wire(env: &Env, seq: u64) -> (GridTelemetry, Observation, Env) {
    let t = telemetry_from_env(env, GRID, seq);
    let t: GridTelemetry = from_cdr(&to_cdr(&t).expect("encode")).expect("decode");
    let seen = validate(&t, &Expect::of(env, GRID)).expect("valid");
    let mut daemon = Env::new(dataset(GRID)).expect("env");
    daemon
        .restore_live(&seen, forecast_of(&t))
        .expect("restore");
    (t, seen, daemon)
}
