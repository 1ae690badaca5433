"""tools/train/ppo_adversary.py end to end at tiny sizes: a few adversary decisions of PPO against
a fixed protagonist run inside the Rust env, the ONNX export with the metadata of
tests/fixtures/policy/adversary_linear.onnx (kind adversary, attack_lines; obs → logits over the
attackable lines, value), loadable as a learned adversary by the env config, the card, and the
`gridsentry eval --adversary` figures when target/release/gridsentry exists."""
import csv
import dataclasses
import json
import pathlib
import sys

import numpy as np
import onnx
import onnxruntime as ort
import torch

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tools/train"))

import gridsentry  # noqa: E402
import ppo_adversary  # noqa: E402

torch.set_num_threads(1)
REALISTIC = str(ROOT / "data/rte_case14_realistic")
CLI = (ROOT / "target/release/gridsentry").exists()
TINY = dict(embed=32, shared=16, actor=(16, 16), critic=(16, 16))


def do_nothing_protagonist(path, env):
    """A linear protagonist that (almost) always does nothing, with the env's metadata and a card."""
    from onnx import TensorProto as T
    from onnx import helper as h
    from onnx import numpy_helper as nh

    w = np.zeros((env.obs_size, env.n_actions), np.float32)
    b = np.zeros(env.n_actions, np.float32)
    b[0] = 5.0
    g = h.make_graph([h.make_node("MatMul", ["obs", "W"], ["xw"]), h.make_node("Add", ["xw", "b"], ["logits"]),
                      h.make_node("ReduceSum", ["xw", "ax"], ["value"], keepdims=0)], "dn",
                     [h.make_tensor_value_info("obs", T.FLOAT, ["B", env.obs_size])],
                     [h.make_tensor_value_info("logits", T.FLOAT, ["B", env.n_actions]),
                      h.make_tensor_value_info("value", T.FLOAT, ["B"])],
                     [nh.from_array(w, "W"), nh.from_array(b, "b"), nh.from_array(np.array([1], np.int64), "ax")])
    m = h.make_model(g, opset_imports=[h.make_opsetid("", 18)])
    m.ir_version = 8
    meta = {"gridsentry.obs_spec_hash": env.obs_spec_hash, "gridsentry.action_table": env.action_table_hash,
            "gridsentry.kind": "protagonist",
            "gridsentry.grid": "rte_case14_realistic", "gridsentry.model_id": "do-nothing-linear"}
    h.set_model_props(m, meta)
    onnx.save(m, str(path))
    path.with_suffix(".json").write_text(json.dumps({"model_id": "do-nothing-linear", "obs_spec_hash":
                                                     env.obs_spec_hash, "action_table_hash": env.action_table_hash}))
    return path


