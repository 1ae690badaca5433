#!/usr/bin/env python3
"""Deterministic environment cost: instructions per env step (callgrind), and whether two builds
give the same bits.

Wall-clock rates on a shared VM move by 2x with the neighbours; instruction counts do not. This
runs the episodes of `env_vs_grid2op.py` (the same chronic, the do-nothing agent and the same
seeded random action sequences, drawn by that script's own functions on grid2op's layout) with
each binary under `valgrind --tool=callgrind --toggle-collect='*Env*step_with*'`, so only the
instructions inside `Env::step_with` count (not start-up, dataset load or reset), and prints per
case and agent: steps, instructions, instructions per step, and the change against the first
binary. With two or more binaries it also replays every episode with `episode --json` (no
valgrind) and compares the per-step output byte for byte (`identical`: the same rho, flows,
topology, rewards and flags at every step, to the last bit printed).

    .venv/bin/python tools/bench/env_instructions.py [--bin OLD --bin NEW] [--cases a,b]
        [--episodes 20] [--seed 0] [--json OUT]

`--bin` defaults to target/release/gridsentry (give a copy of an older build first to compare:
`cp target/release/gridsentry /tmp/gs_old` before rebuilding). Needs valgrind (Debian package
`valgrind`) and the project's .venv (grid2op, for the action sequences). About 3 min per binary
(valgrind runs the power flow ~50x slower).
"""
from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import sys
import tempfile
import warnings
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import env_vs_grid2op as bench  # noqa: E402  (the sequences and cases of the wall-clock bench)

REPO = bench.REPO
REFS = re.compile(r"I\s+refs:\s+([\d,]+)")


def episode_args(binary, ds, chronic, T, actions):
    a = [str(binary), "episode", "--dataset", str(ds), "--chronic", chronic, "--max-steps", str(T)]
    return a + (["--actions", str(actions)] if actions is not None else [])


def instructions(args):
    """Instructions inside Env::step_with for one `episode` process."""
    cmd = ["valgrind", "--tool=callgrind", "--callgrind-out-file=/dev/null",
           "--toggle-collect=*Env*step_with*"] + args
    m = REFS.search(bench.run_checked(cmd).stderr)
    if not m:
        raise SystemExit(f"no instruction count in valgrind's output: {' '.join(cmd)}")
    return int(m.group(1).replace(",", ""))


def step_lines(args):
    return bench.run_checked(args + ["--json"]).stdout


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--bin", action="append", default=[], help="gridsentry binary (repeatable; first = baseline)")
    ap.add_argument("--cases", default=",".join(bench.CASES))
    ap.add_argument("--episodes", type=int, default=20, help="random-action episodes per case")
    ap.add_argument("--seed", type=int, default=0, help="seed of the first random sequence (episode i: seed + i)")
    ap.add_argument("--json", default=None)
    a = ap.parse_args()
    if shutil.which("valgrind") is None:
        raise SystemExit("valgrind not found (Debian: apt-get install valgrind)")
    binaries = [Path(b) for b in (a.bin or [bench.DEFAULT_BIN])]
    for b in binaries:
        if not b.exists():
            raise SystemExit(f"no binary {b}")
    cases = [c for c in a.cases.split(",") if c]
    for c in cases:
        if c not in bench.CASES:
            raise SystemExit(f"unknown case {c!r} (known: {', '.join(bench.CASES)})")

    warnings.filterwarnings("ignore")
    import grid2op

    rows = []
    tmp = Path(tempfile.mkdtemp(prefix="gs_instr_"))
    try:
        for case in cases:
            ds_rel, cap = bench.CASES[case]
            ds = REPO / ds_rel
            env = grid2op.make(str(ds))
            T = int(env.chronics_handler.max_timestep())
            T = min(T, cap) if cap is not None else T
            env.reset(seed=0, options={"time serie id": bench.CHRONIC_INDEX, "max step": T})
            chronic = os.path.basename(str(env.chronics_handler.get_id()).rstrip("/"))
            masks = bench.sub_line_masks(env)
            files = []
            for i in range(a.episodes):
                seq, _ = bench.plain_sequence(env, masks, T, a.seed + i)
                f = tmp / f"{case}_{i}.jsonl"
                f.write_text("".join(json.dumps(d, separators=(",", ":")) + "\n" for d in seq))
                files.append(f)
            env.close()
            for agent, actions in (("do-nothing", [None]), ("random", files)):
                row = {"case": case, "agent": agent, "episodes": len(actions), "chronic": chronic,
                       "instructions": [], "steps": None}
                outputs = []  # per binary: each episode's `episode --json` output
                for b in binaries:
                    args = [episode_args(b, ds, chronic, T, f) for f in actions]
                    row["instructions"].append(sum(instructions(x) for x in args))
                    outputs.append([step_lines(x) for x in args])
                row["steps"] = sum(1 for out in outputs[0] for line in out.splitlines() if '"step"' in line)
                if len(binaries) > 1:
                    row["identical"] = [out == outputs[0] for out in outputs[1:]]
                rows.append(row)
                print(f"{case} {agent}: {row['steps']} steps, instructions "
                      + " / ".join(f"{n:,}" for n in row["instructions"]), flush=True)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)

    print()
    print("Instructions inside Env::step_with (callgrind), per binary:")
    for i, b in enumerate(binaries):
        print(f"  [{i}] {b}")
    head = "| case | agent | episodes | steps | " + " | ".join(
        f"[{i}] instr. / step" for i in range(len(binaries)))
    if len(binaries) > 1:
        head += " | " + " | ".join(f"[{i}] vs [0]" for i in range(1, len(binaries)))
        head += " | " + " | ".join(f"[{i}] identical" for i in range(1, len(binaries)))
    print(head + " |")
    print("|" + "---|" * (head.count("|")))
    for r in rows:
        per = [n / max(r["steps"], 1) for n in r["instructions"]]
        cells = [r["case"], r["agent"], str(r["episodes"]), str(r["steps"])] + [f"{p:,.0f}" for p in per]
        if len(binaries) > 1:
            cells += [f"{100 * (n / r['instructions'][0] - 1):+.1f} %" for n in r["instructions"][1:]]
            cells += ["yes" if same else "**no**" for same in r["identical"]]
        print("| " + " | ".join(cells) + " |")
    if a.json:
        Path(a.json).write_text(json.dumps({"binaries": [str(b) for b in binaries], "rows": rows}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
