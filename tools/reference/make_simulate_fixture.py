"""grid2op obs.simulate reference (spec §5.2) for tests/env_simulate.rs.

1. Sandbox chronic 0000, reset(seed=0). At t=0 and after one do-nothing step (t=1), records
   obs.simulate(action) for a few actions: rho, gen_p, reward (RedispReward), done and the flags.
2. rte_case14_realistic chronic 000, reset(seed=0): at t = 0, 4 and 20 (do-nothing steps in
   between), obs.simulate of every unitary set_bus topology of grid2op's
   `get_all_unitary_topologies_set`, one after another, as the daemon's guard simulates its
   candidates (gridsentry simulates them on one reused scratch environment).
3. l2rpn_wcci_2022_dev chronic 0, no opponent, reset(seed=0): a redispatch, a curtailment and a
   storage setpoint played in turn (`WCCI_SCRIPT`); after each, the observation as the daemon's
   telemetry (`tools/grid2op_agent.py`'s `telemetry_from_grid2op`, the snapshot
   `gridsentry-*` agents decide on inside grid2op; it needs the bindings built) and obs.simulate
   of the redispatch, curtailment and storage actions of `WCCI_ACTIONS` (tests/env_simulate.rs:
   the daemon's simulation from that telemetry must match; grid2op's simulate starts from its
   internal dispatch state, which the telemetry must let the daemon rebuild).
Run: .venv/bin/python tools/reference/make_simulate_fixture.py [--only sandbox|realistic|wcci]
"""
import argparse
import bz2
import json
import pathlib
import sys

import grid2op
from lightsim2grid import LightSimBackend

ROOT = pathlib.Path(__file__).resolve().parents[2]
ACTIONS = [
    {},
    {"set_bus": {"substations_id": [(1, [1, 1, 2, 1, 2, 1])]}},
    {"set_line_status": [(13, -1)]},
    {"redispatch": [(0, 5.0)]},
    {"set_bus": {"substations_id": [(7, [1, 2])]}},
]


def jsonable(d):
    if isinstance(d, dict):
        return {k: jsonable(v) for k, v in d.items()}
    if isinstance(d, (list, tuple)):
        return [jsonable(v) for v in d]
    return d


def record(t, a, sim_obs, reward, done, info):
    return {
        "t": t,
        "action": jsonable(a),
        "reward": float(reward),
        "done": bool(done),
        "is_illegal": bool(info["is_illegal"]),
        "is_ambiguous": bool(info["is_ambiguous"]),
        "exception": [str(e) for e in info["exception"]],
        "rho": None if done else [float(x) for x in sim_obs.rho],
        "gen_p": None if done else [float(x) for x in sim_obs.gen_p],
        "actual_dispatch": None if done else [float(x) for x in sim_obs.actual_dispatch],
    }


def sandbox():
    env = grid2op.make(str(ROOT / "data/l2rpn_case14_sandbox"), backend=LightSimBackend())
    obs = env.reset(seed=0, options={"time serie id": 0})
    records = []
    for t in range(2):
        for a in ACTIONS:
            records.append(record(t, a, *obs.simulate(env.action_space(a))))
        obs, _, _, _ = env.step(env.action_space({}))
    out = ROOT / "tests/fixtures/env/simulate_sandbox_0000.json"
    out.write_text(json.dumps({"source": "grid2op 1.12.6 + lightsim2grid 1.2.0, obs.simulate", "records": records}))
    print(out, len(records))


