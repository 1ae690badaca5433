"""What the env fixture scripts share: the value helpers and the action conversion (also used by
make_env_fixtures.py), and for the 36-substation scripts (make_track1_fixtures.py,
make_icaps_fixtures.py) the line format of their fixtures (float32 values as their shortest decimal, the keys of
STEP_KEYS, bzip2-compressed JSON lines), the env they make, the recorder of the opponent's draws,
the episode loop, and the command line (--only, --list, --out).
"""
import argparse
import bz2
import json
import os
import sys
import time
import warnings

import numpy as np

warnings.filterwarnings("ignore")

import grid2op  # noqa: E402
from grid2op.Agent import RecoPowerlineAgent  # noqa: E402
from grid2op.Opponent import get_kwargs_no_opponent  # noqa: E402
from grid2op.Reward import L2RPNReward  # noqa: E402
from lightsim2grid import LightSimBackend  # noqa: E402

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))
SOURCE = f"grid2op {grid2op.__version__} + lightsim2grid 1.2.0"

STEP_KEYS = [
    "step", "action", "reward", "reward_l2rpn", "done", "exception", "is_illegal", "is_ambiguous",
    "failed_redispatching", "rho", "line_status", "topo_vect", "gen_p", "actual_dispatch",
    "target_dispatch", "timestep_overflow", "time_before_cooldown_line", "time_before_cooldown_sub",
    "time_next_maintenance", "duration_next_maintenance", "disc_lines", "opponent_attack_line",
    "opponent_attack_duration", "opponent_budget", "opponent_draws",
]
OBS_KEYS = [
    "rho", "line_status", "topo_vect", "gen_p", "actual_dispatch", "target_dispatch",
    "timestep_overflow", "time_before_cooldown_line", "time_before_cooldown_sub",
    "time_next_maintenance", "duration_next_maintenance",
]


def f32list(a):
    """float32 values as their shortest decimal (exact float32 round trip)."""
    return [float(str(np.float32(x))) for x in np.asarray(a, dtype=np.float32).ravel()]


def ilist(a):
    return [int(x) for x in np.asarray(a).ravel()]


def blist(a):
    return [bool(x) for x in np.asarray(a).ravel()]


def to_g2op(d):
    """JSON action dict -> the dict given to env.action_space (substations_id pairs -> tuples)."""
    out = {}
    for k, v in d.items():
        if k in ("set_bus", "change_bus") and isinstance(v, dict) and "substations_id" in v:
            v = dict(v)
            v["substations_id"] = [(int(s), list(t)) for s, t in v["substations_id"]]
        out[k] = v
    return out


class DrawRecorder:
    """Stands in for the opponent's numpy RandomState: forwards every draw, records what it gave."""

    def __init__(self, prng):
        self.prng = prng
        self.log = []

    def randint(self, *args, **kwargs):
        v = self.prng.randint(*args, **kwargs)
        self.log.append(["delay", int(v)])
        return v

    def choice(self, a, *args, **kwargs):
        v = self.prng.choice(a, *args, **kwargs)
        line = np.nonzero(np.asarray(v.line_set_status))[0]
        assert len(line) == 1, line
        self.log.append(["line", int(line[0])])
        return v

    def __getattr__(self, name):
        return getattr(self.prng, name)


def make_env(data, opponent):
    """`grid2op.make(data, backend=LightSimBackend(), other_rewards={"l2rpn": L2RPNReward}[,
    **get_kwargs_no_opponent()])`: the dataset's own parameters, reward and opponent (or none)."""
    kw = dict(backend=LightSimBackend(), other_rewards={"l2rpn": L2RPNReward})
    if not opponent:
        kw.update(get_kwargs_no_opponent())
    return grid2op.make(data, **kw)


def obs_fields(obs):
    return {
        "rho": f32list(obs.rho),
        "line_status": blist(obs.line_status),
        "topo_vect": ilist(obs.topo_vect),
        "gen_p": f32list(obs.gen_p),
        "actual_dispatch": f32list(obs.actual_dispatch),
        "target_dispatch": f32list(obs.target_dispatch),
        "timestep_overflow": ilist(obs.timestep_overflow),
        "time_before_cooldown_line": ilist(obs.time_before_cooldown_line),
        "time_before_cooldown_sub": ilist(obs.time_before_cooldown_sub),
        "time_next_maintenance": ilist(obs.time_next_maintenance),
        "duration_next_maintenance": ilist(obs.duration_next_maintenance),
    }


