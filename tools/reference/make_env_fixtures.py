#!/usr/bin/env python3
"""Generate environment-rule reference fixtures for gridsentry (tests/fixtures/env/*.jsonl).

Run from the repository root with the project venv:

    .venv/bin/python tools/reference/make_env_fixtures.py                 # all fixtures
    .venv/bin/python tools/reference/make_env_fixtures.py --only dn_sandbox_0000 scripted_redispatch
    .venv/bin/python tools/reference/make_env_fixtures.py --list          # names only

Versions: grid2op 1.12.6, lightsim2grid 1.2.0, pandapower 3.5.6, numpy 2.4.6, Python 3.11.7
(tools/requirements.txt). Takes about 20 s on 2 cores (all 15 fixtures).

Every env is built as `grid2op.make(<repo>/data/<dataset>, backend=LightSimBackend(),
other_rewards={"l2rpn": L2RPNReward}, **opponent_kwargs)` and every episode starts with
`env.reset(seed=0, options={"time serie id": k[, "max step": N]})`.

Determinism: the only random number generator is grid2op's (seeded by reset(seed=0)); it is used by
the RandomLineOpponent only. LightSim's Newton solver and scipy's SLSQP (redispatch) are
deterministic. Two full runs give byte-identical files. Floats are written with Python's json repr
(shortest round-trip repr of the float64), so the float32 grid2op values are exact: e.g. the
float32 a_or 162.33999633789062 is written as that float64.

File format (JSON Lines; see tests/fixtures/env/README.md)
------------------------------------------------------------
Line 1: header {"fixture", "dataset", "chronic" (folder name), "chronic_index", "max_step"
(the "max step" reset option or null), "seed", "opponent" (null or the make() opponent kwargs, classes
as names), "agent" ("do-nothing" | "reconnect" | "scripted"), "source", "survived", "steps",
"notes", and, where relevant, "thermal_limits" / "thermal_limits_set" / "construction_errors" /
"reco_multi_candidate_steps"}.
  * survived = number of steps that did not end in a game over (= the episode length or the number
    of scripted steps when there is no game over). steps = number of step lines after t=0.
Lines 2...: one object per t = 0, 1, 2, ... with the keys of STEP_KEYS, in that order.
  * t=0 is the reset observation: action/reward/reward_l2rpn/disc_lines are null, the flags false,
    exception [], opponent_attack_line [], opponent_attack_duration 0.
  * step = obs.current_step after the step (checked to equal the loop counter t); on a game-over
    step it is t (grid2op's game-over obs also has current_step == t).
  * action = the JSON action dict; {} for do-nothing. It is passed to env.action_space(to_g2op(d)),
    where to_g2op only turns the [sub_id, topo] pairs of "substations_id" into tuples (grid2op
    rejects lists there: "When provided a list, it should be a list of tuples").
  * reward = env reward (RedispReward); reward_l2rpn = info["rewards"]["l2rpn"] (L2RPNReward).
  * exception = [str(e) for e in info["exception"]]; disc_lines = list(info["disc_lines"]);
    opponent_attack_line = ids where info["opponent_attack_line"] is True ([] if None);
    opponent_attack_duration = info["opponent_attack_duration"].
  * rho, a_or, line_status, topo_vect, gen_p, actual_dispatch, target_dispatch, timestep_overflow,
    time_before_cooldown_line, time_before_cooldown_sub come from the obs; they are null on a
    game-over step (done with a non-empty exception), whose obs is grid2op's invalid "game over" obs.

Agents
------
* do-nothing: env.action_space({}) every step.
* reconnect: grid2op's RecoPowerlineAgent (GreedyAgent: candidate = every disconnected line with
  cooldown 0, set_line_status +1; if several, the one with the best obs.simulate reward; do-nothing
  only if there is no candidate). The chosen action is recorded as {"set_line_status": [[l, 1]]}
  and that dict is what is passed to the env (checked equal to the agent's action). Steps where more
  than one candidate existed (so simulate decided) are listed in "reco_multi_candidate_steps".
* scripted: the dicts in SCRIPTS below at the given t, do-nothing otherwise.

Special cases
-------------
* scripted_ambiguous, t=4: {"set_bus": {"lines_or_id": [[4, 3]]}} cannot be built: grid2op's
  env.action_space(...) raises AmbiguousAction ("new_bus should be between -1 and 2 found 3").
  The error is stored in header "construction_errors" and that step is run as do-nothing (so the
  line shows is_ambiguous false and a normal reward). Same for the set_bus -2 at t=16.
* scripted_overflow / scripted_hard_overflow: the thermal limits are changed with
  env.set_thermal_limit(tl) AFTER reset (between the t=0 obs and step 1), as in spec 9.5, so the t=0
  line's rho uses the dataset limits and every later step uses header "thermal_limits" (read back
  with env.get_thermal_limit(), float32 values).
"""
import argparse
import json
import math
import os
import sys
import time
import warnings

