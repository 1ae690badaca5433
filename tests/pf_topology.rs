//! Busbar splits of the sandbox (row 0 of chronic 0000) against the `sandbox_split_*` pandapower
//! fixtures, island reports for the splits that cut a generator off, and the reuse of the Newton
//! symbolic analysis across solves.

use std::path::PathBuf;

use gridsentry::grid::grid2op::{self, Injections};
use gridsentry::grid::{Busbar, Network, SubElement, Topology};
use gridsentry::powerflow::{AcOptions, ModelError, PfError, PowerFlow, Solution};
use serde_json::Value;

mod common;
use common::{fixture, ref_opts, root};

/// The sandbox dataset and its chronic 0000.
fn sandbox() -> (Network, PathBuf) {
    let ds = grid2op::load(&root().join("data/l2rpn_case14_sandbox"))
        .unwrap_or_else(|e| panic!("sandbox: cannot load: {e}"));
    let chronic = ds.chronics[0].clone();
    (ds.network, chronic)
}

/// The sandbox with row `row` of chronic 0000 applied.
fn sandbox_at(row: usize) -> Network {
    let (mut net, chronic) = sandbox();
    let inj = Injections::read(&chronic, &net, row)
        .unwrap_or_else(|e| panic!("sandbox: cannot read chronic row {row}: {e}"));
    inj.apply(&mut net);
    net
}

fn busbar(v: &Value) -> Busbar {
    match v.as_i64() {
        Some(1) => Busbar::One,
        Some(2) => Busbar::Two,
        other => panic!("local_topo value {other:?} is not 1 or 2"),
    }
}

/// The fixture's split applied to the initial topology.
fn split_topology(case: &str, net: &Network, fx: &Value) -> Topology {
    let sub = fx["split"]["sub"].as_u64().expect("split.sub") as usize;
    let local: Vec<Busbar> = fx["split"]["local_topo"]
        .as_array()
        .expect("split.local_topo")
        .iter()
        .map(busbar)
        .collect();
    let mut topo = net.initial_topology.clone();
    net.set_substation_topology(&mut topo, sub, &local)
        .unwrap_or_else(|e| panic!("{case}: set_substation_topology: {e}"));
    topo
}

/// Every bus, branch and generator of the fixture against the solution; all mismatches listed.
fn compare(case: &str, sol: &Solution, fx: &Value) {
    common::pf::compare(case, sol, fx).assert_ok();
}

fn split_case(case: &str) {
    let fx = fixture(case);
    assert!(
        fx.get("expect").is_none(),
        "{case}: fixture expects {}",
        fx["expect"]
    );
    assert_eq!(fx["converged"], Value::Bool(true), "{case}: fixture");
    let net = sandbox_at(0);
    let topo = split_topology(case, &net, &fx);
    // The busbar-2 node of the split substation is the fixture's extra bus.
    let sub = fx["split"]["sub"].as_u64().expect("split.sub") as usize;
    assert_eq!(
        net.bus_index(sub, Busbar::Two),
        fx["busbar2_bus_id"].as_u64().map(|v| v as usize),
        "{case}: busbar2_bus_id"
    );
    let mut pf = PowerFlow::new();
    let sol = pf
        .solve_ac(&net, &topo, &ref_opts())
        .unwrap_or_else(|e| panic!("{case}: power flow failed: {e}"));
    compare(case, &sol, &fx);
}

fn usize_list(v: &Value, what: &str) -> Vec<usize> {
    v.as_array()
        .unwrap_or_else(|| panic!("{what}: not a list"))
        .iter()
        .map(|x| {
            x.as_u64()
                .unwrap_or_else(|| panic!("{what}: {x} is not an index")) as usize
        })
        .collect()
}

fn islanded_case(case: &str) {
    let fx = fixture(case);
    assert_eq!(fx["expect"].as_str(), Some("islanded"), "{case}: fixture");
    let net = sandbox_at(0);
    let topo = split_topology(case, &net, &fx);
    let mut pf = PowerFlow::new();
    match pf.solve_ac(&net, &topo, &ref_opts()) {
        Err(PfError::Model(ModelError::Islanded(report))) => {
            let island = &fx["island"];
            for (key, got) in [
                ("buses", &report.buses),
                ("gens", &report.gens),
                ("loads", &report.loads),
                ("branches", &report.branches),
            ] {
                let expected = usize_list(&island[key], &format!("island.{key}"));
                assert_eq!(*got, expected, "{case}: island {key}");
            }
        }
        Err(other) => panic!("{case}: expected Err(Islanded), got Err({other:?})"),
        Ok(sol) => panic!(
            "{case}: expected Err(Islanded), got a solution (converged {})",
            sol.converged
        ),
    }
    // The DC power flow refuses the same topology the same way.
    match pf.solve_dc(&net, &topo) {
        Err(PfError::Model(ModelError::Islanded(_))) => {}
        other => panic!("{case}: DC: expected Err(Islanded), got {other:?}"),
    }
}

