#!/usr/bin/env python3
"""Generate the l2rpn_wcci_2022_dev reference fixtures (tests/fixtures/env/wcci2022/*.jsonl.bz2).

Run from the repository root with the project venv:

    .venv/bin/python tools/reference/make_wcci2022_fixtures.py            # all fixtures
    .venv/bin/python tools/reference/make_wcci2022_fixtures.py --only dn_wcci2022_0
    .venv/bin/python tools/reference/make_wcci2022_fixtures.py --list
    .venv/bin/python tools/reference/make_wcci2022_fixtures.py --only dn_wcci2022_0 --out /tmp/wcci  # elsewhere

Versions: grid2op 1.12.6, lightsim2grid 1.2.0 (tools/requirements.txt).

Every env is `grid2op.make(<repo>/data/l2rpn_wcci_2022_dev, backend=LightSimBackend(),
other_rewards={"l2rpn": L2RPNReward}, **get_kwargs_no_opponent())` and every episode starts with
`env.reset(seed=0, options={"time serie id": k})`. The dataset has no parameters.json (its
params.json is chronix2grid's), so the parameters are grid2op's defaults. Its maintenance is drawn
by grid2op from maintenance_meta.json, whose probability is 0 in February (the month of its only
chronic): the header's `maintenance_steps` records that none was drawn.

Fixtures: `dn_wcci2022_0` (do-nothing, whole episode), `scripted_wcci2022_0` and
`scripted_wcci2022_1`, `scripted_wcci2022_2` (random legal sequences from `random_legal_script`: each step's action is
drawn by `draw_action` and kept only if grid2op's `obs.simulate` finds it legal, unambiguous,
with a valid redispatch, no game over and no new overflow; `_1` draws no redispatch). The
scripted ones take about 30 s each on one core. `table_wcci2022_0` plays action-table entries
(storage setpoints, curtailment limits: `table_script`), each converted to a grid2op action by
gridsentry's own conversion (the bindings' `table_action`, `TableAction::to_grid2op`; build them
first, tools/py/README.md), and records the entry beside the action (`entry`).

The format is the one of make_track1_fixtures.py (same float32 shortest decimals, bzip2) with the
118-bus grid's storage units and curtailment added to each step (`storage_charge`,
`storage_power`, `curtailment_limit`, `gen_p_before_curtail`); the header also holds the storage
names and characteristics as grid2op read them, so the Rust side can check it reads the same.
"""
import os
import sys
import warnings

import numpy as np

warnings.filterwarnings("ignore")

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import grid2op  # noqa: E402
from grid2op.Opponent import get_kwargs_no_opponent  # noqa: E402
from grid2op.Reward import L2RPNReward  # noqa: E402
from lightsim2grid import LightSimBackend  # noqa: E402

import fixture_common as fc  # noqa: E402
from fixture_common import blist, f32list, ilist, to_g2op  # noqa: E402

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))
DATASET = "l2rpn_wcci_2022_dev"
DATA = os.path.join(ROOT, "data", DATASET)
OUT = os.path.join(ROOT, "tests", "fixtures", "env", "wcci2022")
SOURCE = f"grid2op {grid2op.__version__} + lightsim2grid 1.2.0"

OBS_KEYS = [
    "rho", "line_status", "topo_vect", "gen_p", "actual_dispatch", "target_dispatch",
    "timestep_overflow", "time_before_cooldown_line", "time_before_cooldown_sub",
    "storage_charge", "storage_power", "storage_power_target", "curtailment_limit",
    "gen_p_before_curtail",
]
STEP_KEYS = ["step", "action", "reward", "reward_l2rpn", "done", "exception", "is_illegal",
             "is_ambiguous", "failed_redispatching", "disc_lines"] + OBS_KEYS


def make_env():
    return grid2op.make(DATA, backend=LightSimBackend(), other_rewards={"l2rpn": L2RPNReward},
                        **get_kwargs_no_opponent())


