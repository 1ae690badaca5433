"""tools/train/memory_sidecar.py: the sidecar of a GTrXL export gives, in onnxruntime, the same
memory_out bits as the full model run step by step on its ring over recorded observations (the
parity fixture's, and the int8 variant's); it carries the source's metadata with kind "memory";
a feed-forward model is refused; a sidecar that disagrees with its model fails verification and
nothing is written."""
import pathlib
import sys

import numpy as np
import onnx
import onnxruntime as ort
import pytest
from onnx import numpy_helper

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tools/train"))

import memory_sidecar  # noqa: E402

FIXTURES = ROOT / "tests/fixtures/policy"


def session(path):
    so = ort.SessionOptions()
    so.intra_op_num_threads = 1
    return ort.InferenceSession(str(path), so, providers=["CPUExecutionProvider"])


@pytest.mark.parametrize("name", ["gtrxl_parity.onnx", "gtrxl_parity.int8.onnx"])
def test_sidecar_reproduces_memory_out_on_a_ring(tmp_path, name):
    src = FIXTURES / name
    out = memory_sidecar.write_sidecar(src, tmp_path / "side.onnx", check=8)
    side, full = session(out), session(src)
    assert [i.name for i in side.get_inputs()] == ["obs"]
    assert [o.name for o in side.get_outputs()] == ["memory_out"]
    meta = {p.key: p.value for p in onnx.load(str(out)).metadata_props}
    src_meta = {p.key: p.value for p in onnx.load(str(src)).metadata_props}
    assert meta["gridsentry.kind"] == "memory"
    assert meta["gridsentry.memory_of"] == name
    for k in ("gridsentry.obs_spec_hash", "gridsentry.memory_dim", "gridsentry.model_id"):
        assert meta[k] == src_meta[k]
    shapes = {i.name: i.shape for i in full.get_inputs()}
    n_obs = shapes["obs"][1]
    _, layers, slots, dim = shapes["memory"]
    obs = np.fromfile(FIXTURES / "gtrxl_parity_obs.f32", dtype="<f4").reshape(-1, n_obs)[:300]
    ring = np.zeros((1, layers, slots, dim), np.float32)
    length = 0
    for t, o in enumerate(obs):
        feeds = {"obs": o[None], "memory": ring, "memory_len": np.array([length], np.int64)}
        want = full.run(["memory_out"], feeds)[0]
        got = side.run(["memory_out"], {"obs": o[None]})[0]
        assert got.shape == want.shape
        assert np.array_equal(got.view(np.uint32), want.view(np.uint32)), f"step {t}"
        ring = np.concatenate([ring[:, :, 1:], want[:, :, None]], axis=2)
        length = min(length + 1, slots)


def test_default_path_is_beside_the_model():
    assert memory_sidecar.sidecar_path("models/tppo.int8.onnx") == pathlib.Path("models/tppo.int8.memory.onnx")


def test_feed_forward_model_is_refused(tmp_path):
    with pytest.raises(ValueError, match="not a history model"):
        memory_sidecar.write_sidecar(FIXTURES / "protagonist_linear.onnx", tmp_path / "x.onnx")
    assert not (tmp_path / "x.onnx").exists()


def test_a_sidecar_that_disagrees_fails_verification(tmp_path):
    src = FIXTURES / "gtrxl_parity.onnx"
    sub = memory_sidecar.extract(src)
    biggest = max(sub.graph.initializer, key=lambda t: int(np.prod(t.dims)))
    w = numpy_helper.to_array(biggest).copy()
    w *= 1.01  # every entry: some of the fused matrix (the query part) does not reach memory_out
    biggest.CopyFrom(numpy_helper.from_array(w, biggest.name))
    bad = tmp_path / "bad.onnx"
    onnx.save(sub, str(bad))
    with pytest.raises(ValueError, match="differs"):
        memory_sidecar.verify(src, bad, n=8)
