"""tools/train/gtrxl.py: the GTrXL policy's two forwards agree (memory recomputed over a sequence
vs. step by step on a ring), PyTorch agrees with its ONNX export run by onnxruntime (GTrXL and
feed-forward, including > 1,000 steps of ring), the export's fused weights read back, invalid
memory slots never matter, masking never picks an illegal action, the Rust parity fixture
(tests/fixtures/policy/gtrxl_parity.*) is reproduced by both onnxruntime and PyTorch (its int8
variant by onnxruntime), and tools/train/quantize.py keeps the metadata and writes an honest
card."""
import json
import pathlib
import sys

import numpy as np
import onnxruntime as ort
import pytest
import torch
from torch.distributions import Categorical

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tools/train"))

import gtrxl  # noqa: E402
import quantize  # noqa: E402

torch.set_num_threads(1)
FIXTURES = ROOT / "tests/fixtures/policy"
SANDBOX = str(ROOT / "data/l2rpn_case14_sandbox")
OBS, ACT = 274, 154
TOL = 1e-5


def tiny_cfg(**kw):
    base = dict(obs_size=OBS, n_actions=ACT, embed=32, d_head=8, d_ff=24, shared=24, actor=(16, 16),
                critic=(16, 16), memory_slots=16)
    base.update(kw)
    return gtrxl.NetConfig(**base)


def policy_of(cfg, seed=0):
    torch.manual_seed(seed)
    p = gtrxl.GTrXLPolicy(cfg).eval()
    with torch.no_grad():  # move gates and slope away from their init so every path matters
        for name, prm in p.named_parameters():
            if name.endswith("bg"):
                prm.add_(torch.randn_like(prm))
        p.log_slope.fill_(np.log(0.05))
        p.head.actor_out.weight.mul_(100.0)  # O(1) logits, so that the tolerance means something
    return p


def episode_ids(t_len, resets):
    ep = np.zeros(t_len, np.int64)
    for r in resets[1:]:
        ep[r:] += 1
    return torch.from_numpy(ep)


def ring_run(policy, obs, resets):
    """Step-by-step forward on a Ring (B = 1): logits [T, A], value [T], memory_out [T, D]."""
    m = policy.cfg.memory_slots
    ring = gtrxl.Ring(1, m, policy.cfg.memory_dim)
    out_l, out_v, out_m = [], [], []
    with torch.no_grad():
        for t in range(obs.shape[0]):
            if t in resets:
                ring.clear([True])
            logits, value, mem = policy.step(obs[t : t + 1], ring.memory, ring.length)
            ring.append(mem)
            out_l.append(logits[0])
            out_v.append(value[0])
            out_m.append(mem[0, 0])
    return torch.stack(out_l), torch.stack(out_v), torch.stack(out_m)


def onnx_ring_run(sess, obs, resets, slots, dim):
    """The caller's side of the ONNX contract in numpy (independent of gtrxl.Ring)."""
    memory = np.zeros((1, 1, slots, dim), np.float32)
    mlen = 0
    out_l, out_v, out_m = [], [], []
    for t in range(obs.shape[0]):
        if t in resets:
            mlen = 0
        logits, value, mem = sess.run(None, {"obs": obs[t : t + 1], "memory": memory,
                                             "memory_len": np.array([mlen], np.int64)})
        memory = np.roll(memory, -1, axis=2)
        memory[0, 0, -1] = mem[0, 0]
        mlen = min(mlen + 1, slots)
        out_l.append(logits[0])
        out_v.append(value[0])
        out_m.append(mem[0, 0])
    return np.stack(out_l), np.stack(out_v), np.stack(out_m)


def export(policy, tmp_path, name="m.onnx"):
    meta = gtrxl.model_metadata(policy, obs_spec_hash="h", action_table_hash="t", kind="protagonist",
                                grid="l2rpn_case14_sandbox", model_id="test")
    path = gtrxl.export_onnx(policy, tmp_path / name, meta)
    return ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])


def maxdiff(a, b):
    a = a.numpy() if isinstance(a, torch.Tensor) else a
    b = b.numpy() if isinstance(b, torch.Tensor) else b
    return float(np.abs(np.asarray(a) - np.asarray(b)).max())


