#!/usr/bin/env python3
"""The Python vector env against the native Rust loop, per env step (the target: the Python
vector env within 2x of the native Rust loop per step).

* native: `gridsentry episode --dataset DIR --chronic C --max-steps T` (do-nothing), the env.step
  time its summary line reports;
* native xN: `examples/native_loop.rs` (built here with `cargo build --release --example
  native_loop` unless --native-loop names a binary): the same N envs as the VecEnv stepped in
  turn with do-nothing, one thread (env i on chronic i mod the number of chronics, as
  `VecEnv.reset(seed=0)` places them; the better of two loops per process, the first warming
  up). Its N environment states miss the caches as the VecEnv's do, so native xN / VecEnv is the
  cost of the bindings alone; with many envs it is well below native / VecEnv;
* Python: `gridsentry.VecEnv({"dataset": DIR}, n)` stepped with table id 0 (do-nothing) for every
  env, T steps, `time.perf_counter` around the step loop only (`reset(seed=0)` before, not timed;
  T is below the chronic length, so no auto-reset happens inside the loop); env steps/s =
  n * T / time;
* with `--threads K1,K2,...`: the same VecEnv loop with `VecEnv(..., threads=K)` for each K, and
  its speed-up over one thread (throughput of the whole VecEnv, not per step on one core).

All of them are measured in --runs rounds, one of each per round in turn, and each figure is the
fastest of its rounds: a slow phase of the shared VM then hits them alike instead of the one that
happened to run during it.

    .venv/bin/python tools/bench/vecenv_vs_native.py [--dataset data/l2rpn_case14_sandbox]
        [--chronic 0000] [--steps 500] [--envs 8] [--runs 5] [--threads 2,4]
        [--bin target/release/gridsentry] [--native-loop target/release/examples/native_loop]
"""
from __future__ import annotations

import argparse
import pathlib
import re
import sys
import time

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tools/bench"))
from env_vs_grid2op import DEFAULT_BIN, INPROC, run_checked  # noqa: E402  (INPROC: the summary-line timer regex)


def native(binary, dataset, chronic, steps):
    out = run_checked([binary, "episode", "--dataset", dataset, "--chronic", chronic, "--max-steps", steps]).stdout
    m = INPROC.search(out)
    if not m:
        raise SystemExit(f"unexpected `gridsentry episode` output: {out!r}")
    return int(m.group(2)) / (float(m.group(1)) / 1e3)


def native_loop_binary(given):
    """The native N-env loop: the binary named, or the example built by cargo now."""
    if given:
        return pathlib.Path(given)
    run_checked(["cargo", "build", "--release", "--quiet", "--example", "native_loop"], cwd=ROOT)
    return ROOT / "target" / "release" / "examples" / "native_loop"


def native_envs(binary, dataset, envs, steps):
    out = run_checked([binary, dataset, envs, steps, 2]).stdout
    m = re.search(r"native_loop: \d+ envs x \d+ steps: (\d+) env-steps/s", out)
    if not m:
        raise SystemExit(f"unexpected native_loop output: {out!r}")
    return float(m.group(1))


def python_vec(venv, steps):
    """One timed loop of `steps` do-nothing steps of every env of `venv`: env-steps/s."""
    envs = venv.num_envs
    actions = np.zeros(envs, dtype=np.int64)
    venv.reset(seed=0)
    t = time.perf_counter()
    for _ in range(steps):
        _, _, dones, _ = venv.step(actions)
    dt = time.perf_counter() - t
    if dones.any():
        raise SystemExit("an env ended inside the timed loop: lower --steps")
    return envs * steps / dt


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dataset", default="data/l2rpn_case14_sandbox")
    ap.add_argument("--chronic", default="0000")
    ap.add_argument("--steps", type=int, default=500)
    ap.add_argument("--envs", type=int, default=8)
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--threads", default="", help="comma-separated VecEnv thread counts to compare with 1")
    ap.add_argument("--bin", default=str(DEFAULT_BIN))
    ap.add_argument("--native-loop", default="", help="native N-env loop binary (default: build "
                    "examples/native_loop.rs with cargo)")
    a = ap.parse_args()
    dataset = ROOT / a.dataset
    loop_bin = native_loop_binary(a.native_loop)
    import gridsentry

    venv = gridsentry.VecEnv({"dataset": str(dataset)}, a.envs)
    threads = [int(t) for t in a.threads.split(",") if t.strip()]
    threaded = {k: gridsentry.VecEnv({"dataset": str(dataset)}, a.envs, threads=k) for k in threads}
    n = nn = p = 0.0
    q = dict.fromkeys(threads, 0.0)
    for _ in range(a.runs):
        n = max(n, native(a.bin, dataset, a.chronic, a.steps))
        nn = max(nn, native_envs(loop_bin, dataset, a.envs, a.steps))
        p = max(p, python_vec(venv, a.steps))
        for k, v in threaded.items():
            q[k] = max(q[k], python_vec(v, a.steps))
    print(f"{a.dataset}, do-nothing, {a.steps} steps: native {n:,.0f} steps/s; native x{a.envs} "
          f"{nn:,.0f} env-steps/s; VecEnv x{a.envs} {p:,.0f} env-steps/s; native / VecEnv = "
          f"{n / p:.2f}x per step; native x{a.envs} / VecEnv = {nn / p:.2f}x")
    for k in threads:
        print(f"  VecEnv x{a.envs}, threads={k}: {q[k]:,.0f} env-steps/s, {q[k] / p:.2f}x one thread")


if __name__ == "__main__":
    main()
