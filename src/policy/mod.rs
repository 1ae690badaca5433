//! Policies: ONNX models run through ONNX Runtime (`onnx`), and the learned adversary that picks
//! which line to attack from the protagonist's observation (`adversary`). The daemon's policy path
//! (history ring, candidate ranking) builds on these (issue 4).

pub mod adversary;
pub mod onnx;

pub use onnx::{OnnxModel, PolicyError};
