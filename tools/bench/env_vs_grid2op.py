#!/usr/bin/env python3
"""Environment throughput: gridsentry `episode` vs grid2op + LightSimBackend, same machine, same run.

Env steps per second on one core, for one episode on the first chronic of each case:

* do-nothing: `{}` every step;
* random: a seeded random action sequence, the SAME dicts in both engines. Per step, with
  probability 0.10 a unitary `set_bus` on a random substation (bus 1 or 2 for every element, the
  first element on bus 1, re-drawn until each busbar in use holds at least one line end: grid2op's
  "valid topology" rule of `get_all_unitary_topologies_set`), with probability 0.05
  `change_line_status` on a random line, otherwise `{}`. These episodes usually end by a game over
  after a few to a few tens of steps, so the row runs several seeds (episodes) and sums their steps
  and times;
* random-veto: the same draw, but when the sequence is generated (in grid2op, before any timing) a
  proposed action is replaced by `{}` when, on an `env.copy()`, it followed by do-nothing ends in a
  game over within --lookahead steps (default 16; a one-step `obs.simulate` misses most game overs,
  which come from overload trips several steps after the action). The fixed sequence
  is then replayed in both engines like the others. Episodes are longer, so the gridsentry number
  is less noisy.

gridsentry side: `gridsentry episode --dataset DIR --chronic NAME --max-steps T [--actions F.jsonl]`,
one process per episode, wall time around the process (the copy of the binary made at start).
Start-up, dataset load and reset are subtracted by also timing `--max-steps 1` with the same
arguments: steps/s = (steps_T - 1) / (t_T - t_1), each t the fastest of --gs-reps runs (t_1 and
the episodes interleaved; `--gs-stat median` for the median; the table shows both). The fastest
run is the default because on a shared machine the interference only ever adds time, and a
process lasts 5-80 ms of which the steps are a few ms.
Steps run = survived steps + 1 if the episode ended by a game over.
The JSON also has CPU time (utime + stime of the child) and the whole-process rate.
"gs in-process steps/s": gridsentry's own timer around env.step, fastest run per episode, summed.
"gs one-process steps/s": one `episode` process with every episode's `--actions` file, run in turn
in one environment (as the grid2op side runs them in one env, its caches kept across episodes);
gridsentry's env.step timer summed over the episodes, fastest of --gs-reps runs.

grid2op side: `grid2op.make(DIR, backend=LightSimBackend(), **get_kwargs_no_opponent())` (no
opponent, as gridsentry's `episode` without --adversary), `env.reset(seed=0,
options={"time serie id": 0, "max step": T})`, then `env.step(act)` until done, with the action
objects built before timing (`env.action_space(dict)`; one shared do-nothing object);
time.perf_counter around the step loop only. Steps run = number of env.step calls.

gridsentry through its Python bindings ("gs Python steps/s"): the grid2op harness itself, one
`gridsentry.Env` reused for every episode of the row, the same action dicts, time.perf_counter
around the step loop only (no process per episode, so short random episodes resolve).

Each measurement is repeated --repeats times (default 3; engines interleaved) and the table shows
the median. ratio = gridsentry steps/s / grid2op steps/s: > 1 means gridsentry is faster.

Usage:
  .venv/bin/python tools/bench/env_vs_grid2op.py [--cases a,b] [--agents a,b] [--repeats 3]
         [--episodes K] [--gs-reps R] [--gs-stat min|median] [--markdown] [--json OUT] [--bin PATH]
"""

from __future__ import annotations

import argparse
import json
import os
import re
import statistics
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "reference"))  # fixture_common
import bench_common as bench  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
DEFAULT_BIN = REPO / "target" / "release" / "gridsentry"

