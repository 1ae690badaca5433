//! One scenario (a grid2op chronics folder) held in memory: per-row load and generator injections,
//! voltage setpoints, maintenance and hazards, mapped to the network's element order by name.

use std::path::{Path, PathBuf};

use super::chronics::{self, Table};
use crate::grid::{GridError, Network};

/// (rows until the next maintenance row, that outage's length in rows); None: no maintenance
/// ahead.
pub type MaintenanceAhead = Option<(u32, u32)>;

#[derive(Clone, Debug)]
pub struct Scenario {
    pub name: String,
    pub dir: PathBuf,
    /// [row][element] in the network's order.
    pub load_p: Vec<Vec<f64>>,
    pub load_q: Vec<Vec<f64>>,
    pub prod_p: Vec<Vec<f64>>,
    /// Generator voltage setpoints (kV), if the chronic has them.
    pub prod_v: Option<Vec<Vec<f64>>>,
    /// Lines forced out by maintenance / hazards per row (true = out), if given.
    pub maintenance: Option<Vec<Vec<bool>>>,
    /// From `maintenance`, per row and line: (rows until the next maintenance row, that
    /// outage's length in rows), None when no maintenance follows. Precomputed so that an
    /// observation costs O(lines), not a scan of the rest of the chronic.
    pub maintenance_ahead: Option<Vec<Vec<MaintenanceAhead>>>,
    pub hazards: Option<Vec<Vec<bool>>>,
    /// 5-minute-ahead forecasts: row t is the forecast issued at row t for t + 1.
    pub forecast: Option<Forecast>,
    pub start_datetime: Option<String>,
}

#[derive(Clone, Debug)]
pub struct Forecast {
    pub load_p: Vec<Vec<f64>>,
    pub load_q: Vec<Vec<f64>>,
    pub prod_p: Vec<Vec<f64>>,
    pub prod_v: Option<Vec<Vec<f64>>>,
}

impl Scenario {
    pub fn rows(&self) -> usize {
        self.load_p.len()
    }

    /// Extend every per-row table to `rows` rows (at least), each new row a copy of the last:
    /// injections held where the scenario ends (the planner's look-ahead past a live state's
    /// one-step forecast). A table without rows stays empty.
    pub fn hold_last_row(&mut self, rows: usize) {
        fn hold<T: Clone>(table: &mut Vec<T>, rows: usize) {
            while table.len() < rows {
                let Some(last) = table.last().cloned() else {
                    return;
                };
                table.push(last);
            }
        }
        hold(&mut self.load_p, rows);
        hold(&mut self.load_q, rows);
        hold(&mut self.prod_p, rows);
        if let Some(v) = &mut self.prod_v {
            hold(v, rows);
        }
        for flags in [&mut self.maintenance, &mut self.hazards]
            .into_iter()
            .flatten()
        {
            hold(flags, rows);
        }
        if let Some(m) = &mut self.maintenance_ahead {
            hold(m, rows);
        }
        if let Some(f) = &mut self.forecast {
            hold(&mut f.load_p, rows);
            hold(&mut f.load_q, rows);
            hold(&mut f.prod_p, rows);
            if let Some(v) = &mut f.prod_v {
                hold(v, rows);
            }
        }
    }

    /// `maintenance_ahead` of these flags: one backward pass over the rows.
    pub fn maintenance_ahead(flags: &[Vec<bool>]) -> Vec<Vec<MaintenanceAhead>> {
        let mut ahead = vec![Vec::new(); flags.len()];
        let mut next: Vec<MaintenanceAhead> = vec![None; flags.first().map_or(0, Vec::len)];
        for (r, row) in flags.iter().enumerate().rev() {
            for (l, &out) in row.iter().enumerate() {
                next[l] = if out {
                    // Inside (or at the start of) an outage: it lasts one more row than from r + 1.
                    let rest = next[l].filter(|&(d, _)| d == 0).map_or(0, |(_, len)| len);
                    Some((0, rest + 1))
                } else {
                    next[l].map(|(d, len)| (d + 1, len))
                };
            }
            ahead[r].clone_from(&next);
        }
        ahead
    }

    pub fn load(dir: &Path, net: &Network) -> Result<Scenario, GridError> {
        Scenario::load_with_horizons(dir, net, 1)
    }

