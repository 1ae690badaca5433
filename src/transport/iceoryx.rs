//! iceoryx2 transport: zero-copy shared memory between processes on one host.
//!
//! One iceoryx2 publish-subscribe service per [`Topic`] (name [`service_name`]: the optional
//! prefix + `gridsentry/telemetry` etc.), payload `[u8]` holding the CDR bytes (4-byte CDR_LE
//! header + body: the bytes DDS carries and MCAP records), and a `#[repr(C)]` user header
//! [`FrameHeader`] (per-publisher sequence number, publish time, FNV-1a 64 hash of the topic's
//! `ros2msg` schema). Each pub/sub service is paired with an event service of the same name:
//! publishers notify after each send. The subscribers are served in one of two ways
//! ([`ReceiveMode`]); both drain them and forward each sample into the tokio channel as an
//! [`Inbound`], and both also drain on an interval tick, which catches a missed wake-up:
//! - started inside a tokio runtime (the daemon, the simulator, the demo), one task per
//!   subscriber awaits its listener's socket on the runtime's own reactor (`AsyncFd`), and one
//!   task does the housekeeping below. A sample wakes the runtime directly;
//! - otherwise one std thread per transport waits on all of its listeners in a WaitSet (plus
//!   the tick, for shutdown and housekeeping): one more thread wake-up per sample.
//!
//! **No silent loss.** Services are created with `enable_safe_overflow(false)` (iceoryx2's
//! default would silently overwrite the oldest queued sample). When a subscriber's queue is full,
//! the publisher retries for [`IceoryxOptions::send_timeout`] and then discards the sample *for
//! that subscriber only* and counts it ([`IceoryxStats::delivery_failures`]); the other
//! subscribers still get it and `publish` returns `Ok`. Subscribers check [`FrameHeader::seq`]
//! per publisher and count the missing numbers ([`IceoryxStats::gaps`]). Both go into
//! [`TransportStats::dropped`].
//!
//! **QoS.** Every participant of a service must open it with compatible settings; they are
//! fixed per topic in [`topic_qos`] (the Python peer `tools/tests/iceoryx_peer.py` mirrors them).
//!
//! **Crashes.** iceoryx2 removes the resources of dead nodes (processes killed with SIGKILL)
//! when a node is created and when a service is opened; this transport's thread also calls
//! `Node::try_cleanup_dead_nodes` every [`IceoryxOptions::dead_node_cleanup_interval`], so a
//! subscriber that died with a full queue stops costing the publishers `send_timeout` per
//! sample soon after.
//!
//! **Signals.** The node and WaitSet are created with `SignalHandlingMode::Disabled`: iceoryx2
//! would otherwise install its own SIGINT/SIGTERM handlers and take them away from tokio.
//!
//! **Copies.** A message is serialized once ([`Message::to_cdr`], the one codec), then copied
//! into the loaned shared-memory slice (`loan_slice_uninit(len)` needs the length first; a sizing
//! pass would cost as much as serializing). Subscribers copy the bytes out of shared memory into
//! [`Inbound`] (which owns them, for the recorder) and release the sample at once.
//!
//! **Back-pressure into the node.** When the channel is full the receive thread waits (no
//! busy loop) until there is room or the transport is dropped; meanwhile the iceoryx2 queue
//! fills and the publisher side discards and counts as above. A transport that publishes and
//! subscribes the same topic receives its own samples.

use std::collections::HashMap;
use std::path::PathBuf;
use std::pin::pin;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::port::{BackpressureAction, BackpressureInfo};
use iceoryx2::prelude::*;
use tokio::sync::Notify;
use tokio::sync::mpsc::{Sender, error::TrySendError};

use super::iceoryx_setup::{apply_paths, open_error, restrict_private_files};
use super::{Inbound, Transport, TransportError, TransportStats};
use crate::msgs::{Message, Topic, now_ns};

/// The name this transport reports in [`Inbound::transport`] and errors.
pub const TRANSPORT_NAME: &str = "iceoryx2";

