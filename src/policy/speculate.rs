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
//! The planner's worst-case scoring (every surviving candidate's outages, in rank order, each
//! scan stopped once its candidate cannot come first) is shared by candidate (`start_scan`):
//! both threads claim the next unscored candidate from one counter, the worker streams each
//! outage's result as it finishes, and the decision thread, scoring every candidate in rank
//! order as before, takes the worker's results for the candidates the worker claimed (waiting
//! for the one under way) and simulates whatever the worker did not, so the counts, the budget
//! and the decision are the ones a single thread reaches.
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
use std::sync::atomic::{AtomicBool, AtomicU32, AtomicUsize, Ordering};
use std::sync::mpsc::{Receiver, Sender, channel};
use std::thread::JoinHandle;

use super::exposure::ExposureCheck;
use super::simulation::{SimKey, SimSummary, outage_applies, outage_hit, simulate_key};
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
    scan: Option<ScanJob>,
}

/// A shared worst-case scoring (`start_scan`) and at most how many simulations the worker runs.
struct ScanJob {
    shared: Arc<ScanShared>,
    max_simulations: usize,
}

/// Whoever takes a shared scan's results is gone (the decision thread, for the worker).
#[derive(Debug)]
pub struct ResultsDropped;

/// What the two threads of a shared scoring share: the candidates' table indices in rank order,
/// the outages in the order each candidate is scanned, the next rank nobody has claimed, each
/// rank's complete fatal count once known (`u32::MAX` until then), and the lowest full count
/// before the rank the decision thread is scoring (`u32::MAX`: none).
///
/// A scan of rank r stops once its count passes the lowest of those counts before r. The
/// decision thread's own rule (`bounded_counts`) stops rank r at the lowest full count of every
/// rank before r, which is never higher: a rank whose scan stopped early has a full count above
/// that lowest, and the decision thread's rank is before r. So a scan stopped by this rule has
/// simulated every outage the decision thread's count of r asks for; a scan stopped for another
/// reason (the worker's share of the budget, the time, a cancel) leaves the rest to the decision
/// thread, which simulates what it finds missing.
pub struct ScanShared {
    candidates: Vec<usize>,
    outages: Vec<usize>,
    /// Ranks before this one are the decision thread's.
    first: usize,
    next: AtomicUsize,
    complete: Vec<AtomicU32>,
    decided_lowest: AtomicU32,
}

impl ScanShared {
    /// Claim rank `k` for the decision thread, which scores every rank in order: true when it
    /// was claimed already (by the worker, or by the decision thread scanning ahead). The ranks
    /// before the scan's first are the decision thread's own.
    pub fn claimed_before(&self, k: usize) -> bool {
        k >= self.first && self.next.fetch_max(k + 1, Ordering::AcqRel) > k
    }

    /// The rank the next claim gets.
    pub fn next_unclaimed(&self) -> usize {
        self.next.load(Ordering::Acquire)
    }

    /// Rank `rank`'s complete fatal count, for the other thread's stopping rule.
    pub fn record_complete(&self, rank: usize, fatal: u32) {
        if let Some(c) = self.complete.get(rank) {
            c.store(fatal, Ordering::Release);
        }
    }

    /// The decision thread scores a rank whose count stops at `stop`: the lowest full count
    /// before it is `stop - 1`.
    pub fn record_decided_stop(&self, stop: Option<u32>) {
        if let Some(s) = stop {
            self.decided_lowest
                .fetch_min(s.saturating_sub(1), Ordering::AcqRel);
        }
    }

    /// The bound of a scan of `rank`: the lowest complete count before it, and the decision
    /// thread's lowest (`u32::MAX`: none).
    fn lowest_before(&self, rank: usize) -> u32 {
        self.complete[..rank.min(self.complete.len())]
            .iter()
            .map(|c| c.load(Ordering::Acquire))
            .fold(self.decided_lowest.load(Ordering::Acquire), u32::min)
    }

    /// Claim the next unclaimed rank and scan its candidate's outages in order on `env` (in
    /// the live state) until its fatal count passes the lowest complete count before it (read
    /// before every simulation), `stop` says so, or `left` runs out; each result goes to
    /// `found`. The rank claimed, or None when none is left.
    pub fn scan_next(
        &self,
        env: &mut Env,
        actions: &[Action],
        stop: &dyn Fn() -> bool,
        left: &mut usize,
        found: &mut dyn FnMut(SimKey, SimSummary) -> Result<(), ResultsDropped>,
    ) -> Result<Option<usize>, ResultsDropped> {
        let rank = self.next.fetch_add(1, Ordering::AcqRel);
        let Some(&index) = self.candidates.get(rank) else {
            return Ok(None);
        };
        let mut fatal = 0u32;
        let mut complete = true;
        let action = actions.get(index);
        for &line in &self.outages {
            if action.is_some_and(|a| !outage_applies(env, a, line)) {
                continue;
            }
            if stop() || *left == 0 || fatal > self.lowest_before(rank) {
                complete = false;
                break;
            }
            let key = SimKey {
                index,
                outage: Some(line),
            };
            let summary = simulate_key(env, actions, key, None);
            *left -= 1;
            fatal += outage_hit(&summary).0;
            found(key, summary)?;
        }
        if complete {
            self.record_complete(rank, fatal);
        }
        Ok(Some(rank))
    }
}

/// What the worker sends back: a job's results at its end, and during a scan each result as
/// it finishes and each claimed candidate once its scan is over.
enum Message {
    Done(Vec<(SimKey, SimSummary)>),
    Outage(SimKey, SimSummary),
    CandidateScanned(usize),
}

