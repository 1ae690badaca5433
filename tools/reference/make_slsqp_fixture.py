#!/usr/bin/env python3
"""Generate tests/fixtures/env/slsqp/dispatch_problems.jsonl.bz2: the SLSQP problems that
grid2op 1.12.6's `DefaultRedispatchSolver.solve` hands to scipy's `minimize(method="SLSQP")`,
with scipy's answer (x, nit, status, success), for the Rust port (src/env/slsqp).

Run from the repository root with the project venv:

    .venv/bin/python tools/reference/make_slsqp_fixture.py            # the committed fixture
    .venv/bin/python tools/reference/make_slsqp_fixture.py --out /tmp/slsqp

`minimize` is wrapped inside grid2op's solver module, so each record is exactly what grid2op
built: x0, the sum constraint's value, the box constraint's bounds, the objective's weights,
steered generators, targets and scale (read from the objective's closure), ftol. Sources:
- `episode`: every problem of the scripted wcci2022 episode `scripted_wcci2022_0` (storage,
  curtailment and redispatch; make_wcci2022_fixtures.py), including its `obs.simulate` calls;
- `random`: grid2op's solver on random states (2 to 62 generators, random ramps and limits,
  some generators already redispatched or with a target, so the objective only weights some of
  them; power to compensate from storage-like amounts up to the sum band's edge);
- `inconsistent`: the same states with the power to compensate outside what the bounds allow
  (grid2op's feasibility check bypassed), where scipy solves the augmented problem.
The first line is a header (versions, counts); the others one problem each (JSON, floats as
Python's shortest repr, exact in float64).
"""
import argparse
import bz2
import json
import os
import sys

import numpy as np
import scipy
import scipy.optimize

sys.path.insert(0, os.path.dirname(__file__))
import fixture_common as fc  # noqa: E402
from grid2op.Environment.dispatch import defaultRedispatchSolver as drs  # noqa: E402
from grid2op.Environment.dispatch.dispatchTypes import (  # noqa: E402
    RedispatchConstraints, RedispatchState)

OUT = os.path.join(fc.ROOT, "tests", "fixtures", "env", "slsqp")
RECORDS = []
SOURCE = ["?"]
_minimize = scipy.optimize.minimize


def recording_minimize(fun, x0, method=None, constraints=(), options=None, jac=None):
    res = _minimize(fun, x0, method=method, constraints=constraints, options=options, jac=jac)
    cells = dict(zip(fun.__code__.co_freevars, (c.cell_contents for c in fun.__closure__)))
    eq, box = constraints
    RECORDS.append({
        "source": SOURCE[0],
        "x0": [float(v) for v in np.asarray(x0, dtype=float)],
        "total": float(np.asarray(eq.lb).ravel()[0]),
        "lo": [float(v) for v in np.asarray(box.lb, dtype=float)],
        "hi": [float(v) for v in np.asarray(box.ub, dtype=float)],
        "weights": [float(v) for v in cells["weights"]],
        "steered": [bool(v) for v in cells["already_modified_gen_me"]],
        "targets": [float(v) for v in cells["target_vals_me_optim"]],
        "scale_objective": float(cells["scale_objective"]),
        "ftol": float(options["ftol"]),
        "x": [float(v) for v in res.x],
        "nit": int(res.nit),
        "status": int(res.status),
        "success": bool(res.success),
    })
    return res


drs.minimize = recording_minimize


def episode_problems():
    import make_wcci2022_fixtures as w
    SOURCE[0] = "episode"
    spec = w.fixture_specs()["scripted_wcci2022_0"]
    w.run("scripted_wcci2022_0", **spec, out=os.path.join("/tmp", "slsqp_fixture_scratch"))


class _Env:
    """What RedispatchConstraints.from_state reads from an environment."""


