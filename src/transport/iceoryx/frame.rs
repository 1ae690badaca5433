//! What every iceoryx2 sample of gridsentry carries besides its CDR bytes, and the settings
//! every participant of a service must share: the user header [`FrameHeader`], the schema hash,
//! the service names and the QoS per topic.

use iceoryx2::prelude::*;

use crate::msgs::Topic;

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

/// FNV-1a 64 of the topic's `ros2msg` schema text ([`Topic::schema`]): a peer built from other
/// `.msg` files sends another hash and its samples are rejected instead of misdecoded.
pub fn schema_hash(topic: Topic) -> u64 {
    crate::hash::fnv1a64(topic.schema().as_bytes())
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

#[cfg(test)]
mod tests {
    use super::*;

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
}
