//! `gridsentry inspect LOG.mcap`: what a log holds — channels, counts, span, attacks, trips,
//! recommendations, game overs — as text ([`text`]), JSON, or one CSV row per message ([`csv`]).
//! The library summarizes ([`crate::record::summarize_files`]); this command renders.

pub mod csv;
pub mod text;

use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;

use crate::msgs::NodeStatus;
use crate::record::{self, LogSummary};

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

/// A node status's counters, latencies and last error, as the text and the CSV say them.
fn status_text(st: &NodeStatus) -> String {
    let mut s = format!(
        "received {} rejected {} published {} dropped {}, latency p50 {:.0} p99 {:.0} max {:.0} us",
        st.received,
        st.rejected,
        st.published,
        st.dropped,
        st.latency_p50_us,
        st.latency_p99_us,
        st.latency_max_us
    );
    if !st.last_error.is_empty() {
        s.push_str(", last error: ");
        s.push_str(&st.last_error);
    }
    s
}

/// The summary as pretty JSON.
pub fn summary_json(s: &LogSummary) -> String {
    serde_json::to_string_pretty(s).unwrap_or_else(|e| format!("{{\"error\": \"{e}\"}}"))
}

pub fn run(args: &InspectArgs) -> anyhow::Result<ExitCode> {
    if args.csv {
        let mut out = super::Stdout::lock();
        let written = csv::write(&args.logs, &mut out).and_then(|_| {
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
    super::emit(&if args.json {
        summary_json(&summary)
    } else {
        text::summary(&summary)
    });
    Ok(ExitCode::SUCCESS)
}
