"""PPO with a feed-forward actor-critic on the gridsentry L2RPN env (CleanRL style).

    .venv/bin/python tools/train/ppo.py --epochs 1 --num-envs 2 --num-steps 100 --run-dir runs/smoke/ppo
    .venv/bin/python tools/train/ppo.py --epochs 50 --run-dir runs/ppo50 --out runs/ppo50/model.onnx
(the first is the smoke scale, about a minute; replacing a shipped model under models/ needs --force)

Rollouts on `gridsentry.VecEnv` (the Rust env; observation encoder and action table come from
it), illegal actions masked before sampling, clipped objective, GAE, every metric of every epoch
to <run_dir>/metrics.csv and TensorBoard (<run_dir>/tb), a checkpoint every `checkpoint_every`
epochs (`--resume <run_dir>/checkpoint.pt`), and at the end the ONNX export + model card.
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
    run_dir: str = "runs/ppo"


def net_config(args: Args, venv) -> gtrxl.NetConfig:
    return gtrxl.NetConfig(obs_size=venv.obs_size, n_actions=venv.n_actions, embed=args.embed,
                           shared=args.shared, actor=tuple(args.actor), critic=tuple(args.critic))


def train(args: Args) -> dict:
    if not (args.epochs or args.total_steps or args.max_wall_s):
        raise SystemExit("set --epochs, --total-steps or --max-wall-s")
    torch.set_num_threads(args.threads)
    np.random.seed(args.seed)
    torch.manual_seed(args.seed)
    run_dir = pathlib.Path(args.run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)

    venv = common.make_vec_env(args)
    n, t_len = args.num_envs, args.num_steps
    batch = n * t_len
    mb_size = batch // args.num_minibatches
    cfg = net_config(args, venv)
    policy = gtrxl.FeedForwardPolicy(cfg)
    if args.init_from and not args.resume:
        policy = common.init_policy(args.init_from, gtrxl.FeedForwardPolicy, venv)
        cfg = policy.cfg
    optimizer = torch.optim.Adam(policy.parameters(), lr=args.learning_rate, eps=1e-5)
    start_epoch, global_step, wall_before = 0, 0, 0.0
    if args.resume:
        start_epoch, global_step, wall_before = common.restore_checkpoint(args.resume, policy=policy,
                                                                          optimizer=optimizer)
    pool = common.rollout_pool(args, cfg, start_epoch)  # --workers: rollouts on Ray (or in process)
    if pool is not None:
        n = pool.n_envs
        batch = n * t_len
        mb_size = batch // args.num_minibatches
    clock = common.Clock(wall_before)
    logger = common.Logger(run_dir, resume=bool(args.resume), tensorboard=args.tensorboard,
                           resume_step=global_step if args.resume else None)
    logger.text("settings", str(dataclasses.asdict(args)))

    obs = torch.from_numpy(venv.reset(copy=True))
    masks = torch.from_numpy(common.safe_masks(venv.action_masks()))
    b_obs = torch.zeros(t_len, n, cfg.obs_size)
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

        bar = tqdm(total=args.epochs or None, initial=start_epoch, desc="ppo", unit="epoch")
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
        finished = []
        illegal = 0
        policy.eval()
        if pool is not None:
            finished, illegal, next_value = pool.rollout_into(policy, t_len, b_obs, b_masks, b_act, b_logp, b_val,
                                                              b_rew, b_done)
        else:
            for t in range(t_len):
                b_obs[t], b_masks[t] = obs, masks
                with torch.no_grad():
                    logits, value = policy(obs)
                    dist = Categorical(logits=gtrxl.masked_logits(logits, masks))
                    action = dist.sample()
                b_act[t], b_logp[t], b_val[t] = action, dist.log_prob(action), value
                o, r, d, infos = venv.step(action.numpy(), copy=True)
                rew = common.step_reward(args.reward, r, infos, args.reward_scale)
                for i in np.flatnonzero(d):
                    info = infos[i]
                    finished.append(info)
                    if info["truncated"]:  # end of chronic / max_steps: bootstrap V(final obs)
                        with torch.no_grad():
                            _, v_final = policy(torch.from_numpy(np.asarray(info["final_obs"], np.float32))[None])
                        rew[i] += args.gamma * float(v_final[0])
                illegal += sum(bool(i["is_illegal"]) for i in infos)
                b_rew[t] = torch.from_numpy(rew)
                b_done[t] = torch.from_numpy(d.astype(np.float32))
                obs = torch.from_numpy(o)
                masks = torch.from_numpy(common.safe_masks(venv.action_masks()))
        global_step += batch
        if pool is None:
            with torch.no_grad():
                _, next_value = policy(obs)
        adv, ret = common.gae(b_rew, b_val, b_done, next_value, args.gamma, args.gae_lambda)
        rollout_s = time.time() - t0

        # ---- update
        t1 = time.time()
        policy.train()
        f_obs, f_masks = b_obs.reshape(batch, -1), b_masks.reshape(batch, -1)
        f_act, f_logp, f_val = b_act.reshape(-1), b_logp.reshape(-1), b_val.reshape(-1)
        f_adv, f_ret = adv.reshape(-1), ret.reshape(-1)
        clipfracs, stats = [], {}
        passes = 0
        for _ in range(args.update_epochs):
            perm = torch.randperm(batch)
            for s in range(0, batch, mb_size):
                idx = perm[s : s + mb_size]
                logits, value = policy(f_obs[idx])
                dist = Categorical(logits=gtrxl.masked_logits(logits, f_masks[idx]))
                logp = dist.log_prob(f_act[idx])
                entropy = dist.entropy().mean()
                ratio = (logp - f_logp[idx]).exp()
                with torch.no_grad():
                    old_approx_kl = (-(logp - f_logp[idx])).mean()
                    approx_kl = ((ratio - 1) - (logp - f_logp[idx])).mean()
                    clipfracs.append(((ratio - 1.0).abs() > args.clip_coef).float().mean().item())
                a = f_adv[idx]
                if args.norm_adv and len(idx) > 1:
                    a = (a - a.mean()) / (a.std() + 1e-8)
                pg_loss = torch.max(-a * ratio, -a * ratio.clamp(1 - args.clip_coef, 1 + args.clip_coef)).mean()
                if args.clip_vloss:
                    v_clip = f_val[idx] + (value - f_val[idx]).clamp(-args.clip_coef, args.clip_coef)
                    v_loss = 0.5 * torch.max((value - f_ret[idx]) ** 2, (v_clip - f_ret[idx]) ** 2).mean()
                else:
                    v_loss = 0.5 * ((value - f_ret[idx]) ** 2).mean()
                loss = pg_loss - args.ent_coef * entropy + args.vf_coef * v_loss
                optimizer.zero_grad()
                loss.backward()
                grad_norm = torch.nn.utils.clip_grad_norm_(policy.parameters(), args.max_grad_norm)
                optimizer.step()
            passes += 1
            if args.target_kl and approx_kl > args.target_kl:
                break
        stats = {
            "losses/policy_loss": pg_loss.item(),
            "losses/value_loss": v_loss.item(),
            "losses/entropy": entropy.item(),
            "losses/old_approx_kl": old_approx_kl.item(),
            "losses/approx_kl": approx_kl.item(),
            "losses/clipfrac": float(np.mean(clipfracs)),
            "losses/grad_norm": float(grad_norm),
            "losses/explained_variance": common.explained_variance(f_val.numpy(), f_ret.numpy()),
            "losses/update_passes": passes,
        }
        update_s = time.time() - t1
        epoch += 1
        metrics = {
            "epoch": epoch,
            **common.episode_metrics(finished),
            "charts/rollout_reward_mean": b_rew.mean().item(),
            "charts/legal_actions_mean": b_masks.float().sum(-1).mean().item(),
            "charts/illegal_steps": illegal,
            "charts/learning_rate": optimizer.param_groups[0]["lr"],
            **stats,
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
    return common.finish(args, venv, policy, "ppo", epoch, global_step, wall, notes=notes)


if __name__ == "__main__":
    result = train(common.parse_args(Args, description=__doc__))
    print(result["onnx"], result["card"])
