#!/usr/bin/env python3
"""Generate the tiny-redispatch ambiguity fixture (tests/fixtures/env/tiny_redispatch_ambiguity.json).

Run from the repository root with the project venv:

    .venv/bin/python tools/reference/make_tiny_redispatch_fixture.py
    .venv/bin/python tools/reference/make_tiny_redispatch_fixture.py --out /tmp/fx   # to compare

Versions: grid2op 1.12.6, lightsim2grid 1.2.0 (tools/requirements.txt). About 5 s on 2 cores.

What it pins: grid2op's ambiguity rules for a redispatch on a generator that is not
dispatchable (`BaseAction._check_for_ambiguity`): it is refused as "a redispatching action on a
non redispatchable generator" only when |delta| >= 1e-7 (float32), and every generator's delta,
dispatchable or not, is checked against its ramps (`delta > gen_max_ramp_up`, `-delta >
gen_max_ramp_down`). On the shipped grids wind and solar generators have ramps of 0, so the ramp
rule refuses any delta != 0 on them anyway; the fixture therefore runs on a copy of
l2rpn_case14_sandbox whose wind generator `gen_5_2` (index 2) is given ramps of 5 MW (the solar
`gen_5_3`, index 3, keeps its ramps of 0), written to a temporary folder with the chronics
linked. Each case is a fresh `env.reset(seed=0, options={"time serie id": 0})` and one
`env.step` of the case's action: the fixture records `action.is_ambiguous()` (its exception's
class) and, for a second action built from the same dict, the step's `info["is_ambiguous"]`.

Format: one JSON object: `fixture`, `dataset`, `source`, `edits` (generator index -> the ramps
written), `gen_max_ramp_up`, `gen_max_ramp_down`, `gen_redispatchable` (as grid2op read them),
and `cases`: [{"action", "ambiguous", "exception", "step_is_ambiguous"}].
"""
import json
import os
import shutil
import sys
import tempfile
import warnings

warnings.filterwarnings("ignore")

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import fixture_common as fc  # noqa: E402

ROOT = fc.ROOT
OUT = os.path.join(ROOT, "tests", "fixtures", "env")
NAME = "tiny_redispatch_ambiguity"
DATASET = "l2rpn_case14_sandbox"
# generator index -> (max_ramp_up, max_ramp_down) written into the copy's prods_charac.csv
EDITS = {2: (5.0, 5.0)}
CASES = [
    [[2, 5e-8]], [[2, -5e-8]], [[2, 9e-8]], [[2, 1e-7]], [[2, -1e-7]], [[2, 2e-7]],
    [[2, 4.0]], [[2, 6.0]], [[3, 5e-8]], [[3, -5e-8]], [[3, 2e-7]], [[5, 5e-8]],
    [[5, 5e-8], [2, 5e-8]],
]


def edited_copy(tmp):
    src = os.path.join(ROOT, "data", DATASET)
    dst = os.path.join(tmp, DATASET)
    os.makedirs(dst)
    for entry in os.listdir(src):
        if entry == "chronics":
            os.symlink(os.path.join(src, entry), os.path.join(dst, entry))
        elif entry != "prods_charac.csv":
            shutil.copy(os.path.join(src, entry), dst)
    with open(os.path.join(src, "prods_charac.csv")) as f:
        rows = f.read().splitlines()
    head = rows[0].split(",")
    up, down = head.index("max_ramp_up"), head.index("max_ramp_down")
    for g, (ru, rd) in EDITS.items():
        cells = rows[1 + g].split(",")
        cells[up], cells[down] = repr(ru), repr(rd)
        rows[1 + g] = ",".join(cells)
    with open(os.path.join(dst, "prods_charac.csv"), "w") as f:
        f.write("\n".join(rows) + "\n")
    return dst


def generate(out):
    with tempfile.TemporaryDirectory() as tmp:
        env = fc.make_env(edited_copy(tmp), opponent=False)
        cls = type(env)
        cases = []
        for pairs in CASES:
            ad = {"redispatch": pairs}
            env.reset(seed=0, options={"time serie id": 0})
            amb, exc = env.action_space(ad).is_ambiguous()
            # a fresh action for the step: after is_ambiguous() has been called on an action,
            # grid2op 1.12.6's step no longer reports that action as ambiguous
            _, _, _, info = env.step(env.action_space(ad))
            cases.append({"action": ad, "ambiguous": bool(amb),
                          "exception": type(exc).__name__ if exc is not None else None,
                          "step_is_ambiguous": bool(info["is_ambiguous"])})
        doc = {
            "fixture": NAME, "dataset": DATASET, "source": fc.SOURCE,
            "edits": {str(g): list(r) for g, r in EDITS.items()},
            "gen_max_ramp_up": [float(x) for x in cls.gen_max_ramp_up],
            "gen_max_ramp_down": [float(x) for x in cls.gen_max_ramp_down],
            "gen_redispatchable": [bool(x) for x in cls.gen_redispatchable],
            "cases": cases,
        }
        env.close()
    os.makedirs(out, exist_ok=True)
    path = os.path.join(out, NAME + ".json")
    with open(path, "w") as f:
        json.dump(doc, f, indent=1)
        f.write("\n")
    amb = sum(c["ambiguous"] for c in cases)
    return f"{path}: {len(cases)} cases, {amb} ambiguous"


def main():
    import argparse
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default=OUT, help="output folder (default: the committed one)")
    print(generate(ap.parse_args().out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
