//! `gridsentry eval --trace FILE.jsonl`: one JSON line per decision of every evaluated episode,
//! what the daemon recommended and what the step then did (the grid's max rho after it, its
//! events), so that a recommendation whose simulation and outcome differ can be found by step.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;

use anyhow::Context;
use serde_json::json;

use crate::env::Observation;
use crate::msgs::{GridInfo, Message, Recommendation, action_kind, event_kind, reason};

pub struct Trace {
    out: BufWriter<File>,
    path: std::path::PathBuf,
}

impl Trace {
    pub fn create(path: &Path) -> anyhow::Result<Self> {
        let file = File::create(path).with_context(|| format!("--trace {}", path.display()))?;
        Ok(Self {
            out: BufWriter::new(file),
            path: path.to_path_buf(),
        })
    }

    /// One line: episode `episode`'s decision `decision` (the recommendation, or why the
    /// daemon rejected the telemetry) and `after`, the messages of the step that applied it, with
    /// `final_obs`, the step's own observation, for the grid's state when no telemetry follows
    /// (the episode's last step; none after a game over: the state fields are then null).
    pub fn decision(
        &mut self,
        grid: &GridInfo,
        episode: usize,
        step: u32,
        decision: Result<&Recommendation, String>,
        after: &[Message],
        final_obs: Option<&Observation>,
    ) -> anyhow::Result<()> {
        let mut state = None;
        let mut events = Vec::new();
        for m in after {
            match m {
                Message::Telemetry(t) => state = Some((t.max_rho(grid), &t.line_status[..])),
                Message::Event(e) => events.push(json!({
                    "kind": event_kind::name(e.kind),
                    "line": grid.line_name(e.line),
                    "duration": e.duration,
                    "detail": e.detail,
                })),
                _ => {}
            }
        }
        if state.is_none() {
            state = final_obs.map(|o| (max_rho_of(&o.rho), &o.line_status[..]));
        }
        let max_rho_after = state.as_ref().and_then(|(m, _)| *m);
        let lines_out_after = state.as_ref().map(|(_, status)| {
            (status.iter().enumerate())
                .filter(|(_, connected)| !**connected)
                .filter_map(|(l, _)| grid.line_names.get(l))
                .collect::<Vec<_>>()
        });
        let mut line = json!({
            "episode": episode,
            "step": step,
            "max_rho_after": max_rho_after.map(|(rho, _)| rho),
            "max_rho_line_after": max_rho_after.and_then(|(_, l)| grid.line_names.get(l)),
            "lines_out_after": lines_out_after,
            "events": events,
        });
        let fields = match decision {
            Ok(r) => json!({
                "reason": reason::name(r.reason),
                "action": {
                    "kind": action_kind::name(r.action.kind),
                    "table_index": r.action.table_index,
                    "description": r.action.description,
                },
                "current_max_rho": r.current_max_rho,
                "simulated_max_rho": r.simulated_max_rho,
                "candidates": r.candidates.len(),
                "latency_us": r.latency_us,
            }),
            Err(error) => json!({ "rejected": error }),
        };
        if let (Some(line), serde_json::Value::Object(fields)) = (line.as_object_mut(), fields) {
            line.extend(fields);
        }
        let context = || format!("--trace {}", self.path.display());
        serde_json::to_writer(&mut self.out, &line).with_context(context)?;
        self.out.write_all(b"\n").with_context(context)
    }

    pub fn finish(mut self) -> anyhow::Result<()> {
        self.out
            .flush()
            .with_context(|| format!("--trace {}", self.path.display()))
    }
}

/// The highest finite rho and its line.
fn max_rho_of(rho: &[f64]) -> Option<(f64, usize)> {
    let mut best: Option<(f64, usize)> = None;
    for (l, &r) in rho.iter().enumerate() {
        if r.is_finite() && best.is_none_or(|(b, _)| r > b) {
            best = Some((r, l));
        }
    }
    best
}