    /// `load` for a dataset whose forecast files hold `horizons` rows per chronic row (grid2op's
    /// `h_forecast`: row t's forecasts for t + 1, t + 2, ... in a row each); the first horizon's
    /// rows are kept.
    pub fn load_with_horizons(
        dir: &Path,
        net: &Network,
        horizons: usize,
    ) -> Result<Scenario, GridError> {
        let shown = dir.display().to_string();
        let read = |stem: &str| -> Result<Option<(Table, String)>, GridError> {
            match chronics::find_table(dir, stem) {
                Some(p) => Ok(Some((
                    chronics::read_table(&p, None)?,
                    p.display().to_string(),
                ))),
                None => Ok(None),
            }
        };
        let required = |stem: &str| -> Result<(Table, String), GridError> {
            read(stem)?.ok_or_else(|| {
                GridError::invalid(&shown, format!("missing {stem}.csv or {stem}.csv.bz2"))
            })
        };
        let load_names: Vec<String> = net.loads.iter().map(|l| l.name.clone()).collect();
        let gen_names: Vec<String> = net.gens.iter().map(|g| g.name.clone()).collect();
        let line_names: Vec<String> = net.branches.iter().map(|b| b.name.clone()).collect();
        let by_name =
            |(t, path): &(Table, String), names: &[String]| -> Result<Vec<Vec<f64>>, GridError> {
                let columns = t
                    .column_indices(names)
                    .map_err(|m| GridError::invalid(path, m))?;
                Ok(t.rows
                    .iter()
                    .map(|row| columns.iter().map(|&c| row[c]).collect())
                    .collect())
            };
        let load_p = by_name(&required("load_p")?, &load_names)?;
        let load_q = by_name(&required("load_q")?, &load_names)?;
        let prod_p = by_name(&required("prod_p")?, &gen_names)?;
        let prod_v = match read("prod_v")? {
            Some(t) => Some(by_name(&t, &gen_names)?),
            None => None,
        };
        let flags = |stem: &str| -> Result<Option<Vec<Vec<bool>>>, GridError> {
            match read(stem)? {
                Some(t) => Ok(Some(
                    by_name(&t, &line_names)?
                        .into_iter()
                        .map(|row| row.into_iter().map(|v| v != 0.0).collect())
                        .collect(),
                )),
                None => Ok(None),
            }
        };
        let forecast = match (
            read("load_p_forecasted")?,
            read("load_q_forecasted")?,
            read("prod_p_forecasted")?,
        ) {
            (Some(lp), Some(lq), Some(pp)) => {
                let first_horizon =
                    |t: &(Table, String), names: &[String]| -> Result<Vec<Vec<f64>>, GridError> {
                        let rows = by_name(t, names)?;
                        if horizons <= 1 {
                            return Ok(rows);
                        }
                        if rows.len() % horizons != 0 {
                            return Err(GridError::invalid(
                                &t.1,
                                format!(
                                    "{} rows is not a whole number of rows of {horizons} forecast \
                                 horizons (the dataset's h_forecast)",
                                    rows.len()
                                ),
                            ));
                        }
                        Ok(rows.into_iter().step_by(horizons).collect())
                    };
                Some(Forecast {
                    load_p: first_horizon(&lp, &load_names)?,
                    load_q: first_horizon(&lq, &load_names)?,
                    prod_p: first_horizon(&pp, &gen_names)?,
                    prod_v: match read("prod_v_forecasted")? {
                        Some(t) => Some(first_horizon(&t, &gen_names)?),
                        None => None,
                    },
                })
            }
            _ => None,
        };
        let maintenance = flags("maintenance")?;
        let hazards = flags("hazards")?;
        let n = load_p.len();
        let optional_len = |t: &Option<Vec<Vec<f64>>>| t.as_ref().map(Vec::len);
        let flags_len = |t: &Option<Vec<Vec<bool>>>| t.as_ref().map(Vec::len);
        let lengths = [
            ("load_q", Some(load_q.len())),
            ("prod_p", Some(prod_p.len())),
            ("prod_v", optional_len(&prod_v)),
            ("maintenance", flags_len(&maintenance)),
            ("hazards", flags_len(&hazards)),
            (
                "load_p_forecasted",
                forecast.as_ref().map(|f| f.load_p.len()),
            ),
            (
                "load_q_forecasted",
                forecast.as_ref().map(|f| f.load_q.len()),
            ),
            (
                "prod_p_forecasted",
                forecast.as_ref().map(|f| f.prod_p.len()),
            ),
            (
                "prod_v_forecasted",
                forecast.as_ref().and_then(|f| optional_len(&f.prod_v)),
            ),
        ];
        for (what, len) in lengths {
            let Some(len) = len else { continue };
            if len != n {
                return Err(GridError::invalid(
                    &shown,
                    format!("{what} has {len} rows, load_p has {n}"),
                ));
            }
        }
        if n < 2 {
            return Err(GridError::invalid(
                &shown,
                format!("a scenario needs at least 2 rows, found {n}"),
            ));
        }
        let start_datetime = std::fs::read_to_string(dir.join("start_datetime.info"))
            .ok()
            .map(|s| s.trim().to_string());
        Ok(Scenario {
            name: dir
                .file_name()
                .map(|f| f.to_string_lossy().into_owned())
                .unwrap_or_default(),
            dir: dir.to_path_buf(),
            load_p,
            load_q,
            prod_p,
            prod_v,
            maintenance_ahead: maintenance.as_deref().map(Scenario::maintenance_ahead),
            maintenance,
            hazards,
            forecast,
            start_datetime,
        })
    }
}

