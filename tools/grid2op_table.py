"""Table 1's no-attack and random-attack columns inside real grid2op (1.12.6 + LightSimBackend),
beside the table gridsentry's own `eval` makes (tools/eval_table.py): the same held-out episodes
and seeds, our ONNX policies run by tools/grid2op_agent.py (grid2op's observation through
gridsentry's encoder), the random adversary on the paper's schedule by tools/grid2op_opponent.py.

    .venv/bin/python tools/grid2op_table.py [--dataset /tmp/gen/rte_case14_realistic]
        [--episodes-from docs/results/generated/table.json] [--out runs/grid2op_table]
    .venv/bin/python tools/grid2op_table.py --dataset data/rte_case14_realistic \
        --episodes-from runs/smoke/table.json --only DoNothing --out runs/smoke

Steps survived = env.step calls before the game over (all of them when the episode completes);
reward = the sum over surviving steps of grid2op's L2RPNReward / n_line (the per-step [0, 1]
score of gridsentry's eval). The guarded rows and the greedy expert need gridsentry's simulator
in the loop and are not run here. The learned adversary (models/adversary_test.onnx) runs as a
grid2op opponent (tools/grid2op_opponent.py's LearnedScheduleOpponent: the ONNX model on
gridsentry's encoding of grid2op's observation, the best-scored connected line).

Writes OUT/grid2op_table.json and OUT/grid2op_table.md, and the PPO_SB3 row's figures into a copy
of its model card, OUT/PPO_SB3.json (`--update-card` writes them into models/ppo_sb3/PPO_SB3.json
itself). Replacing a file git tracks (a committed table, the shipped card) needs --force; a
progress bar goes to stderr when it is a terminal.
"""
from __future__ import annotations

import argparse
import json
import pathlib
import statistics
import sys
import time

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tools"))

import grid2op  # noqa: E402
from grid2op.Agent import DoNothingAgent, RecoPowerlineAgent  # noqa: E402
from grid2op.Reward import L2RPNReward  # noqa: E402
from lightsim2grid import LightSimBackend  # noqa: E402

import grid2op_opponent  # noqa: E402
import outputs  # noqa: E402
from eval_table import add_rerun_arguments, column_names, kept_cell, row_names  # noqa: E402  (shared by both tables)
from grid2op_agent import GridsentryAgent  # noqa: E402

ROWS = [
    ("DoNothing", "do-nothing"),
    ("Reconnect-only", "reconnect"),
    ("PPO", "models/ppo.onnx"),
    ("TPPO", "models/tppo.onnx"),
    ("Adv-PPO", "models/adv_ppo.onnx"),
    ("Adv-TPPO", "models/adv_tppo.onnx"),
    ("Adv-TPPO int8", "models/adv_tppo.int8.onnx"),
    # The daemon's default model: Adv-TPPO distilled into a narrower GTrXL (tools/train/distill_gtrxl.py).
    ("Adv-TPPO small (distilled)", "models/adv_tppo_small.onnx"),
    ("Adv-TPPO small int8", "models/adv_tppo_small.int8.onnx"),
    # The planner's decisions distilled into the small GTrXL, then fine-tuned by adversarial PPO.
    ("Adv-TPPO small from the planner", "models/adv_tppo_planner.onnx"),
    ("Adv-TPPO small from the planner + Adv-PPO", "models/adv_tppo_planner_ft.onnx"),
    # Pre-training ablation (models/ablation/): the adversarial runs from random weights.
    ("Adv-PPO (no pre-training)", "models/ablation/adv_ppo_scratch.onnx"),
    ("Adv-TPPO (no pre-training)", "models/ablation/adv_tppo_scratch.onnx"),
    # The paper's RTE baseline, trained by tools/baselines/ppo_sb3.py (grid2op only: no ONNX).
    ("PPO_SB3 (l2rpn-baselines)", "sb3:models/ppo_sb3"),
]
COLUMNS = [("no attack", "none"), ("random", "random"), ("learned", "models/adversary_test.onnx")]
LENGTH = 864


def make_env(dataset: str, adversary: str):
    kwargs = {"backend": LightSimBackend(), "other_rewards": {"l2rpn": L2RPNReward}}
    if adversary == "random":
        kwargs.update(grid2op_opponent.paper_schedule_kwargs())
    elif adversary.endswith(".onnx"):
        kwargs.update(grid2op_opponent.learned_schedule_kwargs(ROOT / adversary, dataset))
    return grid2op.make(dataset, **kwargs)


def make_agent(env, agent: str, dataset: str):
    if agent == "do-nothing":
        return DoNothingAgent(env.action_space)
    if agent == "reconnect":
        return RecoPowerlineAgent(env.action_space)
    if agent.startswith("sb3:"):
        from baselines.ppo_sb3 import load_agent

        return load_agent(env, ROOT / agent[len("sb3:"):])
    return GridsentryAgent(env.action_space, str(ROOT / agent), dataset)


