#!/usr/bin/env bash
# Decision latency of the guard without the planner (config/guard.toml) and with it
# (config/planner.toml: the default, bounded by simulations alone), from
# `gridsentry eval --json`'s decision_us: p50 / p99 / max over every decision and over those in
# critical states (max rho above agent.planner.critical_rho, or a grid exposed to an attack),
# telemetry in -> recommendation out inside the daemon core, on the same episodes and attacks.
#
# usage: tools/bench/planner_latency.sh [DATASET] [EPISODES] [ADVERSARY] [MODEL]
# Defaults: data/rte_case14_realistic, 3 test episodes, the random adversary (seed 0), the
# daemon's default model. Prints a Markdown table; the raw JSON goes to
# target/bench-planner-*.json.
set -euo pipefail
cd "$(dirname "$0")/../.."
dataset=${1:-data/rte_case14_realistic}
episodes=${2:-3}
adversary=${3:-random}
model=${4:-models/adv_tppo_small.int8.onnx}
cargo build --release --quiet
echo "| guard | decisions | p50 µs | p99 µs | max µs | critical decisions | critical p50 µs | critical p99 µs | critical max µs | steps survived |"
echo "|---|---|---|---|---|---|---|---|---|---|"
for name in guard planner; do
    config=config/$name.toml
    out=target/bench-planner-$name.json
    ./target/release/gridsentry eval --agent "$model" --guard --adversary "$adversary" \
        --dataset "$dataset" --split test --episodes "$episodes" --seed 0 --config "$config" \
        --json --quiet > "$out"
    .venv/bin/python - "$name" "$out" <<'PY'
import json, sys
name, path = sys.argv[1], sys.argv[2]
r = json.loads(open(path).read().strip().splitlines()[-1])
a, c = r["decision_us"]["all"], r["decision_us"]["critical"]
print(f"| {name} | {a['n']} | {a['p50']} | {a['p99']} | {a['max']} | {c['n']} | {c['p50']} | "
      f"{c['p99']} | {c['max']} | {r['steps_mean']:.1f} |")
PY
done