def realistic_topologies():
    env = grid2op.make(str(ROOT / "data/rte_case14_realistic"), backend=LightSimBackend())
    obs = env.reset(seed=0, options={"time serie id": 0})
    topologies = env.action_space.get_all_unitary_topologies_set(env.action_space)
    records = []
    for t in range(21):
        if t in (0, 4, 20):
            for act in topologies:
                a = {"set_bus": {k: v for k, v in act.as_serializable_dict()["set_bus"].items()}}
                records.append(record(t, a, *obs.simulate(act)))
        obs, _, done, _ = env.step(env.action_space({}))
        assert not done
    out = ROOT / "tests/fixtures/env/simulate_realistic_000_topologies.json"
    out.write_text(json.dumps({"source": "grid2op 1.12.6 + lightsim2grid 1.2.0, obs.simulate of "
                               "get_all_unitary_topologies_set at t = 0, 4, 20", "records": records}))
    print(out, len(records))


# (step, action) played on the wcci 2022 grid; the states after steps 1, 3 and 5 are recorded.
WCCI_SCRIPT = {
    1: {"redispatch": [(25, 8.5)]},
    3: {"curtail": [(15, 0.0)]},
    5: {"set_storage": [(6, 12.0)]},
}
WCCI_RECORDED = (2, 4, 6)
WCCI_ACTIONS = [
    {},
    {"redispatch": [(25, 8.5)]},
    {"redispatch": [(45, 11.2)]},
    {"curtail": [(15, 1.0)]},
    {"curtail": [(3, 0.0)]},
    {"set_storage": [(5, -12.0)]},
    {"set_storage": [(6, 12.0)]},
]


def telemetry_message(obs, grid):
    """The daemon's `GridTelemetry` message of a grid2op observation, as JSON (every field)."""
    sys.path.insert(0, str(ROOT / "tools"))
    from grid2op_agent import telemetry_from_grid2op

    t = telemetry_from_grid2op(obs, scenario="fixture")
    msg = {"stamp": {"sec": 0, "nanosec": 0}, "grid_id": grid, "seq": int(obs.current_step)}
    for k, v in t.items():
        if k in ("line_status",):
            v = [bool(x) for x in v]
        elif k in ("topo_vect", "timestep_overflow", "time_before_cooldown_line", "time_before_cooldown_sub",
                   "time_next_maintenance", "duration_next_maintenance"):
            v = [int(x) for x in v]
        elif hasattr(v, "dtype"):
            v = [float(x) for x in v]
        msg[k] = v
    return msg


def wcci_live():
    from grid2op.Opponent import get_kwargs_no_opponent

    grid = "l2rpn_wcci_2022_dev"
    env = grid2op.make(str(ROOT / "data" / grid), backend=LightSimBackend(), **get_kwargs_no_opponent())
    obs = env.reset(seed=0, options={"time serie id": 0})
    lines = []
    for t in range(max(WCCI_RECORDED) + 1):
        if t in WCCI_RECORDED:
            records = [record(t, a, *obs.simulate(env.action_space(a))) for a in WCCI_ACTIONS]
            lines.append({"t": t, "telemetry": telemetry_message(obs, grid), "records": records})
        if t < max(WCCI_RECORDED):
            obs, _, done, info = env.step(env.action_space(WCCI_SCRIPT.get(t, {})))
            assert not done and not info["exception"], info
    header = {
        "source": "grid2op 1.12.6 + lightsim2grid 1.2.0, obs.simulate from the states after a "
        "redispatch, a curtailment and a storage setpoint; telemetry by tools/grid2op_agent.py",
        "dataset": grid,
        "script": {str(k): jsonable(v) for k, v in WCCI_SCRIPT.items()},
    }
    out = ROOT / "tests/fixtures/env/wcci2022/simulate_live_wcci2022_0.jsonl.bz2"
    text = json.dumps(header) + "\n" + "".join(json.dumps(x) + "\n" for x in lines)
    out.write_bytes(bz2.compress(text.encode(), compresslevel=9))
    print(out, sum(len(x["records"]) for x in lines))


FIXTURES = {"sandbox": sandbox, "realistic": realistic_topologies, "wcci": wcci_live}


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--only", choices=sorted(FIXTURES), action="append")
    for name in p.parse_args().only or list(FIXTURES):
        FIXTURES[name]()


if __name__ == "__main__":
    main()
