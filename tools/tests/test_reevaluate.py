"""tools/train/reevaluate.py: a card's gridsentry-eval figures re-measured in place, the previous
ones kept with the reason, the model file untouched; a whole re-evaluation refuses a
non-protagonist card; `--cells` re-runs only the named cells by their own commands."""
import json
import pathlib
import shutil
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tools/train"))
BIN = ROOT / "target/release/gridsentry"


def test_reevaluate_keeps_history(tmp_path):
    if not BIN.exists():
        pytest.fail("target/release/gridsentry not built: run cargo build --release first (tools/test.sh does)")
    import reevaluate

    model = tmp_path / "ppo.onnx"
    shutil.copy(ROOT / "models/ppo.onnx", model)
    card = json.loads((ROOT / "models/ppo.json").read_text())
    card["settings"]["eval_episodes"] = 1
    before = {"marker": "previous figures"}
    card["evaluation"] = before
    card["quantization"] = {"evaluation_pending": "no evaluation has been run on this file"}
    (tmp_path / "ppo.json").write_text(json.dumps(card))
    onnx_bytes = model.read_bytes()
    reevaluate.main(["--model", str(model), "--adversaries", "none", "--reason", "test"])
    after = json.loads((tmp_path / "ppo.json").read_text())
    assert after["evaluation_history"][-1]["evaluation"] == before
    assert after["evaluation_history"][-1]["reason"] == "test"
    assert "evaluation_pending" not in after["quantization"]
    fig = after["evaluation"]["test_adversary_none"]
    base = after["evaluation"]["test_adversary_none_do_nothing_baseline"]
    assert fig["n_episodes"] == 1 and base["n_episodes"] == 1
    assert 0 < fig["steps_mean"] <= 864 and fig["attack_lines"]
    assert model.read_bytes() == onnx_bytes


def test_reevaluate_refuses_an_adversary_card(tmp_path):
    import reevaluate

    shutil.copy(ROOT / "models/adversary_test.onnx", tmp_path / "a.onnx")
    shutil.copy(ROOT / "models/adversary_test.json", tmp_path / "a.json")
    with pytest.raises(SystemExit, match="only protagonist"):
        reevaluate.main(["--model", str(tmp_path / "a.onnx"), "--reason", "test"])


def test_reevaluate_cells_reruns_only_the_named_cells_by_their_commands(tmp_path):
    if not BIN.exists():
        pytest.fail("target/release/gridsentry not built: run cargo build --release first (tools/test.sh does)")
    import subprocess

    import reevaluate

    shutil.copy(ROOT / "models/adversary_test.onnx", tmp_path / "a.onnx")
    card = json.loads((ROOT / "models/adversary_test.json").read_text())
    command = ("gridsentry eval --agent models/ppo.onnx --adversary random --dataset data/rte_case14_realistic "
               "--split test --episodes 1 --seed 3 --length 864 --json")
    stale = {"command": command, "steps_mean": -1.0, "reward_mean": -1.0, "n_episodes": 1}
    kept = {"command": command.replace("--seed 3", "--seed 4"), "steps_mean": -2.0}
    card["evaluation"] = {"protocol": "p", "stale": stale, "kept": kept}
    (tmp_path / "a.json").write_text(json.dumps(card))
    reevaluate.main(["--model", str(tmp_path / "a.onnx"), "--cells", "stale", "--reason", "a later build"])
    after = json.loads((tmp_path / "a.json").read_text())
    direct = json.loads(subprocess.run([str(BIN), *command.split()[1:]], cwd=ROOT, capture_output=True,
                                       text=True, check=True).stdout)
    new = after["evaluation"]["stale"]
    assert new["command"] == command and new["n_episodes"] == 1
    assert new["steps_mean"] == direct["steps_mean"] and new["reward_mean"] == direct["reward_mean"]
    assert after["evaluation"]["kept"] == kept and after["evaluation"]["protocol"] == "p"
    assert after["evaluation_history"][-1]["evaluation"] == {"stale": stale}
    assert after["evaluation_history"][-1]["reason"] == "a later build"
    head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True)
    if head.returncode == 0:
        assert after["evaluation_history"][-1]["measured_with"].split("+")[0] == head.stdout.strip()
    with pytest.raises(SystemExit, match="no cell with a command named"):
        reevaluate.main(["--model", str(tmp_path / "a.onnx"), "--cells", "protocol", "--reason", "x"])
