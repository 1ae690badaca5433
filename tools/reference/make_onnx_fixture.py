"""A small learned-adversary ONNX model and onnxruntime's outputs on it, for tests/policy_onnx.rs.

The model is linear (logits = obs @ W + b over the six attackable lines); its metadata carry the
sandbox observation spec hash (read from the gridsentry Python bindings) and kind "adversary".
Run after tools/py/build_and_test.sh: .venv/bin/python tools/reference/make_onnx_fixture.py
"""
import json
import pathlib

import numpy as np
import onnx
import onnxruntime as ort
from onnx import TensorProto as T
from onnx import helper as h
from onnx import numpy_helper as nh

import gridsentry

ROOT = pathlib.Path(__file__).resolve().parents[2]
OUT = ROOT / "tests/fixtures/policy"
LINES = ["1_3_3", "1_4_4", "3_6_15", "9_10_12", "11_12_13", "12_13_14"]


def main():
    env = gridsentry.Env({"dataset": str(ROOT / "data/l2rpn_case14_sandbox")})
    n, spec_hash = env.obs_size, env.obs_spec_hash
    rng = np.random.default_rng(0)
    w = rng.standard_normal((n, len(LINES))).astype(np.float32)
    b = (0.1 * rng.standard_normal(len(LINES))).astype(np.float32)
    wv = rng.standard_normal((n, 1)).astype(np.float32)
    axis = nh.from_array(np.array([1], np.int64), "axis1")
    graph = h.make_graph(
        [
            h.make_node("MatMul", ["obs", "W"], ["mm"]),
            h.make_node("Add", ["mm", "b"], ["logits"]),
            h.make_node("MatMul", ["obs", "Wv"], ["v2"]),
            h.make_node("Squeeze", ["v2", "axis1"], ["value"]),
        ],
        "adversary_linear",
        [h.make_tensor_value_info("obs", T.FLOAT, ["B", n])],
        [h.make_tensor_value_info("logits", T.FLOAT, ["B", len(LINES)]), h.make_tensor_value_info("value", T.FLOAT, ["B"])],
        [nh.from_array(w, "W"), nh.from_array(b, "b"), nh.from_array(wv, "Wv"), axis],
    )
    model = h.make_model(graph, opset_imports=[h.make_opsetid("", 18)], producer_name="gridsentry-tests")
    model.ir_version = 8
    h.set_model_props(
        model,
        {
            "gridsentry.obs_spec_hash": spec_hash,
            "gridsentry.kind": "adversary",
            "gridsentry.attack_lines": ",".join(LINES),
            "gridsentry.grid": "l2rpn_case14_sandbox",
        },
    )
    onnx.checker.check_model(model)
    OUT.mkdir(parents=True, exist_ok=True)
    onnx.save(model, OUT / "adversary_linear.onnx")
    sess = ort.InferenceSession(str(OUT / "adversary_linear.onnx"), providers=["CPUExecutionProvider"])
    inputs = [rng.standard_normal(n).astype(np.float32) for _ in range(3)]
    inputs.append(env.reset(chronic=0).astype(np.float32))
    outputs = [sess.run(["logits"], {"obs": x.reshape(1, -1)})[0].ravel().tolist() for x in inputs]
    fixture = {
        "source": f"onnxruntime {ort.__version__}",
        "obs_size": n,
        "obs_spec_hash": spec_hash,
        "lines": LINES,
        "W": w.tolist(),
        "b": b.tolist(),
        "inputs": [x.tolist() for x in inputs],
        "logits": outputs,
    }
    (OUT / "adversary_linear.json").write_text(json.dumps(fixture))

    # A protagonist over the default action table: prefers do-nothing, reconnects when it can.
    n_act = env.n_actions
    wp = (0.01 * rng.standard_normal((n, n_act))).astype(np.float32)
    bp = np.zeros(n_act, np.float32)
    bp[0] = 1.0
    table = json.loads(env.action_table_json)["actions"]
    for k, entry in enumerate(table):
        if entry["kind"] == "reconnect":
            bp[k] = 2.0
    graph = h.make_graph(
        [h.make_node("MatMul", ["obs", "W"], ["mm"]), h.make_node("Add", ["mm", "b"], ["logits"])],
        "protagonist_linear",
        [h.make_tensor_value_info("obs", T.FLOAT, ["B", n])],
        [h.make_tensor_value_info("logits", T.FLOAT, ["B", n_act])],
        [nh.from_array(wp, "W"), nh.from_array(bp, "b")],
    )
    model = h.make_model(graph, opset_imports=[h.make_opsetid("", 18)], producer_name="gridsentry-tests")
    model.ir_version = 8
    h.set_model_props(
        model,
        {
            "gridsentry.obs_spec_hash": spec_hash,
            "gridsentry.action_table": env.action_table_hash,
            "gridsentry.kind": "protagonist",
            "gridsentry.grid": "l2rpn_case14_sandbox",
        },
    )
    onnx.checker.check_model(model)
    onnx.save(model, OUT / "protagonist_linear.onnx")
    print("wrote", OUT, "obs", n, "hash", spec_hash)


if __name__ == "__main__":
    main()
