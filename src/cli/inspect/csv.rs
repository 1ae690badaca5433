//! `inspect --csv`: one row per message of a log — `log_time_ns, log_time_utc, topic, type,
//! sequence, step, kind, description` — streamed, so a long log needs no memory for its rows.

use std::fmt::Write as _;
use std::io::Write;
use std::path::Path;

use crate::msgs::{GridAction, GridInfo, Message, action_kind, event_kind, reason};
use crate::record::{LogMessage, LogReader, RecordError, utc_iso};

pub const HEADER: &str = "log_time_ns,log_time_utc,topic,type,sequence,step,kind,description\n";

fn field(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

fn line_name(grid: Option<&GridInfo>, line: i32) -> Option<String> {
    grid?.line_name(line).map(str::to_string)
}

fn action_text(a: &GridAction) -> String {
    if a.description.is_empty() {
        action_kind::name(a.kind).to_string()
    } else {
        a.description.clone()
    }
}

/// (step, kind, description) of a decoded message; `grid` is the last `grid_info` before it.
fn describe(msg: &Message, grid: Option<&GridInfo>) -> (Option<u32>, String, String) {
    match msg {
        Message::GridInfo(g) => (
            None,
            String::new(),
            format!(
                "grid {}: {} substations, {} lines, {} generators, {} loads",
                g.grid_id, g.n_sub, g.n_line, g.n_gen, g.n_load
            ),
        ),
        Message::Telemetry(t) => {
            let out = t.line_status.iter().filter(|s| !**s).count();
            let mut d = format!("scenario {} step {} seq {}", t.scenario, t.step, t.seq);
            if let Some((rho, i)) = grid.and_then(|g| t.max_rho(g)) {
                let name = line_name(grid, i as i32).unwrap_or_else(|| i.to_string());
                let _ = write!(d, ", max rho {rho:.3} on {name}");
            }
            let _ = write!(d, ", {out} lines out");
            (Some(t.step), String::new(), d)
        }
        Message::Recommendation(r) => (
            Some(r.step),
            reason::name(r.reason).to_string(),
            format!(
                "{} ({}), rho {:.3} -> {:.3}, {} candidates, {} us, model {}",
                action_text(&r.action),
                action_kind::name(r.action.kind),
                r.current_max_rho,
                r.simulated_max_rho,
                r.candidates.len(),
                r.latency_us,
                r.model_id
            ),
        ),
        Message::Event(e) => {
            let mut d = format!("scenario {} step {}", e.scenario, e.step);
            if e.line >= 0 {
                let name = line_name(grid, e.line).unwrap_or_else(|| e.line.to_string());
                let _ = write!(d, ", line {} ({name})", e.line);
            }
            if e.duration > 0 {
                let _ = write!(d, " for {} steps", e.duration);
            }
            if !e.detail.is_empty() {
                let _ = write!(d, ": {}", e.detail);
            }
            (Some(e.step), event_kind::name(e.kind).to_string(), d)
        }
        Message::Status(s) => (
            None,
            s.state.clone(),
            format!("{}: {}", s.node, super::status_text(s)),
        ),
    }
}

/// The CSV line of one message; a `grid_info` becomes the `grid` of the messages after it.
fn row(m: &LogMessage, grid: &mut Option<GridInfo>) -> String {
    let (step, kind, description) = match m.decode() {
        Ok(decoded) => {
            let described = describe(&decoded, grid.as_ref());
            if let Message::GridInfo(g) = decoded {
                *grid = Some(g);
            }
            described
        }
        Err(e) => (None, "undecodable".to_string(), e.to_string()),
    };
    format!(
        "{},{},{},{},{},{},{},{}\n",
        m.log_time,
        utc_iso(m.log_time),
        field(m.topic()),
        field(m.ros_type()),
        m.sequence,
        step.map(|s| s.to_string()).unwrap_or_default(),
        field(&kind),
        field(&description),
    )
}

/// Writes the header, then one row per message of each file in turn (several files read as one
/// log: a `grid_info` in one names the lines of the next); damaged records are skipped with a
/// warning. Returns the number of rows.
pub fn write<P: AsRef<Path>>(files: &[P], out: &mut dyn Write) -> Result<u64, RecordError> {
    let werr = |e| RecordError::Io {
        path: "<csv output>".into(),
        op: "writing",
        source: e,
    };
    out.write_all(HEADER.as_bytes()).map_err(werr)?;
    let mut grid = None;
    let mut rows = 0;
    for f in files {
        for item in LogReader::open(f.as_ref())? {
            let m = match item {
                Ok(m) => m,
                Err(e) => {
                    tracing::warn!(error = %e, "skipping a damaged record");
                    continue;
                }
            };
            out.write_all(row(&m, &mut grid).as_bytes()).map_err(werr)?;
            rows += 1;
        }
    }
    Ok(rows)
}