def budget_of(env):
    return float(env._oppSpace.budget) if env._oppSpace is not None else None


def reset_line(obs, env, draws):
    rec = {
        "step": int(obs.current_step), "action": None, "reward": None, "reward_l2rpn": None,
        "done": False, "exception": [], "is_illegal": False, "is_ambiguous": False,
        "failed_redispatching": False,
    }
    rec.update(obs_fields(obs))
    rec.update({"disc_lines": None, "opponent_attack_line": [], "opponent_attack_duration": 0,
                "opponent_budget": budget_of(env), "opponent_draws": draws})
    return {k: rec[k] for k in STEP_KEYS}


def step_record(t, action_dict, reward, done, info):
    """A step's outcome fields (rewards as float32) and whether it ended the game (done with an
    exception)."""
    exc = [str(e) for e in info["exception"]]
    rec = {
        "step": t, "action": action_dict, "reward": float(np.float32(reward)),
        "reward_l2rpn": float(np.float32(info["rewards"]["l2rpn"])), "done": bool(done),
        "exception": exc, "is_illegal": bool(info["is_illegal"]),
        "is_ambiguous": bool(info["is_ambiguous"]),
        "failed_redispatching": bool(info["failed_redispatching"]),
    }
    return rec, bool(done) and len(exc) > 0


def step_line(t, action_dict, obs, reward, done, info, env, draws):
    assert int(obs.current_step) == t, (obs.current_step, t)
    att = info.get("opponent_attack_line")
    rec, game_over = step_record(t, action_dict, reward, done, info)
    if game_over:
        rec.update({k: None for k in OBS_KEYS})
    else:
        rec.update(obs_fields(obs))
    rec.update({
        "disc_lines": ilist(info["disc_lines"]),
        "opponent_attack_line": [] if att is None else ilist(np.nonzero(np.asarray(att))[0]),
        "opponent_attack_duration": int(info.get("opponent_attack_duration") or 0),
        "opponent_budget": budget_of(env),
        "opponent_draws": draws,
    })
    return {k: rec[k] for k in STEP_KEYS}, game_over


def reco_dict(act):
    ls = np.asarray(act.line_set_status)
    ids = np.nonzero(ls)[0]
    if len(ids) == 0:
        return {}
    assert len(ids) == 1 and ls[ids[0]] == 1, ls
    return {"set_line_status": [[int(ids[0]), 1]]}


def header(name, dataset, env, chronic_index, seed, agent, notes):
    """The header of a fixture without its opponent (`opponent` None; `survived` and `steps` are
    set once the episode is played)."""
    return {
        "fixture": name, "dataset": dataset,
        "chronic": os.path.basename(str(env.chronics_handler.get_id())),
        "chronic_index": chronic_index, "max_step": None, "seed": seed, "agent": agent,
        "source": SOURCE, "survived": None, "steps": None, "notes": notes,
        "parameters": env.parameters.to_dict(),
        "name_line": [str(n) for n in env.name_line],
        "name_gen": [str(n) for n in env.name_gen],
        "name_load": [str(n) for n in env.name_load],
        "opponent": None,
    }


def play(env, obs, agent, script=None, recorder=None, n_steps=None):
    """One episode from the reset observation `obs`: do-nothing, grid2op's RecoPowerlineAgent
    ("reconnect") or `script` ({step: action dict}); stops at the end, a game over or after
    `n_steps`. Returns the step lines and the last step survived."""
    agent_obj = RecoPowerlineAgent(env.action_space) if agent == "reconnect" else None
    lines = []
    survived, reward, done, t = 0, 0.0, False, 0
    while not done:
        t += 1
        if n_steps is not None and t > n_steps:
            break
        if agent_obj is not None:
            ad = reco_dict(agent_obj.act(obs, reward, done))
        else:
            ad = (script or {}).get(t, {})
        act = env.action_space(to_g2op(ad))
        if recorder is not None:
            recorder.log = []
        obs, reward, done, info = env.step(act)
        draws = list(recorder.log) if recorder is not None else None
        rec, game_over = step_line(t, ad, obs, reward, done, info, env, draws)
        lines.append(rec)
        if not game_over:
            survived = t
    return lines, survived


