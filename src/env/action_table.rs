//! The discrete action table agents choose from (DESIGN.md §4): do-nothing, unitary substation
//! topologies (grid2op's `get_all_unitary_topologies_set` enumeration, spec §4.5, optionally
//! filtered by simulation on sample states), line reconnections, redispatch steps and, on grids
//! that have them, storage setpoints and curtailment limits. The table is generated here,
//! serialised to JSON with a content hash, and stored beside every model.

use serde::{Deserialize, Serialize};

use super::action::Action;
use super::layout::TopoLayout;
use crate::grid::grid2op::GenCharacteristics;
use crate::grid::storage_charac::StorageCharacteristics;
use crate::grid::{Network, SubElement};

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum TableAction {
    DoNothing,
    /// Every element of `sub` on the given busbars (grid2op's local order).
    SetSubstation {
        sub: usize,
        buses: Vec<i32>,
    },
    Reconnect {
        line: usize,
    },
    Redispatch {
        generator: usize,
        mw: f64,
    },
    /// Ask storage unit `unit` for `mw` this step (grid2op's `set_storage`, load convention:
    /// + charges, − discharges); the setpoint holds for one step.
    Storage {
        unit: usize,
        mw: f64,
    },
    /// Limit renewable generator `generator` to `ratio` of its Pmax (grid2op's `curtail`); the
    /// limit holds until changed, ratio 1 lifts it.
    Curtail {
        generator: usize,
        ratio: f64,
    },
}

impl TableAction {
    pub fn to_action(&self, layout: &TopoLayout) -> Action {
        let mut a = Action::do_nothing(layout);
        match self {
            TableAction::DoNothing => {}
            TableAction::SetSubstation { sub, buses } => {
                for (pos, &b) in layout.sub_positions(*sub).zip(buses) {
                    a.set_bus[pos] = b;
                }
            }
            TableAction::Reconnect { line } => a.set_line_status[*line] = 1,
            TableAction::Redispatch { generator, mw } => a.redispatch[*generator] = *mw,
            TableAction::Storage { unit, mw } => a.set_storage[*unit] = *mw,
            TableAction::Curtail { generator, ratio } => a.curtail[*generator] = *ratio,
        }
        a
    }

    /// The entry in an operator's words ("storage 3 charge 5.0 MW", "curtail gen 41 to 50 %"),
    /// with the line's name for a reconnection.
    pub fn describe(&self, net: &Network) -> String {
        match self {
            TableAction::DoNothing => "do nothing".to_string(),
            TableAction::SetSubstation { sub, buses } => {
                format!("substation {sub}: busbars {buses:?}")
            }
            TableAction::Reconnect { line } => format!(
                "reconnect line {line} ({})",
                net.branches.get(*line).map_or("", |b| b.name.as_str())
            ),
            TableAction::Redispatch { generator, mw } => {
                format!("redispatch generator {generator} by {mw:+} MW")
            }
            TableAction::Storage { unit, mw } => {
                let way = if *mw >= 0.0 { "charge" } else { "discharge" };
                format!("storage {unit} {way} {:.1} MW", mw.abs())
            }
            TableAction::Curtail { generator, ratio } => {
                format!("curtail gen {generator} to {:.0} %", ratio * 100.0)
            }
        }
    }

