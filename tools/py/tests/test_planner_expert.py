"""`Env.expert_action()` with the `expert` config is the action `gridsentry eval --agent MODEL --guard
--config CONFIG` applies: acting with it through whole episodes (DAgger's beta = 1) applies, step for
step, the table indices that the CLI's run of the same episodes reports (`episodes[].actions`, the
daemon's decisions through the telemetry path), and ends at the same step, under the random and the
learned attack (whose attacks, drawn from the same seeds, are compared too). `VecEnv.expert_actions()`
(the labels of tools/train/distill_gtrxl.py) is held to the same reference, episode by episode
through the auto-resets. Reference: the CLI's JSON, a separate process. The default model is a
GTrXL: its ring must see every step, also the steps the caller does not ask about, and start empty
with each episode. The planner and the guard without it are named by their files
(config/planner.toml, config/guard.toml), never by the default config."""
import json
import pathlib
import subprocess

import numpy as np
import pytest

import gridsentry
from test_expert_action import play_expert

ROOT = pathlib.Path(__file__).resolve().parents[3]
CLI = ROOT / "target/release/gridsentry"
DATASET = ROOT / "data/rte_case14_realistic"
MODEL = "models/adv_tppo_small.int8.onnx"
PLANNER = "config/planner.toml"
GUARD_ONLY = "config/guard.toml"  # the guard without the planner
LENGTH, EPISODES = 288, 2
needs_cli = pytest.mark.skipif(not CLI.exists(), reason="needs target/release/gridsentry (cargo build --release)")


def cli_episodes(adversary: str, config: str, *, guard: bool = True, episodes: int = EPISODES,
                 seed: int = 0) -> list[dict]:
    """The rows of `gridsentry eval` over the first `episodes` test episodes (episode id's seed:
    `seed` + id, modulo 2^64)."""
    out = subprocess.run([str(CLI), "eval", "--agent", MODEL, *(["--guard"] if guard else []), "--config", config,
                          "--adversary", adversary, "--dataset", str(DATASET), "--split", "test",
                          "--episodes", str(episodes), "--seed", str(seed), "--length", str(LENGTH), "--json",
                          "--quiet"],
                         capture_output=True, text=True, check=True, cwd=ROOT, timeout=600)
    return json.loads(out.stdout)["episodes"]


def expert_env(adversary: str, config: str, guard: bool = True) -> gridsentry.Env:
    return gridsentry.Env({"dataset": str(DATASET), "episodes": "test", "episode_length": LENGTH,
                           "adversary": adversary, "expert": {"model": MODEL, "config": config, "guard": guard}})


def expert_episodes(adversary: str, config: str) -> list[dict]:
    """The expert acts (beta = 1) on the CLI's first EPISODES test episodes, seed id (eval's --seed 0)."""
    env = expert_env(adversary, config)
    rows = []
    for ep in env.episodes[:EPISODES]:
        actions, attacks, steps = play_expert(env, ep["id"], ep["id"])
        rows.append({"id": ep["id"], "actions": actions, "attack_log": attacks, "steps": steps})
    assert env.expert_rejected == 0
    return rows


@needs_cli
@pytest.mark.parametrize("adversary", ["random", "models/adversary_test.onnx"])
def test_planner_expert_is_what_eval_guard_applies(adversary):
    ref = cli_episodes(adversary, PLANNER)
    got = expert_episodes(adversary, PLANNER)
    assert sum(len(e["actions"]) for e in ref) >= 20  # the planner acts often under attack
    for r, g in zip(ref, got, strict=True):
        assert g["id"] == r["id"]
        assert g["actions"] == r["actions"]
        assert g["attack_log"] == r["attack_log"] and r["attack_log"]
        assert g["steps"] == r["steps"]


@needs_cli
def test_the_comparison_tells_configs_apart():
    """The same harness with the guard alone (no planner) is not what eval with the planner
    applies, so the test above can fail."""
    ref = cli_episodes("random", PLANNER)
    assert [e["actions"] for e in expert_episodes("random", GUARD_ONLY)] != [e["actions"] for e in ref]


