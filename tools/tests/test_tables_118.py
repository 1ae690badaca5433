"""The stored reduced action tables of the 118-bus grids (data/tables/l2rpn_wcci_2022_dev.json,
data/tables/l2rpn_idf_2023.json) inside real grid2op 1.12.6 + lightsim2grid: every entry, converted
by gridsentry's own conversion as tools/grid2op_score.py gets it (`TableAction::to_grid2op`, through the
bindings), is an action grid2op
builds without an exception, finds unambiguous, and plays from the first state of the dataset's
first chronic (`obs.simulate`, the dataset's own game rules: `RulesByArea` on idf_2023) without
declaring it illegal or ambiguous. The wcci table holds storage and curtailment entries (the selection's
pool has them on these grids); their grid2op forms carry exactly the entry's unit and value."""
import pathlib
import sys
import warnings

import numpy as np
import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tools"))

import grid2op  # noqa: E402
from grid2op.Exceptions import AmbiguousAction, IllegalAction  # noqa: E402
from grid2op.Opponent import get_kwargs_no_opponent  # noqa: E402
from lightsim2grid import LightSimBackend  # noqa: E402

import grid2op_score  # noqa: E402

GRIDS = ["l2rpn_wcci_2022_dev", "l2rpn_idf_2023"]


@pytest.mark.parametrize("grid", GRIDS)
def test_stored_118_bus_table_entries_are_legal_grid2op_actions(grid):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env = grid2op.make(str(ROOT / "data" / grid), backend=LightSimBackend(), **get_kwargs_no_opponent())
    obs = env.reset(seed=0, options={"time serie id": 0})
    table = ROOT / "data/tables" / f"{grid}.json"
    entries = grid2op_score.load_table(table, grid)
    assert 208 <= len(entries) <= 500
    kinds = {e["kind"] for e in entries}
    assert kinds <= {"do_nothing", "set_substation", "reconnect", "redispatch", "storage", "curtail"}, kinds
    assert {"set_substation", "reconnect"} <= kinds
    assert sum(e["kind"] == "reconnect" for e in entries) == env.n_line
    actions = grid2op_score.table_actions(table, ROOT / "data" / grid)
    assert len(actions) == len(entries)
    for e, a in zip(entries, actions):
        action = env.action_space(a)
        if e["kind"] == "storage":
            assert action.storage_p[e["unit"]] == pytest.approx(e["mw"]) and e["mw"] != 0.0, e
            assert np.count_nonzero(action.storage_p) == 1, e
        if e["kind"] == "curtail":
            assert type(env).gen_renewable[e["generator"]], e
            assert action.curtail[e["generator"]] == pytest.approx(e["ratio"]), e
            assert np.count_nonzero(action.curtail != -1.0) == 1, e
        ambiguous, why = action.is_ambiguous()
        assert not ambiguous, (e, why)
        legal, reason = env._game_rules(action=action, env=env)
        assert legal, (e, reason)
        _, _, _, info = obs.simulate(action)
        assert not info["is_illegal"] and not info["is_ambiguous"], (e, info["exception"])
        bad = [x for x in info["exception"] if isinstance(x, (AmbiguousAction, IllegalAction))]
        assert not bad, (e, bad)
    env.close()
