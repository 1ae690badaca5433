//! The wire messages (DESIGN.md §4): Rust mirrors of `msgs/msg/*.msg` (field by field, in order,
//! so serde's order is the CDR order), their ROS 2 type names, the `ros2msg` schema texts with
//! their dependency closure (for MCAP), and CDR encoding with the 4-byte encapsulation header
//! (the bytes DDS carries, MCAP records and the iceoryx2 services transport).
//! `tests/msgs_contract.rs` holds these types to the `.msg` files; [`schema`] reads a log's
//! recorded schema against them. [`Source`] says which publisher a received message came from,
//! as far as its transport can tell.

use serde::{Deserialize, Serialize, de::DeserializeOwned};

pub mod schema;

/// ROS 2 package name of the interface package in `msgs/`.
pub const PACKAGE: &str = "gridsentry_msgs";

/// `builtin_interfaces/Time`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
pub struct Time {
    pub sec: i32,
    pub nanosec: u32,
}

impl Time {
    pub fn from_nanos(ns: u64) -> Time {
        Time {
            sec: (ns / 1_000_000_000) as i32,
            nanosec: (ns % 1_000_000_000) as u32,
        }
    }
    pub fn nanos(&self) -> u64 {
        (self.sec.max(0) as u64) * 1_000_000_000 + u64::from(self.nanosec)
    }
    /// Wall-clock now (UNIX epoch).
    pub fn now() -> Time {
        Time::from_nanos(now_ns())
    }
}

/// Nanoseconds since the UNIX epoch.
pub fn now_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct GridInfo {
    pub stamp: Time,
    pub grid_id: String,
    pub obs_spec_hash: String,
    pub action_table_hash: String,
    pub n_sub: u32,
    pub n_line: u32,
    pub n_gen: u32,
    pub n_load: u32,
    pub dim_topo: u32,
    pub sub_names: Vec<String>,
    pub line_names: Vec<String>,
    pub gen_names: Vec<String>,
    pub load_names: Vec<String>,
    pub line_or_sub: Vec<i32>,
    pub line_ex_sub: Vec<i32>,
    pub gen_sub: Vec<i32>,
    pub load_sub: Vec<i32>,
    pub line_or_pos: Vec<i32>,
    pub line_ex_pos: Vec<i32>,
    pub gen_pos: Vec<i32>,
    pub load_pos: Vec<i32>,
    pub thermal_limits: Vec<f64>,
    pub gen_pmin: Vec<f64>,
    pub gen_pmax: Vec<f64>,
    pub gen_max_ramp_up: Vec<f64>,
    pub gen_max_ramp_down: Vec<f64>,
    pub gen_redispatchable: Vec<bool>,
    pub attackable_lines: Vec<i32>,
    pub n_storage: u32,
    pub gen_renewable: Vec<bool>,
}

