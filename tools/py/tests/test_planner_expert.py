"""`Env.expert_action()` with the `expert` config is the action `gridsentry eval --agent MODEL --guard
--config CONFIG` applies: acting with it through whole episodes (DAgger's beta = 1) applies, step for
step, the table indices that the CLI's run of the same episodes reports (`episodes[].actions`, the
daemon's decisions through the telemetry path), and ends at the same step, under the random and the
learned attack (whose attacks, drawn from the same seeds, are compared too). Reference: the CLI's
JSON, a separate process. The default model is a GTrXL: its ring must see every step, also the
steps the caller does not ask about, and start empty with each episode."""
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
GUARD_ONLY = "config/gridsentry.toml"  # the guard without the planner
LENGTH, EPISODES = 288, 2
needs_cli = pytest.mark.skipif(not CLI.exists(), reason="needs target/release/gridsentry (cargo build --release)")


def cli_episodes(adversary: str, config: str) -> list[dict]:
    out = subprocess.run([str(CLI), "eval", "--agent", MODEL, "--guard", "--config", config, "--adversary", adversary,
                          "--dataset", str(DATASET), "--split", "test", "--episodes", str(EPISODES), "--seed", "0",
                          "--length", str(LENGTH), "--json", "--quiet"],
                         capture_output=True, text=True, check=True, cwd=ROOT, timeout=600)
    return json.loads(out.stdout)["episodes"]


def expert_env(adversary: str, config: str) -> gridsentry.Env:
    return gridsentry.Env({"dataset": str(DATASET), "episodes": "test", "episode_length": LENGTH,
                           "adversary": adversary, "expert": {"model": MODEL, "config": config}})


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


def test_the_ring_sees_every_step():
    """Labels asked on every third step only equal those of an env asked on every step, under the
    same actions (the label's own or doing nothing): the env steps the daemon on the steps nobody
    asked about. A second episode on the same env gives the labels of a fresh env (reset clears
    the ring)."""
    def run(env, ask_every: int, episode: int) -> list[int]:
        env.reset(episode=episode, seed=episode)
        labels = []
        while not env.done:
            if env.current_step % 3 == 0:
                labels.append(env.expert_action())
                env.step(labels[-1])
            else:
                if ask_every == 1:
                    env.expert_action()
                env.step(0)
        return labels

    every = expert_env("random", PLANNER)
    ids = [e["id"] for e in every.episodes[:3]]
    full = [run(every, 1, i) for i in ids]
    sparse = expert_env("random", PLANNER)
    # (the model's argmax depends little on its history: with the env stepping the daemon only
    # when asked, one label of the third episode differs)
    assert [run(sparse, 3, i) for i in ids] == full
    fresh = expert_env("random", PLANNER)
    assert run(fresh, 3, ids[2]) == full[2]


def test_vec_env_expert_actions_are_each_envs():
    cfg = {"dataset": str(DATASET), "episodes": "train", "episode_length": LENGTH, "adversary": "random",
           "expert": {"model": MODEL, "config": PLANNER}}
    venv = gridsentry.VecEnv(cfg, n=2, seed=3)
    venv.reset()
    labels = []
    for _ in range(40):
        a = venv.expert_actions()
        assert a.dtype == np.int64 and a.shape == (2,)
        labels.append(a.copy())
        venv.step(a)
    assert any(int(x.max()) > 0 for x in labels)
    with pytest.raises(ValueError, match="needs the \"expert\" config"):
        gridsentry.VecEnv({"dataset": str(DATASET)}, n=1).expert_actions()


def test_expert_config_errors_name_the_key():
    base = {"dataset": str(DATASET)}
    with pytest.raises(ValueError, match="expert"):
        gridsentry.Env({**base, "expert": {"model": MODEL, "brain": "x"}})
    with pytest.raises(ValueError, match=r"expert.*config"):
        gridsentry.Env({**base, "expert": {"model": MODEL, "config": "/nonexistent.toml"}})
    with pytest.raises(ValueError, match=r"expert.*model"):
        gridsentry.Env({**base, "expert": {"model": "/nonexistent.onnx", "config": PLANNER}})
