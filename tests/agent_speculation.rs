//! The guard's speculative simulations on a second thread (`policy::speculate`) change nothing
//! but the time: `gridsentry eval` with the GTrXL model under the guard (attack exposure and N-1
//! checks on, learned and random attacks) runs the same simulations, takes the same actions at
//! the same steps, survives the same steps and earns the same reward with `parallel_simulation`
//! on and off, and with it on the worker answers a part of the simulations (on a machine
//! with two cores or more; on one core the worker never starts). The same for the memory
//! sidecar (`agent.memory_only_when_safe`, `models/adv_tppo.memory.onnx`): on safe grids only
//! the sidecar runs, and every decision is the one the full network gives; a sidecar made from
//! another model, or not a sidecar at all, is refused at start-up with its name. The planner
//! (`agent.planner`: the whole table and every survivor's outages in critical states, a budget
//! that runs out, the merge back to the reference topology) is held to the same contract: the
//! same decisions with the worker and the sidecar on and off, and so is its look-ahead over the
//! attack window searching the wider planner's table (`lookahead_depth`, `wide_table`), and its
//! worst-case scoring shared with the worker by candidate.

use std::process::Command;

use serde_json::Value;

mod common;

fn eval(adversary: &str, config: Option<&std::path::Path>) -> Value {
    eval_agent("models/adv_tppo.onnx", adversary, config)
}

fn eval_agent(agent: &str, adversary: &str, config: Option<&std::path::Path>) -> Value {
    let out = eval_command(agent, adversary, config)
        .output()
        .expect("run gridsentry eval");
    common::assert_ran(&out, &format!("eval of {agent}"));
    common::json_of_stdout(&String::from_utf8_lossy(&out.stdout))
}

fn eval_command(agent: &str, adversary: &str, config: Option<&std::path::Path>) -> Command {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_gridsentry"));
    cmd.current_dir(common::root()).args([
        "eval",
        "--agent",
        agent,
        "--guard",
        "--adversary",
        adversary,
        "--dataset",
        "data/rte_case14_realistic",
        "--split",
        "test",
        "--episodes",
        "3",
        "--length",
        "288",
        "--seed",
        "1",
        "--json",
    ]);
    if let Some(c) = config {
        cmd.arg("--config").arg(c);
    }
    cmd
}

fn same_episodes(a: &Value, b: &Value, what: &str) {
    let (ea, eb) = (
        a["episodes"].as_array().expect("episodes"),
        b["episodes"].as_array().expect("episodes"),
    );
    assert_eq!(ea.len(), eb.len(), "{what}");
    for (p, s) in ea.iter().zip(eb) {
        for field in ["actions", "steps", "reward", "attack_log", "game_over"] {
            assert_eq!(p[field], s[field], "{what}, episode {}: {field}", p["id"]);
        }
    }
}

#[test]
fn speculative_simulation_leaves_every_decision_unchanged() {
    let tmp = common::TempDir::new("spec");
    let dir = tmp.path();
    // The guard without the planner (the planner's own paths are the next test's): the default
    // planner's time budget would make the decisions depend on the machine's speed.
    let guard = common::root().join("config/guard.toml");
    let sequential = dir.join("sequential.toml");
    std::fs::write(
        &sequential,
        "[agent]\nparallel_simulation = false\n[agent.planner]\nenabled = false\n",
    )
    .expect("config");
    for adversary in ["models/adversary_test.onnx", "random"] {
        let parallel = eval(adversary, Some(&guard));
        let one_thread = eval(adversary, Some(&sequential));
        let counts = &parallel["simulations"];
        let (run, speculated) = (counts["run"].as_u64(), counts["speculated"].as_u64());
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        if cores > 1 {
            // The worker must have answered a part of the simulations, or nothing is tested
            // (about half on an idle two-core machine; a loaded one gives it less time).
            assert!(
                speculated.unwrap_or(0) * 10 > run.unwrap_or(0),
                "{adversary}: the worker answered {speculated:?} of {run:?} simulations"
            );
        }
        if cores > 1 {
            // The full-table searches (no top-8 candidate safe) split their list with the worker.
            let shared = counts["shared"].as_u64().unwrap_or(0);
            assert!(
                shared > 0,
                "{adversary}: no simulations shared with the worker: {counts}"
            );
        }
        assert_eq!(one_thread["simulations"]["speculated"], 0);
        assert_eq!(one_thread["simulations"]["shared"], 0);
        assert_eq!(one_thread["simulations"]["run"], counts["run"]);
        let episodes = parallel["episodes"].as_array().expect("episodes");
        assert_eq!(episodes.len(), 3);
        let acted: usize = episodes
            .iter()
            .map(|e| e["actions"].as_array().map_or(0, Vec::len))
            .sum();
        assert!(acted > 3, "too few actions to compare: {parallel}");
        same_episodes(&parallel, &one_thread, adversary);
    }
}

