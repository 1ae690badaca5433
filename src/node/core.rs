//! The two nodes' logic, free of any transport: `DaemonCore` turns a telemetry snapshot into a
//! recommendation (validation, history discontinuities, the agent, counters and latencies) and
//! `SimCore` replays a scenario (the environment with its adversary), applies the
//! recommendations it is given and reports what happened as events. The async runners in
//! `node::run` move their messages over the transports; `eval` calls them directly, so the
//! closed loop over topics and the in-process evaluation share every decision.
//!
//! **Sequence contract**: per source (the publisher, as the transport identifies it), in
//! `node::sequence`.
//!
//! Stamps beyond `daemon.max_future_ms` ahead of the daemon's clock (`future_stamp`) or older
//! than `daemon.max_age_ms` (`stale`) are rejected first, so a far-future stamp cannot make
//! the restart rule hold every later snapshot back. Nothing here feeds `NodeStatus.dropped`.
//!
//! **Reason codes** (the keys of `NodeStatus.reject_reasons`; this list is their one place):
//! `unknown_grid`, `wrong_length`, `non_finite`, `bad_value` (`node::telemetry::validate`);
//! `negative_current`, `flow_mismatch`, `disconnected_flow`, `voltage_out_of_range`,
//! `power_imbalance` (`node::plausibility`); `duplicate`, `out_of_order`, `seq_jump`
//! (`node::sequence`); `stale`, `future_stamp`, `policy_error` and `superseded` (dropped from the
//! input queue, never decided) here; `undecodable` and `grid_info_mismatch` (`node::run`).
//!
//! **Rejection log.** Every rejection is counted in `NodeStatus.reject_reasons`; the WARN log
//! says at most one line per reason per [`REJECT_LOG_WINDOW`] (`crate::logging`): the first
//! rejection in full, then how many followed and the latest.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use super::sequence::{SeqRules, Sequences};
use super::telemetry::{self, Expect, Reject};
use crate::env::{Action, Env, StepResult};
use crate::logging::{RateLimited, Say};
use crate::msgs::Source;
use crate::msgs::{
    GridAction, GridEvent, GridInfo, GridTelemetry, Message, NodeStatus, Recommendation, Time,
    event_kind, now_ns,
};
use crate::policy::adversary::LearnedAdversary;
use crate::policy::agent::{Agent, finite_or_max};

/// Latency samples kept for the status percentiles.
const LATENCY_WINDOW: usize = 4096;

/// At most one WARN line per rejection reason this often.
pub const REJECT_LOG_WINDOW: Duration = crate::logging::LOG_WINDOW;

/// The rate limit of the rejection WARN lines, per reason code.
#[derive(Debug, Default)]
pub struct RejectLog {
    limits: RateLimited<&'static str>,
}

impl RejectLog {
    /// The line to log for this rejection, if any: the first of a reason in full, then nothing
    /// until [`REJECT_LOG_WINDOW`] has passed, then one line with the count since.
    pub fn note(&mut self, r: &Reject, now: Instant) -> Option<String> {
        Some(match self.limits.note(&r.code, &r.detail, now)? {
            Say::First => format!("rejected input: {r}"),
            Say::Repeated { count, secs } => format!(
                "rejected {count} inputs ({}) in the last {secs:.1} s; latest: {}",
                r.code, r.detail
            ),
        })
    }

    /// The count lines of windows that have passed with rejections not yet logged (called on
    /// the status tick, so a burst that stops is still reported); quiet windows are closed.
    pub fn flush(&mut self, now: Instant) -> Vec<String> {
        self.limits
            .flush(now)
            .into_iter()
            .map(|p| {
                format!(
                    "rejected {} inputs ({}) in the last {:.1} s; latest: {}",
                    p.count, p.key, p.secs, p.latest
                )
            })
            .collect()
    }
}