impl GridInfo {
    /// The name of line `line` (`None` for -1 or an index past `line_names`).
    pub fn line_name(&self, line: i32) -> Option<&str> {
        let i = usize::try_from(line).ok()?;
        self.line_names.get(i).map(String::as_str)
    }
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct GridTelemetry {
    pub stamp: Time,
    pub grid_id: String,
    pub seq: u64,
    pub scenario: String,
    pub step: u32,
    pub a_or: Vec<f64>,
    pub p_or: Vec<f64>,
    pub q_or: Vec<f64>,
    pub v_or: Vec<f64>,
    pub a_ex: Vec<f64>,
    pub p_ex: Vec<f64>,
    pub line_status: Vec<bool>,
    pub topo_vect: Vec<i32>,
    pub gen_p: Vec<f64>,
    pub gen_q: Vec<f64>,
    pub gen_v: Vec<f64>,
    pub load_p: Vec<f64>,
    pub load_q: Vec<f64>,
    pub actual_dispatch: Vec<f64>,
    pub target_dispatch: Vec<f64>,
    pub timestep_overflow: Vec<i32>,
    pub time_before_cooldown_line: Vec<i32>,
    pub time_before_cooldown_sub: Vec<i32>,
    pub time_next_maintenance: Vec<i32>,
    pub duration_next_maintenance: Vec<i32>,
    pub load_p_forecast: Vec<f64>,
    pub load_q_forecast: Vec<f64>,
    pub gen_p_forecast: Vec<f64>,
    pub gen_v_forecast: Vec<f64>,
    pub storage_charge: Vec<f64>,
    pub storage_power: Vec<f64>,
    pub curtailment_limit: Vec<f64>,
    pub curtailment_mw: Vec<f64>,
    pub gen_p_delta: Vec<f64>,
}

/// The leading fields of a `GridTelemetry`, in its order, down to `line_status`. CDR is read in
/// field order, so a `GridTelemetry` payload decodes as this head without the rest being read
/// (the test `message_heads_decode_from_full_payloads` holds the two orders together).
#[derive(Clone, Debug, Default, PartialEq, Deserialize)]
pub struct TelemetryHead {
    pub stamp: Time,
    pub grid_id: String,
    pub seq: u64,
    pub scenario: String,
    pub step: u32,
    pub a_or: Vec<f64>,
    pub p_or: Vec<f64>,
    pub q_or: Vec<f64>,
    pub v_or: Vec<f64>,
    pub a_ex: Vec<f64>,
    pub p_ex: Vec<f64>,
    pub line_status: Vec<bool>,
}

impl GridTelemetry {
    /// This message's `TelemetryHead`.
    pub fn head(&self) -> TelemetryHead {
        TelemetryHead {
            stamp: self.stamp,
            grid_id: self.grid_id.clone(),
            seq: self.seq,
            scenario: self.scenario.clone(),
            step: self.step,
            a_or: self.a_or.clone(),
            p_or: self.p_or.clone(),
            q_or: self.q_or.clone(),
            v_or: self.v_or.clone(),
            a_ex: self.a_ex.clone(),
            p_ex: self.p_ex.clone(),
            line_status: self.line_status.clone(),
        }
    }

    /// The highest `a_or / thermal_limit` over the lines with a positive limit in `grid` and a
    /// finite current, and its line index.
    pub fn max_rho(&self, grid: &GridInfo) -> Option<(f64, usize)> {
        let mut best: Option<(f64, usize)> = None;
        for (i, (&a, &lim)) in self.a_or.iter().zip(&grid.thermal_limits).enumerate() {
            if lim > 0.0 && a.is_finite() {
                let rho = a / lim;
                if best.is_none_or(|(b, _)| rho > b) {
                    best = Some((rho, i));
                }
            }
        }
        best
    }
}

/// `GridAction.kind` values.
pub mod action_kind {
    pub const DO_NOTHING: u8 = 0;
    pub const TOPOLOGY: u8 = 1;
    pub const RECONNECT: u8 = 2;
    pub const REDISPATCH: u8 = 3;
    pub const STORAGE: u8 = 4;
    pub const CURTAIL: u8 = 5;

