//! pandapower's JSON network format (`grid.json` of grid2op datasets): DataFrames serialised with
//! pandas' `orient="split"` inside `{"_module", "_class", "_object"}` wrappers. This module only
//! reads tables; `grid2op.rs` turns them into a [`super::Network`] with pandapower's per-unit rules.

use std::collections::HashMap;

use serde_json::Value;

use super::GridError;

/// One pandapower table: column name → cells, rows in index order.
pub struct Table {
    pub name: String,
    columns: HashMap<String, usize>,
    pub index: Vec<i64>,
    rows: Vec<Vec<Value>>,
    path: String,
}

pub struct PandapowerNet {
    pub sn_mva: f64,
    pub f_hz: f64,
    tables: HashMap<String, Value>,
    path: String,
}

impl PandapowerNet {
    pub fn parse(text: &str, path: &str) -> Result<PandapowerNet, GridError> {
        let root: Value = serde_json::from_str(text)
            .map_err(|e| GridError::invalid(path, format!("not valid JSON: {e}")))?;
        let object = root
            .get("_object")
            .and_then(Value::as_object)
            .ok_or_else(|| {
                GridError::invalid(path, "not a pandapower network: no \"_object\" map")
            })?;
        let number = |key: &str, default: f64| -> Result<f64, GridError> {
            match object.get(key) {
                None | Some(Value::Null) => Ok(default),
                Some(v) => v.as_f64().ok_or_else(|| {
                    GridError::invalid(path, format!("field {key:?} is not a number"))
                }),
            }
        };
        Ok(PandapowerNet {
            sn_mva: number("sn_mva", 1.0)?,
            f_hz: number("f_hz", 50.0)?,
            tables: object.iter().map(|(k, v)| (k.clone(), v.clone())).collect(),
            path: path.to_string(),
        })
    }

    /// A table by name; a missing or absent table reads as empty.
    pub fn table(&self, name: &str) -> Result<Table, GridError> {
        let path = &self.path;
        let empty = || Table {
            name: name.to_string(),
            columns: HashMap::new(),
            index: vec![],
            rows: vec![],
            path: path.clone(),
        };
        let Some(wrapper) = self.tables.get(name) else {
            return Ok(empty());
        };
        let inner = match wrapper.get("_object") {
            Some(Value::String(s)) => serde_json::from_str::<Value>(s).map_err(|e| {
                GridError::invalid(
                    path,
                    format!("table {name:?}: embedded JSON is invalid: {e}"),
                )
            })?,
            Some(v @ Value::Object(_)) => v.clone(),
            _ => return Ok(empty()),
        };
        let columns: Vec<String> = inner
            .get("columns")
            .and_then(Value::as_array)
            .ok_or_else(|| GridError::invalid(path, format!("table {name:?}: no \"columns\"")))?
            .iter()
            .map(|c| match c {
                Value::String(s) => s.clone(),
                other => other.to_string(),
            })
            .collect();
        let index: Vec<i64> = inner
            .get("index")
            .and_then(Value::as_array)
            .ok_or_else(|| GridError::invalid(path, format!("table {name:?}: no \"index\"")))?
            .iter()
            .map(|v| {
                v.as_i64().ok_or_else(|| {
                    GridError::invalid(path, format!("table {name:?}: index {v} is not an integer"))
                })
            })
            .collect::<Result<_, _>>()?;
        let rows: Vec<Vec<Value>> = inner
            .get("data")
            .and_then(Value::as_array)
            .ok_or_else(|| GridError::invalid(path, format!("table {name:?}: no \"data\"")))?
            .iter()
            .enumerate()
            .map(|(i, r)| {
                let row = r.as_array().cloned().ok_or_else(|| {
                    GridError::invalid(path, format!("table {name:?}: row {i} is not a list"))
                })?;
                if row.len() != columns.len() {
                    return Err(GridError::invalid(
                        path,
                        format!(
                            "table {name:?}: row {i} has {} cells for {} columns",
                            row.len(),
                            columns.len()
                        ),
                    ));
                }
                Ok(row)
            })
            .collect::<Result<_, _>>()?;
        if rows.len() != index.len() {
            return Err(GridError::invalid(
                path,
                format!(
                    "table {name:?}: {} rows for {} index entries",
                    rows.len(),
                    index.len()
                ),
            ));
        }
        Ok(Table {
            name: name.to_string(),
            columns: columns
                .into_iter()
                .enumerate()
                .map(|(i, c)| (c, i))
                .collect(),
            index,
            rows,
            path: path.clone(),
        })
    }
}

impl Table {
    pub fn len(&self) -> usize {
        self.rows.len()
    }

    pub fn is_empty(&self) -> bool {
        self.rows.is_empty()
    }

    fn cell(&self, row: usize, column: &str) -> Option<&Value> {
        self.columns.get(column).map(|&c| &self.rows[row][c])
    }

    fn error(&self, row: usize, column: &str, what: &str) -> GridError {
        GridError::invalid(
            &self.path,
            format!(
                "table {:?} row {} column {column:?}: {what}",
                self.name, self.index[row]
            ),
        )
    }

    /// A required finite number.
    pub fn f64(&self, row: usize, column: &str) -> Result<f64, GridError> {
        match self.cell(row, column) {
            None => Err(self.error(row, column, "missing column")),
            Some(v) => match v.as_f64() {
                Some(x) if x.is_finite() => Ok(x),
                Some(_) => Err(self.error(row, column, "not a finite number")),
                None => Err(self.error(row, column, &format!("expected a number, found {v}"))),
            },
        }
    }

    /// A number that may be absent or null (then `default`).
    pub fn f64_or(&self, row: usize, column: &str, default: f64) -> Result<f64, GridError> {
        match self.cell(row, column) {
            None | Some(Value::Null) => Ok(default),
            Some(_) => self.f64(row, column),
        }
    }

    /// A bus reference: an integer that must be a key of `lookup`.
    pub fn bus(
        &self,
        row: usize,
        column: &str,
        lookup: &HashMap<i64, usize>,
    ) -> Result<usize, GridError> {
        let v = self.f64(row, column)?;
        if v.fract() != 0.0 {
            return Err(self.error(row, column, &format!("bus {v} is not an integer")));
        }
        lookup.get(&(v as i64)).copied().ok_or_else(|| {
            self.error(
                row,
                column,
                &format!("bus {v} does not exist in table \"bus\""),
            )
        })
    }

    pub fn bool_or(&self, row: usize, column: &str, default: bool) -> Result<bool, GridError> {
        match self.cell(row, column) {
            None | Some(Value::Null) => Ok(default),
            Some(Value::Bool(b)) => Ok(*b),
            Some(Value::Number(n)) => Ok(n.as_f64().is_some_and(|x| x != 0.0)),
            Some(v) => Err(self.error(row, column, &format!("expected a boolean, found {v}"))),
        }
    }

    /// A string cell; null or a non-string (pandas writes `false` for missing) reads as None.
    pub fn str(&self, row: usize, column: &str) -> Option<String> {
        match self.cell(row, column) {
            Some(Value::String(s)) => Some(s.clone()),
            _ => None,
        }
    }

    /// The `name` column when every row has a string there (grid2op then uses these names).
    pub fn all_names(&self) -> Option<Vec<String>> {
        (0..self.len()).map(|r| self.str(r, "name")).collect()
    }
}