pub struct DaemonCore {
    pub agent: Agent,
    pub expect: Expect,
    pub info: GridInfo,
    /// Snapshots older than this are stale (0 = no limit).
    pub max_age_ms: u64,
    /// Snapshots stamped further ahead of the daemon's clock than this are rejected (0 = no
    /// limit).
    pub max_future_ms: u64,
    /// Largest accepted forward step of the sequence number (0 = any).
    pub seq_window: u64,
    /// Consecutive consistent jumps that resynchronise the sequence.
    pub seq_resync: u32,
    /// Telemetry snapshots the daemon keeps waiting (oldest dropped first, `superseded`).
    pub input_queue: usize,
    /// The sequence state per source.
    pub sequences: Sequences,
    log: RejectLog,
    last_step: Option<(String, u32)>,
    pub received: u64,
    pub rejected: u64,
    pub published: u64,
    pub dropped: u64,
    pub reasons: BTreeMap<String, u64>,
    pub last_error: String,
    latencies: Vec<u64>,
    next_latency: usize,
    started: std::time::Instant,
    /// Sums over all recommendations (µs): end to end in the daemon, ONNX inference, simulation.
    pub total_latency_us: u64,
    pub total_inference_us: u64,
    pub total_simulation_us: u64,
}

impl DaemonCore {
    /// A daemon with `max_age_ms` and the other input rules at their `[daemon]` defaults
    /// ([`DaemonCore::configure`] sets them from a config).
    pub fn new(mut agent: Agent, info: GridInfo, expect: Expect, max_age_ms: u64) -> DaemonCore {
        let d = crate::config::DaemonConfig::default();
        agent.attackable = info
            .attackable_lines
            .iter()
            .filter_map(|&l| usize::try_from(l).ok())
            .filter(|&l| l < info.line_names.len())
            .collect();
        DaemonCore {
            agent,
            expect,
            info,
            max_age_ms,
            max_future_ms: d.max_future_ms,
            seq_window: d.seq_window,
            seq_resync: d.seq_resync,
            input_queue: d.input_queue,
            sequences: Sequences::default(),
            log: RejectLog::default(),
            last_step: None,
            received: 0,
            rejected: 0,
            published: 0,
            dropped: 0,
            reasons: BTreeMap::new(),
            last_error: String::new(),
            latencies: Vec::with_capacity(LATENCY_WINDOW),
            next_latency: 0,
            started: std::time::Instant::now(),
            total_latency_us: 0,
            total_inference_us: 0,
            total_simulation_us: 0,
        }
    }

    /// Take the input rules of a `[daemon]` config section.
    pub fn configure(&mut self, d: &crate::config::DaemonConfig) {
        self.max_age_ms = d.max_age_ms;
        self.max_future_ms = d.max_future_ms;
        self.seq_window = d.seq_window;
        self.seq_resync = d.seq_resync;
        self.input_queue = d.input_queue;
        self.expect.plausibility = d.plausibility.clone();
    }

    /// Count a rejected input (also used for samples a transport could not decode).
    pub fn reject(&mut self, r: &Reject) {
        self.rejected += 1;
        *self.reasons.entry(r.code.to_string()).or_insert(0) += 1;
        self.last_error = r.to_string();
        if let Some(line) = self.log.note(r, Instant::now()) {
            tracing::warn!("{line}");
        }
    }

    /// Log the rejection counts of windows that have passed (the status tick calls this).
    pub fn flush_reject_log(&mut self) {
        for line in self.log.flush(Instant::now()) {
            tracing::warn!("{line}");
        }
    }

    /// Count a telemetry snapshot dropped unseen from the input queue because newer ones
    /// arrived behind it.
    pub fn supersede(&mut self, t: &GridTelemetry, newer: usize) {
        self.received += 1;
        self.reject(&Reject {
            code: "superseded",
            detail: format!(
                "telemetry seq {} dropped from the input queue: {newer} newer snapshots behind it (daemon.input_queue = {})",
                t.seq, self.input_queue
            ),
        });
    }

    /// A recommendation for one snapshot whose publisher is not known (all such snapshots share
    /// one sequence state), or why the snapshot was rejected.
    pub fn on_telemetry(
        &mut self,
        t: &GridTelemetry,
        received_ns: u64,
    ) -> Result<Recommendation, Reject> {
        self.on_telemetry_from(Source::UNKNOWN, t, received_ns)
    }

    /// A recommendation for one snapshot from `source` (its sequence judged against that
    /// source's own, `node::sequence`), or why the snapshot was rejected.
    pub fn on_telemetry_from(
        &mut self,
        source: Source,
        t: &GridTelemetry,
        received_ns: u64,
    ) -> Result<Recommendation, Reject> {
        self.received += 1;
        let result = self.recommend(source, t, received_ns);
        if let Err(r) = &result {
            self.reject(r);
        }
        result
    }

