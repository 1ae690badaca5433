//! The 36-substation grid's action tables: the unitary enumeration against grid2op's own counts
//! (`tools/reference/count_unitary_topologies.py`, grid2op 1.12.6), the stored reduced tables of
//! the 36- and 118-bus grids (`data/tables/`, `env::stored_tables`) and the simulation-based
//! selection that builds them (`env::table_selection`), at a small scale.

mod common;

use std::path::PathBuf;

use gridsentry::env::action_table::{TableAction, unitary_topologies};
use gridsentry::env::stored_tables::{parse_checked, stored};
use gridsentry::env::table_selection::{SelectOptions, runs_of, select};
use gridsentry::env::{Env, TopoLayout};
use gridsentry::grid::SubElement;

use common::dataset;

/// `count_unitary_topologies.py data/l2rpn_neurips_2020_track1`: grid2op's per-substation counts
/// with `add_alone_line=True` (its default: 66,810) and `False` (66,678).
const GRID2OP_ALONE: [usize; 36] = [
    0, 25, 3, 3, 32, 3, 3, 29, 3, 57, 3, 3, 7, 13, 7, 3, 65505, 3, 7, 3, 3, 125, 13, 497, 3, 3,
    253, 13, 15, 57, 2, 4, 13, 61, 3, 33,
];
const GRID2OP_NOT_ALONE: [usize; 36] = [
    0, 22, 0, 0, 26, 0, 0, 25, 0, 53, 0, 0, 4, 10, 4, 0, 65493, 0, 4, 0, 0, 119, 10, 491, 0, 0,
    246, 10, 11, 53, 0, 0, 10, 56, 0, 31,
];

/// Our enumeration gives grid2op's counts in both settings; the 132 topologies grid2op's default
/// (`add_alone_line=True`) has beyond gridsentry's default table (`add_alone_line = false`) are
/// the 116 splits that leave one line end alone on a busbar and the all-on-bus-1 references of
/// the 16 substations that have two valid configurations only with such splits.
#[test]
fn unitary_topology_counts_match_grid2op_on_track1() {
    for name in ["l2rpn_neurips_2020_track1", "l2rpn_icaps_2021"] {
        let ds = dataset(name);
        let layout = TopoLayout::new(&ds.network);
        let alone: Vec<usize> = (0..36)
            .map(|s| unitary_topologies(&layout, s, true).len())
            .collect();
        let not_alone: Vec<usize> = (0..36)
            .map(|s| unitary_topologies(&layout, s, false).len())
            .collect();
        assert_eq!(alone, GRID2OP_ALONE, "{name}");
        assert_eq!(not_alone, GRID2OP_NOT_ALONE, "{name}");
        assert_eq!(alone.iter().sum::<usize>(), 66_810);
        assert_eq!(not_alone.iter().sum::<usize>(), 66_678);
        // (lone line-end splits, references of substations enumerated only thanks to them)
        let (mut lone, mut references) = (0, 0);
        for sub in 0..36 {
            let strict = unitary_topologies(&layout, sub, false);
            for buses in unitary_topologies(&layout, sub, true) {
                if strict.contains(&buses) {
                    continue;
                }
                let positions: Vec<usize> = layout.sub_positions(sub).collect();
                let lone_line_end = [1, 2].iter().any(|&bus| {
                    let on: Vec<usize> =
                        (0..positions.len()).filter(|&k| buses[k] == bus).collect();
                    on.len() == 1
                        && matches!(
                            layout.element_at[positions[on[0]]],
                            SubElement::BranchOr(_) | SubElement::BranchEx(_)
                        )
                });
                if lone_line_end {
                    lone += 1;
                } else {
                    // A substation with fewer than two strict configurations is left out whole
                    // (grid2op's rule): its all-on-bus-1 reference comes back with the splits.
                    assert!(
                        strict.is_empty() && buses.iter().all(|&b| b == 1),
                        "{name}: sub {sub} {buses:?}"
                    );
                    references += 1;
                }
            }
        }
        assert_eq!((lone, references), (116, 16), "{name}");
    }
}

