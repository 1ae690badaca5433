//! `gridsentry._native`: the Python face of the simulator (DESIGN: "tools/py/ the PyO3 crate
//! exposing the simulator"). `Env` is one environment, `VecEnv` n of them stepped together with
//! auto-reset. Both are built from a plain config dict (so they can be rebuilt inside Ray actors)
//! and pickle as that config. Bad input raises ValueError, misuse (step before reset) RuntimeError;
//! nothing here unwraps user data.

mod core;

use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Mutex, PoisonError};

use numpy::{
    AllowTypeChange, PyArray1, PyArray2, PyArrayDescrMethods, PyArrayLike1, PyArrayMethods,
    PyUntypedArrayMethods,
};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::intern;
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};
use serde_json::Value;

use crate::core::{ChronicRef, Core, DEFAULT_ATTACK_LINES, StepOut, mix, observation_from};

/// `Env.step`'s result: (obs, reward, done, info).
type EnvStep<'py> = (Bound<'py, PyArray1<f32>>, f64, bool, Bound<'py, PyDict>);
/// `VecEnv.step`'s result: (obs, rewards, dones, infos).
type VecStep<'py> = (
    Bound<'py, PyAny>,
    Bound<'py, PyAny>,
    Bound<'py, PyAny>,
    Bound<'py, PyList>,
);
/// `__reduce__`'s result: (class, constructor args).
type Reduce<'py, A> = (Bound<'py, PyAny>, A);
/// `VecEnv(config, n, seed, threads)`'s arguments, as pickled.
type VecEnvArgs<'py> = (Bound<'py, PyAny>, usize, u64, usize);

fn value_err(msg: impl Into<String>) -> PyErr {
    PyValueError::new_err(msg.into())
}

fn runtime_err(msg: impl Into<String>) -> PyErr {
    PyRuntimeError::new_err(msg.into())
}

/// A Python value (dict/list/tuple/str/int/float/bool/None, numpy arrays and scalars) as JSON.
/// Non-finite floats are refused.
fn to_json(obj: &Bound<'_, PyAny>, what: &str, depth: usize) -> PyResult<Value> {
    if depth > 32 {
        return Err(value_err(format!("{what}: nested too deeply")));
    }
    if obj.is_none() {
        return Ok(Value::Null);
    }
    if obj.is_instance_of::<PyBool>() {
        return Ok(Value::Bool(obj.extract::<bool>()?));
    }
    if obj.is_instance_of::<PyInt>() {
        if let Ok(i) = obj.extract::<i64>() {
            return Ok(Value::from(i));
        }
        if let Ok(u) = obj.extract::<u64>() {
            return Ok(Value::from(u));
        }
        return Err(value_err(format!("{what}: integer {obj} is too large")));
    }
    if obj.is_instance_of::<PyFloat>() {
        let f: f64 = obj.extract()?;
        return serde_json::Number::from_f64(f)
            .map(Value::Number)
            .ok_or_else(|| value_err(format!("{what}: {f} is not a finite number")));
    }
    if obj.is_instance_of::<PyString>() {
        return Ok(Value::String(obj.extract::<String>()?));
    }
    if let Ok(d) = obj.cast::<PyDict>() {
        let mut m = serde_json::Map::new();
        for (k, v) in d.iter() {
            let key = match to_json(&k, what, depth + 1)? {
                Value::String(s) => s,
                Value::Number(n) if n.is_i64() || n.is_u64() => n.to_string(),
                other => {
                    return Err(value_err(format!(
                        "{what}: dict key {other} is not a string or an integer"
                    )));
                }
            };
            let sub = format!("{what}[{key:?}]");
            m.insert(key, to_json(&v, &sub, depth + 1)?);
        }
        return Ok(Value::Object(m));
    }
    if obj.is_instance_of::<PyList>() || obj.is_instance_of::<PyTuple>() {
        let mut items = Vec::new();
        for x in obj.try_iter()? {
            items.push(to_json(&x?, what, depth + 1)?);
        }
        return Ok(Value::Array(items));
    }
    // numpy arrays and scalars (and anything else with a `tolist` giving plain values).
    if obj.hasattr("tolist")? {
        let plain = obj.call_method0("tolist")?;
        if !plain.is(obj) && !plain.get_type().is(obj.get_type()) {
            return to_json(&plain, what, depth + 1);
        }
    }
    Err(value_err(format!(
        "{what}: cannot use a value of type {}",
        obj.get_type().name()?
    )))
}

