//! The learned adversary (paper §3.2): an ONNX policy over the attackable lines. Given the
//! current observation it scores every attackable line; the environment then attacks the best
//! connected candidate when its schedule says so.

use std::path::Path;

use super::onnx::{OnnxModel, PolicyError};
use crate::env::Observation;
use crate::env::encoding::ObsSpec;

pub struct LearnedAdversary {
    model: OnnxModel,
    spec: ObsSpec,
    /// Attackable lines, in the order of the model's logits.
    pub lines: Vec<usize>,
    obs: Vec<f32>,
}

impl LearnedAdversary {
    /// Load `path`; its metadata must match `spec` (`gridsentry.obs_spec_hash`) and, if present,
    /// `gridsentry.kind` must be "adversary". Its logits must have one entry per attackable line.
    pub fn load(
        path: &Path,
        spec: ObsSpec,
        lines: Vec<usize>,
        runtime: Option<&Path>,
    ) -> Result<LearnedAdversary, PolicyError> {
        let model = OnnxModel::load(path, runtime)?;
        model.check_feed_forward()?;
        let shown = path.display().to_string();
        let fail = |message: String| PolicyError::Model {
            path: shown.clone(),
            message,
        };
        match model.meta("gridsentry.obs_spec_hash") {
            Some(h) if h == spec.hash() => {}
            Some(h) => {
                return Err(fail(format!(
                    "observation spec hash {h} differs from this grid's {} (the model was trained on another encoding)",
                    spec.hash()
                )));
            }
            None => return Err(fail("metadata gridsentry.obs_spec_hash is missing".into())),
        }
        if let Some(kind) = model.meta("gridsentry.kind")
            && kind != "adversary"
        {
            return Err(fail(format!(
                "gridsentry.kind is {kind:?}, expected \"adversary\""
            )));
        }
        let mut adv = LearnedAdversary {
            obs: vec![0.0; spec.size],
            model,
            spec,
            lines,
        };
        // One dry run checks the output width.
        let width = adv.model.logits(&adv.obs)?.len();
        if width != adv.lines.len() {
            return Err(fail(format!(
                "logits have {width} entries for {} attackable lines",
                adv.lines.len()
            )));
        }
        Ok(adv)
    }

    /// The attackable lines the model was trained on (`gridsentry.attack_lines`, names joined
    /// by commas), when its metadata says.
    pub fn trained_lines(&self) -> Option<&str> {
        self.model.meta("gridsentry.attack_lines")
    }

    /// Scores of the attackable lines for this observation.
    pub fn scores(&mut self, obs: &Observation) -> Result<Vec<f32>, PolicyError> {
        self.spec
            .encode(obs, &mut self.obs)
            .map_err(|m| PolicyError::Runtime(format!("encoding the observation: {m}")))?;
        self.model.logits(&self.obs)
    }

    /// The highest-scoring line among `candidates` (connected attackable lines).
    pub fn pick(&self, scores: &[f32], candidates: &[usize]) -> Option<usize> {
        candidates
            .iter()
            .filter_map(|&l| {
                self.lines
                    .iter()
                    .position(|&x| x == l)
                    .map(|k| (l, scores[k]))
            })
            .max_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(l, _)| l)
    }
}
