//! The decision path's second core: a worker thread with its own copy of the embedded
//! environment that simulates likely candidates while the main thread runs the policy.
//!
//! A decision needs the policy's logits before it knows which candidates to simulate, so on its
//! own the simulation time adds to the inference time. Consecutive decisions mostly simulate the
//! same actions (doing nothing, the policy's favourites, the N-1 outages of doing nothing), so
//! the agent hands the worker the previous decision's simulations at the start of a decision;
//! the main thread then finds most of its candidates already simulated when the logits arrive,
//! and simulates the rest itself. A long list still to simulate (the guard's full-table search
//! when no top-k candidate is safe) is split: the worker takes every second simulation of it
//! from the same live state (`start_batch` / `finish`) while the main thread runs the others.
//!
//! A simulation (`policy::simulation::simulate_key`) is a pure function of the live state and
//! the action: the environment is put in the observed state by `Env::restore_live` (which clears
//! every warm start), each simulation starts from that state's own solution, and the decision
//! path's power flows are history-free (`PowerFlow::set_history_free`: no factorisation state
//! carried from earlier cases). The worker's results are therefore the same bits the main thread
//! would compute, whichever simulations each of them ran before (`tests/agent_speculation.rs`).
//! The worker restores every live state the agent decides on (each decision starts a job), so the
//! little history `restore_live` keeps (the last busbar of each line, for reconnections) is the
//! same on both.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, Sender, channel};
use std::thread::JoinHandle;

use super::exposure::ExposureCheck;
use super::simulation::{SimKey, SimSummary, simulate_key};
use crate::env::{Action, Env, Observation};

/// The live state a job simulates from; shared by the decision's speculation job and any batch
/// of the same decision, so the worker restores it once.
struct LiveState {
    obs: Observation,
    forecast: Option<[Vec<f64>; 4]>,
    attackable: Vec<usize>,
    weigh_exposure: bool,
}

struct Job {
    state: Arc<LiveState>,
    keys: Vec<SimKey>,
}

/// The worker thread and its channels. Dropping it stops the thread.
pub struct Speculator {
    jobs: Option<Sender<Job>>,
    results: Receiver<Vec<(SimKey, SimSummary)>>,
    cancel: Arc<AtomicBool>,
    pending: bool,
    /// The state of the last `start`, for batches of the same decision.
    state: Option<Arc<LiveState>>,
    thread: Option<JoinHandle<()>>,
}

impl Speculator {
    /// A worker over its own copy of `env` (fresh power-flow caches) and of the action table.
    pub fn spawn(env: &Env, actions: &[Action], exposure: &ExposureCheck) -> std::io::Result<Self> {
        let (job_tx, job_rx) = channel::<Job>();
        let (res_tx, res_rx) = channel();
        let cancel = Arc::new(AtomicBool::new(false));
        let mut env = env.clone();
        let actions = actions.to_vec();
        let mut exposure = exposure.clone();
        let stop = Arc::clone(&cancel);
        let thread = std::thread::Builder::new()
            .name("gridsentry-speculate".into())
            .spawn(move || {
                // The state restored last, when that restore succeeded: a batch of the same
                // decision simulates from it without restoring again (simulations leave the
                // live state as it was).
                let mut restored: Option<Arc<LiveState>> = None;
                while let Ok(job) = job_rx.recv() {
                    let mut done = Vec::with_capacity(job.keys.len());
                    let st = &job.state;
                    let ready = restored.as_ref().is_some_and(|r| Arc::ptr_eq(r, st)) || {
                        let forecast = st.forecast.as_ref().map(|[a, b, c, d]| {
                            [a.as_slice(), b.as_slice(), c.as_slice(), d.as_slice()]
                        });
                        let ok = env.restore_live(&st.obs, forecast).is_ok();
                        restored = ok.then(|| Arc::clone(st));
                        ok
                    };
                    if ready {
                        for &key in &job.keys {
                            if stop.load(Ordering::Acquire) {
                                break;
                            }
                            let weigh = st
                                .weigh_exposure
                                .then_some((&mut exposure, st.attackable.as_slice()));
                            done.push((key, simulate_key(&mut env, &actions, key, weigh)));
                        }
                    }
                    if res_tx.send(done).is_err() {
                        break;
                    }
                }
            })?;
        Ok(Speculator {
            jobs: Some(job_tx),
            results: res_rx,
            cancel,
            pending: false,
            state: None,
            thread: Some(thread),
        })
    }

    /// Start simulating `keys` from the live state `obs` (+ `forecast`). A speculation still
    /// running is collected (and dropped) first: one job at a time, so a result never outlives
    /// the decision that asked for it.
    pub fn start(
        &mut self,
        obs: &Observation,
        forecast: Option<[&[f64]; 4]>,
        attackable: &[usize],
        weigh_exposure: bool,
        keys: Vec<SimKey>,
    ) {
        let _ = self.collect();
        let state = Arc::new(LiveState {
            obs: obs.clone(),
            forecast: forecast.map(|f| f.map(<[f64]>::to_vec)),
            attackable: attackable.to_vec(),
            weigh_exposure,
        });
        self.state = Some(Arc::clone(&state));
        self.send(Job { state, keys });
    }

    /// Simulate `keys` on the worker from the state of the last `start` (the current decision's),
    /// while the caller simulates others; `finish` returns the results. False (nothing sent) when
    /// a job is still running, no state was given yet, or the worker is gone.
    pub fn start_batch(&mut self, keys: Vec<SimKey>) -> bool {
        if self.pending || self.jobs.is_none() {
            return false;
        }
        let Some(state) = self.state.clone() else {
            return false;
        };
        self.send(Job { state, keys });
        self.pending
    }

    /// Wait for the running job to complete (all its keys, unlike `collect`).
    pub fn finish(&mut self) -> Vec<(SimKey, SimSummary)> {
        if !self.pending {
            return Vec::new();
        }
        self.pending = false;
        match self.results.recv() {
            Ok(done) => done,
            Err(_) => {
                self.worker_gone();
                Vec::new()
            }
        }
    }

    fn send(&mut self, job: Job) {
        let Some(jobs) = &self.jobs else { return };
        self.cancel.store(false, Ordering::Release);
        if jobs.send(job).is_ok() {
            self.pending = true;
        } else {
            self.worker_gone();
        }
    }

    /// The worker thread has ended (it only ends on a panic while the agent lives): say so once
    /// and simulate on the decision thread from now on.
    fn worker_gone(&mut self) {
        if self.jobs.take().is_some() {
            tracing::error!("the speculation worker stopped; simulating on the decision thread");
        }
    }

    /// Whether the worker is still there to take jobs.
    pub fn is_alive(&self) -> bool {
        self.jobs.is_some()
    }

    /// The results of the running speculation: what the worker finished (it stops after the
    /// simulation under way). Empty when none is running or the worker is gone.
    pub fn collect(&mut self) -> Vec<(SimKey, SimSummary)> {
        if !self.pending {
            return Vec::new();
        }
        self.pending = false;
        self.cancel.store(true, Ordering::Release);
        match self.results.recv() {
            Ok(done) => done,
            Err(_) => {
                self.worker_gone();
                Vec::new()
            }
        }
    }

    /// Ask the running speculation to stop after the simulation under way, without waiting;
    /// its results are then received, and dropped, by the next `start`.
    pub fn cancel(&mut self) {
        if self.pending {
            self.cancel.store(true, Ordering::Release);
        }
    }
}

impl Drop for Speculator {
    fn drop(&mut self) {
        self.cancel.store(true, Ordering::Release);
        self.jobs = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}
