#!/usr/bin/env python3
"""Generate the refused-redispatch reference fixtures (tests/fixtures/env/refused_redispatch/).

Run from the repository root with the project venv:

    .venv/bin/python tools/reference/make_refused_redispatch_fixtures.py             # all three
    .venv/bin/python tools/reference/make_refused_redispatch_fixtures.py --only refused_redispatch_sandbox
    .venv/bin/python tools/reference/make_refused_redispatch_fixtures.py --list
    .venv/bin/python tools/reference/make_refused_redispatch_fixtures.py --out /tmp/fx   # to compare

Versions: grid2op 1.12.6, lightsim2grid 1.2.0 (tools/requirements.txt). About 5 s on 2 cores.

What they pin: grid2op's handling of a redispatch it refuses because a target dispatch leaves
[-(Pmax - Pmin), Pmax - Pmin] (`BaseEnv._get_already_modified_gen`, then `_prepare_redisp`,
then `_aux_apply_redisp`):

* `_get_already_modified_gen` first adds the action's redispatch to the targets (a generator
  redispatched for the first time, |delta| > 1e-7, gets target = actual dispatch + delta) and
  sets `_already_modified_gen` for every generator the action redispatches;
* `_prepare_redisp` finds a target out of range and undoes it with `_target_dispatch -=
  redispatch`: a generator redispatched before gets its previous target back, a generator the
  refused action redispatched for the first time keeps target = its actual dispatch, and
  `_already_modified_gen` stays set for it. The balancing of this and every later step then
  weighs it (the SLSQP objective only counts the already modified generators), and its next
  redispatch adds to that target;
* `_aux_apply_redisp` replaces the action by do-nothing for what comes after (the storage
  charge goes back, cooldowns), but `step` has already added the action's topology and line
  status to the backend action (`_aux_update_backend_action`, before `_aux_apply_redisp`), so
  they are applied, without cooldown.

Fixtures (each step line also records `already_modified_gen`, grid2op's private flags, read as
`env._already_modified_gen`):

* `refused_redispatch_sandbox` (l2rpn_case14_sandbox, chronic 0000): gen 5 (hydro, Pmax - Pmin =
  100, ramp 15) redispatched +15 six times (target 90), refused at t=7 (+15 alone: 105 > 100)
  and at t=8 together with gen 1's first redispatch (-10); do-nothing, then gen 1 +5 at t=15,
  gen 0's first redispatch refused with gen 5 at t=20, do-nothing to t=30.
* `refused_redispatch_topology_sandbox` (sandbox, chronic 0000): gen 5 +15 six times, then a
  refused redispatch together with a line disconnection (t=7), with a substation split (t=9),
  and the line's reconnection and the substation's return at t=11 / t=13 (legal: no cooldown
  was set), do-nothing to t=20.
* `refused_redispatch_wcci2022` (l2rpn_wcci_2022_dev, chronic 0, opponent off): gen 58
  (Pmax - Pmin = 150, ramp 5.3) redispatched +5.3 each step from t=1 (target 148.4 at t=28),
  refused at t=29 with gen 8's first redispatch (+5), two storage setpoints and a curtailment
  of gen 0 to 50 %
  (grid2op cancels the storage charge, keeps the curtailment), do-nothing, gen 8 -3 at t=36,
  do-nothing to t=45.

Format: make_wcci2022_fixtures.py's (fixture_common's float32 shortest decimals, bzip2 JSON
lines; the 118-bus grid's storage and curtailment fields on its fixture) plus
`already_modified_gen` on every line.
"""
import os
import sys
import warnings

warnings.filterwarnings("ignore")

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import fixture_common as fc  # noqa: E402
import make_wcci2022_fixtures as wcci  # noqa: E402
from fixture_common import blist, ilist, to_g2op  # noqa: E402

ROOT = fc.ROOT
OUT = os.path.join(ROOT, "tests", "fixtures", "env", "refused_redispatch")


def rd(*pairs):
    return {"redispatch": [[g, d] for g, d in pairs]}


