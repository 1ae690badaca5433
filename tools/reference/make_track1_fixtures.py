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
import argparse
import bz2
import itertools
import json
import os
import sys
import time
import warnings

import numpy as np

warnings.filterwarnings("ignore")

import grid2op  # noqa: E402
from grid2op.Agent import RecoPowerlineAgent  # noqa: E402
from grid2op.Opponent import WeightedRandomOpponent, get_kwargs_no_opponent  # noqa: E402
from grid2op.Reward import L2RPNReward  # noqa: E402
from lightsim2grid import LightSimBackend  # noqa: E402

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))
DATASET = "l2rpn_neurips_2020_track1"
DATA = os.path.join(ROOT, "data", DATASET)
OUT = os.path.join(ROOT, "tests", "fixtures", "env", "track1")
SOURCE = f"grid2op {grid2op.__version__} + lightsim2grid 1.2.0"

STEP_KEYS = [
    "step", "action", "reward", "reward_l2rpn", "done", "exception", "is_illegal", "is_ambiguous",
    "failed_redispatching", "rho", "line_status", "topo_vect", "gen_p", "actual_dispatch",
    "target_dispatch", "timestep_overflow", "time_before_cooldown_line", "time_before_cooldown_sub",
    "time_next_maintenance", "duration_next_maintenance", "disc_lines", "opponent_attack_line",
    "opponent_attack_duration", "opponent_budget", "opponent_draws",
]
OBS_KEYS = [
    "rho", "line_status", "topo_vect", "gen_p", "actual_dispatch", "target_dispatch",
    "timestep_overflow", "time_before_cooldown_line", "time_before_cooldown_sub",
    "time_next_maintenance", "duration_next_maintenance",
]


def f32list(a):
    """float32 values as their shortest decimal (exact float32 round trip)."""
    return [float(str(np.float32(x))) for x in np.asarray(a, dtype=np.float32).ravel()]


def ilist(a):
    return [int(x) for x in np.asarray(a).ravel()]


def blist(a):
    return [bool(x) for x in np.asarray(a).ravel()]


def to_g2op(d):
    out = {}
    for k, v in d.items():
        if k in ("set_bus", "change_bus") and isinstance(v, dict) and "substations_id" in v:
            v = dict(v)
            v["substations_id"] = [(int(s), list(t)) for s, t in v["substations_id"]]
        out[k] = v
    return out


class DrawRecorder:
    """Stands in for the opponent's numpy RandomState: forwards every draw, records what it gave."""

    def __init__(self, prng):
        self.prng = prng
        self.log = []

    def randint(self, *args, **kwargs):
        v = self.prng.randint(*args, **kwargs)
        self.log.append(["delay", int(v)])
        return v

    def choice(self, a, *args, **kwargs):
        v = self.prng.choice(a, *args, **kwargs)
        line = np.nonzero(np.asarray(v.line_set_status))[0]
        assert len(line) == 1, line
        self.log.append(["line", int(line[0])])
        return v

    def __getattr__(self, name):
        return getattr(self.prng, name)


def make_env(opponent):
    kw = dict(backend=LightSimBackend(), other_rewards={"l2rpn": L2RPNReward})
    if not opponent:
        kw.update(get_kwargs_no_opponent())
    return grid2op.make(DATA, **kw)


def obs_fields(obs):
    return {
        "rho": f32list(obs.rho),
        "line_status": blist(obs.line_status),
        "topo_vect": ilist(obs.topo_vect),
        "gen_p": f32list(obs.gen_p),
        "actual_dispatch": f32list(obs.actual_dispatch),
        "target_dispatch": f32list(obs.target_dispatch),
        "timestep_overflow": ilist(obs.timestep_overflow),
        "time_before_cooldown_line": ilist(obs.time_before_cooldown_line),
        "time_before_cooldown_sub": ilist(obs.time_before_cooldown_sub),
        "time_next_maintenance": ilist(obs.time_next_maintenance),
        "duration_next_maintenance": ilist(obs.duration_next_maintenance),
    }


def budget_of(env):
    return float(env._oppSpace.budget) if env._oppSpace is not None else None


def reset_line(obs, env, draws):
    rec = {
        "step": int(obs.current_step), "action": None, "reward": None, "reward_l2rpn": None,
        "done": False, "exception": [], "is_illegal": False, "is_ambiguous": False,
        "failed_redispatching": False,
    }
    rec.update(obs_fields(obs))
    rec.update({"disc_lines": None, "opponent_attack_line": [], "opponent_attack_duration": 0,
                "opponent_budget": budget_of(env), "opponent_draws": draws})
    return {k: rec[k] for k in STEP_KEYS}


def step_line(t, action_dict, obs, reward, done, info, env, draws):
    exc = [str(e) for e in info["exception"]]
    game_over = bool(done) and len(exc) > 0
    assert int(obs.current_step) == t, (obs.current_step, t)
    att = info.get("opponent_attack_line")
    rec = {
        "step": t, "action": action_dict, "reward": float(np.float32(reward)),
        "reward_l2rpn": float(np.float32(info["rewards"]["l2rpn"])), "done": bool(done),
        "exception": exc, "is_illegal": bool(info["is_illegal"]),
        "is_ambiguous": bool(info["is_ambiguous"]),
        "failed_redispatching": bool(info["failed_redispatching"]),
    }
    if game_over:
        rec.update({k: None for k in OBS_KEYS})
    else:
        rec.update(obs_fields(obs))
    rec.update({
        "disc_lines": ilist(info["disc_lines"]),
        "opponent_attack_line": [] if att is None else ilist(np.nonzero(np.asarray(att))[0]),
        "opponent_attack_duration": int(info.get("opponent_attack_duration") or 0),
        "opponent_budget": budget_of(env),
        "opponent_draws": draws,
    })
    return {k: rec[k] for k in STEP_KEYS}, game_over


