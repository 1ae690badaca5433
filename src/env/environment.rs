//! The L2RPN environment: grid2op's step loop on top of the power flow (spec §3): ambiguity and
//! legality, redispatch, maintenance and hazards, adversary attacks, the AC power flow with soft
//! and hard overflow protections and cascades, cooldowns and counters, game-over conditions,
//! rewards and the observation.

use super::action::Action;
use super::layout::TopoLayout;
use super::opponent::{Attack, Opponent};
use super::redispatch::{DispatchOutcome, DispatchState};
use super::reward::{self, DatasetReward, StepFacts};
use super::scenario::Scenario;
use crate::grid::grid2op::{Dataset, GenCharacteristics};
use crate::grid::{Busbar, GridError, Network, SubElement, Topology};
use crate::powerflow::{AcOptions, Init, ModelError, PfError, PowerFlow, Solution};

/// grid2op's default `Parameters` (spec §2).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Parameters {
    pub nb_timestep_overflow_allowed: i32,
    pub soft_overflow_threshold: f64,
    pub hard_overflow_threshold: f64,
    pub nb_timestep_reconnection: i32,
    pub nb_timestep_cooldown_line: i32,
    pub nb_timestep_cooldown_sub: i32,
    pub max_line_status_changed: usize,
    pub max_sub_changed: usize,
    pub no_overflow_disconnection: bool,
}

impl Default for Parameters {
    fn default() -> Self {
        Parameters {
            nb_timestep_overflow_allowed: 2,
            soft_overflow_threshold: 1.0,
            hard_overflow_threshold: 2.0,
            nb_timestep_reconnection: 10,
            nb_timestep_cooldown_line: 0,
            nb_timestep_cooldown_sub: 0,
            max_line_status_changed: 1,
            max_sub_changed: 1,
            no_overflow_disconnection: false,
        }
    }
}

/// What the agent sees after a step (grid2op's CompleteObservation, the parts used here).
#[derive(Debug, Default, PartialEq, serde::Serialize)]
pub struct Observation {
    pub step: usize,
    pub rho: Vec<f64>,
    pub a_or: Vec<f64>,
    pub p_or: Vec<f64>,
    pub q_or: Vec<f64>,
    pub v_or: Vec<f64>,
    pub p_ex: Vec<f64>,
    pub a_ex: Vec<f64>,
    pub line_status: Vec<bool>,
    pub topo_vect: Vec<i32>,
    pub gen_p: Vec<f64>,
    pub gen_q: Vec<f64>,
    pub gen_v: Vec<f64>,
    pub load_p: Vec<f64>,
    pub load_q: Vec<f64>,
    pub actual_dispatch: Vec<f64>,
    pub target_dispatch: Vec<f64>,
    pub timestep_overflow: Vec<i32>,
    pub time_before_cooldown_line: Vec<i32>,
    pub time_before_cooldown_sub: Vec<i32>,
    /// Steps until the next planned maintenance of each line (0 while in maintenance, −1 if none).
    pub time_next_maintenance: Vec<i32>,
    /// Length of that maintenance (remaining steps while in it; 0 if none).
    pub duration_next_maintenance: Vec<i32>,
}

clone_reusing!(Observation {
    step,
    rho,
    a_or,
    p_or,
    q_or,
    v_or,
    p_ex,
    a_ex,
    line_status,
    topo_vect,
    gen_p,
    gen_q,
    gen_v,
    load_p,
    load_q,
    actual_dispatch,
    target_dispatch,
    timestep_overflow,
    time_before_cooldown_line,
    time_before_cooldown_sub,
    time_next_maintenance,
    duration_next_maintenance,
});

#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct StepInfo {
    pub is_illegal: bool,
    pub is_ambiguous: bool,
    pub failed_redispatching: bool,
    pub exception: Vec<String>,
    /// Per line: −1 if not tripped this step, else the cascade iteration at which it tripped.
    pub disc_lines: Vec<i32>,
    pub opponent_attack_line: Option<usize>,
    pub opponent_attack_duration: usize,
    /// The attack in force began this step (rather than continuing).
    pub opponent_attack_started: bool,
}

#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct StepResult {
    /// None on a game over (grid2op's obs is then invalid).
    pub obs: Option<Observation>,
    /// The dataset's env reward (`reward::DatasetReward`: RedispReward unless its config.py
    /// names AlarmReward).
    pub reward: f64,
    pub reward_l2rpn: f64,
    /// Per-step evaluation score in [0, 1] (L2RPNReward / n_line, 0 on game over).
    pub score: f64,
    pub done: bool,
    pub info: StepInfo,
}

