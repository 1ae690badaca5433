//! ROS 2 transport through `ros2-client` 0.12 (pure-Rust DDS, RustDDS 0.15): one DDS participant
//! and one ROS node per [`Ros2Transport`], a typed publisher per published topic and a forwarding
//! task per subscribed topic. See `docs/spec/interop-ros2-iceoryx2-mcap.md` §1–§2.
//!
//! - **Domain**: [`Ros2Options::domain_id`], else `ROS_DOMAIN_ID`, else 0 (`Context::new()` would
//!   always use 0 and ignore the variable).
//! - **Network**: [`Ros2Options::loopback_only`] (the default) restricts the participant to
//!   `127.0.0.1`: it advertises and joins multicast only there
//!   (`DomainParticipantBuilder::with_only_networks`), and every UDP socket is bound to
//!   127.0.0.1, the multicast listeners to their group with loopback membership only
//!   (`with_bind_address`, a patch of the vendored RustDDS: upstream binds `0.0.0.0`), so a
//!   datagram sent to any other address of the host never reaches the node. `false` uses
//!   RustDDS's defaults (every multicast-capable interface, wildcard sockets) for real networks.
//! - **Names**: absolute topic names (`/gridsentry/telemetry` → DDS `rt/gridsentry/telemetry`), type
//!   names `gridsentry_msgs/msg/X` (DDS `gridsentry_msgs::msg::dds_::X_`). Relative names on a root
//!   node would map to `rt//x` in ros2-client 0.12.1, so none are used.
//! - **QoS** ([`qos_for`]), set explicitly since ros2-client's defaults differ from rclcpp's:
//!   telemetry, recommendation, events, status: reliable (`WhenFull::Wait(reliable_wait_ms)`),
//!   volatile, keep-last 10, for writers and readers alike. `grid_info`: reliable, transient
//!   local, keep-last 1 (ROS "latched"), on the writer and the reader, so a late joiner gets it.
//! - **Receiving**: each subscribed topic has a tokio task reading the subscription's
//!   `async_stream()`. Every sample becomes an [`Inbound`] with its writer's GUID (the ROS 2
//!   publisher gid, as [`Source::publisher`]), the decoded [`Message`] and its CDR
//!   payload (header + body, re-encoded with [`msgs::to_cdr`]: ros2-client does not expose the
//!   received bytes; the encoding is deterministic, so these are the bytes a ros2-client or Cyclone
//!   writer puts on the wire for little-endian CDR), or `Err(reason)` when it could not be decoded.
//!   When the channel is full, the task waits up to `reliable_wait_ms` for room (back-pressure
//!   into the DDS reader), then drops the sample and counts it in [`TransportStats::dropped`]. It
//!   never drops silently. [`TransportStats::received`] counts every sample the DDS reader
//!   delivered, decodable or not. (A reader that falls more than 10 samples behind loses the
//!   oldest inside RustDDS, as keep-last 10 says; those are not seen here.)
//! - **Matching**: [`Ros2Transport::matched_subscribers`] / [`Ros2Transport::matched_publishers`]
//!   and the `wait_for_*` helpers report DDS matches (QoS-compatible endpoints), as the spinner
//!   records them. Samples written before a reader matched are not delivered to it (volatile
//!   topics), so wait for matching before publishing what must arrive.
//! - **Publishing**: [`Transport::publish`] writes synchronously. A full reliable send window (or
//!   a writer that has not matched yet) makes RustDDS wait up to `reliable_wait_ms` and return
//!   `WouldBlock`. The write is tried [`PUBLISH_ATTEMPTS`] times, then counted as dropped and
//!   reported as an error. So a call blocks the calling thread for at most
//!   `PUBLISH_ATTEMPTS × reliable_wait_ms`. [`Ros2Transport::publish_async`] does the same without
//!   blocking a thread.
//! - **Shutdown**: dropping the transport aborts its tasks. Each task holds a clone of the
//!   `Context` that is dropped only after the task's own DDS entities, so the participant always
//!   outlives its readers and writers (otherwise RustDDS logs `Cannot remove Reader …
//!   Disconnected` at exit).
//!
//! A transport that both publishes and subscribes a topic receives its own samples (DDS matches
//! local endpoints).

