"""The L2RPN competition score of our agents, computed by grid2op itself: `ScoreL2RPN2020`
(l2rpn_neurips_2020_track1) or `ScoreICAPS2021` (l2rpn_icaps_2021), grid2op 1.12.6 +
LightSimBackend, on the dataset's chronics (the episodes `gridsentry eval --split train` runs:
both packaged chronics of each dataset) with the dataset's own opponent and parameters.

Agents: grid2op's `DoNothingAgent` and `RecoPowerlineAgent` (the reference baselines), and
`greedy`: the greedy expert over gridsentry's stored reduced action table
(`data/tables/<grid>.json`), run on grid2op's own `obs.simulate`: when max rho of the connected
lines exceeds --greedy-rho, every table entry is simulated and the best is taken, ranked as
gridsentry's greedy ranks (no game over, then max rho below 1, then the lowest max rho, then the
table order; illegal entries are left out). The guarded agent needs gridsentry's simulator in the
loop and is not run here.

grid2op's score classes write their do-nothing / reconnect statistics into the dataset folder, so
the dataset is copied to a temporary folder first (the repository's copy is never written).

    .venv/bin/python tools/grid2op_score.py --dataset data/l2rpn_neurips_2020_track1 \
        --agents do-nothing,reconnect,greedy [--max-step N] [--out FILE.json]

Prints one JSON object: per agent grid2op's per-scenario scores (ScoreICAPS2021: also its
operation and alarm parts; our agents raise no alarm), steps survived and total steps, and their
mean.
"""
from __future__ import annotations

import argparse
import json
import pathlib
import shutil
import sys
import tempfile
import time
import warnings

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]

SCORES = {
    "l2rpn_neurips_2020_track1": "ScoreL2RPN2020",
    "l2rpn_icaps_2021": "ScoreICAPS2021",
}


def table_action(entry: dict) -> dict:
    """One gridsentry table entry (data/tables/*.json) as a grid2op action dict (the same forms as
    gridsentry's `TableAction::to_grid2op`)."""
    kind = entry["kind"]
    if kind == "do_nothing":
        return {}
    if kind == "set_substation":
        return {"set_bus": {"substations_id": [(entry["sub"], list(entry["buses"]))]}}
    if kind == "reconnect":
        return {"set_line_status": [(entry["line"], 1)]}
    if kind == "redispatch":
        return {"redispatch": [(entry["generator"], entry["mw"])]}
    raise ValueError(f"unknown table entry kind {kind!r}")


def load_table(path: pathlib.Path, grid: str) -> list[dict]:
    table = json.loads(path.read_text())
    if table.get("grid") != grid:
        raise ValueError(f"{path}: a table for grid {table.get('grid')!r}, not {grid!r}")
    return table["actions"]


def max_rho(obs) -> float:
    on = np.asarray(obs.line_status, bool)
    rho = np.asarray(obs.rho, float)
    return float(rho[on].max()) if on.any() else 0.0


