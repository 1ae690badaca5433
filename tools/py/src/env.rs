//! `Env`: one L2RPN environment (`Env(config)`, `reset`, `step`, masks, encodings, pickling).

use std::sync::Mutex;

use numpy::PyArray1;

use pyo3::intern;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use serde_json::Value;

use crate::convert::{
    EnvStep, Reduce, StepAction, build_core, chronic_ref, config_value, episodes_list, from_json,
    info_dict, parse_step_action, raw_dict, raw_to_observation, runtime_err, value_err,
};
use crate::core::{ChronicRef, Core};
use crate::expert::Expert;

/// One L2RPN environment: `Env(config)`, then `reset()` and `step(action)`.
#[pyclass(module = "gridsentry._native", name = "Env")]
pub(crate) struct PyEnv {
    core: Core,
    /// The greedy expert of `expert_action`, made at its first call (in a mutex: a pyclass is
    /// `Sync`, the agent's speculation channel is not).
    expert: Option<Mutex<Expert>>,
}

impl PyEnv {
    fn obs<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<f32>>> {
        let mut buf = vec![0f32; self.core.spec.size];
        self.core.encode_current(&mut buf).map_err(runtime_err)?;
        Ok(PyArray1::from_vec(py, buf))
    }
}

#[pymethods]
impl PyEnv {
    #[new]
    #[pyo3(signature = (config=None))]
    fn new(py: Python<'_>, config: Option<&Bound<'_, PyAny>>) -> PyResult<Self> {
        let v = config_value(config)?;
        Ok(PyEnv {
            core: build_core(py, &v)?,
            expert: None,
        })
    }

