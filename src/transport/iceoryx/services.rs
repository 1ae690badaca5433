//! Opening the iceoryx2 services and ports of one transport: the publish-subscribe service of a
//! topic with its QoS ([`super::topic_qos`]), the paired event service, and the publisher
//! (with its notifier) or subscriber (with its listener) on them.

use std::sync::{Arc, Mutex};

use iceoryx2::port::{BackpressureAction, BackpressureInfo};
use iceoryx2::prelude::*;

use super::{
    Counters, EVENT_MAX_LISTENERS, EVENT_MAX_NODES, EVENT_MAX_NOTIFIERS, FrameHeader,
    IceoryxOptions, PubState, Svc, TopicPub, TopicSub, bump, failed, schema_hash, service_name,
    topic_qos,
};
use crate::msgs::Topic;
use crate::transport::TransportError;
use crate::transport::iceoryx_setup::open_error;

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

pub(super) fn open_publisher(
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

pub(super) fn open_subscriber(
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
