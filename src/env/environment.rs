//! The L2RPN environment: grid2op's step loop on top of the power flow (spec §3): ambiguity and
//! legality, redispatch, maintenance and hazards, adversary attacks, the AC power flow with soft
//! and hard overflow protections and cascades, cooldowns and counters, game-over conditions,
//! rewards and the observation. This file holds the state, its construction and `reset`; the step
//! loop is in `step`, `simulate` in `simulate`.

use super::action::Action;
use super::dispatch_split::SolvedSplits;
use super::layout::TopoLayout;
use super::opponent::{Attack, Opponent};
use super::redispatch::DispatchState;
use super::reward::DatasetReward;
use super::scenario::Scenario;
use crate::grid::grid2op::{Dataset, GenCharacteristics};
use crate::grid::storage_charac::StorageCharacteristics;
use crate::grid::{Busbar, GridError, Network, SubElement, Topology};
use crate::powerflow::{AcOptions, Init, PowerFlow};

mod simulate;
mod step;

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
    /// Energy in each storage unit (MWh); empty on grids without storage, as the next two.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub storage_charge: Vec<f64>,
    /// Power each storage unit absorbed this step (MW, + = charging).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub storage_power: Vec<f64>,
    /// Curtailment limit per generator (ratio of Pmax, 1 = none); empty on grids without
    /// renewable generators.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub curtailment_limit: Vec<f64>,
    /// MW the curtailment removed from each generator this step (grid2op's `curtailment_mw`:
    /// the chronic's P before the limit minus after it; 0 where none is in force).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub curtailment_mw: Vec<f64>,
    /// Each generator's P minus its setpoint (grid2op's `gen_p_delta`: the slack's share of
    /// the losses).
    pub gen_p_delta: Vec<f64>,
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
    storage_charge,
    storage_power,
    curtailment_limit,
    curtailment_mw,
    gen_p_delta,
});

