//! The environment the learned adversary trains in (paper §3.2): the protagonist is a fixed ONNX
//! policy run inside (black box; feed-forward or GTrXL history model, through the daemon's own
//! `ModelPolicy`, its history ring reset at every episode start and one entry appended per step),
//! playing its greedy legal table action (highest logit, lowest index on ties); the adversary acts
//! only at the attack times of the paper's schedule, choosing one attackable line (or none), and is
//! rewarded with the opposite of the protagonist's score over the steps until its next decision,
//! plus a bonus when the protagonist's episode ends in a game over.
//!
//! An adaptive attacker trains against a protagonist that decides as the daemon does, guard and
//! planner included ([`Protagonist`], `node::protagonist::DaemonProtagonist`: the daemon core fed
//! the environment's telemetry, as `gridsentry eval` feeds it), instead of the model's bare
//! argmax.

use std::path::Path;

use super::agent::{Agent, ModelPolicy};
use super::onnx::PolicyError;
use crate::env::action_table::{ActionTable, CompiledTable};
use crate::env::encoding::{ObsSpec, spec_for};
use crate::env::opponent::{Opponent, Policy, Schedule};
use crate::env::{Action, Env, EnvError};

/// A protagonist other than the model's bare argmax: it sees the environment and answers the
/// action it takes. Implemented outside `policy` by the daemon's own decision path.
pub trait Protagonist: Send {
    /// A new episode starts.
    fn reset(&mut self);
    /// The action taken in `env`'s current state.
    fn act(&mut self, env: &Env) -> Result<Action, String>;
    /// Steps it played as do-nothing because its input was refused (the daemon's decision path:
    /// a snapshot the daemon rejected, or a recommendation that did not apply), since it was made.
    fn rejected(&self) -> u64 {
        0
    }
}