# name -> (dataset folder, step cap or None = the whole chronic)
CASES = {
    "l2rpn_case14_sandbox": ("data/l2rpn_case14_sandbox", None),
    "rte_case14_realistic": ("data/rte_case14_realistic", 2016),
    "l2rpn_neurips_2020_track1": ("data/l2rpn_neurips_2020_track1", None),
    "l2rpn_wcci_2022_dev": ("data/l2rpn_wcci_2022_dev", None),
}
DEFAULT_CASES = ["l2rpn_case14_sandbox", "rte_case14_realistic"]


def add_dataset_case(path: str) -> str:
    """A grid2op dataset folder given with --dataset: a case named after the folder, whole chronic."""
    p = Path(path).resolve()
    if not (p / "grid.json").is_file() or not (p / "chronics").is_dir():
        sys.exit(f"--dataset {path}: not a grid2op dataset folder (needs grid.json and chronics/)")
    if p.name not in CASES:
        CASES[p.name] = (str(p), None)
    return p.name
AGENTS = ["do-nothing", "random", "random-veto"]
P_TOPO, P_LINE = 0.10, 0.05
CHRONIC_INDEX = 0  # "time serie id" 0 = the first chronic folder (sorted), checked below


# --------------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------------


def fmt(x):
    if x is None:
        return "–"
    if isinstance(x, str):
        return x
    a = abs(x)
    return f"{x:.3g}" if a < 1000 else f"{x:,.0f}"


# --------------------------------------------------------------------------------------------
# action sequences
# --------------------------------------------------------------------------------------------


def sub_line_masks(env):
    """Per substation: which of its elements (sub_pos order) are line ends."""
    import numpy as np

    masks = []
    for s in range(env.n_sub):
        m = np.zeros(int(env.sub_info[s]), bool)
        m[env.line_or_to_sub_pos[env.line_or_to_subid == s]] = True
        m[env.line_ex_to_sub_pos[env.line_ex_to_subid == s]] = True
        masks.append(m)
    return masks


def draw_action(rng, env, masks):
    """One draw of the random agent (a JSON-able grid2op action dict)."""
    import numpy as np

    u = rng.random()
    if u < P_TOPO:
        s = int(rng.integers(env.n_sub))
        n_el = int(env.sub_info[s])
        while True:
            topo = np.concatenate([[1], rng.integers(1, 3, size=n_el - 1)]).astype(int)
            if all(masks[s][topo == b].any() for b in (1, 2) if (topo == b).any()):
                break
        return {"set_bus": {"substations_id": [[s, topo.tolist()]]}}
    if u < P_TOPO + P_LINE:
        return {"change_line_status": [int(rng.integers(env.n_line))]}
    return {}


def plain_sequence(env, masks, T, seed):
    import numpy as np

    rng = np.random.default_rng(seed)
    return [draw_action(rng, env, masks) for _ in range(T)], {}


def veto_sequence(env, masks, T, seed, reset_opts, lookahead):
    """Draw as plain_sequence, but replace a proposal by {} when, on a copy of the grid2op env, the
    proposal followed by lookahead-1 do-nothing steps ends in a game over. Runs the grid2op env
    forward with the chosen actions (not timed). After a real game over the remaining steps are
    plain draws (only used if the other engine survives that step)."""
    import numpy as np
    from fixture_common import to_g2op  # imports grid2op

    rng = np.random.default_rng(seed)
    env.reset(seed=0, options=reset_opts)
    dn = env.action_space({})
    seq, vetoed, proposed, done = [], 0, 0, False
    for _ in range(T):
        d = draw_action(rng, env, masks)
        if not done and d:
            proposed += 1
            sim = env.copy()
            try:
                a = sim.action_space(to_g2op(d))
                for j in range(lookahead):
                    _, _, sdone, sinfo = sim.step(a if j == 0 else dn)
                    if sdone:
                        break
                if sdone and sinfo.get("exception"):
                    d, vetoed = {}, vetoed + 1
            finally:
                sim.close()
        seq.append(d)
        if not done:
            _, _, done, _ = env.step(env.action_space(to_g2op(d)))
    return seq, {"proposed": proposed, "vetoed": vetoed}


