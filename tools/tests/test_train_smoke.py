"""tools/train/ppo.py and ppo_gtrxl.py end to end at tiny sizes: a few hundred env steps of
training, export, onnxruntime loads the model with its metadata, the card, the CSV / TensorBoard
logs and the checkpoint are written, `--resume` continues from the checkpoint (CLI), training on
the train split's episodes by default (never a test episode), the adversary mix, `--init-from`,
and the card's `gridsentry eval` figures (when target/release/gridsentry exists)."""
import csv
import json
import pathlib
import subprocess
import sys

import numpy as np
import onnxruntime as ort
import torch

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tools/train"))

import gridsentry  # noqa: E402
import ppo  # noqa: E402
import ppo_gtrxl  # noqa: E402

torch.set_num_threads(1)
SANDBOX = str(ROOT / "data/l2rpn_case14_sandbox")
REALISTIC = str(ROOT / "data/rte_case14_realistic")
CLI = (ROOT / "target/release/gridsentry").exists()
TINY = dict(embed=32, shared=16, actor=(16, 16), critic=(16, 16))


def check_outputs(run_dir: pathlib.Path, result: dict, history: bool, steps: int, epochs: int, dataset=SANDBOX):
    env = gridsentry.Env({"dataset": dataset})
    grid = pathlib.Path(dataset).name
    onnx_path = pathlib.Path(result["onnx"])
    sess = ort.InferenceSession(str(onnx_path), providers=["CPUExecutionProvider"])
    meta = sess.get_modelmeta().custom_metadata_map
    assert meta["gridsentry.obs_spec_hash"] == env.obs_spec_hash
    assert meta["gridsentry.action_table"] == env.action_table_hash
    assert meta["gridsentry.n_actions"] == str(env.n_actions)
    assert meta["gridsentry.kind"] == "protagonist" and meta["gridsentry.grid"] == grid
    assert meta["gridsentry.model_id"] == result["model_id"]
    names = [i.name for i in sess.get_inputs()]
    obs = env.reset(chronic=0)[None].astype(np.float32)
    if history:
        assert names == ["obs", "memory", "memory_len"]
        assert meta["gridsentry.memory_layers"] == "1"
        m, d = int(meta["gridsentry.memory_slots"]), int(meta["gridsentry.memory_dim"])
        logits, value, mem = sess.run(None, {"obs": obs, "memory": np.zeros((1, 1, m, d), np.float32),
                                             "memory_len": np.zeros(1, np.int64)})
        assert mem.shape == (1, 1, d)
    else:
        assert names == ["obs"]
        logits, value = sess.run(None, {"obs": obs})
    assert logits.shape == (1, env.n_actions) and value.shape == (1,)
    assert np.isfinite(logits).all() and np.isfinite(value).all()

    card = json.loads(pathlib.Path(result["card"]).read_text())
    assert pathlib.Path(result["card"]) == onnx_path.with_suffix(".json")
    for key in ("model_id", "kind", "grid", "obs_spec_hash", "action_table_hash", "n_actions", "architecture",
                "data", "settings", "steps", "epochs", "wall_time_s", "evaluation", "created", "software"):
        assert key in card, key
    assert card["obs_spec_hash"] == env.obs_spec_hash and card["n_actions"] == env.n_actions
    assert card["steps"] == steps and card["epochs"] == epochs and card["wall_time_s"] > 0
    assert card["architecture"]["type"] == ("gtrxl" if history else "feedforward")
    assert card["software"]["torch"] == torch.__version__ and card["software"]["onnxruntime"] == ort.__version__
    ev = card["evaluation"]["python_env_whole_chronics"]["adversary_none"]
    assert ev["n_episodes"] == 1 and 1 <= ev["episodes"][0]["episode_length"] <= env.max_step

    rows = list(csv.DictReader((run_dir / "metrics.csv").open()))
    assert len(rows) == epochs and int(rows[-1]["global_step"]) == steps
    for col in ("losses/policy_loss", "losses/value_loss", "losses/entropy", "losses/approx_kl", "time/sps"):
        assert np.isfinite(float(rows[-1][col])), col
    assert list((run_dir / "tb").glob("events.out.tfevents.*"))
    assert (run_dir / "checkpoint.pt").exists()
    return card, rows


