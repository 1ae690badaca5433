"""`Env.expert_action()` is the action `gridsentry eval --agent greedy` applies: stepping the
bindings' env with it through a whole episode applies, step for step, the table indices that the
CLI's run of the same episode reports (`episodes[].actions`, the daemon's decisions through the
telemetry path), and ends at the same step, with and without the dataset's opponent (whose
attacks, drawn from the same seed, are compared too). Reference: the CLI's JSON, not the method."""
import json
import pathlib
import subprocess

import pytest

import gridsentry

ROOT = pathlib.Path(__file__).resolve().parents[3]
CLI = ROOT / "target/release/gridsentry"
WCCI = ROOT / "data/l2rpn_wcci_2022_dev"


def cli_greedy(adversary: str, seed: int) -> dict:
    out = subprocess.run([str(CLI), "eval", "--dataset", str(WCCI), "--split", "train", "--episodes", "1",
                          "--length", "288", "--adversary", adversary, "--agent", "greedy", "--seed", str(seed),
                          "--json", "--quiet"], capture_output=True, text=True, check=True, cwd=ROOT)
    return json.loads(out.stdout)["episodes"][0]


def play_expert(env, episode: int, seed: int):
    """Episode `episode` of `env` acted by `env.expert_action()`: the (step, index) of its actions
    other than do nothing, the (step, line) of the attacks and the steps survived (eval's counts)."""
    env.reset(episode=episode, seed=seed)
    actions, attacks, survived = [], [], 0
    while True:
        step = env.current_step
        a = env.expert_action()
        if a != 0:
            actions.append([step, a])
        _, _, done, info = env.step(a)
        if info["opponent_attack_started"]:
            attacks.append([step + 1, env.line_names[info["opponent_attack_line"]]])
        if done:
            return actions, attacks, survived + (0 if info["game_over"] else 1)
        survived += 1


def expert_episode(adversary: str, seed: int):
    env = gridsentry.Env({"dataset": str(WCCI), "episodes": "train", "episode_length": 288,
                          "adversary": adversary})
    return play_expert(env, 0, seed)


@pytest.mark.skipif(not CLI.exists(), reason="needs target/release/gridsentry (cargo build --release)")
@pytest.mark.parametrize("adversary,seed", [("none", 0), ("dataset", 3)])
def test_expert_action_is_what_eval_greedy_applies(adversary, seed):
    ref = cli_greedy(adversary, seed)
    actions, attacks, survived = expert_episode(adversary, seed)
    assert len(ref["actions"]) >= 5  # the greedy expert acts in this episode (do nothing ends it at 224)
    assert actions == ref["actions"]
    assert survived == ref["steps"]
    if adversary == "dataset":
        assert ref["attack_log"]  # seed 3 attacks: the expert decides on attacked states too
        assert attacks == ref["attack_log"]


def test_expert_action_needs_a_running_episode():
    env = gridsentry.Env({"dataset": str(WCCI)})
    with pytest.raises(RuntimeError, match="call reset"):
        env.expert_action()