/// The iceoryx2 service variant: inter-process, ports usable from any thread (the ports are
/// protected by a mutex inside iceoryx2). It shares the shared-memory layout with `ipc::Service`,
/// which is what the Python binding's `ServiceType.Ipc` uses.
type Svc = ipc_threadsafe::Service;
type Pub = Publisher<Svc, [u8], FrameHeader>;
type Sub = Subscriber<Svc, [u8], FrameHeader>;
type PubSubService =
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<Svc, [u8], FrameHeader>;

/// At most this many samples per wake-up and subscriber before the receive thread looks at its
/// other duties again (the rest follow on the next wake-up or tick).
const MAX_SAMPLES_PER_DRAIN: usize = 1024;
/// Publishers whose last sequence number a subscriber remembers (cleared beyond that; costs at
/// most one undetected gap per publisher).
const MAX_TRACKED_PUBLISHERS: usize = 1024;
/// The largest gap in a publisher's frame sequence counted as lost samples. The header is written
/// by the publishing process, so a larger jump says nothing about losses: it is not counted, and
/// counting goes on from the new number (a hostile header cannot inflate the dropped count).
const MAX_COUNTED_GAP: u64 = 1 << 20;

/// The user header of every sample (24 bytes, align 8; type name `FrameHeader`). The
/// `ZeroCopySend` derive (which refuses types without `#[repr(C)]`) is sound here: three `u64`,
/// no pointers, no padding, valid for every bit pattern, so another process may write it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, ZeroCopySend)]
#[type_name("FrameHeader")]
#[repr(C)]
pub struct FrameHeader {
    /// Per publisher port, 0, 1, 2, … (a gap means samples were lost on the way).
    pub seq: u64,
    /// When the publisher wrote the sample, ns since the UNIX epoch.
    pub publish_ns: u64,
    /// [`schema_hash`] of the topic in the publisher's build.
    pub schema_hash: u64,
}

/// FNV-1a, 64 bit.
pub fn fnv1a64(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

/// FNV-1a 64 of the topic's `ros2msg` schema text ([`Topic::schema`]): a peer built from other
/// `.msg` files sends another hash and its samples are rejected instead of misdecoded.
pub fn schema_hash(topic: Topic) -> u64 {
    fnv1a64(topic.schema().as_bytes())
}

/// The iceoryx2 service name of a topic: `prefix` + `gridsentry/<topic>`.
pub fn service_name(prefix: &str, topic: Topic) -> String {
    format!("{prefix}{}", topic.service_name())
}

/// Service settings of one topic. All participants (Rust, Python, tools) must use these: when
/// a service exists already, opening it requires at least these capacities and exactly this
/// overflow behaviour.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TopicQos {
    /// Queue capacity per subscriber (a port may ask for less, see
    /// [`IceoryxOptions::subscriber_buffer_size`]).
    pub subscriber_max_buffer_size: usize,
    /// How many of the last samples a late-joining subscriber gets (0 = none).
    pub history_size: usize,
    pub max_publishers: usize,
    pub max_subscribers: usize,
    pub max_nodes: usize,
    pub subscriber_max_borrowed_samples: usize,
    /// `false`: a full queue is never overwritten (see the module docs).
    pub enable_safe_overflow: bool,
    /// Initial shared-memory slice per sample; grows by powers of two when a bigger message
    /// comes (publisher-side only, not part of the service contract).
    pub initial_max_slice_len: usize,
}

/// Event-service settings (the paired wake-up service of every topic).
pub const EVENT_MAX_NOTIFIERS: usize = 16;
pub const EVENT_MAX_LISTENERS: usize = 16;
pub const EVENT_MAX_NODES: usize = 20;

