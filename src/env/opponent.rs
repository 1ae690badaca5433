//! Adversaries that trip lines. Two schedules: grid2op's `OpponentSpace` with a budget and a
//! cooldown (spec §7.2: attacks start at 96, 288, 576, … on rte_case14_opponent), and the seed
//! paper's (first attack after the protagonist has run 20 steps, then every 20 steps). Targets
//! come from a policy: uniform over the connected attackable lines (grid2op's
//! RandomLineOpponent), or a caller-supplied chooser (the learned ONNX adversary plugs in there).

use super::geometric_opponent::Geometric;
use super::multi_area_opponent::MultiArea;
use super::weighted_opponent::WeightedRandom;

/// The six attackable lines of grid2op's rte_case14_opponent (spec §7.1), by name.
pub const GRID2OP_OPPONENT_LINES: [&str; 6] = [
    "1_3_3", "1_4_4", "3_6_15", "9_10_12", "11_12_13", "12_13_14",
];

/// The default attackable lines: rte_case14_opponent's six without `12_13_14`, by the paper's rule
/// (§4: lines whose disconnection immediately causes a blackout are not attackable). Measured with
/// `gridsentry attack-survey` (greedy expert responding, 10 train episodes of the generated
/// scenarios): every attack on `12_13_14` ended the game 2 steps later ("bus 13 cut off from the
/// slack": `8_13_11`, its only other line, trips on overflow), against at most 40 % of the
/// attacks for each of the other five.
pub const DEFAULT_ATTACK_LINES: [&str; 5] = ["1_3_3", "1_4_4", "3_6_15", "9_10_12", "11_12_13"];

/// Which adversary a run installs: the one reading of `sim.adversary` and `--adversary`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AdversaryKind<'a> {
    None,
    /// Uniform over the connected attackable lines, on the chosen schedule.
    Random,
    /// The dataset's own opponent as its `config.py` declares it: its lines, its class
    /// (RandomLine, WeightedRandom, Geometric or GeometricMultiArea) and its budget, cooldown and
    /// duration.
    Dataset,
    /// A learned adversary's .onnx file.
    Learned(&'a str),
}

/// An adversary spec that is none of the kinds above.
#[derive(Debug, thiserror::Error)]
#[error(
    "adversary {0:?}: expected none, random, dataset (the dataset's own opponent) or a .onnx file"
)]
pub struct UnknownAdversary(pub String);

impl<'a> AdversaryKind<'a> {
    pub fn parse(spec: &'a str) -> Result<AdversaryKind<'a>, UnknownAdversary> {
        match spec {
            "none" => Ok(AdversaryKind::None),
            "random" => Ok(AdversaryKind::Random),
            "dataset" => Ok(AdversaryKind::Dataset),
            path if path.ends_with(".onnx") => Ok(AdversaryKind::Learned(path)),
            other => Err(UnknownAdversary(other.to_string())),
        }
    }
}

/// A small, seedable generator (SplitMix64) so that runs are reproducible.
#[derive(Clone, Debug)]
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Rng {
        Rng(seed ^ 0x9E37_79B9_7F4A_7C15)
    }
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in 0..n (n > 0).
    pub fn below(&mut self, n: usize) -> usize {
        ((self.next_u64() >> 11) as f64 / (1u64 << 53) as f64 * n as f64) as usize % n.max(1)
    }
}

#[derive(Clone, Debug, PartialEq)]
pub enum Schedule {
    /// grid2op OpponentSpace with BaseActionBudget (cost 1 per attacked line per step).
    Budget {
        attack_cooldown: usize,
        attack_duration: usize,
        budget_per_ts: f64,
        init_budget: f64,
    },
    /// The paper's: attack at steps first, first + every, … each lasting `duration` steps.
    Periodic {
        first: usize,
        every: usize,
        duration: usize,
    },
}

