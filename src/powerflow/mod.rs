//! Power flow on a [`Network`] in a given [`Topology`]: AC Newton-Raphson (`newton`) and DC
//! (`dc`), with the electrical model (`model`: energised buses, islands, Ybus) built per topology and
//! the linear-algebra structures (`linsolve`) kept across solves while the sparsity pattern holds.
//! `results` turns voltages into branch flows, currents, rho and generator outputs.

pub mod dc;
pub mod linsolve;
pub mod model;
pub mod newton;
pub mod results;
pub mod sparse_lu;

use std::time::Instant;

use num_complex::Complex64 as C;

use crate::grid::{Network, Topology};
pub use model::{BusModel, IslandReport, ModelError};
pub use results::{BranchFlow, BusVoltage, GenOutput, Solution};

/// How Newton-Raphson starts.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Init {
    /// |V| = 1 (setpoints at PV/slack buses), θ = reference angle.
    Flat,
    /// Angles from a DC power flow, magnitudes as in `Flat` (lightsim2grid's default).
    Dc,
    /// The voltages stored in the case file (MATPOWER), else `Dc`.
    Case,
    /// The previous solution of this solver, bus by bus; a busbar without one takes its
    /// substation's other busbar, and `Dc` is the fallback where neither is known.
    Warm,
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AcOptions {
    /// Convergence: max |ΔP|, |ΔQ| in pu.
    pub tol: f64,
    pub max_iter: usize,
    pub init: Init,
    /// Jacobians with at most this many unknowns are factorised densely (default
    /// `linsolve::DEFAULT_DENSE_MAX`, capped at `linsolve::DENSE_MAX`).
    pub dense_max: usize,
}

impl Default for AcOptions {
    fn default() -> Self {
        AcOptions {
            tol: 1e-8,
            max_iter: 10,
            init: Init::Dc,
            dense_max: linsolve::DEFAULT_DENSE_MAX,
        }
    }
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum PfError {
    #[error(transparent)]
    Model(#[from] ModelError),
    #[error("the DC power-flow matrix is singular")]
    SingularDc,
}

/// Counters that show the reuse of symbolic work.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct SolverStats {
    pub ac_solves: u64,
    pub ac_symbolic_analyses: u64,
    /// Newton iterations (Jacobian factorisations) over all AC solves.
    pub ac_iterations: u64,
    /// AC solves that ended without convergence, and the Newton iterations they spent.
    pub ac_unconverged_solves: u64,
    pub ac_unconverged_iterations: u64,
    pub dc_solves: u64,
    pub dc_factorisations: u64,
    /// AC solves that did not converge with static pivots and were redone with partial pivoting.
    pub pivoting_retries: u64,
}

/// A power-flow engine that keeps its factorisation structures between calls.
#[derive(Default)]
pub struct PowerFlow {
    /// Models and Newton structures of recently solved topologies, in no order (`Cached::used`
    /// says which was solved last); the one in use is taken out and pushed back after each solve.
    cache: Vec<Cached>,
    /// Entries pushed back so far: the stamp of the latest (`Cached::used`).
    cache_clock: u64,
    patterns: PatternCache,
    dc: dc::DcSolver,
    work: newton::NewtonWork,
    sbus: Vec<C>,
    /// Last AC voltage per electrical node and its angle (`arg`, rad), for warm starts.
    last_v: Vec<Option<(C, f64)>>,
    /// Newton's start (|V|, θ per bus) and iterate, kept for their allocations.
    vm0: Vec<f64>,
    va0: Vec<f64>,
    v: Vec<C>,
    /// `arg` of each bus voltage of the last solve (rad): the results and the next warm start
    /// both use it.
    angles: Vec<f64>,
    results_work: results::ResultsWork,
    /// A solution handed back with `recycle`, whose vectors the next solve fills.
    spare_solution: Option<Solution>,
    /// Keep no state that depends on which cases were solved before (`set_history_free`).
    history_free: bool,

    pub stats: SolverStats,
}

/// How many topologies keep their model and factorisation structures.
const TOPOLOGY_CACHE: usize = 32;

/// How many Jacobian sparsity patterns keep a copy of their symbolic analysis, and how much
/// memory they may hold together. A bus split makes a pattern; IEEE-14's unitary topologies make
/// a few hundred (about 5 KB each); on large grids the byte bound keeps a handful.
const PATTERN_CACHE: usize = 512;
const PATTERN_CACHE_BYTES: usize = 16 << 20;

/// Newton structures by sparsity pattern, shared by every topology that has the pattern: a
/// topology solved for the first time (or evicted from the topology cache) skips the symbolic
/// analysis (AMD ordering, elimination tree, factor patterns) when its pattern was seen before.
#[derive(Default)]
struct PatternCache {
    by_key: std::collections::HashMap<u64, newton::NewtonPattern>,
    /// Insertion order, for evicting the oldest.
    order: std::collections::VecDeque<u64>,
    bytes: usize,
}

impl PatternCache {
    /// A copy of the pattern stored under `key` (`NewtonPattern::key_of(model, dense_max)`) if it
    /// really is `model`'s.
    fn get(&self, key: u64, model: &BusModel, dense_max: usize) -> Option<newton::NewtonPattern> {
        let p = self.by_key.get(&key)?;
        p.matches(model, dense_max).then(|| p.try_clone()).flatten()
    }

