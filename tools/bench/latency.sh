#!/usr/bin/env bash
# Daemon latency benchmark: telemetry published -> recommendation received, p50/p99/max
# over >= 10,000 closed-loop steps of `gridsentry demo` (simulator + daemon, one process), with the
# guard forced to simulate the top-8 candidates at every step (safe_rho ~ 0), the GTrXL model with
# its 864-slot history, over iceoryx2 and over ROS 2 (DDS on loopback). Also reports the daemon's
# own time, the ONNX inference time alone and its share, and the closed-loop throughput. A second
# table runs the daemon's default guard (no forced simulations), with and without the memory
# sidecar (agent.memory_only_when_safe) and the attack-exposure check.
#
# usage: tools/bench/latency.sh ["MODEL.onnx ..."] [DATASET] [EPISODES]
# Default models: the daemon's default (the distilled int8 GTrXL) and the full int8 GTrXL, timed in
# the same run (transports and models interleaved). Prints a Markdown table; the raw JSON summaries go to
# target/bench-latency-*.json.
set -euo pipefail
cd "$(dirname "$0")/../.."
models=${1:-models/adv_tppo_small.int8.onnx models/adv_tppo.int8.onnx}
dataset=${2:-data/rte_case14_realistic}
episodes=${3:-16}
cargo build --release --quiet
cfg=$(mktemp --suffix .toml)
trap 'rm -f "$cfg"' EXIT
cat > "$cfg" <<TOML
[agent]
top_k = 8
guard = true
simulate = true
safe_rho = 0.0001
# Measure the top-8 path itself, not the full-table fallback it would then trigger every step.
fallback_full_search = false
# The issue's workload: top-8 + do-nothing. The attack-aware N-1 check (up to 4 shortlisted
# candidates x each attackable line, one more simulation each) is timed in its own row below.
attack_aware = false
[record]
enabled = false
TOML
cfg_n1=$(mktemp --suffix .toml)
trap 'rm -f "$cfg" "$cfg_n1"' EXIT
sed 's/^attack_aware = false/attack_aware = true\nattack_n1 = true/' "$cfg" > "$cfg_n1"
# '+1thread': every simulation on the decision thread (no speculation worker), for comparison.
cfg_seq=$(mktemp --suffix .toml)
trap 'rm -f "$cfg" "$cfg_n1" "$cfg_seq"' EXIT
sed 's/^attack_aware = false/attack_aware = false\nparallel_simulation = false/' "$cfg" > "$cfg_seq"
# '+2threads': the same, with ONNX Runtime on two intra-op threads (the second core helps the
# inference instead of simulating).
cfg_2t=$(mktemp --suffix .toml)
trap 'rm -f "$cfg" "$cfg_n1" "$cfg_seq" "$cfg_2t"' EXIT
printf '[model]\nintra_threads = 2\n' > "$cfg_2t"
cat "$cfg_seq" >> "$cfg_2t"
# '+2threads-nospin': the same with the pool's threads sleeping between operators instead of
# spinning (model.intra_spinning = false).
cfg_2t_nospin=$(mktemp --suffix .toml)
trap 'rm -f "$cfg" "$cfg_n1" "$cfg_seq" "$cfg_2t" "$cfg_2t_nospin"' EXIT
printf '[model]\nintra_threads = 2\nintra_spinning = false\n' > "$cfg_2t_nospin"
cat "$cfg_seq" >> "$cfg_2t_nospin"
# The daemon's own guard (config/gridsentry.toml's [agent] defaults: do nothing below safe_rho
# 0.95 unless exposed), with and without the memory sidecar (`agent.memory_only_when_safe`), and
# without the attack-exposure check (a grid with no attackable lines declared): what a closed
# loop costs when most steps are safe.
cfg_default=$(mktemp --suffix .toml)
cfg_safe=$(mktemp --suffix .toml)
cfg_safe_off=$(mktemp --suffix .toml)
trap 'rm -f "$cfg" "$cfg_n1" "$cfg_seq" "$cfg_2t" "$cfg_2t_nospin" "$cfg_default" "$cfg_safe" "$cfg_safe_off"' EXIT
printf '[record]\nenabled = false\n' > "$cfg_default"
printf '[agent]\nattack_aware = false\n[record]\nenabled = false\n' > "$cfg_safe"
printf '[agent]\nattack_aware = false\nmemory_only_when_safe = false\n[record]\nenabled = false\n' > "$cfg_safe_off"
run() {
    local name=$1 model=$2; shift 2
    local config=$cfg
    case $name in
        *+n1) config=$cfg_n1 ;;
        *+1thread) config=$cfg_seq ;;
        *+2threads) config=$cfg_2t ;;
        *+2threads-nospin) config=$cfg_2t_nospin ;;
        *+default) config=$cfg_default ;;
        *+safe) config=$cfg_safe ;;
        *+safe-nosidecar) config=$cfg_safe_off ;;
    esac
    ./target/release/gridsentry demo --config "$config" --model "$model" --dataset "$dataset" \
        --adversary none --split train --episodes "$episodes" --json "$@" 2>/dev/null \
        | tail -1 > "target/bench-latency-$name.json"
}
names=()
for model in $models; do
    tag=$(basename "$model" .onnx)
    run "iceoryx2-$tag" "$model"
    run "ros2-$tag" "$model" --ros2 --no-iceoryx2
    run "iceoryx2-$tag+1thread" "$model"
    run "iceoryx2-$tag+2threads" "$model"
    run "iceoryx2-$tag+2threads-nospin" "$model"
    names+=("iceoryx2-$tag" "ros2-$tag" "iceoryx2-$tag+1thread" "iceoryx2-$tag+2threads" "iceoryx2-$tag+2threads-nospin")
