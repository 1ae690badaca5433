//! A subscriber of `/gridsentry/recommendation`, over iceoryx2 (default) or ROS 2 (`--ros2`):
//! prints each recommendation the daemon publishes as one JSON line on stdout.
//!
//!     cargo run --release --example recommendations -- [--ros2] [--service-prefix P] [--count N]
//!
//! Start it beside `gridsentry demo` (or `gridsentry run`); with `--ros2` the daemon must publish
//! on ROS 2 too (`demo --ros2`), on the same `ROS_DOMAIN_ID` (DDS stays on loopback, as the
//! daemon's default). `--count N` exits after N recommendations, `--timeout S` after S seconds
//! without one. The Python twins are `examples/python/recommendations_{iceoryx2,ros2}.py`.

use std::time::Duration;

use anyhow::{Context, bail};
use gridsentry::msgs::{Message, Recommendation, Topic, action_kind, reason};
use gridsentry::transport::iceoryx::{IceoryxOptions, IceoryxTransport};
use gridsentry::transport::ros2::{Ros2Options, Ros2Transport};
use gridsentry::transport::{Inbound, Transport};
use tokio::sync::mpsc;

struct Args {
    ros2: bool,
    service_prefix: String,
    count: Option<u64>,
    timeout: Duration,
}

fn parse_args() -> anyhow::Result<Args> {
    let mut args = Args {
        ros2: false,
        service_prefix: String::new(),
        count: None,
        timeout: Duration::from_secs(60),
    };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let mut value = || it.next().with_context(|| format!("{flag} needs a value"));
        match flag.as_str() {
            "--ros2" => args.ros2 = true,
            "--service-prefix" => args.service_prefix = value()?,
            "--count" => args.count = Some(value()?.parse().context("--count")?),
            "--timeout" => {
                args.timeout = Duration::try_from_secs_f64(value()?.parse().context("--timeout")?)
                    .context("--timeout (seconds, ≥ 0)")?;
            }
            _ => bail!(
                "unknown argument {flag:?} (usage: [--ros2] [--service-prefix P] [--count N] [--timeout S])"
            ),
        }
    }
    Ok(args)
}

/// The line printed for one recommendation.
fn line(r: &Recommendation) -> serde_json::Value {
    serde_json::json!({
        "step": r.step,
        "telemetry_seq": r.telemetry_seq,
        "stamp_ns": r.stamp.nanos(),
        "model_id": r.model_id,
        "reason": reason::name(r.reason),
        "action": action_kind::name(r.action.kind),
        "table_index": r.action.table_index,
        "description": r.action.description,
        "current_max_rho": r.current_max_rho,
        "simulated_max_rho": r.simulated_max_rho,
        "candidates": r.candidates.len(),
        "latency_us": r.latency_us,
    })
}

#[tokio::main(flavor = "multi_thread", worker_threads = 2)]
async fn main() -> anyhow::Result<()> {
    let args = parse_args()?;
    let (tx, mut rx) = mpsc::channel::<Inbound>(64);
    let subscribe = [Topic::Recommendation];
    // Dropping the transport closes the subscription.
    let _transport: Box<dyn Transport> = if args.ros2 {
        let opts = Ros2Options {
            subscribe: subscribe.to_vec(),
            ..Ros2Options::new("recommendations_example")
        };
        Box::new(Ros2Transport::start(opts, tx)?)
    } else {
        let opts = IceoryxOptions {
            service_prefix: args.service_prefix.clone(),
            ..IceoryxOptions::new("recommendations_example", &[], &subscribe)
        };
        Box::new(IceoryxTransport::start(opts, tx)?)
    };
    eprintln!("subscribed to /gridsentry/recommendation");
    let mut received = 0;
    while args.count.is_none_or(|n| received < n) {
        let Ok(inbound) = tokio::time::timeout(args.timeout, rx.recv()).await else {
            bail!("no recommendation for {:?}", args.timeout);
        };
        let Some(inbound) = inbound else { break };
        match inbound.result {
            Ok((Message::Recommendation(r), _cdr)) => {
                println!("{}", line(&r));
                received += 1;
            }
            Ok(_) => {}
            Err(why) => eprintln!("a sample that does not decode: {why}"),
        }
    }
    Ok(())
}
