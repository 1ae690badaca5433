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

/// The tables every chronic has (grid2op's GridStateFromFile needs them).
pub const REQUIRED_TABLES: [&str; 3] = ["load_p", "load_q", "prod_p"];
/// The tables a chronic may have; each has as many rows as `load_p` when present.
pub const OPTIONAL_TABLES: [&str; 7] = [
    "prod_v",
    "maintenance",
    "hazards",
    "load_p_forecasted",
    "load_q_forecasted",
    "prod_p_forecasted",
    "prod_v_forecasted",
];

/// The tables of a chronic in [`REQUIRED_TABLES`] then [`OPTIONAL_TABLES`] order: each stem,
/// whether it is required, and its file where there is one ([`find_table`]).
pub fn table_files(dir: &Path) -> Vec<(&'static str, bool, Option<PathBuf>)> {
    REQUIRED_TABLES
        .iter()
        .map(|s| (*s, true))
        .chain(OPTIONAL_TABLES.iter().map(|s| (*s, false)))
        .map(|(stem, required)| (stem, required, find_table(dir, stem)))
        .collect()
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
    let text = String::from_utf8(read_bytes(path)?)
        .map_err(|_| GridError::invalid(&shown, "not UTF-8 text"))?;
    parse_table(&text, max_rows, &shown)
}

/// A table file's bytes, decompressed when it is `.bz2`.
fn read_bytes(path: &Path) -> Result<Vec<u8>, GridError> {
    let raw = std::fs::read(path).map_err(|error| GridError::Io {
        path: path.display().to_string(),
        error,
    })?;
    decompress(path, raw)
}

/// `raw`, the bytes of the table file `path`, decompressed when it is `.bz2`.
pub fn decompress(path: &Path, raw: Vec<u8>) -> Result<Vec<u8>, GridError> {
    if path.extension().is_some_and(|e| e == "bz2") {
        let mut out = Vec::new();
        bzip2::read::BzDecoder::new(raw.as_slice())
            .read_to_end(&mut out)
            .map_err(|error| GridError::Io {
                path: path.display().to_string(),
                error,
            })?;
        Ok(out)
    } else {
        Ok(raw)
    }
}

/// The number of data rows of a chronics table (`read_table(path, None)?.rows.len()` for a
/// well-formed file) without parsing its values: blank lines skipped, the header not counted.
/// For the episode split, which only needs each chronic's length.
pub fn count_rows(path: &Path) -> Result<usize, GridError> {
    count_rows_in(path, &read_bytes(path)?)
}

/// [`count_rows`] of a table's (decompressed) text; `path` names it in the error.
pub fn count_rows_in(path: &Path, text: &[u8]) -> Result<usize, GridError> {
    let mut lines: usize = 0;
    let mut start = 0;
    for end in memchr::memchr_iter(b'\n', text).chain(std::iter::once(text.len())) {
        if !text[start..end].trim_ascii().is_empty() {
            lines += 1;
        }
        start = end + 1;
    }
    lines
        .checked_sub(1)
        .ok_or_else(|| GridError::invalid(path.display(), "empty file: no header row"))
}

/// The non-blank lines of a text table with their 1-based line numbers in the file, for errors
/// that name both the data row (0-based, as `row_by_names` and the episodes count them) and the
/// line an editor shows.
pub fn numbered_lines(text: &str) -> impl Iterator<Item = (usize, &str)> {
    text.lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(n, l)| (n + 1, l))
}

