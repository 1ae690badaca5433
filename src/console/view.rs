//! What the operator console shows, folded from the contract messages: the grid (`GridInfo`),
//! the latest telemetry (line loading, line status, busbar splits), why each line out is out
//! (attack, protection trip, maintenance, or switched), the latest recommendation in words, the
//! node's status, the event log and the max-rho history with attacks and actions marked.
//!
//! The view is a pure function of the message sequence, so the live console (fed the messages
//! the node records) and the replay console (fed a recorded log) show the same thing for the
//! same messages; `tests/console_http.rs` checks the endpoints against the MCAP log of a run
//! read by the `mcap` Python package.

use std::collections::VecDeque;

use serde::Serialize;

use crate::msgs::{
    GridAction, GridEvent, GridInfo, GridTelemetry, Message, NodeStatus, Recommendation,
    RecommendationHead, TelemetryHead, action_kind, event_kind, reason,
};

/// Events kept for `/api/events` (older ones are dropped and counted).
pub const EVENTS_KEPT: usize = 2000;
/// History points kept for the chart (older ones are dropped and counted).
pub const HISTORY_KEPT: usize = 20_000;

/// Why a disconnected line is out.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum OutReason {
    Attack,
    ProtectionTrip,
    Maintenance,
    /// Disconnected by an action or by the telemetry source, with no event saying why.
    Switched,
}

/// One line as the diagram draws it.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct LineView {
    pub name: String,
    pub or_sub: i32,
    pub ex_sub: i32,
    pub rho: f64,
    pub connected: bool,
    pub reason_out: Option<OutReason>,
    pub or_bus: i32,
    pub ex_bus: i32,
}