def test_ppo_feedforward_smoke_on_the_train_split(tmp_path):
    run = tmp_path / "ppo"
    args = ppo.Args(run_dir=str(run), dataset=REALISTIC, epochs=2, num_envs=2, num_steps=100, update_epochs=2,
                    num_minibatches=2, max_steps=30, progress=False, eval_chronics=("000",),
                    adversary="none,random", adversary_weights=(1, 1), eval_split="test" if CLI else "",
                    eval_episodes=1, eval_adversaries=("none", "random"), **TINY)
    assert args.split == "train" and args.episode_length == 864  # the defaults
    result = ppo.train(args)
    card, _ = check_outputs(run, result, history=False, steps=400, epochs=2, dataset=REALISTIC)
    data = card["data"]
    assert data["split"] == "train" and data["split_counts"] == {"train": 12, "validation": 3, "test": 3}
    assert data["test_episodes_used"] == 0 and len(data["episodes_used"]) == 12
    assert all(e["id"] % 6 not in (4, 5) for e in data["episodes_used"])
    assert data["adversary"] == ["none", "random"] and data["adversary_weights"] == [1.0, 1.0]
    if CLI:
        ev = card["evaluation"]["test_adversary_random"]
        assert "error" not in ev, ev
        assert ev["n_episodes"] == 1 and ev["episodes"][0]["id"] == 5
        assert ev["command"].startswith("gridsentry eval --agent ")
        assert "test_adversary_none_do_nothing_baseline" in card["evaluation"]

    # --init-from the exported model: same weights at the start, fresh counters
    args2 = ppo.Args(run_dir=str(tmp_path / "again"), dataset=REALISTIC, epochs=1, num_envs=2, num_steps=50,
                     update_epochs=1, num_minibatches=2, max_steps=30, progress=False, eval_split="",
                     init_from=result["onnx"], learning_rate=0.0, ent_coef=0.0, **TINY)
    r2 = ppo.train(args2)
    a = {i.name: i for i in __import__("onnx").load(result["onnx"]).graph.initializer}
    b = {i.name: i for i in __import__("onnx").load(r2["onnx"]).graph.initializer}
    from onnx import numpy_helper

    assert a.keys() == b.keys()
    for k in a:  # lr 0: the weights are those it started from
        np.testing.assert_array_equal(numpy_helper.to_array(a[k]), numpy_helper.to_array(b[k]))
    assert json.loads(pathlib.Path(r2["card"]).read_text())["steps"] == 100


def test_train_split_never_yields_a_test_episode():
    args = ppo.Args(dataset=REALISTIC, num_envs=3, max_steps=3, seed=7)
    venv = ppo.common.make_vec_env(args)
    venv.reset()
    seen = set(venv.episode_ids)
    for _ in range(3 * 12):
        _, _, d, infos = venv.step(np.zeros(3, np.int64))
        seen |= {i["episode_id"] for i, done in zip(infos, d) if done}
    assert seen == {e["id"] for e in venv.episodes} and len(seen) == 12
    assert all(k % 6 not in (4, 5) for k in seen)


def test_ppo_gtrxl_smoke_and_resume(tmp_path):
    run = tmp_path / "tppo"
    # the sandbox has no 864-step episode: whole chronics (--split none, the old behaviour)
    args = ppo_gtrxl.Args(run_dir=str(run), dataset=SANDBOX, split="none", epochs=2, num_envs=2, num_steps=80,
                          chunk_len=40, num_minibatches=2, update_epochs=2, max_steps=50, memory_slots=24, d_head=8,
                          d_ff=16, progress=False, eval_chronics=("0001",), eval_split="", **TINY)
    result = ppo_gtrxl.train(args)
    card, rows = check_outputs(run, result, history=True, steps=320, epochs=2)
    assert card["architecture"]["memory"] == {"layers": 1, "slots": 24, "dim": 16,
                                              "entry": card["architecture"]["memory"]["entry"]}
    # the rollout's log-probabilities are those of the recomputed forward (ratio 1 before a step)
    assert all(float(r["losses/first_logratio_absmax"]) < 1e-4 for r in rows)
    assert float(rows[-1]["charts/memory_len_mean"]) >= 0
    # the export writes the daemon's memory sidecar beside the model, verified bit-identical
    sidecar = pathlib.Path(result["onnx"]).with_name(pathlib.Path(result["onnx"]).stem + ".memory.onnx")
    assert {i.name for i in ort.InferenceSession(str(sidecar), providers=["CPUExecutionProvider"]).get_inputs()} \
        == {"obs"}

    # --resume through the command line: one more epoch, logs appended, card says 3 epochs
    out = tmp_path / "resumed.onnx"
    cmd = [sys.executable, str(ROOT / "tools/train/ppo_gtrxl.py"), "--run-dir", str(run), "--resume",
           str(run / "checkpoint.pt"), "--epochs", "3", "--num-envs", "2", "--num-steps", "80", "--chunk-len", "40",
           "--num-minibatches", "2", "--update-epochs", "1", "--max-steps", "50", "--memory-slots", "24",
           "--d-head", "8", "--d-ff", "16", "--embed", "32", "--shared", "16", "--actor", "16,16", "--critic", "16,16",
           "--progress", "false", "--dataset", SANDBOX, "--split", "none", "--eval-split", "", "--out", str(out),
           "--adversary", "random"]
    subprocess.run(cmd, check=True, cwd=tmp_path, timeout=120)
    card2 = json.loads(out.with_suffix(".json").read_text())
    assert card2["epochs"] == 3 and card2["steps"] == 480 and card2["data"]["adversary"] == "random"
    rows2 = list(csv.DictReader((run / "metrics.csv").open()))
    assert [int(r["global_step"]) for r in rows2] == [160, 320, 480]
    ort.InferenceSession(str(out), providers=["CPUExecutionProvider"])


