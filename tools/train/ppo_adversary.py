"""The learned adversary (paper §3.2): PPO over the attackable lines against a FIXED protagonist.

    .venv/bin/python tools/train/ppo_adversary.py --protagonist models/ppo.onnx --epochs 1 --num-steps 64 --run-dir runs/smoke/adv
    .venv/bin/python tools/train/ppo_adversary.py --protagonist models/ppo.onnx --max-wall-s 460 --out runs/adv/model.onnx
(replacing a shipped model under models/ needs --force)

The game is `gridsentry.AdversaryEnv` (the Rust environment with the protagonist ONNX model run
inside it as a black box, greedy over its legal table actions; feed-forward or GTrXL history
protagonists): the adversary decides only at the attack times of the paper's schedule (first
attack at step 20, then every 20 steps, 10 steps long), one of the attackable lines (default
`gridsentry.DEFAULT_ATTACK_LINES`: rte_case14_opponent's six without 12_13_14), and is rewarded with minus the
protagonist's per-step score summed until its next decision, plus `game_over_bonus` when the
protagonist's episode ends in a game over (× `reward_scale`).

The policy is the feed-forward actor-critic of gtrxl.py (obs → 400 → 200 → [200, 200] → one logit
per attackable line; critic → 1). It samples among the attackable lines that are connected
(`AdversaryEnv.action_mask()`: an attack on a line already out does nothing), and never chooses
"no attack", because the deployed adversary (`policy::adversary::LearnedAdversary`, in `gridsentry
eval --adversary X.onnx` and in the env config) always attacks the best-scored connected line at
each attack time. Episodes are the train split's (`--split train`: the bindings' `episodes`
config, src/env/split.rs); an episode that reaches its last step ends (finite horizon, no
bootstrap). Export: ONNX input `obs`, outputs `logits` [B, n_lines] and `value` [B], metadata
`gridsentry.kind` = adversary and `gridsentry.attack_lines` (as
tests/fixtures/policy/adversary_linear.onnx), and a card with `gridsentry eval` figures on the
test split.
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
import ray_rollout  # noqa: E402


@dataclass
class Args(common.PpoLossArgs, common.RolloutArgs):
    # run
    run_dir: str = "runs/adversary"
    # stopping: whichever comes first (0 = no limit)
    epochs: int = 1000
    # the game
    protagonist: str = "models/ppo.onnx"
    """the fixed protagonist ONNX model (feed-forward or GTrXL) it attacks"""
    dataset_command: str = ""
    """the command that generates `dataset` when git does not track it (the card's generated_data, with the
    folder's fingerprint, so tools/check_cards.py --generated can re-run its cells)"""
    protagonist_guard: bool = False
    """the protagonist decides as `gridsentry eval --guard` does (the daemon core: guard, planner) instead of its
    bare argmax: an adaptive attacker of the guarded agent; its evaluation then also runs `--guard`"""
    protagonist_config: str = "config/planner.toml"
    """with --protagonist-guard: the gridsentry TOML whose agent options the guarded protagonist uses (default: the
    daemon's planner bounded by simulations alone, so that the game does not depend on the machine's speed;
    config/guard.toml: the guard without the planner; "" = config/gridsentry.toml, whose planner has a time budget)"""
    attack_lines: tuple = ()
    """attackable line names (default gridsentry.DEFAULT_ATTACK_LINES: rte_case14_opponent's six without 12_13_14)"""
    first: int = 20
    every: int = 20
    duration: int = 10
    game_over_bonus: float = 1.0
    reward_scale: float = 0.05
    """the env's reward (−Σ score over ~20 steps, + bonus) × this"""
    # PPO
    num_steps: int = 64
    """adversary decisions per env per epoch (gamma: per adversary decision, 20 env steps)"""
    # evaluation with the Rust CLI (`gridsentry eval --adversary OUT.onnx`), "" = none
    eval_protagonists: tuple = ()
    """protagonists to evaluate against (default: the one it was trained against)"""


def game_config(args: Args) -> dict:
    """The `gridsentry.AdversaryEnv` config of a run."""
    cfg = {"dataset": common.resolve_dataset(args.dataset), "protagonist": str(pathlib.Path(args.protagonist).resolve()),
           "first": args.first, "every": args.every, "duration": args.duration,
           "game_over_bonus": args.game_over_bonus}
    if args.protagonist_guard:
        cfg["protagonist_guard"] = True
        if args.protagonist_config:
            cfg["protagonist_config"] = str(pathlib.Path(args.protagonist_config).resolve())
    if args.attack_lines:
        cfg["attack_lines"] = list(args.attack_lines)
    if args.chronics:
        cfg["chronics"] = list(args.chronics)
    if args.split and args.split != "none":
        cfg["episodes"] = args.split
        cfg["episode_length"] = int(args.episode_length)
    return cfg


def train(args: Args) -> dict:
    generated = common.generated_data(args)  # before the run: a dataset git does not track needs --dataset-command
    run_dir = loop.start_run(args)
    # with --workers the learner's game is one env for the metadata (sizes, episodes, lines)
    game = ray_rollout.AdversaryGame(game_config(args), 1 if args.workers else args.num_envs, args.seed)
    n, t_len = args.num_envs, args.num_steps
    batch = n * t_len
    mb_size = max(1, batch // args.num_minibatches)
    cfg = gtrxl.NetConfig(obs_size=game.envs[0].obs_size, n_actions=game.n_lines, embed=args.embed,
                          shared=args.shared, actor=tuple(args.actor), critic=tuple(args.critic))
    policy = gtrxl.FeedForwardPolicy(cfg)
    optimizer = torch.optim.Adam(policy.parameters(), lr=args.learning_rate, eps=1e-5)
    epoch, global_step, wall_before = 0, 0, 0.0
    if args.resume:
        epoch, global_step, wall_before = common.restore_checkpoint(args.resume, policy=policy,
                                                                    optimizer=optimizer, net_cfg=cfg)
    pool = common.rollout_pool(args, cfg, epoch, kind="adversary", config=game_config(args))
    if pool is not None:
        n = pool.n_envs
        batch = n * t_len
        mb_size = max(1, batch // args.num_minibatches)
    r = None  # the workers' last rollout
    clock = common.Clock(wall_before)
    logger = common.Logger(run_dir, resume=bool(args.resume), tensorboard=args.tensorboard,
                           resume_step=global_step if args.resume else None)
    logger.text("settings", str(dataclasses.asdict(args)))

    obs = torch.from_numpy(game.obs.copy())
    masks = torch.from_numpy(game.masks())
    b_obs = torch.zeros(t_len, n, cfg.obs_size)
    b_masks = torch.zeros(t_len, n, cfg.n_actions, dtype=torch.bool)
    b_act = torch.zeros(t_len, n, dtype=torch.long)
    b_logp, b_val, b_rew, b_done = (torch.zeros(t_len, n) for _ in range(4))
    bar = loop.progress_bar(args, epoch, "adversary")
    while not loop.run_over(args, epoch, global_step, clock):
        t0 = time.time()
        ended, attacks, prot_steps = [], np.zeros(cfg.n_actions, np.int64), 0
        ep_ret = np.zeros(n)
        ep_len = np.zeros(n)
        policy.eval()
        if pool is not None:
            r = pool.rollout(policy, t_len)
            for buf, key in ((b_obs, "obs"), (b_masks, "masks"), (b_act, "act"), (b_logp, "logp"), (b_val, "val"),
                             (b_rew, "rew"), (b_done, "done")):
                buf.copy_(torch.from_numpy(r[key]))
            ended, attacks, prot_steps = r["ended"], r["attacks"], r["prot_steps"]
            next_value = torch.from_numpy(r["next_value"])
            pool.last = r
        for t in range(t_len if pool is None else 0):
            b_obs[t], b_masks[t] = obs, masks
            with torch.no_grad():
                logits, value = policy(obs)
                dist = Categorical(logits=gtrxl.masked_logits(logits, masks))
                action = dist.sample()
            b_act[t], b_logp[t], b_val[t] = action, dist.log_prob(action), value
            o, r, d, infos = game.step(action.numpy())
            r = r * np.float32(args.reward_scale)
            ep_ret += r
            ep_len += [i["steps"] for i in infos]
            for i, info in enumerate(infos):
                prot_steps += info["steps"]
                if info["attacked"] is not None:
                    attacks[int(action[i])] += 1
                if d[i]:
                    ended.append({"return": ep_ret[i], "steps": ep_len[i], "game_over": info["game_over"]})
                    ep_ret[i] = ep_len[i] = 0
            b_rew[t] = torch.from_numpy(r)
            b_done[t] = torch.from_numpy(d.astype(np.float32))
            obs = torch.from_numpy(o)
            masks = torch.from_numpy(game.masks())
        global_step += batch
        if pool is None:
            with torch.no_grad():
                _, next_value = policy(obs)
        adv, ret = common.gae(b_rew, b_val, b_done, next_value, args.gamma, args.gae_lambda)
        rollout_s = time.time() - t0

        t1 = time.time()
        policy.train()
        update, explained = loop.ppo_update_feedforward(args, policy, optimizer, batch, mb_size, b_obs, b_masks, b_act,
                                                        b_logp, b_val, adv, ret)
        update_s = time.time() - t1
        epoch += 1
        nan = float("nan")
        metrics = {
            "epoch": epoch,
            "charts/episodes": len(ended),
            "charts/episodic_return": float(np.mean([e["return"] for e in ended])) if ended else nan,
            "charts/protagonist_steps": float(np.mean([e["steps"] for e in ended])) if ended else nan,
            "charts/game_over_fraction": float(np.mean([e["game_over"] for e in ended])) if ended else nan,
            "charts/decision_reward_mean": b_rew.mean().item(),
            "charts/skipped_episodes": game.skipped if pool is None else r["skipped"],
            "charts/protagonist_steps_run": prot_steps,
            **{f"attacks/line_{k}": int(attacks[k]) for k in range(cfg.n_actions)},
            **loop.loss_metrics(update, explained, old_approx_kl=False),
            **loop.time_metrics(rollout_s, update_s, batch, clock, pool),
        }
        logger.log(global_step, metrics)

        def postfix():
            return dict(decisions=common.bar_num(global_step), prot_steps=common.bar_num(metrics['charts/protagonist_steps']))

        loop.end_epoch(args, run_dir, bar, postfix, policy=policy, optimizer=optimizer, epoch=epoch,
                       global_step=global_step, clock=clock, net_cfg=cfg)
    wall, rollouts = loop.end_run(args, run_dir, bar, logger, pool, policy=policy, optimizer=optimizer, epoch=epoch,
                                  global_step=global_step, clock=clock, net_cfg=cfg)
    if pool is not None and r is not None:  # the workers' games' skipped episodes, for the card
        game.skipped = r["skipped"]
    notes = loop.run_notes(args, rollouts)
    return finish(args, game, policy, epoch, global_step, wall, notes, generated)


def finish(args: Args, game, policy, epochs: int, steps: int, wall: float, notes: str | None = None,
           generated: list | None = None) -> dict:
    grid = pathlib.Path(common.resolve_dataset(args.dataset)).name
    model_id = args.model_id or f"adversary-{grid}-{gtrxl.weights_digest(policy)}"
    lines = game.envs[0].attack_lines
    meta = gtrxl.model_metadata(policy, obs_spec_hash=game.envs[0].obs_spec_hash, action_table_hash=None,
                                kind="adversary", grid=grid, model_id=model_id, attack_lines=lines)
    out = pathlib.Path(args.out) if args.out else pathlib.Path(args.run_dir) / "model.onnx"
    gtrxl.export_onnx(policy, out, meta)
    rel = lambda p: common.os.path.relpath(p, common.ROOT) if str(p).startswith(str(common.ROOT)) else str(p)  # noqa: E731
    prot = pathlib.Path(args.protagonist).resolve()
    prot_card = prot.with_suffix(".json")
    prot_id = None
    if prot_card.exists():
        prot_id = common.json.loads(prot_card.read_text()).get("model_id")
    eps = common.episode_split(args.dataset, args.episode_length)
    data = {
        "dataset": grid,
        "dataset_path": rel(common.resolve_dataset(args.dataset)),
        "split": args.split,
        "split_rule": (f"src/env/split.rs (through the bindings), episodes of {args.episode_length} steps: "
                       "k mod 6 = 5 test, 4 validation, else train"),
        "split_counts": {s: sum(1 for e in eps if e["split"] == s) for s in ("train", "validation", "test")},
        "episodes_used": [{"id": e["id"], "chronic": e["chronic_name"], "start": e["start"]} for e in game.episodes],
        "test_episodes_used": sum(1 for e in game.episodes if e["split"] == "test"),
        "protagonist": rel(prot),
        "protagonist_model_id": prot_id,
        "protagonist_policy": (
            "the daemon's decision path with the guard (node::protagonist: `gridsentry eval --guard`"
            + (f" --config {args.protagonist_config}" if args.protagonist_config else "") + ")"
            if args.protagonist_guard else
            "greedy: highest logit among its legal table actions (run inside the Rust env)"),
        "game": (f"AdversaryEnv: decisions at steps {args.first}, {args.first + args.every}, ... (every {args.every}), "
                 f"attacks {args.duration} steps long; reward = (-sum of the protagonist's per-step score until the "
                 f"next decision + {args.game_over_bonus} on a game over) x {args.reward_scale}; the policy "
                 "samples among the connected attackable lines, never 'no attack' (as deployed)"),
        "attack_lines": lines,
        "skipped_episodes": game.skipped,
    }
    card_args = dict(metadata=meta, policy=policy, data=data, settings=dataclasses.asdict(args), steps=steps,
                     epochs=epochs, wall_time_s=wall, notes=notes, generated_data=generated)
    gtrxl.write_card(out, evaluation={}, **card_args)
    evaluation = {}
    if args.eval_split:
        evaluation["protocol"] = (
            f"Rust CLI `gridsentry eval --json` on the first {args.eval_episodes} episodes of the {args.eval_split!r} "
            f"split of {args.dataset} ({args.episode_length} steps; all of them if it has fewer: n_episodes gives the "
            f"number run), seed {args.eval_seed}, paper schedule: the protagonist ("
            + ("guarded: --guard" if args.protagonist_guard else "argmax over legal actions")
            + ") against this adversary (the best-scored connected attackable line at each attack time), "
            "and against the random adversary and no adversary for comparison")
        evaluation["steps_counted"] = "adversary decisions (each runs the protagonist ~20 env steps)"
        for p in args.eval_protagonists or (args.protagonist,):
            tag = pathlib.Path(p).stem
            for adv, name in ((str(out), "learned"), ("random", "random"), ("none", "none")):
                r = common.cli_eval(p, args.dataset, adversary=adv, split=args.eval_split,
                                    episodes=args.eval_episodes, seed=args.eval_seed, length=args.episode_length,
                                    guard=args.protagonist_guard,
                                    config=(args.protagonist_config or None) if args.protagonist_guard else None)
                evaluation[f"{args.eval_split}_{tag}_vs_{name}"] = common.summarize_cli(r)
    card = gtrxl.write_card(out, evaluation=evaluation, **card_args)
    return {"onnx": str(out), "card": str(card), "model_id": model_id, "evaluation": evaluation}


if __name__ == "__main__":
    result = train(common.parse_args(Args, description=__doc__))
    print(result["onnx"], result["card"])
