"""tools/grid2op_agent.py inside real grid2op 1.12.6 + lightsim2grid: the encoder gives the same
vector from grid2op's observation as from gridsentry's own environment, the agent's actions are
legal in grid2op, and a model whose metadata do not match is refused."""
import pathlib
import sys

import numpy as np
import onnx
import pytest
from onnx import TensorProto as T
from onnx import helper as h
from onnx import numpy_helper as nh

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tools"))

import grid2op  # noqa: E402
from lightsim2grid import LightSimBackend  # noqa: E402

import gridsentry  # noqa: E402
from grid2op_agent import GridsentryAgent, raw_from_grid2op  # noqa: E402

SANDBOX = str(ROOT / "data/l2rpn_case14_sandbox")


def make_policy(path, n_obs, n_act, obs_hash, table_hash, seed=0):
    rng = np.random.default_rng(seed)
    w = rng.standard_normal((n_obs, n_act)).astype(np.float32)
    b = np.zeros(n_act, np.float32)
    b[0] = 5.0  # prefer do-nothing, like a trained agent on a calm grid
    graph = h.make_graph(
        [h.make_node("MatMul", ["obs", "W"], ["mm"]), h.make_node("Add", ["mm", "b"], ["logits"])],
        "policy",
        [h.make_tensor_value_info("obs", T.FLOAT, ["B", n_obs])],
        [h.make_tensor_value_info("logits", T.FLOAT, ["B", n_act])],
        [nh.from_array(w, "W"), nh.from_array(b, "b")],
    )
    model = h.make_model(graph, opset_imports=[h.make_opsetid("", 18)])
    model.ir_version = 8
    h.set_model_props(model, {"gridsentry.obs_spec_hash": obs_hash, "gridsentry.action_table": table_hash})
    onnx.save(model, path)


@pytest.fixture(scope="module")
def g2o():
    env = grid2op.make(SANDBOX, backend=LightSimBackend())
    yield env
    env.close()


def test_encoder_parity_and_legal_actions(g2o, tmp_path):
    ours = gridsentry.Env({"dataset": SANDBOX})
    our_obs = ours.reset(chronic=0)
    obs = g2o.reset(seed=0, options={"time serie id": 0})
    theirs = ours.encode(raw_from_grid2op(obs))
    assert theirs.shape == our_obs.shape
    # grid2op's observation is float32; ours is computed in float64 from the same chronic row.
    assert np.max(np.abs(theirs - our_obs)) < 1e-3
    model = tmp_path / "policy.onnx"
    make_policy(model, ours.obs_size, ours.n_actions, ours.obs_spec_hash, ours.action_table_hash)
    agent = GridsentryAgent(g2o.action_space, str(model), SANDBOX)
    agent.reset(obs)
    reward, done, non_trivial = 0.0, False, 0
    for _ in range(40):
        act = agent.act(obs, reward, done)
        non_trivial += int(act != g2o.action_space({}))
        obs, reward, done, info = g2o.step(act)
        assert not info["is_illegal"] and not info["is_ambiguous"], info["exception"]
        if done:
            break
    assert non_trivial > 0, "the random policy does act sometimes"


def test_mismatched_model_is_refused(g2o, tmp_path):
    ours = gridsentry.Env({"dataset": SANDBOX})
    model = tmp_path / "bad.onnx"
    make_policy(model, ours.obs_size, ours.n_actions, "0000000000000000", ours.action_table_hash)
    with pytest.raises(ValueError, match="obs_spec_hash"):
        GridsentryAgent(g2o.action_space, str(model), SANDBOX)
    bad_table = tmp_path / "bad_table.onnx"
    make_policy(bad_table, ours.obs_size, ours.n_actions, ours.obs_spec_hash, "0000000000000000")
    with pytest.raises(ValueError, match="gridsentry.action_table"):
        GridsentryAgent(g2o.action_space, str(bad_table), SANDBOX)
