"""A protagonist card's `gridsentry eval` figures pooled over several adversary seeds, with and
without the guard, beside do-nothing on the same episodes and seeds: for datasets with few
episodes (l2rpn_neurips_2020_track1 ships 2 chronics, one 864-step episode each), where one seed
gives too few episodes. Each cell is one `gridsentry eval --json` per seed (the command is kept);
the figures are pooled over its episodes and also given per chronic. Written into the card under
`evaluation.seeds_<split>_<adversary>`; the model file is untouched.

    .venv/bin/python tools/train/evaluate_seeds.py --model models/ppo_track1.onnx --split train \\
        --episodes 2 --seeds 0,1,2,3,4 --adversaries dataset,none --force
"""
from __future__ import annotations

import argparse
import json
import pathlib
import sys

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
import train_common as common  # noqa: E402

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))
import outputs  # noqa: E402


def pooled(runs: list) -> dict:
    eps = [e for r in runs for e in r["episodes"]]
    steps = np.array([e["steps"] for e in eps], float)
    reward = np.array([e["reward"] for e in eps], float)
    by_chronic = {}
    for e in eps:
        by_chronic.setdefault(e["chronic"], []).append(e["steps"])
    return {
        "commands": [r["command"] for r in runs],
        "n_episodes": len(eps),
        "steps_mean": float(steps.mean()), "steps_std": float(steps.std()),
        "reward_mean": float(reward.mean()), "reward_std": float(reward.std()),
        "steps_by_chronic": {c: {"steps": s, "mean": float(np.mean(s))} for c, s in sorted(by_chronic.items())},
        "episodes": [{k: e.get(k) for k in ("id", "chronic", "seed", "steps", "reward", "attacks", "actions_applied",
                                            "game_over")} for e in eps],
    }


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", required=True, help="a protagonist .onnx with its card beside it")
    ap.add_argument("--split", default="train")
    ap.add_argument("--episodes", type=int, default=2)
    ap.add_argument("--seeds", default="0,1,2,3,4", help="comma-separated adversary seeds")
    ap.add_argument("--adversaries", default="dataset,none")
    ap.add_argument("--guard-config", default="config/guard.toml",
                    help="gridsentry TOML of the guarded runs (default: the guard without the planner, the "
                    "card's cells; config/planner.toml: the planner bounded by simulations alone)")
    ap.add_argument("--force", action="store_true", help="write into a card that git tracks (models/)")
    a = ap.parse_args(argv)
    model = pathlib.Path(a.model)
    card_path = model.with_suffix(".json")
    outputs.check_writable([card_path], a.force, "--model's card")
    card = json.loads(card_path.read_text())
    if card.get("kind") != "protagonist":
        raise SystemExit(f"{card_path}: kind {card.get('kind')!r}, only protagonist cards are evaluated")
    st = card["settings"]
    seeds = [int(s) for s in a.seeds.split(",") if s.strip()]
    for adv in [x for x in a.adversaries.split(",") if x]:
        cell = {"protocol": (f"gridsentry eval --json on the first {a.episodes} episodes of the {a.split!r} split of "
                             f"{st['dataset']}, adversary {adv}, seeds {seeds} (each episode's opponent seed is the "
                             f"seed + its id), pooled; std = population std over the pooled episodes")}
        for who, agent, guard in (("model", None, False), ("model_guarded", None, True),
                                  ("do_nothing", "do-nothing", False)):
            runs = []
            for seed in seeds:
                r = common.cli_eval(model, st["dataset"], adversary=adv, split=a.split, episodes=a.episodes,
                                    seed=seed, length=st.get("episode_length", 864), agent=agent, guard=guard,
                                    config=a.guard_config if guard else None)
                if "error" in r:
                    raise SystemExit(f"{r['command']}: {r['error']}")
                runs.append(r)
            cell[who] = pooled(runs)
            print(f"{adv} {who}: {cell[who]['steps_mean']:.1f} ± {cell[who]['steps_std']:.1f} steps over "
                  f"{cell[who]['n_episodes']} episodes; by chronic "
                  + ", ".join(f"{c} {v['mean']:.1f}" for c, v in cell[who]["steps_by_chronic"].items()))
        card.setdefault("evaluation", {})[f"seeds_{a.split}_{adv}"] = cell
        card_path.write_text(json.dumps(card, indent=2) + "\n")


if __name__ == "__main__":
    main()