/// JSON as a Python object (through the json module: the config is small).
fn from_json<'py>(py: Python<'py>, v: &Value) -> PyResult<Bound<'py, PyAny>> {
    py.import("json")?.call_method1("loads", (v.to_string(),))
}

fn config_value(config: Option<&Bound<'_, PyAny>>) -> PyResult<Value> {
    let v = match config {
        None => Value::Object(Default::default()),
        Some(c) if c.is_none() => Value::Object(Default::default()),
        Some(c) => to_json(c, "config", 0)?,
    };
    if !v.is_object() {
        return Err(value_err(format!("config: expected a dict, got {v}")));
    }
    Ok(v)
}

fn build_core(py: Python<'_>, config: &Value) -> PyResult<Core> {
    let cwd = std::env::current_dir().unwrap_or_else(|_| PathBuf::from("."));
    py.detach(|| Core::new(config, &cwd)).map_err(value_err)
}

fn chronic_ref(chronic: Option<&Bound<'_, PyAny>>) -> PyResult<ChronicRef> {
    let Some(c) = chronic.filter(|c| !c.is_none()) else {
        return Ok(ChronicRef::Next);
    };
    if c.is_instance_of::<PyString>() {
        return Ok(ChronicRef::Name(c.extract()?));
    }
    if c.is_instance_of::<PyBool>() {
        return Err(value_err(
            "chronic: expected an index or a folder name, got a bool",
        ));
    }
    match c.extract::<i64>() {
        Ok(i) if i >= 0 => Ok(ChronicRef::Index(i as usize)),
        _ => Err(value_err(format!(
            "chronic: expected an index ≥ 0 or a folder name, got {c}"
        ))),
    }
}

/// An `Env.step` action: a table id (int, numpy integer), a grid2op action dict or its JSON text.
enum StepAction {
    Id(usize),
    Parsed(gridsentry::env::Action),
}

fn parse_step_action(core: &Core, action: &Bound<'_, PyAny>) -> PyResult<StepAction> {
    if action.is_instance_of::<PyBool>() {
        return Err(value_err(
            "action: expected a table id (int) or a grid2op action dict, got a bool",
        ));
    }
    if action.cast::<PyDict>().is_ok() {
        let v = to_json(action, "action", 0)?;
        return core
            .parse_action(&v)
            .map(StepAction::Parsed)
            .map_err(value_err);
    }
    if action.is_instance_of::<PyString>() {
        let text: String = action.extract()?;
        let v: Value = serde_json::from_str(&text)
            .map_err(|e| value_err(format!("action: not a JSON action dict: {e}")))?;
        return core
            .parse_action(&v)
            .map(StepAction::Parsed)
            .map_err(value_err);
    }
    match action.extract::<i64>() {
        Ok(id) => core.check_id(id).map(StepAction::Id).map_err(value_err),
        Err(_) => Err(value_err(format!(
            "action: expected a table id (int) or a grid2op action dict, got {}",
            action.get_type().name()?
        ))),
    }
}

/// The per-step info dict.
fn info_dict<'py>(py: Python<'py>, core: &Core, out: &StepOut) -> PyResult<Bound<'py, PyDict>> {
    let r = &out.result;
    let d = PyDict::new(py);
    let game_over = r.done && r.obs.is_none();
    d.set_item(intern!(py, "step"), core.env.current_step())?;
    d.set_item(intern!(py, "is_illegal"), r.info.is_illegal)?;
    d.set_item(intern!(py, "is_ambiguous"), r.info.is_ambiguous)?;
    d.set_item(
        intern!(py, "failed_redispatching"),
        r.info.failed_redispatching,
    )?;
    d.set_item(
        intern!(py, "exception"),
        PyList::new(py, &r.info.exception)?,
    )?;
    d.set_item(intern!(py, "reward_l2rpn"), r.reward_l2rpn)?;
    d.set_item(intern!(py, "score"), r.score)?;
    d.set_item(
        intern!(py, "opponent_attack_line"),
        r.info.opponent_attack_line,
    )?;
    d.set_item(
        intern!(py, "opponent_attack_duration"),
        r.info.opponent_attack_duration,
    )?;
    d.set_item(intern!(py, "opponent_attack_started"), out.attack_started)?;
    d.set_item(intern!(py, "game_over"), game_over)?;
    d.set_item(intern!(py, "truncated"), r.done && !game_over)?;
    if let Some(e) = out.episode_end {
        d.set_item(intern!(py, "final_score"), e.score)?;
        d.set_item(intern!(py, "final_reward"), e.reward)?;
        d.set_item(intern!(py, "episode_steps"), e.survived)?;
        d.set_item(intern!(py, "episode_length"), e.steps)?;
        d.set_item(
            intern!(py, "chronic"),
            core.chronic.map(|c| core.chronic_name(c)),
        )?;
        d.set_item(
            intern!(py, "adversary"),
            &core.adversaries[out.adversary].label,
        )?;
        d.set_item(intern!(py, "episode_id"), out.episode)?;
    }
    Ok(d)
}

