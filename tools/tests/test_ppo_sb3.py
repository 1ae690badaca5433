"""tools/baselines/ppo_sb3.py: l2rpn-baselines' PPO_SB3 trained on the train split only (the
chronics handler serves nothing else), its card, and the trained agent acting inside grid2op as
tools/grid2op_table.py runs it."""
import json
import pathlib
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tools"))
BIN = ROOT / "target/release/gridsentry"
import grid2op  # noqa: E402,F401  (tools/requirements.txt)
import lightsim2grid  # noqa: E402,F401  (tools/requirements.txt)
import stable_baselines3  # noqa: E402,F401  (tools/requirements.txt)
import l2rpn_baselines  # noqa: E402,F401  (tools/requirements.txt)

from baselines import ppo_sb3  # noqa: E402


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    if not BIN.exists():
        pytest.fail("target/release/gridsentry not built: run cargo build --release first (tools/test.sh does)")
    out = tmp_path_factory.mktemp("gen") / "rte_case14_realistic"
    subprocess.run([str(BIN), "scenarios", "--dataset", str(ROOT / "data/rte_case14_realistic"), "--generate", "6",
                    "--length", "864", "--out", str(out), "--seed", "0"], check=True, capture_output=True)
    return str(out)


def test_training_env_serves_only_train_chronics(dataset):
    train = ppo_sb3.train_chronics(dataset)
    # 6 generated episodes, numbered 0..5: k mod 6 = 4 validation, 5 test, the rest train.
    assert train == ["gen_0000", "gen_0001", "gen_0002", "gen_0003"]
    env = ppo_sb3.make_train_env(dataset, train)
    try:
        seen = set()
        for _ in range(8):
            env.reset()
            seen.add(pathlib.Path(env.chronics_handler.get_id()).name)
        assert seen <= set(train) and len(seen) > 1, seen
    finally:
        env.close()


def test_train_then_act_in_grid2op(dataset, tmp_path):
    import grid2op
    from lightsim2grid import LightSimBackend

    out = tmp_path / "ppo_sb3"
    ppo_sb3.main(["--dataset", dataset, "--iterations", "64", "--out", str(out)])
    card = json.loads((out / "PPO_SB3.json").read_text())
    assert card["data"]["train_chronics"] == ["gen_0000", "gen_0001", "gen_0002", "gen_0003"]
    assert "PPO_SB3/PPO_SB3.zip" in card["files"] and card["steps"] == 64
    env = grid2op.make(dataset, backend=LightSimBackend())
    try:
        agent = ppo_sb3.load_agent(env, out)
        obs = env.reset(seed=0, options={"time serie id": 5, "max step": 30})
        done, steps = False, 0
        while not done:
            act = agent.act(obs, 0.0, done)
            assert act.redispatch.shape == (env.n_gen,)
            obs, _, done, info = env.step(act)
            steps += 1
        assert steps >= 1
    finally:
        env.close()