#[test]
fn split_1_0() {
    split_case("sandbox_split_1_0");
}

#[test]
fn split_1_1() {
    split_case("sandbox_split_1_1");
}

#[test]
fn split_1_2_is_islanded() {
    islanded_case("sandbox_split_1_2");
}

#[test]
fn split_4_0() {
    split_case("sandbox_split_4_0");
}

#[test]
fn split_4_1() {
    split_case("sandbox_split_4_1");
}

#[test]
fn split_4_2_dangling_trafo() {
    split_case("sandbox_split_4_2");
}

#[test]
fn split_5_0() {
    split_case("sandbox_split_5_0");
}

#[test]
fn split_5_1() {
    split_case("sandbox_split_5_1");
}

#[test]
fn split_7_0_is_islanded() {
    islanded_case("sandbox_split_7_0");
}

/// The fixtures' `split_elements` list the substation's elements in grid2op's local order; ours
/// must be the same, or `local_topo` would move the wrong elements.
#[test]
fn local_order_matches_fixtures() {
    let (net, _) = sandbox();
    for name in [
        "1_0", "1_1", "1_2", "4_0", "4_1", "4_2", "5_0", "5_1", "7_0",
    ] {
        let case = format!("sandbox_split_{name}");
        let fx = fixture(&case);
        let sub = fx["split"]["sub"].as_u64().expect("split.sub") as usize;
        let expected: Vec<SubElement> = fx["split_elements"]
            .as_array()
            .expect("split_elements")
            .iter()
            .map(|v| {
                let s = v.as_str().expect("element");
                let (kind, idx) = s.split_once(' ').expect("'kind index'");
                let idx: usize = idx.parse().expect("index");
                match kind {
                    "line_or" => SubElement::BranchOr(idx),
                    "line_ex" => SubElement::BranchEx(idx),
                    "gen" => SubElement::Gen(idx),
                    "load" => SubElement::Load(idx),
                    other => panic!("{case}: unknown element kind {other}"),
                }
            })
            .collect();
        assert_eq!(
            net.sub_elements(sub),
            expected,
            "{case}: elements of sub {sub}"
        );
    }
}

#[test]
fn symbolic_analysis_is_reused_while_the_topology_holds() {
    let row0 = sandbox_at(0);
    let row1 = sandbox_at(1);
    assert_ne!(
        row0.loads[0].p_mw, row1.loads[0].p_mw,
        "rows 0 and 1 should differ"
    );
    let base = row0.initial_topology.clone();
    let split = split_topology("sandbox_split_4_0", &row0, &fixture("sandbox_split_4_0"));
    let opts = AcOptions::default();
    let mut pf = PowerFlow::new();

    let a = pf.solve_ac(&row0, &base, &opts).expect("row 0");
    let b = pf.solve_ac(&row1, &base, &opts).expect("row 1");
    assert!(a.converged && b.converged);
    assert_ne!(a.branches[0].p_or_mw, b.branches[0].p_or_mw);
    assert_eq!(pf.stats.ac_solves, 2);
    assert_eq!(
        pf.stats.ac_symbolic_analyses, 1,
        "same topology, new injections: the symbolic analysis must be reused"
    );

    let s = pf.solve_ac(&row0, &split, &opts).expect("split");
    assert!(s.converged);
    assert_eq!(
        pf.stats.ac_symbolic_analyses, 2,
        "a busbar split changes the pattern"
    );
    let s2 = pf.solve_ac(&row1, &split, &opts).expect("split again");
    assert!(s2.converged);
    assert_eq!(
        pf.stats.ac_symbolic_analyses, 2,
        "the split solved again reuses its analysis"
    );

    // Recently solved topologies keep their analysis: going back to the original one re-uses it.
    let back = pf.solve_ac(&row0, &base, &opts).expect("back to base");
    assert!(back.converged);
    assert_eq!(pf.stats.ac_symbolic_analyses, 2);
    assert_eq!(pf.stats.ac_solves, 5);
    // And the result is the same as the first solve of that case.
    for (x, y) in a.branches.iter().zip(&back.branches) {
        assert!(
            (x.p_or_mw - y.p_or_mw).abs() < 1e-9,
            "branch {}: {} vs {}",
            x.id,
            x.p_or_mw,
            y.p_or_mw
        );
    }
}

