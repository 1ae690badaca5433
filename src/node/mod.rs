//! The nodes: the dispatch-assistant daemon and the scenario simulator, their transport-free
//! logic (`core`), the sequence contract per telemetry source (`sequence`), the conversions and
//! validation between grid state and wire messages (`telemetry`, `plausibility`), the grid, agent
//! and adversary loaded from the configuration (`setup`), and, with feature `daemon`, the async
//! runners over the transports (`run`) and the nodes assembled from the configuration
//! (`assemble`).

#[cfg(feature = "daemon")]
pub mod assemble;
pub mod core;
pub mod plausibility;
pub mod protagonist;
#[cfg(feature = "daemon")]
pub mod run;
pub mod sequence;
pub mod setup;
pub mod telemetry;