@pytest.fixture(scope="module")
def sandbox_obs():
    """The parity fixture's real observations (1,100 steps of sandbox rollouts) and resets."""
    fx = json.loads((FIXTURES / "gtrxl_parity.json").read_text())
    obs = np.fromfile(FIXTURES / fx["obs_file"], dtype="<f4").reshape(fx["steps"], fx["obs_size"])
    return obs, fx["resets"]


# --- recomputed memory == ring ------------------------------------------------------------------


def test_sequence_forward_equals_ring_small_memory():
    """M = 16 over 150 steps, 5 episodes (one 1 step long, two longer than M)."""
    cfg = tiny_cfg()
    p = policy_of(cfg)
    torch.manual_seed(1)
    t_len, resets = 150, [0, 40, 41, 60, 105]
    obs = torch.randn(t_len, OBS)
    ring_l, ring_v, _ = ring_run(p, obs, resets)
    with torch.no_grad():
        seq_l, seq_v = p.forward_sequence(obs[None], episode_ids(t_len, resets)[None])
    assert maxdiff(seq_l[0], ring_l) <= TOL
    assert maxdiff(seq_v[0], ring_v) <= TOL
    # the training chunks: queries = the last C tokens, the M before them only as memory
    ep = episode_ids(t_len, resets)
    for start in (0, 16, 57, 120):
        lo = max(0, start - cfg.memory_slots)
        with torch.no_grad():
            cl, cv = p.forward_sequence(obs[None, lo : start + 30], ep[None, lo : start + 30], n_query=30)
        assert maxdiff(cl[0], ring_l[start : start + 30]) <= TOL
        assert maxdiff(cv[0], ring_v[start : start + 30]) <= TOL
    # padding tokens (episode −1) before the sequence change nothing
    pad = torch.full((7,), -1, dtype=torch.long)
    with torch.no_grad():
        pl, _ = p.forward_sequence(torch.cat([torch.randn(7, OBS) * 100, obs])[None], torch.cat([pad, ep])[None], n_query=t_len)
    assert maxdiff(pl[0], ring_l) <= TOL


def test_sequence_forward_equals_ring_full_size(sandbox_obs):
    """The default network (M = 864, d_head 128, width 400) on 300 real steps over 2 episodes."""
    obs, _ = sandbox_obs
    x = torch.from_numpy(np.concatenate([obs[400:575], obs[575:588], obs[688:800]]))  # 3 episodes
    resets = [0, 175, 188]
    cfg = gtrxl.NetConfig(obs_size=OBS, n_actions=ACT)
    assert (cfg.embed, cfg.d_head, cfg.memory_slots, cfg.memory_dim) == (400, 128, 864, 256)
    p = policy_of(cfg)
    ring_l, ring_v, ring_m = ring_run(p, x, resets)
    with torch.no_grad():
        seq_l, seq_v = p.forward_sequence(x[None], episode_ids(len(x), resets)[None])
        mem = p.memory_of(x)
    assert maxdiff(seq_l[0], ring_l) <= TOL
    assert maxdiff(seq_v[0], ring_v) <= TOL
    assert maxdiff(mem, ring_m) <= TOL


def test_training_gradients_flow_only_through_the_current_step():
    """Memory is stop-gradient: the loss at step t has no gradient w.r.t. other steps' inputs."""
    p = policy_of(tiny_cfg())
    obs = torch.randn(1, 20, OBS, requires_grad=True)
    logits, value = p.forward_sequence(obs, torch.zeros(1, 20, dtype=torch.long))
    (logits[0, 12].sum() + value[0, 12]).backward()
    g = obs.grad[0].abs().sum(-1)
    assert g[12] > 0 and float(g.sum() - g[12]) == 0.0
    assert p.log_slope.grad is not None and p.gate1.bg.grad is not None


# --- PyTorch == onnxruntime -------------------------------------------------------------------


