//! The `gridsentry pf` command as a user runs it: JSON and readable output, DC, timing, and bad
//! input, which must fail with a message naming the file and the field, never with a panic.

// `!(diff <= tol)` on purpose: a NaN must count as a mismatch.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use std::path::{Path, PathBuf};
use std::process::Output;

mod common;

use common::{TempDir, copy_dir, fixture, gridsentry, root};
use gridsentry::grid::grid2op::{self, Injections};
use serde_json::Value;

fn stdout(out: &Output) -> String {
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

fn json_out(out: &Output, what: &str) -> Value {
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!(
            "{what}: stdout is not JSON ({e}); stdout:\n{}\nstderr:\n{}",
            stdout(out),
            stderr(out)
        )
    })
}

fn f(v: &Value, key: &str, what: &str) -> f64 {
    v.get(key)
        .and_then(Value::as_f64)
        .unwrap_or_else(|| panic!("{what}: {key} missing or not a number in {v}"))
}

/// A copy of the sandbox dataset in a temp dir; returns (guard, dataset folder).
fn sandbox_copy(tag: &str) -> (TempDir, PathBuf) {
    let tmp = TempDir::new(tag);
    let dir = tmp.path().join("l2rpn_case14_sandbox");
    copy_dir(&root().join("data/l2rpn_case14_sandbox"), &dir);
    (tmp, dir)
}

fn path_str(p: &Path) -> &str {
    p.to_str().expect("temp paths are UTF-8")
}

/// Exit status non-zero, no panic, and stderr naming everything in `needles`.
fn assert_clean_failure(out: &Output, what: &str, needles: &[&str]) {
    let err = stderr(out);
    assert!(
        !out.status.success(),
        "{what}: expected a failure, got {:?}; stdout:\n{}",
        out.status,
        stdout(out)
    );
    assert!(
        !err.contains("panicked") && out.status.code() != Some(101),
        "{what}: the binary panicked:\n{err}"
    );
    for n in needles {
        assert!(
            err.contains(n),
            "{what}: stderr does not mention {n:?}:\n{err}"
        );
    }
}

// ---- normal runs --------------------------------------------------------------------------------

#[test]
fn json_matches_the_sandbox_fixture() {
    let out = gridsentry(&["pf", "data/l2rpn_case14_sandbox", "--json"]);
    assert!(
        out.status.success(),
        "exit {:?}: {}",
        out.status,
        stderr(&out)
    );
    let v = json_out(&out, "pf --json");
    assert_eq!(v["converged"], Value::Bool(true));
    let fx = fixture("l2rpn_case14_sandbox");
    let mut errors = Vec::new();
    let buses = v["buses"].as_array().expect("buses");
    for fb in fx["buses"].as_array().expect("fixture buses") {
        let id = fb["id"].as_u64().expect("id");
        let Some(b) = buses.iter().find(|b| b["id"].as_u64() == Some(id)) else {
            errors.push(format!("bus {id}: missing"));
            continue;
        };
        let (exp, got) = (f(fb, "vm_pu", "fixture"), f(b, "vm_pu", "output"));
        if !((exp - got).abs() <= 1e-6) {
            errors.push(format!("bus {id} vm_pu: expected {exp}, got {got}"));
        }
    }
    let branches = v["branches"].as_array().expect("branches");
    for fb in fx["branches"].as_array().expect("fixture branches") {
        let id = fb["id"].as_u64().expect("id");
        let Some(b) = branches.iter().find(|b| b["id"].as_u64() == Some(id)) else {
            errors.push(format!("branch {id}: missing"));
            continue;
        };
        let (exp, got) = (f(fb, "p_or_mw", "fixture"), f(b, "p_or_mw", "output"));
        if !((exp - got).abs() <= 1e-4) {
            errors.push(format!("branch {id} p_or_mw: expected {exp}, got {got}"));
        }
    }
    assert_eq!(buses.len(), 14);
    assert_eq!(branches.len(), 20);
    assert!(errors.is_empty(), "{}", errors.join("\n"));
}

