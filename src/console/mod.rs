//! The operator console: a browser view of the grid, the attacks and the daemon's
//! recommendations, served by the node itself (`--console ADDR` on `run`, `sim`, `demo`,
//! `replay`) or over a recorded log (`gridsentry console --log FILE.mcap`).
//!
//! Contract:
//! - The console is fed the messages the node records (the same `RecordFn` tap as the MCAP
//!   recorder), through a bounded buffer (`feed::Feed`) that never blocks the caller on the
//!   console and never wakes its thread: a full buffer drops the message and counts it
//!   (`ConsoleStats::dropped`). It runs on its own thread and runtime, folds the buffer every
//!   `PUSH_EVERY` (and before answering a request), so neither a slow browser nor a flood of
//!   requests nor the feed itself takes time from the decision path.
//! - What it shows is `view::ConsoleView`, a pure fold of those messages; the replay console
//!   folds the log's messages (`replay::Timeline`) with the same code, so the live page and the
//!   replay of its log agree (`tests/console_http.rs`, against the `mcap` Python reader).
//! - HTTP: `GET` only (`/`, `/app.js`, `/style.css`, `/api/info`, `/api/state`, `/api/events`,
//!   `/api/history`, `/api/stream`); unknown paths 404, other methods 405, requests with a
//!   body, a long URI or a foreign `Host` refused; no endpoint changes the node's state; at most
//!   `max_connections` connections at once. `docs/CONSOLE.md` documents the endpoints.
//! - Binding is done before the node starts: an address that cannot be bound is a start-up
//!   error naming it. Loopback unless the address says otherwise.

mod assets;
mod feed;
mod http;
pub mod layout;
pub mod replay;
pub mod view;

use std::net::{SocketAddr, TcpListener};
use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, RwLock};
use std::thread::JoinHandle;

use tokio::sync::{oneshot, watch};

use crate::msgs::{Message, RecommendationHead, TelemetryHead, Topic, from_cdr};
use crate::node::run::RecordFn;
pub use http::{DEFAULT_ADDR, MAX_CONNECTIONS};

/// Messages waiting for the console thread to fold them; more are dropped and counted.
pub const FEED_QUEUE: usize = 8192;

#[derive(Debug, thiserror::Error)]
pub enum ConsoleError {
    #[error(
        "--console {addr}: cannot listen there: {source} (is another console or program on that port? pick another with --console 127.0.0.1:PORT)"
    )]
    Bind {
        addr: String,
        source: std::io::Error,
    },
    #[error("--console {0}: not an address (expected HOST:PORT, e.g. 127.0.0.1:8080)")]
    Address(String),
    #[error("grid layout: {0}")]
    Layout(#[from] layout::LayoutError),
    #[error("starting the console thread: {0}")]
    Thread(std::io::Error),
}

/// `--console` with no value means `DEFAULT_ADDR`; a bare port means loopback.
pub fn parse_addr(s: &str) -> Result<SocketAddr, ConsoleError> {
    let s = s.trim();
    let text = if s.is_empty() {
        DEFAULT_ADDR.to_string()
    } else if s.chars().all(|c| c.is_ascii_digit()) {
        format!("127.0.0.1:{s}")
    } else {
        s.to_string()
    };
    text.parse()
        .map_err(|_| ConsoleError::Address(s.to_string()))
}

/// Counters of one console (`/api/state`'s `console` field and the node's summary).
#[derive(Debug, Default)]
pub struct ConsoleStats {
    /// Messages the console took in.
    pub fed: AtomicU64,
    /// Messages dropped because the console thread was behind.
    pub dropped: AtomicU64,
    /// Messages whose payload did not decode.
    pub undecodable: AtomicU64,
    /// Requests answered with 2xx.
    pub served: AtomicU64,
    /// Requests refused (404, 405, 4xx).
    pub refused: AtomicU64,
}

impl ConsoleStats {
    pub fn snapshot(&self) -> serde_json::Value {
        let g = |a: &AtomicU64| a.load(Ordering::Relaxed);
        serde_json::json!({
            "fed": g(&self.fed), "dropped": g(&self.dropped), "undecodable": g(&self.undecodable),
            "served": g(&self.served), "refused": g(&self.refused),
        })
    }
}

/// What the HTTP side serves from.
pub(crate) enum Source {
    Live {
        view: Box<RwLock<view::ConsoleView>>,
        version: watch::Sender<u64>,
        feed: Arc<feed::Feed>,
    },
    Replay(replay::Timeline),
}