def run_episode(env, agent, chronic_index: int, seed: int) -> dict:
    obs = env.reset(seed=seed, options={"time serie id": chronic_index, "max step": LENGTH})
    agent.reset(obs)
    reward, done, steps, exception = 0.0, False, 0, ""
    n_line = env.n_line
    while not done:
        obs, _, done, info = env.step(agent.act(obs, 0.0, done))
        if info["exception"]:
            exception = "; ".join(str(e) for e in info["exception"])
            break
        steps += 1
        reward += float(info["rewards"]["l2rpn"]) / n_line
    return {"steps": steps, "reward": reward, "game_over": exception}


def run_cell(dataset: str, agent_spec: str, adversary: str, episodes: list, chronics: list) -> dict:
    """One cell: the agent against the adversary on these (id, chronic, start, seed) episodes."""
    env = make_env(dataset, adversary)
    agent = make_agent(env, agent_spec, dataset)
    t0 = time.time()
    results = []
    for ep_id, chronic, _, seed in episodes:
        r = run_episode(env, agent, chronics.index(chronic), seed)
        results.append({"id": ep_id, "chronic": chronic, "seed": seed, **r})
    steps = [r["steps"] for r in results]
    rewards = [r["reward"] for r in results]
    cell = {"episodes": results, "steps_mean": statistics.fmean(steps), "steps_std": float(np.std(steps)),
            "reward_mean": statistics.fmean(rewards), "reward_std": float(np.std(rewards)),
            "wall_s": time.time() - t0}
    env.close()
    return cell


def run_cells(calls: list[tuple], ray_address: str | None):
    """run_cell(*call) for each call, in order: here one after the other (lazily, as the caller
    reads them), or with --ray-address spread over the Ray cluster's CPUs."""
    if ray_address is None:
        return (run_cell(*c) for c in calls)
    sys.path.insert(0, str(ROOT / "tools/train"))
    import ray_rollout

    return ray_rollout.map_calls(run_cell, calls, ray_address, code_paths=[ROOT / "tools"])


