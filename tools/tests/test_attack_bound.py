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
