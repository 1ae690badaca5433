//! `Env::step`: grid2op's step loop (spec §3.2), in its phases: ambiguity and legality
//! (`screen_action`), storage, curtailment and redispatch (`apply_injections`), the agent's
//! topology, maintenance and hazards, the adversary (`apply_topology_and_outages`), the AC power
//! flow with its protections and cascades (`run_power_flow`), the bookkeeping after a converged
//! step (`update_after_converged_step`), the observation and the rewards (`step_result`).

use super::{Env, EnvError, Observation, StepInfo, StepResult, refill};
use crate::env::action::Action;
use crate::env::opponent::Attack;
use crate::env::redispatch::DispatchOutcome;
use crate::env::reward::{self, StepFacts};
use crate::grid::{Busbar, SubElement};
use crate::powerflow::{AcOptions, Init, ModelError, PfError, Solution};

impl Env {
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
    pub(super) fn run_power_flow(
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

    pub(super) fn record_observation(&mut self, s: &Solution, reset: bool) {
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
        refill(
            &mut o.gen_p_delta,
            s.gens
                .iter()
                .zip(&self.net.gens)
                .map(|(r, g)| r.p_mw - g.p_mw),
        );
        refill(&mut o.gen_q, s.gens.iter().map(|g| g.q_mvar));
        refill(&mut o.gen_v, s.gens.iter().map(|g| g.v_kv));
        refill(&mut o.load_p, self.net.loads.iter().map(|l| l.p_mw));
        refill(&mut o.load_q, self.net.loads.iter().map(|l| l.q_mvar));
        o.actual_dispatch.clone_from(&self.dispatch.actual);
        o.storage_charge.clone_from(&self.dispatch.storage_charge);
        o.storage_power.clone_from(&self.dispatch.storage_power);
        o.curtailment_limit.clone_from(&self.dispatch.curtail_limit);
        o.curtailment_mw.clone_from(&self.dispatch.curtailed_mw);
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

    /// grid2op's `PreventDiscoStorageModif`: an action may not set the power of a storage unit
    /// that is disconnected unless it also reconnects it (set or change of its bus).
    fn storage_power_on_disconnected_unit(&self, a: &Action) -> Option<String> {
        (0..self.storage.len()).find_map(|k| {
            let pos = self.layout.storage_pos[k];
            let p = a.set_storage[k];
            let acts = p.is_finite() && p.abs() >= 1e-7;
            (acts
                && self.topo.storage[k] == Busbar::Disconnected
                && a.set_bus[pos] <= 0
                && !a.change_bus[pos])
                .then(|| format!("set_storage on storage unit {k}, which is disconnected"))
        })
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
        chooser: crate::env::opponent::Chooser<'_>,
    ) -> Result<StepResult, EnvError> {
        if self.done {
            return Err(EnvError::Usage("the episode is over: call reset".into()));
        }
        if action.set_bus.len() != self.layout.dim_topo
            || action.change_bus.len() != self.layout.dim_topo
            || action.set_line_status.len() != self.layout.n_line
            || action.change_line_status.len() != self.layout.n_line
            || action.redispatch.len() != self.layout.n_gen
            || action.set_storage.len() != self.storage.len()
            || action.curtail.len() != self.layout.n_gen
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
        let connected_before: Vec<bool> = (0..n).map(|l| self.line_connected(l)).collect();
        let screened = self.screen_action(action, nothing, &connected_before, &mut info);

        self.t += 1;
        let row = self.start_row + self.t;
        let (screened, mut game_over) = self.apply_injections(screened, row, &mut info);
        let outage_cooldown = self.apply_topology_and_outages(
            &screened,
            nothing,
            row,
            &connected_before,
            chooser,
            &mut info,
        );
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

        self.update_after_converged_step(&solution, &info, &outage_cooldown, &screened);
        self.record_observation(&solution, false);
        self.pf.recycle(solution);
        self.done = done_by_time;
        Ok(self.step_result(info))
    }

    /// Ambiguity, then legality (spec §4.3–4.4): the action in force (`nothing` when refused)
    /// and the lines and substations it affects.
    fn screen_action<'a>(
        &self,
        action: &'a Action,
        nothing: &'a Action,
        connected_before: &[bool],
        info: &mut StepInfo,
    ) -> Screened<'a> {
        let mut act = action;
        // An empty action is unambiguous, affects nothing and changes no topology: its checks
        // are skipped (the same outcome, without scanning every element).
        let empty = action.is_do_nothing();
        if !empty && let Err(e) = action.check_ambiguous(&self.layout, &self.gens, &self.storage) {
            info.is_ambiguous = true;
            info.exception.push(format!("AmbiguousAction: {e}"));
            act = nothing;
        }
        let (lines, subs) = if empty {
            (vec![], vec![])
        } else {
            act.affected(&self.layout, connected_before)
        };
        if !info.is_ambiguous {
            let why = if let Some(why) = self.rules.too_many(&lines, &subs, &self.params) {
                Some(why)
            } else if let Some(&l) = lines.iter().find(|&&l| self.cooldown_line[l] > 0) {
                Some(format!(
                    "line {l} is in cooldown for {} steps",
                    self.cooldown_line[l]
                ))
            } else if let Some(&s) = subs.iter().find(|&&s| self.cooldown_sub[s] > 0) {
                Some(format!(
                    "substation {s} is in cooldown for {} steps",
                    self.cooldown_sub[s]
                ))
            } else {
                self.storage_power_on_disconnected_unit(act)
            };
            if let Some(why) = why {
                info.is_illegal = true;
                info.exception.push(format!("IllegalAction: {why}"));
                act = nothing;
            }
        }
        Screened::new(act, nothing, lines, subs, empty)
    }

