//! Agent actions with grid2op's meaning: `set_bus`, `change_bus` (per topo_vect position),
//! `set_line_status`, `change_line_status` (per line), `redispatch` (MW per generator),
//! `set_storage` (MW per storage unit, load convention) and `curtail` (limit ratio per renewable
//! generator). Parsing
//! of grid2op's action dicts (JSON), the ambiguity rules (spec §4.4) and what an action "affects"
//! for the legality rules (spec §4.3).

use serde_json::Value;

use super::layout::TopoLayout;
use crate::grid::Network;
use crate::grid::grid2op::GenCharacteristics;
use crate::grid::storage_charac::StorageCharacteristics;

#[derive(Clone, Debug, PartialEq)]
pub struct Action {
    /// 0 = no change, 1/2 = busbar, −1 = disconnect; other values are kept and make the action
    /// ambiguous when applied.
    pub set_bus: Vec<i32>,
    pub change_bus: Vec<bool>,
    /// 0 = no change, +1 reconnect, −1 disconnect.
    pub set_line_status: Vec<i32>,
    pub change_line_status: Vec<bool>,
    /// MW added to the generators' target dispatch.
    pub redispatch: Vec<f64>,
    /// MW each storage unit is asked to absorb this step (+ charges, − discharges; 0 = none).
    pub set_storage: Vec<f64>,
    /// New curtailment limit per generator as a ratio of its Pmax, −1 = no change (grid2op's
    /// `_curtail`).
    pub curtail: Vec<f64>,
}

/// A malformed action (bad ids, wrong sizes, unknown keys, non-finite numbers).
#[derive(Debug, thiserror::Error, PartialEq)]
#[error("invalid action: {0}")]
pub struct ActionError(pub String);

fn err<T>(msg: impl Into<String>) -> Result<T, ActionError> {
    Err(ActionError(msg.into()))
}

impl Action {
    pub fn do_nothing(layout: &TopoLayout) -> Action {
        Action {
            set_bus: vec![0; layout.dim_topo],
            change_bus: vec![false; layout.dim_topo],
            set_line_status: vec![0; layout.n_line],
            change_line_status: vec![false; layout.n_line],
            redispatch: vec![0.0; layout.n_gen],
            set_storage: vec![0.0; layout.storage_pos.len()],
            curtail: vec![-1.0; layout.n_gen],
        }
    }

    pub fn is_do_nothing(&self) -> bool {
        // Non-short-circuiting folds: they vectorise, and an empty action reads every entry
        // anyway.
        let any_int = |xs: &[i32]| xs.iter().fold(0, |acc, &v| acc | v) != 0;
        let any_bool = |xs: &[bool]| xs.iter().fold(false, |acc, &v| acc | v);
        !any_int(&self.set_bus)
            && !any_bool(&self.change_bus)
            && !any_int(&self.set_line_status)
            && !any_bool(&self.change_line_status)
            && self
                .redispatch
                .iter()
                .fold(true, |acc, &v| acc & (v == 0.0))
            && self
                .set_storage
                .iter()
                .fold(true, |acc, &v| acc & (v == 0.0))
            && self.curtail.iter().fold(true, |acc, &v| acc & (v == -1.0))
    }

    /// Whether the action asks anything of a storage unit (grid2op's `_modif_storage`: some
    /// |power| ≥ 1e-7).
    pub fn modifies_storage(&self) -> bool {
        self.set_storage.iter().any(|v| v.abs() >= 1e-7)
    }

    /// Whether the action sets a curtailment limit (grid2op's `_modif_curtailment`).
    pub fn modifies_curtailment(&self) -> bool {
        self.curtail.iter().any(|&v| v != -1.0)
    }