pub fn parse_table(text: &str, max_rows: Option<usize>, path: &str) -> Result<Table, GridError> {
    let mut lines = numbered_lines(text);
    let (_, header) = lines
        .next()
        .ok_or_else(|| GridError::invalid(path, "empty file: no header row"))?;
    let columns: Vec<String> = header.split(';').map(|c| c.trim().to_string()).collect();
    let mut rows = Vec::new();
    for (i, (line_no, line)) in lines.enumerate() {
        if max_rows.is_some_and(|m| rows.len() >= m) {
            break;
        }
        // The width is checked before any value is parsed (so a short row is reported as such),
        // and each row is parsed straight into a vector of its final size.
        let cells = line.bytes().filter(|&b| b == b';').count() + 1;
        if cells != columns.len() {
            return Err(GridError::invalid(
                path,
                format!(
                    "row {i} (line {line_no}): {cells} values for {} columns",
                    columns.len()
                ),
            ));
        }
        let mut row = Vec::with_capacity(cells);
        // A one-char array pattern: cheaper than `split(';')`'s memchr search on short cells.
        for (c, name) in line.split([';']).zip(&columns) {
            let v: f32 = c.trim().parse().map_err(|_| {
                GridError::invalid(
                    path,
                    format!("row {i} (line {line_no}) column {name:?}: {c:?} is not a number"),
                )
            })?;
            if !v.is_finite() {
                return Err(GridError::invalid(
                    path,
                    format!("row {i} (line {line_no}) column {name:?}: {v}"),
                ));
            }
            row.push(f64::from(v));
        }
        rows.push(row);
    }
    Ok(Table { columns, rows })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `count_rows` agrees with the parser on every shipped chronic (plain and .bz2) and on
    /// blank lines, CRLF line ends and a missing final newline.
    #[test]
    fn count_rows_agrees_with_read_table() {
        let root = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("data");
        let mut checked = 0;
        for grid in ["l2rpn_case14_sandbox", "rte_case14_realistic"] {
            let mut dirs: Vec<_> = std::fs::read_dir(root.join(grid).join("chronics"))
                .expect("chronics")
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.is_dir())
                .collect();
            dirs.sort();
            for dir in dirs {
                for name in ["load_p", "prod_p", "load_q_forecasted"] {
                    let Some(table) = find_table(&dir, name) else {
                        continue;
                    };
                    let parsed = read_table(&table, None).expect("parses").rows.len();
                    assert_eq!(
                        count_rows(&table).expect("counts"),
                        parsed,
                        "{}",
                        table.display()
                    );
                    checked += 1;
                }
            }
        }
        assert!(checked >= 6, "only {checked} tables");
        let dir = std::env::temp_dir().join(format!("gridsentry-rows-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        for (k, text) in [
            "a;b\r\n1;2\r\n\r\n3;4\r\n",
            "a;b\n\n1;2\n3;4",
            "  \na;b\n1;2\n \n3;4\n\n",
        ]
        .iter()
        .enumerate()
        {
            let f = dir.join(format!("t{k}.csv"));
            std::fs::write(&f, text).expect("write");
            let parsed = read_table(&f, None).expect("parses").rows.len();
            assert_eq!(
                (count_rows(&f).expect("counts"), parsed),
                (2, 2),
                "{text:?}"
            );
        }
        let empty = dir.join("empty.csv");
        std::fs::write(&empty, "\n \n").expect("write");
        assert!(count_rows(&empty).is_err() && read_table(&empty, None).is_err());
        let _ = std::fs::remove_dir_all(&dir);
    }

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
        assert!(
            msg.contains("x.csv") && msg.contains("row 0 (line 2) column \"b\""),
            "{msg}"
        );
        // Blank lines count in the file's line numbers, not in the rows.
        let msg = parse_table("\na;b\n1;2\n\n3;NaN\n", None, "x.csv")
            .expect_err("nan")
            .to_string();
        assert!(
            msg.contains("row 1 (line 5) column \"b\"") && msg.contains("NaN"),
            "{msg}"
        );
    }

    #[test]
    fn a_row_of_the_wrong_width_is_named_before_its_values() {
        for (text, width) in [("a;b\n1;2\n3\n", 1), ("a;b\n1;2\n3;x;5\n", 3)] {
            let msg = parse_table(text, None, "x.csv")
                .expect_err("wrong width")
                .to_string();
            assert!(
                msg.contains("x.csv")
                    && msg.contains(&format!("row 1 (line 3): {width} values for 2 columns")),
                "{msg}"
            );
        }
        let t = parse_table("a;b\r\n 1 ; 2\r\n\r\n3;4", None, "x.csv").expect("valid");
        assert_eq!(t.rows, vec![vec![1.0, 2.0], vec![3.0, 4.0]]);
    }
}
