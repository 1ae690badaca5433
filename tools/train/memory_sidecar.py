"""Memory sidecar of a GTrXL policy: X.onnx -> X.memory.onnx, the part of X's graph that computes
`memory_out` (this step's attention key and value, k_t ‖ v_t) from `obs` alone.

    .venv/bin/python tools/train/memory_sidecar.py --model models/tppo.onnx
    .venv/bin/python tools/train/memory_sidecar.py --model models/tppo.int8.onnx --out /tmp/x.memory.onnx

Why: under the guard, on a grid that is safe by rho and not exposed to an attack, the daemon
recommends doing nothing (or a reconnection) whatever the policy says, but the GTrXL history ring
still needs this step's entry. The full graph reads all of its 2.8 M weights for that (about
0.6-0.8 ms here); `memory_out` depends only on the observation embedding, LN1 and the key/value
projections (7 of the 92 nodes, about 0.5 M weights, a few tens of µs). The daemon loads
X.memory.onnx when it lies beside X.onnx and runs it alone on such steps (`agent.memory_only_when_safe`);
its decisions and its ring are the same bits either way.

What it does:
1. Checks X is a history model (inputs obs, memory, memory_len; output memory_out).
2. Extracts the subgraph obs -> memory_out (`onnx.utils.Extractor`); refuses if it needs another
   input (a graph whose memory_out depends on the memory is not a GTrXL of DESIGN.md §4).
3. Metadata: X's `gridsentry.*` keys, `gridsentry.kind` = "memory", `gridsentry.memory_of` = X's
   file name and `gridsentry.memory_of_sha256` = X's sha256 (for people; the daemon checks the
   outputs themselves, below).
4. Verifies in onnxruntime (1 thread, the daemon's settings) that the sidecar's memory_out is
   bit-identical to X's on `--check` random observations (X run with a random memory ring), and
   refuses to write it otherwise. The daemon re-checks this at start-up on its own probe
   observations and refuses a sidecar that disagrees with its model.
"""
from __future__ import annotations

import hashlib
import pathlib
import sys
import tempfile
from dataclasses import dataclass

import numpy as np
import onnx
import onnxruntime as ort
from onnx import utils as onnx_utils

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
import train_common as common  # noqa: E402

SIDECAR_KIND = "memory"


@dataclass
class Args:
    model: str = "models/tppo.onnx"
    """the GTrXL policy (float32 or its int8 variant)"""
    out: str = ""
    """default: X.memory.onnx beside X.onnx"""
    check: int = 64
    """random observations on which the sidecar must reproduce X's memory_out bit for bit"""
    seed: int = 0


def sidecar_path(model) -> pathlib.Path:
    """Where the daemon looks for a model's sidecar: X.onnx -> X.memory.onnx."""
    model = pathlib.Path(model)
    return model.with_name(model.stem + ".memory.onnx")


def _session(path) -> ort.InferenceSession:
    so = ort.SessionOptions()
    so.intra_op_num_threads = 1
    so.inter_op_num_threads = 1
    return ort.InferenceSession(str(path), so, providers=["CPUExecutionProvider"])


def _dims(value_info) -> list:
    return [d.dim_value or d.dim_param for d in value_info.type.tensor_type.shape.dim]


def extract(model_path) -> onnx.ModelProto:
    """The subgraph obs -> memory_out of a history model, with the sidecar's metadata."""
    model_path = pathlib.Path(model_path)
    model = onnx.load(str(model_path))
    inputs = {i.name for i in model.graph.input}
    outputs = {o.name for o in model.graph.output}
    missing = [n for n in ("obs", "memory", "memory_len") if n not in inputs] + (
        [] if "memory_out" in outputs else ["memory_out (output)"])
    if missing:
        raise ValueError(f"{model_path}: not a history model of DESIGN.md §4 (missing {', '.join(missing)})")
    sub = onnx_utils.Extractor(model).extract_model(["obs"], ["memory_out"])
    used = {name for node in sub.graph.node for name in node.input}
    needs = sorted(used & (inputs - {"obs"}))
    if needs:
        raise ValueError(f"{model_path}: memory_out depends on {needs}, not on obs alone")
    meta = {p.key: p.value for p in model.metadata_props}
    if "gridsentry.memory_dim" not in meta:
        raise ValueError(f"{model_path}: metadata gridsentry.memory_dim is missing")
    meta["gridsentry.kind"] = SIDECAR_KIND
    meta["gridsentry.memory_of"] = model_path.name
    meta["gridsentry.memory_of_sha256"] = hashlib.sha256(model_path.read_bytes()).hexdigest()
    del sub.metadata_props[:]
    for k, v in meta.items():
        sub.metadata_props.add(key=k, value=str(v))
    sub.producer_name = "gridsentry memory_sidecar.py"
    sub.graph.name = f"{model.graph.name or 'policy'}_memory"
    onnx.checker.check_model(sub)
    return sub


def verify(model_path, sidecar_path_, n: int, seed: int = 0) -> dict:
    """memory_out of the sidecar vs the full model on `n` random observations (and random rings)."""
    full, side = _session(model_path), _session(sidecar_path_)
    shapes = {i.name: i.shape for i in full.get_inputs()}
    obs_size = shapes["obs"][1]
    _, layers, slots, dim = shapes["memory"]
    rng = np.random.default_rng(seed)
    worst = 0.0
    for k in range(n):
        obs = rng.standard_normal((1, obs_size)).astype(np.float32) * (1.0 + k % 4)
        memory = rng.standard_normal((1, layers, slots, dim)).astype(np.float32)
        length = np.array([int(rng.integers(0, slots + 1))], np.int64)
        want = full.run(["memory_out"], {"obs": obs, "memory": memory, "memory_len": length})[0]
        got = side.run(["memory_out"], {"obs": obs})[0]
        if got.shape != want.shape:
            raise ValueError(f"sidecar memory_out shape {got.shape}, the model's {want.shape}")
        if not np.array_equal(got.view(np.uint32), want.view(np.uint32)):
            worst = max(worst, float(np.max(np.abs(got - want))))
    if worst > 0:
        raise ValueError(f"{sidecar_path_}: memory_out differs from {model_path}'s (up to {worst:g}); not written")
    return {"observations": n, "bit_identical": True}


def write_sidecar(model_path, out=None, check: int = 64, seed: int = 0) -> pathlib.Path:
    """Extract, verify, write X.memory.onnx (atomically: nothing is left behind on a failure)."""
    out = pathlib.Path(out) if out else sidecar_path(model_path)
    sub = extract(model_path)
    out.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.NamedTemporaryFile(dir=out.parent, suffix=".onnx", delete=False) as tmp:
        tmp_path = pathlib.Path(tmp.name)
    try:
        onnx.save(sub, str(tmp_path))
        verify(model_path, tmp_path, check, seed)
        tmp_path.chmod(0o644)
        tmp_path.replace(out)
    finally:
        tmp_path.unlink(missing_ok=True)
    return out


def main(argv=None):
    args = common.parse_args(Args, description=__doc__, argv=argv,
                             outputs=lambda a: [pathlib.Path(a.out) if a.out else sidecar_path(a.model)])
    out = write_sidecar(args.model, args.out or None, args.check, args.seed)
    sub = onnx.load(str(out))
    print(f"{out}: {len(sub.graph.node)} nodes, "
          f"{sum(int(np.prod(t.dims)) for t in sub.graph.initializer):,} weights; "
          f"memory_out bit-identical to {args.model} on {args.check} random observations")
    return out


if __name__ == "__main__":
    main()