/// A split episode as a dict (the fields of `gridsentry scenarios --json`).
fn episode_dict<'py>(
    py: Python<'py>,
    e: &gridsentry::env::split::Episode,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("id", e.id)?;
    d.set_item("chronic", e.chronic)?;
    d.set_item("chronic_name", &e.chronic_name)?;
    d.set_item("start", e.start)?;
    d.set_item("length", e.length)?;
    let split = match e.split {
        gridsentry::env::split::Split::Train => "train",
        gridsentry::env::split::Split::Validation => "validation",
        gridsentry::env::split::Split::Test => "test",
    };
    d.set_item("split", split)?;
    Ok(d)
}

fn episodes_list<'py>(py: Python<'py>, core: &Core) -> PyResult<Bound<'py, PyList>> {
    let out = PyList::empty(py);
    for e in core.episode_list.iter().flatten() {
        out.append(episode_dict(py, e)?)?;
    }
    Ok(out)
}

fn raw_dict<'py>(py: Python<'py>, core: &Core) -> PyResult<Bound<'py, PyDict>> {
    let o = core.env.observation();
    let d = PyDict::new(py);
    d.set_item("step", o.step)?;
    for (k, v) in [
        ("rho", &o.rho),
        ("a_or", &o.a_or),
        ("p_or", &o.p_or),
        ("q_or", &o.q_or),
        ("v_or", &o.v_or),
        ("p_ex", &o.p_ex),
        ("a_ex", &o.a_ex),
        ("gen_p", &o.gen_p),
        ("gen_q", &o.gen_q),
        ("gen_v", &o.gen_v),
        ("load_p", &o.load_p),
        ("load_q", &o.load_q),
        ("actual_dispatch", &o.actual_dispatch),
        ("target_dispatch", &o.target_dispatch),
    ] {
        d.set_item(k, PyArray1::from_slice(py, v))?;
    }
    d.set_item("line_status", PyArray1::from_slice(py, &o.line_status))?;
    for (k, v) in [
        ("topo_vect", &o.topo_vect),
        ("timestep_overflow", &o.timestep_overflow),
        ("time_before_cooldown_line", &o.time_before_cooldown_line),
        ("time_before_cooldown_sub", &o.time_before_cooldown_sub),
    ] {
        d.set_item(k, PyArray1::from_slice(py, v))?;
    }
    Ok(d)
}

/// One L2RPN environment: `Env(config)`, then `reset()` and `step(action)`.
#[pyclass(module = "gridsentry._native", name = "Env")]
struct PyEnv {
    core: Core,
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

/// n environments stepped together with auto-reset: `VecEnv(config, n, seed=0, threads=1)`.
/// With `threads` > 1, `step` runs the envs on the calling thread and `threads` - 1 pool threads
/// (the same results as one thread: every env owns its state and its random stream).
#[pyclass(module = "gridsentry._native", name = "VecEnv")]
struct PyVecEnv {
    cores: Vec<Core>,
    config: Value,
    seed: u64,
    threads: usize,
    /// min(threads, n) - 1 workers that step envs beside the calling thread (None for one), and
    /// the process that started them: a child made by `fork()` has none of them and builds its own.
    pool: Option<rayon::ThreadPool>,
    pool_pid: u32,
    obs: Py<PyArray2<f32>>,
    rewards: Py<PyArray1<f32>>,
    dones: Py<PyArray1<bool>>,
}

/// Read a 1-D int array (any integer dtype) or a sequence of ints.
fn action_ids(actions: &Bound<'_, PyAny>) -> PyResult<Vec<i64>> {
    if let Ok(a) = actions.extract::<numpy::PyReadonlyArray1<'_, i64>>() {
        return Ok(a.as_array().iter().copied().collect());
    }
    if let Ok(arr) = actions.cast::<numpy::PyUntypedArray>() {
        let kind = arr.dtype().kind();
        if kind != b'i' && kind != b'u' {
            return Err(value_err(format!(
                "actions: expected integer ids, got an array of dtype {}",
                arr.dtype()
            )));
        }
        let a = actions
            .extract::<PyArrayLike1<'_, i64, AllowTypeChange>>()
            .map_err(|e| value_err(format!("actions: {e}")))?;
        return Ok(a.as_array().iter().copied().collect());
    }
    actions
        .extract::<Vec<i64>>()
        .map_err(|_| value_err("actions: expected a 1-D array or list of integer ids"))
}

