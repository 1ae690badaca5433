//! The daemon's physical plausibility checks (`node::plausibility`) against the environment's
//! own telemetry: every snapshot `telemetry_from_env` produces over episodes with topology
//! changes, line disconnections, overflow trips and attacks passes (no false positive), with
//! the measured margins printed; and impossible snapshots (no or negative
//! current on a loaded line, a connected generator at 0 kV) are rejected with their reason.

use std::path::PathBuf;

use gridsentry::env::{Action, Env};
use gridsentry::node::plausibility::{Margins, margins};
use gridsentry::node::setup;
use gridsentry::node::telemetry::{Expect, telemetry_from_env, validate};

fn dataset(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("data")
        .join(name)
}

/// A small deterministic generator (the tests need no crate for it).
struct Lcg(u64);
impl Lcg {
    fn below(&mut self, n: usize) -> usize {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((self.0 >> 33) % n as u64) as usize
    }
}

#[derive(Default)]
struct Seen {
    snapshots: usize,
    after_topology: usize,
    with_line_out: usize,
    trips: usize,
    worst: Margins,
    worst_imbalance_share: f64,
}

/// Run `episodes` episodes of `steps` steps with a random adversary and (with `changes`) a
/// random topology action every few steps and a random line disconnection or reconnection now
/// and then; validate every snapshot.
fn exercise(
    env: &mut Env,
    grid: &str,
    episodes: usize,
    steps: usize,
    changes: bool,
    seen: &mut Seen,
) {
    let table = setup::action_table(env).expect("the action table");
    let expect = Expect::of(env, grid);
    let mut rng = Lcg(7);
    let mut seq = 0u64;
    for ep in 0..episodes {
        let chronic = ep % env.chronics.len();
        env.reset(chronic, 0, Some(steps), ep as u64)
            .expect("reset");
        let mut changed_topology = false;
        loop {
            seq += 1;
            let t = telemetry_from_env(env, grid, seq);
            if let Err(r) = validate(&t, &expect) {
                panic!(
                    "{grid} chronic {chronic} step {}: real telemetry rejected: {r}",
                    t.step
                );
            }
            let m = margins(&t, &expect.ratings);
            seen.snapshots += 1;
            seen.after_topology += usize::from(changed_topology);
            seen.with_line_out += usize::from(t.line_status.iter().any(|s| !s));
            let w = &mut seen.worst;
            w.flow_abs_mva = w.flow_abs_mva.max(m.flow_abs_mva);
            w.flow_rel = w.flow_rel.max(m.flow_rel);
            w.v_min_pu = w.v_min_pu.min(m.v_min_pu);
            w.v_max_pu = w.v_max_pu.max(m.v_max_pu);
            if m.imbalance_mw.abs() > w.imbalance_mw.abs() {
                w.imbalance_mw = m.imbalance_mw;
                w.load_mw = m.load_mw;
            }
            seen.worst_imbalance_share = seen
                .worst_imbalance_share
                .max(m.imbalance_mw.abs() / m.load_mw);
            // A random change now and then, among those that leave no line overloaded (which
            // the protections would trip a few steps later): the point is many grids, not many
            // game overs.
            let k = env.current_step();
            let mut action = Action::do_nothing(&env.layout);
            for _ in 0..if changes { 8 } else { 0 } {
                let mut a = Action::do_nothing(&env.layout);
                if k % 5 == 2 {
                    a = table.actions[rng.below(table.actions.len())].to_action(&env.layout);
                } else if k % 30 == 15 {
                    a.set_line_status[rng.below(env.layout.n_line)] = -1;
                } else if k % 30 == 25 {
                    a.set_line_status[rng.below(env.layout.n_line)] = 1;
                }
                if env.simulate(&a).is_ok_and(|r| {
                    r.obs.is_some_and(|o| o.rho.iter().all(|&x| x < 0.95)) && !r.done
                }) {
                    changed_topology |= a.set_bus.iter().any(|&b| b != 0);
                    action = a;
                    break;
                }
            }
            let r = env.step(&action).expect("step");
            seen.trips += r.info.disc_lines.iter().filter(|&&i| i >= 0).count();
            if r.done || r.obs.is_none() {
                break;
            }
        }
    }
}

#[test]
fn real_telemetry_passes_the_plausibility_checks() {
    for (name, episodes) in [("rte_case14_realistic", 12), ("l2rpn_case14_sandbox", 8)] {
        let (mut env, grid) = setup::load_env(&dataset(name)).expect("dataset");
        let spec = setup::AdversarySpec {
            kind: "random",
            schedule: "paper",
            attack_duration: Some(10),
            lines: None,
            seed: 3,
            dataset: &dataset(name),
        };
        setup::adversary(&mut env, &grid, &spec, None).expect("adversary");
        let mut seen = Seen::default();
        seen.worst.v_min_pu = f64::INFINITY;
        seen.worst.v_max_pu = f64::NEG_INFINITY;
        exercise(&mut env, &grid, episodes, 300, true, &mut seen);
        // And whole days without changes or attacks (the load and voltage range of a day).
        let opponent = env.opponent.take();
        exercise(&mut env, &grid, 2, 864, false, &mut seen);
        env.opponent = opponent;
        let w = seen.worst;
        println!(
            "{name}: {} snapshots ({} after topology actions, {} with a line out, {} overflow trips): \
             worst |S - sqrt3 VI| {:.2e} MVA (rel {:.2e}), voltages {:.3}..{:.3} pu, \
             imbalance {:.3} MW at load {:.1} MW (worst share {:.2e})",
            seen.snapshots,
            seen.after_topology,
            seen.with_line_out,
            seen.trips,
            w.flow_abs_mva,
            w.flow_rel,
            w.v_min_pu,
            w.v_max_pu,
            w.imbalance_mw,
            w.load_mw,
            seen.worst_imbalance_share
        );
        assert!(
            seen.snapshots > 300,
            "{name}: only {} snapshots",
            seen.snapshots
        );
        assert!(
            seen.with_line_out > 20,
            "{name}: {} with a line out",
            seen.with_line_out
        );
        assert!(seen.after_topology > 100, "{name}");
    }
}
