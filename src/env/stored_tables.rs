//! The action tables stored in the repository (`data/tables/<grid>.json`, built by
//! `gridsentry actions --select`, `table_selection`), compiled into the binary: a grid that has
//! one uses it as its default table instead of the full unitary enumeration. Each is checked
//! against the grid it is used on (entry kinds, substations, busbars, lines, generators, ramps,
//! storage units' powers, renewable generators' curtailment ratios).
//! A grid may also have a planner's table (`data/tables/<grid>.planner.json`, written by
//! `gridsentry actions --planner`): the agents' table followed by more entries, which only the
//! planner searches (`agent.planner.wide_table`); it is never a grid's default.

use super::action_table::{ActionTable, TableAction};
use super::layout::TopoLayout;
use crate::grid::grid2op::GenCharacteristics;
use crate::grid::storage_charac::StorageCharacteristics;

/// (grid id, table JSON) of every stored table.
const STORED: &[(&str, &str)] = &[
    (
        "l2rpn_neurips_2020_track1",
        include_str!("../../data/tables/l2rpn_neurips_2020_track1.json"),
    ),
    (
        "l2rpn_icaps_2021",
        include_str!("../../data/tables/l2rpn_icaps_2021.json"),
    ),
    (
        "l2rpn_wcci_2022_dev",
        include_str!("../../data/tables/l2rpn_wcci_2022_dev.json"),
    ),
    (
        "l2rpn_idf_2023",
        include_str!("../../data/tables/l2rpn_idf_2023.json"),
    ),
];

/// (grid id, table JSON) of every stored planner's table: the grid's agents' table first.
const STORED_PLANNER: &[(&str, &str)] = &[(
    "rte_case14_realistic",
    include_str!("../../data/tables/rte_case14_realistic.planner.json"),
)];

/// A table that does not fit the grid it is loaded for.
#[derive(Debug, thiserror::Error)]
pub enum TableError {
    #[error("action table for {grid}: not a table ({0})", grid = .1)]
    Json(serde_json::Error, String),
    #[error("action table for {grid}: entry {index}: {what}")]
    Entry {
        grid: String,
        index: usize,
        what: String,
    },
    #[error("action table for {grid}: built for grid {built}, not this one")]
    Grid { grid: String, built: String },
}

/// The stored table of grid `grid`, if there is one, checked against its layout.
pub fn stored(
    grid: &str,
    layout: &TopoLayout,
    gens: &[GenCharacteristics],
    storage: &[StorageCharacteristics],
) -> Option<Result<ActionTable, TableError>> {
    find_checked(STORED, grid, layout, gens, storage)
}

/// The stored planner's table of `env`'s grid (`agent.planner.wide_table`), if there is one,
/// checked against it.
pub fn stored_planner(env: &super::Env) -> Option<Result<ActionTable, TableError>> {
    find_checked(
        STORED_PLANNER,
        &env.base.name,
        &env.layout,
        &env.gens,
        &env.storage,
    )
}

/// Grid `grid`'s table in `tables`, if it has one, checked against its layout.
fn find_checked(
    tables: &[(&str, &str)],
    grid: &str,
    layout: &TopoLayout,
    gens: &[GenCharacteristics],
    storage: &[StorageCharacteristics],
) -> Option<Result<ActionTable, TableError>> {
    tables
        .iter()
        .find(|(g, _)| *g == grid)
        .map(|(g, text)| parse_checked(g, text, layout, gens, storage))
}

/// Parse a table's JSON and check every entry against the grid `grid`.
pub fn parse_checked(
    grid: &str,
    text: &str,
    layout: &TopoLayout,
    gens: &[GenCharacteristics],
    storage: &[StorageCharacteristics],
) -> Result<ActionTable, TableError> {
    let table: ActionTable =
        serde_json::from_str(text).map_err(|e| TableError::Json(e, grid.to_string()))?;
    if table.grid != grid {
        return Err(TableError::Grid {
            grid: grid.to_string(),
            built: table.grid,
        });
    }
    for (index, entry) in table.actions.iter().enumerate() {
        let bad = |what: String| TableError::Entry {
            grid: grid.to_string(),
            index,
            what,
        };
        match entry {
            TableAction::DoNothing => {}
            TableAction::SetSubstation { sub, buses } => {
                let Some(&n) = layout.sub_info.get(*sub) else {
                    return Err(bad(format!(
                        "substation {sub} (the grid has {})",
                        layout.n_sub
                    )));
                };
                if buses.len() != n || buses.iter().any(|b| !(1..=2).contains(b)) {
                    return Err(bad(format!(
                        "substation {sub} has {n} elements, each on busbar 1 or 2; the entry sets {buses:?}"
                    )));
                }
            }
            TableAction::Reconnect { line } => {
                if *line >= layout.n_line {
                    return Err(bad(format!("line {line} (the grid has {})", layout.n_line)));
                }
            }
            TableAction::Redispatch { generator, mw } => {
                let Some(c) = gens.get(*generator) else {
                    return Err(bad(format!(
                        "generator {generator} (the grid has {})",
                        gens.len()
                    )));
                };
                let ramp = if *mw >= 0.0 {
                    c.max_ramp_up
                } else {
                    c.max_ramp_down
                };
                if !c.redispatchable() || !mw.is_finite() || mw.abs() > ramp {
                    return Err(bad(format!(
                        "redispatch of {mw} MW on generator {generator} ({}, {}, ramp {ramp} MW)",
                        c.name, c.kind
                    )));
                }
            }
            TableAction::Storage { unit, mw } => {
                let Some(c) = storage.get(*unit) else {
                    return Err(bad(format!(
                        "storage unit {unit} (the grid has {})",
                        storage.len()
                    )));
                };
                let (max, what) = if *mw >= 0.0 {
                    (c.max_p_absorb_mw, "max_p_absorb")
                } else {
                    (c.max_p_prod_mw, "max_p_prod")
                };
                if !mw.is_finite() || mw.abs() > max {
                    return Err(bad(format!(
                        "set_storage of {mw} MW on storage unit {unit} ({}, {what} {max} MW)",
                        c.name
                    )));
                }
            }
            TableAction::Curtail { generator, ratio } => {
                let Some(c) = gens.get(*generator) else {
                    return Err(bad(format!(
                        "generator {generator} (the grid has {})",
                        gens.len()
                    )));
                };
                if !c.renewable() || !(0.0..=1.0).contains(ratio) {
                    return Err(bad(format!(
                        "curtailment to {ratio} of Pmax on generator {generator} ({}, {}): only renewable generators, ratio in [0, 1]",
                        c.name, c.kind
                    )));
                }
            }
        }
    }
    Ok(table)
}