#[derive(Debug, thiserror::Error)]
pub enum EnvError {
    #[error(transparent)]
    Data(#[from] GridError),
    #[error("{0}")]
    Usage(String),
}

/// How many decoded scenarios an env keeps in memory.
const SCENARIO_CACHE: usize = 8;

/// One row's (load P, load Q, generator P, generator V) injections.
type RowInjections<'a> = (&'a [f64], &'a [f64], &'a [f64], Option<&'a [f64]>);

/// One environment instance: a dataset, the current scenario and all dynamic state. A clone
/// shares the scenario data and gets fresh power-flow caches.
/// The scratch environment of `simulate`; a clone of an `Env` starts without one.
#[derive(Default)]
struct SimScratch(Option<Box<Env>>);

impl Clone for SimScratch {
    fn clone(&self) -> Self {
        SimScratch(None)
    }
}

#[derive(Clone)]
pub struct Env {
    pub base: Network,
    pub gens: Vec<GenCharacteristics>,
    /// Shared so the step loop can hold it while mutating the state.
    pub layout: std::sync::Arc<TopoLayout>,
    nothing: std::sync::Arc<Action>,
    pub params: Parameters,
    pub thermal_limits: Vec<f64>,
    pub chronics: Vec<std::path::PathBuf>,
    pub opponent: Option<Opponent>,
    net: Network,
    topo: Topology,
    last_or: Vec<Busbar>,
    last_ex: Vec<Busbar>,
    pf: PowerFlow,
    pf_opts: AcOptions,
    scenario: Option<std::sync::Arc<Scenario>>,
    /// Recently used scenarios (decoded chronics), most recent last.
    scenario_cache: Vec<std::sync::Arc<Scenario>>,
    /// Injections come from the forecasts (inside `simulate`).
    use_forecast: bool,
    /// The environment `simulate` steps: kept between calls so each candidate only copies the
    /// state into it (no allocation) and its power flow keeps its topology cache.
    sim_scratch: SimScratch,
    start_row: usize,
    t: usize,
    max_step: usize,
    dispatch: DispatchState,
    cooldown_line: Vec<i32>,
    cooldown_sub: Vec<i32>,
    timestep_overflow: Vec<i32>,
    protection: Vec<i32>,
    reward: DatasetReward,
    obs: Observation,
    /// An observation handed back with `recycle`, whose allocations the next step's result reuses.
    spare_obs: Option<Observation>,
    done: bool,
}

impl Env {
    pub fn new(dataset: Dataset) -> Result<Env, EnvError> {
        let layout = TopoLayout::new(&dataset.network);
        let n_line = layout.n_line;
        let thermal_limits: Vec<f64> = dataset
            .network
            .branches
            .iter()
            .enumerate()
            .map(|(i, b)| {
                b.thermal_limit_a.ok_or_else(|| {
                    EnvError::Usage(format!("powerline {i} ({}) has no thermal limit", b.name))
                })
            })
            .collect::<Result<_, _>>()?;
        if dataset.gen_characteristics.len() != dataset.network.gens.len() {
            return Err(EnvError::Usage(format!(
                "{}: prods_charac.csv is required by the environment",
                dataset.dir.display()
            )));
        }
        let reward = DatasetReward::for_dataset(&dataset.dir, &dataset.gen_characteristics, 5.0)?;
        let n_gen = dataset.network.gens.len();
        Ok(Env {
            net: dataset.network.clone(),
            topo: dataset.network.initial_topology.clone(),
            last_or: vec![Busbar::One; n_line],
            last_ex: vec![Busbar::One; n_line],
            base: dataset.network,
            gens: dataset.gen_characteristics,
            chronics: dataset.chronics,
            opponent: None,
            thermal_limits,
            params: super::dataset_params::load(&dataset.dir)?,
            pf: PowerFlow::new(),
            pf_opts: AcOptions {
                tol: 1e-8,
                max_iter: 10,
                init: Init::Dc,
                ..Default::default()
            },
            scenario: None,
            scenario_cache: Vec::new(),
            use_forecast: false,
            sim_scratch: SimScratch::default(),
            start_row: 0,
            t: 0,
            max_step: 0,
            dispatch: DispatchState::new(n_gen),
            cooldown_line: vec![0; n_line],
            cooldown_sub: vec![0; layout.n_sub],
            timestep_overflow: vec![0; n_line],
            protection: vec![0; n_line],
            reward,
            obs: Observation::default(),
            spare_obs: None,
            done: true,
            nothing: std::sync::Arc::new(Action::do_nothing(&layout)),
            layout: std::sync::Arc::new(layout),
        })
    }

    /// Replace the thermal limits (A, origin side), e.g. for stress tests; applies from the next step.
    pub fn set_thermal_limits(&mut self, limits: &[f64]) -> Result<(), EnvError> {
        if limits.len() != self.layout.n_line || limits.iter().any(|l| !(l.is_finite() && *l > 0.0))
        {
            return Err(EnvError::Usage(format!(
                "thermal limits: expected {} positive numbers",
                self.layout.n_line
            )));
        }
        self.thermal_limits = limits.to_vec();
        Ok(())
    }

    pub fn max_step(&self) -> usize {
        self.max_step
    }
    pub fn current_step(&self) -> usize {
        self.t
    }
    pub fn observation(&self) -> &Observation {
        &self.obs
    }
    pub fn is_done(&self) -> bool {
        self.done
    }
    pub fn reward_range(&self) -> (f64, f64) {
        (self.reward.reward_min, self.reward.reward_max)
    }

    /// Start an episode on scenario folder `chronic` (index into `chronics`) at row `start`,
    /// lasting at most `max_steps` steps (default: to the end of the chronic).
    fn chronic_dir(&self, chronic: usize) -> Result<std::path::PathBuf, EnvError> {
        self.chronics.get(chronic).cloned().ok_or_else(|| {
            EnvError::Usage(format!(
                "chronic index {chronic} out of range ({} folders)",
                self.chronics.len()
            ))
        })
    }

    /// A job that decodes chronic `chronic` on any thread (to prefetch the next episode while
    /// this one runs); hand its result to [`Env::adopt_scenario`] and the `reset` to that chronic
    /// finds it in memory. `None` when the scenario is in memory already.
    #[allow(clippy::type_complexity)]
    pub fn scenario_loader(
        &self,
        chronic: usize,
    ) -> Result<
        Option<Box<dyn FnOnce() -> Result<std::sync::Arc<Scenario>, EnvError> + Send>>,
        EnvError,
    > {
        let dir = self.chronic_dir(chronic)?;
        let held = self.scenario.iter().chain(&self.scenario_cache);
        if held.into_iter().any(|s| s.dir == dir) {
            return Ok(None);
        }
        let net = self.base.clone();
        Ok(Some(Box::new(move || {
            Ok(std::sync::Arc::new(Scenario::load(&dir, &net)?))
        })))
    }

