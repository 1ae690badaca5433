//! The receive path shared by both receive modes: taking one sample out of shared memory
//! (frame sequence and schema hash checked, decoded into an [`Inbound`] that names its
//! publisher), counting lost frames per publisher, and the periodic housekeeping.

use std::collections::HashMap;
use std::time::{Duration, Instant};

use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;

use super::{Counters, Svc, TRANSPORT_NAME, TopicPub, TopicSub, WARNINGS, bump};
use crate::msgs::{Message, Source, now_ns};
use crate::transport::Inbound;

/// Publishers whose last sequence number a subscriber remembers (cleared beyond that; costs at
/// most one undetected gap per publisher).
const MAX_TRACKED_PUBLISHERS: usize = 1024;
/// The largest gap in a publisher's frame sequence counted as lost samples. The header is written
/// by the publishing process, so a larger jump says nothing about losses: it is not counted, and
/// counting goes on from the new number (a hostile header cannot inflate the dropped count).
const MAX_COUNTED_GAP: u64 = 1 << 20;

/// Last sequence number seen per publisher port.
#[derive(Default)]
pub(super) struct SeqTracker {
    last: HashMap<u128, u64>,
}

impl SeqTracker {
    /// Returns how many numbers are missing before `seq`.
    pub(super) fn observe(&mut self, publisher: u128, seq: u64) -> u64 {
        if self.last.len() >= MAX_TRACKED_PUBLISHERS && !self.last.contains_key(&publisher) {
            self.last.clear();
        }
        let missing = match self.last.get(&publisher) {
            Some(&last) if seq > last && seq - last - 1 <= MAX_COUNTED_GAP => seq - last - 1,
            Some(&last) if seq > last => {
                WARNINGS.warn("iceoryx2 implausible sequence jump", || {
                    format!(
                        "iceoryx2: publisher {publisher:032x} jumps from frame {last} to {seq}: implausible, not counted as lost"
                    )
                });
                0
            }
            Some(&last) => {
                WARNINGS.warn("iceoryx2 frame sequence went back", || {
                    format!("iceoryx2: publisher {publisher:032x} sent frame {seq} after {last}")
                });
                0
            }
            // The first sample of a publisher: earlier ones were sent before we joined.
            None => 0,
        };
        self.last.insert(publisher, seq);
        missing
    }
}

/// Deliver history to subscribers that joined since the last send, drop connections to
/// subscribers that are gone, and (every `cleanup_interval`) remove the resources of dead nodes.
pub(super) fn housekeeping(
    node: &Node<Svc>,
    pubs: &[TopicPub],
    counters: &Counters,
    cleanup_interval: Duration,
    last_cleanup: &mut Instant,
) {
    for p in pubs {
        let mut st = p.lock();
        if let Err(e) = st.publisher.update_connections() {
            tracing::debug!(service = %p.service, "iceoryx2 update_connections: {e:?}");
        }
        // History delivered to a new subscriber comes without a wake-up: send one.
        let n = p.pubsub.dynamic_config().number_of_subscribers();
        if p.history && n > st.subscribers && st.next_seq > 0 {
            let _ = st.notifier.notify();
        }
        st.subscribers = n;
    }
    if last_cleanup.elapsed() >= cleanup_interval {
        *last_cleanup = Instant::now();
        let state = node.try_cleanup_dead_nodes();
        if state.cleanups > 0 {
            bump(&counters.dead_nodes_cleaned, state.cleanups);
            tracing::info!(
                cleaned = state.cleanups,
                "iceoryx2: removed resources of dead nodes"
            );
        }
        if state.failed_cleanups > 0 {
            tracing::warn!(
                failed = state.failed_cleanups,
                "iceoryx2: could not clean up some dead nodes"
            );
        }
    }
}

/// Take the next sample of `s` (None when its queue is empty): copied out of shared memory (the
/// chunk is released at once), checked against the sequence numbers and the schema hash, decoded.
pub(super) fn take_sample(
    s: &TopicSub,
    tracker: &mut SeqTracker,
    counters: &Counters,
) -> Option<Inbound> {
    let sample = match s.subscriber.receive() {
        Ok(Some(sample)) => sample,
        Ok(None) => return None,
        Err(e) => {
            WARNINGS.warn("iceoryx2 receive failed", || {
                format!("{}: iceoryx2 receive: {e:?}", s.service)
            });
            return None;
        }
    };
    let received_ns = now_ns();
    let header = *sample.user_header();
    let origin = sample.header().publisher_id().value();
    let bytes = sample.payload().to_vec();
    // Give the shared-memory chunk back before possibly waiting on the channel.
    drop(sample);

    bump(&counters.received, 1);
    let missing = tracker.observe(origin, header.seq);
    if missing > 0 {
        bump(&counters.gaps, missing);
        WARNINGS.warn("iceoryx2 samples lost", || {
            format!(
                "{}: iceoryx2: {missing} samples lost before frame {}",
                s.service, header.seq
            )
        });
    }
    let result = if header.schema_hash != s.schema_hash {
        Err(format!(
            "{}: schema hash mismatch: publisher {origin:032x} sent {:016x}, this build expects {:016x} (peer built from other msgs/msg/*.msg files)",
            s.service, header.schema_hash, s.schema_hash
        ))
    } else {
        match Message::from_cdr(s.topic, &bytes) {
            Ok(m) => Ok((m, bytes)),
            Err(e) => Err(format!(
                "{}: undecodable sample seq {} from publisher {origin:032x}: {e}",
                s.service, header.seq
            )),
        }
    };
    if result.is_err() {
        bump(&counters.rejected, 1);
    }
    Some(Inbound {
        topic: s.topic,
        source: Source {
            transport: TRANSPORT_NAME,
            publisher: Some(origin),
        },
        received_ns,
        result,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seq_tracker_counts_gaps() {
        let mut t = SeqTracker::default();
        assert_eq!(t.observe(1, 5), 0);
        assert_eq!(t.observe(1, 6), 0);
        assert_eq!(t.observe(1, 9), 2);
        assert_eq!(t.observe(2, 0), 0);
        assert_eq!(t.observe(1, 9), 0);
    }

    #[test]
    fn seq_tracker_does_not_count_a_hostile_jump() {
        let mut t = SeqTracker::default();
        assert_eq!(t.observe(1, 1), 0);
        assert_eq!(t.observe(1, u64::MAX), 0);
        assert_eq!(t.observe(1, 0), 0);
        assert_eq!(t.observe(1, 3), 2);
        assert_eq!(t.observe(1, 3 + MAX_COUNTED_GAP + 1), MAX_COUNTED_GAP);
    }
}
