//! The live console's intake. The node's tap copies each recorded message into a bounded
//! buffer (into a buffer of an already folded message, so the tap does not allocate once warm)
//! and wakes no one: the console thread takes the whole batch at most every `PUSH_EVERY`, or
//! when a request needs the view now, and folds it in the order it was recorded. So feeding
//! the console costs the decision path one short lock and a copy, not a thread wake-up per
//! message.

use std::sync::{Mutex, MutexGuard};

use super::FEED_QUEUE;
use crate::msgs::Topic;

/// Buffers of folded messages kept for the tap to reuse (more are freed).
const SPARE_KEPT: usize = 1024;

/// Messages in the order they were recorded: (topic, CDR payload).
pub(crate) type Batch = Vec<(Topic, Vec<u8>)>;

#[derive(Default)]
pub(crate) struct Feed {
    queue: Mutex<Queue>,
}

#[derive(Default)]
struct Queue {
    waiting: Batch,
    spare: Vec<Vec<u8>>,
}

impl Feed {
    fn queue(&self) -> MutexGuard<'_, Queue> {
        // A panic while holding the lock can only come from an allocation failure in `push`;
        // the queue is still a valid list of whole messages then.
        self.queue.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Copies one message in; false (and nothing kept) when `FEED_QUEUE` messages are waiting.
    pub fn push(&self, topic: Topic, bytes: &[u8]) -> bool {
        let mut q = self.queue();
        if q.waiting.len() >= FEED_QUEUE {
            return false;
        }
        let mut buf = q.spare.pop().unwrap_or_default();
        buf.clear();
        buf.extend_from_slice(bytes);
        q.waiting.push((topic, buf));
        true
    }

    /// Everything waiting, oldest first; the queue is left empty.
    pub fn take(&self) -> Batch {
        let mut q = self.queue();
        let capacity = q.waiting.len();
        std::mem::replace(&mut q.waiting, Vec::with_capacity(capacity))
    }

    /// Hands the buffers of a folded batch back for the tap to reuse.
    pub fn recycle(&self, batch: Batch) {
        let mut q = self.queue();
        let room = SPARE_KEPT.saturating_sub(q.spare.len());
        q.spare
            .extend(batch.into_iter().take(room).map(|(_, bytes)| bytes));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keeps_the_order_drops_past_the_bound_and_reuses_buffers() {
        let feed = Feed::default();
        assert!(feed.push(Topic::Telemetry, b"one"));
        assert!(feed.push(Topic::Events, b"two"));
        let batch = feed.take();
        assert_eq!(
            batch,
            vec![
                (Topic::Telemetry, b"one".to_vec()),
                (Topic::Events, b"two".to_vec())
            ]
        );
        assert!(feed.take().is_empty());
        // The spare buffers are handed out last first: "two"'s takes the next message.
        let reused = batch[1].1.as_ptr();
        feed.recycle(batch);
        assert!(feed.push(Topic::Status, b"six"));
        let again = feed.take();
        assert_eq!(again, vec![(Topic::Status, b"six".to_vec())]);
        assert!(std::ptr::eq(again[0].1.as_ptr(), reused));
        for k in 0..FEED_QUEUE {
            assert!(feed.push(Topic::Events, &[k as u8]), "message {k}");
        }
        assert!(!feed.push(Topic::Events, b"over"));
        assert_eq!(feed.take().len(), FEED_QUEUE);
        assert!(feed.push(Topic::Events, b"room again"));
    }
}
