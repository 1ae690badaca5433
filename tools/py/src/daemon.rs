//! `Advisor`: the daemon's decision code from Python. It is the `node::core::DaemonCore` that
//! `gridsentry run` serves, built by the same `node::setup::daemon_core` from a configuration (a
//! TOML file, a dict of its sections, or the default `config/gridsentry.toml`), with the agent and
//! the guard given as arguments as `gridsentry eval --agent … [--guard]` gives them. `decide`
//! takes one telemetry snapshot (a dict with the fields of `msgs::GridTelemetry`), runs it through
//! the daemon's validation, history, policy, guard and simulator, and returns the recommendation,
//! with `grid2op_json`, the grid2op action dict the daemon publishes. A snapshot the daemon
//! rejects raises ValueError with its reason code and the field at fault.

use std::path::PathBuf;
use std::sync::Mutex;

use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList, PyString};

use gridsentry::config::Config;
use gridsentry::msgs::{GridTelemetry, Recommendation, Time, action_kind, now_ns, reason};
use gridsentry::node::core::DaemonCore;

use crate::convert::{f64_field, runtime_err, to_json, value_err};

/// The float fields of a snapshot (all required).
const FLOAT_FIELDS: [&str; 13] = [
    "a_or",
    "p_or",
    "q_or",
    "v_or",
    "a_ex",
    "p_ex",
    "gen_p",
    "gen_q",
    "gen_v",
    "load_p",
    "load_q",
    "actual_dispatch",
    "target_dispatch",
];

/// The next step's forecast (all four, or none: persistence).
const FORECAST_FIELDS: [&str; 4] = [
    "load_p_forecast",
    "load_q_forecast",
    "gen_p_forecast",
    "gen_v_forecast",
];

/// The storage and curtailment state (each may be left out: not measured).
const STATE_FIELDS: [&str; 5] = [
    "storage_charge",
    "storage_power",
    "curtailment_limit",
    "curtailment_mw",
    "gen_p_delta",
];

/// The integer fields (all required).
const INT_FIELDS: [&str; 6] = [
    "topo_vect",
    "timestep_overflow",
    "time_before_cooldown_line",
    "time_before_cooldown_sub",
    "time_next_maintenance",
    "duration_next_maintenance",
];

/// The other keys a snapshot has (`scenario` and `grid_id` may be left out).
const OTHER_FIELDS: [&str; 4] = ["line_status", "step", "scenario", "grid_id"];

/// The daemon's recommendation for grid2op (or any other source of telemetry):
/// `Advisor(config=None, dataset=None, agent=None, guard=None)`, then `decide(telemetry)`.
#[pyclass(module = "gridsentry._native", name = "Advisor")]
pub(crate) struct PyAdvisor {
    /// Behind a mutex only to make the class `Sync` (the speculation worker's channel is not);
    /// the methods take `&mut self` or read it through `core()`.
    core: Mutex<DaemonCore>,
    seq: u64,
}

impl PyAdvisor {
    fn core(&self) -> PyResult<std::sync::MutexGuard<'_, DaemonCore>> {
        self.core
            .lock()
            .map_err(|_| runtime_err("the advisor failed in an earlier call"))
    }
}

/// The configuration: a TOML file, a dict of its sections, or the default file when None.
fn load_config(config: Option<&Bound<'_, PyAny>>) -> PyResult<Config> {
    let err = config_err;
    match config.filter(|c| !c.is_none()) {
        None => Config::load(None).map_err(err),
        Some(c) if c.is_instance_of::<PyString>() => {
            let path: PathBuf = c.extract::<String>()?.into();
            Config::load(Some(&path)).map_err(err)
        }
        Some(c) => {
            let v = to_json(c, "config", 0)?;
            let cfg: Config =
                serde_json::from_value(v).map_err(|e| value_err(format!("config: {e}")))?;
            cfg.validate().map_err(err)?;
            Ok(cfg)
        }
    }
}

fn config_err(e: impl std::fmt::Display) -> PyErr {
    value_err(format!("config: {e:#}"))
}

/// `values[k]` as integers; an error names `key` and the entry.
fn as_ints(key: &str, values: Vec<f64>) -> Result<Vec<i32>, String> {
    values
        .iter()
        .enumerate()
        .map(|(k, &x)| {
            if x.fract() == 0.0 && x.abs() <= f64::from(i32::MAX) {
                Ok(x as i32)
            } else {
                Err(format!("telemetry[{key:?}][{k}] is {x}, not an integer"))
            }
        })
        .collect()
}

