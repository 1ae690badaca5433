"""The adaptive attacker's game: `gridsentry.AdversaryEnv` with `protagonist_guard` plays the
daemon's guarded decisions (`node::protagonist`), so an adversary trained in it attacks what
`gridsentry eval --guard` evaluates. Held against the CLI: the shipped learned adversary
(models/adversary_test.onnx, run here by onnxruntime, attacking its best-scored connected line at
each decision) gives in the AdversaryEnv the same steps survived, episode by episode, as `gridsentry
eval --guard --adversary models/adversary_test.onnx` reports; without the guard the same
harness reproduces `eval` without it, and the two protagonists differ (the guard survives longer on
one episode at least, else the test could not tell them apart). A snapshot the daemon rejects
(a generator voltage past its plausibility bound, 1.5 pu) counts in `protagonist_rejected`."""
import json
import pathlib
import shutil
import subprocess

import numpy as np
import onnx
import onnxruntime as ort
import pandas as pd
import pytest

import gridsentry

ROOT = pathlib.Path(__file__).resolve().parents[2]
BIN = ROOT / "target/release/gridsentry"
DATASET = ROOT / "data/rte_case14_realistic"
PROTAGONIST = ROOT / "models/adv_tppo_small.int8.onnx"
ADVERSARY = ROOT / "models/adversary_test.onnx"
CONFIG = ROOT / "config/guard.toml"  # any options bounded by simulations alone: both sides read the same file
PLANNER = ROOT / "config/planner.toml"
EPISODES = 2


def attack_lines(model: pathlib.Path) -> list[str]:
    meta = {p.key: p.value for p in onnx.load(str(model)).metadata_props}
    return meta["gridsentry.attack_lines"].split(",")


def cli_steps(guard: bool, config: pathlib.Path = CONFIG) -> list[int]:
    cmd = [str(BIN), "eval", "--agent", str(PROTAGONIST), "--adversary", str(ADVERSARY), "--dataset", str(DATASET),
           "--split", "test", "--episodes", str(EPISODES), "--seed", "0", "--json", "--quiet",
           "--config", str(config)] + (["--guard"] if guard else [])
    out = subprocess.run(cmd, check=True, capture_output=True, text=True, cwd=ROOT, timeout=600)
    return [e["steps"] for e in json.loads(out.stdout)["episodes"]]


def game_steps(guard: bool, config: pathlib.Path = CONFIG) -> list[int]:
    lines = attack_lines(ADVERSARY)
    cfg = {"dataset": str(DATASET), "protagonist": str(PROTAGONIST), "attack_lines": lines,
           "episodes": "test", "episode_length": 864}
    if guard:
        cfg.update(protagonist_guard=True, protagonist_config=str(config))
    env = gridsentry.AdversaryEnv(cfg)
    session = ort.InferenceSession(str(ADVERSARY), providers=["CPUExecutionProvider"])
    steps = []
    for ep in [e for e in env.episodes if e["split"] == "test"][:EPISODES]:
        obs = env.reset(episode=ep["id"], seed=ep["id"])
        done = False
        while not done:
            scores = session.run(["logits"], {"obs": obs[None, :].astype(np.float32)})[0][0]
            mask = np.asarray(env.action_mask())[: len(lines)]
            best = max((k for k in range(len(lines)) if mask[k]), key=lambda k: (scores[k], k), default=len(lines))
            obs, _, done, info = env.step(best)
        # `step` is the env step reached; a game over's step is not survived (eval's count).
        steps.append(info["step"] - (1 if info["game_over"] else 0))
    return steps


@pytest.mark.skipif(not BIN.exists(), reason="needs target/release/gridsentry")
def test_guarded_protagonist_decides_as_eval_guard():
    guarded = game_steps(True)
    assert guarded == cli_steps(True)
    bare = game_steps(False)
    assert bare == cli_steps(False)
    assert guarded != bare, "the guard changed nothing: the test cannot tell the protagonists apart"


def test_guarded_protagonist_with_the_planner_decides_as_eval_guard():
    """The daemon's default planner (bounded by simulations alone: config/planner.toml), which the
    adaptive attacker of docs/RESULTS.md was trained against."""
    planned = game_steps(True, PLANNER)
    assert planned == cli_steps(True, PLANNER)
    assert planned != game_steps(True), "the planner changed nothing: the test cannot tell the guards apart"


def test_protagonist_guard_keys_are_checked():
    base = {"dataset": str(DATASET), "protagonist": str(PROTAGONIST)}
    with pytest.raises(ValueError, match="protagonist_guard"):
        gridsentry.AdversaryEnv({**base, "protagonist_guard": "yes"})
    with pytest.raises(ValueError, match="protagonist_config is read only with protagonist_guard"):
        gridsentry.AdversaryEnv({**base, "protagonist_config": str(CONFIG)})
    with pytest.raises(ValueError, match="no such config file"):
        gridsentry.AdversaryEnv({**base, "protagonist_guard": True, "protagonist_config": "/nonexistent.toml"})


def test_a_snapshot_the_daemon_rejects_counts(tmp_path):
    """At rows BAD of chronic 000, generator gen_7_3's voltage set-point is 1.4 times the packaged
    13.2 kV (18.5 kV on its 12 kV bus: 1.54 pu, for one step each, which the grid survives): the
    environment plays it, the daemon's plausibility check (voltages within 0.5..1.5 pu) rejects
    those snapshots, and each counts; on the packaged dataset none does."""
    steps, bad = 40, [25, 30, 35]
    data = tmp_path / DATASET.name
    shutil.copytree(DATASET, data)
    table = data / "chronics/000/prod_v.csv.bz2"
    prod_v = pd.read_csv(table, sep=";")
    assert (prod_v.loc[bad, "gen_7_3"] == 13.2).all()
    prod_v.loc[bad, "gen_7_3"] *= 1.4
    prod_v.to_csv(table, sep=";", index=False)
    lines = attack_lines(ADVERSARY)
    counts = {}
    for name, dataset in [("packaged", DATASET), ("edited", data)]:
        cfg = {"dataset": str(dataset), "protagonist": str(PROTAGONIST), "attack_lines": lines,
               "protagonist_guard": True, "protagonist_config": str(CONFIG)}
        env = gridsentry.AdversaryEnv(cfg)
        assert env.protagonist_rejected == 0
        env.reset(chronic=0, start=0, max_steps=steps, seed=0)
        done = False
        while not done:
            _, _, done, info = env.step(len(lines))  # never attack
        assert not info["game_over"] and info["step"] == steps, (name, info)
        counts[name] = env.protagonist_rejected
    assert counts == {"packaged": 0, "edited": len(bad)}
    bare = gridsentry.AdversaryEnv({"dataset": str(DATASET), "protagonist": str(PROTAGONIST), "attack_lines": lines})
    assert bare.protagonist_rejected is None
