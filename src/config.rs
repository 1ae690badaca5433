//! The configuration file (`config/gridsentry.toml`): every setting of the daemon, the
//! simulator, the transports and the recorder, with its default. Unknown keys and invalid values
//! are errors that name the key; a missing file means the defaults.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::policy::agent::AgentOptions;

#[derive(Clone, Debug, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    pub grid: GridConfig,
    pub model: ModelConfig,
    pub agent: AgentOptions,
    pub daemon: DaemonConfig,
    pub transport: TransportConfig,
    pub record: RecordConfig,
    pub sim: SimConfig,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GridConfig {
    /// grid2op dataset folder (grid, chronics).
    pub dataset: PathBuf,
}
impl Default for GridConfig {
    fn default() -> Self {
        GridConfig {
            dataset: PathBuf::from("data/rte_case14_realistic"),
        }
    }
}

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ModelConfig {
    /// Protagonist ONNX model; "do-nothing", "reconnect" or "greedy" for a baseline agent.
    pub path: String,
    /// libonnxruntime.so; empty = ORT_DYLIB_PATH, then the project's .venv.
    pub onnxruntime: String,
    /// ONNX Runtime intra-op threads per session (1 = the inference on the decision thread).
    pub intra_threads: usize,
    /// Whether those threads spin while they wait for work (ONNX Runtime's default, true).
    pub intra_spinning: bool,
}
impl Default for ModelConfig {
    fn default() -> Self {
        ModelConfig {
            path: "models/adv_tppo_small.int8.onnx".into(),
            onnxruntime: String::new(),
            intra_threads: 1,
            intra_spinning: true,
        }
    }
}

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DaemonConfig {
    pub node_name: String,
    pub status_period_ms: u64,
    /// Telemetry stamped longer ago than this is rejected as stale (0 = no limit).
    pub max_age_ms: u64,
    /// Telemetry stamped further ahead of the daemon's clock than this is rejected
    /// (`future_stamp`; 0 = no limit).
    pub max_future_ms: u64,
    /// Largest forward step of the telemetry sequence number accepted (`seq_jump` beyond it;
    /// 0 = any). The sequence contract is in `node::core`.
    pub seq_window: u64,
    /// This many consecutive consistent `seq_jump` snapshots resynchronise the sequence.
    pub seq_resync: u32,
    /// Telemetry snapshots waiting for a decision at most; when more arrive, the oldest are
    /// dropped (`superseded`), so a fresh snapshot is never behind a backlog.
    pub input_queue: usize,
    /// Physical plausibility checks of every snapshot.
    pub plausibility: crate::node::plausibility::Plausibility,
    /// `SCHED_FIFO` priority of `run`'s and `demo`'s threads (1–99), so that no other process on the
    /// machine takes a core from a decision; the console and the recorder step down below
    /// (`realtime`). 0: the ordinary scheduler.
    pub realtime_priority: u32,
}
impl Default for DaemonConfig {
    fn default() -> Self {
        DaemonConfig {
            node_name: "gridsentry_daemon".into(),
            status_period_ms: 1000,
            max_age_ms: 5000,
            max_future_ms: 5000,
            seq_window: 1_000_000,
            seq_resync: 3,
            input_queue: 4,
            plausibility: Default::default(),
            realtime_priority: 0,
        }
    }
}

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TransportConfig {
    pub iceoryx2: bool,
    pub ros2: bool,
    pub ros2_options: Ros2Config,
    pub iceoryx2_options: IceoryxConfig,
    /// Worker threads of the node's tokio runtime (`run`, `sim`, `demo`, `replay`): the node
    /// loops, the transports' receive tasks and timers. The decision itself runs on one of them;
    /// the speculation worker and ONNX Runtime's extra threads are threads of their own.
    pub runtime_threads: usize,
}
impl Default for TransportConfig {
    fn default() -> Self {
        TransportConfig {
            runtime_threads: 1,
            iceoryx2: true,
            ros2: false,
            ros2_options: Ros2Config::default(),
            iceoryx2_options: IceoryxConfig::default(),
        }
    }
}

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Ros2Config {
    /// DDS domain; -1 = the ROS_DOMAIN_ID environment variable (else 0).
    pub domain_id: i32,
    /// Bind DDS to 127.0.0.1 only (no multicast on other interfaces). Set false for a real network.
    pub loopback_only: bool,
}
impl Default for Ros2Config {
    fn default() -> Self {
        Ros2Config {
            domain_id: -1,
            loopback_only: true,
        }
    }
}

