"""Every command shown in README.md, tools/py/README.md, tools/train/README.md, models/README.md
and docs/RESULTS.md runs, at its smallest scale (tools/tests/documented_commands.py says how, or
why one is skipped), and leaves every tracked file as it was (`git status --porcelain` before
and after is the same: nothing modified, nothing new outside the git-ignored folders)."""
import os
import pathlib
import re
import shlex
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tools" / "tests"))

import documented_commands as dc  # noqa: E402

BIN = ROOT / "target/release/gridsentry"
FENCE = re.compile(r"^```(sh|bash|shell|console)\s*\n(.*?)^```", re.S | re.M)
ASSIGN = re.compile(r"^([A-Z_][A-Z0-9_]*)=(\S+)$")


def documented() -> list[tuple[str, str]]:
    """(doc file, command) of every command in the docs' fenced shell blocks: continuations
    joined, comments and blank lines dropped, `NAME=value` lines applied to later `$NAME`."""
    found = []
    for doc in dc.DOCS:
        text = (ROOT / doc).read_text()
        variables = {}  # set in one block, used in the doc's later ones
        for _, block in FENCE.findall(text):
            block = re.sub(r"\\\n\s*", " ", block)
            for line in block.splitlines():
                line = line.split(" #", 1)[0].strip() if not line.strip().startswith("#") else ""
                if not line:
                    continue
                m = ASSIGN.match(line)
                if m:
                    variables[m.group(1)] = m.group(2)
                    continue
                for name, value in variables.items():
                    line = line.replace(f"${name}", value)
                found.append((doc, " ".join(line.split())))
    return found


def test_every_documented_command_has_an_entry():
    docs = documented()
    missing = [f"{doc}: {cmd}" for doc, cmd in docs if cmd not in dc.COMMANDS]
    assert not missing, ("documented commands without an entry in tools/tests/documented_commands.py "
                         "(add how to run each at small scale, or why not):\n" + "\n".join(missing))
    stale = sorted(set(dc.COMMANDS) - {cmd for _, cmd in docs})
    assert not stale, "entries for commands no longer in the docs:\n" + "\n".join(stale)


def porcelain() -> list[str]:
    out = subprocess.run(["git", "status", "--porcelain", "--untracked-files=all"], cwd=ROOT,
                         capture_output=True, text=True, check=True)
    return sorted(out.stdout.splitlines())


def groups(runs) -> list[list[tuple[str, str, str]]]:
    """The runs in groups that may run at the same time: the commands of dc.ORDER in that order
    (each reads what the one before wrote), the release binary's other commands one after the
    other (they share iceoryx2 services), and every other command alone."""
    def rank(item):
        for k, key in enumerate(dc.ORDER):
            if key in item[2]:
                return k
        return -1

    chain = sorted((r for r in runs if rank(r) >= 0), key=rank)
    binary = [r for r in runs if rank(r) < 0 and r[2].startswith(dc.BIN)]
    rest = [[r] for r in runs if r not in chain and r not in binary]
    return [g for g in [chain, binary, *rest] if g]


def test_groups_keep_the_order_and_the_binary_together():
    runs = [("d", c, small) for c, (kind, small) in dc.COMMANDS.items() if kind == "run"]
    gs = groups(runs)
    assert sorted(r for g in gs for r in g) == sorted(runs)
    chain = [small for _, _, small in gs[0]]
    assert [next(k for k, key in enumerate(dc.ORDER) if key in small) for small in chain] == list(range(len(dc.ORDER)))
    assert all(small.startswith(dc.BIN) for _, _, small in gs[1]) and len(gs[1]) >= 3
    assert all(len(g) == 1 for g in gs[2:])


@pytest.mark.skipif(not BIN.exists(), reason="target/release/gridsentry missing: cargo build --release")
def test_documented_commands_run_and_change_no_tracked_file(tmp_path):
    runs = [(doc, cmd, dc.COMMANDS[cmd][1]) for doc, cmd in documented()
            if dc.COMMANDS.get(cmd, ("skip",))[0] == "run"]
    before = porcelain()
    env = dict(os.environ, PYTHONUNBUFFERED="1")

    def run_group(group):
        failures = []
        for doc, cmd, small in group:
            line = small.format(tmp=shlex.quote(str(tmp_path)), bin=dc.BIN)
            out = subprocess.run(line, shell=True, cwd=ROOT, capture_output=True, text=True, env=env, timeout=600)
            if out.returncode != 0:
                failures.append(f"{doc}: {cmd}\n  ran: {line}\n  exit {out.returncode}: {out.stderr[-2000:]}")
        return failures

    # Two at a time: most of each command is one Python process starting (imports, one core).
    with ThreadPoolExecutor(max_workers=2) as pool:
        failures = [f for fs in pool.map(run_group, groups(runs)) for f in fs]
    after = porcelain()
    assert not failures, "\n".join(failures)
    assert after == before, ("documented commands changed the working tree:\n"
                             + "\n".join(sorted(set(after) ^ set(before))))
