//! `gridsentry console --log FILE.mcap`: the operator console over a recorded log, with
//! play/pause/step and a time slider (the live console is `--console` on the node commands).

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::Args;

use crate::config::Config;
use crate::console::{self, Console};
use crate::record::{LogReader, read_contract_messages};

#[derive(Args, Debug)]
pub struct ConsoleArgs {
    /// The MCAP log to show.
    #[arg(long)]
    pub log: PathBuf,
    /// Address to serve on (a bare port means 127.0.0.1:PORT).
    #[arg(long, default_value = console::DEFAULT_ADDR)]
    pub addr: String,
    /// Dataset folder whose grid_layout.json places the substations (default: the dataset in
    /// the log's recorded configuration).
    #[arg(long)]
    pub dataset: Option<PathBuf>,
}

pub fn run(args: &ConsoleArgs) -> anyhow::Result<ExitCode> {
    let addr = console::parse_addr(&args.addr)?;
    let log = read_contract_messages(&args.log)?;
    if log.messages.is_empty() {
        anyhow::bail!(
            "{}: no gridsentry messages in this log ({} damaged records skipped, {} undecodable)",
            args.log.display(),
            log.damaged.len(),
            log.undecodable
        );
    }
    let dataset = args.dataset.clone().or_else(|| recorded_dataset(&args.log));
    let messages = log.messages.into_iter().map(|(_, _, m)| m).collect();
    let console = Console::replay(addr, dataset.as_deref(), messages)?;
    eprintln!(
        "gridsentry console: {} at {} (Ctrl-C to stop)",
        args.log.display(),
        console.url()
    );
    if !log.damaged.is_empty() || log.undecodable > 0 {
        eprintln!(
            "note: {} damaged records skipped, {} messages undecodable",
            log.damaged.len(),
            log.undecodable
        );
    }
    console.wait_for_signal();
    Ok(ExitCode::SUCCESS)
}

/// `grid.dataset` of the configuration the recorder stored in the log, when it names a folder
/// that exists here.
fn recorded_dataset(path: &Path) -> Option<PathBuf> {
    let mut reader = LogReader::open(path).ok()?;
    for _ in reader.by_ref().take(64) {}
    let text = reader
        .metadata()
        .iter()
        .find_map(|(_, m)| m.get("config"))?
        .clone();
    let cfg = Config::parse(&text).ok()?;
    cfg.grid.dataset.is_dir().then_some(cfg.grid.dataset)
}