def obs_fields(obs):
    """fixture_common's observation fields and the storage and curtailment ones."""
    return {
        **fc.obs_fields(obs),
        "storage_charge": f32list(obs.storage_charge),
        "storage_power": f32list(obs.storage_power),
        "storage_power_target": f32list(obs.storage_power_target),
        "curtailment_limit": f32list(obs.curtailment_limit),
        "gen_p_before_curtail": f32list(obs.gen_p_before_curtail),
    }


def header_of(name, env, chronic_index, agent, notes):
    maint = np.asarray(env.chronics_handler.real_data.data.maintenance)
    return {
        "fixture": name, "dataset": DATASET,
        "chronic": os.path.basename(str(env.chronics_handler.get_id())),
        "chronic_index": chronic_index, "seed": 0, "agent": agent, "source": SOURCE,
        "survived": None, "steps": None, "notes": notes,
        "parameters": env.parameters.to_dict(),
        "name_line": [str(n) for n in env.name_line],
        "name_gen": [str(n) for n in env.name_gen],
        "name_load": [str(n) for n in env.name_load],
        "name_storage": [str(n) for n in env.name_storage],
        "gen_renewable": blist(env.gen_renewable),
        "gen_redispatchable": blist(env.gen_redispatchable),
        "storage_Emax": [float(x) for x in env.storage_Emax],
        "storage_Emin": [float(x) for x in env.storage_Emin],
        "storage_max_p_prod": [float(x) for x in env.storage_max_p_prod],
        "storage_max_p_absorb": [float(x) for x in env.storage_max_p_absorb],
        "storage_loss": [float(x) for x in env.storage_loss],
        "storage_charging_efficiency": [float(x) for x in env.storage_charging_efficiency],
        "storage_discharging_efficiency": [float(x) for x in env.storage_discharging_efficiency],
        "storage_pos_topo_vect": ilist(env.storage_pos_topo_vect),
        "maintenance_steps": int(maint.sum()),
    }


def run(name, chronic_index, agent, n_steps=None, script=None, notes="", out=OUT):
    entries = {}
    if callable(script):
        script = script()
    if isinstance(script, tuple):
        script, entries = script
        n_steps = max(script) + 2 if n_steps is None else n_steps
    env = make_env()
    obs = env.reset(seed=0, options={"time serie id": chronic_index})
    header = header_of(name, env, chronic_index, agent, notes)
    first = {"step": 0, "action": None, "reward": None, "reward_l2rpn": None, "done": False,
             "exception": [], "is_illegal": False, "is_ambiguous": False,
             "failed_redispatching": False, "disc_lines": None}
    first.update(obs_fields(obs))
    lines = [{k: first[k] for k in STEP_KEYS}]
    survived, done, t = 0, False, 0
    while not done:
        t += 1
        if n_steps is not None and t > n_steps:
            break
        ad = {} if agent == "do-nothing" else script.get(t, {})
        obs, reward, done, info = env.step(env.action_space(to_g2op(ad)))
        rec, game_over = fc.step_record(t, ad, reward, done, info)
        rec["disc_lines"] = ilist(info["disc_lines"])
        rec.update({k: None for k in OBS_KEYS} if game_over else obs_fields(obs))
        lines.append({k: rec[k] for k in STEP_KEYS})
        if t in entries:
            lines[-1]["entry"] = entries[t]
        if not game_over:
            survived = t
    header["survived"] = survived
    header["steps"] = len(lines) - 1
    fc.write_fixture(out, name, header, lines)
    env.close()
    return header, lines


