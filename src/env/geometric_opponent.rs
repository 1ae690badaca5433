//! grid2op's `GeometricOpponent` (l2rpn_icaps_2021's). At the start of an episode it draws the
//! whole schedule: waiting times between attacks from a geometric law of rate `attack_hazard_rate`
//! and durations of `recovery_minimum_duration` plus a geometric draw of rate `recovery_rate`,
//! until the episode's horizon. When grid2op's `OpponentSpace` consults it, the next attack falls
//! its waiting time after the first consultation that follows the previous attack (after a
//! refused attack: its waiting time plus the refused attack's duration); the attacked line is
//! drawn among the attackable lines with probabilities exp(beta * rank of its rho), beta set so
//! that the most and the least loaded lines' probabilities have the ratio `pmax_pmin_ratio`.
//! As grid2op 1.12.6 does, an attack whose time has come is dropped (and counted as made) when
//! any attackable line is disconnected (its test `~status.all()`).
//! Draws come from gridsentry's RNG; a test replays grid2op's schedule with
//! [`Geometric::replay_schedule`] and its lines with the step's chooser.

use super::opponent::{Chooser, Rng};
use crate::grid::dataset_features::GeometricConfig;

#[derive(Clone, Debug, PartialEq)]
pub struct Geometric {
    /// Probability of an attack at each step (grid2op's `_attack_hazard_rate`).
    pub attack_hazard_rate: f64,
    /// Rate of the random part of a duration (grid2op's `_recovery_rate`).
    pub recovery_rate: f64,
    /// Steps every attack lasts at least (grid2op's `_recovery_minimum_duration`).
    pub recovery_minimum_duration: usize,
    pub pmax_pmin_ratio: f64,
    /// The episode's length in steps: attacks are drawn while their nominal time is below it.
    horizon: usize,
    /// This episode's waiting times and durations, None until drawn.
    schedule: Option<(Vec<usize>, Vec<usize>)>,
    /// A schedule to use instead of drawing one (replaying a recorded episode).
    replay: Option<(Vec<usize>, Vec<usize>)>,
    /// Attacks launched so far (grid2op's `_attack_counter`).
    counter: usize,
    /// grid2op's `_next_attack_time`, None when the next consultation starts a new wait.
    next_attack_time: Option<i64>,
}

impl Geometric {
    /// grid2op's `init`, `steps_per_hour` steps to the hour.
    pub fn new(config: &GeometricConfig, steps_per_hour: f64) -> Geometric {
        let per_hour = |hours: f64| steps_per_hour * hours;
        Geometric {
            attack_hazard_rate: 1.0
                / per_hour(config.attack_every_xxx_hour - config.average_attack_duration_hour),
            recovery_rate: 1.0
                / per_hour(
                    config.average_attack_duration_hour - config.minimum_attack_duration_hour,
                ),
            recovery_minimum_duration: per_hour(config.minimum_attack_duration_hour) as usize,
            pmax_pmin_ratio: config.pmax_pmin_ratio,
            horizon: 0,
            schedule: None,
            replay: None,
            counter: 0,
            next_attack_time: None,
        }
    }

    /// grid2op's `reset`: a new episode of `horizon` steps, whose schedule the first consultation
    /// draws.
    pub fn reset(&mut self, horizon: usize) {
        self.horizon = horizon;
        self.schedule = None;
        self.replay = None;
        self.counter = 0;
        self.next_attack_time = None;
    }

    /// Use these waiting times and durations for this episode instead of drawing them.
    pub fn replay_schedule(&mut self, waiting_times: Vec<usize>, durations: Vec<usize>) {
        self.replay = Some((waiting_times, durations));
        self.schedule = None;
    }

    /// This episode's (waiting times, durations), drawn now if they are not yet.
    pub fn schedule(&mut self, rng: &mut Rng) -> (&[usize], &[usize]) {
        if self.schedule.is_none() {
            self.schedule = Some(match self.replay.take() {
                Some(s) => s,
                None => self.draw_schedule(rng),
            });
        }
        let (w, d) = self
            .schedule
            .as_ref()
            .map_or((&[][..], &[][..]), |(w, d)| (w, d));
        (w, d)
    }

    /// grid2op's `sample_attack_times_and_durations`.
    fn draw_schedule(&self, rng: &mut Rng) -> (Vec<usize>, Vec<usize>) {
        let (mut waiting, mut durations) = (Vec::new(), Vec::new());
        let mut t = 0usize;
        while t < self.horizon {
            let wait = geometric(rng, self.attack_hazard_rate);
            t = t.saturating_add(wait);
            if t < self.horizon {
                waiting.push(wait);
                let duration = self
                    .recovery_minimum_duration
                    .saturating_add(geometric(rng, self.recovery_rate));
                durations.push(duration);
                t = t.saturating_add(duration);
            }
        }
        (waiting, durations)
    }

    /// grid2op's `tell_attack_continues`: the next consultation starts a new wait.
    pub fn tell_attack_continues(&mut self) {
        self.next_attack_time = None;
    }

