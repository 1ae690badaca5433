//! `gridsentry episode` as a user runs it on action logs: several logs in one process (one
//! environment, reset between them) must each give grid2op's own episode, step by step, as the
//! fixtures recorded with grid2op 1.12.6 + lightsim2grid 1.2.0 (`tools/reference/`) say; and a
//! bad log is named before any step runs.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use serde_json::Value;

use common::{TempDir, floats, read_jsonl_fixture as fixture};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn gridsentry(args: &[String]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_gridsentry"))
        .args(args)
        .current_dir(root())
        .output()
        .expect("cannot start the gridsentry binary")
}

/// The fixture's actions as an action log (grid2op's dicts, one per step).
fn write_log(dir: &Path, name: &str, steps: &[Value]) -> PathBuf {
    let path = dir.join(format!("{name}.jsonl"));
    let text: String = steps[1..]
        .iter()
        .map(|s| format!("{}\n", s["action"]))
        .collect();
    std::fs::write(&path, text).expect("log writes");
    path
}

#[test]
fn several_action_logs_in_one_process_each_give_grid2ops_episode() {
    let names = [
        "scripted_line_ops",
        "scripted_game_over",
        "scripted_bus_splits",
    ];
    let dir = TempDir::new("logs");
    let mut args: Vec<String> = [
        "episode",
        "--dataset",
        "data/l2rpn_case14_sandbox",
        "--chronic",
        "0000",
        "--json",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let mut fixtures = vec![];
    for name in names {
        let (header, steps) = fixture(name);
        assert_eq!(header["dataset"], "l2rpn_case14_sandbox", "{name}");
        assert_eq!(header["chronic"], "0000", "{name}");
        let log = write_log(dir.path(), name, &steps);
        args.push("--actions".into());
        args.push(log.display().to_string());
        fixtures.push(steps);
    }
    let out = gridsentry(&args);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let lines: Vec<Value> = String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).expect("output line is JSON"))
        .collect();
    let mut problems = vec![];
    for (i, (name, expected)) in names.iter().zip(&fixtures).enumerate() {
        let got: Vec<&Value> = lines
            .iter()
            .filter(|l| l["episode"].as_u64() == Some(i as u64))
            .collect();
        assert!(
            got.len() >= expected.len() - 1,
            "{name}: {} steps, grid2op has {}",
            got.len(),
            expected.len() - 1
        );
        for (e, g) in expected[1..].iter().zip(&got) {
            let t = e["step"].as_u64().unwrap_or(0);
            for flag in ["done", "is_illegal", "is_ambiguous"] {
                if e[flag].as_bool().unwrap_or(false) != g[flag].as_bool().unwrap_or(false) {
                    problems.push(format!("{name} t={t} {flag}: {} vs {}", e[flag], g[flag]));
                }
            }
            let game_over = |s: &Value| s["rho"].is_null();
            if game_over(e) != game_over(g) {
                problems.push(format!(
                    "{name} t={t}: game over {} vs {}",
                    game_over(e),
                    game_over(g)
                ));
                continue;
            }
            let (er, gr) = (e["reward"].as_f64(), g["reward"].as_f64());
            if !matches!((er, gr), (Some(a), Some(b)) if (a - b).abs() <= 2e-3) {
                problems.push(format!("{name} t={t} reward: {er:?} vs {gr:?}"));
            }
            for (a, b) in floats(&e["rho"]).iter().zip(floats(&g["rho"])) {
                if (a - b).abs() > 1e-4 || a.is_nan() != b.is_nan() {
                    problems.push(format!("{name} t={t} rho: {a} vs {b}"));
                }
            }
            for field in ["topo_vect", "line_status"] {
                if e[field] != g[field] {
                    problems.push(format!("{name} t={t} {field} differs"));
                }
            }
        }
        // The game-over log ends its episode there; the next one starts afresh.
        if expected.last().is_some_and(|s| s["done"] == true) {
            assert_eq!(got.len(), expected.len() - 1, "{name}: steps after the end");
        }
    }
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}

#[test]
fn a_bad_log_is_named_before_any_step() {
    let dir = TempDir::new("bad");
    let good = dir.path().join("good.jsonl");
    std::fs::write(&good, "{}\n{}\n").expect("write");
    let bad = dir.path().join("bad.jsonl");
    std::fs::write(&bad, "{}\n{\"set_bus\": \n").expect("write");
    let args: Vec<String> = [
        "episode",
        "--dataset",
        "data/l2rpn_case14_sandbox",
        "--max-steps",
        "3",
        "--actions",
        &good.display().to_string(),
        "--actions",
        &bad.display().to_string(),
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let out = gridsentry(&args);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        err.contains("bad.jsonl") && err.contains("line 2"),
        "stderr: {err}"
    );
    assert!(
        out.stdout.is_empty(),
        "no episode runs before every log is read: {}",
        String::from_utf8_lossy(&out.stdout)
    );
}