    pub fn name(k: u8) -> &'static str {
        match k {
            DO_NOTHING => "do_nothing",
            TOPOLOGY => "topology",
            RECONNECT => "reconnect",
            REDISPATCH => "redispatch",
            STORAGE => "storage",
            CURTAIL => "curtail",
            _ => "unknown",
        }
    }
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct GridAction {
    pub kind: u8,
    pub table_index: i32,
    pub description: String,
    pub set_bus: Vec<i32>,
    pub set_line_status: Vec<i32>,
    pub redispatch: Vec<f64>,
    /// Per storage unit, MW (+ charges, − discharges); 0 = no setpoint.
    pub set_storage: Vec<f64>,
    /// Per generator, the curtailment limit as a ratio of Pmax; −1 = unchanged.
    pub curtail: Vec<f64>,
    pub grid2op_json: String,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Candidate {
    pub action: GridAction,
    pub probability: f32,
    pub simulated_max_rho: f64,
    pub simulated_game_over: bool,
    pub simulated_exception: String,
}

/// `Recommendation.reason` values.
pub mod reason {
    pub const SAFE: u8 = 0;
    pub const POLICY: u8 = 1;
    pub const GUARD: u8 = 2;
    pub const RECONNECT: u8 = 3;
    pub const NO_SAFE_ACTION: u8 = 4;
    pub const BUDGET_EXHAUSTED: u8 = 5;

    pub fn name(r: u8) -> &'static str {
        match r {
            SAFE => "safe",
            POLICY => "policy",
            GUARD => "guard",
            RECONNECT => "reconnect",
            NO_SAFE_ACTION => "no_safe_action",
            BUDGET_EXHAUSTED => "budget_exhausted",
            _ => "unknown",
        }
    }
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Recommendation {
    pub stamp: Time,
    pub grid_id: String,
    pub telemetry_seq: u64,
    pub step: u32,
    pub model_id: String,
    pub action: GridAction,
    pub reason: u8,
    pub current_max_rho: f64,
    pub simulated_max_rho: f64,
    pub value: f32,
    pub candidates: Vec<Candidate>,
    pub latency_us: u64,
    pub inference_us: u64,
    pub simulation_us: u64,
}

/// The leading fields of a `Recommendation`, down to its action's `kind`: what the console
/// needs of a recommendation that a newer one supersedes (see `TelemetryHead`; the test
/// `message_heads_decode_from_full_payloads` holds the orders together).
#[derive(Clone, Debug, Default, PartialEq, Deserialize)]
pub struct RecommendationHead {
    pub stamp: Time,
    pub grid_id: String,
    pub telemetry_seq: u64,
    pub step: u32,
    pub model_id: String,
    pub action: ActionKind,
}

/// The first field of a `GridAction`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Deserialize)]
pub struct ActionKind {
    pub kind: u8,
}

impl Recommendation {
    /// This message's `RecommendationHead`.
    pub fn head(&self) -> RecommendationHead {
        RecommendationHead {
            stamp: self.stamp,
            grid_id: self.grid_id.clone(),
            telemetry_seq: self.telemetry_seq,
            step: self.step,
            model_id: self.model_id.clone(),
            action: ActionKind {
                kind: self.action.kind,
            },
        }
    }
}

/// `GridEvent.kind` values.
pub mod event_kind {
    pub const SCENARIO_START: u8 = 0;
    pub const SCENARIO_END: u8 = 1;
    pub const ADVERSARY_TRIP: u8 = 2;
    pub const PROTECTION_TRIP: u8 = 3;
    pub const GAME_OVER: u8 = 4;
    pub const ACTION_APPLIED: u8 = 5;
    pub const ACTION_REJECTED: u8 = 6;

    pub fn name(k: u8) -> &'static str {
        match k {
            SCENARIO_START => "scenario_start",
            SCENARIO_END => "scenario_end",
            ADVERSARY_TRIP => "adversary_trip",
            PROTECTION_TRIP => "protection_trip",
            GAME_OVER => "game_over",
            ACTION_APPLIED => "action_applied",
            ACTION_REJECTED => "action_rejected",
            _ => "unknown",
        }
    }
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct GridEvent {
    pub stamp: Time,
    pub grid_id: String,
    pub kind: u8,
    pub scenario: String,
    pub step: u32,
    pub line: i32,
    pub duration: u32,
    pub detail: String,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct NodeStatus {
    pub stamp: Time,
    pub node: String,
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

/// The `.msg` texts, embedded from `msgs/msg` (the one source of the wire contract).
pub mod definitions {
    pub const GRID_INFO: &str = include_str!("../../msgs/msg/GridInfo.msg");
    pub const GRID_TELEMETRY: &str = include_str!("../../msgs/msg/GridTelemetry.msg");
    pub const GRID_ACTION: &str = include_str!("../../msgs/msg/GridAction.msg");
    pub const CANDIDATE: &str = include_str!("../../msgs/msg/Candidate.msg");
    pub const RECOMMENDATION: &str = include_str!("../../msgs/msg/Recommendation.msg");
    pub const GRID_EVENT: &str = include_str!("../../msgs/msg/GridEvent.msg");
    pub const NODE_STATUS: &str = include_str!("../../msgs/msg/NodeStatus.msg");
    /// `builtin_interfaces/Time`, as ROS 2 defines it.
    pub const TIME: &str = "int32 sec\nuint32 nanosec\n";
}

/// A message type of the contract.
pub trait RosMessage: Serialize + DeserializeOwned + Clone + Send + 'static {
    /// Type name without package, e.g. `GridTelemetry`.
    const NAME: &'static str;
    /// Its `.msg` text.
    const DEFINITION: &'static str;
    /// Custom types it uses, directly or not (in the order the schema lists them).
    const DEPENDENCIES: &'static [(&'static str, &'static str)];

    /// `gridsentry_msgs/msg/Name` (ROS 2, MCAP schema name).
    fn ros_type() -> String {
        format!("{PACKAGE}/msg/{}", Self::NAME)
    }
    /// `gridsentry_msgs::msg::dds_::Name_` (the DDS type name).
    fn dds_type() -> String {
        format!("{PACKAGE}::msg::dds_::{}_", Self::NAME)
    }
    /// The `ros2msg` schema: the type's text, then each dependency after a line of 80 `=` and
    /// `MSG: pkg/Type`.
    fn schema() -> String {
        let mut s = Self::DEFINITION.to_string();
        for (name, text) in Self::DEPENDENCIES {
            if !s.ends_with('\n') {
                s.push('\n');
            }
            s.push_str(&"=".repeat(80));
            s.push('\n');
            s.push_str(&format!("MSG: {name}\n"));
            s.push_str(text);
        }
        s
    }
}

const TIME_DEP: (&str, &str) = ("builtin_interfaces/Time", definitions::TIME);
const ACTION_DEP: (&str, &str) = ("gridsentry_msgs/GridAction", definitions::GRID_ACTION);
const CANDIDATE_DEP: (&str, &str) = ("gridsentry_msgs/Candidate", definitions::CANDIDATE);

impl RosMessage for GridInfo {
    const NAME: &'static str = "GridInfo";
    const DEFINITION: &'static str = definitions::GRID_INFO;
    const DEPENDENCIES: &'static [(&'static str, &'static str)] = &[TIME_DEP];
}
impl RosMessage for GridTelemetry {
    const NAME: &'static str = "GridTelemetry";
    const DEFINITION: &'static str = definitions::GRID_TELEMETRY;
    const DEPENDENCIES: &'static [(&'static str, &'static str)] = &[TIME_DEP];
}
impl RosMessage for GridAction {
    const NAME: &'static str = "GridAction";
    const DEFINITION: &'static str = definitions::GRID_ACTION;
    const DEPENDENCIES: &'static [(&'static str, &'static str)] = &[];
}
impl RosMessage for Candidate {
    const NAME: &'static str = "Candidate";
    const DEFINITION: &'static str = definitions::CANDIDATE;
    const DEPENDENCIES: &'static [(&'static str, &'static str)] = &[ACTION_DEP];
}
impl RosMessage for Recommendation {
    const NAME: &'static str = "Recommendation";
    const DEFINITION: &'static str = definitions::RECOMMENDATION;
    const DEPENDENCIES: &'static [(&'static str, &'static str)] =
        &[TIME_DEP, ACTION_DEP, CANDIDATE_DEP];
}
impl RosMessage for GridEvent {
    const NAME: &'static str = "GridEvent";
    const DEFINITION: &'static str = definitions::GRID_EVENT;
    const DEPENDENCIES: &'static [(&'static str, &'static str)] = &[TIME_DEP];
}
impl RosMessage for NodeStatus {
    const NAME: &'static str = "NodeStatus";
    const DEFINITION: &'static str = definitions::NODE_STATUS;
    const DEPENDENCIES: &'static [(&'static str, &'static str)] = &[TIME_DEP];
}

/// The CDR little-endian encapsulation header (`CDR_LE`, options 0).
pub const CDR_LE_HEADER: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

#[derive(Debug, thiserror::Error)]
pub enum CodecError {
    #[error("payload of {0} bytes is shorter than the 4-byte CDR header")]
    Short(usize),
    #[error(
        "unsupported CDR representation {0:#04x}{1:02x} (expected CDR_LE 0x0001 or CDR_BE 0x0000)"
    )]
    Representation(u8, u8),
    #[error("CDR decoding failed: {0}")]
    Decode(String),
    #[error("CDR encoding failed: {0}")]
    Encode(String),
    /// The recorded schema of the payload's channel does not read as this version's.
    #[error("{0}")]
    Schema(schema::SchemaMismatch),
}

/// Header + CDR body: the serialized payload as DDS carries it.
pub fn to_cdr<M: Serialize>(msg: &M) -> Result<Vec<u8>, CodecError> {
    let mut out = CDR_LE_HEADER.to_vec();
    let body = cdr_encoding::to_vec::<M, byteorder::LittleEndian>(msg)
        .map_err(|e| CodecError::Encode(e.to_string()))?;
    out.extend_from_slice(&body);
    Ok(out)
}

/// Decode a serialized payload (header + body), either byte order.
pub fn from_cdr<M: DeserializeOwned>(bytes: &[u8]) -> Result<M, CodecError> {
    if bytes.len() < 4 {
        return Err(CodecError::Short(bytes.len()));
    }
    let body = &bytes[4..];
    let decoded = match (bytes[0], bytes[1]) {
        (0x00, 0x01) => cdr_encoding::from_bytes::<M, byteorder::LittleEndian>(body),
        (0x00, 0x00) => cdr_encoding::from_bytes::<M, byteorder::BigEndian>(body),
        (a, b) => return Err(CodecError::Representation(a, b)),
    };
    decoded
        .map(|(m, _)| m)
        .map_err(|e| CodecError::Decode(e.to_string()))
}

/// The topics (absolute ROS names; the iceoryx2 service names drop the leading slash).
pub mod topics {
    pub const GRID_INFO: &str = "/gridsentry/grid_info";
    pub const TELEMETRY: &str = "/gridsentry/telemetry";
    pub const RECOMMENDATION: &str = "/gridsentry/recommendation";
    pub const EVENTS: &str = "/gridsentry/events";
    pub const STATUS: &str = "/gridsentry/status";
}

/// Which topic a message travels on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Topic {
    GridInfo,
    Telemetry,
    Recommendation,
    Events,
    Status,
}

