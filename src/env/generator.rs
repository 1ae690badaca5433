//! Scenario generator for training diversity and for grids whose packaged chronics are short: new
//! scenarios of a given length derived from a dataset's chronics, seeded and deterministic,
//! written as a complete grid2op dataset folder (the dataset's top-level files copied, chronics in
//! the same `;` CSV format, optionally bzip2-compressed as the packaged datasets are).
//!
//! Two methods (docs/SCENARIOS.md):
//! - **window**: a window of the chronics laid end to end, cut at a random whole day; loads scaled
//!   by one factor per scenario, per-value multiplicative noise, renewables scaled by one factor,
//!   dispatchable generation rebalanced to the new load. It needs chronics at least as long as the
//!   scenario, and writes no maintenance.
//! - **days** ([`days`]): a scenario assembled day by day from the source's whole days (midnight to
//!   midnight), so it may be longer than every source chronic: each target day takes a source day
//!   of the nearest month and, where the source has one, the same day of the week (otherwise the
//!   same kind of day, otherwise any, with a documented weekend load factor), keeping the time of
//!   day; joins between days that do not follow each other in the source are smoothed over
//!   `join_rows` rows; loads and renewables vary by day and by scenario; per-value noise;
//!   dispatchable generation rebalanced so that generation still covers load plus the source's
//!   losses. Maintenance follows the dataset's maintenance rules (`maintenance_meta.json`) where
//!   its `config.py` draws maintenance, otherwise the source days' own maintenance.
//!
//! Forecasts (`*_forecasted.csv`, as many horizons per row as the dataset's `h_forecast`) are
//! perfect unless [`ForecastError`] asks for error ([`forecast`]).

mod days;
pub mod forecast;
mod maintenance;

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

pub use forecast::ForecastError;

use super::chronics_manifest::{self, ChronicEntry, Manifest, TableEntry};
use super::opponent::Rng;
use super::scenario::Scenario;
use crate::grid::GridError;
use crate::grid::grid2op::Dataset;

/// How scenarios are cut from the source chronics.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Method {
    /// `Window` where the chronics laid end to end hold a scenario, `Days` otherwise.
    #[default]
    Auto,
    Window,
    Days,
}

impl Method {
    pub fn parse(s: &str) -> Option<Method> {
        match s {
            "auto" => Some(Method::Auto),
            "window" => Some(Method::Window),
            "days" => Some(Method::Days),
            _ => None,
        }
    }
}

#[derive(Clone, Debug, PartialEq)]
pub struct GeneratorOptions {
    pub count: usize,
    /// Steps per scenario (rows = length + 1, row 0 being the reset state).
    pub length: usize,
    pub seed: u64,
    /// Loads are scaled by a factor drawn uniformly in [1 − load_scale, 1 + load_scale].
    pub load_scale: f64,
    /// Per-value multiplicative noise (standard deviation).
    pub noise: f64,
    /// Renewables are scaled by a factor in [1 − renewable_scale, 1 + renewable_scale].
    pub renewable_scale: f64,
    pub prefix: String,
    pub method: Method,
    /// Days method: each day's loads are scaled by a factor in [1 − day_load_scale, 1 +
    /// day_load_scale] (on top of the scenario's factor).
    pub day_load_scale: f64,
    /// Days method: each day's renewables are scaled by a factor in [1 − day_renewable_scale,
    /// 1 + day_renewable_scale] (weather changes from day to day).
    pub day_renewable_scale: f64,
    /// Days method: a weekend day built from a weekday source day has its loads multiplied by this
    /// factor (a weekday built from a weekend day: divided).
    pub weekend_load_factor: f64,
    /// Days method: rows over which a jump at a join between two source days is spread, and over
    /// which one day's factors ramp into the next.
    pub join_rows: usize,
    /// Error of the written forecasts (zero: perfect forecasts).
    pub forecast: ForecastError,
    /// Write `.csv.bz2` tables instead of `.csv`.
    pub compress: bool,
}

