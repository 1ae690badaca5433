//! `gridsentry eval --trace FILE.jsonl`: one line per decision, in episode order, whose events
//! are the episode's: the adversary's trips are the summary's `attack_log` (a trip at step s is
//! in the line of the decision at s - 1, the step that applied it), the game over ends the
//! episode's last line (whose state after the step is null; a surviving episode's last line has
//! it), and the actions applied are counted as the summary counts them. A trace file that cannot
//! be created is refused naming the flag.

mod common;

use serde_json::Value;

use common::{TempDir, assert_refused, gridsentry, json_of_stdout, path_str};

#[test]
fn the_trace_holds_every_decision_and_the_episodes_events() {
    let dir = TempDir::new("eval-trace");
    let trace = dir.path().join("trace.jsonl");
    let out = gridsentry(&[
        "eval",
        "--agent",
        "reconnect",
        "--adversary",
        "random",
        "--episodes",
        "3",
        "--length",
        "300",
        "--seed",
        "1",
        "--json",
        "--quiet",
        "--trace",
        path_str(&trace),
    ]);
    common::assert_ran(&out, "eval --trace");
    let summary = json_of_stdout(&String::from_utf8_lossy(&out.stdout));
    let text = std::fs::read_to_string(&trace).expect("the trace");
    let rows: Vec<Value> = text
        .lines()
        .map(|l| serde_json::from_str(l).expect("a JSON line"))
        .collect();
    let episodes = summary["episodes"].as_array().expect("episodes");
    assert_eq!(episodes.len(), 3);
    let mut at = 0;
    let mut game_overs = 0;
    let mut all_trips = 0;
    for ep in episodes {
        let id = ep["id"].as_u64().expect("id");
        let steps = ep["steps"].as_u64().expect("steps") as usize;
        let over = ep["game_over"].as_str().expect("game_over");
        let decisions = steps + usize::from(!over.is_empty());
        assert!(
            rows.len() >= at + decisions,
            "{} lines for {decisions} more",
            rows.len()
        );
        let mine = &rows[at..at + decisions];
        at += decisions;
        for (k, r) in mine.iter().enumerate() {
            assert_eq!(r["episode"].as_u64(), Some(id));
            assert_eq!(r["step"].as_u64(), Some(k as u64), "episode {id}");
            assert!(r["action"]["kind"].is_string(), "{r}");
            assert!(r["reason"].is_string(), "{r}");
            assert!(r["simulated_max_rho"].is_number(), "{r}");
            // The state after the step: null only after a game over.
            let game_over = k + 1 == decisions && !over.is_empty();
            assert_eq!(r["max_rho_after"].is_number(), !game_over, "{r}");
            assert_eq!(r["lines_out_after"].is_array(), !game_over, "{r}");
        }
        let events_of = |kind: &str| -> Vec<(u64, String)> {
            let mut found = Vec::new();
            for r in mine {
                let step = r["step"].as_u64().expect("step");
                for e in r["events"].as_array().expect("events") {
                    if e["kind"] == kind {
                        found.push((step, e["line"].as_str().unwrap_or_default().to_string()));
                    }
                }
            }
            found
        };
        let trips: Vec<(u64, String)> = events_of("adversary_trip")
            .into_iter()
            .map(|(step, line)| (step + 1, line))
            .collect();
        let logged: Vec<(u64, String)> = (ep["attack_log"].as_array().expect("attack_log"))
            .iter()
            .map(|a| {
                let step = a[0].as_u64().expect("step");
                (step, a[1].as_str().expect("line").to_string())
            })
            .collect();
        assert_eq!(trips, logged, "episode {id}");
        all_trips += trips.len();
        let applied = events_of("action_applied").len() as u64;
        assert_eq!(
            Some(applied),
            ep["actions_applied"].as_u64(),
            "episode {id}"
        );
        let last = &mine[decisions - 1]["events"];
        let ended = (last.as_array().expect("events").iter())
            .find(|e| e["kind"] == "game_over")
            .map(|e| e["detail"].as_str().expect("detail").to_string());
        if over.is_empty() {
            assert_eq!(ended, None, "episode {id}");
        } else {
            game_overs += 1;
            assert_eq!(ended.as_deref(), Some(over), "episode {id}");
        }
    }
    assert_eq!(at, rows.len(), "no line beyond the episodes'");
    assert!(all_trips > 0, "the random adversary attacked");
    assert!(
        game_overs > 0,
        "the random attacks end an episode of the reconnect agent"
    );
}

#[test]
fn a_trace_that_cannot_be_created_is_refused() {
    let dir = TempDir::new("eval-trace-bad");
    let trace = dir.path().join("missing-folder/trace.jsonl");
    let out = gridsentry(&["eval", "--episodes", "1", "--trace", path_str(&trace)]);
    assert_refused(&out, &["--trace", "missing-folder"]);
}