def reco_dict(act):
    ls = np.asarray(act.line_set_status)
    ids = np.nonzero(ls)[0]
    if len(ids) == 0:
        return {}
    assert len(ids) == 1 and ls[ids[0]] == 1, ls
    return {"set_line_status": [[int(ids[0]), 1]]}


def header_of(name, env, chronic_index, agent, opponent, notes):
    h = {
        "fixture": name, "dataset": DATASET,
        "chronic": os.path.basename(str(env.chronics_handler.get_id())),
        "chronic_index": chronic_index, "max_step": None, "seed": 0, "agent": agent,
        "source": SOURCE, "survived": None, "steps": None, "notes": notes,
        "parameters": env.parameters.to_dict(),
        "name_line": [str(n) for n in env.name_line],
        "name_gen": [str(n) for n in env.name_gen],
        "name_load": [str(n) for n in env.name_load],
        "opponent": None,
    }
    if opponent:
        assert env._opponent_class is WeightedRandomOpponent
        kw = env._kwargs_opponent
        h["opponent"] = {
            "opponent_class": "WeightedRandomOpponent",
            "opponent_budget_class": env._opponent_budget_class.__name__,
            "opponent_attack_cooldown": int(env._opponent_attack_cooldown),
            "opponent_attack_duration": int(env._opponent_attack_duration),
            "opponent_budget_per_ts": float(env._opponent_budget_per_ts),
            "opponent_init_budget": float(env._opponent_init_budget),
            "lines_attacked": list(kw["lines_attacked"]),
            "lines_attacked_ids": [int(np.nonzero(env.name_line == n)[0][0])
                                   for n in kw["lines_attacked"]],
            "rho_normalization": [float(x) for x in kw["rho_normalization"]],
            "attack_period": int(kw["attack_period"]),
        }
    return h


def run(name, chronic_index, agent, n_steps=None, opponent=False, script=None, notes=""):
    env = make_env(opponent)
    obs = env.reset(seed=0, options={"time serie id": chronic_index})
    recorder = None
    if opponent:
        recorder = DrawRecorder(env._opponent.space_prng)
        env._opponent.space_prng = recorder
    header = header_of(name, env, chronic_index, agent, opponent, notes)
    lines = [reset_line(obs, env, [] if opponent else None)]
    agent_obj = RecoPowerlineAgent(env.action_space) if agent == "reconnect" else None
    survived, reward, done, t = 0, 0.0, False, 0
    while not done:
        t += 1
        if n_steps is not None and t > n_steps:
            break
        if agent == "do-nothing":
            ad = {}
        elif agent == "reconnect":
            ad = reco_dict(agent_obj.act(obs, reward, done))
        else:
            ad = script.get(t, {})
        act = env.action_space(to_g2op(ad))
        if recorder is not None:
            recorder.log = []
        obs, reward, done, info = env.step(act)
        draws = list(recorder.log) if recorder is not None else None
        rec, game_over = step_line(t, ad, obs, reward, done, info, env, draws)
        lines.append(rec)
        if not game_over:
            survived = t
    header["survived"] = survived
    header["steps"] = len(lines) - 1
    os.makedirs(OUT, exist_ok=True)
    path = os.path.join(OUT, name + ".jsonl.bz2")
    text = json.dumps(header) + "\n" + "".join(json.dumps(r) + "\n" for r in lines)
    with open(path, "wb") as fh:
        fh.write(bz2.compress(text.encode(), compresslevel=9))
    env.close()
    return header, lines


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
    env = make_env(False)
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


def summary(header, lines):
    att = []
    prev = []
    for r in lines[1:]:
        if r["opponent_attack_line"] and r["opponent_attack_line"] != prev:
            att.append(f"t{r['step']}:{r['opponent_attack_line']}")
        prev = r["opponent_attack_line"]
    flags = []
    for key in ("is_illegal", "is_ambiguous", "failed_redispatching"):
        ts = [r["step"] for r in lines[1:] if r[key]]
        if ts:
            flags.append(f"{key}@{ts}")
    if att:
        flags.append("attacks " + " ".join(att))
    if lines[-1]["exception"]:
        flags.append("game over: " + lines[-1]["exception"][0][:60])
    return (f"{header['fixture']}: steps={header['steps']} survived={header['survived']} "
            f"sum_reward={sum(r['reward'] for r in lines[1:]):.4f} " + "; ".join(flags))


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--only", nargs="+", metavar="NAME")
    ap.add_argument("--list", action="store_true")
    args = ap.parse_args()
    specs = fixture_specs()
    scripted = ["scripted_track1_topology", "scripted_track1_lines", "scripted_track1_redispatch",
                "scripted_track1_mixed"]
    names = list(specs) + scripted
    if args.list:
        print("\n".join(names))
        return 0
    wanted = args.only or names
    bad = [n for n in wanted if n not in names]
    if bad:
        print(f"unknown fixture(s): {bad}; known: {names}", file=sys.stderr)
        return 2
    if any(n in scripted for n in wanted):
        for n, (chronic, steps, script, notes) in scripts().items():
            specs[n] = dict(chronic_index=chronic, agent="scripted", n_steps=steps, script=script,
                            notes=notes + f" Stopped after {steps} steps unless game over.")
    for n in wanted:
        t0 = time.time()
        header, lines = run(n, **specs[n])
        print(summary(header, lines) + f" [{time.time() - t0:.1f}s]", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