impl Topic {
    pub const ALL: [Topic; 5] = [
        Topic::GridInfo,
        Topic::Telemetry,
        Topic::Recommendation,
        Topic::Events,
        Topic::Status,
    ];

    /// Absolute ROS 2 topic name.
    pub fn ros_name(self) -> &'static str {
        match self {
            Topic::GridInfo => topics::GRID_INFO,
            Topic::Telemetry => topics::TELEMETRY,
            Topic::Recommendation => topics::RECOMMENDATION,
            Topic::Events => topics::EVENTS,
            Topic::Status => topics::STATUS,
        }
    }
    /// The last path component (`telemetry`, …).
    pub fn short(self) -> &'static str {
        self.ros_name().rsplit('/').next().unwrap_or_default()
    }
    /// iceoryx2 service name (`gridsentry/telemetry`, …).
    pub fn service_name(self) -> &'static str {
        self.ros_name().trim_start_matches('/')
    }
    pub fn from_ros_name(name: &str) -> Option<Topic> {
        Topic::ALL.into_iter().find(|t| t.ros_name() == name)
    }
    /// ROS 2 type name of what the topic carries.
    pub fn ros_type(self) -> String {
        match self {
            Topic::GridInfo => GridInfo::ros_type(),
            Topic::Telemetry => GridTelemetry::ros_type(),
            Topic::Recommendation => Recommendation::ros_type(),
            Topic::Events => GridEvent::ros_type(),
            Topic::Status => NodeStatus::ros_type(),
        }
    }
    /// `ros2msg` schema of what the topic carries.
    pub fn schema(self) -> String {
        match self {
            Topic::GridInfo => GridInfo::schema(),
            Topic::Telemetry => GridTelemetry::schema(),
            Topic::Recommendation => Recommendation::schema(),
            Topic::Events => GridEvent::schema(),
            Topic::Status => NodeStatus::schema(),
        }
    }
}