    /// Parse a grid2op action dict, e.g.
    /// `{"set_bus": {"substations_id": [[1, [1,2,2,1,1,2]]]}, "redispatch": [[0, 5.0]],
    /// "set_storage": [[0, -2.5]], "curtail": [[17, 0.5]]}` (storage in MW, load convention;
    /// curtailment limits as ratios of Pmax, −1 = no change). Values that are not finite
    /// numbers, unknown ids and curtailment ratios outside [0, 1] are refused here, naming the
    /// field; what depends on the grid's characteristics (storage power beyond max_p_prod /
    /// max_p_absorb, curtailment of a non-renewable generator) makes the action ambiguous when
    /// it is applied, as in grid2op ([`Action::check_ambiguous`]).
    pub fn from_grid2op(
        value: &Value,
        layout: &TopoLayout,
        net: &Network,
    ) -> Result<Action, ActionError> {
        let mut a = Action::do_nothing(layout);
        let Some(map) = value.as_object() else {
            return err(format!("expected a JSON object, got {value}"));
        };
        for (key, v) in map {
            match key.as_str() {
                "set_bus" => parse_bus_part(v, layout, net, key, &mut |pos, x| {
                    let bus = int_value(x, key)?;
                    // grid2op refuses these when the action is built (AmbiguousAction).
                    if !(-1..=2).contains(&bus) {
                        return err(format!(
                            "set_bus: new bus should be between -1 and 2, found {bus}"
                        ));
                    }
                    a.set_bus[pos] = bus;
                    Ok(())
                })?,
                "change_bus" => parse_change_bus(v, layout, net, &mut a.change_bus)?,
                "set_line_status" => {
                    for (line, x) in pairs(v, layout.n_line, key, |s| line_id(s, net))? {
                        a.set_line_status[line] = int_value(&x, key)?;
                    }
                }
                "change_line_status" => {
                    for line in ids_or_mask(v, layout.n_line, key, |s| line_id(s, net))? {
                        a.change_line_status[line] = true;
                    }
                }
                "redispatch" => {
                    for (g, x) in pairs(v, layout.n_gen, key, |s| gen_id(s, net))? {
                        let mw = x.as_f64().ok_or_else(|| {
                            ActionError(format!("redispatch[{g}]: {x} is not a number"))
                        })?;
                        if !mw.is_finite() {
                            return err(format!("redispatch[{g}]: {mw} is not finite"));
                        }
                        a.redispatch[g] = mw;
                    }
                }
                "set_storage" => {
                    for (k, x) in pairs(v, layout.storage_pos.len(), key, |s| storage_id(s, net))? {
                        a.set_storage[k] = finite_number(&x, key, k)?;
                    }
                }
                "curtail" => {
                    for (g, x) in pairs(v, layout.n_gen, key, |s| gen_id(s, net))? {
                        let ratio = finite_number(&x, key, g)?;
                        if ratio != -1.0 && !(0.0..=1.0).contains(&ratio) {
                            return err(format!(
                                "{key}[{g}]: {ratio} is not a ratio of Pmax in [0, 1] (or -1 \
                                 for no change)"
                            ));
                        }
                        a.curtail[g] = ratio;
                    }
                }
                "raise_alarm" | "raise_alert" | "injection" => {
                    return err(format!("{key:?} actions are not supported"));
                }
                other => return err(format!("unknown action key {other:?}")),
            }
        }
        Ok(a)
    }

    /// The ambiguity rules of grid2op (spec §4.4, and `BaseAction._is_storage_ambiguous` /
    /// `_is_curtailment_ambiguous`); Err names the first rule broken.
    pub fn check_ambiguous(
        &self,
        layout: &TopoLayout,
        gens: &[GenCharacteristics],
        storage: &[StorageCharacteristics],
    ) -> Result<(), String> {
        self.check_storage_and_curtailment(gens, storage)?;
        for pos in 0..layout.dim_topo {
            let s = self.set_bus[pos];
            if s != 0 && self.change_bus[pos] {
                return Err(format!(
                    "set_bus and change_bus on the same element (position {pos})"
                ));
            }
            if !(-1..=2).contains(&s) {
                return Err(format!(
                    "set_bus value {s} at position {pos} is not -1, 0, 1 or 2"
                ));
            }
        }
        for l in 0..layout.n_line {
            let (or, ex) = (
                self.set_bus[layout.line_or_pos[l]],
                self.set_bus[layout.line_ex_pos[l]],
            );
            let status = self.set_line_status[l];
            if status != 0 && self.change_line_status[l] {
                return Err(format!(
                    "set_line_status and change_line_status on line {l}"
                ));
            }
            if !(-1..=1).contains(&status) {
                return Err(format!("set_line_status value {status} on line {l}"));
            }
            if (or == -1 && ex > 0) || (ex == -1 && or > 0) {
                return Err(format!(
                    "line {l}: one end disconnected while the other is set to a bus"
                ));
            }
            if (status == -1 && (or > 0 || ex > 0)) || (status == 1 && (or == -1 || ex == -1)) {
                return Err(format!(
                    "line {l}: set_line_status contradicts set_bus on its ends"
                ));
            }
            if status != 0
                && (self.change_bus[layout.line_or_pos[l]]
                    || self.change_bus[layout.line_ex_pos[l]])
            {
                return Err(format!(
                    "line {l}: change_bus on the ends of a line whose status is set"
                ));
            }
        }
        for (g, &d) in self.redispatch.iter().enumerate() {
            if d == 0.0 {
                continue;
            }
            let Some(c) = gens.get(g) else {
                return Err(format!(
                    "redispatch on generator {g} without characteristics"
                ));
            };
            // grid2op refuses a non-dispatchable generator's delta from 1e-7 up (its float32
            // redispatch vector); a smaller one only meets the ramp rule below, which grid2op
            // applies to every generator.
            if !c.redispatchable() && (d as f32).abs() >= 1e-7_f32 {
                return Err(format!(
                    "redispatch on non-dispatchable generator {g} ({})",
                    c.name
                ));
            }
            if d > c.max_ramp_up || -d > c.max_ramp_down {
                return Err(format!(
                    "redispatch of {d} MW on generator {g} exceeds its ramp ({} up / {} down)",
                    c.max_ramp_up, c.max_ramp_down
                ));
            }
        }
        Ok(())
    }