def write_card_evaluation(model_dir: pathlib.Path, row: dict, args) -> None:
    """A baseline trained here (PPO_SB3) keeps its held-out figures in its card: a copy under
    OUT, or the model's own card with --update-card. Paths in it are relative to the repository."""
    source = model_dir / "PPO_SB3.json"
    if not source.exists():
        return
    card_path = source if args.update_card else ROOT / args.out / "PPO_SB3.json"
    card = json.loads(source.read_text())
    card["evaluation"] = {
        "protocol": (f"tools/grid2op_table.py --dataset {outputs.repo_path(args.dataset)}: inside grid2op "
                     f"{grid2op.__version__} + LightSimBackend, the test episodes and seeds of "
                     f"{outputs.repo_path(ROOT / args.episodes_from)} (gridsentry's test split), "
                     "paper schedule for the random and learned (models/adversary_test.onnx) adversaries, "
                     "steps survived and reward (sum of L2RPNReward / n_line)"),
        **{f"test_adversary_{col.replace(' ', '_')}": {k: cell[k] for k in ("steps_mean", "steps_std", "reward_mean", "reward_std")}
           | {"episodes": cell["episodes"]} for col, cell in row["cells"].items()},
    }
    card_path.parent.mkdir(parents=True, exist_ok=True)
    card_path.write_text(json.dumps(card, indent=2) + "\n")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dataset", default="/tmp/gen/rte_case14_realistic", help="grid2op dataset folder")
    ap.add_argument("--episodes-from", default="docs/results/generated/table.json",
                    help="tools/eval_table.py output: its episodes (chronic, seed) are replayed here")
    ap.add_argument("--out", default="runs/grid2op_table",
                    help="folder for grid2op_table.json, grid2op_table.md and the card copy (default git-ignored)")
    ap.add_argument("--update-card", action="store_true",
                    help="write the PPO_SB3 figures into models/ppo_sb3/PPO_SB3.json itself (with --force)")
    ap.add_argument("--force", action="store_true", help="allow replacing files git tracks")
    ap.add_argument("--quiet", action="store_true", help="no progress bar")
    add_rerun_arguments(ap, "grid2op_table.json", "same dataset", "the dataset")
    args = ap.parse_args()
    out = ROOT / args.out
    targets = [out / "grid2op_table.json", out / "grid2op_table.md", out / "PPO_SB3.json"]
    if args.update_card:
        targets.append(ROOT / "models/ppo_sb3/PPO_SB3.json")
    outputs.check_writable(targets, args.force)
    source = json.loads((ROOT / args.episodes_from).read_text())
    first_cell = source["rows"][0]["cells"]["no attack"]
    episodes = [(e["id"], e["chronic"], e["start"], e["seed"]) for e in first_cell["episodes"]]
    # Each column replays the (episode, seed) pairs of the same column of the source table (the
    # random column pools several attack seeds there).
    column_episodes = {
        column: [(e["id"], e["chronic"], e["start"], e["seed"])
                 for e in source["rows"][0]["cells"].get(column, first_cell)["episodes"]]
        for column, _ in COLUMNS
    }
    if any(start != 0 for eps in column_episodes.values() for _, _, start, _ in eps):
        raise SystemExit("episodes starting inside a chronic are not supported here (use generated scenarios)")
    chronics = sorted(p.name for p in (pathlib.Path(args.dataset) / "chronics").iterdir() if p.is_dir())
    table = {"dataset": args.dataset, "engine": f"grid2op {grid2op.__version__} + LightSimBackend",
             "episodes_from": args.episodes_from, "rows": []}
    skipped = []
    only = row_names(args.only, [name for name, _ in ROWS])
    columns = column_names(args.columns, COLUMNS)
    kept = {}
    pending = []  # (row name, row, column, its run_cell call): run after the walk, here or on Ray
    made = []  # the rows run (not kept) by this call
    if only or columns:
        unknown = only - {name for name, _ in ROWS}
        if unknown:
            raise SystemExit(f"--only: no row named {sorted(unknown)}")
        old_path = out / "grid2op_table.json"
        if old_path.exists():
            old = json.loads(old_path.read_text())
            if old["dataset"] != args.dataset:
                raise SystemExit("--only: the existing table was made on another dataset; run the whole table")
            kept = {r["row"]: r for r in old["rows"]}
        elif columns:
            raise SystemExit(f"--columns: {old_path} missing: the other cells of a row come from it")
    from tqdm import tqdm

    todo = sum(len(column_episodes[c]) for name, _ in ROWS if not (only and name not in only)
               for c, _ in COLUMNS if not (columns and c not in columns))
    bar = tqdm(total=todo, desc="grid2op_table", unit="episode", disable=True if args.quiet else None)
    for name, agent_spec in ROWS:
        if only and name not in only:
            if name in kept and all(c in kept[name]["cells"] for c, _ in COLUMNS):
                table["rows"].append(kept[name])
            elif name in kept:
                raise SystemExit(f"--only: row {name!r} of the existing table lacks a column; run the whole table")
            continue
        path = ROOT / agent_spec.removeprefix("sb3:")
        if agent_spec not in ("do-nothing", "reconnect") and not path.exists():
            skipped.append(f"{name} ({agent_spec} missing)")
            continue
        row = {"row": name, "agent": agent_spec, "cells": {}}
        made.append(row)
        for column, adversary in COLUMNS:
            if columns and column not in columns:
                row["cells"][column] = kept_cell(kept, name, column)
                continue
            row["cells"][column] = None  # filled below, in this column order
            pending.append((name, row, column, (args.dataset, agent_spec, adversary, column_episodes[column],
                                                chronics)))
        table["rows"].append(row)
    cells = iter(run_cells([call for *_, call in pending], args.ray_address))
    for name, row, column, _ in pending:
        bar.set_postfix_str(f"{name} / {column}")
        cell = row["cells"][column] = next(cells)
        bar.update(len(cell["episodes"]))
        bar.write(f"{name:15s} {column:10s} steps {cell['steps_mean']:6.1f} ± {cell['steps_std']:6.1f}  "
                  f"reward {cell['reward_mean']:6.1f} ± {cell['reward_std']:6.1f}  ({cell['wall_s']:.0f} s)",
                  file=sys.stdout)
    for row in made:
        if row["agent"].startswith("sb3:"):
            write_card_evaluation(ROOT / row["agent"].removeprefix("sb3:"), row, args)
    ours = {r["row"]: r for r in source["rows"]}
    lines = [f"grid2op {grid2op.__version__} + LightSimBackend on `{args.dataset}`, the {len(episodes)} test episodes "
             f"and seeds of `{args.episodes_from}` (random column: its {len(column_episodes['random'])} episode runs, "
             "several attack seeds pooled); steps survived / reward, mean ± std; in brackets gridsentry's "
             f"own `eval` on the same episodes.", "",
             "| agent | no attack (grid2op) | [gridsentry] | random (grid2op) | [gridsentry] | learned (grid2op) | [gridsentry] |",
             "|---|---|---|---|---|---|---|"]
    for row in table["rows"]:
        cells = []
        for column, _ in COLUMNS:
            c = row["cells"][column]
            cells.append(f"{c['steps_mean']:.1f} ± {c['steps_std']:.1f} / {c['reward_mean']:.1f} ± {c['reward_std']:.1f}")
            g = ours.get(row["row"], {}).get("cells", {}).get(column)
            cells.append(f"[{g['steps_mean']:.1f} / {g['reward_mean']:.1f}]" if g else "–")
        lines.append(f"| {row['row']} | " + " | ".join(cells) + " |")
    if skipped:
        lines += ["", "Skipped: " + ", ".join(skipped)]
    bar.close()
    table["skipped"] = skipped
    out.mkdir(parents=True, exist_ok=True)
    (out / "grid2op_table.json").write_text(json.dumps(table, indent=1))
    (out / "grid2op_table.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
