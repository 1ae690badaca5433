"""Rollout throughput of tools/train/ray_rollout.py with 1 and 2 Ray workers, and the learner's
share of wall time in a PPO run on them (benchmark, not a test).

    .venv/bin/python tools/bench/ray_rollout_throughput.py --markdown
    .venv/bin/python tools/bench/ray_rollout_throughput.py --workers 1,2 --envs-per-worker 2 --steps 500 --rounds 3

For each worker count N: a local Ray instance on 127.0.0.1 with N CPUs, N workers of M envs
(the PPO feed-forward policy at the paper's sizes, `--split train`, no adversary), one warm-up
rollout, then `--rounds` rollouts of `--steps` steps per env; reported: env steps gathered per
wall second (median over rounds), each worker's own rate (steps it played / its rollout time,
and / the CPU time of its process: the rate it would have on a core of its own), and the
broadcast + gather cost (the pool's wall time minus the slowest worker's rollout time).
Then `--ppo-epochs` epochs of `tools/train/ppo.py` on the same N workers: the learner's share of
wall time (update seconds / epoch seconds). The projection per added node is
rate(N) = N · r_worker · T / (T + c), with r_worker the measured per-worker rate, T the rollout
time of one worker's share and c the measured broadcast + gather cost.
"""
from __future__ import annotations

import argparse
import csv
import json
import os
import pathlib
import platform
import subprocess
import sys
import tempfile
import time

import numpy as np
import torch

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tools/train"))

import gtrxl  # noqa: E402
import ppo  # noqa: E402
import ray_rollout  # noqa: E402
import train_common as common  # noqa: E402


def measure(workers: int, per: int, steps: int, rounds: int, dataset: str) -> dict:
    args = ppo.Args(dataset=dataset, workers=workers, envs_per_worker=per, num_envs=workers * per)
    probe = common.make_vec_env(args)
    net = gtrxl.NetConfig(obs_size=probe.obs_size, n_actions=probe.n_actions)
    policy = gtrxl.FeedForwardPolicy(net)
    pool = common.rollout_pool(args, net)
    try:
        pool.rollout(policy, steps)  # warm-up: actors started, weights loaded once
        walls, worker_rates, cpu_rates, costs = [], [], [], []
        for _ in range(rounds):
            r = pool.rollout(policy, steps)
            walls.append(r["wall_s"])
            worker_rates += [steps * per / s for s in r["worker_rollout_s"]]
            cpu_rates += [steps * per / s for s in r["worker_cpu_s"]]
            costs.append(r["wall_s"] - max(r["worker_rollout_s"]))
        nodes = len(pool.nodes)
    finally:
        pool.close()
    wall = float(np.median(walls))
    return {"workers": workers, "envs_per_worker": per, "steps_per_env": steps, "rounds": rounds, "nodes": nodes,
            "steps_per_s": workers * per * steps / wall, "wall_s_median": wall,
            "worker_steps_per_s_median": float(np.median(worker_rates)),
            "worker_steps_per_cpu_s_median": float(np.median(cpu_rates)),
            "broadcast_gather_s_median": float(np.median(costs))}


def learner_share(workers: int, per: int, epochs: int, dataset: str) -> dict:
    with tempfile.TemporaryDirectory(prefix="gs-ray-bench-") as d:
        args = ppo.Args(run_dir=d, dataset=dataset, workers=workers, envs_per_worker=per, num_envs=workers * per,
                        epochs=epochs, progress=False, tensorboard=False, eval_split="", checkpoint_every=0)
        ppo.train(args)
        rows = list(csv.DictReader((pathlib.Path(d) / "metrics.csv").open()))
    rows = rows[1:] or rows  # the first epoch also starts the actors
    roll = sum(float(r["time/rollout_s"]) for r in rows)
    upd = sum(float(r["time/update_s"]) for r in rows)
    return {"workers": workers, "epochs_timed": len(rows), "rollout_s": roll, "update_s": upd,
            "learner_share": upd / (roll + upd)}


def projection(res: dict, nodes: list, workers_per_node: int) -> dict:
    """Rollout env steps/s projected for clusters of `nodes` nodes of `workers_per_node` workers:
    rate(N) = N·S / (S / r + c0 + c1·N), N workers, S = steps one worker plays per rollout, r the
    measured per-worker steps per CPU second (a worker on a core of its own), c0 + c1·N the
    broadcast + gather cost fitted through the measured worker counts."""
    runs = sorted(res["rollout"], key=lambda r: r["workers"])
    first, last = runs[0], runs[-1]
    c1 = ((last["broadcast_gather_s_median"] - first["broadcast_gather_s_median"]) /
          (last["workers"] - first["workers"])) if last["workers"] != first["workers"] else 0.0
    c1 = max(c1, 0.0)
    c0 = max(first["broadcast_gather_s_median"] - c1 * first["workers"], 0.0)
    r = first["worker_steps_per_cpu_s_median"]
    s = first["envs_per_worker"] * first["steps_per_env"]
    rows = []
    for k in nodes:
        n = k * workers_per_node
        rate = n * s / (s / r + c0 + c1 * n)
        rows.append({"nodes": k, "workers": n, "steps_per_s": rate, "per_node": rate / k,
                     "efficiency": rate / (n * r)})
    return {"per_worker_steps_per_cpu_s": r, "steps_per_worker_rollout": s, "c0_s": c0, "c1_s_per_worker": c1,
            "workers_per_node": workers_per_node, "rows": rows}


