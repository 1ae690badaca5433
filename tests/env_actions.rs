//! Action parsing, the unitary topology enumeration against grid2op's measured counts (spec §4.5),
//! the observation encoding contract, and bad input to the environment.

mod common;

use std::path::PathBuf;

use gridsentry::env::action_table::{ActionTable, TableOptions, unitary_topologies};
use gridsentry::env::encoding::spec_for;
use gridsentry::env::{Action, Env, TopoLayout};
use serde_json::json;

use common::dataset;

/// grid2op 1.12.6 `get_all_unitary_topologies_set`, counted per substation (spec §4.5 table).
#[test]
fn unitary_topology_counts_match_grid2op() {
    let sandbox = dataset("l2rpn_case14_sandbox");
    let layout = TopoLayout::new(&sandbox.network);
    let default: Vec<usize> = (0..14)
        .map(|s| unitary_topologies(&layout, s, true).len())
        .collect();
    assert_eq!(default, vec![3, 29, 5, 31, 15, 57, 4, 0, 15, 3, 3, 3, 7, 3]);
    assert_eq!(default.iter().sum::<usize>(), 178);
    let no_alone: Vec<usize> = (0..14)
        .map(|s| unitary_topologies(&layout, s, false).len())
        .collect();
    assert_eq!(
        no_alone,
        vec![0, 25, 3, 26, 11, 53, 0, 0, 11, 0, 0, 0, 4, 0]
    );
    assert_eq!(no_alone.iter().sum::<usize>(), 133);
    let realistic = dataset("rte_case14_realistic");
    let layout = TopoLayout::new(&realistic.network);
    let total = |alone: bool| {
        (0..14)
            .map(|s| unitary_topologies(&layout, s, alone).len())
            .sum::<usize>()
    };
    assert_eq!((total(true), total(false)), (150, 105));
}

#[test]
fn topo_layout_matches_grid2op_positions() {
    let ds = dataset("l2rpn_case14_sandbox");
    let l = TopoLayout::new(&ds.network);
    assert_eq!(l.dim_topo, 57);
    assert_eq!(l.load_pos, vec![8, 12, 18, 23, 30, 40, 43, 46, 49, 53, 56]);
    assert_eq!(l.gen_pos, vec![7, 11, 28, 29, 35, 2]);
    assert_eq!(
        l.line_or_pos,
        vec![
            0, 1, 4, 5, 6, 10, 15, 24, 25, 26, 36, 37, 42, 48, 52, 16, 17, 22, 32, 39
        ]
    );
    assert_eq!(
        l.line_ex_pos,
        vec![
            3, 19, 9, 13, 20, 14, 21, 44, 47, 50, 41, 54, 45, 51, 55, 31, 38, 27, 34, 33
        ]
    );
}

#[test]
fn action_table_round_trips_and_is_hashed() {
    let ds = dataset("l2rpn_case14_sandbox");
    let layout = TopoLayout::new(&ds.network);
    let opts = TableOptions {
        redispatch_steps: vec![5.0],
        ..Default::default()
    };
    let table = ActionTable::build(&ds.network, &layout, &ds.gen_characteristics, &opts);
    // do-nothing + 133 topologies + 20 reconnections + 3 dispatchable gens × 2 directions.
    assert_eq!(table.len(), 1 + 133 + 20 + 6);
    let back: ActionTable = serde_json::from_str(&table.to_json()).expect("round trip");
    assert_eq!(back, table);
    assert_eq!(back.hash(), table.hash());
    for entry in &table.actions {
        let via_dict =
            Action::from_grid2op(&entry.to_grid2op(), &layout, &ds.network).expect("valid dict");
        assert_eq!(via_dict, entry.to_action(&layout));
    }
}

