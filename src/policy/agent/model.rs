//! Model loading and its checks. A protagonist `.onnx` is accepted for a grid only when its
//! metadata names this grid's observation spec and action table (hashes), this grid if it names
//! one, kind "protagonist" if it says, its logits cover the table, and a model card beside it
//! (`X.json`) agrees (`Agent::load_model`). A history model's memory sidecar (`X.memory.onnx`) is
//! taken only when it computes the model's `memory_out` to the bit on probe observations
//! (`load_sidecar`). `ModelPolicy` runs the loaded model and keeps its GTrXL history ring.
//! Held by `tests/node_daemon.rs` (`a_corrupt_model_file_and_a_bad_config_are_clear_errors`: a
//! corrupt file and a model of another observation spec refused, named) and
//! `tests/agent_speculation.rs` (`a_sidecar_of_another_model_is_refused`: another model's sidecar,
//! or a file that is no sidecar, refused at start-up with its name).

use std::path::Path;

use super::Agent;
use crate::env::Env;
use crate::env::action_table::ActionTable;
use crate::env::encoding::spec_for;
use crate::policy::history::HistoryRing;
use crate::policy::onnx::{MemoryShape, OnnxModel, PolicyError, PolicyOutput};

pub struct ModelPolicy {
    pub model: OnnxModel,
    pub model_id: String,
    memory: Option<(MemoryShape, HistoryRing)>,
    /// The history model's memory sidecar (obs → memory_out alone), when one lies beside it.
    sidecar: Option<OnnxModel>,
}

impl Agent {
    /// Load a protagonist model for this grid: its metadata must name this observation spec and
    /// action table (hashes), this grid if it names one, kind "protagonist" if it says; its logits
    /// must cover the table; a model card beside it (`X.json`), if any, must agree.
    pub fn load_model(
        path: &Path,
        env: &Env,
        grid: &str,
        table: &ActionTable,
        runtime: Option<&Path>,
    ) -> Result<ModelPolicy, PolicyError> {
        let mut model = OnnxModel::load(path, runtime)?;
        model.check_feed_forward()?;
        let shown = path.display().to_string();
        let fail = |message: String| PolicyError::Model {
            path: shown.clone(),
            message,
        };
        // The kind first: an adversary's metadata lacks the action table, and saying so would
        // hide that the wrong kind of model was given.
        match model.meta("gridsentry.kind") {
            Some("adversary") => {
                return Err(fail(
                    "this is an adversary model (gridsentry.kind = \"adversary\": it chooses lines \
                     to attack), not a protagonist (an agent choosing grid actions); give it to \
                     --adversary, and a protagonist .onnx or do-nothing / reconnect / greedy here"
                        .into(),
                ));
            }
            Some(kind) if kind != "protagonist" => {
                return Err(fail(format!(
                    "gridsentry.kind is {kind:?}, expected \"protagonist\""
                )));
            }
            _ => {}
        }
        let spec = spec_for(grid, &env.layout, &env.gens);
        let want = [
            ("gridsentry.obs_spec_hash", spec.hash(), "observation spec"),
            ("gridsentry.action_table", table.hash(), "action table"),
        ];
        for (key, expected, what) in &want {
            match model.meta(key) {
                Some(h) if h == expected => {}
                Some(h) => {
                    return Err(fail(format!(
                        "{key} is {h}, but this grid's {what} hashes to {expected} (the model was built for another {what})"
                    )));
                }
                None => return Err(fail(format!("metadata {key} is missing"))),
            }
        }
        if let Some(g) = model.meta("gridsentry.grid")
            && g != grid
        {
            return Err(fail(format!(
                "gridsentry.grid is {g:?}, this daemon serves {grid:?}"
            )));
        }
        let card = path.with_extension("json");
        if card.is_file() {
            let text = std::fs::read_to_string(&card)
                .map_err(|e| fail(format!("model card {}: {e}", card.display())))?;
            let v: serde_json::Value = serde_json::from_str(&text)
                .map_err(|e| fail(format!("model card {}: not JSON: {e}", card.display())))?;
            for (field, key) in [
                ("obs_spec_hash", "gridsentry.obs_spec_hash"),
                ("action_table_hash", "gridsentry.action_table"),
            ] {
                if let (Some(c), Some(m)) = (v.get(field).and_then(|x| x.as_str()), model.meta(key))
                    && c != m
                {
                    return Err(fail(format!(
                        "model card {} says {field} {c}, the model's metadata {m}",
                        card.display()
                    )));
                }
            }
        } else {
            tracing::warn!("{}: no model card beside the model", path.display());
        }
        let memory = model.memory_shape()?;
        let model_id = model
            .meta("gridsentry.model_id")
            .map(str::to_string)
            .unwrap_or_else(|| {
                path.file_stem()
                    .map(|s| s.to_string_lossy().into_owned())
                    .unwrap_or_default()
            });
        let sidecar = match memory {
            Some(shape) => load_sidecar(path, &mut model, shape, spec.size, runtime)?,
            None => None,
        };
        let mut policy = ModelPolicy {
            model,
            model_id,
            memory: memory.map(|m| (m, HistoryRing::new(m.layers, m.slots, m.dim))),
            sidecar,
        };
        let dry = vec![0.0; spec.size];
        let out = policy.evaluate(&dry)?;
        policy.reset_history();
        if out.logits.len() != table.len() {
            return Err(fail(format!(
                "logits have {} entries for an action table of {}",
                out.logits.len(),
                table.len()
            )));
        }
        Ok(policy)
    }
}

