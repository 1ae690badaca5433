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
import gtrxl  # noqa: E402


@dataclass
class Args(common.PpoArgs, common.RolloutArgs):
    # run
    run_dir: str = "runs/tppo"
    # PPO (paper: 2,000 steps per epoch, 10 updates, γ 0.99, clip 0.2)
    chunk_len: int = 0
    """steps per training sequence (0 = the whole rollout of an env); must divide num_steps"""
    learning_rate: float = 2.5e-4
    # network (paper: 400 / one block / 200 / [200, 200]; M = 864)
    d_head: int = 128
    d_ff: int = 400
    memory_slots: int = 864
    gate_bias: float = 2.0
    alibi_slope: float = 1.0 / 256.0
    alibi_learned: bool = True


def train(args: Args) -> dict:
    if not (args.epochs or args.total_steps or args.max_wall_s):
        raise SystemExit("set --epochs, --total-steps or --max-wall-s")
    torch.set_num_threads(args.threads)
    np.random.seed(args.seed)
    torch.manual_seed(args.seed)
    run_dir = pathlib.Path(args.run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)

    venv = common.make_vec_env(args)
    n, t_len, m = args.num_envs, args.num_steps, args.memory_slots
    chunk, chunks = gtrxl.chunk_plan(n, t_len, args.chunk_len, args.num_minibatches)
    n_chunks = len(chunks)
    batch = n * t_len
    cfg = gtrxl.net_config(args, venv)
    policy = gtrxl.GTrXLPolicy(cfg)
    if args.init_from and not args.resume:
        policy = common.init_policy(args.init_from, gtrxl.GTrXLPolicy, venv)
        cfg = policy.cfg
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
    bar = None
    if args.progress:
        from tqdm import tqdm

        bar = tqdm(total=args.epochs or None, initial=start_epoch, desc="tppo", unit="epoch")
    while True:
        if args.epochs and epoch >= args.epochs:
            break
        if args.total_steps and global_step >= args.total_steps:
            break
        if args.max_wall_s and clock.elapsed() >= args.max_wall_s:
            break
        if args.anneal_lr and args.epochs:
            optimizer.param_groups[0]["lr"] = args.learning_rate * (1.0 - epoch / args.epochs)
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
        clipfracs, passes = [], 0
        first_ratio_dev = None
        for _ in range(args.update_epochs):
            perm = torch.randperm(n_chunks)
            for s in range(0, n_chunks, per_mb):
                idx = perm[s : s + per_mb]
                logits, value = policy.forward_sequence(c_obs[idx], c_ep[idx], n_query=chunk)
                dist = Categorical(logits=gtrxl.masked_logits(logits, c_masks[idx]))
                logp = dist.log_prob(c_act[idx])
                entropy = dist.entropy().mean()
                log_ratio = logp - c_logp[idx]
                ratio = log_ratio.exp()
                with torch.no_grad():
                    if first_ratio_dev is None:  # before any step: recomputed == rollout (≈ 0)
                        first_ratio_dev = log_ratio.abs().max().item()
                    old_approx_kl = (-log_ratio).mean()
                    approx_kl = ((ratio - 1) - log_ratio).mean()
                    clipfracs.append(((ratio - 1.0).abs() > args.clip_coef).float().mean().item())
                a = c_adv[idx]
                if args.norm_adv and a.numel() > 1:
                    a = (a - a.mean()) / (a.std() + 1e-8)
                pg_loss = torch.max(-a * ratio, -a * ratio.clamp(1 - args.clip_coef, 1 + args.clip_coef)).mean()
                if args.clip_vloss:
                    v_clip = c_val[idx] + (value - c_val[idx]).clamp(-args.clip_coef, args.clip_coef)
                    v_loss = 0.5 * torch.max((value - c_ret[idx]) ** 2, (v_clip - c_ret[idx]) ** 2).mean()
                else:
                    v_loss = 0.5 * ((value - c_ret[idx]) ** 2).mean()
                loss = pg_loss - args.ent_coef * entropy + args.vf_coef * v_loss
                optimizer.zero_grad()
                loss.backward()
                grad_norm = torch.nn.utils.clip_grad_norm_(policy.parameters(), args.max_grad_norm)
                optimizer.step()
            passes += 1
            if args.target_kl and approx_kl > args.target_kl:
                break
        update_s = time.time() - t1
        epoch += 1
        metrics = {
            "epoch": epoch,
            **common.episode_metrics(finished),
            "charts/rollout_reward_mean": b_rew.mean().item(),
            "charts/legal_actions_mean": b_masks.float().sum(-1).mean().item(),
            "charts/illegal_steps": illegal,
            "charts/learning_rate": optimizer.param_groups[0]["lr"],
            "charts/memory_len_mean": memory_len_mean,
            "charts/alibi_slope": policy.slope().item(),
            "losses/policy_loss": pg_loss.item(),
            "losses/value_loss": v_loss.item(),
            "losses/entropy": entropy.item(),
            "losses/old_approx_kl": old_approx_kl.item(),
            "losses/approx_kl": approx_kl.item(),
            "losses/clipfrac": float(np.mean(clipfracs)),
            "losses/grad_norm": float(grad_norm),
            "losses/explained_variance": common.explained_variance(b_val.numpy().ravel(), ret.numpy().ravel()),
            "losses/update_passes": passes,
            "losses/first_logratio_absmax": first_ratio_dev,
            "time/rollout_s": rollout_s,
            "time/update_s": update_s,
            "time/sps": batch / (rollout_s + update_s),
            "time/wall_s": clock.elapsed(),
            **(pool.metrics() if pool is not None else {}),
        }
        logger.log(global_step, metrics)
        if bar is not None:
            bar.update(1)
            bar.set_postfix(steps=common.bar_num(global_step),
                            ep_len=common.bar_num(metrics['charts/episode_length']),
                            score=common.bar_num(metrics['charts/episodic_score'], ".1f"))
        if args.checkpoint_every and epoch % args.checkpoint_every == 0:
            common.save_checkpoint(run_dir / "checkpoint.pt", policy=policy, optimizer=optimizer, epoch=epoch,
                                   global_step=global_step, wall_time_s=clock.elapsed(), args=args, net_cfg=cfg)
    if bar is not None:
        bar.close()
    wall = clock.elapsed()
    common.save_checkpoint(run_dir / "checkpoint.pt", policy=policy, optimizer=optimizer, epoch=epoch,
                           global_step=global_step, wall_time_s=wall, args=args, net_cfg=cfg)
    logger.close()
    notes = None
    if pool is not None:
        pool.close()
        notes = "; ".join(x for x in (args.notes, pool.describe()) if x)
    return common.finish(args, venv, policy, "tppo", epoch, global_step, wall, notes=notes)


if __name__ == "__main__":
    result = train(common.parse_args(Args, description=__doc__))
    print(result["onnx"], result["card"])
