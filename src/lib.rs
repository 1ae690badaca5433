//! gridsentry — a real-time dispatch assistant for power-grid operators.
//!
//! Module map (see `docs/ARCHITECTURE.md` for the data flow and contracts):
//! - [`grid`]: the network model (substations with two busbars, branches, generators, loads,
//!   shunts, topology) and its loaders (grid2op dataset folders, MATPOWER `.m` cases).
//! - [`powerflow`]: Ybus from the current topology, AC Newton-Raphson and DC power flow with the
//!   symbolic factorisation reused across solves, island detection, flows/currents/rho.
//! - [`env`]: the L2RPN environment (grid2op's rules), actions, observation encoding, scenarios.
//! - [`policy`]: ONNX models through ONNX Runtime, the learned adversary.
//! - [`msgs`]: the wire messages (mirrors of `msgs/msg/*.msg`), CDR encoding, topics.
//! - [`transport`]: ROS 2 (ros2-client) and iceoryx2 behind one interface (feature `daemon`).
//! - [`record`]: the MCAP recorder (crash-safe), reader, recovery and log summaries.
//! - [`node`]: the daemon and simulator nodes (logic, telemetry validation; the async runners
//!   with feature `daemon`).
//! - [`hash`]: FNV-1a, the one hash of the ids peers compare.
//! - [`logging`]: the default log filter and rate-limited WARN lines (first in full, then counts).
//! - [`config`]: the TOML configuration with its documented defaults.
//! - [`realtime`]: the decision path at real-time priority, the best-effort threads below it
//!   (feature `daemon`).
//! - [`console`]: the operator console (the grid, attacks and recommendations in a browser;
//!   feature `daemon`).
//! - [`cli`]: the command-line front end used by `main.rs` (feature `cli`).
//!
//! Features (both on by default): `daemon` (transports, tokio, node runners), `cli` (clap, the
//! binary; implies `daemon`). `--no-default-features` leaves the simulator, policy, messages,
//! recorder and config: what the Python bindings build on.

// Numeric kernels index several arrays in lockstep; index loops read better there.
#![allow(clippy::needless_range_loop)]

#[macro_use]
mod reuse;

#[cfg(feature = "cli")]
pub mod cli;
pub mod config;
#[cfg(feature = "daemon")]
pub mod console;
pub mod env;
pub mod grid;
pub mod hash;
pub mod logging;
pub mod msgs;
pub mod node;
pub mod policy;
pub mod powerflow;
#[cfg(feature = "daemon")]
pub mod realtime;
pub mod record;
#[cfg(feature = "daemon")]
pub mod transport;