    /// grid2op's storage and curtailment ambiguity rules alone (part of `check_ambiguous`).
    pub fn check_storage_and_curtailment(
        &self,
        gens: &[GenCharacteristics],
        storage: &[StorageCharacteristics],
    ) -> Result<(), String> {
        if self.modifies_storage() {
            for (k, &p) in self.set_storage.iter().enumerate() {
                let Some(c) = storage.get(k) else {
                    return Err(format!("set_storage on unit {k} without characteristics"));
                };
                if p < -c.max_p_prod_mw {
                    return Err(format!(
                        "set_storage of {p} MW on unit {k} exceeds its max_p_prod {}",
                        c.max_p_prod_mw
                    ));
                }
                if p > c.max_p_absorb_mw {
                    return Err(format!(
                        "set_storage of {p} MW on unit {k} exceeds its max_p_absorb {}",
                        c.max_p_absorb_mw
                    ));
                }
            }
        }
        if self.modifies_curtailment() {
            for (g, &r) in self.curtail.iter().enumerate() {
                if (r < 0.0 && (r + 1.0).abs() >= 1e-7) || r > 1.0 {
                    return Err(format!(
                        "curtail ratio {r} on generator {g} is not in [0, 1]"
                    ));
                }
                let renewable = gens.get(g).is_some_and(GenCharacteristics::renewable);
                if !renewable && (r + 1.0).abs() >= 1e-7 {
                    return Err(format!("curtail on non-renewable generator {g}"));
                }
            }
        }
        Ok(())
    }

    /// Lines and substations this action affects given which lines are connected now (spec §4.3).
    pub fn affected(
        &self,
        layout: &TopoLayout,
        line_connected: &[bool],
    ) -> (Vec<usize>, Vec<usize>) {
        let mut scratch = Affected::default();
        self.affected_into(layout, line_connected, &mut scratch);
        (scratch.lines, scratch.subs)
    }

    /// Whether this action reconnects powerline `line`, disconnected now, as `Env::step` applies
    /// it: its status set to 1 or changed, or a bus set at either end (grid2op then reconnects
    /// it), and no -1 on its status or ends (which keeps it out). A bus change on a disconnected
    /// end does nothing. Legality is not checked.
    pub fn reconnects(&self, layout: &TopoLayout, line: usize) -> bool {
        let bus = |pos: Option<&usize>| pos.and_then(|&p| self.set_bus.get(p)).copied();
        let (or_v, ex_v) = (
            bus(layout.line_or_pos.get(line)),
            bus(layout.line_ex_pos.get(line)),
        );
        let status = if self.change_line_status.get(line) == Some(&true) {
            1
        } else {
            self.set_line_status.get(line).copied().unwrap_or(0)
        };
        if status == -1 || or_v == Some(-1) || ex_v == Some(-1) {
            return false;
        }
        status == 1 || or_v.is_some_and(|v| v > 0) || ex_v.is_some_and(|v| v > 0)
    }

