"""tools/eval_table.py: the random column pools several attack seeds (mean ± std over every
episode run, each seed's own means kept)."""
import pathlib
import sys

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tools"))

import eval_table  # noqa: E402


def run(seed, steps):
    return {"seed": seed, "command": f"eval --seed {seed}", "steps_mean": sum(steps) / len(steps),
            "reward_mean": 0.5 * sum(steps) / len(steps),
            "episodes": [{"id": k, "steps": s, "reward": 0.5 * s} for k, s in enumerate(steps)]}


def test_pooled_cell():
    cell = eval_table.pooled([run(0, [10, 30]), run(100, [20, 60])])
    assert len(cell["episodes"]) == 4
    assert cell["steps_mean"] == 30.0 and cell["reward_mean"] == 15.0
    assert abs(cell["steps_std"] - (((20**2) + 0 + 10**2 + 30**2) / 4) ** 0.5) < 1e-12
    assert [p["seed"] for p in cell["per_seed"]] == [0, 100]
    assert [p["steps_mean"] for p in cell["per_seed"]] == [20.0, 40.0]
    assert cell["commands"] == ["eval --seed 0", "eval --seed 100"]


def test_single_seed_is_unchanged():
    cell = eval_table.pooled([run(0, [10, 30])])
    assert cell["steps_mean"] == 20.0 and "per_seed" not in cell


def test_only_keeps_row_names_that_hold_a_comma():
    names = [name for name, _, _ in eval_table.ROWS]
    assert "Adv-TPPO (guarded, rho only)" in names
    got = eval_table.row_names("Adv-TPPO,Adv-TPPO (guarded, rho only), Adv-TPPO int8", names)
    assert got == {"Adv-TPPO", "Adv-TPPO (guarded, rho only)", "Adv-TPPO int8"}
    # a piece that starts a known name but never completes it stays as given (reported unknown)
    assert eval_table.row_names("Adv-TPPO (guarded,PPO", names) == {"Adv-TPPO (guarded", "PPO"}
    assert eval_table.row_names("", names) == set()
