//! ONNX models through ONNX Runtime (`ort`, `load-dynamic`): finding the runtime library (the one
//! inside the PyPI `onnxruntime` wheel), loading a model with its input/output names and
//! `gridsentry.*` metadata, and running feed-forward inference (DESIGN.md §4–5). Every failure is
//! a `PolicyError` naming the file; nothing here panics on bad models or a missing runtime.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use ort::session::Session;
use ort::value::Tensor;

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
            .with_intra_threads(1)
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
        let tensor = Tensor::from_array(([1usize, obs.len()], obs.to_vec()))
            .map_err(|e| self.err(e.to_string()))?;
        let path = self.path.display().to_string();
        let wrap = |e: ort::Error| PolicyError::Model {
            path: path.clone(),
            message: format!("inference failed: {e}"),
        };
        let outputs = self
            .session
            .run(ort::inputs!["obs" => tensor])
            .map_err(wrap)?;
        let (_, logits) = outputs["logits"]
            .try_extract_tensor::<f32>()
            .map_err(wrap)?;
        Ok(logits.to_vec())
    }
}
