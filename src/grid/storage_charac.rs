//! `storage_units_charac.csv`: the storage units' characteristics, read as grid2op 1.12.6's
//! `Backend.load_storage_data` reads them (mandatory columns name, type, Emax, Emin, max_p_prod,
//! max_p_absorb, marginal_cost; optional power_loss (0), charging_efficiency and
//! discharging_efficiency (1)), matched to the grid's storage units by name, stored as float32.

use std::collections::HashMap;
use std::path::Path;

use super::{GridError, Network};
use crate::env::chronics;

/// One storage unit's characteristics (MWh, MW, ratios).
#[derive(Clone, Debug, PartialEq)]
pub struct StorageCharacteristics {
    pub name: String,
    pub kind: String,
    pub emax_mwh: f64,
    pub emin_mwh: f64,
    /// Most power it can give to the grid (MW, positive).
    pub max_p_prod_mw: f64,
    /// Most power it can take from the grid (MW, positive).
    pub max_p_absorb_mw: f64,
    pub marginal_cost: f64,
    /// Energy lost per hour while the unit holds some (MW).
    pub loss_mw: f64,
    pub charging_efficiency: f64,
    pub discharging_efficiency: f64,
}

const MANDATORY: [&str; 7] = [
    "name",
    "type",
    "Emax",
    "Emin",
    "max_p_prod",
    "max_p_absorb",
    "marginal_cost",
];

/// The characteristics of `net`'s storage units, in the network's order. A network without
/// storage units needs no file; one with storage units needs a row for each.
pub fn read(dir: &Path, net: &Network) -> Result<Vec<StorageCharacteristics>, GridError> {
    if net.storages.is_empty() {
        return Ok(Vec::new());
    }
    let path = dir.join("storage_units_charac.csv");
    let shown = path.display().to_string();
    let text = std::fs::read_to_string(&path).map_err(|error| GridError::Io {
        path: shown.clone(),
        error,
    })?;
    parse(&text, &shown, net)
}

pub fn parse(
    text: &str,
    shown: &str,
    net: &Network,
) -> Result<Vec<StorageCharacteristics>, GridError> {
    let mut lines = chronics::numbered_lines(text);
    let header: Vec<&str> = lines
        .next()
        .ok_or_else(|| GridError::invalid(shown, "empty file"))?
        .1
        .split(',')
        .map(str::trim)
        .collect();
    let col = |name: &str| header.iter().position(|h| *h == name);
    let mut mandatory = [0usize; 7];
    for (slot, name) in mandatory.iter_mut().zip(MANDATORY) {
        *slot = col(name).ok_or_else(|| {
            GridError::invalid(
                shown,
                format!("missing column {name:?} (grid2op needs {MANDATORY:?})"),
            )
        })?;
    }
    let [c_name, c_type, c_emax, c_emin, c_prod, c_absorb, c_cost] = mandatory;
    let (c_loss, c_charge, c_discharge) = (
        col("power_loss"),
        col("charging_efficiency"),
        col("discharging_efficiency"),
    );
    let mut by_name = HashMap::new();
    for (i, (line_no, line)) in lines.enumerate() {
        let cells: Vec<&str> = line.split(',').map(str::trim).collect();
        if cells.len() != header.len() {
            return Err(GridError::invalid(
                shown,
                format!(
                    "row {i} (line {line_no}): {} cells for {} columns",
                    cells.len(),
                    header.len()
                ),
            ));
        }
        let num = |c: usize| -> Result<f64, GridError> {
            cells[c]
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .map(|v| f64::from(v as f32))
                .ok_or_else(|| {
                    GridError::invalid(
                        shown,
                        format!(
                            "row {i} (line {line_no}) column {:?}: {:?} is not a finite number",
                            header[c], cells[c]
                        ),
                    )
                })
        };
        let opt = |c: Option<usize>, default: f64| c.map_or(Ok(default), num);
        let s = StorageCharacteristics {
            name: cells[c_name].to_string(),
            kind: cells[c_type].to_string(),
            emax_mwh: num(c_emax)?,
            emin_mwh: num(c_emin)?,
            max_p_prod_mw: num(c_prod)?,
            max_p_absorb_mw: num(c_absorb)?,
            marginal_cost: num(c_cost)?,
            loss_mw: opt(c_loss, 0.0)?,
            charging_efficiency: opt(c_charge, 1.0)?,
            discharging_efficiency: opt(c_discharge, 1.0)?,
        };
        let bad = |what: String| Err(GridError::invalid(shown, format!("{:?}: {what}", s.name)));
        if !(0.0 <= s.emin_mwh && s.emin_mwh <= s.emax_mwh) {
            return bad(format!(
                "Emin {} and Emax {} (need 0 <= Emin <= Emax)",
                s.emin_mwh, s.emax_mwh
            ));
        }
        if s.max_p_prod_mw < 0.0 || s.max_p_absorb_mw < 0.0 || s.loss_mw < 0.0 {
            return bad("max_p_prod, max_p_absorb and power_loss must be >= 0".to_string());
        }
        for (what, e) in [
            ("charging_efficiency", s.charging_efficiency),
            ("discharging_efficiency", s.discharging_efficiency),
        ] {
            // grid2op divides by the discharging efficiency and multiplies by the charging one.
            if !(e > 0.0 && e <= 1.0) {
                return bad(format!("{what} {e} is not in (0, 1]"));
            }
        }
        by_name.insert(s.name.clone(), s);
    }
    net.storages
        .iter()
        .map(|st| {
            by_name.remove(&st.name).ok_or_else(|| {
                GridError::invalid(shown, format!("no row for storage unit {:?}", st.name))
            })
        })
        .collect()
}