/// The service settings per topic.
/// - `grid_info`: latched (history 1, so a late joiner gets the grid description).
/// - `telemetry`, `recommendation`: 64 deep (13 s at the 5 Hz grid2op step rate).
/// - `events`: 256 deep (a cascade emits many in one step).
/// - `status`: history 1 so an observer sees the last status at once.
///
/// Publishers: the simulator, the daemon, a replay and a tool (4); subscribers: the daemon,
/// the simulator, the recorder and observers (8); nodes (processes) 20 (iceoryx2's default).
pub fn topic_qos(topic: Topic) -> TopicQos {
    let base = TopicQos {
        subscriber_max_buffer_size: 64,
        history_size: 0,
        max_publishers: 4,
        max_subscribers: 8,
        max_nodes: 20,
        subscriber_max_borrowed_samples: 4,
        enable_safe_overflow: false,
        initial_max_slice_len: 8192,
    };
    match topic {
        Topic::GridInfo => TopicQos {
            subscriber_max_buffer_size: 4,
            history_size: 1,
            initial_max_slice_len: 16384,
            ..base
        },
        Topic::Telemetry | Topic::Recommendation => base,
        Topic::Events => TopicQos {
            subscriber_max_buffer_size: 256,
            initial_max_slice_len: 1024,
            ..base
        },
        Topic::Status => TopicQos {
            subscriber_max_buffer_size: 16,
            history_size: 1,
            initial_max_slice_len: 2048,
            ..base
        },
    }
}

/// How a transport waits for its subscribers' samples.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ReceiveMode {
    /// `Runtime` when `start` is called inside a tokio runtime, else `Thread`.
    #[default]
    Auto,
    /// One std thread waits on all listeners in an iceoryx2 WaitSet and forwards into the channel
    /// (two thread wake-ups per sample: the receive thread, then the task reading the channel).
    Thread,
    /// One task per subscriber in the current tokio runtime, its listener's socket registered with
    /// the runtime's reactor (`AsyncFd`), plus one housekeeping task: a sample wakes the runtime
    /// directly, and the task reading the channel usually runs right after on the same thread.
    Runtime,
}

/// What to start.
#[derive(Clone, Debug)]
pub struct IceoryxOptions {
    /// iceoryx2 node name (shows in `iox2 node list`).
    pub node_name: String,
    pub publish: Vec<Topic>,
    pub subscribe: Vec<Topic>,
    /// Prepended to every service name (tests use a unique one each; default "").
    pub service_prefix: String,
    /// Queue length of this transport's subscriber ports (≤ the topic's
    /// `subscriber_max_buffer_size`; `None` = that maximum).
    pub subscriber_buffer_size: Option<usize>,
    /// How long `publish` waits for room in a full subscriber queue before discarding the
    /// sample for that subscriber (and counting it). Zero = discard at once.
    pub send_timeout: Duration,
    /// Housekeeping interval of the receive thread: shutdown check, history delivery to late
    /// subscribers, draining samples whose wake-up was missed. Bounds the time `drop` takes.
    pub tick: Duration,
    /// How often the receive thread removes resources of crashed iceoryx2 nodes.
    pub dead_node_cleanup_interval: Duration,
    /// Where the subscriptions are served: on a thread of this transport or as tasks of the
    /// tokio runtime `start` is called in.
    pub receive: ReceiveMode,
    /// An iceoryx2 config file; `None` = iceoryx2's own lookup (`config/iceoryx2.toml`
    /// relative to the working directory, then `$HOME/.config/iceoryx2/`, then `/etc/iceoryx2/`,
    /// then built-in defaults).
    pub config_file: Option<PathBuf>,
    /// iceoryx2's root path (`global.root-path`: the node and service files); `None` = the
    /// config's (iceoryx2's default is the shared `/tmp/iceoryx2/`). Any other root path must be
    /// private to this user ([`prepare_private_root`]): created with mode 0700 when missing,
    /// refused when another user owns it or can reach it. The shared memory itself is always
    /// `/dev/shm/<file_prefix>…`, so give a private setup its own [`Self::file_prefix`] too.
    pub root_path: Option<PathBuf>,
    /// iceoryx2's file prefix (`global.prefix`, names in `/dev/shm`); `None` = the config's
    /// (`iox2_`). Processes that talk to each other must use the same root path and prefix.
    pub file_prefix: Option<String>,
}