#[test]
fn readable_output_says_converged() {
    let out = gridsentry(&["pf", "data/l2rpn_case14_sandbox"]);
    assert!(
        out.status.success(),
        "exit {:?}: {}",
        out.status,
        stderr(&out)
    );
    let text = stdout(&out);
    assert!(text.contains("converged"), "{text}");
    assert!(!text.contains("NOT converged"), "{text}");
    assert!(text.contains("6_8_19"), "branch names are printed: {text}");
}

/// pandapower 3.5.6 `rundcpp(net, calculate_voltage_angles=True, numba=False)` on the sandbox with
/// row 0 of chronic 0000 (the net of `tools/reference/make_pf_fixtures.py::make_net`), res_line
/// p_from_mw then res_trafo p_hv_mw.
const PANDAPOWER_DC_P_OR: [f64; 20] = [
    35.27889395157865,
    30.621110435323097,
    23.941704709677264,
    35.26389244514957,
    27.273293744993985,
    8.641701657919459,
    -35.03797671691329,
    12.696958187199481,
    8.003126939360005,
    19.556343862723303,
    -0.4969583779343312,
    5.4405291979167,
    -9.196958187199467,
    2.503126939360012,
    9.359470992818181,
    20.929137010956367,
    12.214434571965418,
    15.856427463403893,
    0.0,
    -20.929137010956378,
];

/// The same run's res_bus va_degree.
const PANDAPOWER_DC_VA_DEG: [f64; 14] = [
    0.0,
    -1.1960219842357234,
    -3.911692552387186,
    -4.758518578402114,
    -3.913148458200856,
    -6.047072208872577,
    -7.211014978116966,
    -7.211014978116966,
    -8.530201234775657,
    -8.506141027861993,
    -7.494034139149203,
    -7.220077187743082,
    -7.506742303833685,
    -9.373028044016287,
];

/// The same run's res_gen p_mw (the slack, gen 5, takes 65.9000044 MW).
const PANDAPOWER_DC_GEN_P: [f64; 6] = [
    73.19999694824219,
    71.69999694824219,
    36.400001525878906,
    0.0,
    0.0,
    65.90000438690174,
];

#[test]
fn dc_json_is_lossless_balanced_and_matches_pandapower() {
    let out = gridsentry(&["pf", "data/l2rpn_case14_sandbox", "--dc", "--json"]);
    assert!(
        out.status.success(),
        "exit {:?}: {}",
        out.status,
        stderr(&out)
    );
    let v = json_out(&out, "pf --dc --json");
    let mut errors = Vec::new();
    let branches = v["branches"].as_array().expect("branches");
    assert_eq!(branches.len(), 20);
    for b in branches {
        let id = b["id"].as_u64().expect("id") as usize;
        let (p_or, p_ex) = (f(b, "p_or_mw", "dc"), f(b, "p_ex_mw", "dc"));
        if !((p_or + p_ex).abs() <= 1e-9) {
            errors.push(format!(
                "branch {id}: p_or {p_or} + p_ex {p_ex} = {} is not 0",
                p_or + p_ex
            ));
        }
        let exp = PANDAPOWER_DC_P_OR[id];
        if !((p_or - exp).abs() <= 1e-6) {
            errors.push(format!(
                "branch {id} p_or_mw: expected {exp} (pandapower DC), got {p_or}"
            ));
        }
    }
    let buses = v["buses"].as_array().expect("buses");
    assert_eq!(buses.len(), 14);
    for b in buses {
        let id = b["id"].as_u64().expect("id") as usize;
        let (exp, got) = (PANDAPOWER_DC_VA_DEG[id], f(b, "va_deg", "dc"));
        if !((exp - got).abs() <= 1e-6) {
            errors.push(format!(
                "bus {id} va_deg: expected {exp} (pandapower DC), got {got}"
            ));
        }
    }
    let gens = v["gens"].as_array().expect("gens");
    assert_eq!(gens.len(), 6);
    for g in gens {
        let id = g["id"].as_u64().expect("id") as usize;
        let (exp, got) = (PANDAPOWER_DC_GEN_P[id], f(g, "p_mw", "dc"));
        if !((exp - got).abs() <= 1e-6) {
            errors.push(format!(
                "gen {id} p_mw: expected {exp} (pandapower DC), got {got}"
            ));
        }
    }
    assert!(errors.is_empty(), "{}", errors.join("\n"));

    // The slack balances total load minus the other generators (DC is lossless).
    let ds = grid2op::load(&root().join("data/l2rpn_case14_sandbox")).expect("sandbox");
    let mut net = ds.network.clone();
    Injections::read(&ds.chronics[0], &net, 0)
        .expect("row 0")
        .apply(&mut net);
    let slack = net.gens.iter().position(|g| g.is_slack).expect("slack");
    let load: f64 = net.loads.iter().map(|l| l.p_mw).sum();
    let others: f64 = net
        .gens
        .iter()
        .enumerate()
        .filter(|&(i, _)| i != slack)
        .map(|(_, g)| g.p_mw)
        .sum();
    let slack_p = f(&gens[slack], "p_mw", "dc slack");
    assert!(
        (slack_p - (load - others)).abs() <= 1e-9,
        "slack p {slack_p} vs load {load} − other gens {others} = {}",
        load - others
    );
}