def sandbox_script():
    s = {t: rd((5, 15.0)) for t in range(1, 7)}
    s[7] = rd((5, 15.0))
    s[8] = rd((5, 15.0), (1, -10.0))
    s[15] = rd((1, 5.0))
    s[20] = rd((5, 15.0), (0, 4.0))
    return s


def topology_script():
    s = {t: rd((5, 15.0)) for t in range(1, 7)}
    s[7] = {**rd((5, 15.0)), "set_line_status": [[13, -1]]}
    s[9] = {**rd((5, 15.0)), "set_bus": {"substations_id": [[1, [1, 1, 2, 1, 2, 1]]]}}
    s[11] = {"set_line_status": [[13, 1]]}
    s[13] = {"set_bus": {"substations_id": [[1, [1, 1, 1, 1, 1, 1]]]}}
    return s


def wcci_script():
    s = {t: rd((58, 5.3)) for t in range(1, 29)}
    s[29] = {**rd((58, 5.3), (8, 5.0)), "set_storage": [[0, 6.0], [3, -6.0]],
             "curtail": [[WCCI_CURTAILED, 0.5]]}
    s[36] = rd((8, -3.0))
    return s


# a renewable generator of l2rpn_wcci_2022_dev that produces before t=29 of chronic 0 (checked)
WCCI_CURTAILED = 0

SPECS = {
    "refused_redispatch_sandbox": ("l2rpn_case14_sandbox", sandbox_script, 30),
    "refused_redispatch_topology_sandbox": ("l2rpn_case14_sandbox", topology_script, 20),
    "refused_redispatch_wcci2022": ("l2rpn_wcci_2022_dev", wcci_script, 45),
}


def obs_fields(env, obs):
    out = wcci.obs_fields(obs) if type(env).n_storage > 0 else fc.obs_fields(obs)
    out["already_modified_gen"] = blist(env._already_modified_gen)
    return out


def generate(name, out):
    dataset, make_script, n_steps = SPECS[name]
    script = make_script()
    notes = __doc__.split(f"* `{name}`")[1].split("\n* ")[0].split("\n\n")[0]
    notes = " ".join(notes.split())
    env = fc.make_env(os.path.join(ROOT, "data", dataset), opponent=False)
    obs = env.reset(seed=0, options={"time serie id": 0})
    if type(env).n_storage > 0:
        header = wcci.header_of(name, env, 0, "scripted", notes)
        assert type(env).gen_renewable[WCCI_CURTAILED]
    else:
        header = fc.header(name, dataset, env, 0, 0, "scripted", notes)
    first = {"step": 0, "action": None, "reward": None, "reward_l2rpn": None, "done": False,
             "exception": [], "is_illegal": False, "is_ambiguous": False,
             "failed_redispatching": False, "disc_lines": None}
    first.update(obs_fields(env, obs))
    lines = [first]
    survived = 0
    for t in range(1, n_steps + 1):
        ad = script.get(t, {})
        if t == 29 and name == "refused_redispatch_wcci2022":
            assert obs.gen_p[WCCI_CURTAILED] > 1.0, obs.gen_p[WCCI_CURTAILED]
        obs, reward, done, info = env.step(env.action_space(to_g2op(ad)))
        rec, game_over = fc.step_record(t, ad, reward, done, info)
        rec["disc_lines"] = ilist(info["disc_lines"])
        if game_over:
            raise RuntimeError(f"{name} t={t}: game over {rec['exception']}")
        rec.update(obs_fields(env, obs))
        lines.append(rec)
        survived = t
        if done:
            break
    header["survived"] = survived
    header["steps"] = len(lines) - 1
    header["refused_steps"] = [r["step"] for r in lines[1:] if r["failed_redispatching"]]
    fc.write_fixture(out, name, header, lines)
    env.close()
    return fc.summary(header, lines)


def main():
    return fc.main(__doc__, list(SPECS), OUT, generate)


if __name__ == "__main__":
    sys.exit(main())
