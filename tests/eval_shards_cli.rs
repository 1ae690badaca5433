//! `gridsentry eval --first-episode K --episodes N` runs episodes K..K+N of the split with the
//! adversary seeds they have in a whole run (`--seed` plus the episode's id), so that shards of
//! an evaluation, run apart, give the rows of the whole run; a first episode past the split's end
//! is refused naming the flag.

mod common;

use serde_json::Value;

use common::{assert_refused, gridsentry, json_of_stdout};

fn eval_rows(extra: &[&str]) -> Vec<Value> {
    eval_rows_of(&["--agent", "reconnect", "--length", "200"], extra)
}

fn eval_rows_of(agent: &[&str], extra: &[&str]) -> Vec<Value> {
    let mut args = vec![
        "eval",
        "--adversary",
        "random",
        "--seed",
        "7",
        "--json",
        "--quiet",
    ];
    args.extend_from_slice(agent);
    args.extend_from_slice(extra);
    let out = gridsentry(&args);
    common::assert_ran(&out, "eval");
    let summary = json_of_stdout(&String::from_utf8_lossy(&out.stdout));
    summary["episodes"].as_array().expect("episodes").clone()
}

#[test]
fn shards_give_the_rows_of_the_whole_run() {
    let whole = eval_rows(&["--episodes", "4"]);
    assert_eq!(whole.len(), 4);
    let first = eval_rows(&["--episodes", "1"]);
    let rest = eval_rows(&["--first-episode", "1", "--episodes", "3"]);
    assert_eq!(rest.len(), 3);
    let sharded: Vec<Value> = first.into_iter().chain(rest).collect();
    assert_eq!(sharded, whole);
    let attacked: usize = whole
        .iter()
        .map(|r| r["attack_log"].as_array().map_or(0, Vec::len))
        .sum();
    assert!(attacked > 0, "the random adversary attacked in no episode");
}

/// The daemon's default (the shipped model under the guard with the planner): its history ring,
/// simulations and caches start afresh with each episode, so a shard decides as the whole run.
#[test]
fn planner_shards_give_the_rows_of_the_whole_run() {
    let planner = [
        "--agent",
        "models/adv_tppo_small.int8.onnx",
        "--guard",
        "--config",
        "config/planner.toml",
        "--length",
        "60",
    ];
    let whole = eval_rows_of(&planner, &["--episodes", "2"]);
    let second = eval_rows_of(&planner, &["--first-episode", "1", "--episodes", "1"]);
    assert_eq!(second.as_slice(), &whole[1..]);
}

#[test]
fn a_first_episode_past_the_split_is_refused() {
    let out = gridsentry(&["eval", "--first-episode", "100000", "--episodes", "1"]);
    assert_refused(&out, &["--first-episode 100000", "test split has"]);
}
