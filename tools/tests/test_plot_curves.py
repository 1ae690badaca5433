"""tools/train/plot_curves.py draws the committed training logs (docs/results/training/*.csv) into
a PNG, and those logs are the runs behind the shipped models (last global_step = card steps)."""
import csv
import json
import pathlib
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parents[2]


def test_curves_png_from_the_committed_runs(tmp_path):
    out = tmp_path / "curves.png"
    subprocess.run([sys.executable, str(ROOT / "tools/train/plot_curves.py"), "--out", str(out)],
                   check=True, cwd=ROOT)
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 20_000
    runs = sorted((ROOT / "docs/results/training").glob("*.csv"))
    shipped = {"ppo", "tppo", "adv_ppo", "adv_tppo", "adversary_train", "adversary_test"}
    assert shipped <= {r.stem for r in runs}, f"training logs missing for {shipped - {r.stem for r in runs}}"
    for run in runs:
        with run.open() as f:
            last = list(csv.DictReader(f))[-1]
        card_path = ROOT / "models" / f"{run.stem}.json"
        if not card_path.exists():  # the pre-training ablation runs live in models/ablation/
            card_path = ROOT / "models" / "ablation" / f"{run.stem}.json"
        card = json.loads(card_path.read_text())
        assert int(float(last["global_step"])) == card["steps"], run.name