    /// `affected` into reusable buffers (the legality mask checks every table entry each step).
    pub fn affected_into(&self, layout: &TopoLayout, line_connected: &[bool], out: &mut Affected) {
        out.lines.clear();
        out.subs.clear();
        out.counted_as_line.clear();
        out.counted_as_line.resize(layout.dim_topo, false);
        for l in 0..layout.n_line {
            let ends = [layout.line_or_pos[l], layout.line_ex_pos[l]];
            let by_bus = ends.iter().any(|&p| {
                let s = self.set_bus[p];
                (s > 0 && !line_connected[l]) || (s == -1 && line_connected[l])
            });
            if self.set_line_status[l] != 0 || self.change_line_status[l] || by_bus {
                out.lines.push(l);
                if by_bus {
                    for p in ends {
                        out.counted_as_line[p] = true;
                    }
                }
            }
        }
        for s in 0..layout.n_sub {
            let touched = layout
                .sub_positions(s)
                .any(|p| !out.counted_as_line[p] && (self.set_bus[p] != 0 || self.change_bus[p]));
            if touched {
                out.subs.push(s);
            }
        }
    }
}

/// The lines and substations an action affects (`Action::affected_into`), with its scratch.
#[derive(Clone, Debug, Default)]
pub struct Affected {
    pub lines: Vec<usize>,
    pub subs: Vec<usize>,
    counted_as_line: Vec<bool>,
}

fn int_value(x: &Value, key: &str) -> Result<i32, ActionError> {
    match x {
        Value::Bool(b) => Ok(i32::from(*b)),
        _ => x
            .as_f64()
            .filter(|v| v.fract() == 0.0 && v.abs() < 1e6)
            .map(|v| v as i32)
            .ok_or_else(|| ActionError(format!("{key}: {x} is not an integer"))),
    }
}

fn index(
    x: &Value,
    n: usize,
    what: &str,
    by_name: &dyn Fn(&str) -> Option<usize>,
) -> Result<usize, ActionError> {
    let i = match x {
        Value::String(s) => {
            by_name(s).ok_or_else(|| ActionError(format!("{what}: no element named {s:?}")))?
        }
        _ => {
            let v = x
                .as_f64()
                .filter(|v| v.fract() == 0.0 && *v >= 0.0)
                .ok_or_else(|| ActionError(format!("{what}: {x} is not an element id")))?;
            v as usize
        }
    };
    if i >= n {
        return err(format!("{what}: id {i} out of range (0..{n})"));
    }
    Ok(i)
}

/// `[[id, value], ...]`, `{id: value}` or a full vector of length n.
fn pairs(
    v: &Value,
    n: usize,
    what: &str,
    by_name: impl Fn(&str) -> Option<usize>,
) -> Result<Vec<(usize, Value)>, ActionError> {
    match v {
        Value::Object(m) => m
            .iter()
            .map(|(k, x)| {
                let id = match k.parse::<usize>() {
                    Ok(i) => Value::from(i),
                    Err(_) => Value::from(k.as_str()),
                };
                Ok((index(&id, n, what, &by_name)?, x.clone()))
            })
            .collect(),
        Value::Array(items) => {
            let all_pairs = items
                .iter()
                .all(|x| x.as_array().is_some_and(|p| p.len() == 2));
            if all_pairs && !items.is_empty() {
                items
                    .iter()
                    .map(|p| {
                        let p = p.as_array().map(Vec::as_slice).unwrap_or(&[]);
                        Ok((index(&p[0], n, what, &by_name)?, p[1].clone()))
                    })
                    .collect()
            } else if items.len() == n {
                Ok(items.iter().cloned().enumerate().collect())
            } else if items.is_empty() {
                Ok(vec![])
            } else {
                err(format!(
                    "{what}: expected [[id, value], ...] or a vector of length {n}"
                ))
            }
        }
        _ => err(format!("{what}: expected a list or an object, got {v}")),
    }
}

/// `[id, ...]` or a full boolean mask of length n.
fn ids_or_mask(
    v: &Value,
    n: usize,
    what: &str,
    by_name: impl Fn(&str) -> Option<usize>,
) -> Result<Vec<usize>, ActionError> {
    let Some(items) = v.as_array() else {
        return err(format!("{what}: expected a list, got {v}"));
    };
    if items.len() == n && items.iter().all(Value::is_boolean) {
        return Ok(items
            .iter()
            .enumerate()
            .filter(|(_, x)| x.as_bool() == Some(true))
            .map(|(i, _)| i)
            .collect());
    }
    items.iter().map(|x| index(x, n, what, &by_name)).collect()
}

fn finite_number(x: &Value, key: &str, id: usize) -> Result<f64, ActionError> {
    let v = x
        .as_f64()
        .ok_or_else(|| ActionError(format!("{key}[{id}]: {x} is not a number")))?;
    if !v.is_finite() {
        return err(format!("{key}[{id}]: {v} is not finite"));
    }
    Ok(v)
}