/// The stored reduced tables load for the 36- and 118-bus datasets, keep their recorded hashes
/// (the files stay bit for bit), hold only unitary topologies of the strict enumeration, every
/// line reconnection, and are within the size the 2020 winners used (208–500).
#[test]
fn stored_tables_fit_their_grids() {
    for (name, hash) in [
        ("l2rpn_neurips_2020_track1", TRACK1_TABLE_HASH),
        ("l2rpn_icaps_2021", ICAPS_TABLE_HASH),
        ("l2rpn_wcci_2022_dev", WCCI_2022_TABLE_HASH),
        ("l2rpn_idf_2023", IDF_2023_TABLE_HASH),
    ] {
        let ds = dataset(name);
        let env = Env::new(ds).expect("env");
        let table = stored(name, &env.layout, &env.gens, &env.storage)
            .expect("a stored table")
            .expect("it fits the grid");
        assert_eq!(table.hash(), hash, "{name}");
        let text = std::fs::read_to_string(
            PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(format!("data/tables/{name}.json")),
        )
        .expect("the table file");
        assert_eq!(
            text,
            table.to_json(),
            "{name}: the file is the canonical JSON"
        );
        assert!(
            (208..=500).contains(&table.len()),
            "{name}: {}",
            table.len()
        );
        assert_eq!(table.actions[0], TableAction::DoNothing);
        let mut reconnections = 0;
        for a in &table.actions {
            match a {
                TableAction::SetSubstation { sub, buses } => {
                    assert!(
                        buses.iter().all(|&b| b == 1)
                            || unitary_topologies(&env.layout, *sub, false).contains(buses),
                        "{name}: sub {sub} {buses:?}"
                    );
                }
                TableAction::Reconnect { .. } => reconnections += 1,
                TableAction::Redispatch { generator, mw } => {
                    let c = &env.gens[*generator];
                    assert!(c.redispatchable() && mw.abs() <= c.max_ramp_up.max(c.max_ramp_down));
                }
                TableAction::Storage { unit, mw } => {
                    let c = &env.storage[*unit];
                    assert!(*mw != 0.0 && mw.abs() <= c.max_p_absorb_mw.max(c.max_p_prod_mw));
                }
                TableAction::Curtail { generator, ratio } => {
                    assert!(env.gens[*generator].renewable() && (0.0..=1.0).contains(ratio));
                }
                TableAction::DoNothing => {}
            }
        }
        assert_eq!(reconnections, env.layout.n_line, "{name}");
    }
}

const TRACK1_TABLE_HASH: &str = "2fe3d1cbd16b936b";
const ICAPS_TABLE_HASH: &str = "97ff2320e1792888";
const WCCI_2022_TABLE_HASH: &str = "96af8ada8e2c7adb";
const IDF_2023_TABLE_HASH: &str = "a381d207d555a585";

