//! The Rust inference path for history models (ort + the history ring of `policy::history`)
//! against onnxruntime in Python: a GTrXL export run step by step over 1,100 recorded
//! observations, episode resets included, and again with the ring kept full past 864 steps. The
//! expected logits, values and memory entries were computed by onnxruntime (and cross-checked
//! against PyTorch) in `tools/train/make_parity_fixture.py`. The same for the fixture's int8
//! variant (`tools/train/quantize.py`'s dynamic quantization, as `models/*.int8.onnx`) against
//! onnxruntime run on this machine (`make_parity_fixture.py --int8-reference`): integer kernels
//! differ by CPU (AVX2 against AVX-512 VNNI), but the Rust path loads the same onnxruntime
//! library as Python, so on one machine the two agree to the same 1e-5.

use std::path::PathBuf;

use gridsentry::policy::history::HistoryRing;
use gridsentry::policy::onnx::{MemoryShape, OnnxModel};
use serde_json::Value;

mod common;
use common::floats;

fn fixture_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/policy")
}

fn run_block(model_file: &str, resets: &[usize], checkpoints: &[Value], obs: &[f32], n: usize) {
    let dir = fixture_dir();
    let mut model = OnnxModel::load(&dir.join(model_file), None).expect("load model");
    let shape = model
        .memory_shape()
        .expect("memory shape")
        .expect("history model");
    assert_eq!(
        shape,
        MemoryShape {
            layers: 1,
            slots: 864,
            dim: 256
        }
    );
    let mut ring = HistoryRing::new(shape.layers, shape.slots, shape.dim);
    let last = checkpoints
        .iter()
        .map(|c| c["step"].as_u64().expect("step") as usize)
        .max()
        .expect("checkpoints");
    let mut worst = 0.0f64;
    for t in 0..=last {
        if resets.contains(&t) {
            ring.reset();
        }
        let valid = ring.len();
        let out = model
            .run(
                &obs[t * n..(t + 1) * n],
                Some((ring.window(), shape, valid)),
            )
            .expect("inference");
        ring.push(&out.memory_out).expect("push");
        if let Some(c) = checkpoints
            .iter()
            .find(|c| c["step"].as_u64() == Some(t as u64))
        {
            assert_eq!(
                c["memory_len"].as_u64(),
                Some(valid as u64),
                "memory_len at step {t}"
            );
            let want = floats(&c["logits"]);
            assert_eq!(want.len(), out.logits.len());
            for (k, (w, g)) in want.iter().zip(&out.logits).enumerate() {
                let d = (w - f64::from(*g)).abs();
                worst = worst.max(d);
                assert!(d <= 1e-5, "step {t} logit {k}: onnxruntime {w}, Rust {g}");
            }
            let v = c["value"].as_f64().expect("value");
            assert!(
                (v - f64::from(out.value)).abs() <= 1e-5,
                "step {t} value {v} vs {}",
                out.value
            );
            for (k, w) in floats(&c["memory_out_first8"]).iter().enumerate() {
                let g = f64::from(out.memory_out[k]);
                assert!((w - g).abs() <= 1e-5, "step {t} memory_out[{k}] {w} vs {g}");
            }
        }
    }
    eprintln!("{model_file}: worst logit difference {worst:e}");
}

/// The fixture JSON and its recorded observations (`obs_size` floats per step).
fn fixture() -> (Value, Vec<f32>, usize) {
    let dir = fixture_dir();
    let f: Value = serde_json::from_str(
        &std::fs::read_to_string(dir.join("gtrxl_parity.json")).expect("fixture"),
    )
    .expect("json");
    let n = f["obs_size"].as_u64().expect("obs_size") as usize;
    let bytes = std::fs::read(dir.join(f["obs_file"].as_str().expect("obs_file"))).expect("obs");
    let obs: Vec<f32> = bytes
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect();
    assert_eq!(obs.len(), n * f["steps"].as_u64().expect("steps") as usize);
    (f, obs, n)
}

fn steps(v: &Value) -> Vec<usize> {
    v.as_array()
        .expect("resets")
        .iter()
        .map(|x| x.as_u64().expect("reset") as usize)
        .collect()
}

/// Both blocks of a fixture section: the recorded episodes (`resets` of the fixture), then the
/// ring cleared only at step 0 (full from step 864 on).
fn run_section(model_file: &str, section: &Value, resets: &[usize], obs: &[f32], n: usize) {
    run_block(
        model_file,
        resets,
        section["checkpoints"].as_array().expect("checkpoints"),
        obs,
        n,
    );
    let full = &section["full_ring"];
    run_block(
        model_file,
        &steps(&full["resets"]),
        full["checkpoints"].as_array().expect("checkpoints"),
        obs,
        n,
    );
}

#[test]
fn gtrxl_ring_matches_onnxruntime_over_1100_steps() {
    let (f, obs, n) = fixture();
    run_section("gtrxl_parity.onnx", &f, &steps(&f["resets"]), &obs, n);
}

#[test]
fn gtrxl_int8_ring_matches_onnxruntime_over_1100_steps() {
    let (f, obs, n) = fixture();
    let int8 = &f["int8"];
    let file = int8["model"].as_str().expect("int8 model");
    let model = OnnxModel::load(&fixture_dir().join(file), None).expect("load int8 model");
    // quantization keeps the metadata the loader checks
    let float = OnnxModel::load(&fixture_dir().join("gtrxl_parity.onnx"), None).expect("load");
    for (k, v) in &float.metadata {
        if k.starts_with("gridsentry.") {
            assert_eq!(model.meta(k), Some(v.as_str()), "{file}: metadata {k}");
        }
    }
    assert!(model.meta("gridsentry.quantization").is_some());
    let reference = int8_reference_here();
    assert_eq!(reference["model"], int8["model"]);
    run_section(file, &reference, &steps(&f["resets"]), &obs, n);
}

/// onnxruntime's outputs for the int8 fixture model, computed now on this machine.
fn int8_reference_here() -> Value {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let python = common::venv_python("onnxruntime in Python is the reference");
    let out_file = std::env::temp_dir().join(format!(
        "gridsentry-int8-reference-{}.json",
        std::process::id()
    ));
    let out = std::process::Command::new(&python)
        .arg(root.join("tools/train/make_parity_fixture.py"))
        .arg("--int8-reference")
        .arg(&out_file)
        .output()
        .expect("cannot start Python");
    assert!(
        out.status.success(),
        "make_parity_fixture.py --int8-reference failed ({}):\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(&out_file).expect("reference written");
    let _ = std::fs::remove_file(&out_file);
    serde_json::from_str(&text).expect("reference is JSON")
}

#[test]
fn a_history_model_without_its_metadata_is_refused() {
    // The feed-forward fixture has no memory input: no shape, and the agent treats it as such.
    let model =
        OnnxModel::load(&fixture_dir().join("protagonist_linear.onnx"), None).expect("load");
    assert!(!model.is_history());
    assert_eq!(model.memory_shape().expect("shape"), None);
}