# --------------------------------------------------------------------------------------------
# the two engines
# --------------------------------------------------------------------------------------------


def g2op_episode(env, acts, reset_opts):
    """One timed episode: returns (steps run, loop seconds, game over?, reset seconds)."""
    t0 = time.perf_counter()
    env.reset(seed=0, options=reset_opts)
    t_reset = time.perf_counter() - t0
    n, done, info = 0, False, {}
    step = env.step
    t = time.perf_counter()
    while not done and n < len(acts):
        _, _, done, info = step(acts[n])
        n += 1
    loop = time.perf_counter() - t
    return n, loop, bool(done and info.get("exception")), t_reset


def gs_python_episode(env, acts):
    """The grid2op harness applied to gridsentry's Python bindings: one `gridsentry.Env` for every
    episode (as grid2op's one env), reset outside the timer, time.perf_counter around the step loop
    only; actions are the same grid2op dicts, parsed by gridsentry inside `step` (grid2op's action
    objects are built before timing, so this side also pays its parsing). Returns (steps, seconds)."""
    env.reset(chronic=CHRONIC_INDEX, start=0)
    n, done = 0, False
    step = env.step
    t = time.perf_counter()
    while not done and n < len(acts):
        _, _, done, _ = step(acts[n])
        n += 1
    return n, time.perf_counter() - t


SUMMARY = re.compile(r"survived (\d+) of (\d+) steps \(([^)]*)")
# gridsentry's own timer around its env.step calls (printed since the summary line has it).
INPROC = re.compile(r"env\.step ([0-9.]+) ms for (\d+) steps")
# The total line of a process that ran several episodes in one environment (`--actions` repeated).
ONE_PROCESS = re.compile(r"(\d+) episodes: env\.step ([0-9.]+) ms for (\d+) steps")


def run_checked(cmd, **kw):
    """Run `cmd` to completion (text output captured): the CompletedProcess. A command that cannot
    start or exits non-zero ends the script with one message naming it, its status and stderr."""
    cmd = [str(c) for c in cmd]
    try:
        p = subprocess.run(cmd, capture_output=True, text=True, **kw)
    except OSError as e:
        raise SystemExit(f"{cmd[0]}: cannot run: {e.strerror}") from None
    if p.returncode != 0:
        raise SystemExit(f"failed ({p.returncode}): {' '.join(cmd)}\n{p.stderr.strip()}")
    return p


def gs_run(cmd):
    """Run one process: (wall s, stdout, stderr, return code)."""
    t = time.perf_counter()
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    out, err = p.communicate()
    wall = time.perf_counter() - t
    return wall, out.decode(), err.decode(), p.returncode


class GsTimer:
    """gridsentry processes with wall and CPU time (RUSAGE_CHILDREN deltas; one child at a time)."""

    def __init__(self, snap):
        self.snap = snap

    def run(self, args):
        import resource

        cmd = [str(self.snap), "episode"] + args
        r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        wall, out, err, rc = gs_run(cmd)
        r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
        m = SUMMARY.search(out)
        if rc != 0 or not m:
            raise RuntimeError(f"gridsentry {' '.join(cmd)}: rc={rc}\nstdout: {out[-1000:]}\n"
                               f"stderr: {err[-2000:]}")
        survived, game_over = int(m.group(1)), m.group(3).startswith("game over")
        ip = INPROC.search(out)
        return {"wall": wall, "cpu": cpu, "steps": survived + int(game_over), "survived": survived,
                "game_over": game_over, "ending": m.group(3),
                "step_s": float(ip.group(1)) / 1e3 if ip else None}


# --------------------------------------------------------------------------------------------
# measurement of one (case, agent) cell
# --------------------------------------------------------------------------------------------


