//! The observation encoding: the one definition of what a policy sees (DESIGN.md §4). Built from
//! raw grid quantities (`Observation`), so the daemon encodes live telemetry with the same code.
//! The spec (field names, offsets, lengths, scales, version) is serialised to JSON and hashed; the
//! hash goes into every model's metadata and card.

use serde::{Deserialize, Serialize};

use super::action_table::fnv1a_hex;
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
        fnv1a_hex(self.to_json().as_bytes())
    }

    /// Encode a raw observation into `out` (length `size`). Errors name the field whose length
    /// does not match the spec.
    pub fn encode(&self, o: &Observation, out: &mut [f32]) -> Result<(), String> {
        if out.len() != self.size {
            return Err(format!(
                "output has {} slots, the spec needs {}",
                out.len(),
                self.size
            ));
        }
        let bools = |v: &[bool]| {
            v.iter()
                .map(|&b| if b { 1.0 } else { 0.0 })
                .collect::<Vec<f64>>()
        };
        let ints = |v: &[i32]| v.iter().map(|&x| f64::from(x)).collect::<Vec<f64>>();
        for f in &self.fields {
            let raw: Vec<f64> = match f.name.as_str() {
                "rho" => o.rho.iter().map(|r| r.clamp(0.0, 3.0)).collect(),
                "line_status" => bools(&o.line_status),
                "topo_bus2" => o
                    .topo_vect
                    .iter()
                    .map(|&t| f64::from(u8::from(t == 2)))
                    .collect(),
                "topo_disconnected" => o
                    .topo_vect
                    .iter()
                    .map(|&t| f64::from(u8::from(t == -1)))
                    .collect(),
                "p_or" => o.p_or.clone(),
                "gen_p" => o.gen_p.clone(),
                "gen_q" => o.gen_q.clone(),
                "load_p" => o.load_p.clone(),
                "load_q" => o.load_q.clone(),
                "actual_dispatch" => o.actual_dispatch.clone(),
                "target_dispatch" => o.target_dispatch.clone(),
                "timestep_overflow" => ints(&o.timestep_overflow),
                "cooldown_line" => ints(&o.time_before_cooldown_line),
                "cooldown_sub" => ints(&o.time_before_cooldown_sub),
                other => return Err(format!("unknown field {other:?} in the spec")),
            };
            if raw.len() != f.len {
                return Err(format!(
                    "field {:?}: {} values, the spec says {}",
                    f.name,
                    raw.len(),
                    f.len
                ));
            }
            for (k, v) in raw.iter().enumerate() {
                if !v.is_finite() {
                    return Err(format!("field {:?}[{k}] is not finite ({v})", f.name));
                }
                out[f.offset + k] = (v / f.scale) as f32;
            }
        }
        Ok(())
    }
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