#[test]
fn observation_encoding_has_a_stable_spec() {
    let ds = dataset("l2rpn_case14_sandbox");
    let mut env = Env::new(ds).expect("env");
    let spec = spec_for("l2rpn_case14_sandbox", &env.layout, &env.gens);
    let obs = env.reset(0, 0, None, 0).expect("reset").clone();
    let mut v = vec![0f32; spec.size];
    spec.encode(&obs, &mut v).expect("encodes");
    let rho = spec
        .fields
        .iter()
        .find(|f| f.name == "rho")
        .expect("rho field");
    assert!(
        (f64::from(v[rho.offset]) - 0.3001).abs() < 1e-3,
        "rho[0] of sandbox t=0 is 0.3001 (spec §9.3)"
    );
    let mut short = obs.clone();
    short.rho.pop();
    let err = spec.encode(&short, &mut v).expect_err("wrong length");
    assert!(err.contains("rho"), "{err}");
    let mut nan = obs;
    nan.gen_p[0] = f64::NAN;
    assert!(
        spec.encode(&nan, &mut v)
            .expect_err("NaN")
            .contains("gen_p")
    );
    // A spec read from elsewhere whose field runs past the end: an error naming it, not a panic.
    let mut past_end = spec.clone();
    let last = past_end.fields.last_mut().expect("fields");
    last.offset += 1;
    let name = last.name.clone();
    let err = past_end
        .encode(&env.observation().clone(), &mut v)
        .expect_err("field past the end");
    assert!(err.contains(&name) && err.contains("outside"), "{err}");
    // pinned: the committed ONNX fixtures and models of this grid carry this hash
    assert_eq!(spec.hash(), "48eea2f3f5be033a");
}

#[test]
fn bad_actions_are_errors_not_panics() {
    let ds = dataset("l2rpn_case14_sandbox");
    let layout = TopoLayout::new(&ds.network);
    let net = &ds.network;
    let bad = [
        json!({"set_line_status": [[20, -1]]}),
        json!({"redispatch": [[0, "x"]]}),
        json!({"set_bus": {"substations_id": [[1, [1, 2]]]}}),
        json!({"set_bus": {"lines_or_id": [[0, 3]]}}),
        json!({"teleport": []}),
        json!({"change_line_status": ["no_such_line"]}),
        json!([1, 2, 3]),
    ];
    for b in bad {
        let e = Action::from_grid2op(&b, &layout, net).expect_err("invalid");
        assert!(!e.0.is_empty());
    }
    let ok = Action::from_grid2op(&json!({"change_line_status": ["0_1_0"]}), &layout, net)
        .expect("by name");
    assert!(ok.change_line_status[0]);
    let mut env = Env::new(ds).expect("env");
    env.reset(0, 0, None, 0).expect("reset");
    let mut wrong = Action::do_nothing(&env.layout);
    wrong.redispatch.pop();
    assert!(env.step(&wrong).is_err(), "wrong-size vectors are refused");
    assert!(env.reset(99, 0, None, 0).is_err(), "chronic out of range");
    assert!(env.reset(0, 10_000, None, 0).is_err(), "start past the end");
}

#[test]
fn episode_split_is_fixed() {
    use gridsentry::env::split::{self, BadChronics, Split};
    let episodes = |chronics: &[PathBuf], length: usize| {
        split::episodes(chronics, length, BadChronics::Fail)
            .expect("the shipped chronics are all usable")
            .episodes
    };
    let realistic = dataset("rte_case14_realistic");
    let eps = episodes(&realistic.chronics, 864);
    // Two chronics of 8064 steps: nine 864-step episodes each.
    assert_eq!(eps.len(), 18);
    let test: Vec<(usize, usize)> = eps
        .iter()
        .filter(|e| e.split == Split::Test)
        .map(|e| (e.chronic, e.start))
        .collect();
    assert_eq!(test, vec![(0, 5 * 864), (1, 2 * 864), (1, 8 * 864)]);
    assert_eq!(
        eps.iter().filter(|e| e.split == Split::Validation).count(),
        3
    );
    // The sandbox's chronics (575 steps) are shorter than the paper's episodes.
    let sandbox = dataset("l2rpn_case14_sandbox");
    assert!(episodes(&sandbox.chronics, 864).is_empty());
    assert_eq!(episodes(&sandbox.chronics, 575).len(), 3);
}

/// grid2op: simulating all 178 unitary topologies at t0 of sandbox 0000 gives 23 game overs
/// (spec §4.5). The same filter on the same state must find 23.
#[test]
fn simulated_game_overs_match_grid2op_count() {
    let ds = dataset("l2rpn_case14_sandbox");
    let mut env = Env::new(ds).expect("env");
    let opts = TableOptions {
        add_alone_line: true,
        reconnections: false,
        ..Default::default()
    };
    let mut table = ActionTable::build(
        &env.base.clone(),
        &env.layout.clone(),
        &env.gens.clone(),
        &opts,
    );
    assert_eq!(table.len(), 1 + 178);
    let removed = table
        .drop_game_overs(&mut env, &[(0, 0)])
        .expect("simulate");
    assert_eq!(removed, 23);
}

