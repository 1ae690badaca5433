//! grid2op's `WeightedRandomOpponent` (the L2RPN 2020 robustness track's): once grid2op's
//! `OpponentSpace` lets it attack, it draws a delay uniformly in `0..attack_period` and attacks
//! that many steps later, choosing among the connected attackable lines with probability
//! proportional to rho / `rho_normalization` (rho of the observation the agent acted on). The
//! delay is forgotten whenever the opponent is not consulted (during an attack or its cooldown).
//! Draws come from gridsentry's RNG; a test replays grid2op's delays with
//! [`WeightedRandom::replay_delays`] and its lines with the step's chooser. Also builds a
//! dataset's own opponent from its `config.py` (this one, `geometric_opponent`'s or
//! `multi_area_opponent`'s).

use std::collections::VecDeque;

use super::geometric_opponent::Geometric;
use super::multi_area_opponent::MultiArea;
use super::opponent::{Chooser, Opponent, Policy, Rng, Schedule};
use crate::grid::Network;
use crate::grid::dataset_features::{OpponentConfig, OpponentKind};

#[derive(Clone, Debug, PartialEq)]
pub struct WeightedRandom {
    /// Per attackable line (the opponent's line order).
    pub rho_normalization: Vec<f64>,
    pub attack_period: usize,
    /// Steps until the attack (grid2op's `_next_attack_time`), None before the delay is drawn.
    next_attack_time: Option<i64>,
    /// Delays to use instead of drawing them, in order (replaying a recorded episode).
    replay: VecDeque<usize>,
}

impl WeightedRandom {
    pub fn new(rho_normalization: Vec<f64>, attack_period: usize) -> WeightedRandom {
        WeightedRandom {
            rho_normalization,
            attack_period: attack_period.max(1),
            next_attack_time: None,
            replay: VecDeque::new(),
        }
    }

    /// grid2op's `reset` and `tell_attack_continues`: the next consultation draws a new delay.
    pub fn forget_delay(&mut self) {
        self.next_attack_time = None;
    }

    /// Use these delays (each in `0..attack_period`) for the next draws instead of the RNG.
    pub fn replay_delays(&mut self, delays: Vec<usize>) {
        self.replay = delays.into();
    }

    /// One consultation (grid2op's `attack`): the line to attack now, if any. `lines` are the
    /// attackable lines, `line_connected` and `rho` the observation the agent acted on.
    pub fn attack(
        &mut self,
        rng: &mut Rng,
        lines: &[usize],
        line_connected: &[bool],
        rho: &[f64],
        chooser: Chooser<'_>,
    ) -> Option<usize> {
        if self.next_attack_time.is_none() {
            let delay = match self.replay.pop_front() {
                Some(d) => d,
                None => rng.below(self.attack_period),
            };
            self.next_attack_time = Some(1 + delay as i64);
        }
        let next = self.next_attack_time.map_or(0, |n| n - 1);
        self.next_attack_time = Some(next);
        if next > 0 {
            return None;
        }
        let (candidates, weights): (Vec<usize>, Vec<f64>) = lines
            .iter()
            .enumerate()
            .filter(|(_, l)| line_connected.get(**l).copied().unwrap_or(false))
            .map(|(k, &l)| {
                let norm = self.rho_normalization.get(k).copied().unwrap_or(1.0);
                (l, rho.get(l).copied().unwrap_or(0.0) / norm)
            })
            .unzip();
        let total: f64 = weights.iter().sum();
        if candidates.is_empty() || total <= 0.0 {
            return None;
        }
        if let Some(choose) = chooser {
            return choose(&candidates).filter(|l| candidates.contains(l));
        }
        // numpy's choice(p=...): the first index whose cumulative probability exceeds u.
        let u = (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64 * total;
        let mut acc = 0.0;
        for (l, w) in candidates.iter().zip(&weights) {
            acc += w;
            if u < acc {
                return Some(*l);
            }
        }
        candidates.last().copied()
    }
}

/// Why a dataset's opponent cannot be built on its grid.
#[derive(Debug, thiserror::Error)]
pub enum DatasetOpponentError {
    #[error("the dataset's opponent attacks line {0:?}, which the grid does not have")]
    UnknownLine(String),
    #[error(
        "kwargs_opponent.lines_attacked[{area}]: line {name:?} of area {area} is not a line of \
         the grid (the dataset's GeometricOpponentMultiArea attacks it)"
    )]
    UnknownAreaLine { area: usize, name: String },
    #[error(
        "kwargs_opponent.lines_attacked: the dataset's GeometricOpponentMultiArea needs one list \
         of lines per area, the config gives none"
    )]
    NoArea,
    #[error(
        "opponent_attack_cooldown = {0}: grid2op's GeometricOpponentMultiArea needs its \
         OpponentSpace to consult it at every step (a cooldown of at most 1; grid2op raises \
         otherwise)"
    )]
    MultiAreaCooldown(usize),
}

