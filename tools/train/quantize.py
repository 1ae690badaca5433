"""Int8 deployment variant of an exported policy: X.onnx (+ its card X.json) -> X.int8.onnx +
X.int8.json, with onnxruntime's dynamic quantization.

    .venv/bin/python tools/train/quantize.py --model models/tppo.onnx
    .venv/bin/python tools/train/quantize.py --model models/adv_tppo.onnx

What it does, in order:
1. Candidates: `quantize_dynamic` with weights QInt8 (symmetric) for every combination of
   per_channel (0/1), reduce_range (0/1) and the layers kept float32 (`--float32-layers`: none,
   the observation embedding, the embedding and the actor-critic head): 12 files. Only MatMuls
   with a constant weight are quantized (onnxruntime's `MatMulConstBOnly`, the default of dynamic
   mode): the Linear layers, fused or not. The two attention MatMuls over the memory ring,
   LayerNorm, softmax and the gates' elementwise ops stay float32. Activations are quantized to
   uint8 at every call (one scale per tensor), the only dynamic mode onnxruntime has; nothing is
   calibrated.
2. Observations: real ones. By default they are recorded here on the model's grid: the split
   episodes of `--split` (validation by default: neither the training episodes nor the test ones
   the cards' evaluations use), once for each adversary of `--adversaries`, with the float32 model
   acting (argmax over the legal actions, the daemon's decision rule), the action masks recorded
   alongside. `--obs FILE` (raw little-endian float32 [N, obs_size], as
   tests/fixtures/policy/gtrxl_parity_obs.f32) with `--obs-resets` replays recorded observations
   instead (no masks then).
3. Accuracy: the float32 model and each candidate run step by step over the observations, each
   on its own memory ring (append memory_out after every step, memory_len = min(count, M), ring
   cleared at each episode start), as the daemon runs them: errors that the int8 model writes
   into its ring are carried forward. A second pass clears the ring only at the first step, so
   that the ring is full (memory_len = M) from step M on when there are more than M
   observations. Reported: max |logit diff|, max |value diff|, max |memory_out diff|, and the
   fraction of steps where the argmax agrees (over all actions, and over the legal ones when the
   masks are known).
4. Timing: median and p99 of `--timing-runs` calls, 1 intra-op thread, batch 1, random inputs,
   memory_len = M, the float32 model and the candidates taking turns in `--timing-blocks` blocks,
   each model over `--timing-sessions` sessions (two sessions of one file can differ by ~2 %).
5. Choice (`--choose auto`): an accuracy bound first, then speed. The candidates whose logits
   never move by more than `--max-logit-diff` (0.05; any step, any action, both passes) qualify;
   of those, the fastest (medians within `--speed-tolerance`, 5 %, of the fastest count as ties,
   broken by the smaller mean |logit diff|). If none qualifies, the one with the smallest max
   |logit diff|. `--choose NAME` (e.g. `pc0rr0`, `pc0rr0-f32:embed+head`) forces one. Why a
   bound of a few hundredths: these policies' top two legal logits are often close (on tppo's
   validation observations the median gap is 0.08, the 5th percentile 0.03), so logit errors of
   0.1 change decisions. Argmax agreement is reported but not used to choose: over ~1,500 steps
   the candidates that keep the logits within 0.05 differ by a few steps, each a near-tie (the
   float32 logits of the two actions within 0.01: `max_float32_logit_gap_where_argmax_differs`).
   What was found on models/tppo.onnx and adv_tppo.onnx (validation split, no attack and random
   attacks, ~1,500 steps each): all-int8 per-tensor is the fastest (about 2.0x the float32 speed)
   but moves logits by up to 0.10-0.13 (argmax differs on 0.2-0.6 % of the steps). Most of the
   error comes from two places: the observation embedding (raw observation features of very
   different scales share one uint8 activation scale) and the head (its output is the logits).
   Keeping those two float32 (13 % of the weights: 1.5 of 11.3 MB) costs about 30 us and brings
   the max |logit diff| to 0.03 and the mean to 0.001-0.0015 (argmax agreement 99.8-100 %, the
   disagreements at float32 gaps below 0.01). reduce_range (7-bit weights) is less accurate on
   this (VNNI) CPU and no faster; per_channel is 5-9 % slower for no gain once the embedding and
   the head are float32.
6. Output: X.int8.onnx (the chosen candidate; metadata_props of the source, every `gridsentry.*`
   key checked to be unchanged, plus `gridsentry.quantization`) and X.int8.json: a copy of the
   source card, with `evaluation` emptied (no evaluation of the int8 file has been run: fill it
   with `gridsentry eval`), the source's figures kept under `source_evaluation` (they were
   measured on the float32 model), and a `quantization` section (method, settings, the source
   file and its sha256, the observations used, accuracy and timing of every candidate, the
   choice and why).

Note on reduce_range: without it, weights use the full int8 range. On x86 CPUs without VNNI
(AVX2, or AVX-512 without VNNI) onnxruntime's u8 x s8 kernels use VPMADDUBSW, whose 16-bit
intermediate sums can saturate with full-range weights; reduce_range (7-bit weights) avoids that
at some accuracy cost. The machine that measured
the cards' figures is recorded in `quantization.timing.cpu` / `vnni`: re-run this script on a
non-VNNI deployment machine before trusting a full-range choice there.
"""
from __future__ import annotations