/// Any message of the contract, tagged by topic.
#[derive(Clone, Debug, PartialEq)]
pub enum Message {
    GridInfo(GridInfo),
    Telemetry(GridTelemetry),
    Recommendation(Recommendation),
    Event(GridEvent),
    Status(NodeStatus),
}

impl Message {
    pub fn topic(&self) -> Topic {
        match self {
            Message::GridInfo(_) => Topic::GridInfo,
            Message::Telemetry(_) => Topic::Telemetry,
            Message::Recommendation(_) => Topic::Recommendation,
            Message::Event(_) => Topic::Events,
            Message::Status(_) => Topic::Status,
        }
    }
    /// The message's own stamp (its publish time).
    pub fn stamp(&self) -> Time {
        match self {
            Message::GridInfo(m) => m.stamp,
            Message::Telemetry(m) => m.stamp,
            Message::Recommendation(m) => m.stamp,
            Message::Event(m) => m.stamp,
            Message::Status(m) => m.stamp,
        }
    }
    pub fn to_cdr(&self) -> Result<Vec<u8>, CodecError> {
        match self {
            Message::GridInfo(m) => to_cdr(m),
            Message::Telemetry(m) => to_cdr(m),
            Message::Recommendation(m) => to_cdr(m),
            Message::Event(m) => to_cdr(m),
            Message::Status(m) => to_cdr(m),
        }
    }
    pub fn from_cdr(topic: Topic, bytes: &[u8]) -> Result<Message, CodecError> {
        Ok(match topic {
            Topic::GridInfo => Message::GridInfo(from_cdr(bytes)?),
            Topic::Telemetry => Message::Telemetry(from_cdr(bytes)?),
            Topic::Recommendation => Message::Recommendation(from_cdr(bytes)?),
            Topic::Events => Message::Event(from_cdr(bytes)?),
            Topic::Status => Message::Status(from_cdr(bytes)?),
        })
    }
}

/// Who published a sample, as far as its transport can tell. The daemon keeps the sequence
/// state of each source apart (`node::sequence`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Source {
    /// Which transport delivered it (`ros2`, `iceoryx2`).
    pub transport: &'static str,
    /// The publisher's identity on that transport: the unique id of the iceoryx2 publisher port
    /// (from the sample header), the DDS writer GUID (the ROS 2 publisher gid, from the sample
    /// info). `None` where there is none (in-process callers, a replayed log).
    pub publisher: Option<u128>,
}

impl Source {
    /// A sample whose publisher nobody can tell: all such samples share one sequence state.
    pub const UNKNOWN: Source = Source {
        transport: "",
        publisher: None,
    };
}

impl std::fmt::Display for Source {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match (self.transport, self.publisher) {
            ("", None) => write!(f, "an unidentified source"),
            (t, None) => write!(f, "an unidentified {t} publisher"),
            (t, Some(id)) => write!(f, "{t} publisher {id:032x}"),
        }
    }
}
