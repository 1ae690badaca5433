"""Where the tools may write: a documented command writes only under the `--out` it is given
(by default a git-ignored folder: runs/ or target/), and overwriting a file that git tracks
(a shipped model, a committed table, a test fixture) needs an explicit `--force`.

`check_writable(paths, force)` is the one rule every tool applies before writing; `repo_path(p)`
is how cards and tables name a file (relative to the repository when it lies inside it, so a card
does not depend on the shell's folder).
"""
from __future__ import annotations

import pathlib
import subprocess

ROOT = pathlib.Path(__file__).resolve().parents[1]


def tracked(paths) -> list[pathlib.Path]:
    """Those of `paths` that git tracks in this repository (none when git is not available)."""
    inside = []
    for p in paths:
        p = pathlib.Path(p).resolve()
        try:
            inside.append(str(p.relative_to(ROOT)))
        except ValueError:
            continue
    if not inside:
        return []
    try:
        out = subprocess.run(["git", "ls-files", "-z", "--", *inside], cwd=ROOT, capture_output=True, text=True,
                             check=False)
    except OSError:
        return []
    return [ROOT / name for name in out.stdout.split("\0") if name]


def check_writable(paths, force: bool, what: str = "--out") -> None:
    """Refuse (SystemExit naming the files and the fix) to overwrite tracked files without --force."""
    hit = tracked(paths)
    if hit and not force:
        names = ", ".join(str(p.relative_to(ROOT)) for p in hit)
        raise SystemExit(f"{what}: this would overwrite {names}, tracked by git (shipped with the repository); "
                         "give another --out, or add --force to replace them")


def repo_path(p) -> str:
    """`p` relative to the repository when it lies inside it, else absolute."""
    p = pathlib.Path(p)
    full = (p if p.is_absolute() else pathlib.Path.cwd() / p).resolve()
    try:
        return str(full.relative_to(ROOT))
    except ValueError:
        return str(full)