import numpy as np

warnings.filterwarnings("ignore")

import grid2op  # noqa: E402
from grid2op.Action import PowerlineSetAction  # noqa: E402
from grid2op.Agent import RecoPowerlineAgent  # noqa: E402
from grid2op.Exceptions import AmbiguousAction  # noqa: E402
from grid2op.Opponent import BaseActionBudget, RandomLineOpponent  # noqa: E402
from grid2op.Reward import L2RPNReward  # noqa: E402
from lightsim2grid import LightSimBackend  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from fixture_common import ROOT, SOURCE, blist, ilist, to_g2op  # noqa: E402,F401

DATA = os.path.join(ROOT, "data")
OUT = os.path.join(ROOT, "tests", "fixtures", "env")

STEP_KEYS = [
    "step", "action", "reward", "reward_l2rpn", "done", "exception", "is_illegal", "is_ambiguous",
    "failed_redispatching", "rho", "a_or", "line_status", "topo_vect", "gen_p", "actual_dispatch",
    "target_dispatch", "timestep_overflow", "time_before_cooldown_line", "time_before_cooldown_sub",
    "disc_lines", "opponent_attack_line", "opponent_attack_duration",
]
OBS_KEYS = [
    "rho", "a_or", "line_status", "topo_vect", "gen_p", "actual_dispatch", "target_dispatch",
    "timestep_overflow", "time_before_cooldown_line", "time_before_cooldown_sub",
]

# spec 7.1 / 9.4: the rte_case14_opponent settings, also used on the sandbox.
LINES_ATTACKED = ["1_3_3", "1_4_4", "3_6_15", "9_10_12", "11_12_13", "12_13_14"]
OPPONENT_HEADER = {
    "opponent_class": "RandomLineOpponent",
    "opponent_budget_class": "BaseActionBudget",
    "opponent_action_class": "PowerlineSetAction",
    "opponent_attack_cooldown": 288,
    "opponent_attack_duration": 48,
    "opponent_budget_per_ts": 0.5,
    "opponent_init_budget": 0.0,
    "kwargs_opponent": {"lines_attacked": LINES_ATTACKED},
}
OPPONENT_MAKE_KWARGS = dict(
    opponent_class=RandomLineOpponent,
    opponent_budget_class=BaseActionBudget,
    opponent_action_class=PowerlineSetAction,
    opponent_attack_cooldown=288,
    opponent_attack_duration=48,
    opponent_budget_per_ts=0.5,
    opponent_init_budget=0.0,
    kwargs_opponent={"lines_attacked": LINES_ATTACKED},
)


# ----------------------------------------------------------------------------------------------
# helpers
# ----------------------------------------------------------------------------------------------
def flist(a):
    return [float(x) for x in np.asarray(a).ravel()]


def make_env(dataset, opponent=False):
    kw = dict(backend=LightSimBackend(), other_rewards={"l2rpn": L2RPNReward})
    if opponent:
        kw.update(OPPONENT_MAKE_KWARGS)
    return grid2op.make(os.path.join(DATA, dataset), **kw)


def obs_fields(obs):
    return {
        "rho": flist(obs.rho),
        "a_or": flist(obs.a_or),
        "line_status": blist(obs.line_status),
        "topo_vect": ilist(obs.topo_vect),
        "gen_p": flist(obs.gen_p),
        "actual_dispatch": flist(obs.actual_dispatch),
        "target_dispatch": flist(obs.target_dispatch),
        "timestep_overflow": ilist(obs.timestep_overflow),
        "time_before_cooldown_line": ilist(obs.time_before_cooldown_line),
        "time_before_cooldown_sub": ilist(obs.time_before_cooldown_sub),
    }


def reset_line(obs):
    rec = {
        "step": int(obs.current_step), "action": None, "reward": None, "reward_l2rpn": None,
        "done": False, "exception": [], "is_illegal": False, "is_ambiguous": False,
        "failed_redispatching": False,
    }
    rec.update(obs_fields(obs))
    rec.update({"disc_lines": None, "opponent_attack_line": [], "opponent_attack_duration": 0})
    return {k: rec[k] for k in STEP_KEYS}


