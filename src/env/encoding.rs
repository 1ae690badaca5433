//! The observation encoding: the one definition of what a policy sees (DESIGN.md §4). Built from
//! raw grid quantities (`Observation`), so the daemon encodes live telemetry with the same code.
//! The spec (field names, offsets, lengths, scales, version) is serialised to JSON and hashed; the
//! hash goes into every model's metadata and card.

use serde::{Deserialize, Serialize};

use super::environment::Observation;
use crate::grid::grid2op::GenCharacteristics;

pub const OBS_VERSION: u32 = 1;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Field {
    pub name: String,
    pub offset: usize,
    pub len: usize,
    /// What the raw value is divided by (or how it is mapped: see `encode`).
    pub scale: f64,
    pub doc: String,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ObsSpec {
    pub version: u32,
    pub grid: String,
    pub size: usize,
    pub fields: Vec<Field>,
}

impl ObsSpec {
    /// The spec for a grid with these sizes and generator limits.
    pub fn new(
        grid: &str,
        n_line: usize,
        n_gen: usize,
        n_load: usize,
        n_sub: usize,
        dim_topo: usize,
    ) -> ObsSpec {
        let parts: [(&str, usize, f64, &str); 14] = [
            (
                "rho",
                n_line,
                1.0,
                "a_or / thermal limit, clipped to [0, 3]",
            ),
            ("line_status", n_line, 1.0, "1 connected, 0 disconnected"),
            (
                "topo_bus2",
                dim_topo,
                1.0,
                "1 when the element sits on busbar 2",
            ),
            (
                "topo_disconnected",
                dim_topo,
                1.0,
                "1 when the element is disconnected",
            ),
            ("p_or", n_line, 100.0, "origin active flow, MW / 100"),
            ("gen_p", n_gen, 100.0, "generator active power, MW / 100"),
            (
                "gen_q",
                n_gen,
                100.0,
                "generator reactive power, MVAr / 100",
            ),
            ("load_p", n_load, 100.0, "load active power, MW / 100"),
            ("load_q", n_load, 100.0, "load reactive power, MVAr / 100"),
            ("actual_dispatch", n_gen, 10.0, "actual redispatch, MW / 10"),
            ("target_dispatch", n_gen, 10.0, "target redispatch, MW / 10"),
            (
                "timestep_overflow",
                n_line,
                3.0,
                "consecutive overflow steps / 3",
            ),
            (
                "cooldown_line",
                n_line,
                10.0,
                "steps before the line is actionable / 10",
            ),
            (
                "cooldown_sub",
                n_sub,
                10.0,
                "steps before the substation is actionable / 10",
            ),
        ];
        let mut fields = Vec::new();
        let mut offset = 0;
        for (name, len, scale, doc) in parts {
            fields.push(Field {
                name: name.to_string(),
                offset,
                len,
                scale,
                doc: doc.to_string(),
            });
            offset += len;
        }
        ObsSpec {
            version: OBS_VERSION,
            grid: grid.to_string(),
            size: offset,
            fields,
        }
    }

    pub fn to_json(&self) -> String {
        serde_json::to_string(self).unwrap_or_default()
    }

    pub fn hash(&self) -> String {
        crate::hash::fnv1a64_hex(self.to_json().as_bytes())
    }

    /// Encode a raw observation into `out` (length `size`). Errors name the field whose length
    /// does not match the spec, that holds a value that is not finite, or whose slots lie outside
    /// `out` (a spec read from elsewhere).
    pub fn encode(&self, o: &Observation, out: &mut [f32]) -> Result<(), String> {
        if out.len() != self.size {
            return Err(format!(
                "output has {} slots, the spec needs {}",
                out.len(),
                self.size
            ));
        }
        let flag = |b: bool| if b { 1.0 } else { 0.0 };
        for f in &self.fields {
            match f.name.as_str() {
                "rho" => put(f, out, o.rho.iter().map(|r| r.clamp(0.0, 3.0))),
                "line_status" => put(f, out, o.line_status.iter().map(|&b| flag(b))),
                "topo_bus2" => put(f, out, o.topo_vect.iter().map(|&t| flag(t == 2))),
                "topo_disconnected" => put(f, out, o.topo_vect.iter().map(|&t| flag(t == -1))),
                "p_or" => put(f, out, o.p_or.iter().copied()),
                "gen_p" => put(f, out, o.gen_p.iter().copied()),
                "gen_q" => put(f, out, o.gen_q.iter().copied()),
                "load_p" => put(f, out, o.load_p.iter().copied()),
                "load_q" => put(f, out, o.load_q.iter().copied()),
                "actual_dispatch" => put(f, out, o.actual_dispatch.iter().copied()),
                "target_dispatch" => put(f, out, o.target_dispatch.iter().copied()),
                "timestep_overflow" => {
                    put(f, out, o.timestep_overflow.iter().map(|&x| f64::from(x)))
                }
                "cooldown_line" => put(
                    f,
                    out,
                    o.time_before_cooldown_line.iter().map(|&x| f64::from(x)),
                ),
                "cooldown_sub" => put(
                    f,
                    out,
                    o.time_before_cooldown_sub.iter().map(|&x| f64::from(x)),
                ),
                other => Err(format!("unknown field {other:?} in the spec")),
            }?;
        }
        Ok(())
    }
}

/// Write one field's raw values, divided by its scale, into its slots of `out`.
fn put(f: &Field, out: &mut [f32], raw: impl ExactSizeIterator<Item = f64>) -> Result<(), String> {
    if raw.len() != f.len {
        return Err(format!(
            "field {:?}: {} values, the spec says {}",
            f.name,
            raw.len(),
            f.len
        ));
    }
    let size = out.len();
    let slots = f
        .offset
        .checked_add(f.len)
        .and_then(|end| out.get_mut(f.offset..end))
        .ok_or_else(|| {
            format!(
                "field {:?}: slots {}..{} lie outside the observation's {} slots",
                f.name,
                f.offset,
                f.offset.saturating_add(f.len),
                size
            )
        })?;
    for (k, (slot, v)) in slots.iter_mut().zip(raw).enumerate() {
        if !v.is_finite() {
            return Err(format!("field {:?}[{k}] is not finite ({v})", f.name));
        }
        *slot = (v / f.scale) as f32;
    }
    Ok(())
}

/// The spec of an environment's grid.
pub fn spec_for(
    grid: &str,
    layout: &super::layout::TopoLayout,
    _gens: &[GenCharacteristics],
) -> ObsSpec {
    ObsSpec::new(
        grid,
        layout.n_line,
        layout.n_gen,
        layout.n_load,
        layout.n_sub,
        layout.dim_topo,
    )
}