/// A telemetry dict as the daemon's message (stamped now, numbered `seq`).
fn telemetry_from(d: &Bound<'_, PyDict>, grid_id: &str, seq: u64) -> Result<GridTelemetry, String> {
    for key in d.keys() {
        let name: String = key
            .extract()
            .map_err(|_| format!("telemetry: key {key} is not a string"))?;
        let known = FLOAT_FIELDS
            .iter()
            .chain(&FORECAST_FIELDS)
            .chain(&STATE_FIELDS)
            .chain(&INT_FIELDS)
            .chain(&OTHER_FIELDS)
            .any(|k| *k == name);
        if !known {
            return Err(format!(
                "telemetry: unknown field {name:?} (known: {}, {}, {}, {}, {})",
                FLOAT_FIELDS.join(", "),
                FORECAST_FIELDS.join(", "),
                STATE_FIELDS.join(", "),
                INT_FIELDS.join(", "),
                OTHER_FIELDS.join(", ")
            ));
        }
    }
    let need = |k: &str| -> Result<Vec<f64>, String> {
        f64_field(d, k, "telemetry")?.ok_or_else(|| format!("telemetry: missing {k:?}"))
    };
    let optional = |k: &str| -> Result<Vec<f64>, String> {
        Ok(f64_field(d, k, "telemetry")?.unwrap_or_default())
    };
    let int = |k: &str| -> Result<Vec<i32>, String> { as_ints(k, need(k)?) };
    let line_status = need("line_status")?
        .iter()
        .enumerate()
        .map(|(k, &x)| {
            if x == 0.0 || x == 1.0 {
                Ok(x == 1.0)
            } else {
                Err(format!(
                    "telemetry[\"line_status\"][{k}] is {x}, not a bool (0 or 1)"
                ))
            }
        })
        .collect::<Result<Vec<bool>, String>>()?;
    let step = match d.get_item("step").map_err(|e| e.to_string())? {
        Some(s) if !s.is_none() => s
            .extract::<u32>()
            .map_err(|_| format!("telemetry[\"step\"] is {s}, not a step number (0 or more)"))?,
        _ => return Err("telemetry: missing \"step\"".into()),
    };
    let text = |k: &str, default: &str| -> Result<String, String> {
        match d.get_item(k).map_err(|e| e.to_string())? {
            Some(s) if !s.is_none() => s
                .extract::<String>()
                .map_err(|_| format!("telemetry[{k:?}] is {s}, not a string")),
            _ => Ok(default.to_string()),
        }
    };
    Ok(GridTelemetry {
        stamp: Time::now(),
        grid_id: text("grid_id", grid_id)?,
        seq,
        scenario: text("scenario", "")?,
        step,
        a_or: need("a_or")?,
        p_or: need("p_or")?,
        q_or: need("q_or")?,
        v_or: need("v_or")?,
        a_ex: need("a_ex")?,
        p_ex: need("p_ex")?,
        line_status,
        topo_vect: int("topo_vect")?,
        gen_p: need("gen_p")?,
        gen_q: need("gen_q")?,
        gen_v: need("gen_v")?,
        load_p: need("load_p")?,
        load_q: need("load_q")?,
        actual_dispatch: need("actual_dispatch")?,
        target_dispatch: need("target_dispatch")?,
        timestep_overflow: int("timestep_overflow")?,
        time_before_cooldown_line: int("time_before_cooldown_line")?,
        time_before_cooldown_sub: int("time_before_cooldown_sub")?,
        time_next_maintenance: int("time_next_maintenance")?,
        duration_next_maintenance: int("duration_next_maintenance")?,
        load_p_forecast: optional("load_p_forecast")?,
        load_q_forecast: optional("load_q_forecast")?,
        gen_p_forecast: optional("gen_p_forecast")?,
        gen_v_forecast: optional("gen_v_forecast")?,
        storage_charge: optional("storage_charge")?,
        storage_power: optional("storage_power")?,
        curtailment_limit: optional("curtailment_limit")?,
        curtailment_mw: optional("curtailment_mw")?,
        gen_p_delta: optional("gen_p_delta")?,
    })
}

/// A recommendation as a dict.
fn recommendation_dict<'py>(py: Python<'py>, r: &Recommendation) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("kind", action_kind::name(r.action.kind))?;
    d.set_item("table_index", r.action.table_index)?;
    d.set_item("description", &r.action.description)?;
    d.set_item("grid2op_json", &r.action.grid2op_json)?;
    d.set_item("reason", reason::name(r.reason))?;
    d.set_item("model_id", &r.model_id)?;
    d.set_item("step", r.step)?;
    d.set_item("telemetry_seq", r.telemetry_seq)?;
    d.set_item("current_max_rho", r.current_max_rho)?;
    d.set_item("simulated_max_rho", r.simulated_max_rho)?;
    d.set_item("value", r.value)?;
    d.set_item("latency_us", r.latency_us)?;
    d.set_item("inference_us", r.inference_us)?;
    d.set_item("simulation_us", r.simulation_us)?;
    let candidates = PyList::empty(py);
    for c in &r.candidates {
        let e = PyDict::new(py);
        e.set_item("table_index", c.action.table_index)?;
        e.set_item("description", &c.action.description)?;
        e.set_item("probability", c.probability)?;
        e.set_item("simulated_max_rho", c.simulated_max_rho)?;
        e.set_item("simulated_game_over", c.simulated_game_over)?;
        candidates.append(e)?;
    }
    d.set_item("candidates", candidates)?;
    Ok(d)
}

