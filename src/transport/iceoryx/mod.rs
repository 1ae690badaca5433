//! iceoryx2 transport: zero-copy shared memory between processes on one host.
//!
//! One iceoryx2 publish-subscribe service per [`Topic`] (name [`service_name`]: the optional
//! prefix + `gridsentry/telemetry` etc.), payload `[u8]` holding the CDR bytes (4-byte CDR_LE
//! header + body: the bytes DDS carries and MCAP records), and a `#[repr(C)]` user header
//! [`FrameHeader`] (per-publisher sequence number, publish time, FNV-1a 64 hash of the topic's
//! `ros2msg` schema). Each pub/sub service is paired with an event service of the same name:
//! publishers notify after each send. The subscribers are served in one of two ways
//! ([`ReceiveMode`]); both drain them and forward each sample into the tokio channel as an
//! [`Inbound`] (its [`Source`] names the publisher port's unique id, from the sample header),
//! and both also drain on an interval tick, which catches a missed wake-up:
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
//!
//! Files: `frame` (the user header, schema hash, service names, QoS), `services` (opening
//! services and ports), `receive` (taking a sample, frame gaps, housekeeping), `reactor` and
//! `waitset` (the two receive modes); this file has the options, counters and the transport.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::Duration;

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use tokio::sync::Notify;
use tokio::sync::mpsc::Sender;

use super::iceoryx_setup::{apply_paths, default_log_level, restrict_private_files};
use super::{Inbound, Transport, TransportError, TransportStats};
use crate::logging::SharedLimiter;
use crate::msgs::{Message, Topic, now_ns};

mod frame;
mod reactor;
mod receive;
mod services;
mod waitset;

pub use frame::{
    EVENT_MAX_LISTENERS, EVENT_MAX_NODES, EVENT_MAX_NOTIFIERS, FrameHeader, TopicQos, schema_hash,
    service_name, topic_qos,
};
use reactor::spawn_receive_tasks;
use services::{open_publisher, open_subscriber};
use waitset::Worker;

/// The name this transport reports in [`Source::transport`] and errors.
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
/// The rate limit of this transport's per-sample warnings (`crate::logging`).
static WARNINGS: SharedLimiter = SharedLimiter::new();

/// How a transport waits for its subscribers' samples (`transport.iceoryx2_options.receive`;
/// defined with the configuration, which every build reads).
pub use crate::config::ReceiveMode;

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
        // Process-wide, set once (`crate::logging`).
        static LOG_LEVEL: std::sync::Once = std::sync::Once::new();
        LOG_LEVEL.call_once(|| set_log_level_from_env_or(default_log_level()));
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
        WARNINGS.warn("iceoryx2 notify failed", || {
            format!("{}: iceoryx2 notify failed: {e:?}", p.service)
        });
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

    fn publish_encoded(&self, msg: &Message, cdr: &[u8]) -> Result<(), TransportError> {
        self.publish_cdr(msg.topic(), cdr)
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
