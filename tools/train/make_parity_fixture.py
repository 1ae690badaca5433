"""The GTrXL ort-path parity fixture for the Rust tests (tests/fixtures/policy/gtrxl_parity.*).

    .venv/bin/python tools/train/make_parity_fixture.py --out runs/parity_fixture
    .venv/bin/python tools/train/make_parity_fixture.py --out tests/fixtures/policy --force
(the second replaces the committed fixture; without --out the files go to runs/parity_fixture)

* gtrxl_parity.onnx: a GTrXL export (gtrxl.py) over the sandbox env (data/l2rpn_case14_sandbox,
  default action table), M = 864, memory_dim 256 (d_head 128), random init with a fixed seed (the
  actor's output layer scaled ×100 so that the logits are O(1), not O(0.01)). The
  residual width is 128 instead of the default 400 (`--embed`, `--d-ff`) so that the file stays
  about 2 MB; every dimension of the ONNX contract (obs, actions, M, D) is the real one.
* gtrxl_parity_obs.f32: N × obs_size raw little-endian float32 observations, recorded from real
  env rollouts (do-nothing, and random legal actions with some probability) over several
  episodes; `resets` lists the first step of each episode (0 included).
* gtrxl_parity.json: onnxruntime's outputs running the ring step by step (append memory_out after
  each step, memory_len = min(count, M), ring cleared at each reset) at every 100th step and the
  last 3 steps. `full_ring` holds the same for the same observations with the ring cleared only
  at step 0: the sandbox's episodes are shorter than M, so this is the part that exercises a
  full ring (memory_len = M, oldest entries dropped).
* gtrxl_parity.int8.onnx: the same model through `train_common.quantize_file` (what
  tools/train/quantize.py runs) with the settings it chose for models/*.int8.onnx (dynamic int8, QInt8 weights per tensor, no
  reduce_range, the observation embedding and the head float32); its onnxruntime outputs, run
  the same way on its own ring, are the JSON's `int8` section (`checkpoints` and
  `full_ring.checkpoints`), with how far they are from the float32 model's. Integer kernels
  differ by CPU, so those values are the generating machine's: `--int8-reference OUT.json`
  writes onnxruntime's outputs on the machine at hand, which tests/policy_gtrxl.rs compares the
  Rust ort path with.
tools/tests/test_gtrxl.py re-runs both with onnxruntime and with PyTorch (weights read back from
the ONNX file) and checks them against this JSON, and re-runs the int8 model with onnxruntime;
tests/policy_gtrxl.rs runs both models through the Rust ort path.
"""
from __future__ import annotations

import argparse
import json
import pathlib
import sys

import numpy as np
import torch

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
import gtrxl  # noqa: E402
import train_common as common  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tools"))
import outputs  # noqa: E402
OUT = ROOT / "tests/fixtures/policy"
SEED = 20261213
INT8 = {"per_channel": False, "reduce_range": False, "float32_layers": "embed+head"}  # as models/*.int8.onnx


def record_observations(env, n_steps: int, seed: int):
    """Observations the policy acts on, episode after episode (chronics cycled), with the first
    step of each episode. Per episode, each step is a random legal action with probability p."""
    rng = np.random.default_rng(seed)
    probs = [0.0, 0.2, 0.02, 0.05, 0.1]
    obs, resets, episodes = [], [], []
    k = 0
    while len(obs) < n_steps:
        p = probs[k % len(probs)]
        o = env.reset(chronic=k % len(env.chronics))
        resets.append(len(obs))
        start = len(obs)
        while len(obs) < n_steps:
            obs.append(np.asarray(o, np.float32).copy())
            mask = env.action_mask()
            a = int(rng.choice(np.flatnonzero(mask))) if rng.random() < p else 0
            o, _, done, info = env.step(a)
            if done:
                break
        episodes.append({"chronic": env.chronic, "first_step": start, "steps": len(obs) - start, "p_random": p})
        k += 1
    return np.stack(obs), resets, episodes


