//! The console's HTTP side: its own thread and single-threaded runtime, the routes, the
//! request guard (method, body, URI length, `Host`), the connection limit, the fold of the
//! node's feed into the live view (every `PUSH_EVERY`, and before a request reads the view)
//! and the pushed updates (server-sent events, at most one per `PUSH_EVERY` per client).

use std::convert::Infallible;
use std::net::SocketAddr;
use std::pin::Pin;
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::task::{Context, Poll};
use std::time::Duration;

use axum::Router;
use axum::extract::{Query, Request, State};
use axum::http::{HeaderValue, Method, StatusCode, header};
use axum::middleware::{self, Next};
use axum::response::sse::{Event, KeepAlive, Sse};
use axum::response::{IntoResponse, Json, Response};
use axum::routing::get;
use serde::Deserialize;
use serde_json::{Value, json};
use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};
use tokio::sync::{OwnedSemaphorePermit, Semaphore, oneshot, watch};

use super::view::ConsoleView;
use super::{Shared, Source, assets, layout};

pub const DEFAULT_ADDR: &str = "127.0.0.1:8080";
/// Connections served at once; more wait in the listen backlog.
pub const MAX_CONNECTIONS: usize = 32;
/// The most often an update is pushed to one browser, however fast the loop runs.
pub const PUSH_EVERY: Duration = Duration::from_millis(100);
/// Longer request targets are refused (the console's own are short).
pub const MAX_URI_BYTES: usize = 2048;

struct App {
    shared: Arc<Shared>,
    stop: watch::Receiver<bool>,
}

pub(super) fn run(
    listener: std::net::TcpListener,
    shared: Arc<Shared>,
    stop: oneshot::Receiver<()>,
) {
    // A best-effort view: only CPU time nothing else wants, whatever the node's priority.
    crate::realtime::idle();
    let rt = match tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
    {
        Ok(rt) => rt,
        Err(e) => {
            tracing::error!("console: cannot start its runtime: {e}");
            return;
        }
    };
    rt.block_on(async move {
        let listener = match tokio::net::TcpListener::from_std(listener) {
            Ok(l) => l,
            Err(e) => {
                tracing::error!("console: {e}");
                return;
            }
        };
        let (stop_tx, stop_rx) = watch::channel(false);
        if matches!(shared.source, Source::Live { .. }) {
            tokio::spawn(fold_feed(Arc::clone(&shared)));
        }
        let app = Arc::new(App {
            shared: Arc::clone(&shared),
            stop: stop_rx.clone(),
        });
        let router = router(app);
        let limited = Limited {
            inner: listener,
            permits: Arc::new(Semaphore::new(MAX_CONNECTIONS)),
        };
        let mut stop_wait = stop_rx;
        let server = axum::serve(limited, router).with_graceful_shutdown(async move {
            let _ = stop_wait.wait_for(|s| *s).await;
        });
        tokio::spawn(async move {
            let _ = stop.await;
            let _ = stop_tx.send(true);
        });
        if let Err(e) = server.await {
            tracing::error!("console: {e}");
        }
    });
}

/// Folds what the node fed into the view every `PUSH_EVERY` (the page's push rate), so the
/// feed's buffer stays short with no client connected and the node never wakes this thread.
async fn fold_feed(shared: Arc<Shared>) {
    let mut tick = tokio::time::interval(PUSH_EVERY);
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    loop {
        tick.tick().await;
        shared.catch_up();
    }
}

fn router(app: Arc<App>) -> Router {
    Router::new()
        .route(
            "/",
            get(|| async { page(assets::INDEX_HTML, "text/html; charset=utf-8") }),
        )
        .route(
            "/app.js",
            get(|| async { page(assets::APP_JS, "text/javascript; charset=utf-8") }),
        )
        .route(
            "/style.css",
            get(|| async { page(assets::STYLE_CSS, "text/css; charset=utf-8") }),
        )
        .route("/api/info", get(info))
        .route("/api/state", get(state))
        .route("/api/events", get(events))
        .route("/api/history", get(history))
        .route("/api/stream", get(stream))
        .fallback(|| async { refuse(StatusCode::NOT_FOUND, "no such path") })
        .layer(middleware::from_fn_with_state(Arc::clone(&app), guard))
        .with_state(app)
}

fn page(body: &'static str, kind: &'static str) -> Response {
    (
        [
            (header::CONTENT_TYPE, HeaderValue::from_static(kind)),
            (header::CACHE_CONTROL, HeaderValue::from_static("no-cache")),
        ],
        body,
    )
        .into_response()
}

fn refuse(code: StatusCode, why: &str) -> Response {
    (code, Json(json!({"error": why}))).into_response()
}

