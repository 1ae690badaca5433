//! The flags that `gridsentry run` (`run.rs`), `sim` (`sim.rs`), `demo` (`demo.rs`) and `replay`
//! share, and how they override the configuration. The nodes themselves are assembled by
//! `node::assemble`.

use std::path::PathBuf;

use clap::Args;
use serde_json::json;

use crate::config::Config;
use crate::console::{self, Console};
use crate::node::core::{SimCore, SimTotals};
use crate::node::run::EpisodeSpec;

/// Flags shared by the node commands.
#[derive(Args, Debug, Clone)]
pub struct NodeArgs {
    /// Configuration file (default: config/gridsentry.toml when present).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// grid2op dataset folder (default: the config's grid.dataset).
    #[arg(long)]
    pub dataset: Option<PathBuf>,
    /// Protagonist .onnx, or do-nothing / reconnect / greedy.
    #[arg(long)]
    pub model: Option<String>,
    /// Also use ROS 2 (DDS on loopback unless the config says otherwise; ROS_DOMAIN_ID
    /// honoured): see each command's help for what goes over it (default: the config's
    /// transport.ros2).
    #[arg(long)]
    pub ros2: bool,
    /// Do not use iceoryx2.
    #[arg(long)]
    pub no_iceoryx2: bool,
    /// Write the MCAP log into this directory.
    #[arg(long)]
    pub record: Option<PathBuf>,
    /// Do not record.
    #[arg(long)]
    pub no_record: bool,
    /// Prefix of the iceoryx2 service names.
    #[arg(long)]
    pub service_prefix: Option<String>,
    /// Serve the operator console (the grid, attacks and recommendations in a browser) on this
    /// address: 127.0.0.1:8080 when given without one; a bare port means loopback.
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = crate::console::DEFAULT_ADDR)]
    pub console: Option<String>,
}

/// The live console `--console` asks for (bound before the node starts: a taken address is a
/// start-up error), its layout from the configured dataset.
pub(crate) fn live_console(node: &NodeArgs, cfg: &Config) -> anyhow::Result<Option<Console>> {
    let Some(addr) = &node.console else {
        return Ok(None);
    };
    let console = Console::live(console::parse_addr(addr)?, Some(&cfg.grid.dataset))?;
    eprintln!("operator console: {}", console.url());
    Ok(Some(console))
}

/// After the node's work is done: keep serving the last state until SIGINT/SIGTERM.
pub(crate) fn keep_serving(console: Option<Console>) {
    if let Some(c) = console {
        eprintln!(
            "the console keeps showing the last state at {} (Ctrl-C to stop)",
            c.url()
        );
        c.wait_for_signal();
    }
}

/// The scenario flags of `sim` and `demo`. Which scenario plays is chosen by `--chronic` /
/// `--start` (one scenario) or `--episodes` / `--split` (consecutive episodes of the split, each
/// the split's 864-step episode); `--steps` only says after how many steps each one stops.
#[derive(Args, Debug, Clone)]
pub struct SimArgs {
    /// none, random, dataset (the dataset's own opponent) or a learned adversary .onnx
    /// (default: the config's sim.adversary).
    #[arg(long)]
    pub adversary: Option<String>,
    /// Attack schedule: paper or grid2op (default: the config's sim.schedule).
    #[arg(long)]
    pub schedule: Option<String>,
    /// Stop each scenario after this many steps; the scenario itself does not change
    /// (default: the config's sim.steps).
    #[arg(long)]
    pub steps: Option<usize>,
    /// Play this chronic (folder name) from row --start (default: the config's sim.chronic;
    /// empty: the first test-split episode).
    #[arg(long)]
    pub chronic: Option<String>,
    /// First row of the scenario: in --chronic, or rows after the first test-split episode's
    /// start without it (default: the config's sim.start).
    #[arg(long)]
    pub start: Option<usize>,
    /// Seed of the adversary and of each episode (default: the config's sim.seed).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Run this many consecutive episodes of `--split` instead of one scenario.
    #[arg(long)]
    pub episodes: Option<usize>,
    /// The split `--episodes` takes its episodes from (train, validation or test).
    #[arg(long, default_value = "test")]
    pub split: String,
}

