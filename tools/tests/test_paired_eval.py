"""tools/paired_eval.py: the pairing of runs by (seed, episode), the difference's standard error
(against `statistics`), and the refusal of malformed cells; on the shipped rte_case14_realistic
test split at a few steps."""
import json
import pathlib
import statistics
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tools"))
import paired_eval  # noqa: E402

BIN = ROOT / "target/release/gridsentry"
DATASET = str(ROOT / "data/rte_case14_realistic")


def test_compare_pairs_runs_and_matches_statistics():
    ra = [{"command": "a", "steps": {1: 10, 2: 20}, "simulations": 5}, {"command": "a", "steps": {1: 7}, "simulations": 1}]
    rb = [{"command": "b", "steps": {1: 12, 2: 20}, "simulations": 3}, {"command": "b", "steps": {1: 3}, "simulations": 0}]
    c = paired_eval.compare(ra, rb)
    d = [2, 0, -4]
    assert c["runs"] == 3 and c["diff"] == pytest.approx(statistics.mean(d))
    assert c["diff_se"] == pytest.approx(statistics.stdev(d) / len(d) ** 0.5)
    assert (c["better"], c["worse"], c["same"]) == (1, 1, 1)
    assert c["a"][1] == pytest.approx(statistics.pstdev([10, 20, 7]))
    assert (c["simulations_a"], c["simulations_b"]) == (6, 3)
    with pytest.raises(SystemExit, match="different episodes"):
        paired_eval.compare(ra, [{"command": "b", "steps": {3: 1}, "simulations": 0}, rb[1]])


@pytest.mark.parametrize("cell", ["random", "random:", ":0", "random:x"])
def test_malformed_cells_are_refused(cell):
    with pytest.raises(SystemExit, match="--cells"):
        paired_eval.parse_cell(cell)


@pytest.mark.skipif(not BIN.exists(), reason="needs target/release/gridsentry")
def test_runs_are_the_cli_s_own(tmp_path):
    out = tmp_path / "p.json"
    paired_eval.main(["--dataset", DATASET, "--a", "do-nothing", "--b", "reconnect", "--cells", "random:0,1",
                      "--episodes", "2", "--length", "60", "--json", str(out)])
    rep = json.loads(out.read_text())
    cell = rep["cells"][0]
    assert cell["runs"] == 4
    for who, agent in (("runs_a", "do-nothing"), ("runs_b", "reconnect")):
        for seed, run in zip((0, 1), cell[who]):
            direct = json.loads(subprocess.run(
                [str(BIN), "eval", "--agent", agent, "--adversary", "random", "--dataset", DATASET, "--split", "test",
                 "--episodes", "2", "--seed", str(seed), "--length", "60", "--json"],
                capture_output=True, text=True, check=True, cwd=ROOT).stdout)
            assert run["steps"] == {str(e["id"]): e["steps"] for e in direct["episodes"]}