/// Refuses what the console never needs, then counts the answer.
async fn guard(State(app): State<Arc<App>>, req: Request, next: Next) -> Response {
    let why = if req.method() != Method::GET && req.method() != Method::HEAD {
        Some((
            StatusCode::METHOD_NOT_ALLOWED,
            "the console is read-only: GET only",
        ))
    } else if req.uri().to_string().len() > MAX_URI_BYTES {
        Some((StatusCode::URI_TOO_LONG, "request target too long"))
    } else if has_body(&req) {
        Some((
            StatusCode::PAYLOAD_TOO_LARGE,
            "the console takes no request body",
        ))
    } else if !host_allowed(&req, app.shared.addr) {
        Some((
            StatusCode::MISDIRECTED_REQUEST,
            "Host header is not this loopback console",
        ))
    } else {
        None
    };
    let response = match why {
        Some((code, text)) => {
            let mut r = refuse(code, text);
            if code == StatusCode::METHOD_NOT_ALLOWED {
                r.headers_mut()
                    .insert(header::ALLOW, HeaderValue::from_static("GET, HEAD"));
            }
            r
        }
        None => next.run(req).await,
    };
    let counter = if response.status().is_success() {
        &app.shared.stats.served
    } else {
        &app.shared.stats.refused
    };
    counter.fetch_add(1, Ordering::Relaxed);
    response
}

fn has_body(req: &Request) -> bool {
    let h = req.headers();
    h.contains_key(header::TRANSFER_ENCODING)
        || h.get(header::CONTENT_LENGTH)
            .is_some_and(|v| v.as_bytes() != b"0")
}

/// On a loopback address only loopback names are accepted (a page elsewhere that rebinds a
/// name to 127.0.0.1 cannot read the console); on another address, any.
fn host_allowed(req: &Request, addr: SocketAddr) -> bool {
    if !addr.ip().is_loopback() {
        return true;
    }
    let Some(host) = req
        .headers()
        .get(header::HOST)
        .and_then(|h| h.to_str().ok())
    else {
        return true;
    };
    let name = match host.rsplit_once(':') {
        Some((n, port)) if port.chars().all(|c| c.is_ascii_digit()) && !n.ends_with(']') => n,
        Some((n, _)) if n.ends_with(']') => n,
        _ => host,
    };
    let name = name.trim_start_matches('[').trim_end_matches(']');
    name.eq_ignore_ascii_case("localhost")
        || name
            .parse::<std::net::IpAddr>()
            .is_ok_and(|ip| ip.is_loopback())
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FrameQuery {
    frame: Option<usize>,
}

/// The view to answer from: the live one now, or a replay's at `frame` (the last by default).
fn view_for(app: &App, q: &FrameQuery) -> Result<(ConsoleView, Value), Response> {
    match &app.shared.source {
        Source::Live { view, .. } => {
            app.shared.catch_up();
            if q.frame.is_some() {
                return Err(refuse(
                    StatusCode::BAD_REQUEST,
                    "frame= is for a replay console; this one is live",
                ));
            }
            let v = view
                .read()
                .map_err(|_| refuse(StatusCode::INTERNAL_SERVER_ERROR, "view lock poisoned"))?;
            Ok((v.clone(), json!({"mode": "live"})))
        }
        Source::Replay(tl) => {
            let last = tl.frames() - 1;
            let frame = q.frame.unwrap_or(last);
            if frame > last {
                return Err(refuse(
                    StatusCode::BAD_REQUEST,
                    &format!("frame {frame} is past the log's last frame {last}"),
                ));
            }
            Ok((
                tl.view_at(frame),
                json!({"mode": "replay", "frame": frame, "frames": tl.frames()}),
            ))
        }
    }
}

fn merge(mut base: Value, extra: Value) -> Value {
    if let (Some(b), Value::Object(e)) = (base.as_object_mut(), extra) {
        b.extend(e);
    }
    base
}

async fn info(State(app): State<Arc<App>>) -> Response {
    app.shared.catch_up();
    let (grid, frames) = match &app.shared.source {
        Source::Live { view, .. } => (
            view.read().ok().and_then(|v| v.info().cloned()),
            Value::Null,
        ),
        Source::Replay(tl) => (tl.info().cloned(), json!(tl.labels())),
    };
    let Some(g) = grid else {
        return refuse(
            StatusCode::SERVICE_UNAVAILABLE,
            "no grid_info received yet (is the simulator or telemetry source running?)",
        );
    };
    let placed = layout::place(&g, app.shared.coords.as_ref());
    let lines: Vec<Value> = g
        .line_names
        .iter()
        .enumerate()
        .map(|(l, name)| {
            json!({
                "name": name,
                "or_sub": g.line_or_sub.get(l),
                "ex_sub": g.line_ex_sub.get(l),
                "thermal_limit": g.thermal_limits.get(l),
                "attackable": g.attackable_lines.contains(&(l as i32)),
            })
        })
        .collect();
    Json(json!({
        "mode": if frames.is_null() { "live" } else { "replay" },
        "grid_id": g.grid_id,
        "substations": placed.substations,
        "layout": {"source": placed.source, "unplaced": placed.unplaced},
        "lines": lines,
        "generators": g.gen_names.iter().zip(&g.gen_sub).map(|(n, s)| json!({"name": n, "sub": s})).collect::<Vec<_>>(),
        "loads": g.load_names.iter().zip(&g.load_sub).map(|(n, s)| json!({"name": n, "sub": s})).collect::<Vec<_>>(),
        "action_table_hash": g.action_table_hash,
        "frames": frames,
    }))
    .into_response()
}

async fn state(State(app): State<Arc<App>>, Query(q): Query<FrameQuery>) -> Response {
    match view_for(&app, &q) {
        Ok((v, extra)) => {
            let s = serde_json::to_value(v.state()).unwrap_or(Value::Null);
            let extra = merge(extra, json!({"console": app.shared.stats.snapshot()}));
            Json(merge(s, extra)).into_response()
        }
        Err(r) => r,
    }
}

async fn events(State(app): State<Arc<App>>, Query(q): Query<FrameQuery>) -> Response {
    match view_for(&app, &q) {
        Ok((v, _)) => Json(v.events()).into_response(),
        Err(r) => r,
    }
}

async fn history(State(app): State<Arc<App>>, Query(q): Query<FrameQuery>) -> Response {
    match view_for(&app, &q) {
        Ok((v, _)) => Json(v.history()).into_response(),
        Err(r) => r,
    }
}

/// Server-sent events: `update` with the state and the events and history points the client
/// has not had yet (all of them first).
async fn stream(State(app): State<Arc<App>>) -> Response {
    let Source::Live { version, .. } = &app.shared.source else {
        return refuse(
            StatusCode::NOT_FOUND,
            "a replay console has no stream: read /api/state?frame=K",
        );
    };
    let rx = version.subscribe();
    let init = (Arc::clone(&app), rx, 0u64, 0u64, true);
    let updates = futures::stream::unfold(init, |(app, mut rx, ev, hi, first)| async move {
        let mut stop = app.stop.clone();
        if !first {
            tokio::select! {
                _ = tokio::time::sleep(PUSH_EVERY) => {}
                _ = stop.wait_for(|s| *s) => return None,
            }
            tokio::select! {
                r = rx.changed() => r.ok()?,
                _ = stop.wait_for(|s| *s) => return None,
            }
        }
        app.shared.catch_up();
        rx.mark_unchanged();
        let Source::Live { view, .. } = &app.shared.source else {
            return None;
        };
        let (payload, ev2, hi2) = {
            let v = view.read().ok()?;
            let s = v.state();
            let p = json!({
                "state": merge(serde_json::to_value(&s).unwrap_or(Value::Null),
                    json!({"mode": "live", "console": app.shared.stats.snapshot()})),
                "events": v.events_since(ev),
                "history": v.history_since(hi),
            });
            (p, s.events_total, s.history_total)
        };
        let event = Event::default().event("update").data(payload.to_string());
        Some((Ok::<Event, Infallible>(event), (app, rx, ev2, hi2, false)))
    });
    Sse::new(updates)
        .keep_alive(KeepAlive::default())
        .into_response()
}

/// Blocks until SIGINT or SIGTERM.
pub(super) fn wait_for_signal() {
    let Ok(rt) = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
    else {
        return;
    };
    rt.block_on(async {
        let mut term =
            match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
                Ok(s) => s,
                Err(_) => {
                    let _ = tokio::signal::ctrl_c().await;
                    return;
                }
            };
        tokio::select! {
            _ = tokio::signal::ctrl_c() => {}
            _ = term.recv() => {}
        }
    });
}

