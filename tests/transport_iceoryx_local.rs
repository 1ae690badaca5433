//! The iceoryx2 transport (`src/transport/iceoryx.rs`) within one process: no silent loss with a
//! slow subscriber, rejection of foreign schemas and bad CDR, the latched grid description,
//! unconfigured topics, the shipped iceoryx2 config, and a closed loop on one runtime. The tests
//! run in both receive modes: a receive thread, and tasks on a tokio runtime woken by its reactor
//! (what the daemon and simulator use). Between processes: `tests/transport_iceoryx.rs`.
//!
//! Every test uses its own service-name prefix, so the tests can run in parallel (and next to a
//! running daemon) without crossing.

use std::time::{Duration, Instant};

use gridsentry::msgs::{GridInfo, Message, Time, Topic, now_ns};
use gridsentry::transport::Transport;
use gridsentry::transport::iceoryx::{
    EVENT_MAX_LISTENERS, EVENT_MAX_NODES, EVENT_MAX_NOTIFIERS, FrameHeader, IceoryxOptions,
    IceoryxTransport, ReceiveMode, schema_hash, service_name, topic_qos,
};
use tokio::sync::mpsc;

mod common;
use common::iceoryx_local::*;

/// A slow subscriber with a small queue: losses are counted on both sides (never silent), and a
/// subscriber that keeps up, or a publisher allowed to wait, loses nothing and counts zero.
#[test]
fn no_silent_loss_with_a_slow_subscriber() {
    no_silent_loss(ReceiveMode::Thread);
}

#[test]
fn no_silent_loss_with_a_slow_subscriber_runtime_receive() {
    no_silent_loss(ReceiveMode::Runtime);
}