impl Default for GeneratorOptions {
    fn default() -> Self {
        GeneratorOptions {
            count: 10,
            length: 864,
            seed: 0,
            load_scale: 0.05,
            noise: 0.01,
            renewable_scale: 0.2,
            prefix: "gen".into(),
            method: Method::Auto,
            day_load_scale: 0.03,
            day_renewable_scale: 0.2,
            weekend_load_factor: 0.9,
            join_rows: 12,
            forecast: ForecastError::PERFECT,
            compress: false,
        }
    }
}

impl GeneratorOptions {
    /// Refuse options out of range, naming the option.
    fn check(&self) -> Result<(), GridError> {
        let bad = |what: &str, why: String| Err(GridError::invalid(what, why));
        let fractions = [
            ("load_scale", self.load_scale),
            ("noise", self.noise),
            ("renewable_scale", self.renewable_scale),
            ("day_load_scale", self.day_load_scale),
            ("day_renewable_scale", self.day_renewable_scale),
            ("forecast load sigma", self.forecast.load_sigma),
            ("forecast prod sigma", self.forecast.prod_sigma),
        ];
        for (name, v) in fractions {
            if !(v.is_finite() && (0.0..1.0).contains(&v)) {
                return bad(name, format!("{v} is not in [0, 1)"));
            }
        }
        let w = self.weekend_load_factor;
        if !(w.is_finite() && w > 0.0 && w <= 2.0) {
            return bad("weekend_load_factor", format!("{w} is not in (0, 2]"));
        }
        if self.join_rows >= days::ROWS_PER_DAY {
            return bad(
                "join_rows",
                format!(
                    "{} is not below a day ({})",
                    self.join_rows,
                    days::ROWS_PER_DAY
                ),
            );
        }
        if self.length == 0 {
            return bad("length", "a scenario needs at least one step".into());
        }
        Ok(())
    }
}

impl Rng {
    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    /// Standard normal (Box-Muller).
    pub fn normal(&mut self) -> f64 {
        let u1 = self.uniform().max(1e-300);
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
    }
}

/// The random stream `k` of scenario `index`: stream 0 draws the injections, the others
/// (forecast error, maintenance) are independent of it, so switching them on leaves the
/// injections unchanged.
fn stream(seed: u64, index: usize, k: u64) -> Rng {
    Rng::new(
        seed.wrapping_mul(1_000_003).wrapping_add(index as u64)
            ^ k.wrapping_mul(0xD6E8_FEB8_6659_FD93),
    )
}

/// The rows of all chronics end to end (scenarios may span a seam between two chronics when the
/// chronics are shorter than the requested length, as the sandbox's 2-day chronics are).
struct Pool {
    load_p: Vec<Vec<f64>>,
    load_q: Vec<Vec<f64>>,
    prod_p: Vec<Vec<f64>>,
    prod_v: Option<Vec<Vec<f64>>>,
}

fn pool(sources: &[Scenario]) -> Pool {
    let mut p = Pool {
        load_p: vec![],
        load_q: vec![],
        prod_p: vec![],
        prod_v: Some(vec![]),
    };
    for sc in sources {
        p.load_p.extend(sc.load_p.iter().cloned());
        p.load_q.extend(sc.load_q.iter().cloned());
        p.prod_p.extend(sc.prod_p.iter().cloned());
        match (&sc.prod_v, p.prod_v.as_mut()) {
            (Some(v), Some(pv)) => pv.extend(v.iter().cloned()),
            _ => p.prod_v = None,
        }
    }
    p
}

fn io_error(path: &Path, error: std::io::Error) -> GridError {
    GridError::Io {
        path: path.display().to_string(),
        error,
    }
}

/// Write a table as `<stem>.csv` (or `.csv.bz2`) in `folder`, values as f32 as grid2op stores them.
/// Returns its file name and manifest entry ([`chronics_manifest`]).
fn write_table(
    folder: &Path,
    stem: &str,
    compress: bool,
    names: &[String],
    rows: &[Vec<f64>],
) -> Result<(String, TableEntry), GridError> {
    let mut text = names.join(";");
    text.push('\n');
    for row in rows {
        let cells: Vec<String> = row.iter().map(|v| format!("{}", *v as f32)).collect();
        let _ = writeln!(text, "{}", cells.join(";"));
    }
    let file = format!("{stem}.{}", if compress { "csv.bz2" } else { "csv" });
    let path = folder.join(&file);
    let rows = super::chronics::count_rows_in(&path, text.as_bytes())?;
    let stored = if compress {
        use std::io::Write as _;
        let mut enc = bzip2::write::BzEncoder::new(Vec::new(), bzip2::Compression::best());
        enc.write_all(text.as_bytes())
            .and_then(|()| enc.finish())
            .map_err(|e| io_error(&path, e))?
    } else {
        text.into_bytes()
    };
    std::fs::write(&path, &stored).map_err(|e| io_error(&path, e))?;
    Ok((file, TableEntry::of(&stored, rows)))
}