    fn recommend(
        &mut self,
        source: Source,
        t: &GridTelemetry,
        received_ns: u64,
    ) -> Result<Recommendation, Reject> {
        let stamp = t.stamp.nanos();
        let rules = SeqRules {
            window: self.seq_window,
            resync: self.seq_resync,
        };
        let order = self.sequences.order(source, t.seq, stamp, rules)?;
        if self.max_age_ms > 0 {
            let age_ms = received_ns.saturating_sub(stamp) / 1_000_000;
            if age_ms > self.max_age_ms {
                return Err(Reject {
                    code: "stale",
                    detail: format!("stamped {age_ms} ms ago (limit {} ms)", self.max_age_ms),
                });
            }
        }
        if self.max_future_ms > 0 {
            let ahead_ms = stamp.saturating_sub(received_ns) / 1_000_000;
            if ahead_ms > self.max_future_ms {
                return Err(Reject {
                    code: "future_stamp",
                    detail: format!(
                        "stamped {ahead_ms} ms ahead of this daemon's clock (limit {} ms, daemon.max_future_ms)",
                        self.max_future_ms
                    ),
                });
            }
        }
        let obs = telemetry::validate(t, &self.expect)?;
        self.sequences.accept(source, t.seq, stamp, order, rules)?;
        let continuous = self
            .last_step
            .as_ref()
            .is_some_and(|(sc, step)| *sc == t.scenario && step.checked_add(1) == Some(t.step));
        if !continuous {
            self.agent.reset_history();
        }
        self.last_step = Some((t.scenario.clone(), t.step));
        let decision = self
            .agent
            .decide(&obs, telemetry::forecast_of(t))
            .map_err(|e| Reject {
                code: "policy_error",
                detail: e.to_string(),
            })?;
        let latency_us = now_ns().saturating_sub(received_ns) / 1000;
        self.note_latency(latency_us);
        self.published += 1;
        self.total_latency_us += latency_us;
        self.total_inference_us += decision.inference_us;
        self.total_simulation_us += decision.simulation_us;
        Ok(Recommendation {
            stamp: Time::now(),
            grid_id: self.expect.grid_id.clone(),
            telemetry_seq: t.seq,
            step: t.step,
            model_id: self.agent.model_id().to_string(),
            action: self.agent.grid_action(decision.index),
            reason: decision.reason.code(),
            current_max_rho: finite_or_max(decision.current_max_rho),
            simulated_max_rho: finite_or_max(decision.simulated_max_rho),
            value: decision.value,
            candidates: self.agent.candidates(&decision),
            latency_us,
            inference_us: decision.inference_us,
            simulation_us: decision.simulation_us,
        })
    }

    fn note_latency(&mut self, us: u64) {
        if self.latencies.len() < LATENCY_WINDOW {
            self.latencies.push(us);
        } else {
            self.latencies[self.next_latency] = us;
            self.next_latency = (self.next_latency + 1) % LATENCY_WINDOW;
        }
    }

    pub fn status(&self, node: &str, state: &str) -> NodeStatus {
        let (p50, p99, max) = percentiles(&self.latencies);
        NodeStatus {
            stamp: Time::now(),
            node: node.to_string(),
            state: state.to_string(),
            uptime_ms: self.started.elapsed().as_millis() as u64,
            received: self.received,
            rejected: self.rejected,
            published: self.published,
            dropped: self.dropped,
            latency_p50_us: p50,
            latency_p99_us: p99,
            latency_max_us: max,
            reject_reasons: self
                .reasons
                .iter()
                .map(|(k, v)| format!("{k}: {v}"))
                .collect(),
            last_error: self.last_error.clone(),
        }
    }
}

/// (p50, p99, max) of microsecond samples.
pub fn percentiles(samples: &[u64]) -> (f64, f64, f64) {
    if samples.is_empty() {
        return (0.0, 0.0, 0.0);
    }
    let mut s = samples.to_vec();
    s.sort_unstable();
    let at = |q: f64| s[((s.len() - 1) as f64 * q).round() as usize] as f64;
    (at(0.5), at(0.99), s[s.len() - 1] as f64)
}

