"""TPPO: PPO with the GTrXL actor-critic (gtrxl.GTrXLPolicy) on the gridsentry env.

    .venv/bin/python tools/train/ppo_gtrxl.py --epochs 1 --num-envs 2 --num-steps 80 --chunk-len 40 --run-dir runs/smoke/tppo
    .venv/bin/python tools/train/ppo_gtrxl.py --max-wall-s 600 --run-dir runs/tppo --out runs/tppo/model.onnx
(replacing a shipped model under models/ needs --force)

How the memory is handled (the ONNX contract of gtrxl.py, newest slot last):
* each env keeps a context of its last M observations (with their episode ids);
* at the start of every epoch the ring of each env is REBUILT from that context with the current
  weights (k ‖ v of the current episode's past steps), and the rollout then runs step by step on
  the ring exactly as the daemon does (append memory_out after each step, clear on reset);
* the update recomputes keys and values from the observations (`forward_sequence`: the context
  + the rollout, causal window of M steps, no attention across a reset, memory stop-gradient).
  Because the weights do not change during a rollout, the rollout's log-probabilities are those
  of the recomputed forward at the old weights (tested in tools/tests/test_gtrxl.py), so the PPO
  ratio starts at exactly 1.
Minibatches are chunks of `chunk_len` consecutive steps of one env (with their M-step context),
shuffled; everything else is as ppo.py. `--workers N` plays the rollout on N workers
(ray_rollout.GTrXLRolloutWorker: each keeps its envs' contexts and rings, as above) on Ray or in
this process (`--ray-address inprocess`); the update is the same.
"""
from __future__ import annotations

import dataclasses
import pathlib
import sys
import time
from dataclasses import dataclass

import numpy as np
import torch
from torch.distributions import Categorical

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
import train_common as common  # noqa: E402
import train_loop as loop  # noqa: E402
import gtrxl  # noqa: E402


@dataclass
class Args(common.PpoArgs, common.RolloutArgs):
    # run
    run_dir: str = "runs/tppo"
    # PPO (paper: 2,000 steps per epoch, 10 updates, γ 0.99, clip 0.2)
    chunk_len: int = 0
    """steps per training sequence (0 = the whole rollout of an env); must divide num_steps"""
    learning_rate: float = 2.5e-4
    anchor_kl_coef: float = 0.0
    """with --init-from: weight of KL(the starting policy ‖ the policy) over each minibatch's states, added to
    the loss to keep a fine-tune near the policy it started from (0 = off)"""
    # network (paper: 400 / one block / 200 / [200, 200]; M = 864)
    d_head: int = 128
    d_ff: int = 400
    memory_slots: int = 864
    gate_bias: float = 2.0
    alibi_slope: float = 1.0 / 256.0
    alibi_learned: bool = True


