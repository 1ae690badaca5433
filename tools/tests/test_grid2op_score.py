"""tools/grid2op_score.py at a tiny scale inside real grid2op 1.12.6 + lightsim2grid: every entry
of the stored 36-bus tables is an unambiguous grid2op action, the greedy agent's choice is no
worse than doing nothing by grid2op's own simulate, the score run gives grid2op's score per
agent without writing into the repository's dataset folder, and on a 118-bus grid its numbers are
those of grid2op's score class called directly."""
import json
import pathlib
import sys
import warnings

import numpy as np
import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tools"))

import grid2op  # noqa: E402
from lightsim2grid import LightSimBackend  # noqa: E402

import grid2op_score  # noqa: E402

TRACK1 = ROOT / "data/l2rpn_neurips_2020_track1"
ICAPS = ROOT / "data/l2rpn_icaps_2021"


def make(path):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return grid2op.make(str(path), backend=LightSimBackend())


def test_stored_table_entries_are_grid2op_actions():
    for path in (TRACK1, ICAPS):
        env = make(path)
        table = ROOT / "data/tables" / f"{path.name}.json"
        entries = grid2op_score.load_table(table, path.name)
        assert 208 <= len(entries) <= 500
        actions = grid2op_score.table_actions(table, path)
        assert len(actions) == len(entries)
        for e, a in zip(entries, actions):
            action = env.action_space(a)
            ambiguous, why = action.is_ambiguous()
            assert not ambiguous, (e, why)
        env.close()


def test_greedy_choice_is_no_worse_than_doing_nothing():
    env = make(TRACK1)
    env.seed(0)
    obs = env.reset(options={"time serie id": 0})
    table = ROOT / "data/tables/l2rpn_neurips_2020_track1.json"
    entries = grid2op_score.load_table(table, TRACK1.name)
    actions = grid2op_score.table_actions(table, TRACK1)
    agent = grid2op_score.make_greedy(env.action_space, entries, actions, greedy_rho=0.0)
    chosen = agent.act(obs, 0.0)
    assert agent.simulations > 200
    nothing, *_ = obs.simulate(env.action_space({}))
    picked, _, done, info = obs.simulate(chosen)
    assert not done and not info["is_illegal"]
    assert grid2op_score.max_rho(picked) <= grid2op_score.max_rho(nothing) + 1e-6
    env.close()


def test_score_run_at_tiny_scale(capsys):
    before = sorted(p.name for p in TRACK1.iterdir())
    rc = grid2op_score.main(
        ["--dataset", str(TRACK1), "--agents", "do-nothing,greedy", "--nb-scenario", "1", "--max-step", "5"]
    )
    assert rc == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert out["score"] == "ScoreL2RPN2020"
    for name in ("do-nothing", "greedy"):
        row = out["agents"][name]
        assert row["total_steps"] == [5] and row["steps_survived"] == [5]
        assert np.isfinite(row["score_mean"])
    assert sorted(p.name for p in TRACK1.iterdir()) == before


def test_unknown_grid_and_agent_are_refused(tmp_path, capsys):
    assert grid2op_score.main(["--dataset", str(ROOT / "data/l2rpn_case14_sandbox")]) == 2
    assert "no grid2op score" in capsys.readouterr().err
    assert grid2op_score.main(["--dataset", str(TRACK1), "--agents", "ppo"]) == 2
    assert "unknown" in capsys.readouterr().err


def test_icaps_score_has_its_parts(capsys):
    rc = grid2op_score.main(
        ["--dataset", str(ICAPS), "--agents", "do-nothing", "--nb-scenario", "1", "--max-step", "5"]
    )
    assert rc == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert out["score"] == "ScoreICAPS2021"
    row = out["agents"]["do-nothing"]
    assert len(row["operation_scores"]) == len(row["alarm_scores"]) == len(row["scores"]) == 1


IDF = ROOT / "data/l2rpn_idf_2023"


def short_idf(folder: pathlib.Path, rows: int) -> pathlib.Path:
    """A copy of l2rpn_idf_2023 with its January chronic only, cut to its first `rows` rows (the
    forecast tables: 12 horizons per row): grid2op reads whole chronics at every reset, and the
    score class resets several environments."""
    import bz2
    import shutil

    dst = folder / IDF.name
    shutil.copytree(IDF, dst, ignore=shutil.ignore_patterns("2035-08-20_0"))
    for f in (dst / "chronics").glob("*/*.csv.bz2"):
        lines = bz2.decompress(f.read_bytes()).decode().splitlines(keepends=True)
        keep = rows * (12 if f.name.endswith("_forecasted.csv.bz2") else 1)
        assert len(lines) > keep, f
        f.write_bytes(bz2.compress("".join(lines[: 1 + keep]).encode()))
    return dst


