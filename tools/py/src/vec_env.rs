//! `VecEnv`: n environments stepped together with auto-reset, optionally on a thread pool.

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Mutex, PoisonError};

use numpy::{
    AllowTypeChange, PyArray1, PyArray2, PyArrayDescrMethods, PyArrayLike1, PyArrayMethods,
    PyUntypedArrayMethods,
};

use pyo3::intern;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use serde_json::Value;

use crate::convert::{
    Reduce, VecEnvArgs, VecStep, build_core, config_value, episodes_list, from_json, info_dict,
    raw_dict, runtime_err, value_err,
};
use crate::core::{ChronicRef, Core, StepOut, mix};

/// n environments stepped together with auto-reset: `VecEnv(config, n, seed=0, threads=1)`.
/// With `threads` > 1, `step` runs the envs on the calling thread and `threads` - 1 pool threads
/// (the same results as one thread: every env owns its state and its random stream).
#[pyclass(module = "gridsentry._native", name = "VecEnv")]
pub(crate) struct PyVecEnv {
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
pub(crate) fn action_ids(actions: &Bound<'_, PyAny>) -> PyResult<Vec<i64>> {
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
pub(crate) fn step_pool(threads: usize) -> Result<Option<rayon::ThreadPool>, String> {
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
pub(crate) struct EnvSlot<'a> {
    core: &'a mut Core,
    row: &'a mut [f32],
    reward: &'a mut f32,
    done: &'a mut bool,
}

/// A mutex's contents even after a panic elsewhere (a panicking env step is re-raised by the
/// scope; the other envs' slots are still valid).
pub(crate) fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(PoisonError::into_inner)
}

/// One env's step result, its final observation and chronic when the step ended the episode.
pub(crate) type StepOutcome = (StepOut, Option<Vec<f32>>, Option<String>);

/// Every env with its rows of the output buffers (`size` observation values each).
pub(crate) fn env_slots<'a>(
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
pub(crate) fn step_one(i: usize, id: usize, e: EnvSlot<'_>) -> Result<StepOutcome, String> {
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

impl PyVecEnv {
    /// A pool of this process's own: a child made by `fork()` has none of its parent's threads.
    fn own_pool(&mut self) -> PyResult<()> {
        if self.pool.is_some() && self.pool_pid != std::process::id() {
            self.pool = step_pool(self.threads.min(self.cores.len())).map_err(runtime_err)?;
            self.pool_pid = std::process::id();
        }
        Ok(())
    }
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
        self.own_pool()?;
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

    /// int64 [n]: `Env.expert_action()` of every env with the `expert` config (the daemon's
    /// index in each env's current state, decided once per step; the envs ask it on every step
    /// they play anyway, so a history model's ring sees the whole episode). RuntimeError, no
    /// daemon asked, when an env has no running episode (before `reset`).
    fn expert_actions<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<i64>>> {
        if self.cores.iter().any(|c| c.expert.is_none()) {
            return Err(value_err(
                "expert_actions: needs the \"expert\" config (the daemon to ask)",
            ));
        }
        // Every env checked before any daemon decides: an error leaves them all as they were.
        for (i, c) in self.cores.iter().enumerate() {
            c.running()
                .map_err(|e| runtime_err(format!("expert_actions: env {i}: {e}")))?;
        }
        self.own_pool()?;
        let (cores, pool) = (&mut self.cores, self.pool.as_ref());
        let labels = py
            .detach(|| -> Result<Vec<i64>, String> {
                let one = |(i, c): (usize, &mut Core)| match c.daemon_expert_action() {
                    Some(Ok(k)) => Ok(k as i64),
                    Some(Err(e)) => Err(format!("env {i}: {e}")),
                    None => Err(format!("env {i}: no expert")),
                };
                match pool {
                    None => cores.iter_mut().enumerate().map(one).collect(),
                    Some(pool) => {
                        use rayon::prelude::*;
                        pool.install(|| cores.par_iter_mut().enumerate().map(one).collect())
                    }
                }
            })
            .map_err(runtime_err)?;
        Ok(PyArray1::from_vec(py, labels))
    }

    /// `Env.expert_rejected` of every env: the steps its daemon played as do-nothing because it
    /// refused the snapshot or the action did not apply (None without the `expert` config).
    #[getter]
    fn expert_rejected(&mut self) -> Option<Vec<u64>> {
        self.cores
            .iter_mut()
            .map(|c| c.expert.as_mut()?.get_mut().ok().map(|e| e.rejected()))
            .collect()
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
    /// The seed of each env's current episode (what its adversary draws from; `gridsentry eval
    /// --seed S` gives split episode `id` the seed S + `id`), None before `reset`.
    #[getter]
    fn episode_seeds(&self) -> Vec<Option<u64>> {
        self.cores.iter().map(|c| c.episode_seed).collect()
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