/// The planner with a simulation budget small enough to run out in some critical states (a time
/// budget that cannot: the decisions must not depend on the machine's speed).
const PLANNER: &str = "[agent.planner]\nenabled = true\nmax_simulations = 120\nmax_ms = 60000\n";

#[test]
fn the_planner_decides_the_same_with_and_without_the_worker_and_the_sidecar() {
    let tmp = common::TempDir::new("plan");
    let dir = tmp.path();
    let config = |name: &str, text: &str| write_config(dir, name, text);
    let (parallel, sequential) = with_and_without_worker(dir, PLANNER);
    let guard = eval("random", Some(&common::root().join("config/guard.toml")));
    for adversary in ["models/adversary_test.onnx", "random"] {
        let a = eval(adversary, Some(&parallel));
        let b = eval(adversary, Some(&sequential));
        let reasons = &a["reasons"];
        // The new paths are taken: a budget that ran out, and more simulations than the guard.
        assert!(
            reasons["budget_exhausted"].as_u64().unwrap_or(0) > 0,
            "{adversary}: the budget never ran out: {reasons}"
        );
        assert!(
            reasons["guard"].as_u64().unwrap_or(0) > 0,
            "{adversary}: the planner never acted: {reasons}"
        );
        assert_eq!(a["reasons"], b["reasons"], "{adversary}");
        assert_eq!(
            a["simulations"]["run"], b["simulations"]["run"],
            "{adversary}"
        );
        assert_eq!(b["simulations"]["speculated"], 0);
        assert_eq!(b["simulations"]["memory_only_decisions"], 0);
        assert!(
            a["simulations"]["memory_only_decisions"]
                .as_u64()
                .unwrap_or(0)
                > 0,
            "{adversary}: no memory-only decision to compare: {}",
            a["simulations"]
        );
        same_episodes(&a, &b, adversary);
        if adversary == "random" {
            assert!(
                a["simulations"]["run"].as_u64() > guard["simulations"]["run"].as_u64(),
                "the planner simulated no more than the guard"
            );
        }
    }
    // A budget that always runs out still recommends (the best found so far) at every step.
    let tiny = config(
        "tiny.toml",
        "[agent.planner]\nenabled = true\nmax_simulations = 1\nmax_ms = 60000\n",
    );
    let t = eval("random", Some(&tiny));
    let decided: u64 = t["reasons"]
        .as_object()
        .expect("reasons")
        .values()
        .filter_map(Value::as_u64)
        .sum();
    let steps = steps_of(&t);
    assert!(
        decided >= steps,
        "{decided} recommendations for {steps} steps"
    );
    assert!(t["reasons"]["budget_exhausted"].as_u64().unwrap_or(0) > 0);
}

