//! Policies: ONNX models run through ONNX Runtime (`onnx`), the learned adversary that picks
//! which line to attack from the protagonist's observation (`adversary`), and the environment it
//! trains in, with the protagonist embedded as an ONNX model (`adversary_env`). The daemon's
//! decision path (`agent`: masking, the GTrXL history ring of `history`, candidates ranked by
//! simulation and by their attack `exposure`, with `speculate` simulating likely candidates on a
//! second core while the policy runs; both simulate through `simulation`) builds on these.

pub mod adversary;
pub mod adversary_env;
pub mod agent;
pub mod exposure;
pub mod history;
pub mod onnx;
pub mod simulation;
pub mod speculate;

pub use onnx::{OnnxModel, PolicyError};
