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
import train_loop as loop  # noqa: E402
import gtrxl  # noqa: E402


@dataclass
class Args(common.PpoArgs, common.RolloutArgs):
    run_dir: str = "runs/ppo"


def net_config(args: Args, venv) -> gtrxl.NetConfig:
    return gtrxl.NetConfig(obs_size=venv.obs_size, n_actions=venv.n_actions, embed=args.embed,
                           shared=args.shared, actor=tuple(args.actor), critic=tuple(args.critic))


def train(args: Args) -> dict:
    run_dir = loop.start_run(args)
    generated = common.generated_data(args)  # before the run: a dataset git does not track needs --dataset-command

    venv = common.make_vec_env(args)
    n, t_len = args.num_envs, args.num_steps
    batch = n * t_len
    mb_size = batch // args.num_minibatches
    cfg = common.resumed_net(args) or net_config(args, venv)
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
    bar = loop.progress_bar(args, start_epoch, "ppo")
    while not loop.run_over(args, epoch, global_step, clock):
        loop.anneal_lr(args, optimizer, epoch)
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
        update, explained = loop.ppo_update_feedforward(args, policy, optimizer, batch, mb_size, b_obs, b_masks, b_act,
                                                        b_logp, b_val, adv, ret,
                                                        critic_only=loop.critic_warmup(args, epoch))
        update_s = time.time() - t1
        epoch += 1
        metrics = {
            "epoch": epoch,
            **loop.protagonist_charts(finished, b_rew, b_masks, illegal, optimizer),
            **loop.loss_metrics(update, explained),
            **loop.time_metrics(rollout_s, update_s, batch, clock, pool),
        }
        logger.log(global_step, metrics)
        loop.end_epoch(args, run_dir, bar, lambda: loop.protagonist_postfix(global_step, metrics), policy=policy,
                       optimizer=optimizer, epoch=epoch, global_step=global_step, clock=clock, net_cfg=cfg)
    wall, rollouts = loop.end_run(args, run_dir, bar, logger, pool, policy=policy, optimizer=optimizer, epoch=epoch,
                                  global_step=global_step, clock=clock, net_cfg=cfg)
    return common.finish(args, venv, policy, "ppo", epoch, global_step, wall, notes=loop.run_notes(args, rollouts),
                         generated=generated)


if __name__ == "__main__":
    result = train(common.parse_args(Args, description=__doc__))
    print(result["onnx"], result["card"])
