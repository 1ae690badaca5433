#!/usr/bin/env python3
"""Do the model cards' evaluation figures reproduce? Every `command` of a card's `evaluation` and
`source_evaluation` cells (`gridsentry eval ... --json`) is run again with the current binary and
the committed files, and its per-episode figures are compared with the card's.

    .venv/bin/python tools/check_cards.py [CARD.json ...] [--bin PATH] [--reward-rtol 1e-9] [--generated]

Default: every card under models/. Per cell one line:

* `same`: every episode has the card's id, steps survived, attack count, actions applied and
  game-over reason, and a reward within --reward-rtol (relative);
* `DIFFERENT`: the first episode that differs, card vs now;
* `FAILED`: the command does not run from a clone: it names a file that git does not track or
  that differs from the committed one, or it exits with an error;
* `measured against an earlier file`: the cell says (`measured_against`) that another model it
  names has been replaced since; it is run and its figure now printed, not compared;
* `skipped`: the command names a generated data set (not committed: the card's `generated_data`
  gives its folder under runs/, the command that makes it and its fingerprint); with
  `--generated` such a cell is run when the folder is there with that fingerprint (the
  docs/SCENARIOS.md one: sha256 over the sorted `sha256sum` lines of its chronics' files but
  generator.json) and FAILED when it is missing or differs.

Exit status 1 when any cell is DIFFERENT or FAILED. A cell that differs on another CPU may come
from ONNX Runtime's CPU-specific kernels (the float results of a network differ in the last bits, so
a near-tie between two actions can go the other way); on the machine the cards were measured on,
the figures are expected to be identical.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import math
import pathlib
import shlex
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]
DEFAULT_BIN = ROOT / "target" / "release" / "gridsentry"
CELL_SECTIONS = ("evaluation", "source_evaluation")


def cells(card: dict):
    """(section, name, cell) for every evaluation cell that has a command."""
    if not isinstance(card, dict):
        return
    for section in CELL_SECTIONS:
        block = card.get(section)
        if not isinstance(block, dict):
            continue
        for name, cell in block.items():
            if isinstance(cell, dict) and isinstance(cell.get("command"), str):
                yield section, name, cell


EPISODE_FIELDS = ("id", "steps", "attacks", "actions_applied", "game_over")


def episode_key(e: dict):
    return tuple(e.get(k) for k in EPISODE_FIELDS)


def compare(stored: list, now: list, rtol: float) -> str | None:
    """None when the episodes agree, else what differs first."""
    if len(stored) != len(now):
        return f"{len(stored)} episodes in the card, {len(now)} now"
    for s, n in zip(stored, now):
        if episode_key(s) != episode_key(n):
            return f"episode {s.get('id')}: card {EPISODE_FIELDS} {episode_key(s)}, now {episode_key(n)}"
        rs, rn = float(s.get("reward", math.nan)), float(n.get("reward", math.nan))
        if not math.isclose(rs, rn, rel_tol=rtol, abs_tol=0.0):
            return f"episode {s.get('id')}: card reward {rs!r}, now {rn!r}"
    return None


def uncommitted(argv: list[str], generated=()) -> str | None:
    """The first argument that names a file in the tree which git does not track, or whose
    contents differ from the committed ones; None when every named file is committed. The
    folders of `generated` (checked by fingerprint instead) are left out."""
    for arg in argv:
        path = ROOT / arg
        if "/" not in arg or not (path.exists() or arg.endswith(".onnx")) or arg.rstrip("/") in generated:
            continue
        tracked = subprocess.run(["git", "ls-files", "--error-unmatch", arg], cwd=ROOT, capture_output=True)
        if tracked.returncode != 0:
            return f"{arg} is not committed"
        if path.is_file() and subprocess.run(["git", "diff", "--quiet", "HEAD", "--", arg], cwd=ROOT).returncode != 0:
            return f"{arg} differs from the committed file"
    return None


def generated_data(card: dict) -> dict:
    """The card's generated data sets (`generated_data`: path, command, fingerprint) by path."""
    entries = card.get("generated_data") if isinstance(card, dict) else None
    return {e["path"].rstrip("/"): e for e in entries or [] if isinstance(e, dict) and isinstance(e.get("path"), str)}


_fingerprints: dict[str, str] = {}


def fingerprint(folder: pathlib.Path) -> str:
    """docs/SCENARIOS.md's fingerprint of a generated data set: sha256 of the `sha256sum` lines
    (`HASH  chronics/...`) of every file under chronics/ but generator.json, sorted by path."""
    key = str(folder)
    if key not in _fingerprints:
        files = sorted(p.relative_to(folder).as_posix() for p in (folder / "chronics").rglob("*")
                       if p.is_file() and p.name != "generator.json")
        lines = "".join(f"{hashlib.sha256((folder / f).read_bytes()).hexdigest()}  {f}\n" for f in files)
        _fingerprints[key] = hashlib.sha256(lines.encode()).hexdigest()
    return _fingerprints[key]


