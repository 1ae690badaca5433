//! `gridsentry scenarios`: the dataset's episodes (chronic, start row, length) and their fixed
//! train / validation / test split (`env::split`).

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, bail};

use crate::env::generator::{self, GeneratorOptions};
use crate::env::split::{self, Split};
use crate::grid::grid2op;

#[derive(clap::Args)]
pub struct ScenariosArgs {
    /// grid2op dataset folder.
    #[arg(long, default_value = "data/rte_case14_realistic")]
    dataset: PathBuf,
    /// Episode length in steps (the paper: 864 = 3 days at 5 minutes).
    #[arg(long, default_value_t = 864)]
    length: usize,
    /// Only this split: train, validation or test.
    #[arg(long)]
    split: Option<String>,
    /// The episodes as one JSON array.
    #[arg(long)]
    json: bool,
    /// Generate this many new scenarios (of --length steps) into --out instead of listing.
    #[arg(long, value_name = "COUNT")]
    generate: Option<usize>,
    /// Output dataset folder for --generate.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Seed of --generate (the same seed gives the same scenarios).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Leave out chronics that cannot give episodes (a table missing, unreadable or without
    /// rows), listing each on stderr, instead of refusing the dataset; the split then changes.
    #[arg(long)]
    skip_bad_chronics: bool,
    /// No progress indicator on stderr.
    #[arg(long)]
    quiet: bool,
}

pub fn run(args: &ScenariosArgs) -> anyhow::Result<ExitCode> {
    let ds = grid2op::load(&args.dataset)?;
    if let Some(count) = args.generate {
        let Some(out) = &args.out else {
            bail!("--generate needs --out DIR");
        };
        let opts = GeneratorOptions {
            count,
            length: args.length,
            seed: args.seed,
            ..Default::default()
        };
        let bar = super::progress_bar(None, "scenarios --generate", args.quiet);
        bar.set_message(format!("{count} scenarios of {} steps", args.length));
        let folders = generator::generate(&ds, out, &opts);
        bar.finish_and_clear();
        let folders = folders?;
        super::emit(&format!(
            "wrote {} scenarios of {} steps to {}\n",
            folders.len(),
            args.length,
            out.display()
        ));
        return Ok(ExitCode::SUCCESS);
    }
    let only = match &args.split {
        Some(s) => match Split::parse(s) {
            Some(x) => Some(x),
            None => bail!("--split {s:?}: expected train, validation or test"),
        },
        None => None,
    };
    let bad = if args.skip_bad_chronics {
        split::BadChronics::Skip
    } else {
        split::BadChronics::Fail
    };
    let list = split::episodes(&ds.chronics, args.length, bad)
        .with_context(|| args.dataset.display().to_string())?;
    crate::node::setup::report_skipped(&list.skipped);
    let all = list.episodes;
    let chosen: Vec<_> = all
        .iter()
        .filter(|e| only.is_none_or(|s| e.split == s))
        .collect();
    if args.json {
        super::emit(&format!("{}\n", serde_json::to_string(&chosen)?));
    } else {
        let mut out = format!(
            "{}: {} episodes of {} steps ({} chronics)\n",
            args.dataset.display(),
            all.len(),
            args.length,
            ds.chronics.len()
        );
        for e in &chosen {
            out.push_str(&format!(
                "{:>4}  {:<10} chronic {:<8} start {:>6}\n",
                e.id,
                format!("{:?}", e.split).to_lowercase(),
                e.chronic_name,
                e.start
            ));
        }
        super::emit(&out);
    }
    Ok(ExitCode::SUCCESS)
}
