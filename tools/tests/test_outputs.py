"""The output rule (tools/outputs.py: replacing a file git tracks needs --force) as the tools
apply it, the training scripts' --help (each flag described, examples one per line) and their
progress-bar numbers."""
import math
import pathlib
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tools"))
sys.path.insert(0, str(ROOT / "tools" / "train"))

import outputs  # noqa: E402


def test_tracked_files_need_force(tmp_path):
    shipped = ROOT / "models/ppo.onnx"
    with pytest.raises(SystemExit, match="models/ppo.onnx.*--force"):
        outputs.check_writable([shipped, tmp_path / "x.onnx"], force=False)
    outputs.check_writable([shipped], force=True)
    outputs.check_writable([tmp_path / "x.onnx", ROOT / "runs/never/x.onnx"], force=False)


def test_repo_path_is_relative_inside_the_repository(tmp_path):
    assert outputs.repo_path(ROOT / "docs/results/generated/table.json") == "docs/results/generated/table.json"
    assert outputs.repo_path(tmp_path / "t.json") == str((tmp_path / "t.json").resolve())


def test_bar_numbers():
    import train_common

    assert train_common.bar_num(10000) == "10000"
    assert train_common.bar_num(float("nan")) == "-"
    assert train_common.bar_num(math.inf) == "-"
    assert train_common.bar_num(3.14159, ".1f") == "3.1"


def run_py(*args):
    return subprocess.run([sys.executable, *args], cwd=ROOT, capture_output=True, text=True, timeout=300)


def test_training_help_describes_each_flag_and_keeps_example_lines():
    out = run_py("tools/train/ppo.py", "--help")
    assert out.returncode == 0, out.stderr
    text = out.stdout
    assert "--run-dir RUN_DIR     metrics.csv, tb/, checkpoint.pt go here" in text, text
    assert "--force" in text
    # The docstring's example commands stay one per line.
    examples = [line for line in text.splitlines() if line.strip().startswith(".venv/bin/python tools/train/ppo.py")]
    assert len(examples) >= 2, text


def test_training_refuses_to_replace_a_shipped_model():
    out = run_py("tools/train/ppo.py", "--epochs", "1", "--out", "models/ppo.onnx")
    assert out.returncode != 0
    assert "models/ppo.onnx" in out.stderr and "--force" in out.stderr, out.stderr


def test_attack_bound_refuses_to_replace_the_committed_report():
    committed = ROOT / "docs/results/generated/attack_bound.json"
    before = committed.read_bytes()
    out = run_py("tools/attack_bound.py", "--episodes", "1", "--out", "docs/results/generated")
    assert out.returncode != 0
    assert "docs/results/generated/attack_bound.json" in out.stderr and "--force" in out.stderr, out.stderr
    assert committed.read_bytes() == before
