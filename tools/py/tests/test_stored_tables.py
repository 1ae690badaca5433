"""The bindings' default action table on the 36- and 118-bus grids is the stored reduced table
(`data/tables/<grid>.json`, compiled into the crate by `env::stored_tables`), the one the Rust
side's agents use: its size and hash equal what `gridsentry actions --dataset D --in-use` reports
and writes, and the FNV-1a 64 of the stored file's bytes computed here; a grid without a stored
table keeps the default enumeration, and explicit `table` options still build one."""
import json
import pathlib
import re
import subprocess

import pytest

import gridsentry

ROOT = pathlib.Path(__file__).resolve().parents[3]
CLI = ROOT / "target/release/gridsentry"
STORED = ["l2rpn_neurips_2020_track1", "l2rpn_icaps_2021", "l2rpn_wcci_2022_dev", "l2rpn_idf_2023"]


def fnv1a64_hex(data: bytes) -> str:
    h = 0xCBF29CE484222325
    for b in data:
        h = ((h ^ b) * 0x100000001B3) & 0xFFFFFFFFFFFFFFFF
    return f"{h:016x}"


@pytest.mark.parametrize("grid", STORED)
def test_default_table_is_the_stored_one(grid):
    stored = (ROOT / "data/tables" / f"{grid}.json").read_bytes()
    env = gridsentry.VecEnv({"dataset": str(ROOT / "data" / grid)}, 1, seed=0)
    assert env.n_actions == len(json.loads(stored)["actions"])
    assert env.action_table_hash == fnv1a64_hex(stored)
    assert env.action_table_json.encode() == stored
    assert env.n_actions < 1000  # not the full unitary enumeration (66,746 entries on track1, 72,731 topologies on the 118-bus grids)


@pytest.mark.skipif(not CLI.exists(), reason="needs target/release/gridsentry (cargo build --release)")
@pytest.mark.parametrize("grid", STORED)
def test_default_table_equals_what_gridsentry_actions_reports(grid, tmp_path):
    out = tmp_path / "table.json"
    r = subprocess.run([str(CLI), "actions", "--dataset", str(ROOT / "data" / grid), "--in-use", "--out", str(out)],
                       capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    m = re.search(r"(\d+) actions \(the stored table the agents use\), hash ([0-9a-f]{16})", r.stdout + r.stderr)
    assert m, r.stdout + r.stderr
    env = gridsentry.VecEnv({"dataset": str(ROOT / "data" / grid)}, 1, seed=0)
    assert (env.n_actions, env.action_table_hash) == (int(m.group(1)), m.group(2))
    assert out.read_text() == env.action_table_json


def test_grid_without_a_stored_table_and_explicit_options_enumerate():
    case14 = str(ROOT / "data/rte_case14_realistic")
    env = gridsentry.VecEnv({"dataset": case14}, 1, seed=0)
    assert env.n_actions == 126  # the default enumeration of rte_case14_realistic, as before
    track1 = str(ROOT / "data/l2rpn_neurips_2020_track1")
    full = gridsentry.VecEnv({"dataset": track1, "table": {"reconnections": True}}, 1, seed=0)
    assert full.n_actions > 60_000
