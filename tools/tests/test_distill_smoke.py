"""tools/train/distill_gtrxl.py end to end at tiny sizes: a teacher GTrXL with peaked logits is
distilled into a narrower student on the train split; the KL to the teacher falls within an epoch's
update passes and on states of a do-nothing episode the student is closer (KL) to the teacher than a fresh network of
its size is, the export carries the ONNX contract (memory of the student's own width), the memory sidecar
and a card that names the teacher; `--resume` continues from the checkpoint."""
import csv
import json
import pathlib
import sys

import numpy as np
import onnxruntime as ort
import torch

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tools/train"))

import gridsentry  # noqa: E402
import distill_gtrxl  # noqa: E402
import gtrxl  # noqa: E402

torch.set_num_threads(1)
REALISTIC = str(ROOT / "data/rte_case14_realistic")


def make_teacher(path: pathlib.Path) -> gtrxl.GTrXLPolicy:
    env = gridsentry.Env({"dataset": REALISTIC})
    torch.manual_seed(7)
    cfg = gtrxl.NetConfig(obs_size=env.obs_size, n_actions=env.n_actions, embed=48, shared=24, actor=(24,),
                          critic=(24,), d_head=16, d_ff=48, memory_slots=32)
    teacher = gtrxl.GTrXLPolicy(cfg)
    with torch.no_grad():  # a decisive teacher: the fresh head's logits are nearly uniform
        teacher.head.actor_out.weight.mul_(300.0)
    torch.save({"policy": teacher.state_dict(), "net": cfg.to_dict()}, path)
    return teacher


def small_args(run: pathlib.Path, teacher: pathlib.Path, **kw) -> distill_gtrxl.Args:
    base = dict(teacher=str(teacher), run_dir=str(run), dataset=REALISTIC, epochs=2, num_envs=2, num_steps=60,
                chunk_len=30, num_minibatches=2, update_epochs=6, max_steps=40, beta_decay_epochs=1,
                embed=24, shared=16, actor=(16,), critic=(16,), d_head=8, d_ff=24, progress=False,
                eval_split="", eval_adversaries=(), adversary="none,random", adversary_weights=(1, 1),
                checkpoint_every=1)
    base.update(kw)
    return distill_gtrxl.Args(**base)


def test_distillation_learns_the_teacher_and_exports_a_student(tmp_path):
    teacher_path = tmp_path / "teacher.pt"
    make_teacher(teacher_path)
    run = tmp_path / "run"
    result = distill_gtrxl.train(small_args(run, teacher_path))

    rows = list(csv.DictReader((run / "metrics.csv").open()))
    assert len(rows) == 2 and int(rows[-1]["global_step"]) == 2 * 2 * 60
    for r in rows:  # the update passes over an epoch's states bring the student closer
        assert float(r["distill/kl_last_pass"]) < float(r["distill/kl_first_pass"])
    assert float(rows[0]["distill/beta"]) == 1.0 and abs(float(rows[1]["distill/beta"]) - 0.2) < 1e-9
    after = float(rows[-1]["distill/argmax_agreement_after_update"])
    assert 0.0 <= after <= 1.0

    # on other states (a do-nothing episode) the student is closer to the teacher than a fresh network
    env = gridsentry.Env({"dataset": REALISTIC})
    teacher = distill_gtrxl.load_teacher(str(teacher_path), env)
    student = gtrxl.GTrXLPolicy(gtrxl.NetConfig.from_dict(json.loads(pathlib.Path(result["card"]).read_text())
                                                          ["architecture"]["net"]))
    gtrxl.load_onnx_weights(student, result["onnx"])
    torch.manual_seed(3)
    fresh = gtrxl.GTrXLPolicy(student.cfg)
    obs, ep, masks = [], [], []
    o = env.reset(chronic=0)
    for t in range(40):
        obs.append(o.astype(np.float32))
        masks.append(np.asarray(env.action_mask(), bool))
        o, _, done, _ = env.step(0)
        if done:
            break
    obs_t = torch.from_numpy(np.stack(obs))[None]
    ep_t = torch.zeros(1, len(obs), dtype=torch.long)
    mask_t = torch.from_numpy(np.stack(masks))[None]
    with torch.no_grad():
        logp = [distill_gtrxl.masked_log_softmax(p.forward_sequence(obs_t, ep_t)[0], mask_t, 1.0)
                for p in (teacher, student, fresh)]
    kl = [float((logp[0].exp() * (logp[0] - lp)).masked_fill(~mask_t, 0.0).sum(-1).mean()) for lp in logp[1:]]
    assert kl[0] < 0.8 * kl[1], kl  # KL(teacher || student) against KL(teacher || fresh network)

    sess = ort.InferenceSession(result["onnx"], providers=["CPUExecutionProvider"])
    shapes = {i.name: i.shape for i in sess.get_inputs()}
    assert shapes["memory"][2:] == [32, 16]  # the teacher's M, the student's 2 * d_head
    assert pathlib.Path(result["onnx"]).with_suffix(".memory.onnx").exists()
    card = json.loads(pathlib.Path(result["card"]).read_text())
    assert card["distillation"]["teacher"] == str(teacher_path)
    assert card["distillation"]["student_parameters"] < card["distillation"]["teacher_parameters"]
    assert card["epochs"] == 2 and card["steps"] == 240 and card["model_id"].startswith("tppo_small-")
    assert card["data"]["test_episodes_used"] == 0

    # --resume: one more epoch from the checkpoint
    resumed = distill_gtrxl.train(small_args(run, teacher_path, epochs=3, resume=str(run / "checkpoint.pt")))
    rows = list(csv.DictReader((run / "metrics.csv").open()))
    assert [int(float(r["epoch"])) for r in rows] == [1, 2, 3]
    assert json.loads(pathlib.Path(resumed["card"]).read_text())["steps"] == 360


