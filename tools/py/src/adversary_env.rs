//! `AdversaryEnv`: the learned adversary's training environment (the crate's
//! `policy::adversary_env::AdversaryEnv`).

use numpy::PyArray1;

use pyo3::intern;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use serde_json::Value;

use crate::convert::{EnvStep, build_core, config_value, episode_dict, value_err};
use crate::core::DEFAULT_ATTACK_LINES;

/// The learned adversary's training environment: `AdversaryEnv(config)` where config is an `Env`
/// config plus `protagonist` (ONNX path over the config's action table: feed-forward or GTrXL
/// history model, run as the daemon runs it), `attack_lines` (names; default
/// rte_case14_opponent's six), `first`/`every`/`duration` (the paper's schedule: 20/20/10) and
/// `game_over_bonus` (default 1.0): the crate's `policy::adversary_env::AdversaryEnv`. With
/// `protagonist_guard: true` the protagonist decides as `gridsentry eval --guard` does (the
/// daemon core, guard and planner, `node::protagonist`), with the agent options of
/// `protagonist_config` (a gridsentry TOML; default: the defaults): an adaptive attacker's target. The
/// adversary acts only at attack times: action k < n_lines attacks line k of `attack_lines`,
/// n_lines is "no attack". With the `episodes` key, `episodes` lists the split's episodes and
/// `reset(episode=id)` plays one of them.
#[pyclass(module = "gridsentry._native", name = "AdversaryEnv", unsendable)]
pub(crate) struct PyAdversaryEnv {
    inner: Box<gridsentry::policy::adversary_env::AdversaryEnv>,
    config: Value,
    episodes: Vec<gridsentry::env::split::Episode>,
}

#[pymethods]
impl PyAdversaryEnv {
    #[new]
    #[pyo3(signature = (config=None))]
    fn new(py: Python<'_>, config: Option<&Bound<'_, PyAny>>) -> PyResult<Self> {
        let full = config_value(config)?;
        let mut env_config = full.clone();
        let map = env_config
            .as_object_mut()
            .ok_or_else(|| value_err("config: expected a dict"))?;
        let take = |map: &mut serde_json::Map<String, Value>, k: &str| map.remove(k);
        let protagonist = take(map, "protagonist")
            .and_then(|v| v.as_str().map(str::to_string))
            .ok_or_else(|| value_err("config: \"protagonist\" (ONNX model path) is required"))?;
        let num = |v: Option<Value>, k: &str, default: f64| -> PyResult<f64> {
            match v {
                None | Some(Value::Null) => Ok(default),
                Some(x) => x
                    .as_f64()
                    .filter(|f| f.is_finite() && *f >= 0.0)
                    .ok_or_else(|| {
                        value_err(format!("config: {k:?} must be a non-negative number"))
                    }),
            }
        };
        let first = num(take(map, "first"), "first", 20.0)? as usize;
        let every = num(take(map, "every"), "every", 20.0)? as usize;
        let duration = num(take(map, "duration"), "duration", 10.0)? as usize;
        let bonus = num(take(map, "game_over_bonus"), "game_over_bonus", 1.0)?;
        let guard = match take(map, "protagonist_guard") {
            None | Some(Value::Null) => false,
            Some(Value::Bool(b)) => b,
            Some(other) => {
                return Err(value_err(format!(
                    "config: protagonist_guard: expected true or false, got {other}"
                )));
            }
        };
        let protagonist_config = match take(map, "protagonist_config") {
            None | Some(Value::Null) => None,
            Some(Value::String(p)) => Some(std::path::PathBuf::from(p)),
            Some(other) => {
                return Err(value_err(format!(
                    "config: protagonist_config: expected a TOML file path, got {other}"
                )));
            }
        };
        if protagonist_config.is_some() && !guard {
            return Err(value_err(
                "config: protagonist_config is read only with protagonist_guard: true",
            ));
        }
        if map
            .get("adversary")
            .is_some_and(|v| v != "none" && !v.is_null())
        {
            return Err(value_err(
                "config: adversary: the AdversaryEnv is the adversary (leave \"adversary\" out)",
            ));
        }
        let names: Vec<String> = match take(map, "attack_lines") {
            None | Some(Value::Null) => {
                DEFAULT_ATTACK_LINES.iter().map(|s| s.to_string()).collect()
            }
            Some(Value::Array(a)) => a
                .iter()
                .map(|v| {
                    v.as_str()
                        .map(str::to_string)
                        .ok_or_else(|| value_err("config: attack_lines must be names"))
                })
                .collect::<PyResult<_>>()?,
            Some(other) => {
                return Err(value_err(format!(
                    "config: attack_lines: expected a list, got {other}"
                )));
            }
        };
        let core = build_core(py, &env_config)?;
        let lines = names
            .iter()
            .map(|n| {
                core.env.base.branch_index(n).ok_or_else(|| {
                    value_err(format!("config: attack_lines: no powerline named {n:?}"))
                })
            })
            .collect::<PyResult<Vec<usize>>>()?;
        let episodes = core.episode_list.clone().unwrap_or_default();
        let table = core.table.clone();
        let decider = if guard {
            let grid = core.env.base.name.clone();
            Some(
                gridsentry::node::protagonist::DaemonProtagonist::new(
                    &core.env,
                    &grid,
                    &protagonist,
                    protagonist_config.as_deref(),
                    true,
                    &lines,
                )
                .map_err(|e| value_err(format!("config: protagonist: {e:#}")))?,
            )
        } else {
            None
        };
        let mut inner = Box::new(
            gridsentry::policy::adversary_env::AdversaryEnv::new(
                core.env,
                std::path::Path::new(&protagonist),
                table,
                lines,
                (first, every, duration),
                bonus,
            )
            .map_err(|e| value_err(e.to_string()))?,
        );
        if let Some(d) = decider {
            inner.set_protagonist(Box::new(d));
        }
        Ok(PyAdversaryEnv {
            inner,
            config: full,
            episodes,
        })
    }

