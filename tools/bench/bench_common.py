"""What the bench scripts share: a command's output, package versions, the CPU model, the
snapshot of the gridsentry binary a run measures (the binary may be rebuilt during the run), the
run's metadata (machine, versions, binary, git state) and its end (wall time, load, whether the
binary changed)."""
from __future__ import annotations

import datetime as dt
import hashlib
import importlib.metadata as md
import os
import platform
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
UTC_FORMAT = "%Y-%m-%d %H:%M:%S UTC"


def sh(cmd):
    try:
        return subprocess.run(cmd, capture_output=True, text=True, check=False).stdout.strip()
    except OSError:
        return ""


def versions(packages):
    """The installed version of each of `packages` (None: not installed)."""
    out = {}
    for p in packages:
        try:
            out[p] = md.version(p)
        except md.PackageNotFoundError:
            out[p] = None
    return out


def cpu_model():
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor()


def snapshot(binary: Path, prefix: str):
    """A copy of `binary` in a fresh temp folder: returns the binary's stat, the folder, the copy."""
    st = binary.stat()
    tmpdir = tempfile.mkdtemp(prefix=prefix)
    snap = Path(tmpdir) / "gridsentry"
    shutil.copy2(binary, snap)
    return st, tmpdir, snap


def run_meta(binary: Path, st, snap: Path, packages, affinity: bool = False) -> dict:
    """The run's machine, Python and package versions, the binary (its version from the snapshot,
    mtime, sha256 prefix) and the git state; `affinity`: also the CPUs this process may use."""
    sha = hashlib.sha256(snap.read_bytes()).hexdigest()[:16]
    commit = sh(["git", "-C", str(REPO), "rev-parse", "--short", "HEAD"])
    dirty = sh(["git", "-C", str(REPO), "status", "--porcelain", "--untracked-files=no"])
    meta = {
        "date_utc": dt.datetime.now(dt.timezone.utc).strftime(UTC_FORMAT),
        "host_cpu": cpu_model(),
        "nproc": os.cpu_count(),
    }
    if affinity:
        meta["affinity"] = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None
    meta.update({
        "loadavg_start": os.getloadavg(),
        "python": platform.python_version(),
        "versions": versions(packages),
        "gridsentry_version": sh([str(snap), "--version"]),
        "gridsentry_binary": str(binary),
        "gridsentry_binary_mtime_utc": dt.datetime.fromtimestamp(st.st_mtime, dt.timezone.utc).strftime(UTC_FORMAT),
        "gridsentry_binary_sha256_16": sha,
        "git_commit": commit,
        "git_worktree_modified_files": len(dirty.splitlines()) if dirty else 0,
    })
    return meta


def binary_line(meta: dict) -> str:
    """The header line naming the measured binary and its git state."""
    modified = meta["git_worktree_modified_files"]
    return (f"# {meta['gridsentry_version']}: git {meta['git_commit']}"
            f"{' (+%d modified tracked files)' % modified if modified else ''}, "
            f"binary mtime {meta['gridsentry_binary_mtime_utc']}, sha256 {meta['gridsentry_binary_sha256_16']}… "
            "(snapshot copy used)")


def end_meta(meta: dict, binary: Path, st, t_all: float, tmpdir):
    """The run's wall time, end load and whether the binary changed since `st`; the snapshot
    folder removed."""
    st2 = binary.stat() if binary.exists() else None
    meta["total_wall_s"] = time.perf_counter() - t_all
    meta["loadavg_end"] = os.getloadavg()
    meta["binary_changed_during_run"] = st2 is None or st2.st_mtime != st.st_mtime
    shutil.rmtree(tmpdir, ignore_errors=True)


def print_aligned(hdr, body):
    """A blank line, then the table right-aligned in columns."""
    w = [max(len(h), *(len(b[i]) for b in body)) for i, h in enumerate(hdr)]
    print()
    print("  ".join(h.rjust(w[i]) for i, h in enumerate(hdr)))
    for b in body:
        print("  ".join(c.rjust(w[i]) for i, c in enumerate(b)))


def print_markdown(hdr, body, left_columns):
    """The table in Markdown, the columns `left_columns` left-aligned and the others right-aligned."""
    print("| " + " | ".join(hdr) + " |")
    print("|" + "|".join("---" if i in left_columns else "---:" for i in range(len(hdr))) + "|")
    for b in body:
        print("| " + " | ".join(b) + " |")


def print_run_end(meta: dict, lead: str = ""):
    """The load at start and end, the total time and a note when the binary was rebuilt."""
    print(f"{lead}load average: {meta['loadavg_start'][0]:.2f} at start, {meta['loadavg_end'][0]:.2f} at end "
          f"({meta['nproc']} CPUs); total {meta['total_wall_s']:.0f} s")
    if meta["binary_changed_during_run"]:
        print("\nNOTE: the gridsentry binary was rebuilt during the run; numbers are from the snapshot "
              "taken at the start (mtime/sha above).")


def markdown_binary(meta: dict) -> str:
    """The start of the Markdown caption: the binary's version, git state and mtime."""
    return (f"gridsentry {meta['gridsentry_version'].split()[-1]} (git {meta['git_commit']}"
            f"{', worktree modified' if meta['git_worktree_modified_files'] else ''}, binary "
            f"{meta['gridsentry_binary_mtime_utc']}")