/// A schedule name that is neither of the two.
#[derive(Debug, thiserror::Error)]
#[error("schedule {0:?}: expected paper or grid2op")]
pub struct UnknownSchedule(pub String);

impl Schedule {
    /// The schedule `--schedule` and the bindings' `schedule` name: "paper" (`paper_default`) or
    /// "grid2op" (`grid2op_default`), with `attack_duration` instead of its own where given.
    pub fn named(name: &str, attack_duration: Option<usize>) -> Result<Schedule, UnknownSchedule> {
        let mut schedule = match name {
            "paper" => Schedule::paper_default(),
            "grid2op" => Schedule::grid2op_default(),
            other => return Err(UnknownSchedule(other.to_string())),
        };
        if let Some(d) = attack_duration {
            match &mut schedule {
                Schedule::Budget {
                    attack_duration, ..
                } => *attack_duration = d,
                Schedule::Periodic { duration, .. } => *duration = d,
            }
        }
        Ok(schedule)
    }

    /// The attacks of this schedule over steps 1..=`horizon` when there is always a line to
    /// attack (a random or learned adversary picks only the line): (start step, steps it holds).
    /// An attack started at step t is in force for the observations of steps t..t+duration−1.
    pub fn attack_windows(&self, horizon: usize) -> Vec<(usize, usize)> {
        let mut opponent = Opponent::new(vec![0], self.clone(), Policy::Random, 0);
        let mut windows = Vec::new();
        for t in 1..=horizon {
            if let Some(a) = opponent.step(t, &[true], None)
                && a.started
            {
                windows.push((t, a.remaining));
            }
        }
        windows
    }

    /// rte_case14_opponent's settings.
    pub fn grid2op_default() -> Schedule {
        Schedule::Budget {
            attack_cooldown: 288,
            attack_duration: 48,
            budget_per_ts: 0.5,
            init_budget: 0.0,
        }
    }
    pub fn paper_default() -> Schedule {
        Schedule::Periodic {
            first: 20,
            every: 20,
            duration: 10,
        }
    }
}

/// Picks the attacked line among the connected attackable ones (None: no attack). The learned
/// adversary is one of these.
pub type Chooser<'a> = Option<&'a mut dyn FnMut(&[usize]) -> Option<usize>>;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Policy {
    /// Uniform over connected attackable lines, drawn at every consultation.
    Random,
}

/// The attack in force this step: which line and how many steps remain (including this one).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub struct Attack {
    pub line: usize,
    /// The OpponentSpace's attack duration (grid2op's `opponent_attack_duration`, the line's
    /// status cooldown): the steps left of a single-line attack, 1 for the multi-area opponent,
    /// whose space is consulted again at every step.
    pub remaining: usize,
    /// Steps the line stays attacked, this one included (`remaining` but for the multi-area
    /// opponent, where it is the area's attack's).
    pub holds_for: usize,
    /// True on the first step of an attack.
    pub started: bool,
}

#[derive(Clone, Debug)]
pub struct Opponent {
    pub lines: Vec<usize>,
    pub schedule: Schedule,
    pub policy: Policy,
    rng: Rng,
    seed: u64,
    budget: f64,
    /// grid2op keeps the budget in float32 until the first attack's cost (a numpy int64) turns
    /// it into float64.
    budget_single: bool,
    remaining: usize,
    cooldown: usize,
    current: Option<usize>,
    /// grid2op's WeightedRandomOpponent decides when and where to attack instead of `policy`
    /// (Budget schedule only; `weighted_opponent`).
    pub weighted: Option<WeightedRandom>,
    /// grid2op's GeometricOpponent decides when, where and how long to attack instead of
    /// `policy` (Budget schedule only; `geometric_opponent`).
    pub geometric: Option<Geometric>,
    /// grid2op's GeometricOpponentMultiArea attacks instead of `policy`, several lines at once
    /// (Budget schedule only; `multi_area_opponent`, stepped by [`Opponent::step_attacks`]).
    pub multi_area: Option<MultiArea>,
    /// grid2op's `OpponentSpace.previous_fails`: the last consultation's attack was refused.
    previous_fails: bool,
    /// The episode's length in steps (the geometric opponent's horizon).
    horizon: usize,
}

