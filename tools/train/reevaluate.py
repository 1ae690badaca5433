"""Re-measure a card's `gridsentry eval` figures with the current binary and config,
when the evaluation protocol changed after the model was trained (e.g. the default attackable
lines). The model file is untouched; the card's previous `evaluation` moves to
`evaluation_history` with the date and the reason, and the new one is measured exactly as the
training scripts do at the end of a run (`train_common.cli_evaluation`: the card's eval split, episodes,
seed and adversaries, and do-nothing as the baseline).

    .venv/bin/python tools/train/reevaluate.py --model models/ppo.onnx --reason "..."

With `--cells K1,K2` only those cells are re-measured, each by its own command (as
tools/check_cards.py runs it: the named generated data sets must be there with the card's
fingerprints), for figures a later build changed; the other cells stay, and the replaced ones go
to `evaluation_history` with the checkout's commit. A re-run cell holds the figures
`train_common.summarize_cli` keeps (notes of the old cell, e.g. `build`, stay in the history).
Any card kind; without `--cells`, protagonist cards only.

    .venv/bin/python tools/train/reevaluate.py --model models/imitate_greedy_wcci.onnx \
        --cells test_adversary_dataset_model_guarded --reason "..."
"""
from __future__ import annotations

import argparse
import datetime
import json
import pathlib
import sys
import types

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
import gtrxl  # noqa: E402
import train_common as common  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", required=True, help="a protagonist .onnx with its card beside it")
    ap.add_argument("--reason", required=True, help="why the figures are re-measured (kept in the card)")
    ap.add_argument("--adversaries", default=None,
                    help="comma-separated eval adversaries (default: the card's settings.eval_adversaries)")
    ap.add_argument("--cells", default="", help="comma-separated evaluation cells to re-run by their own commands "
                    "(default: the whole evaluation, protagonist cards only)")
    a = ap.parse_args(argv)
    model = pathlib.Path(a.model)
    card_path = model.with_suffix(".json")
    card = json.loads(card_path.read_text())
    if a.cells:
        if a.adversaries:
            raise SystemExit("--adversaries does not apply with --cells (each cell keeps its own command)")
        return rerun_cells(card, card_path, [c.strip() for c in a.cells.split(",") if c.strip()], a.reason)
    if card.get("kind") != "protagonist":
        raise SystemExit(f"{card_path}: kind {card.get('kind')!r}, only protagonist cards are re-evaluated")
    st = card["settings"]
    args = types.SimpleNamespace(
        dataset=st["dataset"], eval_split=st.get("eval_split", "test"), eval_episodes=st.get("eval_episodes", 30),
        eval_seed=st.get("eval_seed", 0), episode_length=st.get("episode_length", 864),
        eval_adversaries=(a.adversaries.split(",") if a.adversaries else st.get("eval_adversaries", ["none"])),
    )
    new = common.cli_evaluation(model, args)
    errors = [k for k, v in new.items() if isinstance(v, dict) and "error" in v]
    if errors:
        raise SystemExit(f"evaluation failed for {errors}: {new[errors[0]]['error']}")
    history = card.get("evaluation_history", [])
    history.append({
        "replaced": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "reason": a.reason,
        "evaluation": card.get("evaluation"),
    })
    card["evaluation_history"] = history
    card["evaluation"] = new
    # an int8 card (tools/train/quantize.py) says its evaluation is pending until this fills it
    card.get("quantization", {}).pop("evaluation_pending", None)
    card_path.write_text(json.dumps(card, indent=2) + "\n")
    for k, v in new.items():
        if isinstance(v, dict) and "steps_mean" in v:
            print(f"{k}: {v['steps_mean']:.1f} steps, reward {v['reward_mean']:.1f} ({v['n_episodes']} episodes)")


def rerun_cells(card: dict, card_path: pathlib.Path, keys: list[str], reason: str) -> None:
    """Re-run the card's cells `keys` by their own commands with the current binary; the old cells
    go to `evaluation_history`."""
    sys.path.insert(0, str(common.ROOT / "tools"))
    import check_cards

    evaluation = card.get("evaluation") or {}
    missing = [k for k in keys if not isinstance(evaluation.get(k), dict) or "command" not in evaluation[k]]
    if missing:
        raise SystemExit(f"{card_path}: no cell with a command named {missing}")
    binary = check_cards.DEFAULT_BIN
    if not binary.exists():
        raise SystemExit(f"{binary} missing: cargo build --release")
    generated = check_cards.generated_data(card)
    new = {}
    for k in keys:
        result, err = check_cards.run_cell(evaluation[k]["command"], binary, generated)
        if result is None or "error" in result:
            raise SystemExit(f"{k}: {err or result['error']} (the card is unchanged)")
        result["command"] = evaluation[k]["command"]
        result["n_episodes"] = len(result.get("episodes", []))
        new[k] = common.summarize_cli(result)
    history = card.get("evaluation_history", [])
    history.append({
        "replaced": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "reason": reason,
        "measured_with": gtrxl.checkout_commit() or "unknown",
        "evaluation": {k: evaluation[k] for k in keys},
    })
    card["evaluation_history"] = history
    evaluation.update(new)
    card["evaluation"] = evaluation
    card_path.write_text(json.dumps(card, indent=2) + "\n")
    for k, v in new.items():
        old = card["evaluation_history"][-1]["evaluation"][k]
        print(f"{k}: {v['steps_mean']:.1f} steps (was {old.get('steps_mean', float('nan')):.1f}), "
              f"reward {v['reward_mean']:.1f} ({v['n_episodes']} episodes)")


if __name__ == "__main__":
    main()
