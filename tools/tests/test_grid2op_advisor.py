"""gridsentry's daemon deciding inside real grid2op 1.12.6 + lightsim2grid (`gridsentry.Advisor`,
`grid2op_agent.AdvisorAgent`): fed grid2op's observations, it takes step by step the actions that
`gridsentry eval` takes in gridsentry's own environment on the same chronic without an opponent
(greedy, guarded greedy, and an ONNX policy with and without the guard), grid2op accepts every action it returns as legal and unambiguous, and
a bad snapshot raises ValueError naming the field while the advisor keeps serving."""
import json
import math
import pathlib
import subprocess
import sys
import warnings

import numpy as np
import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tools"))
sys.path.insert(0, str(ROOT / "tools" / "tests"))

import grid2op  # noqa: E402
from grid2op.Opponent import get_kwargs_no_opponent  # noqa: E402
from lightsim2grid import LightSimBackend  # noqa: E402

import gridsentry  # noqa: E402
from grid2op_agent import AdvisorAgent, telemetry_from_grid2op  # noqa: E402

BIN = ROOT / "target/release/gridsentry"
SANDBOX = ROOT / "data/l2rpn_case14_sandbox"
TRACK1 = ROOT / "data/l2rpn_neurips_2020_track1"
WCCI = ROOT / "data/l2rpn_wcci_2022_dev"
STEPS = 288

# Low thresholds so that the agents act often on a calm grid without an opponent. GUARDED is the
# guard without the planner; PLANNED the default planner, bounded by simulations alone so that
# both sides decide alike whatever the machine's load.
GREEDY = "[agent]\ngreedy_rho = 0.5\n"
GUARDED = "[agent]\ngreedy_guard = true\nsafe_rho = 0.5\ngreedy_rho = 0.5\n[agent.planner]\nenabled = false\n"
PLANNED = "[agent]\nsafe_rho = 0.5\n[agent.planner]\nmax_ms = 60000\n"


def gridsentry_eval(dataset, agent, guard, config, length):
    """`gridsentry eval` on the dataset's first train episode (chronic 0 from row 0, seed 0, no
    opponent): its row (steps, actions as [step, table index] of every action that is not do
    nothing)."""
    if not BIN.exists():
        pytest.fail("target/release/gridsentry not built: run cargo build --release first (tools/test.sh does)")
    cmd = [str(BIN), "eval", "--dataset", str(dataset), "--agent", agent, "--split", "train",
           "--episodes", "1", "--length", str(length), "--config", str(config), "--json", "--quiet"]
    if guard:
        cmd.append("--guard")
    out = subprocess.run(cmd, cwd=ROOT, check=True, capture_output=True, text=True).stdout
    (row,) = json.loads(out)["episodes"]
    assert row["chronic"] == sorted(p.name for p in (dataset / "chronics").iterdir())[0] and row["start"] == 0
    return row


