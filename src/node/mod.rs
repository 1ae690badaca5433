//! The nodes: the dispatch-assistant daemon and the scenario simulator, their transport-free
//! logic (`core`), the conversions and validation between grid state and wire messages
//! (`telemetry`, `plausibility`), and the async runners over the transports (`run`, feature
//! `daemon`).

pub mod core;
pub mod plausibility;
#[cfg(feature = "daemon")]
pub mod run;
pub mod telemetry;