def test_critic_warmup_moves_the_critic_alone_and_keeps_checkpoints(tmp_path):
    run = tmp_path / "tppo"
    base = dict(dataset=SANDBOX, split="none", num_envs=2, num_steps=40, chunk_len=20, num_minibatches=2,
                update_epochs=2, max_steps=30, memory_slots=12, d_head=8, d_ff=16, progress=False, eval_split="",
                **TINY)
    start = ppo_gtrxl.train(ppo_gtrxl.Args(run_dir=str(run), epochs=1, **base))
    before = ppo_gtrxl.common.init_policy(start["onnx"], ppo_gtrxl.gtrxl.GTrXLPolicy,
                                          ppo_gtrxl.common.make_vec_env(ppo_gtrxl.Args(**base)))
    warm = tmp_path / "warm"
    result = ppo_gtrxl.train(ppo_gtrxl.Args(run_dir=str(warm), epochs=2, init_from=start["onnx"],
                                            critic_warmup_epochs=2, learning_rate=1e-2, checkpoint_every=1,
                                            keep_checkpoints=True, **base))
    after = ppo_gtrxl.common.load_checkpoint(warm / "checkpoint.pt")["policy"]
    critic = {k for k in after if k.startswith(("head.critic.", "head.critic_out."))}
    assert critic and len(critic) < len(after)
    for k, v in before.state_dict().items():
        if k in critic:
            continue
        torch.testing.assert_close(after[k], v, rtol=0, atol=0, msg=k)  # the policy's weights untouched
    assert any((after[k] - before.state_dict()[k]).abs().max() > 1e-4 for k in critic)  # the critic learned
    rows = list(csv.DictReader((warm / "metrics.csv").open()))
    assert [float(r["losses/critic_only"]) for r in rows] == [1.0, 1.0]
    assert sorted(p.name for p in warm.glob("checkpoint-epoch*.pt")) == ["checkpoint-epoch1.pt", "checkpoint-epoch2.pt"]
    assert pathlib.Path(result["onnx"]).exists()

    # resuming that fine-tune without the size flags takes the checkpoint's network, not the defaults
    sizes = ("embed", "shared", "actor", "critic", "d_head", "d_ff", "memory_slots")
    resumed = ppo_gtrxl.train(ppo_gtrxl.Args(run_dir=str(warm), epochs=3, resume=str(warm / "checkpoint.pt"),
                                             **{k: v for k, v in base.items() if k not in sizes}))
    card = json.loads(pathlib.Path(resumed["card"]).read_text())
    assert card["epochs"] == 3 and card["architecture"]["net"]["embed"] == TINY["embed"]
    assert card["architecture"]["memory"]["slots"] == 12


