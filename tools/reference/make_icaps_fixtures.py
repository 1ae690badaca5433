#!/usr/bin/env python3
"""Generate the l2rpn_icaps_2021 reference fixtures (tests/fixtures/env/icaps/*.jsonl.bz2).

Run from the repository root with the project venv:

    .venv/bin/python tools/reference/make_icaps_fixtures.py            # all fixtures
    .venv/bin/python tools/reference/make_icaps_fixtures.py --only dn_icaps_0
    .venv/bin/python tools/reference/make_icaps_fixtures.py --list

Versions: grid2op 1.12.6, lightsim2grid 1.2.0 (tools/requirements.txt).

The sibling of make_track1_fixtures.py (the same line format and helpers: fixture_common.py) for
the same 36-substation grid with its ICAPS 2021 settings: every env is `grid2op.make(<repo>/data/
l2rpn_icaps_2021, backend=LightSimBackend(), other_rewards={"l2rpn": L2RPNReward}[,
**get_kwargs_no_opponent()])`, so the parameters ("competition" level of difficulty_levels.json) and
the reward (AlarmReward: no alarm is ever raised here) are the dataset's own; every episode starts
with `env.reset(seed=SEED, options={"time serie id": k})`, SEED in the header.

Opponent fixtures keep grid2op's GeometricOpponent of the dataset's config.py. It draws the whole
episode's schedule at reset (numpy `geometric` draws: waiting times, and durations above the
minimum); the header's `opponent.schedule` records it as grid2op drew it (`waiting_times`,
`durations`). The line of each attack (numpy `choice` over the Boltzmann weights of the rho ranks)
is recorded per step in `opponent_draws` as ["line", id]. The seeds of the opponent fixtures are
chosen for what their schedules exercise (reset(seed=s) on chronic 0: seed 3 draws three attacks,
seed 4 two, the first lasting 100 steps, more than opponent_attack_duration 96, which grid2op's
OpponentSpace refuses).
"""
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import fixture_common as fc  # noqa: E402

from grid2op.Opponent import GeometricOpponent  # noqa: E402

DATASET = "l2rpn_icaps_2021"
DATA = os.path.join(fc.ROOT, "data", DATASET)
OUT = os.path.join(fc.ROOT, "tests", "fixtures", "env", "icaps")


def header_of(name, env, chronic_index, seed, agent, opponent, notes):
    h = fc.header(name, DATASET, env, chronic_index, seed, agent, notes)
    h["reward_class"] = type(env._reward_helper.template_reward).__name__
    h["max_episode_duration"] = int(env.max_episode_duration())
    if opponent:
        assert env._opponent_class is GeometricOpponent
        kw = env._kwargs_opponent
        o = env._opponent
        h["opponent"] = {
            **fc.opponent_header(env, "GeometricOpponent"),
            "attack_every_xxx_hour": float(kw["attack_every_xxx_hour"]),
            "average_attack_duration_hour": float(kw["average_attack_duration_hour"]),
            "minimum_attack_duration_hour": float(kw["minimum_attack_duration_hour"]),
            "pmax_pmin_ratio": float(kw.get("pmax_pmin_ratio", 4)),
            "recovery_minimum_duration": int(o._recovery_minimum_duration),
            "recovery_rate": float(o._recovery_rate),
            "attack_hazard_rate": float(o._attack_hazard_rate),
            "episode_max_time": int(o._episode_max_time),
            "schedule": {
                "waiting_times": fc.ilist(o._attack_waiting_times),
                "durations": fc.ilist(o._attack_durations),
            },
        }
    return h


def run(name, chronic_index, agent, seed=0, opponent=False, script=None, notes="", out=OUT):
    env = fc.make_env(DATA, opponent)
    obs = env.reset(seed=seed, options={"time serie id": chronic_index})
    recorder = fc.record_draws(env) if opponent else None
    header = header_of(name, env, chronic_index, seed, agent, opponent, notes)
    return fc.play_and_write(out, name, env, obs, header, agent, script, recorder, opponent=opponent)


def fixture_specs():
    specs = {}
    for k in range(2):
        specs[f"dn_icaps_{k}"] = dict(chronic_index=k, agent="do-nothing",
                                      notes="do-nothing, opponent off, whole episode")
    for k, (dn_seed, reco_seed) in enumerate([(3, 4), (4, 3)]):
        specs[f"dn_opponent_icaps_{k}"] = dict(
            chronic_index=k, agent="do-nothing", opponent=True, seed=dn_seed,
            notes="do-nothing with the dataset's GeometricOpponent, whole episode")
        specs[f"reco_opponent_icaps_{k}"] = dict(
            chronic_index=k, agent="reconnect", opponent=True, seed=reco_seed,
            notes="grid2op RecoPowerlineAgent with the dataset's GeometricOpponent")
    specs["scripted_icaps_lines_off"] = dict(
        chronic_index=0, agent="scripted", script={t: {"set_line_status": [[t - 1, -1]]}
                                                   for t in range(1, 60)},
        notes="line t-1 disconnected at step t until the game is over (AlarmReward's -1)")
    return specs


def main():
    specs = fixture_specs()

    def generate(n, out):
        header, lines = run(n, **specs[n], out=out)
        sched = (header["opponent"] or {}).get("schedule")
        return fc.summary(header, lines) + (f" schedule {sched}" if sched else "")

    return fc.main(__doc__, list(specs), OUT, generate)


if __name__ == "__main__":
    sys.exit(main())
