"""Imitation of the greedy expert (DAgger) with a feed-forward policy on the gridsentry env (CleanRL style).

    .venv/bin/python tools/train/imitate_greedy.py --dataset data/l2rpn_wcci_2022_dev --episode-length 288 \\
        --epochs 2 --steps-per-epoch 100 --eval-split "" --run-dir runs/smoke/imitate_greedy
    nice -n 10 .venv/bin/python tools/train/imitate_greedy.py --max-wall-s 2400 \\
        --run-dir runs/imitate_greedy_wcci --out models/imitate_greedy_wcci.onnx --force
(the first is the smoke scale, about a minute; the second the run of models/imitate_greedy_wcci.onnx)

The expert is gridsentry's own greedy decision (`Env.expert_action()`: the table index
`gridsentry eval --agent greedy` applies in the state; every legal entry simulated above max rho
0.95, the best taken, else do nothing), so the labels come from the one implementation the
baseline rows measure. Each epoch, top to bottom:

1. roll out `steps_per_epoch` steps on the split's episodes (one env; episodes go on across
   epochs), acting at each step with the expert's action with probability `beta` (DAgger's
   mixture, `beta_start` × `beta_decay`^epoch, at least `beta_min`), else with the current
   policy's argmax over the legal actions; every visited state is labelled with the expert's
   action;
2. the labelled states join the aggregate data set: every state whose label is an action, and a
   state labelled do-nothing with probability `keep_do_nothing` (`reweight_do_nothing`: weighted
   by its inverse in the loss, the objective of the whole stream; by default weight 1, so the rare
   action states weigh more);
3. `update_epochs` passes of weighted cross-entropy over the aggregate, the logits of illegal
   actions masked (the expert chooses among the legal ones).

Every metric of every epoch goes to <run_dir>/metrics.csv and TensorBoard; a checkpoint
(weights, optimizer, counters, RNGs, and the aggregate beside it) every `checkpoint_every`
epochs and at the end (`--resume <run_dir>/checkpoint.pt`); at the end the ONNX export with the
project's metadata and the model card (`train_common.finish`), evaluated with `gridsentry eval`
on the `eval_split` episodes, alone, guarded (`eval_guarded`) and beside do-nothing and the
greedy expert. The critic head is exported untrained (imitation has no value target).
"""
from __future__ import annotations

import dataclasses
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

DATASET_FILE = "dataset.npz"