/// One substation: the busbars in use (more than one: a split).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SubstationView {
    pub name: String,
    pub buses: Vec<i32>,
    pub split: bool,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CandidateView {
    pub description: String,
    pub probability: f32,
    pub simulated_max_rho: f64,
    pub simulated_game_over: bool,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RecommendationView {
    pub step: u32,
    pub telemetry_seq: u64,
    pub model_id: String,
    pub kind: &'static str,
    /// The action in words, from the wire action and the grid's names.
    pub description: String,
    pub reason: &'static str,
    pub current_max_rho: f64,
    pub simulated_max_rho: f64,
    pub latency_us: u64,
    pub candidates: Vec<CandidateView>,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct EventView {
    pub step: u32,
    pub scenario: String,
    pub kind: &'static str,
    pub line: i32,
    pub line_name: Option<String>,
    pub duration: u32,
    pub detail: String,
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct HistoryPoint {
    pub step: u32,
    pub max_rho: f64,
    pub attack: bool,
    pub action: bool,
    pub scenario_start: bool,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct MessageCounts {
    pub grid_info: u64,
    pub telemetry: u64,
    pub recommendation: u64,
    pub events: u64,
    pub status: u64,
}

/// `/api/state`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct StateView {
    pub grid_id: String,
    pub scenario: String,
    pub step: Option<u32>,
    pub max_rho: Option<f64>,
    pub lines: Vec<LineView>,
    pub substations: Vec<SubstationView>,
    pub recommendation: Option<RecommendationView>,
    pub status: Option<NodeStatus>,
    pub messages: MessageCounts,
    pub events_total: u64,
    pub history_total: u64,
}

/// The fold. `apply` takes the messages in the order they were recorded.
#[derive(Clone, Debug, Default)]
pub struct ConsoleView {
    info: Option<GridInfo>,
    telemetry: Option<GridTelemetry>,
    recommendation: Option<Recommendation>,
    status: Option<NodeStatus>,
    /// Per line, the event that last took it out (cleared when it is back in).
    out_reason: Vec<Option<OutReason>>,
    events: VecDeque<EventView>,
    events_total: u64,
    history: VecDeque<HistoryPoint>,
    history_total: u64,
    /// Markers for a step whose telemetry has not arrived yet (events come before it).
    pending: Option<(u32, HistoryPoint)>,
    messages: MessageCounts,
}

impl ConsoleView {
    pub fn new() -> ConsoleView {
        ConsoleView::default()
    }

    pub fn info(&self) -> Option<&GridInfo> {
        self.info.as_ref()
    }

    /// Folds one message in (taken whole: the newest telemetry, recommendation and status are
    /// kept as they came).
    pub fn apply(&mut self, msg: Message) {
        match msg {
            Message::GridInfo(g) => {
                self.messages.grid_info += 1;
                if self.info.as_ref() != Some(&g) {
                    self.out_reason = vec![None; g.line_names.len()];
                }
                self.info = Some(g);
            }
            Message::Telemetry(t) => {
                self.messages.telemetry += 1;
                self.on_telemetry(t);
            }
            Message::Recommendation(r) => {
                self.recommendation_point(r.step, r.action.kind);
                self.recommendation = Some(r);
            }
            Message::Event(e) => {
                self.messages.events += 1;
                self.on_event(&e);
            }
            Message::Status(s) => {
                self.messages.status += 1;
                self.status = Some(s);
            }
        }
    }

    /// Folds a telemetry that a newer one supersedes: only its history point and the lines it
    /// shows back in service count, so the console decodes only the message's head
    /// (`TelemetryHead`) for it.
    pub fn apply_superseded_telemetry(&mut self, head: &TelemetryHead) {
        self.messages.telemetry += 1;
        self.telemetry_point(head.step, &head.line_status, &head.a_or);
    }

    /// Folds a recommendation that a newer one supersedes: it only marks its step's action.
    pub fn apply_superseded_recommendation(&mut self, head: &RecommendationHead) {
        self.recommendation_point(head.step, head.action.kind);
    }

    fn recommendation_point(&mut self, step: u32, action: u8) {
        self.messages.recommendation += 1;
        if action != action_kind::DO_NOTHING {
            self.mark(step, |p| p.action = true);
        }
    }

    fn on_telemetry(&mut self, t: GridTelemetry) {
        self.telemetry_point(t.step, &t.line_status, &t.a_or);
        self.telemetry = Some(t);
    }

    fn telemetry_point(&mut self, step: u32, line_status: &[bool], a_or: &[f64]) {
        for (l, on) in line_status.iter().enumerate() {
            if *on && let Some(r) = self.out_reason.get_mut(l) {
                *r = None;
            }
        }
        let mut point = HistoryPoint {
            step,
            max_rho: self.max_rho_of(line_status, a_or).unwrap_or(0.0),
            attack: false,
            action: false,
            scenario_start: false,
        };
        if let Some((pending_step, p)) = self.pending.take()
            && pending_step == step
        {
            point.attack = p.attack;
            point.action = p.action;
            point.scenario_start = p.scenario_start;
        }
        self.push_history(point);
    }

    fn on_event(&mut self, e: &GridEvent) {
        let line = usize::try_from(e.line).ok();
        match e.kind {
            event_kind::ADVERSARY_TRIP => {
                self.set_out(line, OutReason::Attack);
                self.mark(e.step, |p| p.attack = true);
            }
            event_kind::PROTECTION_TRIP => self.set_out(line, OutReason::ProtectionTrip),
            event_kind::ACTION_APPLIED => self.mark(e.step, |p| p.action = true),
            event_kind::SCENARIO_START => {
                self.out_reason.iter_mut().for_each(|r| *r = None);
                self.mark(e.step, |p| p.scenario_start = true);
            }
            _ => {}
        }
        let line_name = line.and_then(|l| self.info.as_ref()?.line_names.get(l).cloned());
        if self.events.len() == EVENTS_KEPT {
            self.events.pop_front();
        }
        self.events.push_back(EventView {
            step: e.step,
            scenario: e.scenario.clone(),
            kind: event_kind::name(e.kind),
            line: e.line,
            line_name,
            duration: e.duration,
            detail: e.detail.clone(),
        });
        self.events_total += 1;
    }

    fn set_out(&mut self, line: Option<usize>, why: OutReason) {
        if let Some(r) = line.and_then(|l| self.out_reason.get_mut(l)) {
            *r = Some(why);
        }
    }

    /// Marks the history point of `step`: the newest one if it is that step, else the next
    /// telemetry's when it comes.
    fn mark(&mut self, step: u32, f: impl Fn(&mut HistoryPoint)) {
        if let Some(last) = self.history.back_mut()
            && last.step == step
        {
            f(last);
            return;
        }
        let entry = match &mut self.pending {
            Some((s, p)) if *s == step => p,
            _ => {
                self.pending = Some((
                    step,
                    HistoryPoint {
                        step,
                        max_rho: 0.0,
                        attack: false,
                        action: false,
                        scenario_start: false,
                    },
                ));
                match &mut self.pending {
                    Some((_, p)) => p,
                    None => return,
                }
            }
        };
        f(entry);
    }

    fn push_history(&mut self, p: HistoryPoint) {
        if self.history.len() == HISTORY_KEPT {
            self.history.pop_front();
        }
        self.history.push_back(p);
        self.history_total += 1;
    }

    /// rho of every line: `a_or / thermal_limit` (0 where the limit is not positive).
    fn rho_of(&self, a_or: &[f64]) -> Vec<f64> {
        let limits = self.info.as_ref().map(|g| g.thermal_limits.as_slice());
        a_or.iter()
            .enumerate()
            .map(|(l, a)| match limits.and_then(|lim| lim.get(l)) {
                Some(&lim) if lim > 0.0 && a.is_finite() => a / lim,
                _ => 0.0,
            })
            .collect()
    }

    /// The largest rho over connected lines.
    fn max_rho_of(&self, line_status: &[bool], a_or: &[f64]) -> Option<f64> {
        self.info.as_ref()?;
        Some(
            self.rho_of(a_or)
                .iter()
                .zip(line_status)
                .filter(|(_, on)| **on)
                .map(|(r, _)| *r)
                .fold(0.0, f64::max),
        )
    }

    pub fn state(&self) -> StateView {
        let t = self.telemetry.as_ref();
        let info = self.info.as_ref();
        let lines = match (info, t) {
            (Some(g), Some(t)) => self.lines(g, t),
            (Some(g), None) => g
                .line_names
                .iter()
                .enumerate()
                .map(|(l, name)| LineView {
                    name: name.clone(),
                    or_sub: g.line_or_sub.get(l).copied().unwrap_or(-1),
                    ex_sub: g.line_ex_sub.get(l).copied().unwrap_or(-1),
                    rho: 0.0,
                    connected: true,
                    reason_out: None,
                    or_bus: 1,
                    ex_bus: 1,
                })
                .collect(),
            _ => vec![],
        };
        StateView {
            grid_id: info.map(|g| g.grid_id.clone()).unwrap_or_default(),
            scenario: t.map(|t| t.scenario.clone()).unwrap_or_default(),
            step: t.map(|t| t.step),
            max_rho: t.and_then(|t| self.max_rho_of(&t.line_status, &t.a_or)),
            lines,
            substations: info.map(|g| substations(g, t)).unwrap_or_default(),
            recommendation: self
                .recommendation
                .as_ref()
                .map(|r| recommendation_view(r, info)),
            status: self.status.clone(),
            messages: self.messages.clone(),
            events_total: self.events_total,
            history_total: self.history_total,
        }
    }

    fn lines(&self, g: &GridInfo, t: &GridTelemetry) -> Vec<LineView> {
        let rho = self.rho_of(&t.a_or);
        g.line_names
            .iter()
            .enumerate()
            .map(|(l, name)| {
                let connected = t.line_status.get(l).copied().unwrap_or(false);
                let in_maintenance = t.time_next_maintenance.get(l) == Some(&0)
                    && t.duration_next_maintenance.get(l).is_some_and(|&d| d > 0);
                let reason_out = (!connected).then(|| {
                    self.out_reason
                        .get(l)
                        .copied()
                        .flatten()
                        .unwrap_or(if in_maintenance {
                            OutReason::Maintenance
                        } else {
                            OutReason::Switched
                        })
                });
                let bus = |pos: Option<&i32>| {
                    pos.and_then(|&p| usize::try_from(p).ok())
                        .and_then(|p| t.topo_vect.get(p).copied())
                        .unwrap_or(-1)
                };
                LineView {
                    name: name.clone(),
                    or_sub: g.line_or_sub.get(l).copied().unwrap_or(-1),
                    ex_sub: g.line_ex_sub.get(l).copied().unwrap_or(-1),
                    rho: rho.get(l).copied().unwrap_or(0.0),
                    connected,
                    reason_out,
                    or_bus: bus(g.line_or_pos.get(l)),
                    ex_bus: bus(g.line_ex_pos.get(l)),
                }
            })
            .collect()
    }

    /// The event log, oldest first.
    pub fn events(&self) -> Vec<EventView> {
        self.events.iter().cloned().collect()
    }

    /// Events from the `from`-th one ever seen (for pushing only what a client lacks).
    pub fn events_since(&self, from: u64) -> Vec<EventView> {
        let first = self.events_total - self.events.len() as u64;
        let skip = from.saturating_sub(first) as usize;
        self.events.iter().skip(skip).cloned().collect()
    }

    pub fn history(&self) -> Vec<HistoryPoint> {
        self.history.iter().copied().collect()
    }

    pub fn history_since(&self, from: u64) -> Vec<HistoryPoint> {
        let first = self.history_total - self.history.len() as u64;
        let skip = from.saturating_sub(first) as usize;
        self.history.iter().skip(skip).copied().collect()
    }
}

/// Each substation's busbars in use, from the telemetry's `topo_vect` (one busbar without one).
fn substations(g: &GridInfo, t: Option<&GridTelemetry>) -> Vec<SubstationView> {
    let mut buses: Vec<Vec<i32>> = vec![Vec::new(); g.sub_names.len()];
    if let Some(t) = t {
        let pairs = [
            (&g.line_or_sub, &g.line_or_pos),
            (&g.line_ex_sub, &g.line_ex_pos),
            (&g.gen_sub, &g.gen_pos),
            (&g.load_sub, &g.load_pos),
        ];
        for (subs, pos) in pairs {
            for (s, p) in subs.iter().zip(pos.iter()) {
                let (Ok(s), Ok(p)) = (usize::try_from(*s), usize::try_from(*p)) else {
                    continue;
                };
                if let (Some(b), Some(&bus)) = (buses.get_mut(s), t.topo_vect.get(p))
                    && bus > 0
                    && !b.contains(&bus)
                {
                    b.push(bus);
                }
            }
        }
    }
    g.sub_names
        .iter()
        .zip(buses)
        .map(|(name, mut b)| {
            b.sort_unstable();
            if b.is_empty() {
                b.push(1);
            }
            SubstationView {
                name: name.clone(),
                split: b.len() > 1,
                buses: b,
            }
        })
        .collect()
}

fn recommendation_view(r: &Recommendation, info: Option<&GridInfo>) -> RecommendationView {
    RecommendationView {
        step: r.step,
        telemetry_seq: r.telemetry_seq,
        model_id: r.model_id.clone(),
        kind: action_kind::name(r.action.kind),
        description: describe_action(&r.action, info),
        reason: reason::name(r.reason),
        current_max_rho: r.current_max_rho,
        simulated_max_rho: r.simulated_max_rho,
        latency_us: r.latency_us,
        candidates: r
            .candidates
            .iter()
            .map(|c| CandidateView {
                description: describe_action(&c.action, info),
                probability: c.probability,
                simulated_max_rho: c.simulated_max_rho,
                simulated_game_over: c.simulated_game_over,
            })
            .collect(),
    }
}

/// An action in an operator's words, with the grid's names where the wire action has indices.
pub fn describe_action(a: &GridAction, info: Option<&GridInfo>) -> String {
    let Some(g) = info else {
        return a.description.clone();
    };
    match a.kind {
        action_kind::DO_NOTHING => "do nothing".into(),
        action_kind::TOPOLOGY => describe_topology(a, g).unwrap_or_else(|| a.description.clone()),
        action_kind::RECONNECT => match a.set_line_status.iter().position(|&s| s == 1) {
            Some(l) => format!(
                "reconnect line {}",
                g.line_names.get(l).map_or("?", |n| n.as_str())
            ),
            None => a.description.clone(),
        },
        action_kind::REDISPATCH => {
            let parts: Vec<String> = a
                .redispatch
                .iter()
                .enumerate()
                .filter(|(_, mw)| **mw != 0.0)
                .map(|(k, mw)| {
                    format!(
                        "redispatch {} {mw:+.1} MW",
                        g.gen_names.get(k).map_or("?", |n| n.as_str())
                    )
                })
                .collect();
            if parts.is_empty() {
                a.description.clone()
            } else {
                parts.join(", ")
            }
        }
        _ => a.description.clone(),
    }
}

/// "substation sub_4: busbar split, bus 2 takes line 3_4_6, gen 2" (or "back to one busbar").
fn describe_topology(a: &GridAction, g: &GridInfo) -> Option<String> {
    let mut sub: Option<usize> = None;
    let mut on_two = Vec::new();
    let groups = [
        ("line", &g.line_or_pos, &g.line_or_sub, &g.line_names),
        ("line", &g.line_ex_pos, &g.line_ex_sub, &g.line_names),
        ("gen", &g.gen_pos, &g.gen_sub, &g.gen_names),
        ("load", &g.load_pos, &g.load_sub, &g.load_names),
    ];
    for (what, pos, subs, names) in groups {
        for (k, p) in pos.iter().enumerate() {
            let Some(&bus) = usize::try_from(*p).ok().and_then(|p| a.set_bus.get(p)) else {
                continue;
            };
            if bus == 0 {
                continue;
            }
            sub = sub.or_else(|| subs.get(k).and_then(|&s| usize::try_from(s).ok()));
            if bus == 2 {
                on_two.push(format!(
                    "{what} {}",
                    names.get(k).map_or("?", |n| n.as_str())
                ));
            }
        }
    }
    let name = g.sub_names.get(sub?)?;
    Some(if on_two.is_empty() {
        format!("substation {name}: back to one busbar")
    } else {
        format!(
            "substation {name}: busbar split, bus 2 takes {}",
            on_two.join(", ")
        )
    })
}