use std::collections::BTreeSet;
use std::future::Future;
use std::net::Ipv4Addr;
use std::pin::Pin;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::task::Poll;
use std::time::{Duration, Instant};

use futures::{FutureExt, StreamExt};
use ros2_client::dds::rustdds::DomainParticipantBuilder;
use ros2_client::qos::{Durability, History, WhenFull};
use ros2_client::{
    Context, MessageTypeName, Name, Node, NodeName, NodeOptions, Publisher, QosProfile, ReadError,
    Subscription, WriteError,
};
use tokio::sync::mpsc;
use tokio::sync::mpsc::error::{SendTimeoutError, TrySendError};
use tokio::task::JoinHandle;

use super::{Inbound, Source, Transport, TransportError, TransportStats};
use crate::msgs::{
    self, GridEvent, GridInfo, GridTelemetry, Message, NodeStatus, Recommendation, RosMessage,
    Topic,
};

/// The rate limit of the receive tasks' per-sample warnings (`crate::logging`).
static RECEIVE_WARNINGS: crate::logging::SharedLimiter = crate::logging::SharedLimiter::new();

/// This transport's name in [`Source::transport`] and errors.
pub const TRANSPORT: &str = "ros2";
/// Highest DDS domain id the RTPS port mapping allows (ROS 2 uses 0..=232).
pub const MAX_DOMAIN_ID: u16 = 232;
/// Write attempts before a publish that keeps returning `WouldBlock` counts as dropped.
pub const PUBLISH_ATTEMPTS: u32 = 3;

impl ros2_client::Message for GridInfo {}
impl ros2_client::Message for GridTelemetry {}
impl ros2_client::Message for Recommendation {}
impl ros2_client::Message for GridEvent {}
impl ros2_client::Message for NodeStatus {}
impl ros2_client::Message for msgs::GridAction {}
impl ros2_client::Message for msgs::Candidate {}

/// How to start a [`Ros2Transport`].
#[derive(Clone, Debug)]
pub struct Ros2Options {
    /// DDS domain; `None`: `ROS_DOMAIN_ID`, else 0.
    pub domain_id: Option<u16>,
    /// Keep discovery and data on 127.0.0.1 (default). `false`: RustDDS defaults (all interfaces).
    pub loopback_only: bool,
    /// ROS node name (base name, e.g. `gridsentry_node`).
    pub node_name: String,
    /// ROS node namespace (absolute, default `/`).
    pub namespace: String,
    /// Topics this node writes.
    pub publish: Vec<Topic>,
    /// Topics this node reads; each forwards into the channel given to [`Ros2Transport::start`].
    pub subscribe: Vec<Topic>,
    /// Reliable writers: how long a write waits for a full send window (ms); the receive tasks
    /// wait as long for room in a full channel. 0: fail at once.
    pub reliable_wait_ms: u64,
}

impl Default for Ros2Options {
    fn default() -> Self {
        Ros2Options {
            domain_id: None,
            loopback_only: true,
            node_name: "gridsentry".to_string(),
            namespace: "/".to_string(),
            publish: Vec::new(),
            subscribe: Vec::new(),
            reliable_wait_ms: 100,
        }
    }
}

impl Ros2Options {
    /// Defaults with this node name.
    pub fn new(node_name: impl Into<String>) -> Ros2Options {
        Ros2Options {
            node_name: node_name.into(),
            ..Ros2Options::default()
        }
    }
}

fn fail(message: impl Into<String>) -> TransportError {
    TransportError::Failed {
        transport: TRANSPORT,
        message: message.into(),
    }
}

/// Parse a `ROS_DOMAIN_ID` value: empty → 0, else an integer in `0..=232`.
pub fn parse_domain_id(value: &str) -> Result<u16, TransportError> {
    let v = value.trim();
    if v.is_empty() {
        return Ok(0);
    }
    match v.parse::<u16>() {
        Ok(d) if d <= MAX_DOMAIN_ID => Ok(d),
        _ => Err(fail(format!(
            "invalid ROS_DOMAIN_ID {value:?}: expected an integer in 0..={MAX_DOMAIN_ID}"
        ))),
    }
}