import copy
import datetime as _dt
import hashlib
import json
import pathlib
import platform
import sys
import tempfile
import time
from dataclasses import dataclass

import numpy as np
import onnx
import onnxruntime as ort

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
import train_common as common  # noqa: E402


@dataclass
class Args:
    model: str = "models/tppo.onnx"
    """the float32 model; its card is the same path with .json"""
    out: str = ""
    """default: X.int8.onnx beside X.onnx (the card: X.int8.json)"""
    per_channel: tuple = (0, 1)
    """candidates: quantize_dynamic's per_channel values tried (0 = False, 1 = True)"""
    reduce_range: tuple = (0, 1)
    """candidates: reduce_range values tried (0 = False, 1 = True)"""
    float32_layers: tuple = ("none", "embed", "embed+head")
    """candidates: modules whose MatMuls stay float32, "+"-separated state_dict prefixes ("none";
    "embed" = the observation embedding; "embed+head" = it and the actor-critic head)"""
    choose: str = "auto"
    """auto (the rule in the module docstring) or a candidate's name, e.g. pc0rr0 or pc0rr0-f32:embed+head"""
    max_logit_diff: float = 0.05
    """auto: the largest |logit diff| (any step, any action, both passes) a candidate may have"""
    speed_tolerance: float = 0.05
    """auto: qualifying candidates within this fraction of the fastest one's median count as equally fast
    (candidates with the same kernels, e.g. differing only in reduce_range, were measured up to 3 % apart)"""
    # observations
    obs: str = ""
    """raw float32 observations to replay instead of recording (e.g. tests/fixtures/policy/gtrxl_parity_obs.f32)"""
    obs_resets: tuple = (0,)
    """with --obs: the first step of each episode"""
    dataset: str = ""
    """recording: default data/<the model's gridsentry.grid>"""
    split: str = "validation"
    """recording: the split episodes played (train | validation | test | all)"""
    episode_length: int = 864
    adversaries: tuple = ("none", "random")
    """recording: every split episode is played once against each of these"""
    schedule: str = "paper"
    seed: int = 0
    # timing
    timing_runs: int = 2000
    """timed calls per model"""
    timing_blocks: int = 20
    """the calls are made in this many blocks, the models taking turns"""
    timing_sessions: int = 3
    """sessions per model, used in turn by the blocks (the same model timed in two sessions can
    differ by ~2 %: memory placement)"""
    threads: int = 1
    write: bool = True
    """write X.int8.onnx and X.int8.json (false: only print the comparison)"""


# ---------------------------------------------------------------------------------------------
# quantization
# ---------------------------------------------------------------------------------------------


def sha256(path) -> str:
    return hashlib.sha256(pathlib.Path(path).read_bytes()).hexdigest()


def candidate_name(per_channel: bool, reduce_range: bool, float32_layers: str) -> str:
    f32 = "" if float32_layers in ("", "none") else f"-f32:{float32_layers}"
    return f"pc{int(per_channel)}rr{int(reduce_range)}{f32}"


# ---------------------------------------------------------------------------------------------
# running a model over observations (the daemon's ring)
# ---------------------------------------------------------------------------------------------