#[cfg(test)]
mod maintenance_ahead_tests {
    use super::Scenario;

    /// The precomputed table equals the direct definition: the first flagged row at or after r,
    /// and the length of the run of flagged rows that starts there.
    #[test]
    fn equals_a_forward_scan() {
        let mut seed: u64 = 7;
        let mut bit = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 60) < 3
        };
        let flags: Vec<Vec<bool>> = (0..300).map(|_| (0..5).map(|_| bit()).collect()).collect();
        let ahead = Scenario::maintenance_ahead(&flags);
        for (r, row) in ahead.iter().enumerate() {
            for (l, got) in row.iter().enumerate() {
                let want = (r..flags.len()).find(|&k| flags[k][l]).map(|next| {
                    let len = flags[next..].iter().take_while(|f| f[l]).count();
                    ((next - r) as u32, len as u32)
                });
                assert_eq!(*got, want, "row {r}, line {l}");
            }
        }
    }
}

#[cfg(test)]
mod row_count_tests {
    use super::Scenario;
    use std::path::{Path, PathBuf};

    /// A copy of the sandbox's first chronic (decompressed) in a fresh temporary folder.
    fn chronic_copy(tag: &str) -> (PathBuf, crate::grid::Network) {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("data/l2rpn_case14_sandbox");
        let ds = crate::grid::grid2op::load(&root).expect("sandbox");
        let src = &ds.chronics[0];
        let dir = std::env::temp_dir().join(format!("gs_rows_{tag}_{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("temp dir");
        for entry in std::fs::read_dir(src).expect("chronic") {
            let path = entry.expect("entry").path();
            let name = path
                .file_name()
                .expect("name")
                .to_string_lossy()
                .into_owned();
            let bytes = std::fs::read(&path).expect("read");
            match name.strip_suffix(".bz2") {
                Some(plain) => {
                    let mut text = Vec::new();
                    std::io::Read::read_to_end(
                        &mut bzip2::read::BzDecoder::new(&bytes[..]),
                        &mut text,
                    )
                    .expect("bz2");
                    std::fs::write(dir.join(plain), text).expect("write");
                }
                None => std::fs::write(dir.join(&name), bytes).expect("write"),
            }
        }
        (dir, ds.network)
    }

    /// Every optional table shorter than load_p is refused at load, naming the table (it used to
    /// index out of bounds mid-episode).
    #[test]
    fn short_optional_tables_are_refused() {
        let (dir, net) = chronic_copy("base");
        let rows = Scenario::load(&dir, &net).expect("the copy loads").rows();
        for stem in [
            "prod_v",
            "load_p_forecasted",
            "prod_v_forecasted",
            "maintenance",
        ] {
            let (dir, net) = chronic_copy(stem);
            let path = dir.join(format!("{stem}.csv"));
            let text = match std::fs::read_to_string(&path) {
                Ok(t) => t,
                // the sandbox ships no maintenance table: write one of zeros
                Err(_) => {
                    let header: Vec<String> = net.branches.iter().map(|b| b.name.clone()).collect();
                    let zeros = vec!["0"; header.len()].join(";");
                    let mut t = header.join(";");
                    for _ in 0..rows {
                        t.push('\n');
                        t.push_str(&zeros);
                    }
                    t.push('\n');
                    t
                }
            };
            std::fs::write(&path, &text).expect("write");
            Scenario::load(&dir, &net).unwrap_or_else(|e| panic!("{stem} with all rows: {e}"));
            let short: String = text
                .lines()
                .take(rows - 5)
                .map(|l| format!("{l}\n"))
                .collect();
            std::fs::write(&path, short).expect("write");
            let err = Scenario::load(&dir, &net).err().map(|e| e.to_string());
            let err = err.unwrap_or_else(|| panic!("a short {stem} was accepted"));
            assert!(
                err.contains(&format!("{stem} has {} rows, load_p has {rows}", rows - 6)),
                "{err}"
            );
            let _ = std::fs::remove_dir_all(&dir);
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
}