RING_EPISODES, ASK = 4, 3


@needs_cli
@pytest.mark.parametrize("config", [PLANNER, GUARD_ONLY])
def test_the_ring_sees_every_step(config):
    """The env stepped with the CLI's own decisions and asked for its label on every ASK-th step
    only: each label asked is the CLI's decision on that step, in every one of RING_EPISODES
    episodes played one after the other on one env. A daemon shown only the asked steps finds its
    telemetry discontinuous and decides each of them from an empty GTrXL ring: the model's
    ranking of the guard's candidates changes, and with it some of the labels asked here, with
    the planner and with the guard alone (the unguarded model's argmax moves too little with its
    history to tell)."""
    ref = cli_episodes("random", config, episodes=RING_EPISODES)
    env = expert_env("random", config)
    asked = acting = 0
    for r in ref:
        env.reset(episode=r["id"], seed=r["seed"])
        cli = {step: index for step, index in r["actions"]}
        labels, expected, survived = [], [], 0
        while True:
            step = env.current_step
            if step % ASK == ASK - 1:
                labels.append(env.expert_action())
                expected.append(cli.get(step, 0))
            _, _, done, info = env.step(cli.get(step, 0))
            if done:
                break
            survived += 1
        assert labels == expected, f"episode {r['id']}"
        assert survived + (0 if info["game_over"] else 1) == r["steps"]
        asked += len(labels)
        acting += sum(1 for x in expected if x)
    assert env.expert_rejected == 0
    assert acting >= 10, f"{acting} of the {asked} labels asked are actions"


VEC_ENVS, VEC_SEED = 3, 11


def vec_episodes(config: str) -> list[dict]:
    """A VecEnv of VEC_ENVS envs over chronic 000's test episodes (the split's first, which eval
    reaches in a few episodes), acted with `expert_actions()` until every env has finished an
    episode and one has finished another after its auto-reset: per finished episode, its env and
    rank k there, its id and seed (the VecEnv's `episode_ids` and `episode_seeds` at its start),
    the (step, index) of its actions other than do nothing, the (step, line) of its attacks and
    the steps survived."""
    cfg = {"dataset": str(DATASET), "episodes": "test", "episode_length": LENGTH, "chronics": ["000"],
           "adversary": "random", "expert": {"model": MODEL, "config": config}}
    venv = gridsentry.VecEnv(cfg, n=VEC_ENVS, seed=VEC_SEED)
    lines = gridsentry.Env({"dataset": str(DATASET)}).line_names
    venv.reset()

    finished = [0] * VEC_ENVS

    def start(i: int) -> dict:
        return {"env": i, "k": finished[i], "id": venv.episode_ids[i], "seed": venv.episode_seeds[i],
                "actions": [], "attack_log": [], "t": 0}

    cur = [start(i) for i in range(VEC_ENVS)]
    done: list[dict] = []
    while min(finished) < 1 or max(finished) < 2:
        labels = venv.expert_actions()
        assert labels.dtype == np.int64 and labels.shape == (VEC_ENVS,)
        for c, a in zip(cur, labels):
            if a != 0:
                c["actions"].append([c["t"], int(a)])
        _, _, dones, infos = venv.step(labels)
        for i, (c, info) in enumerate(zip(cur, infos)):
            if info["opponent_attack_started"]:
                c["attack_log"].append([c["t"] + 1, lines[info["opponent_attack_line"]]])
            c["t"] += 1
            if dones[i]:
                assert info["episode_id"] == c["id"]
                done.append({**c, "steps": info["episode_steps"]})
                finished[i] += 1
                cur[i] = start(i)
    assert venv.expert_rejected == [0] * VEC_ENVS
    return done


