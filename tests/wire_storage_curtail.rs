//! Storage and curtailment recommendations on the wire (`GridAction.set_storage`, `curtail`):
//! an agent's table entries on the 118-bus grid, recorded to MCAP, decode in the `mcap` Python
//! reader and in rosbags (`tools/tests/check_mcap_log.py`) with the values the entries set, and
//! come back through our reader as the same environment action (`node::core::action_from_wire`,
//! what the simulator node applies); malformed vectors are refused naming the field.

mod common;

use gridsentry::env::Env;
use gridsentry::env::action_table::{ActionTable, TableAction};
use gridsentry::msgs::{GridAction, Message, Recommendation, Time, action_kind, reason, topics};
use gridsentry::node::core::action_from_wire;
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
    let expect = json!({
        "counts": {rec: 2},
        "types": {rec: "gridsentry_msgs/msg/Recommendation"},
        "fields": [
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
        .map(|m| match m.expect("a message").decode().expect("decodes") {
            Message::Recommendation(r) => r.action,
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
}
