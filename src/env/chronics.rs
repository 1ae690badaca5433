//! grid2op chronics: one folder per scenario holding `;`-separated tables (`load_p`, `load_q`,
//! `prod_p`, `prod_v`, forecasts, maintenance, hazards) as `.csv` or `.csv.bz2`, with a header of
//! element names. Values are read as f32 (as grid2op stores them) and widened to f64.

use std::io::Read;
use std::path::{Path, PathBuf};

use crate::grid::GridError;

/// One table: element names and rows of values.
#[derive(Clone, Debug, PartialEq)]
pub struct Table {
    pub columns: Vec<String>,
    pub rows: Vec<Vec<f64>>,
}

impl Table {
    /// The column of each of `names` (columns are matched by name).
    pub fn column_indices(&self, names: &[String]) -> Result<Vec<usize>, String> {
        names
            .iter()
            .map(|n| {
                self.columns
                    .iter()
                    .position(|c| c == n)
                    .ok_or_else(|| format!("no column named {n:?}"))
            })
            .collect()
    }

    /// Values of row `row` reordered to follow `names` (columns are matched by name).
    pub fn row_by_names(
        &self,
        row: usize,
        names: &[String],
        what: &str,
    ) -> Result<Vec<f64>, String> {
        let values = self.rows.get(row).ok_or_else(|| {
            format!(
                "{what}: row {row} does not exist ({} rows)",
                self.rows.len()
            )
        })?;
        let columns = self
            .column_indices(names)
            .map_err(|m| format!("{what}: {m}"))?;
        Ok(columns.iter().map(|&c| values[c]).collect())
    }
}

/// Find `<dir>/<stem>.csv` or `<dir>/<stem>.csv.bz2`.
pub fn find_table(dir: &Path, stem: &str) -> Option<PathBuf> {
    ["csv", "csv.bz2"]
        .iter()
        .map(|ext| dir.join(format!("{stem}.{ext}")))
        .find(|p| p.is_file())
}

/// Read a chronics table (plain or bzip2-compressed), at most `max_rows` data rows.
pub fn read_table(path: &Path, max_rows: Option<usize>) -> Result<Table, GridError> {
    let shown = path.display().to_string();
    let io = |source| GridError::Io {
        path: shown.clone(),
        error: source,
    };
    let raw = std::fs::read(path).map_err(io)?;
    let text = if path.extension().is_some_and(|e| e == "bz2") {
        let mut out = String::new();
        bzip2::read::BzDecoder::new(raw.as_slice())
            .read_to_string(&mut out)
            .map_err(io)?;
        out
    } else {
        String::from_utf8(raw).map_err(|_| GridError::invalid(&shown, "not UTF-8 text"))?
    };
    parse_table(&text, max_rows, &shown)
}

pub fn parse_table(text: &str, max_rows: Option<usize>, path: &str) -> Result<Table, GridError> {
    let mut lines = text.lines().filter(|l| !l.trim().is_empty());
    let header = lines
        .next()
        .ok_or_else(|| GridError::invalid(path, "empty file: no header row"))?;
    let columns: Vec<String> = header.split(';').map(|c| c.trim().to_string()).collect();
    let mut rows = Vec::new();
    for (i, line) in lines.enumerate() {
        if max_rows.is_some_and(|m| rows.len() >= m) {
            break;
        }
        let cells: Vec<&str> = line.split(';').collect();
        if cells.len() != columns.len() {
            return Err(GridError::invalid(
                path,
                format!(
                    "row {i}: {} values for {} columns",
                    cells.len(),
                    columns.len()
                ),
            ));
        }
        let row = cells
            .iter()
            .zip(&columns)
            .map(|(c, name)| {
                let v: f32 = c.trim().parse().map_err(|_| {
                    GridError::invalid(
                        path,
                        format!("row {i} column {name:?}: {c:?} is not a number"),
                    )
                })?;
                if !v.is_finite() {
                    return Err(GridError::invalid(
                        path,
                        format!("row {i} column {name:?}: {v}"),
                    ));
                }
                Ok(f64::from(v))
            })
            .collect::<Result<Vec<f64>, GridError>>()?;
        rows.push(row);
    }
    Ok(Table { columns, rows })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_by_name_as_f32() {
        let t = parse_table("b;a\n1.1;2\n3;4\n", None, "x.csv").expect("valid");
        let row = t
            .row_by_names(0, &["a".into(), "b".into()], "x")
            .expect("names exist");
        assert_eq!(row, vec![2.0, f64::from(1.1f32)]);
    }

    #[test]
    fn bad_cell_is_named() {
        let msg = parse_table("a;b\n1;x\n", None, "x.csv")
            .expect_err("bad")
            .to_string();
        assert!(msg.contains("x.csv") && msg.contains("\"b\""), "{msg}");
        let msg = parse_table("a;b\n1;NaN\n", None, "x.csv")
            .expect_err("nan")
            .to_string();
        assert!(msg.contains("NaN"), "{msg}");
    }
}