def step_line(t, action_dict, obs, reward, done, info):
    exc = [str(e) for e in info["exception"]]
    game_over = bool(done) and len(exc) > 0
    # holds on game-over steps too (grid2op's game-over obs keeps current_step = t)
    assert int(obs.current_step) == t, (obs.current_step, t)
    att = info.get("opponent_attack_line")
    rec = {
        "step": t,
        "action": action_dict,
        "reward": float(reward),
        "reward_l2rpn": float(info["rewards"]["l2rpn"]),
        "done": bool(done),
        "exception": exc,
        "is_illegal": bool(info["is_illegal"]),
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
    })
    return {k: rec[k] for k in STEP_KEYS}, game_over


def reco_dict(act, n_line):
    """The RecoPowerlineAgent action as a JSON dict (it only ever sets one line to +1)."""
    ls = np.asarray(act.line_set_status)
    ids = np.nonzero(ls)[0]
    if len(ids) == 0:
        return {}
    assert len(ids) == 1 and ls[ids[0]] == 1, ls
    return {"set_line_status": [[int(ids[0]), 1]]}


def run(name, dataset, chronic_index, agent, max_step=None, n_steps=None, opponent=False,
        script=None, thermal_limits=None, notes=""):
    """Run one episode and write tests/fixtures/env/<name>.jsonl.

    agent: "do-nothing" | "reconnect" | "scripted" (script = {t: action dict}).
    n_steps: stop after this many steps (scripted fixtures; no "max step" option is used).
    thermal_limits: callable(env, obs0) -> full TL list, applied with env.set_thermal_limit after reset.
    """
    env = make_env(dataset, opponent=opponent)
    opts = {"time serie id": chronic_index}
    if max_step is not None:
        opts["max step"] = max_step
    obs = env.reset(seed=0, options=opts)
    chronic = os.path.basename(str(env.chronics_handler.get_id()))
    header = {
        "fixture": name, "dataset": dataset, "chronic": chronic, "chronic_index": chronic_index,
        "max_step": max_step, "seed": 0, "opponent": dict(OPPONENT_HEADER) if opponent else None,
        "agent": agent, "source": SOURCE, "survived": None, "steps": None, "notes": notes,
    }
    if opponent:
        # the opponent settings really used by the env (dataset config or make kwargs)
        assert env._opponent_class is RandomLineOpponent
        assert int(env._opponent_attack_cooldown) == 288 and int(env._opponent_attack_duration) == 48
        assert float(env._opponent_budget_per_ts) == 0.5 and float(env._opponent_init_budget) == 0.0
        assert list(env._kwargs_opponent["lines_attacked"]) == LINES_ATTACKED
        header["opponent"]["lines_attacked_ids"] = [
            int(np.nonzero(env.name_line == n)[0][0]) for n in LINES_ATTACKED]
    if thermal_limits is not None:
        tl = thermal_limits(env, obs)
        env.set_thermal_limit(np.asarray(tl, dtype=float))
        header["thermal_limits"] = flist(env.get_thermal_limit())
        header["thermal_limits_set"] = "after_reset"
    lines = [reset_line(obs)]
    agent_obj = RecoPowerlineAgent(env.action_space) if agent == "reconnect" else None
    construction_errors = []
    multi = []
    survived = 0
    reward, done, t = 0.0, False, 0
    while not done:
        t += 1
        if n_steps is not None and t > n_steps:
            break
        if agent == "do-nothing":
            ad = {}
            act = env.action_space({})
        elif agent == "reconnect":
            cand = (~obs.line_status) & (obs.time_before_cooldown_line == 0)
            if int(cand.sum()) > 1:
                multi.append(t)
            a_agent = agent_obj.act(obs, reward, done)
            ad = reco_dict(a_agent, env.n_line)
            act = env.action_space(to_g2op(ad))
            assert act == a_agent
        else:
            ad = script.get(t, {})
            try:
                act = env.action_space(to_g2op(ad))
            except AmbiguousAction as e:
                construction_errors.append({"step": t, "action": ad, "error": str(e)})
                act = env.action_space({})
        obs, reward, done, info = env.step(act)
        rec, game_over = step_line(t, ad, obs, reward, done, info)
        lines.append(rec)
        if not game_over:
            survived = t
    header["survived"] = survived
    header["steps"] = len(lines) - 1
    if agent == "reconnect":
        header["reco_multi_candidate_steps"] = multi
    if construction_errors:
        header["construction_errors"] = construction_errors
    os.makedirs(OUT, exist_ok=True)
    path = os.path.join(OUT, name + ".jsonl")
    with open(path, "w") as fh:
        fh.write(json.dumps(header) + "\n")
        for rec in lines:
            fh.write(json.dumps(rec) + "\n")
    env.close()
    return header, lines