    /// Keep a scenario decoded by a [`Env::scenario_loader`] job among the recently used ones.
    pub fn adopt_scenario(&mut self, scenario: std::sync::Arc<Scenario>) {
        let held = self.scenario.iter().chain(&self.scenario_cache);
        if held.into_iter().any(|s| s.dir == scenario.dir) {
            return;
        }
        self.remember_scenario(scenario);
    }

    /// Keep `scenario` as the most recently used one, forgetting the oldest beyond the cache size.
    fn remember_scenario(&mut self, scenario: std::sync::Arc<Scenario>) {
        self.scenario_cache.push(scenario);
        if self.scenario_cache.len() > SCENARIO_CACHE {
            self.scenario_cache.remove(0);
        }
    }

    pub fn reset(
        &mut self,
        chronic: usize,
        start: usize,
        max_steps: Option<usize>,
        seed: u64,
    ) -> Result<&Observation, EnvError> {
        let dir = self.chronic_dir(chronic)?;
        let reuse = self.scenario.as_ref().is_some_and(|s| s.dir == dir);
        if !reuse {
            let cached = self.scenario_cache.iter().position(|s| s.dir == dir);
            let scenario = match cached {
                Some(k) => self.scenario_cache.remove(k),
                None => std::sync::Arc::new(Scenario::load(&dir, &self.base)?),
            };
            // Most recently used last; a few scenarios stay in memory for agents that cycle.
            self.remember_scenario(std::sync::Arc::clone(&scenario));
            self.scenario = Some(scenario);
        }
        let rows = self.scenario.as_ref().map_or(0, |s| s.rows());
        if start >= rows.saturating_sub(1) {
            return Err(EnvError::Usage(format!(
                "{}: start row {start} leaves no step ({rows} rows)",
                dir.display()
            )));
        }
        let available = rows - 1 - start;
        self.max_step = max_steps.map_or(available, |m| m.min(available));
        self.start_row = start;
        self.t = 0;
        self.net.clone_from(&self.base);
        self.topo.clone_from(&self.base.initial_topology);
        self.last_or = vec![Busbar::One; self.layout.n_line];
        self.last_ex = vec![Busbar::One; self.layout.n_line];
        self.dispatch = DispatchState::new(self.layout.n_gen);
        self.cooldown_line.iter_mut().for_each(|c| *c = 0);
        self.cooldown_sub.iter_mut().for_each(|c| *c = 0);
        self.timestep_overflow.iter_mut().for_each(|c| *c = 0);
        self.protection.iter_mut().for_each(|c| *c = 0);
        if let Some(o) = self.opponent.as_mut() {
            o.reset_episode(seed, self.max_step);
        }
        self.pf.clear_warm_start();
        if let Some(sim) = self.sim_scratch.0.as_mut() {
            sim.pf.clear_warm_start();
        }
        // grid2op's reset: one internal do-nothing step on the first row, without legality, soft
        // overflows ignored; hard overflows still disconnect (cooldown 0).
        let row = start;
        self.set_injections(row);
        self.dispatch.prev_new_p = self.net.gens.iter().map(|g| g.p_mw).collect();
        let mut disc = vec![-1; self.layout.n_line];
        match self.run_power_flow(true, &mut disc) {
            Ok((solution, _)) => {
                self.done = false;
                self.record_observation(&solution, true);
            }
            Err(e) => {
                self.done = true;
                return Err(EnvError::Usage(format!(
                    "the first row of the scenario is already a game over: {e}"
                )));
            }
        }
        self.cooldown_line.iter_mut().for_each(|c| *c = 0);
        self.timestep_overflow.iter_mut().for_each(|c| *c = 0);
        self.protection.iter_mut().for_each(|c| *c = 0);
        self.obs.time_before_cooldown_line = self.cooldown_line.clone();
        self.obs.timestep_overflow = self.timestep_overflow.clone();
        self.remember_buses();
        Ok(&self.obs)
    }

