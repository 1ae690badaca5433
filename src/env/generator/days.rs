//! The days method of the scenario generator (the `generator` module doc, docs/SCENARIOS.md): a
//! scenario assembled from the source chronics' whole days (288 five-minute rows from midnight;
//! a chronic's last day may lack its 23:55 row, as `l2rpn_icaps_2021`'s do, which then repeats
//! the 23:50 one), as long as asked, whatever the length of the source chronics.

use std::path::Path;

use super::{GeneratorOptions, Tables, io_error, maintenance, rebalance, stream};
use crate::env::scenario::Scenario;
use crate::grid::GridError;
use crate::grid::generated_maintenance::{
    MaintenanceRules, civil_from_days, start_and_interval, weekday,
};
use crate::grid::grid2op::Dataset;

pub(super) const ROWS_PER_DAY: usize = 288;
const MINUTES_PER_ROW: usize = 5;
const MINUTES_PER_DAY: i64 = 24 * 60;

/// A whole day of a source chronic.
struct SourceDay {
    chronic: usize,
    /// The chronic's row at that day's midnight.
    first_row: usize,
    /// Rows the chronic holds of that day: `ROWS_PER_DAY`, or one fewer for a chronic that ends
    /// at 23:50 (its 23:55 row is then the 23:50 one repeated).
    rows: usize,
    /// Days since 1970-01-01.
    day: i64,
    /// 0 = Monday.
    weekday: u32,
    /// 1 = January.
    month: u32,
}

/// The source chronics cut into whole days, and the maintenance rules of each chronic where the
/// dataset draws maintenance.
pub(super) struct Sources {
    scenarios: Vec<Scenario>,
    days: Vec<SourceDay>,
    rules: Option<Vec<MaintenanceRules>>,
}

fn is_weekend(weekday: u32) -> bool {
    weekday >= 5
}

/// Distance between two months on the year's circle (0 to 6).
fn month_distance(a: u32, b: u32) -> u32 {
    let d = a.abs_diff(b);
    d.min(12 - d)
}

impl Sources {
    pub(super) fn new(
        ds: &Dataset,
        scenarios: Vec<Scenario>,
        drawn: bool,
    ) -> Result<Sources, GridError> {
        let mut days = Vec::new();
        let mut rules = drawn.then(Vec::new);
        for (c, (dir, sc)) in ds.chronics.iter().zip(&scenarios).enumerate() {
            let (start, minutes) = start_and_interval(dir)?;
            if minutes != MINUTES_PER_ROW as i64 {
                return Err(GridError::invalid(
                    dir.join("time_interval.info").display(),
                    format!(
                        "rows {minutes} minutes apart; the days method assembles 5-minute chronics"
                    ),
                ));
            }
            let to_midnight =
                (MINUTES_PER_DAY - start.rem_euclid(MINUTES_PER_DAY)) % MINUTES_PER_DAY;
            if to_midnight % MINUTES_PER_ROW as i64 != 0 {
                return Err(GridError::invalid(
                    dir.join("start_datetime.info").display(),
                    "no row falls on midnight (the start is not on the 5-minute grid)",
                ));
            }
            let mut first_row = (to_midnight / MINUTES_PER_ROW as i64) as usize;
            while first_row + ROWS_PER_DAY <= sc.rows() + 1 {
                let day =
                    (start + (first_row * MINUTES_PER_ROW) as i64).div_euclid(MINUTES_PER_DAY);
                days.push(SourceDay {
                    chronic: c,
                    first_row,
                    rows: ROWS_PER_DAY.min(sc.rows() - first_row),
                    day,
                    weekday: weekday(day),
                    month: civil_from_days(day).1 as u32,
                });
                first_row += ROWS_PER_DAY;
            }
            if let Some(rules) = rules.as_mut() {
                let own = dir.join("maintenance_meta.json");
                let path = if own.is_file() {
                    own
                } else {
                    ds.dir.join("maintenance_meta.json")
                };
                rules.push(MaintenanceRules::read(&path)?);
            }
        }
        if days.is_empty() {
            return Err(GridError::invalid(
                ds.dir.join("chronics").display(),
                "no chronic holds a whole day (288 rows from a midnight, or 287 ending at 23:50); \
                 the days method needs one",
            ));
        }
        Ok(Sources {
            scenarios,
            days,
            rules,
        })
    }

