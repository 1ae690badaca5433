//! `gridsentry scenarios`: the dataset's episodes (chronic, start row, length) and their fixed
//! train / validation / test split (`env::split`).

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, bail};

use crate::env::generator::{self, ForecastError, GeneratorOptions, Method};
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
    /// How --generate cuts scenarios from the chronics: window (a window of the chronics laid end
    /// to end), days (assembled day by day from the source's whole days: longer than the source
    /// chronics), auto (window where the chronics are long enough, days otherwise).
    /// docs/SCENARIOS.md describes both.
    #[arg(long, default_value = "auto", value_name = "METHOD")]
    method: String,
    /// --generate writes forecasts with the error of the field's datasets' own 5-minute forecasts
    /// (relative σ 0.01 for loads and generation, growing as √h over a dataset's h_forecast
    /// horizons, docs/SCENARIOS.md) instead of perfect ones.
    #[arg(long)]
    forecast_error: bool,
    /// Relative standard deviation of the load forecast error 5 minutes ahead (implies
    /// --forecast-error; its default 0.01).
    #[arg(long, value_name = "SIGMA")]
    forecast_load_sigma: Option<f64>,
    /// Relative standard deviation of the generation forecast error 5 minutes ahead (implies
    /// --forecast-error; its default 0.01).
    #[arg(long, value_name = "SIGMA")]
    forecast_prod_sigma: Option<f64>,
    /// --generate writes bzip2-compressed tables (.csv.bz2), as the packaged datasets are.
    #[arg(long)]
    compress: bool,
    /// Leave out chronics that cannot give episodes (a table missing, unreadable or without
    /// rows), listing each on stderr, instead of refusing the dataset; the split then changes.
    #[arg(long)]
    skip_bad_chronics: bool,
    /// Count every chronic's tables and write the dataset's chronics manifest
    /// (`chronics_manifest.json`: per table file its size, rows and hash), from which listing the
    /// episodes takes the row counts of the chronics whose files still match it instead of
    /// decompressing them; `--generate` writes it for the scenarios it writes.
    #[arg(long)]
    write_manifest: bool,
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
        let Some(method) = Method::parse(&args.method) else {
            bail!("--method {:?}: expected auto, window or days", args.method);
        };
        let with_error = args.forecast_error
            || args.forecast_load_sigma.is_some()
            || args.forecast_prod_sigma.is_some();
        let forecast = if with_error {
            ForecastError {
                load_sigma: args
                    .forecast_load_sigma
                    .unwrap_or(ForecastError::FIELD.load_sigma),
                prod_sigma: args
                    .forecast_prod_sigma
                    .unwrap_or(ForecastError::FIELD.prod_sigma),
            }
        } else {
            ForecastError::PERFECT
        };
        let opts = GeneratorOptions {
            count,
            length: args.length,
            seed: args.seed,
            method,
            forecast,
            compress: args.compress,
            ..Default::default()
        };
        let bar = super::progress_bar(Some(count as u64), "scenarios --generate", args.quiet);
        bar.set_message(format!("scenarios of {} steps", args.length));
        let folders = generator::generate_with_progress(&ds, out, &opts, &mut |done, _| {
            bar.set_position(done as u64);
        });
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
    if args.write_manifest {
        return write_manifest(args, &ds);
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

/// `--write-manifest`.
fn write_manifest(args: &ScenariosArgs, ds: &grid2op::Dataset) -> anyhow::Result<ExitCode> {
    if ds.chronics.is_empty() {
        return Err(grid2op::no_chronics(&args.dataset).into());
    }
    let total = ds.chronics.len();
    let bar = super::progress_bar(Some(total as u64), "scenarios --write-manifest", args.quiet);
    let (manifest, left_out) =
        split::manifest(&ds.chronics, &mut |done| bar.set_position(done as u64));
    bar.finish_and_clear();
    let path = manifest.write(&args.dataset)?;
    let mut out = format!(
        "wrote {}: {} of {total} chronics\n",
        path.display(),
        manifest.chronics.len()
    );
    for (dir, why) in &left_out {
        out.push_str(&format!(
            "left out: {}: {why} (listing counts it, and refuses or skips it)\n",
            dir.display()
        ));
    }
    super::emit(&out);
    Ok(ExitCode::SUCCESS)
}