def test_anchor_kl_keeps_a_fine_tune_near_its_start(tmp_path):
    base = dict(dataset=SANDBOX, split="none", num_envs=2, num_steps=40, chunk_len=20, num_minibatches=2,
                update_epochs=4, max_steps=30, memory_slots=12, d_head=8, d_ff=16, progress=False, eval_split="",
                ent_coef=0.0, **TINY)
    start = ppo_gtrxl.train(ppo_gtrxl.Args(run_dir=str(tmp_path / "start"), epochs=1, **base))
    venv = ppo_gtrxl.common.make_vec_env(ppo_gtrxl.Args(**base))
    # the two policies' KL on the same states: 16 steps of doing nothing from the reset
    obs = torch.from_numpy(np.stack([venv.reset(copy=True)] + [venv.step(np.zeros(2, np.int64), copy=True)[0]
                                                               for _ in range(15)], 1))
    ep = torch.zeros(obs.shape[:2], dtype=torch.long)
    kl = {}
    for coef in (0.0, 100.0):
        run = tmp_path / f"coef{coef}"
        ppo_gtrxl.train(ppo_gtrxl.Args(run_dir=str(run), epochs=3, init_from=start["onnx"], learning_rate=3e-3,
                                       anchor_kl_coef=coef, seed=3, **base))
        before = ppo_gtrxl.common.init_policy(start["onnx"], ppo_gtrxl.gtrxl.GTrXLPolicy, venv)
        after = ppo_gtrxl.common.init_policy(str(run / "checkpoint.pt"), ppo_gtrxl.gtrxl.GTrXLPolicy, venv)
        masks = torch.ones(obs.shape[0], obs.shape[1], after.cfg.n_actions, dtype=torch.bool)
        with torch.no_grad():
            kl[coef] = ppo_gtrxl.loop.anchor_kl(before.forward_sequence(obs, ep)[0], after.forward_sequence(obs, ep)[0],
                                                masks).item()
        if coef:
            rows = list(csv.DictReader((run / "metrics.csv").open()))
            assert all(float(r["losses/anchor_kl"]) >= -1e-6 for r in rows)
    assert kl[100.0] < 0.5 * kl[0.0], kl  # the anchor held the policy nearer its start
    with __import__("pytest").raises(SystemExit, match="needs --init-from"):
        ppo_gtrxl.train(ppo_gtrxl.Args(run_dir=str(tmp_path / "bad"), epochs=1, anchor_kl_coef=1.0, **base))


def test_select_checkpoint_exports_each_kept_checkpoint_and_scores_it(tmp_path):
    import select_checkpoint

    run = tmp_path / "tppo"
    ppo_gtrxl.train(ppo_gtrxl.Args(run_dir=str(run), dataset=REALISTIC, epochs=2, num_envs=2, num_steps=40,
                                   chunk_len=20, num_minibatches=2, update_epochs=1, max_steps=30, memory_slots=12,
                                   d_head=8, d_ff=16, progress=False, eval_split="", checkpoint_every=1,
                                   keep_checkpoints=True, **TINY))
    with __import__("pytest").raises(SystemExit, match="--split test"):
        select_checkpoint.main(["--run-dir", str(run), "--dataset", REALISTIC, "--split", "test"])
    if not CLI:
        __import__("pytest").skip("needs target/release/gridsentry")
    select_checkpoint.main(["--run-dir", str(run), "--dataset", REALISTIC, "--episodes", "1", "--length", "40",
                            "--adversaries", "none,random", "--targets", "40,1", "--criterion", "targets"])
    sel = json.loads((run / "select/selection.json").read_text())
    assert [r["epoch"] for r in sel["rows"]] == [1, 2]
    best = max(sel["rows"], key=lambda r: (r["targets_met"], r["score"]))
    assert sel["best_epoch"] == best["epoch"] and sel["best_model"] == best["model"]
    assert sel["criterion"].startswith("targets met")
    for r in sel["rows"]:
        assert r["targets_met"] == sum(r["cells"][a]["steps_mean"] >= t for a, t in (("none", 40), ("random", 1)))
        assert all("--split validation" in c["command"] for c in r["cells"].values())
    # the export of epoch 1 holds epoch 1's weights
    exported = ppo_gtrxl.common.init_policy(str(run / "select/epoch1/model.onnx"), ppo_gtrxl.gtrxl.GTrXLPolicy,
                                            ppo_gtrxl.common.make_vec_env(ppo_gtrxl.Args(dataset=REALISTIC)))
    saved = ppo_gtrxl.common.load_checkpoint(run / "checkpoint-epoch1.pt")["policy"]
    for k, v in exported.state_dict().items():
        torch.testing.assert_close(v, saved[k], msg=k)
    assert (run / "metrics.csv").exists() and len(list(csv.DictReader((run / "metrics.csv").open()))) == 2


def test_a_dataset_git_does_not_track_needs_its_command(tmp_path):
    import shutil

    copy = tmp_path / "rte_copy"
    shutil.copytree(REALISTIC, copy)
    with __import__("pytest").raises(SystemExit, match="--dataset-command"):
        ppo_gtrxl.train(ppo_gtrxl.Args(run_dir=str(tmp_path / "run"), dataset=str(copy), epochs=1, **TINY))