/// The domain from `ROS_DOMAIN_ID` (0 when unset or empty); an invalid value is an error.
pub fn domain_from_env() -> Result<u16, TransportError> {
    match std::env::var("ROS_DOMAIN_ID") {
        Ok(v) => parse_domain_id(&v),
        Err(std::env::VarError::NotPresent) => Ok(0),
        Err(std::env::VarError::NotUnicode(v)) => Err(fail(format!(
            "invalid ROS_DOMAIN_ID {v:?}: not valid UTF-8"
        ))),
    }
}

/// The QoS of a topic (writer and reader alike), see the module docs.
pub fn qos_for(topic: Topic, reliable_wait: Duration) -> QosProfile {
    let when_full = if reliable_wait.is_zero() {
        WhenFull::Fail
    } else {
        WhenFull::Wait(reliable_wait)
    };
    let reliable = QosProfile::publisher_default().reliability_reliable(when_full);
    match topic {
        Topic::GridInfo => reliable
            .durability(Durability::TransientLocal)
            .history(History::KeepLast { depth: 1 }),
        Topic::Telemetry | Topic::Recommendation | Topic::Events | Topic::Status => reliable
            .durability(Durability::Volatile)
            .history(History::KeepLast { depth: 10 }),
    }
}

/// The ROS name of a topic as ros2-client wants it (absolute, so no `rt//x`).
pub fn topic_name(topic: Topic) -> Result<Name, TransportError> {
    let name = Name::parse(topic.ros_name())
        .map_err(|e| fail(format!("bad topic name {}: {e:?}", topic.ros_name())))?;
    if !name.is_absolute() {
        return Err(fail(format!("topic {} is not absolute", topic.ros_name())));
    }
    Ok(name)
}

/// The ROS type name of what a topic carries (`gridsentry_msgs/msg/X`).
pub fn type_name(topic: Topic) -> MessageTypeName {
    let name = match topic {
        Topic::GridInfo => GridInfo::NAME,
        Topic::Telemetry => GridTelemetry::NAME,
        Topic::Recommendation => Recommendation::NAME,
        Topic::Events => GridEvent::NAME,
        Topic::Status => NodeStatus::NAME,
    };
    MessageTypeName::new(msgs::PACKAGE, name)
}

#[derive(Default)]
struct Counters {
    published: AtomicU64,
    received: AtomicU64,
    dropped: AtomicU64,
}

impl Counters {
    fn bump(counter: &AtomicU64) -> u64 {
        counter.fetch_add(1, Ordering::Relaxed) + 1
    }
}

/// Task future that holds a `Context` clone until the wrapped future (which owns DDS
/// entities) has been dropped: struct fields drop in declaration order, `fut` first.
struct KeepParticipant {
    fut: Pin<Box<dyn Future<Output = ()> + Send>>,
    _context: Context,
}

impl Future for KeepParticipant {
    type Output = ();
    fn poll(mut self: Pin<&mut Self>, cx: &mut std::task::Context<'_>) -> Poll<()> {
        self.fut.as_mut().poll(cx)
    }
}

#[derive(Default)]
struct Publishers {
    grid_info: Option<Publisher<GridInfo>>,
    telemetry: Option<Publisher<GridTelemetry>>,
    recommendation: Option<Publisher<Recommendation>>,
    events: Option<Publisher<GridEvent>>,
    status: Option<Publisher<NodeStatus>>,
}

/// What the transport keeps of a subscription besides its task: the matched-publisher count.
type PublisherCount = Box<dyn Fn(&Node) -> usize + Send + Sync>;

/// A started ROS 2 transport (see the module docs). Dropping it stops its tasks and leaves the
/// DDS domain.
pub struct Ros2Transport {
    // Field order is drop order: tasks are aborted in `Drop`, then the endpoints go, then the
    // node, and the participant (Context) last.
    tasks: Vec<JoinHandle<()>>,
    publishers: Publishers,
    subscriptions: Vec<(Topic, PublisherCount)>,
    node: Node,
    context: Context,
    counters: Arc<Counters>,
    domain_id: u16,
    reliable_wait: Duration,
    node_fqn: String,
}