def make_greedy(action_space, entries: list[dict], greedy_rho: float):
    from grid2op.Agent import BaseAgent

    class TableGreedyAgent(BaseAgent):
        """gridsentry's greedy expert over its reduced table, on grid2op's simulate."""

        def __init__(self):
            super().__init__(action_space)
            self.actions = [action_space(table_action(e)) for e in entries]
            self.kinds = [e["kind"] for e in entries]
            self.lines = [e.get("line") for e in entries]
            self.simulations = 0

        def act(self, observation, reward, done=False):
            if max_rho(observation) <= greedy_rho:
                return self.actions[0]
            best = None
            for k, action in enumerate(self.actions):
                if self.kinds[k] == "reconnect" and (
                    observation.line_status[self.lines[k]]
                    or observation.time_before_cooldown_line[self.lines[k]] > 0
                ):
                    continue
                sim_obs, _, sim_done, info = observation.simulate(action)
                self.simulations += 1
                if info.get("is_illegal") or info.get("is_ambiguous"):
                    continue
                game_over = bool(sim_done)
                rho = float("inf") if game_over else max_rho(sim_obs)
                key = (game_over, rho >= 1.0, rho, k)
                if best is None or key < best[0]:
                    best = (key, k)
            if best is None or best[0][0]:
                return self.actions[0]
            return self.actions[best[1]]

    return TableGreedyAgent()


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--dataset", default="data/l2rpn_neurips_2020_track1")
    p.add_argument("--agents", default="do-nothing,reconnect,greedy")
    p.add_argument("--nb-scenario", type=int, default=2)
    p.add_argument("--max-step", type=int, default=-1, help="-1: whole chronics")
    p.add_argument("--seed", type=int, default=0, help="env and agent seed of every scenario")
    p.add_argument("--greedy-rho", type=float, default=0.95)
    p.add_argument("--table", default=None, help="default: data/tables/<grid>.json")
    p.add_argument("--out", default=None)
    args = p.parse_args(argv)

    import grid2op
    import grid2op.utils as g2u
    from grid2op.Agent import DoNothingAgent, RecoPowerlineAgent
    from lightsim2grid import LightSimBackend

    src = pathlib.Path(args.dataset).resolve()
    grid = src.name
    if grid not in SCORES:
        print(f"{src}: no grid2op score for grid {grid!r} (known: {', '.join(SCORES)})", file=sys.stderr)
        return 2
    table_path = pathlib.Path(args.table) if args.table else ROOT / "data" / "tables" / f"{grid}.json"
    agents = [a.strip() for a in args.agents.split(",") if a.strip()]
    unknown = [a for a in agents if a not in ("do-nothing", "reconnect", "greedy")]
    if unknown:
        print(f"--agents: unknown {unknown} (do-nothing, reconnect, greedy)", file=sys.stderr)
        return 2
    entries = load_table(table_path, grid) if "greedy" in agents else []

    out = {
        "dataset": grid,
        "score": SCORES[grid],
        "grid2op": grid2op.__version__,
        "nb_scenario": args.nb_scenario,
        "max_step": args.max_step,
        "seed": args.seed,
        "agents": {},
    }
    with tempfile.TemporaryDirectory(prefix="gridsentry-score-") as tmp:
        dst = pathlib.Path(tmp) / grid
        shutil.copytree(src, dst)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            env = grid2op.make(str(dst), backend=LightSimBackend())
            seeds = [args.seed] * args.nb_scenario
            started = time.time()
            score = getattr(g2u, SCORES[grid])(
                env,
                nb_scenario=args.nb_scenario,
                env_seeds=seeds,
                agent_seeds=seeds,
                max_step=args.max_step,
                verbose=0,
            )
            out["statistics_s"] = time.time() - started
            for name in agents:
                if name == "do-nothing":
                    agent = DoNothingAgent(env.action_space)
                elif name == "reconnect":
                    agent = RecoPowerlineAgent(env.action_space)
                else:
                    agent = make_greedy(env.action_space, entries, args.greedy_rho)
                started = time.time()
                result = score.get(agent)
                scores, survived, total = result[0], result[1], result[2]
                # ScoreICAPS2021 gives (score, operation score, alarm score) per scenario.
                parts = [x if isinstance(x, (tuple, list)) else (x,) for x in scores]
                scores = [float(x[0]) for x in parts]
                row = {
                    "scores": scores,
                    "steps_survived": [int(x) for x in survived],
                    "total_steps": [int(x) for x in total],
                    "score_mean": float(np.mean(scores)),
                    "steps_mean": float(np.mean(survived)),
                    "wall_s": time.time() - started,
                }
                if all(len(x) == 3 for x in parts):
                    row["operation_scores"] = [float(x[1]) for x in parts]
                    row["alarm_scores"] = [float(x[2]) for x in parts]
                if name == "greedy":
                    row["table"] = str(table_path.relative_to(ROOT)) if table_path.is_relative_to(ROOT) else str(table_path)
                    row["table_entries"] = len(entries)
                out["agents"][name] = row
            env.close()
    text = json.dumps(out)
    if args.out:
        pathlib.Path(args.out).write_text(text + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