fn no_silent_loss(mode: ReceiveMode) {
    const N: u64 = 50;

    // 1. Loss: queue of 2, channel of 1 that nobody reads yet, publisher does not wait.
    let prefix = unique_prefix("slow");
    let (a, _a_rx) = start(
        IceoryxOptions {
            send_timeout: Duration::ZERO,
            ..opts_in(mode, &prefix, "fast_pub", &[Topic::Telemetry], &[])
        },
        1,
    );
    let (b, mut b_rx) = start(
        IceoryxOptions {
            subscriber_buffer_size: Some(2),
            ..opts_in(mode, &prefix, "slow_sub", &[], &[Topic::Telemetry])
        },
        1,
    );
    for i in 0..N {
        a.publish(&Message::Telemetry(telemetry(i, "slow")))
            .expect("publish never fails");
    }
    let mut seqs = Vec::new();
    while let Some((_, Message::Telemetry(m))) = recv_ok(&mut b_rx, Duration::from_millis(300)) {
        seqs.push(m.seq);
    }
    // A final sample that gets through makes a trailing loss visible as a gap too.
    a.publish(&Message::Telemetry(telemetry(N, "slow")))
        .expect("publish");
    let (_, last) = recv_ok(&mut b_rx, Duration::from_secs(2)).expect("marker arrives");
    let Message::Telemetry(last) = last else {
        panic!("telemetry expected")
    };
    seqs.push(last.seq);
    assert!(seqs.windows(2).all(|w| w[0] < w[1]), "in order: {seqs:?}");
    let (sa, sb) = (a.iceoryx_stats(), b.iceoryx_stats());
    eprintln!("loss case: publisher {sa:?}\n subscriber {sb:?}\n received seqs {seqs:?}");
    assert_eq!(sa.published, N + 1);
    assert!(sa.delivery_failures > 0, "a full queue must be reported");
    assert_eq!(sb.received as usize, seqs.len());
    // Every sample is received or reported lost by both sides: no silent loss. The subscriber's
    // count is exact. The publisher's may exceed the real losses: iceoryx2 can call the
    // backpressure handler for a sample that reaches the queue after all, when the subscriber
    // frees a slot at that moment (thread mode under load: 47 failures for 46 gaps in 2 of 20
    // runs; with the receive task draining concurrently, 48 for 46 in a CI run). Such a sample
    // is one of those received, so over-reporting is bounded by them; under-reporting never.
    let losses = N + 1 - sb.received;
    assert_eq!(
        sb.gaps, losses,
        "the subscriber counts every missing sample"
    );
    assert!(
        (losses..=losses + sb.received).contains(&sa.delivery_failures),
        "the publisher reports every loss: {} failures for {losses} losses and {} received",
        sa.delivery_failures,
        sb.received
    );
    assert!(a.stats().dropped > 0 && b.stats().dropped > 0);
    drop((a, b));

    // 2. No loss: the queue (64) holds everything until the subscriber reads.
    let prefix = unique_prefix("fast");
    let (c, _c_rx) = start(
        IceoryxOptions {
            send_timeout: Duration::ZERO,
            ..opts_in(mode, &prefix, "pub", &[Topic::Telemetry], &[])
        },
        1,
    );
    let (d, mut d_rx) = start(opts_in(mode, &prefix, "sub", &[], &[Topic::Telemetry]), 256);
    for i in 0..N {
        c.publish(&Message::Telemetry(telemetry(i, "fast")))
            .expect("publish");
    }
    for i in 0..N {
        let (_, m) = recv_ok(&mut d_rx, Duration::from_secs(2)).expect("arrives");
        assert_eq!(m, Message::Telemetry(telemetry(i, "fast")));
    }
    let (sc, sd) = (c.iceoryx_stats(), d.iceoryx_stats());
    assert_eq!((sc.published, sc.delivery_failures), (N, 0));
    assert_eq!((sd.received, sd.gaps), (N, 0));
    assert_eq!((c.stats().dropped, d.stats().dropped), (0, 0));
    drop((c, d));

    // 3. Back-pressure: queue of 2, a reader that takes 2 ms per sample, a publisher allowed to
    //    wait 1 s for room: slower, but nothing lost.
    let prefix = unique_prefix("wait");
    let (e, _e_rx) = start(
        IceoryxOptions {
            send_timeout: Duration::from_secs(1),
            ..opts_in(mode, &prefix, "pub", &[Topic::Telemetry], &[])
        },
        1,
    );
    let (f, mut f_rx) = start(
        IceoryxOptions {
            subscriber_buffer_size: Some(2),
            ..opts_in(mode, &prefix, "sub", &[], &[Topic::Telemetry])
        },
        1,
    );
    let reader = std::thread::spawn(move || {
        let mut n = 0;
        while let Some((_, m)) = recv_ok(&mut f_rx, Duration::from_secs(2)) {
            assert_eq!(m, Message::Telemetry(telemetry(n, "wait")));
            n += 1;
            std::thread::sleep(Duration::from_millis(2));
            if n == 30 {
                break;
            }
        }
        n
    });
    let t0 = Instant::now();
    for i in 0..30 {
        e.publish(&Message::Telemetry(telemetry(i, "wait")))
            .expect("publish");
    }
    let waited = t0.elapsed();
    assert_eq!(reader.join().expect("reader"), 30);
    let (se, sf) = (e.iceoryx_stats(), f.iceoryx_stats());
    assert_eq!((se.published, se.delivery_failures), (30, 0));
    assert_eq!((sf.received, sf.gaps), (30, 0));
    assert!(
        waited >= Duration::from_millis(20),
        "the publisher waited ({waited:?})"
    );
}

/// A peer built from other `.msg` files (other schema hash) and a sample that is not valid CDR
/// are forwarded as errors with the reason; the next good sample decodes.
#[test]
fn foreign_schema_and_bad_cdr_are_rejected() {
    foreign_schema_and_bad_cdr(ReceiveMode::Thread);
}

#[test]
fn foreign_schema_and_bad_cdr_are_rejected_runtime_receive() {
    foreign_schema_and_bad_cdr(ReceiveMode::Runtime);
}

