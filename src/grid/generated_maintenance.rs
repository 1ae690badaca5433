//! grid2op's `GridStateFromFileWithForecastsWithMaintenance` draws each scenario's maintenance at
//! reset from the scenario's `maintenance_meta.json`: on every day of the scenario but its last
//! that falls on a maintenance weekday (Monday to Friday unless `maintenance_day_of_week` says
//! otherwise), each listed line is out with the month's daily probability from the starting to
//! the ending hour, at most the month's most per day (the excess is dropped at random). [`draw`]
//! follows `_generate_matenance_static`, its quirks included: day k covers rows k · rows-per-day
//! onwards whatever the hour of the first row, and the k-th drawn flag goes to the k-th
//! maintenance line in grid order. The draws come from the caller's uniform generator (not
//! numpy's): tests replay grid2op's schedule instead.

use std::path::Path;

use serde_json::Value;

use super::GridError;

/// A scenario's `maintenance_meta.json`.
#[derive(Clone, Debug, PartialEq)]
pub struct MaintenanceMeta {
    pub starting_hour: f64,
    pub ending_hour: f64,
    pub lines: Vec<String>,
    pub daily_proba_per_month: [f64; 12],
    pub max_daily_number_per_month: [usize; 12],
    /// Weekdays (Monday = 0) on which maintenance may start.
    pub days_of_week: Vec<u32>,
}

impl MaintenanceMeta {
    pub fn read(chronic: &Path) -> Result<MaintenanceMeta, GridError> {
        let path = chronic.join("maintenance_meta.json");
        let shown = path.display().to_string();
        let text = std::fs::read_to_string(&path).map_err(|error| GridError::Io {
            path: shown.clone(),
            error,
        })?;
        let meta: Value = serde_json::from_str(&text)
            .map_err(|e| GridError::invalid(&shown, format!("not valid JSON: {e}")))?;
        let bad = |what: String| GridError::invalid(&shown, what);
        let monthly = |key: &str| -> Result<[f64; 12], GridError> {
            meta.get(key)
                .and_then(Value::as_array)
                .filter(|a| a.len() == 12)
                .and_then(|a| a.iter().map(Value::as_f64).collect::<Option<Vec<f64>>>())
                .and_then(|v| <[f64; 12]>::try_from(v).ok())
                .ok_or_else(|| bad(format!("{key:?}: expected 12 numbers")))
        };
        let proba = monthly("daily_proba_per_month_maintenance")?;
        if let Some(p) = proba.iter().find(|p| !(0.0..=1.0).contains(*p)) {
            return Err(bad(format!("daily probability {p} is not in [0, 1]")));
        }
        let most = monthly("max_daily_number_per_month_maintenance")?;
        if let Some(m) = most.iter().find(|m| **m < 0.0 || m.fract() != 0.0) {
            return Err(bad(format!("most per day {m} is not a whole number")));
        }
        let hour = |key: &str| -> Result<f64, GridError> {
            meta.get(key)
                .and_then(Value::as_f64)
                .filter(|h| (0.0..=24.0).contains(h))
                .ok_or_else(|| bad(format!("{key:?}: expected an hour in [0, 24]")))
        };
        let mut lines: Vec<String> = meta
            .get("line_to_maintenance")
            .and_then(Value::as_array)
            .and_then(|a| a.iter().map(|v| v.as_str().map(str::to_string)).collect())
            .ok_or_else(|| bad("\"line_to_maintenance\": expected a list of line names".into()))?;
        // grid2op keeps them as a set.
        lines.sort();
        lines.dedup();
        let days_of_week = match meta.get("maintenance_day_of_week") {
            None => (0..5).collect(),
            Some(v) => v
                .as_array()
                .and_then(|a| {
                    a.iter()
                        .map(|d| d.as_u64().filter(|d| *d < 7).map(|d| d as u32))
                        .collect()
                })
                .ok_or_else(|| bad("\"maintenance_day_of_week\": expected weekdays 0..6".into()))?,
        };
        Ok(MaintenanceMeta {
            starting_hour: hour("maintenance_starting_hour")?,
            ending_hour: hour("maintenance_ending_hour")?,
            lines,
            daily_proba_per_month: proba,
            max_daily_number_per_month: most.map(|m| m as usize),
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
    let meta = MaintenanceMeta::read(chronic)?;
    let mut out = vec![vec![false; line_names.len()]; rows];
    let in_grid: Vec<usize> = (0..line_names.len())
        .filter(|&l| meta.lines.binary_search(&line_names[l]).is_ok())
        .collect();
    if in_grid.is_empty() {
        return Ok(out);
    }
    if in_grid.len() != meta.lines.len() {
        return Err(GridError::invalid(
            chronic.join("maintenance_meta.json").display(),
            "some lines of line_to_maintenance are not in the grid (grid2op refuses it too)",
        ));
    }
    let (start_day, start_minute, minutes_per_row) = start_and_interval(chronic)?;
    let per_day = (24 * 60 / minutes_per_row) as usize;
    let row_of_hour = |h: f64| (h * 60.0 / minutes_per_row as f64) as usize;
    let (begin, end) = (
        row_of_hour(meta.starting_hour),
        row_of_hour(meta.ending_hour),
    );
    // The calendar days the rows span, the last left out.
    let last_day =
        start_day + (start_minute + (rows.max(1) as i64 - 1) * minutes_per_row) / (24 * 60);
    for (k, day) in (start_day..last_day).enumerate() {
        let weekday = (day + 3).rem_euclid(7) as u32;
        if !meta.days_of_week.contains(&weekday) {
            continue;
        }
        let month = (civil_from_days(day).1 - 1) as usize;
        let p = meta.daily_proba_per_month[month];
        let most = meta.max_daily_number_per_month[month];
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

/// Day number (days since 1970-01-01) and minute of the day of `start_datetime.info`, and minutes
/// of `time_interval.info`.
fn start_and_interval(chronic: &Path) -> Result<(i64, i64, i64), GridError> {
    let read = |name: &str| -> Result<(String, String), GridError> {
        let path = chronic.join(name);
        let shown = path.display().to_string();
        std::fs::read_to_string(&path)
            .map(|t| (t.trim().to_string(), shown.clone()))
            .map_err(|error| GridError::Io { path: shown, error })
    };
    let (start, shown) = read("start_datetime.info")?;
    let date = start.split_whitespace().next().unwrap_or("");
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
    let clock: Vec<i64> = start
        .split_whitespace()
        .nth(1)
        .unwrap_or("00:00")
        .split(':')
        .map(|p| p.parse::<i64>().ok())
        .collect::<Option<Vec<_>>>()
        .unwrap_or_default();
    let start_minute = match clock[..] {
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
    Ok((days_from_civil(y, m, d), start_minute, minutes))
}

/// Days since 1970-01-01 of a proleptic Gregorian date (H. Hinnant's algorithm).
fn days_from_civil(y: i64, m: i64, d: i64) -> i64 {
    let y = if m <= 2 { y - 1 } else { y };
    let era = y.div_euclid(400);
    let yoe = y - era * 400;
    let mp = (m + 9) % 12;
    let doy = (153 * mp + 2) / 5 + d - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    era * 146_097 + doe - 719_468
}

/// (year, month, day) of a day number (inverse of `days_from_civil`).
fn civil_from_days(z: i64) -> (i64, i64, i64) {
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
