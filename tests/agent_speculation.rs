//! The guard's speculative simulations on a second thread (`policy::speculate`) change nothing
//! but the time: `gridsentry eval` with the GTrXL model under the guard (attack exposure and N-1
//! checks on, learned and random attacks) runs the same simulations, takes the same actions at
//! the same steps, survives the same steps and earns the same reward with `parallel_simulation`
//! on and off, and with it on the worker answers a part of the simulations (on a machine
//! with two cores or more; on one core the worker never starts).

use std::process::Command;

use serde_json::Value;

mod common;

fn eval(adversary: &str, config: Option<&std::path::Path>) -> Value {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_gridsentry"));
    cmd.current_dir(common::root()).args([
        "eval",
        "--agent",
        "models/adv_tppo.onnx",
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
    let out = cmd.output().expect("run gridsentry eval");
    assert!(
        out.status.success(),
        "{cmd:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    common::json_of_stdout(&String::from_utf8_lossy(&out.stdout))
}

#[test]
fn speculative_simulation_leaves_every_decision_unchanged() {
    let dir = std::env::temp_dir().join(format!("gridsentry-spec-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let sequential = dir.join("sequential.toml");
    std::fs::write(&sequential, "[agent]\nparallel_simulation = false\n").expect("config");
    for adversary in ["models/adversary_test.onnx", "random"] {
        let parallel = eval(adversary, None);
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
        assert_eq!(one_thread["simulations"]["speculated"], 0);
        assert_eq!(one_thread["simulations"]["run"], counts["run"]);
        let episodes = parallel["episodes"].as_array().expect("episodes");
        assert_eq!(episodes.len(), 3);
        let acted: usize = episodes
            .iter()
            .map(|e| e["actions"].as_array().map_or(0, Vec::len))
            .sum();
        assert!(acted > 3, "too few actions to compare: {parallel}");
        for (p, s) in episodes
            .iter()
            .zip(one_thread["episodes"].as_array().expect("episodes"))
        {
            for field in ["actions", "steps", "reward", "attack_log", "game_over"] {
                assert_eq!(
                    p[field], s[field],
                    "{adversary}, episode {}: {field}",
                    p["id"]
                );
            }
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}