def session(path, threads: int = 1) -> ort.InferenceSession:
    so = ort.SessionOptions()
    so.intra_op_num_threads = threads
    so.inter_op_num_threads = 1
    return ort.InferenceSession(str(path), so, providers=["CPUExecutionProvider"])


class Stepper:
    """One model and its memory ring, stepped like the daemon (B = 1)."""

    def __init__(self, sess: ort.InferenceSession):
        self.sess = sess
        shapes = {i.name: i.shape for i in sess.get_inputs()}
        self.history = "memory" in shapes
        if self.history:
            self.memory = np.zeros([1] + list(shapes["memory"][1:]), np.float32)
        self.reset()

    def reset(self):
        self.mlen = 0

    def step(self, obs: np.ndarray):
        feeds = {"obs": obs[None, :].astype(np.float32)}
        if not self.history:
            logits, value = self.sess.run(["logits", "value"], feeds)
            return logits[0], float(value[0]), None
        feeds.update(memory=self.memory, memory_len=np.array([self.mlen], np.int64))
        logits, value, mem = self.sess.run(["logits", "value", "memory_out"], feeds)
        self.memory[:, :, :-1] = self.memory[:, :, 1:].copy()
        self.memory[:, :, -1] = mem[:, 0]
        self.mlen = min(self.mlen + 1, self.memory.shape[2])
        return logits[0], float(value[0]), mem[0].reshape(-1)


def run_over(sess, obs: np.ndarray, resets) -> dict:
    """logits [N, A], value [N], memory_out [N, L·D] (history models) over obs, ring cleared at
    the steps in `resets`."""
    st = Stepper(sess)
    resets = set(int(r) for r in resets)
    out = {"logits": [], "value": [], "memory_out": []}
    for t in range(len(obs)):
        if t in resets:
            st.reset()
        lg, v, m = st.step(obs[t])
        out["logits"].append(lg)
        out["value"].append(v)
        if m is not None:
            out["memory_out"].append(m)
    return {k: np.asarray(v) for k, v in out.items() if len(v)}


def record_observations(sess, args: Args, dataset: str):
    """Real observations on the model's grid, the float32 model acting (argmax over legal
    actions), every split episode of args.split once per adversary."""
    import gridsentry

    obs, masks, resets, episodes = [], [], [], []
    for adv in args.adversaries:
        cfg = {"dataset": dataset, "episodes": args.split, "episode_length": args.episode_length,
               "adversary": common.adversary_spec(adv)[0], "seed": args.seed}
        if adv != "none":
            cfg["schedule"] = args.schedule
        env = gridsentry.Env(cfg)
        for k, ep in enumerate(env.episodes):
            st = Stepper(sess)
            o = env.reset(episode=int(ep["id"]), seed=args.seed + k)
            resets.append(len(obs))
            start = len(obs)
            while True:
                mask = env.action_mask()
                if not mask.any():
                    mask[0] = True
                obs.append(np.asarray(o, np.float32).copy())
                masks.append(mask.copy())
                logits, _, _ = st.step(obs[-1])
                o, _, done, info = env.step(int(np.argmax(np.where(mask, logits, -np.inf))))
                if done:
                    break
            episodes.append({"id": int(ep["id"]), "chronic": ep["chronic"], "start": int(ep["start"]),
                             "adversary": adv, "steps": len(obs) - start, "game_over": bool(info["game_over"])})
    return np.stack(obs), np.stack(masks), resets, episodes


# ---------------------------------------------------------------------------------------------
# accuracy and timing
# ---------------------------------------------------------------------------------------------


def compare(ref: dict, got: dict, masks) -> dict:
    d_logit = np.abs(ref["logits"] - got["logits"])
    out = {
        "steps": int(len(ref["logits"])),
        "max_abs_logit_diff": float(d_logit.max()),
        "mean_abs_logit_diff": float(d_logit.mean()),
        "max_abs_value_diff": float(np.abs(ref["value"] - got["value"]).max()),
        "argmax_agreement_all_actions": float(np.mean(ref["logits"].argmax(1) == got["logits"].argmax(1))),
    }
    if "memory_out" in ref:
        out["max_abs_memory_out_diff"] = float(np.abs(ref["memory_out"] - got["memory_out"]).max())
    if masks is not None:
        legal = np.where(masks, ref["logits"], -np.inf)
        a, b = legal.argmax(1), np.where(masks, got["logits"], -np.inf).argmax(1)
        out["argmax_agreement_legal_actions"] = float(np.mean(a == b))
        rows = np.flatnonzero(a != b)
        # how close the two choices were for the float32 model where they differ
        out["max_float32_logit_gap_where_argmax_differs"] = (
            float((legal[rows, a[rows]] - legal[rows, b[rows]]).max()) if rows.size else None)
    return out


