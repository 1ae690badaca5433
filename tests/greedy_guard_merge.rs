//! The guarded greedy expert (`agent.greedy_guard`) on the 118-bus grid with its opponent: a
//! merge back to the reference topology must not undo a split that removed an attack exposure.
//! Before the merge checked the exposure of the state it leads to, the guard split substation
//! 48 on an exposed grid, merged it back at the next step (safe, no longer exposed), split it
//! again at the step after, and so on: the grid was exposed every other step and the topology
//! changed at every step (l2rpn_wcci_2022_dev, opponent seed 3, steps 65–80). Here no merge of a
//! substation is followed at the next step by a split of that same substation.

use serde_json::Value;

mod common;

/// The substation that table entry `index` sets, and whether it sets every element to busbar 1.
fn substation_entry(table: &Value, index: u64) -> Option<(u64, bool)> {
    let entry = &table["actions"][index as usize];
    if entry["kind"] != "set_substation" {
        return None;
    }
    let sub = entry["sub"].as_u64().expect("sub");
    let buses = entry["buses"].as_array().expect("buses");
    Some((sub, buses.iter().all(|b| b.as_u64() == Some(1))))
}

#[test]
fn a_merge_back_to_the_reference_topology_is_not_split_again_at_the_next_step() {
    let out = common::gridsentry(&[
        "eval",
        "--dataset",
        "data/l2rpn_wcci_2022_dev",
        "--split",
        "train",
        "--episodes",
        "1",
        "--length",
        "80",
        "--adversary",
        "dataset",
        "--agent",
        "greedy",
        "--guard",
        "--config",
        "config/greedy_guard.toml",
        "--seed",
        "3",
        "--json",
        "--quiet",
    ]);
    common::assert_ran(&out, "eval of the guarded greedy on l2rpn_wcci_2022_dev");
    let report = common::json_of_stdout(&String::from_utf8_lossy(&out.stdout));
    let table: Value = serde_json::from_str(
        &std::fs::read_to_string(common::root().join("data/tables/l2rpn_wcci_2022_dev.json"))
            .expect("read the stored table"),
    )
    .expect("parse the stored table");
    let actions = report["episodes"][0]["actions"]
        .as_array()
        .expect("actions");
    let steps: Vec<(u64, u64)> = actions
        .iter()
        .map(|a| (a[0].as_u64().expect("step"), a[1].as_u64().expect("index")))
        .collect();
    let splits = steps
        .iter()
        .filter(|(_, k)| matches!(substation_entry(&table, *k), Some((_, false))))
        .count();
    assert!(
        splits > 0,
        "the guard split no substation: nothing is tested ({actions:?})"
    );
    let undone: Vec<_> = steps
        .windows(2)
        .filter(|w| {
            let (merge, split) = (
                substation_entry(&table, w[0].1),
                substation_entry(&table, w[1].1),
            );
            w[1].0 == w[0].0 + 1
                && matches!((merge, split), (Some((a, true)), Some((b, false))) if a == b)
        })
        .collect();
    assert!(
        undone.is_empty(),
        "merges split again at the next step (step, entry): {undone:?}"
    );
}
