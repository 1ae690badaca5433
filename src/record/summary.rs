//! What is in a log (`gridsentry inspect`): channels, counts, span, attacks, trips, game overs,
//! scenarios, recommendations, node status; as JSON ([`LogSummary`] is `Serialize`), text
//! ([`print_summary`]) or CSV, one row per message ([`LogSummary::to_csv`], [`write_csv`]).
//! Messages are decoded with [`crate::msgs`]; one that does not decode is counted per topic.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::io::Write;
use std::path::{Path, PathBuf};

use serde::Serialize;

use super::reader::{LogMessage, LogReader};
use super::{EXTENSION, RecordError, utc_iso};
use crate::msgs::{
    GridAction, GridEvent, GridInfo, GridTelemetry, Message, NodeStatus, Recommendation,
    action_kind, event_kind, reason,
};

#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct FileSummary {
    pub path: String,
    pub profile: String,
    pub library: String,
    pub messages: u64,
    /// Footer and end magic present.
    pub finished: bool,
    /// Where a cut-off file stops being readable.
    pub truncated_at: Option<u64>,
    /// Why an unfinished file ends where it does.
    pub end: Option<String>,
    pub corrupt_records: u64,
    /// Bytes skipped over damaged framing (the unreadable end not counted).
    pub bytes_skipped: u64,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct ChannelSummary {
    pub topic: String,
    pub ros_type: String,
    pub message_encoding: String,
    pub messages: u64,
    pub first_log_ns: Option<u64>,
    pub last_log_ns: Option<u64>,
    pub decode_errors: u64,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct MetadataSummary {
    pub file: String,
    pub name: String,
    pub entries: BTreeMap<String, String>,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct GridSummary {
    pub grid_id: String,
    pub n_sub: u32,
    pub n_line: u32,
    pub n_gen: u32,
    pub n_load: u32,
    pub obs_spec_hash: String,
    pub action_table_hash: String,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct TelemetrySummary {
    pub messages: u64,
    pub first_step: Option<u32>,
    pub last_step: Option<u32>,
    /// Scenarios seen, in order of appearance.
    pub scenarios: Vec<String>,
    /// Highest `a_or / thermal_limit` (needs a `grid_info` message before it).
    pub max_rho: Option<f64>,
    pub max_rho_step: Option<u32>,
    pub max_rho_line: Option<String>,
    /// Most lines disconnected at once.
    pub max_lines_out: u32,
    /// Telemetry `seq` values that did not follow the previous one by exactly 1.
    pub seq_gaps: u64,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct EventInfo {
    pub log_time_ns: u64,
    pub scenario: String,
    pub step: u32,
    pub line: i32,
    /// From the last `grid_info` before the event.
    pub line_name: Option<String>,
    pub duration: u32,
    pub detail: String,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct EventSummary {
    pub messages: u64,
    pub by_kind: BTreeMap<String, u64>,
    /// `ADVERSARY_TRIP` events.
    pub attacks: Vec<EventInfo>,
    pub protection_trips: Vec<EventInfo>,
    pub game_overs: Vec<EventInfo>,
    pub scenario_starts: Vec<EventInfo>,
    pub scenario_ends: Vec<EventInfo>,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct RecommendationSummary {
    pub messages: u64,
    /// By `reason::name`.
    pub by_reason: BTreeMap<String, u64>,
    /// By the chosen action's kind.
    pub by_action_kind: BTreeMap<String, u64>,
    /// Recommendations whose action is not do-nothing.
    pub non_do_nothing: u64,
    pub models: Vec<String>,
    pub latency_us_mean: Option<f64>,
    pub latency_us_max: Option<u64>,
}

/// The last status message of one node.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct NodeStatusLast {
    pub node: String,
    pub log_time_ns: u64,
    pub messages: u64,
    pub state: String,
    pub uptime_ms: u64,
    pub received: u64,
    pub rejected: u64,
    pub published: u64,
    pub dropped: u64,
    pub latency_p50_us: f64,
    pub latency_p99_us: f64,
    pub latency_max_us: f64,
    pub reject_reasons: Vec<String>,
    pub last_error: String,
}

/// One message, described for a spreadsheet.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct LogRow {
    pub log_time_ns: u64,
    pub topic: String,
    pub ros_type: String,
    pub sequence: u32,
    pub step: Option<u32>,
    /// Event kind, recommendation reason, node state, … (empty when none applies).
    pub kind: String,
    pub description: String,
}

/// What is in a log (one file or several, e.g. a rotated recording).
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct LogSummary {
    pub files: Vec<FileSummary>,
    pub messages: u64,
    pub first_log_ns: Option<u64>,
    pub last_log_ns: Option<u64>,
    /// Last minus first log time, seconds.
    pub span_s: f64,
    pub channels: Vec<ChannelSummary>,
    pub metadata: Vec<MetadataSummary>,
    pub grid: Option<GridSummary>,
    pub telemetry: TelemetrySummary,
    pub events: EventSummary,
    pub recommendations: RecommendationSummary,
    pub node_status: Vec<NodeStatusLast>,
    /// Messages that did not decode, per topic.
    pub decode_errors: BTreeMap<String, u64>,
    /// Files or records that could not be read (damaged chunks, unreadable files of a directory).
    pub read_errors: Vec<String>,
    /// One row per message (for [`LogSummary::to_csv`]); not in the JSON.
    #[serde(skip)]
    pub rows: Vec<LogRow>,
}

const CSV_HEADER: &str = "log_time_ns,log_time_utc,topic,type,sequence,step,kind,description\n";

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

impl LogRow {
    fn csv_line(&self) -> String {
        format!(
            "{},{},{},{},{},{},{},{}\n",
            self.log_time_ns,
            utc_iso(self.log_time_ns),
            csv_field(&self.topic),
            csv_field(&self.ros_type),
            self.sequence,
            self.step.map(|s| s.to_string()).unwrap_or_default(),
            csv_field(&self.kind),
            csv_field(&self.description),
        )
    }
}

impl LogSummary {
    /// One row per message: `log_time_ns, log_time_utc, topic, type, sequence, step, kind,
    /// description`.
    pub fn to_csv(&self) -> String {
        let mut s = String::from(CSV_HEADER);
        for r in &self.rows {
            s.push_str(&r.csv_line());
        }
        s
    }
}

fn action_kind_name(k: u8) -> &'static str {
    match k {
        action_kind::DO_NOTHING => "do_nothing",
        action_kind::TOPOLOGY => "topology",
        action_kind::RECONNECT => "reconnect",
        action_kind::REDISPATCH => "redispatch",
        _ => "unknown",
    }
}

fn line_name(grid: Option<&GridInfo>, line: i32) -> Option<String> {
    let g = grid?;
    usize::try_from(line)
        .ok()
        .and_then(|i| g.line_names.get(i))
        .cloned()
}

/// Max `a_or / thermal_limit` and its line.
fn max_rho(t: &GridTelemetry, grid: Option<&GridInfo>) -> Option<(f64, usize)> {
    let g = grid?;
    let mut best: Option<(f64, usize)> = None;
    for (i, (&a, &lim)) in t.a_or.iter().zip(&g.thermal_limits).enumerate() {
        if lim > 0.0 && a.is_finite() {
            let rho = a / lim;
            if best.is_none_or(|(b, _)| rho > b) {
                best = Some((rho, i));
            }
        }
    }
    best
}

fn action_text(a: &GridAction) -> String {
    if a.description.is_empty() {
        action_kind_name(a.kind).to_string()
    } else {
        a.description.clone()
    }
}

/// (step, kind, description) of a decoded message.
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
            if let Some((rho, i)) = max_rho(t, grid) {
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
                action_kind_name(r.action.kind),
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
        Message::Status(s) => {
            let mut d = format!(
                "{}: received {} rejected {} published {} dropped {}, latency p50 {:.0} p99 {:.0} max {:.0} us",
                s.node,
                s.received,
                s.rejected,
                s.published,
                s.dropped,
                s.latency_p50_us,
                s.latency_p99_us,
                s.latency_max_us
            );
            if !s.last_error.is_empty() {
                let _ = write!(d, ", last error: {}", s.last_error);
            }
            (None, s.state.clone(), d)
        }
    }
}

/// Accumulates a summary over messages (in log order).
#[derive(Default)]
struct Summarizer {
    s: LogSummary,
    channels: BTreeMap<String, ChannelSummary>,
    grid: Option<GridInfo>,
    last_seq: Option<u64>,
    latency_sum: f64,
    nodes: BTreeMap<String, NodeStatusLast>,
    keep_rows: bool,
}

impl Summarizer {
    fn event_info(&self, e: &GridEvent, log_time_ns: u64) -> EventInfo {
        EventInfo {
            log_time_ns,
            scenario: e.scenario.clone(),
            step: e.step,
            line: e.line,
            line_name: line_name(self.grid.as_ref(), e.line),
            duration: e.duration,
            detail: e.detail.clone(),
        }
    }

    fn add(&mut self, m: &LogMessage) -> Option<LogRow> {
        let s = &mut self.s;
        s.messages += 1;
        s.first_log_ns = Some(s.first_log_ns.map_or(m.log_time, |t| t.min(m.log_time)));
        s.last_log_ns = Some(s.last_log_ns.map_or(m.log_time, |t| t.max(m.log_time)));
        let ch = self
            .channels
            .entry(m.topic().to_string())
            .or_insert_with(|| ChannelSummary {
                topic: m.topic().to_string(),
                ros_type: m.ros_type().to_string(),
                message_encoding: m.channel.message_encoding.clone(),
                ..ChannelSummary::default()
            });
        ch.messages += 1;
        ch.first_log_ns = Some(ch.first_log_ns.map_or(m.log_time, |t| t.min(m.log_time)));
        ch.last_log_ns = Some(ch.last_log_ns.map_or(m.log_time, |t| t.max(m.log_time)));
        let decoded = match m.decode() {
            Ok(d) => d,
            Err(e) => {
                ch.decode_errors += 1;
                *s.decode_errors.entry(m.topic().to_string()).or_default() += 1;
                return Some(LogRow {
                    log_time_ns: m.log_time,
                    topic: m.topic().to_string(),
                    ros_type: m.ros_type().to_string(),
                    sequence: m.sequence,
                    step: None,
                    kind: "undecodable".into(),
                    description: e.to_string(),
                });
            }
        };
        let (step, kind, description) = describe(&decoded, self.grid.as_ref());
        match &decoded {
            Message::GridInfo(g) => {
                self.s.grid = Some(GridSummary {
                    grid_id: g.grid_id.clone(),
                    n_sub: g.n_sub,
                    n_line: g.n_line,
                    n_gen: g.n_gen,
                    n_load: g.n_load,
                    obs_spec_hash: g.obs_spec_hash.clone(),
                    action_table_hash: g.action_table_hash.clone(),
                });
                self.grid = Some(g.clone());
            }
            Message::Telemetry(t) => self.add_telemetry(t),
            Message::Recommendation(r) => self.add_recommendation(r),
            Message::Event(e) => self.add_event(e, m.log_time),
            Message::Status(st) => self.add_status(st, m.log_time),
        }
        Some(LogRow {
            log_time_ns: m.log_time,
            topic: m.topic().to_string(),
            ros_type: m.ros_type().to_string(),
            sequence: m.sequence,
            step,
            kind,
            description,
        })
    }

    fn add_telemetry(&mut self, t: &GridTelemetry) {
        let ts = &mut self.s.telemetry;
        ts.messages += 1;
        ts.first_step.get_or_insert(t.step);
        ts.last_step = Some(t.step);
        if !ts.scenarios.contains(&t.scenario) {
            ts.scenarios.push(t.scenario.clone());
        }
        if let Some(prev) = self.last_seq
            && t.seq != prev.wrapping_add(1)
        {
            ts.seq_gaps += 1;
        }
        self.last_seq = Some(t.seq);
        let out = t.line_status.iter().filter(|s| !**s).count() as u32;
        ts.max_lines_out = ts.max_lines_out.max(out);
        if let Some((rho, i)) = max_rho(t, self.grid.as_ref())
            && ts.max_rho.is_none_or(|b| rho > b)
        {
            ts.max_rho = Some(rho);
            ts.max_rho_step = Some(t.step);
            ts.max_rho_line = line_name(self.grid.as_ref(), i as i32);
        }
    }

    fn add_recommendation(&mut self, r: &Recommendation) {
        let rs = &mut self.s.recommendations;
        rs.messages += 1;
        *rs.by_reason
            .entry(reason::name(r.reason).to_string())
            .or_default() += 1;
        *rs.by_action_kind
            .entry(action_kind_name(r.action.kind).to_string())
            .or_default() += 1;
        if r.action.kind != action_kind::DO_NOTHING {
            rs.non_do_nothing += 1;
        }
        if !r.model_id.is_empty() && !rs.models.contains(&r.model_id) {
            rs.models.push(r.model_id.clone());
        }
        self.latency_sum += r.latency_us as f64;
        rs.latency_us_mean = Some(self.latency_sum / rs.messages as f64);
        rs.latency_us_max = Some(
            rs.latency_us_max
                .map_or(r.latency_us, |m| m.max(r.latency_us)),
        );
    }

    fn add_event(&mut self, e: &GridEvent, log_time_ns: u64) {
        let info = self.event_info(e, log_time_ns);
        let es = &mut self.s.events;
        es.messages += 1;
        *es.by_kind
            .entry(event_kind::name(e.kind).to_string())
            .or_default() += 1;
        match e.kind {
            event_kind::ADVERSARY_TRIP => es.attacks.push(info),
            event_kind::PROTECTION_TRIP => es.protection_trips.push(info),
            event_kind::GAME_OVER => es.game_overs.push(info),
            event_kind::SCENARIO_START => es.scenario_starts.push(info),
            event_kind::SCENARIO_END => es.scenario_ends.push(info),
            _ => {}
        }
    }

    fn add_status(&mut self, st: &NodeStatus, log_time_ns: u64) {
        let n = self.nodes.entry(st.node.clone()).or_default();
        let messages = n.messages + 1;
        *n = NodeStatusLast {
            node: st.node.clone(),
            log_time_ns,
            messages,
            state: st.state.clone(),
            uptime_ms: st.uptime_ms,
            received: st.received,
            rejected: st.rejected,
            published: st.published,
            dropped: st.dropped,
            latency_p50_us: st.latency_p50_us,
            latency_p99_us: st.latency_p99_us,
            latency_max_us: st.latency_max_us,
            reject_reasons: st.reject_reasons.clone(),
            last_error: st.last_error.clone(),
        };
    }

    fn read_file(&mut self, path: &Path) -> Result<(), RecordError> {
        let mut reader = LogReader::open(path)?;
        let mut messages = 0;
        for item in reader.by_ref() {
            match item {
                Ok(m) => {
                    messages += 1;
                    if let Some(row) = self.add(&m)
                        && self.keep_rows
                    {
                        self.s.rows.push(row);
                    }
                }
                Err(e) => self.s.read_errors.push(e.to_string()),
            }
        }
        // Channels without messages are listed too.
        for c in reader.channels().values() {
            self.channels
                .entry(c.topic.clone())
                .or_insert_with(|| ChannelSummary {
                    topic: c.topic.clone(),
                    ros_type: c.ros_type().to_string(),
                    message_encoding: c.message_encoding.clone(),
                    ..ChannelSummary::default()
                });
        }
        let file = path.display().to_string();
        for (name, entries) in reader.metadata() {
            self.s.metadata.push(MetadataSummary {
                file: file.clone(),
                name: name.clone(),
                entries: entries.clone(),
            });
        }
        let tail = reader.tail();
        self.s.files.push(FileSummary {
            path: file,
            profile: reader.header().profile.clone(),
            library: reader.header().library.clone(),
            messages,
            finished: tail.finished,
            truncated_at: tail.truncated_at,
            end: tail.reason.clone(),
            corrupt_records: reader.corrupt_records(),
            bytes_skipped: tail.bytes_skipped,
        });
        Ok(())
    }

    fn finish(mut self) -> LogSummary {
        self.s.channels = self.channels.into_values().collect();
        self.s.node_status = self.nodes.into_values().collect();
        self.s.span_s = match (self.s.first_log_ns, self.s.last_log_ns) {
            (Some(a), Some(b)) => b.saturating_sub(a) as f64 * 1e-9,
            _ => 0.0,
        };
        self.s
    }
}

/// The `.mcap` files of a directory, sorted by name (not recursive).
fn mcap_files(dir: &Path) -> Result<Vec<PathBuf>, RecordError> {
    let mut files = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(|e| RecordError::io(dir, "listing", e))? {
        let entry = entry.map_err(|e| RecordError::io(dir, "listing", e))?;
        let p = entry.path();
        if p.is_file() && p.extension().is_some_and(|e| e == EXTENSION) {
            files.push(p);
        }
    }
    files.sort();
    Ok(files)
}

/// Summarizes one log file, or every `.mcap` file of a directory (sorted by name, e.g. a
/// rotated recording) together. Damaged records and undecodable messages are counted, not
/// fatal; a single file that cannot be opened at all is an error (in a directory: a read
/// error of the summary). Note that after [`super::recover`] a directory holds both `x.mcap`
/// and `x.recovered.mcap` (the same messages twice); [`super::recover_dir`] does not.
pub fn summarize(path: impl AsRef<Path>) -> Result<LogSummary, RecordError> {
    let path = path.as_ref();
    if path.is_dir() {
        let files = mcap_files(path)?;
        if files.is_empty() {
            return Err(RecordError::Other(format!(
                "{}: no .{EXTENSION} files in this directory",
                path.display()
            )));
        }
        let mut sum = Summarizer {
            keep_rows: true,
            ..Summarizer::default()
        };
        for f in &files {
            if let Err(e) = sum.read_file(f) {
                sum.s.read_errors.push(e.to_string());
            }
        }
        Ok(sum.finish())
    } else {
        summarize_files(&[path])
    }
}

/// Summarizes several files as one log (in the order given); any file that cannot be opened is
/// an error.
pub fn summarize_files<P: AsRef<Path>>(paths: &[P]) -> Result<LogSummary, RecordError> {
    let mut sum = Summarizer {
        keep_rows: true,
        ..Summarizer::default()
    };
    for p in paths {
        sum.read_file(p.as_ref())?;
    }
    Ok(sum.finish())
}

/// Streams the CSV of [`LogSummary::to_csv`] for a log (file or directory) without keeping the
/// rows in memory; returns the number of rows.
pub fn write_csv(path: impl AsRef<Path>, out: &mut dyn Write) -> Result<u64, RecordError> {
    let path = path.as_ref();
    if path.is_dir() {
        write_csv_files(&mcap_files(path)?, out)
    } else {
        write_csv_files(&[path], out)
    }
}

/// [`write_csv`] for several files as one log: one header, the rows of each file in turn.
pub fn write_csv_files<P: AsRef<Path>>(
    files: &[P],
    out: &mut dyn Write,
) -> Result<u64, RecordError> {
    let werr = |e| RecordError::io(Path::new("<csv output>"), "writing", e);
    out.write_all(CSV_HEADER.as_bytes()).map_err(werr)?;
    let mut sum = Summarizer::default();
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
            if let Some(row) = sum.add(&m) {
                out.write_all(row.csv_line().as_bytes()).map_err(werr)?;
                rows += 1;
            }
        }
    }
    Ok(rows)
}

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

/// The summary as pretty JSON (`json`) or as readable text.
pub fn print_summary(s: &LogSummary, json: bool) -> String {
    if json {
        return serde_json::to_string_pretty(s)
            .unwrap_or_else(|e| format!("{{\"error\": \"{e}\"}}"));
    }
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
    }
    if let Some(m) = s.metadata.iter().find(|m| m.name == super::METADATA_NAME) {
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
        let _ = write!(
            o,
            "node {} [{}] at {}: received {} rejected {} published {} dropped {}, latency p50 {:.0} p99 {:.0} max {:.0} us",
            n.node,
            n.state,
            utc_iso(n.log_time_ns),
            n.received,
            n.rejected,
            n.published,
            n.dropped,
            n.latency_p50_us,
            n.latency_p99_us,
            n.latency_max_us
        );
        if !n.last_error.is_empty() {
            let _ = write!(o, ", last error: {}", n.last_error);
        }
        o.push('\n');
    }
    if !s.decode_errors.is_empty() {
        let _ = writeln!(o, "undecodable messages: {}", counts(&s.decode_errors));
    }
    for err in &s.read_errors {
        let _ = writeln!(o, "read error: {err}");
    }
    o
}
