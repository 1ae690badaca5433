//! `gridsentry._native`: the Python face of the simulator (DESIGN: "tools/py/ the PyO3 crate
//! exposing the simulator"). `Env` is one environment, `VecEnv` n of them stepped together with
//! auto-reset, `Advisor` the daemon's decision code (telemetry in, recommendation out). They are
//! built from a plain config dict (so they can be rebuilt inside Ray actors) and pickle as that
//! config. Bad input raises ValueError, misuse (step before reset) RuntimeError; nothing here
//! unwraps user data. One file per class (`env`, `vec_env`, `adversary_env`, `daemon`), the
//! greedy expert of `Env.expert_action` in `expert`, the
//! conversions between Python and the crate in `convert`, the config in `config`, the
//! Python-independent environment in `core`.

mod adversary_env;
mod config;
mod convert;
mod core;
mod daemon;
mod env;
mod expert;
mod vec_env;

use pyo3::prelude::*;

use crate::adversary_env::PyAdversaryEnv;
use crate::daemon::PyAdvisor;
use crate::env::PyEnv;
use crate::vec_env::PyVecEnv;

/// The attacks a random or learned adversary makes under the schedule named `schedule` ("paper"
/// or "grid2op", `attack_duration` replacing its own where given) over steps 1..=`horizon`,
/// whenever a line is there to attack: (start step, steps it holds), as the environment runs them.
#[pyfunction]
#[pyo3(signature = (schedule, horizon, attack_duration=None))]
fn attack_windows(
    schedule: &str,
    horizon: usize,
    attack_duration: Option<usize>,
) -> PyResult<Vec<(usize, usize)>> {
    if attack_duration == Some(0) {
        return Err(pyo3::exceptions::PyValueError::new_err(
            "attack_duration: must be at least 1",
        ));
    }
    gridsentry::env::opponent::Schedule::named(schedule, attack_duration)
        .map(|s| s.attack_windows(horizon))
        .map_err(|e| pyo3::exceptions::PyValueError::new_err(e.to_string()))
}

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyEnv>()?;
    m.add_class::<PyVecEnv>()?;
    m.add_class::<PyAdversaryEnv>()?;
    m.add_class::<PyAdvisor>()?;
    m.add_function(wrap_pyfunction!(attack_windows, m)?)?;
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