impl Default for IceoryxOptions {
    fn default() -> Self {
        IceoryxOptions {
            node_name: "gridsentry".to_string(),
            publish: Vec::new(),
            subscribe: Vec::new(),
            service_prefix: String::new(),
            subscriber_buffer_size: None,
            send_timeout: Duration::from_millis(2),
            tick: Duration::from_millis(50),
            dead_node_cleanup_interval: Duration::from_secs(1),
            receive: ReceiveMode::Auto,
            config_file: None,
            root_path: None,
            file_prefix: None,
        }
    }
}

impl IceoryxOptions {
    pub fn new(node_name: &str, publish: &[Topic], subscribe: &[Topic]) -> IceoryxOptions {
        IceoryxOptions {
            node_name: node_name.to_string(),
            publish: publish.to_vec(),
            subscribe: subscribe.to_vec(),
            ..IceoryxOptions::default()
        }
    }
}

/// Detailed counters. [`Transport::stats`] folds them into [`TransportStats`]: `dropped` =
/// `publish_errors + delivery_failures + gaps + forward_dropped` (a transport that publishes and
/// subscribes the same topic counts a sample it failed to deliver to itself twice: once as a
/// delivery failure, once as a gap).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct IceoryxStats {
    /// Samples sent.
    pub published: u64,
    /// `publish` calls that failed (loan, send or encoding error); nothing or not everything
    /// was delivered.
    pub publish_errors: u64,
    /// (sample, subscriber) pairs discarded because that subscriber's queue stayed full for
    /// `send_timeout`.
    pub delivery_failures: u64,
    /// Samples taken from iceoryx2 (decoded or rejected), forwarded unless counted in
    /// `forward_dropped`.
    pub received: u64,
    /// Of those, forwarded as errors (schema hash mismatch, bad CDR).
    pub rejected: u64,
    /// Sequence numbers missing between consecutive samples of one publisher.
    pub gaps: u64,
    /// Received but not forwarded: the channel was closed or the transport was stopping.
    pub forward_dropped: u64,
    /// Dead iceoryx2 nodes whose resources this transport removed.
    pub dead_nodes_cleaned: u64,
}

#[derive(Default)]
struct Counters {
    published: AtomicU64,
    publish_errors: AtomicU64,
    delivery_failures: AtomicU64,
    received: AtomicU64,
    rejected: AtomicU64,
    gaps: AtomicU64,
    forward_dropped: AtomicU64,
    dead_nodes_cleaned: AtomicU64,
}

fn bump(c: &AtomicU64, n: u64) {
    c.fetch_add(n, Ordering::Relaxed);
}

struct PubState {
    publisher: Pub,
    notifier: Notifier<Svc>,
    next_seq: u64,
    /// Subscribers seen at the last housekeeping (to wake the ones that got history).
    subscribers: usize,
}

struct TopicPub {
    topic: Topic,
    service: String,
    pubsub: PubSubService,
    history: bool,
    schema_hash: u64,
    /// One lock per topic: sequence numbers are assigned in send order.
    state: Mutex<PubState>,
}

impl TopicPub {
    fn lock(&self) -> MutexGuard<'_, PubState> {
        // A panic while holding the lock cannot leave the port half-updated in a way that
        // matters here (the sequence number is bumped after a send only).
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }
}

struct TopicSub {
    topic: Topic,
    service: String,
    schema_hash: u64,
    subscriber: Sub,
    listener: Listener<Svc>,
}

/// A started iceoryx2 transport. Dropping it stops and joins its thread.
pub struct IceoryxTransport {
    pubs: Arc<Vec<TopicPub>>,
    counters: Arc<Counters>,
    stop: Arc<AtomicBool>,
    stop_notify: Arc<Notify>,
    thread: Option<JoinHandle<()>>,
    /// The receive and housekeeping tasks (`ReceiveMode::Runtime`), aborted on drop.
    tasks: Vec<tokio::task::JoinHandle<()>>,
    node_name: String,
}

fn failed(message: String) -> TransportError {
    TransportError::Failed {
        transport: TRANSPORT_NAME,
        message,
    }
}

