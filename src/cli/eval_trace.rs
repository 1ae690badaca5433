//! `gridsentry eval --trace FILE.jsonl`: one JSON line per decision of every evaluated episode,
//! what the daemon recommended and what the step then did (the grid's max rho after it, its
//! events), so that a recommendation whose simulation and outcome differ can be found by step.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;

use anyhow::Context;
use serde_json::json;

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

    /// One line: episode `episode`'s decision `rec` (none when the daemon rejected the
    /// telemetry) and `after`, the messages of the step that applied it.
    pub fn decision(
        &mut self,
        grid: &GridInfo,
        episode: usize,
        step: u32,
        rec: Option<&Recommendation>,
        after: &[Message],
    ) -> anyhow::Result<()> {
        let mut max_rho_after = None;
        let mut lines_out_after = Vec::new();
        let mut events = Vec::new();
        for m in after {
            match m {
                Message::Telemetry(t) => {
                    max_rho_after = t.max_rho(grid);
                    lines_out_after = (t.line_status.iter().enumerate())
                        .filter(|(_, connected)| !**connected)
                        .filter_map(|(l, _)| grid.line_names.get(l))
                        .collect();
                }
                Message::Event(e) => events.push(json!({
                    "kind": event_kind::name(e.kind),
                    "line": grid.line_name(e.line),
                    "duration": e.duration,
                    "detail": e.detail,
                })),
                _ => {}
            }
        }
        let line = match rec {
            Some(r) => json!({
                "episode": episode,
                "step": step,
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
                "max_rho_after": max_rho_after.map(|(rho, _)| rho),
                "max_rho_line_after": max_rho_after.and_then(|(_, l)| grid.line_names.get(l)),
                "lines_out_after": lines_out_after,
                "events": events,
            }),
            None => json!({
                "episode": episode,
                "step": step,
                "rejected": true,
                "max_rho_after": max_rho_after.map(|(rho, _)| rho),
                "lines_out_after": lines_out_after,
                "events": events,
            }),
        };
        serde_json::to_writer(&mut self.out, &line)?;
        self.out
            .write_all(b"\n")
            .with_context(|| format!("--trace {}", self.path.display()))
    }

    pub fn finish(mut self) -> anyhow::Result<()> {
        self.out
            .flush()
            .with_context(|| format!("--trace {}", self.path.display()))
    }
}