    /// Put the environment in the state a live observation describes (the daemon's view of the
    /// grid, from telemetry), so that `simulate` predicts the next step from it: topology, line
    /// statuses, dispatch, cooldowns and overflow counters from `obs`; the injections of the next
    /// step from `forecast` (load P, load Q, chronic generator P without redispatch, generator
    /// V in kV), or the current ones (persistence) when `None`. The chronic generator P of the
    /// current step is taken as `gen_p − actual_dispatch`. No maintenance or hazard is known.
    pub fn restore_live(
        &mut self,
        obs: &Observation,
        forecast: Option<[&[f64]; 4]>,
    ) -> Result<(), EnvError> {
        let lay = std::sync::Arc::clone(&self.layout);
        let check = |name: &str, got: usize, want: usize| {
            if got == want {
                Ok(())
            } else {
                Err(EnvError::Usage(format!(
                    "live state: {name} has {got} values, the grid needs {want}"
                )))
            }
        };
        check("topo_vect", obs.topo_vect.len(), lay.dim_topo)?;
        check("line_status", obs.line_status.len(), lay.n_line)?;
        check("gen_p", obs.gen_p.len(), lay.n_gen)?;
        check("gen_v", obs.gen_v.len(), lay.n_gen)?;
        check("load_p", obs.load_p.len(), lay.n_load)?;
        check("load_q", obs.load_q.len(), lay.n_load)?;
        check("actual_dispatch", obs.actual_dispatch.len(), lay.n_gen)?;
        check("target_dispatch", obs.target_dispatch.len(), lay.n_gen)?;
        check("timestep_overflow", obs.timestep_overflow.len(), lay.n_line)?;
        check(
            "time_before_cooldown_line",
            obs.time_before_cooldown_line.len(),
            lay.n_line,
        )?;
        check(
            "time_before_cooldown_sub",
            obs.time_before_cooldown_sub.len(),
            lay.n_sub,
        )?;
        let chronic_p: Vec<f64> = obs
            .gen_p
            .iter()
            .zip(&obs.actual_dispatch)
            .map(|(p, d)| p - d)
            .collect();
        let (next_lp, next_lq, next_gp, next_gv) = match forecast {
            Some([lp, lq, gp, gv]) => {
                check("load_p forecast", lp.len(), lay.n_load)?;
                check("load_q forecast", lq.len(), lay.n_load)?;
                check("gen_p forecast", gp.len(), lay.n_gen)?;
                check("gen_v forecast", gv.len(), lay.n_gen)?;
                (lp.to_vec(), lq.to_vec(), gp.to_vec(), gv.to_vec())
            }
            None => (
                obs.load_p.clone(),
                obs.load_q.clone(),
                chronic_p.clone(),
                obs.gen_v.clone(),
            ),
        };
        let scenario = Scenario {
            name: "live".into(),
            dir: std::path::PathBuf::from("<live telemetry>"),
            load_p: vec![obs.load_p.clone(), next_lp],
            load_q: vec![obs.load_q.clone(), next_lq],
            prod_p: vec![chronic_p.clone(), next_gp],
            prod_v: Some(vec![obs.gen_v.clone(), next_gv]),
            maintenance: None,
            maintenance_ahead: None,
            hazards: None,
            forecast: None,
            start_datetime: None,
        };
        let bar = |v: i32| match v {
            1 => Busbar::One,
            2 => Busbar::Two,
            _ => Busbar::Disconnected,
        };
        for (pos, el) in lay.element_at.iter().enumerate() {
            let b = bar(obs.topo_vect[pos]);
            match *el {
                SubElement::BranchOr(l) => self.topo.branch_or[l] = b,
                SubElement::BranchEx(l) => self.topo.branch_ex[l] = b,
                SubElement::Gen(g) => self.topo.gens[g] = b,
                SubElement::Load(l) => self.topo.load[l] = b,
                SubElement::Storage(k) => self.topo.storage[k] = b,
            }
        }
        for l in 0..lay.n_line {
            if !obs.line_status[l] {
                self.topo.branch_or[l] = Busbar::Disconnected;
                self.topo.branch_ex[l] = Busbar::Disconnected;
            }
        }
        self.remember_buses();
        self.scenario = Some(std::sync::Arc::new(scenario));
        self.start_row = 0;
        self.t = 0;
        self.max_step = 1;
        self.use_forecast = false;
        self.net.clone_from(&self.base);
        self.dispatch = DispatchState::new(lay.n_gen);
        self.dispatch.target = obs.target_dispatch.clone();
        self.dispatch.actual = obs.actual_dispatch.clone();
        self.dispatch.prev_new_p = chronic_p;
        self.set_injections(0);
        self.cooldown_line = obs.time_before_cooldown_line.clone();
        self.cooldown_sub = obs.time_before_cooldown_sub.clone();
        self.timestep_overflow = obs.timestep_overflow.clone();
        self.protection = obs.timestep_overflow.clone();
        self.obs.clone_from(obs);
        self.done = false;
        // The state's own power flow (DC start), so `simulate` warm-starts from it as grid2op's
        // simulate starts from the current state. A state that does not solve leaves no start.
        self.pf.clear_warm_start();
        let _ = self.pf.solve_ac(&self.net, &self.topo, &self.pf_opts);
        Ok(())
    }

    /// The next step's injections as the scenario forecasts them (load P, load Q, chronic
    /// generator P, generator V in kV), or the chronic's next row when it has no forecasts;
    /// `None` at the end of the scenario. What a simulator publishes as telemetry forecasts.
    pub fn next_injections(&self) -> Option<[Vec<f64>; 4]> {
        let sc = self.scenario.as_ref()?;
        let row = self.start_row + self.t + 1;
        if row >= sc.rows() {
            return None;
        }
        let (lp, lq, pp, pv) = Self::row_injections(sc, true, row);
        let gv = match pv {
            Some(v) => v.to_vec(),
            None => self.obs.gen_v.clone(),
        };
        Some([lp.to_vec(), lq.to_vec(), pp.to_vec(), gv])
    }

    /// Name of the current scenario (the chronic folder), if any.
    pub fn scenario_name(&self) -> Option<&str> {
        self.scenario.as_ref().map(|s| s.name.as_str())
    }

    /// The injections of row `row`: from the chronic, or in `simulate` from the forecasts, whose
    /// row t − 1 stands for row t.
    fn row_injections(sc: &Scenario, use_forecast: bool, row: usize) -> RowInjections<'_> {
        if use_forecast
            && let Some(f) = &sc.forecast
            && row > 0
        {
            let r = row - 1;
            return (
                &f.load_p[r],
                &f.load_q[r],
                &f.prod_p[r],
                f.prod_v.as_ref().map(|v| v[r].as_slice()),
            );
        }
        (
            &sc.load_p[row],
            &sc.load_q[row],
            &sc.prod_p[row],
            sc.prod_v.as_ref().map(|v| v[row].as_slice()),
        )
    }

    /// Set loads, generator setpoints (chronic P + actual dispatch) and voltages from row `row`.
    fn set_injections(&mut self, row: usize) {
        // A handle on the shared scenario, so its rows can be read while the network is written.
        let Some(sc) = self.scenario.clone() else {
            return;
        };
        let (lp, lq, pp, pv) = Self::row_injections(&sc, self.use_forecast, row);
        for (i, l) in self.net.loads.iter_mut().enumerate() {
            l.p_mw = lp[i];
            l.q_mvar = lq[i];
        }
        for (i, g) in self.net.gens.iter_mut().enumerate() {
            g.p_mw = pp[i] + self.dispatch.actual[i];
            if let Some(v) = pv {
                g.v_pu = v[i] / self.base.substations[g.sub].vn_kv;
            }
        }
    }

