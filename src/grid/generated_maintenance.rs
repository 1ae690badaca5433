//! grid2op's `GridStateFromFileWithForecastsWithMaintenance` draws each scenario's maintenance at
//! reset from the scenario's `maintenance_meta.json` ([`MaintenanceRules`]): on every day of the
//! scenario but its last that falls on a maintenance weekday (Monday to Friday unless
//! `maintenance_day_of_week` says otherwise), each listed line is out with the month's daily
//! probability from the starting to the ending hour, at most the month's most per day (the excess
//! dropped at random). [`draw`] follows `_generate_matenance_static`, its quirks included: day k
//! covers rows k · rows-per-day onwards whatever the hour of the first row, its month and weekday
//! those of the k-th date from the start date, and the k-th drawn flag goes to the k-th
//! maintenance line in grid order. The draws come from the caller's uniform generator (not
//! numpy's): tests replay grid2op's schedule (`Env::replay_maintenance`). The scenario generator
//! (`env::generator`) draws from the same rules into the `maintenance.csv` it writes.

use std::path::Path;

use serde_json::Value;

use super::GridError;

/// The maintenance rules of a `maintenance_meta.json`, as grid2op 1.12.6 reads them.
#[derive(Clone, Debug, PartialEq)]
pub struct MaintenanceRules {
    /// Maintenance runs from this hour to `ending_hour` on the days it is drawn.
    pub starting_hour: f64,
    pub ending_hour: f64,
    /// The lines that may be maintained, by name, in the file's order.
    pub lines: Vec<String>,
    /// Per month (January first): the daily probability that each listed line is maintained.
    pub daily_proba: Vec<f64>,
    /// Per month: the most lines maintained on one day.
    pub max_daily: Vec<f64>,
    /// The days of the week maintenance is drawn on (0 = Monday); grid2op's default Monday–Friday.
    pub days_of_week: Vec<u32>,
}

impl MaintenanceRules {
    /// Read `path` (a `maintenance_meta.json`).
    pub fn read(path: &Path) -> Result<MaintenanceRules, GridError> {
        let shown = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|error| GridError::Io {
            path: shown.clone(),
            error,
        })?;
        let meta: Value = serde_json::from_str(&text)
            .map_err(|e| GridError::invalid(&shown, format!("not valid JSON: {e}")))?;
        let monthly = |key: &str| -> Result<Vec<f64>, GridError> {
            meta.get(key)
                .and_then(Value::as_array)
                .filter(|a| a.len() == 12)
                .and_then(|a| a.iter().map(Value::as_f64).collect::<Option<Vec<f64>>>())
                .ok_or_else(|| GridError::invalid(&shown, format!("{key:?}: expected 12 numbers")))
        };
        let hour = |key: &str| -> Result<f64, GridError> {
            meta.get(key)
                .and_then(Value::as_f64)
                .filter(|h| (0.0..=24.0).contains(h))
                .ok_or_else(|| {
                    GridError::invalid(&shown, format!("{key:?}: expected an hour in 0..=24"))
                })
        };
        let lines = meta
            .get("line_to_maintenance")
            .and_then(Value::as_array)
            .and_then(|a| {
                a.iter()
                    .map(|n| n.as_str().map(String::from))
                    .collect::<Option<Vec<String>>>()
            })
            .ok_or_else(|| {
                GridError::invalid(
                    &shown,
                    "\"line_to_maintenance\": expected a list of line names",
                )
            })?;
        let days_of_week = match meta.get("maintenance_day_of_week") {
            None => (0..5).collect(),
            Some(v) => v
                .as_array()
                .and_then(|a| {
                    a.iter()
                        .map(|d| d.as_u64().filter(|&d| d < 7).map(|d| d as u32))
                        .collect::<Option<Vec<u32>>>()
                })
                .ok_or_else(|| {
                    GridError::invalid(
                        &shown,
                        "\"maintenance_day_of_week\": expected day numbers 0 (Monday) to 6",
                    )
                })?,
        };
        let (daily_proba, max_daily) = (
            monthly("daily_proba_per_month_maintenance")?,
            monthly("max_daily_number_per_month_maintenance")?,
        );
        // The hours matter only where maintenance can be drawn (grid2op reads them regardless).
        let (starting_hour, ending_hour) = if lines.is_empty() {
            (0.0, 0.0)
        } else {
            (
                hour("maintenance_starting_hour")?,
                hour("maintenance_ending_hour")?,
            )
        };
        Ok(MaintenanceRules {
            starting_hour,
            ending_hour,
            lines,
            daily_proba,
            max_daily,
            days_of_week,
        })
    }
}

