//! grid2op + LightSim do-nothing steps t = 0..5 of sandbox chronic 0000
//! (`tests/fixtures/pf/sandbox_0000_steps.json`, float32 observations) and the rounded values
//! printed in spec §9.3. Row t of the chronic is the state after step t (reset consumes row 0).

// `!(diff <= tol)` on purpose: a NaN must count as a mismatch.
#![allow(clippy::neg_cmp_op_on_partial_ord)]
// The spec's rounded rho values include 0.3010 and 0.5235, which clippy takes for log10(2) and π/6.
#![allow(clippy::approx_constant)]

use gridsentry::grid::Network;
use gridsentry::grid::grid2op::{self, Injections};
use gridsentry::powerflow::{AcOptions, PowerFlow, Solution};
mod common;
use common::pf::f64_list;
use common::{fixture, root};

const TOL_RHO: f64 = 1e-4;
const TOL_A: f64 = 1e-2;
const TOL_GEN_P: f64 = 1e-3;

/// AC solutions (default options, as grid2op's LightSim: DC start, tol 1e-8, 10 iterations) for
/// rows 0..=5 of chronic 0000, with one engine as an environment would use it.
fn solve_steps() -> (Network, Vec<Solution>) {
    let ds = grid2op::load(&root().join("data/l2rpn_case14_sandbox"))
        .unwrap_or_else(|e| panic!("sandbox: cannot load: {e}"));
    let chronic = &ds.chronics[0];
    assert!(
        chronic.ends_with("0000"),
        "first chronic: {}",
        chronic.display()
    );
    let mut pf = PowerFlow::new();
    let mut out = Vec::new();
    for t in 0..=5 {
        let mut net = ds.network.clone();
        Injections::read(chronic, &net, t)
            .unwrap_or_else(|e| panic!("sandbox: chronic 0000 row {t}: {e}"))
            .apply(&mut net);
        let topo = net.initial_topology.clone();
        let sol = pf
            .solve_ac(&net, &topo, &AcOptions::default())
            .unwrap_or_else(|e| panic!("t={t}: power flow failed: {e}"));
        assert!(
            sol.converged,
            "t={t}: not converged ({} iterations, mismatch {:e})",
            sol.iterations, sol.max_mismatch
        );
        out.push(sol);
    }
    (ds.network, out)
}

fn check(
    errors: &mut Vec<String>,
    t: usize,
    what: &str,
    i: usize,
    expected: f64,
    got: f64,
    tol: f64,
) {
    let diff = (got - expected).abs();
    if !(diff <= tol) {
        errors.push(format!(
            "t={t}: {what}[{i}]: expected {expected}, got {got} (|diff| {diff:.3e} > {tol:e})"
        ));
    }
}

#[test]
fn do_nothing_steps_match_grid2op_lightsim() {
    let fx = fixture("sandbox_0000_steps");
    let (net, sols) = solve_steps();
    let name_gen: Vec<&str> = fx["name_gen"]
        .as_array()
        .expect("name_gen")
        .iter()
        .map(|v| v.as_str().expect("name"))
        .collect();
    let ours: Vec<&str> = net.gens.iter().map(|g| g.name.as_str()).collect();
    assert_eq!(ours, name_gen, "grid2op gen order");

    let steps = fx["steps"].as_array().expect("steps");
    assert_eq!(steps.len(), 6);
    let mut errors = Vec::new();
    let mut checked = 0;
    for step in steps {
        let t = step["t"].as_u64().expect("t") as usize;
        let sol = &sols[t];
        let rho = f64_list(&step["rho"], "rho");
        let a_or = f64_list(&step["a_or"], "a_or");
        let gen_p = f64_list(&step["gen_p"], "gen_p");
        assert_eq!(rho.len(), sol.branches.len(), "t={t}: rho length");
        assert_eq!(a_or.len(), sol.branches.len(), "t={t}: a_or length");
        assert_eq!(gen_p.len(), sol.gens.len(), "t={t}: gen_p length");
        for (i, b) in sol.branches.iter().enumerate() {
            let got_rho = b.rho.unwrap_or(f64::NAN);
            check(&mut errors, t, "rho", i, rho[i], got_rho, TOL_RHO);
            check(&mut errors, t, "a_or", i, a_or[i], b.a_or_a, TOL_A);
            checked += 2;
        }
        for (i, g) in sol.gens.iter().enumerate() {
            check(&mut errors, t, "gen_p", i, gen_p[i], g.p_mw, TOL_GEN_P);
            checked += 1;
        }
    }
    assert_eq!(checked, 6 * (20 * 2 + 6));
    assert!(errors.is_empty(), "{}", errors.join("\n"));
}

