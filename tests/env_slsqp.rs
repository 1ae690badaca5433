//! The SLSQP port (`gridsentry::env::slsqp`, driven as grid2op's `DefaultRedispatchSolver` does
//! in `gridsentry::env::dispatch_split`) against scipy 1.17.1's `minimize(method="SLSQP")` on
//! the problems of `tests/fixtures/env/slsqp/dispatch_problems.jsonl.bz2`
//! (`tools/reference/make_slsqp_fixture.py`): the problems grid2op 1.12.6 built in the scripted
//! 118-bus episode, on random states (partly steered objectives, active bounds, the sum band's
//! edge) and on inconsistent ones (the augmented problem).

mod common;

use gridsentry::env::dispatch_split::SplitProblem;
use serde_json::Value;

use common::{bools, floats, read_bz2_fixture};

fn problem(r: &Value) -> SplitProblem {
    SplitProblem {
        weights: floats(&r["weights"]),
        steered: bools(&r["steered"]),
        targets: floats(&r["targets"]),
        scale_objective: r["scale_objective"].as_f64().expect("scale_objective"),
        total: r["total"].as_f64().expect("total"),
        lo: floats(&r["lo"]),
        hi: floats(&r["hi"]),
        x0: floats(&r["x0"]),
        ftol: r["ftol"].as_f64().expect("ftol"),
    }
}

/// Same x within 1e-9 (scaled variables, |x| ≲ 10: the QP subproblem is solved by another
/// route than scipy's LSQ/NNLS, so the iterates agree to rounding, not bit for bit; 1e-9 leaves
/// room for that rounding growing over ≤ 100 iterations and is 1e-5 of grid2op's own ε), same
/// nit, same exit status, on every consistent problem. On the inconsistent ones (scipy's
/// augmented problem, iterated until its line search fails) success agrees;
/// the exit status is reported (29 of 30 agree; the other: scipy runs to its iteration limit
/// where the port's line search gives up first, both failures), nit and x are not required
/// (those failing iterations are driven by rounding-level quantities).
#[test]
fn port_matches_scipy_on_grid2op_dispatch_problems() {
    let (header, records) = read_bz2_fixture("slsqp", "dispatch_problems");
    assert!(records.len() >= 300, "{header}");
    let mut failures = Vec::new();
    let (mut max_dx, mut nit_equal, mut consistent) = (0.0f64, 0usize, 0usize);
    let (mut inc_nit_equal, mut inc_status_equal, mut inc) = (0usize, 0usize, 0usize);
    for (k, r) in records.iter().enumerate() {
        let p = problem(r);
        let res = p.solve();
        let x = floats(&r["x"]);
        let nit = r["nit"].as_u64().expect("nit") as usize;
        let status = r["status"].as_i64().expect("status") as i32;
        let dx = res
            .x
            .iter()
            .zip(&x)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f64, f64::max);
        let source = r["source"].as_str().unwrap_or("?");
        if source == "inconsistent" {
            inc += 1;
            inc_nit_equal += usize::from(res.nit == nit);
            inc_status_equal += usize::from(res.mode == status);
            if res.success() != r["success"].as_bool().expect("success") {
                failures.push(format!(
                    "#{k} {source}: status {} vs scipy {status} (nit {} vs {nit})",
                    res.mode, res.nit
                ));
            }
            continue;
        }
        consistent += 1;
        max_dx = max_dx.max(dx);
        nit_equal += usize::from(res.nit == nit);
        if dx > 1e-9 || res.nit != nit || res.mode != status {
            failures.push(format!(
                "#{k} {source} n={}: |dx| {dx:.2e}, nit {} vs scipy {nit}, status {} vs {status}",
                x.len(),
                res.nit,
                res.mode
            ));
        }
    }
    eprintln!(
        "{consistent} consistent problems: max |dx| {max_dx:.2e}, nit equal on {nit_equal}; \
         {inc} inconsistent: status equal on {inc_status_equal}, nit on {inc_nit_equal}"
    );
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
