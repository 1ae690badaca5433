//! ONNX Runtime through `ort` against onnxruntime's Python outputs, the model checks, and the
//! learned adversary driving the environment's attacks. Needs the PyPI onnxruntime wheel in
//! `.venv` (tools/setup-python.sh) or ORT_DYLIB_PATH.

use std::path::PathBuf;

use gridsentry::env::encoding::spec_for;
use gridsentry::env::opponent::{Opponent, Policy, Schedule};
use gridsentry::env::{Action, Env};
use gridsentry::grid::grid2op;
use gridsentry::policy::adversary::LearnedAdversary;
use gridsentry::policy::{OnnxModel, PolicyError};
use serde_json::Value;

mod common;
use common::{floats, root};

fn fixture() -> Value {
    let text = std::fs::read_to_string(root().join("tests/fixtures/policy/adversary_linear.json"))
        .expect("fixture");
    serde_json::from_str(&text).expect("json")
}

fn model_path() -> PathBuf {
    root().join("tests/fixtures/policy/adversary_linear.onnx")
}

#[test]
fn logits_match_onnxruntime() {
    let fx = fixture();
    let mut model = OnnxModel::load(&model_path(), None).expect("model loads");
    assert_eq!(model.inputs, vec!["obs"]);
    assert_eq!(model.outputs, vec!["logits", "value"]);
    assert_eq!(model.meta("gridsentry.kind"), Some("adversary"));
    for (x, want) in fx["inputs"]
        .as_array()
        .expect("inputs")
        .iter()
        .zip(fx["logits"].as_array().expect("logits"))
    {
        let obs: Vec<f32> = floats(x).iter().map(|&v| v as f32).collect();
        let got = model.logits(&obs).expect("inference");
        for (g, w) in got.iter().zip(floats(want)) {
            assert!(
                (f64::from(*g) - w).abs() <= 1e-5 * (1.0 + w.abs()),
                "{g} vs {w}"
            );
        }
    }
}

#[test]
fn bad_models_are_named_errors() {
    let missing = OnnxModel::load(&root().join("no/such/model.onnx"), None)
        .err()
        .expect("missing file");
    assert!(missing.to_string().contains("model.onnx"), "{missing}");
    let junk = std::env::temp_dir().join(format!("gridsentry-junk-{}.onnx", std::process::id()));
    std::fs::write(&junk, b"not an onnx model").expect("write");
    let err = OnnxModel::load(&junk, None).err().expect("junk");
    assert!(
        matches!(err, PolicyError::Model { .. }) && err.to_string().contains("junk"),
        "{err}"
    );
    let _ = std::fs::remove_file(&junk);
    let ds = grid2op::load(&root().join("data/rte_case14_realistic")).expect("realistic");
    let env = Env::new(ds).expect("env");
    let other_spec = spec_for("rte_case14_realistic", &env.layout, &env.gens);
    let err = LearnedAdversary::load(&model_path(), other_spec, vec![3, 4, 15, 12, 13, 14], None)
        .err()
        .expect("spec mismatch");
    assert!(err.to_string().contains("hash"), "{err}");
}

/// With the paper's schedule, every attack targets the connected attackable line with the highest
/// score obs·W + b (W, b from the fixture; computed here independently of ONNX Runtime).
#[test]
fn learned_adversary_attacks_its_best_line() {
    let fx = fixture();
    let w: Vec<Vec<f64>> = fx["W"].as_array().expect("W").iter().map(floats).collect();
    let b = floats(&fx["b"]);
    let ds = grid2op::load(&root().join("data/l2rpn_case14_sandbox")).expect("sandbox");
    let mut env = Env::new(ds).expect("env");
    let names = common::string_list(&fx["lines"], "lines");
    let lines: Vec<usize> = names
        .iter()
        .map(|n| env.base.branch_index(n).expect("line"))
        .collect();
    let spec = spec_for("l2rpn_case14_sandbox", &env.layout, &env.gens);
    assert_eq!(spec.hash(), fx["obs_spec_hash"].as_str().expect("hash"));
    let mut adversary = LearnedAdversary::load(&model_path(), spec.clone(), lines.clone(), None)
        .expect("adversary");
    env.opponent = Some(Opponent::new(
        lines.clone(),
        Schedule::paper_default(),
        Policy::Random,
        0,
    ));
    env.reset(0, 0, Some(200), 0).expect("reset");
    let mut attacks = 0;
    let mut encoded = vec![0f32; spec.size];
    loop {
        let obs = env.observation().clone();
        let scores = adversary.scores(&obs).expect("scores");
        spec.encode(&obs, &mut encoded).expect("encode");
        let reference: Vec<f64> = (0..lines.len())
            .map(|k| {
                b[k] + encoded
                    .iter()
                    .zip(&w)
                    .map(|(x, row)| f64::from(*x) * row[k])
                    .sum::<f64>()
            })
            .collect();
        let connected = obs.line_status.clone();
        let expected = (0..lines.len())
            .filter(|&k| connected[lines[k]])
            .max_by(|&i, &j| reference[i].total_cmp(&reference[j]))
            .map(|k| lines[k]);
        let mut choose = |candidates: &[usize]| adversary.pick(&scores, candidates);
        let r = env
            .step_with(&Action::do_nothing(&env.layout), Some(&mut choose))
            .expect("step");
        if r.info.opponent_attack_duration == 10 {
            attacks += 1;
            assert_eq!(
                r.info.opponent_attack_line,
                expected,
                "attack at step {}",
                env.current_step()
            );
        }
        if r.done {
            break;
        }
    }
    assert!(attacks >= 1, "the schedule attacks from step 20");
}
