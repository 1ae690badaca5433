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

import pathlib
import sys
from dataclasses import dataclass

import numpy as np
import onnx

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
import train_common as common  # noqa: E402
from gtrxl import SIDECAR_KIND, extract, sidecar_path, verify, write_sidecar  # noqa: E402,F401


@dataclass
class Args:
    model: str = "models/tppo.onnx"
    """the GTrXL policy (float32 or its int8 variant)"""
    out: str = ""
    """default: X.memory.onnx beside X.onnx"""
    check: int = 64
    """random observations on which the sidecar must reproduce X's memory_out bit for bit"""
    seed: int = 0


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
