//! ONNX models through ONNX Runtime (`ort`, `load-dynamic`): finding the runtime library (the one
//! inside the PyPI `onnxruntime` wheel), loading a model with its input/output names and
//! `gridsentry.*` metadata, and running feed-forward inference (DESIGN.md §4–5). Every failure is
//! a `PolicyError` naming the file; nothing here panics on bad models or a missing runtime.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

use ort::session::Session;
use ort::value::{Tensor, TensorRef};

#[derive(Debug, thiserror::Error)]
pub enum PolicyError {
    #[error("ONNX Runtime: {0}")]
    Runtime(String),
    #[error("{path}: {message}")]
    Model { path: String, message: String },
}

/// Where the ONNX Runtime library is looked for, in order: `ORT_DYLIB_PATH`, the given path (from
/// the config), then the project's Python environment (`.venv/lib/python3.*/site-packages/
/// onnxruntime/capi/libonnxruntime.so*`) under the current directory and its parents.
pub fn find_runtime(configured: Option<&Path>) -> Result<PathBuf, PolicyError> {
    if let Ok(p) = std::env::var("ORT_DYLIB_PATH")
        && !p.is_empty()
    {
        return Ok(PathBuf::from(p));
    }
    if let Some(p) = configured {
        return Ok(p.to_path_buf());
    }
    let mut dir = std::env::current_dir().ok();
    while let Some(d) = dir {
        let lib = d.join(".venv/lib");
        if let Ok(entries) = std::fs::read_dir(&lib) {
            let mut pythons: Vec<PathBuf> =
                entries.filter_map(|e| e.ok().map(|e| e.path())).collect();
            pythons.sort();
            for py in pythons {
                let capi = py.join("site-packages/onnxruntime/capi");
                if let Ok(files) = std::fs::read_dir(&capi) {
                    let mut libs: Vec<PathBuf> = files
                        .filter_map(|e| e.ok().map(|e| e.path()))
                        .filter(|p| {
                            p.file_name()
                                .and_then(|n| n.to_str())
                                .is_some_and(|n| n.starts_with("libonnxruntime.so"))
                        })
                        .collect();
                    libs.sort();
                    if let Some(found) = libs.pop() {
                        return Ok(found);
                    }
                }
            }
        }
        dir = d.parent().map(Path::to_path_buf);
    }
    Err(PolicyError::Runtime(
        "libonnxruntime.so not found: set ORT_DYLIB_PATH, or install the PyPI onnxruntime wheel into .venv \
         (tools/setup-python.sh)"
            .into(),
    ))
}

/// Intra-op threads of the sessions made from now on (`model.intra_threads`; default 1).
static INTRA_THREADS: AtomicUsize = AtomicUsize::new(1);

/// Set the intra-op thread count of later sessions (at least 1).
pub fn set_intra_threads(n: usize) {
    INTRA_THREADS.store(n.max(1), Ordering::Relaxed);
}

/// Whether the intra-op pool's threads spin while waiting for work (`model.intra_spinning`;
/// ONNX Runtime's default, true). Only matters with more than one intra-op thread.
static INTRA_SPINNING: AtomicBool = AtomicBool::new(true);

/// Set the intra-op spinning of later sessions.
pub fn set_intra_spinning(on: bool) {
    INTRA_SPINNING.store(on, Ordering::Relaxed);
}

static RUNTIME: OnceLock<Result<(ort::environment::Environment, PathBuf), String>> =
    OnceLock::new();

/// Load ONNX Runtime once per process; later calls return the same result.
pub fn runtime(
    configured: Option<&Path>,
) -> Result<(&'static ort::environment::Environment, &'static Path), PolicyError> {
    let loaded = RUNTIME.get_or_init(|| {
        let path = find_runtime(configured).map_err(|e| e.to_string())?;
        let builder = ort::init_from(&path).map_err(|e| load_error_text(&e))?;
        let env = builder
            .with_name("gridsentry")
            .build()
            .map_err(|e| format!("{}: {e}", path.display()))?;
        Ok((env, path))
    });
    match loaded {
        Ok((env, path)) => Ok((env, path.as_path())),
        Err(e) => Err(PolicyError::Runtime(e.clone())),
    }
}

/// The dlopen reason is only in the error's source; show it.
fn load_error_text(e: &ort::LoadDynamicError) -> String {
    use std::error::Error;
    match e {
        ort::LoadDynamicError::Dlopen { error, path } => format!(
            "cannot load {}: {}",
            path.display(),
            error
                .source()
                .map(|s| s.to_string())
                .unwrap_or_else(|| error.to_string())
        ),
        other => other.to_string(),
    }
}