    /// Counters of the stepping power flow (AC solves, Newton iterations, symbolic analyses, …)
    /// since this environment was created; `simulate`'s engine is not included.
    pub fn solver_stats(&self) -> crate::powerflow::SolverStats {
        self.pf.stats
    }

    /// Make this environment's power flows, and its `simulate`'s, history-free
    /// (`PowerFlow::set_history_free`): for the decision path, whose simulations may run on
    /// several engines and must agree bit for bit. The stepping environment keeps the default,
    /// which the grid2op comparisons were measured with.
    pub fn set_history_free_power_flow(&mut self, on: bool) {
        self.pf.set_history_free(on);
        if let Some(sim) = self.sim_scratch.0.as_mut() {
            sim.set_history_free_power_flow(on);
        }
    }

    /// Predict the next step for `action` without advancing (grid2op's `obs.simulate`, spec §5.2):
    /// the same rules from the current state, the forecast injections, no adversary.
    pub fn simulate(&mut self, action: &Action) -> Result<StepResult, EnvError> {
        self.simulate_with_outage(action, None)
    }

    /// `simulate`, with `outage` (if connected now) tripped in the same step as an adversary's
    /// attack would be: after the agent's action, outside its legality checks.
    pub fn simulate_with_outage(
        &mut self,
        action: &Action,
        outage: Option<usize>,
    ) -> Result<StepResult, EnvError> {
        let mut sim = match self.sim_scratch.0.take() {
            Some(mut sim) => {
                sim.copy_state_from(self);
                sim
            }
            None => Box::new(self.clone()),
        };
        sim.opponent = outage.map(|line| {
            let every_step = super::opponent::Schedule::Periodic {
                first: 0,
                every: 1,
                duration: 1,
            };
            Opponent::new(vec![line], every_step, super::opponent::Policy::Random, 0)
        });
        sim.use_forecast = true;
        sim.max_step = usize::MAX;
        // Every candidate starts from this state's own solution (a DC start if it has none):
        // another candidate's solution can lead Newton to a different, spurious solution.
        sim.pf.warm_start_from(&self.pf);
        let result = sim.step(action);
        self.sim_scratch.0 = Some(sim);
        result
    }

    /// Copies the whole state of `src` into `self`, reusing `self`'s allocations. The opponent,
    /// the power-flow engine and the scenario cache stay `self`'s own.
    fn copy_state_from(&mut self, src: &Env) {
        let Env {
            base,
            gens,
            layout,
            nothing,
            params,
            thermal_limits,
            chronics,
            opponent: _,
            net,
            topo,
            last_or,
            last_ex,
            pf: _,
            pf_opts,
            scenario,
            scenario_cache: _,
            use_forecast,
            sim_scratch: _,
            start_row,
            t,
            max_step,
            dispatch,
            cooldown_line,
            cooldown_sub,
            timestep_overflow,
            protection,
            reward,
            obs,
            spare_obs: _,
            done,
        } = src;
        self.base.clone_from(base);
        self.gens.clone_from(gens);
        self.layout.clone_from(layout);
        self.nothing.clone_from(nothing);
        self.params.clone_from(params);
        self.thermal_limits.clone_from(thermal_limits);
        self.chronics.clone_from(chronics);
        self.net.clone_from(net);
        self.topo.clone_from(topo);
        self.last_or.clone_from(last_or);
        self.last_ex.clone_from(last_ex);
        self.pf_opts = *pf_opts;
        self.scenario.clone_from(scenario);
        self.use_forecast = *use_forecast;
        self.start_row = *start_row;
        self.t = *t;
        self.max_step = *max_step;
        self.dispatch.clone_from(dispatch);
        self.cooldown_line.clone_from(cooldown_line);
        self.cooldown_sub.clone_from(cooldown_sub);
        self.timestep_overflow.clone_from(timestep_overflow);
        self.protection.clone_from(protection);
        self.reward.clone_from(reward);
        self.obs.clone_from(obs);
        self.done = *done;
    }

    fn line_connected(&self, l: usize) -> bool {
        self.topo.branch_or[l] != Busbar::Disconnected
            && self.topo.branch_ex[l] != Busbar::Disconnected
    }

    fn remember_buses(&mut self) {
        for l in 0..self.layout.n_line {
            if self.line_connected(l) {
                self.last_or[l] = self.topo.branch_or[l];
                self.last_ex[l] = self.topo.branch_ex[l];
            }
        }
    }

    fn disconnect_line(&mut self, l: usize) {
        if self.line_connected(l) {
            self.last_or[l] = self.topo.branch_or[l];
            self.last_ex[l] = self.topo.branch_ex[l];
        }
        self.topo.branch_or[l] = Busbar::Disconnected;
        self.topo.branch_ex[l] = Busbar::Disconnected;
    }