    fn insert(&mut self, key: u64, pattern: &newton::NewtonPattern) {
        let Some(copy) = pattern.try_clone() else {
            return;
        };
        let size = copy.approx_bytes();
        if size > PATTERN_CACHE_BYTES {
            return;
        }
        self.bytes += size;
        match self.by_key.insert(key, copy) {
            Some(replaced) => self.bytes -= replaced.approx_bytes(),
            None => self.order.push_back(key),
        }
        while self.order.len() > PATTERN_CACHE || self.bytes > PATTERN_CACHE_BYTES {
            let Some(old) = self.order.pop_front() else {
                break;
            };
            if let Some(p) = self.by_key.remove(&old) {
                self.bytes -= p.approx_bytes();
            }
        }
    }
}

/// One cached topology: its model and (once solved in AC) its Newton structures.
struct Cached {
    topo: Topology,
    fingerprint: u64,
    model: BusModel,
    newton: Option<newton::NewtonPattern>,
    /// `cache_clock` when it was last pushed back: the least recent is evicted first.
    used: u64,
}

/// A clone is a fresh engine (caches are per engine and rebuilt on its first solve) with the
/// same history-free setting.
impl Clone for PowerFlow {
    fn clone(&self) -> PowerFlow {
        PowerFlow {
            history_free: self.history_free,
            ..PowerFlow::new()
        }
    }
}

impl PowerFlow {
    pub fn new() -> PowerFlow {
        PowerFlow::default()
    }

    /// History-free mode: a solve's result depends only on its network, topology, options and
    /// warm start, never on the cases this engine solved before. By default a topology whose
    /// static-pivot factorisation failed (zero pivot, a Newton that converged only with partial
    /// pivoting, or for the DC solve a failed residual check) keeps partial pivoting for good,
    /// and the DC solve checks its residual only after a refactorisation; both make later
    /// results depend on what was solved before. History-free engines drop switched
    /// factorisations after the solve and check every DC residual, so every solve starts from
    /// the same static-pivot analysis (slower only on ill-conditioned cases). Two history-free
    /// engines give the same bits for the same case whatever each solved before: the decision
    /// path's simulations rely on it.
    pub fn set_history_free(&mut self, on: bool) {
        self.history_free = on;
    }

    /// Forget the last solution: the next `Init::Warm` solve falls back to a DC start. Call it
    /// when a new episode starts, so results depend only on the episode's own history.
    pub fn clear_warm_start(&mut self) {
        self.last_v.clear();
    }

    /// Start the next `Init::Warm` solve from another engine's last solution.
    pub fn warm_start_from(&mut self, other: &PowerFlow) {
        self.last_v.clone_from(&other.last_v);
    }

    /// Provide voltages per electrical node (|V| pu, angle deg) for the next `Init::Warm` solve.
    pub fn set_warm_start(&mut self, node_voltages: &[(usize, f64, f64)]) {
        for &(node, vm, va_deg) in node_voltages {
            if self.last_v.len() <= node {
                self.last_v.resize(node + 1, None);
            }
            let v = C::from_polar(vm, va_deg.to_radians());
            self.last_v[node] = Some((v, v.arg()));
        }
    }

