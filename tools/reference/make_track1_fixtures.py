#!/usr/bin/env python3
"""Generate the l2rpn_neurips_2020_track1 reference fixtures (tests/fixtures/env/track1/*.jsonl.bz2).

Run from the repository root with the project venv:

    .venv/bin/python tools/reference/make_track1_fixtures.py            # all fixtures
    .venv/bin/python tools/reference/make_track1_fixtures.py --only dn_track1_0 scripted_track1_lines
    .venv/bin/python tools/reference/make_track1_fixtures.py --list

Versions: grid2op 1.12.6, lightsim2grid 1.2.0 (tools/requirements.txt).

Every env is `grid2op.make(<repo>/data/l2rpn_neurips_2020_track1, backend=LightSimBackend(),
other_rewards={"l2rpn": L2RPNReward}[, **get_kwargs_no_opponent()])`, so the parameters are the
dataset's own (grid2op applies the "competition" level of its difficulty_levels.json), and every
episode starts with `env.reset(seed=0, options={"time serie id": k})`.

The format is the one of make_env_fixtures.py (tests/fixtures/env/README.md) with three changes that
keep the files small: floats are written as the shortest decimal of their float32 value (grid2op's
observations are float32), only the keys of STEP_KEYS are kept, and the files are bzip2-compressed.
The header also holds grid2op's element names and its parameters (`parameters`: env.parameters.to_dict()),
so the Rust side can check that it reads the same grid and rules.

Opponent fixtures (`opponent` non-null in the header) keep grid2op's WeightedRandomOpponent of the
dataset's config.py. The opponent's random draws (numpy RandomState of the opponent) are recorded as
they happen: per step, `opponent_draws` lists ["delay", k] for each `randint(attack_period)` (the
attack falls k steps later, WeightedRandomOpponent.attack) and ["line", id] for each weighted
`choice` (the attacked line's id). `opponent_budget` is OpponentSpace.budget after the step.
A Rust test replays these draws and checks the attack steps, lines, durations and budget.

Two full runs give byte-identical files (bzip2 is deterministic; the only RNG is grid2op's, seeded
by reset(seed=0)).
"""
import itertools
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import fixture_common as fc  # noqa: E402

from grid2op.Opponent import WeightedRandomOpponent  # noqa: E402

DATASET = "l2rpn_neurips_2020_track1"
DATA = os.path.join(fc.ROOT, "data", DATASET)
OUT = os.path.join(fc.ROOT, "tests", "fixtures", "env", "track1")


def header_of(name, env, chronic_index, agent, opponent, notes):
    h = fc.header(name, DATASET, env, chronic_index, 0, agent, notes)
    if opponent:
        assert env._opponent_class is WeightedRandomOpponent
        kw = env._kwargs_opponent
        h["opponent"] = {
            **fc.opponent_header(env, "WeightedRandomOpponent"),
            "rho_normalization": [float(x) for x in kw["rho_normalization"]],
            "attack_period": int(kw["attack_period"]),
        }
    return h


def run(name, chronic_index, agent, n_steps=None, opponent=False, script=None, notes="", out=OUT):
    env = fc.make_env(DATA, opponent)
    obs = env.reset(seed=0, options={"time serie id": chronic_index})
    recorder = fc.record_draws(env) if opponent else None
    header = header_of(name, env, chronic_index, agent, opponent, notes)
    return fc.play_and_write(out, name, env, obs, header, agent, script, recorder, n_steps, opponent)


# ----------------------------------------------------------------------------------------------
# scripted sequences. Substation splits are found by a fixed search (first assignment, in
# itertools order, with two to three elements of which at least one line on busbar 2 and a line
# left on busbar 1, that grid2op's obs.simulate on the reset observation of chronic 0 does not end
# in a game over), so the scripts follow from grid2op and the dataset alone.
# ----------------------------------------------------------------------------------------------
def find_split(env, obs, sub):
    n = int(env.sub_info[sub])
    pos = env.sub_info[:sub].sum()
    kinds = []
    for k in range(n):
        g = pos + k
        kinds.append("line" if (g in env.line_or_pos_topo_vect or g in env.line_ex_pos_topo_vect)
                     else "other")
    for size in (2, 3):
        for combo in itertools.combinations(range(n), size):
            topo = [2 if k in combo else 1 for k in range(n)]
            lines2 = [k for k in combo if kinds[k] == "line"]
            lines1 = [k for k in range(n) if k not in combo and kinds[k] == "line"]
            if not lines2 or not lines1:
                continue
            act = env.action_space({"set_bus": {"substations_id": [(sub, topo)]}})
            _, _, done, info = obs.simulate(act)
            if not done and not info["exception"]:
                return topo
    raise RuntimeError(f"no split found for substation {sub}")


