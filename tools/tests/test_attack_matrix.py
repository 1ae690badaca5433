"""tools/attack_matrix.py: the attacker a card says it was trained against is found for the agent
whose model, --guard and --config match (and only that one), the paired difference and its
standard error against `statistics`, malformed agents refused; and on the shipped
rte_case14_realistic test split each cell is the CLI's own run."""
import json
import pathlib
import statistics
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tools"))
import attack_matrix  # noqa: E402

BIN = ROOT / "target/release/gridsentry"
DATASET = str(ROOT / "data/rte_case14_realistic")


def test_the_trained_against_agent_is_marked_from_the_card():
    planner = attack_matrix.trained_against("models/adversary_adaptive.onnx")
    assert planner == {"agent": "models/adv_tppo_small.int8.onnx", "guard": True, "config": "config/planner.toml"}
    assert attack_matrix.is_own(planner, "models/adv_tppo_small.int8.onnx",
                                ["--guard", "--config", "config/planner.toml"])
    assert not attack_matrix.is_own(planner, "models/adv_tppo_small.int8.onnx",
                                    ["--guard", "--config", "config/guard.toml"])
    assert not attack_matrix.is_own(planner, "models/adv_tppo_small.int8.onnx", [])
    unguarded = attack_matrix.trained_against("models/adversary_test.onnx")
    assert unguarded == {"agent": "models/adv_ppo.onnx", "guard": False, "config": None}
    assert attack_matrix.is_own(unguarded, "models/adv_ppo.onnx", [])
    assert not attack_matrix.is_own(unguarded, "models/adv_ppo.onnx", ["--guard"])
    assert attack_matrix.trained_against("random") is None
    guard = attack_matrix.trained_against("models/adversary_adaptive_guard.onnx")
    assert attack_matrix.is_own(guard, "./models/adv_tppo_small.int8.onnx",
                                ["--guard", "--config", str(ROOT / "config/guard.toml")])
    assert not attack_matrix.is_own(guard, "models/adv_tppo_small.int8.onnx",
                                    ["--guard", "--config", "config/planner.toml"])
    policy = attack_matrix.trained_against("models/adversary_adaptive_policy.onnx")
    assert policy == {"agent": "models/adv_tppo_planner_ft.onnx", "guard": False, "config": None}
    assert attack_matrix.is_own(policy, "models/adv_tppo_planner_ft.onnx", [])


def test_paired_difference_matches_statistics():
    ref, other = {1: 10, 2: 20, 3: 7}, {1: 12, 2: 20, 3: 3}
    p = attack_matrix.paired(ref, other)
    d = [2, 0, -4]
    assert p["diff"] == pytest.approx(statistics.mean(d))
    assert p["diff_se"] == pytest.approx(statistics.stdev(d) / len(d) ** 0.5)
    assert (p["longer"], p["shorter"]) == (1, 1)
    with pytest.raises(SystemExit, match="different episodes"):
        attack_matrix.paired(ref, {1: 1})


@pytest.mark.parametrize("text", ["planner", "=models/a.onnx", "planner="])
def test_malformed_agents_are_refused(text):
    with pytest.raises(SystemExit, match="--agents"):
        attack_matrix.parse_agent(text)


@pytest.mark.skipif(not BIN.exists(), reason="needs target/release/gridsentry")
def test_cells_are_the_cli_s_own(tmp_path):
    out = tmp_path / "m.json"
    attack_matrix.main(["--dataset", DATASET, "--agents", "DoNothing=do-nothing", "reco=reconnect",
                        "--attackers", "models/adversary_test.onnx", "random", "--episodes", "2", "--json", str(out)])
    rep = json.loads(out.read_text())
    assert len(rep["cells"]) == 4 and rep["reference"] == "models/adversary_test.onnx"
    for cell in rep["cells"]:
        agent = {"DoNothing": "do-nothing", "reco": "reconnect"}[cell["agent"]]
        direct = json.loads(subprocess.run(
            [str(BIN), "eval", "--agent", agent, "--adversary", cell["attacker"], "--dataset", DATASET,
             "--split", "test", "--episodes", "2", "--seed", "0", "--json"],
            capture_output=True, text=True, check=True, cwd=ROOT).stdout)
        assert cell["steps"] == {str(e["id"]): e["steps"] for e in direct["episodes"]}
        assert not cell["own"]
        if cell["attacker"] == "random":
            ref = next(c for c in rep["cells"] if c["agent"] == cell["agent"] and c["attacker"] != "random")
            d = [cell["steps"][k] - ref["steps"][k] for k in ref["steps"]]
            assert cell["paired"]["diff"] == pytest.approx(statistics.mean(d))