@dataclass
class Args(common.AdversaryMixArgs, common.RunControlArgs):
    run_dir: str = "runs/imitate_greedy"
    """metrics.csv, tb/, checkpoint.pt and the aggregate data set (dataset.npz) go here"""
    model_id: str = ""
    """default imitate_greedy-<grid>-<weights digest>"""
    resume: str = ""
    """checkpoint to continue from (weights, optimizer, counters, RNGs; the aggregate beside it)"""
    checkpoint_every: int = 5
    progress: bool = False
    epochs: int = 0
    # env
    dataset: str = "runs/scenarios/week-csv/l2rpn_wcci_2022_dev"
    """grid2op dataset folder (docs/SCENARIOS.md: the generated weeks, plain CSV)"""
    dataset_command: str = ("gridsentry scenarios --dataset data/l2rpn_wcci_2022_dev --generate 100 --length 2016 "
                            "--method days --forecast-error --seed 0 --out runs/scenarios/week-csv/l2rpn_wcci_2022_dev")
    """the command that generates `dataset` when git does not track it (the card's generated_data, with the
    folder's fingerprint: tools/check_cards.py --generated checks it)"""
    split: str = "train"
    """episodes the env samples: train | validation | test | all (the fixed split of src/env/split.rs)"""
    episode_length: int = 2016
    """steps per split episode"""
    chronics: tuple = ()
    """chronic folder names to restrict to (default all)"""
    adversary: str = "none,dataset"
    """none | random | dataset (its own opponent) | FILE.onnx, or a comma-separated mix drawn per episode"""
    # DAgger
    steps_per_epoch: int = 1000
    """env steps rolled out (and labelled) per epoch"""
    beta_start: float = 1.0
    """probability of acting with the expert's action at epoch 0"""
    beta_decay: float = 0.8
    """beta is multiplied by this each epoch"""
    beta_min: float = 0.0
    """floor of beta"""
    keep_do_nothing: float = 0.2
    """probability of keeping a state labelled do-nothing; the states labelled with an action are all kept"""
    reweight_do_nothing: bool = False
    """weigh a kept do-nothing state 1/keep_do_nothing in the loss (the objective of the whole stream); off: every
    kept state weighs 1, so the rare action states count 1/keep_do_nothing times more than in the stream"""
    max_samples: int = 40000
    """cap on the aggregate (when it is full, a new state replaces a random do-nothing one)"""
    # update
    update_epochs: int = 4
    """passes over the aggregate per epoch"""
    minibatch_size: int = 256
    learning_rate: float = 3e-4
    max_grad_norm: float = 1.0
    # network (obs -> embed ReLU -> shared ReLU -> actor -> logits; critic head exported untrained)
    embed: int = 256
    shared: int = 128
    actor: tuple = (128,)
    critic: tuple = (64,)
    # evaluation of the export with the Rust CLI `gridsentry eval` ("" = none)
    eval_split: str = "test"
    """split of the held-out evaluation"""
    eval_episodes: int = 16
    eval_seed: int = 0
    eval_adversaries: tuple = ("dataset", "none")
    eval_guarded: bool = True
    """also evaluate the model under the guard (`--guard`) and the greedy expert on the eval split"""
    eval_guard_config: str = "config/guard.toml"
    """gridsentry TOML of the guarded cells (default: the guard without the planner, the committed cards'
    cells; config/planner.toml: the planner bounded by simulations alone)"""
    eval_guarded_episodes: int = 4
    """episodes of the guarded model's cells: the first N of the split (the guard's N-1 simulations over the
    attackable lines make them slow on week-long episodes; the greedy expert's cells run eval_episodes)"""
    eval_chronics: tuple = ()
    """Python-side evaluation on whole chronics (train_common.finish; default none)"""
    notes: str = ""
    """free text for the model card"""


def net_config(args: Args, env) -> gtrxl.NetConfig:
    return gtrxl.NetConfig(obs_size=env.obs_size, n_actions=env.n_actions, embed=args.embed, shared=args.shared,
                           actor=tuple(args.actor), critic=tuple(args.critic))


class Aggregate:
    """DAgger's aggregate data set: observations, legal masks, expert labels, loss weights."""

    def __init__(self, obs_size: int, n_actions: int, cap: int):
        self.obs = np.zeros((cap, obs_size), np.float32)
        self.mask = np.zeros((cap, n_actions), bool)
        self.label = np.zeros(cap, np.int64)
        self.weight = np.zeros(cap, np.float32)
        self.n = 0

    def add(self, obs, mask, label: int, weight: float) -> bool:
        """Append a state; when full, it replaces a random do-nothing state (False: none left)."""
        if self.n < len(self.label):
            k = self.n
            self.n += 1
        else:
            idle = np.flatnonzero(self.label == 0)
            if not len(idle):
                return False
            k = int(idle[np.random.randint(len(idle))])
        self.obs[k], self.mask[k], self.label[k], self.weight[k] = obs, mask, label, weight
        return True

    def save(self, path):
        n = self.n
        np.savez(path, obs=self.obs[:n], mask=self.mask[:n], label=self.label[:n], weight=self.weight[:n])

    def load(self, path):
        d = np.load(path)
        n = len(d["label"])
        if n > len(self.label):
            raise SystemExit(f"--resume: {path} holds {n} states, more than --max-samples {len(self.label)}")
        self.obs[:n], self.mask[:n], self.label[:n], self.weight[:n] = d["obs"], d["mask"], d["label"], d["weight"]
        self.n = n


def policy_argmax(policy, obs: np.ndarray, mask: np.ndarray) -> int:
    with torch.no_grad():
        logits, _ = policy(torch.from_numpy(obs)[None])
    return int(gtrxl.masked_logits(logits, torch.from_numpy(mask)[None]).argmax(-1)[0])