#[test]
fn repeat_reports_timing_medians() {
    let out = gridsentry(&["pf", "data/l2rpn_case14_sandbox", "--repeat", "5", "--json"]);
    assert!(
        out.status.success(),
        "exit {:?}: {}",
        out.status,
        stderr(&out)
    );
    let v = json_out(&out, "pf --repeat 5 --json");
    let t = &v["timing"];
    assert!(t.is_object(), "no timing object: {v}");
    for key in ["flat_ms_median", "warm_ms_median", "dc_ms_median"] {
        let ms = f(t, key, "timing");
        assert!(ms.is_finite() && ms >= 0.0, "timing.{key} = {ms}");
    }
    assert_eq!(t["n"].as_u64(), Some(5), "timing.n: {t}");
    // One persistent engine on one topology: a single symbolic analysis.
    assert_eq!(
        t["stats"]["ac_symbolic_analyses"].as_u64(),
        Some(1),
        "timing.stats: {t}"
    );
}

#[test]
fn warm_start_from_own_output_converges_fast() {
    let tmp = TempDir::new("warm-ok");
    let first = gridsentry(&["pf", "data/l2rpn_case14_sandbox", "--json"]);
    assert!(first.status.success(), "{}", stderr(&first));
    let file = tmp.path().join("previous.json");
    std::fs::write(&file, &first.stdout).expect("write warm file");
    let out = gridsentry(&[
        "pf",
        "data/l2rpn_case14_sandbox",
        "--json",
        "--warm-from",
        path_str(&file),
    ]);
    assert!(
        out.status.success(),
        "exit {:?}: {}",
        out.status,
        stderr(&out)
    );
    let v = json_out(&out, "pf --warm-from");
    assert_eq!(v["converged"], Value::Bool(true));
    let iterations = v["iterations"].as_u64().expect("iterations");
    assert!(
        iterations <= 1,
        "warm start from the solution: {iterations} iterations"
    );
}

// ---- non-convergence ------------------------------------------------------------------------------

fn assert_not_converged(out: &Output, what: &str) {
    assert_eq!(
        out.status.code(),
        Some(2),
        "{what}: exit code; stderr:\n{}",
        stderr(out)
    );
    assert!(!stderr(out).contains("panicked"), "{what}: {}", stderr(out));
    let v = json_out(out, what);
    assert_eq!(v["converged"], Value::Bool(false), "{what}");
    assert!(
        v["iterations"].is_u64(),
        "{what}: iterations: {}",
        v["iterations"]
    );
    let mm = v["max_mismatch"].as_f64();
    assert!(
        mm.is_some_and(|m| m > 1e-8),
        "{what}: max_mismatch: {}",
        v["max_mismatch"]
    );
}

#[test]
fn max_iter_1_does_not_converge() {
    let out = gridsentry(&["pf", "data/matpower/case14.m", "--max-iter", "1", "--json"]);
    assert_not_converged(&out, "case14 --max-iter 1");
    let v = json_out(&out, "case14 --max-iter 1");
    assert_eq!(v["iterations"].as_u64(), Some(1));
}

