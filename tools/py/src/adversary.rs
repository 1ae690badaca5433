//! The learned adversary's training environment for any protagonist model, history (GTrXL)
//! models included. `gridsentry::policy::adversary_env::AdversaryEnv` runs feed-forward
//! protagonists only; this is the same game (paper §3.2: the adversary decides at the attack
//! times of the periodic schedule, one attackable line or none, and is rewarded with minus the
//! protagonist's score until its next decision, plus a bonus on a game over) with the protagonist
//! run through the daemon's own `policy::agent::ModelPolicy` (its history ring reset at every
//! episode start, one entry appended per step) and its greedy legal action taken as the daemon
//! takes it (highest logit among the legal table entries, lowest index first on ties).
//! `tests/test_bindings.py` checks that on a feed-forward protagonist both give the same episodes.

use std::path::Path;

use gridsentry::env::Env;
use gridsentry::env::action_table::{ActionTable, CompiledTable};
use gridsentry::env::encoding::{ObsSpec, spec_for};
use gridsentry::env::opponent::{Opponent, Policy, Schedule};
use gridsentry::policy::adversary_env::AdversaryStep;
use gridsentry::policy::agent::{Agent, ModelPolicy};

pub struct AnyAdversaryEnv {
    pub env: Env,
    protagonist: ModelPolicy,
    pub spec: ObsSpec,
    table: CompiledTable,
    /// Attackable lines; action k attacks `lines[k]`, k = lines.len() is "no attack".
    pub lines: Vec<usize>,
    first: usize,
    every: usize,
    duration: usize,
    pub game_over_bonus: f64,
    obs: Vec<f32>,
    mask: Vec<bool>,
}

impl AnyAdversaryEnv {
    /// `protagonist`: any protagonist model `Agent::load_model` accepts for this grid and table
    /// (obs spec and table hashes, kind, grid, card checked there).
    pub fn new(
        mut env: Env,
        protagonist: &Path,
        table: ActionTable,
        lines: Vec<usize>,
        (first, every, duration): (usize, usize, usize),
        game_over_bonus: f64,
    ) -> Result<AnyAdversaryEnv, String> {
        let grid = env.base.name.clone();
        let spec = spec_for(&grid, &env.layout, &env.gens);
        let policy =
            Agent::load_model(protagonist, &env, &grid, &table, None).map_err(|e| e.to_string())?;
        if lines.is_empty() || lines.iter().any(|&l| l >= env.layout.n_line) {
            return Err("attackable lines must be valid line ids".into());
        }
        if every == 0 || duration == 0 {
            return Err("the attack period and duration must be positive".into());
        }
        env.opponent = Some(Opponent::new(
            lines.clone(),
            Schedule::Periodic {
                first,
                every,
                duration,
            },
            Policy::Random,
            0,
        ));
        let compiled = CompiledTable::new(table, &env.layout, &env.gens);
        Ok(AnyAdversaryEnv {
            obs: vec![0.0; spec.size],
            mask: vec![false; compiled.len()],
            table: compiled,
            env,
            protagonist: policy,
            spec,
            lines,
            first,
            every,
            duration,
            game_over_bonus,
        })
    }

    fn is_decision_step(&self, step: usize) -> bool {
        step >= self.first && (step - self.first) % self.every == 0
    }

    fn encode(&mut self) -> Result<(), String> {
        self.spec
            .encode(self.env.observation(), &mut self.obs)
            .map_err(|m| format!("encoding the observation: {m}"))
    }

    fn protagonist_action(&mut self) -> Result<usize, String> {
        self.encode()?;
        let out = self
            .protagonist
            .evaluate(&self.obs)
            .map_err(|e| e.to_string())?;
        self.table.legal_mask(&self.env, &mut self.mask);
        let mut best: Option<usize> = None;
        for k in 0..self.table.len() {
            if self.mask[k] && best.is_none_or(|b| out.logits[k] > out.logits[b]) {
                best = Some(k);
            }
        }
        Ok(best.unwrap_or(0))
    }

    fn run(
        &mut self,
        mut attack: Option<usize>,
    ) -> Result<(f64, usize, bool, Option<usize>), String> {
        let mut score = 0.0;
        let mut steps = 0;
        let mut attacked = None;
        loop {
            let k = self.protagonist_action()?;
            let action = self.table.actions[k].clone();
            let mut choose = |candidates: &[usize]| attack.filter(|l| candidates.contains(l));
            let r = self
                .env
                .step_with(&action, Some(&mut choose))
                .map_err(|e| e.to_string())?;
            if r.info.opponent_attack_line.is_some()
                && r.info.opponent_attack_duration == self.duration
            {
                attacked = r.info.opponent_attack_line;
            }
            attack = None;
            score += r.score;
            steps += 1;
            if r.done {
                return Ok((score, steps, r.obs.is_none(), attacked));
            }
            if self.is_decision_step(self.env.current_step() + 1) {
                return Ok((score, steps, false, attacked));
            }
        }
    }

    pub fn reset(
        &mut self,
        chronic: usize,
        start: usize,
        max_steps: Option<usize>,
        seed: u64,
    ) -> Result<Vec<f32>, String> {
        self.env
            .reset(chronic, start, max_steps, seed)
            .map_err(|e| e.to_string())?;
        self.protagonist.reset_history();
        if !self.is_decision_step(1) {
            let (_, _, game_over, _) = self.run(None)?;
            if game_over || self.env.is_done() {
                return Err("the episode ended before the adversary's first decision".into());
            }
        }
        self.encode()?;
        Ok(self.obs.clone())
    }

    pub fn step(&mut self, action: usize) -> Result<AdversaryStep, String> {
        if action > self.lines.len() {
            return Err(format!(
                "adversary action {action} out of range (0..={})",
                self.lines.len()
            ));
        }
        if self.env.is_done() {
            return Err("the episode is over: call reset".into());
        }
        let attack = self.lines.get(action).copied();
        let (score, steps, game_over, attacked) = self.run(attack)?;
        if !game_over {
            self.encode()?;
        }
        Ok(AdversaryStep {
            obs: self.obs.clone(),
            reward: -score + if game_over { self.game_over_bonus } else { 0.0 },
            done: self.env.is_done(),
            game_over,
            attacked,
            steps,
        })
    }
}
