//! Reduced action tables, chosen by simulation, for grids whose unitary enumeration is too large
//! to search at every decision (l2rpn_neurips_2020_track1: 66,678 topologies, 65,493 of them at
//! one 17-element substation; the 118-bus grids: 72,487 splits over 118 substations, all screened
//! with `screen_above = 0`). The method, seeded and deterministic for a given build (the stored
//! tables' commands: `data/tables/README.md`):
//!
//! 1. **States.** Runs of `horizon` steps from every `start_every`-th step of the given train
//!    episodes, under the opponent installed on the environment, with a reconnect-when-legal
//!    agent; the states whose max rho reaches `rho_min` are kept by reservoir sampling
//!    (`states` of them, the selection seed's RNG).
//! 2. **Screen.** Substations with more than `screen_above` configurations are searched in full
//!    on the `screen_states` highest-rho states only; the best `screen_keep` of them on each such
//!    state (simulated max rho, game overs left out) join the pool.
//! 3. **Pool.** Every configuration of the other substations, the screened ones, the
//!    redispatch steps (± the ramp and ± half the ramp of every redispatchable generator), on
//!    grids with storage the storage steps (charge and discharge at the unit's max power and at
//!    half of it) and on grids with renewables the curtailment steps ([`CURTAIL_RATIOS`] of
//!    every renewable generator) are simulated (grid2op's `simulate`: forecast injections, the
//!    same rules) on every state.
//! 4. **Cover.** Greedy: the entry that brings the most states, not yet covered, within `within`
//!    of that state's best simulated max rho (ties: the largest total reduction of max rho
//!    against doing nothing, then the lower pool index) is kept, until `size` entries are kept
//!    or no entry covers another state; remaining places go to the entries that are most often
//!    within `within` of the best. A state no pool entry improves on doing nothing is covered.
//!
//! The table is do-nothing, the kept topologies (with the all-on-bus-1 configuration of each of
//! their substations, to undo a split), every line reconnection, the kept redispatch and storage
//! steps, and the kept curtailment steps (with a ratio-1 entry for each of their generators, to
//! lift the limit, which grid2op keeps until changed).

use super::action::Action;
use super::action_table::{ActionTable, TableAction, unitary_topologies};
use super::opponent::Rng;
use super::{Env, EnvError};
use crate::policy::simulation::max_rho;

/// How the reduced table is chosen (module comment).
#[derive(Clone, Debug)]
pub struct SelectOptions {
    /// Topology and redispatch entries kept (besides do-nothing, undo and reconnections).
    pub size: usize,
    pub states: usize,
    pub screen_states: usize,
    pub screen_above: usize,
    pub screen_keep: usize,
    pub rho_min: f64,
    pub within: f64,
    pub horizon: usize,
    pub start_every: usize,
    pub seed: u64,
    pub threads: usize,
}

impl Default for SelectOptions {
    fn default() -> Self {
        SelectOptions {
            size: 250,
            states: 120,
            screen_states: 4,
            screen_above: 1000,
            screen_keep: 150,
            rho_min: 0.9,
            within: 0.02,
            horizon: 288,
            start_every: 96,
            seed: 0,
            threads: 2,
        }
    }
}

/// What a selection did, for the report the tool prints.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct SelectReport {
    pub runs: usize,
    pub steps_run: usize,
    pub eligible_states: usize,
    pub states: usize,
    pub screened_candidates: usize,
    pub pool: usize,
    pub simulations: usize,
    /// States whose best pool entry improves on doing nothing, and how many of them the kept
    /// entries cover.
    pub improvable_states: usize,
    pub covered_states: usize,
    /// Mean over states of (do-nothing max rho − best kept entry's), and of the best pool entry's.
    pub mean_reduction_kept: f64,
    pub mean_reduction_pool: f64,
    pub seconds: f64,
}

/// One candidate's simulated max rho from one state; game overs are infinite, illegal actions
/// count as doing nothing.
fn simulated(env: &mut Env, action: &Action, nothing: f64) -> Result<f64, EnvError> {
    let r = env.simulate(action)?;
    if r.info.is_illegal || r.info.is_ambiguous {
        return Ok(nothing);
    }
    Ok(r.obs.as_ref().map_or(f64::INFINITY, max_rho))
}

