"""The paper's RTE PPO baseline, run for real: `PPO_SB3` of the PyPI package `l2rpn-baselines`
(stable-baselines3 PPO on grid2op's gym env), trained with that package's own defaults on grid2op +
LightSimBackend, on the TRAIN episodes of gridsentry's fixed split, and written with a model card.

    .venv/bin/python tools/baselines/ppo_sb3.py --dataset /tmp/gen/rte_case14_realistic \
        --iterations 200000 --out models/ppo_sb3 --force
(without --out the model goes to runs/ppo_sb3; replacing the shipped models/ppo_sb3 needs --force)

What is the package's and what is ours:
* `l2rpn_baselines.PPO_SB3.train(env, iterations=N, save_path=OUT, name="PPO_SB3", logs_dir=...)`
  with every other argument left at its default: observation = its default attribute list
  (calendar, prod/load p/q/v, rho, line status, topo_vect, cooldowns, dispatch, ...), action = its
  default continuous Box (redispatch; curtailment and storage where the grid has them), MlpPolicy
  with stable-baselines3's default sizes and PPO settings (n_steps 2048, batch 64, 10 epochs, lr
  3e-4, gamma 0.99, GAE 0.95, clip 0.2), no normalisation. The env's reward is grid2op's default
  for the dataset.
* Ours: the episode set. grid2op's chronics handler is filtered to the chronics of the train split
  (`gridsentry.Env(...).episodes`, the Rust split rule), which on generated scenarios (one 864-step
  episode per chronic) is exactly the train episodes; each episode is capped at 864 steps. No
  attack during training (the package has no adversary; the paper's PPO baseline had none either).

The card (`OUT/PPO_SB3.json`) records the data, the package versions, the iterations, the wall
time and the train chronics. The evaluation is tools/grid2op_table.py (row "PPO_SB3
(l2rpn-baselines)"): the same 30 test episodes and seeds as every other row, no attack and the
random adversary on the paper's schedule, inside grid2op.
"""
from __future__ import annotations

import argparse
import datetime
import importlib.metadata as md
import json
import pathlib
import sys
import time

import grid2op
from grid2op.Chronics import MultifolderWithCache
from lightsim2grid import LightSimBackend

ROOT = pathlib.Path(__file__).resolve().parents[2]
NAME = "PPO_SB3"
LENGTH = 864


def train_chronics(dataset: str) -> list[str]:
    """Chronic folder names of the train split (the Rust split rule, through the bindings)."""
    import gridsentry

    env = gridsentry.Env({"dataset": dataset, "episodes": "train"})
    episodes = env.episodes
    if any(e["start"] != 0 or e["length"] != LENGTH for e in episodes):
        raise SystemExit(f"{dataset}: train episodes that start inside a chronic; use generated scenarios "
                         "(`gridsentry scenarios --generate`), one 864-step episode per chronic")
    return sorted({e["chronic_name"] for e in episodes})


def make_train_env(dataset: str, chronics: list[str]):
    env = grid2op.make(dataset, backend=LightSimBackend(), chronics_class=MultifolderWithCache)
    keep = set(chronics)
    env.chronics_handler.real_data.set_filter(lambda path: pathlib.Path(path).name in keep)
    env.chronics_handler.real_data.reset()
    env.set_max_iter(LENGTH)
    return env


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dataset", default="/tmp/gen/rte_case14_realistic", help="grid2op dataset folder")
    ap.add_argument("--iterations", type=int, default=200_000, help="environment steps (SB3 total_timesteps)")
    ap.add_argument("--out", default="runs/ppo_sb3", help="folder for the model and its card")
    ap.add_argument("--seed", type=int, default=0, help="env seed")
    ap.add_argument("--force", action="store_true", help="allow replacing files git tracks (models/ppo_sb3)")
    args = ap.parse_args(argv)
    import sys

    sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))
    import outputs

    out_dir = pathlib.Path(args.out)
    outputs.check_writable([out_dir / f"{NAME}.json", out_dir / NAME / f"{NAME}.zip",
                            out_dir / NAME / "act_attr_to_keep.json", out_dir / NAME / "obs_attr_to_keep.json"],
                           args.force)
    from l2rpn_baselines.PPO_SB3 import train

    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    chronics = train_chronics(args.dataset)
    env = make_train_env(args.dataset, chronics)
    env.seed(args.seed)
    t0 = time.time()
    try:
        train(env, name=NAME, iterations=args.iterations, save_path=str(out), logs_dir=str(out / "logs"),
              verbose=False)
    finally:
        env.close()
    wall = time.time() - t0
    versions = {p: md.version(p) for p in ("l2rpn-baselines", "stable-baselines3", "grid2op", "lightsim2grid", "torch")}
    card = {
        "model": f"{NAME} (l2rpn-baselines), stable-baselines3 PPO",
        "kind": "protagonist (baseline, not an ONNX model: run inside grid2op only)",
        "files": sorted(str(p.relative_to(out)) for p in (out / NAME).rglob("*") if p.is_file()),
        "grid": pathlib.Path(args.dataset).name,
        "data": {
            "dataset": args.dataset,
            "split": "train (gridsentry's fixed split, src/env/split.rs, through the bindings)",
            "train_chronics": chronics,
            "episode_length": LENGTH,
            "adversary": "none",
            "scenarios": ("generated scenarios: gridsentry scenarios --dataset data/rte_case14_realistic --generate 180 "
                          "--length 864 --out /tmp/gen/rte_case14_realistic --seed 0 (docs/RESULTS.md)"),
        },
        "settings": {
            "function": "l2rpn_baselines.PPO_SB3.train",
            "iterations": args.iterations,
            "everything_else": "the package's defaults (observation / action attributes, MlpPolicy, PPO "
                               "hyperparameters of stable-baselines3, no normalisation)",
            "seed": args.seed,
        },
        "steps": args.iterations,
        "wall_time_s": round(wall, 1),
        "software": versions,
        "created": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "evaluation": "tools/grid2op_table.py, row 'PPO_SB3 (l2rpn-baselines)' (docs/results/generated/grid2op_table.json)",
    }
    (out / f"{NAME}.json").write_text(json.dumps(card, indent=2) + "\n")
    print(f"trained {args.iterations} steps in {wall:.0f} s -> {out / NAME}")


def load_agent(env, path: str):
    """The trained baseline as a grid2op agent for `env` (the package's own loader)."""
    from l2rpn_baselines.PPO_SB3 import evaluate

    agent, _ = evaluate(env, load_path=str(path), name=NAME, nb_episode=0)
    return agent


if __name__ == "__main__":
    sys.exit(main())
