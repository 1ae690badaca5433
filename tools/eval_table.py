"""The paper's Table 1/2 on our simulator: every agent row × every attack column, each cell from
`gridsentry eval --json` (the daemon's own decision code) on the same held-out episodes and seeds.

    .venv/bin/python tools/eval_table.py [--dataset DIR] [--episodes 30] [--seed 0] [--out runs/eval_table]
    .venv/bin/python tools/eval_table.py --episodes 1 --only DoNothing --random-seeds 0 --out runs/smoke

Writes OUT/table.json (every cell with its per-episode figures), OUT/table.md (steps survived and
reward, mean ± std) and OUT/steps.png (a bar chart). Rows whose model file is missing are skipped
and listed; the paper's published numbers are printed beside ours as reference rows, marked so.
Replacing a committed table (docs/results/...) needs --force; a progress bar (cells done, ETA)
goes to stderr when it is a terminal.
"""
from __future__ import annotations

import argparse
import json
import pathlib
import subprocess
import sys
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tools"))

import outputs  # noqa: E402
BIN = ROOT / "target/release/gridsentry"

# The guarded rows' flags: the guard without the planner (config/guard.toml), as they were measured.
GUARD = ["--guard", "--config", "config/guard.toml"]
ROWS = [
    ("DoNothing", "do-nothing", []),
    ("Reconnect-only", "reconnect", []),
    ("Greedy expert", "greedy", []),
    ("PPO", "models/ppo.onnx", []),
    ("TPPO", "models/tppo.onnx", []),
    ("Adv-PPO", "models/adv_ppo.onnx", []),
    ("Adv-TPPO", "models/adv_tppo.onnx", []),
    # Ablation on pre-training (paper §4.3): the same adversarial training from random weights.
    ("Adv-PPO (no pre-training)", "models/ablation/adv_ppo_scratch.onnx", []),
    ("Adv-TPPO (no pre-training)", "models/ablation/adv_tppo_scratch.onnx", []),
    ("Adv-TPPO (guarded)", "models/adv_tppo.onnx", GUARD),
    # Ablation: the guard ranking by max rho alone (no attack exposure, no N-1 check).
    ("Adv-TPPO (guarded, rho only)", "models/adv_tppo.onnx",
     ["--guard", "--config", "config/ablation_guard_rho_only.toml"]),
    # The int8 deployment variant (tools/train/quantize.py) of the same network.
    ("Adv-TPPO int8", "models/adv_tppo.int8.onnx", []),
    ("Adv-TPPO int8 (guarded)", "models/adv_tppo.int8.onnx", GUARD),
    # Adv-TPPO distilled into a narrower GTrXL (tools/train/distill_gtrxl.py; 2.4x fewer weights).
    ("Adv-TPPO small (distilled)", "models/adv_tppo_small.onnx", []),
    ("Adv-TPPO small (guarded)", "models/adv_tppo_small.onnx", GUARD),
    ("Adv-TPPO small int8", "models/adv_tppo_small.int8.onnx", []),
    ("Adv-TPPO small int8 (guarded)", "models/adv_tppo_small.int8.onnx", GUARD),
    # adv_tppo_small's GTrXL taught the guarded daemon's decisions (DAgger), then fine-tuned by
    # adversarial PPO (models/README.md): the learned policy alone.
    ("Adv-TPPO small from the planner", "models/adv_tppo_planner.onnx", []),
    ("Adv-TPPO small from the planner + Adv-PPO", "models/adv_tppo_planner_ft.onnx", []),
    # The daemon's default: the same model, the guard with its planner (bounded by simulations).
    ("Adv-TPPO small int8 (guarded, planner)", "models/adv_tppo_small.int8.onnx",
     ["--guard", "--config", "config/planner.toml"]),
]
COLUMNS = [("no attack", "none"), ("random", "random"), ("learned", "models/adversary_test.onnx"),
           # A fresh adversary trained against the daemon's default (the planner-guarded row), black-box.
           ("adaptive", "models/adversary_adaptive.onnx")]