impl Opponent {
    pub fn new(lines: Vec<usize>, schedule: Schedule, policy: Policy, seed: u64) -> Opponent {
        let mut o = Opponent {
            lines,
            schedule,
            policy,
            rng: Rng::new(seed),
            seed,
            budget: 0.0,
            budget_single: true,
            remaining: 0,
            cooldown: 0,
            current: None,
            weighted: None,
            geometric: None,
            multi_area: None,
            previous_fails: false,
            horizon: 0,
        };
        o.reset(seed);
        o
    }

    pub fn reset(&mut self, seed: u64) {
        self.seed = seed;
        self.rng = Rng::new(seed);
        self.remaining = 0;
        self.current = None;
        self.previous_fails = false;
        if let Some(g) = self.geometric.as_mut() {
            g.reset(self.horizon);
        }
        if let Some(m) = self.multi_area.as_mut() {
            m.reset(&mut self.rng, self.horizon);
        }
        if let Some(w) = self.weighted.as_mut() {
            w.forget_delay();
            w.replay_delays(Vec::new());
        }
        match self.schedule {
            Schedule::Budget {
                attack_cooldown,
                init_budget,
                ..
            } => {
                // grid2op casts both settings to float32 (BaseEnv).
                self.budget = f64::from(init_budget as f32);
                self.budget_single = true;
                self.cooldown = attack_cooldown;
            }
            Schedule::Periodic { .. } => {
                self.budget = 0.0;
                self.cooldown = 0;
            }
        }
    }

    /// `reset` for an episode of `horizon` steps (what the geometric opponent's schedule spans).
    pub fn reset_episode(&mut self, seed: u64, horizon: usize) {
        self.horizon = horizon;
        self.reset(seed);
    }

    /// The opponent's budget (grid2op's `OpponentSpace.budget`; 0 for the periodic schedule).
    pub fn budget(&self) -> f64 {
        self.budget
    }

    fn choose(
        &mut self,
        line_connected: &[bool],
        rho: &[f64],
        chooser: Chooser<'_>,
    ) -> Option<usize> {
        if let Some(w) = self.weighted.as_mut() {
            return w.attack(&mut self.rng, &self.lines, line_connected, rho, chooser);
        }
        let candidates: Vec<usize> = self
            .lines
            .iter()
            .copied()
            .filter(|&l| line_connected.get(l).copied().unwrap_or(false))
            .collect();
        if candidates.is_empty() {
            return None;
        }
        if let Some(choose) = chooser {
            return choose(&candidates).filter(|l| candidates.contains(l));
        }
        match self.policy {
            Policy::Random => Some(candidates[self.rng.below(candidates.len())]),
        }
    }

    /// Called once per env step (`step` = the env's step counter t ≥ 1) with the line statuses of
    /// the previous observation. Returns the attack in force this step, if any.
    pub fn step(
        &mut self,
        step: usize,
        line_connected: &[bool],
        chooser: Chooser<'_>,
    ) -> Option<Attack> {
        self.step_observed(step, line_connected, &[], chooser)
    }