#[pymethods]
impl PyAdvisor {
    /// `config`: a TOML file, a dict of its sections, or None (config/gridsentry.toml when
    /// present, else the defaults); `dataset` overrides `grid.dataset`; `agent` (`model.path`):
    /// a .onnx model or do-nothing / reconnect / greedy; `guard`, when given, sets
    /// `agent.guard` and `agent.simulate` as `eval --guard` does (None: the config's).
    #[new]
    #[pyo3(signature = (config=None, dataset=None, agent=None, guard=None))]
    fn new(
        py: Python<'_>,
        config: Option<&Bound<'_, PyAny>>,
        dataset: Option<String>,
        agent: Option<String>,
        guard: Option<bool>,
    ) -> PyResult<Self> {
        let mut cfg = load_config(config)?;
        if let Some(d) = dataset {
            cfg.grid.dataset = d.into();
        }
        if let Some(a) = agent {
            cfg.model.path = a;
        }
        if let Some(g) = guard {
            cfg.agent.guard = g;
            cfg.agent.simulate = g;
        }
        cfg.validate().map_err(config_err)?;
        let core = py
            .detach(|| gridsentry::node::setup::daemon_core(&cfg))
            .map_err(|e| value_err(format!("{e:#}")))?;
        Ok(PyAdvisor {
            core: Mutex::new(core),
            seq: 0,
        })
    }

    /// The recommendation for one telemetry snapshot: a dict with the fields of
    /// `msgs::GridTelemetry` (`step` required; `scenario` and the four `*_forecast` arrays
    /// optional; `grid_id` defaults to this advisor's). Consecutive steps of one scenario keep a
    /// history model's memory; anything else starts it afresh. Returns kind, table_index,
    /// description, grid2op_json, reason, current/simulated max rho, value, latencies and the
    /// simulated candidates. ValueError when the daemon rejects the snapshot (reason code and
    /// field), RuntimeError when the policy fails.
    fn decide<'py>(
        &mut self,
        py: Python<'py>,
        telemetry: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let Ok(d) = telemetry.cast::<PyDict>() else {
            return Err(value_err("telemetry: expected a dict of arrays"));
        };
        let grid_id = self.core()?.expect.grid_id.clone();
        let t = telemetry_from(d, &grid_id, self.seq + 1).map_err(value_err)?;
        self.seq += 1;
        let core = self
            .core
            .get_mut()
            .map_err(|_| runtime_err("the advisor failed in an earlier call"))?;
        let rec = py.detach(|| core.on_telemetry(&t, now_ns()));
        match rec {
            Ok(r) => recommendation_dict(py, &r),
            Err(r) if r.code == "policy_error" => Err(runtime_err(r.to_string())),
            Err(r) => Err(value_err(format!("telemetry rejected: {r}"))),
        }
    }

    /// The grid id snapshots must carry (the dataset folder's name).
    #[getter]
    fn grid_id(&self) -> PyResult<String> {
        Ok(self.core()?.expect.grid_id.clone())
    }

    /// The agent's id (the model's, or do-nothing / reconnect / greedy).
    #[getter]
    fn model_id(&self) -> PyResult<String> {
        Ok(self.core()?.agent.model_id().to_string())
    }

    /// The action table's hash (as `grid_info` publishes it).
    #[getter]
    fn action_table_hash(&self) -> PyResult<String> {
        Ok(self.core()?.info.action_table_hash.clone())
    }

    #[getter]
    fn n_actions(&self) -> PyResult<usize> {
        Ok(self.core()?.agent.table.table.len())
    }

    /// The daemon's counters: received, rejected, published, and the rejections per reason.
    fn status<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let core = self.core()?;
        let d = PyDict::new(py);
        d.set_item("received", core.received)?;
        d.set_item("rejected", core.rejected)?;
        d.set_item("published", core.published)?;
        let reasons = PyDict::new(py);
        for (k, v) in &core.reasons {
            reasons.set_item(k, v)?;
        }
        d.set_item("reject_reasons", reasons)?;
        d.set_item("simulations", core.agent.simulation_counts.run)?;
        Ok(d)
    }
}