impl IceoryxTransport {
    /// Creates the node, opens (or creates) the services and ports, and starts the receive
    /// thread, which forwards every received sample into `tx`.
    pub fn start(
        opts: IceoryxOptions,
        tx: Sender<Inbound>,
    ) -> Result<IceoryxTransport, TransportError> {
        // iceoryx2 logs to stderr at Info by default (e.g. which config file it loaded); keep
        // warnings and errors unless IOX2_LOG_LEVEL says otherwise. Process-wide, set once.
        static LOG_LEVEL: std::sync::Once = std::sync::Once::new();
        LOG_LEVEL.call_once(|| set_log_level_from_env_or(LogLevel::Warn));
        let config = match &opts.config_file {
            Some(path) => {
                let p = path.to_string_lossy();
                let fp = FilePath::new(p.as_bytes())
                    .map_err(|e| failed(format!("config path {p}: {e:?}")))?;
                Config::from_file(&fp).map_err(|e| failed(format!("config file {p}: {e:?}")))?
            }
            // iceoryx2's lazy global config is not safe to initialise from several threads at
            // once (it warns "Configuration already loaded"); start() may run in parallel.
            None => {
                static GLOBAL: std::sync::OnceLock<Config> = std::sync::OnceLock::new();
                GLOBAL
                    .get_or_init(|| Config::global_config().clone())
                    .clone()
            }
        };
        let mut config = config;
        let private_root = apply_paths(&mut config, &opts)?;
        let node_name = NodeName::new(&opts.node_name)
            .map_err(|e| failed(format!("node name {:?}: {e:?}", opts.node_name)))?;
        // Creating a node also removes the resources of dead nodes (crashed processes).
        let node = NodeBuilder::new()
            .name(&node_name)
            .config(&config)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Svc>()
            .map_err(|e| failed(format!("creating node {:?}: {e:?}", opts.node_name)))?;

        let counters = Arc::new(Counters::default());
        let mut publish = opts.publish.clone();
        publish.sort();
        publish.dedup();
        let mut subscribe = opts.subscribe.clone();
        subscribe.sort();
        subscribe.dedup();

        let mut pubs = Vec::new();
        for topic in publish {
            pubs.push(open_publisher(&node, &opts, topic, &counters)?);
        }
        let mut subs = Vec::new();
        for topic in subscribe {
            subs.push(open_subscriber(&node, &opts, topic)?);
        }

        if let Some(root) = &private_root {
            restrict_private_files(root, &config);
        }

        let pubs = Arc::new(pubs);
        let stop = Arc::new(AtomicBool::new(false));
        let stop_notify = Arc::new(Notify::new());
        let tick = opts.tick.max(Duration::from_millis(1));
        let runtime = match (opts.receive, tokio::runtime::Handle::try_current()) {
            (ReceiveMode::Thread, _) | (ReceiveMode::Auto, Err(_)) => None,
            (ReceiveMode::Auto | ReceiveMode::Runtime, Ok(handle)) => Some(handle),
            (ReceiveMode::Runtime, Err(e)) => {
                return Err(failed(format!(
                    "receive mode \"runtime\" needs a tokio runtime: {e}"
                )));
            }
        };
        let (thread, tasks) = match runtime {
            Some(handle) => {
                let tasks = spawn_receive_tasks(
                    &handle,
                    node,
                    subs,
                    pubs.clone(),
                    counters.clone(),
                    tx,
                    tick,
                    opts.dead_node_cleanup_interval,
                )?;
                (None, tasks)
            }
            None => {
                let worker = Worker {
                    node,
                    subs,
                    pubs: pubs.clone(),
                    trackers: Vec::new(),
                    counters: counters.clone(),
                    stop: stop.clone(),
                    stop_notify: stop_notify.clone(),
                    tx,
                    tick,
                    cleanup_interval: opts.dead_node_cleanup_interval,
                };
                let (ready_tx, ready_rx) = std::sync::mpsc::channel();
                let thread = std::thread::Builder::new()
                    .name(format!("iox2-{}", opts.node_name))
                    .spawn(move || worker.run(ready_tx))
                    .map_err(|e| failed(format!("spawning the receive thread: {e}")))?;
                match ready_rx.recv() {
                    Ok(Ok(())) => {}
                    Ok(Err(message)) => {
                        let _ = thread.join();
                        return Err(failed(message));
                    }
                    Err(_) => {
                        let _ = thread.join();
                        return Err(failed("the receive thread ended during start".to_string()));
                    }
                }
                (Some(thread), Vec::new())
            }
        };
        tracing::debug!(node = %opts.node_name, prefix = %opts.service_prefix, mode = if thread.is_some() { "thread" } else { "runtime" }, "iceoryx2 transport started");
        Ok(IceoryxTransport {
            pubs,
            counters,
            stop,
            stop_notify,
            thread,
            tasks,
            node_name: opts.node_name,
        })
    }

