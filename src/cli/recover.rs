//! `gridsentry recover DIR|FILE`: turns unfinished logs (a recorder killed before it could
//! finish its file) into finished ones that every MCAP reader takes — the recovery a node runs on
//! start in its record directory, without starting a node.

use std::fmt::Write as _;
use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;

use crate::record::{self, DirRecovery, RecoverReport};

#[derive(Args, Debug)]
pub struct RecoverArgs {
    /// A record directory (every unfinished `.mcap` in it is recovered in place, the original kept
    /// as `.mcap.unfinished`; a log that cannot be recovered is moved aside as `.mcap.corrupt`)
    /// or one `.mcap` file (recovered in place, or into --output).
    pub path: PathBuf,
    /// For one file: write the recovered copy here and leave the file as it is.
    #[arg(long, short)]
    pub output: Option<PathBuf>,
    /// The report as one JSON object (recovered, failed, finished, stale_temps_removed).
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: &RecoverArgs) -> anyhow::Result<ExitCode> {
    let result = if args.path.is_dir() {
        if args.output.is_some() {
            anyhow::bail!(
                "--output takes one file; {} is a directory (its logs are recovered in place)",
                args.path.display()
            );
        }
        record::recover_dir(&args.path)?
    } else {
        recover_file(args)?
    };
    if args.json {
        super::emit(&format!("{}\n", serde_json::to_string(&result)?));
    } else {
        super::emit(&describe(&result));
    }
    // Something was recovered, or nothing needed to be: success.
    Ok(
        if result.failed.is_empty() || !result.recovered.is_empty() {
            ExitCode::SUCCESS
        } else {
            ExitCode::from(1)
        },
    )
}

fn recover_file(args: &RecoverArgs) -> anyhow::Result<DirRecovery> {
    let path = &args.path;
    let mut result = DirRecovery::default();
    let report = match &args.output {
        Some(out) => record::recover_to(path, out)?,
        None if record::is_finished(path)? => {
            result.finished = 1;
            return Ok(result);
        }
        None => record::recover_in_place(path)?,
    };
    result.recovered.push(report);
    Ok(result)
}

fn report_line(o: &mut String, r: &RecoverReport) {
    let _ = write!(
        o,
        "recovered {}: {} messages on {} channels",
        r.output.display(),
        r.messages,
        r.channels
    );
    if r.output != r.input {
        let _ = write!(o, " (from {})", r.input.display());
    }
    if r.corrupt_records > 0 {
        let _ = write!(o, "; {} damaged records skipped", r.corrupt_records);
        if r.bytes_skipped > 0 {
            let _ = write!(o, " ({} bytes of damaged framing)", r.bytes_skipped);
        }
    }
    if r.bytes_not_read > 0 {
        let _ = write!(o, "; {} bytes at the cut-off end lost", r.bytes_not_read);
    }
    if let Some(reason) = &r.tail_reason {
        let _ = write!(o, " ({reason})");
    }
    if let Some(kept) = &r.original_kept {
        let _ = write!(o, "; original kept as {}", kept.display());
    }
    o.push('\n');
    for e in &r.errors {
        let _ = writeln!(o, "  damaged: {e}");
    }
}

fn describe(result: &DirRecovery) -> String {
    let mut o = String::new();
    for r in &result.recovered {
        report_line(&mut o, r);
    }
    for f in &result.failed {
        let _ = write!(o, "cannot recover {}: {}", f.path.display(), f.error);
        if let Some(m) = &f.moved_to {
            let _ = write!(o, "; moved aside as {}", m.display());
        }
        o.push('\n');
    }
    if result.stale_temps_removed > 0 {
        let _ = writeln!(
            o,
            "removed {} temporary files of an interrupted recovery",
            result.stale_temps_removed
        );
    }
    let _ = writeln!(
        o,
        "{} recovered, {} already finished, {} could not be recovered",
        result.recovered.len(),
        result.finished,
        result.failed.len()
    );
    o
}
