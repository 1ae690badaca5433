//! `gridsentry eval` and `episode` on l2rpn_neurips_2020_track1 with the dataset's own opponent
//! (`--adversary dataset`), the dataset-aware default attack lines and the refusal of a line the
//! grid lacks; `demo` (the daemon) on the 36- and 118-bus grids with their stored reduced tables.
//! The opponent's settings are read here from the dataset's config.py text (grid2op's source of
//! them), not from gridsentry's parser.

use std::path::Path;
use std::process::Output;

use serde_json::Value;

mod common;
use common::{gridsentry, root};

fn track1() -> String {
    root()
        .join("data/l2rpn_neurips_2020_track1")
        .display()
        .to_string()
}

/// `gridsentry eval --dataset DATASET ARGS...`.
fn eval(dataset: &str, args: &[&str]) -> Output {
    gridsentry(&[&["eval", "--dataset", dataset], args].concat())
}

fn json_of(out: &Output) -> Value {
    common::assert_ran(out, "gridsentry");
    let text = String::from_utf8_lossy(&out.stdout);
    let last = text.lines().last().expect("a JSON line");
    serde_json::from_str(last).expect("JSON")
}

/// `lines_attacked` of track1's config.py, read from its text.
fn config_lines() -> Vec<String> {
    let text = std::fs::read_to_string(root().join("data/l2rpn_neurips_2020_track1/config.py"))
        .expect("config.py");
    let start = text.find("lines_attacked = [").expect("lines_attacked") + 18;
    let end = start + text[start..].find(']').expect("end of the list");
    text[start..end]
        .split(',')
        .map(|s| s.trim().trim_matches('"').to_string())
        .filter(|s| !s.is_empty())
        .collect()
}

fn names(v: &Value) -> Vec<String> {
    v.as_array()
        .expect("a list")
        .iter()
        .map(|x| x.as_str().expect("a name").to_string())
        .collect()
}

/// The dataset's opponent in `eval`: its ten lines, at most one attack per cooldown window of 288
/// steps, each within the attack period of its window.
#[test]
fn eval_runs_track1_with_the_datasets_opponent() {
    let ds = track1();
    let out = eval(
        &ds,
        &[
            "--split",
            "train",
            "--episodes",
            "2",
            "--adversary",
            "dataset",
            "--seed",
            "3",
            "--json",
        ],
    );
    let v = json_of(&out);
    let lines = config_lines();
    assert_eq!(lines.len(), 10);
    assert_eq!(names(&v["attack_lines"]), lines);
    assert_eq!(v["schedule"], "dataset");
    let episodes = v["episodes"].as_array().expect("episodes");
    assert_eq!(episodes.len(), 2, "the two shipped chronics");
    let mut attacks = 0;
    for ep in episodes {
        let log = ep["attack_log"].as_array().expect("attack_log");
        let starts: Vec<u64> = log.iter().map(|a| a[0].as_u64().expect("step")).collect();
        for a in log {
            let line = a[1].as_str().expect("line");
            assert!(lines.iter().any(|l| l == line), "{line} is not attackable");
        }
        // grid2op's OpponentSpace consults the opponent again 288 steps (the cooldown) after the
        // previous consultation window opened; the delay then falls within the attack period.
        for (k, &start) in starts.iter().enumerate() {
            let k = k as u64;
            assert!(
                (288 * k).max(1) <= start && start <= 288 * (k + 1),
                "attack {k} at step {start}: {starts:?}"
            );
        }
        attacks += starts.len();
    }
    assert!(attacks > 0, "the opponent attacked");
}

/// The random adversary's default lines on track1 are its config.py opponent's (before: the
/// 14-bus defaults, "no powerline named \"1_3_3\""); on the 14-bus grid still the paper's five.
#[test]
fn default_attack_lines_follow_the_dataset() {
    let ds = track1();
    let one_random_episode = |ds: &str, extra: &[&str]| {
        let args = [
            extra,
            &["--episodes", "1", "--adversary", "random", "--json"],
        ]
        .concat();
        json_of(&eval(ds, &args))
    };
    let v = one_random_episode(&ds, &["--split", "train", "--length", "100"]);
    assert_eq!(names(&v["attack_lines"]), config_lines());
    let v = one_random_episode("data/rte_case14_realistic", &["--length", "30"]);
    assert_eq!(
        names(&v["attack_lines"]),
        ["1_3_3", "1_4_4", "3_6_15", "9_10_12", "11_12_13"]
    );
}

