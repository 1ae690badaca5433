//! Scenario generator for training diversity: new scenarios of a given length derived from a
//! dataset's chronics (random start day, load scaling, multiplicative noise, renewable variation,
//! dispatchable generation rebalanced to the new load), seeded and deterministic, written as a
//! complete grid2op dataset folder (grid files copied, chronics in the same `;` CSV format, with
//! perfect 5-minute forecasts).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use super::opponent::Rng;
use super::scenario::Scenario;
use crate::grid::GridError;
use crate::grid::grid2op::Dataset;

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
        }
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

/// The rows of all chronics end to end (scenarios may span a seam between two chronics when the
/// chronics are shorter than the requested length, as the sandbox's 2-day chronics are).
struct Pool {
    load_p: Vec<Vec<f64>>,
    load_q: Vec<Vec<f64>>,
    prod_p: Vec<Vec<f64>>,
    prod_v: Option<Vec<Vec<f64>>>,
}

fn pool(ds: &Dataset) -> Result<Pool, GridError> {
    let mut p = Pool {
        load_p: vec![],
        load_q: vec![],
        prod_p: vec![],
        prod_v: Some(vec![]),
    };
    for dir in &ds.chronics {
        let sc = Scenario::load(dir, &ds.network)?;
        p.load_p.extend(sc.load_p);
        p.load_q.extend(sc.load_q);
        p.prod_p.extend(sc.prod_p);
        match (sc.prod_v, p.prod_v.as_mut()) {
            (Some(v), Some(pv)) => pv.extend(v),
            _ => p.prod_v = None,
        }
    }
    Ok(p)
}

fn write_table(path: &Path, names: &[String], rows: &[Vec<f64>]) -> Result<(), GridError> {
    let mut text = names.join(";");
    text.push('\n');
    for row in rows {
        let cells: Vec<String> = row.iter().map(|v| format!("{}", *v as f32)).collect();
        let _ = writeln!(text, "{}", cells.join(";"));
    }
    std::fs::write(path, text).map_err(|error| GridError::Io {
        path: path.display().to_string(),
        error,
    })
}

/// Generate `opts.count` scenarios into `out` (created; grid files copied). Returns the folders.
pub fn generate(
    ds: &Dataset,
    out: &Path,
    opts: &GeneratorOptions,
) -> Result<Vec<PathBuf>, GridError> {
    let io = |path: &Path, error| GridError::Io {
        path: path.display().to_string(),
        error,
    };
    if ds.gen_characteristics.len() != ds.network.gens.len() {
        return Err(GridError::invalid(
            ds.dir.display().to_string(),
            "prods_charac.csv is required",
        ));
    }
    let src = pool(ds)?;
    let rows = opts.length + 1;
    let day = 288;
    if src.load_p.len() < rows {
        return Err(GridError::invalid(
            ds.dir.display().to_string(),
            format!(
                "the chronics hold {} rows in all, fewer than the {rows} a scenario needs",
                src.load_p.len()
            ),
        ));
    }
    let chronics_dir = out.join("chronics");
    std::fs::create_dir_all(&chronics_dir).map_err(|e| io(&chronics_dir, e))?;
    for file in ["grid.json", "config.py", "prods_charac.csv"] {
        let from = ds.dir.join(file);
        if from.is_file() {
            std::fs::copy(&from, out.join(file)).map_err(|e| io(&from, e))?;
        }
    }
    let load_names: Vec<String> = ds.network.loads.iter().map(|l| l.name.clone()).collect();
    let gen_names: Vec<String> = ds.network.gens.iter().map(|g| g.name.clone()).collect();
    let chars = &ds.gen_characteristics;
    let starts = (src.load_p.len() - rows) / day + 1;
    let mut folders = Vec::with_capacity(opts.count);
    for i in 0..opts.count {
        let mut rng = Rng::new(opts.seed.wrapping_mul(1_000_003).wrapping_add(i as u64));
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
            let dispatchable: Vec<usize> =
                (0..pp.len()).filter(|&g| !chars[g].renewable()).collect();
            let weight: f64 = dispatchable.iter().map(|&g| pp[g].max(0.0)).sum();
            for &g in &dispatchable {
                let share = if weight > 0.0 {
                    pp[g].max(0.0) / weight
                } else {
                    1.0 / dispatchable.len() as f64
                };
                pp[g] = (pp[g] + deficit * share).clamp(chars[g].pmin_mw, chars[g].pmax_mw);
            }
            load_p.push(lp);
            load_q.push(lq);
            prod_p.push(pp);
        }
        let folder = chronics_dir.join(format!("{}_{i:04}", opts.prefix));
        std::fs::create_dir_all(&folder).map_err(|e| io(&folder, e))?;
        write_table(&folder.join("load_p.csv"), &load_names, &load_p)?;
        write_table(&folder.join("load_q.csv"), &load_names, &load_q)?;
        write_table(&folder.join("prod_p.csv"), &gen_names, &prod_p)?;
        // Forecasts: row t holds row t + 1 (a perfect 5-minute forecast; the last row repeats).
        let ahead = |t: &[Vec<f64>]| -> Vec<Vec<f64>> {
            (0..rows)
                .map(|r| t[(r + 1).min(rows - 1)].clone())
                .collect()
        };
        write_table(
            &folder.join("load_p_forecasted.csv"),
            &load_names,
            &ahead(&load_p),
        )?;
        write_table(
            &folder.join("load_q_forecasted.csv"),
            &load_names,
            &ahead(&load_q),
        )?;
        write_table(
            &folder.join("prod_p_forecasted.csv"),
            &gen_names,
            &ahead(&prod_p),
        )?;
        if let Some(v) = &src.prod_v {
            let pv = &v[start..start + rows];
            write_table(&folder.join("prod_v.csv"), &gen_names, pv)?;
            write_table(
                &folder.join("prod_v_forecasted.csv"),
                &gen_names,
                &ahead(pv),
            )?;
        }
        let meta = format!(
            "{{\"source\": {:?}, \"pool_start_row\": {start}, \"load_factor\": {load_factor}, \"renewable_factor\": {ren_factor}, \"noise\": {}, \"seed\": {}, \"index\": {i}}}\n",
            ds.dir.display().to_string(),
            opts.noise,
            opts.seed
        );
        std::fs::write(folder.join("generator.json"), meta).map_err(|e| io(&folder, e))?;
        std::fs::write(folder.join("time_interval.info"), "00:05\n").map_err(|e| io(&folder, e))?;
        folders.push(folder);
    }
    Ok(folders)
}