/// The opponent a dataset's `config.py` declares, on its grid, seeded with `seed`.
pub fn dataset_opponent(
    config: &OpponentConfig,
    net: &Network,
    seed: u64,
) -> Result<Opponent, DatasetOpponentError> {
    let lines = config
        .lines_attacked
        .iter()
        .map(|name| {
            net.branch_index(name).ok_or_else(|| {
                match config.area_lines.iter().position(|a| a.contains(name)) {
                    Some(area) => DatasetOpponentError::UnknownAreaLine {
                        area,
                        name: name.clone(),
                    },
                    None => DatasetOpponentError::UnknownLine(name.clone()),
                }
            })
        })
        .collect::<Result<Vec<usize>, _>>()?;
    let schedule = Schedule::Budget {
        attack_cooldown: config.attack_cooldown,
        attack_duration: config.attack_duration,
        budget_per_ts: config.budget_per_ts,
        init_budget: config.init_budget,
    };
    let mut opponent = Opponent::new(lines, schedule, Policy::Random, seed);
    if config.kind == OpponentKind::WeightedRandom {
        let norm = if config.rho_normalization.is_empty() {
            vec![1.0; config.lines_attacked.len()]
        } else {
            config.rho_normalization.clone()
        };
        opponent.weighted = Some(WeightedRandom::new(norm, config.attack_period));
    }
    // The env's steps are 5 minutes long (as its reward assumes): 12 to the hour.
    match (config.kind, config.geometric.as_ref()) {
        (OpponentKind::Geometric, Some(g)) => opponent.geometric = Some(Geometric::new(g, 12.0)),
        (OpponentKind::GeometricMultiArea, Some(g)) => {
            if config.area_lines.is_empty() {
                return Err(DatasetOpponentError::NoArea);
            }
            if config.attack_cooldown > 1 {
                return Err(DatasetOpponentError::MultiAreaCooldown(
                    config.attack_cooldown,
                ));
            }
            let areas = config
                .area_lines
                .iter()
                .map(|names| names.iter().filter_map(|n| net.branch_index(n)).collect())
                .collect();
            opponent.multi_area = Some(MultiArea::new(areas, g, 12.0));
            opponent.reset(seed);
        }
        _ => {}
    }
    Ok(opponent)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The schedule of grid2op's OpponentSpace with this opponent on the track1 settings: the
    /// first attack falls `delay` steps after step 1, the next consultation starts at step 288.
    #[test]
    fn delays_follow_the_budget_and_cooldown_of_the_opponent_space() {
        let schedule = Schedule::Budget {
            attack_cooldown: 288,
            attack_duration: 48,
            budget_per_ts: 0.16667,
            init_budget: 144.0,
        };
        let mut o = Opponent::new(vec![0, 1], schedule, Policy::Random, 0);
        o.weighted = Some(WeightedRandom::new(vec![1.0, 1.0], 288));
        if let Some(w) = o.weighted.as_mut() {
            w.replay_delays(vec![17, 0, 5]);
        }
        let connected = [true, true];
        let rho = [0.5, 0.25];
        let mut starts = vec![];
        // The window opening at step 576 + 288 would draw from the RNG: stop before it.
        for t in 1..864 {
            if let Some(a) = o.step_observed(t, &connected, &rho, None)
                && a.started
            {
                starts.push(t);
            }
        }
        assert_eq!(starts, vec![18, 288, 581]);
    }
}