    /// Start an episode: `chronic` None = the next chronic of the cycle (with the `episodes`
    /// config: the next split episode of a seeded permutation), an int = a dataset index, a str =
    /// a folder name; `start` = first row; `episode` = a configured split episode's global id
    /// (its chronic, start row and length; exclusive with `chronic`); `seed` seeds the adversary
    /// (default: a seed derived from the config seed and the episode count). Returns the encoded
    /// observation.
    #[pyo3(signature = (chronic=None, start=0, seed=None, episode=None))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        chronic: Option<&Bound<'py, PyAny>>,
        start: usize,
        seed: Option<u64>,
        episode: Option<usize>,
    ) -> PyResult<Bound<'py, PyArray1<f32>>> {
        let which = match episode {
            None => chronic_ref(chronic)?,
            Some(_) if chronic.is_some_and(|c| !c.is_none()) || start != 0 => {
                return Err(value_err("reset: give either episode or chronic/start"));
            }
            Some(id) => ChronicRef::Episode(self.core.find_episode(id).map_err(value_err)?),
        };
        let core = &mut self.core;
        py.detach(|| core.reset(which, start, seed))
            .map_err(value_err)?;
        self.obs(py)
    }

    /// One step. `action`: a table id, a grid2op action dict, or its JSON text. Returns
    /// `(obs, reward, done, info)`; after a game over `obs` is the last valid observation.
    fn step<'py>(&mut self, py: Python<'py>, action: &Bound<'py, PyAny>) -> PyResult<EnvStep<'py>> {
        let parsed = parse_step_action(&self.core, action)?;
        let core = &mut self.core;
        let out = py
            .detach(|| match &parsed {
                StepAction::Id(id) => core.step_id(*id),
                StepAction::Parsed(a) => core.step(a),
            })
            .map_err(runtime_err)?;
        let info = info_dict(py, &self.core, &out)?;
        info.set_item(
            intern!(py, "disc_lines"),
            PyArray1::from_slice(py, &out.result.info.disc_lines),
        )?;
        let (reward, done) = (out.reward, out.done);
        self.core.env.recycle(out.result);
        Ok((self.obs(py)?, reward, done, info))
    }

    /// The observation now, encoded (float32 [obs_size]).
    fn observation<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<f32>>> {
        self.obs(py)
    }

    /// The raw observation (grid quantities) as a dict of numpy arrays.
    fn raw_observation<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        raw_dict(py, &self.core)
    }

    /// Encode a raw observation dict (the names of `raw_observation()`) with this env's ObsSpec.
    fn encode<'py>(
        &self,
        py: Python<'py>,
        raw: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f32>>> {
        let o = raw_to_observation(raw)?;
        let mut buf = vec![0f32; self.core.spec.size];
        self.core.spec.encode(&o, &mut buf).map_err(value_err)?;
        Ok(PyArray1::from_vec(py, buf))
    }

    /// bool [n_actions]: False where the table action would be illegal now (line or substation
    /// cooldown, too many lines/substations affected, ambiguous) or would reconnect a connected line.
    fn action_mask<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<bool>> {
        let mut m = vec![false; self.core.table.len()];
        self.core.action_mask(&mut m);
        PyArray1::from_vec(py, m)
    }

    /// `action_mask` for a raw observation dict (the names of `raw_observation()`, e.g. taken
    /// from a grid2op observation): the same legality rules, applied to that state.
    fn action_mask_for<'py>(
        &self,
        py: Python<'py>,
        raw: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<bool>>> {
        let o = raw_to_observation(raw)?;
        let mut m = vec![false; self.core.table.len()];
        self.core.action_mask_for(&o, &mut m);
        Ok(PyArray1::from_vec(py, m))
    }

    /// The table index `gridsentry eval --agent greedy` would apply in the current state: the
    /// daemon's greedy decision (every legal entry simulated above `agent.greedy_rho`, the best
    /// taken; 0, do nothing, below it) on this state's telemetry snapshot (`expert::Expert`).
    /// With the `expert` config: the index `gridsentry eval --agent MODEL [--guard] --config
    /// CONFIG` applies here (`expert::DaemonExpert`, which sees every step the env plays).
    fn expert_action(&mut self, py: Python<'_>) -> PyResult<usize> {
        self.core
            .running()
            .map_err(|e| runtime_err(format!("expert_action: {e}")))?;
        let core = &mut self.core;
        if core.expert.is_some() {
            return py
                .detach(|| core.daemon_expert_action().unwrap_or(Ok(0)))
                .map_err(runtime_err);
        }
        let expert = self
            .expert
            .get_or_insert_with(|| Mutex::new(Expert::new(&core.env, &core.table)));
        py.detach(|| match expert.get_mut() {
            Ok(expert) => expert.choose(&core.env),
            Err(_) => Err("expert_action: an earlier call panicked".to_string()),
        })
        .map_err(runtime_err)
    }

    /// Steps the `expert` config's daemon played as do-nothing because it refused the snapshot
    /// or its action did not apply (None without an `expert` config).
    #[getter]
    fn expert_rejected(&mut self) -> Option<u64> {
        let e = self.core.expert.as_mut()?;
        e.get_mut().ok().map(|e| e.rejected())
    }

    /// The grid2op action dict of table entry `i`.
    fn table_action<'py>(&self, py: Python<'py>, i: i64) -> PyResult<Bound<'py, PyAny>> {
        let id = self.core.check_id(i).map_err(value_err)?;
        from_json(py, &self.core.table.actions[id].to_grid2op())
    }

    /// Replace the thermal limits (A); applies from the next step and is kept in `config`.
    fn set_thermal_limits(&mut self, limits: Vec<f64>) -> PyResult<()> {
        self.core
            .env
            .set_thermal_limits(&limits)
            .map_err(|e| value_err(e.to_string()))?;
        // The expert checks snapshots against the limits it was made with.
        self.expert = None;
        if let Some(m) = self.core.config.as_object_mut() {
            let list = limits
                .iter()
                .filter_map(|&l| serde_json::Number::from_f64(l).map(Value::Number))
                .collect();
            m.insert("thermal_limits".into(), Value::Array(list));
        }
        Ok(())
    }

    #[getter]
    fn obs_size(&self) -> usize {
        self.core.spec.size
    }
    #[getter]
    fn n_actions(&self) -> usize {
        self.core.table.len()
    }
    #[getter]
    fn obs_spec_json(&self) -> String {
        self.core.spec.to_json()
    }
    #[getter]
    fn obs_spec_hash(&self) -> String {
        self.core.spec.hash()
    }
    #[getter]
    fn action_table_json(&self) -> String {
        self.core.table.to_json()
    }
    #[getter]
    fn action_table_hash(&self) -> String {
        self.core.table.hash()
    }
    /// The normalised config (absolute dataset path): `Env(env.config)` rebuilds this env.
    #[getter]
    fn config<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        from_json(py, &self.core.config)
    }
    /// Folder names of the chronics this env cycles through.
    #[getter]
    fn chronics(&self) -> Vec<String> {
        self.core
            .chronics
            .iter()
            .map(|&i| self.core.chronic_name(i))
            .collect()
    }
    /// Folder name of the current episode's chronic (None before the first reset).
    #[getter]
    fn chronic(&self) -> Option<String> {
        self.core.chronic.map(|i| self.core.chronic_name(i))
    }
    /// The split episodes this env samples from (`episodes` config; dicts as `gridsentry
    /// scenarios --json`), empty without it.
    #[getter]
    fn episodes<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        episodes_list(py, &self.core)
    }
    /// Global id of the split episode being played (None: no split episode).
    #[getter]
    fn episode(&self) -> Option<usize> {
        self.core.episode
    }
    /// The adversaries episodes are drawn among ("none", "random", model paths).
    #[getter]
    fn adversaries(&self) -> Vec<String> {
        self.core
            .adversaries
            .iter()
            .map(|a| a.label.clone())
            .collect()
    }
    /// This episode's adversary.
    #[getter]
    fn adversary(&self) -> String {
        self.core.adversaries[self.core.current_adversary]
            .label
            .clone()
    }
    #[getter]
    fn max_step(&self) -> usize {
        self.core.env.max_step()
    }
    #[getter]
    fn current_step(&self) -> usize {
        self.core.env.current_step()
    }
    #[getter]
    fn done(&self) -> bool {
        self.core.env.is_done()
    }
    #[getter]
    fn line_names(&self) -> Vec<String> {
        self.core
            .env
            .base
            .branches
            .iter()
            .map(|b| b.name.clone())
            .collect()
    }
    #[getter]
    fn thermal_limits(&self) -> Vec<f64> {
        self.core.env.thermal_limits.clone()
    }
    #[getter]
    fn reward_range(&self) -> (f64, f64) {
        self.core.env.reward_range()
    }

    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<Reduce<'py, (Bound<'py, PyAny>,)>> {
        let py = slf.py();
        let config = from_json(py, &slf.borrow().core.config)?;
        Ok((slf.get_type().into_any(), (config,)))
    }

    fn __repr__(&self) -> String {
        format!(
            "gridsentry.Env(grid={:?}, chronics={}, obs_size={}, n_actions={})",
            self.core.env.base.name,
            self.core.chronics.len(),
            self.core.spec.size,
            self.core.table.len()
        )
    }
}