#[test]
fn loads_times_20_does_not_converge() {
    let text = std::fs::read_to_string(root().join("data/matpower/case14.m")).expect("case14");
    let mut in_bus = false;
    let mut scaled = 0;
    let lines: Vec<String> = text
        .lines()
        .map(|line| {
            if line.trim_start().starts_with("mpc.bus = [") {
                in_bus = true;
                return line.to_string();
            }
            if in_bus && line.trim_start().starts_with("];") {
                in_bus = false;
            }
            if !in_bus {
                return line.to_string();
            }
            let body = line.trim().trim_end_matches(';');
            let mut cells: Vec<String> = body.split_whitespace().map(str::to_string).collect();
            for c in [2, 3] {
                let v: f64 = cells[c].parse().expect("PD/QD");
                cells[c] = format!("{}", v * 20.0);
            }
            scaled += 1;
            format!("\t{};", cells.join("\t"))
        })
        .collect();
    assert_eq!(scaled, 14);
    let tmp = TempDir::new("x20");
    let file = tmp.path().join("case14_x20.m");
    std::fs::write(&file, lines.join("\n")).expect("write case");
    let out = gridsentry(&["pf", path_str(&file), "--json"]);
    assert_not_converged(&out, "case14 loads x20");
    // The readable form says so too, with the same exit code.
    let out = gridsentry(&["pf", path_str(&file)]);
    assert_eq!(out.status.code(), Some(2));
    assert!(stdout(&out).contains("NOT converged"), "{}", stdout(&out));
}

// ---- bad input ------------------------------------------------------------------------------------

#[test]
fn missing_path_fails_cleanly() {
    let tmp = TempDir::new("missing");
    for name in ["no_such_case.m", "no_such_dataset"] {
        let p = tmp.path().join(name);
        let out = gridsentry(&["pf", path_str(&p)]);
        assert_clean_failure(&out, name, &[path_str(&p)]);
    }
}

fn case14_with(tag: &str, from: &str, to: &str) -> (TempDir, PathBuf) {
    let text = std::fs::read_to_string(root().join("data/matpower/case14.m")).expect("case14");
    assert_eq!(text.matches(from).count(), 1, "{from:?} must be unique");
    let tmp = TempDir::new(tag);
    let file = tmp.path().join(format!("case14_{tag}.m"));
    std::fs::write(&file, text.replace(from, to)).expect("write case");
    (tmp, file)
}

#[test]
fn matpower_malformed_number_fails_cleanly() {
    // Row 1 of mpc.bus (bus 2), PD column; the file's line 26.
    let (_tmp, file) = case14_with("badnum", "\t2\t2\t21.7\t", "\t2\t2\t21.7.3\t");
    let out = gridsentry(&["pf", path_str(&file)]);
    assert_clean_failure(
        &out,
        "malformed number",
        &[path_str(&file), "mpc.bus row 1", "21.7.3", "line 26"],
    );
}

#[test]
fn matpower_branch_to_unknown_bus_fails_cleanly() {
    let (_tmp, file) = case14_with(
        "badbus",
        "\t1\t2\t0.01938\t0.05917",
        "\t1\t99\t0.01938\t0.05917",
    );
    let out = gridsentry(&["pf", path_str(&file)]);
    assert_clean_failure(
        &out,
        "branch to bus 99",
        &[path_str(&file), "mpc.branch row 0", "bus 99", "line 54"],
    );
}

#[test]
fn grid2op_truncated_grid_json_fails_cleanly() {
    let (_tmp, dir) = sandbox_copy("truncated");
    let grid = dir.join("grid.json");
    let text = std::fs::read(&grid).expect("grid.json");
    std::fs::write(&grid, &text[..text.len() / 2]).expect("truncate");
    let out = gridsentry(&["pf", path_str(&dir)]);
    assert_clean_failure(&out, "truncated grid.json", &[path_str(&grid), "JSON"]);
}

#[test]
fn grid2op_line_to_unknown_bus_fails_cleanly() {
    let (_tmp, dir) = sandbox_copy("linebus");
    let grid = dir.join("grid.json");
    let mut doc: Value =
        serde_json::from_str(&std::fs::read_to_string(&grid).expect("grid.json")).expect("json");
    // pandapower stores each table as a JSON string (a pandas DataFrame in "split" orientation).
    let table = doc["_object"]["line"]["_object"]
        .as_str()
        .expect("line table")
        .to_string();
    let mut line: Value = serde_json::from_str(&table).expect("line table JSON");
    let col = line["columns"]
        .as_array()
        .expect("columns")
        .iter()
        .position(|c| c == "from_bus")
        .expect("from_bus column");
    line["data"][3][col] = Value::from(99);
    doc["_object"]["line"]["_object"] = Value::String(line.to_string());
    std::fs::write(&grid, doc.to_string()).expect("write grid.json");
    let out = gridsentry(&["pf", path_str(&dir)]);
    assert_clean_failure(
        &out,
        "line from_bus 99",
        &[
            path_str(&grid),
            "table \"line\" row 3",
            "\"from_bus\"",
            "bus 99 does not exist",
        ],
    );
}