def test_onnx_gtrxl_matches_torch_over_1100_steps(tmp_path, sandbox_obs):
    """Default sizes, M = 864: 1,100 steps of one ring (full from step 864 on, cleared again at
    step 1,050); logits, value and memory_out agree at every step. (The fixture test below covers
    the real episode resets.)"""
    obs, _ = sandbox_obs
    x = obs[:1100]
    p = policy_of(gtrxl.NetConfig(obs_size=OBS, n_actions=ACT))
    sess = export(p, tmp_path)
    for rs in ([0, 1050],):
        ol, ov, om = onnx_ring_run(sess, x, set(rs), 864, 256)
        tl, tv, tm = ring_run(p, torch.from_numpy(x), set(rs))
        assert maxdiff(ol, tl) <= TOL and maxdiff(ov, tv) <= TOL and maxdiff(om, tm) <= TOL


def test_onnx_batch_and_memory_len_edges(tmp_path):
    """Dynamic batch; memory_len 0, 1, partial, M and > M, in one batch, vs. PyTorch."""
    p = policy_of(tiny_cfg())
    sess = export(p, tmp_path)
    rng = np.random.default_rng(3)
    b = 6
    obs = rng.standard_normal((b, OBS)).astype(np.float32)
    mem = rng.standard_normal((b, 1, 16, 16)).astype(np.float32)
    mlen = np.array([0, 1, 7, 15, 16, 99], np.int64)
    ol, ov, om = sess.run(None, {"obs": obs, "memory": mem, "memory_len": mlen})
    assert ol.shape == (b, ACT) and ov.shape == (b,) and om.shape == (b, 1, 16)
    with torch.no_grad():
        tl, tv, tm = p.step(torch.from_numpy(obs), torch.from_numpy(mem), torch.from_numpy(mlen))
    assert maxdiff(ol, tl) <= TOL and maxdiff(ov, tv) <= TOL and maxdiff(om, tm) <= TOL
    # one row alone gives the same as inside the batch
    one = sess.run(None, {"obs": obs[3:4], "memory": mem[3:4], "memory_len": mlen[3:4]})
    assert maxdiff(one[0][0], ol[3]) <= 1e-6


def test_onnx_feedforward_matches_torch(tmp_path, sandbox_obs):
    obs, _ = sandbox_obs
    torch.manual_seed(0)
    p = gtrxl.FeedForwardPolicy(gtrxl.NetConfig(obs_size=OBS, n_actions=ACT)).eval()
    sess = export(p, tmp_path, "ff.onnx")
    assert [i.name for i in sess.get_inputs()] == ["obs"]
    assert [o.name for o in sess.get_outputs()] == ["logits", "value"]
    for chunk in (obs[:1], obs[:1100]):
        ol, ov = sess.run(None, {"obs": chunk})
        with torch.no_grad():
            tl, tv = p(torch.from_numpy(chunk))
        assert maxdiff(ol, tl) <= TOL and maxdiff(ov, tv) <= TOL


def test_garbage_in_invalid_slots_changes_nothing(tmp_path):
    p = policy_of(tiny_cfg())
    sess = export(p, tmp_path)
    rng = np.random.default_rng(5)
    obs = rng.standard_normal((1, OBS)).astype(np.float32)
    good = rng.standard_normal((1, 1, 16, 16)).astype(np.float32)
    for n_valid in (0, 1, 9, 15):
        clean = good.copy()
        clean[:, :, : 16 - n_valid] = 0.0
        dirty = good.copy()
        # Any finite content (the ring holds zeros or older entries; NaN/inf cannot reach it).
        junk = rng.standard_normal((16 - n_valid, 16)).astype(np.float32) * 1e6
        dirty[0, 0, : 16 - n_valid] = junk
        feeds = {"obs": obs, "memory_len": np.array([n_valid], np.int64)}
        a = sess.run(None, {**feeds, "memory": clean})
        b = sess.run(None, {**feeds, "memory": dirty})
        for x, y in zip(a, b):
            assert np.all(np.isfinite(y)) and np.array_equal(x, y)
        with torch.no_grad():
            ta = p.step(torch.from_numpy(obs), torch.from_numpy(clean), torch.tensor([n_valid]))
            tb = p.step(torch.from_numpy(obs), torch.from_numpy(dirty), torch.tensor([n_valid]))
        for x, y in zip(ta, tb):
            assert torch.isfinite(y).all() and torch.equal(x, y)