# Seed paper, Table 1: steps survived of 864 (no / random / learned attack). Not run here.
PAPER = [
    ("PPO (paper)", [619, 45, 21]),
    ("KAIST (paper)", [828, 147, 49]),
    ("Adv-TPPO (paper)", [787, 85, 153]),
]


def run_cell(dataset, agent, extra, adversary, episodes, seed, split="test", length=None):
    cmd = [str(BIN), "eval", "--agent", agent, *extra, "--adversary", adversary, "--dataset", str(dataset),
           "--split", split, "--episodes", str(episodes), "--seed", str(seed), "--json",
           *(["--length", str(length)] if length else [])]
    out = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    if out.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed:\n{out.stderr}")
    return json.loads(out.stdout.strip().splitlines()[-1]), cmd


def run_cell_timed(dataset, agent, extra, adversary, episodes, seed):
    """run_cell with its own wall time (a Ray task's, when the cells are spread over a cluster)."""
    t0 = time.time()
    r, cmd = run_cell(dataset, agent, extra, adversary, episodes, seed)
    return r, cmd, time.time() - t0


def run_cells(calls: list[tuple], ray_address: str | None) -> list:
    """run_cell_timed(*call) for each call, in order: here one after the other (lazily, as the
    caller reads them), or with --ray-address spread over the Ray cluster's CPUs
    (tools/train/ray_rollout.map_calls)."""
    if ray_address is None:
        return (run_cell_timed(*c) for c in calls)
    sys.path.insert(0, str(ROOT / "tools/train"))
    import ray_rollout

    return ray_rollout.map_calls(run_cell_timed, calls, ray_address, code_paths=[ROOT / "tools"])


def pooled(runs: list[dict]) -> dict:
    """One cell from the `gridsentry eval` runs of several attack seeds: their episodes pooled,
    mean ± std over all of them, each seed's own means kept."""
    import statistics

    res = dict(runs[0])
    episodes = [e for r in runs for e in r["episodes"]]
    steps = [e["steps"] for e in episodes]
    rewards = [e["reward"] for e in episodes]
    res["episodes"] = episodes
    res["steps_mean"], res["steps_std"] = statistics.fmean(steps), statistics.pstdev(steps)
    res["reward_mean"], res["reward_std"] = statistics.fmean(rewards), statistics.pstdev(rewards)
    if len(runs) > 1:
        res["commands"] = [r["command"] for r in runs]
        res["per_seed"] = [{"seed": r["seed"], "steps_mean": r["steps_mean"], "reward_mean": r["reward_mean"]}
                           for r in runs]
    return res


def add_rerun_arguments(ap, table_file: str, kept_if: str, ray_nodes_need: str):
    """`--only`, `--columns` and `--ray-address`, the same for both tables: the cells not re-run
    are kept from OUT/`table_file` (made with the settings `kept_if`)."""
    ap.add_argument("--only", default="", help="comma-separated row names to re-run; the other rows are "
                    f"kept from OUT/{table_file} ({kept_if})")
    ap.add_argument("--columns", default="", help="comma-separated columns to re-run (e.g. learned, after "
                    f"retraining adversary_test); the other cells are kept from OUT/{table_file}")
    ap.add_argument("--ray-address", default=None, help="spread the cells over Ray workers: \"\" = a local "
                    "instance on 127.0.0.1 (one worker per core), HOST:PORT = that cluster (each node needs the "
                    f"repository and {ray_nodes_need} at the same path); default: one after the other here")


def column_names(text: str, columns) -> set[str]:
    """`--columns`' comma-separated names, each one of `columns` (the table's `COLUMNS`)."""
    names = {c.strip() for c in text.split(",") if c.strip()}
    if names - {c for c, _ in columns}:
        raise SystemExit(f"--columns: no column named {sorted(names - {c for c, _ in columns})}")
    return names


def kept_cell(kept: dict, row: str, column: str):
    """The cell of the kept table's `row` in a column `--columns` does not re-run."""
    if column not in kept.get(row, {}).get("cells", {}):
        raise SystemExit(f"--columns: row {row!r} has no {column!r} cell to keep; run it too")
    return kept[row]["cells"][column]