    /// Whether the subscriptions are served by runtime tasks (else by a thread).
    pub fn receives_on_runtime(&self) -> bool {
        self.thread.is_none()
    }

    /// The detailed counters.
    pub fn iceoryx_stats(&self) -> IceoryxStats {
        let c = &self.counters;
        let get = |a: &AtomicU64| a.load(Ordering::Relaxed);
        IceoryxStats {
            published: get(&c.published),
            publish_errors: get(&c.publish_errors),
            delivery_failures: get(&c.delivery_failures),
            received: get(&c.received),
            rejected: get(&c.rejected),
            gaps: get(&c.gaps),
            forward_dropped: get(&c.forward_dropped),
            dead_nodes_cleaned: get(&c.dead_nodes_cleaned),
        }
    }

    /// Topics this transport publishes.
    pub fn published_topics(&self) -> Vec<Topic> {
        self.pubs.iter().map(|p| p.topic).collect()
    }

    /// Publish already serialized CDR bytes (header + body) on a topic, e.g. a replayed MCAP
    /// record. The bytes are not checked here; subscribers decode them.
    pub fn publish_cdr(&self, topic: Topic, cdr: &[u8]) -> Result<(), TransportError> {
        let p = self
            .pubs
            .iter()
            .find(|p| p.topic == topic)
            .ok_or_else(|| failed(format!("not configured to publish {}", topic.ros_name())))?;
        let result = send(p, cdr);
        match &result {
            Ok(()) => bump(&self.counters.published, 1),
            Err(_) => bump(&self.counters.publish_errors, 1),
        }
        result
    }
}

fn send(p: &TopicPub, cdr: &[u8]) -> Result<(), TransportError> {
    let mut st = p.lock();
    let mut sample = st
        .publisher
        .loan_slice_uninit(cdr.len())
        .map_err(|e| failed(format!("{}: loan of {} bytes: {e:?}", p.service, cdr.len())))?;
    *sample.user_header_mut() = FrameHeader {
        seq: st.next_seq,
        publish_ns: now_ns(),
        schema_hash: p.schema_hash,
    };
    let sample = sample.write_from_slice(cdr);
    // From here on the sample may have reached some subscribers even if send fails, so the
    // sequence number is used up either way.
    st.next_seq += 1;
    sample
        .send()
        .map_err(|e| failed(format!("{}: send: {e:?}", p.service)))?;
    // The samples are delivered already; a failed wake-up is caught by the receivers' tick.
    if let Err(e) = st.notifier.notify() {
        tracing::warn!(service = %p.service, "iceoryx2 notify failed: {e:?}");
    }
    Ok(())
}

impl Transport for IceoryxTransport {
    fn name(&self) -> &'static str {
        TRANSPORT_NAME
    }

    fn publish(&self, msg: &Message) -> Result<(), TransportError> {
        let topic = msg.topic();
        if !self.pubs.iter().any(|p| p.topic == topic) {
            return Err(failed(format!(
                "not configured to publish {}",
                topic.ros_name()
            )));
        }
        let cdr = msg.to_cdr().map_err(|e| {
            bump(&self.counters.publish_errors, 1);
            failed(format!("{}: {e}", topic.ros_name()))
        })?;
        self.publish_cdr(topic, &cdr)
    }

    fn stats(&self) -> TransportStats {
        let s = self.iceoryx_stats();
        TransportStats {
            published: s.published,
            received: s.received,
            dropped: s.publish_errors + s.delivery_failures + s.gaps + s.forward_dropped,
        }
    }
}