/// The workers of a `threads`-thread `VecEnv::step`: the calling thread steps envs too, so
/// `threads` - 1 of them (None for one thread).
fn step_pool(threads: usize) -> Result<Option<rayon::ThreadPool>, String> {
    if threads <= 1 {
        return Ok(None);
    }
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads - 1)
        .thread_name(|k| format!("gridsentry-vecenv-{k}"))
        .build()
        .map(Some)
        .map_err(|e| format!("threads: {e}"))
}

/// One env of a `VecEnv::step`: its core and its rows of the output buffers.
struct EnvSlot<'a> {
    core: &'a mut Core,
    row: &'a mut [f32],
    reward: &'a mut f32,
    done: &'a mut bool,
}

/// A mutex's contents even after a panic elsewhere (a panicking env step is re-raised by the
/// scope; the other envs' slots are still valid).
fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(PoisonError::into_inner)
}

/// One env's step result, its final observation and chronic when the step ended the episode.
type StepOutcome = (StepOut, Option<Vec<f32>>, Option<String>);

/// Every env with its rows of the output buffers (`size` observation values each).
fn env_slots<'a>(
    cores: &'a mut [Core],
    obs: &'a mut [f32],
    rewards: &'a mut [f32],
    dones: &'a mut [bool],
    size: usize,
) -> impl Iterator<Item = EnvSlot<'a>> {
    cores
        .iter_mut()
        .zip(obs.chunks_mut(size))
        .zip(rewards.iter_mut().zip(dones))
        .map(|((core, row), (reward, done))| EnvSlot {
            core,
            row,
            reward,
            done,
        })
}

/// Step env `i` with table action `id`: its reward, done flag and observation row written; an
/// ended episode is auto-reset, so the row is then the new episode's first observation.
fn step_one(i: usize, id: usize, e: EnvSlot<'_>) -> Result<StepOutcome, String> {
    let EnvSlot {
        core: c,
        row,
        reward,
        done,
    } = e;
    let out = c.step_id(id).map_err(|e| format!("env {i}: {e}"))?;
    *reward = out.reward as f32;
    *done = out.done;
    let (mut final_obs, mut chronic) = (None, None);
    if out.done {
        let mut f = vec![0f32; row.len()];
        c.encode_current(&mut f)
            .map_err(|e| format!("env {i}: final observation: {e}"))?;
        final_obs = Some(f);
        chronic = c.chronic.map(|k| c.chronic_name(k));
        c.reset(ChronicRef::Next, 0, None)
            .map_err(|e| format!("env {i}: auto-reset: {e}"))?;
    }
    c.encode_current(row)
        .map_err(|e| format!("env {i}: observation: {e}"))?;
    Ok((out, final_obs, chronic))
}

#[pymethods]
impl PyVecEnv {
    #[new]
    #[pyo3(signature = (config=None, n=1, seed=0, threads=1))]
    fn new(
        py: Python<'_>,
        config: Option<&Bound<'_, PyAny>>,
        n: usize,
        seed: u64,
        threads: usize,
    ) -> PyResult<Self> {
        if n == 0 {
            return Err(value_err("n: a VecEnv needs at least one env"));
        }
        if threads == 0 {
            return Err(value_err("threads: at least 1"));
        }
        let pool = step_pool(threads.min(n)).map_err(value_err)?;
        let v = config_value(config)?;
        let mut cores = Vec::with_capacity(n);
        for i in 0..n {
            let mut core = build_core(py, &v)?;
            core.reseed(mix(seed, i as u64));
            core.set_cycle(i);
            cores.push(core);
        }
        let config = cores[0].config.clone();
        let size = cores[0].spec.size;
        Ok(PyVecEnv {
            obs: PyArray2::<f32>::zeros(py, [n, size], false).unbind(),
            rewards: PyArray1::<f32>::zeros(py, n, false).unbind(),
            dones: PyArray1::<bool>::zeros(py, n, false).unbind(),
            cores,
            config,
            seed,
            threads,
            pool,
            pool_pid: std::process::id(),
        })
    }