/// Spec §9.3, as printed (rho to 4 decimals, a_or to 2, gen_p to 3).
const SPEC_RHO: [[f64; 20]; 6] = [
    [
        0.3001, 0.2911, 0.2845, 0.2256, 0.6434, 0.1866, 0.4118, 0.6667, 0.5218, 0.7988, 0.1064,
        0.2968, 0.3857, 0.5087, 0.4861, 0.4385, 0.4045, 0.4480, 0.4607, 0.3694,
    ],
    [
        0.3115, 0.2968, 0.2926, 0.2283, 0.6501, 0.1834, 0.4180, 0.6654, 0.5239, 0.8067, 0.1051,
        0.3059, 0.3876, 0.5244, 0.4907, 0.4422, 0.4101, 0.4577, 0.4601, 0.3742,
    ],
    [
        0.2997, 0.2925, 0.2857, 0.2264, 0.6486, 0.1872, 0.4070, 0.6613, 0.5216, 0.8010, 0.0845,
        0.3042, 0.3841, 0.5167, 0.4873, 0.4432, 0.4110, 0.4676, 0.4619, 0.3752,
    ],
    [
        0.2993, 0.2932, 0.2880, 0.2272, 0.6511, 0.1860, 0.4079, 0.6663, 0.5201, 0.8034, 0.0921,
        0.3018, 0.3881, 0.5268, 0.4903, 0.4447, 0.4142, 0.4696, 0.4637, 0.3797,
    ],
    [
        0.3112, 0.2990, 0.2928, 0.2296, 0.6579, 0.1870, 0.4121, 0.6605, 0.5192, 0.8003, 0.0727,
        0.3010, 0.3834, 0.5228, 0.4832, 0.4471, 0.4162, 0.4850, 0.4635, 0.3801,
    ],
    [
        0.3132, 0.3014, 0.2943, 0.2309, 0.6631, 0.1854, 0.4106, 0.6537, 0.5144, 0.7958, 0.0812,
        0.3115, 0.3782, 0.5235, 0.4855, 0.4515, 0.4222, 0.4944, 0.4587, 0.3827,
    ],
];

const SPEC_A_OR: [[f64; 20]; 6] = [
    [
        162.34, 130.97, 106.67, 143.51, 112.60, 53.18, 137.97, 438.02, 258.79, 660.63, 47.04,
        190.26, 324.02, 79.35, 322.75, 103.05, 48.13, 80.18, 915.02, 580.69,
    ],
    [
        168.54, 133.58, 109.73, 145.18, 113.76, 52.25, 140.02, 437.19, 259.84, 667.17, 46.45,
        196.08, 325.58, 81.80, 325.83, 103.91, 48.80, 81.93, 913.66, 588.22,
    ],
    [
        162.15, 131.62, 107.13, 144.01, 113.50, 53.35, 136.34, 434.45, 258.74, 662.44, 37.37,
        194.97, 322.67, 80.60, 323.57, 104.16, 48.91, 83.70, 917.33, 589.83,
    ],
    [
        161.92, 131.94, 107.99, 144.52, 113.95, 53.02, 136.64, 437.79, 257.98, 664.39, 40.69,
        193.48, 326.01, 82.18, 325.53, 104.51, 49.30, 84.05, 920.83, 596.91,
    ],
    [
        168.36, 134.57, 109.78, 146.03, 115.13, 53.28, 138.04, 433.93, 257.51, 661.89, 32.14,
        192.92, 322.06, 81.55, 320.87, 105.07, 49.53, 86.81, 920.57, 597.46,
    ],
    [
        169.46, 135.64, 110.35, 146.83, 116.04, 52.83, 137.55, 429.50, 255.14, 658.11, 35.88,
        199.66, 317.69, 81.67, 322.40, 106.10, 50.24, 88.49, 910.92, 601.65,
    ],
];