impl Ros2Transport {
    /// Join the domain, create the node, its publishers and subscriptions. Must be called inside
    /// a tokio runtime (multi-thread recommended: [`Transport::publish`] blocks its thread for
    /// a bounded time when the send window is full).
    pub fn start(
        opts: Ros2Options,
        tx: mpsc::Sender<Inbound>,
    ) -> Result<Ros2Transport, TransportError> {
        let handle = tokio::runtime::Handle::try_current()
            .map_err(|_| fail("Ros2Transport::start must be called inside a tokio runtime"))?;
        if handle.runtime_flavor() == tokio::runtime::RuntimeFlavor::CurrentThread {
            tracing::warn!(
                "ros2 transport on a current-thread tokio runtime: a publish that waits for a full \
                 send window blocks the whole runtime (up to {} x {} ms)",
                PUBLISH_ATTEMPTS,
                opts.reliable_wait_ms
            );
        }
        let domain_id = match opts.domain_id {
            Some(d) if d <= MAX_DOMAIN_ID => d,
            Some(d) => {
                return Err(fail(format!(
                    "domain id {d} out of range 0..={MAX_DOMAIN_ID}"
                )));
            }
            None => domain_from_env()?,
        };
        let reliable_wait = Duration::from_millis(opts.reliable_wait_ms);

        let mut builder = DomainParticipantBuilder::new(domain_id);
        if opts.loopback_only {
            // Advertise and join only on 127.0.0.1, and bind every socket there (the vendored
            // RustDDS patch, vendor/rustdds/PATCHES.md): nothing addressed to another interface
            // reaches the participant.
            builder = builder
                .with_only_networks([Ipv4Addr::LOCALHOST])
                .with_bind_address(Ipv4Addr::LOCALHOST);
        }
        let participant = builder
            .build()
            .map_err(|e| fail(format!("DDS participant on domain {domain_id}: {e:?}")))?;
        let context = Context::from_domain_participant(participant)
            .map_err(|e| fail(format!("ROS 2 context: {e}")))?;
        let node_name = NodeName::new(&opts.namespace, &opts.node_name).map_err(|e| {
            fail(format!(
                "bad node name {:?} in namespace {:?}: {e:?}",
                opts.node_name, opts.namespace
            ))
        })?;
        let mut node = context
            .new_node(node_name, NodeOptions::new())
            .map_err(|e| fail(format!("ROS 2 node: {e:?}")))?;
        let node_fqn = node.fully_qualified_name();

        // The spinner (ROS discovery, parameter services) starts right after the node exists
        // (ros2-client issue #58).
        let mut tasks = Vec::new();
        let spinner = node
            .spinner()
            .map_err(|e| fail(format!("ROS 2 spinner: {e}")))?;
        let spin_name = node_fqn.clone();
        tasks.push(handle.spawn(KeepParticipant {
            fut: Box::pin(async move {
                if let Err(e) = spinner.spin().await {
                    tracing::warn!("ros2 spinner of {spin_name} stopped: {e}");
                }
            }),
            _context: context.clone(),
        }));

        let counters = Arc::new(Counters::default());
        let mut transport = Ros2Transport {
            tasks,
            publishers: Publishers::default(),
            subscriptions: Vec::new(),
            node,
            context,
            counters,
            domain_id,
            reliable_wait,
            node_fqn,
        };

        let wanted: BTreeSet<Topic> = opts
            .publish
            .iter()
            .chain(&opts.subscribe)
            .copied()
            .collect();
        let mut dds_topics = Vec::new();
        for topic in wanted {
            let t = transport
                .node
                .create_topic(
                    &topic_name(topic)?,
                    type_name(topic),
                    &qos_for(topic, reliable_wait),
                )
                .map_err(|e| fail(format!("topic {}: {e}", topic.ros_name())))?;
            dds_topics.push((topic, t));
        }
        let dds_topic = |topic: Topic| {
            dds_topics
                .iter()
                .find(|(t, _)| *t == topic)
                .map(|(_, t)| t)
                .ok_or_else(|| fail(format!("topic {} was not created", topic.ros_name())))
        };

        let publish: BTreeSet<Topic> = opts.publish.iter().copied().collect();
        for topic in publish {
            let t = dds_topic(topic)?;
            let node = &mut transport.node;
            let p = &mut transport.publishers;
            let err = |e: ros2_client::CreateError| {
                fail(format!("publisher on {}: {e}", topic.ros_name()))
            };
            match topic {
                Topic::GridInfo => p.grid_info = Some(node.create_publisher(t, None).map_err(err)?),
                Topic::Telemetry => {
                    p.telemetry = Some(node.create_publisher(t, None).map_err(err)?)
                }
                Topic::Recommendation => {
                    p.recommendation = Some(node.create_publisher(t, None).map_err(err)?)
                }
                Topic::Events => p.events = Some(node.create_publisher(t, None).map_err(err)?),
                Topic::Status => p.status = Some(node.create_publisher(t, None).map_err(err)?),
            }
        }

        let subscribe: BTreeSet<Topic> = opts.subscribe.iter().copied().collect();
        for topic in subscribe {
            let t = dds_topic(topic)?;
            match topic {
                Topic::GridInfo => {
                    transport.subscribe(&handle, t, topic, Message::GridInfo, &tx)?
                }
                Topic::Telemetry => {
                    transport.subscribe(&handle, t, topic, Message::Telemetry, &tx)?
                }
                Topic::Recommendation => {
                    transport.subscribe(&handle, t, topic, Message::Recommendation, &tx)?
                }
                Topic::Events => transport.subscribe(&handle, t, topic, Message::Event, &tx)?,
                Topic::Status => transport.subscribe(&handle, t, topic, Message::Status, &tx)?,
            }
        }
        tracing::info!(
            "ros2 transport: node {} on domain {domain_id}{}, publishes {:?}, subscribes {:?}",
            transport.node_fqn,
            if opts.loopback_only {
                " (loopback only)"
            } else {
                ""
            },
            opts.publish,
            opts.subscribe
        );
        Ok(transport)
    }