def test_118_bus_score_is_grid2ops_own(tmp_path, capsys):
    """The script's ScoreL2RPN2023 numbers for do-nothing on l2rpn_idf_2023 (5 steps) are those of
    grid2op's own score class called directly on another copy of the dataset, part by part, and the
    script leaves its --dataset folder as it found it."""
    import shutil

    from grid2op.Agent import DoNothingAgent
    from grid2op.utils import ScoreL2RPN2023

    dataset = short_idf(tmp_path / "given", rows=8)
    copy = tmp_path / "reference" / IDF.name
    shutil.copytree(dataset, copy)
    before = sorted(str(p.relative_to(dataset)) for p in dataset.rglob("*"))

    rc = grid2op_score.main(["--dataset", str(dataset), "--agents", "do-nothing", "--max-step", "5"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert out["score"] == "ScoreL2RPN2023" and out["chronics"] == ["2035-01-15_0"]
    row = out["agents"]["do-nothing"]
    assert sorted(str(p.relative_to(dataset)) for p in dataset.rglob("*")) == before

    env = make(copy)
    reference = ScoreL2RPN2023(env, nb_scenario=1, env_seeds=[0], agent_seeds=[0], max_step=5)
    (parts,), survived, total = reference.get(DoNothingAgent(env.action_space))
    env.close()
    score, operation, renewable, assistant = (float(x) for x in parts)
    assert row["scores"] == [score]
    assert row["operation_scores"] == [operation]
    assert row["renewable_scores"] == [renewable]
    assert row["assistant_scores"] == [assistant]
    assert row["steps_survived"] == list(survived) == [5]
    assert row["total_steps"] == list(total) == [5]
    # the renewable and assistant parts keep do-nothing's score off the operation part's 0
    assert score != 0.0


def test_greedy_without_a_table_is_refused(tmp_path, capsys):
    missing = tmp_path / "none.json"
    rc = grid2op_score.main(["--dataset", str(IDF), "--agents", "greedy", "--table", str(missing)])
    assert rc == 2
    err = capsys.readouterr().err
    assert str(missing) in err and "--table" in err


def test_gridsentry_agents_score_through_the_daemon(capsys):
    """gridsentry's own agents run inside grid2op as its daemon decides (`AdvisorAgent`): the
    greedy and guarded greedy get grid2op's score, with the daemon's counters (nothing rejected)."""
    rc = grid2op_score.main(
        ["--dataset", str(TRACK1), "--agents", "gridsentry-greedy,gridsentry-guarded-greedy",
         "--nb-scenario", "1", "--max-step", "5"]
    )
    assert rc == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    for name, guard in (("gridsentry-greedy", False), ("gridsentry-guarded-greedy", True)):
        row = out["agents"][name]
        assert row["total_steps"] == [5] and row["steps_survived"] == [5]
        assert np.isfinite(row["score_mean"])
        assert row["model_id"] == "greedy" and row["advisor"]["guard"] is guard
        assert row["daemon_status"]["published"] == 5 and row["daemon_status"]["rejected"] == 0
    assert out["agents"]["gridsentry-guarded-greedy"]["advisor"]["config"].endswith("config/greedy_guard.toml")


def test_bad_model_agent_is_refused(capsys):
    assert grid2op_score.main(["--dataset", str(TRACK1), "--agents", "model:x.onnx:guarded"]) == 2
    assert "model:PATH:guard" in capsys.readouterr().err


def test_a_guarded_model_can_name_its_config():
    guarded = grid2op_score.advisor_args("model:m.onnx:guard:config/guard.toml", TRACK1, None)
    assert guarded["guard"] is True and guarded["config"] == str(grid2op_score.ROOT / "config/guard.toml")
    assert grid2op_score.advisor_args("model:m.onnx:guard", TRACK1, None)["config"].endswith("config/gridsentry.toml")
    with pytest.raises(ValueError, match="model:PATH:guard:CONFIG"):
        grid2op_score.advisor_args("model:m.onnx::config/guard.toml", TRACK1, None)
