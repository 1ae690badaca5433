"""The L2RPN competition score of our agents, computed by grid2op itself: `ScoreL2RPN2020`
(l2rpn_neurips_2020_track1), `ScoreICAPS2021` (l2rpn_icaps_2021), `ScoreL2RPN2022`
(l2rpn_wcci_2022_dev) or `ScoreL2RPN2023` (l2rpn_idf_2023), grid2op 1.12.6 + LightSimBackend, on
the dataset's chronics (the episodes `gridsentry eval --split train` runs: every packaged chronic
of the dataset, by default all of them) with the dataset's own opponent and parameters.

Agents: grid2op's `DoNothingAgent` and `RecoPowerlineAgent` (the reference baselines), and
`greedy`: the greedy expert over gridsentry's stored reduced action table
(`data/tables/<grid>.json`, or `--table FILE`), run on grid2op's own `obs.simulate`: when max rho of the connected
lines exceeds --greedy-rho, every table entry is simulated and the best is taken, ranked as
gridsentry's greedy ranks (no game over, then max rho below 1, then the lowest max rho, then the
table order; illegal entries are left out): a re-implementation on grid2op's simulator, kept
beside the daemon's own as a cross-check.

gridsentry's own agents run as its daemon decides, inside grid2op (`grid2op_agent.AdvisorAgent`:
`gridsentry.Advisor`, the daemon's validation, agent, guard and simulator, fed grid2op's
observations; the action taken is the daemon's `grid2op_json`): `gridsentry-greedy` (as
`gridsentry eval --agent greedy`), `gridsentry-guarded-greedy` (as `eval --agent greedy --guard
--config config/greedy_guard.toml`), and `model:PATH` / `model:PATH:guard` (an ONNX policy, as
`eval --agent PATH [--guard]`; `model:PATH:guard:CONFIG` reads CONFIG, e.g. config/guard.toml for
the guard without the planner). They take --config (default: config/gridsentry.toml; the guarded
greedy: config/greedy_guard.toml).

grid2op's score classes write their do-nothing / reconnect statistics into the dataset folder, so
the dataset is copied to a temporary folder first (the repository's copy is never written).

    .venv/bin/python tools/grid2op_score.py --dataset data/l2rpn_neurips_2020_track1 \
        --agents do-nothing,reconnect,greedy,gridsentry-greedy,gridsentry-guarded-greedy,model:models/ppo_track1.onnx:guard \
        [--table FILE] [--config FILE.toml] [--max-step N] [--out FILE.json]

Prints one JSON object: per agent grid2op's per-scenario scores, steps survived and total steps,
and their mean; where the score class has parts, each part per scenario as grid2op returns it
(ScoreICAPS2021: operation and alarm; ScoreL2RPN2023: operation, new renewable sources usage and
assistant confidence). Our agents raise no alarm and no alert, so those parts score them as
grid2op scores an agent that never alerts.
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
    "l2rpn_wcci_2022_dev": "ScoreL2RPN2022",
    "l2rpn_idf_2023": "ScoreL2RPN2023",
}

# The parts after the score in the tuple a score class gives per scenario, in grid2op's order
# (`ScoreICAPS2021._compute_episode_score`, `ScoreL2RPN2023._compute_episode_score`).
SCORE_PARTS = {
    "ScoreL2RPN2020": (),
    "ScoreL2RPN2022": (),
    "ScoreICAPS2021": ("operation_scores", "alarm_scores"),
    "ScoreL2RPN2023": ("operation_scores", "renewable_scores", "assistant_scores"),
}


def chronics_of(dataset: pathlib.Path) -> list[str]:
    """The dataset's chronic folders, in the order grid2op's chronics handler lists them."""
    folder = dataset / "chronics"
    return sorted(p.name for p in folder.iterdir() if p.is_dir()) if folder.is_dir() else []


def table_actions(path: pathlib.Path, dataset: pathlib.Path) -> list[dict]:
    """The grid2op action dict of every entry of gridsentry table `path` (all kinds: topologies,
    reconnections, redispatch, storage, curtailment), by gridsentry's own conversion
    (`TableAction::to_grid2op`, through the bindings' `table_action`, which checks the table
    against `dataset` first), in the form grid2op's action space takes."""
    import gridsentry
    from grid2op_agent import as_grid2op

    ours = gridsentry.Env({"dataset": str(dataset), "action_table": str(path)})
    return [as_grid2op(ours.table_action(k)) for k in range(ours.n_actions)]