    fn subscribe<M>(
        &mut self,
        handle: &tokio::runtime::Handle,
        dds_topic: &ros2_client::dds::rustdds::Topic,
        topic: Topic,
        wrap: fn(M) -> Message,
        tx: &mpsc::Sender<Inbound>,
    ) -> Result<(), TransportError>
    where
        M: ros2_client::Message + Send + Sync + 'static,
    {
        let sub: Arc<Subscription<M>> = Arc::new(
            self.node
                .create_subscription(dds_topic, None)
                .map_err(|e| fail(format!("subscription on {}: {e}", topic.ros_name())))?,
        );
        let counted = Arc::clone(&sub);
        self.subscriptions.push((
            topic,
            Box::new(move |node: &Node| publisher_count(&counted, node)),
        ));
        let fut = forward(
            sub,
            topic,
            wrap,
            tx.clone(),
            Arc::clone(&self.counters),
            self.reliable_wait,
        );
        self.tasks.push(handle.spawn(KeepParticipant {
            fut: Box::pin(fut),
            _context: self.context.clone(),
        }));
        Ok(())
    }

    /// The DDS domain this transport joined.
    pub fn domain_id(&self) -> u16 {
        self.domain_id
    }

    /// The node's fully qualified name (`/gridsentry`).
    pub fn node_name(&self) -> &str {
        &self.node_fqn
    }

    /// Readers matched with this transport's writer on `topic` (0 when it does not publish it).
    pub fn matched_subscribers(&self, topic: Topic) -> usize {
        let p = &self.publishers;
        let n = &self.node;
        match topic {
            Topic::GridInfo => p.grid_info.as_ref().map(|x| subscriber_count(x, n)),
            Topic::Telemetry => p.telemetry.as_ref().map(|x| subscriber_count(x, n)),
            Topic::Recommendation => p.recommendation.as_ref().map(|x| subscriber_count(x, n)),
            Topic::Events => p.events.as_ref().map(|x| subscriber_count(x, n)),
            Topic::Status => p.status.as_ref().map(|x| subscriber_count(x, n)),
        }
        .unwrap_or(0)
    }

    /// Writers matched with this transport's reader on `topic` (0 when it does not subscribe).
    pub fn matched_publishers(&self, topic: Topic) -> usize {
        self.subscriptions
            .iter()
            .find(|(t, _)| *t == topic)
            .map_or(0, |(_, count)| count(&self.node))
    }

