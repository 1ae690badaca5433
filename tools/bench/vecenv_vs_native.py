#!/usr/bin/env python3
"""The Python vector env against the native Rust loop, per env step (issue 3: "the Python vector
env within 2x of the native Rust loop per step").

* native: `gridsentry episode --dataset DIR --chronic C --max-steps T` (do-nothing), the env.step
  time its summary line reports (the fastest of --runs processes);
* Python: `gridsentry.VecEnv({"dataset": DIR}, n)` stepped with table id 0 (do-nothing) for every
  env, T steps, `time.perf_counter` around the step loop only (reset before, not timed; T is below
  the chronic length, so no auto-reset happens inside the loop), the fastest of --runs loops;
  env steps/s = n * T / time.
* with `--threads K1,K2,...`: the same VecEnv loop with `VecEnv(..., threads=K)` for each K, and
  its speed-up over one thread (throughput of the whole VecEnv, not per step on one core).

    .venv/bin/python tools/bench/vecenv_vs_native.py [--dataset data/l2rpn_case14_sandbox]
        [--chronic 0000] [--steps 500] [--envs 8] [--runs 5] [--threads 2,4]
        [--bin target/release/gridsentry]
"""
from __future__ import annotations

import argparse
import pathlib
import subprocess
import sys
import time

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tools/bench"))
from env_vs_grid2op import DEFAULT_BIN, INPROC  # noqa: E402  (the summary-line timer regex)


def native(binary, dataset, chronic, steps, runs):
    best = None
    for _ in range(runs):
        cmd = [str(binary), "episode", "--dataset", str(dataset), "--chronic", chronic, "--max-steps", str(steps)]
        run = subprocess.run(cmd, capture_output=True, text=True)
        if run.returncode != 0:
            raise SystemExit(f"{' '.join(cmd)} failed:\n{run.stderr.strip()}")
        out = run.stdout
        m = INPROC.search(out)
        if not m:
            raise SystemExit(f"unexpected `gridsentry episode` output: {out!r}")
        rate = int(m.group(2)) / (float(m.group(1)) / 1e3)
        best = rate if best is None else max(best, rate)
    return best


def python_vec(dataset, steps, envs, runs, threads=1):
    import gridsentry

    venv = gridsentry.VecEnv({"dataset": str(dataset)}, envs, threads=threads)
    actions = np.zeros(envs, dtype=np.int64)
    best = None
    for _ in range(runs):
        venv.reset()
        t = time.perf_counter()
        for _ in range(steps):
            _, _, dones, _ = venv.step(actions)
        dt = time.perf_counter() - t
        if dones.any():
            raise SystemExit("an env ended inside the timed loop: lower --steps")
        rate = envs * steps / dt
        best = rate if best is None else max(best, rate)
    return best


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dataset", default="data/l2rpn_case14_sandbox")
    ap.add_argument("--chronic", default="0000")
    ap.add_argument("--steps", type=int, default=500)
    ap.add_argument("--envs", type=int, default=8)
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--threads", default="", help="comma-separated VecEnv thread counts to compare with 1")
    ap.add_argument("--bin", default=str(DEFAULT_BIN))
    a = ap.parse_args()
    dataset = ROOT / a.dataset
    n = native(a.bin, dataset, a.chronic, a.steps, a.runs)
    p = python_vec(dataset, a.steps, a.envs, a.runs)
    print(f"{a.dataset}, do-nothing, {a.steps} steps: native {n:,.0f} steps/s; "
          f"VecEnv x{a.envs} {p:,.0f} env-steps/s; native / VecEnv = {n / p:.2f}x per step")
    for k in (int(t) for t in a.threads.split(",") if t.strip()):
        q = python_vec(dataset, a.steps, a.envs, a.runs, threads=k)
        print(f"  VecEnv x{a.envs}, threads={k}: {q:,.0f} env-steps/s, {q / p:.2f}x one thread")


if __name__ == "__main__":
    main()
