//! `Env::simulate`: grid2op's `obs.simulate`, one step of the same rules on a scratch copy of the
//! environment (forecast injections, an optional outage in place of the adversary).

use super::{Env, EnvError, StepResult};
use crate::env::action::Action;

impl Env {
    /// Predict the next step for `action` without advancing (grid2op's `obs.simulate`, spec §5.2):
    /// the same rules from the current state, the forecast injections, no adversary.
    pub fn simulate(&mut self, action: &Action) -> Result<StepResult, EnvError> {
        self.simulate_with_outage(action, None)
    }

    /// `simulate`, with `outage` tripped in the same step as an adversary's attack would be:
    /// after the agent's action, outside its legality checks. The line is tripped if it is
    /// connected now or if the action reconnects it: the worst case over the attacks that can
    /// follow the action, which includes an attack in force going on whatever the agent does
    /// (grid2op's multi-area opponent re-applies its attacks at every step, with a status
    /// cooldown of one step, so an action may legally reconnect an attacked line) and a fresh
    /// attack on a line the action brings back (after an overflow trip or maintenance).
    pub fn simulate_with_outage(
        &mut self,
        action: &Action,
        outage: Option<usize>,
    ) -> Result<StepResult, EnvError> {
        let slot = self.sim_scratch.0.take();
        let mut sim = self.scratch_of(slot);
        sim.opponent = None;
        sim.forced_outage = outage;
        let result = sim.step(action);
        self.sim_scratch.0 = Some(sim);
        result
    }

    /// One step of a look-ahead (the planner's beam): `into` (a scratch environment, made on
    /// first use and reused after) takes this state, the live one or an earlier look-ahead
    /// step's, and steps `action` on it as `simulate` does: the same rules, the forecast
    /// injections, no adversary (a line under attack stays out for its status cooldown). A row
    /// past the scenario's end repeats its last one: from a live state (`restore_live`) the
    /// telemetry's one-step forecast is held for the steps after the first.
    pub fn lookahead_step(
        &self,
        into: &mut Option<Box<Env>>,
        action: &Action,
    ) -> Result<StepResult, EnvError> {
        let slot = into.take();
        let sim = into.insert(self.scratch_of(slot));
        sim.opponent = None;
        sim.forced_outage = None;
        let next_row = sim.start_row + sim.t + 1;
        if let Some(sc) = sim.scenario.as_mut()
            && next_row >= sc.rows()
        {
            std::sync::Arc::make_mut(sc).hold_last_row(next_row + 1);
        }
        sim.step(action)
    }

    /// `slot` (or a new clone) holding this state, ready to step as `simulate` does: forecast
    /// injections, no step limit, the power flow started from this state's own solution (a DC
    /// start if it has none: another candidate's solution can lead Newton to a different,
    /// spurious solution).
    fn scratch_of(&self, slot: Option<Box<Env>>) -> Box<Env> {
        let mut sim = match slot {
            Some(mut sim) => {
                sim.copy_state_from(self);
                sim
            }
            None => Box::new(self.clone()),
        };
        sim.use_forecast = true;
        sim.max_step = usize::MAX;
        sim.pf.warm_start_from(&self.pf);
        sim
    }

    /// Copies the whole state of `src` into `self`, reusing `self`'s allocations. The opponent,
    /// the power-flow engine and the scenario cache stay `self`'s own.
    fn copy_state_from(&mut self, src: &Env) {
        let Env {
            base,
            gens,
            storage,
            layout,
            nothing,
            params,
            rules,
            forecast_horizons,
            draws_maintenance,
            maintenance_replay: _,
            thermal_limits,
            chronics,
            opponent: _,
            forced_outage: _,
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
            solved_splits: _,
            done,
        } = src;
        self.base.clone_from(base);
        self.gens.clone_from(gens);
        self.storage.clone_from(storage);
        self.layout.clone_from(layout);
        self.nothing.clone_from(nothing);
        self.params.clone_from(params);
        self.rules.clone_from(rules);
        self.forecast_horizons = *forecast_horizons;
        self.draws_maintenance = *draws_maintenance;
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
}