def measure(case, agent, env, chronic_name, T, snap, tmpdir, args, reset_opts):
    ds_dir, _ = CASES[case]
    masks = sub_line_masks(env)
    import gridsentry
    from fixture_common import to_g2op  # imports grid2op

    py_env = gridsentry.Env({"dataset": str(REPO / ds_dir)})
    if agent == "do-nothing":
        seqs, gen_info = [[{}] * T], [{}]
    else:
        k = args.episodes if agent == "random" else args.veto_episodes
        seqs, gen_info = [], []
        for i in range(k):
            seed = args.seed + i
            s, gi = plain_sequence(env, masks, T, seed) if agent == "random" else \
                veto_sequence(env, masks, T, seed, reset_opts, args.lookahead)
            seqs.append(s)
            gen_info.append(dict(gi, seed=seed))

    # grid2op action objects, built before timing (one shared do-nothing object)
    dn = env.action_space({})
    g2_acts = [[env.action_space(to_g2op(d)) if d else dn for d in s] for s in seqs]

    # gridsentry argument lists (the do-nothing row uses no actions file)
    base = ["--dataset", str(REPO / ds_dir), "--chronic", chronic_name]
    files = []
    for i, s in enumerate(seqs):
        if agent == "do-nothing":
            files.append(None)
            continue
        f = Path(tmpdir) / f"{case}_{agent}_{i}.jsonl"
        f.write_text("".join(json.dumps(d, separators=(",", ":")) + "\n" for d in s))
        files.append(f)

    def gs_args(f, steps):
        a = base + ["--max-steps", str(steps)]
        return a + (["--actions", str(f)] if f is not None else [])

    gs = GsTimer(snap)
    reps = []
    for rep in range(args.repeats):
        # grid2op: every episode once
        g_eps = [g2op_episode(env, acts, reset_opts) for acts in g2_acts]
        py_eps = [gs_python_episode(py_env, s) for s in seqs]
        g_steps = sum(e[0] for e in g_eps)
        g_time = sum(e[1] for e in g_eps)
        # gridsentry: t_1 (same args as episode 0, --max-steps 1) and every episode, interleaved,
        # gs_reps times each; a configuration's time = min (or median) of its runs
        one, eps = [], [[] for _ in seqs]
        for _ in range(args.gs_reps):
            one.append(gs.run(gs_args(files[0], 1)))
            for i, f in enumerate(files):
                eps[i].append(gs.run(gs_args(f, T)))
        steps_i = [e[0]["steps"] for e in eps]
        for i, e in enumerate(eps):
            if any(r["steps"] != steps_i[i] for r in e):
                raise RuntimeError(f"gridsentry {case}/{agent} episode {i}: steps differ between runs")
        d_steps = sum(s - 1 for s in steps_i)

        def rate(stat, key):
            """(steps/s or None if t_T - t_1 <= 0, summed t_T - t_1 in s, t_1 in s)."""
            t1 = stat(r[key] for r in one)
            d = sum(stat(r[key] for r in e) - t1 for e in eps)
            return (d_steps / d if d > 0 else None), d, t1

        by = {name: rate(stat, key) for name, stat, key in (
            ("min", min, "wall"), ("median", statistics.median, "wall"),
            ("cpu_min", min, "cpu"), ("cpu_median", statistics.median, "cpu"))}
        tT_med = [statistics.median(r["wall"] for r in e) for e in eps]
        py_steps, py_time = sum(e[0] for e in py_eps), sum(e[1] for e in py_eps)
        rec = {
            "gs_python_steps": py_steps,
            "gs_python_steps_per_s": py_steps / py_time if py_time > 0 else None,
            "g2op_steps": g_steps,
            "g2op_loop_s": g_time,
            "g2op_steps_per_s": g_steps / g_time if g_time > 0 else None,
            "g2op_episode_steps": [e[0] for e in g_eps],
            "g2op_game_over": [e[2] for e in g_eps],
            "g2op_reset_s_median": statistics.median(e[3] for e in g_eps),
            "gs_steps": sum(steps_i),
            "gs_episode_steps": steps_i,
            "gs_game_over": [e[0]["game_over"] for e in eps],
            "gs_endings": [e[0]["ending"] for e in eps],
            "gs_t1_wall_s_runs": [r["wall"] for r in one],
            "gs_tT_wall_s_runs": [[r["wall"] for r in e] for e in eps],
            "gs_tT_cpu_s_runs": [[r["cpu"] for r in e] for e in eps],
            "gs_process_steps_per_s": sum(steps_i) / sum(tT_med),
        }
        # In-process rate: gridsentry's own timer around env.step (no process start-up at all),
        # fastest run per episode, summed over episodes.
        inproc = [min(r["step_s"] for r in e) if all(r["step_s"] for r in e) else None for e in eps]
        rec["gs_inproc_steps_per_s"] = (sum(steps_i) / sum(inproc)) if all(inproc) and sum(inproc) > 0 else None
        # One-process rate: every episode in turn in one environment (as grid2op's harness runs them
        # in one env), gridsentry's timer around env.step summed over them; fastest of gs_reps runs.
        if len(files) > 1:
            cmd = [str(snap), "episode"] + base + ["--max-steps", str(T)]
            for f in files:
                cmd += ["--actions", str(f)]
            best = float("inf")
            for _ in range(args.gs_reps):
                wall, out, err, rc = gs_run(cmd)
                m = ONE_PROCESS.search(out)
                if rc != 0 or not m or int(m.group(3)) != sum(steps_i):
                    raise RuntimeError(f"gridsentry {' '.join(cmd)}: rc={rc}, expected {sum(steps_i)} steps\n"
                                       f"stdout: {out[-1000:]}\nstderr: {err[-2000:]}")
                best = min(best, float(m.group(2)) / 1e3)
            rec["gs_one_process_steps_per_s"] = sum(steps_i) / best if best > 0 else None
        else:
            rec["gs_one_process_steps_per_s"] = rec["gs_inproc_steps_per_s"]
        for name, (v, d, t1) in by.items():
            rec[f"gs_{name}_steps_per_s"] = v
            rec[f"gs_{name}_signal_s"] = d
            rec[f"gs_{name}_t1_s"] = t1
        rec["gs_steps_per_s"] = rec[f"gs_{args.gs_stat}_steps_per_s"]
        rec["gs_signal_s"] = rec[f"gs_{args.gs_stat}_signal_s"]
        rec["gs_t1_s"] = rec[f"gs_{args.gs_stat}_t1_s"]
        reps.append(rec)
        print(f"  [{rep + 1}/{args.repeats}] {case} {agent}: steps gs/g2op {sum(steps_i)}/{g_steps} "
              f"| gs {fmt(rec['gs_steps_per_s'])}/s ({args.gs_stat}; t_T-t_1 {rec['gs_signal_s'] * 1e3:.2f}"
              f" ms over {len(seqs)} ep.; median-based {fmt(rec['gs_median_steps_per_s'])}/s) "
              f"| g2op {fmt(rec['g2op_steps_per_s'])}/s", flush=True)

    def med(key):
        """Median over the repeats; a repeat with t_T - t_1 <= 0 counts as +inf (unresolved):
        None if that makes the median infinite."""
        vals = sorted(float("inf") if r[key] is None else r[key] for r in reps)
        m = statistics.median(vals)
        return None if m == float("inf") else m

    gs_rate, g2_rate = med("gs_steps_per_s"), med("g2op_steps_per_s")
    r0 = reps[0]
    mismatch = [i for i, (a, b) in enumerate(zip(r0["gs_episode_steps"], r0["g2op_episode_steps"]))
                if a != b]
    valid = [r["gs_steps_per_s"] for r in reps if r["gs_steps_per_s"] is not None]
    return {
        "case": case,
        "agent": agent,
        "chronic": chronic_name,
        "max_steps": T,
        "episodes": len(seqs),
        "gs_steps": r0["gs_steps"],
        "g2op_steps": r0["g2op_steps"],
        "episodes_steps_differ": mismatch,
        "gs_stat": args.gs_stat,
        "gs_steps_per_s": gs_rate,
        "g2op_steps_per_s": g2_rate,
        "ratio": gs_rate / g2_rate if gs_rate and g2_rate else None,
        "gs_steps_per_s_range": [min(valid, default=None), max(valid, default=None)],
        "g2op_steps_per_s_range": [min(r["g2op_steps_per_s"] for r in reps),
                                   max(r["g2op_steps_per_s"] for r in reps)],
        "gs_unresolved_repeats": len(reps) - len(valid),
        **{f"gs_{n}_steps_per_s": med(f"gs_{n}_steps_per_s")
           for n in ("min", "median", "cpu_min", "cpu_median")},
        "gs_process_steps_per_s": med("gs_process_steps_per_s"),
        "gs_inproc_steps_per_s": (statistics.median(r["gs_inproc_steps_per_s"] for r in reps)
                                  if all(r["gs_inproc_steps_per_s"] for r in reps) else None),
        "gs_one_process_steps_per_s": (statistics.median(r["gs_one_process_steps_per_s"] for r in reps)
                                       if all(r["gs_one_process_steps_per_s"] for r in reps) else None),
        "gs_python_steps": r0["gs_python_steps"],
        "gs_python_steps_per_s": statistics.median(r["gs_python_steps_per_s"] for r in reps),
        "gs_t1_ms": med("gs_t1_s") * 1e3,
        "gs_signal_ms": statistics.median(r["gs_signal_s"] for r in reps) * 1e3,
        "g2op_reset_ms": med("g2op_reset_s_median") * 1e3,
        "generation": gen_info,
        "repeats": reps,
    }


