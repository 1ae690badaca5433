#!/usr/bin/env bash
# Daemon latency benchmark: telemetry published -> recommendation received, p50/p99/max
# over >= 10,000 closed-loop steps of `gridsentry demo` (simulator + daemon, one process), with the
# guard forced to simulate the top-8 candidates at every step (safe_rho ~ 0), the GTrXL model with
# its 864-slot history, over iceoryx2 and over ROS 2 (DDS on loopback). Also reports the daemon's
# own time, the ONNX inference time alone and its share, and the closed-loop throughput. A second
# table runs the daemon's default guard (no forced simulations), with and without the memory
# sidecar (agent.memory_only_when_safe) and the attack-exposure check.
#
# usage: tools/bench/latency.sh [--dataset DIR] [--models "M.onnx ..."] [--episodes N] [--steps N]
#                               [--forced-only | --all] [--console] [--rounds R] [--realtime P]
#                               ["MODEL.onnx ..."] [DATASET] [EPISODES]
# Default models: the daemon's default (the distilled int8 GTrXL) and the full int8 GTrXL, timed in
# the same run (transports and models interleaved). Prints a Markdown table; the raw JSON summaries go to
# target/bench-latency-*.json.
#
# --dataset DIR: another grid (e.g. data/l2rpn_wcci_2022_dev). A grid without a trained model gets
#   an untrained GTrXL of the default model's sizes with that grid's observation and action-table
#   sizes (tools/bench/untrained_model.py, written to target/bench-models/), and only the forced
#   top-8 row over iceoryx2 per model runs unless --all is given; its train-split episodes are cut
#   at --steps (default 48 there: the packaged chronics are short) and --episodes of them
#   (default 20 there) cycle.
# --console: the forced top-8 row with and without `--console 127.0.0.1:0` (a server-sent-events
#   client, curl on /api/stream, connected for the whole loop), with the guard's simulations in
#   parallel (the default) and on one thread, --rounds R times each (default 3), interleaved;
#   prints both p99s and their ratio per round, then the median p99 over the rounds of each.
# --realtime P: every row with daemon.realtime_priority = P (the node's threads under SCHED_FIFO,
#   the console and recorder below them; needs root or CAP_SYS_NICE), so that no other process
#   (a build, the SSE client) takes a core from the decision path.
# GRIDSENTRY_BIN=PATH: time that gridsentry binary instead of building ./target/release/gridsentry
#   (e.g. a copy of an older build, to compare two builds in interleaved runs).
set -euo pipefail
cd "$(dirname "$0")/../.."
models=""; dataset=""; episodes=""; steps=""; rows=""; console=0; rounds=3; realtime=0
positional=()
while [ $# -gt 0 ]; do
    case $1 in
        --dataset) dataset=$2; shift 2 ;;
        --models) models=$2; shift 2 ;;
        --episodes) episodes=$2; shift 2 ;;
        --steps) steps=$2; shift 2 ;;
        --forced-only) rows=forced; shift ;;
        --all) rows=all; shift ;;
        --console) console=1; shift ;;
        --rounds) rounds=$2; shift 2 ;;
        --realtime) realtime=$2; shift 2 ;;
        -h|--help) sed -n '2,/^set -euo/p' "$0" | sed '$d; s/^# \{0,1\}//'; exit 0 ;;
        --*) echo "latency.sh: unknown option $1 (see --help)" >&2; exit 2 ;;
        *) positional+=("$1"); shift ;;
    esac
done
[ -z "$models" ] && models=${positional[0]:-}
[ -z "$dataset" ] && dataset=${positional[1]:-data/rte_case14_realistic}
[ -z "$episodes" ] && episodes=${positional[2]:-}
grid=$(basename "$dataset")
if [ "$grid" = rte_case14_realistic ]; then
    models=${models:-models/adv_tppo_small.int8.onnx models/adv_tppo.int8.onnx}
    episodes=${episodes:-16}
    rows=${rows:-all}
else
    episodes=${episodes:-20}
    steps=${steps:-48}
    rows=${rows:-forced}
    if [ -z "$models" ]; then
        models=target/bench-models/untrained-$grid.onnx
        if [ ! -f "$models" ]; then
            PYTHONPATH=$PWD/tools/py/python .venv/bin/python tools/bench/untrained_model.py \
                --dataset "$dataset" --out "$models" >&2
        fi
    fi
