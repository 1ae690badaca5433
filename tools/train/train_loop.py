"""The epoch loop the learners share (ppo.py, ppo_gtrxl.py, ppo_adversary.py, distill_gtrxl.py):
a run's start (`start_run`: bounds, threads, seeds, folder), when it stops (`run_over`), the
learning-rate annealing, the progress bar, the clipped PPO loss of a minibatch and the update
passes over a batch (`ppo_update`, CleanRL's; during `--critic-warmup-epochs` the critic's
alone), the loss metrics of an epoch, the end of an epoch (bar, periodic checkpoint, kept with
`--keep-checkpoints`) and of a run (final checkpoint, logger and rollout pool closed)."""
from __future__ import annotations

import pathlib
import shutil

import numpy as np
import torch
from torch.distributions import Categorical

import gtrxl
import train_common as common


def start_run(args) -> pathlib.Path:
    """A run's start: its length is bounded, the torch threads set, numpy's and torch's RNGs
    seeded with `--seed`; returns the run folder, created."""
    if not (args.epochs or args.total_steps or args.max_wall_s):
        raise SystemExit("set --epochs, --total-steps or --max-wall-s")
    torch.set_num_threads(args.threads)
    np.random.seed(args.seed)
    torch.manual_seed(args.seed)
    run_dir = pathlib.Path(args.run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    return run_dir


def run_over(args, epoch: int, global_step: int, clock) -> bool:
    """`--epochs`, `--total-steps` or `--max-wall-s` is reached."""
    return bool((args.epochs and epoch >= args.epochs) or (args.total_steps and global_step >= args.total_steps)
                or (args.max_wall_s and clock.elapsed() >= args.max_wall_s))


def anneal_lr(args, optimizer, epoch: int):
    """`--anneal-lr`: the learning rate falls linearly to 0 over `--epochs`."""
    if args.anneal_lr and args.epochs:
        optimizer.param_groups[0]["lr"] = args.learning_rate * (1.0 - epoch / args.epochs)


def progress_bar(args, initial: int, desc: str):
    """A tqdm bar over the epochs with `--progress`, else None."""
    if not args.progress:
        return None
    from tqdm import tqdm

    return tqdm(total=args.epochs or None, initial=initial, desc=desc, unit="epoch")


def ppo_loss(args, logits, value, masks, act, old_logp, adv, old_val, ret):
    """The clipped PPO loss of a minibatch (illegal actions masked) and its parts: `pg_loss`,
    `v_loss`, `entropy`, `log_ratio`, `old_approx_kl`, `approx_kl`, `clipfrac`."""
    dist = Categorical(logits=gtrxl.masked_logits(logits, masks))
    logp = dist.log_prob(act)
    entropy = dist.entropy().mean()
    log_ratio = logp - old_logp
    ratio = log_ratio.exp()
    with torch.no_grad():
        old_approx_kl = (-log_ratio).mean()
        approx_kl = ((ratio - 1) - log_ratio).mean()
        clipfrac = ((ratio - 1.0).abs() > args.clip_coef).float().mean().item()
    a = adv
    if args.norm_adv and a.numel() > 1:
        a = (a - a.mean()) / (a.std() + 1e-8)
    pg_loss = torch.max(-a * ratio, -a * ratio.clamp(1 - args.clip_coef, 1 + args.clip_coef)).mean()
    if args.clip_vloss:
        v_clip = old_val + (value - old_val).clamp(-args.clip_coef, args.clip_coef)
        v_loss = 0.5 * torch.max((value - ret) ** 2, (v_clip - ret) ** 2).mean()
    else:
        v_loss = 0.5 * ((value - ret) ** 2).mean()
    loss = pg_loss - args.ent_coef * entropy + args.vf_coef * v_loss
    return loss, dict(pg_loss=pg_loss, v_loss=v_loss, entropy=entropy, log_ratio=log_ratio,
                      old_approx_kl=old_approx_kl, approx_kl=approx_kl, clipfrac=clipfrac)


def anchor_kl(anchor_logits, logits, masks):
    """Mean over the samples of KL(anchor ‖ policy) between the two masked action distributions."""
    log_a = torch.log_softmax(gtrxl.masked_logits(anchor_logits, masks), -1)
    log_p = torch.log_softmax(gtrxl.masked_logits(logits, masks), -1)
    return (log_a.exp() * (log_a - log_p)).sum(-1).mean()


def anchor_policy(args, cls, venv):
    """The frozen starting policy of `--anchor-kl-coef` (`--init-from`'s weights), or None."""
    if not args.anchor_kl_coef:
        return None
    if not args.init_from:
        raise SystemExit("--anchor-kl-coef needs --init-from (the policy to stay near)")
    anchor = common.init_policy(args.init_from, cls, venv)
    anchor.eval()
    for p in anchor.parameters():
        p.requires_grad_(False)
    return anchor


def optimizer_step(policy, optimizer, loss, max_grad_norm: float, only: list | None = None):
    """One gradient step on `loss`, the gradient clipped to `max_grad_norm`; returns its norm.
    With `only` (a list of the policy's parameters), every other parameter keeps its value: its
    gradient is dropped, so Adam leaves it alone."""
    optimizer.zero_grad()
    loss.backward()
    if only is not None:
        keep = {id(p) for p in only}
        for p in policy.parameters():
            if id(p) not in keep:
                p.grad = None
    grad_norm = torch.nn.utils.clip_grad_norm_(policy.parameters() if only is None else only, max_grad_norm)
    optimizer.step()
    return grad_norm


def critic_parameters(policy) -> list:
    """The parameters only the value depends on (the head's critic MLP and output layer): a step on
    them leaves the policy's logits unchanged."""
    return [*policy.head.critic.parameters(), *policy.head.critic_out.parameters()]


def critic_warmup(args, epoch: int) -> bool:
    """Whether `epoch` (0-based, counted over the whole run, resumptions included) is one of
    `--critic-warmup-epochs`."""
    return epoch < getattr(args, "critic_warmup_epochs", 0)


def ppo_update(args, policy, optimizer, n: int, mb_size: int, minibatch_loss, critic_only: bool = False):
    """`--update-epochs` passes over `n` samples in shuffled minibatches of `mb_size`, each a
    gradient step on `minibatch_loss(idx)` (`(loss, parts)` as `ppo_loss`'s); a pass whose last
    minibatch's approx KL exceeds `--target-kl` is the last. With `critic_only` each step is on
    the value loss and the critic's own parameters alone (`critic_parameters`). Returns the
    metrics of the update."""
    clipfracs, passes = [], 0
    for _ in range(args.update_epochs):
        perm = torch.randperm(n)
        for s in range(0, n, mb_size):
            loss, parts = minibatch_loss(perm[s : s + mb_size])
            clipfracs.append(parts["clipfrac"])
            if critic_only:
                grad_norm = optimizer_step(policy, optimizer, args.vf_coef * parts["v_loss"], args.max_grad_norm,
                                           only=critic_parameters(policy))
            else:
                grad_norm = optimizer_step(policy, optimizer, loss, args.max_grad_norm)
        passes += 1
        if args.target_kl and parts["approx_kl"] > args.target_kl:
            break
    return dict(parts, clipfracs=clipfracs, grad_norm=grad_norm, passes=passes, critic_only=critic_only)


def loss_metrics(update: dict, explained_variance: float, old_approx_kl: bool = True) -> dict:
    """The `losses/` metrics of an epoch from `ppo_update`'s result (its last minibatch's parts)."""
    m = {
        "losses/policy_loss": update["pg_loss"].item(),
        "losses/value_loss": update["v_loss"].item(),
        "losses/entropy": update["entropy"].item(),
    }
    if old_approx_kl:
        m["losses/old_approx_kl"] = update["old_approx_kl"].item()
    return {
        **m,
        "losses/approx_kl": update["approx_kl"].item(),
        "losses/clipfrac": float(np.mean(update["clipfracs"])),
        "losses/grad_norm": float(update["grad_norm"]),
        "losses/explained_variance": explained_variance,
        "losses/update_passes": update["passes"],
        "losses/critic_only": int(update.get("critic_only", False)),
        **({"losses/anchor_kl": update["anchor_kl"].item()} if "anchor_kl" in update else {}),
    }


def end_epoch(args, run_dir, bar, postfix, *, policy, optimizer, epoch, global_step, clock, net_cfg):
    """The bar moved on (`postfix()`: its figures) and, every `--checkpoint-every` epochs, a
    checkpoint."""
    if bar is not None:
        bar.update(1)
        bar.set_postfix(**postfix())
    if args.checkpoint_every and epoch % args.checkpoint_every == 0:
        common.save_checkpoint(run_dir / "checkpoint.pt", policy=policy, optimizer=optimizer, epoch=epoch,
                               global_step=global_step, wall_time_s=clock.elapsed(), args=args, net_cfg=net_cfg)
        if args.keep_checkpoints:
            shutil.copyfile(run_dir / "checkpoint.pt", run_dir / f"checkpoint-epoch{epoch}.pt")


def end_run(args, run_dir, bar, logger, pool, *, policy, optimizer, epoch, global_step, clock, net_cfg):
    """The bar, the final checkpoint, the logger and the rollout pool closed; returns the wall time
    and the pool's description (None without one)."""
    if bar is not None:
        bar.close()
    wall = clock.elapsed()
    common.save_checkpoint(run_dir / "checkpoint.pt", policy=policy, optimizer=optimizer, epoch=epoch,
                           global_step=global_step, wall_time_s=wall, args=args, net_cfg=net_cfg)
    logger.close()
    rollouts = None
    if pool is not None:
        pool.close()
        rollouts = pool.describe()
    return wall, rollouts


def run_notes(args, rollouts: str | None) -> str | None:
    """The card's notes: `--notes` and the rollout pool's description."""
    return "; ".join(x for x in (args.notes, rollouts) if x) or None


def ppo_update_feedforward(args, policy, optimizer, batch: int, mb_size: int, b_obs, b_masks, b_act, b_logp, b_val,
                           adv, ret, critic_only: bool = False):
    """`ppo_update` of a feed-forward policy on a rollout's `[T, N, ...]` buffers, flattened to
    `batch` samples; returns the update and the explained variance of the values."""
    f_obs, f_masks = b_obs.reshape(batch, -1), b_masks.reshape(batch, -1)
    f_act, f_logp, f_val = b_act.reshape(-1), b_logp.reshape(-1), b_val.reshape(-1)
    f_adv, f_ret = adv.reshape(-1), ret.reshape(-1)

    def minibatch_loss(idx):
        logits, value = policy(f_obs[idx])
        return ppo_loss(args, logits, value, f_masks[idx], f_act[idx], f_logp[idx], f_adv[idx], f_val[idx], f_ret[idx])

    update = ppo_update(args, policy, optimizer, batch, mb_size, minibatch_loss, critic_only)
    return update, common.explained_variance(f_val.numpy(), f_ret.numpy())


def protagonist_charts(finished: list, b_rew, b_masks, illegal: int, optimizer) -> dict:
    """The episode and rollout metrics of a protagonist's epoch."""
    return {
        **common.episode_metrics(finished),
        "charts/rollout_reward_mean": b_rew.mean().item(),
        "charts/legal_actions_mean": b_masks.float().sum(-1).mean().item(),
        "charts/illegal_steps": illegal,
        "charts/learning_rate": optimizer.param_groups[0]["lr"],
    }


def protagonist_postfix(global_step: int, metrics: dict) -> dict:
    """The progress bar's figures of a protagonist's epoch."""
    return dict(steps=common.bar_num(global_step), ep_len=common.bar_num(metrics["charts/episode_length"]),
                score=common.bar_num(metrics["charts/episodic_score"], ".1f"))


def time_metrics(rollout_s: float, update_s: float, batch: int, clock, pool) -> dict:
    """The timings of an epoch and the rollout pool's metrics."""
    return {
        "time/rollout_s": rollout_s,
        "time/update_s": update_s,
        "time/sps": batch / (rollout_s + update_s),
        "time/wall_s": clock.elapsed(),
        **(pool.metrics() if pool is not None else {}),
    }