/// The tables of one generated scenario, in the network's element order.
struct Tables {
    load_p: Vec<Vec<f64>>,
    load_q: Vec<Vec<f64>>,
    prod_p: Vec<Vec<f64>>,
    prod_v: Option<Vec<Vec<f64>>>,
    /// Lines out for maintenance per row, when the scenario has a maintenance table.
    maintenance: Option<Vec<Vec<bool>>>,
}

/// Write the tables and their forecasts into `folder`; returns their manifest entries.
fn write_scenario(
    ds: &Dataset,
    folder: &Path,
    t: &Tables,
    opts: &GeneratorOptions,
    forecast_rng: &mut Rng,
) -> Result<ChronicEntry, GridError> {
    std::fs::create_dir_all(folder).map_err(|e| io_error(folder, e))?;
    let load_names: Vec<String> = ds.network.loads.iter().map(|l| l.name.clone()).collect();
    let gen_names: Vec<String> = ds.network.gens.iter().map(|g| g.name.clone()).collect();
    let z = opts.compress;
    let mut entry = ChronicEntry::new();
    let mut write = |stem: &str, names: &[String], rows: &[Vec<f64>]| {
        write_table(folder, stem, z, names, rows).map(|(file, e)| entry.insert(file, e))
    };
    write("load_p", &load_names, &t.load_p)?;
    write("load_q", &load_names, &t.load_q)?;
    write("prod_p", &gen_names, &t.prod_p)?;
    let horizons = crate::grid::dataset_features::forecast_horizons(&ds.dir)?;
    let f = forecast::Forecasts::of(
        t,
        &ds.gen_characteristics,
        &opts.forecast,
        horizons,
        forecast_rng,
    );
    write("load_p_forecasted", &load_names, &f.load_p)?;
    write("load_q_forecasted", &load_names, &f.load_q)?;
    write("prod_p_forecasted", &gen_names, &f.prod_p)?;
    if let Some(pv) = &t.prod_v {
        write("prod_v", &gen_names, pv)?;
        write(
            "prod_v_forecasted",
            &gen_names,
            &forecast::ahead(pv, horizons),
        )?;
    }
    if let Some(m) = &t.maintenance {
        let line_names: Vec<String> = ds.network.branches.iter().map(|b| b.name.clone()).collect();
        let rows: Vec<Vec<f64>> = m
            .iter()
            .map(|r| r.iter().map(|&out| f64::from(u8::from(out))).collect())
            .collect();
        write("maintenance", &line_names, &rows)?;
    }
    std::fs::write(folder.join("time_interval.info"), "00:05\n")
        .map_err(|e| io_error(folder, e))?;
    Ok(entry)
}

/// Copy the dataset's top-level files (grid, config, characteristics, parameters) into `out`.
/// Where the dataset's `config.py` has grid2op draw maintenance at reset, the copy reads the
/// generated `maintenance.csv` instead (`GridStateFromFileWithForecasts`), so that grid2op and
/// gridsentry play the same maintenance; the rules file is not copied.
fn copy_dataset_files(ds: &Dataset, out: &Path, drawn: bool) -> Result<(), GridError> {
    let entries = std::fs::read_dir(&ds.dir).map_err(|e| io_error(&ds.dir, e))?;
    let mut files: Vec<PathBuf> = entries
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| p.is_file())
        .collect();
    files.sort();
    for from in files {
        let Some(name) = from.file_name() else {
            continue;
        };
        let to = out.join(name);
        // The source's manifest describes the source's chronics; the generator writes its own.
        if name == "maintenance_meta.json" || name == chronics_manifest::FILE {
            continue;
        }
        if name == "config.py" && drawn {
            let text = std::fs::read_to_string(&from).map_err(|e| io_error(&from, e))?;
            let text = text.replace(
                crate::grid::dataset_features::DRAWN_MAINTENANCE,
                "GridStateFromFileWithForecasts",
            );
            std::fs::write(&to, text).map_err(|e| io_error(&to, e))?;
        } else {
            std::fs::copy(&from, &to).map_err(|e| io_error(&from, e))?;
        }
    }
    Ok(())
}