/// A loaded model.
pub struct OnnxModel {
    pub path: PathBuf,
    session: Session,
    pub inputs: Vec<String>,
    pub outputs: Vec<String>,
    /// Custom metadata properties (e.g. `gridsentry.obs_spec_hash`).
    pub metadata: BTreeMap<String, String>,
}

impl OnnxModel {
    pub fn load(path: &Path, runtime_path: Option<&Path>) -> Result<OnnxModel, PolicyError> {
        let (env, _) = runtime(runtime_path)?;
        let shown = path.display().to_string();
        let model_err = |message: String| PolicyError::Model {
            path: shown.clone(),
            message,
        };
        if !path.is_file() {
            return Err(model_err("no such file".into()));
        }
        let builder = Session::builder(env).map_err(|e| model_err(e.to_string()))?;
        let builder = builder
            .with_intra_threads(INTRA_THREADS.load(Ordering::Relaxed))
            .map_err(|e| model_err(e.to_string()))?;
        let builder = builder
            .with_intra_op_spinning(INTRA_SPINNING.load(Ordering::Relaxed))
            .map_err(|e| model_err(e.to_string()))?;
        let mut builder = builder
            .with_inter_threads(1)
            .map_err(|e| model_err(e.to_string()))?;
        let session = builder
            .commit_from_file(path)
            .map_err(|e| model_err(format!("not a loadable ONNX model: {e}")))?;
        let inputs = session
            .inputs()
            .iter()
            .map(|i| i.name().to_string())
            .collect();
        let outputs = session
            .outputs()
            .iter()
            .map(|o| o.name().to_string())
            .collect();
        let mut metadata = BTreeMap::new();
        if let Ok(md) = session.metadata()
            && let Ok(keys) = md.custom_keys()
        {
            for k in keys {
                if let Some(v) = md.custom(&k) {
                    metadata.insert(k, v);
                }
            }
        }
        Ok(OnnxModel {
            path: path.to_path_buf(),
            session,
            inputs,
            outputs,
            metadata,
        })
    }

    pub fn meta(&self, key: &str) -> Option<&str> {
        self.metadata.get(key).map(String::as_str)
    }

    fn err(&self, message: String) -> PolicyError {
        PolicyError::Model {
            path: self.path.display().to_string(),
            message,
        }
    }

    /// Check that the model has the feed-forward I/O of DESIGN.md §4 (`obs` → `logits`).
    pub fn check_feed_forward(&self) -> Result<(), PolicyError> {
        if !self.inputs.iter().any(|i| i == "obs") {
            return Err(self.err(format!(
                "no input named \"obs\" (inputs: {:?})",
                self.inputs
            )));
        }
        if !self.outputs.iter().any(|o| o == "logits") {
            return Err(self.err(format!(
                "no output named \"logits\" (outputs: {:?})",
                self.outputs
            )));
        }
        Ok(())
    }

    /// Logits for one observation (batch of 1).
    pub fn logits(&mut self, obs: &[f32]) -> Result<Vec<f32>, PolicyError> {
        self.output_for_obs(obs, "logits")
    }

    /// `memory_out` for one observation from a model whose only input is `obs` (a memory
    /// sidecar, `tools/train/memory_sidecar.py`).
    pub fn memory_out(&mut self, obs: &[f32]) -> Result<Vec<f32>, PolicyError> {
        self.output_for_obs(obs, "memory_out")
    }

    /// Output `name` of a model fed `obs` alone (batch of 1).
    fn output_for_obs(&mut self, obs: &[f32], name: &str) -> Result<Vec<f32>, PolicyError> {
        let path = self.path.display().to_string();
        let wrap = |e: ort::Error| PolicyError::Model {
            path: path.clone(),
            message: format!("inference failed: {e}"),
        };
        let obs_t = TensorRef::from_array_view(([1usize, obs.len()], obs)).map_err(wrap)?;
        let outputs = self
            .session
            .run(ort::inputs!["obs" => obs_t])
            .map_err(wrap)?;
        let Some(value) = outputs.get(name) else {
            return Err(wrap(ort::Error::new(format!("no output named {name:?}"))));
        };
        let (_, data) = value.try_extract_tensor::<f32>().map_err(wrap)?;
        Ok(data.to_vec())
    }
}

/// What one policy evaluation returns.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PolicyOutput {
    pub logits: Vec<f32>,
    /// Critic value (0 when the model has no `value` output).
    pub value: f32,
    /// This step's memory entries (`[layers × dim]`), empty for feed-forward models.
    pub memory_out: Vec<f32>,
}

/// The memory geometry of a history model, from its input shape and metadata.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct MemoryShape {
    pub layers: usize,
    pub slots: usize,
    pub dim: usize,
}

impl OnnxModel {
    /// Whether the model takes a history (`memory`, `memory_len` → `memory_out`).
    pub fn is_history(&self) -> bool {
        self.inputs.iter().any(|i| i == "memory")
    }

