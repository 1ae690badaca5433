"""The bindings' `episodes` config (the fixed train / validation / test split of src/env/split.rs,
sampled by resets), the per-episode adversary mix (`adversary` as a list + `adversary_weights`,
learned `.onnx` adversaries through `policy::adversary::LearnedAdversary`), and the AdversaryEnv
with feed-forward and history protagonists."""

import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

import gridsentry
from gridsentry import AdversaryEnv, Env, VecEnv

ROOT = Path(__file__).resolve().parents[3]
SANDBOX = str(ROOT / "data" / "l2rpn_case14_sandbox")
REALISTIC = str(ROOT / "data" / "rte_case14_realistic")
LINES = list(gridsentry.DEFAULT_ATTACK_LINES)


def split_of(k: int) -> str:
    return {5: "test", 4: "validation"}.get(k % 6, "train")


def linear_model(path, env, n_out=None, *, seed=0, scale=0.01, bias=None, kind="protagonist", history=None,
                 extra=None):
    """A linear ONNX model (logits = obs·W + b, value = obs·w) with the env's metadata. `history`
    = (slots, dim): also the memory inputs and `memory_out` (zeros), the logits unchanged."""
    import onnx
    from onnx import TensorProto as T
    from onnx import helper as h
    from onnx import numpy_helper as nh

    rng = np.random.default_rng(seed)
    n_out = n_out or env.n_actions
    w = (rng.standard_normal((env.obs_size, n_out)) * scale).astype(np.float32)
    b = (rng.standard_normal(n_out) * 0.1).astype(np.float32)
    if bias is not None:
        b += np.asarray(bias, np.float32)
    nodes = [h.make_node("MatMul", ["obs", "W"], ["xw"]), h.make_node("Add", ["xw", "b"], ["logits"]),
             h.make_node("MatMul", ["obs", "wv"], ["v2"]), h.make_node("Squeeze", ["v2", "ax"], ["value"])]
    inits = [nh.from_array(w, "W"), nh.from_array(b, "b"),
             nh.from_array(rng.standard_normal((env.obs_size, 1)).astype(np.float32), "wv"),
             nh.from_array(np.array([1], np.int64), "ax")]
    inputs = [h.make_tensor_value_info("obs", T.FLOAT, ["B", env.obs_size])]
    outputs = [h.make_tensor_value_info("logits", T.FLOAT, ["B", n_out]),
               h.make_tensor_value_info("value", T.FLOAT, ["B"])]
    meta = {"gridsentry.obs_spec_hash": env.obs_spec_hash, "gridsentry.action_table": env.action_table_hash,
            "gridsentry.kind": kind,
            "gridsentry.grid": Path(env.config["dataset"]).name}
    if history:
        slots, dim = history
        inputs += [h.make_tensor_value_info("memory", T.FLOAT, ["B", 1, slots, dim]),
                   h.make_tensor_value_info("memory_len", T.INT64, ["B"])]
        outputs.append(h.make_tensor_value_info("memory_out", T.FLOAT, ["B", 1, dim]))
        # memory_out = obs[:, :dim] * 0, shaped [B, 1, dim]
        nodes += [h.make_node("Slice", ["obs", "s0", "sd", "ax"], ["head"]),
                  h.make_node("Mul", ["head", "zero"], ["z"]),
                  h.make_node("Unsqueeze", ["z", "ax"], ["memory_out"])]
        inits += [nh.from_array(np.array([0], np.int64), "s0"), nh.from_array(np.array([dim], np.int64), "sd"),
                  nh.from_array(np.array(0.0, np.float32), "zero")]
        meta.update({"gridsentry.memory_layers": "1", "gridsentry.memory_slots": str(slots),
                     "gridsentry.memory_dim": str(dim)})
    meta.update(extra or {})
    g = h.make_graph(nodes, "linear", inputs, outputs, inits)
    m = h.make_model(g, opset_imports=[h.make_opsetid("", 18)])
    m.ir_version = 8
    h.set_model_props(m, meta)
    onnx.save(m, str(path))
    return str(path)


# ---------------------------------------------------------------------------------------------
# the split
# ---------------------------------------------------------------------------------------------