const SPEC_GEN_P: [[f64; 6]; 6] = [
    [73.200, 71.700, 36.400, 0.000, 0.000, 69.414],
    [73.300, 72.600, 36.600, 0.000, 0.000, 71.516],
    [73.900, 72.700, 35.600, 0.000, 0.000, 69.532],
    [74.300, 71.800, 35.400, 0.000, 0.000, 69.555],
    [73.800, 72.000, 34.400, 0.000, 0.000, 71.721],
    [74.200, 71.500, 33.700, 0.000, 0.000, 72.241],
];

#[test]
fn do_nothing_steps_match_spec_9_3_rounded() {
    let (_, sols) = solve_steps();
    // Half a unit of the last printed digit, plus our measured distance to LightSim (≤ 5.2e-4 A).
    let tol_rho = 0.5e-4 + 1e-5;
    let tol_a = 0.5e-2 + 1e-3;
    let tol_p = 0.5e-3 + 1e-5;
    let mut errors = Vec::new();
    for (t, sol) in sols.iter().enumerate() {
        for (i, b) in sol.branches.iter().enumerate() {
            let rho = b.rho.unwrap_or(f64::NAN);
            check(
                &mut errors,
                t,
                "rho (§9.3)",
                i,
                SPEC_RHO[t][i],
                rho,
                tol_rho,
            );
            check(
                &mut errors,
                t,
                "a_or (§9.3)",
                i,
                SPEC_A_OR[t][i],
                b.a_or_a,
                tol_a,
            );
        }
        for (i, g) in sol.gens.iter().enumerate() {
            check(
                &mut errors,
                t,
                "gen_p (§9.3)",
                i,
                SPEC_GEN_P[t][i],
                g.p_mw,
                tol_p,
            );
        }
    }
    assert!(errors.is_empty(), "{}", errors.join("\n"));
    // The examples the brief quotes.
    assert_eq!(format!("{:.4}", sols[0].branches[0].rho.unwrap()), "0.3001");
    assert_eq!(format!("{:.3}", sols[0].gens[5].p_mw), "69.414");
}

#[test]
fn losses_at_t0_match_spec() {
    // Spec §9.3: losses at t0 are 3.514 MW (Σ gen_p − Σ load_p).
    let ds = grid2op::load(&root().join("data/l2rpn_case14_sandbox")).expect("sandbox");
    let mut net = ds.network.clone();
    Injections::read(&ds.chronics[0], &net, 0)
        .expect("row 0")
        .apply(&mut net);
    let sol = PowerFlow::new()
        .solve_ac(&net, &net.initial_topology.clone(), &AcOptions::default())
        .expect("t0");
    let generation: f64 = sol.gens.iter().map(|g| g.p_mw).sum();
    let load: f64 = net.loads.iter().map(|l| l.p_mw).sum();
    let branch_losses: f64 = sol.branches.iter().map(|b| b.p_or_mw + b.p_ex_mw).sum();
    // The only shunt (sub 8) is purely reactive, so it takes no active power.
    assert!(net.shunts.iter().all(|s| s.p_mw == 0.0));
    assert!(
        ((generation - load) - 3.514).abs() < 5e-4,
        "losses: {}",
        generation - load
    );
    // Power balance: generation = load + branch losses.
    assert!(
        (generation - load - branch_losses).abs() < 1e-6,
        "balance: gen {generation}, load {load}, losses {branch_losses}"
    );
}