PLANNER_TEACHER = "planner:models/adv_tppo_small.int8.onnx:config/planner.toml"


def test_distillation_of_the_planner(tmp_path):
    """`--teacher planner:MODEL:CONFIG`: the guarded daemon labels and, at beta 1, acts; the
    student's cross-entropy on its labels falls within an epoch's update passes, and the labels
    it was trained on are the daemon's (on the teacher's states the student's argmax agrees with
    them more after the update than before it, starting from adv_tppo_small's weights, which
    rarely do nothing where the guard does); the card names the daemon; `--resume` continues."""
    run = tmp_path / "run"
    args = dict(init_from=str(ROOT / "models/adv_tppo_small.onnx"), embed=256, shared=128,
                actor=(128, 128), critic=(128, 128), d_head=64, d_ff=256, memory_slots=864, beta_decay_epochs=4,
                update_epochs=4, adversary="random", adversary_weights=())
    result = distill_gtrxl.train(small_args(run, PLANNER_TEACHER, **args))
    rows = list(csv.DictReader((run / "metrics.csv").open()))
    assert len(rows) == 2 and "distill/kl_first_pass" not in rows[0]
    first = rows[0]
    assert float(first["distill/ce_last_pass"]) < float(first["distill/ce_first_pass"])
    assert float(first["distill/argmax_agreement_after_update"]) > float(first["distill/argmax_agreement_rollout"])
    assert float(first["distill/labels_outside_mask"]) == 0
    assert float(first["teacher_acting/episodes"]) >= 1 and float(first["student_acting/episodes"]) == 0
    card = json.loads(pathlib.Path(result["card"]).read_text())
    d = card["distillation"]
    assert d["teacher_decides_as"] == ("gridsentry eval --agent models/adv_tppo_small.int8.onnx --guard --config "
                                       "config/planner.toml")
    assert d["student_initialised_from"].endswith("models/adv_tppo_small.onnx")
    assert card["model_id"].startswith("tppo_planner-")
    resumed = distill_gtrxl.train(small_args(run, PLANNER_TEACHER, epochs=3, resume=str(run / "checkpoint.pt"), **args))
    assert [int(float(r["epoch"])) for r in csv.DictReader((run / "metrics.csv").open())] == [1, 2, 3]
    assert json.loads(pathlib.Path(resumed["card"]).read_text())["steps"] == 360


def test_a_planner_teacher_needs_model_and_config(tmp_path):
    import pytest

    with pytest.raises(SystemExit, match="planner:MODEL.onnx:CONFIG.toml"):
        distill_gtrxl.train(small_args(tmp_path / "run", "planner:models/adv_tppo_small.int8.onnx"))
