//! AC power flow against the reference fixtures in `tests/fixtures/pf/` (PYPOWER for the MATPOWER
//! cases, pandapower for the grid2op datasets; see `tools/reference/README.md`). Every bus, branch
//! and generator of the fixture is compared, matched by `id`.

use gridsentry::grid::grid2op::{self, Injections};
use gridsentry::grid::{Network, matpower};
use gridsentry::powerflow::{PowerFlow, Solution};
use serde_json::Value;

mod common;
use common::pf::{compare, f64_list};
use common::{fixture, ref_opts, root};

fn solve(net: &Network) -> Solution {
    let mut pf = PowerFlow::new();
    pf.solve_ac(net, &net.initial_topology.clone(), &ref_opts())
        .unwrap_or_else(|e| panic!("{}: power flow failed: {e}", net.name))
}

fn load_matpower(case: &str) -> Network {
    let path = root().join("data/matpower").join(format!("{case}.m"));
    matpower::load(&path).unwrap_or_else(|e| panic!("{case}: cannot load: {e}"))
}

/// grid2op dataset with row 0 of its first chronic applied.
fn load_grid2op(name: &str) -> (grid2op::Dataset, Network) {
    let ds = grid2op::load(&root().join("data").join(name))
        .unwrap_or_else(|e| panic!("{name}: cannot load: {e}"));
    let mut net = ds.network.clone();
    let inj = Injections::read(&ds.chronics[0], &net, 0)
        .unwrap_or_else(|e| panic!("{name}: cannot read chronic row 0: {e}"));
    inj.apply(&mut net);
    (ds, net)
}

fn matpower_case(case: &str) {
    let fx = fixture(case);
    assert_eq!(fx["converged"], Value::Bool(true), "{case}: fixture");
    let net = load_matpower(case);
    let sol = solve(&net);
    compare(case, &sol, &fx).assert_ok();
}

fn grid2op_case(name: &str) {
    let fx = fixture(name);
    assert_eq!(fx["converged"], Value::Bool(true), "{name}: fixture");
    let (_, net) = load_grid2op(name);
    let sol = solve(&net);
    compare(name, &sol, &fx).assert_ok();
}

#[test]
fn case14_matches_pypower() {
    matpower_case("case14");
}

#[test]
fn case118_matches_pypower() {
    matpower_case("case118");
}

#[test]
fn case300_matches_pypower() {
    matpower_case("case300");
}

#[test]
fn sandbox_matches_pandapower() {
    grid2op_case("l2rpn_case14_sandbox");
}

#[test]
fn realistic_matches_pandapower() {
    grid2op_case("rte_case14_realistic");
}

// ---- element names and layout against grid2op (spec §1.2–§1.5) -------------------------------

/// Spec §1.3: (name, origin sub, extremity sub), identical in both datasets.
const LINES: [(&str, usize, usize); 20] = [
    ("0_1_0", 0, 1),
    ("0_4_1", 0, 4),
    ("1_2_2", 1, 2),
    ("1_3_3", 1, 3),
    ("1_4_4", 1, 4),
    ("2_3_5", 2, 3),
    ("3_4_6", 3, 4),
    ("5_10_7", 5, 10),
    ("5_11_8", 5, 11),
    ("5_12_9", 5, 12),
    ("8_9_10", 8, 9),
    ("8_13_11", 8, 13),
    ("9_10_12", 9, 10),
    ("11_12_13", 11, 12),
    ("12_13_14", 12, 13),
    ("3_6_15", 3, 6),
    ("3_8_16", 3, 8),
    ("4_5_17", 4, 5),
    ("6_7_18", 6, 7),
    ("6_8_19", 8, 6),
];

const LOADS: [(&str, usize); 11] = [
    ("load_1_0", 1),
    ("load_2_1", 2),
    ("load_3_2", 3),
    ("load_4_3", 4),
    ("load_5_4", 5),
    ("load_8_5", 8),
    ("load_9_6", 9),
    ("load_10_7", 10),
    ("load_11_8", 11),
    ("load_12_9", 12),
    ("load_13_10", 13),
];