# ----------------------------------------------------------------------------------------------
# scripted action sequences (sandbox, chronic 0000). t -> JSON action dict.
# ----------------------------------------------------------------------------------------------
SCRIPTS = {
    # sub 1: [ex0, or2, or3, or4, gen0, load0]; sub 4: [ex1, ex4, ex6, or17, load3];
    # sub 5: [or7, or8, or9, ex17, gen2, gen3, load4]; sub 0: [or0, or1, gen5]
    "scripted_bus_splits": (30, {
        2: {"set_bus": {"substations_id": [[1, [1, 1, 2, 1, 2, 1]]]}},
        5: {"set_bus": {"substations_id": [[4, [1, 1, 2, 2, 1]]]}},
        8: {"set_bus": {"substations_id": [[5, [1, 1, 1, 2, 1, 2, 1]]]}},
        11: {"set_bus": {"substations_id": [[1, [1, 1, 1, 1, 1, 1]]]}},
        14: {"set_bus": {"substations_id": [[4, [1, 1, 1, 1, 1]]]}},
        17: {"set_bus": {"substations_id": [[5, [1, 1, 1, 1, 1, 1, 1]]]}},
        20: {"change_bus": {"substations_id": [[1, [False, False, True, False, True, False]]]}},
        22: {"change_bus": {"lines_or_id": [3], "generators_id": [0]}},
        24: {"set_bus": {"substations_id": [[0, [1, 2, 1]]]}},
        26: {"set_bus": {"substations_id": [[0, [1, 1, 1]]]}},
        28: {"set_bus": {"lines_or_id": [[3, 2]], "generators_id": [[0, 2]]}},
        29: {"set_bus": {"lines_or_id": [[3, 1]], "generators_id": [[0, 1]]}},
    }, "sub 1/4/5 splits at t=2/5/8, back to the reference at t=11/14/17; change_bus by substation "
       "(t=20) and by element (t=22, flips back); sub 0 [1,2,1] (or1 alone on bus 2, not a game "
       "over) at t=24 and back at t=26; element-wise set_bus in sub 1 at t=28, back at t=29."),
    "scripted_line_ops": (35, {
        2: {"set_line_status": [[13, -1]]},
        3: {"set_line_status": [[13, 1]]},
        5: {"set_line_status": [[13, -1]]},
        6: {"set_bus": {"lines_ex_id": [[13, 2]]}},
        8: {"change_line_status": [13]},
        9: {"change_line_status": [13]},
        11: {"set_bus": {"lines_ex_id": [[13, 1]]}},
        13: {"set_line_status": [[13, -1], [14, -1]]},
        15: {"set_line_status": [[13, -1]], "set_bus": {"substations_id": [[1, [1, 1, 2, 1, 2, 1]]]}},
        17: {"set_line_status": [[13, 1]]},
        19: {"set_bus": {"substations_id": [[1, [1, 1, 1, 1, 1, 1]], [4, [1, 2, 2, 1, 1]]]}},
        21: {"set_bus": {"substations_id": [[1, [1, 1, 1, 1, 1, 1]]]}},
        23: {"change_bus": {"lines_or_id": [4]}},
        25: {"change_bus": {"lines_or_id": [4]}},
        27: {"change_line_status": [3]},
        28: {"change_bus": {"lines_or_id": [3]}},
        29: {"set_line_status": [[3, 1]]},
        31: {"set_bus": {"lines_or_id": [[3, -1]]}},
        32: {"set_bus": {"lines_or_id": [[3, 1]]}},
        33: {"set_line_status": [[3, -1]], "set_bus": {"lines_or_id": [[13, 2]]}},
    }, "t=2 disconnect 13, t=3 reconnect at once; t=5 disconnect, t=6 reconnect via set_bus ex=2; "
       "t=8/9 change_line_status off/on (comes back with ex on bus 2); t=11 ex back to bus 1; t=13 two "
       "lines (illegal); t=15 one line + one substation (legal); t=17 reconnect 13; t=19 two "
       "substations (illegal); t=21 sub 1 reference; t=23/25 change_bus or4 and back; t=27 "
       "change_line_status 3 off, t=28 change_bus on its (disconnected) origin, t=29 reconnect; "
       "t=31 set_bus or3=-1 (disconnects), t=32 set_bus or3=1 (reconnects); t=33 line 3 off + a "
       "bus change of or13 at sub 11 (one line + one sub)."),
    "scripted_redispatch": (40, {
        1: {"redispatch": [[0, 5.0]]},
        2: {"redispatch": [[0, 5.0]]},
        3: {"redispatch": [[0, -10.0]]},
        4: {"redispatch": [[5, -3.0]]},
        6: {"redispatch": [[1, 8.0]]},
        7: {"redispatch": [[1, -10.0]]},
        9: {"redispatch": [[1, 10.0], [5, -15.0]]},
        11: {"redispatch": [[2, 1.0]]},
        13: {"redispatch": [[0, -5.0]]},
        14: {"redispatch": [[0, -5.0]]},
        16: {"redispatch": [[5, -15.0]]},
        17: {"redispatch": [[5, -15.0]]},
        18: {"redispatch": [[5, -15.0]]},
        19: {"redispatch": [[5, -15.0]]},
        20: {"redispatch": [[5, -15.0]]},
        21: {"redispatch": [[5, -15.0]]},
        22: {"redispatch": [[5, -15.0]]},
        24: {"redispatch": [[5, 15.0], [1, -10.0]]},
        26: {"redispatch": [[0, 0.0]]},
        28: {"redispatch": [[4, -1.0]]},
    }, "spec 9.5 (t=1..4: +5 g0, +5 g0, -10 g0 ambiguous (ramp 5), -3 g5 first time); t=6/7 g1 +8 "
       "then -10 (= ramp, allowed); t=9 two gens; t=11 wind g2 (ambiguous); t=13/14 g0 back to 0; "
       "t=16..22 g5 -15 each, pushing target_5 below -(Pmax-Pmin) = -100 (failed_redispatching "
       "expected when it would cross); t=24 two gens; t=26 delta 0; t=28 solar g4 (ambiguous)."),
    "scripted_ambiguous": (20, {
        2: {"set_bus": {"loads_id": [[0, 2]]}, "change_bus": {"loads_id": [0]}},
        4: {"set_bus": {"lines_or_id": [[4, 3]]}},
        6: {"set_bus": {"lines_or_id": [[4, -1]], "lines_ex_id": [[4, 1]]}},
        8: {"set_line_status": [[3, 1]], "change_line_status": [3]},
        10: {"set_line_status": [[4, -1]], "set_bus": {"lines_or_id": [[4, 2]]}},
        12: {"set_line_status": [[4, 1]], "change_bus": {"lines_or_id": [4]}},
        14: {"redispatch": [[0, 6.0]]},
        16: {"set_bus": {"loads_id": [[0, -2]]}},
        18: {"set_bus": {"lines_or_id": [[4, 0]]}},
    }, "t=2 set+change same load; t=4 set_bus 3 (not constructible, see construction_errors; run "
       "as do-nothing); t=6 line end -1 with the other end +1; t=8 set_line_status+change_line_status "
       "same line; t=10 set_line_status -1 with set_bus 2 on its origin; t=12 set_line_status +1 "
       "with change_bus on its origin; t=14 redispatch +6 > ramp 5; t=16 set_bus -2 (not "
       "constructible); t=18 set_bus 0 (no change: a valid do-nothing)."),
    "scripted_overflow": (20, {
        8: {"set_line_status": [[13, 1]]},
        14: {"set_line_status": [[13, 1]]},
    }, "spec 9.5 soft overflow: TL[13] = 0.95*a_or13(t0) set after reset; rho13 > 1 at t=1,2, trip "
       "at t=3 (cooldown 10); reconnection at t=8 illegal, at t=14 legal (it then overflows again)."),
    "scripted_hard_overflow": (20, {
        2: {"set_line_status": [[13, 1]]},
    }, "spec 9.5 hard overflow: TL[9] = a_or9(t0)/2.05 set after reset; line 9 trips at t=1 "
       "(disc_lines 0), line 13 cascades (disc_lines 1), both get cooldown 10; the reconnection of "
       "13 at t=2 is illegal (cooldown). Lines 7 and 11 are then above their limits at t=1 and t=2 "
       "and trip at t=3 (3rd overflow step), which splits the grid: game over at t=3."),
    "scripted_game_over": (20, {
        5: {"set_bus": {"substations_id": [[7, [1, 2]]]}},
    }, "t=5 set_bus sub 7 [1,2] islands gen_7_4 -> game over (BackendError, non connected grid)."),
    "scripted_game_over_load": (20, {
        5: {"set_bus": {"loads_id": [[3, -1]]}},
    }, "t=5 set_bus -1 on load 3 -> game over (load disconnected)."),
}


