"""Training curves of the shipped models as one PNG, from the metrics.csv each training run writes
(`train_common.MetricsLogger`; copies of the runs behind models/*.onnx are kept in
docs/results/training/, their last global_step equal to the card's `steps`).

    .venv/bin/python tools/train/plot_curves.py [--runs docs/results/training] \
        [--out docs/results/generated/training_curves.png]

Protagonists (ppo, tppo, adv_ppo, adv_tppo, and dashed the pre-training ablation runs
adv_ppo_scratch, adv_tppo_scratch when present): mean episode length in steps (the survival the
table measures) and the mean per-step reward of the rollouts, per epoch. Adversaries
(adversary_train, adversary_test): how many protagonist steps their episodes lasted from the
adversary's first decision on (lower = a stronger attack; the steps `AdversaryEnv.reset` runs
before that decision, about 20, are not in the metric) and the episodic return. x = environment
steps of the run.
"""
from __future__ import annotations

import argparse
import csv
import pathlib

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parents[2]
PROTAGONISTS = ["ppo", "tppo", "adv_ppo", "adv_tppo", "adv_ppo_scratch", "adv_tppo_scratch"]
ADVERSARIES = ["adversary_train", "adversary_test"]


def read(path: pathlib.Path) -> dict[str, list[float]]:
    cols: dict[str, list[float]] = {}
    with path.open() as f:
        for row in csv.DictReader(f):
            for k, v in row.items():
                try:
                    cols.setdefault(k, []).append(float(v))
                except (TypeError, ValueError):
                    cols.setdefault(k, []).append(float("nan"))
    return cols


SMOOTH = 25


def rolling_mean(values, window):
    """Trailing mean over the last `window` finite values (NaN rows skipped)."""
    out, kept = [], []
    for v in values:
        if v == v:
            kept.append(v)
            if len(kept) > window:
                kept.pop(0)
        out.append(sum(kept) / len(kept) if kept else float("nan"))
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", default="docs/results/training")
    ap.add_argument("--out", default="docs/results/generated/training_curves.png")
    args = ap.parse_args()
    runs = ROOT / args.runs
    fig, axes = plt.subplots(2, 2, figsize=(12, 8))
    panels = [(0, PROTAGONISTS, ("charts/episode_steps", "charts/rollout_reward_mean")),
              (1, ADVERSARIES, ("charts/protagonist_steps", "charts/episodic_return"))]
    for row, names, columns in panels:
        for name in names:
            p = runs / f"{name}.csv"
            if not p.exists():
                continue
            m = read(p)
            for col, key in enumerate(columns):
                style = "--" if name.endswith("_scratch") else "-"
                ax = axes[row][col]
                raw = ax.plot(m["global_step"], m[key], style, alpha=0.15, linewidth=0.8)[0]
                ax.plot(m["global_step"], rolling_mean(m[key], SMOOTH), style, color=raw.get_color(), label=name)
    titles = [["protagonists: mean episode length (steps)", "protagonists: mean per-step reward"],
              ["adversaries: protagonist steps per episode after the first decision", "adversaries: episodic return"]]
    for i in range(2):
        for j in range(2):
            ax = axes[i][j]
            ax.set_title(titles[i][j])
            ax.set_xlabel("environment steps" if i == 0 else "adversary decisions (each ≈ 20 environment steps)")
            ax.grid(alpha=0.3)
            ax.legend()
    fig.suptitle(f"Training curves of the shipped models ({SMOOTH}-epoch moving average, raw values faint; "
                 "scales in models/README.md)")
    fig.tight_layout()
    out = ROOT / args.out
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    print(out)


if __name__ == "__main__":
    main()