fn check_layout(
    name: &str,
    net: &Network,
    gens: &[(&str, usize)],
    slack: usize,
    thermal_limits: &[f64],
) {
    let mut errors = Vec::new();
    assert_eq!(net.n_sub(), 14, "{name}: substations");
    assert_eq!(net.branches.len(), LINES.len(), "{name}: powerlines");
    for (i, (b, &(n, or, ex))) in net.branches.iter().zip(&LINES).enumerate() {
        if b.name != n {
            errors.push(format!(
                "{name}: branch {i} name: expected {n:?}, got {:?}",
                b.name
            ));
        }
        if (b.from_sub, b.to_sub) != (or, ex) {
            errors.push(format!(
                "{name}: branch {i} ({n}) from_sub/to_sub: expected {or}/{ex}, got {}/{}",
                b.from_sub, b.to_sub
            ));
        }
        let expected = thermal_limits[i];
        match b.thermal_limit_a {
            Some(got) if got == expected => {}
            got => errors.push(format!(
                "{name}: branch {i} thermal_limit_a: expected {expected}, got {got:?}"
            )),
        }
    }
    assert_eq!(net.gens.len(), gens.len(), "{name}: generators");
    for (i, (g, &(n, sub))) in net.gens.iter().zip(gens).enumerate() {
        if g.name != n || g.sub != sub {
            errors.push(format!(
                "{name}: gen {i}: expected {n:?} at sub {sub}, got {:?} at sub {}",
                g.name, g.sub
            ));
        }
        if g.is_slack != (i == slack) {
            errors.push(format!(
                "{name}: gen {i} is_slack: expected {}, got {}",
                i == slack,
                g.is_slack
            ));
        }
    }
    assert_eq!(net.loads.len(), LOADS.len(), "{name}: loads");
    for (i, (l, &(n, sub))) in net.loads.iter().zip(&LOADS).enumerate() {
        if l.name != n || l.sub != sub {
            errors.push(format!(
                "{name}: load {i}: expected {n:?} at sub {sub}, got {:?} at sub {}",
                l.name, l.sub
            ));
        }
    }
    assert!(errors.is_empty(), "{}", errors.join("\n"));
}

#[test]
fn sandbox_names_match_grid2op() {
    let (ds, _) = load_grid2op("l2rpn_case14_sandbox");
    let net = &ds.network;
    // grid2op's own names, recorded by the steps fixture.
    let steps = fixture("sandbox_0000_steps");
    let name_line: Vec<&str> = steps["name_line"]
        .as_array()
        .expect("name_line")
        .iter()
        .map(|v| v.as_str().expect("line name"))
        .collect();
    let name_gen: Vec<&str> = steps["name_gen"]
        .as_array()
        .expect("name_gen")
        .iter()
        .map(|v| v.as_str().expect("gen name"))
        .collect();
    let ours_line: Vec<&str> = net.branches.iter().map(|b| b.name.as_str()).collect();
    let ours_gen: Vec<&str> = net.gens.iter().map(|g| g.name.as_str()).collect();
    assert_eq!(
        ours_line, name_line,
        "sandbox: branch names vs grid2op name_line"
    );
    assert_eq!(ours_gen, name_gen, "sandbox: gen names vs grid2op name_gen");

    let fx = fixture("l2rpn_case14_sandbox");
    let limits = f64_list(&fx["thermal_limits"], "thermal_limits");
    assert_eq!(
        f64_list(&steps["thermal_limits"], "steps thermal_limits"),
        limits
    );
    let slack = fx["slack_gen"][0].as_u64().expect("slack_gen") as usize;
    assert_eq!(slack, 5);
    check_layout(
        "l2rpn_case14_sandbox",
        net,
        &[
            ("gen_1_0", 1),
            ("gen_2_1", 2),
            ("gen_5_2", 5),
            ("gen_5_3", 5),
            ("gen_7_4", 7),
            ("gen_0_5", 0),
        ],
        slack,
        &limits,
    );
    // Spec §1.2: "6_8_19" has origin sub 8 and extremity sub 6.
    let b19 = &net.branches[19];
    assert_eq!(
        (b19.name.as_str(), b19.from_sub, b19.to_sub),
        ("6_8_19", 8, 6)
    );
}

#[test]
fn realistic_names_match_grid2op() {
    let (ds, _) = load_grid2op("rte_case14_realistic");
    let fx = fixture("rte_case14_realistic");
    let limits = f64_list(&fx["thermal_limits"], "thermal_limits");
    let slack = fx["slack_gen"][0].as_u64().expect("slack_gen") as usize;
    assert_eq!(slack, 4);
    check_layout(
        "rte_case14_realistic",
        &ds.network,
        &[
            ("gen_1_0", 1),
            ("gen_2_1", 2),
            ("gen_5_2", 5),
            ("gen_7_3", 7),
            ("gen_0_4", 0),
        ],
        slack,
        &limits,
    );
}

#[test]
fn first_chronics_are_the_fixture_ones() {
    // The fixture was computed on chronic "000" row 0: make sure that is what chronics[0] is.
    let (ds, _) = load_grid2op("rte_case14_realistic");
    let fx = fixture("rte_case14_realistic");
    let first = ds.chronics[0]
        .file_name()
        .map(|n| n.to_string_lossy().into_owned());
    assert_eq!(first.as_deref(), fx["chronic"].as_str());
    let (ds, _) = load_grid2op("l2rpn_case14_sandbox");
    let first = ds.chronics[0]
        .file_name()
        .map(|n| n.to_string_lossy().into_owned());
    assert_eq!(first.as_deref(), Some("0000"));
}