def test_train_episodes_of_the_realistic_dataset():
    env = Env({"dataset": REALISTIC, "episodes": "train"})
    eps = env.episodes
    # 2 chronics × 8064 rows → 9 episodes of 864 steps each, numbered globally: 18, 12 of them train
    assert [e["id"] for e in eps] == [k for k in range(18) if split_of(k) == "train"]
    assert all(e["split"] == "train" and e["length"] == 864 for e in eps)
    assert [(e["chronic_name"], e["start"]) for e in eps[:4]] == [("000", 0), ("000", 864), ("000", 1728),
                                                                    ("000", 2592)]
    assert eps[7] == {"id": 9, "chronic": 1, "chronic_name": "001", "start": 0, "length": 864, "split": "train"}
    assert env.config["episodes"] == "train" and env.config["episode_length"] == 864
    # the split is the Rust CLI's (the same function); tools/test.sh builds the binary first
    exe = ROOT / "target/release/gridsentry"
    assert exe.exists(), "build the CLI first: cargo build --release"
    out = subprocess.run([str(exe), "scenarios", "--dataset", REALISTIC, "--split", "train", "--json"],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert [e["id"] for e in json.loads(out.stdout)] == [e["id"] for e in eps]
    for which, ids in (("test", [5, 11, 17]), ("validation", [4, 10, 16])):
        assert [e["id"] for e in Env({"dataset": REALISTIC, "episodes": which}).episodes] == ids
    assert len(Env({"dataset": REALISTIC, "episodes": "all"}).episodes) == 18
    # another length: 4 episodes of 2016 steps per chronic → 8, ids 4 and 5 held out
    e2 = Env({"dataset": REALISTIC, "episodes": "train", "episode_length": 2016})
    assert [(e["id"], e["start"]) for e in e2.episodes] == [(0, 0), (1, 2016), (2, 4032), (3, 6048), (6, 4032),
                                                            (7, 6048)]
    # restricted to the chronics selected
    e3 = Env({"dataset": REALISTIC, "episodes": "train", "chronics": ["001"]})
    assert [e["id"] for e in e3.episodes] == [9, 12, 13, 14, 15]


def test_resets_walk_a_seeded_permutation_of_the_split():
    def draws(seed, n):
        env = Env({"dataset": REALISTIC, "episodes": "train", "seed": seed, "max_steps": 5})
        out = []
        for _ in range(n):
            env.reset()
            ep = next(e for e in env.episodes if e["id"] == env.episode)
            assert env.chronic == ep["chronic_name"]
            assert env.max_step == 5  # min(max_steps, episode length)
            raw = env.raw_observation()
            assert raw["step"] == 0
            out.append(env.episode)
        return out

    a = draws(0, 24)
    assert sorted(a[:12]) == sorted(a[12:]) == [e["id"] for e in Env({"dataset": REALISTIC,
                                                                     "episodes": "train"}).episodes]
    assert all(split_of(k) == "train" for k in a)
    assert a == draws(0, 24)
    assert a != draws(1, 24)


def test_episode_rows_and_length():
    env = Env({"dataset": REALISTIC, "episodes": "test"})
    env.reset(episode=11)  # chronic 001, start 2 × 864
    assert env.episode == 11 and env.chronic == "001" and env.max_step == 864
    # the first observation is row 1728 of the chronic: the same as a reset by chronic at that row
    ref = Env({"dataset": REALISTIC})
    np.testing.assert_array_equal(env.observation(), ref.reset(chronic=1, start=1728))
    with pytest.raises(ValueError, match="not one of"):
        env.reset(episode=0)  # a train episode
    with pytest.raises(ValueError, match="either episode or chronic"):
        env.reset(episode=11, chronic=0)
    with pytest.raises(ValueError, match="episodes"):
        Env({"dataset": REALISTIC}).reset(episode=0)
    # a reset by chronic still works as before (whole chronic from the row, config max_steps)
    ref.reset(chronic=0)
    env.reset(chronic=0, start=10)
    assert env.episode is None and env.max_step == ref.max_step - 10


def test_split_config_errors():
    with pytest.raises(ValueError, match="episodes"):
        Env({"dataset": REALISTIC, "episodes": "bogus"})
    with pytest.raises(ValueError, match="no train episode"):
        Env({"dataset": SANDBOX, "episodes": "train"})  # 575-step chronics: no 864-step episode
    with pytest.raises(ValueError, match="episode_length"):
        Env({"dataset": REALISTIC, "episode_length": 100})
    with pytest.raises(ValueError, match="episode_length"):
        Env({"dataset": REALISTIC, "episodes": "train", "episode_length": 0})


def test_vecenv_samples_train_episodes_and_reports_them():
    v = VecEnv({"dataset": REALISTIC, "episodes": "train", "max_steps": 7}, 3, seed=5)
    v.reset()
    train = {e["id"] for e in v.episodes}
    first = list(v.episode_ids)
    assert len(train) == 12 and set(first) <= train
    seen = []
    for t in range(7 * 4):
        _, _, dones, infos = v.step(np.zeros(3, np.int64))
        for i in np.flatnonzero(dones):
            assert infos[i]["episode_length"] == 7 and infos[i]["adversary"] == "none"
            seen.append(infos[i]["episode_id"])
    assert len(seen) == 12 and set(seen) <= train and seen[:3] == first
    # reproducible from (config, n, seed), and pickles as such
    import pickle

    w = pickle.loads(pickle.dumps(v))
    w.reset(seed=5)
    assert list(w.episode_ids) == first


# ---------------------------------------------------------------------------------------------
# the adversary mix, learned adversaries
# ---------------------------------------------------------------------------------------------


def attacks_at_20(env, n):
    """Per episode: the adversary label and the line attacked at step 20 (do-nothing agent)."""
    out = []
    for _ in range(n):
        env.reset()
        for _ in range(20):
            _, _, done, info = env.step(0)
        out.append((env.adversary, info["opponent_attack_line"]))
    return out


def test_adversary_mix_and_weights():
    base = {"dataset": SANDBOX, "max_steps": 25, "seed": 3}
    only_none = attacks_at_20(Env({**base, "adversary": ["none", "random"], "adversary_weights": [1, 0]}), 4)
    assert only_none == [("none", None)] * 4
    only_random = attacks_at_20(Env({**base, "adversary": ["none", "random"], "adversary_weights": [0, 2]}), 4)
    assert all(a == "random" and line is not None for a, line in only_random)
    env = Env({**base, "adversary": ["none", "random"]})
    assert env.adversaries == ["none", "random"]
    mix = attacks_at_20(env, 16)
    assert {a for a, _ in mix} == {"none", "random"}
    assert all((line is None) == (a == "none") for a, line in mix)
    assert mix == attacks_at_20(Env({**base, "adversary": ["none", "random"]}), 16)
    # the finished episode's adversary is in the last info
    env.reset()
    while True:
        _, _, done, info = env.step(0)
        if done:
            break
    assert info["adversary"] == env.adversary
    for bad, match in ((["none", "nobody"], "adversary"), ([], "empty"), ("x.txt", "adversary")):
        with pytest.raises(ValueError, match=match):
            Env({**base, "adversary": bad})
    with pytest.raises(ValueError, match="adversary_weights"):
        Env({**base, "adversary": ["none", "random"], "adversary_weights": [1]})
    with pytest.raises(ValueError, match="adversary_weights"):
        Env({**base, "adversary": ["none", "random"], "adversary_weights": [0, 0]})
    with pytest.raises(ValueError, match="no such file"):
        Env({**base, "adversary": "missing.onnx"})


def test_learned_adversary_in_the_env(tmp_path):
    env = Env({"dataset": SANDBOX})
    favourite = 3  # 9_10_12
    bias = np.zeros(len(LINES))
    bias[favourite] = 10.0
    adv = linear_model(tmp_path / "adv.onnx", env, n_out=len(LINES), bias=bias, kind="adversary",
                       extra={"gridsentry.attack_lines": ",".join(LINES)})
    learned = Env({"dataset": SANDBOX, "adversary": adv, "max_steps": 45})
    assert learned.adversaries == [adv]
    hits = attacks_at_20(learned, 2)
    line_id = learned.line_names.index(LINES[favourite])
    assert hits == [(adv, line_id)] * 2
    # in a VecEnv mix; a relative path is made absolute in the config
    import os

    cwd = os.getcwd()
    try:
        os.chdir(tmp_path)
        v = VecEnv({"dataset": SANDBOX, "adversary": ["none", "adv.onnx"], "adversary_weights": [0, 1],
                    "max_steps": 21}, 2)
    finally:
        os.chdir(cwd)
    assert v.config["adversary"] == ["none", adv]
    v.reset()
    for _ in range(20):
        _, _, _, infos = v.step([0, 0])
    assert [i["opponent_attack_line"] for i in infos] == [line_id, line_id]
    # a model whose attack_lines differ from the config's is refused
    other = linear_model(tmp_path / "other.onnx", env, n_out=len(LINES), kind="adversary",
                         extra={"gridsentry.attack_lines": ",".join(reversed(LINES))})
    with pytest.raises(ValueError, match="attack_lines"):
        Env({"dataset": SANDBOX, "adversary": other})
    # and so is a protagonist
    prot = linear_model(tmp_path / "prot.onnx", env)
    with pytest.raises(ValueError, match="kind"):
        Env({"dataset": SANDBOX, "adversary": prot})


# ---------------------------------------------------------------------------------------------
# AdversaryEnv engines
# ---------------------------------------------------------------------------------------------


def play(adv, episodes, seed=0):
    rng = np.random.default_rng(seed)
    trace = []
    for ep in episodes:
        obs = adv.reset(**ep)
        trace.append(obs.copy())
        while True:
            a = int(rng.integers(0, adv.n_actions))
            obs, reward, done, info = adv.step(a)
            trace.append((obs.copy(), reward, done, info))
            if done:
                break
    return trace


def same(a, b):
    assert len(a) == len(b)
    for x, y in zip(a, b):
        if isinstance(x, tuple):
            np.testing.assert_array_equal(x[0], y[0])
            assert x[1:] == y[1:]
        else:
            np.testing.assert_array_equal(x, y)


def test_adversary_env_history_and_feed_forward_protagonists_agree(tmp_path):
    env = Env({"dataset": SANDBOX})
    bias = np.zeros(env.n_actions)
    bias[0] = 0.3  # mostly do-nothing: the episodes last past the first decision
    ff = linear_model(tmp_path / "ff.onnx", env, bias=bias)
    # the same logits through the memory inputs and the history ring
    hist = linear_model(tmp_path / "hist.onnx", env, bias=bias, history=(8, 4))
    eps = [{"chronic": 1, "seed": 1}, {"chronic": 2, "seed": 2}]
    plain = AdversaryEnv({"dataset": SANDBOX, "protagonist": ff})
    assert not plain.protagonist_is_history
    assert plain.attack_lines == LINES and plain.n_actions == len(LINES) + 1
    history = AdversaryEnv({"dataset": SANDBOX, "protagonist": hist})
    assert history.protagonist_is_history
    t = play(plain, eps)
    assert len(t) > 6
    same(t, play(history, eps))
    with pytest.raises(ValueError, match="adversary"):
        AdversaryEnv({"dataset": SANDBOX, "protagonist": ff, "adversary": "random"})
    with pytest.raises(ValueError, match="protagonist"):
        AdversaryEnv({"dataset": SANDBOX})
    # a history ring sized from absurd metadata is refused before anything is allocated
    huge = linear_model(tmp_path / "huge.onnx", env, bias=bias, history=(8, 4),
                        extra={"gridsentry.memory_slots": str(2**40)})
    with pytest.raises(ValueError, match="too large for a history ring"):
        AdversaryEnv({"dataset": SANDBOX, "protagonist": huge})


def test_adversary_env_split_episodes_and_mask(tmp_path):
    env = Env({"dataset": REALISTIC})
    bias = np.zeros(env.n_actions)
    bias[0] = 0.3
    ff = linear_model(tmp_path / "ff.onnx", env, bias=bias)
    adv = AdversaryEnv({"dataset": REALISTIC, "protagonist": ff, "episodes": "train"})
    assert [e["id"] for e in adv.episodes] == [k for k in range(18) if split_of(k) == "train"]
    adv.reset(episode=9, max_steps=100)
    mask = adv.action_mask()
    assert mask.dtype == np.bool_ and mask.shape == (len(LINES) + 1,) and mask[-1]
    _, _, _, info = adv.step(0)
    assert info["step"] == 39 and info["steps"] == 20  # decisions before steps 20, 40, …
    assert info["attacked"] in (env.line_names.index(LINES[0]), None)
    with pytest.raises(ValueError, match="configured"):
        adv.reset(episode=5)  # a test episode


def test_gym_reset_draws_split_episodes():
    import gymnasium
    import gridsentry.gym  # noqa: F401

    env = gymnasium.make("gridsentry/L2RPN-v0", config={"dataset": REALISTIC, "episodes": "train", "max_steps": 3})
    train = {e["id"] for e in env.unwrapped.env.episodes}
    draws = [env.reset(seed=s)[1]["episode"] for s in range(6)]
    assert set(draws) <= train and draws == [env.reset(seed=s)[1]["episode"] for s in range(6)]
    _, info = env.reset(options={"episode": 12})
    assert info["episode"] == 12 and info["chronic"] == "001"
    with pytest.raises(ValueError, match="unknown keys"):
        env.reset(options={"row": 3})