pub(crate) struct Shared {
    pub source: Source,
    pub coords: Option<layout::Coords>,
    pub stats: Arc<ConsoleStats>,
    pub addr: SocketAddr,
}

impl Shared {
    /// Folds what the node fed since the last call into the live view, in the order it was
    /// recorded, and tells the pushed streams once; nothing for a replay console.
    pub(crate) fn catch_up(&self) {
        let Source::Live {
            view,
            version,
            feed,
        } = &self.source
        else {
            return;
        };
        let Ok(mut v) = view.write() else {
            return;
        };
        // Taken under the view's lock: two catch-ups cannot fold their batches out of order.
        let batch = feed.take();
        if batch.is_empty() {
            return;
        }
        // Only the newest telemetry and recommendation are kept whole: of the older ones the
        // view needs their history points, which their heads carry.
        let newest = |topic| batch.iter().rposition(|(t, _)| *t == topic);
        let (newest_telemetry, newest_recommendation) =
            (newest(Topic::Telemetry), newest(Topic::Recommendation));
        let mut applied = false;
        for (k, (topic, bytes)) in batch.iter().enumerate() {
            let folded = match topic {
                Topic::Telemetry if Some(k) != newest_telemetry => {
                    from_cdr::<TelemetryHead>(bytes).map(|h| v.apply_superseded_telemetry(&h))
                }
                Topic::Recommendation if Some(k) != newest_recommendation => {
                    from_cdr::<RecommendationHead>(bytes)
                        .map(|h| v.apply_superseded_recommendation(&h))
                }
                _ => Message::from_cdr(*topic, bytes).map(|m| v.apply(m)),
            };
            match folded {
                Ok(()) => applied = true,
                Err(_) => {
                    self.stats.undecodable.fetch_add(1, Ordering::Relaxed);
                }
            }
        }
        drop(v);
        if applied {
            version.send_modify(|n| *n += 1);
        }
        feed.recycle(batch);
    }
}

/// A running console.
pub struct Console {
    addr: SocketAddr,
    feed: Option<Arc<feed::Feed>>,
    stats: Arc<ConsoleStats>,
    stop: Option<oneshot::Sender<()>>,
    thread: Option<JoinHandle<()>>,
}

impl Console {
    /// A live console on `addr`, fed through `record_fn`; `dataset` for the layout.
    pub fn live(addr: SocketAddr, dataset: Option<&Path>) -> Result<Console, ConsoleError> {
        let coords = layout::read_coords(dataset)?;
        let feed = Arc::new(feed::Feed::default());
        let (version, _) = watch::channel(0u64);
        let source = Source::Live {
            view: Box::new(RwLock::new(view::ConsoleView::new())),
            version,
            feed: Arc::clone(&feed),
        };
        Console::start(addr, source, coords, Some(feed))
    }

    /// A console over a recorded log's messages.
    pub fn replay(
        addr: SocketAddr,
        dataset: Option<&Path>,
        messages: Vec<Message>,
    ) -> Result<Console, ConsoleError> {
        let coords = layout::read_coords(dataset)?;
        let source = Source::Replay(replay::Timeline::new(messages));
        Console::start(addr, source, coords, None)
    }

    fn start(
        addr: SocketAddr,
        source: Source,
        coords: Option<layout::Coords>,
        feed: Option<Arc<feed::Feed>>,
    ) -> Result<Console, ConsoleError> {
        let listener = TcpListener::bind(addr).map_err(|source| ConsoleError::Bind {
            addr: addr.to_string(),
            source,
        })?;
        let bound = listener.local_addr().map_err(|source| ConsoleError::Bind {
            addr: addr.to_string(),
            source,
        })?;
        listener
            .set_nonblocking(true)
            .map_err(|source| ConsoleError::Bind {
                addr: addr.to_string(),
                source,
            })?;
        let stats = Arc::new(ConsoleStats::default());
        let shared = Arc::new(Shared {
            source,
            coords,
            stats: Arc::clone(&stats),
            addr: bound,
        });
        let (stop_tx, stop_rx) = oneshot::channel();
        let thread = std::thread::Builder::new()
            .name("gridsentry-console".into())
            .spawn(move || http::run(listener, shared, stop_rx))
            .map_err(ConsoleError::Thread)?;
        Ok(Console {
            addr: bound,
            feed,
            stats,
            stop: Some(stop_tx),
            thread: Some(thread),
        })
    }

    /// The address it listens on (the port chosen when `addr` asked for port 0).
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    pub fn url(&self) -> String {
        format!("http://{}/", self.addr)
    }