    /// Reset every env (env i starts at chronic i of the cycle, then moves on). With `seed`, the
    /// envs are reseeded first. Returns obs [n, obs_size] (the VecEnv's buffer unless `copy`).
    #[pyo3(signature = (seed=None, copy=false))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seed: Option<u64>,
        copy: bool,
    ) -> PyResult<Bound<'py, PyAny>> {
        if let Some(s) = seed {
            self.seed = s;
            for (i, c) in self.cores.iter_mut().enumerate() {
                c.reseed(mix(s, i as u64));
                c.set_cycle(i);
            }
        }
        let obs = self.obs.bind(py);
        let mut rw = obs.readwrite();
        let buf = rw.as_slice_mut().map_err(|e| runtime_err(e.to_string()))?;
        let cores = &mut self.cores;
        py.detach(|| -> Result<(), String> {
            let size = cores.first().map_or(0, |c| c.spec.size);
            for (i, c) in cores.iter_mut().enumerate() {
                c.reset(ChronicRef::Next, 0, None)?;
                c.encode_current(&mut buf[i * size..(i + 1) * size])?;
            }
            Ok(())
        })
        .map_err(value_err)?;
        drop(rw);
        let out = obs.clone().into_any();
        if copy {
            out.call_method0("copy")
        } else {
            Ok(out)
        }
    }

    /// Step env i with table action `actions[i]`. Returns `(obs [n, obs_size] f32, rewards [n]
    /// f32, dones [n] bool, infos)`; a finished env is reset at once and its row of `obs` is the
    /// first observation of the new episode (`infos[i]` then has `final_obs`, `final_score`,
    /// `final_reward`, `episode_steps`, `episode_length`). The arrays are the VecEnv's buffers,
    /// overwritten by the next call, unless `copy`.
    #[pyo3(signature = (actions, copy=false))]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: &Bound<'py, PyAny>,
        copy: bool,
    ) -> PyResult<VecStep<'py>> {
        let n = self.cores.len();
        let raw = action_ids(actions)?;
        if raw.len() != n {
            return Err(value_err(format!(
                "actions: {} ids for {n} envs",
                raw.len()
            )));
        }
        let ids: Vec<usize> = raw
            .iter()
            .enumerate()
            .map(|(i, &a)| {
                self.cores[i]
                    .check_id(a)
                    .map_err(|e| value_err(format!("actions[{i}]: {e}")))
            })
            .collect::<PyResult<_>>()?;
        let (obs, rewards, dones) = (
            self.obs.bind(py),
            self.rewards.bind(py),
            self.dones.bind(py),
        );
        let (mut obs_rw, mut rew_rw, mut done_rw) =
            (obs.readwrite(), rewards.readwrite(), dones.readwrite());
        let as_err = |e: numpy::AsSliceError| runtime_err(e.to_string());
        let obs_s = obs_rw.as_slice_mut().map_err(as_err)?;
        let rew_s = rew_rw.as_slice_mut().map_err(as_err)?;
        let done_s = done_rw.as_slice_mut().map_err(as_err)?;
        let cores = &mut self.cores;
        if self.pool.is_some() && self.pool_pid != std::process::id() {
            self.pool = step_pool(self.threads.min(n)).map_err(runtime_err)?;
            self.pool_pid = std::process::id();
        }
        let pool = self.pool.as_ref();
        let outcomes = py
            .detach(|| -> Result<Vec<StepOutcome>, String> {
                let size = cores.first().map_or(0, |c| c.spec.size);
                if size == 0 {
                    return Err("the observation is empty".into());
                }
                let slots = env_slots(cores, obs_s, rew_s, done_s, size);
                let Some(pool) = pool else {
                    // Every env steps even after one fails, as with threads: the first error is
                    // raised either way, and the same envs have stepped.
                    let outcomes: Vec<_> = slots
                        .enumerate()
                        .map(|(i, e)| step_one(i, ids[i], e))
                        .collect();
                    return outcomes.into_iter().collect();
                };
                // The calling thread and the pool's threads claim envs one at a time from a
                // shared counter: the caller starts at once and the workers join as they wake,
                // so a slow env (a topology change, an attack) holds no group back and a pool
                // that wakes late costs only the wake-up call.
                let slots: Vec<Mutex<Option<EnvSlot<'_>>>> =
                    slots.map(|e| Mutex::new(Some(e))).collect();
                let results: Vec<Mutex<Option<Result<StepOutcome, String>>>> =
                    (0..n).map(|_| Mutex::new(None)).collect();
                let next = AtomicUsize::new(0);
                let work = || {
                    loop {
                        let i = next.fetch_add(1, Ordering::Relaxed);
                        let Some(slot) = slots.get(i) else { break };
                        let Some(e) = lock(slot).take() else { continue };
                        let outcome = step_one(i, ids[i], e);
                        *lock(&results[i]) = Some(outcome);
                    }
                };
                pool.in_place_scope(|scope| {
                    for _ in 0..pool.current_num_threads() {
                        scope.spawn(|_| work());
                    }
                    work();
                });
                results
                    .into_iter()
                    .enumerate()
                    .map(|(i, r)| {
                        r.into_inner()
                            .unwrap_or_else(PoisonError::into_inner)
                            .unwrap_or_else(|| Err(format!("env {i}: not stepped")))
                    })
                    .collect()
            })
            .map_err(runtime_err)?;
        drop((obs_rw, rew_rw, done_rw));
        let infos = PyList::empty(py);
        for (i, (out, final_obs, chronic)) in outcomes.into_iter().enumerate() {
            let d = info_dict(py, &self.cores[i], &out)?;
            if let Some(f) = final_obs {
                d.set_item(intern!(py, "final_obs"), PyArray1::from_vec(py, f))?;
                // info_dict read the chronic after the auto-reset: give the finished one.
                d.set_item(intern!(py, "chronic"), chronic)?;
                d.set_item(intern!(py, "step"), out.episode_end.map_or(0, |e| e.steps))?;
            }
            infos.append(d)?;
            self.cores[i].env.recycle(out.result);
        }
        let pick = |a: Bound<'py, PyAny>| if copy { a.call_method0("copy") } else { Ok(a) };
        Ok((
            pick(obs.clone().into_any())?,
            pick(rewards.clone().into_any())?,
            pick(dones.clone().into_any())?,
            infos,
        ))
    }

    /// bool [n, n_actions]: `Env.action_mask()` of every env.
    fn action_masks<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<bool>> {
        let a = self.cores.first().map_or(0, |c| c.table.len());
        let arr = PyArray2::<bool>::zeros(py, [self.cores.len(), a], false);
        {
            let mut rw = arr.readwrite();
            if let Ok(s) = rw.as_slice_mut() {
                for (i, c) in self.cores.iter().enumerate() {
                    c.action_mask(&mut s[i * a..(i + 1) * a]);
                }
            }
        }
        arr
    }

    /// The raw observation of env i.
    fn raw_observation<'py>(&self, py: Python<'py>, i: usize) -> PyResult<Bound<'py, PyDict>> {
        let c = self
            .cores
            .get(i)
            .ok_or_else(|| value_err(format!("env index {i} out of range")))?;
        raw_dict(py, c)
    }

    #[getter]
    fn num_envs(&self) -> usize {
        self.cores.len()
    }
    fn __len__(&self) -> usize {
        self.cores.len()
    }
    #[getter]
    fn obs_size(&self) -> usize {
        self.cores[0].spec.size
    }
    #[getter]
    fn n_actions(&self) -> usize {
        self.cores[0].table.len()
    }
    #[getter]
    fn obs_spec_json(&self) -> String {
        self.cores[0].spec.to_json()
    }
    #[getter]
    fn obs_spec_hash(&self) -> String {
        self.cores[0].spec.hash()
    }
    #[getter]
    fn action_table_json(&self) -> String {
        self.cores[0].table.to_json()
    }
    #[getter]
    fn action_table_hash(&self) -> String {
        self.cores[0].table.hash()
    }
    #[getter]
    fn config<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        from_json(py, &self.config)
    }
    #[getter]
    fn seed(&self) -> u64 {
        self.seed
    }
    /// Threads `step` runs the envs on.
    #[getter]
    fn threads(&self) -> usize {
        self.threads
    }
    /// Current chronic folder name of each env.
    #[getter]
    fn chronics(&self) -> Vec<Option<String>> {
        self.cores
            .iter()
            .map(|c| c.chronic.map(|k| c.chronic_name(k)))
            .collect()
    }
    /// The split episodes the envs sample from (`episodes` config), empty without it.
    #[getter]
    fn episodes<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        episodes_list(py, &self.cores[0])
    }
    /// Global split episode id of each env's current episode (None: not a split episode).
    #[getter]
    fn episode_ids(&self) -> Vec<Option<usize>> {
        self.cores.iter().map(|c| c.episode).collect()
    }
    /// Each env's current adversary ("none", "random" or a model path).
    #[getter]
    fn current_adversaries(&self) -> Vec<String> {
        self.cores
            .iter()
            .map(|c| c.adversaries[c.current_adversary].label.clone())
            .collect()
    }

    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<Reduce<'py, VecEnvArgs<'py>>> {
        let py = slf.py();
        let me = slf.borrow();
        let config = from_json(py, &me.config)?;
        Ok((
            slf.get_type().into_any(),
            (config, me.cores.len(), me.seed, me.threads),
        ))
    }

    fn __repr__(&self) -> String {
        format!(
            "gridsentry.VecEnv(n={}, grid={:?}, obs_size={}, n_actions={})",
            self.cores.len(),
            self.cores[0].env.base.name,
            self.cores[0].spec.size,
            self.cores[0].table.len()
        )
    }
}

