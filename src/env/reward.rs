//! grid2op's rewards (spec §6): RedispReward (the default of the L2RPN case14 envs), L2RPNReward,
//! LinesCapacityReward, AlarmReward as it scores an episode without alarms (l2rpn_icaps_2021's),
//! the env reward a dataset's `config.py` names ([`DatasetReward`]), and the per-step [0, 1] score
//! used for evaluation (L2RPNReward / n_line).

use std::path::Path;

use crate::grid::GridError;
use crate::grid::dataset_features;
use crate::grid::grid2op::GenCharacteristics;

/// What a reward needs from one step.
pub struct StepFacts<'a> {
    pub done: bool,
    /// Game over (power flow failure, island, disconnected load/generator, infeasible redispatch).
    pub error: bool,
    /// Illegal, ambiguous or failed redispatch: the action was replaced by do-nothing.
    pub illegal_or_ambiguous: bool,
    pub gen_p: &'a [f64],
    pub load_p: &'a [f64],
    pub actual_dispatch: &'a [f64],
    /// Power the storage units absorb (MW, + = charging); empty without storage units.
    pub storage_power: &'a [f64],
    pub a_or: &'a [f64],
    pub rho: &'a [f64],
    pub line_connected: &'a [bool],
    pub thermal_limits: &'a [f64],
}

#[derive(Debug, PartialEq)]
pub struct RedispReward {
    costs: Vec<f64>,
    max_regret: f64,
    delta_hours: f64,
    pub reward_min: f64,
    pub reward_max: f64,
}

clone_reusing!(RedispReward {
    costs,
    max_regret,
    delta_hours,
    reward_min,
    reward_max,
});

impl RedispReward {
    const ALPHA: f64 = 5.0;
    const MIN_LOAD_RATIO: f64 = 0.1;
    const WORST_LOSSES_RATIO: f64 = 0.05;
    const LEAST_LOSSES_RATIO: f64 = 0.015;

    pub fn new(gens: &[GenCharacteristics], delta_minutes: f64) -> RedispReward {
        let delta_hours = delta_minutes / 60.0;
        let sum_pmax: f64 = gens.iter().map(|g| g.pmax_mw).sum();
        let costs: Vec<f64> = gens.iter().map(|g| g.marginal_cost).collect();
        let max_cost = costs.iter().copied().fold(0.0, f64::max);
        let min_positive_cost = costs
            .iter()
            .copied()
            .filter(|&c| c > 0.0)
            .fold(f64::INFINITY, f64::min);
        let max_regret =
            (Self::WORST_LOSSES_RATIO * sum_pmax + Self::ALPHA * sum_pmax) * max_cost * delta_hours;
        let least_loads = Self::MIN_LOAD_RATIO * sum_pmax;
        let min_regret = Self::LEAST_LOSSES_RATIO * least_loads * delta_hours * min_positive_cost;
        RedispReward {
            costs,
            max_regret,
            delta_hours,
            reward_min: -10.0,
            reward_max: (max_regret - min_regret) / least_loads,
        }
    }

    pub fn compute(&self, f: &StepFacts) -> f64 {
        if f.done && (f.error || f.illegal_or_ambiguous) {
            return self.reward_min;
        }
        if f.error {
            return self.reward_min;
        }
        if f.illegal_or_ambiguous {
            return 0.0;
        }
        let marginal_cost = f
            .gen_p
            .iter()
            .zip(&self.costs)
            .filter(|(p, _)| **p > 0.0)
            .map(|(_, c)| *c)
            .fold(0.0, f64::max);
        let total_load: f64 = f.load_p.iter().sum();
        let losses = (f.gen_p.iter().sum::<f64>() - total_load) * self.delta_hours;
        let redispatch: f64 = f.actual_dispatch.iter().map(|d| d.abs()).sum();
        let mut regret =
            marginal_cost * losses + Self::ALPHA * redispatch * marginal_cost * self.delta_hours;
        if !f.storage_power.is_empty() {
            let storage: f64 = f.storage_power.iter().map(|p| p.abs()).sum();
            regret += storage * marginal_cost * self.delta_hours;
        }
        (self.max_regret - regret) / total_load
    }

