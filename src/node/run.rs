//! The async runners: the daemon loop (telemetry in → recommendation out, a `NodeStatus` every
//! period, graceful stop; what is waiting is taken at once and only the newest
//! `daemon.input_queue` telemetry snapshots are decided, the older ones counted as
//! `superseded`) and the simulator loop (publish telemetry and events, wait for the
//! matching recommendation in closed loop, step), both over any set of transports, recording
//! every message in and out.

use std::collections::VecDeque;
use std::sync::Arc;
use std::time::{Duration, Instant};

use tokio::sync::{mpsc, watch};

use super::core::{DaemonCore, SimCore, SimTotals, percentiles};
use super::telemetry::Reject;
use crate::msgs::{Message, Topic, now_ns};
use crate::transport::{Inbound, Transport};

/// The rate limit of the runners' per-message warnings (`crate::logging`).
static WARNINGS: crate::logging::SharedLimiter = crate::logging::SharedLimiter::new();

/// Where recorded messages go: (topic, CDR payload, log time ns, publish time ns).
pub type RecordFn = Arc<dyn Fn(Topic, &[u8], u64, u64) + Send + Sync>;

/// The transports a node publishes on, and its recorder.
#[derive(Clone)]
pub struct Bus {
    pub transports: Vec<Arc<dyn Transport>>,
    pub record: Option<RecordFn>,
}

impl Bus {
    /// Publish on every transport and record once. With a recorder the message is encoded
    /// once, and the transports that send CDR send those bytes. Returns how many transports
    /// failed.
    pub fn publish(&self, msg: &Message) -> usize {
        let encoded = self.record.as_ref().map(|rec| (rec, msg.to_cdr()));
        let mut failed = 0;
        for t in &self.transports {
            let result = match &encoded {
                Some((_, Ok(cdr))) => t.publish_encoded(msg, cdr),
                _ => t.publish(msg),
            };
            if let Err(e) = result {
                failed += 1;
                WARNINGS.warn("publish failed", || {
                    format!("publishing on {:?}: {e}", msg.topic())
                });
            }
        }
        match encoded {
            Some((rec, Ok(bytes))) => rec(msg.topic(), &bytes, now_ns(), msg.stamp().nanos()),
            Some((_, Err(e))) => WARNINGS.warn("record failed", || {
                format!("recording {:?}: {e}", msg.topic())
            }),
            None => {}
        }
        failed
    }

    pub fn record_inbound(&self, inbound: &Inbound) {
        if let (Some(rec), Ok((msg, bytes))) = (&self.record, &inbound.result) {
            rec(
                inbound.topic,
                bytes,
                inbound.received_ns,
                msg.stamp().nanos(),
            );
        }
    }

    /// Samples the transports lost (saturating: a transport's counter cannot wrap the sum).
    pub fn dropped(&self) -> u64 {
        self.transports
            .iter()
            .fold(0u64, |n, t| n.saturating_add(t.stats().dropped))
    }
}

/// Run the daemon until `shutdown` turns true or the inbound channel closes.
pub async fn run_daemon(
    core: &mut DaemonCore,
    bus: &Bus,
    rx: &mut mpsc::Receiver<Inbound>,
    mut shutdown: watch::Receiver<bool>,
    status_every: Duration,
    node: &str,
) {
    let mut tick = tokio::time::interval(status_every);
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    bus.publish(&Message::GridInfo(core.info.clone()));
    loop {
        tokio::select! {
            biased;
            changed = shutdown.changed() => {
                if changed.is_err() || *shutdown.borrow() {
                    break;
                }
            }
            // Before the input: a flood must not hold the status back.
            _ = tick.tick() => {
                core.dropped = bus.dropped();
                core.flush_reject_log();
                bus.publish(&Message::Status(core.status(node, "running")));
            }
            inbound = rx.recv() => {
                let Some(inbound) = inbound else { break };
                handle_daemon_batch(core, bus, rx, inbound);
            }
        }
    }
    core.flush_reject_log();
    core.dropped = bus.dropped();
    bus.publish(&Message::Status(core.status(node, "stopped")));
}

