//! The daemon's sequence contract: which telemetry snapshots are new, duplicated, older or an
//! implausible jump, judged per source.
//!
//! **Sources.** A source is a publisher as its transport identifies it ([`Source`]: the
//! iceoryx2 publisher port id, the DDS writer GUID). Each source has its own sequence state, so
//! two live publishers that interleave (a simulator and a SCADA bridge, two bridges) are judged
//! each against its own last snapshot: neither locks the other out, and a restarted process
//! (a new publisher id) starts afresh. Samples that name no publisher (in-process callers, a
//! replayed log) share one state, [`Source::UNKNOWN`]. At most [`MAX_SOURCES`] sources are
//! tracked: a new one beyond that evicts the source whose last accepted snapshot is the oldest
//! (counted in [`Sequences::evicted`], logged), which, should it come back, starts afresh.
//!
//! **Per source.** Against the source's last accepted snapshot (seq S, stamp T), a snapshot
//! with seq s and stamp t (both valid otherwise) is:
//! - `duplicate` if s = S and t ≤ T (the same message again);
//! - `out_of_order` if s < S and t ≤ T (sent before the one already used);
//! - accepted as a **restart** of its source if s ≤ S and t > T: a restarted simulator or
//!   bridge that keeps its identity numbers from 1 again, and its snapshots are newer than the
//!   last one used;
//! - accepted if S < s ≤ S + `daemon.seq_window` (0 = no window);
//! - `seq_jump` if s > S + `daemon.seq_window`: rejected, S and T stay, so one hostile or
//!   corrupt number (2^64 − 1) cannot shut the source out. Only `daemon.seq_resync`
//!   consecutive such snapshots of the source, each numbered 1..=seq_window after the previous
//!   one and stamped later, move S: the last of them is accepted (a source whose numbering
//!   really jumped, e.g. after a long outage, is followed again).
//!
//! **Across sources.** A snapshot with the seq and stamp of one of the last
//! [`RECENT_ACCEPTED`] accepted from any source is a `duplicate`: the same message received
//! over a second transport (a node subscribed on both iceoryx2 and ROS 2) is decided once.

use std::collections::{HashMap, VecDeque};

use super::telemetry::Reject;
use crate::logging::SharedLimiter;
use crate::msgs::Source;

/// Sources whose sequence state is kept.
pub const MAX_SOURCES: usize = 64;
/// Accepted (seq, stamp) pairs remembered across sources, to refuse the same snapshot received
/// over a second transport.
pub const RECENT_ACCEPTED: usize = 64;

/// `daemon.seq_window` and `daemon.seq_resync`.
#[derive(Clone, Copy, Debug)]
pub struct SeqRules {
    pub window: u64,
    pub resync: u32,
}

/// How a snapshot's sequence number relates to its source's last accepted one (module doc).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Order {
    Next,
    Restart,
    Jump,
}

#[derive(Debug)]
struct Stream {
    /// (seq, stamp ns) of the source's last accepted snapshot.
    last: (u64, u64),
    /// (seq, stamp ns, count) of the source's current run of consistent `seq_jump` snapshots.
    jumps: Option<(u64, u64, u32)>,
    /// When it was last accepted, on [`Sequences`]'s own clock (for eviction).
    used: u64,
}

/// The sequence state of every tracked source.
#[derive(Debug, Default)]
pub struct Sequences {
    streams: HashMap<Source, Stream>,
    recent: VecDeque<(u64, u64)>,
    clock: u64,
    evicted: u64,
}

static EVICTION_LOG: SharedLimiter = SharedLimiter::new();

impl Sequences {
    /// Sources tracked now.
    pub fn sources(&self) -> usize {
        self.streams.len()
    }

    /// Sources forgotten to make room for a new one.
    pub fn evicted(&self) -> u64 {
        self.evicted
    }

    /// Where `seq`/`stamp` from `source` stands (module doc); `Err` for duplicates and older
    /// snapshots. Changes nothing: [`Sequences::accept`] does, once the snapshot is valid.
    pub fn order(
        &self,
        source: Source,
        seq: u64,
        stamp: u64,
        rules: SeqRules,
    ) -> Result<Order, Reject> {
        if self.recent.contains(&(seq, stamp)) {
            return Err(Reject {
                code: "duplicate",
                detail: format!(
                    "sequence number {seq} (stamp {stamp} ns) from {source} was accepted already (the same snapshot again, e.g. over a second transport)"
                ),
            });
        }
        let Some(stream) = self.streams.get(&source) else {
            return Ok(Order::Next);
        };
        let (last, last_stamp) = stream.last;
        if seq > last {
            let step = seq - last;
            return Ok(if rules.window == 0 || step <= rules.window {
                Order::Next
            } else {
                Order::Jump
            });
        }
        if stamp > last_stamp {
            return Ok(Order::Restart);
        }
        let code = if seq == last {
            "duplicate"
        } else {
            "out_of_order"
        };
        Err(Reject {
            code,
            detail: format!(
                "sequence number {seq} (stamp {stamp} ns) from {source} after {last} (stamp {last_stamp} ns)"
            ),
        })
    }

