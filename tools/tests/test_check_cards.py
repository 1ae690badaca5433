"""tools/check_cards.py: every committed card's evaluation commands run from a clone and give the
card's per-episode figures; a doctored figure and a command naming an uncommitted file are caught;
a command on a generated data set runs with --generated against the folder's fingerprint (computed
here with coreutils' sha256sum, docs/SCENARIOS.md's command)."""
import json
import pathlib
import shutil
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tools"))
BIN = ROOT / "target/release/gridsentry"


def built():
    if not BIN.exists():
        pytest.fail("target/release/gridsentry not built: run cargo build --release first (tools/test.sh does)")


def test_every_committed_card_reproduces(capsys):
    built()
    import check_cards

    cards = [json.loads(p.read_text()) for p in (ROOT / "models").rglob("*.json")]
    cards = [c for c in cards if any(check_cards.cells(c))]
    # Cells on generated data sets (the card's generated_data, under runs/) run with --generated only.
    cells = [c for card in cards for _, _, c in check_cards.cells(card)
             if not check_cards.names_generated(c["command"], check_cards.generated_data(card))]
    skipped = sum(1 for card in cards for _ in check_cards.cells(card)) - len(cells)
    compared = sum("measured_against" not in c for c in cells)
    assert compared >= 80  # 82 on 2026-12-22: a card that loses its cells fails here
    assert check_cards.main([]) == 0, capsys.readouterr().out
    out = capsys.readouterr().out
    assert f"every cell reproduces ({len(cells)} cells)" in out
    assert out.count(": same") == compared, out
    assert out.count(": skipped") == skipped, out


def one_cell_card(tmp_path, **changes):
    """ppo's no-attack cell cut to its first episode (the command asks for one episode)."""
    card = json.loads((ROOT / "models/ppo.json").read_text())
    cell = dict(card["evaluation"]["test_adversary_none"])
    cell["command"] = cell["command"].replace("--episodes 30", "--episodes 1")
    cell["episodes"] = cell["episodes"][:1]
    cell.update(changes)
    path = tmp_path / "card.json"
    path.write_text(json.dumps({"evaluation": {"test_adversary_none": cell}}))
    return path, cell


def test_a_doctored_figure_and_a_missing_file_are_reported(tmp_path, capsys):
    built()
    import check_cards

    good, cell = one_cell_card(tmp_path)
    assert check_cards.main([str(good)]) == 0

    episode = dict(cell["episodes"][0], steps=cell["episodes"][0]["steps"] - 1)
    doctored, _ = one_cell_card(tmp_path, episodes=[episode])
    capsys.readouterr()
    assert check_cards.main([str(doctored)]) == 1
    assert "DIFFERENT" in capsys.readouterr().out

    name = "runs/no-such-run-of-test-check-cards/model.onnx"
    missing, _ = one_cell_card(tmp_path, command=cell["command"].replace("models/ppo.onnx", name))
    assert check_cards.main([str(missing)]) == 1
    out = capsys.readouterr().out
    assert "FAILED" in out and f"{name} is not committed" in out

    # A model file that exists but is not the committed one (an untracked copy) fails too.
    copy = ROOT / "models" / "untracked-copy-of-ppo-for-test-check-cards.onnx"
    copy.write_bytes((ROOT / "models/ppo.onnx").read_bytes())
    try:
        stray, _ = one_cell_card(tmp_path, command=cell["command"].replace("models/ppo.onnx", str(copy.relative_to(ROOT))))
        assert check_cards.main([str(stray)]) == 1
        assert "is not committed" in capsys.readouterr().out
    finally:
        copy.unlink()

    empty = tmp_path / "empty.json"
    empty.write_text(json.dumps({"evaluation": {}}))
    assert check_cards.main([str(empty)]) == 1

    # A card that is not JSON is reported by name; the other cards are still checked.
    broken = tmp_path / "broken.json"
    broken.write_text('{"evaluation": ')
    good, _ = one_cell_card(tmp_path)  # card.json again (the cases above rewrote it)
    capsys.readouterr()
    assert check_cards.main([str(broken), str(good)]) == 1
    out = capsys.readouterr().out
    assert f"{broken} (card): FAILED: cannot read the card" in out
    assert "test_adversary_none: same" in out


def test_a_generated_data_set_is_run_by_its_fingerprint(tmp_path, capsys):
    built()
    import check_cards

    rel = "runs/test-check-cards-generated/l2rpn_wcci_2022_dev"
    folder = ROOT / rel
    shutil.rmtree(folder.parent, ignore_errors=True)
    make = (f"gridsentry scenarios --dataset data/l2rpn_wcci_2022_dev --generate 2 --length 288 --method days "
            f"--seed 0 --out {rel}")
    try:
        subprocess.run([str(BIN)] + make.split()[1:], cwd=ROOT, check=True, capture_output=True)
        sums = subprocess.run("find chronics -type f ! -name generator.json | sort | xargs sha256sum | sha256sum",
                              shell=True, cwd=folder, check=True, capture_output=True, text=True)
        fingerprint = sums.stdout.split()[0]
        command = (f"gridsentry eval --agent do-nothing --adversary none --dataset {rel} --split train --episodes 1 "
                   f"--length 288 --seed 0 --json")
        episodes = json.loads(subprocess.run([str(BIN)] + command.split()[1:], cwd=ROOT, check=True,
                                             capture_output=True, text=True).stdout)["episodes"]

        def card(fp):
            path = tmp_path / "card.json"
            path.write_text(json.dumps({
                "generated_data": [{"path": rel, "command": make, "fingerprint": fp}],
                "evaluation": {"weeks": {"command": command, "episodes": episodes}}}))
            return str(path)

        capsys.readouterr()
        assert check_cards.main([card(fingerprint)]) == 0
        assert "weeks: skipped" in capsys.readouterr().out
        assert check_cards.main([card(fingerprint), "--generated"]) == 0
        assert "weeks: same" in capsys.readouterr().out
        check_cards._fingerprints.clear()
        assert check_cards.main([card("0" * 64), "--generated"]) == 1
        assert f"has fingerprint {fingerprint}, the card's is {'0' * 64}" in capsys.readouterr().out
        shutil.rmtree(folder.parent)
        check_cards._fingerprints.clear()
        assert check_cards.main([card(fingerprint), "--generated"]) == 1
        assert f"{rel} is missing (make it with: {make})" in capsys.readouterr().out
    finally:
        shutil.rmtree(folder.parent, ignore_errors=True)