/// The learned adversary's training environment: `AdversaryEnv(config)` where config is an `Env`
/// config plus `protagonist` (ONNX path over the config's action table: feed-forward or GTrXL
/// history model, run as the daemon runs it), `attack_lines` (names; default
/// rte_case14_opponent's six), `first`/`every`/`duration` (the paper's schedule: 20/20/10) and
/// `game_over_bonus` (default 1.0): the crate's `policy::adversary_env::AdversaryEnv`. The
/// adversary acts only at attack times: action k < n_lines attacks line k of `attack_lines`,
/// n_lines is "no attack". With the `episodes` key, `episodes` lists the split's episodes and
/// `reset(episode=id)` plays one of them.
#[pyclass(module = "gridsentry._native", name = "AdversaryEnv", unsendable)]
struct PyAdversaryEnv {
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
        let inner = Box::new(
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

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyEnv>()?;
    m.add_class::<PyVecEnv>()?;
    m.add_class::<PyAdversaryEnv>()?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("OBS_VERSION", gridsentry::env::encoding::OBS_VERSION)?;
    m.add("DEFAULT_DATASET", core::DEFAULT_DATASET)?;
    m.add(
        "DEFAULT_ATTACK_LINES",
        core::DEFAULT_ATTACK_LINES
            .iter()
            .map(|s| s.to_string())
            .collect::<Vec<_>>(),
    )?;
    m.add(
        "GRID2OP_OPPONENT_LINES",
        gridsentry::env::opponent::GRID2OP_OPPONENT_LINES
            .iter()
            .map(|s| s.to_string())
            .collect::<Vec<_>>(),
    )?;
    Ok(())
}

/// An `Observation` from a raw observation dict (the names of `raw_observation()`).
fn raw_to_observation(raw: &Bound<'_, PyAny>) -> PyResult<gridsentry::env::Observation> {
    let Ok(d) = raw.cast::<PyDict>() else {
        return Err(value_err("expected a raw observation: a dict of arrays"));
    };
    let mut get = |k: &str| -> Result<Option<Vec<f64>>, String> {
        let item = d.get_item(k).map_err(|e| e.to_string())?;
        let Some(item) = item.filter(|x| !x.is_none()) else {
            return Ok(None);
        };
        let arr = item
            .extract::<PyArrayLike1<'_, f64, AllowTypeChange>>()
            .map_err(|e| format!("raw observation: {k:?} is not a 1-D numeric array ({e})"))?;
        Ok(Some(arr.as_array().iter().copied().collect()))
    };
    observation_from(&mut get).map_err(value_err)
}