/// Storage and curtailment entries are checked against the 118-bus grid's units when a table is
/// loaded: an unknown unit, a power beyond max_p_absorb (charge) or max_p_prod (discharge), a
/// non-finite power, curtailment of a non-renewable generator or outside [0, 1] are refused,
/// naming the entry; valid ones load. On a grid without storage any storage entry is refused.
#[test]
fn storage_and_curtail_entries_are_checked_against_the_grid() {
    let grid = "l2rpn_wcci_2022_dev";
    let env = Env::new(dataset(grid)).expect("env");
    let renewable = env
        .gens
        .iter()
        .position(|g| g.renewable())
        .expect("a renewable");
    let thermal = env
        .gens
        .iter()
        .position(|g| !g.renewable())
        .expect("a thermal");
    let table = |entry: &str| {
        format!(r#"{{"version":1,"grid":"{grid}","actions":[{{"kind":"do_nothing"}},{entry}]}}"#)
    };
    let check = |text: &str| parse_checked(grid, text, &env.layout, &env.gens, &env.storage);
    let good = check(&table(&format!(
        r#"{{"kind":"storage","unit":6,"mw":-12.0}},{{"kind":"storage","unit":0,"mw":12.0}},{{"kind":"curtail","generator":{renewable},"ratio":0.0}}"#
    )))
    .expect("valid entries load");
    assert_eq!(good.actions[1], TableAction::Storage { unit: 6, mw: -12.0 });
    for (entry, expect) in [
        (
            r#"{"kind":"storage","unit":7,"mw":1.0}"#.to_string(),
            "entry 1: storage unit 7 (the grid has 7)",
        ),
        (
            r#"{"kind":"storage","unit":0,"mw":12.5}"#.to_string(),
            "entry 1: set_storage of 12.5 MW on storage unit 0 (storage_22_0, max_p_absorb 12 MW)",
        ),
        (
            r#"{"kind":"storage","unit":2,"mw":-13.0}"#.to_string(),
            "max_p_prod 12 MW",
        ),
        (
            format!(r#"{{"kind":"curtail","generator":{thermal},"ratio":0.5}}"#),
            "only renewable generators",
        ),
        (
            format!(r#"{{"kind":"curtail","generator":{renewable},"ratio":1.5}}"#),
            "curtailment to 1.5 of Pmax",
        ),
        (
            format!(r#"{{"kind":"curtail","generator":{renewable},"ratio":-0.5}}"#),
            "entry 1: curtailment to -0.5",
        ),
        (
            r#"{"kind":"curtail","generator":62,"ratio":0.5}"#.to_string(),
            "entry 1: generator 62 (the grid has 62)",
        ),
    ] {
        let e = check(&table(&entry)).expect_err(&entry).to_string();
        assert!(e.contains(expect), "{e} (expected {expect:?})");
    }
    let track1 = Env::new(dataset("l2rpn_neurips_2020_track1")).expect("env");
    let e = parse_checked(
        "l2rpn_neurips_2020_track1",
        r#"{"version":1,"grid":"l2rpn_neurips_2020_track1","actions":[{"kind":"storage","unit":0,"mw":1.0}]}"#,
        &track1.layout,
        &track1.gens,
        &track1.storage,
    )
    .expect_err("no storage on track1")
    .to_string();
    assert!(e.contains("storage unit 0 (the grid has 0)"), "{e}");
}

/// A table that does not fit its grid is refused, naming the entry.
#[test]
fn a_table_that_does_not_fit_is_refused() {
    let ds = dataset("l2rpn_neurips_2020_track1");
    let env = Env::new(ds).expect("env");
    let grid = "l2rpn_neurips_2020_track1";
    let bad = [
        (
            r#"{"version":1,"grid":"l2rpn_neurips_2020_track1","actions":[{"kind":"do_nothing"},{"kind":"set_substation","sub":36,"buses":[1,2]}]}"#,
            "entry 1: substation 36",
        ),
        (
            r#"{"version":1,"grid":"l2rpn_neurips_2020_track1","actions":[{"kind":"set_substation","sub":0,"buses":[1,2]}]}"#,
            "entry 0: substation 0 has 3 elements",
        ),
        (
            r#"{"version":1,"grid":"l2rpn_neurips_2020_track1","actions":[{"kind":"reconnect","line":59}]}"#,
            "entry 0: line 59",
        ),
        (
            r#"{"version":1,"grid":"l2rpn_neurips_2020_track1","actions":[{"kind":"redispatch","generator":1,"mw":1.0}]}"#,
            "gen_39_17, wind",
        ),
        (
            r#"{"version":1,"grid":"l2rpn_neurips_2020_track1","actions":[{"kind":"redispatch","generator":0,"mw":2.0}]}"#,
            "ramp 1.4 MW",
        ),
        (
            r#"{"version":1,"grid":"l2rpn_case14_sandbox","actions":[]}"#,
            "built for grid l2rpn_case14_sandbox",
        ),
        (r#"{"version":1,"grid":"#, "not a table"),
    ];
    for (text, expect) in bad {
        let e = parse_checked(grid, text, &env.layout, &env.gens, &env.storage)
            .expect_err(text)
            .to_string();
        assert!(e.contains(expect), "{e} (expected {expect:?})");
    }
}

/// The selection at a small scale: the same table on one thread and on two, every improvable
/// state covered, and each kept topology a strict unitary configuration.
#[test]
fn selection_is_deterministic_and_covers_its_states() {
    let ds = dataset("l2rpn_neurips_2020_track1");
    let mut env = Env::new(ds).expect("env");
    let eps = gridsentry::env::split::episodes(
        &env.chronics,
        864,
        gridsentry::env::split::BadChronics::Fail,
    )
    .expect("episodes")
    .episodes;
    let opts = SelectOptions {
        size: 20,
        states: 6,
        screen_states: 0,
        horizon: 96,
        start_every: 288,
        threads: 1,
        ..Default::default()
    };
    let runs = runs_of(&eps, &opts);
    assert_eq!(runs.len(), 6);
    let (one, report) = select(&mut env, &runs, &opts).expect("selection");
    let (two, _) = select(
        &mut env,
        &runs,
        &SelectOptions {
            threads: 2,
            ..opts.clone()
        },
    )
    .expect("selection");
    assert_eq!(one, two);
    assert_eq!(report.states, 6);
    assert_eq!(report.covered_states, report.improvable_states);
    assert!(report.mean_reduction_kept <= report.mean_reduction_pool + 1e-12);
    assert!(report.mean_reduction_kept > 0.0);
    for a in &one.actions {
        if let TableAction::SetSubstation { sub, buses } = a {
            assert!(
                buses.iter().all(|&b| b == 1)
                    || unitary_topologies(&env.layout, *sub, false).contains(buses)
            );
            assert_ne!(
                *sub, 16,
                "no screen state: the 17-element substation is not searched"
            );
        }
    }
}

/// The train episodes the 118-bus selections draw their states from: l2rpn_idf_2023's forecast
/// tables hold 12 rows per chronic row (grid2op's `h_forecast`), which the split counts as one
/// chronic row each (it refused the chronics as tables of different lengths before).
#[test]
fn the_118_bus_train_splits_have_episodes() {
    for (name, length, expected) in [("l2rpn_wcci_2022_dev", 288, 1), ("l2rpn_idf_2023", 287, 4)] {
        let ds = dataset(name);
        let eps = gridsentry::env::split::episodes(
            &ds.chronics,
            length,
            gridsentry::env::split::BadChronics::Fail,
        )
        .expect("episodes")
        .episodes;
        let train = eps
            .iter()
            .filter(|e| e.split == gridsentry::env::split::Split::Train)
            .count();
        assert_eq!((eps.len(), train), (expected, expected), "{name}");
    }
}