/// How an iceoryx2 transport waits for its subscribers' samples (`transport::iceoryx`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ReceiveMode {
    /// `Runtime` when `start` is called inside a tokio runtime, else `Thread`.
    #[default]
    Auto,
    /// One std thread waits on all listeners in an iceoryx2 WaitSet and forwards into the channel
    /// (two thread wake-ups per sample: the receive thread, then the task reading the channel).
    Thread,
    /// One task per subscriber in the current tokio runtime, its listener's socket registered with
    /// the runtime's reactor (`AsyncFd`), plus one housekeeping task: a sample wakes the runtime
    /// directly, and the task reading the channel usually runs right after on the same thread.
    Runtime,
}

#[derive(Clone, Debug, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IceoryxConfig {
    /// Prefix of the service names (to run several independent setups on one host).
    pub service_prefix: String,
    /// Where subscriptions are served: "auto" (tasks of the node's tokio runtime), "runtime"
    /// (the same, required), or "thread" (a receive thread per transport). Read by every build
    /// (the same files load with or without feature `daemon`); used by the transports.
    pub receive: ReceiveMode,
    /// iceoryx2 root path (node and service files); "" = iceoryx2's own config (by default the
    /// shared /tmp/iceoryx2/). Any other path must be private: created 0700, refused if other
    /// users can reach it (docs/DEPLOYMENT.md).
    pub root_path: String,
    /// iceoryx2 file prefix (shared-memory names in /dev/shm); "" = iceoryx2's own config.
    pub file_prefix: String,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RecordConfig {
    pub enabled: bool,
    pub dir: PathBuf,
    /// Flush (close the current chunk) at least this often: the crash-loss window.
    pub flush_ms: u64,
    /// Start a new file past this size (MiB; 0 = never).
    pub rotate_mib: u64,
    /// Start a new file after this long (s; 0 = never).
    pub rotate_s: u64,
}
impl Default for RecordConfig {
    fn default() -> Self {
        RecordConfig {
            enabled: true,
            dir: PathBuf::from("logs"),
            flush_ms: 1000,
            rotate_mib: 256,
            rotate_s: 0,
        }
    }
}

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimConfig {
    pub node_name: String,
    /// "none", "random", "dataset" (the dataset's own opponent) or a learned adversary's .onnx.
    pub adversary: String,
    /// "paper" (first attack after 20 steps, then every 20) or "grid2op" (budget/cooldown).
    pub schedule: String,
    pub attack_duration: usize,
    /// Attackable lines by name (a learned adversary must have been trained on this list); empty:
    /// the dataset's default (`node::setup::default_attack_lines`).
    pub attack_lines: Vec<String>,
    /// `sim` applies the daemon's recommendations (closed loop; `--closed-loop` / `--open-loop`
    /// override it); `demo` always does.
    pub closed_loop: bool,
    /// How long to wait for a recommendation before doing nothing (ms).
    pub timeout_ms: u64,
    /// `sim`'s pace in either loop (steps/s; 0 = as fast as possible; `demo` takes `--rate`).
    pub rate_hz: f64,
    /// Scenario (chronic folder name); empty = the first test-split scenario.
    pub chronic: String,
    pub start: usize,
    pub steps: usize,
    pub seed: u64,
}
impl Default for SimConfig {
    fn default() -> Self {
        SimConfig {
            node_name: "gridsentry_sim".into(),
            adversary: "random".into(),
            schedule: "paper".into(),
            attack_duration: 10,
            attack_lines: Vec::new(),
            closed_loop: false,
            timeout_ms: 2000,
            rate_hz: 0.0,
            chronic: String::new(),
            start: 0,
            steps: 864,
            seed: 0,
        }
    }
}

/// Largest `agent.top_k`: candidates simulated per decision (the daemon also refuses more
/// than its action table holds).
pub const MAX_TOP_K: usize = 1024;

/// Largest `agent.planner.max_simulations`: simulations one decision may ask for.
pub const MAX_PLANNER_SIMULATIONS: usize = 1_000_000;

/// Largest `agent.planner.max_ms`: the time one decision's search may take.
pub const MAX_PLANNER_MS: u64 = 60_000;
/// Upper bound on `agent.planner.ramp_margin_mw` (a whole large grid's ramp capacity per step).
pub const MAX_RAMP_MARGIN_MW: f64 = 10_000.0;