    /// AC power flow. Non-convergence is reported in the solution (`converged: false`), a split grid
    /// as an error listing what is cut off.
    pub fn solve_ac(
        &mut self,
        net: &Network,
        topo: &Topology,
        opts: &AcOptions,
    ) -> Result<Solution, PfError> {
        let (key, model, cached_newton) = self.model_for(net, topo)?;
        model.specified_injections(net, &mut self.sbus);
        let (mut vm0, mut va0) = (std::mem::take(&mut self.vm0), std::mem::take(&mut self.va0));
        if let Err(e) = self.initial_voltages(net, &model, opts.init, &mut vm0, &mut va0) {
            (self.vm0, self.va0) = (vm0, va0);
            self.keep(key, model, cached_newton);
            return Err(e);
        }
        let mut v = std::mem::take(&mut self.v);

        let started = Instant::now();
        let mut pattern = match cached_newton {
            Some(p) if p.dense_max() == opts.dense_max => p,
            _ => {
                let key = newton::NewtonPattern::key_of(&model, opts.dense_max);
                match self.patterns.get(key, &model, opts.dense_max) {
                    Some(p) => p,
                    None => {
                        self.stats.ac_symbolic_analyses += 1;
                        let p = newton::NewtonPattern::new(&model, opts.dense_max);
                        self.patterns.insert(key, &p);
                        p
                    }
                }
            }
        };
        let (tol, max_iter) = (opts.tol, opts.max_iter);
        let sbus = &self.sbus;
        let work = &mut self.work;
        // Static pivots first; a solve that does not converge is redone once with partial
        // pivoting, unless its last static factors were accurate (then the divergence is the
        // case's, not the pivots').
        let outcome = loop {
            let outcome = newton::solve(
                &model,
                &mut pattern,
                sbus,
                &vm0,
                &va0,
                &mut v,
                tol,
                max_iter,
                work,
            );
            if outcome.converged
                || (outcome.iterations > 0 && pattern.static_factors_accurate())
                || !pattern.force_pivoting()
            {
                break outcome;
            }
            self.stats.pivoting_retries += 1;
        };
        // A case that diverges with pivoting too is not the static pivots' fault: analyse afresh
        // (static pivots again) on the next solve.
        let pivots = pattern.solver_kind() == "pivoting-sparse";
        // (A history-free engine keeps only static-pivot or dense factorisations.)
        let keep_pattern = !pivots || (outcome.converged && !self.history_free);
        let solver_seconds = started.elapsed().as_secs_f64();
        let kept_pattern = keep_pattern.then_some(pattern);
        self.stats.ac_solves += 1;
        self.stats.ac_iterations += outcome.iterations as u64;
        if !outcome.converged {
            self.stats.ac_unconverged_solves += 1;
            self.stats.ac_unconverged_iterations += outcome.iterations as u64;
        }

        self.angles.clear();
        self.angles.extend(v.iter().map(|x| x.arg()));
        if outcome.converged {
            let n_node = 2 * net.n_sub();
            self.last_v.clear();
            self.last_v.resize(n_node, None);
            for (b, &node) in model.node_of_bus.iter().enumerate() {
                self.last_v[node] = Some((v[b], self.angles[b]));
            }
        }
        let mut solution = self.spare_solution.take().unwrap_or_default();
        results::ac_solution(
            net,
            &model,
            &v,
            &self.angles,
            self.work.bus_currents(),
            outcome,
            solver_seconds,
            &mut self.results_work,
            &mut solution,
        );
        (self.vm0, self.va0, self.v) = (vm0, va0, v);
        self.keep(key, model, kept_pattern);
        Ok(solution)
    }

    /// DC power flow (lossless, |V| = 1, no reactive power). The factorisation is kept while the
    /// topology and branch parameters are unchanged, so injection changes only re-solve.
    pub fn solve_dc(&mut self, net: &Network, topo: &Topology) -> Result<Solution, PfError> {
        let (key, model, cached_newton) = self.model_for(net, topo)?;
        model.specified_injections(net, &mut self.sbus);
        let started = Instant::now();
        let refactored = self
            .dc
            .prepare(net, &model)
            .map_err(|_| PfError::SingularDc)?;
        let theta = self.dc.solve(net, &model, &self.sbus);
        let solver_seconds = started.elapsed().as_secs_f64();
        let mut solution = self.spare_solution.take().unwrap_or_default();
        results::dc_solution(
            net,
            &model,
            theta,
            solver_seconds,
            &mut self.results_work,
            &mut solution,
        );
        if self.history_free {
            self.dc.forget_history();
        }
        self.keep(key, model, cached_newton);
        self.stats.dc_solves += 1;
        if refactored {
            self.stats.dc_factorisations += 1;
        }
        Ok(solution)
    }

    /// Hand back a solution that is no longer needed: the next solve fills its vectors instead of
    /// allocating new ones.
    pub fn recycle(&mut self, solution: Solution) {
        self.spare_solution = Some(solution);
    }

