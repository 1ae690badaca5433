"""tools/grid2op_opponent.py (the paper's schedule as a grid2op opponent) against gridsentry's own
paper schedule: same attack steps, durations, line cooldowns, flows and game-over step on chronic
000 of rte_case14_realistic with a do-nothing agent. One attackable line, so the target draw is
forced (cutting 3_6_15 there overloads its neighbours into a cascade: both end at step 22)."""
import json
import pathlib
import subprocess
import sys

import numpy as np
import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tools"))
BIN = ROOT / "target/release/gridsentry"
import grid2op  # noqa: E402  (tools/requirements.txt: installed by tools/setup-python.sh)
import lightsim2grid  # noqa: E402

import grid2op_opponent as opp  # noqa: E402

STEPS = 100
LINE = "3_6_15"


def grid2op_run(line=LINE, chronic=0):
    env = grid2op.make(str(ROOT / "data/rte_case14_realistic"),
                       backend=lightsim2grid.LightSimBackend(), **opp.paper_schedule_kwargs([line]))
    env.reset(seed=0, options={"time serie id": chronic, "max step": STEPS})
    dn = env.action_space({})
    out = []
    for _ in range(STEPS - 1):
        obs, _, done, info = env.step(dn)
        attacked = info.get("opponent_attack_line")
        out.append({
            "done": bool(done),
            "attacked": None if attacked is None or not np.any(attacked) else int(np.flatnonzero(attacked)[0]),
            "line_status": obs.line_status.tolist(),
            "cooldown": obs.time_before_cooldown_line.tolist(),
            "rho": obs.rho.tolist(),
        })
        if done:
            break
    return out


def gridsentry_run(line=LINE, chronic="000"):
    if not BIN.exists():
        pytest.fail("target/release/gridsentry not built: run cargo build --release first (tools/test.sh does)")
    cmd = [str(BIN), "episode", "--dataset", str(ROOT / "data/rte_case14_realistic"), "--chronic", chronic,
           "--max-steps", str(STEPS - 1), "--adversary", "random", "--schedule", "paper",
           "--attack-lines", line, "--json"]
    lines = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout.splitlines()
    return [json.loads(l) for l in lines if '"step"' in l]


def test_paper_schedule_matches_gridsentry():
    theirs, ours = grid2op_run(), gridsentry_run()
    assert len(theirs) == len(ours), (len(theirs), len(ours))
    assert [g["done"] for g in theirs] == [s["done"] for s in ours]
    line = 15
    starts = [k + 1 for k, s in enumerate(theirs) if s["attacked"] is not None
              and (k == 0 or theirs[k - 1]["attacked"] is None)]
    assert starts == [20], starts
    for k, (g, s) in enumerate(zip(theirs, ours), start=1):
        if s["done"]:
            continue
        assert g["line_status"] == s["line_status"], f"step {k}: line status"
        assert g["cooldown"][line] == s["time_before_cooldown_line"][line], f"step {k}: cooldown"
        np.testing.assert_allclose(s["rho"], g["rho"], rtol=1e-4, atol=1e-6, err_msg=f"step {k}: rho")
    assert ours[18]["line_status"][line] and not ours[19]["line_status"][line]
    assert ours[19]["time_before_cooldown_line"][line] == opp.DURATION - 1


@pytest.mark.parametrize("chronic", [0, 1])
def test_attacking_12_13_14_is_an_immediate_blackout_in_grid2op(chronic):
    """Why gridsentry's default attackable lines leave 12_13_14 out (`gridsentry attack-survey`, the
    paper's rule): in real grid2op its loss ends the episode two steps later, bus 13 being fed by
    8_13_11 alone, and gridsentry ends it at the same step."""
    theirs = grid2op_run("12_13_14", chronic)
    ours = gridsentry_run("12_13_14", f"{chronic:03d}")
    assert len(theirs) == 22 and theirs[-1]["done"], len(theirs)  # attack at step 20, over at 22
    assert [g["done"] for g in theirs] == [s["done"] for s in ours]


def test_learned_opponent_matches_gridsentry():
    """The learned adversary inside grid2op (LearnedScheduleOpponent) picks the same lines at the
    same steps as gridsentry's `episode --adversary ADV.onnx`, do-nothing agent, chronic 000."""
    model = ROOT / "models/adversary_test.onnx"
    dataset = ROOT / "data/rte_case14_realistic"
    env = grid2op.make(str(dataset), backend=lightsim2grid.LightSimBackend(),
                       **opp.learned_schedule_kwargs(model, dataset))
    env.reset(seed=0, options={"time serie id": 0, "max step": STEPS})
    dn = env.action_space({})
    theirs = []
    for k in range(1, STEPS):
        obs, _, done, info = env.step(dn)
        attacked = info.get("opponent_attack_line")
        if attacked is not None and np.any(attacked) and (not theirs or theirs[-1][0] < k - opp.DURATION + 1):
            theirs.append((k, int(np.flatnonzero(attacked)[0])))
        if done:
            break
    if not BIN.exists():
        pytest.fail("target/release/gridsentry not built: run cargo build --release first (tools/test.sh does)")
    cmd = [str(BIN), "episode", "--dataset", str(dataset), "--chronic", "000", "--max-steps", str(STEPS - 1),
           "--adversary", str(model), "--schedule", "paper", "--json"]
    lines = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout.splitlines()
    ours = []
    records = [json.loads(l) for l in lines if '"step"' in l]
    for step, s in enumerate(records, start=1):  # "step" is null on the game-over line
        attacked = s.get("opponent_attack_line") or []
        line = attacked[0] if isinstance(attacked, list) and attacked else attacked
        if isinstance(line, int) and line >= 0 and (not ours or ours[-1][0] < step - opp.DURATION + 1):
            ours.append((step, line))
    assert theirs and theirs == ours, (theirs, ours)
