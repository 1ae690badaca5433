"""Choose a training run's checkpoint on held-out episodes, by a criterion fixed before looking.

    .venv/bin/python tools/train/select_checkpoint.py --run-dir runs/adv_tppo_planner_ft \\
        --dataset /tmp/gen/rte_case14_realistic --split validation \\
        --adversaries none,random,models/adversary_test.onnx --targets 787,85,60

Every `checkpoint-epochN.pt` of the run (written with `--keep-checkpoints true`) is exported as
the training script would at epoch N (`ppo_gtrxl.train` with the checkpoint's own settings,
`--resume` it and `--epochs N`, in `<run-dir>/select/epochN/`, so the run's own checkpoint and
metrics are untouched), then evaluated alone by `gridsentry eval --json` (argmax, no guard) on
the first `--episodes` episodes of `--split`, seed `--seed`, against each adversary. The score of
a checkpoint is the sum over the adversaries of steps survived / target (`--criterion sum`), or
first the number of targets met and then that sum (`--criterion targets`); the best is reported.
`--baseline MODEL.onnx` adds that model's row (e.g. the run's `--init-from`) for comparison.
Writes `<run-dir>/select/selection.json` (every row with its commands) and prints a table.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import pathlib
import re
import shutil
import sys

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
import train_common as common  # noqa: E402
import ppo_gtrxl  # noqa: E402


def checkpoints(run_dir: pathlib.Path) -> list[tuple[int, pathlib.Path]]:
    found = []
    for p in run_dir.glob("checkpoint-epoch*.pt"):
        m = re.fullmatch(r"checkpoint-epoch(\d+)\.pt", p.name)
        if m:
            found.append((int(m.group(1)), p))
    return sorted(found)


def export(ck_path: pathlib.Path, epoch: int, out_dir: pathlib.Path, dataset_command: str = "") -> pathlib.Path:
    """The checkpoint exported by its own training settings, resumed at its epoch (no training);
    `dataset_command` stands in for a run's that did not record one."""
    saved = dict(common.load_checkpoint(ck_path)["args"])
    if dataset_command and not saved.get("dataset_command"):
        saved["dataset_command"] = dataset_command
    fields = {f.name for f in dataclasses.fields(ppo_gtrxl.Args)}
    unknown = sorted(set(saved) - fields)
    if unknown or "chunk_len" not in saved:
        raise SystemExit(f"{ck_path}: settings {unknown} are not ppo_gtrxl.py's (a checkpoint of another script?)")
    out_dir.mkdir(parents=True, exist_ok=True)
    local = out_dir / "checkpoint.pt"
    shutil.copyfile(ck_path, local)
    args = ppo_gtrxl.Args(**{**saved, "run_dir": str(out_dir), "resume": str(local), "epochs": epoch,
                             "total_steps": 0, "max_wall_s": 0.0, "out": str(out_dir / "model.onnx"),
                             "eval_split": "", "eval_chronics": (), "progress": False, "tensorboard": False,
                             "keep_checkpoints": False, "workers": 0, "fault_drill": ()})
    result = ppo_gtrxl.train(args)
    return pathlib.Path(result["onnx"])


def evaluate(model: pathlib.Path, a) -> dict:
    row = {"model": str(model), "cells": {}}
    score, met = 0.0, 0
    for adv, target in zip(a.adversaries, a.targets):
        r = common.cli_eval(model, a.dataset, adversary=adv, split=a.split, episodes=a.episodes, seed=a.seed,
                            length=a.length)
        if "error" in r:
            raise SystemExit(f"{r['command']}: {r['error']}")
        row["cells"][adv] = {"command": r["command"], "steps_mean": r["steps_mean"], "steps_std": r["steps_std"],
                             "n_episodes": r["n_episodes"]}
        score += r["steps_mean"] / target
        met += r["steps_mean"] >= target
    row["score"] = score
    row["targets_met"] = met
    return row


def rank(row: dict, criterion: str):
    return (row["targets_met"], row["score"]) if criterion == "targets" else (row["score"],)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--run-dir", required=True)
    ap.add_argument("--dataset", required=True)
    ap.add_argument("--split", default="validation")
    ap.add_argument("--episodes", type=int, default=30)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--length", type=int, default=864)
    ap.add_argument("--adversaries", default="none,random,models/adversary_test.onnx")
    ap.add_argument("--targets", default="787,85,60", help="steps per adversary the criterion divides by")
    ap.add_argument("--criterion", choices=("sum", "targets"), default="sum",
                    help="sum: Σ steps / target; targets: the number of targets met, then that sum")
    ap.add_argument("--baseline", default="", help="a model evaluated the same way, for comparison")
    ap.add_argument("--dataset-command", default="",
                    help="the command that generates the run's dataset, when its checkpoints do not record one")
    ap.add_argument("--every", type=int, default=1, help="only checkpoints whose epoch is a multiple of this")
    a = ap.parse_args(argv)
    if a.split == "test":
        raise SystemExit("--split test: choose on held-out episodes that are not the ones reported")
    a.adversaries = [x for x in a.adversaries.split(",") if x]
    a.targets = [float(x) for x in a.targets.split(",") if x]
    if len(a.adversaries) != len(a.targets) or not a.adversaries:
        raise SystemExit("--adversaries and --targets need the same, non-zero, number of entries")
    if any(t <= 0 for t in a.targets):
        raise SystemExit("--targets must be positive")
    run_dir = pathlib.Path(a.run_dir)
    found = [(e, p) for e, p in checkpoints(run_dir) if e % a.every == 0]
    if not found:
        raise SystemExit(f"{run_dir}: no checkpoint-epochN.pt (train with --keep-checkpoints true)")
    rows = []
    if a.baseline:
        rows.append({"epoch": None, **evaluate(pathlib.Path(a.baseline), a)})
    for epoch, ck in found:
        model = export(ck, epoch, run_dir / "select" / f"epoch{epoch}", a.dataset_command)
        rows.append({"epoch": epoch, **evaluate(model, a)})
        print(f"epoch {epoch}: " + ", ".join(f"{k} {v['steps_mean']:.1f}" for k, v in rows[-1]["cells"].items())
              + f"; targets met {rows[-1]['targets_met']}, score {rows[-1]['score']:.3f}", flush=True)
    best = max((r for r in rows if r["epoch"] is not None), key=lambda r: rank(r, a.criterion))
    over = ", ".join(f"{adv} ({t:g})" for adv, t in zip(a.adversaries, a.targets))
    summary = {"criterion": ("targets met, then " if a.criterion == "targets" else "")
               + "sum of steps survived / target over " + over,
        "split": a.split, "episodes": a.episodes, "seed": a.seed, "best_epoch": best["epoch"],
        "best_model": best["model"], "rows": rows}
    out = run_dir / "select" / "selection.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(summary, indent=1) + "\n")
    print("| epoch | " + " | ".join(a.adversaries) + " | targets met | score |")
    print("|---|" + "---|" * (len(a.adversaries) + 2))
    for r in rows:
        name = "baseline" if r["epoch"] is None else str(r["epoch"])
        print(f"| {name} | " + " | ".join(f"{r['cells'][adv]['steps_mean']:.1f}" for adv in a.adversaries)
              + f" | {r['targets_met']} | {r['score']:.3f} |")
    print(f"best: epoch {best['epoch']} ({best['model']}); {out}")


if __name__ == "__main__":
    main()
