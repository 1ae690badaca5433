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
}
impl Default for DaemonConfig {
    fn default() -> Self {
        DaemonConfig {
            node_name: "gridsentry_daemon".into(),
            status_period_ms: 1000,
            max_age_ms: 5000,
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

#[derive(Clone, Debug, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IceoryxConfig {
    /// Prefix of the service names (to run several independent setups on one host).
    pub service_prefix: String,
    /// Where subscriptions are served: "auto" (tasks of the node's tokio runtime), "runtime"
    /// (the same, required), or "thread" (a receive thread per transport).
    pub receive: crate::transport::iceoryx::ReceiveMode,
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
    /// the dataset's default (`cli::setup::default_attack_lines`).
    pub attack_lines: Vec<String>,
    /// Apply the daemon's recommendations (closed loop).
    pub closed_loop: bool,
    /// How long to wait for a recommendation before doing nothing (ms).
    pub timeout_ms: u64,
    /// Open-loop pace (steps/s; 0 = as fast as possible).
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
            closed_loop: true,
            timeout_ms: 2000,
            rate_hz: 0.0,
            chronic: String::new(),
            start: 0,
            steps: 864,
            seed: 0,
        }
    }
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

    pub fn validate(&self) -> anyhow::Result<()> {
        if !(1..=64).contains(&self.model.intra_threads) {
            anyhow::bail!(
                "model.intra_threads is {}; it must be between 1 and 64",
                self.model.intra_threads
            );
        }
        let a = &self.agent;
        if a.top_k == 0 {
            anyhow::bail!("agent.top_k must be at least 1");
        }
        for (k, v) in [
            ("agent.safe_rho", a.safe_rho),
            ("agent.greedy_rho", a.greedy_rho),
        ] {
            if !(v.is_finite() && v > 0.0) {
                anyhow::bail!("{k} must be a positive number, got {v}");
            }
        }
        if !(1..=64).contains(&self.transport.runtime_threads) {
            anyhow::bail!(
                "transport.runtime_threads is {}; it must be between 1 and 64",
                self.transport.runtime_threads
            );
        }
        if self.daemon.status_period_ms == 0 {
            anyhow::bail!("daemon.status_period_ms must be at least 1");
        }
        if !(-1..=232).contains(&self.transport.ros2_options.domain_id) {
            anyhow::bail!(
                "transport.ros2_options.domain_id must be -1 (ROS_DOMAIN_ID) or 0..=232, got {}",
                self.transport.ros2_options.domain_id
            );
        }
        if !["paper", "grid2op"].contains(&self.sim.schedule.as_str()) {
            anyhow::bail!(
                "sim.schedule must be \"paper\" or \"grid2op\", got {:?}",
                self.sim.schedule
            );
        }
        let adv = self.sim.adversary.as_str();
        if crate::env::opponent::AdversaryKind::parse(adv).is_err() {
            anyhow::bail!(
                "sim.adversary must be none, random, dataset or a .onnx file, got {adv:?}"
            );
        }
        if self.sim.attack_duration == 0 {
            anyhow::bail!("sim.attack_duration must be at least 1");
        }
        if !(self.sim.rate_hz.is_finite() && self.sim.rate_hz >= 0.0)
            || (self.sim.rate_hz > 0.0
                && std::time::Duration::try_from_secs_f64(1.0 / self.sim.rate_hz).is_err())
        {
            anyhow::bail!(
                "sim.rate_hz must be 0 (as fast as possible) or a positive rate whose period fits a duration, got {}",
                self.sim.rate_hz
            );
        }
        if self.record.enabled && self.record.flush_ms == 0 {
            anyhow::bail!("record.flush_ms must be at least 1");
        }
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
        for threads in ["0", "1000"] {
            let e = Config::parse(&format!("[model]\nintra_threads = {threads}\n"))
                .unwrap_err()
                .to_string();
            assert!(e.contains("model.intra_threads"), "{threads}: {e}");
        }
    }
}