fn foreign_schema_and_bad_cdr(mode: ReceiveMode) {
    use iceoryx2::prelude::*;
    let prefix = unique_prefix("reject");
    let (t, mut rx) = start(opts_in(mode, &prefix, "sub", &[], &[Topic::Telemetry]), 16);

    // A raw iceoryx2 publisher (the single-threaded `ipc` variant, as other tools would use).
    let q = topic_qos(Topic::Telemetry);
    let node = NodeBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .expect("node");
    let name = ServiceName::new(&service_name(&prefix, Topic::Telemetry)).expect("name");
    let svc = node
        .service_builder(&name)
        .publish_subscribe::<[u8]>()
        .user_header::<FrameHeader>()
        .enable_safe_overflow(q.enable_safe_overflow)
        .subscriber_max_buffer_size(q.subscriber_max_buffer_size)
        .history_size(q.history_size)
        .max_publishers(q.max_publishers)
        .max_subscribers(q.max_subscribers)
        .max_nodes(q.max_nodes)
        .subscriber_max_borrowed_samples(q.subscriber_max_borrowed_samples)
        .open_or_create()
        .expect("open the service");
    let publisher = svc
        .publisher_builder()
        .initial_max_slice_len(8192)
        .create()
        .expect("publisher");
    let ev = node
        .service_builder(&name)
        .event()
        .max_notifiers(EVENT_MAX_NOTIFIERS)
        .max_listeners(EVENT_MAX_LISTENERS)
        .max_nodes(EVENT_MAX_NODES)
        .open_or_create()
        .expect("event service");
    let notifier = ev.notifier_builder().create().expect("notifier");
    let good = Message::Telemetry(telemetry(1, "raw"))
        .to_cdr()
        .expect("cdr");
    let ours = schema_hash(Topic::Telemetry);
    let send = |seq: u64, hash: u64, bytes: &[u8]| {
        let mut s = publisher.loan_slice_uninit(bytes.len()).expect("loan");
        *s.user_header_mut() = FrameHeader {
            seq,
            publish_ns: now_ns(),
            schema_hash: hash,
        };
        s.write_from_slice(bytes).send().expect("send");
        notifier.notify().expect("notify");
    };
    send(0, ours ^ 1, &good);
    send(1, ours, &[0x00, 0x01, 0x00, 0x00, 0xff, 0xff, 0xff, 0x7f]);
    send(2, ours, &good);

    let a = recv(&mut rx, Duration::from_secs(2)).expect("first");
    let e = a.result.expect_err("foreign schema rejected");
    assert!(e.contains("schema hash mismatch"), "{e}");
    let b = recv(&mut rx, Duration::from_secs(2)).expect("second");
    let e = b.result.expect_err("bad CDR rejected");
    assert!(e.contains("undecodable"), "{e}");
    let c = recv(&mut rx, Duration::from_secs(2)).expect("third");
    let (m, bytes) = c.result.expect("good sample decodes");
    assert_eq!(m, Message::Telemetry(telemetry(1, "raw")));
    assert_eq!(bytes, good);
    let s = t.iceoryx_stats();
    assert_eq!((s.received, s.rejected, s.gaps), (3, 2, 0));
}

/// `grid_info` is latched: a subscriber that starts after the publish still gets it.
#[test]
fn late_subscriber_gets_grid_info() {
    late_subscriber(ReceiveMode::Thread);
}

#[test]
fn late_subscriber_gets_grid_info_runtime_receive() {
    late_subscriber(ReceiveMode::Runtime);
}

fn late_subscriber(mode: ReceiveMode) {
    let prefix = unique_prefix("latched");
    let (p, _p_rx) = start(opts_in(mode, &prefix, "sim", &[Topic::GridInfo], &[]), 4);
    let info = GridInfo {
        stamp: Time { sec: 5, nanosec: 6 },
        grid_id: "l2rpn_case14_sandbox".to_string(),
        n_sub: 14,
        n_line: 20,
        sub_names: (0..14).map(|i| format!("sub_{i}")).collect(),
        thermal_limits: vec_f64(20, |j| 300.0 + j as f64),
        gen_redispatchable: vec![true, false, true, false, false, true],
        ..GridInfo::default()
    };
    p.publish(&Message::GridInfo(info.clone()))
        .expect("publish");
    std::thread::sleep(Duration::from_millis(100));
    let (s, mut rx) = start(opts_in(mode, &prefix, "daemon", &[], &[Topic::GridInfo]), 4);
    let (_, m) = recv_ok(&mut rx, Duration::from_secs(3)).expect("history delivers grid_info");
    assert_eq!(m, Message::GridInfo(info));
    assert!(
        recv(&mut rx, Duration::from_millis(150)).is_none(),
        "exactly once"
    );
    assert_eq!(s.stats().dropped, 0);
}

