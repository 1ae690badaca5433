#!/usr/bin/env python3
"""Generate the l2rpn_idf_2023 reference fixtures (tests/fixtures/env/idf2023/*.jsonl.bz2).

Run from the repository root with the project venv:

    .venv/bin/python tools/reference/make_idf2023_fixtures.py            # all fixtures
    .venv/bin/python tools/reference/make_idf2023_fixtures.py --only dn_idf2023_0
    .venv/bin/python tools/reference/make_idf2023_fixtures.py --list

Versions: grid2op 1.12.6, lightsim2grid 1.2.0 (tools/requirements.txt).

Every env is `grid2op.make(<repo>/data/l2rpn_idf_2023, backend=LightSimBackend(),
other_rewards={"l2rpn": L2RPNReward}, **get_kwargs_no_opponent())` and every episode starts with
`env.reset(seed=0, options={"time serie id": k})`; the `opp_*` fixtures keep the dataset's
`GeometricOpponentMultiArea` (one `GeometricOpponent` per area of `kwargs_opponent.lines_attacked`)
and reset with the seed in their name's spec. The parameters are the "competition" level of
the dataset's difficulty_levels.json, the game rules its `RulesByArea` (three areas).

The dataset's chronics class draws each scenario's maintenance at reset from maintenance_meta.json
(numpy's generator, seeded by the reset): the header's `maintenance` lists the [row, line] pairs
grid2op drew, which the Rust test replays (`Env::replay_maintenance`); `areas` are the rule's
substation ids per area. The step format is fixture_common's (float32 shortest decimals, bzip2).

With the opponent, each area's opponent draws its schedule at reset (numpy `geometric` draws):
the header's `opponent.areas[k].schedule` records it as grid2op drew it (`waiting_times`,
`durations`), with the rates grid2op derived. The line of each area's attack (numpy `choice` over
the Boltzmann weights of the rho ranks) is recorded per step in `opponent_draws` as ["line", id],
areas in order. Seeds are chosen for what their schedules exercise (two areas attacking at once
before the game over): seed 25 on chronic 0 has five area attacks, two at once from step 21;
seed 98 three, two at once from step 18.
"""
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import fixture_common as fc  # noqa: E402

DATASET = "l2rpn_idf_2023"
DATA = os.path.join(fc.ROOT, "data", DATASET)
OUT = os.path.join(fc.ROOT, "tests", "fixtures", "env", "idf2023")


def header_of(name, env, chronic_index, agent, notes):
    h = fc.header(name, DATASET, env, chronic_index, 0, agent, notes)
    maint = np.asarray(env.chronics_handler.real_data.data.maintenance, dtype=bool)
    h["maintenance_rows"] = int(maint.shape[0])
    h["maintenance"] = [[int(r), int(c)] for r, c in zip(*np.nonzero(maint))]
    rules = env._game_rules.legal_action
    h["areas"] = [[int(s) for s in subs] for subs in rules.substations_id_by_area.values()]
    h["rules_class"] = type(rules).__name__
    return h


class AreaRecorders:
    """fixture_common's DrawRecorder on every area's opponent: `log` is their draws, areas in
    order (each area draws at most one line a step)."""

    def __init__(self, opponents):
        self.recorders = []
        for o in opponents:
            r = fc.DrawRecorder(o.space_prng)
            o.space_prng = r
            self.recorders.append(r)

    @property
    def log(self):
        return [d for r in self.recorders for d in r.log]

    @log.setter
    def log(self, value):
        for r in self.recorders:
            r.log = list(value)


def opponent_header(env):
    from grid2op.Opponent import GeometricOpponentMultiArea  # noqa: E402

    assert env._opponent_class is GeometricOpponentMultiArea
    kw = env._kwargs_opponent
    ids = lambda names: [int(np.nonzero(env.name_line == n)[0][0]) for n in names]  # noqa: E731
    areas = []
    for names, o in zip(kw["lines_attacked"], env._opponent.list_opponents):
        areas.append({
            "lines_attacked": list(names),
            "lines_attacked_ids": ids(names),
            "attack_hazard_rate": float(o._attack_hazard_rate),
            "recovery_rate": float(o._recovery_rate),
            "recovery_minimum_duration": int(o._recovery_minimum_duration),
            "pmax_pmin_ratio": float(o._pmax_pmin_ratio),
            "episode_max_time": int(o._episode_max_time),
            "schedule": {
                "waiting_times": fc.ilist(o._attack_waiting_times),
                "durations": fc.ilist(o._attack_durations),
            },
        })
    return {
        "opponent_class": "GeometricOpponentMultiArea",
        "opponent_budget_class": env._opponent_budget_class.__name__,
        "opponent_attack_cooldown": int(env._opponent_attack_cooldown),
        "opponent_attack_duration": int(env._opponent_attack_duration),
        "opponent_budget_per_ts": float(env._opponent_budget_per_ts),
        "opponent_init_budget": float(env._opponent_init_budget),
        "attack_every_xxx_hour": float(kw["attack_every_xxx_hour"]),
        "average_attack_duration_hour": float(kw["average_attack_duration_hour"]),
        "minimum_attack_duration_hour": float(kw["minimum_attack_duration_hour"]),
        "lines_attacked": [str(n) for names in kw["lines_attacked"] for n in names],
        "max_episode_duration": int(env.max_episode_duration()),
        "areas": areas,
    }


