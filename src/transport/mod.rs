//! Transports behind one small interface: messages of the contract (`crate::msgs::Message`) out,
//! received messages (or why they could not be decoded) in, through a tokio channel.
//! - [`ros2`]: ROS 2 topics through `ros2-client` (RustDDS), loopback-only by default.
//! - [`iceoryx`]: iceoryx2 shared-memory services carrying the same CDR bytes, woken by events;
//!   [`iceoryx_setup`]: its root path and file prefix, and its start-up errors.

pub use crate::msgs::Source;
use crate::msgs::{Message, Topic};

pub mod iceoryx;
pub mod iceoryx_setup;
pub mod ros2;

/// One received sample.
#[derive(Debug)]
pub struct Inbound {
    pub topic: Topic,
    /// Which transport delivered it and which publisher sent it.
    pub source: Source,
    /// Receive time, ns since the UNIX epoch.
    pub received_ns: u64,
    /// The decoded message and its serialized payload (CDR header + body, as recorded), or why
    /// the sample was rejected before it reached the node.
    pub result: Result<(Message, Vec<u8>), String>,
}

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct TransportStats {
    pub published: u64,
    pub received: u64,
    /// Samples lost by the transport (full queue, overwritten, failed to publish).
    pub dropped: u64,
}

#[derive(Debug, thiserror::Error)]
pub enum TransportError {
    #[error("{transport}: {message}")]
    Failed {
        transport: &'static str,
        message: String,
    },
}

/// A started transport: publishes messages; subscriptions forward into the channel given at
/// creation. Dropping it stops its tasks/threads.
pub trait Transport: Send + Sync {
    fn name(&self) -> &'static str;
    /// Publish one message (non-blocking beyond the transport's own bounded wait).
    fn publish(&self, msg: &Message) -> Result<(), TransportError>;
    /// Publish `msg` whose CDR encoding (`msg.to_cdr()`) the caller already holds, so a
    /// transport that sends CDR bytes does not encode it again. By default, `publish`.
    fn publish_encoded(&self, msg: &Message, _cdr: &[u8]) -> Result<(), TransportError> {
        self.publish(msg)
    }
    fn stats(&self) -> TransportStats;
}
