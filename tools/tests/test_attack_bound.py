"""tools/attack_bound.py: the attacks it calls lethal end the game whatever the agent does, as
replayed inside grid2op + LightSimBackend (the reference engine, not our simulator) with every
action of the agents' table, from the same chronic rows (same loads) on which the grid survives
without the attack; a wider voltage margin only raises the bounds."""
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
    for r in report["verification"]["events"]:
        assert r["actions_surviving"] == [], r


def test_a_wider_voltage_margin_only_raises_the_bound(report):
    tight, wide = report["margins"]["0.0"], report["margins"]["0.1"]
    for a, b in zip(tight["per_episode"], wide["per_episode"]):
        assert a["learned_bound"] <= b["learned_bound"] <= 864
        assert a["random_bound"] <= b["random_bound"] + 1e-9
        # the random attacker can only kill at lethal attacks, the first of which ends the
        # optimal attacker's episode
        assert a["learned_bound"] <= a["random_bound"] + 1e-9
