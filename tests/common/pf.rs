//! Comparing a power-flow solution with a reference fixture of the common schema (`buses`,
//! `branches`, `gens`; `pf_reference`, `pf_topology`), and the number lists of the fixtures.

// `!(diff <= tol)` on purpose: a NaN must count as a mismatch.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use std::collections::HashMap;

use gridsentry::powerflow::Solution;
use serde_json::Value;

use super::{TOL_A, TOL_GEN, TOL_PQ, TOL_RHO, TOL_VA_DEG, TOL_VM_PU, angle_diff, id_of, num};

/// The numbers of the fixture list `v`; `what` names it in the failure.
pub fn f64_list(v: &Value, what: &str) -> Vec<f64> {
    v.as_array()
        .unwrap_or_else(|| panic!("{what}: not a list"))
        .iter()
        .map(|x| {
            x.as_f64()
                .unwrap_or_else(|| panic!("{what}: {x} is not a number"))
        })
        .collect()
}

/// The mismatches of one case against its fixture, and how many values were compared.
pub struct Mismatches {
    case: String,
    errors: Vec<String>,
    checked: usize,
}

impl Mismatches {
    pub fn new(case: &str) -> Mismatches {
        Mismatches {
            case: case.to_string(),
            errors: Vec::new(),
            checked: 0,
        }
    }

    pub fn check(&mut self, what: &str, id: usize, field: &str, expected: f64, got: f64, tol: f64) {
        self.checked += 1;
        let diff = (got - expected).abs();
        if !(diff <= tol) {
            self.errors.push(format!(
                "{}: {what} {id} {field}: expected {expected}, got {got} (|diff| {diff:.3e} > {tol:e})",
                self.case
            ));
        }
    }

    pub fn fail(&mut self, msg: String) {
        self.errors.push(format!("{}: {msg}", self.case));
    }

    pub fn assert_ok(self) {
        assert!(self.checked > 0, "{}: nothing was compared", self.case);
        assert!(
            self.errors.is_empty(),
            "{} mismatch(es) out of {} checks:\n{}",
            self.errors.len(),
            self.checked,
            self.errors.join("\n")
        );
    }
}

/// Compare a solution with a fixture of the common schema (`buses`, `branches`, `gens`): every
/// bus, branch and generator, matched by `id`, and their counts.
pub fn compare(case: &str, sol: &Solution, fx: &Value) -> Mismatches {
    let mut m = Mismatches::new(case);
    if !sol.converged {
        m.fail(format!(
            "did not converge ({} iterations, mismatch {:e})",
            sol.iterations, sol.max_mismatch
        ));
    }

    let buses: HashMap<usize, _> = sol.buses.iter().map(|b| (b.id, b)).collect();
    let fx_buses = fx["buses"].as_array().expect("fixture buses");
    let mut fx_ids: Vec<usize> = fx_buses.iter().map(id_of).collect();
    let mut our_ids: Vec<usize> = sol.buses.iter().map(|b| b.id).collect();
    fx_ids.sort_unstable();
    our_ids.sort_unstable();
    if fx_ids != our_ids {
        m.fail(format!("bus ids: expected {fx_ids:?}, got {our_ids:?}"));
    }
    for fb in fx_buses {
        let id = id_of(fb);
        let Some(b) = buses.get(&id) else {
            m.fail(format!("bus {id}: missing from the solution"));
            continue;
        };
        let vm = num(fb, "vm_pu").expect("vm_pu");
        let va = num(fb, "va_deg").expect("va_deg");
        m.check("bus", id, "vm_pu", vm, b.vm_pu, TOL_VM_PU);
        m.checked += 1;
        let d = angle_diff(b.va_deg, va);
        if !(d.abs() <= TOL_VA_DEG) {
            m.errors.push(format!(
                "{case}: bus {id} va_deg: expected {va}, got {} (|diff| {:.3e} > {TOL_VA_DEG:e})",
                b.va_deg,
                d.abs()
            ));
        }
    }

    let fx_branches = fx["branches"].as_array().expect("fixture branches");
    if fx_branches.len() != sol.branches.len() {
        m.fail(format!(
            "{} branches in the fixture, {} in the solution",
            fx_branches.len(),
            sol.branches.len()
        ));
    }
    for fb in fx_branches {
        let id = id_of(fb);
        let Some(b) = sol.branches.iter().find(|b| b.id == id) else {
            m.fail(format!("branch {id}: missing from the solution"));
            continue;
        };
        for (field, got, tol) in [
            ("p_or_mw", b.p_or_mw, TOL_PQ),
            ("q_or_mvar", b.q_or_mvar, TOL_PQ),
            ("p_ex_mw", b.p_ex_mw, TOL_PQ),
            ("q_ex_mvar", b.q_ex_mvar, TOL_PQ),
            ("a_or_a", b.a_or_a, TOL_A),
            ("a_ex_a", b.a_ex_a, TOL_A),
        ] {
            // Null currents (MATPOWER buses with BASE_KV = 0) are not compared.
            if let Some(expected) = num(fb, field) {
                m.check("branch", id, field, expected, got, tol);
            }
        }
        if let Some(expected) = num(fb, "rho") {
            match b.rho {
                Some(got) => m.check("branch", id, "rho", expected, got, TOL_RHO),
                None => m.fail(format!(
                    "branch {id} rho: expected {expected}, got None (no thermal limit)"
                )),
            }
        }
    }

    let fx_gens = fx["gens"].as_array().expect("fixture gens");
    if fx_gens.len() != sol.gens.len() {
        m.fail(format!(
            "{} gens in the fixture, {} in the solution",
            fx_gens.len(),
            sol.gens.len()
        ));
    }
    for fg in fx_gens {
        let id = id_of(fg);
        let Some(g) = sol.gens.iter().find(|g| g.id == id) else {
            m.fail(format!("gen {id}: missing from the solution"));
            continue;
        };
        m.check(
            "gen",
            id,
            "p_mw",
            num(fg, "p_mw").expect("p_mw"),
            g.p_mw,
            TOL_GEN,
        );
        m.check(
            "gen",
            id,
            "q_mvar",
            num(fg, "q_mvar").expect("q_mvar"),
            g.q_mvar,
            TOL_GEN,
        );
    }
    m
}