/// Most inbound samples taken from the channel in one go.
const MAX_BATCH: usize = 4096;

/// Handle `first` and everything already waiting behind it: other messages in arrival order,
/// telemetry only the newest `core.input_queue` snapshots (the older are recorded and counted as
/// `superseded`, never decided).
fn handle_daemon_batch(
    core: &mut DaemonCore,
    bus: &Bus,
    rx: &mut mpsc::Receiver<Inbound>,
    first: Inbound,
) {
    let mut telemetry: VecDeque<Inbound> = VecDeque::new();
    let mut next = Some(first);
    let mut taken = 0;
    while let Some(inbound) = next.take() {
        taken += 1;
        if matches!(inbound.result, Ok((Message::Telemetry(_), _))) {
            telemetry.push_back(inbound);
            if telemetry.len() > core.input_queue.max(1)
                && let Some(old) = telemetry.pop_front()
            {
                bus.record_inbound(&old);
                if let Ok((Message::Telemetry(t), _)) = &old.result {
                    core.supersede(t, telemetry.len());
                }
            }
        } else {
            handle_daemon_inbound(core, bus, inbound);
        }
        if taken < MAX_BATCH {
            next = rx.try_recv().ok();
        }
    }
    for inbound in telemetry {
        handle_daemon_inbound(core, bus, inbound);
    }
}

fn handle_daemon_inbound(core: &mut DaemonCore, bus: &Bus, inbound: Inbound) {
    bus.record_inbound(&inbound);
    match inbound.result {
        Err(why) => core.reject(&Reject {
            code: "undecodable",
            detail: format!(
                "{} on {}: {why}",
                inbound.topic.ros_name(),
                inbound.source.transport
            ),
        }),
        Ok((Message::Telemetry(t), _)) => {
            if let Ok(rec) = core.on_telemetry_from(inbound.source, &t, inbound.received_ns) {
                bus.publish(&Message::Recommendation(rec));
            }
        }
        Ok((Message::GridInfo(info), _)) => {
            if info.grid_id != core.info.grid_id
                || info.obs_spec_hash != core.info.obs_spec_hash
                || info.n_line != core.info.n_line
            {
                core.reject(&Reject {
                    code: "grid_info_mismatch",
                    detail: format!(
                        "grid_info for {:?} (obs spec {}) does not describe this daemon's grid {:?} (obs spec {})",
                        info.grid_id, info.obs_spec_hash, core.info.grid_id, core.info.obs_spec_hash
                    ),
                });
            }
        }
        Ok(_) => {}
    }
}

/// How the simulator paces itself.
#[derive(Clone, Debug)]
pub struct SimPacing {
    /// Wait for the recommendation of each telemetry and apply it.
    pub closed_loop: bool,
    /// How long to wait for a recommendation before doing nothing (closed loop).
    pub timeout: Duration,
    /// Steps per second in open loop (0 = as fast as possible).
    pub rate_hz: f64,
    /// Wait this long for a daemon's `NodeStatus` before starting (closed loop; 0 = no wait).
    pub wait_for_daemon: Duration,
}

/// One episode to replay.
#[derive(Clone, Debug)]
pub struct EpisodeSpec {
    pub chronic: usize,
    pub start: usize,
    pub max_steps: Option<usize>,
    pub seed: u64,
}

#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct SimReport {
    pub episodes: Vec<SimTotals>,
    /// Telemetry published → its recommendation received, µs (closed loop).
    pub round_trip_us: Vec<u64>,
    pub timeouts: usize,
    pub wall_s: f64,
}

impl SimReport {
    pub fn latency(&self) -> (f64, f64, f64) {
        percentiles(&self.round_trip_us)
    }
}