def test_metadata_props(tmp_path):
    import gridsentry

    env = gridsentry.Env({"dataset": SANDBOX})
    p = policy_of(tiny_cfg(obs_size=env.obs_size, n_actions=env.n_actions))
    meta = gtrxl.model_metadata(p, obs_spec_hash=env.obs_spec_hash, action_table_hash=env.action_table_hash,
                                kind="protagonist", grid="l2rpn_case14_sandbox", model_id="x1")
    path = gtrxl.export_onnx(p, tmp_path / "m.onnx", meta)
    got = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"]).get_modelmeta().custom_metadata_map
    assert got["gridsentry.obs_spec_hash"] == env.obs_spec_hash
    assert got["gridsentry.action_table"] == env.action_table_hash and "gridsentry.action_table_hash" not in got
    assert got["gridsentry.n_actions"] == str(env.n_actions)
    assert got["gridsentry.kind"] == "protagonist" and got["gridsentry.grid"] == "l2rpn_case14_sandbox"
    assert got["gridsentry.model_id"] == "x1"
    assert (got["gridsentry.memory_layers"], got["gridsentry.memory_slots"], got["gridsentry.memory_dim"]) == ("1", "16", "16")
    adv = gtrxl.FeedForwardPolicy(tiny_cfg(n_actions=6))
    m2 = gtrxl.model_metadata(adv, obs_spec_hash="h", action_table_hash="t", kind="adversary", grid="g",
                              model_id="a", attack_lines=["1_3_3", "1_4_4"])
    assert m2["gridsentry.attack_lines"] == "1_3_3,1_4_4" and "gridsentry.memory_slots" not in m2
    with pytest.raises(ValueError):
        gtrxl.model_metadata(adv, obs_spec_hash="h", action_table_hash="t", kind="adversary", grid="g", model_id="a")
    # weights read back from the file are the exported ones
    q = gtrxl.load_onnx_weights(gtrxl.GTrXLPolicy(p.cfg), path)
    for (k, a), b in zip(p.state_dict().items(), q.state_dict().values()):
        assert torch.allclose(a, b, rtol=1e-6, atol=0), k


# --- masking ------------------------------------------------------------------------------------


def test_masking_never_selects_an_illegal_action():
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    for trial in range(20):
        mask = torch.from_numpy(rng.random((64, ACT)) < rng.uniform(0.01, 0.5))
        mask[:, 0] = True
        logits = torch.randn(64, ACT) * 10
        logits[~mask] += 1e4  # the illegal actions are by far the preferred ones
        ml = gtrxl.masked_logits(logits, mask)
        dist = Categorical(logits=ml)
        samples = dist.sample((200,))  # [200, 64]
        assert mask.gather(1, samples.T).all()
        assert mask.gather(1, ml.argmax(-1, keepdim=True)).all()
        assert torch.isfinite(dist.entropy()).all() and torch.isfinite(dist.log_prob(samples)).all()
        assert (dist.probs[~mask] == 0).all()


def test_masking_with_the_env_masks():
    import gridsentry

    venv = gridsentry.VecEnv({"dataset": SANDBOX}, 2, seed=0)
    venv.reset()
    p = gtrxl.FeedForwardPolicy(tiny_cfg())
    rng = np.random.default_rng(1)
    n_illegal_masks = 0
    for _ in range(60):
        masks = torch.from_numpy(venv.action_masks().copy())
        n_illegal_masks += int((~masks).sum())
        with torch.no_grad():
            logits, _ = p(torch.randn(2, OBS) * 5)
        a = Categorical(logits=gtrxl.masked_logits(logits, masks)).sample()
        assert masks.gather(1, a[:, None]).all()
        _, _, _, infos = venv.step(a.numpy() if rng.random() < 0.5 else np.zeros(2, np.int64))
        assert not any(i["is_illegal"] for i in infos)
    assert n_illegal_masks > 0  # cooldowns made some entries illegal along the way


# --- the Rust parity fixture ---------------------------------------------------------------------