fn storage_id(name: &str, net: &Network) -> Option<usize> {
    net.storages.iter().position(|s| s.name == name)
}
fn line_id(name: &str, net: &Network) -> Option<usize> {
    net.branch_index(name)
}
fn gen_id(name: &str, net: &Network) -> Option<usize> {
    net.gens.iter().position(|g| g.name == name)
}
fn load_id(name: &str, net: &Network) -> Option<usize> {
    net.loads.iter().position(|l| l.name == name)
}
fn sub_id(name: &str, net: &Network) -> Option<usize> {
    net.substations.iter().position(|s| s.name == name)
}

/// `substations_id` of a `set_bus` / `change_bus` dict: one value per element of each listed
/// substation, returned with its topo_vect position.
fn substation_values(
    part: &Value,
    layout: &TopoLayout,
    net: &Network,
    key: &str,
) -> Result<Vec<(usize, Value)>, ActionError> {
    let mut out = Vec::new();
    for (s, local) in pairs(part, layout.n_sub, "substations_id", |n| sub_id(n, net))? {
        let Some(values) = local.as_array() else {
            return err(format!(
                "{key}.substations_id[{s}]: expected a list of values"
            ));
        };
        if values.len() != layout.sub_info[s] {
            return err(format!(
                "{key}.substations_id[{s}]: {} values for {} elements",
                values.len(),
                layout.sub_info[s]
            ));
        }
        out.extend(layout.sub_positions(s).zip(values.iter().cloned()));
    }
    Ok(out)
}

/// Resolves an element name to its id.
type NameLookup = fn(&str, &Network) -> Option<usize>;

/// For an element part of a bus dict: how many such elements, their topo_vect positions, and
/// how their names resolve.
fn element_part<'a>(
    kind: &str,
    layout: &'a TopoLayout,
) -> Option<(usize, &'a [usize], NameLookup)> {
    Some(match kind {
        "lines_or_id" => (layout.n_line, &layout.line_or_pos, line_id),
        "lines_ex_id" => (layout.n_line, &layout.line_ex_pos, line_id),
        "loads_id" => (layout.n_load, &layout.load_pos, load_id),
        "generators_id" => (layout.n_gen, &layout.gen_pos, gen_id),
        "storages_id" => (layout.storage_pos.len(), &layout.storage_pos, storage_id),
        _ => return None,
    })
}

/// The `set_bus` sub-dict (or a full vector / position pairs): calls `apply(pos, value)`.
fn parse_bus_part(
    v: &Value,
    layout: &TopoLayout,
    net: &Network,
    key: &str,
    apply: &mut dyn FnMut(usize, &Value) -> Result<(), ActionError>,
) -> Result<(), ActionError> {
    let Some(m) = v.as_object() else {
        for (pos, x) in pairs(v, layout.dim_topo, key, |_| None)? {
            apply(pos, &x)?;
        }
        return Ok(());
    };
    for (kind, part) in m {
        if kind == "substations_id" {
            for (pos, x) in substation_values(part, layout, net, key)? {
                apply(pos, &x)?;
            }
        } else if let Some((n, positions, resolve)) = element_part(kind, layout) {
            for (i, x) in pairs(part, n, kind, |s| resolve(s, net))? {
                apply(positions[i], &x)?;
            }
        } else {
            return err(format!("{key}: unknown part {kind:?}"));
        }
    }
    Ok(())
}

fn parse_change_bus(
    v: &Value,
    layout: &TopoLayout,
    net: &Network,
    out: &mut [bool],
) -> Result<(), ActionError> {
    let Some(m) = v.as_object() else {
        for pos in ids_or_mask(v, layout.dim_topo, "change_bus", |_| None)? {
            out[pos] = true;
        }
        return Ok(());
    };
    for (kind, part) in m {
        if kind == "substations_id" {
            for (pos, x) in substation_values(part, layout, net, "change_bus")? {
                out[pos] = x.as_bool().unwrap_or(false) || x.as_f64().is_some_and(|f| f != 0.0);
            }
        } else if let Some((n, positions, resolve)) = element_part(kind, layout) {
            for i in ids_or_mask(part, n, kind, |s| resolve(s, net))? {
                out[positions[i]] = true;
            }
        } else {
            return err(format!("change_bus: unknown part {kind:?}"));
        }
    }
    Ok(())
}