    /// Take a valid snapshot whose [`Sequences::order`] was `order`: it becomes its source's
    /// last, except a `Jump` that does not complete a resynchronising run (`Err(seq_jump)`).
    pub fn accept(
        &mut self,
        source: Source,
        seq: u64,
        stamp: u64,
        order: Order,
        rules: SeqRules,
    ) -> Result<(), Reject> {
        self.clock += 1;
        if let Some(stream) = self.streams.get_mut(&source) {
            let last = stream.last.0;
            match order {
                Order::Next => {}
                Order::Restart => tracing::info!(
                    "telemetry sequence of {source} restarted: {seq} after {last}, stamped later"
                ),
                Order::Jump => {
                    let count = match stream.jumps {
                        Some((s, t, n))
                            if seq > s
                                && (rules.window == 0 || seq - s <= rules.window)
                                && stamp > t =>
                        {
                            n + 1
                        }
                        _ => 1,
                    };
                    stream.jumps = Some((seq, stamp, count));
                    if count < rules.resync {
                        return Err(Reject {
                            code: "seq_jump",
                            detail: format!(
                                "sequence number {seq} from {source} jumps {} past {last} (limit {}, daemon.seq_window)",
                                seq.wrapping_sub(last),
                                rules.window
                            ),
                        });
                    }
                    tracing::warn!(
                        "telemetry sequence of {source} resynchronised at {seq} after {} consistent jumps",
                        rules.resync
                    );
                }
            }
            *stream = Stream {
                last: (seq, stamp),
                jumps: None,
                used: self.clock,
            };
        } else {
            if self.streams.len() >= MAX_SOURCES {
                self.evict_oldest();
            }
            self.streams.insert(
                source,
                Stream {
                    last: (seq, stamp),
                    jumps: None,
                    used: self.clock,
                },
            );
        }
        if self.recent.len() >= RECENT_ACCEPTED {
            self.recent.pop_front();
        }
        self.recent.push_back((seq, stamp));
        Ok(())
    }

    fn evict_oldest(&mut self) {
        let Some(oldest) = self
            .streams
            .iter()
            .min_by_key(|(_, s)| s.used)
            .map(|(k, _)| *k)
        else {
            return;
        };
        self.streams.remove(&oldest);
        self.evicted += 1;
        let evicted = self.evicted;
        EVICTION_LOG.warn("telemetry source evicted", || {
            format!(
                "more than {MAX_SOURCES} telemetry sources: forgot the sequence state of {oldest}, the least recently accepted ({evicted} evicted so far)"
            )
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const RULES: SeqRules = SeqRules {
        window: 1000,
        resync: 3,
    };

    fn source(id: u128) -> Source {
        Source {
            transport: "iceoryx2",
            publisher: Some(id),
        }
    }

    fn offer(s: &mut Sequences, src: Source, seq: u64, stamp: u64) -> Result<(), &'static str> {
        let order = s.order(src, seq, stamp, RULES).map_err(|r| r.code)?;
        s.accept(src, seq, stamp, order, RULES).map_err(|r| r.code)
    }

    #[test]
    fn interleaved_sources_are_judged_apart() {
        let mut s = Sequences::default();
        let (a, b) = (source(1), source(2));
        for k in 0..10u64 {
            assert_eq!(offer(&mut s, a, 1 + k, 100 + 2 * k), Ok(()), "a {k}");
            assert_eq!(
                offer(&mut s, b, 5_000_000 + k, 101 + 2 * k),
                Ok(()),
                "b {k}"
            );
        }
        // Each source keeps its own rules: a's duplicate and b's jump are still refused.
        assert_eq!(offer(&mut s, a, 10, 50), Err("duplicate"));
        assert_eq!(offer(&mut s, b, 9_000_000, 500), Err("seq_jump"));
        assert_eq!(offer(&mut s, a, 11, 501), Ok(()));
        // One shared state (no publisher ids) is what locked the second stream out.
        let mut shared = Sequences::default();
        let u = Source::UNKNOWN;
        assert_eq!(offer(&mut shared, u, 1, 100), Ok(()));
        assert_eq!(offer(&mut shared, u, 5_000_000, 101), Err("seq_jump"));
        assert_eq!(offer(&mut shared, u, 2, 102), Ok(()));
        assert_eq!(offer(&mut shared, u, 5_000_001, 103), Err("seq_jump"));
    }

    #[test]
    fn the_same_snapshot_over_a_second_transport_is_a_duplicate() {
        let mut s = Sequences::default();
        let ros = Source {
            transport: "ros2",
            publisher: Some(7),
        };
        assert_eq!(offer(&mut s, source(1), 1, 100), Ok(()));
        assert_eq!(offer(&mut s, ros, 1, 100), Err("duplicate"));
        assert_eq!(offer(&mut s, ros, 2, 110), Ok(()));
        assert_eq!(offer(&mut s, source(1), 2, 110), Err("duplicate"));
    }

    #[test]
    fn sources_are_bounded_and_the_oldest_evicted() {
        let mut s = Sequences::default();
        for id in 0..MAX_SOURCES as u128 + 5 {
            assert_eq!(offer(&mut s, source(id), 10, 1000 + id as u64), Ok(()));
        }
        assert_eq!(s.sources(), MAX_SOURCES);
        assert_eq!(s.evicted(), 5);
        // Source 0 was evicted: its old number is accepted afresh. The newest one still has
        // its state: the same number again is refused.
        assert_eq!(offer(&mut s, source(0), 3, 5000), Ok(()));
        let newest = source(MAX_SOURCES as u128 + 4);
        assert_eq!(offer(&mut s, newest, 10, 1), Err("duplicate"));
    }
}
