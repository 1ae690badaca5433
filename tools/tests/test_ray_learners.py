"""The other learners on Ray rollout workers: ppo_gtrxl.py (GTrXL rings and episode boundaries
kept per env by each worker), ppo_adversary.py (the adversary's games) and distill_gtrxl.py
(DAgger: teacher and student rings, roles per episode) with 2 workers on the two-node Ray cluster
of test_ray_rollout.py (a head and a second node on 127.0.0.1, one CPU each, so the workers land on
different nodes) give the same metrics, bit for bit, as the same workers run in this process
(`--ray-address inprocess`, the reference), and the same trained weights. Ray does not reorder
anything here: the pool gathers the workers' rollouts in worker order and each worker's streams
are seeded from (seed, worker, incarnation) only. The cluster runs inside `unshare -n` (loopback
only), as in test_ray_rollout.py."""
import csv
import pathlib
import sys

import pytest
import torch

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tools/train"))
sys.path.insert(0, str(ROOT / "tools/tests"))

import distill_gtrxl  # noqa: E402
import ppo_adversary  # noqa: E402
import ppo_gtrxl  # noqa: E402
from test_ray_rollout import (  # noqa: E402, F401
    REALISTIC, cluster, in_private_netns, run_cluster_tests_in_private_netns)

torch.set_num_threads(1)
BASE = dict(dataset=REALISTIC, epochs=2, num_envs=4, update_epochs=2, num_minibatches=2, progress=False,
            tensorboard=False, eval_split="", seed=3, workers=2, envs_per_worker=2)
FF = dict(embed=32, shared=16, actor=(16, 16), critic=(16, 16))
GTRXL = dict(FF, d_head=8, d_ff=32, memory_slots=16)
LEARNING = lambda k: k.startswith(("losses/", "charts/", "distill/", "attacks/", "teacher_acting/",  # noqa: E731
                                   "student_acting/")) or k in ("epoch", "global_step")


def rows(run_dir):
    return list(csv.DictReader((pathlib.Path(run_dir) / "metrics.csv").open()))


def same_runs(on_ray: dict, local: dict, ray_dir, local_dir, required):
    """Two runs' learning metrics (the CSV's exact decimal strings) and weights digests are equal."""
    a, b = rows(ray_dir), rows(local_dir)
    assert len(a) == len(b) == BASE["epochs"]
    for ra, rb in zip(a, b):
        keys = [k for k in ra if LEARNING(k)]
        assert set(required) <= set(keys), set(required) - set(keys)
        assert {k: ra[k] for k in keys} == {k: rb[k] for k in keys}
    assert on_ray["model_id"] == local["model_id"]  # the weights digest: the same trained weights
    card = pathlib.Path(on_ray["card"]).read_text()
    assert "2 worker(s) x 2 env(s) (Ray cluster 127.0.0.1" in card and "2 node(s)" in card
    return a


def test_ray_learners_in_a_private_network_namespace():
    """The cluster tests of this file, in a pytest child inside `unshare -n` (loopback only)."""
    run_cluster_tests_in_private_netns(__file__, passed=3)


def gtrxl_args(run_dir, **kw):
    return ppo_gtrxl.Args(run_dir=str(run_dir), num_steps=24, chunk_len=12, max_steps=20, **GTRXL, **{**BASE, **kw})


@in_private_netns
def test_cluster_gtrxl_ppo_on_two_nodes_equals_the_in_process_run(cluster, tmp_path):
    """Episodes of at most 20 steps in 24-step rollouts with 16 memory slots: rings rebuilt from
    contexts that span episode boundaries and epochs, cleared at every reset, in both runs."""
    on_ray = ppo_gtrxl.train(gtrxl_args(tmp_path / "ray", ray_address=cluster))
    local = ppo_gtrxl.train(gtrxl_args(tmp_path / "local", ray_address="inprocess"))
    a = same_runs(on_ray, local, tmp_path / "ray", tmp_path / "local",
                  ("losses/policy_loss", "charts/episodic_return", "charts/memory_len_mean"))
    assert all(float(r["charts/episodes"]) > 0 for r in a)
    assert float(a[0]["losses/first_logratio_absmax"]) < 1e-4  # the workers' log-probs = the recomputed ones


@in_private_netns
def test_cluster_adversary_ppo_on_two_nodes_equals_the_in_process_run(cluster, tmp_path):
    def args(run_dir, address):
        return ppo_adversary.Args(run_dir=str(run_dir), protagonist=str(ROOT / "models/ppo.onnx"), num_steps=6,
                                  ray_address=address, **FF, **BASE)

    on_ray = ppo_adversary.train(args(tmp_path / "ray", cluster))
    local = ppo_adversary.train(args(tmp_path / "local", "inprocess"))
    a = same_runs(on_ray, local, tmp_path / "ray", tmp_path / "local",
                  ("losses/policy_loss", "charts/decision_reward_mean", "charts/protagonist_steps_run"))
    assert sum(float(r["charts/protagonist_steps_run"]) for r in a) > 0
    assert sum(float(v) for r in a for k, v in r.items() if k.startswith("attacks/")) > 0


@in_private_netns
def test_cluster_distillation_on_two_nodes_equals_the_in_process_run(cluster, tmp_path):
    """The teacher is a tiny GTrXL trained here for one epoch without workers (its checkpoint);
    its weights go to the workers once, in the worker spec."""
    teacher = ppo_gtrxl.train(gtrxl_args(tmp_path / "teacher", workers=0, epochs=1))
    assert teacher["onnx"]

    def args(run_dir, address):
        return distill_gtrxl.Args(run_dir=str(run_dir), teacher=str(tmp_path / "teacher/checkpoint.pt"), num_steps=24,
                                  chunk_len=12, max_steps=20, adversary="none", adversary_weights=(),
                                  beta_decay_epochs=2, beta_start=0.5, ray_address=address,
                                  **{**FF, "embed": 16, "d_head": 8, "d_ff": 16}, **BASE)

    on_ray = distill_gtrxl.train(args(tmp_path / "ray", cluster))
    local = distill_gtrxl.train(args(tmp_path / "local", "inprocess"))
    a = same_runs(on_ray, local, tmp_path / "ray", tmp_path / "local",
                  ("distill/kl_last_pass", "distill/argmax_agreement_rollout", "teacher_acting/episodes",
                   "student_acting/episodes"))
    assert sum(float(r["teacher_acting/episodes"]) + float(r["student_acting/episodes"]) for r in a) > 0


def test_gtrxl_fault_drill_and_resume_in_process(tmp_path):
    """`--fault-drill 1@1` through ppo_gtrxl.py (workers in this process): worker 1 raises half-way
    through epoch 1, its new incarnation (empty contexts, fresh episodes) plays the whole share
    again, every epoch has its steps; `--resume` continues for one more epoch with workers."""
    run = tmp_path / "drill"
    ppo_gtrxl.train(gtrxl_args(run, ray_address="inprocess", fault_drill=("1@1",), checkpoint_every=1))
    r = rows(run)
    assert [int(float(x["global_step"])) for x in r] == [4 * 24, 2 * 4 * 24]
    assert [float(x["workers/restarts"]) for x in r] == [0.0, 1.0]
    ppo_gtrxl.train(gtrxl_args(run, ray_address="inprocess", epochs=3, resume=str(run / "checkpoint.pt")))
    r = rows(run)
    assert [int(float(x["epoch"])) for x in r] == [1, 2, 3]
    assert float(r[-1]["losses/first_logratio_absmax"]) < 1e-4