def time_models(paths: dict, runs: int, blocks: int, threads: int, n_sessions: int = 1) -> dict:
    """name -> {median_us, p99_us, mean_us}: batch 1, random inputs, memory_len = M, the models
    taking turns block by block, each block on the next of the model's n_sessions sessions."""
    sessions = {k: [session(p, threads) for _ in range(n_sessions)] for k, p in paths.items()}
    rng = np.random.default_rng(0)
    s0 = next(iter(sessions.values()))[0]
    shapes = {i.name: i.shape for i in s0.get_inputs()}
    feeds = {"obs": rng.standard_normal((1, shapes["obs"][1])).astype(np.float32)}
    if "memory" in shapes:
        feeds["memory"] = rng.standard_normal([1] + list(shapes["memory"][1:])).astype(np.float32)
        feeds["memory_len"] = np.array([shapes["memory"][2]], np.int64)
    times = {k: [] for k in sessions}
    for ss in sessions.values():
        for s in ss:
            for _ in range(200):
                s.run(None, feeds)
    for b in range(blocks):
        n = runs // blocks + (b < runs % blocks)
        for k, ss in sessions.items():
            s = ss[b % n_sessions]
            for _ in range(n):
                t0 = time.perf_counter()
                s.run(None, feeds)
                times[k].append(time.perf_counter() - t0)
    return {k: {"runs": len(v), "median_us": round(float(np.median(v)) * 1e6, 1),
                "p99_us": round(float(np.percentile(v, 99)) * 1e6, 1), "mean_us": round(float(np.mean(v)) * 1e6, 1)}
            for k, v in times.items()}


def shown_path(path) -> str:
    """path relative to the repository when inside it."""
    p = pathlib.Path(path).resolve()
    return str(p.relative_to(common.ROOT)) if p.is_relative_to(common.ROOT) else str(p)


def cpu_info() -> dict:
    info = {"machine": platform.machine(), "cpu": platform.processor() or "unknown", "vnni": None}
    try:
        text = pathlib.Path("/proc/cpuinfo").read_text()
        names = [ln.split(":", 1)[1].strip() for ln in text.splitlines() if ln.startswith("model name")]
        flags = next((ln.split(":", 1)[1].split() for ln in text.splitlines() if ln.startswith("flags")), [])
        info.update(cpu=names[0] if names else info["cpu"], logical_cpus=len(names),
                    vnni=("avx512_vnni" in flags or "avx_vnni" in flags))
    except OSError:
        pass
    return info


# ---------------------------------------------------------------------------------------------
# main
# ---------------------------------------------------------------------------------------------


def agreement(r: dict) -> tuple[float, str]:
    """Argmax agreement of a candidate, both passes pooled: over the legal actions when the masks
    are known, else over all actions."""
    passes = list(r["accuracy"].values())
    key = ("argmax_agreement_legal_actions" if all("argmax_agreement_legal_actions" in p for p in passes)
           else "argmax_agreement_all_actions")
    return sum(p[key] * p["steps"] for p in passes) / sum(p["steps"] for p in passes), key


def worst_logit(r: dict) -> float:
    return max(p["max_abs_logit_diff"] for p in r["accuracy"].values())


def mean_logit(r: dict) -> float:
    passes = list(r["accuracy"].values())
    return sum(p["mean_abs_logit_diff"] * p["steps"] for p in passes) / sum(p["steps"] for p in passes)