def tl_soft(env, obs0):
    tl = np.asarray(env.get_thermal_limit(), dtype=float).copy()
    tl[13] = 0.95 * float(obs0.a_or[13])
    return tl


def tl_hard(env, obs0):
    tl = np.asarray(env.get_thermal_limit(), dtype=float).copy()
    tl[9] = float(obs0.a_or[9]) / 2.05
    return tl


def fixture_specs():
    specs = {}
    for k in range(3):
        specs[f"dn_sandbox_{k:04d}"] = dict(
            dataset="l2rpn_case14_sandbox", chronic_index=k, agent="do-nothing",
            notes="do-nothing, full episode")
    for k in range(2):
        specs[f"dn_realistic_{k:03d}"] = dict(
            dataset="rte_case14_realistic", chronic_index=k, agent="do-nothing", max_step=2016,
            notes="do-nothing, max step 2016 (spec 9.2: game over)")
    specs["reco_opponent_sandbox_0000"] = dict(
        dataset="l2rpn_case14_sandbox", chronic_index=0, agent="reconnect", opponent=True,
        notes="grid2op RecoPowerlineAgent on the sandbox + the spec 7.1 opponent (make kwargs); the "
              "attacked line ids come from the seeded RNG stream (spec 9.4)")
    specs["dn_opponent_realistic_000"] = dict(
        dataset="rte_case14_opponent", chronic_index=0, agent="do-nothing", opponent=True,
        max_step=600, notes="do-nothing, rte_case14_opponent (opponent from the dataset config.py), "
                            "max step 600")
    for name, (n, script, notes) in SCRIPTS.items():
        s = dict(dataset="l2rpn_case14_sandbox", chronic_index=0, agent="scripted", n_steps=n,
                 script=script, notes=notes + f" Stopped after {n} steps unless game over.")
        if name == "scripted_overflow":
            s["thermal_limits"] = tl_soft
        if name == "scripted_hard_overflow":
            s["thermal_limits"] = tl_hard
        specs[name] = s
    return specs


