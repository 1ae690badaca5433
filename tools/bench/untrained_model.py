#!/usr/bin/env python3
"""An untrained protagonist for a grid that has no trained model yet, for timing the daemon's
decision path (`tools/bench/latency.sh --dataset DIR`): a GTrXL with the shipped default model's
sizes (models/adv_tppo_small.json's `architecture.net`: embedding, one GTrXL block over 864
memory slots, heads), with the grid's observation size and the size of the daemon's action
table for that grid (its stored reduced table under data/tables/ where it has one, else the
environment's default enumeration), its weights as
initialised by tools/train/gtrxl.py (seeded), exported with the same exporter and the same
`gridsentry.*` metadata (observation-spec and action-table hashes from the Python bindings, as
training would write them), so the daemon loads it exactly as it loads a trained one. The graph
and the tensor sizes, hence the inference time, are those of a trained model of this
architecture; the decisions are not (untrained logits pick arbitrary candidates, which the guard
still simulates). Written in float32 (the shipped default is int8, which is faster).

    .venv/bin/python tools/bench/untrained_model.py --dataset data/l2rpn_wcci_2022_dev --out target/bench-models/untrained_wcci.onnx

Needs the bindings built from the same tree (PYTHONPATH=tools/py/python).
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import pathlib
import sys

REPO = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "tools" / "train"))
sys.path.insert(0, str(REPO / "tools"))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dataset", required=True, help="grid2op dataset folder")
    ap.add_argument("--out", required=True, help="the .onnx to write (its card beside it, .json)")
    ap.add_argument("--like", default=str(REPO / "models" / "adv_tppo_small.json"),
                    help="model card whose architecture.net sizes are copied (default %(default)s)")
    ap.add_argument("--seed", type=int, default=0, help="torch seed of the initial weights")
    ap.add_argument("--force", action="store_true", help="replace files tracked by git")
    args = ap.parse_args()
    import outputs

    out_path = pathlib.Path(args.out)
    outputs.check_writable([out_path, out_path.with_suffix(".json")], force=args.force)

    import torch
    import gridsentry
    import gtrxl

    ds = pathlib.Path(args.dataset).resolve()
    config = {"dataset": str(ds)}
    # the daemon's table for this grid: the stored reduced table (data/tables/GRID.json, the one
    # src/env/stored_tables.rs embeds) when the grid has one, else the environment's default table
    stored = REPO / "data" / "tables" / f"{ds.name}.json"
    if stored.is_file():
        config["action_table"] = str(stored)
    env = gridsentry.Env(config)
    like = json.loads(pathlib.Path(args.like).read_text())
    net = dict(like["architecture"]["net"])
    if like["architecture"]["type"] != "gtrxl":
        sys.exit(f"{args.like}: architecture.type is {like['architecture']['type']!r}, expected gtrxl")
    known = {f.name for f in dataclasses.fields(gtrxl.NetConfig)}
    net = {k: (tuple(v) if isinstance(v, list) else v) for k, v in net.items() if k in known}
    net.update(obs_size=env.obs_size, n_actions=env.n_actions)
    torch.manual_seed(args.seed)
    policy = gtrxl.make_policy("gtrxl", gtrxl.NetConfig(**net))
    grid = ds.name
    model_id = f"untrained_gtrxl-{grid}-seed{args.seed}"
    meta = gtrxl.model_metadata(policy, obs_spec_hash=env.obs_spec_hash,
                                action_table_hash=env.action_table_hash, kind="protagonist",
                                grid=grid, model_id=model_id)
    out = gtrxl.export_onnx(policy, args.out, meta)
    card = {
        "model_id": model_id, "kind": "protagonist", "grid": grid,
        "obs_spec_hash": env.obs_spec_hash, "action_table_hash": env.action_table_hash,
        "n_actions": env.n_actions, "obs_size": env.obs_size, "trained": False,
        "architecture": {"like": pathlib.Path(args.like).name, "net": policy.cfg.to_dict()},
        "purpose": "timing the decision path only (tools/bench/latency.sh); untrained weights",
    }
    out.with_suffix(".json").write_text(json.dumps(card, indent=1) + "\n")
    print(f"{out}: obs {env.obs_size}, {env.n_actions} actions, "
          f"{sum(p.numel() for p in policy.parameters()):,} parameters")
    return 0


if __name__ == "__main__":
    sys.exit(main())
