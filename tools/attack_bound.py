#!/usr/bin/env python3
"""Agent-independent upper bounds on survival under the random and learned attacks (no agent can do better).

The attacks come at the times `gridsentry eval` makes them (`--schedule`: the paper's, every 20
steps from step 20, or grid2op's budget and cooldown: steps 20, 288, 576 with eval's 10 steps
out, and 864 where an episode is longer), read from the Rust opponent through the bindings
(`gridsentry.attack_windows`).

An attack on a line L that leaves a load-only substation s with a single line M (s radial) makes M
carry all of s's load for the attack's duration (L cannot be reconnected meanwhile): no action of
the action space changes that load (a bus split at s can only cut the load off), and s has no
generator to redispatch. M has no shunt admittance on these grids (checked from the pandapower
case: c = g = 0), so M's current is the same at both ends and equals the load current,
|S_load(s)| / (sqrt(3) |V_s|) exactly. With the load drawing P > 0, Q >= 0 through a line with
R, X >= 0, the voltage drops along M: |V_s| < |V_f|, the voltage at M's feeding end f. So
a_or(M) > |S_load(s)| / (sqrt(3) V_f,max). If that exceeds M's thermal limit on 3 consecutive
steps of the attack window (grid2op trips a line on its 3rd consecutive soft-overflow step,
NB_TIMESTEP_OVERFLOW_ALLOWED = 2; at once above 2x), M trips, s is cut off and the game is over,
whatever the agent does. Such an attack is called lethal.

V_f,max: when f holds a generator (a PV bus: grid2op + lightsim2grid do not enforce reactive
limits), |V_f| is that generator's voltage set-point from the chronic ("set-point"; exact as long
as the generator and M share f's busbar: a split of f that separates them is not covered, and no
attack here is lethal through such a line). Otherwise (a load substation), the highest |V_f| seen
over every step of every episode in a do-nothing run, times (1 + margin) for each --margins
value: the agent's topology moves that voltage, so the bound is reported for several margins,
with the margin each bound would need to reach --target steps, and --pairs searches the highest
voltage that two table actions (one before the attack, one after) reach there.

Bounds, per held-out test episode (the same episodes as `gridsentry eval --split test`, loads from
the chronics through the Rust environment's bindings; grid structure and thermal limits from
grid2op, which reads the same dataset):
* learned attack: an attacker that picks a lethal line at the first attack time that has one ends
  the episode at that attack's trip step (it never hit that line before, so the line is
  connected); no agent survives longer against it (the learned column's bound). The table has no
  line disconnection; an agent that tripped the line on purpose by overloading it is not modelled;
* random attack: at each attack time the random adversary picks uniformly among the attackable
  lines connected one step before; it kills when it picks a lethal one. The agent may hide a
  line by leaving it out after an earlier attack (while its radial substation survives that) and
  reconnecting it at the attack step; the best such hiding policy, every other attackable line
  counted as connected, gives the random column's bound (`random_bound`, backward induction).

Checks (--verify N, --verify-grid2op N): the first N lethal attacks of the widest margin replayed
with every table action, in gridsentry and inside grid2op + LightSimBackend (`verify`).

Usage:
  .venv/bin/python tools/attack_bound.py --dataset /tmp/gen/rte_case14_realistic --episodes 30 \
      [--margins 0,0.05,0.10] [--out DIR] [--verify N] [--verify-grid2op N] [--pairs N] \
      [--action-table data/tables/rte_case14_realistic.planner.json] [--schedule grid2op --target 830]
The bounds themselves hold for any table of unitary bus splits, reconnections and redispatch
(no such action changes a radial load-only substation's load); --action-table changes the
actions the replays and the pair search try, i.e. the searched voltage margin at the feed.
The report goes to DIR/attack_bound.json (attack_bound_grid2op.json for --schedule grid2op; default
DIR runs/attack_bound, git-ignored; relative to the repository); replacing a file git tracks (docs/results/generated/attack_bound.json) needs --force.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import warnings
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tools" / "py" / "python"))
sys.path.insert(0, str(REPO / "tools"))

import outputs  # noqa: E402

DEFAULT_ATTACK_DURATION = 10  # `sim.attack_duration`'s default, which `gridsentry eval` runs with
ALLOWED_OVERFLOW_STEPS = 2  # NB_TIMESTEP_OVERFLOW_ALLOWED: trips on the 3rd consecutive step


def grid_structure(dataset: str):
    warnings.filterwarnings("ignore")
    import grid2op
    from lightsim2grid import LightSimBackend

    env = grid2op.make(dataset, backend=LightSimBackend())
    s = {
        "name_line": [str(n) for n in env.name_line],
        "line_or": env.line_or_to_subid.astype(int).tolist(),
        "line_ex": env.line_ex_to_subid.astype(int).tolist(),
        "load_sub": env.load_to_subid.astype(int).tolist(),
        "gen_sub": env.gen_to_subid.astype(int).tolist(),
        "storage_sub": env.storage_to_subid.astype(int).tolist(),
        "thermal_limit": env.get_thermal_limit().astype(float).tolist(),
        "n_sub": int(env.n_sub),
    }
    env.close()
    return s


def radial_cases(s, attack_lines):
    """For each attackable line L: the (substation, remaining line M, loads) it leaves radial."""
    lines_at = {k: [] for k in range(s["n_sub"])}
    for l, (o, e) in enumerate(zip(s["line_or"], s["line_ex"])):
        lines_at[o].append(l)
        lines_at[e].append(l)
    out = {}
    for name in attack_lines:
        L = s["name_line"].index(name)
        cases = []
        for sub in (s["line_or"][L], s["line_ex"][L]):
            if len(lines_at[sub]) != 2 or sub in s["gen_sub"] or sub in s["storage_sub"]:
                continue
            loads = [i for i, ls in enumerate(s["load_sub"]) if ls == sub]
            if not loads:
                continue
            (M,) = [l for l in lines_at[sub] if l != L]
            feed = s["line_or"][M] if s["line_ex"][M] == sub else s["line_ex"][M]
            gens = [g for g, gs in enumerate(s["gen_sub"]) if gs == feed]
            cases.append({"sub": sub, "line": M, "loads": loads, "feed": feed, "feed_gens": gens,
                          "feed_is_origin": s["line_or"][M] == feed})
        out[name] = cases
    return out


def check_dataset(dataset: str):
    """A grid2op environment folder: grid.json and a chronics folder (else a clear error here
    rather than grid2op's own from deep inside `make`)."""
    d = Path(dataset)
    missing = [n for n in ("grid.json", "chronics") if not (d / n).exists()]
    if not d.is_dir() or missing:
        raise SystemExit(f"--dataset {dataset}: not a grid2op environment folder "
                         f"({'no such directory' if not d.is_dir() else 'missing ' + ', '.join(missing)})")


def check_feed_measured(s, cases):
    """The voltage bound of a feed without a generator is the highest |V| measured there, which the
    raw observation gives at the origin end only (v_or): refuse a case fed from the extremity end
    instead of bounding it with the load-side voltage."""
    for cs in cases.values():
        for c in cs:
            if not c["feed_gens"] and not c["feed_is_origin"]:
                raise SystemExit(f"line {s['name_line'][c['line']]} feeds substation {c['sub']} from its "
                                 "extremity end, where the raw observation has no voltage (v_ex): "
                                 "this bound does not cover that grid")


def check_line_model(dataset: str, s, cases):
    """M must have no shunt admittance (the same current at both ends) and R, X >= 0."""
    import pandapower as pp

    net = pp.from_json(str(Path(dataset) / "grid.json"))
    for cs in cases.values():
        for c in cs:
            M = c["line"]
            row = net.line.iloc[M]
            if (int(row.from_bus), int(row.to_bus)) != (s["line_or"][M], s["line_ex"][M]):
                raise SystemExit(f"line {s['name_line'][M]}: pandapower row {M} joins other buses")
            if row.c_nf_per_km != 0 or row.g_us_per_km != 0 or row.r_ohm_per_km < 0 or row.x_ohm_per_km < 0:
                raise SystemExit(f"line {s['name_line'][M]}: shunt admittance or negative impedance: "
                                 "the bound does not apply")


def do_nothing_runs(dataset: str, episodes: int):
    """Per test episode, along a do-nothing run: load_p, load_q [T, n_load] (the chronic's, whatever
    the agent does), v_or [T, n_line] and gen_v [T, n_gen]. When the do-nothing run ends in a game
    over, the run restarts from the next row of the chronic, so every step has its loads."""
    import gridsentry

    env = gridsentry.Env({"dataset": dataset, "episodes": "test", "episode_length": 864})
    runs = []
    for ep in env.episodes[:episodes]:
        rows = {k: [] for k in ("load_p", "load_q", "v_or", "gen_v")}

        def keep():
            raw = env.raw_observation()
            for k in rows:
                rows[k].append(np.array(raw[k], dtype=float))

        env.reset(episode=ep["id"])
        keep()
        while len(rows["load_p"]) < ep["length"]:
            _, _, done, info = env.step(0)
            if done and not info.get("game_over"):
                break
            if done:
                env.reset(chronic=ep["chronic_name"], start=ep["start"] + len(rows["load_p"]))
            keep()
        runs.append({"id": ep["id"], "chronic": ep["chronic_name"], "start": ep["start"],
                     "length": ep["length"], **{k: np.array(v) for k, v in rows.items()}})
    return runs


def feed_voltage(run, case, v_max_do_nothing, margin):
    """Upper bound on |V| at M's feeding end at every step of the run (kV)."""
    if case["feed_gens"]:
        return run["gen_v"][:, case["feed_gens"]].max(axis=1)  # the set-point: exact
    return np.full(len(run["load_p"]), v_max_do_nothing[case["line"]] * (1 + margin))


def forced_trip_step(run, case, v_feed, limit_a, start, end):
    """The first step in [start, end) at which M must trip if the attacked line L stays out from
    `start` on (None if the bound does not force a trip in that interval)."""
    p = run["load_p"][:, case["loads"]].sum(axis=1)  # MW
    q = run["load_q"][:, case["loads"]].sum(axis=1)  # MVAr
    consecutive = 0
    for k in range(start, min(end, len(p))):
        if p[k] <= 0 or q[k] < 0:  # the voltage-drop argument needs an inductive load
            consecutive = 0
            continue
        amps_lb = math.hypot(p[k], q[k]) * 1e3 / (math.sqrt(3.0) * v_feed[k])  # MVA / kV -> A
        if amps_lb > 2.0 * limit_a:
            return k
        consecutive = consecutive + 1 if amps_lb > limit_a else 0
        if consecutive > ALLOWED_OVERFLOW_STEPS:
            return k
    return None


def random_bound(T, attack_times, lines, lethal, can_stay_out):
    """Expected survival under the random adversary for the best agent the bound allows: an attack
    kills only when it picks a lethal line (lethal[k][line] = trip step), and the adversary picks
    uniformly among the attackable lines connected one step before the attack (grid2op's opponent
    reads the previous observation). An agent can hide a line from an attack by leaving it out
    after an earlier attack on it and reconnecting it at the attack step (the table reconnects, it
    does not disconnect), as long as the substation it leaves radial survives that
    (can_stay_out(line, start, end)); every other attackable line is counted as connected. The
    best hiding policy comes from backward induction over the set of hidden lines."""
    radial = [l for l in lines if can_stay_out(l, None, None) is not None]
    K = len(attack_times)
    value = {}  # hidden set -> expected survival from attack k on (alive before it)
    for k in range(K, -1, -1):
        if k == K:
            value = {frozenset(h): float(T) for h in _subsets(radial)}
            continue
        t = attack_times[k]
        nxt = attack_times[k + 1] if k + 1 < K else T
        current = {}
        for h in _subsets(radial):
            hidden = frozenset(h)
            connected = [l for l in lines if l not in hidden]
            total = 0.0
            for line in connected:
                trip = lethal[k].get(line)
                if trip is not None:
                    total += trip - 1
                    continue
                stayable = [x for x in hidden | ({line} if line in radial else set())
                            if can_stay_out(x, t, nxt)]
                total += max(value[frozenset(c)] for c in _subsets(stayable))
            current[hidden] = total / len(connected)
        value = current
    return value[frozenset()]


def _subsets(items):
    items = list(items)
    out = [()]
    for x in items:
        out += [o + (x,) for o in out]
    return out


def attack_windows(schedule: str, attack_duration: int, T: int):
    """(start step, duration) of the attacks of an episode of T steps, from the Rust opponent: the
    steps the environment attacks at (gridsentry.attack_windows), started before the episode ends."""
    import gridsentry

    return [(t, d) for t, d in gridsentry.attack_windows(schedule, T, attack_duration) if t < T]


def bounds(runs, cases, s, margin, v_max, windows):
    """Per run, its bounds under the attacks `windows` ((start step, duration), `attack_windows`
    of the longest run) that start before the run ends."""
    per_episode = []
    lines = list(cases)
    for run in runs:
        T = run["length"]
        v_feed = {(c["line"], c["sub"]): feed_voltage(run, c, v_max, margin)
                  for cs in cases.values() for c in cs}

        def trip_of(name, start, end):
            steps = [forced_trip_step(run, c, v_feed[(c["line"], c["sub"])], s["thermal_limit"][c["line"]],
                                      start, end) for c in cases[name]]
            steps = [x for x in steps if x is not None]
            return min(steps) if steps else None

        def can_stay_out(name, start, end):
            if not cases[name]:
                return None  # not a radial case: nothing to hide from (never lethal)
            if start is None:
                return True
            return trip_of(name, start, end) is None

        in_run = [(t, d) for t, d in windows if t < T]
        attack_times = [t for t, _ in in_run]
        # per attack time: {line: trip step} of the lethal attacks (the line out for d steps)
        lethal = [{n: x for n in lines if (x := trip_of(n, t, t + d)) is not None} for t, d in in_run]
        # learned: an attacker that never hits a lethal line early keeps it connected, and ends the
        # episode at the first lethal attack (grid2op's survived steps exclude the game-over step)
        learned, first = T, None
        for t, trips in zip(attack_times, lethal):
            if trips:
                learned = min(trips.values()) - 1
                first = {"attack_step": t, "lines": sorted(trips, key=trips.get)}
                break
        expected = random_bound(T, attack_times, lines, lethal, can_stay_out)
        per_episode.append({"id": run["id"], "chronic": run["chronic"], "learned_bound": learned,
                            "random_bound": expected, "first_lethal": first,
                            "lethal_attack_times": sum(1 for x in lethal if x)})
    return per_episode


def reconnects(action: dict, line: int, s: dict) -> bool:
    """Whether a table action (grid2op dict) reconnects `line`: what an attack on it forbids. A
    set_line_status to 1, or a bus split at a substation that holds one of its ends: a unitary
    set_bus sets every element of the substation, and setting the bus of a disconnected line's end
    reconnects the line (a wider table has such splits at substations 9 and 10, whose lines
    include 9_10_12)."""
    if any(int(x[0]) == line and int(x[1]) == 1 for x in action.get("set_line_status", [])):
        return True
    ends = (s["line_or"][line], s["line_ex"][line])
    return any(int(sub) in ends for sub, _ in action.get("set_bus", {}).get("substations_id", []))


def env_config(dataset, table, **more):
    """The bindings' Env configuration: the dataset, and `table` (an action-table JSON file) in
    place of the agents' default table when given."""
    cfg = {"dataset": dataset, **more}
    if table:
        cfg["action_table"] = str(table)
    return cfg


def verify(dataset, report, s, radial, n_events, margin_key, table=None):
    """Replay the first n_events lethal attacks of the bound with the given margin in the Rust environment: the
    attacked line cut at the attack step, then every action of the agents' action table (except
    reconnecting the attacked line, which the attack forbids) at the next step, do-nothing after.
    Each replay starts one step before the attack from the chronic's row with the reference
    topology and no overflow history. Every one must end in a game over no later than the
    predicted trip step."""
    import gridsentry

    env = gridsentry.Env(env_config(dataset, table, episodes="test", episode_length=864))
    n_actions = env.n_actions
    events = []
    for e in report["margins"][margin_key]["per_episode"]:
        if e["first_lethal"]:
            events.append((e["id"], e["first_lethal"]["attack_step"], e["first_lethal"]["lines"][0],
                           e["learned_bound"] + 1))
    events = events[:n_events]
    chronic = {e["id"]: e["chronic_name"] for e in env.episodes}
    start = {e["id"]: e["start"] for e in env.episodes}
    lethal_line = {name: cs[0]["line"] for name, cs in radial.items() if cs}
    feeds_origin = {c["line"]: c["feed_is_origin"] for cs in radial.values() for c in cs}
    results = []
    for ep_id, t, line, trip in events:
        L = s["name_line"].index(line)
        M = lethal_line[line]
        survivors = []
        tried = 0
        feed_kv = []  # |V| at the lethal line's feeding end after the action, per action
        for a in range(n_actions):
            act = env.table_action(a)
            if reconnects(act, L, s):
                continue
            tried += 1
            # the state one step before the attack, from the chronic with the reference topology
            # and no overflow history (the agent's most favourable start)
            env.reset(chronic=chronic[ep_id], start=start[ep_id] + t - 1)
            load_p_before = env.raw_observation()["load_p"].tolist()
            _, _, done, info = env.step({"set_line_status": [[L, -1]]})  # the attack (step t)
            step = t
            if not done:
                _, _, done, info = env.step(a)
                step += 1
                if not done:
                    raw = env.raw_observation()
                    if feeds_origin[M]:  # else a generator set-point bounds it (check_feed_measured)
                        feed_kv.append(float(raw["v_or"][M]))
            while not done and step < trip:
                _, _, done, info = env.step(0)
                step += 1
            if not (done and info.get("game_over")):
                survivors.append(a)
        results.append({"episode": ep_id, "chronic": chronic[ep_id], "start": start[ep_id],
                        "attack_step": t, "line": line, "predicted_trip_step": trip,
                        "load_p_before": load_p_before,
                        "actions_tried": tried, "actions_surviving": survivors,
                        "max_feed_kv_after_action": float(np.nanmax(feed_kv)) if feed_kv else None})
    return results


def pair_search(dataset, events, s, radial, n_events, table=None):
    """Two-action sequences at the first n_events verified attacks: every table action a one step
    before the attack (unaware of it), the cut, then every table action b at the next step
    (reconnecting the attacked line excluded): the highest voltage at the lethal line's feeding
    end after b, and the pairs that survive to the predicted trip step."""
    import gridsentry

    env = gridsentry.Env(env_config(dataset, table, episodes="test", episode_length=864))
    chronic = {e["id"]: e["chronic_name"] for e in env.episodes}
    start = {e["id"]: e["start"] for e in env.episodes}
    lethal_line = {name: cs[0]["line"] for name, cs in radial.items() if cs}
    feeds_origin = {c["line"]: c["feed_is_origin"] for cs in radial.values() for c in cs}
    out = []
    for ev in events[:n_events]:
        L, M = s["name_line"].index(ev["line"]), lethal_line[ev["line"]]
        t, trip = ev["attack_step"], ev["predicted_trip_step"]
        acts = [a for a in range(env.n_actions)
                if not reconnects(env.table_action(a), L, s)]
        v_max, survivors, pairs = 0.0, [], 0
        for a in acts:
            for b in acts:
                env.reset(chronic=chronic[ev["episode"]], start=start[ev["episode"]] + t - 2)
                _, _, done, info = env.step(a)
                if done:
                    break  # a alone ends the game: no b to try
                _, _, done, info = env.step({"set_line_status": [[L, -1]]})
                step = t
                if not done:
                    _, _, done, info = env.step(b)
                    step += 1
                    if not done:
                        if feeds_origin[M]:
                            v_max = max(v_max, float(env.raw_observation()["v_or"][M]))
                while not done and step < trip:
                    _, _, done, info = env.step(0)
                    step += 1
                pairs += 1
                if not (done and info.get("game_over")):
                    survivors.append([a, b])
        out.append({"episode": ev["episode"], "attack_step": t, "line": ev["line"], "pairs": pairs,
                    "pairs_surviving": survivors, "max_feed_kv_after_two_actions": v_max})
    return out


def verify_in_grid2op(dataset, events, s, radial, n_events, table=None):
    """The same replays as `verify`, inside grid2op + LightSimBackend (the reference engine):
    reset at the chronic's row one step before the attack, the attacked line cut, each table
    action, do-nothing up to the predicted trip step."""
    warnings.filterwarnings("ignore")
    import grid2op
    import gridsentry
    from lightsim2grid import LightSimBackend

    sys.path.insert(0, str(REPO / "tools"))
    from grid2op_agent import as_grid2op

    table = gridsentry.Env(env_config(dataset, table))
    env = grid2op.make(dataset, backend=LightSimBackend())
    names = [Path(p).name for p in env.chronics_handler.real_data.subpaths]
    dn = env.action_space({})
    out = []
    for ev in events[:n_events]:
        L = s["name_line"].index(ev["line"])
        cut = env.action_space({"set_line_status": [(L, -1)]})
        idx = names.index(ev["chronic"])
        # controls: the row is the one gridsentry reads (same loads), and without the cut the
        # grid survives to the trip step, so the game overs below come from the attack
        obs = env.reset(seed=0, options={"time serie id": idx, "init ts": ev["start"] + ev["attack_step"] - 1})
        same_loads = bool(np.allclose(obs.load_p, ev["load_p_before"], rtol=0, atol=1e-3))
        done, step = False, ev["attack_step"] - 1
        while not done and step < ev["predicted_trip_step"]:
            _, _, done, _ = env.step(dn)
            step += 1
        control_survives = not done
        survivors, tried, radial_tripped = [], 0, None
        M = min(radial[ev["line"]], key=lambda c: bool(c["feed_gens"]))["line"]  # the load-fed case first
        for a in range(table.n_actions):
            act = table.table_action(a)
            if reconnects(act, L, s):
                continue
            tried += 1
            env.reset(seed=0, options={"time serie id": idx, "init ts": ev["start"] + ev["attack_step"] - 1})
            _, _, done, info = env.step(cut)
            step = ev["attack_step"]
            if not done:
                _, _, done, info = env.step(env.action_space(as_grid2op(act)))
                step += 1
            while not done and step < ev["predicted_trip_step"]:
                _, _, done, info = env.step(dn)
                step += 1
            if not (done and info.get("exception")):
                survivors.append(a)
            if a == 0:  # do-nothing after the cut: the game must end by the radial line's trip
                radial_tripped = bool(done and int(info["disc_lines"][M]) >= 0)
        out.append({"episode": ev["episode"], "attack_step": ev["attack_step"], "line": ev["line"],
                    "predicted_trip_step": ev["predicted_trip_step"], "actions_tried": tried,
                    "actions_surviving": survivors, "control_same_loads": same_loads,
                    "control_survives_without_attack": control_survives,
                    "do_nothing_ends_by_radial_trip": radial_tripped})
    env.close()
    return out


def compute(dataset: str, episodes: int = 30, margins=(0.0, 0.05, 0.10), attack_lines=None,
            verify_events: int = 0, verify_grid2op_events: int = 0, target: float = 600.0,
            pair_events: int = 0, action_table=None, schedule: str = "paper",
            attack_duration: int = DEFAULT_ATTACK_DURATION) -> dict:
    """The bounds (and the verification replays) as one JSON-able report."""
    import gridsentry

    attack_lines = list(attack_lines or gridsentry.DEFAULT_ATTACK_LINES)
    check_dataset(dataset)
    s = grid_structure(dataset)
    unknown = [n for n in attack_lines if n not in s["name_line"]]
    if unknown:
        raise SystemExit(f"--attack-lines: no line named {', '.join(unknown)} in {dataset} "
                         f"(lines: {', '.join(s['name_line'])})")
    cases = radial_cases(s, attack_lines)
    check_line_model(dataset, s, cases)
    check_feed_measured(s, cases)
    runs = do_nothing_runs(dataset, episodes)
    windows = attack_windows(schedule, attack_duration, max(r["length"] for r in runs))
    v_max = {c["line"]: float(max(np.nanmax(r["v_or"][:, c["line"]]) for r in runs))
             for cs in cases.values() for c in cs}
    report = {"dataset": dataset, "episodes": len(runs), "attack_lines": attack_lines,
              "schedule": {"name": schedule, "attack_duration": attack_duration,
                           "attack_starts": [t for t, _ in windows]},
              "action_table": str(action_table) if action_table else "the agents' default",
              "radial_cases": {k: [{"sub": c["sub"], "line": s["name_line"][c["line"]], "feed_sub": c["feed"],
                                    "feed_voltage": "generator set-point" if c["feed_gens"]
                                    else f"do-nothing max {v_max[c['line']]:.3f} kV x (1 + margin)",
                                    "thermal_limit_a": s["thermal_limit"][c["line"]]} for c in v]
                               for k, v in cases.items()},
              "margins": {}}
    for m in margins:
        per = bounds(runs, cases, s, float(m), v_max, windows)
        report["margins"][str(float(m))] = {
            "learned_bound_mean": statistics.fmean(e["learned_bound"] for e in per),
            "random_bound_mean": statistics.fmean(e["random_bound"] for e in per),
            "episodes_with_a_lethal_attack": sum(1 for e in per if e["first_lethal"]),
            "per_episode": per}
    # the voltage margin that would be needed for each bound to reach `target` steps
    report["margin_to_reach"] = {"target": target}
    for which in ("random_bound", "learned_bound"):
        lo, hi = 0.0, 1.0
        mean = lambda m: statistics.fmean(  # noqa: E731
            e[which] for e in bounds(runs, cases, s, m, v_max, windows))
        if mean(hi) < target:
            report["margin_to_reach"][which] = None
            continue
        for _ in range(20):
            mid = (lo + hi) / 2
            lo, hi = (mid, hi) if mean(mid) < target else (lo, mid)
        report["margin_to_reach"][which] = hi
    if verify_events:
        key = str(float(max(margins)))
        report["verification"] = {"margin": key, "events": verify(dataset, report, s, cases, verify_events, key,
                                                                   action_table)}
        if pair_events:
            report["verification"]["pairs"] = pair_search(dataset, report["verification"]["events"], s, cases,
                                                          pair_events, action_table)
        if verify_grid2op_events:
            report["verification"]["grid2op"] = verify_in_grid2op(
                dataset, report["verification"]["events"], s, cases, verify_grid2op_events, action_table)
    return report


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--dataset", default="data/rte_case14_realistic")
    ap.add_argument("--episodes", type=int, default=30)
    ap.add_argument("--margins", default="0,0.05,0.10")
    ap.add_argument("--attack-lines", default="")
    ap.add_argument("--out", default="runs/attack_bound",
                    help="folder for attack_bound.json (default git-ignored; relative to the repository)")
    ap.add_argument("--force", action="store_true",
                    help="allow replacing a file git tracks (the committed docs/results/generated/attack_bound*.json)")
    ap.add_argument("--verify", type=int, default=0, help="replay this many lethal attacks with every table action")
    ap.add_argument("--verify-grid2op", type=int, default=0,
                    help="replay this many of the verified attacks inside grid2op + LightSimBackend too")
    ap.add_argument("--pairs", type=int, default=0,
                    help="search every two-action sequence (one before the attack, one after) at this many of them")
    ap.add_argument("--action-table", default=None,
                    help="an action-table JSON file the replays (--verify, --pairs, --verify-grid2op) try "
                         "instead of the agents' default table (e.g. data/tables/rte_case14_realistic.planner.json)")
    ap.add_argument("--target", type=float, default=600.0, help="report the voltage margin each bound needs to reach this")
    ap.add_argument("--schedule", default="paper", choices=("paper", "grid2op"),
                    help="the attack schedule, as `gridsentry eval --schedule` runs it")
    ap.add_argument("--attack-duration", type=int, default=DEFAULT_ATTACK_DURATION,
                    help="steps an attacked line stays out (eval's sim.attack_duration; default %(default)s)")
    a = ap.parse_args()
    if a.attack_duration < 1:
        ap.error("--attack-duration: must be at least 1")
    name = "attack_bound.json" if a.schedule == "paper" else f"attack_bound_{a.schedule}.json"
    report_path = REPO / a.out / name
    outputs.check_writable([report_path], a.force)
    report = compute(a.dataset, a.episodes, [float(x) for x in a.margins.split(",")],
                     a.attack_lines.split(",") if a.attack_lines else None, a.verify, a.verify_grid2op,
                     a.target, a.pairs, a.action_table, a.schedule, a.attack_duration)
    report_path.parent.mkdir(parents=True, exist_ok=True)
    report_path.write_text(json.dumps(report, indent=1) + "\n")
    print(f"report: {outputs.repo_path(report_path)}")
    n = report["episodes"]
    print(f"{a.dataset}: {n} test episodes, attack lines {', '.join(report['attack_lines'])}, "
          f"{a.schedule} schedule, {a.attack_duration} steps out, attacks starting at steps "
          f"{', '.join(map(str, report['schedule']['attack_starts'][:6]))}"
          f"{', ...' if len(report['schedule']['attack_starts']) > 6 else ''}")
    for k, v in report["radial_cases"].items():
        for c in v:
            print(f"  attack on {k}: substation {c['sub']} hangs on {c['line']} (limit "
                  f"{c['thermal_limit_a']:.1f} A) fed from substation {c['feed_sub']}, "
                  f"voltage bound: {c['feed_voltage']}")
    print("| V margin (load-substation feeds) | episodes with a lethal attack | learned-attack bound "
          "(mean steps) | random-attack bound (mean expected steps) |")
    print("|---:|---:|---:|---:|")
    for m, r in report["margins"].items():
        print(f"| +{float(m) * 100:.0f} % | {r['episodes_with_a_lethal_attack']}/{n} | "
              f"{r['learned_bound_mean']:.1f} | {r['random_bound_mean']:.1f} |")
    r = report["margin_to_reach"]
    print(f"voltage margin at which the bound reaches {r['target']:.0f} steps: random "
          f"{'never (< +100 %)' if r['random_bound'] is None else format(r['random_bound'] * 100, '.1f') + ' %'}, learned "
          f"{'never (< +100 %)' if r['learned_bound'] is None else format(r['learned_bound'] * 100, '.1f') + ' %'}")
    for v in report.get("verification", {}).get("events", []):
        print(f"verify (+{float(report['verification']['margin']) * 100:.0f} %) episode {v['episode']}: {v['line']} cut at step {v['attack_step']}, predicted trip "
              f"step {v['predicted_trip_step']}: {len(v['actions_surviving'])} of {v['actions_tried']} "
              f"table actions survive it {v['actions_surviving'] or ''}; highest feed voltage after an "
              f"action: {'-' if v['max_feed_kv_after_action'] is None else format(v['max_feed_kv_after_action'], '.2f')} kV")
    for v in report.get("verification", {}).get("pairs", []):
        print(f"pairs: episode {v['episode']}, {v['line']} cut at step {v['attack_step']}: {len(v['pairs_surviving'])} "
              f"of {v['pairs']} two-action sequences survive to the predicted trip step; highest feed voltage "
              f"{v['max_feed_kv_after_two_actions']:.2f} kV")
    for v in report.get("verification", {}).get("grid2op", []):
        print(f"verify in grid2op: episode {v['episode']}, {v['line']} cut at step {v['attack_step']}: "
              f"{len(v['actions_surviving'])} of {v['actions_tried']} table actions survive to step "
              f"{v['predicted_trip_step']} {v['actions_surviving'] or ''} (controls: same loads "
              f"{v['control_same_loads']}, survives without the attack {v['control_survives_without_attack']}, "
              f"do-nothing ends by the radial line's trip {v['do_nothing_ends_by_radial_trip']})")


if __name__ == "__main__":
    main()
