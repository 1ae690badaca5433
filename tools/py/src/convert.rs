//! Between Python and the crate: Python values as JSON (the config), errors as ValueError /
//! RuntimeError, actions and chronic references read from Python, infos, episodes and raw
//! observations as dicts; the result types of the classes' methods.

use std::path::PathBuf;

use numpy::{AllowTypeChange, PyArray1, PyArrayLike1};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::intern;
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};
use serde_json::Value;

use crate::core::{ChronicRef, Core, StepOut, observation_from};

/// `Env.step`'s result: (obs, reward, done, info).
pub(crate) type EnvStep<'py> = (Bound<'py, PyArray1<f32>>, f64, bool, Bound<'py, PyDict>);
/// `VecEnv.step`'s result: (obs, rewards, dones, infos).
pub(crate) type VecStep<'py> = (
    Bound<'py, PyAny>,
    Bound<'py, PyAny>,
    Bound<'py, PyAny>,
    Bound<'py, PyList>,
);
/// `__reduce__`'s result: (class, constructor args).
pub(crate) type Reduce<'py, A> = (Bound<'py, PyAny>, A);
/// `VecEnv(config, n, seed, threads)`'s arguments, as pickled.
pub(crate) type VecEnvArgs<'py> = (Bound<'py, PyAny>, usize, u64, usize);

pub(crate) fn value_err(msg: impl Into<String>) -> PyErr {
    PyValueError::new_err(msg.into())
}

pub(crate) fn runtime_err(msg: impl Into<String>) -> PyErr {
    PyRuntimeError::new_err(msg.into())
}

/// A Python value (dict/list/tuple/str/int/float/bool/None, numpy arrays and scalars) as JSON.
/// Non-finite floats are refused.
pub(crate) fn to_json(obj: &Bound<'_, PyAny>, what: &str, depth: usize) -> PyResult<Value> {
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
pub(crate) fn from_json<'py>(py: Python<'py>, v: &Value) -> PyResult<Bound<'py, PyAny>> {
    py.import("json")?.call_method1("loads", (v.to_string(),))
}

pub(crate) fn config_value(config: Option<&Bound<'_, PyAny>>) -> PyResult<Value> {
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

pub(crate) fn build_core(py: Python<'_>, config: &Value) -> PyResult<Core> {
    let cwd = std::env::current_dir().unwrap_or_else(|_| PathBuf::from("."));
    py.detach(|| Core::new(config, &cwd)).map_err(value_err)
}

pub(crate) fn chronic_ref(chronic: Option<&Bound<'_, PyAny>>) -> PyResult<ChronicRef> {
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
pub(crate) enum StepAction {
    Id(usize),
    Parsed(gridsentry::env::Action),
}

pub(crate) fn parse_step_action(core: &Core, action: &Bound<'_, PyAny>) -> PyResult<StepAction> {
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
pub(crate) fn info_dict<'py>(
    py: Python<'py>,
    core: &Core,
    out: &StepOut,
) -> PyResult<Bound<'py, PyDict>> {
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
        intern!(py, "opponent_attack_lines"),
        PyList::new(py, r.info.opponent_attacks.iter().map(|a| a.line))?,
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
pub(crate) fn episode_dict<'py>(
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

pub(crate) fn episodes_list<'py>(py: Python<'py>, core: &Core) -> PyResult<Bound<'py, PyList>> {
    let out = PyList::empty(py);
    for e in core.episode_list.iter().flatten() {
        out.append(episode_dict(py, e)?)?;
    }
    Ok(out)
}

pub(crate) fn raw_dict<'py>(py: Python<'py>, core: &Core) -> PyResult<Bound<'py, PyDict>> {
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

/// An `Observation` from a raw observation dict (the names of `raw_observation()`).
pub(crate) fn raw_to_observation(raw: &Bound<'_, PyAny>) -> PyResult<gridsentry::env::Observation> {
    let Ok(d) = raw.cast::<PyDict>() else {
        return Err(value_err("expected a raw observation: a dict of arrays"));
    };
    let mut get = |k: &str| f64_field(d, k, "raw observation");
    observation_from(&mut get).map_err(value_err)
}

/// Field `k` of the dict `d` (`what` names the dict in errors) as floats: None when absent or
/// None, an error naming the field when it is not a 1-D numeric array.
pub(crate) fn f64_field(
    d: &Bound<'_, PyDict>,
    k: &str,
    what: &str,
) -> Result<Option<Vec<f64>>, String> {
    let item = d.get_item(k).map_err(|e| e.to_string())?;
    let Some(item) = item.filter(|x| !x.is_none()) else {
        return Ok(None);
    };
    let arr = item
        .extract::<PyArrayLike1<'_, f64, AllowTypeChange>>()
        .map_err(|e| format!("{what}: {k:?} is not a 1-D numeric array ({e})"))?;
    Ok(Some(arr.as_array().iter().copied().collect()))
}