#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct StepInfo {
    pub is_illegal: bool,
    pub is_ambiguous: bool,
    pub failed_redispatching: bool,
    pub exception: Vec<String>,
    /// Per line: −1 if not tripped this step, else the cascade iteration at which it tripped.
    pub disc_lines: Vec<i32>,
    /// The first of `opponent_attacks`' lines, its duration and whether it began this step.
    pub opponent_attack_line: Option<usize>,
    pub opponent_attack_duration: usize,
    /// The attack in force began this step (rather than continuing).
    pub opponent_attack_started: bool,
    /// Every line attacked this step (several only with the multi-area opponent).
    pub opponent_attacks: Vec<Attack>,
    /// MW between this step's generator balancing and infeasibility
    /// (`DispatchState::ramp_slack_mw`); None when there was nothing to balance.
    pub ramp_slack_mw: Option<f64>,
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
    /// The storage units' characteristics, in the network's order.
    pub storage: Vec<StorageCharacteristics>,
    /// Shared so the step loop can hold it while mutating the state.
    pub layout: std::sync::Arc<TopoLayout>,
    nothing: std::sync::Arc<Action>,
    pub params: Parameters,
    /// Whether the line and substation maxima apply to the whole grid or per area.
    pub rules: super::rules::GameRules,
    /// Forecast rows per chronic row in this dataset's chronics (`h_forecast`'s length).
    forecast_horizons: usize,
    /// Whether each reset draws the scenario's maintenance (`grid::generated_maintenance`).
    draws_maintenance: bool,
    /// A maintenance schedule the next reset uses instead of drawing one (replaying grid2op's).
    maintenance_replay: Option<Vec<Vec<bool>>>,
    pub thermal_limits: Vec<f64>,
    pub chronics: Vec<std::path::PathBuf>,
    pub opponent: Option<Opponent>,
    /// A line tripped in the same step after the agent's action whenever the line is connected
    /// before or after that action, as an adversary's attack would trip it, one in force
    /// included (`simulate_with_outage` sets it on its scratch copy; the live environment has
    /// none).
    forced_outage: Option<usize>,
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
    /// The last redispatch splits solved (`DispatchState::balance`), kept by each environment
    /// (a simulation's scratch copy keeps its own across the simulations of a decision).
    solved_splits: SolvedSplits,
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
        let rules = match crate::grid::dataset_features::rule_areas(&dataset.dir)? {
            Some(areas) => {
                let line_or_sub: Vec<usize> = (0..n_line)
                    .map(|l| layout.sub_of_pos[layout.line_or_pos[l]])
                    .collect();
                super::rules::GameRules::by_area(&areas, layout.n_sub, &line_or_sub).map_err(
                    |e| {
                        EnvError::Usage(format!(
                            "{}: config.py gamerules_class RulesByArea: {e}",
                            dataset.dir.display()
                        ))
                    },
                )?
            }
            None => super::rules::GameRules::WholeGrid,
        };
        let forecast_horizons = crate::grid::dataset_features::forecast_horizons(&dataset.dir)?;
        let draws_maintenance = crate::grid::dataset_features::draws_maintenance(&dataset.dir)?;
        Ok(Env {
            rules,
            forecast_horizons,
            draws_maintenance,
            maintenance_replay: None,
            net: dataset.network.clone(),
            topo: dataset.network.initial_topology.clone(),
            last_or: vec![Busbar::One; n_line],
            last_ex: vec![Busbar::One; n_line],
            base: dataset.network,
            gens: dataset.gen_characteristics,
            dispatch: DispatchState::new(n_gen, &dataset.storage_characteristics),
            storage: dataset.storage_characteristics,
            chronics: dataset.chronics,
            opponent: None,
            forced_outage: None,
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
            cooldown_line: vec![0; n_line],
            cooldown_sub: vec![0; layout.n_sub],
            timestep_overflow: vec![0; n_line],
            protection: vec![0; n_line],
            reward,
            obs: Observation::default(),
            spare_obs: None,
            solved_splits: SolvedSplits::default(),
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
    /// Which generators count as redispatched (grid2op's `_already_modified_gen`, which the
    /// observation does not carry): weighed by the balancing, and a new redispatch adds to their
    /// target.
    pub fn already_modified_gen(&self) -> &[bool] {
        &self.dispatch.already_modified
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
        let horizons = self.forecast_horizons;
        Ok(Some(Box::new(move || {
            Ok(std::sync::Arc::new(Scenario::load_with_horizons(
                &dir, &net, horizons,
            )?))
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

    /// The scenario of the current episode (with its drawn maintenance), if one was reset.
    pub fn scenario(&self) -> Option<&Scenario> {
        self.scenario.as_deref()
    }

    /// Use this `[row][line]` maintenance schedule (true = out) at the next reset instead of
    /// drawing one (datasets whose chronics class draws maintenance: replaying grid2op's).
    pub fn replay_maintenance(&mut self, flags: Vec<Vec<bool>>) {
        self.maintenance_replay = Some(flags);
    }

    /// This episode's maintenance, drawn from the scenario's `maintenance_meta.json` with the
    /// episode's seed (or the replayed schedule), in place of the current scenario's.
    fn draw_maintenance(&mut self, dir: &std::path::Path, seed: u64) -> Result<(), EnvError> {
        let Some(current) = self.scenario.as_ref() else {
            return Ok(());
        };
        let (rows, n_line) = (current.rows(), self.layout.n_line);
        let flags = match self.maintenance_replay.take() {
            Some(flags) => {
                if flags.len() != rows || flags.iter().any(|r| r.len() != n_line) {
                    return Err(EnvError::Usage(format!(
                        "replayed maintenance must be {rows} rows of {n_line} lines"
                    )));
                }
                flags
            }
            None => {
                const MAINTENANCE_STREAM: u64 = 0x6d61_696e_7465_6e61;
                let mut rng = super::opponent::Rng::new(seed ^ MAINTENANCE_STREAM);
                let mut uniform = || (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64;
                let names: Vec<String> =
                    self.base.branches.iter().map(|b| b.name.clone()).collect();
                crate::grid::generated_maintenance::draw(dir, &names, rows, &mut uniform)?
            }
        };
        let any = flags.iter().any(|r| r.contains(&true));
        if !any && current.maintenance.is_none() {
            return Ok(());
        }
        let mut scenario = Scenario::clone(current);
        scenario.maintenance_ahead = any.then(|| Scenario::maintenance_ahead(&flags));
        scenario.maintenance = any.then_some(flags);
        self.scenario = Some(std::sync::Arc::new(scenario));
        Ok(())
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
                None => std::sync::Arc::new(Scenario::load_with_horizons(
                    &dir,
                    &self.base,
                    self.forecast_horizons,
                )?),
            };
            // Most recently used last; a few scenarios stay in memory for agents that cycle.
            self.remember_scenario(std::sync::Arc::clone(&scenario));
            self.scenario = Some(scenario);
        }
        if self.draws_maintenance {
            self.draw_maintenance(&dir, seed)?;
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
        self.dispatch = DispatchState::new(self.layout.n_gen, &self.storage);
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
    /// current step is taken as `gen_p − gen_p_delta − actual_dispatch` (the setpoint without the
    /// redispatch, after the curtailment in force; `gen_p_delta` 0 when not given); the
    /// storage units' charge and power, the curtailment limits and the MW they removed come from
    /// `obs` where it carries them (the next step's balancing measures its changes from them;
    /// persistence keeps the P before curtailment). No maintenance or hazard is known.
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
        // The chronic P after the curtailment in force (the observed step's setpoints without
        // the redispatch), and before it: what persists when no forecast is given.
        let losses = |g: usize| obs.gen_p_delta.get(g).copied().unwrap_or(0.0);
        if !obs.gen_p_delta.is_empty() {
            check("gen_p_delta", obs.gen_p_delta.len(), lay.n_gen)?;
        }
        let chronic_p: Vec<f64> = (0..lay.n_gen)
            .map(|g| obs.gen_p[g] - losses(g) - obs.actual_dispatch[g])
            .collect();
        let measured_curtailment =
            obs.curtailment_limit.len() == lay.n_gen && obs.curtailment_mw.len() == lay.n_gen;
        let before_curtailment: Vec<f64> = if measured_curtailment {
            chronic_p
                .iter()
                .zip(&obs.curtailment_mw)
                .map(|(p, c)| p + c)
                .collect()
        } else {
            chronic_p.clone()
        };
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
                before_curtailment,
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
        self.dispatch = DispatchState::new(lay.n_gen, &self.storage);
        if obs.storage_charge.len() == self.storage.len()
            && obs.storage_power.len() == self.storage.len()
        {
            self.dispatch
                .restore_storage(&obs.storage_charge, &obs.storage_power);
        }
        if obs.curtailment_limit.len() == lay.n_gen {
            self.dispatch
                .restore_curtailment(&obs.curtailment_limit, &obs.curtailment_mw);
        }
        self.dispatch
            .restore_redispatch(&obs.target_dispatch, &obs.actual_dispatch);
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

    /// Set loads, generator setpoints (chronic P under its curtailment limit + actual dispatch),
    /// voltages from row `row`, and the storage units' power of this step.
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
        for (s, &p) in self
            .net
            .storages
            .iter_mut()
            .zip(&self.dispatch.storage_power)
        {
            s.p_mw = p;
        }
        for (i, g) in self.net.gens.iter_mut().enumerate() {
            g.p_mw = self.dispatch.curtailed_p(i, pp[i], &self.gens) + self.dispatch.actual[i];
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
}

/// Overwrite `v` with `items`, keeping its allocation (observations are refilled every step).
fn refill<T>(v: &mut Vec<T>, items: impl Iterator<Item = T>) {
    v.clear();
    v.extend(items);
}