/// Generate `opts.count` scenarios into `out` (created; grid files copied). Returns the folders.
pub fn generate(
    ds: &Dataset,
    out: &Path,
    opts: &GeneratorOptions,
) -> Result<Vec<PathBuf>, GridError> {
    generate_with_progress(ds, out, opts, &mut |_, _| {})
}

/// [`generate`], calling `progress(done, total)` after each scenario is written.
pub fn generate_with_progress(
    ds: &Dataset,
    out: &Path,
    opts: &GeneratorOptions,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<Vec<PathBuf>, GridError> {
    opts.check()?;
    if ds.gen_characteristics.len() != ds.network.gens.len() {
        return Err(GridError::invalid(
            ds.dir.display().to_string(),
            "prods_charac.csv is required",
        ));
    }
    let horizons = crate::grid::dataset_features::forecast_horizons(&ds.dir)?;
    if let Some(minutes) = crate::grid::dataset_features::forecast_horizon_minutes(&ds.dir)? {
        let every_step: Vec<usize> = (1..=minutes.len()).map(|h| 5 * h).collect();
        if minutes != every_step {
            return Err(GridError::invalid(
                ds.dir.join("config.py").display(),
                format!(
                    "h_forecast {minutes:?}: the generator writes one horizon per 5-minute step \
                     ({every_step:?})"
                ),
            ));
        }
    }
    let sources = ds
        .chronics
        .iter()
        .map(|dir| Scenario::load_with_horizons(dir, &ds.network, horizons))
        .collect::<Result<Vec<_>, _>>()?;
    let pooled_rows: usize = sources.iter().map(Scenario::rows).sum();
    let method = match opts.method {
        Method::Auto if pooled_rows > opts.length => Method::Window,
        Method::Auto => Method::Days,
        m => m,
    };
    let drawn = crate::grid::dataset_features::draws_maintenance(&ds.dir)?;
    let chronics_dir = out.join("chronics");
    match method {
        Method::Days => {
            let plan = days::Sources::new(ds, sources, drawn)?;
            std::fs::create_dir_all(&chronics_dir).map_err(|e| io_error(&chronics_dir, e))?;
            copy_dataset_files(ds, out, drawn)?;
            let mut written = Vec::with_capacity(opts.count);
            for i in 0..opts.count {
                let folder = chronics_dir.join(format!("{}_{i:04}", opts.prefix));
                let entry = plan.write_one(ds, &folder, opts, i)?;
                written.push((folder, entry));
                progress(i + 1, opts.count);
            }
            write_manifest(out, written)
        }
        _ => {
            let src = pool(&sources);
            if src.load_p.len() <= opts.length {
                return Err(GridError::invalid(
                    ds.dir.display().to_string(),
                    format!(
                        "the chronics hold {} rows in all, fewer than the {} a scenario needs; \
                         the days method (--method days) assembles longer scenarios",
                        src.load_p.len(),
                        opts.length + 1
                    ),
                ));
            }
            std::fs::create_dir_all(&chronics_dir).map_err(|e| io_error(&chronics_dir, e))?;
            copy_dataset_files(ds, out, drawn)?;
            let written = window(ds, &src, &chronics_dir, opts, progress)?;
            write_manifest(out, written)
        }
    }
}

/// Add the written chronics to `out`'s manifest (its entries for other chronics kept: the split
/// checks each against its files) and return their folders.
fn write_manifest(
    out: &Path,
    written: Vec<(PathBuf, ChronicEntry)>,
) -> Result<Vec<PathBuf>, GridError> {
    let mut manifest = Manifest::read(out).ok().flatten().unwrap_or_default();
    let mut folders = Vec::with_capacity(written.len());
    for (folder, entry) in written {
        manifest
            .chronics
            .insert(super::chronics_manifest::file_name(&folder), entry);
        folders.push(folder);
    }
    manifest.write(out)?;
    Ok(folders)
}

/// The window method (module doc).
fn window(
    ds: &Dataset,
    src: &Pool,
    chronics_dir: &Path,
    opts: &GeneratorOptions,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<Vec<(PathBuf, ChronicEntry)>, GridError> {
    let rows = opts.length + 1;
    let day = days::ROWS_PER_DAY;
    let chars = &ds.gen_characteristics;
    let starts = (src.load_p.len() - rows) / day + 1;
    let mut folders = Vec::with_capacity(opts.count);
    for i in 0..opts.count {
        let mut rng = stream(opts.seed, i, 0);
        let start = rng.below(starts) * day;
        let load_factor = 1.0 + opts.load_scale * (2.0 * rng.uniform() - 1.0);
        let ren_factor = 1.0 + opts.renewable_scale * (2.0 * rng.uniform() - 1.0);
        let mut load_p = Vec::with_capacity(rows);
        let mut load_q = Vec::with_capacity(rows);
        let mut prod_p = Vec::with_capacity(rows);
        for r in start..start + rows {
            let noisy = |v: f64, rng: &mut Rng| v * load_factor * (1.0 + opts.noise * rng.normal());
            let lp: Vec<f64> = src.load_p[r].iter().map(|&v| noisy(v, &mut rng)).collect();
            let lq: Vec<f64> = src.load_q[r].iter().map(|&v| noisy(v, &mut rng)).collect();
            let mut pp = src.prod_p[r].clone();
            let mut ren_delta = 0.0;
            for (g, c) in chars.iter().enumerate() {
                if c.renewable() {
                    let v = (pp[g] * ren_factor * (1.0 + opts.noise * rng.normal()))
                        .clamp(0.0, c.pmax_mw);
                    ren_delta += v - pp[g];
                    pp[g] = v;
                }
            }
            let deficit = lp.iter().sum::<f64>() - src.load_p[r].iter().sum::<f64>() - ren_delta;
            rebalance(&mut pp, deficit, chars);
            load_p.push(lp);
            load_q.push(lq);
            prod_p.push(pp);
        }
        let folder = chronics_dir.join(format!("{}_{i:04}", opts.prefix));
        let tables = Tables {
            load_p,
            load_q,
            prod_p,
            prod_v: src.prod_v.as_ref().map(|v| v[start..start + rows].to_vec()),
            maintenance: None,
        };
        let entry = write_scenario(ds, &folder, &tables, opts, &mut stream(opts.seed, i, 1))?;
        let mut meta = format!(
            "{{\"source\": {:?}, \"pool_start_row\": {start}, \"load_factor\": {load_factor}, \"renewable_factor\": {ren_factor}, \"noise\": {}, \"seed\": {}, \"index\": {i}",
            ds.dir.display().to_string(),
            opts.noise,
            opts.seed
        );
        if !opts.forecast.is_perfect() {
            let _ = write!(
                meta,
                ", \"forecast_load_sigma\": {}, \"forecast_prod_sigma\": {}",
                opts.forecast.load_sigma, opts.forecast.prod_sigma
            );
        }
        meta.push_str("}\n");
        std::fs::write(folder.join("generator.json"), meta).map_err(|e| io_error(&folder, e))?;
        folders.push((folder, entry));
        progress(i + 1, opts.count);
    }
    Ok(folders)
}

/// Spread `deficit` MW over the dispatchable (non-renewable) generators in proportion to their
/// output (equally when none produces), within their limits.
fn rebalance(pp: &mut [f64], deficit: f64, chars: &[crate::grid::grid2op::GenCharacteristics]) {
    let dispatchable: Vec<usize> = (0..pp.len()).filter(|&g| !chars[g].renewable()).collect();
    let weight: f64 = dispatchable.iter().map(|&g| pp[g].max(0.0)).sum();
    for &g in &dispatchable {
        let share = if weight > 0.0 {
            pp[g].max(0.0) / weight
        } else {
            1.0 / dispatchable.len() as f64
        };
        pp[g] = (pp[g] + deficit * share).clamp(chars[g].pmin_mw, chars[g].pmax_mw);
    }
}
