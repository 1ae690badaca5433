"""grid2op obs.simulate reference (spec §5.2) for tests/env_simulate.rs.

Sandbox chronic 0000, reset(seed=0). At t=0 and after one do-nothing step (t=1), records
obs.simulate(action) for a few actions: rho, gen_p, reward (RedispReward), done and the flags.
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


def main():
    env = grid2op.make(str(ROOT / "data/l2rpn_case14_sandbox"), backend=LightSimBackend())
    obs = env.reset(seed=0, options={"time serie id": 0})
    records = []
    for t in range(2):
        for a in ACTIONS:
            sim_obs, reward, done, info = obs.simulate(env.action_space(a))
            rec = {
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
            records.append(rec)
        obs, _, _, _ = env.step(env.action_space({}))
    out = ROOT / "tests/fixtures/env/simulate_sandbox_0000.json"
    out.write_text(json.dumps({"source": "grid2op 1.12.6 + lightsim2grid 1.2.0, obs.simulate", "records": records}))
    print(out, len(records))


if __name__ == "__main__":
    main()