def test_parity_fixture_reproduced_by_onnxruntime_and_torch():
    fx = json.loads((FIXTURES / "gtrxl_parity.json").read_text())
    obs = np.fromfile(FIXTURES / fx["obs_file"], dtype="<f4").reshape(fx["steps"], fx["obs_size"])
    assert fx["steps"] >= 1050 and fx["memory_slots"] == 864 and fx["resets"][0] == 0 and len(fx["resets"]) >= 2
    sess = ort.InferenceSession(str(FIXTURES / fx["model"]), providers=["CPUExecutionProvider"])
    meta = sess.get_modelmeta().custom_metadata_map
    import gridsentry

    env = gridsentry.Env({"dataset": SANDBOX})
    assert meta["gridsentry.obs_spec_hash"] == env.obs_spec_hash == fx["obs_spec_hash"]
    assert meta["gridsentry.action_table"] == env.action_table_hash
    assert (fx["obs_size"], fx["n_actions"]) == (env.obs_size, env.n_actions)
    cfg = gtrxl.NetConfig.from_dict(fx["net"])
    policy = gtrxl.load_onnx_weights(gtrxl.GTrXLPolicy(cfg).eval(), FIXTURES / fx["model"])
    for resets, checkpoints in ((fx["resets"], fx["checkpoints"]), (fx["full_ring"]["resets"], fx["full_ring"]["checkpoints"])):
        steps = [c["step"] for c in checkpoints]
        assert set(range(0, fx["steps"], 100)) <= set(steps) and steps[-3:] == [fx["steps"] - 3, fx["steps"] - 2, fx["steps"] - 1]
        ol, ov, om = onnx_ring_run(sess, obs, set(resets), cfg.memory_slots, cfg.memory_dim)
        tl, tv, tm = ring_run(policy, torch.from_numpy(obs), set(resets))
        for c in checkpoints:
            t = c["step"]
            assert maxdiff(ol[t], c["logits"]) <= 1e-6 and abs(ov[t] - c["value"]) <= 1e-6
            assert maxdiff(om[t, :8], c["memory_out_first8"]) <= 1e-6
            assert maxdiff(tl[t], c["logits"]) <= TOL and abs(float(tv[t]) - c["value"]) <= TOL
            assert maxdiff(tm[t, :8], c["memory_out_first8"]) <= TOL
    assert [c["memory_len"] for c in fx["full_ring"]["checkpoints"]][-1] == 864
    # the int8 variant: metadata kept, and a faithful quantization of the float32 model. Its
    # recorded outputs are the generating machine's: integer kernels differ by CPU (on AVX2
    # without VNNI, MLAS's u8s8 path saturates 16-bit sums: logits 7e-3 from float32 instead of
    # 6e-4 on an AVX-512 VNNI Xeon), so here it is held to the float32 fixture within bounds that
    # hold on both; tests/policy_gtrxl.rs holds the Rust path to onnxruntime on the same machine.
    int8 = fx["int8"]
    sess8 = ort.InferenceSession(str(FIXTURES / int8["model"]), providers=["CPUExecutionProvider"])
    meta8 = sess8.get_modelmeta().custom_metadata_map
    assert {k: v for k, v in meta8.items() if k.startswith("gridsentry.") and k != "gridsentry.quantization"} == \
        {k: v for k, v in meta.items() if k.startswith("gridsentry.")}
    for resets, checkpoints in ((fx["resets"], fx["checkpoints"]), (fx["full_ring"]["resets"], fx["full_ring"]["checkpoints"])):
        ol, ov, om = onnx_ring_run(sess8, obs, set(resets), cfg.memory_slots, cfg.memory_dim)
        for c in checkpoints:
            t = c["step"]
            assert maxdiff(ol[t], c["logits"]) <= 0.02 and abs(ov[t] - c["value"]) <= 0.01
            assert maxdiff(om[t, :8], c["memory_out_first8"]) <= 0.05


# --- fused weights and the int8 variant ----------------------------------------------------------