    /// Storage units, curtailment and redispatch of row `row` (before the redispatch, as
    /// grid2op: an invalid redispatch cancels the storage action but keeps the curtailment and
    /// the topology, and sets no cooldown), then the network's injections. Returns the action in
    /// force and an infeasible balance.
    fn apply_injections<'a>(
        &mut self,
        screened: Screened<'a>,
        row: usize,
        info: &mut StepInfo,
    ) -> (Screened<'a>, Option<String>) {
        let mut screened = screened;
        let act = screened.act;
        let scenario = self.scenario.clone();
        let new_p: &[f64] = scenario
            .as_deref()
            .map(|sc| Self::row_injections(sc, self.use_forecast, row).2)
            .unwrap_or_default();
        if !self.storage.is_empty() {
            self.dispatch.apply_storage(&act.set_storage, &self.storage);
        }
        let curtailed = self
            .dispatch
            .apply_curtailment(&act.curtail, new_p, &self.gens);
        let new_p = curtailed.as_deref().unwrap_or(new_p);

        let mut game_over: Option<String> = None;
        if act.redispatch.iter().any(|&d| d != 0.0)
            && let DispatchOutcome::InvalidTarget(msg) =
                self.dispatch
                    .apply_action(&act.redispatch, &self.gens, &self.storage)
        {
            info.failed_redispatching = true;
            info.exception.push(format!("InvalidRedispatching: {msg}"));
            // grid2op has already added the action's topology and line status to the backend
            // action (`_aux_update_backend_action`, before `_aux_apply_redisp`): they are
            // applied, but the do-nothing that replaces the action sets no cooldown.
            screened.lines.clear();
            screened.subs.clear();
        }
        if let DispatchOutcome::Infeasible(msg) =
            self.dispatch
                .balance(new_p, &self.gens, &mut self.solved_splits)
        {
            game_over = Some(format!("ImpossibleRedispatching: {msg}"));
        }
        info.ramp_slack_mw = self.dispatch.ramp_slack_mw;
        self.set_injections(row);
        (screened, game_over)
    }

    /// The agent's topology, then the environment's outages of row `row`, then the adversary
    /// (which wins). Returns the outages' cooldown per line.
    fn apply_topology_and_outages(
        &mut self,
        screened: &Screened<'_>,
        nothing: &Action,
        row: usize,
        connected_before: &[bool],
        chooser: crate::env::opponent::Chooser<'_>,
        info: &mut StepInfo,
    ) -> Vec<i32> {
        let n = self.layout.n_line;
        if !screened.empty && !std::ptr::eq(screened.act, nothing) {
            self.apply_topology(screened.act);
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
        let mut attacks: Vec<Attack> = match self.opponent.as_mut() {
            Some(o) => o.step_attacks(self.t, connected_before, &self.obs.rho, chooser),
            None => Vec::new(),
        };
        if let Some(line) = self.forced_outage
            && line < n
            && (connected_before[line] || self.line_connected(line))
        {
            attacks.push(Attack {
                line,
                remaining: 1,
                holds_for: 1,
                started: true,
            });
        }
        for a in &attacks {
            self.cooldown_line[a.line] = self.cooldown_line[a.line].max(a.remaining as i32);
            self.disconnect_line(a.line);
        }
        if let Some(a) = attacks.first() {
            info.opponent_attack_line = Some(a.line);
            info.opponent_attack_duration = a.remaining;
            info.opponent_attack_started = attacks.iter().any(|a| a.started);
        }
        info.opponent_attacks = attacks;
        outage_cooldown
    }

    /// Bookkeeping after a converged step (spec §3.5): line cooldowns, overflow and protection
    /// counters, substation cooldowns, the remembered buses.
    fn update_after_converged_step(
        &mut self,
        solution: &Solution,
        info: &StepInfo,
        outage_cooldown: &[i32],
        screened: &Screened<'_>,
    ) {
        let n = self.layout.n_line;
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
        for &l in &screened.lines {
            self.cooldown_line[l] =
                self.cooldown_line[l].max(self.params.nb_timestep_cooldown_line);
        }
        for c in self.cooldown_sub.iter_mut() {
            if *c > 0 {
                *c -= 1;
            }
        }
        for &s in &screened.subs {
            self.cooldown_sub[s] = self.params.nb_timestep_cooldown_sub;
        }
        self.remember_buses();
    }

    /// The rewards and the observation of a converged step.
    fn step_result(&mut self, info: StepInfo) -> StepResult {
        let illegal = info.is_illegal || info.is_ambiguous || info.failed_redispatching;
        let facts = StepFacts {
            done: self.done,
            error: false,
            illegal_or_ambiguous: illegal,
            gen_p: &self.obs.gen_p,
            load_p: &self.obs.load_p,
            actual_dispatch: &self.obs.actual_dispatch,
            storage_power: &self.obs.storage_power,
            a_or: &self.obs.a_or,
            rho: &self.obs.rho,
            line_connected: &self.obs.line_status,
            thermal_limits: &self.thermal_limits,
        };
        let (reward, reward_l2rpn, score) = (
            self.reward.compute(&facts),
            reward::l2rpn_reward(&facts),
            reward::step_score(&facts),
        );
        StepResult {
            reward,
            reward_l2rpn,
            score,
            done: self.done,
            obs: Some(self.observation_copy()),
            info,
        }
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

/// The action in force after the checks (the agent's, or `nothing` when refused) and the lines
/// and substations it affects (none when refused).
struct Screened<'a> {
    act: &'a Action,
    lines: Vec<usize>,
    subs: Vec<usize>,
    /// The agent's action was empty.
    empty: bool,
}

impl<'a> Screened<'a> {
    fn new(
        act: &'a Action,
        nothing: &Action,
        lines: Vec<usize>,
        subs: Vec<usize>,
        empty: bool,
    ) -> Screened<'a> {
        let (lines, subs) = if std::ptr::eq(act, nothing) {
            (vec![], vec![])
        } else {
            (lines, subs)
        };
        Screened {
            act,
            lines,
            subs,
            empty,
        }
    }
}
