//! The live console's intake. The node's tap copies each recorded message into a bounded
//! lock-free queue (into the buffer of an already folded message, so the tap does not allocate
//! once warm) and wakes no one: the console thread takes the whole batch at most every
//! `PUSH_EVERY`, or when a request needs the view now, and folds it in the order it was
//! recorded. Neither side ever waits for the other: the console thread runs at the lowest
//! priority, and a lock it held when preempted would stall the decision path behind it. So
//! feeding the console costs the decision path two queue operations and a copy.

use crossbeam_queue::ArrayQueue;

use super::FEED_QUEUE;
use crate::msgs::Topic;

/// Buffers of folded messages kept for the tap to reuse (more are freed).
const SPARE_KEPT: usize = 1024;

/// Messages in the order they were recorded: (topic, CDR payload).
pub(crate) type Batch = Vec<(Topic, Vec<u8>)>;

pub(crate) struct Feed {
    waiting: ArrayQueue<(Topic, Vec<u8>)>,
    spare: ArrayQueue<Vec<u8>>,
}

impl Default for Feed {
    fn default() -> Feed {
        Feed {
            waiting: ArrayQueue::new(FEED_QUEUE),
            spare: ArrayQueue::new(SPARE_KEPT),
        }
    }
}

impl Feed {
    /// Copies one message in; false (and nothing kept) when `FEED_QUEUE` messages are waiting.
    pub fn push(&self, topic: Topic, bytes: &[u8]) -> bool {
        if self.waiting.is_full() {
            return false;
        }
        let mut buf = self.spare.pop().unwrap_or_default();
        buf.clear();
        buf.extend_from_slice(bytes);
        match self.waiting.push((topic, buf)) {
            Ok(()) => true,
            // Another tap filled the last place in between.
            Err((_, buf)) => {
                let _ = self.spare.push(buf);
                false
            }
        }
    }

    /// Everything waiting when called, oldest first.
    pub fn take(&self) -> Batch {
        let waiting = self.waiting.len();
        let mut batch = Vec::with_capacity(waiting);
        for _ in 0..waiting {
            match self.waiting.pop() {
                Some(m) => batch.push(m),
                None => break,
            }
        }
        batch
    }

    /// Hands the buffers of a folded batch back for the tap to reuse.
    pub fn recycle(&self, batch: Batch) {
        for (_, bytes) in batch {
            if self.spare.push(bytes).is_err() {
                break;
            }
        }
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
        // The spare buffers are handed out first in, first out: "one"'s takes the next message.
        let reused = batch[0].1.as_ptr();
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