    /// Apply the topology part of an (unambiguous, legal) action (spec §4.2).
    fn apply_topology(&mut self, a: &Action) {
        let lay = std::sync::Arc::clone(&self.layout);
        let bar = |v: i32| match v {
            1 => Busbar::One,
            2 => Busbar::Two,
            _ => Busbar::Disconnected,
        };
        let flip = |b: Busbar| match b {
            Busbar::One => Busbar::Two,
            Busbar::Two => Busbar::One,
            Busbar::Disconnected => Busbar::Disconnected,
        };
        for l in 0..lay.n_line {
            let connected = self.line_connected(l);
            let mut status = a.set_line_status[l];
            if a.change_line_status[l] {
                status = if connected { -1 } else { 1 };
            }
            let (or_v, ex_v) = (a.set_bus[lay.line_or_pos[l]], a.set_bus[lay.line_ex_pos[l]]);
            if status == -1 || or_v == -1 || ex_v == -1 {
                self.disconnect_line(l);
                continue;
            }
            if !connected && (status == 1 || or_v > 0 || ex_v > 0) {
                self.topo.branch_or[l] = if or_v > 0 { bar(or_v) } else { self.last_or[l] };
                self.topo.branch_ex[l] = if ex_v > 0 { bar(ex_v) } else { self.last_ex[l] };
                continue;
            }
            if connected {
                if or_v > 0 {
                    self.topo.branch_or[l] = bar(or_v);
                }
                if ex_v > 0 {
                    self.topo.branch_ex[l] = bar(ex_v);
                }
                if a.change_bus[lay.line_or_pos[l]] {
                    self.topo.branch_or[l] = flip(self.topo.branch_or[l]);
                }
                if a.change_bus[lay.line_ex_pos[l]] {
                    self.topo.branch_ex[l] = flip(self.topo.branch_ex[l]);
                }
            }
        }
        for (pos, el) in lay.element_at.iter().enumerate() {
            let slot = match *el {
                SubElement::Gen(g) => &mut self.topo.gens[g],
                SubElement::Load(l) => &mut self.topo.load[l],
                SubElement::Storage(k) => &mut self.topo.storage[k],
                _ => continue,
            };
            let v = a.set_bus[pos];
            if v != 0 {
                *slot = bar(v);
            } else if a.change_bus[pos] && *slot != Busbar::Disconnected {
                *slot = flip(*slot);
            }
        }
    }

    /// AC power flow with protections and cascades (spec §3.4). Returns the final solution and
    /// whether soft-overflow counters were incremented per line.
    fn run_power_flow(
        &mut self,
        reset: bool,
        disc: &mut [i32],
    ) -> Result<(Solution, Vec<bool>), String> {
        let n = self.layout.n_line;
        let mut prot = self.protection.clone();
        let mut incremented = vec![false; n];
        let mut iteration = 0;
        loop {
            // Warm start from this episode's previous solution (reset clears it, so an episode's
            // results depend on its own history only and replay bit for bit); a warm start that
            // does not converge is retried from lightsim2grid's DC start before it counts as a
            // divergence.
            let warm = AcOptions {
                init: Init::Warm,
                ..self.pf_opts
            };
            let attempt = match self.pf.solve_ac(&self.net, &self.topo, &warm) {
                Ok(s) if !s.converged => self.pf.solve_ac(&self.net, &self.topo, &self.pf_opts),
                other => other,
            };
            let solution = match attempt {
                Ok(s) if s.converged && finite_results(&s) => s,
                Ok(s) if s.converged => {
                    self.pf.recycle(s);
                    return Err("Divergence of the AC power flow: non-finite flows".into());
                }
                Ok(_) => return Err("Divergence of the AC power flow".into()),
                Err(PfError::Model(ModelError::Islanded(r))) => {
                    return Err(format!(
                        "non connected grid: buses {:?} are cut off from the slack",
                        r.buses
                    ));
                }
                Err(e) => return Err(format!("power flow failed: {e}")),
            };
            if self.params.no_overflow_disconnection {
                return Ok((solution, incremented));
            }
            let mut trip = vec![false; n];
            for l in 0..n {
                if !self.line_connected(l) {
                    continue;
                }
                let a = solution.branches[l].a_or_a;
                let tl = self.thermal_limits[l];
                if a > self.params.hard_overflow_threshold * tl {
                    trip[l] = true;
                }
                if !reset && a > self.params.soft_overflow_threshold * tl && !incremented[l] {
                    prot[l] = prot[l].saturating_add(1);
                    incremented[l] = true;
                }
                if !reset && prot[l] > self.params.nb_timestep_overflow_allowed {
                    trip[l] = true;
                }
            }
            if !trip.iter().any(|&t| t) {
                return Ok((solution, incremented));
            }
            self.pf.recycle(solution);
            for l in 0..n {
                if trip[l] {
                    self.disconnect_line(l);
                    disc[l] = iteration;
                }
            }
            iteration += 1;
        }
    }

    fn record_observation(&mut self, s: &Solution, reset: bool) {
        let n = self.layout.n_line;
        let o = &mut self.obs;
        o.step = self.t;
        refill(
            &mut o.rho,
            (0..n).map(|l| s.branches[l].a_or_a / self.thermal_limits[l]),
        );
        refill(&mut o.a_or, s.branches.iter().map(|b| b.a_or_a));
        refill(&mut o.p_or, s.branches.iter().map(|b| b.p_or_mw));
        refill(&mut o.q_or, s.branches.iter().map(|b| b.q_or_mvar));
        refill(&mut o.v_or, s.branches.iter().map(|b| b.v_or_kv));
        refill(&mut o.p_ex, s.branches.iter().map(|b| b.p_ex_mw));
        refill(&mut o.a_ex, s.branches.iter().map(|b| b.a_ex_a));
        let topo = &self.topo;
        refill(
            &mut o.line_status,
            (0..n).map(|l| {
                topo.branch_or[l] != Busbar::Disconnected
                    && topo.branch_ex[l] != Busbar::Disconnected
            }),
        );
        refill(
            &mut o.topo_vect,
            self.layout.element_at.iter().map(|el| match *el {
                SubElement::BranchOr(l) => topo.branch_or[l].to_topo(),
                SubElement::BranchEx(l) => topo.branch_ex[l].to_topo(),
                SubElement::Gen(g) => topo.gens[g].to_topo(),
                SubElement::Load(l) => topo.load[l].to_topo(),
                SubElement::Storage(k) => topo.storage[k].to_topo(),
            }),
        );
        refill(&mut o.gen_p, s.gens.iter().map(|g| g.p_mw));
        refill(&mut o.gen_q, s.gens.iter().map(|g| g.q_mvar));
        refill(&mut o.gen_v, s.gens.iter().map(|g| g.v_kv));
        refill(&mut o.load_p, self.net.loads.iter().map(|l| l.p_mw));
        refill(&mut o.load_q, self.net.loads.iter().map(|l| l.q_mvar));
        o.actual_dispatch.clone_from(&self.dispatch.actual);
        o.target_dispatch.clone_from(&self.dispatch.target);
        if !reset {
            o.timestep_overflow.clone_from(&self.timestep_overflow);
            o.time_before_cooldown_line.clone_from(&self.cooldown_line);
        }
        o.time_before_cooldown_sub.clone_from(&self.cooldown_sub);
        let row = self.start_row + self.t;
        let ahead = self
            .scenario
            .as_ref()
            .and_then(|sc| sc.maintenance_ahead.as_ref())
            .and_then(|a| a.get(row));
        refill(
            &mut o.time_next_maintenance,
            (0..n).map(|l| ahead.and_then(|a| a[l]).map_or(-1, |(d, _)| d as i32)),
        );
        refill(
            &mut o.duration_next_maintenance,
            (0..n).map(|l| ahead.and_then(|a| a[l]).map_or(0, |(_, len)| len as i32)),
        );
    }