#[derive(Debug, thiserror::Error)]
pub enum AdversaryEnvError {
    #[error(transparent)]
    Env(#[from] EnvError),
    #[error(transparent)]
    Policy(#[from] PolicyError),
    #[error("{0}")]
    Usage(String),
}

/// One adversary decision's outcome.
#[derive(Clone, Debug, PartialEq)]
pub struct AdversaryStep {
    /// The protagonist's encoded observation at the next decision point (or the last one).
    pub obs: Vec<f32>,
    pub reward: f64,
    pub done: bool,
    pub game_over: bool,
    /// The line actually attacked (None: no attack, or the chosen line was already out).
    pub attacked: Option<usize>,
    /// Protagonist steps run for this decision.
    pub steps: usize,
}

pub struct AdversaryEnv {
    pub env: Env,
    protagonist: ModelPolicy,
    pub spec: ObsSpec,
    table: CompiledTable,
    /// Attackable lines; the adversary's action k attacks `lines[k]`, k = lines.len() is "none".
    pub lines: Vec<usize>,
    first: usize,
    every: usize,
    duration: usize,
    pub game_over_bonus: f64,
    obs: Vec<f32>,
    mask: Vec<bool>,
    /// When set, it decides the protagonist's actions (the model above is then not run).
    decider: Option<Box<dyn Protagonist>>,
}

impl AdversaryEnv {
    /// `protagonist`: any protagonist model the daemon accepts for this grid and `table`
    /// (`Agent::load_model`: observation spec and action table hashes, grid, kind, model card).
    pub fn new(
        mut env: Env,
        protagonist: &Path,
        table: ActionTable,
        lines: Vec<usize>,
        (first, every, duration): (usize, usize, usize),
        game_over_bonus: f64,
    ) -> Result<AdversaryEnv, AdversaryEnvError> {
        let grid = env.base.name.clone();
        let spec = spec_for(&grid, &env.layout, &env.gens);
        let policy = Agent::load_model(protagonist, &env, &grid, &table, None)?;
        if lines.is_empty() || lines.iter().any(|&l| l >= env.layout.n_line) {
            return Err(AdversaryEnvError::Usage(
                "attackable lines must be valid line ids".into(),
            ));
        }
        if every == 0 || duration == 0 {
            return Err(AdversaryEnvError::Usage(
                "the attack period and duration must be positive".into(),
            ));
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
        let compiled = CompiledTable::new(table, &env.layout, &env.gens, &env.storage);
        Ok(AdversaryEnv {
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
            decider: None,
        })
    }

    /// Let `decider` take the protagonist's decisions from now on (the adaptive attacker's
    /// target: the daemon's decision path, guard included).
    pub fn set_protagonist(&mut self, decider: Box<dyn Protagonist>) {
        self.decider = Some(decider);
    }

    /// [`Protagonist::rejected`] of the protagonist set by [`Self::set_protagonist`] (None: the
    /// model's own argmax decides, which refuses nothing).
    pub fn protagonist_rejected(&self) -> Option<u64> {
        self.decider.as_ref().map(|d| d.rejected())
    }

    /// Whether the protagonist is a history (GTrXL) model.
    pub fn protagonist_is_history(&self) -> bool {
        self.protagonist.is_history()
    }

    /// Number of adversary actions: one per attackable line, plus "no attack".
    pub fn n_actions(&self) -> usize {
        self.lines.len() + 1
    }

    fn is_decision_step(&self, step: usize) -> bool {
        step >= self.first && (step - self.first).is_multiple_of(self.every)
    }

    fn encode(&mut self) -> Result<(), AdversaryEnvError> {
        self.spec
            .encode(self.env.observation(), &mut self.obs)
            .map_err(|m| AdversaryEnvError::Usage(format!("encoding the observation: {m}")))
    }

    /// The protagonist's greedy legal action: highest logit, lowest index on ties.
    fn protagonist_action(&mut self) -> Result<usize, AdversaryEnvError> {
        self.encode()?;
        let out = self.protagonist.evaluate(&self.obs)?;
        self.table.legal_mask(&self.env, &mut self.mask);
        let mut best: Option<usize> = None;
        for (k, &legal) in self.mask.iter().enumerate() {
            if legal && best.is_none_or(|b| out.logits[k] > out.logits[b]) {
                best = Some(k);
            }
        }
        Ok(best.unwrap_or(0))
    }

    /// Run protagonist steps (with `attack` decided for a decision step) until the next decision
    /// point or the end. Returns (Σ score, steps, game over, attacked line).
    fn run(
        &mut self,
        mut attack: Option<usize>,
    ) -> Result<(f64, usize, bool, Option<usize>), AdversaryEnvError> {
        let mut score = 0.0;
        let mut steps = 0;
        let mut attacked = None;
        loop {
            let action = match self.decider.as_mut() {
                Some(d) => d.act(&self.env).map_err(AdversaryEnvError::Usage)?,
                None => {
                    let k = self.protagonist_action()?;
                    self.table.actions[k].clone()
                }
            };
            let mut choose = |candidates: &[usize]| attack.filter(|l| candidates.contains(l));
            let r = self.env.step_with(&action, Some(&mut choose))?;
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

    /// Start an episode and play the protagonist up to the first decision point.
    pub fn reset(
        &mut self,
        chronic: usize,
        start: usize,
        max_steps: Option<usize>,
        seed: u64,
    ) -> Result<Vec<f32>, AdversaryEnvError> {
        self.env.reset(chronic, start, max_steps, seed)?;
        self.protagonist.reset_history();
        if let Some(d) = self.decider.as_mut() {
            d.reset();
        }
        if !self.is_decision_step(1) {
            let (_, _, game_over, _) = self.run(None)?;
            if game_over || self.env.is_done() {
                return Err(AdversaryEnvError::Usage(
                    "the episode ended before the adversary's first decision".into(),
                ));
            }
        }
        self.encode()?;
        Ok(self.obs.clone())
    }

    /// The adversary's decision: `action` < lines.len() attacks `lines[action]`, lines.len() is
    /// no attack.
    pub fn step(&mut self, action: usize) -> Result<AdversaryStep, AdversaryEnvError> {
        if action > self.lines.len() {
            return Err(AdversaryEnvError::Usage(format!(
                "adversary action {action} out of range (0..={})",
                self.lines.len()
            )));
        }
        if self.env.is_done() {
            return Err(AdversaryEnvError::Usage(
                "the episode is over: call reset".into(),
            ));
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