def summary(header, lines):
    rs = [r["reward"] for r in lines[1:]]
    surv = header["survived"]
    sum_surv = sum(r["reward"] for r in lines[1:surv + 1])
    flags = []
    for key in ("is_illegal", "is_ambiguous", "failed_redispatching"):
        ts = [r["step"] for r in lines[1:] if r[key]]
        if ts:
            flags.append(f"{key}@{ts}")
    trips = [(r["step"], [i for i, v in enumerate(r["disc_lines"]) if v >= 0])
             for r in lines[1:] if r["disc_lines"] and any(v >= 0 for v in r["disc_lines"])]
    if trips:
        flags.append("trips " + " ".join(f"t{t}:{ls}" for t, ls in trips))
    att = []
    prev = []
    for r in lines[1:]:
        if r["opponent_attack_line"] and r["opponent_attack_line"] != prev:
            att.append(f"t{r['step']}:{r['opponent_attack_line']}")
        prev = r["opponent_attack_line"]
    if att:
        flags.append("attacks " + " ".join(att))
    if lines[-1]["exception"]:
        flags.append("game over: " + lines[-1]["exception"][0][:70])
    return (f"{header['fixture']}: steps={header['steps']} survived={surv} "
            f"sum_reward={sum(rs):.4f} sum_reward_survived={sum_surv:.4f} "
            f"sum_l2rpn={sum(r['reward_l2rpn'] for r in lines[1:]):.4f} " + "; ".join(flags))


def main():
    specs = fixture_specs()
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--only", nargs="+", metavar="NAME", help="fixture names to regenerate")
    ap.add_argument("--list", action="store_true", help="print the fixture names and exit")
    args = ap.parse_args()
    if args.list:
        print("\n".join(specs))
        return 0
    names = args.only or list(specs)
    bad = [n for n in names if n not in specs]
    if bad:
        print(f"unknown fixture(s): {bad}; known: {list(specs)}", file=sys.stderr)
        return 2
    for n in names:
        t0 = time.time()
        header, lines = run(n, **specs[n])
        print(summary(header, lines) + f" [{time.time() - t0:.1f}s]", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