/// The maintenance grid2op's class would draw for scenario folder `chronic` of `rows` rows, over
/// lines `line_names` (grid order): `[row][line]`, true = out. `uniform` draws in [0, 1).
pub fn draw(
    chronic: &Path,
    line_names: &[String],
    rows: usize,
    uniform: &mut dyn FnMut() -> f64,
) -> Result<Vec<Vec<bool>>, GridError> {
    let meta_path = chronic.join("maintenance_meta.json");
    let rules = MaintenanceRules::read(&meta_path)?;
    let mut out = vec![vec![false; line_names.len()]; rows];
    // grid2op keeps the listed lines as a set.
    let mut listed = rules.lines.clone();
    listed.sort();
    listed.dedup();
    let in_grid: Vec<usize> = (0..line_names.len())
        .filter(|&l| listed.binary_search(&line_names[l]).is_ok())
        .collect();
    if in_grid.is_empty() {
        return Ok(out);
    }
    if in_grid.len() != listed.len() {
        return Err(GridError::invalid(
            meta_path.display(),
            "some lines of line_to_maintenance are not in the grid (grid2op refuses it too)",
        ));
    }
    let (start, minutes_per_row) = start_and_interval(chronic)?;
    let per_day = (24 * 60 / minutes_per_row) as usize;
    let row_of_hour = |h: f64| (h * 60.0 / minutes_per_row as f64) as usize;
    let (begin, end) = (
        row_of_hour(rules.starting_hour),
        row_of_hour(rules.ending_hour),
    );
    let start_day = start.div_euclid(24 * 60);
    // The calendar days the rows span, the last left out.
    let last_day = (start + (rows.max(1) as i64 - 1) * minutes_per_row).div_euclid(24 * 60);
    for (k, day) in (start_day..last_day).enumerate() {
        if !rules.days_of_week.contains(&weekday(day)) {
            continue;
        }
        let month = (civil_from_days(day).1 - 1) as usize;
        let p = rules.daily_proba[month];
        let most = rules.max_daily[month].max(0.0) as usize;
        let mut drawn: Vec<usize> = (0..in_grid.len()).filter(|_| uniform() < p).collect();
        while drawn.len() > most {
            let at = ((uniform() * drawn.len() as f64) as usize).min(drawn.len() - 1);
            drawn.remove(at);
        }
        let first = k * per_day;
        for r in (first + begin)..(first + end).min(first + per_day) {
            let Some(row) = out.get_mut(r) else { break };
            for &j in &drawn {
                row[in_grid[j]] = true;
            }
        }
    }
    Ok(out)
}

/// Minutes since 1970-01-01 00:00 of `start_datetime.info` (`YYYY-MM-DD[ HH:MM[:SS]]`) and the
/// minutes of `time_interval.info` (`HH:MM[:SS]`).
pub fn start_and_interval(chronic: &Path) -> Result<(i64, i64), GridError> {
    let read = |name: &str| -> Result<(String, String), GridError> {
        let path = chronic.join(name);
        let shown = path.display().to_string();
        std::fs::read_to_string(&path)
            .map(|t| (t.trim().to_string(), shown.clone()))
            .map_err(|error| GridError::Io { path: shown, error })
    };
    let (start, shown) = read("start_datetime.info")?;
    let mut fields = start.split_whitespace();
    let date = fields.next().unwrap_or("");
    let time = fields.next().unwrap_or("00:00");
    let parts: Vec<i64> = date
        .split('-')
        .map(|p| p.parse::<i64>().ok())
        .collect::<Option<Vec<_>>>()
        .unwrap_or_default();
    let [y, m, d] = parts[..] else {
        return Err(GridError::invalid(
            shown,
            format!("{start:?} does not start with a date YYYY-MM-DD"),
        ));
    };
    if !(1..=12).contains(&m) || !(1..=31).contains(&d) {
        return Err(GridError::invalid(
            shown,
            format!("{start:?}: no such date"),
        ));
    }
    let clock: Vec<i64> = time
        .split(':')
        .map(|p| p.parse::<i64>().ok())
        .collect::<Option<Vec<_>>>()
        .unwrap_or_default();
    let minute_of_day = match clock[..] {
        [h, m] | [h, m, _] if (0..24).contains(&h) && (0..60).contains(&m) => h * 60 + m,
        _ => {
            return Err(GridError::invalid(
                shown,
                format!("{start:?}: the time after the date is not HH:MM"),
            ));
        }
    };
    let (interval, shown) = read("time_interval.info")?;
    let hm: Vec<i64> = interval
        .split(':')
        .map(|p| p.parse::<i64>().ok())
        .collect::<Option<Vec<_>>>()
        .unwrap_or_default();
    let minutes = match hm[..] {
        [h, m] | [h, m, _] if h >= 0 && m >= 0 && h * 60 + m > 0 => h * 60 + m,
        _ => {
            return Err(GridError::invalid(
                shown,
                format!("{interval:?} is not a positive HH:MM interval"),
            ));
        }
    };
    Ok((days_from_civil(y, m, d) * 24 * 60 + minute_of_day, minutes))
}

/// Days since 1970-01-01 of a proleptic Gregorian date (H. Hinnant's algorithm).
pub fn days_from_civil(y: i64, m: i64, d: i64) -> i64 {
    let y = if m <= 2 { y - 1 } else { y };
    let era = y.div_euclid(400);
    let yoe = y - era * 400;
    let mp = (m + 9) % 12;
    let doy = (153 * mp + 2) / 5 + d - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    era * 146_097 + doe - 719_468
}

/// Day of the week of a day number, 0 = Monday (1970-01-01 was a Thursday).
pub fn weekday(day: i64) -> u32 {
    (day + 3).rem_euclid(7) as u32
}

/// (year, month, day) of a day number (inverse of `days_from_civil`).
pub fn civil_from_days(z: i64) -> (i64, i64, i64) {
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    (y, m, d)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn civil_dates_round_trip() {
        assert_eq!(days_from_civil(1970, 1, 1), 0);
        assert_eq!(days_from_civil(2000, 3, 1), 11_017);
        for (y, m, d) in [(2050, 2, 13), (2050, 2, 28), (2048, 2, 29), (2019, 12, 31)] {
            assert_eq!(civil_from_days(days_from_civil(y, m, d)), (y, m, d));
        }
        assert_eq!(
            civil_from_days(days_from_civil(2050, 2, 28) + 1),
            (2050, 3, 1)
        );
    }
}