def opponent_header(env, opponent_class):
    """The header's opponent fields every opponent class has: its budget and attack timings as
    grid2op set them, the attackable lines by name and id."""
    kw = env._kwargs_opponent
    return {
        "opponent_class": opponent_class,
        "opponent_budget_class": env._opponent_budget_class.__name__,
        "opponent_attack_cooldown": int(env._opponent_attack_cooldown),
        "opponent_attack_duration": int(env._opponent_attack_duration),
        "opponent_budget_per_ts": float(env._opponent_budget_per_ts),
        "opponent_init_budget": float(env._opponent_init_budget),
        "lines_attacked": list(kw["lines_attacked"]),
        "lines_attacked_ids": [int(np.nonzero(env.name_line == n)[0][0]) for n in kw["lines_attacked"]],
    }


def record_draws(env):
    """Records the opponent's draws from its RNG (`DrawRecorder` in place of its `space_prng`)."""
    recorder = DrawRecorder(env._opponent.space_prng)
    env._opponent.space_prng = recorder
    return recorder


def play_and_write(out, name, env, obs, header, agent, script=None, recorder=None, n_steps=None, opponent=False):
    """The reset line, then the episode from the reset observation `obs` (`play`); the header's
    `survived` and `steps` filled in, the fixture written to `out` and the env closed. Returns the
    header and the lines."""
    lines = [reset_line(obs, env, [] if opponent else None)]
    steps, survived = play(env, obs, agent, script, recorder, n_steps)
    lines += steps
    header["survived"] = survived
    header["steps"] = len(lines) - 1
    write_fixture(out, name, header, lines)
    env.close()
    return header, lines


def write_fixture(out, name, header, lines):
    """out/name.jsonl.bz2: the header line, then one line per step (bzip2 level 9)."""
    os.makedirs(out, exist_ok=True)
    path = os.path.join(out, name + ".jsonl.bz2")
    text = json.dumps(header) + "\n" + "".join(json.dumps(r) + "\n" for r in lines)
    with open(path, "wb") as fh:
        fh.write(bz2.compress(text.encode(), compresslevel=9))
    return path


def summary(header, lines):
    att = []
    prev = []
    for r in lines[1:]:
        line = r.get("opponent_attack_line")  # absent from the fixtures of a grid without opponent
        if line and line != prev:
            att.append(f"t{r['step']}:{line}")
        prev = line
    flags = []
    for key in ("is_illegal", "is_ambiguous", "failed_redispatching"):
        ts = [r["step"] for r in lines[1:] if r[key]]
        if ts:
            flags.append(f"{key}@{ts}")
    if att:
        flags.append("attacks " + " ".join(att))
    if lines[-1]["exception"]:
        flags.append("game over: " + lines[-1]["exception"][0][:60])
    return (f"{header['fixture']}: steps={header['steps']} survived={header['survived']} "
            f"sum_reward={sum(r['reward'] for r in lines[1:]):.4f} " + "; ".join(flags))


def main(doc, names, default_out, generate):
    """The command line: --list, --only NAME..., --out DIR (default `default_out`). `generate(name,
    out)` writes one fixture and returns the line to print."""
    ap = argparse.ArgumentParser(description=doc.split("\n")[0])
    ap.add_argument("--only", nargs="+", metavar="NAME")
    ap.add_argument("--list", action="store_true")
    ap.add_argument("--out", default=default_out, help="output folder (default: the committed one)")
    args = ap.parse_args()
    if args.list:
        print("\n".join(names))
        return 0
    wanted = args.only or names
    bad = [n for n in wanted if n not in names]
    if bad:
        print(f"unknown fixture(s): {bad}; known: {names}", file=sys.stderr)
        return 2
    for n in wanted:
        t0 = time.time()
        line = generate(n, args.out)
        print(line + f" [{time.time() - t0:.1f}s]", flush=True)
    return 0
