//! `ReceiveMode::Runtime`: each subscription's listener socket registered with the tokio
//! reactor (`AsyncFd`), one task per subscriber that drains it on a wake-up or a tick, and one
//! housekeeping task.

use std::sync::Arc;
use std::time::{Duration, Instant};

use iceoryx2::prelude::*;
use tokio::sync::mpsc::Sender;

use super::receive::{SeqTracker, housekeeping, take_sample};
use super::{Counters, MAX_SAMPLES_PER_DRAIN, Svc, TopicPub, TopicSub, bump, failed};
use crate::transport::{Inbound, TransportError};

/// A subscription whose listener socket is registered with the tokio reactor. The descriptor is
/// the listener's own: the listener reads it (`try_wait`) and closes it when dropped, which
/// happens after the `AsyncFd` holding this has deregistered it.
struct ReactorSub {
    sub: TopicSub,
    fd: std::os::fd::RawFd,
}

impl std::os::fd::AsRawFd for ReactorSub {
    fn as_raw_fd(&self) -> std::os::fd::RawFd {
        self.fd
    }
}

/// `ReceiveMode::Runtime`: one task per subscriber and one housekeeping task, on `handle`.
#[allow(clippy::too_many_arguments)]
pub(super) fn spawn_receive_tasks(
    handle: &tokio::runtime::Handle,
    node: Node<Svc>,
    subs: Vec<TopicSub>,
    pubs: Arc<Vec<TopicPub>>,
    counters: Arc<Counters>,
    tx: Sender<Inbound>,
    tick: Duration,
    cleanup_interval: Duration,
) -> Result<Vec<tokio::task::JoinHandle<()>>, TransportError> {
    let _enter = handle.enter();
    let mut registered = Vec::with_capacity(subs.len());
    for sub in subs {
        // SAFETY (native_handle): the descriptor is only passed to the reactor below, never
        // closed or read through this copy.
        let fd = unsafe { sub.listener.file_descriptor().native_handle() };
        let service = sub.service.clone();
        let inner = ReactorSub { sub, fd };
        // tokio panics instead of failing when the runtime was built without its I/O driver.
        let registration = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            // SAFETY (register_with_interest): `fd` is the open socket of the listener inside
            // `inner`, which the AsyncFd owns: it stays open and the same for the AsyncFd's whole
            // life, because the AsyncFd deregisters it before dropping `inner` (and with it the
            // listener that closes it), and `as_raw_fd` always returns this one value.
            unsafe {
                tokio::io::unix::AsyncFd::register_with_interest(
                    inner,
                    tokio::io::Interest::READABLE,
                )
            }
            .map_err(|e| e.to_string())
        }));
        match registration {
            Ok(Ok(afd)) => registered.push(afd),
            Ok(Err(e)) => {
                return Err(failed(format!(
                    "{service}: registering the listener with tokio: {e}"
                )));
            }
            Err(_) => {
                return Err(failed(format!(
                    "{service}: the tokio runtime has no I/O driver (build it with enable_io or enable_all, or use receive mode \"thread\")"
                )));
            }
        }
    }
    let mut tasks = Vec::with_capacity(registered.len() + 1);
    for afd in registered {
        tasks.push(handle.spawn(serve_subscription(afd, counters.clone(), tx.clone(), tick)));
    }
    tasks.push(handle.spawn(async move {
        let mut interval = tokio::time::interval(tick);
        interval.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
        let mut last_cleanup = Instant::now();
        loop {
            interval.tick().await;
            housekeeping(&node, &pubs, &counters, cleanup_interval, &mut last_cleanup);
        }
    }));
    Ok(tasks)
}

/// Serve one subscription: wait for a wake-up (or the tick, for a missed one), consume the
/// wake-ups, then forward every queued sample into the channel (waiting while it is full).
async fn serve_subscription(
    afd: tokio::io::unix::AsyncFd<ReactorSub>,
    counters: Arc<Counters>,
    tx: Sender<Inbound>,
    tick: Duration,
) {
    let sub = &afd.get_ref().sub;
    let mut tracker = SeqTracker::default();
    let mut interval = tokio::time::interval(tick);
    interval.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    loop {
        let mut taken = 0;
        while taken < MAX_SAMPLES_PER_DRAIN {
            let Some(inbound) = take_sample(sub, &mut tracker, &counters) else {
                break;
            };
            taken += 1;
            if tx.send(inbound).await.is_err() {
                bump(&counters.forward_dropped, 1);
            }
        }
        if taken == MAX_SAMPLES_PER_DRAIN {
            // More may be queued: let the other tasks run, then go on draining.
            tokio::task::yield_now().await;
            continue;
        }
        tokio::select! {
            ready = afd.readable() => match ready {
                Ok(mut guard) => {
                    // Consume the wake-ups first, then the samples (next turn of the loop): a
                    // notify that comes after this makes the socket readable again. Readiness
                    // from an event after the guard was taken survives `clear_ready`.
                    if let Err(e) = sub.listener.try_wait(|_| {}) {
                        tracing::warn!(service = %sub.service, "iceoryx2 listener: {e:?}");
                    }
                    guard.clear_ready();
                }
                Err(e) => {
                    tracing::error!(service = %sub.service, "iceoryx2 listener readiness: {e}");
                    return;
                }
            },
            _ = interval.tick() => {}
        }
    }
}