def test_ppo_adversary_smoke(tmp_path):
    env = gridsentry.Env({"dataset": REALISTIC})
    prot = do_nothing_protagonist(tmp_path / "prot.onnx", env)
    run = tmp_path / "adv"
    args = ppo_adversary.Args(run_dir=str(run), protagonist=str(prot), dataset=REALISTIC, epochs=2, num_envs=2,
                              num_steps=6, update_epochs=2, num_minibatches=2, progress=False,
                              eval_split="test" if CLI else "", eval_episodes=1, **TINY)
    result = ppo_adversary.train(args)
    out = pathlib.Path(result["onnx"])

    fixture = onnx.load(str(ROOT / "tests/fixtures/policy/adversary_linear.onnx"))
    model = onnx.load(str(out))
    meta = {p.key: p.value for p in model.metadata_props}
    assert {p.key for p in fixture.metadata_props} <= set(meta)
    assert meta["gridsentry.kind"] == "adversary"
    assert meta["gridsentry.attack_lines"] == ",".join(gridsentry.DEFAULT_ATTACK_LINES)
    assert meta["gridsentry.obs_spec_hash"] == env.obs_spec_hash
    assert meta["gridsentry.grid"] == "rte_case14_realistic"
    assert "gridsentry.action_table" not in meta  # logits are over lines, not the table
    sess = ort.InferenceSession(str(out), providers=["CPUExecutionProvider"])
    assert [i.name for i in sess.get_inputs()] == ["obs"]
    assert [o.name for o in sess.get_outputs()] == ["logits", "value"]
    logits, value = sess.run(None, {"obs": env.reset(chronic=0)[None]})
    assert logits.shape == (1, len(gridsentry.DEFAULT_ATTACK_LINES)) and value.shape == (1,)

    # the env config takes it as a learned adversary (policy::adversary::LearnedAdversary)
    learned = gridsentry.Env({"dataset": REALISTIC, "adversary": str(out), "max_steps": 21})
    learned.reset(chronic=0)
    for _ in range(20):
        _, _, _, info = learned.step(0)
    assert info["opponent_attack_line"] is not None

    card = json.loads(out.with_suffix(".json").read_text())
    assert card["kind"] == "adversary" and card["attack_lines"] == list(gridsentry.DEFAULT_ATTACK_LINES)
    assert card["steps"] == 2 * 2 * 6 and card["epochs"] == 2 and card["wall_time_s"] > 0
    assert card["data"]["split"] == "train" and card["data"]["test_episodes_used"] == 0
    assert card["data"]["protagonist_model_id"] == "do-nothing-linear"
    if CLI:
        ev = card["evaluation"]["test_prot_vs_learned"]
        assert "error" not in ev, ev
        assert ev["n_episodes"] == 1 and ev["command"].startswith("gridsentry eval --agent ")
        assert "--adversary " + str(out.relative_to(ROOT) if str(out).startswith(str(ROOT)) else out) in ev["command"]
    rows = list(csv.DictReader((run / "metrics.csv").open()))
    assert len(rows) == 2 and int(rows[-1]["global_step"]) == 24
    assert np.isfinite(float(rows[-1]["losses/policy_loss"]))
    assert sum(int(float(rows[-1][f"attacks/line_{k}"])) for k in range(len(gridsentry.DEFAULT_ATTACK_LINES))) > 0

    # resume: a row logged after the checkpoint (a run killed between its log and its checkpoint)
    # is dropped and that epoch is run again; counters, logs and card continue from the checkpoint
    with (run / "metrics.csv").open("a") as f:
        f.write("36" + "," * (len(rows[0]) - 1) + "\n")
    args3 = dataclasses.replace(args, epochs=3, resume=str(run / "checkpoint.pt"), eval_split="",
                                out=str(tmp_path / "resumed.onnx"))
    resumed = ppo_adversary.train(args3)
    card3 = json.loads(pathlib.Path(resumed["onnx"]).with_suffix(".json").read_text())
    assert card3["epochs"] == 3 and card3["steps"] == 36 and card3["wall_time_s"] >= card["wall_time_s"]
    rows3 = list(csv.DictReader((run / "metrics.csv").open()))
    assert [int(float(r["global_step"])) for r in rows3] == [12, 24, 36]
    assert np.isfinite(float(rows3[-1]["losses/policy_loss"]))


def test_a_dataset_git_does_not_track_needs_its_command_and_the_card_records_it(tmp_path):
    import shutil
    import subprocess

    import pytest

    if subprocess.run(["git", "rev-parse", "--is-inside-work-tree"], cwd=ROOT, capture_output=True).returncode:
        pytest.skip("outside a git work tree what is committed cannot be told (train_common.generated_data)")

    copy = tmp_path / "generated" / "rte_case14_realistic"  # the grid's name, as the protagonist's metadata says
    shutil.copytree(REALISTIC, copy)
    prot = do_nothing_protagonist(tmp_path / "prot.onnx", gridsentry.Env({"dataset": str(copy)}))
    args = ppo_adversary.Args(run_dir=str(tmp_path / "adv"), protagonist=str(prot), dataset=str(copy), epochs=1,
                              num_envs=1, num_steps=4, update_epochs=1, num_minibatches=1, progress=False,
                              eval_split="", **TINY)
    with pytest.raises(SystemExit, match="--dataset-command"):
        ppo_adversary.train(args)
    assert not (tmp_path / "adv").exists()  # refused before the run started
    result = ppo_adversary.train(dataclasses.replace(args, dataset_command="cp -r data/rte_case14_realistic COPY"))
    card = json.loads(pathlib.Path(result["card"]).read_text())
    sys.path.insert(0, str(ROOT / "tools"))
    import check_cards

    [entry] = card["generated_data"]
    assert entry["command"] == "cp -r data/rte_case14_realistic COPY"
    assert entry["fingerprint"] == check_cards.fingerprint(copy)