def print_projection(p: dict):
    print(f"\nProjection (per-worker rate {p['per_worker_steps_per_cpu_s']:.0f} steps per CPU s, "
          f"{p['steps_per_worker_rollout']} steps per worker rollout, broadcast + gather "
          f"{1000 * p['c0_s']:.1f} ms + {1000 * p['c1_s_per_worker']:.1f} ms per worker, "
          f"{p['workers_per_node']} workers per node):\n")
    print("| nodes | workers | rollout env steps/s | per node | vs N x one worker |")
    print("|---|---|---|---|---|")
    for r in p["rows"]:
        print(f"| {r['nodes']} | {r['workers']} | {r['steps_per_s']:.0f} | {r['per_node']:.0f} | "
              f"{100 * r['efficiency']:.0f} % |")


def git(*a) -> str:
    return subprocess.run(["git", *a], capture_output=True, text=True, cwd=ROOT).stdout.strip()


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--workers", default="1,2")
    ap.add_argument("--envs-per-worker", type=int, default=2)
    ap.add_argument("--steps", type=int, default=500)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--ppo-epochs", type=int, default=3)
    ap.add_argument("--dataset", default="data/rte_case14_realistic")
    ap.add_argument("--markdown", action="store_true")
    ap.add_argument("--json")
    ap.add_argument("--project-nodes", default="1,2,4,8,16", help="cluster sizes of the projection")
    ap.add_argument("--workers-per-node", type=int, default=2)
    ap.add_argument("--project-from", help="print the projection of a saved --json result, measure nothing")
    a = ap.parse_args()
    nodes = [int(x) for x in a.project_nodes.split(",") if x]
    if a.project_from:
        print_projection(projection(json.loads(pathlib.Path(a.project_from).read_text()), nodes, a.workers_per_node))
        return
    torch.set_num_threads(1)
    counts = [int(x) for x in a.workers.split(",") if x]
    modified = git("status", "--porcelain", "--untracked-files=no")
    res = {"commit": git("rev-parse", "--short", "HEAD"), "modified_files": len(modified.splitlines()),
           "cpu": platform.processor() or platform.machine(), "cores": os.cpu_count(),
           "load_avg_at_start": os.getloadavg(), "rollout": [], "ppo": []}
    for n in counts:
        res["rollout"].append(measure(n, a.envs_per_worker, a.steps, a.rounds, a.dataset))
    for n in counts if a.ppo_epochs else []:
        res["ppo"].append(learner_share(n, a.envs_per_worker, a.ppo_epochs, a.dataset))
    res["load_avg_at_end"] = os.getloadavg()
    base = res["rollout"][0]
    for r in res["rollout"]:
        r["speedup_vs_first"] = r["steps_per_s"] / base["steps_per_s"]
    res["projection"] = projection(res, nodes, a.workers_per_node)
    if a.json:
        pathlib.Path(a.json).write_text(json.dumps(res, indent=2))
    if a.markdown:
        print(f"commit {res['commit']} ({res['modified_files']} tracked files modified), {res['cores']} cores, "
              f"load average {res['load_avg_at_start'][0]:.1f} at start, {res['load_avg_at_end'][0]:.1f} at end\n")
        print("| workers x envs | nodes | env steps/s (median) | speed-up | per-worker steps/s | per-worker steps "
              "per CPU s | broadcast + gather per rollout |")
        print("|---|---|---|---|---|---|---|")
        for r in res["rollout"]:
            print(f"| {r['workers']} x {r['envs_per_worker']} | {r['nodes']} | {r['steps_per_s']:.0f} | "
                  f"{r['speedup_vs_first']:.2f}x | {r['worker_steps_per_s_median']:.0f} | "
                  f"{r['worker_steps_per_cpu_s_median']:.0f} | "
                  f"{1000 * r['broadcast_gather_s_median']:.1f} ms |")
        if res["ppo"]:
            print("\n| workers | PPO epochs timed | rollout s | update s | learner share of wall time |")
            print("|---|---|---|---|---|")
            for r in res["ppo"]:
                print(f"| {r['workers']} | {r['epochs_timed']} | {r['rollout_s']:.2f} | {r['update_s']:.2f} | "
                      f"{100 * r['learner_share']:.0f} % |")
        print_projection(res["projection"])
    else:
        print(json.dumps(res, indent=2))


if __name__ == "__main__":
    main()