/// Highest `daemon.realtime_priority`: the highest `SCHED_FIFO` priority Linux accepts.
pub const MAX_REALTIME_PRIORITY: u32 = 99;

/// Largest `agent.planner.lookahead_depth`: steps the planner's look-ahead follows.
pub const MAX_LOOKAHEAD_DEPTH: usize = 6;

/// Largest `agent.planner.beam_width`: candidates (and paths per candidate) the look-ahead keeps.
pub const MAX_BEAM_WIDTH: usize = 16;

/// `key` within `lo..=hi`, or an error naming the key and the range.
fn in_range<T: PartialOrd + std::fmt::Display>(
    key: &str,
    v: T,
    lo: T,
    hi: T,
) -> anyhow::Result<()> {
    if v < lo || v > hi {
        anyhow::bail!("{key} is {v}; it must be between {lo} and {hi}");
    }
    Ok(())
}

/// A node name both transports accept (ROS 2's rule): letters, digits and underscores, not
/// starting with a digit, at most 255 characters.
fn node_name(key: &str, name: &str) -> anyhow::Result<()> {
    let ok = !name.is_empty()
        && name.len() <= 255
        && name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
        && !name.starts_with(|c: char| c.is_ascii_digit());
    if !ok {
        anyhow::bail!(
            "{key} is {name:?}; it must be 1 to 255 letters, digits or underscores, not starting with a digit"
        );
    }
    Ok(())
}

