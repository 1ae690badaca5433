"""Latency of one ONNX policy call in onnxruntime (the daemon's settings: 1 intra-op and 1 inter-op
thread, default graph optimisations), batch 1, random inputs; history models get a full ring
(memory_len = M by default).

    .venv/bin/python tools/bench/onnx_latency.py models/tppo.onnx models/tppo.int8.onnx
    .venv/bin/python tools/bench/onnx_latency.py --runs 2000 --blocks 20 --memory-len 864 A.onnx B.onnx

Prints median, p99 and mean (µs) of `--runs` timed calls per model. The calls are made in
`--blocks` blocks, the models taking turns block by block, so that a busy neighbour on a shared
machine slows all of them alike, and each model's blocks rotate over `--sessions` sessions (two
sessions of the same file can differ by ~2 %: where their weights landed in memory). Compare
models timed in the same invocation.
"""
from __future__ import annotations

import argparse
import time

import numpy as np
import onnxruntime as ort


def session(path: str) -> ort.InferenceSession:
    so = ort.SessionOptions()
    so.intra_op_num_threads = 1
    so.inter_op_num_threads = 1
    return ort.InferenceSession(path, so, providers=["CPUExecutionProvider"])


def random_feeds(sess: ort.InferenceSession, memory_len: int | None, seed: int = 0) -> dict:
    rng = np.random.default_rng(seed)
    shapes = {i.name: i.shape for i in sess.get_inputs()}
    feeds = {"obs": rng.standard_normal((1, shapes["obs"][1])).astype(np.float32)}
    if "memory" in shapes:
        _, layers, slots, dim = shapes["memory"]
        feeds["memory"] = rng.standard_normal((1, layers, slots, dim)).astype(np.float32)
        feeds["memory_len"] = np.array([slots if memory_len is None else memory_len], np.int64)
    return feeds


def time_runs(sess: ort.InferenceSession, feeds: dict, runs: int, warmup: int = 200) -> np.ndarray:
    """Seconds per call, `runs` calls after `warmup` untimed ones."""
    for _ in range(warmup):
        sess.run(None, feeds)
    out = np.empty(runs)
    for i in range(runs):
        t0 = time.perf_counter()
        sess.run(None, feeds)
        out[i] = time.perf_counter() - t0
    return out


def summary(seconds: np.ndarray) -> dict:
    us = seconds * 1e6
    return {"runs": int(us.size), "median_us": float(np.median(us)), "p99_us": float(np.percentile(us, 99)),
            "mean_us": float(us.mean())}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("models", nargs="+")
    ap.add_argument("--runs", type=int, default=2000, help="timed calls per model")
    ap.add_argument("--blocks", type=int, default=20, help="interleaved blocks the calls are made in")
    ap.add_argument("--sessions", type=int, default=3, help="sessions per model, used in turn by its blocks")
    ap.add_argument("--memory-len", type=int, default=None, help="default: M (a full ring)")
    args = ap.parse_args(argv)
    sessions = {p: [session(p) for _ in range(args.sessions)] for p in args.models}
    feeds = {p: random_feeds(ss[0], args.memory_len) for p, ss in sessions.items()}
    times = {p: [] for p in args.models}
    for p, ss in sessions.items():
        for s in ss:
            time_runs(s, feeds[p], 0, warmup=200)
    for b in range(args.blocks):
        n = args.runs // args.blocks + (b < args.runs % args.blocks)
        for p, ss in sessions.items():
            times[p].append(time_runs(ss[b % args.sessions], feeds[p], n, warmup=5))
    print(f"onnxruntime {ort.__version__}, 1 thread, batch 1, {args.runs} runs per model in {args.blocks} "
          f"interleaved blocks over {args.sessions} sessions each, memory_len "
          f"{args.memory_len if args.memory_len is not None else 'M'}")
    for p in args.models:
        s = summary(np.concatenate(times[p]))
        print(f"{p}: median {s['median_us']:.1f} us, p99 {s['p99_us']:.1f} us, mean {s['mean_us']:.1f} us")


if __name__ == "__main__":
    main()