def scripts():
    env = fc.make_env(DATA, False)
    obs = env.reset(seed=0, options={"time serie id": 0})
    s16, s23, s26, s21 = (find_split(env, obs, s) for s in (16, 23, 26, 21))
    ones = lambda s: [1] * int(env.sub_info[s])  # noqa: E731
    flip26 = [v == 2 for v in s26]
    env.close()
    topology = {
        3: {"set_bus": {"substations_id": [[16, s16]]}},
        4: {"set_bus": {"substations_id": [[16, ones(16)]]}},
        5: {"set_bus": {"substations_id": [[23, s23]]}},
        6: {"set_bus": {"substations_id": [[16, ones(16)]]}},
        7: {"set_bus": {"substations_id": [[16, ones(16)]]}},
        9: {"change_bus": {"substations_id": [[26, flip26]]}},
        12: {"set_bus": {"substations_id": [[21, s21]]}},
        14: {"set_bus": {"substations_id": [[23, ones(23)]]}},
        16: {"change_bus": {"substations_id": [[26, flip26]]}},
        18: {"set_bus": {"substations_id": [[21, ones(21)], [16, s16]]}},
        20: {"set_bus": {"substations_id": [[16, s16]]}},
        24: {"set_bus": {"substations_id": [[21, ones(21)]]}},
        28: {"set_bus": {"substations_id": [[16, ones(16)]]}},
    }
    lines = {
        2: {"set_line_status": [[30, -1]]},
        3: {"set_line_status": [[30, 1]]},
        5: {"set_line_status": [[30, 1]]},
        6: {"set_line_status": [[30, 1]]},
        9: {"change_line_status": [30]},
        13: {"change_line_status": [30]},
        15: {"set_line_status": [[12, -1], [20, -1]]},
        18: {"set_line_status": [[45, -1]]},
        23: {"set_bus": {"lines_ex_id": [[45, 2]]}},
        26: {"set_bus": {"lines_ex_id": [[45, 1]]}},
        30: {"set_bus": {"lines_or_id": [[9, -1]]}},
        35: {"set_bus": {"lines_or_id": [[9, 1]]}},
        38: {"change_bus": {"lines_or_id": [22]}},
        42: {"change_bus": {"lines_or_id": [22]}},
    }
    redispatch = {
        2: {"redispatch": [[3, 5.0]]},
        3: {"redispatch": [[21, -4.0]]},
        5: {"redispatch": [[3, 5.0], [20, 3.0]]},
        8: {"redispatch": [[19, 2.0]]},
        10: {"redispatch": [[3, -10.0]]},
        12: {"redispatch": [[0, 1.4]]},
        14: {"redispatch": [[1, 3.0]]},
        16: {"redispatch": [[21, 12.0]]},
        18: {"redispatch": [[21, 4.0], [0, -1.4]]},
        22: {"redispatch": [[20, -3.0], [19, -2.0]]},
    }
    mixed = {
        2: {"set_bus": {"substations_id": [[16, s16]]}, "redispatch": [[3, 4.0]]},
        6: {"set_line_status": [[30, -1]]},
        8: {"redispatch": [[21, -5.0]]},
        11: {"set_line_status": [[30, 1]], "set_bus": {"substations_id": [[23, s23]]}},
        15: {"set_bus": {"substations_id": [[16, ones(16)]]}},
        19: {"redispatch": [[3, -4.0], [21, 5.0]]},
        24: {"set_bus": {"substations_id": [[23, ones(23)]]}},
    }
    return {
        "scripted_track1_topology": (0, 40, topology,
                                     f"splits found by find_split: sub16 {s16}, sub23 {s23}, "
                                     f"sub26 {s26}, sub21 {s21}; cooldown_sub 3 makes t=4 illegal, "
                                     "t=7 legal; t=18 two substations (illegal)."),
        "scripted_track1_lines": (0, 50, lines,
                                  "line 30 off/on with cooldown_line 3 (t=3/5 illegal), "
                                  "change_line_status, two lines at once (illegal), attackable "
                                  "line 45 off then back via set_bus ex=2, line 9 off/on via "
                                  "set_bus on its origin, change_bus on line 22's origin."),
        "scripted_track1_redispatch": (1, 40, redispatch,
                                       "redispatch on hydro 3, thermal 0/20/21, nuclear 19; t=10 "
                                       "-10 on gen 3 (ramp 10.4), t=14 wind gen 1 (ambiguous), "
                                       "t=16 +12 on gen 21 (> ramp 9.9, ambiguous)."),
        "scripted_track1_mixed": (0, 40, mixed,
                                  "topology + redispatch in one action, line ops, sub 23 back "
                                  "at t=24."),
    }


def fixture_specs():
    specs = {}
    for k in range(2):
        specs[f"dn_track1_{k}"] = dict(chronic_index=k, agent="do-nothing",
                                       notes="do-nothing, opponent off, whole episode")
        specs[f"dn_opponent_track1_{k}"] = dict(
            chronic_index=k, agent="do-nothing", opponent=True,
            notes="do-nothing with the dataset's WeightedRandomOpponent, whole episode")
        specs[f"reco_opponent_track1_{k}"] = dict(
            chronic_index=k, agent="reconnect", opponent=True,
            notes="grid2op RecoPowerlineAgent with the dataset's WeightedRandomOpponent")
    return specs


SCRIPTED = ["scripted_track1_topology", "scripted_track1_lines", "scripted_track1_redispatch",
            "scripted_track1_mixed"]


def main():
    specs = fixture_specs()

    def generate(n, out):
        if n in SCRIPTED and n not in specs:
            for k, (chronic, steps, script, notes) in scripts().items():
                specs[k] = dict(chronic_index=chronic, agent="scripted", n_steps=steps, script=script,
                                notes=notes + f" Stopped after {steps} steps unless game over.")
        return fc.summary(*run(n, **specs[n], out=out))

    return fc.main(__doc__, list(specs) + SCRIPTED, OUT, generate)


if __name__ == "__main__":
    sys.exit(main())