# --------------------------------------------------------------------------------------------
# driver
# --------------------------------------------------------------------------------------------


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cases", help="comma-separated subset of: " + ",".join(CASES))
    ap.add_argument("--dataset", action="append", default=[], metavar="DIR",
                    help="a grid2op dataset folder (e.g. data/l2rpn_wcci_2022_dev), repeatable: added "
                    "to --cases (first chronic, all its steps)")
    ap.add_argument("--agents", help="comma-separated subset of: " + ",".join(AGENTS))
    ap.add_argument("--repeats", type=int, default=3, help="measurements per cell (median shown)")
    ap.add_argument("--gs-reps", type=int, default=15, help="gridsentry runs per configuration "
                    "within one measurement (default %(default)s)")
    ap.add_argument("--gs-stat", choices=("min", "median"), default="min", help="gridsentry: time of "
                    "a configuration = the fastest (min, default) or the median of its --gs-reps runs")
    ap.add_argument("--episodes", type=int, default=20, help="seeded episodes of the random agent "
                    "(default %(default)s)")
    ap.add_argument("--veto-episodes", type=int, default=3, help="seeded episodes of the random-veto "
                    "agent (default %(default)s)")
    ap.add_argument("--lookahead", type=int, default=16, help="random-veto: steps simulated on an env "
                    "copy (the proposal, then do-nothing) to decide a veto (default %(default)s)")
    ap.add_argument("--seed", type=int, default=0, help="first action-sequence seed")
    ap.add_argument("--json", metavar="OUT", help="save raw results here")
    ap.add_argument("--markdown", action="store_true", help="also print a Markdown table")
    ap.add_argument("--bin", default=str(DEFAULT_BIN), help="gridsentry binary (default %(default)s)")
    args = ap.parse_args()

    datasets = [add_dataset_case(d) for d in args.dataset]
    names = [c.strip() for c in args.cases.split(",")] if args.cases else \
        ([] if datasets else list(DEFAULT_CASES))
    names += [d for d in datasets if d not in names]
    agents = [a.strip() for a in args.agents.split(",")] if args.agents else list(AGENTS)
    bad = [c for c in names if c not in CASES] + [a for a in agents if a not in AGENTS]
    if bad:
        sys.exit(f"unknown case(s)/agent(s) {bad}; cases: {', '.join(CASES)}; agents: {', '.join(AGENTS)}")
    binary = Path(args.bin)
    if not binary.exists():
        sys.exit(f"{binary} not found: build it first (cargo build --release)")

    # snapshot of the binary: the lead may rebuild it during the run
    st, tmpdir, snap = bench.snapshot(binary, "gs_envbench_")
    meta = bench.run_meta(binary, st, snap, ("grid2op", "lightsim2grid", "pandapower", "numpy"))
    meta.update({
        "repeats": args.repeats,
        "gs_reps": args.gs_reps,
        "gs_stat": args.gs_stat,
        "episodes": args.episodes,
        "veto_episodes": args.veto_episodes,
        "seed": args.seed,
        "lookahead": args.lookahead,
        "p_topo": P_TOPO,
        "p_line": P_LINE,
    })
    v = meta["versions"]
    print("# gridsentry episode vs grid2op + LightSimBackend: env steps per second, one core")
    print(f"# date {meta['date_utc']}; CPU {meta['host_cpu']}, nproc {meta['nproc']}, "
          f"load avg {meta['loadavg_start'][0]:.2f}; Python {meta['python']}")
    print(f"# grid2op {v['grid2op']}, lightsim2grid {v['lightsim2grid']}, pandapower {v['pandapower']}, "
          f"numpy {v['numpy']}")
    print(bench.binary_line(meta))
    print(f"# medians of {args.repeats} measurements; gs steps/s = (steps_T-1)/(t_T-t_1), process wall "
          f"times, each the {args.gs_stat} of {args.gs_reps} runs; ratio = gs/g2op (>1: gridsentry faster)",
          flush=True)

    import warnings

    warnings.filterwarnings("ignore")
    import grid2op
    from grid2op.Opponent import get_kwargs_no_opponent
    from lightsim2grid import LightSimBackend

    rows = []
    t_all = time.perf_counter()
    for case in names:
        ds_dir, cap = CASES[case]
        t = time.perf_counter()
        # gridsentry's `episode` runs without an adversary (its default): grid2op runs without
        # the opponent that a dataset's config.py declares (the 36- and 118-bus grids), as the
        # reference fixtures do (tools/reference/make_track1_fixtures.py)
        env = grid2op.make(str(REPO / ds_dir), backend=LightSimBackend(), **get_kwargs_no_opponent())
        make_s = time.perf_counter() - t
        T = int(env.chronics_handler.max_timestep())
        if cap is not None:
            T = min(T, cap)
        reset_opts = {"time serie id": CHRONIC_INDEX, "max step": T}
        env.reset(seed=0, options=reset_opts)
        chronic_name = os.path.basename(str(env.chronics_handler.get_id()).rstrip("/"))
        print(f"{case}: chronic {chronic_name}, T = {T} steps, grid2op.make {make_s:.2f} s, "
              f"sub_info {list(map(int, env.sub_info))}", flush=True)
        for agent in agents:
            row = measure(case, agent, env, chronic_name, T, snap, tmpdir, args, reset_opts)
            row["g2op_make_s"] = make_s
            rows.append(row)
        env.close()

    bench.end_meta(meta, binary, st, t_all, tmpdir)

    print_tables(rows, meta, args.markdown)
    if args.json:
        Path(args.json).write_text(json.dumps({"meta": meta, "rows": rows}, indent=1))
        print(f"\nraw results: {args.json}")
    return 0