def row_names(text: str, names: list[str]) -> set[str]:
    """`--only`'s comma-separated row names; a name that itself holds a comma ("Adv-TPPO
    (guarded, rho only)") is matched whole: pieces are joined back while they make a known
    name's prefix. Unknown names are kept as given, for the caller to report."""
    pieces = [p.strip() for p in text.split(",")]
    found, i = set(), 0
    while i < len(pieces):
        name, j = pieces[i], i + 1
        while name not in names and j < len(pieces) and \
                any(n.startswith(name + ", ") for n in names):
            name, j = name + ", " + pieces[j], j + 1
        if name not in names:
            name, j = pieces[i], i + 1
        if name:
            found.add(name)
        i = j
    return found


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dataset", default="data/rte_case14_realistic", help="grid2op dataset folder")
    ap.add_argument("--episodes", type=int, default=30, help="test-split episodes per cell")
    ap.add_argument("--seed", type=int, default=0, help="seed of the no-attack and learned columns")
    ap.add_argument("--out", default="runs/eval_table",
                    help="folder for table.json, table.md, steps.png (default git-ignored)")
    ap.add_argument("--force", action="store_true", help="allow replacing files git tracks (a committed table)")
    ap.add_argument("--quiet", action="store_true", help="no progress bar")
    ap.add_argument("--label", default=None, help="dataset name shown in the table and chart")
    ap.add_argument("--random-seeds", default="0,100,200,300,400",
                    help="attack seeds of the random column, pooled (one draw of attack sequences is noisy)")
    add_rerun_arguments(ap, "table.json", "same dataset, episodes and seed", "target/release/gridsentry")
    args = ap.parse_args()
    label = args.label or args.dataset
    if not BIN.exists():
        raise SystemExit(f"{BIN} missing: cargo build --release")
    out = ROOT / args.out
    outputs.check_writable([out / "table.json", out / "table.md", out / "steps.png"], args.force)
    out.mkdir(parents=True, exist_ok=True)
    random_seeds = [int(x) for x in args.random_seeds.split(",") if x.strip()] or [args.seed]
    table = {"dataset": args.dataset, "episodes_requested": args.episodes, "seed": args.seed,
             "random_seeds": random_seeds, "rows": [], "skipped": []}
    only = row_names(args.only, [name for name, _, _ in ROWS])
    columns = column_names(args.columns, COLUMNS)
    kept = {}
    if only or columns:
        unknown = only - {name for name, _, _ in ROWS}
        if unknown:
            raise SystemExit(f"--only: no row named {sorted(unknown)}")
        if (out / "table.json").exists():
            old = json.loads((out / "table.json").read_text())
            if (old["dataset"], old["episodes_requested"], old["seed"], old.get("random_seeds")) != \
                    (args.dataset, args.episodes, args.seed, random_seeds):
                raise SystemExit(f"--only: {out / 'table.json'} was made with other settings; run the whole table")
            kept = {r["row"]: r for r in old["rows"]}
        elif columns:
            raise SystemExit(f"--columns: {out / 'table.json'} missing: the other cells of a row come from it")
        else:
            print(f"note: no {out / 'table.json'} yet: the table holds the --only rows alone", file=sys.stderr)
    from tqdm import tqdm

    todo = sum(len(random_seeds) if adv == "random" else 1
               for name, agent, _ in ROWS if not (only and name not in only)
               if not (agent.endswith(".onnx") and not (ROOT / agent).exists())
               for col, adv in COLUMNS if not (columns and col not in columns)
               if not (adv.endswith(".onnx") and not (ROOT / adv).exists()))
    bar = tqdm(total=todo, desc="eval_table", unit="run", disable=True if args.quiet else None)
    pending = []  # (row name, row, column, its run_cell calls): run after the walk, here or on Ray
    for name, agent, extra in ROWS:
        if only and name not in only:
            if name in kept:
                table["rows"].append(kept[name])
            continue
        if agent.endswith(".onnx") and not (ROOT / agent).exists():
            table["skipped"].append(name)
            continue
        row = {"row": name, "agent": agent, "flags": extra, "cells": {}}
        for col, adversary in COLUMNS:
            if columns and col not in columns:
                row["cells"][col] = kept_cell(kept, name, col)
                continue
            if adversary.endswith(".onnx") and not (ROOT / adversary).exists():
                continue
            seeds = random_seeds if adversary == "random" else [args.seed]
            row["cells"][col] = None  # filled below, in this column order
            pending.append((name, row, col, [(args.dataset, agent, extra, adversary, args.episodes, seed)
                                             for seed in seeds]))
        table["rows"].append(row)
    results = iter(run_cells([c for *_, calls in pending for c in calls], args.ray_address))
    for name, row, col, calls in pending:
        runs, wall = [], 0.0
        for call in calls:
            bar.set_postfix_str(f"{name} / {col}")
            r, cmd, run_s = next(results)
            bar.update(1)
            seed = call[-1]
            r["command"] = " ".join(cmd[1:])
            for e in r["episodes"]:
                e["actions_applied_steps"] = len(e.pop("actions", []))
                e["attack_seed"] = seed
            runs.append(r)
            wall += run_s
        res = pooled(runs)
        res["wall_s"] = wall
        row["cells"][col] = res
        bar.write(f"{name:22s} {col:10s} steps {res['steps_mean']:6.1f} ± {res['steps_std']:6.1f}  "
                  f"reward {res['reward_mean']:6.1f} ± {res['reward_std']:6.1f}  ({len(res['episodes'])} episodes, "
                  f"{res['wall_s']:.0f} s)", file=sys.stdout)
    bar.close()
    (out / "table.json").write_text(json.dumps(table, indent=1))
    n = max((len(r["cells"]["no attack"]["episodes"]) for r in table["rows"] if "no attack" in r["cells"]), default=0)
    lines = [f"Dataset `{label}`, test split, {n} episodes of 864 steps, seed {args.seed}; the random column pools "
             f"{len(random_seeds)} attack seeds ({', '.join(map(str, random_seeds))}: {len(random_seeds) * n} episode "
             "runs); steps survived / reward (Σ per-step [0, 1] score), mean ± std.", "",
             "| agent | " + " | ".join(c for c, _ in COLUMNS) + " |", "|---|" + "---|" * len(COLUMNS)]
    for r in table["rows"]:
        cells = []
        for col, _ in COLUMNS:
            c = r["cells"].get(col)
            cells.append("–" if c is None else
                         f"{c['steps_mean']:.1f} ± {c['steps_std']:.1f} / {c['reward_mean']:.1f} ± {c['reward_std']:.1f}")
        lines.append(f"| {r['row']} | " + " | ".join(cells) + " |")
    for name, steps in PAPER:
        cells = [f"{s} / –" for s in steps] + ["–"] * (len(COLUMNS) - len(steps))  # the paper has no adaptive column
        lines.append(f"| *{name}, reference, not run here* | " + " | ".join(cells) + " |")
    if table["skipped"]:
        lines += ["", "Skipped (model file missing): " + ", ".join(table["skipped"])]
    (out / "table.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        import numpy as np
    except ImportError:
        print("matplotlib missing: no chart", file=sys.stderr)
        return
    fig, ax = plt.subplots(figsize=(11, 4.5))
    rows = table["rows"]
    width = 0.8 / len(COLUMNS)
    x = np.arange(len(rows))
    for k, (col, _) in enumerate(COLUMNS):
        means = [r["cells"].get(col, {}).get("steps_mean", 0) for r in rows]
        stds = [r["cells"].get(col, {}).get("steps_std", 0) for r in rows]
        ax.bar(x + (k - (len(COLUMNS) - 1) / 2) * width, means, width, yerr=stds, capsize=2, label=col)
    ax.set_xticks(x, [r["row"] for r in rows], rotation=20, ha="right")
    ax.set_ylabel("steps survived (of 864)")
    ax.set_ylim(0, 900)
    ax.set_title(f"{label}: test split, {n} episodes, seed {args.seed}")
    ax.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0))
    fig.tight_layout()
    fig.savefig(out / "steps.png", dpi=110)
    print(f"wrote {out / 'table.json'}, {out / 'table.md'}, {out / 'steps.png'}")


if __name__ == "__main__":
    main()
