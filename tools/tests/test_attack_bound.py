"""tools/attack_bound.py: the attacks it calls lethal end the game whatever the agent does, as
replayed inside grid2op + LightSimBackend (the reference engine, not our simulator) with every
action of the agents' table, from the same chronic rows (same loads) on which the grid survives
without the attack, ending by the radial line's trip; the random-attack bound's induction
(with the agent hiding a line from the next attack) on cases computed by hand."""
import pathlib
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tools"))

import attack_bound  # noqa: E402

DATASET = str(ROOT / "data/rte_case14_realistic")


@pytest.fixture(scope="module")
def report():
    return attack_bound.compute(DATASET, episodes=3, margins=(0.0, 0.10), verify_events=2,
                                verify_grid2op_events=2)


def test_radial_cases_are_the_grids(report):
    cases = report["radial_cases"]
    assert [c["line"] for c in cases["9_10_12"]] == ["8_9_10", "5_10_7"]
    assert [c["line"] for c in cases["11_12_13"]] == ["5_11_8"]
    assert cases["1_3_3"] == [] and cases["1_4_4"] == [] and cases["3_6_15"] == []
    # substation 5 holds a generator: its voltage is the chronic's set-point, not a margin
    assert cases["9_10_12"][1]["feed_voltage"] == "generator set-point"


def test_lethal_attacks_end_the_game_in_grid2op_with_every_table_action(report):
    replays = report["verification"]["grid2op"]
    assert len(replays) == 2
    for r in replays:
        assert r["control_same_loads"], r
        assert r["control_survives_without_attack"], r
        assert r["actions_tried"] >= 120, r
        assert r["actions_surviving"] == [], r
        assert r["do_nothing_ends_by_radial_trip"], r
    for r in report["verification"]["events"]:
        assert r["actions_surviving"] == [], r


def test_random_bound_by_hand():
    """Two attack times (20, 40) in a 100-step episode, lines A (radial: can be hidden) and B
    (never lethal), computed by hand. A lethal at both times: 1/2 x 21 + 1/2 x (1/2 x 41 + 1/2 x
    100) = 45.75. A lethal only at 40: after A is attacked at 20 the agent keeps it out and
    reconnects it at 40, hidden from that attack: 1/2 x 100 + 1/2 x 70.5 = 85.25."""
    def can_stay_out(line, start, end):
        return True if line == "A" else None

    assert attack_bound.random_bound(100, [20, 40], ["A", "B"], [{"A": 22}, {"A": 42}], can_stay_out) == 45.75
    assert attack_bound.random_bound(100, [20, 40], ["A", "B"], [{}, {"A": 42}], can_stay_out) == 85.25
    # a line that may not stay out (its substation would trip) cannot be hidden
    assert attack_bound.random_bound(100, [20, 40], ["A", "B"], [{}, {"A": 42}],
                                     lambda line, a, b: None if line != "A" else (a is None)) == 70.5


def test_bad_dataset_and_attack_line_are_named(tmp_path):
    with pytest.raises(SystemExit, match="no such directory"):
        attack_bound.compute(str(tmp_path / "nowhere"))
    (tmp_path / "grid.json").write_text("{}")
    with pytest.raises(SystemExit, match="missing chronics"):
        attack_bound.compute(str(tmp_path))
    with pytest.raises(SystemExit, match="no line named 0_99_1"):
        attack_bound.compute(str(attack_bound.REPO / "data/rte_case14_realistic"), attack_lines=["0_99_1"])


def test_a_feed_at_the_extremity_end_without_a_generator_is_refused():
    s = {"name_line": ["a", "b"]}
    cases = {"x": [{"sub": 3, "line": 1, "feed_gens": [], "feed_is_origin": False}]}
    with pytest.raises(SystemExit, match="extremity end"):
        attack_bound.check_feed_measured(s, cases)
    cases["x"][0]["feed_gens"] = [0]  # a generator set-point bounds it instead
    attack_bound.check_feed_measured(s, cases)


@pytest.mark.parametrize("duration", [10, 48])
def test_grid2op_schedule_attacks_when_grid2ops_opponent_does(duration):
    """The attack times the bound reads from the Rust opponent (`--schedule grid2op`) are those of
    grid2op's own OpponentSpace on rte_case14_opponent (budget 0.5 a step, cooldown 288), with its
    48-step attacks and with eval's 10 steps: grid2op run with overflow trips off and every line
    reconnected once its cooldown allows, so that the opponent always has lines to attack."""
    import warnings

    import grid2op
    import numpy as np
    from grid2op.Parameters import Parameters
    from lightsim2grid import LightSimBackend

    horizon = 700
    param = Parameters()
    param.NO_OVERFLOW_DISCONNECTION = True
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env = grid2op.make(str(ROOT / "data/rte_case14_opponent"), backend=LightSimBackend(),
                           param=param, opponent_attack_duration=duration)
    env.seed(0)
    obs = env.reset()
    theirs, attacked_before = [], False
    for t in range(1, horizon):
        out = [int(x) for x in np.flatnonzero(~obs.line_status) if obs.time_before_cooldown_line[x] == 0]
        act = env.action_space({"set_line_status": [(out[0], 1)]} if out else {})
        obs, _, done, info = env.step(act)
        assert not done, info["exception"]
        attacked = info.get("opponent_attack_line") is not None and bool(np.any(info["opponent_attack_line"]))
        if attacked and not attacked_before:
            theirs.append((t, int(info["opponent_attack_duration"])))
        attacked_before = attacked
    ours = attack_bound.attack_windows("grid2op", duration, horizon)
    assert ours == theirs
    assert len(ours) == 3


def test_bad_schedule_and_attack_duration_are_named(capsys, monkeypatch):
    import gridsentry

    with pytest.raises(ValueError, match='schedule "weekly": expected paper or grid2op'):
        gridsentry.attack_windows("weekly", 100)
    with pytest.raises(ValueError, match="attack_duration: must be at least 1"):
        gridsentry.attack_windows("grid2op", 100, 0)
    monkeypatch.setattr(sys, "argv", ["attack_bound.py", "--attack-duration", "0"])
    with pytest.raises(SystemExit):
        attack_bound.main()
    assert "--attack-duration: must be at least 1" in capsys.readouterr().err