def generate_with_opponent(name, out, chronic, seed):
    env = fc.make_env(DATA, True)
    obs = env.reset(seed=seed, options={"time serie id": chronic})
    recorder = AreaRecorders(env._opponent.list_opponents)
    notes = (f"RecoPowerline agent, the dataset's GeometricOpponentMultiArea, seed {seed}, "
             "whole episode, grid2op's drawn maintenance")
    header = header_of(name, env, chronic, "reconnect", notes)
    header["seed"] = seed
    header["opponent"] = opponent_header(env)
    first = fc.reset_line(obs, env, [])
    lines, survived = fc.play(env, obs, "reconnect", None, recorder)
    header["survived"] = survived
    header["steps"] = len(lines)
    fc.write_fixture(out, name, header, [first] + lines)
    env.close()
    return fc.summary(header, [first] + lines)


def area_split_script(env, obs):
    """Bus splits found by simulation at one substation of each area, then played two at once:
    two substations of different areas (legal under RulesByArea, illegal under DefaultRules), two of
    the same area (illegal), two line disconnections in different areas (legal), two in the same
    area (illegal), each undone afterwards."""
    from make_track1_fixtures import find_split  # noqa: E402

    rules = env._game_rules.legal_action
    areas = [list(subs) for subs in rules.substations_id_by_area.values()]
    lines_by_area = [list(v) for v in rules.lines_id_by_area.values()]
    picked = []
    for subs in areas[:2]:
        found = []
        for s in subs:
            if int(env.sub_info[s]) < 4:
                continue
            try:
                found.append((int(s), find_split(env, obs, int(s))))
            except RuntimeError:
                continue
            if len(found) == 2:
                break
        picked.append(found)
    (a0, t0), (a0b, t0b) = picked[0][0], picked[0][1]
    (a1, t1), _ = picked[1][0], picked[1][1]
    ones = lambda s: [1] * int(env.sub_info[s])  # noqa: E731
    l0, l0b = int(lines_by_area[0][0]), int(lines_by_area[0][1])
    l1 = int(lines_by_area[1][0])
    t0, t0b, t1 = ([int(v) for v in t] for t in (t0, t0b, t1))
    script = {
        2: {"set_bus": {"substations_id": [[a0, t0], [a1, t1]]}},
        4: {"set_bus": {"substations_id": [[a0, ones(a0)], [a1, ones(a1)]]}},
        6: {"set_bus": {"substations_id": [[a0, t0], [a0b, t0b]]}},
        8: {"set_line_status": [[l0, -1], [l1, -1]]},
        10: {"set_line_status": [[l0, 1], [l1, 1]]},
        12: {"set_line_status": [[l0, -1], [l0b, -1]]},
    }
    note = (f"area 0 subs {a0} {t0} and {a0b} {t0b}, area 1 sub {a1} {t1}; lines {l0}, {l0b} "
            f"(area 0) and {l1} (area 1): t=2, 4, 8, 10 legal by area, t=6 and 12 illegal")
    return script, note


OPPONENT_SPECS = {"opp_idf2023_0_seed25": (0, 25), "opp_idf2023_0_seed98": (0, 98)}


def generate(name, out):
    if name in OPPONENT_SPECS:
        return generate_with_opponent(name, out, *OPPONENT_SPECS[name])
    if name == "dn_idf2023_0" or name == "dn_idf2023_1":
        chronic, script, n_steps = int(name[-1]), None, None
        notes = "do-nothing, opponent off, whole episode, grid2op's drawn maintenance"
    elif name == "scripted_idf2023_storage":
        import make_wcci2022_fixtures as w
        script = w.random_legal_script(0, seed=2028, n_steps=60,
                                       make=lambda: fc.make_env(DATA, False))
        notes = ("random legal sequence (make_wcci2022_fixtures.random_legal_script, seed 2028, "
                 "60 steps): topology, line status, redispatch, set_storage and curtail")
        chronic, n_steps = 0, 60
    elif name == "scripted_idf2023_areas":
        env = fc.make_env(DATA, False)
        obs = env.reset(seed=0, options={"time serie id": 0})
        script, notes = area_split_script(env, obs)
        env.close()
        chronic, n_steps = 0, 16
    else:
        raise KeyError(name)
    env = fc.make_env(DATA, False)
    obs = env.reset(seed=0, options={"time serie id": chronic})
    header = header_of(name, env, chronic, "do-nothing" if script is None else "script", notes)
    lines, survived = fc.play(env, obs, "do-nothing", script, None, n_steps)
    first = fc.reset_line(obs, env, None)
    header["survived"] = survived
    header["steps"] = len(lines)
    header["max_step"] = n_steps
    fc.write_fixture(out, name, header, [first] + lines)
    env.close()
    return fc.summary(header, [first] + lines)


NAMES = ["dn_idf2023_0", "dn_idf2023_1", "scripted_idf2023_areas",
         "scripted_idf2023_storage"] + list(OPPONENT_SPECS)

if __name__ == "__main__":
    sys.exit(fc.main(__doc__, NAMES, OUT, generate))
