//! The guard's attack-exposure check (`policy::exposure`) against the power flow's own island
//! detection (`BusModel::build` → `Islanded`, the rule the env turns into grid2op's "non connected
//! grid" game over, itself checked against grid2op in `tests/env_grid2op.rs`): on states with
//! random bus splits and line outages, a line is exposed exactly when the grid without it is
//! islanded.

use gridsentry::env::action_table::{ActionTable, TableAction, TableOptions};
use gridsentry::env::opponent::Rng;
use gridsentry::env::{Action, Env, Observation};
use gridsentry::grid::{Busbar, Network, SubElement, Topology, grid2op};
use gridsentry::policy::exposure::ExposureCheck;
use gridsentry::powerflow::{BusModel, ModelError};

fn topology_of(net: &Network, env: &Env, obs: &Observation) -> Topology {
    let mut topo = net.default_topology();
    for (pos, el) in env.layout.element_at.iter().enumerate() {
        let b = Busbar::from_topo(obs.topo_vect[pos]).unwrap_or(Busbar::Disconnected);
        match *el {
            SubElement::BranchOr(l) => topo.branch_or[l] = b,
            SubElement::BranchEx(l) => topo.branch_ex[l] = b,
            SubElement::Gen(g) => topo.gens[g] = b,
            SubElement::Load(l) => topo.load[l] = b,
            SubElement::Storage(k) => topo.storage[k] = b,
        }
    }
    for (l, &on) in obs.line_status.iter().enumerate() {
        if !on {
            topo.branch_or[l] = Busbar::Disconnected;
            topo.branch_ex[l] = Busbar::Disconnected;
        }
    }
    topo
}

#[test]
fn exposed_lines_are_exactly_those_whose_loss_islands_the_grid() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let ds = grid2op::load(&root.join("data/rte_case14_realistic")).expect("dataset");
    let mut env = Env::new(ds).expect("env");
    // Keep the topologies the agents' table filters out (lines alone on a busbar): more bridges.
    let opts = TableOptions {
        add_alone_line: true,
        ..TableOptions::default()
    };
    let table = ActionTable::build(&env.base, &env.layout, &env.gens, &opts);
    let splits: Vec<Action> = table
        .actions
        .iter()
        .filter(|a| matches!(a, TableAction::SetSubstation { .. }))
        .map(|a| a.to_action(&env.layout))
        .collect();
    let n_line = env.layout.n_line;
    let mut rng = Rng::new(7);
    let mut check = ExposureCheck::new(&env.base);
    env.reset(0, 0, None, 0).expect("reset");
    let (mut states, mut exposed_seen, mut safe_seen) = (0, 0, 0);
    for step in 0..400 {
        let mut action = if rng.below(3) == 0 {
            Action::do_nothing(&env.layout)
        } else {
            splits[rng.below(splits.len())].clone()
        };
        if rng.below(4) == 0 {
            action.set_line_status[rng.below(n_line)] = -1;
        }
        let r = env.step(&action).expect("step");
        let Some(obs) = r.obs else {
            env.reset(0, 8 * step, None, step as u64).expect("reset");
            continue;
        };
        states += 1;
        let topo = topology_of(&env.base, &env, &obs);
        for l in 0..n_line {
            if !obs.line_status[l] {
                assert_eq!(check.count(&env.layout, &obs, &[l]), 0, "line {l} is out");
                continue;
            }
            let mut cut = topo.clone();
            cut.branch_or[l] = Busbar::Disconnected;
            cut.branch_ex[l] = Busbar::Disconnected;
            let report = match BusModel::build(&env.base, &cut) {
                Err(ModelError::Islanded(r)) => Some(r),
                _ => None,
            };
            let islanded = report.is_some();
            let exposed = check.count(&env.layout, &obs, &[l]) == 1;
            assert_eq!(
                exposed, islanded,
                "step {step}, line {l}: exposure says {exposed}, the power flow's island detection {islanded}; topo_vect {:?}, line_status {:?}, islands {report:?}",
                obs.topo_vect, obs.line_status
            );
            if islanded {
                exposed_seen += 1;
            } else {
                safe_seen += 1;
            }
        }
        if r.done {
            env.reset(0, 8 * step, None, step as u64).expect("reset");
        }
    }
    // The sample must hold both kinds, or the test proves nothing.
    assert!(states > 100, "{states} states");
    assert!(
        exposed_seen > 50 && safe_seen > 50,
        "{exposed_seen} exposed, {safe_seen} not"
    );
    // Several lines at once: the count is the number of exposed ones.
    let all: Vec<usize> = (0..n_line).collect();
    let obs = env.observation();
    let one_by_one: u32 = (0..n_line)
        .map(|l| check.count(&env.layout, obs, &[l]))
        .sum();
    assert_eq!(check.count(&env.layout, obs, &all), one_by_one);
}
