//! What is in a log (`gridsentry inspect`): channels, counts, span, attacks, trips, game overs,
//! scenarios, recommendations, node status, as data ([`LogSummary`], `Serialize`); the command
//! renders it (`cli::inspect`). Messages are decoded with [`crate::msgs`]; one that does not
//! decode is counted per topic.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Serialize;

use super::reader::{LogChannel, LogMessage, LogReader};
use super::{EXTENSION, RecordError};
use crate::msgs::{
    GridEvent, GridInfo, GridTelemetry, Message, NodeStatus, Recommendation, action_kind,
    event_kind, reason,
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
    /// Why the channel's messages are not decoded: its recorded schema does not read as this
    /// version's (`msgs::schema`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub schema_error: Option<String>,
}

impl ChannelSummary {
    /// A channel's summary before its messages are counted.
    fn of(c: &LogChannel) -> ChannelSummary {
        ChannelSummary {
            topic: c.topic.clone(),
            ros_type: c.ros_type().to_string(),
            message_encoding: c.message_encoding.clone(),
            schema_error: c
                .recorded
                .as_ref()
                .and_then(|r| r.as_ref().err())
                .map(|e| e.to_string()),
            ..ChannelSummary::default()
        }
    }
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

/// The last status message of one node, when it was logged and how many that node sent.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct NodeStatusLast {
    pub log_time_ns: u64,
    pub messages: u64,
    #[serde(flatten)]
    pub last: NodeStatus,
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
}

fn line_name(grid: Option<&GridInfo>, line: i32) -> Option<String> {
    grid?.line_name(line).map(str::to_string)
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

    fn add(&mut self, m: &LogMessage) {
        let s = &mut self.s;
        s.messages += 1;
        s.first_log_ns = Some(s.first_log_ns.map_or(m.log_time, |t| t.min(m.log_time)));
        s.last_log_ns = Some(s.last_log_ns.map_or(m.log_time, |t| t.max(m.log_time)));
        let ch = self
            .channels
            .entry(m.topic().to_string())
            .or_insert_with(|| ChannelSummary::of(&m.channel));
        ch.messages += 1;
        ch.first_log_ns = Some(ch.first_log_ns.map_or(m.log_time, |t| t.min(m.log_time)));
        ch.last_log_ns = Some(ch.last_log_ns.map_or(m.log_time, |t| t.max(m.log_time)));
        let Ok(decoded) = m.decode() else {
            ch.decode_errors += 1;
            *s.decode_errors.entry(m.topic().to_string()).or_default() += 1;
            return;
        };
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
        if let Some((rho, i)) = self.grid.as_ref().and_then(|g| t.max_rho(g))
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
            .entry(action_kind::name(r.action.kind).to_string())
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
        n.log_time_ns = log_time_ns;
        n.messages += 1;
        n.last = st.clone();
    }

    fn read_file(&mut self, path: &Path) -> Result<(), RecordError> {
        let mut reader = LogReader::open(path)?;
        let mut messages = 0;
        for item in reader.by_ref() {
            match item {
                Ok(m) => {
                    messages += 1;
                    self.add(&m);
                }
                Err(e) => self.s.read_errors.push(e.to_string()),
            }
        }
        // Channels without messages are listed too.
        for c in reader.channels().values() {
            self.channels
                .entry(c.topic.clone())
                .or_insert_with(|| ChannelSummary::of(c));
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
        let mut sum = Summarizer::default();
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
    let mut sum = Summarizer::default();
    for p in paths {
        sum.read_file(p.as_ref())?;
    }
    Ok(sum.finish())
}