def run_onnx(sess, obs: np.ndarray, resets, slots: int, dim: int, checkpoints):
    """Step by step with the ring; outputs at the checkpoint steps."""
    memory = np.zeros((1, 1, slots, dim), np.float32)
    mlen = 0
    out = []
    reset_set = set(resets)
    for t in range(len(obs)):
        if t in reset_set:
            mlen = 0
        logits, value, mem_out = sess.run(
            ["logits", "value", "memory_out"],
            {"obs": obs[t : t + 1], "memory": memory, "memory_len": np.array([mlen], np.int64)},
        )
        if t in checkpoints:
            out.append({
                "step": t,
                "memory_len": mlen,
                "logits": logits[0].tolist(),
                "value": float(value[0]),
                "memory_out_first8": mem_out[0, 0, :8].tolist(),
            })
        memory = np.roll(memory, -1, axis=2)
        memory[0, 0, -1] = mem_out[0, 0]
        mlen = min(mlen + 1, slots)
    return out


def int8_reference(out_json: pathlib.Path, fixtures: pathlib.Path = OUT) -> dict:
    """onnxruntime's outputs for the committed int8 model on THIS machine, in the shape of the
    fixture's `int8` section. Integer kernels differ by CPU (on AVX2 without VNNI, MLAS's u8s8
    path saturates 16-bit sums: logits 7e-3 from the float32 model instead of 6e-4 on an
    AVX-512 VNNI Xeon), so the Rust ort path is held to onnxruntime run here, not to the values
    recorded where the fixture was made."""
    import onnxruntime as ort

    fx = json.loads((fixtures / "gtrxl_parity.json").read_text())
    obs = np.fromfile(fixtures / fx["obs_file"], "<f4").reshape(fx["steps"], fx["obs_size"])
    so = ort.SessionOptions()
    so.intra_op_num_threads = 1  # as the daemon (model.intra_threads = 1)
    sess8 = ort.InferenceSession(str(fixtures / fx["int8"]["model"]), so, providers=["CPUExecutionProvider"])
    slots, dim = fx["memory_slots"], fx["memory_dim"]
    steps = {c["step"] for c in fx["int8"]["checkpoints"]}
    ref = {
        "source": f"onnxruntime {ort.__version__}, computed on this machine",
        "model": fx["int8"]["model"],
        "checkpoints": run_onnx(sess8, obs, fx["resets"], slots, dim, steps),
        "full_ring": {"resets": [0], "checkpoints": run_onnx(sess8, obs, [0], slots, dim, steps)},
    }
    out_json.write_text(json.dumps(ref) + "\n")
    return ref


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=1100, help="observations recorded (over several episodes)")
    ap.add_argument("--embed", type=int, default=128, help="residual width of the fixture GTrXL")
    ap.add_argument("--d-ff", type=int, default=128, help="feed-forward width of the fixture GTrXL")
    ap.add_argument("--out", default=str(ROOT / "runs/parity_fixture"),
                    help="folder for the fixture files (the committed one: tests/fixtures/policy, with --force)")
    ap.add_argument("--force", action="store_true", help="allow replacing files git tracks")
    ap.add_argument("--int8-reference", metavar="OUT.json",
                    help="only write onnxruntime's outputs for the committed int8 fixture model on this machine")
    args = ap.parse_args(argv)
    if args.int8_reference:
        int8_reference(pathlib.Path(args.int8_reference))
        return

    import gridsentry
    import onnxruntime as ort

    torch.set_num_threads(1)
    out = pathlib.Path(args.out)
    outputs.check_writable([out / n for n in ("gtrxl_parity.onnx", "gtrxl_parity_obs.f32", "gtrxl_parity.json",
                                              "gtrxl_parity.int8.onnx")], args.force)
    out.mkdir(parents=True, exist_ok=True)
    env = gridsentry.Env({"dataset": str(ROOT / "data/l2rpn_case14_sandbox")})
    torch.manual_seed(SEED)
    cfg = gtrxl.NetConfig(obs_size=env.obs_size, n_actions=env.n_actions, embed=args.embed, d_ff=args.d_ff)
    policy = gtrxl.GTrXLPolicy(cfg).eval()
    with torch.no_grad():  # actor output std 1 instead of 0.01, so that the logits are O(1)
        policy.head.actor_out.weight.mul_(100.0)
    meta = gtrxl.model_metadata(policy, obs_spec_hash=env.obs_spec_hash, action_table_hash=env.action_table_hash,
                                kind="protagonist", grid="l2rpn_case14_sandbox", model_id="gtrxl-parity-random-init")
    onnx_path = gtrxl.export_onnx(policy, out / "gtrxl_parity.onnx", meta)

    obs, resets, episodes = record_observations(env, args.steps, SEED)
    obs_file = out / "gtrxl_parity_obs.f32"
    obs.astype("<f4").tofile(obs_file)
    n = len(obs)
    checkpoints = sorted(set(range(0, n, 100)) | {n - 3, n - 2, n - 1})
    sess = ort.InferenceSession(str(onnx_path), providers=["CPUExecutionProvider"])
    fixture = {
        "source": f"onnxruntime {ort.__version__} + torch {torch.__version__}",
        "model": onnx_path.name,
        "obs_size": cfg.obs_size,
        "n_actions": cfg.n_actions,
        "memory_layers": 1,
        "memory_slots": cfg.memory_slots,
        "memory_dim": cfg.memory_dim,
        "obs_spec_hash": env.obs_spec_hash,
        "action_table_hash": env.action_table_hash,
        "steps": n,
        "obs_file": obs_file.name,
        "obs_layout": "raw little-endian float32, row-major [steps, obs_size]",
        "resets": resets,
        "ring_rule": ("before step t: if t is in resets, memory_len = 0; run the model on obs[t] with memory "
                      "[1,1,M,D] (chronological, newest last) and memory_len; then shift the ring one slot to the "
                      "left, write memory_out into the last slot, memory_len = min(memory_len + 1, M)"),
        "checkpoints": run_onnx(sess, obs, resets, cfg.memory_slots, cfg.memory_dim, set(checkpoints)),
        "full_ring": {
            "resets": [0],
            "note": "same observations, ring cleared only at step 0, so it is full (memory_len = M) from step M on",
            "checkpoints": run_onnx(sess, obs, [0], cfg.memory_slots, cfg.memory_dim, set(checkpoints)),
        },
        "episodes": episodes,
        "net": cfg.to_dict(),
        "seed": SEED,
        "tolerance": "PyTorch and onnxruntime agree to 1e-5 (tools/tests/test_gtrxl.py)",
    }
    int8_path = out / "gtrxl_parity.int8.onnx"
    settings = common.quantize_file(onnx_path, int8_path, **INT8)
    sess8 = ort.InferenceSession(str(int8_path), providers=["CPUExecutionProvider"])
    int8 = {
        "model": int8_path.name,
        "quantization": settings,
        "note": "dynamic int8 of gtrxl_parity.onnx, run on its own ring (memory_out of the int8 model appended)",
        "checkpoints": run_onnx(sess8, obs, resets, cfg.memory_slots, cfg.memory_dim, set(checkpoints)),
        "full_ring": {"resets": [0], "checkpoints": run_onnx(sess8, obs, [0], cfg.memory_slots, cfg.memory_dim, set(checkpoints))},
    }
    int8["max_abs_logit_diff_vs_float32"] = max(
        float(np.abs(np.array(a["logits"]) - np.array(b["logits"])).max())
        for blk8, blk in ((int8["checkpoints"], fixture["checkpoints"]),
                          (int8["full_ring"]["checkpoints"], fixture["full_ring"]["checkpoints"]))
        for a, b in zip(blk8, blk))
    int8["tolerance"] = ("these values are this machine's: integer kernels differ by CPU. tests/policy_gtrxl.rs holds the "
                         "Rust ort path to onnxruntime run on the test machine (--int8-reference), to 1e-5")
    fixture["int8"] = int8
    (out / "gtrxl_parity.json").write_text(json.dumps(fixture) + "\n")
    print(f"wrote {onnx_path} ({onnx_path.stat().st_size} B), {int8_path} ({int8_path.stat().st_size} B), "
          f"{obs_file} ({n} steps, resets {resets}); int8 vs float32 max |logit diff| "
          f"{int8['max_abs_logit_diff_vs_float32']:.3g}")


if __name__ == "__main__":
    main()
