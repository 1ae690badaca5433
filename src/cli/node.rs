//! The flags that `gridsentry run` (`run.rs`), `sim` (`sim.rs`), `demo` (`demo.rs`) and `replay`
//! share, and how they override the configuration. The nodes themselves are assembled by
//! `node::assemble`.

use std::path::PathBuf;

use clap::Args;

use crate::config::Config;

/// Flags shared by the node commands.
#[derive(Args, Debug, Clone)]
pub struct NodeArgs {
    /// Configuration file (default: config/gridsentry.toml when present).
    #[arg(long)]
    pub config: Option<PathBuf>,
    #[arg(long)]
    pub dataset: Option<PathBuf>,
    /// Protagonist .onnx, or do-nothing / reconnect / greedy.
    #[arg(long)]
    pub model: Option<String>,
    /// Also use ROS 2 (DDS on loopback unless the config says otherwise; ROS_DOMAIN_ID
    /// honoured). In `demo`, iceoryx2 keeps carrying the closed loop and ROS 2 mirrors every
    /// message; add --no-iceoryx2 to run the loop over ROS 2.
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
}

#[derive(Args, Debug, Clone)]
pub struct SimArgs {
    /// none, random or a learned adversary .onnx.
    #[arg(long)]
    pub adversary: Option<String>,
    /// paper or grid2op.
    #[arg(long)]
    pub schedule: Option<String>,
    #[arg(long)]
    pub steps: Option<usize>,
    #[arg(long)]
    pub chronic: Option<String>,
    #[arg(long)]
    pub start: Option<usize>,
    #[arg(long)]
    pub seed: Option<u64>,
    /// Run this many consecutive episodes of `--split` instead of one scenario.
    #[arg(long)]
    pub episodes: Option<usize>,
    /// The split `--episodes` takes its episodes from (train, validation or test).
    #[arg(long, default_value = "test")]
    pub split: String,
}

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