    /// The grid2op action dict of this entry.
    pub fn to_grid2op(&self) -> serde_json::Value {
        match self {
            TableAction::DoNothing => serde_json::json!({}),
            TableAction::SetSubstation { sub, buses } => {
                serde_json::json!({"set_bus": {"substations_id": [[sub, buses]]}})
            }
            TableAction::Reconnect { line } => serde_json::json!({"set_line_status": [[line, 1]]}),
            TableAction::Redispatch { generator, mw } => {
                serde_json::json!({"redispatch": [[generator, mw]]})
            }
            TableAction::Storage { unit, mw } => serde_json::json!({"set_storage": [[unit, mw]]}),
            TableAction::Curtail { generator, ratio } => {
                serde_json::json!({"curtail": [[generator, ratio]]})
            }
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ActionTable {
    pub version: u32,
    /// Name of the grid the table was built for.
    pub grid: String,
    pub actions: Vec<TableAction>,
}

/// Largest substation whose bus splits [`unitary_topologies`] enumerates (2^19 candidates).
pub const MAX_ENUMERATED_ELEMENTS: usize = 20;

/// grid2op's unitary set_bus topologies of one substation: first element on bus 1, every used bus
/// holds a line end, and with `add_alone_line = false` every used bus holds ≥ 2 elements. Empty when
/// fewer than two configurations qualify. Includes the all-on-bus-1 reference. A substation with
/// more than [`MAX_ENUMERATED_ELEMENTS`] elements (2^(n-1) candidates) is not enumerated: empty,
/// with a warning.
pub fn unitary_topologies(layout: &TopoLayout, sub: usize, add_alone_line: bool) -> Vec<Vec<i32>> {
    let positions: Vec<usize> = layout.sub_positions(sub).collect();
    let n = positions.len();
    if n == 0 {
        return vec![];
    }
    if n > MAX_ENUMERATED_ELEMENTS {
        tracing::warn!(
            "substation {sub} has {n} elements: its bus splits (2^{} candidates) are not enumerated (at most {MAX_ENUMERATED_ELEMENTS} elements)",
            n - 1
        );
        return vec![];
    }
    let is_line = |p: usize| {
        matches!(
            layout.element_at[p],
            SubElement::BranchOr(_) | SubElement::BranchEx(_)
        )
    };
    let mut out = Vec::new();
    for mask in 0..(1u64 << (n - 1)) {
        let buses: Vec<i32> = (0..n)
            .map(|k| {
                if k > 0 && (mask >> (k - 1)) & 1 == 1 {
                    2
                } else {
                    1
                }
            })
            .collect();
        let valid = [1, 2].iter().all(|&bus| {
            let on: Vec<usize> = (0..n)
                .filter(|&k| buses[k] == bus)
                .map(|k| positions[k])
                .collect();
            on.is_empty() || (on.iter().any(|&p| is_line(p)) && (add_alone_line || on.len() >= 2))
        });
        if valid {
            out.push(buses);
        }
    }
    if out.len() < 2 { vec![] } else { out }
}

/// How to build a table. Deserialized (the Python bindings' `table` config): missing keys take
/// the defaults, unknown keys are refused.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TableOptions {
    pub add_alone_line: bool,
    /// Drop the all-on-bus-1 configurations (one "go back to reference" action per substation is
    /// still useful; set false to keep them).
    pub drop_reference: bool,
    pub reconnections: bool,
    /// Redispatch steps in MW, applied up and down on every redispatchable generator whose ramp
    /// allows them.
    pub redispatch_steps: Vec<f64>,
}

impl Default for TableOptions {
    fn default() -> Self {
        TableOptions {
            add_alone_line: false,
            drop_reference: false,
            reconnections: true,
            redispatch_steps: vec![],
        }
    }
}

impl ActionTable {
    pub fn build(
        net: &Network,
        layout: &TopoLayout,
        gens: &[GenCharacteristics],
        opts: &TableOptions,
    ) -> ActionTable {
        let mut actions = vec![TableAction::DoNothing];
        for sub in 0..layout.n_sub {
            for buses in unitary_topologies(layout, sub, opts.add_alone_line) {
                if opts.drop_reference && buses.iter().all(|&b| b == 1) {
                    continue;
                }
                actions.push(TableAction::SetSubstation { sub, buses });
            }
        }
        if opts.reconnections {
            actions.extend((0..layout.n_line).map(|line| TableAction::Reconnect { line }));
        }
        for (g, c) in gens.iter().enumerate() {
            if !c.redispatchable() {
                continue;
            }
            for &step in &opts.redispatch_steps {
                if step <= c.max_ramp_up {
                    actions.push(TableAction::Redispatch {
                        generator: g,
                        mw: step,
                    });
                }
                if step <= c.max_ramp_down {
                    actions.push(TableAction::Redispatch {
                        generator: g,
                        mw: -step,
                    });
                }
            }
        }
        ActionTable {
            version: 1,
            grid: net.name.clone(),
            actions,
        }
    }

    pub fn len(&self) -> usize {
        self.actions.len()
    }
    pub fn is_empty(&self) -> bool {
        self.actions.is_empty()
    }

    pub fn to_json(&self) -> String {
        serde_json::to_string(self).unwrap_or_default()
    }

    /// FNV-1a 64 of the canonical JSON, as 16 hex digits: the id models and the daemon compare.
    pub fn hash(&self) -> String {
        crate::hash::fnv1a64_hex(self.to_json().as_bytes())
    }

    /// This table followed by the entries of `more` that it lacks, in `more`'s order: a wider
    /// table in which every entry of this one keeps its index (the planner's table).
    pub fn extended_with(&self, more: &ActionTable) -> ActionTable {
        let mut actions = self.actions.clone();
        for a in &more.actions {
            if !actions.contains(a) {
                actions.push(a.clone());
            }
        }
        ActionTable {
            version: self.version,
            grid: self.grid.clone(),
            actions,
        }
    }

    /// Whether this table's first entries are `prefix`'s, in its order.
    pub fn starts_with(&self, prefix: &ActionTable) -> bool {
        self.grid == prefix.grid && self.actions.starts_with(&prefix.actions)
    }
}

impl ActionTable {
    /// Drop substation topologies that end the game (island, divergence, cascade) when simulated
    /// from any of the sample states `(chronic index, start row)` (DESIGN.md §4: "no game over on
    /// sample states"). Returns how many entries were removed.
    pub fn drop_game_overs(
        &mut self,
        env: &mut super::Env,
        samples: &[(usize, usize)],
    ) -> Result<usize, super::EnvError> {
        let before = self.actions.len();
        let mut unsafe_entry = vec![false; before];
        for &(chronic, row) in samples {
            env.reset(chronic, row, None, 0)?;
            for (k, entry) in self.actions.iter().enumerate() {
                if unsafe_entry[k] || !matches!(entry, TableAction::SetSubstation { .. }) {
                    continue;
                }
                let r = env.simulate(&entry.to_action(&env.layout))?;
                if r.obs.is_none() {
                    unsafe_entry[k] = true;
                }
            }
        }
        let mut k = 0;
        self.actions.retain(|_| {
            let keep = !unsafe_entry[k];
            k += 1;
            keep
        });
        Ok(before - self.actions.len())
    }
}

/// A table resolved for one grid: each entry as an `Action`, with its static ambiguity, and the
/// legality mask of grid2op's rules for the current state.
pub struct CompiledTable {
    pub table: ActionTable,
    pub actions: Vec<Action>,
    unambiguous: Vec<bool>,
    touches: Vec<Touches>,
    /// topo_vect position of each storage unit (its connection decides a storage entry).
    storage_pos: Vec<usize>,
}

/// What `Action::affected_into` reads of one action, kept sparse: the legality mask checks every
/// entry at every step, in time proportional to what the entry touches instead of the grid's size.
#[derive(Clone, Debug, Default)]
struct Touches {
    /// Lines whose status the action sets or changes.
    status_lines: Vec<usize>,
    /// Positions whose bus the action sets or changes: (position's substation, the line whose
    /// end it is, if any, its `set_bus` value).
    positions: Vec<(usize, Option<usize>, i32)>,
}

impl Touches {
    fn of(action: &Action, layout: &TopoLayout) -> Touches {
        let line_at = |p: usize| match layout.element_at[p] {
            SubElement::BranchOr(l) | SubElement::BranchEx(l) => Some(l),
            _ => None,
        };
        Touches {
            status_lines: (0..layout.n_line)
                .filter(|&l| action.set_line_status[l] != 0 || action.change_line_status[l])
                .collect(),
            positions: (0..layout.dim_topo)
                .filter(|&p| action.set_bus[p] != 0 || action.change_bus[p])
                .map(|p| (layout.sub_of_pos[p], line_at(p), action.set_bus[p]))
                .collect(),
        }
    }

    /// The lines and substations affected given the connected lines: the same sets as
    /// `Action::affected_into` (in another order). `by_bus` is scratch.
    fn affected(
        &self,
        connected: &[bool],
        lines: &mut Vec<usize>,
        subs: &mut Vec<usize>,
        by_bus: &mut Vec<usize>,
    ) {
        let push = |v: &mut Vec<usize>, x: usize| {
            if !v.contains(&x) {
                v.push(x);
            }
        };
        lines.clear();
        subs.clear();
        by_bus.clear();
        for &(_, line, set) in &self.positions {
            if let Some(l) = line
                && ((set > 0 && !connected[l]) || (set == -1 && connected[l]))
            {
                push(by_bus, l);
            }
        }
        for &l in self.status_lines.iter().chain(by_bus.iter()) {
            push(lines, l);
        }
        for &(sub, line, _) in &self.positions {
            if !line.is_some_and(|l| by_bus.contains(&l)) {
                push(subs, sub);
            }
        }
    }
}

impl CompiledTable {
    pub fn new(
        table: ActionTable,
        layout: &TopoLayout,
        gens: &[GenCharacteristics],
        storage: &[StorageCharacteristics],
    ) -> CompiledTable {
        let actions: Vec<Action> = table.actions.iter().map(|a| a.to_action(layout)).collect();
        let unambiguous = actions
            .iter()
            .map(|a| a.check_ambiguous(layout, gens, storage).is_ok())
            .collect();
        let touches = actions.iter().map(|a| Touches::of(a, layout)).collect();
        CompiledTable {
            table,
            actions,
            unambiguous,
            touches,
            storage_pos: layout.storage_pos.clone(),
        }
    }

    pub fn len(&self) -> usize {
        self.actions.len()
    }
    pub fn is_empty(&self) -> bool {
        self.actions.is_empty()
    }

    /// `out[k]` = whether entry k is legal now: not ambiguous, within MAX_LINE_STATUS_CHANGED /
    /// MAX_SUB_CHANGED (in the whole grid or per area, `rules`), nothing it affects in cooldown, and reconnections only of disconnected
    /// lines. Redispatch entries are not checked against the current dispatch. As in grid2op, a
    /// storage setpoint is illegal only on a disconnected unit and a curtailment limit is
    /// never illegal (neither affects a line or substation, so no cooldown applies).
    pub fn legal_mask(&self, env: &super::Env, out: &mut [bool]) {
        self.legal_mask_for(env.observation(), &env.params, &env.rules, &env.layout, out);
    }

    /// `legal_mask` for any observation of this grid (e.g. one decoded from grid2op's).
    pub fn legal_mask_for(
        &self,
        o: &super::Observation,
        p: &super::environment::Parameters,
        rules: &super::rules::GameRules,
        layout: &TopoLayout,
        out: &mut [bool],
    ) {
        let status: Vec<bool> = if o.line_status.len() == layout.n_line {
            o.line_status.clone()
        } else {
            vec![true; layout.n_line]
        };
        let cd_line = |l: usize| o.time_before_cooldown_line.get(l).copied().unwrap_or(0);
        let cd_sub = |s: usize| o.time_before_cooldown_sub.get(s).copied().unwrap_or(0);
        let (mut lines, mut subs, mut by_bus) = (Vec::new(), Vec::new(), Vec::new());
        for (k, (entry, touches)) in self.table.actions.iter().zip(&self.touches).enumerate() {
            let Some(slot) = out.get_mut(k) else { break };
            *slot = match entry {
                TableAction::DoNothing => true,
                _ if !self.unambiguous[k] => false,
                TableAction::Reconnect { line } => !status[*line] && cd_line(*line) == 0,
                TableAction::Storage { unit, .. } => self
                    .storage_pos
                    .get(*unit)
                    .and_then(|&p| o.topo_vect.get(p))
                    .is_none_or(|&bus| bus > 0),
                TableAction::Curtail { .. } => true,
                _ => {
                    touches.affected(&status, &mut lines, &mut subs, &mut by_bus);
                    rules.too_many(&lines, &subs, p).is_none()
                        && lines.iter().all(|&l| cd_line(l) == 0)
                        && subs.iter().all(|&s| cd_sub(s) == 0)
                }
            };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::action::Affected;

    /// The sparse form gives `Action::affected_into`'s sets (the rules grid2op's legality is
    /// tested against) for every action of both grids' tables, under many line statuses.
    #[test]
    fn sparse_touches_affect_what_affected_into_does() {
        let root = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("data");
        for grid in ["l2rpn_case14_sandbox", "rte_case14_realistic"] {
            let ds = crate::grid::grid2op::load(&root.join(grid)).expect("dataset");
            let env = crate::env::Env::new(ds).expect("env");
            let table =
                ActionTable::build(&env.base, &env.layout, &env.gens, &TableOptions::default());
            let compiled = CompiledTable::new(table, &env.layout, &env.gens, &env.storage);
            let mut actions = compiled.actions.clone();
            // set_bus with -1 / 1 / 2 on line ends and change_bus, beside the table's entries
            for l in 0..env.layout.n_line {
                for v in [-1, 1, 2] {
                    let mut a = compiled.actions[0].clone();
                    a.set_bus[env.layout.line_or_pos[l]] = v;
                    a.change_bus[env.layout.line_ex_pos[(l + 3) % env.layout.n_line]] = true;
                    a.change_line_status[(l + 7) % env.layout.n_line] = v == 2;
                    actions.push(a);
                }
            }
            let mut scratch = Affected::default();
            let (mut lines, mut subs, mut by_bus) = (Vec::new(), Vec::new(), Vec::new());
            let mut seed = 12345u64;
            for round in 0..40 {
                let connected: Vec<bool> = (0..env.layout.n_line)
                    .map(|_| {
                        seed = seed
                            .wrapping_mul(6364136223846793005)
                            .wrapping_add(1442695040888963407);
                        round == 0 || !(seed >> 33).is_multiple_of(4)
                    })
                    .collect();
                for a in &actions {
                    a.affected_into(&env.layout, &connected, &mut scratch);
                    Touches::of(a, &env.layout).affected(
                        &connected,
                        &mut lines,
                        &mut subs,
                        &mut by_bus,
                    );
                    let sorted = |v: &[usize]| {
                        let mut v = v.to_vec();
                        v.sort_unstable();
                        v
                    };
                    assert_eq!(
                        sorted(&lines),
                        sorted(&scratch.lines),
                        "{grid}: lines of {a:?}"
                    );
                    assert_eq!(
                        sorted(&subs),
                        sorted(&scratch.subs),
                        "{grid}: subs of {a:?}"
                    );
                }
            }
        }
    }
}
