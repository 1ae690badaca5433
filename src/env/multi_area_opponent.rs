//! grid2op's `GeometricOpponentMultiArea` (l2rpn_idf_2023's): one `GeometricOpponent` per area,
//! each with its own attackable lines, schedule and random stream, their attacks combined. Every
//! consultation counts each area's attack down; an area whose attack is over (or that is not
//! attacking) is consulted as a lone geometric opponent would be, one still attacking is told its
//! attack continues and keeps its line out. An area's attack of duration d holds its line d + 1
//! steps (grid2op sets the area's counter to d, then attacks while it counts down to 0). The
//! combined attack is given to grid2op's `OpponentSpace` with duration 1, so the space consults
//! the opponent at every step and charges the budget one per attacked line per step.
//! Draws come from gridsentry's RNG; a test replays grid2op's schedules with
//! [`MultiArea::replay_schedules`] and its lines with the step's chooser (asked once per area
//! that draws a line, with that area's lines).

use super::geometric_opponent::Geometric;
use super::opponent::{Chooser, Rng};
use crate::grid::dataset_features::GeometricConfig;

/// One area's opponent.
#[derive(Clone, Debug)]
pub struct Area {
    /// The area's attackable lines (the opponent's order).
    pub lines: Vec<usize>,
    pub geometric: Geometric,
    rng: Rng,
    /// grid2op's `_new_attack_time_counters[area]`: -1 when the area may attack, else the steps
    /// its attack goes on after this one.
    counter: i64,
    /// grid2op's `_previous_attacks[area]`: the line the area attacks.
    previous: Option<usize>,
}

/// A line the multi-area opponent attacks this step.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct AreaAttack {
    pub area: usize,
    pub line: usize,
    /// Steps the line stays attacked, this one included.
    pub remaining: usize,
    /// True on the area's attack's first step.
    pub started: bool,
}

#[derive(Clone, Debug)]
pub struct MultiArea {
    pub areas: Vec<Area>,
}

impl MultiArea {
    /// grid2op's `init`: every area's geometric opponent with the same arguments, `steps_per_hour`
    /// steps to the hour.
    pub fn new(area_lines: Vec<Vec<usize>>, config: &GeometricConfig, steps_per_hour: f64) -> Self {
        MultiArea {
            areas: area_lines
                .into_iter()
                .map(|lines| Area {
                    lines,
                    geometric: Geometric::new(config, steps_per_hour),
                    rng: Rng::new(0),
                    counter: -1,
                    previous: None,
                })
                .collect(),
        }
    }

    /// grid2op's `reset` for an episode of `horizon` steps; each area's stream is seeded from
    /// `rng` (as grid2op seeds each area from the opponent's own generator).
    pub fn reset(&mut self, rng: &mut Rng, horizon: usize) {
        for a in &mut self.areas {
            a.rng = Rng::new(rng.next_u64());
            a.geometric.reset(horizon);
            a.counter = -1;
            a.previous = None;
        }
    }

    /// Use these (waiting times, durations) per area for this episode instead of drawing them.
    pub fn replay_schedules(&mut self, schedules: Vec<(Vec<usize>, Vec<usize>)>) {
        for (a, (waiting, durations)) in self.areas.iter_mut().zip(schedules) {
            a.geometric.replay_schedule(waiting, durations);
        }
    }

    /// One consultation (grid2op's `attack`): the lines attacked this step, areas in order.
    /// `line_connected` and `rho` are the observation the agent acted on, `previous_fails`
    /// whether the OpponentSpace refused the previous combined attack.
    pub fn attack(
        &mut self,
        line_connected: &[bool],
        rho: &[f64],
        previous_fails: bool,
        mut chooser: Chooser<'_>,
    ) -> Vec<AreaAttack> {
        let mut out = Vec::new();
        for (k, a) in self.areas.iter_mut().enumerate() {
            a.counter = (a.counter - 1).max(-1);
            if a.counter == -1 {
                let choose: Chooser<'_> = match chooser.as_mut() {
                    Some(c) => Some(&mut **c),
                    None => None,
                };
                let (line, duration) = a.geometric.attack(
                    &mut a.rng,
                    &a.lines,
                    line_connected,
                    rho,
                    previous_fails,
                    choose,
                );
                a.previous = None;
                if let (Some(line), Some(duration)) = (line, duration) {
                    a.counter = duration as i64;
                    a.previous = Some(line);
                    out.push(AreaAttack {
                        area: k,
                        line,
                        remaining: duration + 1,
                        started: true,
                    });
                }
            } else {
                a.geometric.tell_attack_continues();
                if let Some(line) = a.previous {
                    out.push(AreaAttack {
                        area: k,
                        line,
                        remaining: a.counter as usize + 1,
                        started: false,
                    });
                }
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn idf() -> MultiArea {
        let config = GeometricConfig {
            attack_every_xxx_hour: 32.0,
            average_attack_duration_hour: 2.0,
            minimum_attack_duration_hour: 1.0,
            pmax_pmin_ratio: 4.0,
        };
        MultiArea::new(vec![vec![0, 1], vec![2, 3]], &config, 12.0)
    }

    /// Area 0 waits 3 steps (its attack falls at its 4th consultation, step 4) and attacks for 4
    /// (held 5 steps: counters 4..0), area 1 waits 5 and attacks for 2 (held 3); after its attack
    /// an area's next wait starts at its first consultation (step 9: attack at step 11).
    #[test]
    fn areas_attack_on_their_own_timing_and_hold_duration_plus_one_steps() {
        let mut m = idf();
        let mut rng = Rng::new(1);
        m.reset(&mut rng, 100);
        m.replay_schedules(vec![(vec![3, 2], vec![4, 1]), (vec![5], vec![2])]);
        let connected = [true; 4];
        let rho = [0.1, 0.2, 0.3, 0.4];
        let mut seen = Vec::new();
        for t in 1..=14 {
            let mut pick = |c: &[usize]| c.first().copied();
            let lines: Vec<(usize, usize, bool)> = m
                .attack(&connected, &rho, false, Some(&mut pick))
                .iter()
                .map(|a| (a.line, a.remaining, a.started))
                .collect();
            seen.push((t, lines));
        }
        let expect = |t: usize| -> Vec<(usize, usize, bool)> {
            let mut v = Vec::new();
            if (4..=8).contains(&t) {
                v.push((0, 9 - t, t == 4));
            }
            if (11..=12).contains(&t) {
                v.push((0, 13 - t, t == 11));
            }
            if (6..=8).contains(&t) {
                v.push((2, 9 - t, t == 6));
            }
            v
        };
        for (t, lines) in seen {
            assert_eq!(lines, expect(t), "step {t}");
        }
    }
}