/// Publishing a topic the transport was not started for is an error, not a silent no-op; a
/// transport starts and stops quickly.
#[test]
fn unconfigured_topic_is_an_error_and_drop_is_prompt() {
    unconfigured_topic_and_drop(ReceiveMode::Thread);
}

#[test]
fn unconfigured_topic_is_an_error_and_drop_is_prompt_runtime_receive() {
    unconfigured_topic_and_drop(ReceiveMode::Runtime);
}

fn unconfigured_topic_and_drop(mode: ReceiveMode) {
    let prefix = unique_prefix("misc");
    let (t, _rx) = start(
        opts_in(
            mode,
            &prefix,
            "only_status",
            &[Topic::Status],
            &[Topic::Events],
        ),
        4,
    );
    let err = t
        .publish(&Message::Telemetry(telemetry(0, "x")))
        .expect_err("telemetry is not configured");
    assert!(err.to_string().contains("not configured"), "{err}");
    assert_eq!(t.name(), "iceoryx2");
    let t0 = Instant::now();
    drop(t);
    assert!(
        t0.elapsed() < Duration::from_secs(1),
        "drop took {:?}",
        t0.elapsed()
    );
}

/// `config/iceoryx2.toml` parses (iceoryx2 ignores unknown keys, so the values are checked).
#[test]
fn shipped_iceoryx2_config_is_valid() {
    use iceoryx2::prelude::*;
    let path = common::root().join("config/iceoryx2.toml");
    let fp = FilePath::new(path.to_string_lossy().as_bytes()).expect("path");
    let c = Config::from_file(&fp).expect("config/iceoryx2.toml loads");
    let d = &c.defaults.publish_subscribe;
    let q = topic_qos(Topic::Telemetry);
    assert!(!d.enable_safe_overflow);
    assert_eq!(d.max_publishers, q.max_publishers);
    assert_eq!(d.max_subscribers, q.max_subscribers);
    assert_eq!(d.subscriber_max_buffer_size, q.subscriber_max_buffer_size);
    assert_eq!(
        d.subscriber_max_borrowed_samples,
        q.subscriber_max_borrowed_samples
    );
    assert_eq!(d.backpressure_strategy, BackpressureStrategy::DiscardData);
    assert_eq!(c.defaults.event.max_notifiers, EVENT_MAX_NOTIFIERS);
    assert_eq!(c.defaults.event.max_listeners, EVENT_MAX_LISTENERS);
    assert!(c.global.node.cleanup_dead_nodes_on_creation);
    assert!(c.global.service.cleanup_dead_nodes_on_open);
    assert_eq!(c.global.prefix, Config::default().global.prefix);
    // And through the transport's own option.
    let (tx, _rx) = mpsc::channel(1);
    let o = IceoryxOptions {
        config_file: Some(path),
        ..opts(
            &unique_prefix("config"),
            "cfg",
            &[Topic::Status],
            &[Topic::Status],
        )
    };
    IceoryxTransport::start(o, tx).expect("starts with the config file");
}