/// Moving every element of a substation to busbar 2 is electrically the same grid: the result
/// must equal pandapower's base solution (with that substation's bus renumbered s → s + 14), and
/// the Ybus pattern — hence the symbolic analysis — must be reused.
#[test]
fn whole_substation_on_busbar_two_keeps_the_pattern() {
    let net = sandbox_at(0);
    let base = net.initial_topology.clone();
    let mut moved = base.clone();
    let n = net.sub_elements(5).len();
    net.set_substation_topology(&mut moved, 5, &vec![Busbar::Two; n])
        .expect("sub 5 layout");
    let mut pf = PowerFlow::new();
    pf.solve_ac(&net, &base, &ref_opts()).expect("base");
    let sol = pf.solve_ac(&net, &moved, &ref_opts()).expect("moved");
    assert_eq!(
        pf.stats.ac_symbolic_analyses, 1,
        "same electrical pattern: no new symbolic analysis"
    );
    let mut fx = fixture("l2rpn_case14_sandbox");
    for bus in fx["buses"].as_array_mut().expect("buses") {
        if bus["id"].as_u64() == Some(5) {
            bus["id"] = Value::from(5 + 14);
        }
    }
    compare("sandbox sub 5 on busbar 2", &sol, &fx);
}

/// The symbolic analysis belongs to the sparsity pattern, not to one topology: a topology pushed
/// out of the engine's topology cache by many others gets its analysis back from the pattern
/// cache, and its solution is unchanged.
#[test]
fn a_pattern_keeps_its_analysis_after_its_topology_is_evicted() {
    let net = sandbox_at(0);
    let base = net.initial_topology.clone();
    let fx = fixture("sandbox_split_4_0");
    let split = split_topology("sandbox_split_4_0", &net, &fx);
    let opts = ref_opts();
    let mut pf = PowerFlow::new();
    pf.solve_ac(&net, &base, &opts).expect("base");
    let first = pf.solve_ac(&net, &split, &opts).expect("split");
    assert_eq!(pf.stats.ac_symbolic_analyses, 2);

    // 60 distinct topologies with the base pattern: whole substations moved to busbar 2.
    let mut solved = 0;
    for mask in 1u32..=60 {
        let mut moved = base.clone();
        for sub in 0..6 {
            if mask & (1 << sub) != 0 {
                let n = net.sub_elements(sub).len();
                net.set_substation_topology(&mut moved, sub, &vec![Busbar::Two; n])
                    .expect("layout");
            }
        }
        assert!(pf.solve_ac(&net, &moved, &opts).expect("moved").converged);
        solved += 1;
    }
    assert_eq!(solved, 60);
    assert_eq!(
        pf.stats.ac_symbolic_analyses, 2,
        "topologies with the base pattern reuse its analysis"
    );
    let again = pf.solve_ac(&net, &split, &opts).expect("split again");
    assert_eq!(
        pf.stats.ac_symbolic_analyses, 2,
        "the evicted split topology finds its pattern's analysis"
    );
    for (x, y) in first.branches.iter().zip(&again.branches) {
        assert_eq!(x.p_or_mw, y.p_or_mw, "branch {}", x.id);
    }
    // And it is still pandapower's solution of that split.
    compare(
        "sandbox_split_4_0 (analysis from the pattern cache)",
        &again,
        &fx,
    );
}

/// A case with no solution (every load ×4) diverges with accurate static-pivot factors: the
/// solve is not redone with partial pivoting (it would diverge the same way; lightsim2grid's
/// KLU does not retry either), and the kept static analysis serves the next, solvable case.
#[test]
fn a_genuine_divergence_is_not_retried_with_pivoting() {
    let base = sandbox_at(0);
    let mut heavy = base.clone();
    for l in &mut heavy.loads {
        l.p_mw *= 4.0;
        l.q_mvar *= 4.0;
    }
    let topo = base.initial_topology.clone();
    let opts = AcOptions::default();
    let mut pf = PowerFlow::new();
    let h = pf.solve_ac(&heavy, &topo, &opts).expect("solve runs");
    assert!(!h.converged, "4× the load should have no solution");
    assert_eq!(pf.stats.pivoting_retries, 0);
    assert_eq!(pf.stats.ac_symbolic_analyses, 1);
    let ok = pf.solve_ac(&base, &topo, &opts).expect("solve runs");
    assert!(ok.converged);
    assert_eq!(
        pf.stats.ac_symbolic_analyses, 1,
        "the static analysis of the diverged case is reused"
    );
}
