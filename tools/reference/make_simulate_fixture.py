"""grid2op obs.simulate reference (spec §5.2) for tests/env_simulate.rs.

1. Sandbox chronic 0000, reset(seed=0). At t=0 and after one do-nothing step (t=1), records
   obs.simulate(action) for a few actions: rho, gen_p, reward (RedispReward), done and the flags.
2. rte_case14_realistic chronic 000, reset(seed=0): at t = 0, 4 and 20 (do-nothing steps in
   between), obs.simulate of every unitary set_bus topology of grid2op's
   `get_all_unitary_topologies_set`, one after another, as the daemon's guard simulates its
   candidates (gridsentry simulates them on one reused scratch environment).
Run: .venv/bin/python tools/reference/make_simulate_fixture.py
"""
import json
import pathlib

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


def main():
    sandbox()
    realistic_topologies()


if __name__ == "__main__":
    main()