    /// The memory geometry: `gridsentry.memory_{layers,slots,dim}` metadata, checked against
    /// the `memory` input's static dimensions where the graph fixes them.
    pub fn memory_shape(&self) -> Result<Option<MemoryShape>, PolicyError> {
        if !self.is_history() {
            return Ok(None);
        }
        for needed in ["memory_len"] {
            if !self.inputs.iter().any(|i| i == needed) {
                return Err(self.err(format!(
                    "history model without a \"{needed}\" input (inputs: {:?})",
                    self.inputs
                )));
            }
        }
        if !self.outputs.iter().any(|o| o == "memory_out") {
            return Err(self.err(format!(
                "history model without a \"memory_out\" output (outputs: {:?})",
                self.outputs
            )));
        }
        let meta = |k: &str| -> Result<usize, PolicyError> {
            let key = format!("gridsentry.memory_{k}");
            self.meta(&key)
                .ok_or_else(|| self.err(format!("metadata {key} is missing")))?
                .parse::<usize>()
                .map_err(|e| self.err(format!("metadata {key}: {e}")))
                .and_then(|v| {
                    if v == 0 {
                        Err(self.err(format!("metadata {key} is 0")))
                    } else {
                        Ok(v)
                    }
                })
        };
        let shape = MemoryShape {
            layers: meta("layers")?,
            slots: meta("slots")?,
            dim: meta("dim")?,
        };
        // The ring holds 2 × layers × slots × dim floats (history.rs): refuse absurd sizes here
        // rather than overflow or abort on the allocation.
        const MAX_RING_FLOATS: usize = 1 << 26;
        let ring_floats = [shape.layers, shape.slots, shape.dim]
            .iter()
            .try_fold(2usize, |acc, &v| acc.checked_mul(v));
        if ring_floats.is_none_or(|n| n > MAX_RING_FLOATS) {
            return Err(self.err(format!(
                "metadata memory shape {} layers x {} slots x {} floats is too large for a history ring (at most {} floats)",
                shape.layers, shape.slots, shape.dim, MAX_RING_FLOATS / 2
            )));
        }
        if let Some(input) = self.session.inputs().iter().find(|i| i.name() == "memory")
            && let Some(dims) = input.dtype().tensor_shape()
        {
            let want = [shape.layers, shape.slots, shape.dim];
            for (k, (&got, &w)) in dims.iter().skip(1).zip(&want).enumerate() {
                if got > 0 && got as usize != w {
                    return Err(self.err(format!(
                        "memory input dimension {} is {got}, the metadata says {w}",
                        k + 1
                    )));
                }
            }
        }
        Ok(Some(shape))
    }

    /// One evaluation (batch of 1). `memory` is the ring window `[layers, slots, dim]` and the
    /// number of valid (last) slots, for history models; `None` for feed-forward ones.
    pub fn run(
        &mut self,
        obs: &[f32],
        memory: Option<(&[f32], MemoryShape, usize)>,
    ) -> Result<PolicyOutput, PolicyError> {
        let path = self.path.display().to_string();
        let wrap = |e: ort::Error| PolicyError::Model {
            path: path.clone(),
            message: format!("inference failed: {e}"),
        };
        let obs_t = TensorRef::from_array_view(([1usize, obs.len()], obs)).map_err(wrap)?;
        let has_value = self.outputs.iter().any(|o| o == "value");
        let outputs = match memory {
            Some((window, shape, valid)) => {
                let mem_t = TensorRef::from_array_view((
                    [1usize, shape.layers, shape.slots, shape.dim],
                    window,
                ))
                .map_err(wrap)?;
                let len_t = Tensor::from_array(([1usize], vec![valid as i64])).map_err(wrap)?;
                self.session
                    .run(ort::inputs!["obs" => obs_t, "memory" => mem_t, "memory_len" => len_t])
                    .map_err(wrap)?
            }
            None => self
                .session
                .run(ort::inputs!["obs" => obs_t])
                .map_err(wrap)?,
        };
        let (_, logits) = outputs["logits"]
            .try_extract_tensor::<f32>()
            .map_err(wrap)?;
        let value = if has_value {
            let (_, v) = outputs["value"].try_extract_tensor::<f32>().map_err(wrap)?;
            v.first().copied().unwrap_or(0.0)
        } else {
            0.0
        };
        let memory_out = if memory.is_some() {
            let (_, m) = outputs["memory_out"]
                .try_extract_tensor::<f32>()
                .map_err(wrap)?;
            m.to_vec()
        } else {
            Vec::new()
        };
        Ok(PolicyOutput {
            logits: logits.to_vec(),
            value,
            memory_out,
        })
    }
}