done
# The full guard (attack exposure + N-1 over the attackable lines) with the first model.
first=${models%% *}
run "iceoryx2-$(basename "$first" .onnx)+n1" "$first"
names+=("iceoryx2-$(basename "$first" .onnx)+n1")
guard_names=()
for model in $models; do
    tag=$(basename "$model" .onnx)
    for variant in default safe safe-nosidecar; do
        run "iceoryx2-$tag+$variant" "$model"
        guard_names+=("iceoryx2-$tag+$variant")
    done
done
python3 - "${names[@]}" -- "${guard_names[@]}" <<'PY'
import json, sys
forced, guard = sys.argv[1:sys.argv.index("--")], sys.argv[sys.argv.index("--") + 1:]
def table(names, memory_only=False):
    extra = " | memory-only decisions" if memory_only else ""
    print("| model | transport | steps | round trip p50 / p99 / max (µs) | daemon p50 / p99 (µs) | inference mean (µs) | inference share | simulation mean (µs) | steps/s" + extra + " |")
    print("|---|---|---|---|---|---|---|---|---|" + ("---|" if memory_only else ""))
    for name in names:
        s = json.load(open(f"target/bench-latency-{name}.json"))
        l, d, t = s["latency_us"], s["daemon_latency_us"], s["timing"]
        transport, model = name.split("-", 1)
        row = (f"| {model} | {transport} | {s['recommendations']} | {l['p50']:.0f} / {l['p99']:.0f} / {l['max']:.0f} | "
               f"{d['p50']:.0f} / {d['p99']:.0f} | {t['mean_inference_us']:.0f} | {100*t['inference_share']:.0f}% | "
               f"{t['mean_simulation_us']:.0f} | {s['steps_per_s']:.0f} |")
        if memory_only:
            row += f" {t['simulations'].get('memory_only_decisions', 0)} |"
        print(row)
print("guard simulating the top-8 candidates (+ do-nothing) at every step; '+n1': also the attack-aware N-1 check;\n"
      "'+1thread': every simulation on the decision thread (parallel_simulation = false);\n"
      "'+2threads': the same with ONNX Runtime on 2 intra-op threads (model.intra_threads = 2);\n"
      "'+2threads-nospin': the same with model.intra_spinning = false\n")
table(forced)
print("\nthe daemon's default guard (do nothing below max rho 0.95 unless exposed): '+default' as shipped (attack-aware, N-1);\n"
      "'+safe' without the attack-exposure check (no attackable lines declared), memory sidecar on;\n"
      "'+safe-nosidecar' the same with agent.memory_only_when_safe = false\n")
table(guard, memory_only=True)
PY