def test_fused_matmuls_and_their_weights(tmp_path):
    """q/k/v are one MatMul, each GRU gate three (y[Wr|Wz|Wg], x[Ur|Uz], (r*x)Ug); the fused
    initializers are named after their parameters and split back by load_onnx_weights."""
    import onnx

    p = policy_of(tiny_cfg())
    export(p, tmp_path)
    m = onnx.load(str(tmp_path / "m.onnx"))
    inits = {i.name: i for i in m.graph.initializer}
    fused = sorted(n for n in inits if "+" in n)
    assert fused == ["gate1.ur.weight+gate1.uz.weight.T", "gate1.wr.weight+gate1.wz.weight+gate1.wg.weight.T",
                     "gate2.ur.weight+gate2.uz.weight.T", "gate2.wr.weight+gate2.wz.weight+gate2.wg.weight.T",
                     "wq.weight+wk.weight+wv.weight.T"]
    assert not any(k in inits for k in ("wq.weight.T", "gate1.wr.weight.T", "gate2.uz.weight.T"))
    weight_matmuls = [n for n in m.graph.node if n.op_type == "MatMul" and n.input[1] in inits]
    assert len(weight_matmuls) == 1 + 1 + 3 + 2 + 3 + 1 + 7  # embed, qkv, gate1, ff, gate2, wo, head
    q = gtrxl.load_onnx_weights(gtrxl.GTrXLPolicy(p.cfg), tmp_path / "m.onnx")
    for (k, a), b in zip(p.state_dict().items(), q.state_dict().values()):
        assert torch.equal(a, b), k


def test_quantize_keeps_metadata_and_writes_an_honest_card(tmp_path, sandbox_obs):
    """quantize.py on a small GTrXL export with a card: X.int8.onnx keeps every gridsentry.* key;
    X.int8.json copies the card, moves its evaluation to source_evaluation, leaves evaluation
    empty and records the source's sha256 and the measured accuracy."""
    obs, resets = sandbox_obs
    cfg = tiny_cfg(embed=64, d_head=16, d_ff=64, memory_slots=32)
    p = policy_of(cfg)
    meta = gtrxl.model_metadata(p, obs_spec_hash="h", action_table_hash="t", kind="protagonist",
                                grid="l2rpn_case14_sandbox", model_id="q-test")
    src = gtrxl.export_onnx(p, tmp_path / "m.onnx", meta)
    card = gtrxl.write_card(src, metadata=meta, policy=p, data={}, settings={}, steps=1, epochs=1, wall_time_s=1.0,
                            evaluation={"test_adversary_none": {"steps_mean": 123.0}})
    obs_file = tmp_path / "obs.f32"
    obs[:120].astype("<f4").tofile(obs_file)
    quantize.main(["--model", str(src), "--obs", str(obs_file), "--obs-resets", "0,50", "--timing-runs", "40",
                   "--timing-blocks", "2", "--timing-sessions", "1", "--per-channel", "0", "--reduce-range", "0"])
    out = tmp_path / "m.int8.onnx"
    got = ort.InferenceSession(str(out), providers=["CPUExecutionProvider"]).get_modelmeta().custom_metadata_map
    for k, v in meta.items():
        assert got[k] == str(v), k
    assert "gridsentry.quantization" in got
    c = json.loads((tmp_path / "m.int8.json").read_text())
    src_card = json.loads(card.read_text())
    assert c["evaluation"] == {} and c["source_evaluation"]["test_adversary_none"] == {"steps_mean": 123.0}
    assert c["model_id"] == src_card["model_id"] and c["architecture"] == src_card["architecture"]
    assert c["onnx"]["file"] == "m.int8.onnx" and c["onnx"]["metadata"]["gridsentry.model_id"] == "q-test"
    q = c["quantization"]
    assert q["source"]["sha256"] == quantize.sha256(src) and q["source"]["file"] == "m.onnx"
    assert q["observations"]["steps"] == 120 and set(q["accuracy"]) == {"episodes", "continuous"}
    assert q["settings"]["float32_layers"] in ([], ["embed"], ["embed", "head"])
    assert len(q["choice"]["candidates"]) == 3
    for a in q["accuracy"].values():
        assert 0 < a["max_abs_logit_diff"] < 0.5 and 0 <= a["argmax_agreement_all_actions"] <= 1
    assert q["timing"]["float32"]["runs"] == 40 and q["timing"]["int8"]["median_us"] > 0