def train(args: Args) -> dict:
    run_dir = loop.start_run(args)
    generated = common.generated_data(args)  # before the run: a dataset git does not track needs --dataset-command

    venv = common.make_vec_env(args)
    n, t_len = args.num_envs, args.num_steps
    chunk, chunks = gtrxl.chunk_plan(n, t_len, args.chunk_len, args.num_minibatches)
    n_chunks = len(chunks)
    batch = n * t_len
    cfg = common.resumed_net(args) or gtrxl.net_config(args, venv)
    policy = gtrxl.GTrXLPolicy(cfg)
    if args.init_from and not args.resume:
        policy = common.init_policy(args.init_from, gtrxl.GTrXLPolicy, venv)
        cfg = policy.cfg
    m = cfg.memory_slots
    anchor = loop.anchor_policy(args, gtrxl.GTrXLPolicy, venv)
    optimizer = torch.optim.Adam(policy.parameters(), lr=args.learning_rate, eps=1e-5)
    start_epoch, global_step, wall_before = 0, 0, 0.0
    if args.resume:
        start_epoch, global_step, wall_before = common.restore_checkpoint(args.resume, policy=policy,
                                                                          optimizer=optimizer)
    pool = common.rollout_pool(args, cfg, start_epoch, kind="gtrxl")  # --workers: rollouts on Ray (or in process)
    if pool is not None:
        n = pool.n_envs
        chunk, chunks = gtrxl.chunk_plan(n, t_len, args.chunk_len, args.num_minibatches)
        n_chunks = len(chunks)
        batch = n * t_len
    clock = common.Clock(wall_before)
    logger = common.Logger(run_dir, resume=bool(args.resume), tensorboard=args.tensorboard,
                           resume_step=global_step if args.resume else None)
    logger.text("settings", str(dataclasses.asdict(args)))

    obs = torch.from_numpy(venv.reset(copy=True))
    masks = torch.from_numpy(common.safe_masks(venv.action_masks()))
    # per env: the last M observations and their episode ids (−1: none), the current episode id
    ctx_obs = torch.zeros(n, m, cfg.obs_size)
    ctx_ep = torch.full((n, m), -1, dtype=torch.long)
    ep_id = torch.arange(n, dtype=torch.long)
    next_ep = n

    seq_obs = torch.zeros(n, m + t_len, cfg.obs_size)
    seq_ep = torch.zeros(n, m + t_len, dtype=torch.long)
    b_masks = torch.zeros(t_len, n, cfg.n_actions, dtype=torch.bool)
    b_act = torch.zeros(t_len, n, dtype=torch.long)
    b_logp = torch.zeros(t_len, n)
    b_val = torch.zeros(t_len, n)
    b_rew = torch.zeros(t_len, n)
    b_done = torch.zeros(t_len, n)

    epoch = start_epoch
    bar = loop.progress_bar(args, start_epoch, "tppo")
    while not loop.run_over(args, epoch, global_step, clock):
        loop.anneal_lr(args, optimizer, epoch)
        t0 = time.time()
        finished, illegal = [], 0
        policy.eval()
        if pool is not None:
            r = pool.rollout(policy, t_len)
            seq_obs, seq_ep = torch.from_numpy(r["seq_obs"]), torch.from_numpy(r["seq_ep"])
            for buf, key in ((b_masks, "masks"), (b_act, "act"), (b_logp, "logp"), (b_val, "val"), (b_rew, "rew"),
                             (b_done, "done")):
                buf.copy_(torch.from_numpy(r[key]))
            finished, illegal, next_value = r["finished"], r["illegal"], torch.from_numpy(r["next_value"])
            memory_len_mean = float(r["memory_len"].mean())
            pool.last = r
        else:
            ring = gtrxl.rebuild_ring(policy, ctx_obs, ctx_ep, ep_id)
            seq_obs[:, :m], seq_ep[:, :m] = ctx_obs, ctx_ep
        for t in range(t_len if pool is None else 0):
            seq_obs[:, m + t], seq_ep[:, m + t], b_masks[t] = obs, ep_id, masks
            with torch.no_grad():
                logits, value, mem_out = policy.step(obs, ring.memory, ring.length)
                dist = Categorical(logits=gtrxl.masked_logits(logits, masks))
                action = dist.sample()
            b_act[t], b_logp[t], b_val[t] = action, dist.log_prob(action), value
            ring.append(mem_out)
            o, r, d, infos = venv.step(action.numpy(), copy=True)
            rew = common.step_reward(args.reward, r, infos, args.reward_scale)
            for i in np.flatnonzero(d):
                info = infos[i]
                finished.append(info)
                if info["truncated"]:  # end of chronic / max_steps: bootstrap V(final obs) on the ring
                    fo = torch.from_numpy(np.asarray(info["final_obs"], np.float32))[None]
                    with torch.no_grad():
                        _, v_final, _ = policy.step(fo, ring.memory[i : i + 1], ring.length[i : i + 1])
                    rew[i] += args.gamma * float(v_final[0])
                ep_id[i] = next_ep
                next_ep += 1
            illegal += sum(bool(i["is_illegal"]) for i in infos)
            ring.clear(torch.from_numpy(d.copy()))
            b_rew[t] = torch.from_numpy(rew)
            b_done[t] = torch.from_numpy(d.astype(np.float32))
            obs = torch.from_numpy(o)
            masks = torch.from_numpy(common.safe_masks(venv.action_masks()))
        global_step += batch
        if pool is None:
            with torch.no_grad():
                _, next_value, _ = policy.step(obs, ring.memory, ring.length)
            memory_len_mean = ring.length.float().mean().item()
            ctx_obs, ctx_ep = seq_obs[:, t_len:].clone(), seq_ep[:, t_len:].clone()
        adv, ret = common.gae(b_rew, b_val, b_done, next_value, args.gamma, args.gae_lambda)
        rollout_s = time.time() - t0

        # ---- update on chunks [env, start]: tokens seq[env, start : start + M + chunk]
        t1 = time.time()
        policy.train()
        per_mb = n_chunks // args.num_minibatches
        c_obs = gtrxl.chunk_tokens(seq_obs, chunks, m, chunk)  # [C, M+chunk, OBS]
        c_ep = gtrxl.chunk_tokens(seq_ep, chunks, m, chunk)

        def take(x):  # [T, N, ...] → [C, chunk, ...]
            return gtrxl.chunk_steps(x, chunks, chunk)

        c_masks, c_act, c_logp, c_val = take(b_masks), take(b_act), take(b_logp), take(b_val)
        c_adv, c_ret = take(adv), take(ret)
        first_ratio_dev = None

        def minibatch_loss(idx):
            nonlocal first_ratio_dev
            logits, value = policy.forward_sequence(c_obs[idx], c_ep[idx], n_query=chunk)
            loss, parts = loop.ppo_loss(args, logits, value, c_masks[idx], c_act[idx], c_logp[idx], c_adv[idx],
                                        c_val[idx], c_ret[idx])
            if anchor is not None:
                with torch.no_grad():
                    anchor_logits, _ = anchor.forward_sequence(c_obs[idx], c_ep[idx], n_query=chunk)
                parts["anchor_kl"] = loop.anchor_kl(anchor_logits, logits, c_masks[idx])
                loss = loss + args.anchor_kl_coef * parts["anchor_kl"]
            if first_ratio_dev is None:  # before any step: recomputed == rollout (≈ 0)
                first_ratio_dev = parts["log_ratio"].abs().max().item()
            return loss, parts

        update = loop.ppo_update(args, policy, optimizer, n_chunks, per_mb, minibatch_loss,
                                 critic_only=loop.critic_warmup(args, epoch))
        update_s = time.time() - t1
        epoch += 1
        metrics = {
            "epoch": epoch,
            **loop.protagonist_charts(finished, b_rew, b_masks, illegal, optimizer),
            "charts/memory_len_mean": memory_len_mean,
            "charts/alibi_slope": policy.slope().item(),
            **loop.loss_metrics(update, common.explained_variance(b_val.numpy().ravel(), ret.numpy().ravel())),
            "losses/first_logratio_absmax": first_ratio_dev,
            **loop.time_metrics(rollout_s, update_s, batch, clock, pool),
        }
        logger.log(global_step, metrics)
        loop.end_epoch(args, run_dir, bar, lambda: loop.protagonist_postfix(global_step, metrics), policy=policy,
                       optimizer=optimizer, epoch=epoch, global_step=global_step, clock=clock, net_cfg=cfg)
    wall, rollouts = loop.end_run(args, run_dir, bar, logger, pool, policy=policy, optimizer=optimizer, epoch=epoch,
                                  global_step=global_step, clock=clock, net_cfg=cfg)
    return common.finish(args, venv, policy, "tppo", epoch, global_step, wall, notes=loop.run_notes(args, rollouts),
                         generated=generated)


if __name__ == "__main__":
    result = train(common.parse_args(Args, description=__doc__))
    print(result["onnx"], result["card"])
