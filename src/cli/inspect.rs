//! `gridsentry inspect LOG.mcap`: what a log holds — channels, counts, span, attacks, trips,
//! recommendations, game overs — as text, JSON, or one CSV row per message.

use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;

use crate::record;

#[derive(Args, Debug)]
pub struct InspectArgs {
    /// One or more MCAP files (finished or not).
    #[arg(required = true)]
    pub logs: Vec<PathBuf>,
    /// The summary as JSON instead of text.
    #[arg(long)]
    pub json: bool,
    /// One CSV row per message instead of the summary.
    #[arg(long)]
    pub csv: bool,
}

pub fn run(args: &InspectArgs) -> anyhow::Result<ExitCode> {
    if args.csv {
        let mut out = super::Stdout::lock();
        let written = record::write_csv_files(&args.logs, &mut out).and_then(|_| {
            out.flush().map_err(|e| record::RecordError::Io {
                path: "<csv output>".into(),
                op: "writing",
                source: e,
            })
        });
        return match written {
            // `inspect --csv LOG | head`: the reader has what it wanted.
            Err(_) if out.closed() => Ok(ExitCode::SUCCESS),
            Err(e) => Err(e.into()),
            Ok(()) => Ok(ExitCode::SUCCESS),
        };
    }
    let summary = record::summarize_files(&args.logs)?;
    super::emit(&record::print_summary(&summary, args.json));
    Ok(ExitCode::SUCCESS)
}
