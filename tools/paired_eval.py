"""Two agents on the same episode runs, compared pairwise: steps survived, mean ± population std
for each, and their per-run difference (B − A) with its standard error and the count of runs
B survives longer, shorter, or as long.

    .venv/bin/python tools/paired_eval.py --dataset /tmp/gen/rte_case14_realistic \\
        --a models/adv_tppo_planner.onnx --b models/adv_tppo_planner_ft.onnx \\
        --cells none:0 random:0,100,200,300,400 models/adversary_test.onnx:0 [--flags-a "--guard ..."]

Each cell `ADVERSARY:SEED,SEED,...` is one `gridsentry eval --json` per seed and agent, on the
first `--episodes` episodes of `--split`; a run is (seed, episode id). `--flags-a` / `--flags-b`
add flags to one agent's commands (e.g. `--guard --config config/planner.toml`). The simulations
each run used (eval's `simulations.run`) are summed per cell. Prints a markdown table; `--json
FILE` keeps every command and per-run figure.
"""
from __future__ import annotations

import argparse
import json
import math
import pathlib
import shlex
import statistics
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tools"))
import eval_table  # noqa: E402


def parse_cell(text: str) -> tuple[str, list[int]]:
    adversary, sep, seeds = text.rpartition(":")
    if not sep or not adversary:
        raise SystemExit(f"--cells {text!r}: expected ADVERSARY:SEED[,SEED...]")
    try:
        parsed = [int(s) for s in seeds.split(",") if s]
    except ValueError:
        raise SystemExit(f"--cells {text!r}: seeds must be integers") from None
    if not parsed:
        raise SystemExit(f"--cells {text!r}: no seed")
    return adversary, parsed


def run_eval(agent: str, adversary: str, seed: int, a, flags: str) -> dict:
    res, cmd = eval_table.run_cell(a.dataset, agent, shlex.split(flags), adversary, a.episodes, seed,
                                   split=a.split, length=a.length)
    return {"command": shlex.join(["gridsentry", *cmd[1:]]),
            "steps": {e["id"]: e["steps"] for e in res["episodes"]},
            "simulations": (res.get("simulations") or {}).get("run", 0)}


def stats(xs: list[float]) -> tuple[float, float]:
    return statistics.fmean(xs), statistics.pstdev(xs)


def paired_difference(a_steps: list[float], b_steps: list[float]) -> dict:
    """B − A run by run: the mean difference, its standard error (nan for one run) and how many
    runs B survives longer, shorter, or as long."""
    d = [b - x for x, b in zip(a_steps, b_steps)]
    se = statistics.stdev(d) / math.sqrt(len(d)) if len(d) > 1 else float("nan")
    return {"diff": statistics.fmean(d), "diff_se": se, "better": sum(x > 0 for x in d),
            "worse": sum(x < 0 for x in d), "same": sum(x == 0 for x in d)}


def compare(runs_a: list[dict], runs_b: list[dict]) -> dict:
    a_steps, b_steps = [], []
    for ra, rb in zip(runs_a, runs_b):
        if ra["steps"].keys() != rb["steps"].keys():
            raise SystemExit(f"the two agents ran different episodes: {ra['command']} / {rb['command']}")
        for k in ra["steps"]:
            a_steps.append(ra["steps"][k])
            b_steps.append(rb["steps"][k])
    return {"runs": len(a_steps), "a": stats(a_steps), "b": stats(b_steps), **paired_difference(a_steps, b_steps),
            "simulations_a": sum(r["simulations"] for r in runs_a),
            "simulations_b": sum(r["simulations"] for r in runs_b)}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dataset", required=True)
    ap.add_argument("--a", required=True, help="agent A: a model .onnx or do-nothing | reconnect | greedy")
    ap.add_argument("--b", required=True, help="agent B, compared against A")
    ap.add_argument("--cells", nargs="+", default=["none:0", "random:0,100,200,300,400",
                                                   "models/adversary_test.onnx:0"])
    ap.add_argument("--flags-a", default="")
    ap.add_argument("--flags-b", default="")
    ap.add_argument("--split", default="test")
    ap.add_argument("--episodes", type=int, default=30)
    ap.add_argument("--length", type=int, default=864)
    ap.add_argument("--json", default="", help="write every command and per-run figure here")
    a = ap.parse_args(argv)
    if a.episodes < 1 or a.length < 1:
        raise SystemExit("--episodes and --length must be positive")
    if not eval_table.BIN.exists():
        raise SystemExit(f"{eval_table.BIN}: not found (cargo build --release)")
    cells = [parse_cell(c) for c in a.cells]
    report = {"a": a.a, "b": a.b, "flags_a": a.flags_a, "flags_b": a.flags_b, "cells": []}
    simulating = bool((a.flags_a + a.flags_b).strip())
    print(f"| cell | runs | A: {a.a} {a.flags_a} | B: {a.b} {a.flags_b} | B − A (± s.e.) | B longer / shorter / same |"
          + (" simulations A / B |" if simulating else ""))
    print("|---|---:|---:|---:|---:|---:|" + ("---:|" if simulating else ""))
    for adversary, seeds in cells:
        runs_a = [run_eval(a.a, adversary, s, a, a.flags_a) for s in seeds]
        runs_b = [run_eval(a.b, adversary, s, a, a.flags_b) for s in seeds]
        c = compare(runs_a, runs_b)
        report["cells"].append({"adversary": adversary, "seeds": seeds, **c, "runs_a": runs_a, "runs_b": runs_b})
        line = (f"| {adversary}, seeds {','.join(map(str, seeds))} | {c['runs']} | {c['a'][0]:.1f} ± {c['a'][1]:.1f} "
                f"| {c['b'][0]:.1f} ± {c['b'][1]:.1f} | {c['diff']:+.1f} ± {c['diff_se']:.1f} "
                f"| {c['better']} / {c['worse']} / {c['same']} |")
        if simulating:
            line += f" {c['simulations_a']:,} / {c['simulations_b']:,} |"
        print(line, flush=True)
    if a.json:
        pathlib.Path(a.json).write_text(json.dumps(report, indent=1) + "\n")


if __name__ == "__main__":
    sys.exit(main())