/// The environment action a recommendation asks for; an error names what does not fit.
/// Every vector is empty (no change) or full length; `set_storage` 0 and `curtail` −1 leave a
/// unit or generator unchanged (`msgs/msg/GridAction.msg`).
pub fn action_from_wire(env: &Env, a: &GridAction) -> Result<Action, String> {
    let lay = &env.layout;
    let mut action = Action::do_nothing(lay);
    let full = |field: &str, got: usize, want: usize| -> Result<bool, String> {
        match got {
            0 => Ok(false),
            n if n == want => Ok(true),
            n => Err(format!("{field} has {n} entries, the grid {want}")),
        }
    };
    if full("set_bus", a.set_bus.len(), lay.dim_topo)? {
        if let Some(b) = a.set_bus.iter().find(|b| ![-1, 0, 1, 2].contains(*b)) {
            return Err(format!("set_bus value {b} (expected -1, 0, 1 or 2)"));
        }
        action.set_bus.copy_from_slice(&a.set_bus);
    }
    if full("set_line_status", a.set_line_status.len(), lay.n_line)? {
        if let Some(s) = a.set_line_status.iter().find(|s| ![-1, 0, 1].contains(*s)) {
            return Err(format!("set_line_status value {s} (expected -1, 0 or 1)"));
        }
        action.set_line_status.copy_from_slice(&a.set_line_status);
    }
    if full("redispatch", a.redispatch.len(), lay.n_gen)? {
        if let Some(x) = a.redispatch.iter().find(|x| !x.is_finite()) {
            return Err(format!("redispatch value {x} is not finite"));
        }
        action.redispatch.copy_from_slice(&a.redispatch);
    }
    if full("set_storage", a.set_storage.len(), lay.storage_pos.len())? {
        if let Some(x) = a.set_storage.iter().find(|x| !x.is_finite()) {
            return Err(format!("set_storage value {x} is not finite"));
        }
        action.set_storage.copy_from_slice(&a.set_storage);
    }
    if full("curtail", a.curtail.len(), lay.n_gen)? {
        if let Some(x) = a
            .curtail
            .iter()
            .find(|&&x| x != -1.0 && !(0.0..=1.0).contains(&x))
        {
            return Err(format!(
                "curtail value {x} (expected a ratio in [0, 1], or -1 for unchanged)"
            ));
        }
        action.curtail.copy_from_slice(&a.curtail);
    }
    // A setpoint past the unit's power or a curtailment of a non-renewable generator would be
    // played as an ambiguous do-nothing: refused here, named, as the other bad values are.
    action.check_storage_and_curtailment(&env.gens, &env.storage)?;
    Ok(action)
}

/// What one simulated step produced.
pub struct SimStep {
    pub messages: Vec<Message>,
    pub done: bool,
    pub result: Option<StepResult>,
    pub applied: bool,
}

/// Counters of a replayed episode.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct SimTotals {
    pub steps_survived: usize,
    pub max_steps: usize,
    pub reward: f64,
    pub attacks: usize,
    pub protection_trips: usize,
    pub actions_applied: usize,
    pub actions_rejected: usize,
    pub recommendations: usize,
    pub game_over: bool,
    pub game_over_reason: String,
    /// (step, table index) of every non-do-nothing action applied.
    pub actions: Vec<(usize, i32)>,
    /// (step, line) of every attack start: the env step at which the line went out.
    pub attack_log: Vec<(usize, usize)>,
    /// The env step at which the game ended (None: the episode ran to its end).
    pub game_over_step: Option<usize>,
}

pub struct SimCore {
    pub env: Env,
    pub grid_id: String,
    pub learned: Option<LearnedAdversary>,
    pub info: GridInfo,
    seq: u64,
    pub totals: SimTotals,
    scenario: String,
}

impl SimCore {
    pub fn new(
        env: Env,
        grid_id: &str,
        info: GridInfo,
        learned: Option<LearnedAdversary>,
    ) -> SimCore {
        SimCore {
            env,
            grid_id: grid_id.to_string(),
            learned,
            info,
            seq: 0,
            totals: SimTotals::default(),
            scenario: String::new(),
        }
    }

    fn event(&self, kind: u8, line: i32, duration: u32, detail: String) -> Message {
        Message::Event(GridEvent {
            stamp: Time::now(),
            grid_id: self.grid_id.clone(),
            kind,
            scenario: self.scenario.clone(),
            step: self.env.current_step() as u32,
            line,
            duration,
            detail,
        })
    }

    /// The telemetry of the current state (sequence numbers continue across episodes).
    pub fn telemetry(&mut self) -> GridTelemetry {
        self.seq += 1;
        telemetry::telemetry_from_env(&self.env, &self.grid_id, self.seq)
    }