    /// Scaled to [0, 1].
    pub fn scaled(&self, reward: f64) -> f64 {
        (reward - self.reward_min) / (self.reward_max - self.reward_min)
    }
}

/// Σ over lines of max(0, 1 − min(a_or/(TL+0.1), 1)²); 0 when done or on error.
pub fn l2rpn_reward(f: &StepFacts) -> f64 {
    if f.done || f.error {
        return 0.0;
    }
    f.a_or
        .iter()
        .zip(f.thermal_limits)
        .map(|(&a, &tl)| {
            let u = (a / (tl + 0.1)).min(1.0);
            (1.0 - u * u).max(0.0)
        })
        .sum()
}

/// (n − Σ rho over connected lines, clipped to [0, n]) / n; 0 on error, illegal or ambiguous.
pub fn lines_capacity_reward(f: &StepFacts) -> f64 {
    if f.error || f.illegal_or_ambiguous {
        return 0.0;
    }
    let n = f.line_connected.iter().filter(|&&c| c).count() as f64;
    if n == 0.0 {
        return 0.0;
    }
    let used: f64 = f
        .rho
        .iter()
        .zip(f.line_connected)
        .filter(|(_, c)| **c)
        .map(|(r, _)| *r)
        .sum::<f64>()
        .clamp(0.0, n);
    (n - used) / n
}

/// The per-step evaluation score in [0, 1]: L2RPNReward / n_line, 0 on game over.
pub fn step_score(f: &StepFacts) -> f64 {
    if f.error {
        return 0.0;
    }
    let n = f.a_or.len().max(1) as f64;
    // The score of the step itself (not zeroed on a successful last step).
    let survived = StepFacts { done: false, ..*f };
    l2rpn_reward(&survived) / n
}

/// grid2op's AlarmReward when no alarm is ever raised (gridsentry's actions have no alarm): 0
/// while the episode runs, +1 when it ends without a game over (the chronic's end), -1 on a game
/// over (`_all_successful_alarms` is empty, so grid2op returns `reward_min`). Illegal and
/// ambiguous actions do not change it.
pub fn alarm_reward_without_alarms(f: &StepFacts) -> f64 {
    match (f.done || f.error, f.error) {
        (false, _) => 0.0,
        (true, false) => 1.0,
        (true, true) => -1.0,
    }
}

/// The env reward of a dataset: its `config.py`'s `reward_class` (RedispReward when it names none).
#[derive(Debug, PartialEq)]
pub struct DatasetReward {
    redisp: RedispReward,
    /// AlarmReward (without alarms) instead of RedispReward.
    alarm: bool,
    pub reward_min: f64,
    pub reward_max: f64,
}

clone_reusing!(DatasetReward {
    redisp,
    alarm,
    reward_min,
    reward_max,
});

impl DatasetReward {
    /// The reward `dir`'s `config.py` names; `dataset_features::check` refuses the classes this
    /// does not implement, so anything but AlarmReward is RedispReward here.
    pub fn for_dataset(
        dir: &Path,
        gens: &[GenCharacteristics],
        delta_minutes: f64,
    ) -> Result<DatasetReward, GridError> {
        let alarm = dataset_features::reward_class(dir)?.as_deref() == Some("AlarmReward");
        let redisp = RedispReward::new(gens, delta_minutes);
        let (reward_min, reward_max) = if alarm {
            (-1.0, 1.0)
        } else {
            (redisp.reward_min, redisp.reward_max)
        };
        Ok(DatasetReward {
            redisp,
            alarm,
            reward_min,
            reward_max,
        })
    }

    pub fn compute(&self, f: &StepFacts) -> f64 {
        if self.alarm {
            alarm_reward_without_alarms(f)
        } else {
            self.redisp.compute(f)
        }
    }
}