fi
scenario=(--split train --episodes "$episodes")
[ -n "$steps" ] && scenario+=(--steps "$steps")
[ -n "${GRIDSENTRY_BIN:-}" ] || cargo build --release --quiet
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
# The top-8 path alone: the planner's critical-state searches have their own bench
# (planner_latency.sh).
[agent.planner]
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
# The daemon's own guard (config/gridsentry.toml's [agent] defaults, the planner included: do
# nothing below safe_rho 0.95 unless exposed), with and without the memory sidecar (`agent.memory_only_when_safe`), and
# without the attack-exposure check (a grid with no attackable lines declared): what a closed
# loop costs when most steps are safe.
cfg_default=$(mktemp --suffix .toml)
cfg_safe=$(mktemp --suffix .toml)
cfg_safe_off=$(mktemp --suffix .toml)
trap 'rm -f "$cfg" "$cfg_n1" "$cfg_seq" "$cfg_2t" "$cfg_2t_nospin" "$cfg_default" "$cfg_safe" "$cfg_safe_off"' EXIT
printf '[record]\nenabled = false\n' > "$cfg_default"
printf '[agent]\nattack_aware = false\n[record]\nenabled = false\n' > "$cfg_safe"
printf '[agent]\nattack_aware = false\nmemory_only_when_safe = false\n[record]\nenabled = false\n' > "$cfg_safe_off"
if [ "$realtime" != 0 ]; then
    for f in "$cfg" "$cfg_n1" "$cfg_seq" "$cfg_2t" "$cfg_2t_nospin" "$cfg_default" "$cfg_safe" "$cfg_safe_off"; do
        printf '[daemon]\nrealtime_priority = %s\n' "$realtime" >> "$f"
    done
    echo "every row with daemon.realtime_priority = $realtime (SCHED_FIFO)" >&2
fi
# The config of a row, from its name's variant tag (the console's round and `+console` tags
# left out).
config_of() {
    local name=${1%+r[0-9]*}
    case ${name%+console} in
        *+n1) echo "$cfg_n1" ;;
        *+1thread) echo "$cfg_seq" ;;
        *+2threads) echo "$cfg_2t" ;;
        *+2threads-nospin) echo "$cfg_2t_nospin" ;;
        *+default) echo "$cfg_default" ;;
        *+safe) echo "$cfg_safe" ;;
        *+safe-nosidecar) echo "$cfg_safe_off" ;;
        *) echo "$cfg" ;;
    esac
}
run() {
    local name=$1 model=$2; shift 2
    local config
    config=$(config_of "$name")
    ${GRIDSENTRY_BIN:-./target/release/gridsentry} demo --config "$config" --model "$model" --dataset "$dataset" \
        --adversary none "${scenario[@]}" --json "$@" 2>/dev/null \
        | tail -1 > "target/bench-latency-$name.json"
}
# The same with the operator console served and a server-sent-events client connected to its
# live stream for the whole loop (the demo keeps serving after the loop: stopped with SIGTERM
# once its summary is out).
run_console() {
    local name=$1 model=$2; shift 2
    local out err config
    config=$(config_of "$name")
    out=$(mktemp); err=$(mktemp)
    ${GRIDSENTRY_BIN:-./target/release/gridsentry} demo --config "$config" --model "$model" --dataset "$dataset" \
        --adversary none "${scenario[@]}" --json --console 127.0.0.1:0 --rate 0 "$@" \
        > "$out" 2> "$err" &
    local pid=$! url="" curl_pid=""
    for _ in $(seq 600); do
        url=$(grep -o 'http://127\.0\.0\.1:[0-9]*/' "$err" | head -1 || true)
        [ -n "$url" ] && break
        sleep 0.05
    done
    if [ -z "$url" ]; then
        kill "$pid" 2>/dev/null || true
        echo "latency.sh: the console of $name printed no address: $(tail -3 "$err")" >&2
        exit 1
    fi
    curl -sN "${url}api/stream" > "target/bench-latency-$name.sse" &
    curl_pid=$!
    while ! grep -q '^{' "$out"; do
        if ! kill -0 "$pid" 2>/dev/null; then break; fi
        sleep 0.1
    done
    kill -TERM "$pid" 2>/dev/null || true
    wait "$pid" || true
    kill "$curl_pid" 2>/dev/null || true
    wait "$curl_pid" 2>/dev/null || true
    grep '^{' "$out" | tail -1 > "target/bench-latency-$name.json"
    local updates
    updates=$(grep -c '^event: update' "target/bench-latency-$name.sse" || true)
    echo "$name: the SSE client got $updates updates" >&2
    rm -f "$out" "$err"
}
names=()
guard_names=()
if [ "$console" = 1 ]; then
    console_names=()
    for round in $(seq "$rounds"); do
        for model in $models; do
            tag=$(basename "$model" .onnx)
            for guard in "" "+1thread"; do
                run "iceoryx2-$tag$guard+r$round" "$model"
                run_console "iceoryx2-$tag$guard+console+r$round" "$model"
                console_names+=("iceoryx2-$tag$guard+r$round" "iceoryx2-$tag$guard+console+r$round")
            done
        done
    done
    python3 - "${console_names[@]}" <<'PY'