impl Drop for IceoryxTransport {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        self.stop_notify.notify_one();
        // The tasks drop their ports when the runtime next polls them (or when it shuts down).
        for t in &self.tasks {
            t.abort();
        }
        if let Some(t) = self.thread.take()
            && t.join().is_err()
        {
            tracing::error!(node = %self.node_name, "iceoryx2 receive thread panicked");
        }
    }
}

impl std::fmt::Debug for IceoryxTransport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("IceoryxTransport")
            .field("node_name", &self.node_name)
            .field("publish", &self.published_topics())
            .field("stats", &self.iceoryx_stats())
            .finish()
    }
}

fn pubsub_builder(
    node: &Node<Svc>,
    service: &str,
    topic: Topic,
) -> Result<
    iceoryx2::service::builder::publish_subscribe::Builder<[u8], FrameHeader, Svc>,
    TransportError,
> {
    let q = topic_qos(topic);
    let name =
        ServiceName::new(service).map_err(|e| failed(format!("service name {service}: {e:?}")))?;
    Ok(node
        .service_builder(&name)
        .publish_subscribe::<[u8]>()
        .user_header::<FrameHeader>()
        .enable_safe_overflow(q.enable_safe_overflow)
        .subscriber_max_buffer_size(q.subscriber_max_buffer_size)
        .history_size(q.history_size)
        .max_publishers(q.max_publishers)
        .max_subscribers(q.max_subscribers)
        .max_nodes(q.max_nodes)
        .subscriber_max_borrowed_samples(q.subscriber_max_borrowed_samples))
}

fn event_service(
    node: &Node<Svc>,
    service: &str,
) -> Result<iceoryx2::service::port_factory::event::PortFactory<Svc>, TransportError> {
    let name =
        ServiceName::new(service).map_err(|e| failed(format!("service name {service}: {e:?}")))?;
    node.service_builder(&name)
        .event()
        .max_notifiers(EVENT_MAX_NOTIFIERS)
        .max_listeners(EVENT_MAX_LISTENERS)
        .max_nodes(EVENT_MAX_NODES)
        .open_or_create()
        .map_err(|e| failed(format!("event service {service}: {e:?}")))
}

fn open_publisher(
    node: &Node<Svc>,
    opts: &IceoryxOptions,
    topic: Topic,
    counters: &Arc<Counters>,
) -> Result<TopicPub, TransportError> {
    let service = service_name(&opts.service_prefix, topic);
    let q = topic_qos(topic);
    let pubsub = pubsub_builder(node, &service, topic)?
        .open_or_create()
        .map_err(|e| open_error(node, &service, &q, e))?;
    let timeout = opts.send_timeout;
    let c = counters.clone();
    let publisher = pubsub
        .publisher_builder()
        .initial_max_slice_len(q.initial_max_slice_len)
        .allocation_strategy(AllocationStrategy::PowerOfTwo)
        .max_loaned_samples(2)
        .backpressure_strategy(BackpressureStrategy::DiscardData)
        // Called while a subscriber's queue is full: wait up to `timeout`, then give up on
        // that subscriber for this sample (once per sample and subscriber) and count it.
        .set_backpressure_handler(move |info: &BackpressureInfo| {
            if info.elapsed_time < timeout {
                BackpressureAction::Retry
            } else {
                bump(&c.delivery_failures, 1);
                BackpressureAction::DiscardData
            }
        })
        .create()
        .map_err(|e| failed(format!("publisher on {service}: {e:?}")))?;
    let notifier = event_service(node, &service)?
        .notifier_builder()
        .create()
        .map_err(|e| failed(format!("notifier on {service}: {e:?}")))?;
    Ok(TopicPub {
        topic,
        schema_hash: schema_hash(topic),
        service,
        history: q.history_size > 0,
        state: Mutex::new(PubState {
            publisher,
            notifier,
            next_seq: 0,
            subscribers: pubsub.dynamic_config().number_of_subscribers(),
        }),
        pubsub,
    })
}