def generated_problem(entry: dict) -> str | None:
    """None when the generated folder is there with the card's fingerprint, else what is wrong."""
    folder = ROOT / entry["path"]
    make = f"make it with: {entry.get('command', '(the card gives no command)')}"
    if not (folder / "chronics").is_dir():
        return f"{entry['path']} is missing ({make})"
    now = fingerprint(folder)
    want = str(entry.get("fingerprint", ""))
    if not want or now != want:
        return f"{entry['path']} has fingerprint {now}, the card's is {want or 'missing'} ({make})"
    return None


def run_cell(command: str, binary: pathlib.Path, generated: dict | None = None) -> tuple[dict | None, str]:
    argv = shlex.split(command)
    if not argv or argv[0] != "gridsentry":
        return None, f"not a gridsentry command: {command!r}"
    generated = generated or {}
    problem = uncommitted(argv[1:], generated)
    if problem:
        return None, problem
    for arg in argv[1:]:
        if arg.rstrip("/") in generated and (problem := generated_problem(generated[arg.rstrip("/")])):
            return None, problem
    argv[0] = str(binary)
    p = subprocess.run(argv, cwd=ROOT, capture_output=True, text=True)
    if p.returncode != 0:
        return None, (p.stderr.strip().splitlines() or [f"exit status {p.returncode}"])[-1]
    try:
        return json.loads(p.stdout), ""
    except json.JSONDecodeError as e:
        return None, f"output is not one JSON document: {e}"


def names_generated(command: str, generated: dict) -> str | None:
    """The generated data set a command names, if any."""
    return next((a.rstrip("/") for a in shlex.split(command) if a.rstrip("/") in generated), None)


def read_card(path: pathlib.Path) -> tuple[dict | None, str]:
    """(card, "") or (None, what is wrong with the file)."""
    try:
        return json.loads(path.read_text()), ""
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        return None, f"cannot read the card: {e}"


def check(card_path: pathlib.Path, binary: pathlib.Path, rtol: float,
          run_generated: bool = False) -> list[tuple[str, str, str, str]]:
    """[(cell, status, detail, command)] for one card; status same / DIFFERENT / FAILED /
    earlier-file / skipped (generated data, without `run_generated`). An unreadable card is one
    FAILED row."""
    card, err = read_card(card_path)
    if card is None:
        return [("(card)", "FAILED", err, "")]
    generated = generated_data(card)
    out = []
    for section, name, cell in cells(card):
        label = f"{section}.{name}"
        needs = names_generated(cell["command"], generated)
        if needs and not run_generated:
            out.append((label, "skipped", f"names the generated data set {needs} (--generated runs it)",
                        cell["command"]))
            continue
        result, err = run_cell(cell["command"], binary, generated)
        if result is None:
            out.append((label, "FAILED", err, cell["command"]))
            continue
        if "measured_against" in cell:
            steps, reward = (math.nan if result.get(k) is None else float(result[k]) for k in ("steps_mean", "reward_mean"))
            now = f"now {steps:.1f} steps, reward {reward:.2f}"
            out.append((label, "earlier-file", now, cell["command"]))
            continue
        diff = compare(cell.get("episodes", []), result.get("episodes", []), rtol)
        out.append((label, "DIFFERENT" if diff else "same", diff or "", cell["command"]))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("cards", nargs="*", type=pathlib.Path, help="card files (default: models/**/*.json)")
    ap.add_argument("--bin", type=pathlib.Path, default=DEFAULT_BIN)
    ap.add_argument("--reward-rtol", type=float, default=1e-9)
    ap.add_argument("--generated", action="store_true",
                    help="also run the cells on generated data sets (the card's generated_data, under runs/)")
    a = ap.parse_args(argv)
    a.bin = a.bin.resolve()
    if not a.bin.exists():
        print(f"{a.bin}: not built (cargo build --release)", file=sys.stderr)
        return 2
    # Every card with a command, and every .json under models/ that cannot be read (reported).
    cards = a.cards or sorted(
        p for p in (ROOT / "models").rglob("*.json") if (c := read_card(p)[0]) is None or any(cells(c))
    )
    bad = checked = skipped = 0
    for card in cards:
        for label, status, detail, command in check(card, a.bin, a.reward_rtol, a.generated):
            if status == "skipped":
                skipped += 1
            else:
                checked += 1
            shown = {"earlier-file": "measured against an earlier file"}.get(status, status)
            shown_card = card.relative_to(ROOT) if card.is_relative_to(ROOT) else card
            print(f"{shown_card} {label}: {shown}{': ' + detail if detail else ''}")
            if status in ("DIFFERENT", "FAILED"):
                bad += 1
                if command:
                    print(f"    {command}")
    skips = f"; {skipped} skipped (generated data: --generated runs them)" if skipped else ""
    if not checked and skipped:
        print(f"no cell run: {skipped} skipped (generated data: --generated runs them)")
        return 0
    if not checked:
        print("no evaluation cell with a command in these cards")
        return 1
    print(f"{bad} of {checked} cell(s) DIFFERENT or FAILED{skips}" if bad
          else f"every cell reproduces ({checked} cells){skips}")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
