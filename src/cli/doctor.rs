//! `gridsentry doctor`: what this installation will use — the configuration, the ONNX Runtime
//! library and its version, the shipped models and whether they fit the grid, the transports
//! (iceoryx2 shared memory, ROS 2 domain), the recorder's directory, how decisions simulate.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;

use crate::config::Config;
use crate::node::setup;

#[derive(Args, Debug)]
pub struct DoctorArgs {
    /// Configuration file (default: config/gridsentry.toml when present).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Also print the full effective configuration.
    #[arg(long)]
    pub show_config: bool,
}

fn line(ok: bool, what: &str, detail: String) -> bool {
    println!("[{}] {what}: {detail}", if ok { " ok " } else { "FAIL" });
    ok
}

pub fn run(args: &DoctorArgs) -> anyhow::Result<ExitCode> {
    let mut all = true;
    let cfg = match Config::load(args.config.as_deref()) {
        Ok(c) => {
            line(
                true,
                "config",
                args.config
                    .as_ref()
                    .map_or("config/gridsentry.toml (or defaults)".into(), |p| {
                        p.display().to_string()
                    }),
            );
            c
        }
        Err(e) => {
            line(false, "config", format!("{e:#}"));
            return Ok(ExitCode::from(1));
        }
    };
    let runtime = setup::onnx_runtime(&cfg);
    match crate::policy::onnx::runtime(runtime.as_deref()) {
        Ok((_, path)) => {
            line(
                true,
                "ONNX Runtime",
                format!(
                    "{} (ort load-dynamic, CPU execution provider)",
                    path.display()
                ),
            );
        }
        Err(e) => all &= line(false, "ONNX Runtime", e.to_string()),
    }
    let env = match setup::load_env(&cfg.grid.dataset) {
        Ok((env, grid)) => {
            line(
                true,
                "grid",
                format!(
                    "{} ({} lines, {} chronics)",
                    grid,
                    env.layout.n_line,
                    env.chronics.len()
                ),
            );
            Some((env, grid))
        }
        Err(e) => {
            all &= line(
                false,
                "grid",
                format!("{}: {e:#}", cfg.grid.dataset.display()),
            );
            None
        }
    };
    if let Some((env, grid)) = &env {
        let mut models: Vec<String> = vec![cfg.model.path.clone()];
        if let Ok(dir) = std::fs::read_dir("models") {
            let mut found: Vec<String> = dir
                .filter_map(|e| e.ok())
                .map(|e| e.path())
                .filter(|p| p.extension().is_some_and(|x| x == "onnx"))
                .map(|p| p.display().to_string())
                .collect();
            found.sort();
            for f in found {
                if !models.contains(&f) {
                    models.push(f);
                }
            }
        }
        for m in models {
            if ["do-nothing", "reconnect", "greedy"].contains(&m.as_str()) {
                line(true, "model", format!("{m} (baseline agent)"));
                continue;
            }
            let table = setup::action_table(env)?;
            let kind = crate::policy::OnnxModel::load(std::path::Path::new(&m), runtime.as_deref())
                .map(|model| {
                    model
                        .meta("gridsentry.kind")
                        .unwrap_or("protagonist")
                        .to_string()
                });
            match kind {
                // A memory sidecar is checked when its model loads (the model's line below).
                Ok(k) if k == "memory" => {}
                Ok(k) if k == "adversary" => {
                    let spec = crate::env::encoding::spec_for(grid, &env.layout, &env.gens);
                    let checked = setup::attack_lines(env, &cfg.grid.dataset, None)
                        .map_err(|e| e.to_string())
                        .and_then(|lines| {
                            crate::policy::adversary::LearnedAdversary::load(
                                std::path::Path::new(&m),
                                spec,
                                lines,
                                runtime.as_deref(),
                            )
                            .map_err(|e| e.to_string())
                        });
                    match checked {
                        Ok(_) => {
                            line(
                                true,
                                "model",
                                format!("{m}: learned adversary over the default attackable lines"),
                            );
                        }
                        Err(e) => all &= line(false, "model", e),
                    }
                }
                Ok(_) => match crate::policy::agent::Agent::load_model(
                    std::path::Path::new(&m),
                    env,
                    grid,
                    &table,
                    runtime.as_deref(),
                ) {
                    Ok(p) => {
                        line(
                            true,
                            "model",
                            format!(
                                "{m}: {} ({})",
                                p.model_id,
                                match (p.is_history(), p.has_sidecar()) {
                                    (true, true) => "GTrXL history, memory sidecar checked",
                                    (true, false) => "GTrXL history, no memory sidecar",
                                    _ => "feed-forward",
                                }
                            ),
                        );
                    }
                    Err(e) => all &= line(false, "model", e.to_string()),
                },
                Err(e) => all &= line(false, "model", e.to_string()),
            }
        }
    }
    let shm = std::path::Path::new("/dev/shm");
    all &= line(
        shm.is_dir(),
        "iceoryx2",
        format!(
            "shared memory in /dev/shm ({}), transport {}",
            if shm.is_dir() { "present" } else { "missing" },
            if cfg.transport.iceoryx2 {
                "enabled"
            } else {
                "disabled"
            }
        ),
    );
    let domain = match cfg.transport.ros2_options.domain_id {
        -1 => crate::transport::ros2::domain_from_env().map(|d| format!("{d} (ROS_DOMAIN_ID)")),
        d => Ok(format!("{d} (config)")),
    };
    match domain {
        Ok(d) => {
            line(
                true,
                "ROS 2",
                format!(
                    "ros2-client (RustDDS), domain {d}, {}, transport {}",
                    if cfg.transport.ros2_options.loopback_only {
                        "loopback only"
                    } else {
                        "all interfaces"
                    },
                    if cfg.transport.ros2 {
                        "enabled"
                    } else {
                        "disabled"
                    }
                ),
            );
        }
        Err(e) => all &= line(false, "ROS 2", e.to_string()),
    }
    line(
        true,
        "recorder",
        if cfg.record.enabled {
            format!("MCAP into {}", cfg.record.dir.display())
        } else {
            "disabled".into()
        },
    );
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    line(
        true,
        "decisions",
        format!(
            "top-{} candidates simulated, speculation worker {} ({cores} core{})",
            cfg.agent.top_k,
            match (cfg.agent.parallel_simulation, cores > 1) {
                (true, true) => "on",
                (true, false) => "off: one core",
                (false, _) => "off (agent.parallel_simulation = false)",
            },
            if cores == 1 { "" } else { "s" }
        ),
    );
    if args.show_config {
        println!("{}", cfg.to_toml());
    }
    Ok(if all {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}