    pub fn stats(&self) -> &Arc<ConsoleStats> {
        &self.stats
    }

    /// The tap to feed it: (topic, CDR payload, log time, publish time), as the recorder takes.
    /// Never blocks; `None` for a replay console.
    pub fn record_fn(&self) -> Option<RecordFn> {
        let feed = self.feed.clone()?;
        let stats = Arc::clone(&self.stats);
        Some(Arc::new(
            move |topic: Topic, bytes: &[u8], _log, _publish| {
                let counter = if feed.push(topic, bytes) {
                    &stats.fed
                } else {
                    &stats.dropped
                };
                counter.fetch_add(1, Ordering::Relaxed);
            },
        ))
    }

    /// Stop serving and wait for the thread.
    pub fn stop(mut self) {
        self.shutdown();
    }

    /// Serve until the process is asked to stop (SIGINT/SIGTERM), then stop.
    pub fn wait_for_signal(self) {
        http::wait_for_signal();
        self.stop();
    }

    fn shutdown(&mut self) {
        if let Some(s) = self.stop.take() {
            let _ = s.send(());
        }
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for Console {
    fn drop(&mut self) {
        self.shutdown();
    }
}

/// Both taps in one: the recorder's and the console's (either may be absent).
pub fn tee(a: Option<RecordFn>, b: Option<RecordFn>) -> Option<RecordFn> {
    match (a, b) {
        (Some(a), Some(b)) => Some(Arc::new(move |t: Topic, bytes: &[u8], log, publish| {
            a(t, bytes, log, publish);
            b(t, bytes, log, publish);
        })),
        (a, None) => a,
        (None, b) => b,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msgs::{
        GridAction, GridEvent, GridInfo, GridTelemetry, Recommendation, action_kind, event_kind,
    };

    /// A live console's view after a stream of messages, folded in uneven batches (so most
    /// telemetry and recommendations are read only as heads), equals the view that folds each
    /// message whole.
    #[test]
    fn batched_folding_with_heads_equals_folding_every_message_whole() {
        let mut msgs = vec![Message::GridInfo(GridInfo {
            line_names: vec!["a".into(), "b".into(), "c".into()],
            thermal_limits: vec![10.0, 20.0, 0.0],
            ..Default::default()
        })];
        for step in 0..60u32 {
            let x = f64::from(step);
            msgs.push(Message::Telemetry(GridTelemetry {
                step,
                scenario: "s".into(),
                a_or: vec![x, 30.0 - x / 2.0, 5.0],
                line_status: vec![true, step % 9 != 4, true],
                load_p_forecast: vec![x; 6],
                ..Default::default()
            }));
            msgs.push(Message::Recommendation(Recommendation {
                step,
                action: GridAction {
                    kind: if step % 5 == 0 {
                        action_kind::TOPOLOGY
                    } else {
                        action_kind::DO_NOTHING
                    },
                    description: format!("action at {step}"),
                    ..Default::default()
                },
                candidates: vec![Default::default(); 2],
                ..Default::default()
            }));
            if step % 9 == 3 {
                msgs.push(Message::Event(GridEvent {
                    kind: event_kind::ADVERSARY_TRIP,
                    step,
                    line: 1,
                    ..Default::default()
                }));
            }
        }
        let feed = Arc::new(feed::Feed::default());
        let (version, _) = watch::channel(0u64);
        let shared = Shared {
            source: Source::Live {
                view: Box::new(RwLock::new(view::ConsoleView::new())),
                version,
                feed: Arc::clone(&feed),
            },
            coords: None,
            stats: Arc::new(ConsoleStats::default()),
            addr: SocketAddr::from(([127, 0, 0, 1], 0)),
        };
        let mut whole = view::ConsoleView::new();
        let mut batch_end = 0;
        for (k, m) in msgs.iter().enumerate() {
            let bytes = m.to_cdr().expect("encode");
            assert!(feed.push(m.topic(), &bytes));
            whole.apply(m.clone());
            if k == batch_end {
                shared.catch_up();
                batch_end += 1 + k % 23;
            }
        }
        shared.catch_up();
        let Source::Live { view, .. } = &shared.source else {
            unreachable!()
        };
        let live = view.read().expect("view");
        assert_eq!(live.state(), whole.state());
        assert_eq!(live.history(), whole.history());
        assert_eq!(live.events(), whole.events());
        assert!(live.history().iter().any(|p| p.action) && live.history().iter().any(|p| p.attack));
        assert_eq!(shared.stats.undecodable.load(Ordering::Relaxed), 0);
    }
}