import json, statistics, sys
print("| model | guard | round | console | steps | round trip p50 / p99 (µs) | daemon p50 / p99 (µs) | steps/s | daemon p99 with / without console |")
print("|---|---|---|---|---|---|---|---|---|")
names = sys.argv[1:]
p99s = {}
for off, on in zip(names[::2], names[1::2]):
    a, b = (json.load(open(f"target/bench-latency-{n}.json")) for n in (off, on))
    model, rnd = off.split("-", 1)[1].rsplit("+r", 1)
    model, guard = (model[:-len("+1thread")], "1 thread") if model.endswith("+1thread") else (model, "parallel")
    pair = p99s.setdefault((model, guard), ([], []))
    pair[0].append(a["daemon_latency_us"]["p99"])
    pair[1].append(b["daemon_latency_us"]["p99"])
    for s, tag in ((a, "off"), (b, "on (SSE client)")):
        l, d = s["latency_us"], s["daemon_latency_us"]
        ratio = f"{b['daemon_latency_us']['p99'] / a['daemon_latency_us']['p99']:.3f}" if s is b else ""
        print(f"| {model} | {guard} | {rnd} | {tag} | {s['recommendations']} | {l['p50']:.0f} / {l['p99']:.0f} | "
              f"{d['p50']:.0f} / {d['p99']:.0f} | {s['steps_per_s']:.0f} | {ratio} |")
print()
print("| model | guard | rounds | daemon p99 off: median (min-max) µs | on: median (min-max) µs | ratio of medians |")
print("|---|---|---|---|---|---|")
for (model, guard), (off, on) in p99s.items():
    mo, mn = statistics.median(off), statistics.median(on)
    print(f"| {model} | {guard} | {len(off)} | {mo:.0f} ({min(off):.0f}-{max(off):.0f}) | "
          f"{mn:.0f} ({min(on):.0f}-{max(on):.0f}) | {mn / mo:.3f} |")
PY
    exit 0
fi
for model in $models; do
    tag=$(basename "$model" .onnx)
    run "iceoryx2-$tag" "$model"
    names+=("iceoryx2-$tag")
    [ "$rows" = forced ] && continue
    run "ros2-$tag" "$model" --ros2 --no-iceoryx2
    run "iceoryx2-$tag+1thread" "$model"
    run "iceoryx2-$tag+2threads" "$model"
    run "iceoryx2-$tag+2threads-nospin" "$model"
    names+=("ros2-$tag" "iceoryx2-$tag+1thread" "iceoryx2-$tag+2threads" "iceoryx2-$tag+2threads-nospin")
done
if [ "$rows" = all ]; then
    # The full guard (attack exposure + N-1 over the attackable lines) with the first model.
    first=${models%% *}
    run "iceoryx2-$(basename "$first" .onnx)+n1" "$first"
    names+=("iceoryx2-$(basename "$first" .onnx)+n1")
    for model in $models; do
        tag=$(basename "$model" .onnx)
        for variant in default safe safe-nosidecar; do
            run "iceoryx2-$tag+$variant" "$model"
            guard_names+=("iceoryx2-$tag+$variant")
        done
    done
fi
echo "dataset $dataset; scenarios: ${scenario[*]}"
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
if not guard:
    sys.exit(0)
print("\nthe daemon's default guard (do nothing below max rho 0.95 unless exposed): '+default' as shipped (attack-aware, N-1, the planner);\n"
      "'+safe' without the attack-exposure check (no attackable lines declared), memory sidecar on;\n"
      "'+safe-nosidecar' the same with agent.memory_only_when_safe = false\n")
table(guard, memory_only=True)
PY