    /// Generate scenario `index` into `folder`; returns its tables' manifest entries.
    pub(super) fn write_one(
        &self,
        ds: &Dataset,
        folder: &Path,
        opts: &GeneratorOptions,
        index: usize,
    ) -> Result<super::ChronicEntry, GridError> {
        let chars = &ds.gen_characteristics;
        let mut rng = stream(opts.seed, index, 0);
        let mut anchors: Vec<usize> = self.days.iter().map(|d| d.chronic).collect();
        anchors.dedup();
        let anchor = anchors[rng.below(anchors.len())];
        let first_day = self
            .days
            .iter()
            .find(|d| d.chronic == anchor)
            .map_or(0, |d| d.day);
        let load_factor = 1.0 + opts.load_scale * (2.0 * rng.uniform() - 1.0);
        let ren_factor = 1.0 + opts.renewable_scale * (2.0 * rng.uniform() - 1.0);
        let rows = opts.length + 1;
        let n_days = opts.length.div_ceil(ROWS_PER_DAY);
        // Per target day: the source day, its load and renewable factors.
        let mut picks: Vec<(&SourceDay, f64, f64)> = Vec::with_capacity(n_days);
        for d in 0..n_days {
            let day = first_day + d as i64;
            let (month, wd) = (civil_from_days(day).1 as u32, weekday(day));
            let nearest = self
                .days
                .iter()
                .map(|s| month_distance(s.month, month))
                .min()
                .unwrap_or(0);
            let near: Vec<&SourceDay> = self
                .days
                .iter()
                .filter(|s| month_distance(s.month, month) == nearest)
                .collect();
            let same_day: Vec<&SourceDay> =
                near.iter().copied().filter(|s| s.weekday == wd).collect();
            let same_kind: Vec<&SourceDay> = near
                .iter()
                .copied()
                .filter(|s| is_weekend(s.weekday) == is_weekend(wd))
                .collect();
            let candidates = if !same_day.is_empty() {
                same_day
            } else if !same_kind.is_empty() {
                same_kind
            } else {
                near
            };
            let pick = candidates[rng.below(candidates.len())];
            let mut load_mult = 1.0 + opts.day_load_scale * (2.0 * rng.uniform() - 1.0);
            match (is_weekend(wd), is_weekend(pick.weekday)) {
                (true, false) => load_mult *= opts.weekend_load_factor,
                (false, true) => load_mult /= opts.weekend_load_factor,
                _ => {}
            }
            let ren_mult = 1.0 + opts.day_renewable_scale * (2.0 * rng.uniform() - 1.0);
            picks.push((pick, load_mult, ren_mult));
        }
        // The source row of each output row: row 0 is the row before the first day's midnight.
        let (first, _, _) = picks[0];
        let mut source: Vec<(usize, usize)> =
            vec![(first.chronic, first.first_row.saturating_sub(1))];
        for &(pick, _, _) in &picks {
            source.extend(
                (0..ROWS_PER_DAY).map(|k| (pick.chronic, pick.first_row + k.min(pick.rows - 1))),
            );
        }
        source.truncate(rows);
        let sc = &self.scenarios;
        let take = |table: fn(&Scenario) -> &Vec<Vec<f64>>| -> Vec<Vec<f64>> {
            source
                .iter()
                .map(|&(c, r)| table(&sc[c])[r].clone())
                .collect()
        };
        let mut load_p = take(|s| &s.load_p);
        let mut load_q = take(|s| &s.load_q);
        let mut prod_p = take(|s| &s.prod_p);
        // Joins between days that do not follow each other in the source: the jump is spread.
        let w = opts.join_rows;
        for d in 1..n_days {
            let s = 1 + d * ROWS_PER_DAY;
            let (prev, cur) = (picks[d - 1].0, picks[d].0);
            let follows = prev.chronic == cur.chronic
                && prev.rows == ROWS_PER_DAY
                && prev.first_row + ROWS_PER_DAY == cur.first_row;
            if s >= rows || follows || w == 0 {
                continue;
            }
            for table in [&mut load_p, &mut load_q, &mut prod_p] {
                for c in 0..table[s].len() {
                    let delta = table[s - 1][c] - table[s][c];
                    for k in 0..w.min(rows - s) {
                        table[s + k][c] += delta * (1.0 - k as f64 / w as f64);
                    }
                }
            }
        }
        // A day's factors, ramping from the previous day's over the first `w` rows.
        let factor = |r: usize, which: fn(&(&SourceDay, f64, f64)) -> f64| -> f64 {
            let (d, k) = if r == 0 {
                (0, ROWS_PER_DAY)
            } else {
                ((r - 1) / ROWS_PER_DAY, (r - 1) % ROWS_PER_DAY)
            };
            let cur = which(&picks[d]);
            if d == 0 || k >= w {
                return cur;
            }
            let prev = which(&picks[d - 1]);
            prev + (cur - prev) * (k + 1) as f64 / (w + 1) as f64
        };
        for r in 0..rows {
            let (c, row) = source[r];
            let load_mult = load_factor * factor(r, |p| p.1);
            let ren_mult = ren_factor * factor(r, |p| p.2);
            for v in load_p[r].iter_mut().chain(load_q[r].iter_mut()) {
                *v *= load_mult * (1.0 + opts.noise * rng.normal());
            }
            let pp = &mut prod_p[r];
            for (g, ch) in chars.iter().enumerate() {
                if ch.renewable() {
                    pp[g] = (pp[g] * ren_mult * (1.0 + opts.noise * rng.normal()))
                        .clamp(0.0, ch.pmax_mw);
                }
            }
            // Generation covers the new load plus the source row's losses.
            let src_losses =
                sc[c].prod_p[row].iter().sum::<f64>() - sc[c].load_p[row].iter().sum::<f64>();
            let deficit = load_p[r].iter().sum::<f64>() + src_losses - pp.iter().sum::<f64>();
            rebalance(pp, deficit, chars);
        }
        let prod_v = sc.iter().all(|s| s.prod_v.is_some()).then(|| {
            source
                .iter()
                .map(|&(c, r)| {
                    sc[c]
                        .prod_v
                        .as_ref()
                        .map(|v| v[r].clone())
                        .unwrap_or_default()
                })
                .collect()
        });
        let start_minute = first_day * MINUTES_PER_DAY - MINUTES_PER_ROW as i64;
        let (maintenance, maintenance_from) = match &self.rules {
            Some(rules) => (
                Some(maintenance::draw(
                    &rules[anchor],
                    &ds.network,
                    start_minute,
                    MINUTES_PER_ROW,
                    rows,
                    &mut stream(opts.seed, index, 2),
                    &ds.chronics[anchor]
                        .join("maintenance_meta.json")
                        .display()
                        .to_string(),
                )?),
                "drawn from the dataset's maintenance rules",
            ),
            None if sc.iter().any(|s| s.maintenance.is_some()) => {
                let lines = ds.network.branches.len();
                let flags = source
                    .iter()
                    .map(|&(c, r)| {
                        sc[c]
                            .maintenance
                            .as_ref()
                            .map_or_else(|| vec![false; lines], |m| m[r].clone())
                    })
                    .collect();
                (Some(flags), "the source days' own")
            }
            None => (None, "none"),
        };
        let tables = Tables {
            load_p,
            load_q,
            prod_p,
            prod_v,
            maintenance,
        };
        let entry =
            super::write_scenario(ds, folder, &tables, opts, &mut stream(opts.seed, index, 1))?;
        let (y, m, d) = civil_from_days(start_minute.div_euclid(MINUTES_PER_DAY));
        let minute = start_minute.rem_euclid(MINUTES_PER_DAY);
        std::fs::write(
            folder.join("start_datetime.info"),
            format!(
                "{y:04}-{m:02}-{d:02} {:02}:{:02}\n",
                minute / 60,
                minute % 60
            ),
        )
        .map_err(|e| io_error(folder, e))?;
        let days: Vec<serde_json::Value> = picks
            .iter()
            .enumerate()
            .map(|(d, (p, load, ren))| {
                let (y, m, dd) = civil_from_days(first_day + d as i64);
                serde_json::json!({
                    "date": format!("{y:04}-{m:02}-{dd:02}"),
                    "source_chronic": ds.chronics[p.chronic]
                        .file_name()
                        .map(|f| f.to_string_lossy().into_owned()),
                    "source_first_row": p.first_row,
                    "load_factor": load,
                    "renewable_factor": ren,
                })
            })
            .collect();
        let meta = serde_json::json!({
            "source": ds.dir.display().to_string(),
            "method": "days",
            "seed": opts.seed,
            "index": index,
            "load_factor": load_factor,
            "renewable_factor": ren_factor,
            "noise": opts.noise,
            "join_rows": opts.join_rows,
            "weekend_load_factor": opts.weekend_load_factor,
            "forecast_load_sigma": opts.forecast.load_sigma,
            "forecast_prod_sigma": opts.forecast.prod_sigma,
            "maintenance": maintenance_from,
            "days": days,
        });
        let path = folder.join("generator.json");
        std::fs::write(&path, format!("{meta:#}\n")).map_err(|e| io_error(&path, e))?;
        Ok(entry)
    }
}
