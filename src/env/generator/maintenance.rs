//! Maintenance of a generated scenario drawn from a dataset's maintenance rules
//! ([`MaintenanceRules`], `maintenance_meta.json`) as grid2op 1.12.6's
//! `GridStateFromFileWithForecastsWithMaintenance` draws it: on each whole day whose day of the
//! week is a maintenance day, each listed line is maintained with the month's daily probability;
//! when more lines than the month's most are drawn, lines are left out at random until the most
//! remain; a maintained line is out from `starting_hour` to `ending_hour`, counted in rows from the
//! day's first row as grid2op counts them (days of 288 rows from row 0: in a scenario starting at
//! 23:55, 9 h to 17 h are rows 108 to 203, 08:55 to 16:50, as the datasets' `maintenance.csv`
//! files have them). One difference: grid2op takes the month and day of the week of the date of
//! the day's row 0 (the day before, for a 23:55 start); this draw takes those of the date on which
//! the maintenance falls. The draws come from gridsentry's generator stream, not numpy's.

use super::Rng;
use crate::grid::generated_maintenance::{MaintenanceRules, civil_from_days, weekday};
use crate::grid::{GridError, Network};

/// Per row and line, whether the line is out for maintenance. `start_minute` is row 0's time
/// (minutes since 1970-01-01), rows `minutes_per_row` apart (a divisor of an hour).
#[allow(clippy::too_many_arguments)]
pub(super) fn draw(
    rules: &MaintenanceRules,
    net: &Network,
    start_minute: i64,
    minutes_per_row: usize,
    rows: usize,
    rng: &mut Rng,
    shown: &str,
) -> Result<Vec<Vec<bool>>, GridError> {
    let lines = rules
        .lines
        .iter()
        .map(|name| {
            net.branches
                .iter()
                .position(|b| &b.name == name)
                .ok_or_else(|| {
                    GridError::invalid(
                        shown,
                        format!("line_to_maintenance names {name:?}, which the grid does not have"),
                    )
                })
        })
        .collect::<Result<Vec<usize>, _>>()?;
    let mut out = vec![vec![false; net.branches.len()]; rows];
    if lines.is_empty() {
        return Ok(out);
    }
    let rows_per_hour = 60 / minutes_per_row.max(1);
    let rows_per_day = 24 * rows_per_hour;
    let begin = (rules.starting_hour * rows_per_hour as f64) as usize;
    let end = (rules.ending_hour * rows_per_hour as f64) as usize;
    // grid2op leaves out the scenario's last date (datelist[:-1]): only whole days get maintenance.
    for d in 0..rows / rows_per_day {
        let first = d * rows_per_day;
        let day = (start_minute + ((first + begin) * minutes_per_row) as i64).div_euclid(24 * 60);
        if !rules.days_of_week.contains(&weekday(day)) {
            continue;
        }
        let month = (civil_from_days(day).1 - 1) as usize;
        let (p, most) = (rules.daily_proba[month], rules.max_daily[month]);
        let mut chosen: Vec<usize> = lines
            .iter()
            .copied()
            .filter(|_| rng.uniform() < p)
            .collect();
        let most = most.max(0.0) as usize;
        while chosen.len() > most {
            let k = rng.below(chosen.len());
            chosen.remove(k);
        }
        for r in first + begin..(first + end).min(rows) {
            for &l in &chosen {
                out[r][l] = true;
            }
        }
    }
    Ok(out)
}