/// A configured line the grid lacks is refused with an error naming the dataset and the line;
/// the dataset adversary on a grid without an opponent, and an unknown adversary, are refused.
#[test]
fn bad_adversary_settings_are_refused_naming_the_dataset() {
    let tmp = common::TempDir::new("cli-track1");
    let dir = tmp.path();
    let cfg = dir.join("c.toml");
    std::fs::write(&cfg, "[sim]\nattack_lines = [\"1_3_3\"]\n").expect("write");
    let ds = track1();
    let cfg_s = cfg.display().to_string();
    let eval_with = |adversary: &str| {
        eval(
            &ds,
            &[
                "--split",
                "train",
                "--episodes",
                "1",
                "--adversary",
                adversary,
                "--config",
                &cfg_s,
            ],
        )
    };
    fails_saying(
        &eval_with("random"),
        &["l2rpn_neurips_2020_track1", "\"1_3_3\""],
    );
    fails_saying(&eval_with("dataset"), &["adversary dataset", "62_58_180"]);
    let out = gridsentry(&[
        "episode",
        "--dataset",
        "data/rte_case14_realistic",
        "--adversary",
        "dataset",
        "--max-steps",
        "5",
    ]);
    fails_saying(&out, &["rte_case14_realistic", "declares no opponent"]);
    let out = gridsentry(&["eval", "--adversary", "bogus", "--episodes", "1"]);
    fails_saying(&out, &["dataset"]);
}

/// The command failed with every one of `needles` in its stderr.
fn fails_saying(out: &std::process::Output, needles: &[&str]) {
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{err}");
    for n in needles {
        assert!(err.contains(n), "{n:?} not in: {err}");
    }
}

/// `episode --adversary dataset`: every attack lasts the config's 48 steps on one of its lines.
#[test]
fn episode_runs_track1_with_the_datasets_opponent() {
    let (steps, line_names) = common::dataset_opponent_episode(Path::new(&track1()));
    let lines = config_lines();
    assert!(!steps.is_empty(), "step lines");
    let mut started = 0;
    for s in &steps {
        for l in s["opponent_attack_line"].as_array().expect("list") {
            let name = &line_names[l.as_u64().expect("index") as usize];
            assert!(lines.contains(name), "{name} attacked");
        }
        if s["opponent_attack_duration"].as_u64() == Some(48) {
            started += 1;
        }
        assert!(s["opponent_attack_duration"].as_u64().unwrap_or(0) <= 48);
    }
    assert!(started > 0, "an attack of 48 steps started");
}

/// FNV-1a 64 of `bytes` as 16 hex digits (the table hash's definition, DESIGN.md §4).
fn fnv1a(bytes: &[u8]) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    format!("{h:016x}")
}

/// `demo` with the greedy expert and `adversary` (the dataset's opponent where gridsentry has it)
/// on a grid that has a stored reduced table: every snapshot gets a recommendation through
/// iceoryx2, nothing is rejected, the log's grid info is the grid's with the stored table's hash (of the file's bytes), and `inspect`
/// reads it.
fn demo_runs_with_the_stored_table(
    grid_name: &str,
    adversary: &str,
    tag: &str,
    n_sub: u64,
    n_line: u64,
) {
    let tmp = common::TempDir::new(&format!("demo-{grid_name}"));
    let dir = tmp.path();
    let ds = root().join("data").join(grid_name).display().to_string();
    let prefix = format!("{tag}{}", std::process::id());
    let out = gridsentry(&[
        "demo",
        "--dataset",
        &ds,
        "--model",
        "greedy",
        "--adversary",
        adversary,
        "--steps",
        "8",
        "--service-prefix",
        &prefix,
        "--record",
        dir.to_str().expect("utf-8 path"),
    ]);
    common::assert_ran(&out, "demo");
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("8 of 8 steps survived") && text.contains("8 recommendations"),
        "{text}"
    );
    assert!(text.contains(", 0 rejected"), "{text}");
    let log = std::fs::read_dir(dir)
        .expect("log dir")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .find(|p| p.extension().is_some_and(|x| x == "mcap"))
        .expect("an MCAP log");
    let out = gridsentry(&["inspect", "--json", log.to_str().expect("utf-8")]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let inspect: Value = serde_json::from_slice(&out.stdout).expect("inspect's JSON");
    let grid = &inspect["grid"];
    assert_eq!(grid["grid_id"], grid_name);
    assert_eq!(
        (grid["n_sub"].as_u64(), grid["n_line"].as_u64()),
        (Some(n_sub), Some(n_line))
    );
    let table = std::fs::read(root().join(format!("data/tables/{grid_name}.json")))
        .expect("the stored table");
    assert_eq!(grid["action_table_hash"], fnv1a(&table).as_str());
    assert_eq!(inspect["recommendations"]["messages"], 8);
    assert_eq!(inspect["recommendations"]["models"][0], "greedy");
    let status = inspect["node_status"]
        .as_array()
        .and_then(|v| v.last())
        .expect("node status");
    assert_eq!(
        (status["received"].as_u64(), status["rejected"].as_u64()),
        (Some(8), Some(0))
    );
}

#[test]
fn demo_runs_track1_with_the_stored_table() {
    demo_runs_with_the_stored_table("l2rpn_neurips_2020_track1", "dataset", "gst1", 36, 59);
}

#[test]
fn demo_runs_wcci_2022_with_the_stored_table() {
    demo_runs_with_the_stored_table("l2rpn_wcci_2022_dev", "dataset", "gsw2", 118, 186);
}

#[test]
fn demo_runs_idf_2023_with_the_stored_table() {
    demo_runs_with_the_stored_table("l2rpn_idf_2023", "dataset", "gsi3", 118, 186);
}