    /// Wait until at least `n` readers matched this transport's writer on `topic`.
    /// Returns whether they did within `timeout`.
    pub async fn wait_for_subscribers(&self, topic: Topic, n: usize, timeout: Duration) -> bool {
        wait_until(timeout, || self.matched_subscribers(topic) >= n).await
    }

    /// Wait until at least `n` writers matched this transport's reader on `topic`.
    pub async fn wait_for_publishers(&self, topic: Topic, n: usize, timeout: Duration) -> bool {
        wait_until(timeout, || self.matched_publishers(topic) >= n).await
    }

    /// Like [`Transport::publish`], awaiting a full send window instead of blocking the thread.
    pub async fn publish_async(&self, msg: &Message) -> Result<(), TransportError> {
        let p = &self.publishers;
        match msg {
            Message::GridInfo(m) => self.write_async(p.grid_info.as_ref(), msg.topic(), m).await,
            Message::Telemetry(m) => self.write_async(p.telemetry.as_ref(), msg.topic(), m).await,
            Message::Recommendation(m) => {
                self.write_async(p.recommendation.as_ref(), msg.topic(), m)
                    .await
            }
            Message::Event(m) => self.write_async(p.events.as_ref(), msg.topic(), m).await,
            Message::Status(m) => self.write_async(p.status.as_ref(), msg.topic(), m).await,
        }
    }

    fn publisher<M: serde::Serialize>(
        publisher: Option<&Publisher<M>>,
        topic: Topic,
    ) -> Result<&Publisher<M>, TransportError> {
        publisher.ok_or_else(|| {
            fail(format!(
                "{} is not among the topics this transport publishes",
                topic.ros_name()
            ))
        })
    }

    fn published(&self) -> Result<(), TransportError> {
        Counters::bump(&self.counters.published);
        Ok(())
    }

    fn write_failed<M>(&self, topic: Topic, e: WriteError<M>) -> TransportError {
        Counters::bump(&self.counters.dropped);
        fail(format!("publish on {}: {e}", topic.ros_name()))
    }

    fn window_full(&self, topic: Topic) -> TransportError {
        Counters::bump(&self.counters.dropped);
        fail(format!(
            "publish on {}: reliable send window still full (or no reader matched yet) after \
             {PUBLISH_ATTEMPTS} attempts of {} ms",
            topic.ros_name(),
            self.reliable_wait.as_millis()
        ))
    }

    fn write<M: serde::Serialize + Clone>(
        &self,
        publisher: Option<&Publisher<M>>,
        topic: Topic,
        msg: &M,
    ) -> Result<(), TransportError> {
        let publisher = Self::publisher(publisher, topic)?;
        let mut data = msg.clone();
        for _ in 0..PUBLISH_ATTEMPTS {
            match publisher.publish(data) {
                Ok(()) => return self.published(),
                Err(WriteError::WouldBlock { data: back }) => {
                    data = back;
                    if self.reliable_wait.is_zero() {
                        std::thread::sleep(Duration::from_millis(1));
                    }
                }
                Err(e) => return Err(self.write_failed(topic, e)),
            }
        }
        Err(self.window_full(topic))
    }

    async fn write_async<M: serde::Serialize + Clone>(
        &self,
        publisher: Option<&Publisher<M>>,
        topic: Topic,
        msg: &M,
    ) -> Result<(), TransportError> {
        let publisher = Self::publisher(publisher, topic)?;
        let mut data = msg.clone();
        for _ in 0..PUBLISH_ATTEMPTS {
            match publisher.async_publish(data).await {
                Ok(()) => return self.published(),
                Err(WriteError::WouldBlock { data: back }) => {
                    data = back;
                    if self.reliable_wait.is_zero() {
                        tokio::time::sleep(Duration::from_millis(1)).await;
                    }
                }
                Err(e) => return Err(self.write_failed(topic, e)),
            }
        }
        Err(self.window_full(topic))
    }
}

/// Matched readers of a writer. ros2-client logs an error when asked about a writer that has
/// never matched, so ask only once its (non-blocking) "matched already?" check says yes.
fn subscriber_count<M: serde::Serialize>(publisher: &Publisher<M>, node: &Node) -> usize {
    if publisher
        .wait_for_subscription(node)
        .now_or_never()
        .is_some()
    {
        publisher.get_subscription_count(node)
    } else {
        0
    }
}