def draw_action(rng, obs, env, redispatch=True):
    """One random candidate mixing at most one topology or line-status change (MAX_SUB_CHANGED
    and MAX_LINE_STATUS_CHANGED are 1) with redispatch, set_storage and curtail. Values are
    multiples of 1/4 MW and curtailment ratios multiples of 1/16, exact in float32."""
    cls = type(env)
    ad = {}
    kind = rng.choice(["none", "bus", "line"], p=[0.6, 0.25, 0.15])
    if kind == "bus":
        big = [s for s in range(cls.n_sub) if cls.sub_info[s] >= 4]
        s = int(rng.choice(big))
        n = int(cls.sub_info[s])
        beg = int(np.sum(cls.sub_info[:s]))
        cur = [int(v) for v in obs.topo_vect[beg:beg + n]]
        if any(v == 2 for v in cur):
            new = [1 if v > 0 else v for v in cur]
        else:
            k = int(rng.integers(2, n - 1))
            on2 = set(int(i) for i in rng.choice(n, size=k, replace=False))
            new = [2 if i in on2 and cur[i] > 0 else cur[i] for i in range(n)]
        ad["set_bus"] = {"substations_id": [[s, new]]}
    elif kind == "line":
        off = np.nonzero(~obs.line_status & (obs.time_before_cooldown_line == 0))[0]
        if len(off) and rng.random() < 0.7:
            ad["set_line_status"] = [[int(rng.choice(off)), 1]]
        else:
            on = np.nonzero(obs.line_status)[0]
            ad["set_line_status"] = [[int(rng.choice(on)), -1]]
    q = lambda x: float(np.round(x * 4.0) / 4.0) + 0.0  # noqa: E731 (+ 0.0: no -0.0)
    if redispatch and rng.random() < 0.35:
        gens = np.nonzero(cls.gen_redispatchable & (obs.gen_p > 0.0))[0]
        ad["redispatch"] = [
            [int(g), q(rng.uniform(-0.5 * cls.gen_max_ramp_down[g], 0.5 * cls.gen_max_ramp_up[g]))]
            for g in rng.choice(gens, size=int(rng.integers(1, 3)), replace=False)
        ]
    if rng.random() < 0.6:
        units = rng.choice(cls.n_storage, size=int(rng.integers(1, 4)), replace=False)
        ad["set_storage"] = [
            [int(u), q(rng.uniform(-cls.storage_max_p_prod[u], cls.storage_max_p_absorb[u]))]
            for u in units
        ]
    if rng.random() < 0.3:
        ren = np.nonzero(cls.gen_renewable)[0]
        ad["curtail"] = [[int(g), float(rng.integers(4, 17)) / 16.0]
                         for g in rng.choice(ren, size=int(rng.integers(1, 3)), replace=False)]
    return ad


def random_legal_script(chronic_index, seed, n_steps, tries=20, redispatch=True, make=None):
    """{step: action dict}: at each step a random candidate (`draw_action`) that grid2op's
    `obs.simulate` finds legal, unambiguous, with a valid redispatch, no game over and no line
    above its thermal limit that was not already (else the next of `tries` candidates, else
    do-nothing), played in grid2op to get the next state. `make` builds the env (default: this
    dataset's)."""
    rng = np.random.default_rng(seed)
    env = (make or make_env)()
    obs = env.reset(seed=0, options={"time serie id": chronic_index})
    script = {}
    for t in range(1, n_steps + 1):
        ad = {}
        for _ in range(tries):
            cand = draw_action(rng, obs, env, redispatch)
            sim_obs, _, sim_done, sim_info = obs.simulate(env.action_space(to_g2op(cand)))
            if not (sim_done or sim_info["is_illegal"] or sim_info["is_ambiguous"]
                    or sim_info["failed_redispatching"]
                    or sim_obs.rho.max() >= max(1.0, obs.rho.max())):
                ad = cand
                break
        obs, _, done, info = env.step(env.action_space(to_g2op(ad)))
        assert not (info["is_illegal"] or info["is_ambiguous"]), (t, ad, info["exception"])
        if ad:
            script[t] = ad
        if done:
            break
    env.close()
    return script