    /// The model of `topo` with its cached Newton structures when this topology (and network
    /// structure) was solved recently; else a new model without them (`solve_ac` then looks its
    /// sparsity pattern up in `patterns`). Hand everything back with `keep`.
    #[allow(clippy::type_complexity)]
    fn model_for(
        &mut self,
        net: &Network,
        topo: &Topology,
    ) -> Result<((Topology, u64), BusModel, Option<newton::NewtonPattern>), PfError> {
        let fingerprint = BusModel::structure_fingerprint(net);
        // The entries are distinct topologies, so the search order does not matter; the last
        // pushed (the previous solve's, the usual hit) is tried first. `swap_remove` moves one
        // entry instead of shifting the rest.
        let hit = |c: &Cached| c.fingerprint == fingerprint && &c.topo == topo;
        let found = match self.cache.last() {
            Some(c) if hit(c) => Some(self.cache.len() - 1),
            _ => self.cache.iter().position(hit),
        };
        if let Some(k) = found {
            let Cached {
                topo,
                fingerprint,
                mut model,
                newton,
                ..
            } = self.cache.swap_remove(k);
            model.refresh_setpoints(net);
            return Ok(((topo, fingerprint), model, newton));
        }
        let model = BusModel::build(net, topo)?;
        Ok(((topo.clone(), fingerprint), model, None))
    }

    fn keep(
        &mut self,
        (topo, fingerprint): (Topology, u64),
        model: BusModel,
        newton: Option<newton::NewtonPattern>,
    ) {
        if self.cache.len() >= TOPOLOGY_CACHE
            && let Some(oldest) = (0..self.cache.len()).min_by_key(|&k| self.cache[k].used)
        {
            self.cache.swap_remove(oldest);
        }
        self.cache_clock += 1;
        self.cache.push(Cached {
            topo,
            fingerprint,
            model,
            newton,
            used: self.cache_clock,
        });
    }

    /// Newton start in polar form (|V| pu, θ rad) per bus of `model`, written to `vm`, `va`.
    fn initial_voltages(
        &mut self,
        net: &Network,
        model: &BusModel,
        init: Init,
        vm: &mut Vec<f64>,
        va: &mut Vec<f64>,
    ) -> Result<(), PfError> {
        let nb = model.n_bus();
        vm.clone_from(&model.v_set);
        va.clear();
        let pq = |b: usize| model.bus_type[b] == model::BusType::Pq;
        match init {
            Init::Flat => va.resize(nb, model.slack_angle),
            Init::Dc => self.dc_angles(net, model, va)?,
            Init::Case => match &net.case_voltages {
                Some(cv) => va.extend((0..nb).map(|b| {
                    let (m, a) = cv[model.node_of_bus[b] % net.n_sub()];
                    if pq(b) {
                        vm[b] = m;
                    }
                    a.to_radians()
                })),
                None => self.dc_angles(net, model, va)?,
            },
            Init::Warm => {
                // A busbar without a previous voltage (newly energised by a bus split) starts at
                // the other busbar of its substation: closer than a DC start, and no DC solve.
                let n_sub = net.n_sub();
                let known = |last_v: &[Option<(C, f64)>], b: usize| {
                    let at = |node: usize| last_v.get(node).copied().flatten();
                    let node = model.node_of_bus[b];
                    at(node).or_else(|| at((node + n_sub) % (2 * n_sub)))
                };
                if (0..nb).all(|b| known(&self.last_v, b).is_some()) {
                    va.resize(nb, model.slack_angle);
                } else {
                    self.dc_angles(net, model, va)?;
                }
                for b in 0..nb {
                    if let Some((prev, angle)) = known(&self.last_v, b) {
                        if pq(b) {
                            vm[b] = prev.norm();
                        }
                        va[b] = angle;
                    }
                }
            }
        }
        Ok(())
    }

    /// DC angles per bus of `model`, written to `va`.
    fn dc_angles(
        &mut self,
        net: &Network,
        model: &BusModel,
        va: &mut Vec<f64>,
    ) -> Result<(), PfError> {
        self.dc
            .prepare(net, model)
            .map_err(|_| PfError::SingularDc)?;
        va.clear();
        va.extend_from_slice(self.dc.solve(net, model, &self.sbus));
        if self.history_free {
            self.dc.forget_history();
        }
        Ok(())
    }
}

impl PowerFlow {
    /// Size of the last Newton system: (unknowns, Jacobian entries, factor entries).
    pub fn jacobian_sizes(&self) -> Option<(usize, usize, Option<usize>)> {
        self.last_solved()
            .and_then(|c| c.newton.as_ref())
            .map(|p| p.sizes())
    }

    /// The linear solver behind the current Newton pattern ("dense", "static-sparse",
    /// "pivoting-sparse"), if any solve happened.
    pub fn linear_solver_kind(&self) -> Option<&'static str> {
        self.last_solved()
            .and_then(|c| c.newton.as_ref())
            .map(|p| p.solver_kind())
    }

    fn last_solved(&self) -> Option<&Cached> {
        self.cache.iter().max_by_key(|c| c.used)
    }
}
