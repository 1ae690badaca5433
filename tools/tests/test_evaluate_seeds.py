"""tools/train/evaluate_seeds.py: the pooled figures it writes into a card are those of the
`gridsentry eval --json` runs it names (run again here, one per seed, with and without --guard),
and the model file is untouched."""
import json
import pathlib
import shutil
import subprocess
import sys

import numpy as np
import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
BIN = ROOT / "target/release/gridsentry"
sys.path.insert(0, str(ROOT / "tools/train"))


@pytest.mark.skipif(not BIN.exists(), reason="target/release/gridsentry missing: cargo build --release")
def test_pooled_figures_are_those_of_the_named_runs(tmp_path):
    import evaluate_seeds

    for ext in (".onnx", ".json"):
        shutil.copy(ROOT / f"models/ppo{ext}", tmp_path / f"ppo{ext}")
    before = (tmp_path / "ppo.onnx").read_bytes()
    evaluate_seeds.main(["--model", str(tmp_path / "ppo.onnx"), "--split", "test", "--episodes", "1",
                         "--seeds", "0,1", "--adversaries", "random"])
    cell = json.loads((tmp_path / "ppo.json").read_text())["evaluation"]["seeds_test_random"]
    assert (tmp_path / "ppo.onnx").read_bytes() == before
    for who in ("model", "model_guarded", "do_nothing"):
        steps = []
        assert len(cell[who]["commands"]) == 2
        for cmd in cell[who]["commands"]:
            assert ("--guard" in cmd.split()) == (who == "model_guarded")
            # the guarded cells name their config: the default's planner has a time budget
            assert ("--config config/guard.toml" in cmd) == (who == "model_guarded")
            out = subprocess.run([str(BIN)] + cmd.split()[1:], cwd=ROOT, capture_output=True, text=True, check=True)
            steps += [e["steps"] for e in json.loads(out.stdout)["episodes"]]
        assert cell[who]["n_episodes"] == len(steps) == 2
        assert cell[who]["steps_mean"] == pytest.approx(np.mean(steps))
        assert cell[who]["steps_std"] == pytest.approx(np.std(steps))
