"""Re-export trained models with the current exporter (tools/train/gtrxl.py), keeping their
weights, metadata and cards: for when the ONNX graph changes but the network does not.

    .venv/bin/python tools/train/reexport.py models/tppo.onnx models/adv_tppo.onnx [--note "what changed"]

Checks that the new graph gives the same outputs as the old one on random observations and
rings (valid slots only) before replacing the file. The card keeps every figure (the network is
the same) and gets one entry in `onnx.reexports` (when, the git commit of the exporter, the
file's sha256 before and after, the measured output difference, `--note`).
"""
from __future__ import annotations

import argparse
import datetime
import hashlib
import json
import pathlib
import subprocess
import sys

import numpy as np
import onnx
import onnxruntime as ort
import torch

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
import gtrxl  # noqa: E402


def exporter_revision() -> str:
    """The git commit of the exporter, "+modified" when gtrxl.py differs from it."""
    here = pathlib.Path(__file__).resolve().parent
    rev = (gtrxl.checkout_commit() or "unknown").split("+")[0]
    dirty = subprocess.run(["git", "-C", str(here), "status", "--porcelain", "--", "gtrxl.py"],
                           capture_output=True, text=True).stdout.strip()
    return rev + ("+modified" if dirty else "")


def main(paths, note: str | None = None):
    torch.set_num_threads(1)
    for p in map(pathlib.Path, paths):
        card = json.loads(p.with_suffix(".json").read_text())
        arch = card["architecture"]
        net = dict(arch["net"])
        for k in ("actor", "critic"):
            net[k] = tuple(net[k])
        cfg = gtrxl.NetConfig(**net)
        policy = gtrxl.load_onnx_weights(gtrxl.make_policy(arch["type"], cfg), p)
        meta = {x.key: x.value for x in onnx.load(str(p)).metadata_props}
        old = ort.InferenceSession(str(p), providers=["CPUExecutionProvider"])
        tmp = p.with_suffix(".new.onnx")
        gtrxl.export_onnx(policy, tmp, meta)
        new = ort.InferenceSession(str(tmp), providers=["CPUExecutionProvider"])
        rng = np.random.default_rng(0)
        worst = 0.0
        for _ in range(20):
            feeds = {"obs": rng.standard_normal((1, cfg.obs_size)).astype(np.float32)}
            if arch["type"] == "gtrxl":
                n = int(rng.integers(0, cfg.memory_slots + 1))
                mem = np.zeros((1, 1, cfg.memory_slots, cfg.memory_dim), np.float32)
                mem[0, 0, cfg.memory_slots - n:] = rng.standard_normal((n, cfg.memory_dim))
                feeds.update(memory=mem, memory_len=np.array([n], np.int64))
            for a, b in zip(old.run(None, feeds), new.run(None, feeds)):
                worst = max(worst, float(np.max(np.abs(a - b))))
        if worst > 1e-5:
            tmp.unlink()
            raise SystemExit(f"{p}: the new graph differs by {worst}")
        before = hashlib.sha256(p.read_bytes()).hexdigest()
        tmp.replace(p)
        card["onnx"].setdefault("reexports", []).append({
            "when": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
            "tool": "tools/train/reexport.py",
            "exporter_git": exporter_revision(),
            "sha256_before": before,
            "sha256_after": hashlib.sha256(p.read_bytes()).hexdigest(),
            "max_output_difference": worst,
            "check": "20 random observations and rings (random memory_len), old vs new graph in onnxruntime",
        } | ({"note": note} if note else {}))
        p.with_suffix(".json").write_text(json.dumps(card, indent=2) + "\n")
        print(f"{p}: re-exported, max output difference {worst:.2e}")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("models", nargs="+")
    ap.add_argument("--note", default=None, help="what changed in the graph (recorded in the card)")
    args = ap.parse_args()
    main(args.models, args.note)