/// `ReceiveMode::Auto` follows the caller (tasks inside a tokio runtime, a thread outside);
/// `Runtime` without a usable runtime is a clear error, not a panic or a silent thread.
#[test]
fn receive_modes_follow_the_runtime() {
    let prefix = unique_prefix("modes");
    let auto = |node: &str| opts_in(ReceiveMode::Auto, &prefix, node, &[], &[Topic::Status]);
    let (tx, _rx) = mpsc::channel(4);
    let outside = IceoryxTransport::start(auto("outside"), tx.clone()).expect("starts");
    assert!(!outside.receives_on_runtime());
    let inside = {
        let _guard = shared_runtime().enter();
        IceoryxTransport::start(auto("inside"), tx.clone()).expect("starts")
    };
    assert!(inside.receives_on_runtime());

    let runtime = |node: &str| opts_in(ReceiveMode::Runtime, &prefix, node, &[], &[Topic::Status]);
    let err = IceoryxTransport::start(runtime("no_rt"), tx.clone()).expect_err("no runtime");
    assert!(err.to_string().contains("needs a tokio runtime"), "{err}");
    let no_io = tokio::runtime::Builder::new_current_thread()
        .enable_time()
        .build()
        .expect("runtime without I/O");
    let err = {
        let _guard = no_io.enter();
        IceoryxTransport::start(runtime("no_io"), tx).expect_err("no I/O driver")
    };
    assert!(err.to_string().contains("no I/O driver"), "{err}");
}

/// The demo's shape on one runtime, woken by the reactor alone (the housekeeping tick that would
/// pick up a missed wake-up is set to an hour): a "daemon" task answers each telemetry with a
/// recommendation, the "simulator" waits for each answer before the next telemetry. Every round
/// trip completes, in order, with nothing dropped, gapped or rejected on either side.
#[test]
fn closed_loop_on_one_runtime_needs_no_tick() {
    const N: u64 = 2000;
    let prefix = unique_prefix("loop");
    let hour = Duration::from_secs(3600);
    let o = |node: &str, publish: &[Topic], subscribe: &[Topic]| IceoryxOptions {
        tick: hour,
        ..opts_in(ReceiveMode::Runtime, &prefix, node, publish, subscribe)
    };
    let rt = shared_runtime();
    let _guard = rt.enter();
    let (dtx, mut drx) = mpsc::channel(16);
    let daemon = std::sync::Arc::new(
        IceoryxTransport::start(
            o("daemon", &[Topic::Recommendation], &[Topic::Telemetry]),
            dtx,
        )
        .expect("daemon transport"),
    );
    let (stx, mut srx) = mpsc::channel(16);
    let sim = IceoryxTransport::start(o("sim", &[Topic::Telemetry], &[Topic::Recommendation]), stx)
        .expect("sim transport");
    let d = daemon.clone();
    let answering = rt.spawn(async move {
        let mut answered = 0u64;
        while let Some(inbound) = drx.recv().await {
            let Ok((Message::Telemetry(t), _)) = inbound.result else {
                panic!("telemetry expected: {:?}", inbound.result.err());
            };
            d.publish(&Message::Recommendation(recommendation(t.seq)))
                .expect("publish recommendation");
            answered += 1;
            if answered == N {
                break;
            }
        }
        answered
    });
    rt.block_on(async {
        // The daemon's subscriber must exist before the first telemetry (no history on it).
        tokio::time::sleep(Duration::from_millis(100)).await;
        for i in 0..N {
            sim.publish(&Message::Telemetry(telemetry(i, "loop")))
                .expect("publish telemetry");
            let inbound = tokio::time::timeout(Duration::from_secs(2), srx.recv())
                .await
                .unwrap_or_else(|_| panic!("no answer to telemetry {i} within 2 s"))
                .expect("channel open");
            let Ok((Message::Recommendation(r), _)) = inbound.result else {
                panic!("recommendation expected: {:?}", inbound.result.err());
            };
            assert_eq!(r, recommendation(i));
        }
    });
    assert_eq!(rt.block_on(answering).expect("daemon task"), N);
    let (sd, ss) = (daemon.iceoryx_stats(), sim.iceoryx_stats());
    assert_eq!(
        (sd.received, sd.published, sd.gaps, sd.rejected),
        (N, N, 0, 0)
    );
    assert_eq!(
        (ss.received, ss.published, ss.gaps, ss.rejected),
        (N, N, 0, 0)
    );
    assert_eq!((daemon.stats().dropped, sim.stats().dropped), (0, 0));
}