/// The planner's worst-case scoring shared with the worker by candidate (`start_scan`): with the
/// tables' budget (`config/planner.toml`, 2,000 simulations) and with one that runs out in the
/// middle of the outage scans, the same simulations, reasons and episodes as on one thread, and
/// the worker ran outage scans (on two cores or more).
#[test]
fn the_planners_shared_outage_scans_decide_the_same_as_one_thread() {
    let tmp = common::TempDir::new("scan");
    let dir = tmp.path();
    let tables = std::fs::read_to_string(common::root().join("config/planner.toml"))
        .expect("config/planner.toml");
    let cut = "[agent.planner]\nenabled = true\nmax_simulations = 300\nmax_ms = 60000\n";
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    for (name, planner) in [("tables", tables.as_str()), ("cut", cut)] {
        let sub = dir.join(name);
        std::fs::create_dir_all(&sub).expect("dir");
        let (parallel, sequential) = with_and_without_worker(&sub, planner);
        let a = eval("random", Some(&parallel));
        let b = eval("random", Some(&sequential));
        assert_eq!(a["reasons"], b["reasons"], "{name}");
        assert_eq!(a["simulations"]["run"], b["simulations"]["run"], "{name}");
        assert_eq!(b["simulations"]["outages_by_worker"], 0, "{name}");
        if cores > 1 {
            assert!(
                a["simulations"]["outages_by_worker"].as_u64().unwrap_or(0) > 0,
                "{name}: the worker scanned no outage: {}",
                a["simulations"]
            );
        }
        if name == "cut" {
            assert!(
                a["reasons"]["budget_exhausted"].as_u64().unwrap_or(0) > 0,
                "the budget never ran out: {}",
                a["reasons"]
            );
        }
        same_episodes(&a, &b, name);
    }
}

/// The planner's look-ahead (a beam over 3 steps) searching the wider planner's table, its steps
/// counted against the simulation budget.
const LOOKAHEAD: &str = "[agent.planner]\nenabled = true\nmax_simulations = 400\nmax_ms = 60000\n\
                         lookahead_depth = 3\nbeam_width = 3\nwide_table = true\n";

#[test]
fn the_lookahead_decides_the_same_with_and_without_the_worker_and_the_sidecar() {
    let tmp = common::TempDir::new("lookahead");
    let dir = tmp.path();
    let (parallel, sequential) = with_and_without_worker(dir, LOOKAHEAD);
    for adversary in ["models/adversary_test.onnx", "random"] {
        let a = eval(adversary, Some(&parallel));
        let b = eval(adversary, Some(&sequential));
        let lookahead = a["simulations"]["lookahead"].as_u64().unwrap_or(0);
        assert!(
            lookahead > 0,
            "{adversary}: no look-ahead step: {}",
            a["simulations"]
        );
        for count in ["run", "lookahead"] {
            assert_eq!(
                a["simulations"][count], b["simulations"][count],
                "{adversary}: {count}"
            );
        }
        assert_eq!(b["simulations"]["speculated"], 0);
        assert_eq!(b["simulations"]["memory_only_decisions"], 0);
        assert_eq!(a["reasons"], b["reasons"], "{adversary}");
        same_episodes(&a, &b, adversary);
        // The wider table's own entries (past the agents' 126) were recommended and applied.
        let wide_actions = a["episodes"]
            .as_array()
            .expect("episodes")
            .iter()
            .flat_map(|e| e["actions"].as_array().cloned().unwrap_or_default())
            .filter(|step| step[1].as_u64().is_some_and(|k| k >= 126))
            .count();
        assert!(
            wide_actions > 0,
            "{adversary}: no action of the wider table taken"
        );
    }
}