fn open_subscriber(
    node: &Node<Svc>,
    opts: &IceoryxOptions,
    topic: Topic,
) -> Result<TopicSub, TransportError> {
    let service = service_name(&opts.service_prefix, topic);
    let q = topic_qos(topic);
    let pubsub = pubsub_builder(node, &service, topic)?
        .open_or_create()
        .map_err(|e| open_error(node, &service, &q, e))?;
    let buffer = opts
        .subscriber_buffer_size
        .unwrap_or(q.subscriber_max_buffer_size)
        .clamp(1, q.subscriber_max_buffer_size);
    let subscriber = pubsub
        .subscriber_builder()
        .buffer_size(buffer)
        .create()
        .map_err(|e| failed(format!("subscriber on {service}: {e:?}")))?;
    let listener = event_service(node, &service)?
        .listener_builder()
        .create()
        .map_err(|e| failed(format!("listener on {service}: {e:?}")))?;
    Ok(TopicSub {
        topic,
        schema_hash: schema_hash(topic),
        service,
        subscriber,
        listener,
    })
}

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
fn spawn_receive_tasks(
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

/// Last sequence number seen per publisher port.
#[derive(Default)]
struct SeqTracker {
    last: HashMap<u128, u64>,
}

impl SeqTracker {
    /// Returns how many numbers are missing before `seq`.
    fn observe(&mut self, publisher: u128, seq: u64) -> u64 {
        if self.last.len() >= MAX_TRACKED_PUBLISHERS && !self.last.contains_key(&publisher) {
            self.last.clear();
        }
        let missing = match self.last.get(&publisher) {
            Some(&last) if seq > last && seq - last - 1 <= MAX_COUNTED_GAP => seq - last - 1,
            Some(&last) if seq > last => {
                tracing::warn!(
                    publisher,
                    seq,
                    last,
                    "iceoryx2: implausible sequence jump, not counted"
                );
                0
            }
            Some(&last) => {
                tracing::warn!(publisher, seq, last, "iceoryx2: sequence number went back");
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
fn housekeeping(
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
fn take_sample(s: &TopicSub, tracker: &mut SeqTracker, counters: &Counters) -> Option<Inbound> {
    let sample = match s.subscriber.receive() {
        Ok(Some(sample)) => sample,
        Ok(None) => return None,
        Err(e) => {
            tracing::warn!(service = %s.service, "iceoryx2 receive: {e:?}");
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
        tracing::warn!(service = %s.service, missing, seq = header.seq, "iceoryx2: samples lost");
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
        transport: TRANSPORT_NAME,
        received_ns,
        result,
    })
}

struct Worker {
    node: Node<Svc>,
    subs: Vec<TopicSub>,
    pubs: Arc<Vec<TopicPub>>,
    trackers: Vec<SeqTracker>,
    counters: Arc<Counters>,
    stop: Arc<AtomicBool>,
    stop_notify: Arc<Notify>,
    tx: Sender<Inbound>,
    tick: Duration,
    cleanup_interval: Duration,
}

enum Forward {
    Sent,
    Closed,
    Stopped,
}

impl Worker {
    fn run(mut self, ready: std::sync::mpsc::Sender<Result<(), String>>) {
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fnv1a64_reference_values() {
        // Published FNV-1a 64 test vectors.
        assert_eq!(fnv1a64(b""), 0xcbf2_9ce4_8422_2325);
        assert_eq!(fnv1a64(b"a"), 0xaf63_dc4c_8601_ec8c);
        assert_eq!(fnv1a64(b"foobar"), 0x8594_4171_f739_67e8);
    }

    #[test]
    fn frame_header_layout() {
        assert_eq!(std::mem::size_of::<FrameHeader>(), 24);
        assert_eq!(std::mem::align_of::<FrameHeader>(), 8);
    }

    #[test]
    fn qos_history_below_buffer() {
        for t in Topic::ALL {
            let q = topic_qos(t);
            assert!(q.history_size < q.subscriber_max_buffer_size, "{t:?}");
            assert!(!q.enable_safe_overflow, "{t:?}");
        }
    }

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
