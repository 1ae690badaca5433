//! The text form of a log summary (`inspect` without `--json` or `--csv`): files, span, channels,
//! metadata, grid, telemetry, the notable events in log order, recommendations, node status.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use crate::record::{EventInfo, LogSummary, METADATA_NAME, utc_iso};

fn fmt_time(ns: Option<u64>) -> String {
    ns.map_or_else(|| "-".to_string(), utc_iso)
}

fn event_line(out: &mut String, what: &str, e: &EventInfo) {
    let _ = write!(out, "    {what} {} step {}", utc_iso(e.log_time_ns), e.step);
    if e.line >= 0 {
        let _ = write!(out, " line {}", e.line);
        if let Some(n) = &e.line_name {
            let _ = write!(out, " ({n})");
        }
    }
    if e.duration > 0 {
        let _ = write!(out, " for {} steps", e.duration);
    }
    if !e.scenario.is_empty() {
        let _ = write!(out, " [{}]", e.scenario);
    }
    if !e.detail.is_empty() {
        let _ = write!(out, ": {}", e.detail);
    }
    out.push('\n');
}

fn counts(map: &BTreeMap<String, u64>) -> String {
    map.iter()
        .map(|(k, v)| format!("{k} {v}"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// The summary as readable text.
pub fn summary(s: &LogSummary) -> String {
    let mut o = String::new();
    for f in &s.files {
        let state = if f.finished {
            "finished".to_string()
        } else {
            format!("UNFINISHED: {}", f.end.as_deref().unwrap_or("no footer"))
        };
        let _ = writeln!(o, "file {} ({} messages, {state})", f.path, f.messages);
        if f.corrupt_records > 0 {
            let _ = write!(o, "  {} damaged records skipped", f.corrupt_records);
            if f.bytes_skipped > 0 {
                let _ = write!(o, " ({} bytes of damaged framing)", f.bytes_skipped);
            }
            o.push('\n');
        }
    }
    let _ = writeln!(
        o,
        "span {} .. {} ({:.3} s), {} messages",
        fmt_time(s.first_log_ns),
        fmt_time(s.last_log_ns),
        s.span_s,
        s.messages
    );
    let _ = writeln!(o, "channels:");
    let w = s.channels.iter().map(|c| c.topic.len()).max().unwrap_or(0);
    let wt = s
        .channels
        .iter()
        .map(|c| c.ros_type.len())
        .max()
        .unwrap_or(0);
    for c in &s.channels {
        let _ = write!(
            o,
            "  {:w$}  {:wt$}  {:>7} msgs  {} .. {}",
            c.topic,
            c.ros_type,
            c.messages,
            fmt_time(c.first_log_ns),
            fmt_time(c.last_log_ns)
        );
        if c.decode_errors > 0 {
            let _ = write!(o, "  ({} undecodable)", c.decode_errors);
        }
        o.push('\n');
        if let Some(e) = &c.schema_error {
            let _ = writeln!(o, "    refused: {e}");
        }
    }
    if let Some(m) = s.metadata.iter().find(|m| m.name == METADATA_NAME) {
        let _ = writeln!(
            o,
            "metadata: {}",
            m.entries
                .iter()
                .map(|(k, v)| if v.len() > 60 || v.contains('\n') {
                    format!("{k}=({} bytes; --json shows it)", v.len())
                } else {
                    format!("{k}={v}")
                })
                .collect::<Vec<_>>()
                .join(" ")
        );
    }
    if let Some(g) = &s.grid {
        let _ = writeln!(
            o,
            "grid {}: {} substations, {} lines, {} generators, {} loads",
            g.grid_id, g.n_sub, g.n_line, g.n_gen, g.n_load
        );
    }
    let t = &s.telemetry;
    let _ = write!(o, "telemetry: {} messages", t.messages);
    if let (Some(a), Some(b)) = (t.first_step, t.last_step) {
        let _ = write!(o, ", steps {a}..{b}");
    }
    if !t.scenarios.is_empty() {
        let _ = write!(o, ", scenarios {}", t.scenarios.join(", "));
    }
    if let Some(r) = t.max_rho {
        let _ = write!(
            o,
            ", max rho {r:.3} at step {}{}",
            t.max_rho_step.unwrap_or_default(),
            t.max_rho_line
                .as_ref()
                .map(|l| format!(" on {l}"))
                .unwrap_or_default()
        );
    }
    if t.max_lines_out > 0 {
        let _ = write!(o, ", up to {} lines out", t.max_lines_out);
    }
    if t.seq_gaps > 0 {
        let _ = write!(o, ", {} seq gaps", t.seq_gaps);
    }
    o.push('\n');
    let e = &s.events;
    let _ = writeln!(
        o,
        "events: {} ({}); {} attacks, {} protection trips, {} game overs",
        e.messages,
        counts(&e.by_kind),
        e.attacks.len(),
        e.protection_trips.len(),
        e.game_overs.len()
    );
    // The notable events in log order.
    let mut notable: Vec<(&str, &EventInfo)> = [
        ("scenario start", &e.scenario_starts),
        ("attack", &e.attacks),
        ("protection trip", &e.protection_trips),
        ("game over", &e.game_overs),
        ("scenario end", &e.scenario_ends),
    ]
    .into_iter()
    .flat_map(|(what, list)| list.iter().map(move |ev| (what, ev)))
    .collect();
    notable.sort_by_key(|(_, ev)| ev.log_time_ns);
    for (what, ev) in notable {
        event_line(&mut o, what, ev);
    }
    let r = &s.recommendations;
    let _ = write!(
        o,
        "recommendations: {} ({}), {} not do-nothing",
        r.messages,
        counts(&r.by_reason),
        r.non_do_nothing
    );
    if let (Some(mean), Some(max)) = (r.latency_us_mean, r.latency_us_max) {
        let _ = write!(o, ", latency mean {mean:.0} us max {max} us");
    }
    if !r.models.is_empty() {
        let _ = write!(o, ", models {}", r.models.join(", "));
    }
    o.push('\n');
    for n in &s.node_status {
        let _ = writeln!(
            o,
            "node {} [{}] at {}: {}",
            n.last.node,
            n.last.state,
            utc_iso(n.log_time_ns),
            super::status_text(&n.last)
        );
    }
    if !s.decode_errors.is_empty() {
        let _ = writeln!(o, "undecodable messages: {}", counts(&s.decode_errors));
    }
    for err in &s.read_errors {
        let _ = writeln!(o, "read error: {err}");
    }
    o
}