    /// Remaining steps of a maintenance/hazard that is on at `row` for line `l`.
    fn outage_remaining(flags: &[Vec<bool>], row: usize, l: usize) -> usize {
        flags[row..].iter().take_while(|r| r[l]).count()
    }

    /// Advance one step with the agent's action (grid2op's `env.step`, spec §3.2).
    pub fn step(&mut self, action: &Action) -> Result<StepResult, EnvError> {
        self.step_with(action, None)
    }

    /// `step` with a chooser for the adversary's target (the learned adversary), given the
    /// attackable connected lines.
    pub fn step_with(
        &mut self,
        action: &Action,
        chooser: super::opponent::Chooser<'_>,
    ) -> Result<StepResult, EnvError> {
        if self.done {
            return Err(EnvError::Usage("the episode is over: call reset".into()));
        }
        if action.set_bus.len() != self.layout.dim_topo
            || action.change_bus.len() != self.layout.dim_topo
            || action.set_line_status.len() != self.layout.n_line
            || action.change_line_status.len() != self.layout.n_line
            || action.redispatch.len() != self.layout.n_gen
        {
            return Err(EnvError::Usage(
                "action vectors do not match the grid's sizes".into(),
            ));
        }
        let n = self.layout.n_line;
        let mut info = StepInfo {
            disc_lines: vec![-1; n],
            ..Default::default()
        };
        let nothing = std::sync::Arc::clone(&self.nothing);
        let nothing: &Action = &nothing;
        let mut act = action;
        // An empty action is unambiguous, affects nothing and changes no topology: its checks
        // are skipped (the same outcome, without scanning every element).
        let empty = action.is_do_nothing();
        if !empty && let Err(e) = action.check_ambiguous(&self.layout, &self.gens) {
            info.is_ambiguous = true;
            info.exception.push(format!("AmbiguousAction: {e}"));
            act = nothing;
        }
        let connected_before: Vec<bool> = (0..n).map(|l| self.line_connected(l)).collect();
        let (lines, subs) = if empty {
            (vec![], vec![])
        } else {
            act.affected(&self.layout, &connected_before)
        };
        if !info.is_ambiguous {
            let why = if lines.len() > self.params.max_line_status_changed {
                Some(format!(
                    "{} lines affected (max {})",
                    lines.len(),
                    self.params.max_line_status_changed
                ))
            } else if subs.len() > self.params.max_sub_changed {
                Some(format!(
                    "{} substations affected (max {})",
                    subs.len(),
                    self.params.max_sub_changed
                ))
            } else if let Some(&l) = lines.iter().find(|&&l| self.cooldown_line[l] > 0) {
                Some(format!(
                    "line {l} is in cooldown for {} steps",
                    self.cooldown_line[l]
                ))
            } else {
                subs.iter().find(|&&s| self.cooldown_sub[s] > 0).map(|&s| {
                    format!(
                        "substation {s} is in cooldown for {} steps",
                        self.cooldown_sub[s]
                    )
                })
            };
            if let Some(why) = why {
                info.is_illegal = true;
                info.exception.push(format!("IllegalAction: {why}"));
                act = nothing;
            }
        }
        let (lines, subs) = if std::ptr::eq(act, nothing) {
            (vec![], vec![])
        } else {
            (lines, subs)
        };

        self.t += 1;
        let row = self.start_row + self.t;
        let scenario = self.scenario.clone();
        let new_p: &[f64] = scenario
            .as_deref()
            .map(|sc| Self::row_injections(sc, self.use_forecast, row).2)
            .unwrap_or_default();

        // Redispatch.
        let mut game_over: Option<String> = None;
        if act.redispatch.iter().any(|&d| d != 0.0)
            && let DispatchOutcome::InvalidTarget(msg) =
                self.dispatch.apply_action(&act.redispatch, &self.gens)
        {
            info.failed_redispatching = true;
            info.exception.push(format!("InvalidRedispatching: {msg}"));
            act = nothing;
        }
        let (lines, subs) = if std::ptr::eq(act, nothing) {
            (vec![], vec![])
        } else {
            (lines, subs)
        };
        if let DispatchOutcome::Infeasible(msg) = self.dispatch.balance(new_p, &self.gens) {
            game_over = Some(format!("ImpossibleRedispatching: {msg}"));
        }
        self.set_injections(row);

        // Agent topology, then the environment's outages, then the adversary (which wins).
        if !empty && !std::ptr::eq(act, nothing) {
            self.apply_topology(act);
        }
        let mut outage_cooldown = vec![0i32; n];
        if let Some(sc) = self.scenario.as_ref() {
            for flags in [&sc.maintenance, &sc.hazards].into_iter().flatten() {
                for l in 0..n {
                    if flags[row][l] {
                        let remaining = Self::outage_remaining(flags, row, l) as i32;
                        outage_cooldown[l] = outage_cooldown[l].max(remaining);
                    }
                }
            }
        }
        for l in 0..n {
            if outage_cooldown[l] > 0 {
                self.disconnect_line(l);
            }
        }
        let mut attack: Option<Attack> = None;
        if let Some(o) = self.opponent.as_mut() {
            attack = o.step_observed(self.t, &connected_before, &self.obs.rho, chooser);
        }
        if let Some(a) = attack {
            self.cooldown_line[a.line] = self.cooldown_line[a.line].max(a.remaining as i32);
            self.disconnect_line(a.line);
            info.opponent_attack_line = Some(a.line);
            info.opponent_attack_duration = a.remaining;
            info.opponent_attack_started = a.started;
        }
        if game_over.is_none()
            && (self.topo.gens.contains(&Busbar::Disconnected)
                || self.topo.load.contains(&Busbar::Disconnected))
        {
            game_over = Some("At least one load or generator is disconnected".into());
        }

        let mut solution = None;
        if game_over.is_none() {
            let mut disc = vec![-1; n];
            match self.run_power_flow(false, &mut disc) {
                Ok((s, _)) => solution = Some(s),
                Err(e) => game_over = Some(e),
            }
            info.disc_lines = disc;
        }
        let done_by_time = self.t >= self.max_step;
        let Some(solution) = solution else {
            self.done = true;
            info.exception.push(game_over.unwrap_or_default());
            return Ok(StepResult {
                obs: None,
                reward: self.reward.reward_min,
                reward_l2rpn: 0.0,
                score: 0.0,
                done: true,
                info,
            });
        };

        // Bookkeeping after a converged step (spec §3.5).
        for l in 0..n {
            if self.cooldown_line[l] > 0 {
                self.cooldown_line[l] -= 1;
            }
            if info.disc_lines[l] >= 0 {
                self.cooldown_line[l] = self.params.nb_timestep_reconnection;
            }
            self.cooldown_line[l] = self.cooldown_line[l].max(outage_cooldown[l]);
        }
        for l in 0..n {
            let a = solution.branches[l].a_or_a;
            let tl = self.thermal_limits[l];
            self.timestep_overflow[l] = if a > tl {
                self.timestep_overflow[l].saturating_add(1)
            } else {
                0
            };
            self.protection[l] = if a > self.params.soft_overflow_threshold * tl {
                self.protection[l].saturating_add(1)
            } else {
                0
            };
        }
        for &l in &lines {
            self.cooldown_line[l] =
                self.cooldown_line[l].max(self.params.nb_timestep_cooldown_line);
        }
        for c in self.cooldown_sub.iter_mut() {
            if *c > 0 {
                *c -= 1;
            }
        }
        for &s in &subs {
            self.cooldown_sub[s] = self.params.nb_timestep_cooldown_sub;
        }
        self.remember_buses();
        self.record_observation(&solution, false);
        self.pf.recycle(solution);
        self.done = done_by_time;

        let illegal = info.is_illegal || info.is_ambiguous || info.failed_redispatching;
        let facts = StepFacts {
            done: self.done,
            error: false,
            illegal_or_ambiguous: illegal,
            gen_p: &self.obs.gen_p,
            load_p: &self.obs.load_p,
            actual_dispatch: &self.obs.actual_dispatch,
            a_or: &self.obs.a_or,
            rho: &self.obs.rho,
            line_connected: &self.obs.line_status,
            thermal_limits: &self.thermal_limits,
        };
        Ok(StepResult {
            reward: self.reward.compute(&facts),
            reward_l2rpn: reward::l2rpn_reward(&facts),
            score: reward::step_score(&facts),
            done: self.done,
            obs: Some(self.observation_copy()),
            info,
        })
    }