/// Simulate every candidate on every state, on `threads` threads: `out[s][k]`.
fn simulate_matrix(
    states: &mut [Env],
    candidates: &[Action],
    threads: usize,
) -> Result<Vec<Vec<f64>>, EnvError> {
    let chunk = states.len().div_ceil(threads.max(1)).max(1);
    let results: Vec<Result<Vec<Vec<f64>>, EnvError>> = std::thread::scope(|scope| {
        let handles: Vec<_> = states
            .chunks_mut(chunk)
            .map(|part| {
                scope.spawn(move || {
                    part.iter_mut()
                        .map(|env| {
                            let nothing = Action::do_nothing(&env.layout);
                            let dn = env
                                .simulate(&nothing)?
                                .obs
                                .as_ref()
                                .map_or(f64::INFINITY, max_rho);
                            candidates
                                .iter()
                                .map(|a| simulated(env, a, dn))
                                .collect::<Result<Vec<f64>, EnvError>>()
                        })
                        .collect()
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| {
                h.join()
                    .unwrap_or_else(|_| Err(EnvError::Usage("a simulation thread panicked".into())))
            })
            .collect()
    });
    let mut out = Vec::with_capacity(states.len());
    for r in results {
        out.extend(r?);
    }
    Ok(out)
}

/// The do-nothing simulation of each state.
fn do_nothing_rho(states: &mut [Env]) -> Result<Vec<f64>, EnvError> {
    states
        .iter_mut()
        .map(|env| {
            let nothing = Action::do_nothing(&env.layout);
            Ok(env
                .simulate(&nothing)?
                .obs
                .as_ref()
                .map_or(f64::INFINITY, max_rho))
        })
        .collect()
}

/// Step 1: the sampled states (clones of the environment at each).
fn sample_states(
    env: &mut Env,
    runs: &[(usize, usize, usize)],
    opts: &SelectOptions,
    report: &mut SelectReport,
) -> Result<Vec<Env>, EnvError> {
    let mut rng = Rng::new(opts.seed);
    let mut kept: Vec<Env> = Vec::new();
    for (k, &(chronic, start, steps)) in runs.iter().enumerate() {
        let seed = opts.seed.wrapping_mul(1_000_003).wrapping_add(k as u64);
        env.reset(chronic, start, Some(steps), seed)?;
        report.runs += 1;
        while !env.is_done() {
            let obs = env.observation();
            if max_rho(obs) >= opts.rho_min {
                report.eligible_states += 1;
                let seen = report.eligible_states;
                if kept.len() < opts.states {
                    kept.push(env.clone());
                } else {
                    let j = rng.below(seen);
                    if j < opts.states {
                        kept[j] = env.clone();
                    }
                }
            }
            let mut action = Action::do_nothing(&env.layout);
            if let Some(l) = (0..env.layout.n_line).find(|&l| {
                !obs.line_status[l] && obs.time_before_cooldown_line.get(l).copied() == Some(0)
            }) {
                action.set_line_status[l] = 1;
            }
            let r = env.step(&action)?;
            report.steps_run += 1;
            env.recycle(r);
        }
    }
    report.states = kept.len();
    Ok(kept)
}

/// The runs of step 1 inside the given episodes: from every `start_every`-th step of each, at
/// most `horizon` steps and not past its end.
pub fn runs_of(
    episodes: &[super::split::Episode],
    opts: &SelectOptions,
) -> Vec<(usize, usize, usize)> {
    let mut out = Vec::new();
    for ep in episodes {
        let mut offset = 0;
        while offset + 1 < ep.length {
            out.push((
                ep.chronic,
                ep.start + offset,
                opts.horizon.min(ep.length - offset),
            ));
            offset += opts.start_every.max(1);
        }
    }
    out
}

/// The redispatch candidates: ± ramp and ± half the ramp (0.1 MW steps) of every redispatchable
/// generator.
fn redispatch_candidates(env: &Env) -> Vec<TableAction> {
    let mut out = Vec::new();
    for (g, c) in env.gens.iter().enumerate() {
        if !c.redispatchable() {
            continue;
        }
        for (ramp, sign) in [(c.max_ramp_up, 1.0), (c.max_ramp_down, -1.0)] {
            for frac in [1.0, 0.5] {
                let mw = (ramp * frac * 10.0).floor() / 10.0;
                if mw > 0.0 {
                    out.push(TableAction::Redispatch {
                        generator: g,
                        mw: sign * mw,
                    });
                }
            }
        }
    }
    out
}

/// The curtailment limits (ratios of Pmax) offered on every renewable generator.
pub const CURTAIL_RATIOS: [f64; 2] = [0.5, 0.0];

/// The storage candidates: charge at max_p_absorb and half of it, discharge at max_p_prod and
/// half of it (0.1 MW steps), of every storage unit.
fn storage_candidates(env: &Env) -> Vec<TableAction> {
    let mut out = Vec::new();
    for (unit, c) in env.storage.iter().enumerate() {
        for (max, sign) in [(c.max_p_absorb_mw, 1.0), (c.max_p_prod_mw, -1.0)] {
            for frac in [1.0, 0.5] {
                let mw = (max * frac * 10.0).floor() / 10.0;
                if mw > 0.0 {
                    out.push(TableAction::Storage {
                        unit,
                        mw: sign * mw,
                    });
                }
            }
        }
    }
    out
}

/// The curtailment candidates: [`CURTAIL_RATIOS`] of every renewable generator.
fn curtail_candidates(env: &Env) -> Vec<TableAction> {
    env.gens
        .iter()
        .enumerate()
        .filter(|(_, c)| c.renewable())
        .flat_map(|(generator, _)| {
            CURTAIL_RATIOS
                .iter()
                .map(move |&ratio| TableAction::Curtail { generator, ratio })
        })
        .collect()
}

/// The kept pool entries (`chosen`, in pool order) that `unit_of` maps to a unit (substation,
/// generator), unit by unit in the order they first appear, each unit's entries after `reset`
/// of it (the entry that undoes them).
fn grouped_with_reset(
    chosen: &[usize],
    pool: &[TableAction],
    unit_of: impl Fn(&TableAction) -> Option<usize>,
    reset: impl Fn(usize) -> TableAction,
) -> Vec<TableAction> {
    let mut units: Vec<usize> = chosen.iter().filter_map(|&k| unit_of(&pool[k])).collect();
    units.dedup();
    let mut out = Vec::new();
    for unit in units {
        out.push(reset(unit));
        out.extend(
            chosen
                .iter()
                .filter(|&&k| unit_of(&pool[k]) == Some(unit))
                .map(|&k| pool[k].clone()),
        );
    }
    out
}

/// Choose the reduced table (module comment). `runs` are (chronic, start row, steps) of train
/// episodes ([`runs_of`]); the opponent installed on `env` attacks during the runs.
pub fn select(
    env: &mut Env,
    runs: &[(usize, usize, usize)],
    opts: &SelectOptions,
) -> Result<(ActionTable, SelectReport), EnvError> {
    let started = std::time::Instant::now();
    let mut report = SelectReport::default();
    let mut states = sample_states(env, runs, opts, &mut report)?;
    if states.is_empty() {
        return Err(EnvError::Usage(format!(
            "no state with max rho ≥ {} in {} runs of {} steps: lower the threshold or add runs",
            opts.rho_min, report.runs, opts.horizon
        )));
    }
    let layout = env.layout.clone();
    let dn = do_nothing_rho(&mut states)?;

    // Step 2: screen the large substations on the highest-rho states.
    let mut order: Vec<usize> = (0..states.len()).collect();
    order.sort_by(|&a, &b| dn[b].total_cmp(&dn[a]).then(a.cmp(&b)));
    let mut pool: Vec<TableAction> = Vec::new();
    for sub in 0..layout.n_sub {
        let configs = unitary_topologies(&layout, sub, false);
        if configs.len() > opts.screen_above {
            let candidates: Vec<TableAction> = configs
                .into_iter()
                .filter(|b| b.iter().any(|&x| x != 1))
                .map(|buses| TableAction::SetSubstation { sub, buses })
                .collect();
            let actions: Vec<Action> = candidates.iter().map(|a| a.to_action(&layout)).collect();
            let screen: Vec<usize> = order.iter().copied().take(opts.screen_states).collect();
            let mut screened: Vec<Env> = screen.iter().map(|&s| states[s].clone()).collect();
            let rho = simulate_matrix(&mut screened, &actions, opts.threads)?;
            report.simulations += rho.len() * actions.len();
            let mut keep = vec![false; candidates.len()];
            for row in &rho {
                let mut idx: Vec<usize> = (0..row.len()).filter(|&k| row[k].is_finite()).collect();
                idx.sort_by(|&a, &b| row[a].total_cmp(&row[b]).then(a.cmp(&b)));
                for &k in idx.iter().take(opts.screen_keep) {
                    keep[k] = true;
                }
            }
            report.screened_candidates += candidates.len();
            pool.extend(
                candidates
                    .into_iter()
                    .zip(keep)
                    .filter(|(_, k)| *k)
                    .map(|(a, _)| a),
            );
        } else {
            pool.extend(
                configs
                    .into_iter()
                    .filter(|b| b.iter().any(|&x| x != 1))
                    .map(|buses| TableAction::SetSubstation { sub, buses }),
            );
        }
    }
    pool.extend(redispatch_candidates(env));
    pool.extend(storage_candidates(env));
    pool.extend(curtail_candidates(env));
    report.pool = pool.len();

    // Step 3: the pool on every state.
    let actions: Vec<Action> = pool.iter().map(|a| a.to_action(&layout)).collect();
    let rho = simulate_matrix(&mut states, &actions, opts.threads)?;
    report.simulations += rho.len() * actions.len();

    // Step 4: greedy cover.
    let best: Vec<f64> = rho
        .iter()
        .zip(&dn)
        .map(|(row, &d)| row.iter().copied().fold(d, f64::min))
        .collect();
    let improvable: Vec<bool> = best.iter().zip(&dn).map(|(b, d)| b + 1e-9 < *d).collect();
    report.improvable_states = improvable.iter().filter(|&&x| x).count();
    let near = |s: usize, k: usize| improvable[s] && rho[s][k] <= best[s] + opts.within;
    let reduction = |s: usize, k: usize| {
        let d = if dn[s].is_finite() { dn[s] } else { 10.0 };
        if rho[s][k].is_finite() {
            (d - rho[s][k]).max(0.0)
        } else {
            0.0
        }
    };
    let mut covered: Vec<bool> = improvable.iter().map(|&x| !x).collect();
    let mut chosen: Vec<usize> = Vec::new();
    let mut taken = vec![false; pool.len()];
    while chosen.len() < opts.size {
        let mut pick: Option<(usize, f64, usize)> = None;
        for k in (0..pool.len()).filter(|&k| !taken[k]) {
            let (mut n, mut gain) = (0usize, 0.0f64);
            for s in (0..states.len()).filter(|&s| !covered[s]) {
                if near(s, k) {
                    n += 1;
                    gain += reduction(s, k);
                }
            }
            if n > 0 && pick.is_none_or(|(bn, bg, _)| n > bn || (n == bn && gain > bg + 1e-12)) {
                pick = Some((n, gain, k));
            }
        }
        let Some((_, _, k)) = pick else { break };
        taken[k] = true;
        chosen.push(k);
        for (s, c) in covered.iter_mut().enumerate() {
            *c = *c || near(s, k);
        }
    }
    report.covered_states = covered
        .iter()
        .zip(&improvable)
        .filter(|(c, i)| **c && **i)
        .count();
    if chosen.len() < opts.size {
        let mut rest: Vec<(usize, usize, f64)> = (0..pool.len())
            .filter(|&k| !taken[k])
            .map(|k| {
                let n = (0..states.len()).filter(|&s| near(s, k)).count();
                let gain: f64 = (0..states.len()).map(|s| reduction(s, k)).sum();
                (k, n, gain)
            })
            .filter(|&(_, n, gain)| n > 0 || gain > 0.0)
            .collect();
        rest.sort_by(|a, b| b.1.cmp(&a.1).then(b.2.total_cmp(&a.2)).then(a.0.cmp(&b.0)));
        chosen.extend(rest.iter().take(opts.size - chosen.len()).map(|r| r.0));
    }
    let n = states.len() as f64;
    let finite = |x: f64| if x.is_finite() { x } else { 10.0 };
    report.mean_reduction_pool = (0..states.len())
        .map(|s| finite(dn[s]) - finite(best[s]))
        .sum::<f64>()
        / n;
    report.mean_reduction_kept = (0..states.len())
        .map(|s| {
            let b = chosen.iter().map(|&k| rho[s][k]).fold(dn[s], f64::min);
            finite(dn[s]) - finite(b)
        })
        .sum::<f64>()
        / n;

    // The table, in enumeration order.
    chosen.sort_unstable();
    let mut actions = vec![TableAction::DoNothing];
    actions.extend(grouped_with_reset(
        &chosen,
        &pool,
        |a| match a {
            TableAction::SetSubstation { sub, .. } => Some(*sub),
            _ => None,
        },
        |sub| TableAction::SetSubstation {
            sub,
            buses: vec![1; layout.sub_info[sub]],
        },
    ));
    actions.extend((0..layout.n_line).map(|line| TableAction::Reconnect { line }));
    actions.extend(
        chosen
            .iter()
            .filter(|&&k| {
                matches!(
                    pool[k],
                    TableAction::Redispatch { .. } | TableAction::Storage { .. }
                )
            })
            .map(|&k| pool[k].clone()),
    );
    actions.extend(grouped_with_reset(
        &chosen,
        &pool,
        |a| match a {
            TableAction::Curtail { generator, .. } => Some(*generator),
            _ => None,
        },
        |generator| TableAction::Curtail {
            generator,
            ratio: 1.0,
        },
    ));
    report.seconds = started.elapsed().as_secs_f64();
    Ok((
        ActionTable {
            version: 1,
            grid: env.base.name.clone(),
            actions,
        },
        report,
    ))
}
