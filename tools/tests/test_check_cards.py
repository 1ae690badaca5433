"""tools/check_cards.py: every committed card's evaluation commands run from a clone and give the
card's per-episode figures; a doctored figure and a command naming an uncommitted file are caught."""
import json
import pathlib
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

    cards = [p for p in (ROOT / "models").rglob("*.json") if any(check_cards.cells(json.loads(p.read_text())))]
    cells = [c for p in cards for _, _, c in check_cards.cells(json.loads(p.read_text()))]
    compared = sum("measured_against" not in c for c in cells)
    assert compared >= 80  # 82 on 2026-12-22: a card that loses its cells fails here
    assert check_cards.main([]) == 0, capsys.readouterr().out
    out = capsys.readouterr().out
    assert f"every cell reproduces ({len(cells)} cells)" in out
    assert out.count(": same") == compared, out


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
