//! One simulation of a candidate for the decision path: which one (`SimKey`: a table action,
//! optionally with an attackable line tripped in the same step), what the decision keeps of it
//! (`SimSummary`), and `simulate_key`, from the live state and the key to that summary. The agent
//! (`policy::agent`) and its speculation worker (`policy::speculate`) both simulate through
//! `simulate_key` and import it from here, neither from the other. Its contract, a pure function
//! of the live state and the key (the same bits on either thread), is stated in
//! `policy::speculate` and held by `tests/agent_speculation.rs`.

use super::exposure::ExposureCheck;
use crate::env::{Action, Env, Observation};

/// The largest rho over connected lines (0 when none).
pub fn max_rho(obs: &Observation) -> f64 {
    obs.rho
        .iter()
        .zip(&obs.line_status)
        .filter(|(_, on)| **on)
        .map(|(r, _)| *r)
        .fold(0.0, f64::max)
}

/// One simulation: table action `index`, with attackable line `outage` tripped in the same step
/// (the guard's N-1 check) or none.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct SimKey {
    pub index: usize,
    pub outage: Option<usize>,
}

/// What the decision path keeps of one simulation.
#[derive(Clone, Debug, PartialEq)]
pub enum SimSummary {
    /// The simulation itself failed (e.g. the action does not apply to this state).
    Failed(String),
    Done {
        /// Max rho of the predicted state; `None` when the prediction is a game over.
        max_rho: Option<f64>,
        illegal: bool,
        ambiguous: bool,
        exception: String,
        /// Attackable lines exposed in the predicted state (topological check), when weighed.
        exposed: u32,
        /// MW the predicted step's generator balancing was from infeasible (`StepInfo`).
        ramp_slack_mw: Option<f64>,
    },
}

/// What an outage simulation says of its candidate: 1 when the outage overloads a line (which
/// trips within 3 steps unless fixed), 2 for a game over or a failed simulation, else 0; and its
/// max rho (infinite for a game over or a failure). The planner's fatal counts add these up.
pub fn outage_hit(summary: &SimSummary) -> (u32, f64) {
    match summary {
        SimSummary::Done {
            max_rho: Some(m), ..
        } => (u32::from(*m >= 1.0), *m),
        SimSummary::Done { max_rho: None, .. } | SimSummary::Failed(_) => (2, f64::INFINITY),
    }
}

/// Whether tripping `line` changes the simulation of `action` from the live state of `env`:
/// the line is connected now, or the action reconnects it (an attack in force goes on whatever
/// the agent does: `Env::simulate_with_outage`). An outage scan skips the others, whose
/// simulation would be the one without an outage.
pub fn outage_applies(env: &Env, action: &Action, line: usize) -> bool {
    match env.observation().line_status.get(line) {
        Some(true) => true,
        Some(false) => action.reconnects(&env.layout, line),
        None => false,
    }
}

/// Simulate `key` on `env` (already in the live state). `exposure` is given when the guard
/// weighs the exposure of the predicted state (only for simulations without an outage).
pub fn simulate_key(
    env: &mut Env,
    actions: &[Action],
    key: SimKey,
    exposure: Option<(&mut ExposureCheck, &[usize])>,
) -> SimSummary {
    let Some(action) = actions.get(key.index) else {
        return SimSummary::Failed(format!("no action {} in the table", key.index));
    };
    match env.simulate_with_outage(action, key.outage) {
        Ok(r) => {
            let exposed = match (&r.obs, exposure, key.outage) {
                (Some(o), Some((check, attackable)), None) => {
                    check.count(&env.layout, o, attackable)
                }
                _ => 0,
            };
            let summary = SimSummary::Done {
                max_rho: r.obs.as_ref().map(max_rho),
                illegal: r.info.is_illegal,
                ambiguous: r.info.is_ambiguous,
                exception: r.info.exception.join("; "),
                exposed,
                ramp_slack_mw: r.info.ramp_slack_mw,
            };
            env.recycle(r);
            summary
        }
        Err(e) => SimSummary::Failed(e.to_string()),
    }
}