/// The node's configuration with the flags applied.
pub(crate) fn load_config(node: &NodeArgs) -> anyhow::Result<Config> {
    let mut cfg = Config::load(node.config.as_deref())?;
    if let Some(d) = &node.dataset {
        cfg.grid.dataset = d.clone();
    }
    if let Some(m) = &node.model {
        cfg.model.path = m.clone();
    }
    if node.ros2 {
        cfg.transport.ros2 = true;
    }
    if node.no_iceoryx2 {
        cfg.transport.iceoryx2 = false;
    }
    if let Some(d) = &node.record {
        cfg.record.enabled = true;
        cfg.record.dir = d.clone();
    }
    if node.no_record {
        cfg.record.enabled = false;
    }
    if let Some(p) = &node.service_prefix {
        cfg.transport.iceoryx2_options.service_prefix = p.clone();
    }
    cfg.validate()?;
    Ok(cfg)
}

pub(crate) fn apply_sim_args(cfg: &mut Config, sim: &SimArgs) -> anyhow::Result<()> {
    if let Some(a) = &sim.adversary {
        cfg.sim.adversary = a.clone();
    }
    if let Some(s) = &sim.schedule {
        cfg.sim.schedule = s.clone();
    }
    if let Some(n) = sim.steps {
        cfg.sim.steps = n;
    }
    if let Some(c) = &sim.chronic {
        cfg.sim.chronic = c.clone();
    }
    if let Some(s) = sim.start {
        cfg.sim.start = s;
    }
    if let Some(s) = sim.seed {
        cfg.sim.seed = s;
    }
    cfg.validate()
}

/// Each episode's chronic (folder name) and start row, as the summaries report them.
pub(crate) fn scenarios_of(sim: &SimCore, episodes: &[EpisodeSpec]) -> Vec<serde_json::Value> {
    episodes
        .iter()
        .map(|e| {
            let name = sim
                .env
                .chronics
                .get(e.chronic)
                .and_then(|p| p.file_name())
                .map_or_else(
                    || e.chronic.to_string(),
                    |f| f.to_string_lossy().into_owned(),
                );
            json!({"chronic": name, "start": e.start})
        })
        .collect()
}

/// "N attacks by the X adversary", or "no adversary".
pub(crate) fn attacks_text(attacks: u64, adversary: &str) -> String {
    if adversary == "none" {
        "no adversary".into()
    } else {
        format!("{attacks} attacks by the {adversary} adversary")
    }
}

/// One summary line of episode `k` of `n`.
pub(crate) fn episode_line(
    k: usize,
    n: usize,
    scenarios: &[serde_json::Value],
    e: &SimTotals,
    adversary: &str,
) -> String {
    let scenario = scenarios.get(k).map_or(String::new(), |s| {
        format!(
            " (chronic {} row {})",
            s["chronic"].as_str().unwrap_or("?"),
            s["start"]
        )
    });
    format!(
        "episode {}/{n}{scenario}: {} of {} steps survived ({}), {}, {} actions applied, reward {:.1}\n",
        k + 1,
        e.steps_survived,
        e.max_steps,
        if e.game_over {
            format!("game over: {}", e.game_over_reason)
        } else {
            "survived".into()
        },
        attacks_text(e.attacks as u64, adversary),
        e.actions_applied,
        e.reward
    )
}

/// The log files written, or "(not recorded)".
pub(crate) fn log_text(files: &[PathBuf]) -> String {
    if files.is_empty() {
        "(not recorded)".into()
    } else {
        files
            .iter()
            .map(|p| p.display().to_string())
            .collect::<Vec<_>>()
            .join(", ")
    }
}