/// A listener that serves at most `permits` connections at once.
struct Limited {
    inner: tokio::net::TcpListener,
    permits: Arc<Semaphore>,
}

struct LimitedIo {
    io: tokio::net::TcpStream,
    _permit: OwnedSemaphorePermit,
}

impl axum::serve::Listener for Limited {
    type Io = LimitedIo;
    type Addr = SocketAddr;

    async fn accept(&mut self) -> (LimitedIo, SocketAddr) {
        loop {
            let Ok(permit) = Arc::clone(&self.permits).acquire_owned().await else {
                // The semaphore is never closed; wait rather than spin if it were.
                tokio::time::sleep(Duration::from_millis(50)).await;
                continue;
            };
            match self.inner.accept().await {
                Ok((io, addr)) => {
                    let _ = io.set_nodelay(true);
                    return (
                        LimitedIo {
                            io,
                            _permit: permit,
                        },
                        addr,
                    );
                }
                // Out of file descriptors and the like: back off, keep serving.
                Err(_) => tokio::time::sleep(Duration::from_millis(20)).await,
            }
        }
    }

    fn local_addr(&self) -> std::io::Result<SocketAddr> {
        self.inner.local_addr()
    }
}

impl AsyncRead for LimitedIo {
    fn poll_read(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<std::io::Result<()>> {
        Pin::new(&mut self.io).poll_read(cx, buf)
    }
}

impl AsyncWrite for LimitedIo {
    fn poll_write(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &[u8],
    ) -> Poll<std::io::Result<usize>> {
        Pin::new(&mut self.io).poll_write(cx, buf)
    }
    fn poll_flush(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        Pin::new(&mut self.io).poll_flush(cx)
    }
    fn poll_shutdown(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        Pin::new(&mut self.io).poll_shutdown(cx)
    }
}