/// Replay `episodes`, publishing on `bus` and (closed loop) applying the recommendations
/// received on `rx`.
pub async fn run_sim(
    core: &mut SimCore,
    bus: &Bus,
    rx: &mut mpsc::Receiver<Inbound>,
    pacing: &SimPacing,
    episodes: &[EpisodeSpec],
    shutdown: watch::Receiver<bool>,
) -> Result<SimReport, crate::env::EnvError> {
    let started = Instant::now();
    let mut report = SimReport::default();
    bus.publish(&Message::GridInfo(core.info.clone()));
    if pacing.closed_loop && !pacing.wait_for_daemon.is_zero() {
        let deadline = Instant::now() + pacing.wait_for_daemon;
        let mut ready = false;
        while !ready && Instant::now() < deadline {
            match tokio::time::timeout(Duration::from_millis(200), rx.recv()).await {
                Ok(Some(inbound)) => {
                    bus.record_inbound(&inbound);
                    ready = matches!(inbound.result, Ok((Message::Status(_), _)));
                }
                Ok(None) => break,
                Err(_) => {
                    bus.publish(&Message::GridInfo(core.info.clone()));
                }
            }
        }
        if !ready {
            tracing::warn!(
                "no daemon status within {:?}: starting anyway",
                pacing.wait_for_daemon
            );
        }
    }
    let period = if pacing.rate_hz > 0.0 {
        Some(Duration::from_secs_f64(1.0 / pacing.rate_hz))
    } else {
        None
    };
    let mut prefetch: Option<tokio::task::JoinHandle<_>> = None;
    for (k, ep) in episodes.iter().enumerate() {
        if *shutdown.borrow() {
            break;
        }
        // The next episode's chronic is decoded on a blocking thread while this one runs (a
        // chronic of rte_case14_realistic takes ≈ 25 ms); a failed prefetch is left to `start`,
        // which reports the error itself.
        if let Some(job) = prefetch.take()
            && let Ok(Ok(scenario)) = job.await
        {
            core.env.adopt_scenario(scenario);
        }
        let mut pending = core.start(ep.chronic, ep.start, ep.max_steps, ep.seed)?;
        if let Some(next) = episodes.get(k + 1)
            && let Ok(Some(load)) = core.env.scenario_loader(next.chronic)
        {
            // Best effort, below a decision at real-time priority (`realtime`); the pool's
            // threads run nothing else.
            prefetch = Some(tokio::task::spawn_blocking(move || {
                crate::realtime::normal();
                load()
            }));
        }
        loop {
            let mut seq = None;
            let mut published_at = Instant::now();
            for m in &pending {
                if let Message::Telemetry(t) = m {
                    seq = Some(t.seq);
                    published_at = Instant::now();
                }
                bus.publish(m);
            }
            let Some(seq) = seq else { break };
            if *shutdown.borrow() {
                break;
            }
            let rec = if pacing.closed_loop {
                let deadline = published_at + pacing.timeout;
                let mut found = None;
                while found.is_none() {
                    let left = deadline.saturating_duration_since(Instant::now());
                    if left.is_zero() {
                        break;
                    }
                    match tokio::time::timeout(left, rx.recv()).await {
                        Ok(Some(inbound)) => {
                            bus.record_inbound(&inbound);
                            if let Ok((Message::Recommendation(r), _)) = inbound.result
                                && r.telemetry_seq == seq
                            {
                                report
                                    .round_trip_us
                                    .push(published_at.elapsed().as_micros() as u64);
                                found = Some(r);
                            }
                        }
                        Ok(None) | Err(_) => break,
                    }
                }
                if found.is_none() {
                    report.timeouts += 1;
                    WARNINGS.warn("recommendation timeout", || {
                        format!(
                            "no recommendation for telemetry {seq} within {:?}",
                            pacing.timeout
                        )
                    });
                }
                found
            } else {
                while let Ok(inbound) = rx.try_recv() {
                    bus.record_inbound(&inbound);
                }
                None
            };
            // The pace holds in both loops (a closed loop waits for the recommendation first).
            if let Some(p) = period {
                tokio::time::sleep(p.saturating_sub(published_at.elapsed())).await;
            }
            let step = core.step(rec.as_ref())?;
            pending = step.messages;
            if step.done {
                for m in &pending {
                    bus.publish(m);
                }
                break;
            }
        }
        report.episodes.push(core.totals.clone());
    }
    report.wall_s = started.elapsed().as_secs_f64();
    Ok(report)
}
