//! What gets logged, the one place for it.
//!
//! **Filter.** [`env_filter`]: `RUST_LOG` when it is set and valid, else [`DEFAULT_FILTER`],
//! which keeps this crate at `warn` and every other crate at `error` (RustDDS would otherwise
//! warn about every unmatched reader proxy and multicast membership). iceoryx2 logs through its
//! own logger, not `tracing`: `transport::iceoryx_setup` sets its level from `IOX2_LOG_LEVEL`,
//! else from the most verbose level `RUST_LOG` asks for ([`requested_max_level`]), else
//! `error`.
//!
//! **Rate limits.** A warning that can repeat per message (a rejected snapshot, a lost sample, a
//! failed publish, a missed recommendation) is said in full the first time, then at most once
//! per window with how many followed and the latest detail ([`RateLimited`], and
//! [`SharedLimiter`] for code without state of its own). [`flush`](RateLimited::flush) reports
//! a window that has passed with events not yet said (call it on a tick, so a burst that stops
//! is still reported).

use std::collections::BTreeMap;
use std::sync::Mutex;
use std::time::{Duration, Instant};

#[cfg(feature = "daemon")]
use tracing_subscriber::EnvFilter;
#[cfg(feature = "daemon")]
use tracing_subscriber::filter::LevelFilter;

/// The log filter without `RUST_LOG`: this crate's warnings, other crates' errors.
pub const DEFAULT_FILTER: &str = "error,gridsentry=warn";

/// The `tracing` filter: `RUST_LOG` if set and valid, else [`DEFAULT_FILTER`].
#[cfg(feature = "daemon")]
pub fn env_filter() -> EnvFilter {
    EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new(DEFAULT_FILTER))
}

/// The most verbose level `RUST_LOG` asks for anywhere (`None` when it is unset or invalid), so
/// that loggers outside `tracing` can follow it.
#[cfg(feature = "daemon")]
pub fn requested_max_level() -> Option<LevelFilter> {
    EnvFilter::try_from_default_env()
        .ok()
        .and_then(|f| f.max_level_hint())
}

/// The window of every rate-limited log line unless a caller chooses another.
pub const LOG_WINDOW: Duration = Duration::from_secs(1);

/// What to log for one event.
#[derive(Clone, Debug, PartialEq)]
pub enum Say {
    /// The first event of its key (or the first after a quiet window): log it in full.
    First,
    /// `count` events (this one included) since the last line, `secs` ago; `latest` is this
    /// event's detail.
    Repeated { count: u64, secs: f64 },
}

#[derive(Debug)]
struct Window {
    since: Instant,
    suppressed: u64,
    latest: String,
}

/// Rate limits per key (a reason code, a message kind).
#[derive(Debug)]
pub struct RateLimited<K: Ord> {
    window: Duration,
    open: BTreeMap<K, Window>,
}

impl<K: Ord + Clone> Default for RateLimited<K> {
    fn default() -> Self {
        RateLimited::new(LOG_WINDOW)
    }
}

/// A window that has passed with `count` events not yet logged, the latest with `latest`.
#[derive(Clone, Debug, PartialEq)]
pub struct Pending<K> {
    pub key: K,
    pub count: u64,
    pub secs: f64,
    pub latest: String,
}

impl<K: Ord + Clone> RateLimited<K> {
    pub fn new(window: Duration) -> Self {
        RateLimited {
            window,
            open: BTreeMap::new(),
        }
    }

    /// Note one event of `key` with its `detail`; `Some` when a line is due now.
    pub fn note(&mut self, key: &K, detail: &str, now: Instant) -> Option<Say> {
        let window = self.window;
        let Some(w) = self.open.get_mut(key) else {
            self.open.insert(
                key.clone(),
                Window {
                    since: now,
                    suppressed: 0,
                    latest: String::new(),
                },
            );
            return Some(Say::First);
        };
        let elapsed = now.duration_since(w.since);
        if elapsed < window {
            w.suppressed += 1;
            detail.clone_into(&mut w.latest);
            return None;
        }
        let say = Say::Repeated {
            count: w.suppressed + 1,
            secs: elapsed.as_secs_f64(),
        };
        *w = Window {
            since: now,
            suppressed: 0,
            latest: String::new(),
        };
        Some(say)
    }

    /// The windows that have passed with events not yet logged (they start again now); quiet
    /// windows are closed, so the next event of their key is logged in full.
    pub fn flush(&mut self, now: Instant) -> Vec<Pending<K>> {
        let window = self.window;
        let mut due = Vec::new();
        self.open.retain(|key, w| {
            let elapsed = now.duration_since(w.since);
            if elapsed < window {
                return true;
            }
            if w.suppressed == 0 {
                return false;
            }
            due.push(Pending {
                key: key.clone(),
                count: w.suppressed,
                secs: elapsed.as_secs_f64(),
                latest: std::mem::take(&mut w.latest),
            });
            w.since = now;
            w.suppressed = 0;
            true
        });
        due
    }
}

/// A process-wide limiter for WARN lines keyed by a static kind, for code that has no state of
/// its own to keep one in (a transport's receive path, a publish call).
pub struct SharedLimiter(Mutex<Option<RateLimited<&'static str>>>);

impl SharedLimiter {
    pub const fn new() -> Self {
        SharedLimiter(Mutex::new(None))
    }

    /// Log `message` at WARN under `kind`, rate-limited: the first in full, then at most one line
    /// per [`LOG_WINDOW`] saying how many there were and the latest.
    pub fn warn(&self, kind: &'static str, message: impl FnOnce() -> String) {
        let Ok(mut guard) = self.0.lock() else {
            return;
        };
        let limiter = guard.get_or_insert_with(RateLimited::default);
        let now = Instant::now();
        let text = message();
        match limiter.note(&kind, &text, now) {
            Some(Say::First) => tracing::warn!("{text}"),
            Some(Say::Repeated { count, secs }) => {
                tracing::warn!("{count} × {kind} in the last {secs:.1} s; latest: {text}")
            }
            None => {}
        }
        for p in limiter.flush(now) {
            tracing::warn!(
                "{} × {} in the last {:.1} s; latest: {}",
                p.count,
                p.key,
                p.secs,
                p.latest
            );
        }
    }
}

impl Default for SharedLimiter {
    fn default() -> Self {
        SharedLimiter::new()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn first_in_full_then_counts_per_window() {
        let mut r: RateLimited<&str> = RateLimited::new(Duration::from_secs(1));
        let t0 = Instant::now();
        assert_eq!(r.note(&"a", "1", t0), Some(Say::First));
        assert_eq!(r.note(&"a", "2", t0 + Duration::from_millis(10)), None);
        assert_eq!(
            r.note(&"b", "x", t0 + Duration::from_millis(20)),
            Some(Say::First)
        );
        assert_eq!(r.note(&"a", "3", t0 + Duration::from_millis(30)), None);
        match r.note(&"a", "4", t0 + Duration::from_millis(1100)) {
            Some(Say::Repeated { count, .. }) => assert_eq!(count, 3),
            other => panic!("{other:?}"),
        }
        assert_eq!(r.note(&"a", "5", t0 + Duration::from_millis(1200)), None);
        let due = r.flush(t0 + Duration::from_millis(2200));
        assert_eq!(due.len(), 1, "{due:?}");
        assert_eq!(
            (due[0].key, due[0].count, due[0].latest.as_str()),
            ("a", 1, "5")
        );
        // "b" had a quiet window: closed, so its next event is logged in full again.
        assert_eq!(
            r.note(&"b", "y", t0 + Duration::from_millis(2300)),
            Some(Say::First)
        );
    }
}