    /// `step`, also given the rho of the previous observation (the weighted opponent's weights).
    pub fn step_observed(
        &mut self,
        step: usize,
        line_connected: &[bool],
        rho: &[f64],
        chooser: Chooser<'_>,
    ) -> Option<Attack> {
        match self.schedule.clone() {
            Schedule::Budget {
                attack_cooldown,
                attack_duration,
                budget_per_ts,
                ..
            } => {
                self.budget += f64::from(budget_per_ts as f32);
                if self.budget_single {
                    self.budget = f64::from(self.budget as f32);
                }
                self.remaining = self.remaining.saturating_sub(1);
                self.cooldown = self.cooldown.saturating_sub(1);
                let mut started = false;
                // grid2op's opponent is told the attack continues whenever it is not consulted.
                let consulted = self.remaining == 0 && self.cooldown <= attack_cooldown;
                if !consulted {
                    if let Some(w) = self.weighted.as_mut() {
                        w.forget_delay();
                    }
                    if let Some(g) = self.geometric.as_mut() {
                        g.tell_attack_continues();
                    }
                    self.previous_fails = false;
                }
                if self.remaining == 0 {
                    self.current = None;
                    if self.cooldown <= attack_cooldown {
                        let (target, duration) = match self.geometric.as_mut() {
                            Some(g) => g.attack(
                                &mut self.rng,
                                &self.lines,
                                line_connected,
                                rho,
                                self.previous_fails,
                                chooser,
                            ),
                            None => (self.choose(line_connected, rho, chooser), None),
                        };
                        // OpponentSpace: an attack longer than the maximum, or costing more
                        // than the budget (one per step of its duration), is refused.
                        let duration = duration.unwrap_or(attack_duration);
                        self.previous_fails = target.is_some()
                            && (duration > attack_duration || duration as f64 > self.budget);
                        if let Some(line) = target
                            && !self.previous_fails
                        {
                            self.current = Some(line);
                            self.remaining = duration;
                            self.cooldown += attack_cooldown;
                            started = true;
                        }
                    }
                }
                let line = self.current?;
                self.budget -= 1.0;
                self.budget_single = false;
                Some(Attack {
                    line,
                    remaining: self.remaining,
                    holds_for: self.remaining,
                    started,
                })
            }
            Schedule::Periodic {
                first,
                every,
                duration,
            } => {
                self.remaining = self.remaining.saturating_sub(1);
                if self.remaining == 0 {
                    self.current = None;
                }
                let due = step >= first && (step - first).is_multiple_of(every.max(1));
                let mut started = false;
                if due
                    && self.current.is_none()
                    && let Some(line) = self.choose(line_connected, rho, chooser)
                {
                    self.current = Some(line);
                    self.remaining = duration;
                    started = true;
                }
                let line = self.current?;
                Some(Attack {
                    line,
                    remaining: self.remaining,
                    holds_for: self.remaining,
                    started,
                })
            }
        }
    }

    /// `step_observed` for every opponent: the attacks in force this step, one per line (several
    /// for the multi-area opponent, at most one for the others).
    pub fn step_attacks(
        &mut self,
        step: usize,
        line_connected: &[bool],
        rho: &[f64],
        chooser: Chooser<'_>,
    ) -> Vec<Attack> {
        match (self.multi_area.is_some(), self.schedule.clone()) {
            (
                true,
                Schedule::Budget {
                    attack_cooldown,
                    attack_duration,
                    budget_per_ts,
                    ..
                },
            ) => self.multi_area_step(
                (attack_cooldown, attack_duration, budget_per_ts),
                line_connected,
                rho,
                chooser,
            ),
            _ => self
                .step_observed(step, line_connected, rho, chooser)
                .into_iter()
                .collect(),
        }
    }