    /// A copy of the current observation, in the allocations of a recycled one if there is one.
    fn observation_copy(&mut self) -> Observation {
        match self.spare_obs.take() {
            Some(mut spare) => {
                spare.clone_from(&self.obs);
                spare
            }
            None => self.obs.clone(),
        }
    }

    /// Hand a step's (or a simulation's) result back once it is no longer needed: the next
    /// results reuse its observation's allocations instead of allocating ~20 vectors. Optional;
    /// results that are simply dropped cost only those allocations.
    pub fn recycle(&mut self, result: StepResult) {
        let Some(obs) = result.obs else {
            return;
        };
        if self.spare_obs.is_none() {
            self.spare_obs = Some(obs);
        } else if let Some(sim) = self.sim_scratch.0.as_mut()
            && sim.spare_obs.is_none()
        {
            sim.spare_obs = Some(obs);
        }
    }
}

/// Whether every flow, current, voltage and generator output the observation takes from `s` is
/// finite (every grid2op dataset has its voltage bases, so a NaN here is a failed solve).
fn finite_results(s: &Solution) -> bool {
    s.branches.iter().all(|b| {
        [
            b.p_or_mw,
            b.q_or_mvar,
            b.a_or_a,
            b.v_or_kv,
            b.p_ex_mw,
            b.a_ex_a,
        ]
        .iter()
        .all(|x| x.is_finite())
    }) && s
        .gens
        .iter()
        .all(|g| g.p_mw.is_finite() && g.q_mvar.is_finite() && g.v_kv.is_finite())
}

/// Overwrite `v` with `items`, keeping its allocation (observations are refilled every step).
fn refill<T>(v: &mut Vec<T>, items: impl Iterator<Item = T>) {
    v.clear();
    v.extend(items);
}