def print_tables(rows, meta, markdown):
    other = "median" if meta["gs_stat"] == "min" else "min"
    hdr = ["case", "agent", "episodes", "steps run gs/g2op", "gs steps/s", "g2op steps/s",
           "ratio gs/g2op", "gs steps/s range", f"gs steps/s ({other} times)", "gs t_T-t_1 ms",
           "gs t_1 ms", "gs process steps/s", "gs in-process steps/s", "ratio in-process",
           "gs one-process steps/s", "ratio one-process", "gs Python steps/s", "ratio Python"]
    body = []
    for r in rows:
        lo, hi = r["gs_steps_per_s_range"]
        steps = f"{r['gs_steps']}/{r['g2op_steps']}"
        if r["episodes_steps_differ"]:
            steps += f" ({len(r['episodes_steps_differ'])} ep. differ)"
        rng = f"{fmt(lo)}–{fmt(hi)}"
        if r["gs_unresolved_repeats"]:
            rng += f" ({r['gs_unresolved_repeats']} rep. t_T<=t_1)"
        noisy = r["gs_unresolved_repeats"] > 0 or lo is None or hi > 1.5 * lo
        unresolved = r["gs_steps_per_s"] is None or lo is None or hi > 3 * lo
        gs_cell = "unresolved" if unresolved else fmt(r["gs_steps_per_s"])
        noisy = noisy and not unresolved
        body.append([r["case"], r["agent"], str(r["episodes"]), steps,
                     gs_cell + (" (noisy)" if noisy else ""),
                     fmt(r["g2op_steps_per_s"]),
                     "–" if unresolved else fmt(r["ratio"]) + "×", rng,
                     fmt(r[f"gs_{other}_steps_per_s"]),
                     f"{r['gs_signal_ms']:.2f}", f"{r['gs_t1_ms']:.1f}",
                     fmt(r["gs_process_steps_per_s"]),
                     fmt(r["gs_inproc_steps_per_s"]),
                     (fmt(r["gs_inproc_steps_per_s"] / r["g2op_steps_per_s"]) + "×")
                     if r["gs_inproc_steps_per_s"] and r["g2op_steps_per_s"] else "–",
                     fmt(r["gs_one_process_steps_per_s"]),
                     (fmt(r["gs_one_process_steps_per_s"] / r["g2op_steps_per_s"]) + "×")
                     if r["gs_one_process_steps_per_s"] and r["g2op_steps_per_s"] else "–",
                     fmt(r["gs_python_steps_per_s"]) + ("" if r["gs_python_steps"] == r["g2op_steps"]
                                                        else f" ({r['gs_python_steps']} steps)"),
                     (fmt(r["gs_python_steps_per_s"] / r["g2op_steps_per_s"]) + "×")
                     if r["gs_python_steps_per_s"] and r["g2op_steps_per_s"] else "–"])
    bench.print_aligned(hdr, body)
    print("\nratio = gridsentry steps/s / grid2op steps/s: > 1 means gridsentry is FASTER.")
    print(f"gs t_T-t_1 = the wall time the gridsentry rate rests on (summed over episodes, {meta['gs_stat']} "
          "of runs, median of repeats); (noisy) = the repeats spread by more than 1.5x or one had "
          "t_T <= t_1; unresolved = they spread by more than 3x (or most had t_T <= t_1): the steps "
          "are lost in the process start-up noise.")
    bench.print_run_end(meta)
    if markdown:
        print()
        print(bench.markdown_binary(meta) + f", sha256 {meta['gridsentry_binary_sha256_16']}…) vs "
              f"grid2op {meta['versions']['grid2op']} + LightSimBackend (lightsim2grid "
              f"{meta['versions']['lightsim2grid']}); {meta['host_cpu']}, {meta['nproc']} CPUs; "
              f"{meta['date_utc']}. Medians of {meta['repeats']} measurements; "
              "ratio = gs/g2op, > 1 = gridsentry faster.")
        print()
        bench.print_markdown(hdr, body, (0, 1))


if __name__ == "__main__":
    sys.exit(main())