    /// Start an episode: scenario-start event and the first telemetry.
    pub fn start(
        &mut self,
        chronic: usize,
        start: usize,
        max_steps: Option<usize>,
        seed: u64,
    ) -> Result<Vec<Message>, crate::env::EnvError> {
        self.env.reset(chronic, start, max_steps, seed)?;
        self.scenario = self.env.scenario_name().unwrap_or_default().to_string();
        self.totals = SimTotals {
            max_steps: self.env.max_step(),
            ..Default::default()
        };
        let ev = self.event(
            event_kind::SCENARIO_START,
            -1,
            0,
            format!("row {start}, {} steps, seed {seed}", self.env.max_step()),
        );
        let t = self.telemetry();
        Ok(vec![ev, Message::Telemetry(t)])
    }

    /// Apply the recommended action (or do nothing) and advance one step.
    pub fn step(&mut self, rec: Option<&Recommendation>) -> Result<SimStep, crate::env::EnvError> {
        let mut messages = Vec::new();
        let mut applied = false;
        let action = match rec {
            Some(r) => {
                self.totals.recommendations += 1;
                match action_from_wire(&self.env, &r.action) {
                    Ok(a) => {
                        if r.action.kind != crate::msgs::action_kind::DO_NOTHING {
                            applied = true;
                            self.totals.actions_applied += 1;
                            self.totals
                                .actions
                                .push((self.env.current_step(), r.action.table_index));
                            messages.push(self.event(
                                event_kind::ACTION_APPLIED,
                                -1,
                                0,
                                r.action.description.clone(),
                            ));
                        }
                        a
                    }
                    Err(why) => {
                        self.totals.actions_rejected += 1;
                        messages.push(self.event(event_kind::ACTION_REJECTED, -1, 0, why));
                        Action::do_nothing(&self.env.layout)
                    }
                }
            }
            None => Action::do_nothing(&self.env.layout),
        };
        let scores = match self.learned.as_mut() {
            Some(adv) => Some(
                adv.scores(self.env.observation())
                    .map_err(|e| crate::env::EnvError::Usage(e.to_string()))?,
            ),
            None => None,
        };
        let r = match (&self.learned, &scores) {
            (Some(adv), Some(sc)) => {
                let mut choose = |candidates: &[usize]| adv.pick(sc, candidates);
                self.env.step_with(&action, Some(&mut choose))?
            }
            _ => self.env.step(&action)?,
        };
        if r.info.is_illegal || r.info.is_ambiguous {
            messages.push(self.event(
                event_kind::ACTION_REJECTED,
                -1,
                0,
                r.info.exception.join("; "),
            ));
        }
        // One event per line whose attack begins (several at once with the multi-area opponent).
        for a in r.info.opponent_attacks.iter().filter(|a| a.started) {
            let line = a.line;
            self.totals.attacks += 1;
            self.totals.attack_log.push((self.env.current_step(), line));
            messages.push(self.event(
                event_kind::ADVERSARY_TRIP,
                line as i32,
                a.holds_for as u32,
                format!(
                    "adversary disconnects {}",
                    self.info.line_names.get(line).map_or("?", |s| s.as_str())
                ),
            ));
        }
        for (l, &it) in r.info.disc_lines.iter().enumerate() {
            if it >= 0 {
                self.totals.protection_trips += 1;
                messages.push(self.event(
                    event_kind::PROTECTION_TRIP,
                    l as i32,
                    self.env.params.nb_timestep_reconnection as u32,
                    format!("overflow protection, cascade iteration {it}"),
                ));
            }
        }
        self.totals.reward += r.score;
        if r.obs.is_some() {
            self.totals.steps_survived += 1;
        }
        let done = r.done;
        if r.obs.is_none() {
            self.totals.game_over = true;
            self.totals.game_over_step = Some(self.env.current_step());
            self.totals.game_over_reason = r.info.exception.join("; ");
            messages.push(self.event(
                event_kind::GAME_OVER,
                -1,
                0,
                self.totals.game_over_reason.clone(),
            ));
        } else if !done {
            let t = self.telemetry();
            messages.push(Message::Telemetry(t));
        }
        if done {
            messages.push(self.event(
                event_kind::SCENARIO_END,
                -1,
                0,
                format!(
                    "{} of {} steps survived",
                    self.totals.steps_survived, self.totals.max_steps
                ),
            ));
        }
        Ok(SimStep {
            messages,
            done,
            result: Some(r),
            applied,
        })
    }
}