def evaluate_export(out: pathlib.Path, args: Args, card: dict, card_path: pathlib.Path):
    """The guarded model (the first `eval_guarded_episodes`) and the greedy expert on the episodes of
    `train_common.finish`'s cells, into the card's evaluation (written after each cell)."""
    for adv in args.eval_adversaries:
        for who, agent, guard, episodes in (("model_guarded", None, True, args.eval_guarded_episodes),
                                            ("greedy_baseline", "greedy", False, args.eval_episodes)):
            r = common.cli_eval(out, args.dataset, adversary=adv, split=args.eval_split, episodes=episodes,
                                seed=args.eval_seed, length=args.episode_length, agent=agent, guard=guard,
                                config=args.eval_guard_config if guard else None, timeout=7200)
            card["evaluation"][f"{args.eval_split}_adversary_{adv}_{who}"] = common.summarize_cli(r)
            card_path.write_text(json.dumps(card, indent=2) + "\n")


def train(args: Args) -> dict:
    import gridsentry

    generated = common.generated_data(args)  # before the run: a dataset without its command is refused now
    run_dir = loop.start_run(args)
    # A resumed run's env draws new episodes and opponent seeds, not the first epoch's again.
    resumed_at = common.load_checkpoint(args.resume)["epoch"] if args.resume else 0
    env = gridsentry.Env({**common.env_config(args), "seed": int(args.seed) + 1000 * resumed_at})
    cfg = net_config(args, env)
    policy = gtrxl.FeedForwardPolicy(cfg)
    optimizer = torch.optim.Adam(policy.parameters(), lr=args.learning_rate, eps=1e-5)
    data = Aggregate(cfg.obs_size, cfg.n_actions, args.max_samples)
    epoch, global_step, wall_before = 0, 0, 0.0
    if args.resume:
        epoch, global_step, wall_before = common.restore_checkpoint(args.resume, policy=policy, optimizer=optimizer,
                                                                    net_cfg=cfg)
        data.load(pathlib.Path(args.resume).with_name(DATASET_FILE))
    clock = common.Clock(wall_before)
    logger = common.Logger(run_dir, resume=bool(args.resume), tensorboard=args.tensorboard,
                           resume_step=global_step if args.resume else None)
    logger.text("settings", str(dataclasses.asdict(args)))
    obs = env.reset()

    def checkpoint():
        common.save_checkpoint(run_dir / "checkpoint.pt", policy=policy, optimizer=optimizer, epoch=epoch,
                               global_step=global_step, wall_time_s=clock.elapsed(), args=args, net_cfg=cfg)
        data.save(run_dir / DATASET_FILE)

    bar = loop.progress_bar(args, epoch, "imitate")
    while not loop.run_over(args, epoch, global_step, clock):
        # ---- 1. roll out, label every visited state with the expert
        beta = max(args.beta_min, args.beta_start * args.beta_decay ** epoch)
        t0 = time.time()
        expert_s = 0.0
        finished, new, new_actions, expert_acted, agree, agree_on_actions, rejected = [], 0, 0, 0, 0, 0, 0
        labelled = 0
        policy.eval()
        for _ in range(args.steps_per_epoch):
            mask = common.safe_masks(env.action_mask()[None])[0]
            te = time.time()
            try:
                label = env.expert_action()
            except RuntimeError:  # the state fails the daemon's snapshot validation: no label
                label, rejected = None, rejected + 1
            expert_s += time.time() - te
            mine = policy_argmax(policy, obs, mask)
            if label is not None:
                labelled += 1
                agree += int(mine == label)
                agree_on_actions += int(label != 0 and mine == label)
                new_actions += int(label != 0)
                keep = label != 0 or np.random.rand() < args.keep_do_nothing
                weight = 1.0 / args.keep_do_nothing if label == 0 and args.reweight_do_nothing else 1.0
                if keep and data.add(obs, mask, label, weight):
                    new += 1
            use_expert = label is not None and np.random.rand() < beta
            expert_acted += int(use_expert)
            obs, _, done, info = env.step(label if use_expert else mine)
            global_step += 1
            if done:
                finished.append(info)
                obs = env.reset()
        rollout_s = time.time() - t0

        # ---- 2.-3. weighted, masked cross-entropy over the aggregate
        t1 = time.time()
        policy.train()
        n = data.n
        losses, accs, action_accs = [], [], []
        for _ in range(args.update_epochs):
            perm = torch.randperm(n)
            for s in range(0, n, args.minibatch_size):
                idx = perm[s : s + args.minibatch_size].numpy()
                o = torch.from_numpy(data.obs[idx])
                m = torch.from_numpy(data.mask[idx])
                y = torch.from_numpy(data.label[idx])
                w = torch.from_numpy(data.weight[idx])
                logits, _ = policy(o)
                masked = gtrxl.masked_logits(logits, m)
                loss = (F.cross_entropy(masked, y, reduction="none") * w).sum() / w.sum()
                grad_norm = loop.optimizer_step(policy, optimizer, loss, args.max_grad_norm)
                with torch.no_grad():
                    hit = (masked.argmax(-1) == y).float()
                losses.append(loss.item())
                accs.append(hit.mean().item())
                if (y != 0).any():
                    action_accs.append(hit[y != 0].mean().item())
        update_s = time.time() - t1
        epoch += 1

        nan = float("nan")
        metrics = {
            "epoch": epoch,
            **common.episode_metrics(finished),
            "dagger/beta": beta,
            "dagger/expert_acted_fraction": expert_acted / args.steps_per_epoch,
            "dagger/labelled": labelled,
            "dagger/label_rejected": rejected,
            "dagger/action_labels": new_actions,
            "dagger/action_label_fraction": new_actions / max(labelled, 1),
            "dagger/policy_agrees": agree / max(labelled, 1),
            "dagger/policy_agrees_on_actions": agree_on_actions / new_actions if new_actions else nan,
            "dagger/added": new,
            "dagger/aggregate": data.n,
            "dagger/aggregate_actions": int((data.label[: data.n] != 0).sum()),
            "losses/cross_entropy": float(np.mean(losses)) if losses else nan,
            "losses/accuracy": float(np.mean(accs)) if accs else nan,
            "losses/accuracy_on_actions": float(np.mean(action_accs)) if action_accs else nan,
            "losses/grad_norm": float(grad_norm) if losses else nan,
            "time/rollout_s": rollout_s,
            "time/expert_s": expert_s,
            "time/update_s": update_s,
            "time/sps": args.steps_per_epoch / (rollout_s + update_s),
            "time/wall_s": clock.elapsed(),
        }
        logger.log(global_step, metrics)
        print(f"epoch {epoch} step {global_step} beta {beta:.2f} agree {metrics['dagger/policy_agrees']:.3f} "
              f"(actions {metrics['dagger/policy_agrees_on_actions']:.3f}) aggregate {data.n} "
              f"({metrics['dagger/aggregate_actions']} actions) loss {metrics['losses/cross_entropy']:.4f} "
              f"acc {metrics['losses/accuracy']:.3f}/{metrics['losses/accuracy_on_actions']:.3f} "
              f"episodes {len(finished)} ep_steps {metrics['charts/episode_steps']:.0f} "
              f"rollout {rollout_s:.0f}s (expert {expert_s:.0f}s) update {update_s:.0f}s", flush=True)
        if bar is not None:
            bar.update(1)
        if args.checkpoint_every and epoch % args.checkpoint_every == 0:
            checkpoint()
    if bar is not None:
        bar.close()
    wall = clock.elapsed()
    checkpoint()
    logger.close()

    # ---- export, card, evaluation
    result = common.finish(args, env, policy, "imitate_greedy", epoch, global_step, wall, notes=args.notes or None,
                           generated=generated)
    card_path = pathlib.Path(result["card"])
    card = json.loads(card_path.read_text())
    if args.eval_split and args.eval_guarded:
        evaluate_export(pathlib.Path(result["onnx"]), args, card, card_path)
    result["evaluation"] = card["evaluation"]
    return result


if __name__ == "__main__":
    result = train(common.parse_args(Args, description=__doc__))
    print(result["onnx"], result["card"])
    for name, cell in result["evaluation"].items():
        if isinstance(cell, dict) and "steps_mean" in cell:
            print(f"{name}: {cell['steps_mean']:.1f} ± {cell['steps_std']:.1f} steps over {cell['n_episodes']} episodes")
        elif isinstance(cell, dict) and "error" in cell:
            print(f"{name}: ERROR {cell['error']}")
