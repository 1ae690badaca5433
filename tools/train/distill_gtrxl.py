"""Policy distillation: a trained GTrXL protagonist (the teacher) into a smaller GTrXL.

    .venv/bin/python tools/train/distill_gtrxl.py --teacher models/adv_tppo.onnx --epochs 150 --threads 2 --run-dir runs/adv_tppo_small
(writes runs/adv_tppo_small/model.onnx; replacing the shipped models/adv_tppo_small.onnx needs --out it and --force)

Why: in the daemon's closed loop the ONNX inference of the 2.8 M-parameter teacher is 80-90 % of
a step (tools/bench/README.md, latency.sh), most of it the two 400-wide GRU gates. The student has
the same architecture and the same ONNX contract (obs, memory, memory_len -> logits, value,
memory_out; 864 memory slots) with narrower layers, so the daemon, the ring and every tool take it
unchanged.

Method: DAgger (Ross et al. 2011) with a distillation loss (Rusu et al. 2016, "Policy
distillation"):
* rollouts in the env exactly as ppo_gtrxl.py (the train split, the adversary mix of the
  teacher's own training, rings stepped like the daemon's); each episode is acted by the teacher
  with probability beta (linear from `beta_start` to `beta_end` over `beta_decay_epochs`),
  otherwise by the student, so the student is taught on the states its own actions lead to;
  the acting policy samples from its masked softmax with probability `sample_prob` per episode,
  else takes the argmax (what `gridsentry eval` and the daemon do);
* update: chunks of `chunk_len` steps with their M-step context (as ppo_gtrxl.py); the teacher's
  logits and value are recomputed on them with `forward_sequence` (no gradient), the student's
  with gradient; loss = KL(teacher || student) over the legal actions at temperature `tau`
  + `vf_coef` * (v_student - v_teacher)^2.
`--workers N` plays the rollouts on N workers (ray_rollout.DistillRolloutWorker: the teacher's
weights sent once, the student's every epoch; roles and samples from each worker's own seeded
generators) on Ray or in this process (`--ray-address inprocess`); the update is the same.
Logged per epoch: the KL, the argmax agreement on legal actions (teacher's argmax = student's),
the value error, and the episodes of each acting policy apart.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import pathlib
import sys
import time
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
import train_common as common  # noqa: E402
import train_loop as loop  # noqa: E402
import gtrxl  # noqa: E402


@dataclass
class Args(common.RunArgs, common.RolloutArgs):
    # run
    teacher: str = "models/adv_tppo.onnx"
    """the GTrXL model to distil (an exported .onnx with its card, or a checkpoint.pt)"""
    run_dir: str = "runs/distill"
    checkpoint_every: int = 5
    # stopping: whichever comes first (0 = no limit)
    epochs: int = 150
    # env (defaults: the teacher adv_tppo's training mix)
    max_steps: int = 0
    adversary: str = "none,random,models/adversary_train.onnx"
    adversary_weights: tuple = (1, 1, 1)
    schedule: str = "paper"
    reward: str = "score"
    """only for the logged episode figures (the loss does not use rewards)"""
    # rollouts
    num_envs: int = 8
    num_steps: int = 250
    beta_start: float = 1.0
    beta_end: float = 0.2
    beta_decay_epochs: int = 60
    sample_prob: float = 0.5
    """per episode: the acting policy samples from its masked softmax (else argmax)"""
    # update
    update_epochs: int = 4
    chunk_len: int = 125
    learning_rate: float = 1e-3
    anneal_lr: bool = True
    tau: float = 1.0
    vf_coef: float = 0.02
    """the teacher's values are returns of up to ~100: a small weight keeps the value error from
    dominating the shared layers (the daemon decides on the logits)"""
    max_grad_norm: float = 1.0
    # student network (the teacher's: 400 / d_head 128 / d_ff 400 / 200 / [200, 200])
    embed: int = 256
    shared: int = 128
    actor: tuple = (128, 128)
    critic: tuple = (128, 128)
    d_head: int = 64
    d_ff: int = 256
    gate_bias: float = 2.0
    alibi_slope: float = 1.0 / 256.0
    alibi_learned: bool = True
    # evaluation of the exported model (as ppo_gtrxl.py)
    eval_chronics: tuple = ()
    eval_adversaries: tuple = ("none", "random", "models/adversary_test.onnx")


def sha256(path: pathlib.Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def load_teacher(path: str, venv) -> gtrxl.GTrXLPolicy:
    teacher = common.init_policy(path, gtrxl.GTrXLPolicy, venv).eval()
    for p in teacher.parameters():
        p.requires_grad_(False)
    return teacher


def masked_log_softmax(logits: torch.Tensor, masks: torch.Tensor, tau: float) -> torch.Tensor:
    return torch.log_softmax(gtrxl.masked_logits(logits / tau, masks), dim=-1)


def pick(logits: torch.Tensor, masks: torch.Tensor, sample: torch.Tensor) -> torch.Tensor:
    """Per env: a sample of the masked softmax where `sample`, else the argmax over legal actions."""
    ml = gtrxl.masked_logits(logits, masks)
    drawn = torch.distributions.Categorical(logits=ml).sample()
    return torch.where(sample, drawn, ml.argmax(-1))


def train(args: Args) -> dict:
    run_dir = loop.start_run(args)

    venv = common.make_vec_env(args)
    teacher = load_teacher(args.teacher, venv)
    m = teacher.cfg.memory_slots
    n, t_len = args.num_envs, args.num_steps
    chunk, chunks = gtrxl.chunk_plan(n, t_len, args.chunk_len, args.num_minibatches)
    n_chunks = len(chunks)
    cfg = gtrxl.net_config(args, venv, memory_slots=m)
    student = gtrxl.GTrXLPolicy(cfg)
    optimizer = torch.optim.Adam(student.parameters(), lr=args.learning_rate, eps=1e-5)
    start_epoch, global_step, wall_before = 0, 0, 0.0
    if args.resume:
        start_epoch, global_step, wall_before = common.restore_checkpoint(args.resume, policy=student,
                                                                          optimizer=optimizer, net_cfg=cfg)
    teacher_spec = {"teacher_net": teacher.cfg.to_dict(), "sample_prob": float(args.sample_prob),
                    "teacher_weights": {k: v.detach().numpy() for k, v in teacher.state_dict().items()}}
    pool = common.rollout_pool(args, cfg, start_epoch, kind="distill", extra=teacher_spec)
    if pool is not None:
        n = pool.n_envs
        chunk, chunks = gtrxl.chunk_plan(n, t_len, args.chunk_len, args.num_minibatches)
        n_chunks = len(chunks)
    clock = common.Clock(wall_before)
    logger = common.Logger(run_dir, resume=bool(args.resume), tensorboard=args.tensorboard,
                           resume_step=global_step if args.resume else None)
    logger.text("settings", str(dataclasses.asdict(args)))
    n_teacher = sum(p.numel() for p in teacher.parameters())
    n_student = sum(p.numel() for p in student.parameters())
    print(f"teacher {n_teacher:,} parameters, student {n_student:,} ({n_teacher / n_student:.1f}x fewer)")

    obs = torch.from_numpy(venv.reset(copy=True))
    masks = torch.from_numpy(common.safe_masks(venv.action_masks()))
    ctx_obs = torch.zeros(n, m, cfg.obs_size)
    ctx_ep = torch.full((n, m), -1, dtype=torch.long)
    ep_id = torch.arange(n, dtype=torch.long)
    next_ep = n

    def draw_roles(k: int, beta: float):  # numpy's global RNG: its state is in the checkpoint
        return (torch.from_numpy(np.random.random(k) < beta),
                torch.from_numpy(np.random.random(k) < args.sample_prob))

    def beta_at(epoch: int) -> float:
        if args.beta_decay_epochs <= 0:
            return args.beta_end
        f = min(1.0, epoch / args.beta_decay_epochs)
        return args.beta_start + f * (args.beta_end - args.beta_start)

    teacher_acts, sampled = draw_roles(n, beta_at(start_epoch))
    seq_obs = torch.zeros(n, m + t_len, cfg.obs_size)
    seq_ep = torch.zeros(n, m + t_len, dtype=torch.long)
    b_masks = torch.zeros(t_len, n, cfg.n_actions, dtype=torch.bool)

    epoch = start_epoch
    bar = loop.progress_bar(args, start_epoch, "distill")
    while not loop.run_over(args, epoch, global_step, clock):
        loop.anneal_lr(args, optimizer, epoch)
        beta = beta_at(epoch)
        t0 = time.time()
        finished = {"teacher": [], "student": []}
        agree_roll, legal_steps = 0, 0
        student.eval()
        if pool is not None:
            r = pool.rollout(student, t_len, beta=beta)
            seq_obs, seq_ep = torch.from_numpy(r["seq_obs"]), torch.from_numpy(r["seq_ep"])
            b_masks.copy_(torch.from_numpy(r["masks"]))
            finished = {"teacher": r["finished_teacher"], "student": r["finished_student"]}
            agree_roll, legal_steps = r["agree"], r["legal_steps"]
            memory_len_mean = float(r["memory_len"].mean())
            pool.last = r
        else:
            s_ring = gtrxl.rebuild_ring(student, ctx_obs, ctx_ep, ep_id)
            t_ring = gtrxl.rebuild_ring(teacher, ctx_obs, ctx_ep, ep_id)
            seq_obs[:, :m], seq_ep[:, :m] = ctx_obs, ctx_ep
        for t in range(t_len if pool is None else 0):
            seq_obs[:, m + t], seq_ep[:, m + t], b_masks[t] = obs, ep_id, masks
            with torch.no_grad():
                t_logits, _, t_mem = teacher.step(obs, t_ring.memory, t_ring.length)
                s_logits, _, s_mem = student.step(obs, s_ring.memory, s_ring.length)
                t_best = gtrxl.masked_logits(t_logits, masks).argmax(-1)
                s_best = gtrxl.masked_logits(s_logits, masks).argmax(-1)
                agree_roll += int((t_best == s_best).sum())
                legal_steps += n
                action = torch.where(teacher_acts, pick(t_logits, masks, sampled), pick(s_logits, masks, sampled))
            t_ring.append(t_mem)
            s_ring.append(s_mem)
            o, _, d, infos = venv.step(action.numpy(), copy=True)
            done_idx = np.flatnonzero(d)
            for i in done_idx:
                finished["teacher" if bool(teacher_acts[i]) else "student"].append(infos[i])
                ep_id[i] = next_ep
                next_ep += 1
            if len(done_idx):
                new_t, new_s = draw_roles(len(done_idx), beta)
                teacher_acts[done_idx], sampled[done_idx] = new_t, new_s
            clear = torch.from_numpy(d.copy())
            t_ring.clear(clear)
            s_ring.clear(clear)
            obs = torch.from_numpy(o)
            masks = torch.from_numpy(common.safe_masks(venv.action_masks()))
        global_step += n * t_len
        if pool is None:
            ctx_obs, ctx_ep = seq_obs[:, t_len:].clone(), seq_ep[:, t_len:].clone()
            memory_len_mean = s_ring.length.float().mean().item()
        rollout_s = time.time() - t0

        # ---- targets: the teacher on every chunk (tokens seq[env, start : start + M + chunk])
        t1 = time.time()
        c_obs = gtrxl.chunk_tokens(seq_obs, chunks, m, chunk)
        c_ep = gtrxl.chunk_tokens(seq_ep, chunks, m, chunk)
        c_masks = gtrxl.chunk_steps(b_masks, chunks, chunk)
        with torch.no_grad():
            tl, tv = [], []
            for i in range(0, len(chunks), 4):
                lg, v = teacher.forward_sequence(c_obs[i : i + 4], c_ep[i : i + 4], n_query=chunk)
                tl.append(lg)
                tv.append(v)
            t_logits = torch.cat(tl)
            t_logp = masked_log_softmax(t_logits, c_masks, args.tau)
            t_best = gtrxl.masked_logits(t_logits, c_masks).argmax(-1)
            t_val = torch.cat(tv)
        teacher_s = time.time() - t1

        # ---- update
        t2 = time.time()
        student.train()
        per_mb = n_chunks // args.num_minibatches
        kls, vls = [], []
        for _ in range(args.update_epochs):
            perm = torch.randperm(n_chunks)
            for s in range(0, n_chunks, per_mb):
                idx = perm[s : s + per_mb]
                logits, value = student.forward_sequence(c_obs[idx], c_ep[idx], n_query=chunk)
                s_logp = masked_log_softmax(logits, c_masks[idx], args.tau)
                p_t = t_logp[idx].exp()
                kl = (p_t * (t_logp[idx] - s_logp)).masked_fill(~c_masks[idx], 0.0).sum(-1).mean()
                v_loss = F.mse_loss(value, t_val[idx])
                loss = kl * args.tau**2 + args.vf_coef * v_loss
                grad_norm = loop.optimizer_step(student, optimizer, loss, args.max_grad_norm)
                kls.append(kl.item())
                vls.append(v_loss.item())
        with torch.no_grad():  # agreement after the update, on this epoch's states
            student.eval()
            agree = 0
            for i in range(0, len(chunks), 4):
                lg, _ = student.forward_sequence(c_obs[i : i + 4], c_ep[i : i + 4], n_query=chunk)
                agree += int((gtrxl.masked_logits(lg, c_masks[i : i + 4]).argmax(-1) == t_best[i : i + 4]).sum())
        update_s = time.time() - t2
        epoch += 1
        tm, sm = common.episode_metrics(finished["teacher"]), common.episode_metrics(finished["student"])
        metrics = {
            "epoch": epoch,
            "distill/beta": beta,
            "distill/kl_first_pass": float(np.mean(kls[: args.num_minibatches])),
            "distill/kl_last_pass": float(np.mean(kls[-args.num_minibatches:])),
            "distill/value_mse_last_pass": float(np.mean(vls[-args.num_minibatches:])),
            "distill/argmax_agreement_rollout": agree_roll / max(1, legal_steps),
            "distill/argmax_agreement_after_update": agree / float(t_best.numel()),
            **{k.replace("charts/", "teacher_acting/"): v for k, v in tm.items()},
            **{k.replace("charts/", "student_acting/"): v for k, v in sm.items()},
            "charts/learning_rate": optimizer.param_groups[0]["lr"],
            "charts/memory_len_mean": memory_len_mean,
            "charts/alibi_slope": student.slope().item(),
            "losses/grad_norm": float(grad_norm),
            "time/rollout_s": rollout_s,
            "time/teacher_s": teacher_s,
            "time/update_s": update_s,
            "time/wall_s": clock.elapsed(),
            **(pool.metrics() if pool is not None else {}),
        }
        logger.log(global_step, metrics)

        def postfix():
            return dict(kl=common.bar_num(metrics['distill/kl_last_pass'], ".3f"),
                        agree=common.bar_num(metrics['distill/argmax_agreement_rollout'], ".3f"),
                        s_len=common.bar_num(sm['charts/episode_length']), t_len=common.bar_num(tm['charts/episode_length']))

        loop.end_epoch(args, run_dir, bar, postfix, policy=student, optimizer=optimizer, epoch=epoch,
                       global_step=global_step, clock=clock, net_cfg=cfg)
    wall, rollouts = loop.end_run(args, run_dir, bar, logger, pool, policy=student, optimizer=optimizer, epoch=epoch,
                                  global_step=global_step, clock=clock, net_cfg=cfg)
    teacher_path = pathlib.Path(args.teacher)
    teacher_card = teacher_path.with_suffix(".json")
    teacher_id = json.loads(teacher_card.read_text())["model_id"] if teacher_card.exists() else None
    notes = args.notes or (f"policy distillation (DAgger + KL) of {teacher_path.name} ({teacher_id}); "
                           f"{n_student:,} parameters against the teacher's {n_teacher:,}")
    notes = "; ".join(x for x in (notes, rollouts) if x)
    result = common.finish(args, venv, student, "tppo_small", epoch, global_step, wall, notes=notes)
    card_path = pathlib.Path(result["card"])
    card = json.loads(card_path.read_text())
    card["distillation"] = {
        "teacher": str(teacher_path), "teacher_model_id": teacher_id,
        "teacher_sha256": sha256(teacher_path) if teacher_path.suffix == ".onnx" else None,
        "teacher_parameters": n_teacher, "student_parameters": n_student,
        "method": ("DAgger: each episode acted by the teacher with probability beta (linear beta_start -> beta_end "
                   "over beta_decay_epochs), else by the student; loss KL(teacher || student) over legal actions "
                   "at temperature tau + vf_coef * (v_student - v_teacher)^2 on the teacher's recomputed "
                   "forward_sequence; tools/train/distill_gtrxl.py"),
        "final_epoch_metrics": {k: v for k, v in metrics.items() if k.startswith("distill/")} if epoch > start_epoch
        else None,
    }
    card_path.write_text(json.dumps(card, indent=2) + "\n")
    return result


if __name__ == "__main__":
    result = train(common.parse_args(Args, description=__doc__))
    print(result["onnx"], result["card"])