def random_state(rng, n, infeasible):
    f = np.float32
    env = _Env()
    cls = type("G", (), {})
    cls.detachment_is_allowed = False
    cls.n_gen = n
    cls.gen_pmin = rng.uniform(0.0, 50.0, n).astype(f)
    cls.gen_pmax = (cls.gen_pmin + rng.uniform(20.0, 400.0, n)).astype(f)
    cls.gen_max_ramp_up = np.round(rng.uniform(2.0, 40.0, n), 1).astype(f)
    cls.gen_max_ramp_down = np.round(rng.uniform(2.0, 40.0, n), 1).astype(f)
    cls.gen_redispatchable = np.ones(n, dtype=bool)
    env.__class__ = type("E", (_Env,), dict(cls.__dict__))
    params = type("P", (), {"IGNORE_MIN_UP_DOWN_TIME": True, "ALLOW_DISPATCH_GEN_SWITCH_OFF": True})
    env._parameters = params
    env._epsilon_poly = f(1e-4)
    env._tol_poly = f(1e-2)
    st = RedispatchState.allocate(n, 0, 0)
    span = cls.gen_pmax - cls.gen_pmin
    p = (cls.gen_pmin + rng.uniform(0.2, 0.8, n) * span).astype(f)
    kind = rng.choice(["fresh", "modified", "settled"])
    if kind != "fresh":
        mod = rng.random(n) < rng.uniform(0.05, 0.6)
        st.already_modified_gen[:] = mod
        st.target_dispatch[mod] = np.round(rng.uniform(-15.0, 15.0, mod.sum()) * 4) / 4
        st.actual_dispatch[:] = np.round(rng.uniform(-10.0, 10.0, n), 3)
        if kind == "settled":
            st.actual_dispatch[mod] = st.target_dispatch[mod]
    incr = rng.normal(0.0, 2.0, n).astype(f)
    st.gen_activeprod_t_redisp[:] = p
    new_p = (p - st.actual_dispatch + incr).astype(f)
    new_p[rng.random(n) < 0.1] = 0.0
    st.amount_storage = f(np.round(rng.uniform(-60.0, 60.0) * 4) / 4)
    st.sum_curtailment_mw = f(-abs(rng.normal(0.0, 20.0)) if rng.random() < 0.5 else 0.0)
    cons = RedispatchConstraints.from_state(new_p, st, env)
    if infeasible or rng.random() < 0.15:
        # towards (or past) the edge of the sum band: every generator at one of its bounds
        gp = cons.gen_participating
        th = new_p[gp] + st.actual_dispatch[gp]
        inc = incr[gp]
        up = np.minimum(cls.gen_pmax[gp] - th, cls.gen_max_ramp_up[gp] - inc).sum()
        down = np.maximum(cls.gen_pmin[gp] - th, -cls.gen_max_ramp_down[gp] - inc).sum()
        edge = up if rng.random() < 0.5 else down
        extra = rng.uniform(0.5, 30.0) * np.sign(edge) if infeasible else -rng.uniform(0, 2) * np.sign(edge)
        st.amount_storage = f(edge + extra)
        st.sum_curtailment_mw = f(0.0)
        cons = RedispatchConstraints.from_state(new_p, st, env)
    return cons, st


def random_problems(rng, count, infeasible):
    SOURCE[0] = "inconsistent" if infeasible else "random"
    solver = drs.DefaultRedispatchSolver()
    made = 0
    while made < count:
        n = int(rng.choice([2, 3, 4, 5, 8, 12, 20, 35, 62], p=[.1, .12, .12, .12, .16, .14, .12, .07, .05]))
        cons, st = random_state(rng, n, infeasible)
        before = len(RECORDS)
        if infeasible:
            # grid2op's feasibility check would refuse it: call minimize as solve() does
            solver._prepare_solver_inputs = lambda c, s: (
                c.gen_participating.copy(),
                c.new_p - (s.gen_activeprod_t_redisp - s.actual_dispatch), None)
        solver.solve(cons, st)
        made += len(RECORDS) - before


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default=OUT)
    args = ap.parse_args()
    episode_problems()
    episode = [r for r in RECORDS]
    RECORDS.clear()
    # keep the episode's problems small in the file: every distinct one, at most 150
    seen, kept = set(), []
    for r in episode:
        key = json.dumps(r["x0"]) + json.dumps(r["lo"]) + str(r["total"])
        if key not in seen:
            seen.add(key)
            kept.append(r)
    step = max(1, len(kept) // 150)
    RECORDS.extend(kept[::step][:150])
    rng = np.random.default_rng(25)
    random_problems(rng, 200, infeasible=False)
    random_problems(rng, 30, infeasible=True)
    header = {"source": f"grid2op {fc.grid2op.__version__}, scipy {scipy.__version__}",
              "problems": len(RECORDS), "episode_problems_seen": len(kept)}
    os.makedirs(args.out, exist_ok=True)
    path = os.path.join(args.out, "dispatch_problems.jsonl.bz2")
    text = json.dumps(header) + "\n" + "".join(json.dumps(r) + "\n" for r in RECORDS)
    with open(path, "wb") as fh:
        fh.write(bz2.compress(text.encode(), compresslevel=9))
    stats = {}
    for r in RECORDS:
        k = (r["source"], r["nit"], r["status"])
        stats[k] = stats.get(k, 0) + 1
    print(path, os.path.getsize(path), "bytes;", sorted(stats.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