    /// One consultation (grid2op's `attack`): the line to attack now and the attack's duration
    /// (None, None: no attack). `lines` are the attackable lines, `line_connected` and `rho` the
    /// observation the agent acted on, `previous_fails` whether the OpponentSpace refused the
    /// previous attack (too long or over budget).
    pub fn attack(
        &mut self,
        rng: &mut Rng,
        lines: &[usize],
        line_connected: &[bool],
        rho: &[f64],
        previous_fails: bool,
        chooser: Chooser<'_>,
    ) -> (Option<usize>, Option<usize>) {
        let counter = self.counter;
        let (waiting, durations) = self.schedule(rng);
        if counter >= waiting.len() {
            return (None, None);
        }
        let wait = waiting[counter] as i64;
        let duration = durations[counter];
        let refused_duration = counter
            .checked_sub(1)
            .and_then(|k| durations.get(k))
            .map_or(0, |&d| d as i64);
        if previous_fails {
            self.next_attack_time = Some(wait + refused_duration);
        }
        let next = self.next_attack_time.unwrap_or(1 + wait) - 1;
        self.next_attack_time = Some(next);
        if next > 0 {
            return (None, None);
        }
        self.counter += 1;
        let connected = |l: &usize| line_connected.get(*l).copied().unwrap_or(false);
        if lines.is_empty() || !lines.iter().all(connected) {
            return (None, None);
        }
        if lines.len() == 1 {
            return (Some(lines[0]), Some(duration));
        }
        if let Some(choose) = chooser {
            let line = choose(lines).filter(|l| lines.contains(l));
            return (line, line.map(|_| duration));
        }
        let weights = self.rank_weights(lines, rho);
        let total: f64 = weights.iter().sum();
        // numpy's choice(p=...): the first index whose cumulative probability exceeds u.
        let u = (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64 * total;
        let mut acc = 0.0;
        for (l, w) in lines.iter().zip(&weights) {
            acc += w;
            if u < acc {
                return (Some(*l), Some(duration));
            }
        }
        (lines.last().copied(), Some(duration))
    }

    /// exp(beta * rank) per line, rank 0 for the lowest rho (ties in line order: numpy's argsort
    /// of so few values is an insertion sort, which keeps them in order).
    pub fn rank_weights(&self, lines: &[usize], rho: &[f64]) -> Vec<f64> {
        let rho_of = |l: usize| rho.get(l).copied().unwrap_or(0.0);
        let mut order: Vec<usize> = (0..lines.len()).collect();
        order.sort_by(|&a, &b| rho_of(lines[a]).total_cmp(&rho_of(lines[b])));
        let mut rank = vec![0usize; lines.len()];
        for (r, &k) in order.iter().enumerate() {
            rank[k] = r;
        }
        let beta = self.pmax_pmin_ratio.ln() / (lines.len() as f64 - 1.0).max(1.0);
        rank.iter().map(|&r| (beta * r as f64).exp()).collect()
    }
}

/// numpy's geometric law: the number of trials up to the first success, each of probability p
/// (at least 1), drawn by inversion.
fn geometric(rng: &mut Rng, p: f64) -> usize {
    if p >= 1.0 {
        return 1;
    }
    // u in (0, 1]: ln(u) is finite.
    let u = ((rng.next_u64() >> 11) as f64 + 1.0) / (1u64 << 53) as f64;
    let k = (u.ln() / (-p).ln_1p()).ceil();
    if k.is_finite() && k >= 1.0 {
        k.min(usize::MAX as f64) as usize
    } else {
        1
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn icaps() -> Geometric {
        Geometric::new(
            &GeometricConfig {
                attack_every_xxx_hour: 24.0,
                average_attack_duration_hour: 4.0,
                minimum_attack_duration_hour: 1.0,
                pmax_pmin_ratio: 4.0,
            },
            12.0,
        )
    }

    /// The rates grid2op derives from l2rpn_icaps_2021's config.py (printed by grid2op:
    /// 0.004166667, 0.027777778, 12).
    #[test]
    fn rates_follow_the_config_in_hours() {
        let g = icaps();
        assert!((g.attack_hazard_rate - 1.0 / 240.0).abs() < 1e-12);
        assert!((g.recovery_rate - 1.0 / 36.0).abs() < 1e-12);
        assert_eq!(g.recovery_minimum_duration, 12);
    }

    /// The law's mean is 1/p: over many draws the sample mean is within a few percent.
    #[test]
    fn geometric_draws_have_mean_one_over_p() {
        let mut rng = Rng::new(7);
        let n = 20_000;
        let mean = (0..n)
            .map(|_| geometric(&mut rng, 1.0 / 36.0) as f64)
            .sum::<f64>()
            / n as f64;
        assert!((mean - 36.0).abs() < 1.5, "mean {mean}");
        assert!((0..1000).all(|_| geometric(&mut rng, 0.5) >= 1));
    }

    /// Drawn schedules stop at the horizon: every nominal attack time is below it.
    #[test]
    fn drawn_schedule_stays_within_the_horizon() {
        let mut g = icaps();
        let mut rng = Rng::new(3);
        for _ in 0..50 {
            g.reset(287);
            let (w, d) = g.schedule(&mut rng);
            let (w, d) = (w.to_vec(), d.to_vec());
            assert_eq!(w.len(), d.len());
            let mut t = 0;
            for (wait, dur) in w.iter().zip(&d) {
                t += wait;
                assert!(t < 287);
                assert!(*dur > 12);
                t += dur;
            }
        }
    }

    /// Ranks by rho: the most loaded of n lines is pmax_pmin_ratio times as likely as the least.
    #[test]
    fn rank_weights_span_the_pmax_pmin_ratio() {
        let g = icaps();
        let w = g.rank_weights(&[4, 1, 2], &[0.0, 0.9, 0.1, 0.0, 0.5]);
        // ranks: line 4 (0.5) -> 1, line 1 (0.9) -> 2, line 2 (0.1) -> 0
        assert!((w[1] / w[2] - 4.0).abs() < 1e-12);
        assert!((w[0] / w[2] - 2.0).abs() < 1e-12);
    }
}
