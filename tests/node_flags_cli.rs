//! The flags of `demo`, `sim` and `run` do what their names say: `--steps` stops the same
//! scenario early (the scenario is the one `gridsentry scenarios` lists), a flag left out leaves
//! the config's key in force, `demo --episodes N` reports each episode and the total, and every
//! summary goes to stdout (logs to stderr).

mod common;

use std::process::{Command, Stdio};

use common::{TempDir, greedy_demo, gridsentry, json_of_stdout, path_str, root, stderr};
use serde_json::Value;

fn sandbox() -> String {
    root()
        .join("data/l2rpn_case14_sandbox")
        .display()
        .to_string()
}

/// The dataset whose chronics hold 864-step episodes (the shipped sandbox's are shorter).
fn realistic() -> String {
    root()
        .join("data/rte_case14_realistic")
        .display()
        .to_string()
}

fn ok_stdout(out: &std::process::Output) -> String {
    assert!(out.status.success(), "stderr: {}", stderr(out));
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// The first test-split episode of the sandbox as `gridsentry scenarios` lists it (the
/// split's own 864-step cut).
fn first_test_episode() -> Value {
    let out = gridsentry(&[
        "scenarios",
        "--dataset",
        &realistic(),
        "--split",
        "test",
        "--json",
    ]);
    json_of_stdout(&ok_stdout(&out))[0].clone()
}

fn demo_json(extra: &[&str]) -> Value {
    let ds = realistic();
    let mut args = vec![
        "demo",
        "--no-record",
        "--model",
        "greedy",
        "--adversary",
        "random",
        "--seed",
        "4",
        "--dataset",
        &ds,
        "--json",
    ];
    args.extend_from_slice(extra);
    json_of_stdout(&ok_stdout(&gridsentry(&args)))
}

#[test]
fn steps_stop_the_same_scenario_early() {
    let first = first_test_episode();
    let chronic = first["chronic_name"].as_str().expect("chronic_name");
    let start = first["start"].to_string();
    for steps in ["40", "90"] {
        let cut = demo_json(&["--steps", steps]);
        assert_eq!(cut["scenarios"][0]["chronic"], chronic, "{cut}");
        assert_eq!(cut["scenarios"][0]["start"], first["start"], "{cut}");
        assert_eq!(cut["max_steps"].to_string(), steps, "{cut}");
        // The same episode named explicitly plays the same steps.
        let named = demo_json(&["--steps", steps, "--chronic", chronic, "--start", &start]);
        for key in ["steps_survived", "attacks", "actions_applied", "reward"] {
            assert_eq!(cut[key], named[key], "{key}: {cut} vs {named}");
        }
    }
}

#[test]
fn demo_episodes_prints_each_episode_and_the_total() {
    let ds = sandbox();
    let out = gridsentry(&[
        "demo",
        "--no-record",
        "--model",
        "greedy",
        "--adversary",
        "none",
        "--dataset",
        &ds,
        "--split",
        "train",
        "--episodes",
        "3",
        "--steps",
        "30",
    ]);
    let text = ok_stdout(&out);
    for k in 1..=3 {
        assert!(text.contains(&format!("episode {k}/3 (chronic ")), "{text}");
    }
    let total = text
        .lines()
        .find(|l| l.starts_with("gridsentry demo, total of 3 episodes:"))
        .unwrap_or_else(|| panic!("no total line in {text}"));
    assert!(total.contains("of 90 steps survived"), "{total}");
    assert!(total.contains("no adversary"), "{total}");
    assert!(!text.contains("none adversary"), "{text}");
    assert!(!stderr(&out).contains("steps survived"), "{}", stderr(&out));
}

/// A config that closes the loop, cuts at 25 steps and has no adversary: `sim` without the
/// flags follows it; `--open-loop` and `--steps` override it.
#[test]
fn a_flag_left_out_leaves_the_config_in_force() {
    let tmp = TempDir::new("flags");
    let cfg = tmp.path().join("closed.toml");
    std::fs::write(
        &cfg,
        "[sim]\nclosed_loop = true\nsteps = 25\nadversary = \"none\"\n[record]\nenabled = false\n",
    )
    .expect("config");
    let prefix = format!("flags{}/", std::process::id());
    let ds = sandbox();
    let mut daemon = Command::new(env!("CARGO_BIN_EXE_gridsentry"))
        .args([
            "run",
            "--no-record",
            "--model",
            "greedy",
            "--duration",
            "60",
        ])
        .args(["--service-prefix", &prefix, "--dataset", &ds])
        .current_dir(root())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("start the daemon");
    let sim = |extra: &[&str]| {
        let mut args = vec![
            "sim",
            "--config",
            path_str(&cfg),
            "--service-prefix",
            &prefix,
            "--dataset",
            &ds,
            "--json",
        ];
        args.extend_from_slice(extra);
        json_of_stdout(&ok_stdout(&gridsentry(&args)))
    };
    let closed = sim(&[]);
    let open = sim(&["--open-loop", "--steps", "12"]);
    let _ = daemon.kill();
    let _ = daemon.wait();
    assert_eq!(closed["closed_loop"], true, "{closed}");
    assert_eq!(closed["timeouts"], 0, "{closed}");
    let ep = &closed["episodes"][0];
    assert_eq!(ep["max_steps"], 25, "{closed}");
    assert_eq!(ep["attacks"], 0, "{closed}");
    assert!(
        ep["recommendations"].as_u64().is_some_and(|n| n > 0),
        "{closed}"
    );
    assert_eq!(open["closed_loop"], false, "{open}");
    assert_eq!(open["episodes"][0]["max_steps"], 12, "{open}");
    assert_eq!(open["episodes"][0]["recommendations"], 0, "{open}");
}

#[test]
fn summaries_go_to_stdout_and_sim_says_its_timeouts() {
    let ds = sandbox();
    let prefix = format!("summ{}/", std::process::id());
    let out = gridsentry(&[
        "sim",
        "--no-record",
        "--open-loop",
        "--adversary",
        "none",
        "--steps",
        "10",
        "--dataset",
        &ds,
        "--service-prefix",
        &prefix,
    ]);
    let text = ok_stdout(&out);
    assert!(text.contains("episode 1/1 (chronic "), "{text}");
    assert!(text.contains("10 of 10 steps survived"), "{text}");
    assert!(text.contains("open loop"), "{text}");
    // Closed loop without a daemon: every step waits sim.timeout_ms, and the summary says so.
    let tmp = TempDir::new("timeouts");
    let cfg = tmp.path().join("fast.toml");
    std::fs::write(&cfg, "[sim]\ntimeout_ms = 1\n").expect("config");
    let out = gridsentry(&[
        "sim",
        "--config",
        path_str(&cfg),
        "--no-record",
        "--closed-loop",
        "--adversary",
        "none",
        "--steps",
        "5",
        "--dataset",
        &ds,
        "--service-prefix",
        &format!("none{prefix}"),
    ]);
    let text = ok_stdout(&out);
    assert!(
        text.contains("closed loop: 5 timeouts") && text.contains("sim.timeout_ms = 1 ms"),
        "{text}"
    );
    let out = gridsentry(&[
        "run",
        "--no-record",
        "--model",
        "greedy",
        "--duration",
        "0.2",
        "--dataset",
        &ds,
        "--service-prefix",
        &prefix,
    ]);
    let text = ok_stdout(&out);
    assert!(text.starts_with("stopped: "), "{text}");
    assert!(!stderr(&out).contains("stopped: "), "{}", stderr(&out));
}

/// `replay` says what it counts (messages of the log, publications over each transport), and
/// `--compare-model` with an adversary says that it is one.
#[test]
fn replay_counts_messages_and_publications_and_names_an_adversary_model() {
    let tmp = TempDir::new("replay");
    let ds = sandbox();
    let prefix = format!("replay{}/", std::process::id());
    let rec = gridsentry(
        &[
            &greedy_demo("10")[..],
            &[
                "--dataset",
                &ds,
                "--record",
                path_str(tmp.path()),
                "--service-prefix",
                &prefix,
                "--json",
            ],
        ]
        .concat(),
    );
    let demo = json_of_stdout(&ok_stdout(&rec));
    let log = demo["mcap"].as_str().expect("the log's path").to_string();
    let out = gridsentry(&[
        "replay",
        &log,
        "--speed",
        "0",
        "--ros2",
        "--service-prefix",
        &format!("re{prefix}"),
        "--json",
    ]);
    let v = json_of_stdout(&ok_stdout(&out));
    let messages = v["messages"].as_u64().expect("messages");
    assert!(messages > 20, "{v}");
    assert_eq!(
        v["transports"],
        serde_json::json!(["iceoryx2", "ros2"]),
        "{v}"
    );
    assert_eq!(v["published"].as_u64(), Some(2 * messages), "{v}");
    let out = gridsentry(&[
        "replay",
        &log,
        "--speed",
        "0",
        "--service-prefix",
        &format!("re2{prefix}"),
    ]);
    let text = ok_stdout(&out);
    assert!(
        text.starts_with(&format!("re-published {messages} messages of "))
            && text.contains(&format!("on iceoryx2 ({messages} publications")),
        "{text}"
    );
    let out = gridsentry(&[
        "replay",
        &log,
        "--dataset",
        &ds,
        "--compare-model",
        &root()
            .join("models/adversary_test.onnx")
            .display()
            .to_string(),
    ]);
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        err.contains("adversary model") && err.contains("not a protagonist"),
        "{err}"
    );
}