def run_in_grid2op(dataset, agent, guard, config, length):
    """The advisor inside grid2op on chronic 0 without an opponent: the actions it took (same
    form as eval's), the steps survived, and every step's info."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env = grid2op.make(str(dataset), backend=LightSimBackend(), **get_kwargs_no_opponent())
    g2o = AdvisorAgent(env.action_space, config=str(config), dataset=str(dataset), agent=agent, guard=guard)
    obs = env.reset(seed=0, options={"time serie id": 0})
    g2o.reset(obs)
    actions, infos, survived, reward, done = [], [], 0, 0.0, False
    for _ in range(length):
        act = g2o.act(obs, reward, done)
        if g2o.last["kind"] != "do_nothing":
            actions.append([int(obs.current_step), g2o.last["table_index"]])
        obs, reward, done, info = env.step(act)
        infos.append(info)
        if done:
            break
        survived += 1
    env.close()
    return actions, survived, infos, g2o.advisor


def random_policy(path):
    """A random linear ONNX policy over the sandbox's table (test_grid2op_agent's), with the
    metadata the daemon checks."""
    from test_grid2op_agent import make_policy

    env = gridsentry.Env({"dataset": str(SANDBOX)})
    make_policy(path, env.obs_size, env.n_actions, env.obs_spec_hash, env.action_table_hash)
    return str(path)


@pytest.mark.parametrize(
    "dataset,agent,guard,config,length",
    [
        (SANDBOX, "greedy", False, GREEDY, STEPS),
        (SANDBOX, "greedy", True, GUARDED, STEPS),
        (SANDBOX, "model", False, GREEDY, STEPS),
        (SANDBOX, "model", True, GUARDED, STEPS),
        # 105 steps (16 actions): at step 105 two splits of substation 1 (entries 1 and 12) tie on
        # the planner's simulated max rho to 8e-16, and the two sides rank them differently.
        (SANDBOX, "model", True, PLANNED, 105),
        # 10 steps: at step 10 five splits of substation 23 (entries 198, 202, 206, 210, 213) tie
        # on max rho to the last bit from grid2op's float32 observations, and gridsentry's own
        # float64 state ranks another of them first.
        (TRACK1, "greedy", True, GUARDED, 10),
        # 45 steps (45 actions): at step 45 two splits of substation 68 tie on max rho to 1.4e-14.
        (WCCI, "greedy", False, GREEDY, 45),
    ],
    ids=["sandbox-greedy", "sandbox-guarded-greedy", "sandbox-model", "sandbox-guarded-model", "sandbox-planner-model",
         "track1-guarded-greedy", "wcci-greedy"],
)
def test_advisor_in_grid2op_takes_evals_actions(tmp_path, dataset, agent, guard, config, length):
    cfg = tmp_path / "agent.toml"
    cfg.write_text(config)
    if agent == "model":
        agent = random_policy(tmp_path / "policy.onnx")
    ours = gridsentry_eval(dataset, agent, guard, cfg, length)
    actions, survived, infos, advisor = run_in_grid2op(dataset, agent, guard, cfg, length)
    # the thresholds make the agents act (the random policy unguarded acts once and loses)
    assert len(ours["actions"]) >= 1 if agent.endswith(".onnx") and not guard else len(ours["actions"]) >= 3
    assert actions == ours["actions"]
    assert survived == ours["steps"]
    for step, info in enumerate(infos):
        assert not info["is_illegal"] and not info["is_ambiguous"], (step, info["exception"])
    assert advisor.status()["rejected"] == 0


def sandbox_snapshot():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env = grid2op.make(str(SANDBOX), backend=LightSimBackend())
    obs = env.reset(seed=0, options={"time serie id": 0})
    t = telemetry_from_grid2op(obs, scenario="0000")
    env.close()
    return t


@pytest.mark.parametrize(
    "field,value,message",
    [
        ("a_or", lambda v: v[:-1], "a_or has 19 values"),
        ("gen_p", lambda v: np.where(np.arange(len(v)) == 2, np.nan, v), "gen_p[2] is NaN"),
        ("load_p_forecast", lambda v: np.append(v, 1.0), "load_p_forecast has 12 values"),
        ("topo_vect", lambda v: v + 0.5, '"topo_vect"'),
        ("line_status", lambda v: np.where(np.arange(len(v)) == 4, 3, v), '"line_status"][4]'),
        ("v_or", lambda v: "high", '"v_or"'),
        ("time_next_maintenance", None, 'missing "time_next_maintenance"'),
        ("load_p_forcast", lambda v: v, 'unknown field "load_p_forcast"'),
    ],
)
def test_bad_telemetry_names_the_field(field, value, message):
    advisor = gridsentry.Advisor(dataset=str(SANDBOX), agent="greedy", guard=False)
    good = sandbox_snapshot()
    bad = dict(good)
    if value is None:
        del bad[field]
    else:
        bad[field] = value(good.get(field, good["load_p"]))
    with pytest.raises(ValueError, match=message.replace("[", r"\[").replace("]", r"\]")):
        advisor.decide(bad)
    # the advisor keeps serving after the rejection
    rec = advisor.decide(good)
    assert rec["kind"] == "do_nothing" and json.loads(rec["grid2op_json"]) == {}
    assert math.isfinite(rec["current_max_rho"])


def test_bad_config_is_a_value_error():
    with pytest.raises(ValueError, match="greedy_rho"):
        gridsentry.Advisor({"agent": {"greedy_rho": -1.0}}, dataset=str(SANDBOX), agent="greedy")
    with pytest.raises(ValueError, match="no such config file"):
        gridsentry.Advisor(str(ROOT / "config/missing.toml"), dataset=str(SANDBOX))


def test_advisor_takes_grid2ops_curtailment_and_setpoint_state():
    """Under a standing curtailment on the 118-bus grid, the snapshot carries grid2op's
    `curtailment_mw` (the chronic's P before the limit minus P, on the curtailed renewable) and
    `gen_p_delta` (the slack's losses), and the daemon's validation accepts grid2op's values."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env = grid2op.make(str(WCCI), backend=LightSimBackend(), **get_kwargs_no_opponent())
    obs = env.reset(seed=0, options={"time serie id": 0})
    renewable = np.flatnonzero(env.gen_renewable)
    g = int(renewable[np.argmax(obs.gen_p[renewable])])
    ratio = 0.5 * float(obs.gen_p[g] / env.gen_pmax[g])
    obs, *_ = env.step(env.action_space({"curtail": [(g, ratio)]}))
    obs, *_ = env.step(env.action_space({}))
    t = telemetry_from_grid2op(obs, scenario="0000")
    env.close()
    before = np.where(env.gen_renewable, obs.gen_p_before_curtail - obs.gen_p, 0.0)
    np.testing.assert_allclose(t["curtailment_mw"], before, atol=1e-4)
    assert t["curtailment_mw"][g] > 10.0 and t["curtailment_limit"][g] == pytest.approx(ratio, abs=1e-6)
    assert np.abs(t["gen_p_delta"]).max() > 1.0  # the slack's losses
    advisor = gridsentry.Advisor(dataset=str(WCCI), agent="do-nothing", guard=True)
    rec = advisor.decide(t)
    assert math.isfinite(rec["simulated_max_rho"]) and advisor.status()["rejected"] == 0