    /// grid2op's OpponentSpace consulting the multi-area opponent, whose combined attack lasts 1
    /// step: refused when it costs (one per line) more than the budget, or when 1 step exceeds
    /// the maximum duration. Its cooldown is at most 1 (`dataset_opponent` checks it), so the
    /// space consults it at every step.
    fn multi_area_step(
        &mut self,
        (attack_cooldown, attack_duration, budget_per_ts): (usize, usize, f64),
        line_connected: &[bool],
        rho: &[f64],
        chooser: Chooser<'_>,
    ) -> Vec<Attack> {
        self.budget += f64::from(budget_per_ts as f32);
        if self.budget_single {
            self.budget = f64::from(self.budget as f32);
        }
        self.remaining = self.remaining.saturating_sub(1);
        self.cooldown = self.cooldown.saturating_sub(1);
        if self.remaining > 0 || self.cooldown > attack_cooldown {
            return Vec::new();
        }
        let previous_fails = self.previous_fails;
        let Some(m) = self.multi_area.as_mut() else {
            return Vec::new();
        };
        let attacks = m.attack(line_connected, rho, previous_fails, chooser);
        let mut lines: Vec<usize> = attacks.iter().map(|a| a.line).collect();
        lines.sort_unstable();
        lines.dedup();
        let cost = lines.len() as f64;
        // The space checks the duration (1, even with no attack) before the cost.
        self.previous_fails = 1 > attack_duration || (!attacks.is_empty() && cost > self.budget);
        if attacks.is_empty() || self.previous_fails {
            return Vec::new();
        }
        self.remaining = 1;
        self.cooldown += attack_cooldown;
        self.budget -= cost;
        self.budget_single = false;
        attacks
            .iter()
            .map(|a| Attack {
                line: a.line,
                remaining: 1,
                holds_for: a.remaining,
                started: a.started,
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// grid2op's measured timing on rte_case14_opponent (spec §7.2): first attack at step 96
    /// (budget-limited), covering 96–143, next at 288, then every 288.
    #[test]
    fn budget_schedule_matches_grid2op_timing() {
        let mut o = Opponent::new(
            vec![3, 4, 15, 12, 13, 14],
            Schedule::grid2op_default(),
            Policy::Random,
            0,
        );
        let connected = vec![true; 20];
        let mut starts = vec![];
        let mut attacked_steps = 0;
        for t in 1..=900 {
            if let Some(a) = o.step(t, &connected, None) {
                attacked_steps += 1;
                if a.started {
                    starts.push(t);
                    assert_eq!(a.remaining, 48);
                }
                if t == 96 {
                    assert!(
                        (o.budget - 47.0).abs() < 1e-12,
                        "budget after step 96: {}",
                        o.budget
                    );
                }
            }
        }
        assert_eq!(starts, vec![96, 288, 576, 864]);
        assert_eq!(attacked_steps, 48 * 3 + (900 - 864 + 1));
    }

    /// The same timing (spec §7.2, measured in grid2op) read off `attack_windows`, and the
    /// paper's; an attack duration given by name replaces the schedule's own.
    #[test]
    fn attack_windows_by_name() {
        let grid2op = Schedule::named("grid2op", None).unwrap();
        assert_eq!(
            grid2op.attack_windows(900),
            vec![(96, 48), (288, 48), (576, 48), (864, 48)]
        );
        let paper = Schedule::named("paper", None).unwrap();
        assert_eq!(paper.attack_windows(70), vec![(20, 10), (40, 10), (60, 10)]);
        let short = Schedule::named("grid2op", Some(10)).unwrap();
        assert!(matches!(
            short,
            Schedule::Budget {
                attack_duration: 10,
                attack_cooldown: 288,
                ..
            }
        ));
        assert_eq!(
            Schedule::named("paper", Some(3)).unwrap(),
            Schedule::Periodic {
                first: 20,
                every: 20,
                duration: 3
            }
        );
        let e = Schedule::named("weekly", None).unwrap_err().to_string();
        assert!(
            e.contains("weekly") && e.contains("paper or grid2op"),
            "{e}"
        );
    }

    #[test]
    fn periodic_schedule() {
        let mut o = Opponent::new(vec![0, 1], Schedule::paper_default(), Policy::Random, 1);
        let connected = vec![true; 3];
        let starts: Vec<usize> = (1..=70)
            .filter(|&t| o.step(t, &connected, None).is_some_and(|a| a.started))
            .collect();
        assert_eq!(starts, vec![20, 40, 60]);
    }
}