def table_script():
    """({step: grid2op action dict}, {step: table entry}) for `table_wcci2022_0`: storage
    charge and discharge at full and half power; storage unit 1 disconnected by set_bus (not a
    table entry), then asked to charge (grid2op: illegal) and reconnected; curtailment of the
    renewable generator that produces least (above 1 MW) at reset to 50 %, kept a step, to 0, then
    lifted (ratio 1); then every storage and curtailment entry of the stored table
    (data/tables/l2rpn_wcci_2022_dev.json), in its order, until grid2op's game over (curtailing
    its renewables to 0 one after the other, then lifting, asks more than the ramps allow). The
    dicts are gridsentry's conversion of each entry (the bindings' `table_action` of a table made
    of these entries)."""
    import json
    import tempfile

    from gridsentry import Env as GsEnv

    env = make_env()
    obs = env.reset(seed=0, options={"time serie id": 0})
    ren = np.nonzero(type(env).gen_renewable)[0]
    producing = [int(k) for k in ren if obs.gen_p[k] > 1.0]
    g = min(producing, key=lambda k: float(obs.gen_p[k]))
    env.close()
    plan = [
        {"kind": "storage", "unit": 0, "mw": 12.0},
        {"kind": "storage", "unit": 0, "mw": -6.0},
        {"kind": "storage", "unit": 3, "mw": -12.0},
        {"kind": "storage", "unit": 5, "mw": 6.0},
        {"set_bus": {"storages_id": [[1, -1]]}},
        {"kind": "storage", "unit": 1, "mw": 6.0},
        {"set_bus": {"storages_id": [[1, 1]]}},
        {"kind": "storage", "unit": 1, "mw": 6.0},
        {"kind": "curtail", "generator": g, "ratio": 0.5},
        None,
        {"kind": "curtail", "generator": g, "ratio": 0.0},
        {"kind": "curtail", "generator": g, "ratio": 1.0},
    ]
    with open(os.path.join(ROOT, "data", "tables", DATASET + ".json")) as fh:
        plan += [e for e in json.load(fh)["actions"] if e["kind"] in ("storage", "curtail")]
    entries = [e for e in plan if e is not None and "kind" in e]
    table = {"version": 1, "grid": DATASET, "actions": [{"kind": "do_nothing"}] + entries}
    with tempfile.NamedTemporaryFile("w", suffix=".json") as fh:
        json.dump(table, fh)
        fh.flush()
        ours = GsEnv({"dataset": DATA, "action_table": fh.name})
        converted = [ours.table_action(k + 1) for k in range(len(entries))]
    script, by_step, k = {}, {}, 0
    for t, item in enumerate(plan, start=1):
        if item is None:
            continue
        if "kind" in item:
            script[t], by_step[t] = converted[k], item
            k += 1
        else:
            script[t] = item
    return script, by_step


def fixture_specs():
    return {
        "dn_wcci2022_0": dict(chronic_index=0, agent="do-nothing",
                              notes="do-nothing, opponent off, whole episode"),
        "scripted_wcci2022_0": dict(
            chronic_index=0, agent="scripted",
            script=lambda: random_legal_script(chronic_index=0, seed=2025, n_steps=288),
            notes="random legal sequence (random_legal_script, seed 2025): topology, line "
                  "status, redispatch, set_storage and curtail, filtered by obs.simulate"),
        "scripted_wcci2022_1": dict(
            chronic_index=0, agent="scripted",
            script=lambda: random_legal_script(chronic_index=0, seed=2026, n_steps=288,
                                               redispatch=False),
            notes="random legal sequence without redispatch (random_legal_script, seed 2026): "
                  "topology, line status, set_storage and curtail, filtered by obs.simulate"),
        "scripted_wcci2022_2": dict(
            chronic_index=0, agent="scripted",
            script=lambda: random_legal_script(chronic_index=0, seed=2027, n_steps=288),
            notes="random legal sequence (random_legal_script, seed 2027): topology, line "
                  "status, redispatch, set_storage and curtail, filtered by obs.simulate"),
        "table_wcci2022_0": dict(
            chronic_index=0, agent="scripted", script=table_script,
            notes="action-table storage and curtailment entries (table_script), converted by "
                  "gridsentry's TableAction::to_grid2op"),
    }


def main():
    specs = fixture_specs()
    return fc.main(__doc__, list(specs), OUT, lambda n, out: fc.summary(*run(n, **specs[n], out=out)))


if __name__ == "__main__":
    sys.exit(main())