/// An episode's results depend only on its seed and actions: replaying it after other episodes
/// gives bit-identical observations (the warm start is cleared at reset).
#[test]
fn episodes_replay_bit_for_bit() {
    let ds = dataset("l2rpn_case14_sandbox");
    let mut env = Env::new(ds).expect("env");
    let run = |env: &mut Env, chronic: usize| -> Vec<Vec<f64>> {
        env.reset(chronic, 0, Some(50), 0).expect("reset");
        let split = Action::from_grid2op(
            &json!({"set_bus": {"substations_id": [[1, [1, 1, 2, 1, 2, 1]]]}}),
            &env.layout,
            &env.base,
        )
        .expect("action");
        (0..50)
            .map(|t| {
                let a = if t == 10 {
                    split.clone()
                } else {
                    Action::do_nothing(&env.layout)
                };
                env.step(&a).expect("step").obs.expect("no game over").rho
            })
            .collect()
    };
    let first = run(&mut env, 0);
    let _other = run(&mut env, 1);
    let again = run(&mut env, 0);
    assert_eq!(first, again);
}

/// `tools/reference/count_unitary_topologies.py data/rte_case14_realistic` (grid2op 1.12.6):
/// `get_all_unitary_topologies_set` per substation with `add_alone_line=True`, 150 in all, of
/// which 13 are the all-on-busbar-1 references: 137 real bus splits.
const GRID2OP_ALONE_REALISTIC: [usize; 14] = [3, 29, 5, 31, 15, 29, 4, 0, 15, 3, 3, 3, 7, 3];

/// The stored planner's table of rte_case14_realistic (`agent.planner.wide_table`): the agents'
/// table first, entry for entry (a model's indexes keep their meaning), then every other
/// unitary configuration grid2op enumerates, and the redispatch steps; written bit for bit by
/// `gridsentry actions --planner`.
#[test]
fn the_planner_table_extends_the_agents_table_with_every_unitary_split() {
    use gridsentry::env::action_table::TableAction;
    let env = Env::new(dataset("rte_case14_realistic")).unwrap();
    let agents = gridsentry::node::setup::action_table(&env).unwrap();
    let wide = gridsentry::env::stored_tables::stored_planner(&env)
        .expect("a stored planner's table")
        .unwrap();
    assert_eq!(agents.len(), 126);
    assert!(wide.starts_with(&agents));
    let mut per_sub = [0usize; 14];
    let (mut splits, mut reconnections, mut redispatch) = (0, 0, 0);
    for a in &wide.actions {
        match a {
            TableAction::SetSubstation { sub, buses } => {
                per_sub[*sub] += 1;
                splits += usize::from(buses.contains(&2));
            }
            TableAction::Reconnect { .. } => reconnections += 1,
            TableAction::Redispatch { .. } => redispatch += 1,
            TableAction::DoNothing => {}
            other => panic!("the 14-bus grid has no storage or renewables: {other:?}"),
        }
    }
    assert_eq!(per_sub, GRID2OP_ALONE_REALISTIC);
    assert_eq!(splits, 137);
    assert_eq!(reconnections, env.layout.n_line);
    // ±5 and ±10 MW on each of the 3 redispatchable generators, but ±5 only on the one whose
    // ramp is below 10 MW.
    assert_eq!(redispatch, 10);
    assert_eq!(wide.len(), 1 + 150 + env.layout.n_line + redispatch);
    let tmp = common::TempDir::new("planner_table");
    let out = tmp.path().join("planner.json");
    let run = std::process::Command::new(env!("CARGO_BIN_EXE_gridsentry"))
        .current_dir(common::root())
        .args([
            "actions",
            "--dataset",
            "data/rte_case14_realistic",
            "--add-alone-line",
            "--samples",
            "0",
            "--planner",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    common::assert_ran(&run, "gridsentry actions --planner");
    let stored = common::root().join("data/tables/rte_case14_realistic.planner.json");
    assert_eq!(std::fs::read(out).unwrap(), std::fs::read(stored).unwrap());
}
