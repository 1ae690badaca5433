"""The bindings' step info reports every line the opponent attacks, checked by grid2op itself.

The bindings play l2rpn_idf_2023's own opponent (`adversary: "dataset"`: grid2op's
`GeometricOpponentMultiArea`, one geometric opponent per area, so several lines can be attacked at
once) with a do-nothing agent on the January chronic (no maintenance), and report each step's
attacked lines in `info["opponent_attack_lines"]` (`info["opponent_attack_line"]` stays the first
of them). grid2op 1.12.6 + LightSimBackend then replays exactly those attacks (an opponent that
cuts, at each step, the lines the bindings reported for it, for one step at a time as the
multi-area opponent does) on the same chronic: grid2op's own `info["opponent_attack_line"]` must
name the same lines at every step, and its flows must be the bindings' flows (rho within 1e-4) to
the same game over. A report that left out a line would leave grid2op's grid with that line in
service, and its flows apart from the bindings' from that step on.
"""
import pathlib
import warnings

import numpy as np
import pytest

import grid2op
import gridsentry
from grid2op.Action import PowerlineSetAction
from grid2op.Opponent import BaseOpponent, UnlimitedBudget
from lightsim2grid import LightSimBackend

ROOT = pathlib.Path(__file__).resolve().parents[2]

DATASET = ROOT / "data/l2rpn_idf_2023"
# The opponent's seed: two areas attack at once from step 38, and the grid fails at step 123.
SEED = 4
STEPS = 150


class ReplayedAttacks(BaseOpponent):
    """Cuts, at step t, the lines of `attacks[t]` (one step long: it is asked again each step)."""

    def init(self, partial_env, attacks=None, **kwargs):
        self._attacks = attacks or {}

    def attack(self, observation, agent_action, env_action, budget, previous_fails):
        lines = self._attacks.get(int(observation.current_step) + 1)
        if not lines:
            return None, 1
        return self.action_space({"set_line_status": [(int(l), -1) for l in lines]}), 1


def bindings_run():
    env = gridsentry.Env({"dataset": str(DATASET), "adversary": "dataset", "chronics": [0],
                          "max_steps": STEPS, "seed": SEED})
    env.reset(chronic=0, seed=SEED)
    steps = []
    while True:
        _, _, done, info = env.step({})
        rho = np.asarray(env.raw_observation()["rho"])
        steps.append((info, rho))
        if done:
            return steps


def grid2op_run(attacks, n_steps):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env = grid2op.make(str(DATASET), backend=LightSimBackend(), opponent_class=ReplayedAttacks,
                           opponent_action_class=PowerlineSetAction, opponent_budget_class=UnlimitedBudget,
                           opponent_attack_duration=1, opponent_attack_cooldown=0, opponent_init_budget=0.0,
                           opponent_budget_per_ts=0.0, kwargs_opponent={"attacks": attacks})
    env.reset(seed=0, options={"time serie id": 0, "max step": n_steps + 1})
    dn = env.action_space({})
    out = []
    for _ in range(n_steps):
        obs, _, done, info = env.step(dn)
        attacked = info.get("opponent_attack_line")
        lines = [] if attacked is None else np.flatnonzero(attacked).tolist()
        out.append((lines, bool(done), None if done else np.asarray(obs.rho)))
        if done:
            break
    env.close()
    return out


def test_every_attacked_line_is_reported_as_grid2op_sees_it():
    ours = bindings_run()
    attacks = {info["step"]: info["opponent_attack_lines"] for info, _ in ours if info["opponent_attack_lines"]}
    assert attacks, "the opponent attacked"
    assert any(len(v) >= 2 for v in attacks.values()), f"two areas at once: {attacks}"
    for info, _ in ours:
        lines = info["opponent_attack_lines"]
        assert info["opponent_attack_line"] == (lines[0] if lines else None), info
    theirs = grid2op_run(attacks, len(ours))
    assert len(theirs) == len(ours), (len(theirs), len(ours))
    for k, ((info, rho), (lines, done, grho)) in enumerate(zip(ours, theirs), start=1):
        assert sorted(info["opponent_attack_lines"]) == lines, f"step {k}"
        assert info["game_over"] == (done and k < STEPS), f"step {k}"
        if grho is not None and not info["game_over"]:
            np.testing.assert_allclose(rho, grho, atol=1e-4, err_msg=f"step {k}: rho")