def eval_row(episode: dict, config: str, ranks: dict[int, int]) -> dict:
    """eval's row of the same episode with the same seed: eval gives episode id the seed
    `--seed` + id, so `--seed` is the VecEnv's seed minus the id."""
    rows = cli_episodes("random", config, episodes=ranks[episode["id"]] + 1,
                        seed=(episode["seed"] - episode["id"]) % 2**64)
    (row,) = [r for r in rows if r["id"] == episode["id"]]
    assert row["seed"] == episode["seed"]
    return row


@needs_cli
def test_vec_env_labels_are_what_eval_guard_applies():
    """Each env of a VecEnv acted by its expert's labels plays, episode by episode, what eval with
    the planner applies to the same episode and seed: the same actions at the same steps, the
    same attacks, the same survival; with the guard alone the labels differ, so this can fail."""
    split = gridsentry.Env({"dataset": str(DATASET), "episodes": "test", "episode_length": LENGTH}).episodes
    ranks = {e["id"]: k for k, e in enumerate(split)}
    got = vec_episodes(PLANNER)
    assert len({(g["id"], g["seed"]) for g in got}) == len(got)
    assert len({g["id"] for g in got}) >= 2  # different scenarios, not only different seeds
    refs = [eval_row(g, PLANNER, ranks) for g in got]
    assert sum(len(r["actions"]) for r in refs) >= 20
    for g, r in zip(got, refs, strict=True):
        assert g["actions"] == r["actions"], f"env {g['env']}, episode {g['id']}"
        assert g["attack_log"] == r["attack_log"] and r["attack_log"]
        assert g["steps"] == r["steps"]
    # The same VecEnv with the guard alone plays the same episodes with the same seeds (env by
    # env: the draws do not depend on the actions), and not what eval with the planner applies.
    ref_of = {(g["env"], g["k"]): r for g, r in zip(got, refs)}
    pairs = [(g, ref_of[g["env"], g["k"]]) for g in vec_episodes(GUARD_ONLY) if (g["env"], g["k"]) in ref_of]
    assert len(pairs) >= VEC_ENVS and all((g["id"], g["seed"]) == (r["id"], r["seed"]) for g, r in pairs)
    assert [g["actions"] for g, _ in pairs] != [r["actions"] for _, r in pairs]


def test_vec_env_expert_actions_need_running_episodes():
    """Before `reset`, `VecEnv.expert_actions()` raises as `Env.expert_action()` does, naming the
    env, and asks no daemon (no do-nothing step is counted); after `reset` it labels."""
    cfg = {"dataset": str(DATASET), "episodes": "train", "episode_length": LENGTH, "adversary": "random",
           "expert": {"model": MODEL, "config": PLANNER}}
    env = gridsentry.Env(cfg)
    with pytest.raises(RuntimeError, match="expert_action: .*call reset"):
        env.expert_action()
    venv = gridsentry.VecEnv(cfg, n=2, seed=3)
    with pytest.raises(RuntimeError, match="expert_actions: env 0: .*call reset"):
        venv.expert_actions()
    assert venv.expert_rejected == [0, 0] and env.expert_rejected == 0
    assert venv.episode_seeds == [None, None]
    venv.reset()
    a = venv.expert_actions()
    assert a.dtype == np.int64 and a.shape == (2,)
    venv.step(a)
    assert venv.expert_rejected == [0, 0]
    with pytest.raises(ValueError, match="needs the \"expert\" config"):
        gridsentry.VecEnv({"dataset": str(DATASET)}, n=1).expert_actions()
    assert gridsentry.VecEnv({"dataset": str(DATASET)}, n=1).expert_rejected is None


def test_expert_config_errors_name_the_key():
    base = {"dataset": str(DATASET)}
    with pytest.raises(ValueError, match="expert"):
        gridsentry.Env({**base, "expert": {"model": MODEL, "brain": "x"}})
    with pytest.raises(ValueError, match=r"expert.*config"):
        gridsentry.Env({**base, "expert": {"model": MODEL, "config": "/nonexistent.toml"}})
    with pytest.raises(ValueError, match=r"expert.*model"):
        gridsentry.Env({**base, "expert": {"model": "/nonexistent.onnx", "config": PLANNER}})
