"""PPO with a feed-forward actor-critic on the gridsentry L2RPN env (CleanRL style, one file).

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
class Args:
    # run
    run_dir: str = "runs/ppo"
    """metrics.csv, tb/, checkpoint.pt go here"""
    out: str = ""
    """ONNX file to export at the end (default <run_dir>/model.onnx); the card is beside it"""
    model_id: str = ""
    """default ppo-<grid>-<weights digest>"""
    seed: int = 1
    threads: int = 1
    """torch.set_num_threads"""
    resume: str = ""
    """checkpoint to continue from (weights, optimizer, counters, RNG)"""
    init_from: str = ""
    """start from these weights (a checkpoint.pt or an exported .onnx with its card); fresh optimizer and counters"""
    checkpoint_every: int = 10
    tensorboard: bool = True
    progress: bool = True
    # stopping: whichever comes first (0 = no limit; at least one must be set)
    epochs: int = 2000
    total_steps: int = 0
    max_wall_s: float = 0.0
    # env
    dataset: str = "data/rte_case14_realistic"
    split: str = "train"
    """episodes the env samples: train | validation | test | all (the fixed split of src/env/split.rs, through
    the bindings' `episodes` config) or none (whole chronics from row 0)"""
    episode_length: int = 864
    chronics: tuple = ()
    """chronic folder names to restrict to (default all)"""
    max_steps: int = 0
    """cap on the episode length (0 = to the end of the chronic)"""
    adversary: str = "none"
    """none | random | FILE.onnx, or a comma-separated mix drawn per episode (e.g. none,random)"""
    adversary_weights: tuple = ()
    """weights of the mix (default equal), e.g. 1,1"""
    schedule: str = "paper"
    reward: str = "score"
    """score: per-step [0, 1] score (0 on game over); redisp: RedispReward × reward_scale"""
    reward_scale: float = 0.01
    # PPO (paper: 2,000 steps per epoch, 10 updates, γ 0.99, clip 0.2)
    num_envs: int = 4
    num_steps: int = 500
    """steps per env per epoch: num_envs × num_steps = 2,000"""
    update_epochs: int = 10
    num_minibatches: int = 4
    learning_rate: float = 3e-4
    anneal_lr: bool = False
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_coef: float = 0.2
    clip_vloss: bool = True
    norm_adv: bool = True
    ent_coef: float = 0.01
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    target_kl: float = 0.0
    """stop the update passes of an epoch early above this KL (0 = never)"""
    # network
    embed: int = 400
    shared: int = 200
    actor: tuple = (200, 200)
    critic: tuple = (200, 200)
    # evaluation of the exported model (argmax, through the env; 0 = none)
    eval_chronics: tuple = ()
    """Python-side evaluation (through the env) on these whole chronics (default none)"""
    eval_adversaries: tuple = ("none",)
    eval_split: str = "test"
    """evaluation with the Rust CLI `gridsentry eval` on this split ("" = none), for each eval adversary"""
    eval_episodes: int = 30
    eval_seed: int = 0
    notes: str = ""
    """free text for the model card"""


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
            **episode_metrics(finished),
            "charts/rollout_reward_mean": b_rew.mean().item(),
            "charts/legal_actions_mean": b_masks.float().sum(-1).mean().item(),
            "charts/illegal_steps": illegal,
            "charts/learning_rate": optimizer.param_groups[0]["lr"],
            **stats,
            "time/rollout_s": rollout_s,
            "time/update_s": update_s,
            "time/sps": batch / (rollout_s + update_s),
            "time/wall_s": clock.elapsed(),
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
    return finish(args, venv, policy, "ppo", epoch, global_step, wall)


def episode_metrics(finished: list) -> dict:
    """Means over the episodes that ended during the epoch (NaN when none did)."""
    if not finished:
        nan = float("nan")
        return {"charts/episodes": 0, "charts/episodic_return": nan, "charts/episodic_score": nan,
                "charts/episode_steps": nan, "charts/episode_length": nan, "charts/game_over_fraction": nan}
    return {
        "charts/episodes": len(finished),
        "charts/episodic_return": float(np.mean([i["final_reward"] for i in finished])),
        "charts/episodic_score": float(np.mean([i["final_score"] for i in finished])),
        "charts/episode_steps": float(np.mean([i["episode_steps"] for i in finished])),
        "charts/episode_length": float(np.mean([i["episode_length"] for i in finished])),
        "charts/game_over_fraction": float(np.mean([bool(i["game_over"]) for i in finished])),
    }


def cli_evaluation(onnx_path, args) -> dict:
    """`gridsentry eval` of the exported model (and of do-nothing, the baseline) on the
    `eval_split` episodes against each `eval_adversaries` entry: measured figures + commands."""
    ev = {"protocol": (f"Rust CLI `gridsentry eval --json` (the daemon's decision path: argmax over legal actions, "
                       f"no guard) on the first {args.eval_episodes} episodes of the {args.eval_split!r} split of "
                       f"{args.dataset} ({args.episode_length} steps each; all of them if it has fewer: "
                       f"n_episodes gives the number run), seed {args.eval_seed}; survival = steps survived, "
                       f"reward = sum of the per-step [0, 1] score")}
    for adv in args.eval_adversaries:
        name = pathlib.Path(adv).stem
        for who, agent in (("model", None), ("do_nothing_baseline", "do-nothing")):
            r = common.cli_eval(onnx_path, args.dataset, adversary=adv, split=args.eval_split,
                                episodes=args.eval_episodes, seed=args.eval_seed, length=args.episode_length,
                                agent=agent)
            key = f"{args.eval_split}_adversary_{name}" + ("" if agent is None else f"_{who}")
            ev[key] = summarize_cli(r)
    return ev


def summarize_cli(r: dict) -> dict:
    """The figures of a `gridsentry eval --json` result for a card."""
    if "error" in r:
        return {"command": r["command"], "error": r["error"]}
    return {
        "command": r["command"],
        "attack_lines": r.get("attack_lines"),
        "n_episodes": r["n_episodes"],
        "steps_mean": r["steps_mean"], "steps_std": r["steps_std"],
        "reward_mean": r["reward_mean"], "reward_std": r["reward_std"],
        "episodes": [{k: e.get(k) for k in ("id", "chronic", "start", "seed", "steps", "reward", "attacks",
                                            "actions_applied", "game_over")} for e in r["episodes"]],
    }


def venv_chronics(venv) -> list:
    """The chronic folders a VecEnv cycles through (its config's list, else the dataset's)."""
    chronics = venv.config.get("chronics")
    if chronics:
        return [str(c) for c in chronics]
    ds = pathlib.Path(venv.config["dataset"]) / "chronics"
    return sorted(p.name for p in ds.iterdir() if p.is_dir())


def finish(args, venv, policy, algo: str, epochs: int, steps: int, wall: float, notes: str | None = None) -> dict:
    """Export to ONNX, evaluate if asked, write the card. Returns the card's paths and figures."""
    grid = pathlib.Path(common.resolve_dataset(args.dataset)).name
    if any(a.strip().endswith(".onnx") for a in str(args.adversary).split(",")):
        algo = f"adv_{algo}"  # adversarial training with a learned adversary
    model_id = args.model_id or f"{algo}-{grid}-{gtrxl.weights_digest(policy)}"
    meta = gtrxl.model_metadata(policy, obs_spec_hash=venv.obs_spec_hash, action_table_hash=venv.action_table_hash,
                                kind="protagonist", grid=grid, model_id=model_id)
    out = pathlib.Path(args.out) if args.out else pathlib.Path(args.run_dir) / "model.onnx"
    gtrxl.export_onnx(policy, out, meta)
    if isinstance(policy, gtrxl.GTrXLPolicy):
        import memory_sidecar  # the daemon's fast path on safe grids (X.memory.onnx beside X.onnx)

        memory_sidecar.write_sidecar(out)
    card_args = dict(metadata=meta, policy=policy, data=common.data_section(venv, args),
                     settings=dataclasses.asdict(args), steps=steps, epochs=epochs, wall_time_s=wall,
                     notes=notes or args.notes or None)
    # the card first (the Rust loader checks the card beside a model), the evaluation after
    gtrxl.write_card(out, evaluation={}, **card_args)
    evaluation = {}
    if args.eval_split:
        evaluation.update(cli_evaluation(out, args))
    if args.eval_chronics:
        trained_on = set(map(str, args.chronics)) if args.chronics else set(venv_chronics(venv))
        in_sample = all(str(c) in trained_on for c in args.eval_chronics)
        py_eval = {
            "episodes_are": ("whole chronics (from row 0) the training episodes were cut from" if in_sample
                             else "chronics not used in training"),
            "protocol": ("one episode per chronic, to the end of the chronic or game over; ONNX model through "
                         "onnxruntime, argmax over legal actions; adversary seed fixed per episode"),
        }
        for adv in args.eval_adversaries:
            cfg = common.env_config(args, adversary=adv, split="none")
            cfg.pop("chronics", None)
            cfg.pop("max_steps", None)
            cfg["seed"] = 12345
            name = pathlib.Path(adv).stem
            py_eval[f"adversary_{name}"] = common.evaluate_onnx(out, cfg, list(args.eval_chronics))
            py_eval[f"adversary_{name}_do_nothing_baseline"] = common.evaluate_onnx(None, cfg, list(args.eval_chronics))
        evaluation["python_env_whole_chronics"] = py_eval
    card = gtrxl.write_card(out, evaluation=evaluation, **card_args)
    return {"onnx": str(out), "card": str(card), "model_id": model_id, "evaluation": evaluation}


if __name__ == "__main__":
    result = train(common.parse_args(Args, description=__doc__))
    print(result["onnx"], result["card"])