def load_table(path: pathlib.Path, grid: str) -> list[dict]:
    table = json.loads(path.read_text())
    if table.get("grid") != grid:
        raise ValueError(f"{path}: a table for grid {table.get('grid')!r}, not {grid!r}")
    return table["actions"]


def max_rho(obs) -> float:
    on = np.asarray(obs.line_status, bool)
    rho = np.asarray(obs.rho, float)
    return float(rho[on].max()) if on.any() else 0.0


def make_greedy(action_space, entries: list[dict], actions: list[dict], greedy_rho: float):
    from grid2op.Agent import BaseAgent

    class TableGreedyAgent(BaseAgent):
        """gridsentry's greedy expert over its reduced table, on grid2op's simulate."""

        def __init__(self):
            super().__init__(action_space)
            self.actions = [action_space(a) for a in actions]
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


BUILTIN_AGENTS = ("do-nothing", "reconnect", "greedy", "gridsentry-greedy", "gridsentry-guarded-greedy")


def advisor_args(name: str, dataset: pathlib.Path, config: str | None) -> dict | None:
    """`gridsentry.Advisor`'s arguments for one of gridsentry's own agents (None for another name):
    the agent and the guard as `gridsentry eval` takes them, and its configuration file."""
    default = config or str(ROOT / "config" / "gridsentry.toml")
    if name == "gridsentry-greedy":
        return {"config": default, "dataset": str(dataset), "agent": "greedy", "guard": False}
    if name == "gridsentry-guarded-greedy":
        guarded = config or str(ROOT / "config" / "greedy_guard.toml")
        return {"config": guarded, "dataset": str(dataset), "agent": "greedy", "guard": True}
    if name.startswith("model:"):
        path, _, rest = name[len("model:"):].partition(":")
        guard, _, own = rest.partition(":")
        if not path or guard not in ("", "guard") or (own and not guard):
            raise ValueError(f"agent {name!r}: expected model:PATH, model:PATH:guard or model:PATH:guard:CONFIG")
        if own:
            own_path = pathlib.Path(own)
            default = str(own_path if own_path.is_absolute() else ROOT / own_path)
        return {"config": default, "dataset": str(dataset), "agent": path, "guard": guard == "guard"}
    return None


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--dataset", default="data/l2rpn_neurips_2020_track1")
    p.add_argument("--agents", default="do-nothing,reconnect,greedy")
    p.add_argument("--nb-scenario", type=int, default=None, help="default: every chronic of the dataset")
    p.add_argument("--max-step", type=int, default=-1, help="-1: whole chronics")
    p.add_argument("--seed", type=int, default=0, help="env and agent seed of every scenario")
    p.add_argument(
        "--opponent",
        choices=("dataset", "none"),
        default="dataset",
        help="dataset: the dataset's own opponent (the competition's setting); none: grid2op's "
        "get_kwargs_no_opponent(), deterministic episodes to set beside `gridsentry eval --adversary none`",
    )
    p.add_argument("--greedy-rho", type=float, default=0.95)
    p.add_argument("--table", default=None, help="the greedy's reduced table (default: data/tables/<grid>.json)")
    p.add_argument(
        "--config",
        default=None,
        help="gridsentry's configuration for its own agents (default: config/gridsentry.toml; "
        "gridsentry-guarded-greedy: config/greedy_guard.toml)",
    )
    p.add_argument("--out", default=None)
    args = p.parse_args(argv)

    import grid2op
    import grid2op.utils as g2u
    from grid2op.Agent import DoNothingAgent, RecoPowerlineAgent
    from grid2op.Opponent import get_kwargs_no_opponent
    from lightsim2grid import LightSimBackend

    src = pathlib.Path(args.dataset).resolve()
    grid = src.name
    if grid not in SCORES:
        print(f"{src}: no grid2op score for grid {grid!r} (known: {', '.join(SCORES)})", file=sys.stderr)
        return 2
    table_path = pathlib.Path(args.table) if args.table else ROOT / "data" / "tables" / f"{grid}.json"
    agents = [a.strip() for a in args.agents.split(",") if a.strip()]
    unknown = [a for a in agents if a not in BUILTIN_AGENTS and not a.startswith("model:")]
    if unknown:
        print(f"--agents: unknown {unknown} ({', '.join(BUILTIN_AGENTS)}, model:PATH[:guard[:CONFIG]])", file=sys.stderr)
        return 2
    try:
        advisors = {a: advisor_args(a, src, args.config) for a in agents}
    except ValueError as e:
        print(f"--agents: {e}", file=sys.stderr)
        return 2
    if "greedy" in agents and not table_path.is_file():
        print(
            f"{table_path}: no reduced action table for grid {grid!r}; the greedy agent needs one "
            f"(make it with `gridsentry actions --dataset {args.dataset} --out FILE`, pass it with "
            "--table FILE, or leave greedy out of --agents)",
            file=sys.stderr,
        )
        return 2
    entries = load_table(table_path, grid) if "greedy" in agents else []
    actions = table_actions(table_path, src) if "greedy" in agents else []
    nb_chronics = len(chronics_of(src))
    nb_scenario = nb_chronics if args.nb_scenario is None else args.nb_scenario
    if not 1 <= nb_scenario <= nb_chronics:
        print(f"--nb-scenario {nb_scenario}: {src} has {nb_chronics} chronics", file=sys.stderr)
        return 2
    parts_names = SCORE_PARTS[SCORES[grid]]

    out = {
        "dataset": grid,
        "score": SCORES[grid],
        "grid2op": grid2op.__version__,
        "nb_scenario": nb_scenario,
        "max_step": args.max_step,
        "seed": args.seed,
        "opponent": args.opponent,
        "agents": {},
    }
    with tempfile.TemporaryDirectory(prefix="gridsentry-score-") as tmp:
        dst = pathlib.Path(tmp) / grid
        shutil.copytree(src, dst)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            kwargs = get_kwargs_no_opponent() if args.opponent == "none" else {}
            env = grid2op.make(str(dst), backend=LightSimBackend(), **kwargs)
            seeds = [args.seed] * nb_scenario
            started = time.time()
            score = getattr(g2u, SCORES[grid])(
                env,
                nb_scenario=nb_scenario,
                env_seeds=seeds,
                agent_seeds=seeds,
                max_step=args.max_step,
                verbose=0,
            )
            out["statistics_s"] = time.time() - started
            meta = score.stat_dn.get_metadata()
            out["chronics"] = [pathlib.Path(meta[f"{k}"]["scenario_name"]).name for k in range(nb_scenario)]
            for name in agents:
                if name == "do-nothing":
                    agent = DoNothingAgent(env.action_space)
                elif name == "reconnect":
                    agent = RecoPowerlineAgent(env.action_space)
                elif advisors[name] is not None:
                    from grid2op_agent import AdvisorAgent

                    agent = AdvisorAgent(env.action_space, **advisors[name])
                else:
                    agent = make_greedy(env.action_space, entries, actions, args.greedy_rho)
                started = time.time()
                result = score.get(agent)
                scores, survived, total = result[0], result[1], result[2]
                parts = [x if isinstance(x, (tuple, list)) else (x,) for x in scores]
                if any(len(x) != 1 + len(parts_names) for x in parts):
                    raise RuntimeError(
                        f"{SCORES[grid]} gave per-scenario scores {parts}, not (score, {', '.join(parts_names)})"
                    )
                scores = [float(x[0]) for x in parts]
                row = {
                    "scores": scores,
                    "steps_survived": [int(x) for x in survived],
                    "total_steps": [int(x) for x in total],
                    "score_mean": float(np.mean(scores)),
                    "steps_mean": float(np.mean(survived)),
                    "wall_s": time.time() - started,
                }
                for k, part in enumerate(parts_names, start=1):
                    row[part] = [float(x[k]) for x in parts]
                if advisors[name] is not None:
                    row["advisor"] = {k: v for k, v in advisors[name].items() if k != "dataset"}
                    row["model_id"] = agent.advisor.model_id
                    row["daemon_status"] = agent.advisor.status()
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