impl ModelPolicy {
    pub fn is_history(&self) -> bool {
        self.memory.is_some()
    }
    pub fn reset_history(&mut self) {
        if let Some((_, ring)) = &mut self.memory {
            ring.reset();
        }
    }
    /// One evaluation; a history model's `memory_out` is appended to the ring.
    pub fn evaluate(&mut self, encoded: &[f32]) -> Result<PolicyOutput, PolicyError> {
        match &mut self.memory {
            None => self.model.run(encoded, None),
            Some((shape, ring)) => {
                let valid = ring.len();
                let out = self
                    .model
                    .run(encoded, Some((ring.window(), *shape, valid)))?;
                ring.push(&out.memory_out).map_err(|m| PolicyError::Model {
                    path: self.model.path.display().to_string(),
                    message: m,
                })?;
                Ok(out)
            }
        }
    }

    /// Whether a memory sidecar was loaded beside the model.
    pub fn has_sidecar(&self) -> bool {
        self.sidecar.is_some()
    }

    /// Append this step's ring entry with the memory sidecar alone (no logits, no value).
    /// Without a sidecar (or for a feed-forward model) this runs the whole model.
    pub fn advance_memory(&mut self, encoded: &[f32]) -> Result<(), PolicyError> {
        match (&mut self.sidecar, &mut self.memory) {
            (Some(sidecar), Some((_, ring))) => {
                let entry = sidecar.memory_out(encoded)?;
                ring.push(&entry).map_err(|m| PolicyError::Model {
                    path: sidecar.path.display().to_string(),
                    message: m,
                })
            }
            _ => self.evaluate(encoded).map(|_| ()),
        }
    }
}

/// Where a history model's memory sidecar lies: `X.onnx` → `X.memory.onnx`.
pub fn sidecar_path(model: &Path) -> std::path::PathBuf {
    let stem = model
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    model.with_file_name(format!("{stem}.memory.onnx"))
}

/// Probe observations for the sidecar check: deterministic, spread over [-4, 4].
fn probe_observation(k: usize, size: usize) -> Vec<f32> {
    let mut state = 0x9E37_79B9_7F4A_7C15u64 ^ (k as u64).wrapping_mul(0xD1B5_4A32_D192_ED03);
    (0..size)
        .map(|_| {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            ((state >> 40) as f32 / (1u64 << 24) as f32 - 0.5) * 8.0
        })
        .collect()
}

/// Load the sidecar beside `path`, if any, and check that it computes exactly the model's
/// `memory_out`: its metadata names kind "memory" and the model's observation spec and memory
/// width, and on a few probe observations its output has the same bits as the model's.
fn load_sidecar(
    path: &Path,
    model: &mut OnnxModel,
    shape: MemoryShape,
    obs_size: usize,
    runtime: Option<&Path>,
) -> Result<Option<OnnxModel>, PolicyError> {
    let side_path = sidecar_path(path);
    if !side_path.is_file() {
        return Ok(None);
    }
    let shown = side_path.display().to_string();
    let fix = format!(
        "regenerate it with `tools/train/memory_sidecar.py --model {}` or delete it",
        path.display()
    );
    let fail = |message: String| PolicyError::Model {
        path: shown.clone(),
        message: format!("memory sidecar of {}: {message}; {fix}", path.display()),
    };
    let mut sidecar = OnnxModel::load(&side_path, runtime).map_err(|e| fail(e.to_string()))?;
    if !sidecar.inputs.iter().any(|i| i == "obs")
        || !sidecar.outputs.iter().any(|o| o == "memory_out")
    {
        return Err(fail(format!(
            "needs input \"obs\" and output \"memory_out\" (inputs {:?}, outputs {:?})",
            sidecar.inputs, sidecar.outputs
        )));
    }
    if sidecar.meta("gridsentry.kind") != Some("memory") {
        return Err(fail(format!(
            "gridsentry.kind is {:?}, expected \"memory\"",
            sidecar.meta("gridsentry.kind")
        )));
    }
    for key in ["gridsentry.obs_spec_hash", "gridsentry.memory_dim"] {
        if sidecar.meta(key) != model.meta(key) {
            return Err(fail(format!(
                "{key} is {:?}, the model's is {:?}",
                sidecar.meta(key),
                model.meta(key)
            )));
        }
    }
    // The full model's memory_out does not depend on the ring; an empty one is enough.
    let ring = vec![0.0f32; shape.layers * shape.slots * shape.dim];
    for k in 0..4 {
        let obs = probe_observation(k, obs_size);
        let want = model.run(&obs, Some((&ring, shape, 0)))?.memory_out;
        let got = sidecar.memory_out(&obs).map_err(|e| fail(e.to_string()))?;
        let same = got.len() == want.len()
            && got
                .iter()
                .zip(&want)
                .all(|(a, b)| a.to_bits() == b.to_bits());
        if !same {
            let worst = got
                .iter()
                .zip(&want)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0f32, f32::max);
            return Err(fail(format!(
                "its memory_out differs from the model's on probe observation {k} ({} vs {} values, up to {worst:e} apart): it was made from another model",
                got.len(),
                want.len()
            )));
        }
    }
    tracing::info!("{}: memory sidecar {} checked", path.display(), shown);
    Ok(Some(sidecar))
}