#[test]
fn chronic_nan_cell_fails_cleanly() {
    let (_tmp, dir) = sandbox_copy("nan");
    let ds = grid2op::load(&root().join("data/l2rpn_case14_sandbox")).expect("sandbox");
    let names: Vec<&str> = ds.network.loads.iter().map(|l| l.name.as_str()).collect();
    assert_eq!(names.len(), 11);
    let chronic = dir
        .join("chronics")
        .join(ds.chronics[0].file_name().expect("chronic folder name"));
    std::fs::remove_file(chronic.join("load_p.csv.bz2")).expect("remove load_p.csv.bz2");
    let mut csv = names.join(";");
    csv.push('\n');
    for row in 0..3 {
        let cells: Vec<String> = (0..names.len())
            .map(|i| {
                if row == 0 && i == 3 {
                    "nan".to_string()
                } else {
                    format!("{}", 10.0 + i as f64)
                }
            })
            .collect();
        csv.push_str(&cells.join(";"));
        csv.push('\n');
    }
    let file = chronic.join("load_p.csv");
    std::fs::write(&file, csv).expect("write load_p.csv");
    let out = gridsentry(&["pf", path_str(&dir)]);
    assert_clean_failure(
        &out,
        "NaN in load_p",
        &[
            path_str(&file),
            "row 0 (line 2)",
            &format!("{:?}", names[3]),
            "NaN",
        ],
    );
}

#[test]
fn generator_characteristics_bad_cell_fails_cleanly() {
    let (_tmp, dir) = sandbox_copy("charac");
    let file = dir.join("prods_charac.csv");
    let text = std::fs::read_to_string(&file).expect("prods_charac.csv");
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    // The third generator's max_ramp_up (column 5), after a blank line: row 2 sits on line 5.
    let mut cells: Vec<String> = lines[3].split(',').map(str::to_string).collect();
    cells[5] = "fast".to_string();
    lines[3] = cells.join(",");
    lines.insert(1, String::new());
    std::fs::write(&file, lines.join("\n")).expect("write prods_charac.csv");
    let out = gridsentry(&["pf", path_str(&dir)]);
    assert_clean_failure(
        &out,
        "bad max_ramp_up",
        &[
            path_str(&file),
            "row 2 (line 5)",
            "\"max_ramp_up\"",
            "\"fast\" is not a number",
        ],
    );
}

#[test]
fn warm_from_unknown_bus_fails_cleanly() {
    let tmp = TempDir::new("warm-bad");
    let file = tmp.path().join("warm.json");
    std::fs::write(
        &file,
        r#"{"buses": [{"id": 0, "vm_pu": 1.0, "va_deg": 0.0}, {"id": 99, "vm_pu": 1.0, "va_deg": 0.0}]}"#,
    )
    .expect("write warm file");
    let out = gridsentry(&[
        "pf",
        "data/l2rpn_case14_sandbox",
        "--warm-from",
        path_str(&file),
    ]);
    assert_clean_failure(&out, "warm bus 99", &[path_str(&file), "bus id 99"]);
}

#[test]
fn warm_from_missing_field_fails_cleanly() {
    let tmp = TempDir::new("warm-field");
    let file = tmp.path().join("warm.json");
    std::fs::write(&file, r#"{"buses": [{"id": 0, "va_deg": 0.0}]}"#).expect("write warm file");
    let out = gridsentry(&[
        "pf",
        "data/l2rpn_case14_sandbox",
        "--warm-from",
        path_str(&file),
    ]);
    assert_clean_failure(
        &out,
        "warm vm_pu missing",
        &[path_str(&file), "buses[0].vm_pu"],
    );
}