impl Config {
    /// Read `path`; `None` or a missing default file gives the defaults.
    pub fn load(path: Option<&Path>) -> anyhow::Result<Config> {
        let (path, required) = match path {
            Some(p) => (p.to_path_buf(), true),
            None => (PathBuf::from("config/gridsentry.toml"), false),
        };
        if !path.is_file() {
            if required {
                anyhow::bail!("{}: no such config file", path.display());
            }
            return Ok(Config::default());
        }
        let text = std::fs::read_to_string(&path)
            .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
        Config::parse(&text).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))
    }

    pub fn parse(text: &str) -> anyhow::Result<Config> {
        let cfg: Config = toml::from_str(text).map_err(|e| anyhow::anyhow!("{e}"))?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// Check every value's range, naming the key and what it accepts (called wherever a
    /// configuration is loaded or a flag changed it).
    pub fn validate(&self) -> anyhow::Result<()> {
        let path_set = |key: &str, p: &Path| {
            if p.as_os_str().is_empty() {
                anyhow::bail!("{key} is empty; it must name a path");
            }
            Ok(())
        };
        path_set("grid.dataset", &self.grid.dataset)?;
        if self.model.path.is_empty() {
            anyhow::bail!(
                "model.path is empty; it must name an .onnx model or do-nothing, reconnect or greedy"
            );
        }
        in_range("model.intra_threads", self.model.intra_threads, 1, 64)?;
        let a = &self.agent;
        in_range("agent.top_k", a.top_k, 1, MAX_TOP_K)?;
        for (k, v) in [
            ("agent.safe_rho", a.safe_rho),
            ("agent.greedy_rho", a.greedy_rho),
        ] {
            if !(v.is_finite() && v > 0.0 && v <= 10.0) {
                anyhow::bail!("{k} must be a max rho above 0 and at most 10, got {v}");
            }
        }
        let pl = &a.planner;
        if !(pl.critical_rho.is_finite() && pl.critical_rho > 0.0 && pl.critical_rho <= 10.0) {
            anyhow::bail!(
                "agent.planner.critical_rho must be a max rho above 0 and at most 10, got {}",
                pl.critical_rho
            );
        }
        if !(pl.preventive_margin.is_finite() && (0.0..=1.0).contains(&pl.preventive_margin)) {
            anyhow::bail!(
                "agent.planner.preventive_margin must be a rho difference between 0 and 1, got {}",
                pl.preventive_margin
            );
        }
        if !(pl.ramp_margin_mw.is_finite()
            && (0.0..=MAX_RAMP_MARGIN_MW).contains(&pl.ramp_margin_mw))
        {
            anyhow::bail!(
                "agent.planner.ramp_margin_mw must be MW between 0 and {MAX_RAMP_MARGIN_MW}, got {}",
                pl.ramp_margin_mw
            );
        }
        in_range(
            "agent.planner.max_simulations",
            pl.max_simulations,
            1,
            MAX_PLANNER_SIMULATIONS,
        )?;
        in_range("agent.planner.max_ms", pl.max_ms, 1, MAX_PLANNER_MS)?;
        in_range(
            "agent.planner.lookahead_depth",
            pl.lookahead_depth,
            1,
            MAX_LOOKAHEAD_DEPTH,
        )?;
        in_range("agent.planner.beam_width", pl.beam_width, 1, MAX_BEAM_WIDTH)?;
        let d = &self.daemon;
        node_name("daemon.node_name", &d.node_name)?;
        in_range("daemon.status_period_ms", d.status_period_ms, 1, 3_600_000)?;
        in_range("daemon.max_age_ms", d.max_age_ms, 0, 86_400_000)?;
        in_range("daemon.max_future_ms", d.max_future_ms, 0, 86_400_000)?;
        in_range("daemon.seq_resync", d.seq_resync, 2, 1000)?;
        in_range("daemon.input_queue", d.input_queue, 1, 1024)?;
        in_range(
            "daemon.realtime_priority",
            d.realtime_priority,
            0,
            MAX_REALTIME_PRIORITY,
        )?;
        let p = &d.plausibility;
        for (k, v, hi) in [
            ("daemon.plausibility.flow_tolerance", p.flow_tolerance, 1.0),
            (
                "daemon.plausibility.flow_tolerance_mva",
                p.flow_tolerance_mva,
                1e6,
            ),
            (
                "daemon.plausibility.disconnected_tolerance",
                p.disconnected_tolerance,
                1e6,
            ),
            (
                "daemon.plausibility.balance_tolerance",
                p.balance_tolerance,
                1.0,
            ),
            (
                "daemon.plausibility.balance_tolerance_mw",
                p.balance_tolerance_mw,
                1e6,
            ),
        ] {
            if !(v.is_finite() && (0.0..=hi).contains(&v)) {
                anyhow::bail!("{k} must be between 0 and {hi}, got {v}");
            }
        }
        if !(p.voltage_min_pu.is_finite() && p.voltage_min_pu > 0.0 && p.voltage_min_pu < 1.0) {
            anyhow::bail!(
                "daemon.plausibility.voltage_min_pu must be above 0 and below 1 (per unit of the nominal voltage), got {}",
                p.voltage_min_pu
            );
        }
        if !(p.voltage_max_pu.is_finite() && p.voltage_max_pu > 1.0 && p.voltage_max_pu <= 10.0) {
            anyhow::bail!(
                "daemon.plausibility.voltage_max_pu must be above 1 and at most 10 (per unit of the nominal voltage), got {}",
                p.voltage_max_pu
            );
        }
        in_range(
            "transport.runtime_threads",
            self.transport.runtime_threads,
            1,
            64,
        )?;
        if !(-1..=232).contains(&self.transport.ros2_options.domain_id) {
            anyhow::bail!(
                "transport.ros2_options.domain_id must be -1 (ROS_DOMAIN_ID) or 0..=232, got {}",
                self.transport.ros2_options.domain_id
            );
        }
        let r = &self.record;
        if r.enabled {
            path_set("record.dir", &r.dir)?;
            in_range("record.flush_ms", r.flush_ms, 1, 3_600_000)?;
        }
        // rotate_mib is shifted into bytes: bounded so that cannot overflow.
        in_range("record.rotate_mib", r.rotate_mib, 0, 1 << 30)?;
        in_range("record.rotate_s", r.rotate_s, 0, 365 * 86_400)?;
        let sim = &self.sim;
        node_name("sim.node_name", &sim.node_name)?;
        if !["paper", "grid2op"].contains(&sim.schedule.as_str()) {
            anyhow::bail!(
                "sim.schedule must be \"paper\" or \"grid2op\", got {:?}",
                sim.schedule
            );
        }
        let adv = sim.adversary.as_str();
        if crate::env::opponent::AdversaryKind::parse(adv).is_err() {
            anyhow::bail!(
                "sim.adversary must be none, random, dataset or a .onnx file, got {adv:?}"
            );
        }
        in_range("sim.attack_duration", sim.attack_duration, 1, 100_000)?;
        if let Some(k) = sim.attack_lines.iter().position(|l| l.is_empty()) {
            anyhow::bail!("sim.attack_lines[{k}] is empty; it must name a line of the grid");
        }
        in_range("sim.timeout_ms", sim.timeout_ms, 1, 3_600_000)?;
        if !(sim.rate_hz.is_finite() && sim.rate_hz >= 0.0)
            || (sim.rate_hz > 0.0
                && std::time::Duration::try_from_secs_f64(1.0 / sim.rate_hz).is_err())
        {
            anyhow::bail!(
                "sim.rate_hz must be 0 (as fast as possible) or a positive rate whose period fits a duration, got {}",
                sim.rate_hz
            );
        }
        in_range("sim.steps", sim.steps, 1, 100_000_000)?;
        Ok(())
    }

    /// The full configuration as TOML (what `doctor --config` prints).
    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(self).unwrap_or_default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shipped_file_is_the_defaults() {
        let text = include_str!("../config/gridsentry.toml");
        let cfg = Config::parse(text).expect("config/gridsentry.toml parses");
        assert_eq!(cfg.to_toml(), Config::default().to_toml());
    }

    #[test]
    fn bad_configs_name_the_key() {
        let e = Config::parse("[agent]\ntop_k = 0\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("agent.top_k"), "{e}");
        let e = Config::parse("[agent]\ntopk = 3\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("topk"), "{e}");
        let e = Config::parse("[sim]\nschedule = \"weekly\"\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("sim.schedule"), "{e}");
        let e = Config::parse("[agent]\nsafe_rho = \"high\"\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("safe_rho"), "{e}");
        // a rate whose period does not fit a Duration used to panic the simulator's pacing
        for rate in ["1e-30", "-1.0"] {
            let e = Config::parse(&format!("[sim]\nrate_hz = {rate}\n"))
                .unwrap_err()
                .to_string();
            assert!(e.contains("sim.rate_hz"), "{rate}: {e}");
        }
        assert!(Config::parse("[sim]\nrate_hz = 250.0\n").is_ok());
        for (text, key) in [
            ("[sim]\ntimeout_ms = 0\n", "sim.timeout_ms"),
            ("[sim]\nsteps = 0\n", "sim.steps"),
            ("[sim]\nnode_name = \"\"\n", "sim.node_name"),
            ("[sim]\nattack_duration = 0\n", "sim.attack_duration"),
            (
                "[sim]\nattack_lines = [\"1_3_3\", \"\"]\n",
                "sim.attack_lines[1]",
            ),
            ("[agent]\ntop_k = 100000\n", "agent.top_k"),
            ("[agent]\nsafe_rho = 0.0\n", "agent.safe_rho"),
            ("[agent]\ngreedy_rho = 1e9\n", "agent.greedy_rho"),
            (
                "[agent.planner]\ncritical_rho = 0.0\n",
                "agent.planner.critical_rho",
            ),
            (
                "[agent.planner]\ncritical_rho = nan\n",
                "agent.planner.critical_rho",
            ),
            (
                "[agent.planner]\ncritical_rho = 11.0\n",
                "agent.planner.critical_rho",
            ),
            (
                "[agent.planner]\npreventive_margin = -0.01\n",
                "agent.planner.preventive_margin",
            ),
            (
                "[agent.planner]\npreventive_margin = 1.5\n",
                "agent.planner.preventive_margin",
            ),
            (
                "[agent.planner]\nramp_margin_mw = -1.0\n",
                "agent.planner.ramp_margin_mw",
            ),
            (
                "[agent.planner]\nramp_margin_mw = inf\n",
                "agent.planner.ramp_margin_mw",
            ),
            (
                "[agent.planner]\nramp_margin_mw = nan\n",
                "agent.planner.ramp_margin_mw",
            ),
            (
                "[agent.planner]\nramp_margin_mw = 10000.5\n",
                "agent.planner.ramp_margin_mw",
            ),
            (
                "[agent.planner]\nmax_simulations = 0\n",
                "agent.planner.max_simulations",
            ),
            (
                "[agent.planner]\nmax_simulations = 1000001\n",
                "agent.planner.max_simulations",
            ),
            ("[agent.planner]\nmax_ms = 0\n", "agent.planner.max_ms"),
            ("[agent.planner]\nmax_ms = 60001\n", "agent.planner.max_ms"),
            (
                "[agent.planner]\nlookahead_depth = 0\n",
                "agent.planner.lookahead_depth",
            ),
            (
                "[agent.planner]\nlookahead_depth = 7\n",
                "agent.planner.lookahead_depth",
            ),
            (
                "[agent.planner]\nbeam_width = 0\n",
                "agent.planner.beam_width",
            ),
            (
                "[agent.planner]\nbeam_width = 17\n",
                "agent.planner.beam_width",
            ),
            ("[agent.planner]\nbeam = 3\n", "beam"),
            ("[agent.planner]\nmax_sims = 10\n", "max_sims"),
            ("[daemon]\nnode_name = \"\"\n", "daemon.node_name"),
            ("[daemon]\nnode_name = \"has space\"\n", "daemon.node_name"),
            ("[daemon]\nnode_name = \"9lives\"\n", "daemon.node_name"),
            (
                "[daemon]\nstatus_period_ms = 0\n",
                "daemon.status_period_ms",
            ),
            ("[daemon]\nmax_age_ms = 100000000000\n", "daemon.max_age_ms"),
            (
                "[daemon]\nmax_future_ms = 100000000000\n",
                "daemon.max_future_ms",
            ),
            ("[daemon]\nseq_resync = 1\n", "daemon.seq_resync"),
            ("[daemon]\ninput_queue = 0\n", "daemon.input_queue"),
            ("[daemon]\ninput_queue = 5000\n", "daemon.input_queue"),
            (
                "[daemon]\nrealtime_priority = 100\n",
                "daemon.realtime_priority",
            ),
            (
                "[daemon.plausibility]\nflow_tolerance = -0.1\n",
                "daemon.plausibility.flow_tolerance",
            ),
            (
                "[daemon.plausibility]\nflow_tolerance_mva = nan\n",
                "daemon.plausibility.flow_tolerance_mva",
            ),
            (
                "[daemon.plausibility]\ndisconnected_tolerance = inf\n",
                "daemon.plausibility.disconnected_tolerance",
            ),
            (
                "[daemon.plausibility]\nvoltage_min_pu = 0.0\n",
                "daemon.plausibility.voltage_min_pu",
            ),
            (
                "[daemon.plausibility]\nvoltage_max_pu = 0.9\n",
                "daemon.plausibility.voltage_max_pu",
            ),
            (
                "[daemon.plausibility]\nbalance_tolerance = 2.0\n",
                "daemon.plausibility.balance_tolerance",
            ),
            (
                "[daemon.plausibility]\nbalance_tolerance_mw = -1.0\n",
                "daemon.plausibility.balance_tolerance_mw",
            ),
            ("[grid]\ndataset = \"\"\n", "grid.dataset"),
            ("[model]\npath = \"\"\n", "model.path"),
            ("[record]\ndir = \"\"\n", "record.dir"),
            ("[record]\nflush_ms = 0\n", "record.flush_ms"),
            (
                "[record]\nrotate_mib = 18446744073709551615\n",
                "record.rotate_mib",
            ),
            ("[record]\nrotate_s = 100000000000\n", "record.rotate_s"),
            (
                "[transport]\nruntime_threads = 0\n",
                "transport.runtime_threads",
            ),
            (
                "[transport.ros2_options]\ndomain_id = 300\n",
                "transport.ros2_options.domain_id",
            ),
        ] {
            let e = Config::parse(text).unwrap_err().to_string();
            assert!(e.contains(key), "{text:?}: {e}");
        }
        // 0 keeps meaning "no limit" / "never" where the file says so.
        let ok = "[daemon]\nmax_age_ms = 0\nmax_future_ms = 0\nseq_window = 0\n\
                  [record]\nrotate_mib = 0\nrotate_s = 0\n[sim]\nrate_hz = 0.0\n";
        assert!(Config::parse(ok).is_ok());
        // The planner's bounds themselves are accepted.
        let bounds = "[agent.planner]\nenabled = true\ncritical_rho = 10.0\npreventive_margin = 0.0\n\
                      max_simulations = 1000000\nmax_ms = 1\nlookahead_depth = 6\nbeam_width = 16\n\
                      ramp_margin_mw = 10000.0\n";
        assert!(Config::parse(bounds).is_ok());
        let bounds = "[agent.planner]\ncritical_rho = 1e-9\npreventive_margin = 1.0\n\
                      max_simulations = 1\nmax_ms = 60000\nlookahead_depth = 1\nbeam_width = 1\n";
        assert!(Config::parse(bounds).is_ok());
        for threads in ["0", "1000"] {
            let e = Config::parse(&format!("[model]\nintra_threads = {threads}\n"))
                .unwrap_err()
                .to_string();
            assert!(e.contains("model.intra_threads"), "{threads}: {e}");
        }
    }
}