def choose(results: dict, max_logit_diff: float, tolerance: float) -> tuple[str, str]:
    """The rule of the module docstring: an accuracy bound first, then speed."""
    ok = [k for k, r in results.items() if worst_logit(r) <= max_logit_diff]
    if not ok:
        best = min(results, key=lambda k: worst_logit(results[k]))
        return best, (f"no candidate keeps max |logit diff| <= {max_logit_diff}; the smallest one "
                      f"({worst_logit(results[best]):.4g})")
    fastest = min(results[k]["timing"]["median_us"] for k in ok)
    fast = [k for k in ok if results[k]["timing"]["median_us"] <= fastest * (1.0 + tolerance)]
    best = min(fast, key=lambda k: mean_logit(results[k]))
    return best, (f"candidates with max |logit diff| <= {max_logit_diff} over both passes: {', '.join(ok)}; the "
                  f"fastest of them (median within {tolerance:.0%} of the fastest: {', '.join(fast)}), then the "
                  f"smallest mean |logit diff|: {best} (max {worst_logit(results[best]):.4g}, mean "
                  f"{mean_logit(results[best]):.4g}, argmax agreement {agreement(results[best])[0]:.4f}, median "
                  f"{results[best]['timing']['median_us']} us)")


def main(argv=None):
    args = common.parse_args(Args, argv, description=__doc__, outputs=lambda a: common.model_outputs(
        a.out or pathlib.Path(a.model).with_name(pathlib.Path(a.model).stem + ".int8.onnx")))
    src = pathlib.Path(args.model)
    card_path = src.with_suffix(".json")
    dst = pathlib.Path(args.out) if args.out else src.with_name(src.stem + ".int8.onnx")
    meta = common.gridsentry_metadata(src)
    src_card = json.loads(card_path.read_text()) if card_path.is_file() else None

    # observations
    fp32 = session(src, args.threads)
    if args.obs:
        obs_size = fp32.get_inputs()[0].shape[1]
        obs = np.fromfile(args.obs, dtype="<f4").reshape(-1, obs_size)
        masks, resets, episodes = None, [int(r) for r in args.obs_resets], None
        obs_desc = {"source": "recorded file", "file": shown_path(args.obs), "sha256": sha256(args.obs), "resets": resets}
    else:
        dataset = common.resolve_dataset(args.dataset or f"data/{meta['gridsentry.grid']}")
        t0 = time.time()
        obs, masks, resets, episodes = record_observations(fp32, args, dataset)
        obs_desc = {
            "source": "recorded by this script",
            "dataset": shown_path(dataset),
            "split": args.split, "episode_length": args.episode_length, "adversaries": list(args.adversaries),
            "schedule": args.schedule, "seed": args.seed,
            "policy": "the float32 model, argmax over the legal actions (env.action_mask), its own ring",
            "episodes": episodes, "record_wall_s": round(time.time() - t0, 1),
        }
    obs_desc["steps"] = int(len(obs))
    shapes = {i.name: i.shape for i in fp32.get_inputs()}
    passes = {"episodes": resets}
    if "memory" in shapes and len(obs) > shapes["memory"][2]:
        passes["continuous"] = [0]  # the ring full from step M on
    print(f"{src}: {len(obs)} observations, passes {list(passes)}")
    ref = {name: run_over(fp32, obs, r) for name, r in passes.items()}

    # candidates
    tmp = pathlib.Path(tempfile.mkdtemp(prefix="gs-quantize-"))
    grid = {candidate_name(pc, rr, f): (pc, rr, f)
            for f in args.float32_layers for pc in args.per_channel for rr in args.reduce_range}
    if args.choose != "auto":
        grid = {k: v for k, v in grid.items() if k == args.choose}
        if not grid:
            raise SystemExit(f"--choose {args.choose}: not a candidate of --per-channel/--reduce-range/--float32-layers")
    files, results = {}, {}
    for name, (pc, rr, f32) in grid.items():
        files[name] = tmp / f"{name.replace(':', '_').replace('+', '_')}.onnx"
        settings = common.quantize_file(src, files[name], bool(pc), bool(rr), f32)
        sess = session(files[name], args.threads)
        results[name] = {"settings": settings, "file_bytes": files[name].stat().st_size,
                         "accuracy": {p: compare(ref[p], run_over(sess, obs, r), masks) for p, r in passes.items()}}
        print(f"  {name}: argmax agreement {agreement(results[name])[0]:.4f}, "
              f"max |logit diff| {worst_logit(results[name]):.4f}")
    timing = time_models({"float32": src, **files}, args.timing_runs, args.timing_blocks, args.threads,
                         args.timing_sessions)
    for name in results:
        results[name]["timing"] = timing[name]
    chosen, why = (choose(results, args.max_logit_diff, args.speed_tolerance) if args.choose == "auto"
                   else (args.choose, "forced by --choose"))

    print(f"float32: median {timing['float32']['median_us']} us, p99 {timing['float32']['p99_us']} us")
    for name, r in results.items():
        acc = " | ".join(f"{p}: max|dlogit| {a['max_abs_logit_diff']:.4f} max|dvalue| {a['max_abs_value_diff']:.4f} "
                         f"argmax {a.get('argmax_agreement_legal_actions', a['argmax_agreement_all_actions']):.4f}"
                         for p, a in r["accuracy"].items())
        print(f"{'*' if name == chosen else ' '} {name}: median {r['timing']['median_us']} us, p99 {r['timing']['p99_us']} us; {acc}")
    print(f"chosen {chosen}: {why}")
    if not args.write:
        return results

    files[chosen].replace(dst)
    card = copy.deepcopy(src_card) if src_card is not None else {}
    int8_model = onnx.load(str(dst))
    if "memory" in {i.name for i in int8_model.graph.input}:
        import memory_sidecar  # the daemon's fast path on safe grids

        memory_sidecar.write_sidecar(dst)
    card["onnx"] = {
        **{k: v for k, v in (card.get("onnx") or {}).items() if k in ("inputs", "outputs")},
        "file": dst.name,
        "opset": next(o.version for o in int8_model.opset_import if o.domain in ("", "ai.onnx")),
        "metadata": {p.key: p.value for p in int8_model.metadata_props},
        "size_bytes": dst.stat().st_size,
        "sha256": sha256(dst),
    }
    card["source_evaluation"] = {
        "note": (f"measured on the float32 source model {src.name} (sha256 {sha256(src)[:16]}…), not on this file; "
                 "kept for reference"),
        **((src_card or {}).get("evaluation") or {}),
    }
    card["evaluation"] = {}
    card["quantization"] = {
        "method": "dynamic int8 quantization (onnxruntime quantize_dynamic): weights QInt8, activations quantized per call",
        "tool": "tools/train/quantize.py",
        "settings": results[chosen]["settings"],
        "float32_kept": ("the attention MatMuls over the memory ring, LayerNorm, softmax, the gates' elementwise ops"
                         + "".join(f", the MatMuls of {m}" for m in results[chosen]["settings"]["float32_layers"])),
        "source": {"file": src.name, "sha256": sha256(src), "card": card_path.name if src_card else None},
        "file_bytes": {"float32": src.stat().st_size, "int8": dst.stat().st_size},
        "observations": obs_desc,
        "accuracy_method": ("float32 and int8 models stepped over the same observations, each on its own memory ring "
                            "(memory_out appended after every step); 'episodes' clears the rings at each episode start, "
                            "'continuous' only at step 0 (full ring from step M on); argmax agreement = fraction of steps "
                            "with the same argmax (over the legal actions: the daemon's decision rule)"),
        "accuracy": results[chosen]["accuracy"],
        "timing": {
            "method": (f"onnxruntime {ort.__version__}, {args.threads} intra-op thread, batch 1, random inputs, memory_len = M, "
                       f"{args.timing_runs} calls per model in {args.timing_blocks} interleaved blocks over "
                       f"{args.timing_sessions} sessions per model, after 200 warm-up calls per session"),
            "float32": timing["float32"],
            "int8": timing[chosen],
            "speedup_median": round(timing["float32"]["median_us"] / timing[chosen]["median_us"], 2),
            **cpu_info(),
        },
        "choice": {"chosen": chosen, "rule": why, "candidates": results},
        "evaluation_pending": ("`evaluation` is empty: no evaluation has been run on this file. Fill it with "
                               f"`gridsentry eval --agent {dst.as_posix()} ...` (the commands of source_evaluation)"),
        "created": _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "software": {"python": platform.python_version(), "numpy": np.__version__, "onnx": onnx.__version__,
                     "onnxruntime": ort.__version__},
    }
    out_card = dst.with_suffix(".json")
    out_card.write_text(json.dumps(card, indent=2) + "\n")
    for f in files.values():
        f.unlink(missing_ok=True)
    tmp.rmdir()
    print(f"wrote {dst} ({dst.stat().st_size} B) and {out_card}")
    return results


if __name__ == "__main__":
    main()