    #[getter]
    fn n_actions(&self) -> usize {
        self.inner.lines.len() + 1
    }

    #[getter]
    fn obs_size(&self) -> usize {
        self.inner.spec.size
    }

    #[getter]
    fn obs_spec_hash(&self) -> String {
        self.inner.spec.hash()
    }

    /// Line names of the attackable lines, in action order.
    #[getter]
    fn attack_lines(&self) -> Vec<String> {
        let env = &self.inner.env;
        self.inner
            .lines
            .iter()
            .map(|&l| env.base.branches[l].name.clone())
            .collect()
    }

    /// With `protagonist_guard`: the protagonist's steps played as do-nothing because the daemon
    /// rejected the snapshot (or its recommendation did not apply), counted since the
    /// environment was made; None without `protagonist_guard` (the model's argmax refuses
    /// nothing).
    #[getter]
    fn protagonist_rejected(&self) -> Option<u64> {
        self.inner.protagonist_rejected()
    }

    /// Whether the embedded protagonist is a history (GTrXL) model.
    #[getter]
    fn protagonist_is_history(&self) -> bool {
        self.inner.protagonist_is_history()
    }

    /// The split episodes of the `episodes` config (dicts as `gridsentry scenarios --json`).
    #[getter]
    fn episodes<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let out = PyList::empty(py);
        for e in &self.episodes {
            out.append(episode_dict(py, e)?)?;
        }
        Ok(out)
    }

    #[getter]
    fn config<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let json = py.import("json")?;
        json.call_method1("loads", (self.config.to_string(),))
    }

    /// bool [n_actions]: True for the attackable lines connected now (an attack on another one is
    /// no attack), and for "no attack" (the last entry).
    fn action_mask<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<bool>> {
        let status = &self.inner.env.observation().line_status;
        let mut m: Vec<bool> = self
            .inner
            .lines
            .iter()
            .map(|&l| status.get(l).copied().unwrap_or(false))
            .collect();
        m.push(true);
        PyArray1::from_vec(py, m)
    }

    /// Start an episode on chronic index `chronic` (or the split episode `episode`: its chronic,
    /// start row and length) and play the protagonist up to the first decision; returns the
    /// encoded observation.
    #[pyo3(signature = (chronic=0, start=0, max_steps=None, seed=0, episode=None))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        chronic: usize,
        start: usize,
        max_steps: Option<usize>,
        seed: u64,
        episode: Option<usize>,
    ) -> PyResult<Bound<'py, PyArray1<f32>>> {
        let (chronic, start, max_steps) = match episode {
            None => (chronic, start, max_steps),
            Some(id) => {
                let e = self.episodes.iter().find(|e| e.id == id).ok_or_else(|| {
                    value_err(format!("episode {id} is not a configured episode"))
                })?;
                (
                    e.chronic,
                    e.start,
                    Some(max_steps.map_or(e.length, |m| m.min(e.length))),
                )
            }
        };
        let inner = &mut self.inner;
        let obs = py
            .detach(|| inner.reset(chronic, start, max_steps, seed))
            .map_err(|e| value_err(e.to_string()))?;
        Ok(PyArray1::from_vec(py, obs))
    }

    /// One adversary decision: returns (obs, reward, done, info) with info keys `attacked`
    /// (line id or None), `steps` (protagonist steps run), `game_over`, `step` (env step).
    fn step<'py>(&mut self, py: Python<'py>, action: usize) -> PyResult<EnvStep<'py>> {
        let inner = &mut self.inner;
        let r = py
            .detach(|| inner.step(action))
            .map_err(|e| value_err(e.to_string()))?;
        let info = PyDict::new(py);
        info.set_item(intern!(py, "attacked"), r.attacked)?;
        info.set_item(intern!(py, "steps"), r.steps)?;
        info.set_item(intern!(py, "game_over"), r.game_over)?;
        info.set_item(intern!(py, "step"), self.inner.env.current_step())?;
        Ok((PyArray1::from_vec(py, r.obs), r.reward, r.done, info))
    }
}
