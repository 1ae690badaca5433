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
`--teacher planner:MODEL:CONFIG` distils the guarded daemon instead (the decisions of `gridsentry eval
--agent MODEL --guard --config CONFIG`, e.g. config/planner.toml's planner): the env's expert
(`VecEnv.expert_actions()`, the bindings' `expert` config: the daemon core itself, its GTrXL ring
stepped on every step the env plays) labels every visited state, and acts on the teacher's
episodes (its decision is deterministic: `sample_prob` only makes the student's episodes sample);
loss = cross-entropy over the legal actions on the planner's index (hard labels; a label outside
the env's mask, if any, is left out and counted). A planner gives no value: the critic gets no
loss, so its head keeps the weights it starts from (`--init-from`) while the shared layers under
it move. With `--init-from` (an exported .onnx with its card, or a checkpoint) the student starts
from those weights (its network sizes are the card's). No rollout workers with a planner.
`--workers N` plays the rollouts on N workers (ray_rollout.DistillRolloutWorker: the teacher's
weights sent once, the student's every epoch; roles and samples from each worker's own seeded
generators) on Ray or in this process (`--ray-address inprocess`); the update is the same.
Logged per epoch: the KL, the argmax agreement on legal actions (teacher's argmax = student's),
the value error, and the episodes of each acting policy apart.
"""
from __future__ import annotations

import csv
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
    """the GTrXL model to distil (an exported .onnx with its card, or a checkpoint.pt), or
    planner:MODEL:CONFIG, the daemon `gridsentry eval --agent MODEL --guard --config CONFIG` runs"""
    init_from: str = ""
    """start the student from these weights (an exported .onnx with its card, or a checkpoint.pt); its sizes win"""
    run_dir: str = "runs/distill"
    checkpoint_every: int = 5
    # stopping: whichever comes first (0 = no limit)
    epochs: int = 150
    # env (defaults: the teacher adv_tppo's training mix)
    dataset_command: str = ""
    """the command that generates `dataset` when git does not track it (e.g. /tmp/gen/...: the card's
    generated_data, with the folder's fingerprint, so tools/check_cards.py --generated can re-run its cells)"""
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
    memory_slots: int = 864
    """the student's memory with a planner teacher (a network teacher: its own)"""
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


def last_logged(path: pathlib.Path, prefix: str) -> dict | None:
    """The last row of a run's metrics.csv, its columns starting with `prefix`."""
    rows = list(csv.DictReader(path.open())) if path.exists() else []
    return {k: float(v) for k, v in rows[-1].items() if k.startswith(prefix) and v != ""} if rows else None


def masked_log_softmax(logits: torch.Tensor, masks: torch.Tensor, tau: float) -> torch.Tensor:
    return torch.log_softmax(gtrxl.masked_logits(logits / tau, masks), dim=-1)


def pick(logits: torch.Tensor, masks: torch.Tensor, sample: torch.Tensor) -> torch.Tensor:
    """Per env: a sample of the masked softmax where `sample`, else the argmax over legal actions."""
    ml = gtrxl.masked_logits(logits, masks)
    drawn = torch.distributions.Categorical(logits=ml).sample()
    return torch.where(sample, drawn, ml.argmax(-1))


PLANNER = "planner:"


class NetTeacher:
    """A GTrXL network as the teacher: it acts with its own ring, and its masked softmax at
    temperature `tau` (KL) and value are the targets, recomputed on the chunks."""
    kind = "kl"

    def __init__(self, path: str, venv):
        self.net = load_teacher(path, venv)
        self.memory_slots = self.net.cfg.memory_slots
        self.parameters = sum(p.numel() for p in self.net.parameters())

    def start_rollout(self, ctx_obs, ctx_ep, ep_id):
        self.ring = gtrxl.rebuild_ring(self.net, ctx_obs, ctx_ep, ep_id)

    def act(self, obs, masks, sampled):
        """(its argmax over the legal actions, the action it takes) in each env."""
        with torch.no_grad():
            logits, _, mem = self.net.step(obs, self.ring.memory, self.ring.length)
        self.ring.append(mem)
        return gtrxl.masked_logits(logits, masks).argmax(-1), pick(logits, masks, sampled)

    def after_step(self, clear):
        self.ring.clear(clear)

    def targets(self, args, c_obs, c_ep, c_masks, c_labels, chunk) -> dict:
        with torch.no_grad():
            tl, tv = [], []
            for i in range(0, len(c_obs), 4):
                lg, v = self.net.forward_sequence(c_obs[i : i + 4], c_ep[i : i + 4], n_query=chunk)
                tl.append(lg)
                tv.append(v)
            t_logits = torch.cat(tl)
        return {"logp": masked_log_softmax(t_logits, c_masks, args.tau),
                "best": gtrxl.masked_logits(t_logits, c_masks).argmax(-1), "value": torch.cat(tv)}

    algo = "tppo_small"

    def describe(self, args, n_student: int):
        """The card's default notes and its `distillation` section."""
        path = pathlib.Path(args.teacher)
        card = path.with_suffix(".json")
        model_id = json.loads(card.read_text())["model_id"] if card.exists() else None
        notes = (f"policy distillation (DAgger + KL) of {path.name} ({model_id}); "
                 f"{n_student:,} parameters against the teacher's {self.parameters:,}")
        return notes, {
            "teacher": str(path), "teacher_model_id": model_id,
            "teacher_sha256": sha256(path) if path.suffix == ".onnx" else None, "teacher_parameters": self.parameters,
            "method": ("DAgger: each episode acted by the teacher with probability beta (linear beta_start -> "
                       "beta_end over beta_decay_epochs), else by the student; loss KL(teacher || student) over legal "
                       "actions at temperature tau + vf_coef * (v_student - v_teacher)^2 on the teacher's recomputed "
                       "forward_sequence; tools/train/distill_gtrxl.py"),
        }

    def loss(self, args, t, idx, logits, value, masks):
        """(loss, the distillation term, the value error) on chunks `idx`."""
        s_logp = masked_log_softmax(logits, masks, args.tau)
        t_logp = t["logp"][idx]
        kl = (t_logp.exp() * (t_logp - s_logp)).masked_fill(~masks, 0.0).sum(-1).mean()
        v_loss = F.mse_loss(value, t["value"][idx])
        return kl * args.tau**2 + args.vf_coef * v_loss, kl, v_loss


class PlannerTeacher:
    """The guarded daemon as the teacher (`planner:MODEL:CONFIG`): the env's expert labels every
    state (`VecEnv.expert_actions()`) and acts with that label; cross-entropy on the label."""
    kind = "ce"

    def __init__(self, spec: str, memory_slots: int):
        model, sep, config = spec[len(PLANNER):].partition(":")
        if not model or not sep or not config:
            raise SystemExit(f"--teacher {spec!r}: expected planner:MODEL.onnx:CONFIG.toml")
        self.model, self.config = model, config
        self.memory_slots = memory_slots
        self.parameters = None

    def expert(self) -> dict:
        return {"model": str(pathlib.Path(self.model).resolve()), "config": str(pathlib.Path(self.config).resolve()),
                "guard": True}

    def start_rollout(self, ctx_obs, ctx_ep, ep_id):
        pass

    def act(self, obs, masks, sampled):
        label = torch.from_numpy(self.venv.expert_actions())
        return label, label

    def after_step(self, clear):
        pass

    def targets(self, args, c_obs, c_ep, c_masks, c_labels, chunk) -> dict:
        legal = c_masks.gather(-1, c_labels[..., None]).squeeze(-1)
        return {"best": c_labels, "legal": legal, "outside_mask": int((~legal).sum())}

    algo = "tppo_planner"

    def describe(self, args, n_student: int):
        model, config = pathlib.Path(self.model), pathlib.Path(self.config)
        card = model.with_suffix(".json")
        model_id = json.loads(card.read_text())["model_id"] if card.exists() else None
        return (f"DAgger distillation of the guarded daemon (gridsentry eval --agent {model} --guard --config "
                f"{config}) into a GTrXL of {n_student:,} parameters"), {
            "teacher": args.teacher, "teacher_model": str(model), "teacher_model_id": model_id,
            "teacher_sha256": sha256(model) if model.suffix == ".onnx" else None,
            "teacher_config": str(config), "teacher_config_sha256": sha256(config),
            "teacher_decides_as": f"gridsentry eval --agent {model} --guard --config {config}",
            "method": ("DAgger: each episode acted by the guarded daemon (the bindings' expert, VecEnv.expert_actions) "
                       "with probability beta (linear beta_start -> beta_end over beta_decay_epochs), else by the "
                       "student; every visited state labelled with the daemon's table index; loss = cross-entropy "
                       "over the legal actions on that index (hard labels); no value target: the critic gets no "
                       "loss (its head keeps its initial weights); tools/train/distill_gtrxl.py"),
        }

    def loss(self, args, t, idx, logits, value, masks):
        s_logp = masked_log_softmax(logits, masks, 1.0)
        legal = t["legal"][idx]
        nll = -s_logp.gather(-1, t["best"][idx][..., None]).squeeze(-1)
        ce = torch.where(legal, nll, torch.zeros_like(nll)).sum() / legal.sum().clamp(min=1)
        return ce, ce, torch.zeros(())


def train(args: Args) -> dict:
    generated = common.generated_data(args)  # before the run: a dataset without its command is refused now
    run_dir = loop.start_run(args)

    if args.teacher.startswith(PLANNER):
        if args.workers:
            raise SystemExit("--teacher planner:...: the daemon labels in the env, no rollout workers (--workers 0)")
        import gridsentry

        teacher = PlannerTeacher(args.teacher, args.memory_slots)
        venv = gridsentry.VecEnv({**common.env_config(args), "expert": teacher.expert()}, args.num_envs,
                                 seed=args.seed)
        teacher.venv = venv
    else:
        venv = common.make_vec_env(args)
        teacher = NetTeacher(args.teacher, venv)
    m = teacher.memory_slots
    n, t_len = args.num_envs, args.num_steps
    chunk, chunks = gtrxl.chunk_plan(n, t_len, args.chunk_len, args.num_minibatches)
    n_chunks = len(chunks)
    if args.init_from:
        student = common.init_policy(args.init_from, gtrxl.GTrXLPolicy, venv)
        cfg = student.cfg
        if cfg.memory_slots != m:
            raise SystemExit(f"--init-from {args.init_from}: {cfg.memory_slots} memory slots, the teacher's {m}")
    else:
        cfg = gtrxl.net_config(args, venv, memory_slots=m)
        student = gtrxl.GTrXLPolicy(cfg)
    optimizer = torch.optim.Adam(student.parameters(), lr=args.learning_rate, eps=1e-5)
    start_epoch, global_step, wall_before = 0, 0, 0.0
    if args.resume:
        start_epoch, global_step, wall_before = common.restore_checkpoint(args.resume, policy=student,
                                                                          optimizer=optimizer, net_cfg=cfg)
    pool = None
    if isinstance(teacher, NetTeacher):
        teacher_spec = {"teacher_net": teacher.net.cfg.to_dict(), "sample_prob": float(args.sample_prob),
                        "teacher_weights": {k: v.detach().numpy() for k, v in teacher.net.state_dict().items()}}
        pool = common.rollout_pool(args, cfg, start_epoch, kind="distill", extra=teacher_spec)
    if pool is not None:
        n = pool.n_envs
        chunk, chunks = gtrxl.chunk_plan(n, t_len, args.chunk_len, args.num_minibatches)
        n_chunks = len(chunks)
    clock = common.Clock(wall_before)
    logger = common.Logger(run_dir, resume=bool(args.resume), tensorboard=args.tensorboard,
                           resume_step=global_step if args.resume else None)
    logger.text("settings", str(dataclasses.asdict(args)))
    n_teacher = teacher.parameters
    n_student = sum(p.numel() for p in student.parameters())
    if n_teacher:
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
    b_labels = torch.zeros(t_len, n, dtype=torch.long)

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
            teacher.start_rollout(ctx_obs, ctx_ep, ep_id)
            seq_obs[:, :m], seq_ep[:, :m] = ctx_obs, ctx_ep
        for t in range(t_len if pool is None else 0):
            seq_obs[:, m + t], seq_ep[:, m + t], b_masks[t] = obs, ep_id, masks
            t_best, t_action = teacher.act(obs, masks, sampled)
            b_labels[t] = t_best
            with torch.no_grad():
                s_logits, _, s_mem = student.step(obs, s_ring.memory, s_ring.length)
                s_best = gtrxl.masked_logits(s_logits, masks).argmax(-1)
                agree_roll += int((t_best == s_best).sum())
                legal_steps += n
                action = torch.where(teacher_acts, t_action, pick(s_logits, masks, sampled))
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
            teacher.after_step(clear)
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
        targets = teacher.targets(args, c_obs, c_ep, c_masks, gtrxl.chunk_steps(b_labels, chunks, chunk), chunk)
        t_best = targets["best"]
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
                loss, kl, v_loss = teacher.loss(args, targets, idx, logits, value, c_masks[idx])
                grad_norm = loop.optimizer_step(student, optimizer, loss, args.max_grad_norm)
                kls.append(kl.item())
                vls.append(v_loss.item())
        with torch.no_grad():  # agreement after the update, on this epoch's states
            student.eval()
            agree, agree_acting = 0, 0
            for i in range(0, len(chunks), 4):
                lg, _ = student.forward_sequence(c_obs[i : i + 4], c_ep[i : i + 4], n_query=chunk)
                same = gtrxl.masked_logits(lg, c_masks[i : i + 4]).argmax(-1) == t_best[i : i + 4]
                agree += int(same.sum())
                agree_acting += int((same & (t_best[i : i + 4] != 0)).sum())
        update_s = time.time() - t2
        epoch += 1
        tm, sm = common.episode_metrics(finished["teacher"]), common.episode_metrics(finished["student"])
        metrics = {
            "epoch": epoch,
            "distill/beta": beta,
            f"distill/{teacher.kind}_first_pass": float(np.mean(kls[: args.num_minibatches])),
            f"distill/{teacher.kind}_last_pass": float(np.mean(kls[-args.num_minibatches:])),
            **({"distill/value_mse_last_pass": float(np.mean(vls[-args.num_minibatches:]))}
               if isinstance(teacher, NetTeacher) else {"distill/labels_outside_mask": targets["outside_mask"]}),
            "distill/argmax_agreement_rollout": agree_roll / max(1, legal_steps),
            "distill/argmax_agreement_after_update": agree / float(t_best.numel()),
            # on the states where the teacher's choice is an action (not index 0, do nothing)
            "distill/agreement_where_teacher_acts": agree_acting / max(1, int((t_best != 0).sum())),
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
            return dict(loss=common.bar_num(metrics[f'distill/{teacher.kind}_last_pass'], ".3f"),
                        agree=common.bar_num(metrics['distill/argmax_agreement_rollout'], ".3f"),
                        s_len=common.bar_num(sm['charts/episode_length']), t_len=common.bar_num(tm['charts/episode_length']))

        loop.end_epoch(args, run_dir, bar, postfix, policy=student, optimizer=optimizer, epoch=epoch,
                       global_step=global_step, clock=clock, net_cfg=cfg)
    wall, rollouts = loop.end_run(args, run_dir, bar, logger, pool, policy=student, optimizer=optimizer, epoch=epoch,
                                  global_step=global_step, clock=clock, net_cfg=cfg)
    notes, section = teacher.describe(args, n_student)
    notes = "; ".join(x for x in (args.notes or notes, rollouts) if x)
    result = common.finish(args, venv, student, teacher.algo, epoch, global_step, wall, notes=notes,
                           generated=generated)
    card_path = pathlib.Path(result["card"])
    card = json.loads(card_path.read_text())
    card["distillation"] = {
        **section, "student_parameters": n_student,
        "student_initialised_from": args.init_from or None,
        # (a resumed run that had no epoch left: the last ones logged)
        "final_epoch_metrics": ({k: v for k, v in metrics.items() if k.startswith("distill/")} if epoch > start_epoch
                                else last_logged(run_dir / "metrics.csv", "distill/")),
    }
    card_path.write_text(json.dumps(card, indent=2) + "\n")
    return result


if __name__ == "__main__":
    result = train(common.parse_args(Args, description=__doc__))
    print(result["onnx"], result["card"])
