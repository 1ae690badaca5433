//! The nodes: the dispatch-assistant daemon and the scenario simulator, their transport-free
//! logic (`core`), the sequence contract per telemetry source (`sequence`), the conversions and validation between grid state and wire messages
//! (`telemetry`, `plausibility`), and the async runners over the transports (`run`).

pub mod core;
pub mod plausibility;
pub mod run;
pub mod sequence;
pub mod telemetry;
