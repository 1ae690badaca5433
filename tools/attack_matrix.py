"""Every agent against every learned attacker on the same episodes: steps survived, each attacker's
figure paired against a reference attacker's (`--reference`, by default the first of
`--attackers`), and the cells where the attacker was trained against that very agent marked.

    .venv/bin/python tools/attack_matrix.py --dataset /tmp/gen/rte_case14_realistic \\
        --agents "planner=models/adv_tppo_small.int8.onnx --guard --config config/planner.toml" \\
                 "guard=models/adv_tppo_small.int8.onnx --guard --config config/guard.toml" \\
                 "DoNothing=do-nothing" \\
        --attackers models/adversary_test.onnx models/adversary_adaptive.onnx

An agent is `NAME=AGENT [EVAL FLAGS]` (AGENT a model .onnx or do-nothing | reconnect | greedy). A
cell is one `gridsentry eval --json` on the first `--episodes` test episodes at `--seed`.
An attacker was trained against the agent whose model, `--guard` and `--config` match its card's
`settings` (`protagonist`, `protagonist_guard`, `protagonist_config`); that cell is marked "own".
The paired difference is (attacker − reference) over the episodes, ± its standard error.
`--ray-address` spreads the cells over a Ray cluster (tools/eval_table.py's run_cells). Prints a
markdown table; `--json FILE` keeps every command and per-episode figure.
"""
from __future__ import annotations

import argparse
import json
import pathlib
import shlex
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tools"))
import eval_table  # noqa: E402
import paired_eval  # noqa: E402


def parse_agent(text: str) -> tuple[str, str, list[str]]:
    name, sep, rest = text.partition("=")
    words = shlex.split(rest)
    if not sep or not name.strip() or not words:
        raise SystemExit(f"--agents {text!r}: expected NAME=AGENT [EVAL FLAGS]")
    return name.strip(), words[0], words[1:]


def flag_value(flags: list[str], flag: str) -> str | None:
    for k, w in enumerate(flags):
        if w == flag and k + 1 < len(flags):
            return flags[k + 1]
        if w.startswith(flag + "="):
            return w.split("=", 1)[1]
    return None


def trained_against(attacker: str) -> dict | None:
    """The protagonist an attacker's card says it was trained against, None without a card."""
    card = (ROOT / attacker).with_suffix(".json")
    if not card.exists():
        return None
    settings = json.loads(card.read_text()).get("settings", {})
    if "protagonist" not in settings:
        return None
    guard = bool(settings.get("protagonist_guard", False))
    return {"agent": settings["protagonist"], "guard": guard,
            "config": settings.get("protagonist_config") if guard else None}


def same_file(a: str | None, b: str | None) -> bool:
    """Two paths as the CLI reads them (relative ones from the repository root)."""
    if a is None or b is None:
        return a is b
    return (ROOT / a).resolve() == (ROOT / b).resolve()


def is_own(protagonist: dict | None, agent: str, flags: list[str]) -> bool:
    if protagonist is None or not same_file(protagonist["agent"], agent):
        return False
    guard = "--guard" in flags
    if guard != protagonist["guard"]:
        return False
    return not guard or same_file(flag_value(flags, "--config"), protagonist["config"])


def paired(ref: dict, other: dict) -> dict:
    """(other − ref) over the episodes both ran, with its standard error."""
    if ref.keys() != other.keys():
        raise SystemExit("the two cells ran different episodes")
    p = paired_eval.paired_difference([ref[k] for k in ref], [other[k] for k in ref])
    return {"diff": p["diff"], "diff_se": p["diff_se"], "longer": p["better"], "shorter": p["worse"]}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dataset", required=True)
    ap.add_argument("--agents", nargs="+", required=True, help="NAME=AGENT [EVAL FLAGS], one per agent")
    ap.add_argument("--attackers", nargs="+", required=True, help="learned adversary .onnx files (or random)")
    ap.add_argument("--reference", default="", help="the attacker each cell is paired against (default: the first)")
    ap.add_argument("--episodes", type=int, default=30)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--ray-address", default=None, help="spread the cells over this Ray cluster")
    ap.add_argument("--json", default="", help="write every command and per-episode figure here")
    a = ap.parse_args(argv)
    if a.episodes < 1:
        raise SystemExit("--episodes must be positive")
    if not eval_table.BIN.exists():
        raise SystemExit(f"{eval_table.BIN}: not found (cargo build --release)")
    agents = [parse_agent(t) for t in a.agents]
    if len({n for n, _, _ in agents}) != len(agents):
        raise SystemExit("--agents: two agents share a name")
    reference = a.reference or a.attackers[0]
    if reference not in a.attackers:
        raise SystemExit(f"--reference {reference!r} is not one of --attackers")
    for path in a.attackers:
        if path.endswith(".onnx") and not (ROOT / path).exists():
            raise SystemExit(f"--attackers: {path} not found")
    protagonists = {p: trained_against(p) for p in a.attackers}
    calls = [(a.dataset, agent, flags, attacker, a.episodes, a.seed)
             for _, agent, flags in agents for attacker in a.attackers]
    results = iter(eval_table.run_cells(calls, a.ray_address))
    cells = {}
    for name, agent, flags in agents:
        for attacker in a.attackers:
            res, cmd, wall = next(results)
            cells[name, attacker] = {
                "command": shlex.join(["gridsentry", *cmd[1:]]), "wall_s": wall,
                "steps": {e["id"]: e["steps"] for e in res["episodes"]},
                "steps_mean": res["steps_mean"], "steps_std": res["steps_std"],
                "own": is_own(protagonists[attacker], agent, flags),
            }
    short = {p: pathlib.Path(p).stem for p in a.attackers}
    print("| agent | " + " | ".join(short[p] for p in a.attackers) + " |")
    print("|---|" + "---:|" * len(a.attackers))
    for name, _, _ in agents:
        ref = cells[name, reference]
        row = []
        for attacker in a.attackers:
            c = cells[name, attacker]
            text = f"{c['steps_mean']:.1f} ± {c['steps_std']:.1f}"
            if attacker != reference:
                c["paired"] = paired(ref["steps"], c["steps"])
                text += f" ({c['paired']['diff']:+.1f} ± {c['paired']['diff_se']:.1f})"
            row.append(f"**{text}** (own)" if c["own"] else text)
        print(f"| {name} | " + " | ".join(row) + " |", flush=True)
    if a.json:
        report = {"dataset": a.dataset, "split": "test", "episodes": a.episodes, "seed": a.seed,
                  "reference": reference, "agents": [{"name": n, "agent": g, "flags": f} for n, g, f in agents],
                  "attackers": {p: {"trained_against": protagonists[p]} for p in a.attackers},
                  "cells": [{"agent": n, "attacker": p, **c} for (n, p), c in cells.items()]}
        pathlib.Path(a.json).write_text(json.dumps(report, indent=1) + "\n")


if __name__ == "__main__":
    sys.exit(main())