/// Matched writers of a reader (see [`subscriber_count`]).
fn publisher_count<M: 'static>(subscription: &Subscription<M>, node: &Node) -> usize {
    if subscription
        .wait_for_publisher(node)
        .now_or_never()
        .is_some()
    {
        subscription.get_publisher_count(node)
    } else {
        0
    }
}

async fn wait_until(timeout: Duration, mut done: impl FnMut() -> bool) -> bool {
    let deadline = Instant::now() + timeout;
    loop {
        if done() {
            return true;
        }
        if Instant::now() >= deadline {
            return false;
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

/// The receive task of one subscription: decode, re-encode, forward (see the module docs).
async fn forward<M>(
    sub: Arc<Subscription<M>>,
    topic: Topic,
    wrap: fn(M) -> Message,
    tx: mpsc::Sender<Inbound>,
    counters: Arc<Counters>,
    wait: Duration,
) where
    M: ros2_client::Message + Send + Sync + 'static,
{
    let stream = sub.async_stream();
    futures::pin_mut!(stream);
    while let Some(item) = stream.next().await {
        let received_ns = msgs::now_ns();
        let mut publisher = None;
        let result = match item {
            Ok((m, info)) => {
                // The gid's first 16 bytes are the DDS writer GUID (prefix + entity id).
                publisher = Some(u128::from_be_bytes(info.publisher_gid().to_bytes16()));
                let msg = wrap(m);
                match msg.to_cdr() {
                    Ok(bytes) => Ok((msg, bytes)),
                    Err(e) => Err(format!("{}: re-encoding failed: {e}", topic.ros_name())),
                }
            }
            Err(ReadError::Closed) => break,
            Err(e) => Err(format!("{}: {e}", topic.ros_name())),
        };
        Counters::bump(&counters.received);
        let inbound = Inbound {
            topic,
            source: Source {
                transport: TRANSPORT,
                publisher,
            },
            received_ns,
            result,
        };
        let lost = match tx.try_send(inbound) {
            Ok(()) => false,
            Err(TrySendError::Closed(_)) => break,
            Err(TrySendError::Full(inbound)) => match tx.send_timeout(inbound, wait).await {
                Ok(()) => false,
                Err(SendTimeoutError::Timeout(_)) => true,
                Err(SendTimeoutError::Closed(_)) => break,
            },
        };
        if lost {
            let n = Counters::bump(&counters.dropped);
            RECEIVE_WARNINGS.warn("ros2 sample dropped", || {
                format!(
                    "ros2 {}: receive channel full for {} ms, sample dropped ({n} dropped so far)",
                    topic.ros_name(),
                    wait.as_millis()
                )
            });
        }
    }
    tracing::debug!("ros2 {}: receive task ends", topic.ros_name());
}

impl Transport for Ros2Transport {
    fn name(&self) -> &'static str {
        TRANSPORT
    }

    fn publish(&self, msg: &Message) -> Result<(), TransportError> {
        let p = &self.publishers;
        match msg {
            Message::GridInfo(m) => self.write(p.grid_info.as_ref(), msg.topic(), m),
            Message::Telemetry(m) => self.write(p.telemetry.as_ref(), msg.topic(), m),
            Message::Recommendation(m) => self.write(p.recommendation.as_ref(), msg.topic(), m),
            Message::Event(m) => self.write(p.events.as_ref(), msg.topic(), m),
            Message::Status(m) => self.write(p.status.as_ref(), msg.topic(), m),
        }
    }

    fn stats(&self) -> TransportStats {
        TransportStats {
            published: self.counters.published.load(Ordering::Relaxed),
            received: self.counters.received.load(Ordering::Relaxed),
            dropped: self.counters.dropped.load(Ordering::Relaxed),
        }
    }
}

impl Drop for Ros2Transport {
    fn drop(&mut self) {
        // Dropping the node (after this) tells the spinner to stop; calling `stop_spinner()` as
        // well would make the node's own signal fail and log an error.
        for task in &self.tasks {
            task.abort();
        }
    }
}
