//! `ReceiveMode::Thread`: one std thread per transport waiting on all of its listeners in an
//! iceoryx2 WaitSet (plus the tick, for shutdown and housekeeping), forwarding each sample into
//! the channel and waiting, without spinning, while the channel is full.

use std::pin::pin;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use iceoryx2::prelude::*;
use tokio::sync::Notify;
use tokio::sync::mpsc::{Sender, error::TrySendError};

use super::receive::{SeqTracker, housekeeping, take_sample};
use super::{Counters, MAX_SAMPLES_PER_DRAIN, Svc, TopicPub, TopicSub, bump};
use crate::transport::Inbound;

pub(super) struct Worker {
    pub(super) node: Node<Svc>,
    pub(super) subs: Vec<TopicSub>,
    pub(super) pubs: Arc<Vec<TopicPub>>,
    pub(super) trackers: Vec<SeqTracker>,
    pub(super) counters: Arc<Counters>,
    pub(super) stop: Arc<AtomicBool>,
    pub(super) stop_notify: Arc<Notify>,
    pub(super) tx: Sender<Inbound>,
    pub(super) tick: Duration,
    pub(super) cleanup_interval: Duration,
}

enum Forward {
    Sent,
    Closed,
    Stopped,
}

impl Worker {
    pub(super) fn run(mut self, ready: std::sync::mpsc::Sender<Result<(), String>>) {
        self.trackers = self.subs.iter().map(|_| SeqTracker::default()).collect();
        let waitset = match WaitSetBuilder::new()
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Svc>()
        {
            Ok(ws) => ws,
            Err(e) => {
                let _ = ready.send(Err(format!("creating the WaitSet: {e:?}")));
                return;
            }
        };
        // The guards borrow the listeners, so the subscribers' mutable state lives apart
        // (`trackers`) and the loop below only needs `&self.subs`.
        let subs = std::mem::take(&mut self.subs);
        let mut guards = Vec::with_capacity(subs.len());
        for s in &subs {
            match waitset.attach_notification(&s.listener) {
                Ok(g) => guards.push(g),
                Err(e) => {
                    let _ = ready.send(Err(format!(
                        "attaching {} to the WaitSet: {e:?}",
                        s.service
                    )));
                    return;
                }
            }
        }
        let tick = match waitset.attach_interval(self.tick) {
            Ok(t) => t,
            Err(e) => {
                let _ = ready.send(Err(format!("attaching the tick to the WaitSet: {e:?}")));
                return;
            }
        };
        let _ = ready.send(Ok(()));

        let mut last_cleanup = Instant::now();
        // Samples (e.g. history) may be queued already.
        for i in 0..subs.len() {
            self.drain(&subs, i);
        }
        let result = waitset.wait_and_process(|id| {
            if self.stop.load(Ordering::SeqCst) {
                return CallbackProgression::Stop;
            }
            if id.has_event_from(&tick) {
                housekeeping(
                    &self.node,
                    &self.pubs,
                    &self.counters,
                    self.cleanup_interval,
                    &mut last_cleanup,
                );
                for i in 0..subs.len() {
                    self.drain(&subs, i);
                }
            } else {
                for (i, g) in guards.iter().enumerate() {
                    if id.has_event_from(g) {
                        // Consume the wake-ups first, then the samples: a notify that comes
                        // after the drain wakes us again.
                        if let Err(e) = subs[i].listener.try_wait(|_| {}) {
                            tracing::warn!(service = %subs[i].service, "iceoryx2 listener: {e:?}");
                        }
                        self.drain(&subs, i);
                    }
                }
            }
            if self.stop.load(Ordering::SeqCst) {
                CallbackProgression::Stop
            } else {
                CallbackProgression::Continue
            }
        });
        if let Err(e) = result {
            tracing::error!("iceoryx2 WaitSet failed: {e:?}");
        }
        drop(tick);
        drop(guards);
        drop(subs);
    }

    fn drain(&mut self, subs: &[TopicSub], i: usize) {
        for _ in 0..MAX_SAMPLES_PER_DRAIN {
            if self.stop.load(Ordering::Relaxed) {
                return;
            }
            let Some(inbound) = take_sample(&subs[i], &mut self.trackers[i], &self.counters) else {
                return;
            };
            match self.forward(inbound) {
                Forward::Sent => {}
                Forward::Closed | Forward::Stopped => bump(&self.counters.forward_dropped, 1),
            }
        }
    }

    /// Into the channel; waits while it is full, but not past a stop request.
    fn forward(&self, inbound: Inbound) -> Forward {
        let inbound = match self.tx.try_send(inbound) {
            Ok(()) => return Forward::Sent,
            Err(TrySendError::Closed(_)) => return Forward::Closed,
            Err(TrySendError::Full(inbound)) => inbound,
        };
        if self.stop.load(Ordering::SeqCst) {
            return Forward::Stopped;
        }
        // tokio's channel and Notify work without a runtime; this thread is not a tokio thread.
        futures::executor::block_on(async {
            let reserve = pin!(self.tx.reserve());
            let stopped = pin!(self.stop_notify.notified());
            match futures::future::select(reserve, stopped).await {
                futures::future::Either::Left((Ok(permit), _)) => {
                    permit.send(inbound);
                    Forward::Sent
                }
                futures::future::Either::Left((Err(_), _)) => Forward::Closed,
                futures::future::Either::Right(_) => Forward::Stopped,
            }
        })
    }
}
