//! `gridsentry inspect LOG.mcap`: what a log holds — channels, counts, span, attacks, trips,
//! recommendations, game overs — as text, JSON, or one CSV row per message.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;

use crate::record;

#[derive(Args, Debug)]
pub struct InspectArgs {
    /// One or more MCAP files (finished or not).
    #[arg(required = true)]
    pub logs: Vec<PathBuf>,
    #[arg(long)]
    pub json: bool,
    /// One CSV row per message instead of the summary.
    #[arg(long)]
    pub csv: bool,
}

pub fn run(args: &InspectArgs) -> anyhow::Result<ExitCode> {
    if args.csv {
        let stdout = std::io::stdout();
        let mut out = stdout.lock();
        record::write_csv_files(&args.logs, &mut out)?;
        return Ok(ExitCode::SUCCESS);
    }
    let summary = record::summarize_files(&args.logs)?;
    super::emit(&record::print_summary(&summary, args.json));
    Ok(ExitCode::SUCCESS)
}