#[test]
fn memory_sidecar_leaves_every_decision_unchanged() {
    let root = common::root();
    assert!(
        root.join("models/adv_tppo.memory.onnx").is_file(),
        "models/adv_tppo.memory.onnx is missing (tools/train/memory_sidecar.py)"
    );
    let tmp = common::TempDir::new("sidecar");
    let dir = tmp.path();
    // The guard without the planner (whose time budget would make the decisions depend on the
    // machine's speed); the planner with the sidecar is `the_planner_decides_the_same_...`'s.
    let config = |name: &str, text: &str| {
        let p = dir.join(name);
        std::fs::write(&p, format!("{text}[agent.planner]\nenabled = false\n")).expect("config");
        p
    };
    // Without the attack-exposure check every safe step is memory-only; with it (the default),
    // only those after an unexposed safe step try it.
    // The last number: the least fraction of memory-only decisions (1/n of the steps), so that
    // the comparison covers them. The exposed grids of the default run leave few, fewest under
    // random attack (a handful in 3 x 288 steps), so the default is also run without attacks.
    let cases = [
        (
            "exposure, no attack",
            "none",
            "",
            "[agent]\nmemory_only_when_safe = false\n",
            100,
        ),
        (
            "exposure, random attack",
            "random",
            "",
            "[agent]\nmemory_only_when_safe = false\n",
            400,
        ),
        (
            "no exposure, random attack",
            "random",
            "[agent]\nattack_aware = false\n",
            "[agent]\nattack_aware = false\nmemory_only_when_safe = false\n",
            3,
        ),
    ];
    for (k, (what, adversary, with, without, least)) in cases.iter().enumerate() {
        let with = config(&format!("with{k}.toml"), with);
        let without = config(&format!("without{k}.toml"), without);
        let a = eval(adversary, Some(&with));
        let b = eval(adversary, Some(&without));
        let memory_only = a["simulations"]["memory_only_decisions"]
            .as_u64()
            .expect("memory_only_decisions");
        let steps = steps_of(&a);
        assert!(
            memory_only * least > steps,
            "{what}: only {memory_only} of {steps} decisions were memory-only"
        );
        assert_eq!(b["simulations"]["memory_only_decisions"], 0, "{what}");
        assert_eq!(a["simulations"]["run"], b["simulations"]["run"], "{what}");
        same_episodes(&a, &b, what);
    }
}

#[test]
fn a_sidecar_of_another_model_is_refused() {
    let root = common::root();
    let tmp = common::TempDir::new("badsidecar");
    let dir = tmp.path();
    for f in ["adv_tppo.onnx", "adv_tppo.json"] {
        std::fs::copy(root.join("models").join(f), dir.join(f)).expect("copy model");
    }
    let agent = dir.join("adv_tppo.onnx");
    let agent = agent.to_str().expect("utf-8 path");
    let sidecar = dir.join("adv_tppo.memory.onnx");
    // tppo's sidecar: same grid, spec and memory width, other weights.
    for (source, expect) in [
        ("models/tppo.memory.onnx", "it was made from another model"),
        ("models/adv_tppo.onnx", "expected \"memory\""),
    ] {
        std::fs::copy(root.join(source), &sidecar).expect("copy sidecar");
        let out = eval_command(agent, "none", None)
            .output()
            .expect("run gridsentry eval");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(
            !out.status.success(),
            "{source} as the sidecar was accepted"
        );
        assert!(
            stderr.contains("adv_tppo.memory.onnx") && stderr.contains(expect),
            "{source}: {stderr}"
        );
    }
    std::fs::remove_file(&sidecar).expect("remove sidecar");
    // Without a sidecar the model loads and runs (the guard alone: quicker than the planner).
    eval_agent(agent, "none", Some(&root.join("config/guard.toml")));
}

/// Write `text` as config file `name` in `dir`.
fn write_config(dir: &std::path::Path, name: &str, text: &str) -> std::path::PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).expect("config");
    p
}

/// Two configs in `dir` with the planner section `planner`: as given, and on one thread without
/// the memory sidecar.
fn with_and_without_worker(
    dir: &std::path::Path,
    planner: &str,
) -> (std::path::PathBuf, std::path::PathBuf) {
    let parallel = write_config(dir, "parallel.toml", planner);
    let sequential = write_config(
        dir,
        "sequential.toml",
        &format!("[agent]\nparallel_simulation = false\nmemory_only_when_safe = false\n{planner}"),
    );
    (parallel, sequential)
}

/// The steps of every episode of an `eval --json` report.
fn steps_of(report: &Value) -> u64 {
    report["episodes"]
        .as_array()
        .expect("episodes")
        .iter()
        .filter_map(|e| e["steps"].as_u64())
        .sum()
}