/// One event of a shared scoring, for the decision thread (`Speculator::next_scan_event`).
pub enum ScanEvent {
    Outage(SimKey, SimSummary),
    /// The worker's scan of this rank is over (complete or stopped).
    CandidateScanned(usize),
    /// The worker has stopped scoring (no candidate left, its share of the budget spent,
    /// cancelled, or gone).
    Finished,
    /// Nothing has arrived yet (non-blocking poll only).
    Pending,
}

/// The worker thread and its channels. Dropping it stops the thread.
pub struct Speculator {
    jobs: Option<Sender<Job>>,
    results: Receiver<Message>,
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
                    if ready && let Some(scan) = &job.scan {
                        if scan_candidates(&mut env, &actions, scan, &stop, &res_tx).is_err() {
                            break;
                        }
                    } else if ready {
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
                    if res_tx.send(Message::Done(done)).is_err() {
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
        self.send(Job {
            state,
            keys,
            scan: None,
        });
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
        self.send(Job {
            state,
            keys,
            scan: None,
        });
        self.pending
    }

    /// Share a worst-case scoring from the state of the last `start`: the worker claims
    /// candidates (`candidates`: table indices in rank order) from rank `first` on, as the
    /// decision thread does (`ScanShared::claimed_before`, `ScanShared::scan_next`), and scans
    /// each claimed one's `outages` in order until its fatal count passes the lowest complete count, running at
    /// most `max_simulations`; its results arrive through `next_scan_event`. None (nothing sent)
    /// when a job is still running, no state was given yet, or the worker is gone.
    pub fn start_scan(
        &mut self,
        candidates: Vec<usize>,
        outages: Vec<usize>,
        first: usize,
        max_simulations: usize,
    ) -> Option<Arc<ScanShared>> {
        if self.pending || self.jobs.is_none() {
            return None;
        }
        let state = self.state.clone()?;
        let shared = Arc::new(ScanShared {
            complete: candidates
                .iter()
                .map(|_| AtomicU32::new(u32::MAX))
                .collect(),
            candidates,
            outages,
            first,
            next: AtomicUsize::new(first),
            decided_lowest: AtomicU32::new(u32::MAX),
        });
        self.send(Job {
            state,
            keys: Vec::new(),
            scan: Some(ScanJob {
                max_simulations,
                shared: Arc::clone(&shared),
            }),
        });
        self.pending.then_some(shared)
    }

    /// The next event of the running scan: waiting for it when `block`, else `Pending` when
    /// none has arrived. `Finished` once the scan's job has ended (and from then on).
    pub fn next_scan_event(&mut self, block: bool) -> ScanEvent {
        if !self.pending {
            return ScanEvent::Finished;
        }
        let message = if block {
            self.results.recv().map_err(|_| true)
        } else {
            self.results
                .try_recv()
                .map_err(|e| matches!(e, std::sync::mpsc::TryRecvError::Disconnected))
        };
        match message {
            Ok(Message::Outage(key, summary)) => ScanEvent::Outage(key, summary),
            Ok(Message::CandidateScanned(k)) => ScanEvent::CandidateScanned(k),
            Ok(Message::Done(_)) => {
                self.pending = false;
                ScanEvent::Finished
            }
            Err(false) => ScanEvent::Pending,
            Err(true) => {
                self.pending = false;
                self.worker_gone();
                ScanEvent::Finished
            }
        }
    }

    /// Wait for the running job to complete (all its keys, unlike `collect`).
    pub fn finish(&mut self) -> Vec<(SimKey, SimSummary)> {
        if !self.pending {
            return Vec::new();
        }
        self.pending = false;
        self.receive_until_done()
    }

    /// Every result up to the running job's end: a scan's streamed outages, then the job's own.
    fn receive_until_done(&mut self) -> Vec<(SimKey, SimSummary)> {
        let mut streamed = Vec::new();
        loop {
            match self.results.recv() {
                Ok(Message::Done(done)) => {
                    streamed.extend(done);
                    return streamed;
                }
                Ok(Message::Outage(key, summary)) => streamed.push((key, summary)),
                Ok(Message::CandidateScanned(_)) => {}
                Err(_) => {
                    self.worker_gone();
                    return streamed;
                }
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

    /// Whether a job sent is still to be received in full (a running scan among them).
    pub fn job_running(&self) -> bool {
        self.pending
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
        self.receive_until_done()
    }

    /// Ask the running speculation to stop after the simulation under way, without waiting;
    /// its results are then received, and dropped, by the next `start`.
    pub fn cancel(&mut self) {
        if self.pending {
            self.cancel.store(true, Ordering::Release);
        }
    }
}

/// The worker's part of a shared scoring: scan the next unclaimed candidate while any is left,
/// sending each result and the end of each candidate's scan. Err when the decision thread is gone.
fn scan_candidates(
    env: &mut Env,
    actions: &[Action],
    scan: &ScanJob,
    stop: &AtomicBool,
    results: &Sender<Message>,
) -> Result<(), ResultsDropped> {
    let mut left = scan.max_simulations;
    let stopped = || stop.load(Ordering::Acquire);
    let mut send = |key, summary| {
        results
            .send(Message::Outage(key, summary))
            .map_err(|_| ResultsDropped)
    };
    while left > 0 && !stopped() {
        let Some(rank) = scan
            .shared
            .scan_next(env, actions, &stopped, &mut left, &mut send)?
        else {
            break;
        };
        results
            .send(Message::CandidateScanned(rank))
            .map_err(|_| ResultsDropped)?;
    }
    Ok(())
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
