"""Rollout workers for the learners, on Ray or in this process (the same code either way).

Owns: the workers of every learner (`WORKERS`: ppo.py's, ppo_gtrxl.py's with its envs' contexts
and rings, distill_gtrxl.py's with the teacher, ppo_adversary.py's with its `AdversaryGame`; each
a `gridsentry` env set of `envs_per_worker` envs, a CPU copy of the policy and its own sampling
generator, and a `merge` that joins the workers' rollouts), the pool the learner drives each epoch (weights broadcast,
rollouts gathered in worker order, synchronous), joining or starting a Ray instance, and the
recovery from a worker that dies during an epoch (a new incarnation with its own seeds redoes the
worker's whole share; the dead one's partial rollout and its episodes are dropped, never counted).

Seeds: worker w, incarnation k of a run (or of a resume at epoch e) seeds its VecEnv and its
sampling generator from (seed, w, k, e) only, so a run is reproducible from its seed, its
`--workers` / `--envs-per-worker` layout and the epochs at which workers died, whichever nodes the
workers run on. `ray_address`: "" starts a local Ray instance with node address 127.0.0.1,
"inprocess" runs the workers in this process without Ray, HOST:PORT joins an existing cluster.
Ray's gcs_server and raylet listen on every interface whatever the node address; run under
`unshare -n` (loopback only) where that matters, as the tests and the benchmark do.
"""
from __future__ import annotations

import dataclasses
import os
import pathlib
import socket
import time

import numpy as np
import torch
from torch.distributions import Categorical

HERE = pathlib.Path(__file__).resolve().parent
EPISODE_KEYS = ("final_reward", "final_score", "episode_steps", "episode_length", "game_over", "episode_id")
INPROCESS = "inprocess"


def worker_seed(seed: int, worker: int, incarnation: int, start_epoch: int) -> int:
    """Distinct for every (worker, incarnation, resume epoch); worker 0's first incarnation of a fresh
    run uses `seed` itself (its VecEnv is the single-process run's VecEnv(config, n, seed))."""
    return int(seed) + 1_000_003 * worker + 1_000_000_007 * incarnation + 7_000_000_001 * start_epoch


@dataclasses.dataclass
class WorkerSpec:
    """What a worker needs to build itself (picklable; sent to each Ray actor)."""

    env_config: dict
    n_envs: int
    net: dict
    reward: str
    reward_scale: float
    gamma: float
    threads: int = 1
    kind: str = "ppo"
    """the learner whose rollout a worker plays (`WORKERS`): ppo, gtrxl, distill or adversary"""
    extra: dict = dataclasses.field(default_factory=dict)
    """what that learner's worker needs besides (distill: the teacher's net and weights)"""


def stacked(parts: list, t_major=(), env_major=(), summed=()) -> dict:
    """The workers' rollouts as one: `t_major` arrays [T, n, ...] joined on the env axis 1,
    `env_major` arrays [n, ...] on axis 0, `summed` numbers added."""
    out = {k: np.concatenate([p[k] for p in parts], axis=1) for k in t_major}
    out.update({k: np.concatenate([p[k] for p in parts], axis=0) for k in env_major})
    out.update({k: sum(p[k] for p in parts) for k in summed})
    return out


def renumber(parts: list, key: str, m: int) -> list:
    """The episodes of every worker's `key` list, env j of worker w renamed column w·m + j."""
    return [{**e, "worker": w, "env": w * m + e["env"]} for w, p in enumerate(parts) for e in p[key]]


def start_with_empty_memory(worker, n: int, cfg) -> None:
    """A GTrXL worker's first state: its envs reset (observations, masks), an empty memory of
    `cfg.memory_slots` per env, and each env on an episode id of its own (0..n-1)."""
    m = cfg.memory_slots
    worker.obs = torch.from_numpy(worker.venv.reset(copy=True))
    worker.masks = worker._masks()
    worker.ctx_obs = torch.zeros(n, m, cfg.obs_size)
    worker.ctx_ep = torch.full((n, m), -1, dtype=torch.long)
    worker.ep_id = torch.arange(n, dtype=torch.long)
    worker.next_ep = n


def sample(logits: torch.Tensor, masks: torch.Tensor, gen: torch.Generator):
    """An action per row of the masked softmax, drawn from `gen` (the worker's own stream), and
    the distribution."""
    import gtrxl

    dist = Categorical(logits=gtrxl.masked_logits(logits, masks))
    return torch.multinomial(dist.probs, 1, generator=gen)[:, 0], dist


class WorkerBase:
    """What every worker has: its seed, the process it runs in, the in-process fault drill."""

    def __init__(self, spec: WorkerSpec, seed: int, on_ray: bool):
        if on_ray:  # in process, the learner's --threads stay
            torch.set_num_threads(spec.threads)
        self.on_ray = on_ray
        self.spec = spec
        self.seed = seed
        self.gen = torch.Generator().manual_seed(seed)
        self.fail_after_steps = -1  # the in-process fault drill: raise after this many steps
        self.steps_done = 0

    def pid(self) -> int:
        return os.getpid()

    def node(self) -> str:
        if not self.on_ray:
            return "this process"
        import ray

        return ray.get_runtime_context().get_node_id()

    def tick(self):
        """One env step done (called before it): the in-process fault drill raises here."""
        if 0 <= self.fail_after_steps <= self.steps_done:
            raise RuntimeError(f"fault drill: worker (seed {self.seed}) stops after {self.steps_done} steps")
        self.steps_done += 1

    def load(self, policy: torch.nn.Module, weights: dict):
        policy.load_state_dict({k: torch.tensor(v) for k, v in weights.items()})
        policy.eval()

    @staticmethod
    def new_policy(make):
        with torch.random.fork_rng(devices=[]):  # its init draws nothing from the learner's RNG (in process)
            return make()


class RolloutWorker(WorkerBase):
    """ppo.py's worker: a VecEnv + a CPU copy of the feed-forward policy. `rollout` plays `t_len`
    steps of each env with the given weights and returns the transitions, the episodes that ended,
    and the bootstrap values."""

    def __init__(self, spec: WorkerSpec, seed: int, on_ray: bool = True):
        import gridsentry
        import gtrxl

        super().__init__(spec, seed, on_ray)
        self.venv = gridsentry.VecEnv(spec.env_config, spec.n_envs, seed=seed)
        self.policy = self.new_policy(lambda: gtrxl.FeedForwardPolicy(gtrxl.NetConfig.from_dict(spec.net)))
        self.policy.eval()
        self.obs = torch.from_numpy(self.venv.reset(copy=True))
        self.masks = self._masks()

    def _masks(self) -> torch.Tensor:
        import train_common as common

        return torch.from_numpy(common.safe_masks(self.venv.action_masks()))

    def _value(self, obs: torch.Tensor) -> torch.Tensor:
        with torch.no_grad():
            return self.policy(obs)[1]

    @staticmethod
    def merge(parts: list, m: int) -> dict:
        out = stacked(parts, t_major=("obs", "masks", "act", "logp", "val", "rew", "done"), env_major=("next_value",),
                      summed=("illegal",))
        out["finished"] = renumber(parts, "finished", m)
        return out

    def rollout(self, weights: dict, t_len: int) -> dict:
        import gtrxl
        import train_common as common

        t0, cpu0 = time.time(), time.process_time()
        self.load(self.policy, weights)
        n, spec = self.spec.n_envs, self.spec
        out = {
            "obs": torch.zeros(t_len, n, self.obs.shape[1]),
            "masks": torch.zeros(t_len, n, self.masks.shape[1], dtype=torch.bool),
            "act": torch.zeros(t_len, n, dtype=torch.long),
            "logp": torch.zeros(t_len, n),
            "val": torch.zeros(t_len, n),
            "rew": torch.zeros(t_len, n),
            "done": torch.zeros(t_len, n),
        }
        finished, illegal = [], 0
        for t in range(t_len):
            self.tick()
            out["obs"][t], out["masks"][t] = self.obs, self.masks
            with torch.no_grad():
                logits, value = self.policy(self.obs)
                dist = Categorical(logits=gtrxl.masked_logits(logits, self.masks))
                action = torch.multinomial(dist.probs, 1, generator=self.gen)[:, 0]
            out["act"][t], out["logp"][t], out["val"][t] = action, dist.log_prob(action), value
            o, r, d, infos = self.venv.step(action.numpy(), copy=True)
            rew = common.step_reward(spec.reward, r, infos, spec.reward_scale)
            for i in np.flatnonzero(d):
                info = infos[i]
                finished.append({"env": int(i), "t": t, **{k: info.get(k) for k in EPISODE_KEYS}})
                if info["truncated"]:  # end of chronic / max_steps: bootstrap V(final obs)
                    final = torch.from_numpy(np.asarray(info["final_obs"], np.float32))[None]
                    rew[i] += spec.gamma * float(self._value(final)[0])
            illegal += sum(bool(i["is_illegal"]) for i in infos)
            out["rew"][t] = torch.from_numpy(rew)
            out["done"][t] = torch.from_numpy(d.astype(np.float32))
            self.obs = torch.from_numpy(o)
            self.masks = self._masks()
        out["next_value"] = self._value(self.obs)
        out = {k: v.numpy() for k, v in out.items()}
        out.update(finished=finished, illegal=illegal, pid=os.getpid(), rollout_s=time.time() - t0,
                   cpu_s=time.process_time() - cpu0)
        return out


class GTrXLRolloutWorker(WorkerBase):
    """ppo_gtrxl.py's worker: a VecEnv + a CPU copy of the GTrXL policy, and per env the context of
    its last M observations with their episode ids (as the single-process loop keeps them). Each
    rollout rebuilds the rings from the contexts with the broadcast weights, steps them as the
    daemon does (append memory_out, clear at an episode's start), and returns the sequences
    [n, M + t_len] the update recomputes keys and values from. Episode ids are the worker's own
    (the update only compares ids within one env's sequence); a new incarnation starts with an
    empty context."""

    def __init__(self, spec: WorkerSpec, seed: int, on_ray: bool = True):
        import gridsentry
        import gtrxl

        super().__init__(spec, seed, on_ray)
        self.venv = gridsentry.VecEnv(spec.env_config, spec.n_envs, seed=seed)
        cfg = gtrxl.NetConfig.from_dict(spec.net)
        self.policy = self.new_policy(lambda: gtrxl.GTrXLPolicy(cfg))
        self.policy.eval()
        start_with_empty_memory(self, spec.n_envs, cfg)

    _masks = RolloutWorker._masks

    @staticmethod
    def merge(parts: list, m: int) -> dict:
        out = stacked(parts, t_major=("masks", "act", "logp", "val", "rew", "done"),
                      env_major=("seq_obs", "seq_ep", "next_value", "memory_len"), summed=("illegal",))
        out["finished"] = renumber(parts, "finished", m)
        return out

    def rollout(self, weights: dict, t_len: int) -> dict:
        import gtrxl
        import train_common as common

        t0, cpu0 = time.time(), time.process_time()
        policy, spec = self.policy, self.spec
        self.load(policy, weights)
        n, m = spec.n_envs, policy.cfg.memory_slots
        ring = gtrxl.rebuild_ring(policy, self.ctx_obs, self.ctx_ep, self.ep_id)
        seq_obs = torch.zeros(n, m + t_len, policy.cfg.obs_size)
        seq_ep = torch.zeros(n, m + t_len, dtype=torch.long)
        seq_obs[:, :m], seq_ep[:, :m] = self.ctx_obs, self.ctx_ep
        out = {"masks": torch.zeros(t_len, n, self.masks.shape[1], dtype=torch.bool),
               "act": torch.zeros(t_len, n, dtype=torch.long), "logp": torch.zeros(t_len, n),
               "val": torch.zeros(t_len, n), "rew": torch.zeros(t_len, n), "done": torch.zeros(t_len, n)}
        finished, illegal = [], 0
        ep_id = self.ep_id.clone()
        for t in range(t_len):
            self.tick()
            seq_obs[:, m + t], seq_ep[:, m + t], out["masks"][t] = self.obs, ep_id, self.masks
            with torch.no_grad():
                logits, value, mem_out = policy.step(self.obs, ring.memory, ring.length)
                action, dist = sample(logits, self.masks, self.gen)
            out["act"][t], out["logp"][t], out["val"][t] = action, dist.log_prob(action), value
            ring.append(mem_out)
            o, r, d, infos = self.venv.step(action.numpy(), copy=True)
            rew = common.step_reward(spec.reward, r, infos, spec.reward_scale)
            for i in np.flatnonzero(d):
                info = infos[i]
                finished.append({"env": int(i), "t": t, **{k: info.get(k) for k in EPISODE_KEYS}})
                if info["truncated"]:  # end of chronic / max_steps: bootstrap V(final obs) on the ring
                    fo = torch.from_numpy(np.asarray(info["final_obs"], np.float32))[None]
                    with torch.no_grad():
                        _, v_final, _ = policy.step(fo, ring.memory[i : i + 1], ring.length[i : i + 1])
                    rew[i] += spec.gamma * float(v_final[0])
                ep_id[i] = self.next_ep
                self.next_ep += 1
            illegal += sum(bool(i["is_illegal"]) for i in infos)
            ring.clear(torch.from_numpy(d.copy()))
            out["rew"][t] = torch.from_numpy(rew)
            out["done"][t] = torch.from_numpy(d.astype(np.float32))
            self.obs = torch.from_numpy(o)
            self.masks = self._masks()
        with torch.no_grad():
            _, next_value, _ = policy.step(self.obs, ring.memory, ring.length)
        self.ep_id = ep_id
        self.ctx_obs, self.ctx_ep = seq_obs[:, t_len:].clone(), seq_ep[:, t_len:].clone()
        out = {k: v.numpy() for k, v in out.items()}
        out.update(seq_obs=seq_obs.numpy(), seq_ep=seq_ep.numpy(), next_value=next_value.numpy(),
                   memory_len=ring.length.numpy(), finished=finished, illegal=illegal, pid=os.getpid(),
                   rollout_s=time.time() - t0, cpu_s=time.process_time() - cpu0)
        return out


class DistillRolloutWorker(WorkerBase):
    """distill_gtrxl.py's worker (DAgger): a VecEnv, the teacher (its net and weights sent once,
    in `extra`) and a CPU copy of the student, each with its rings rebuilt per rollout from the
    envs' contexts. Each episode is acted by the teacher with probability beta (the learner's,
    per rollout), else by the student, sampling from the masked softmax with probability
    `sample_prob`, else the argmax; roles and samples drawn from the worker's own generators."""

    def __init__(self, spec: WorkerSpec, seed: int, on_ray: bool = True):
        import gridsentry
        import gtrxl

        super().__init__(spec, seed, on_ray)
        self.venv = gridsentry.VecEnv(spec.env_config, spec.n_envs, seed=seed)
        self.teacher = self.new_policy(lambda: gtrxl.GTrXLPolicy(gtrxl.NetConfig.from_dict(spec.extra["teacher_net"])))
        self.load(self.teacher, spec.extra["teacher_weights"])
        cfg = gtrxl.NetConfig.from_dict(spec.net)
        self.student = self.new_policy(lambda: gtrxl.GTrXLPolicy(cfg))
        self.student.eval()
        self.rng = np.random.default_rng(seed)
        start_with_empty_memory(self, spec.n_envs, cfg)
        self.roles = None  # (teacher acts, samples) per env: drawn at the first rollout, with its beta

    _masks = RolloutWorker._masks

    def draw_roles(self, k: int, beta: float):
        return (torch.from_numpy(self.rng.random(k) < beta),
                torch.from_numpy(self.rng.random(k) < self.spec.extra["sample_prob"]))

    def pick(self, logits, masks, sampled):
        import gtrxl

        ml = gtrxl.masked_logits(logits, masks)
        drawn = torch.multinomial(torch.softmax(ml, -1), 1, generator=self.gen)[:, 0]
        return torch.where(sampled, drawn, ml.argmax(-1))

    @staticmethod
    def merge(parts: list, m: int) -> dict:
        out = stacked(parts, t_major=("masks",), env_major=("seq_obs", "seq_ep", "memory_len"),
                      summed=("agree", "legal_steps"))
        out["finished_teacher"] = renumber(parts, "finished_teacher", m)
        out["finished_student"] = renumber(parts, "finished_student", m)
        return out

    def rollout(self, weights: dict, t_len: int, beta: float) -> dict:
        import gtrxl

        t0, cpu0 = time.time(), time.process_time()
        self.load(self.student, weights)
        n, m = self.spec.n_envs, self.student.cfg.memory_slots
        if self.roles is None:
            self.roles = self.draw_roles(n, beta)
        teacher_acts, sampled = (x.clone() for x in self.roles)
        s_ring = gtrxl.rebuild_ring(self.student, self.ctx_obs, self.ctx_ep, self.ep_id)
        t_ring = gtrxl.rebuild_ring(self.teacher, self.ctx_obs, self.ctx_ep, self.ep_id)
        seq_obs = torch.zeros(n, m + t_len, self.student.cfg.obs_size)
        seq_ep = torch.zeros(n, m + t_len, dtype=torch.long)
        seq_obs[:, :m], seq_ep[:, :m] = self.ctx_obs, self.ctx_ep
        masks_out = torch.zeros(t_len, n, self.masks.shape[1], dtype=torch.bool)
        finished = {"teacher": [], "student": []}
        agree, legal = 0, 0
        ep_id = self.ep_id.clone()
        for t in range(t_len):
            self.tick()
            seq_obs[:, m + t], seq_ep[:, m + t], masks_out[t] = self.obs, ep_id, self.masks
            with torch.no_grad():
                t_logits, _, t_mem = self.teacher.step(self.obs, t_ring.memory, t_ring.length)
                s_logits, _, s_mem = self.student.step(self.obs, s_ring.memory, s_ring.length)
                t_best = gtrxl.masked_logits(t_logits, self.masks).argmax(-1)
                s_best = gtrxl.masked_logits(s_logits, self.masks).argmax(-1)
                agree += int((t_best == s_best).sum())
                legal += n
                action = torch.where(teacher_acts, self.pick(t_logits, self.masks, sampled),
                                     self.pick(s_logits, self.masks, sampled))
            t_ring.append(t_mem)
            s_ring.append(s_mem)
            o, _, d, infos = self.venv.step(action.numpy(), copy=True)
            done_idx = np.flatnonzero(d)
            for i in done_idx:
                info = infos[i]
                finished["teacher" if bool(teacher_acts[i]) else "student"].append(
                    {"env": int(i), "t": t, **{k: info.get(k) for k in EPISODE_KEYS}})
                ep_id[i] = self.next_ep
                self.next_ep += 1
            if len(done_idx):
                new_t, new_s = self.draw_roles(len(done_idx), beta)
                teacher_acts[done_idx], sampled[done_idx] = new_t, new_s
            clear = torch.from_numpy(d.copy())
            t_ring.clear(clear)
            s_ring.clear(clear)
            self.obs = torch.from_numpy(o)
            self.masks = self._masks()
        self.roles = (teacher_acts, sampled)
        self.ep_id = ep_id
        self.ctx_obs, self.ctx_ep = seq_obs[:, t_len:].clone(), seq_ep[:, t_len:].clone()
        return {"seq_obs": seq_obs.numpy(), "seq_ep": seq_ep.numpy(), "masks": masks_out.numpy(),
                "memory_len": s_ring.length.numpy(), "finished_teacher": finished["teacher"],
                "finished_student": finished["student"], "agree": agree, "legal_steps": legal, "pid": os.getpid(),
                "rollout_s": time.time() - t0, "cpu_s": time.process_time() - cpu0}


class AdversaryGame:
    """n `gridsentry.AdversaryEnv`s of `cfg` on the split's episodes (a seeded permutation per
    env, generator [seed, i]), auto-reset: the learned adversary's game (ppo_adversary.py)."""

    def __init__(self, cfg: dict, n_envs: int, seed: int):
        import gridsentry

        self.cfg = cfg
        self.envs = [gridsentry.AdversaryEnv(cfg) for _ in range(n_envs)]
        self.episodes = self.envs[0].episodes
        if not self.episodes:
            raise SystemExit("ppo_adversary.py needs split episodes (--split train on a dataset that has them)")
        self.rng = [np.random.default_rng([seed, i]) for i in range(n_envs)]
        self.order = [[] for _ in self.envs]
        self.skipped = 0  # episodes that ended before the first attack time
        self.current = [None] * len(self.envs)
        self.obs = np.stack([self._reset(i) for i in range(len(self.envs))])

    @property
    def n_lines(self) -> int:
        return self.envs[0].n_actions - 1

    def _reset(self, i: int) -> np.ndarray:
        for _ in range(10 * len(self.episodes)):
            if not self.order[i]:
                self.order[i] = list(self.rng[i].permutation(len(self.episodes)))
            ep = self.episodes[self.order[i].pop()]
            seed = int(self.rng[i].integers(2**62))
            try:
                obs = self.envs[i].reset(episode=ep["id"], seed=seed)
            except ValueError as e:
                if "before the adversary's first decision" in str(e):
                    self.skipped += 1
                    continue
                raise
            self.current[i] = ep["id"]
            return obs
        raise SystemExit("every episode ends before the adversary's first decision")

    def masks(self) -> np.ndarray:
        m = np.stack([e.action_mask()[: self.n_lines] for e in self.envs])
        m[~m.any(axis=1)] = True  # no attackable line connected: any choice is "no attack"
        return m

    def step(self, actions):
        rewards, dones, infos = np.zeros(len(self.envs), np.float32), np.zeros(len(self.envs), bool), []
        for i, (env, a) in enumerate(zip(self.envs, actions)):
            obs, r, done, info = env.step(int(a))
            rewards[i], dones[i] = r, done
            info = dict(info, episode_id=self.current[i])
            if done:
                obs = self._reset(i)
            self.obs[i] = obs
            infos.append(info)
        return self.obs.copy(), rewards, dones, infos


class AdversaryRolloutWorker(WorkerBase):
    """ppo_adversary.py's worker: an `AdversaryGame` of `n_envs` envs (config `env_config`, the
    protagonist model's path readable on every node) + a CPU copy of the adversary's policy."""

    def __init__(self, spec: WorkerSpec, seed: int, on_ray: bool = True):
        import gtrxl

        super().__init__(spec, seed, on_ray)
        self.game = AdversaryGame(spec.env_config, spec.n_envs, seed)
        self.policy = self.new_policy(lambda: gtrxl.FeedForwardPolicy(gtrxl.NetConfig.from_dict(spec.net)))
        self.policy.eval()
        self.obs = torch.from_numpy(self.game.obs.copy())
        self.masks = torch.from_numpy(self.game.masks())

    @staticmethod
    def merge(parts: list, m: int) -> dict:
        out = stacked(parts, t_major=("obs", "masks", "act", "logp", "val", "rew", "done"), env_major=("next_value",),
                      summed=("attacks", "prot_steps", "skipped"))
        out["ended"] = [e for p in parts for e in p["ended"]]
        return out

    def rollout(self, weights: dict, t_len: int) -> dict:
        t0, cpu0 = time.time(), time.process_time()
        self.load(self.policy, weights)
        n, scale = self.spec.n_envs, np.float32(self.spec.reward_scale)
        out = {"obs": torch.zeros(t_len, n, self.obs.shape[1]),
               "masks": torch.zeros(t_len, n, self.masks.shape[1], dtype=torch.bool),
               "act": torch.zeros(t_len, n, dtype=torch.long), "logp": torch.zeros(t_len, n),
               "val": torch.zeros(t_len, n), "rew": torch.zeros(t_len, n), "done": torch.zeros(t_len, n)}
        ended, attacks, prot_steps = [], np.zeros(self.masks.shape[1], np.int64), 0
        ep_ret, ep_len = np.zeros(n), np.zeros(n)
        for t in range(t_len):
            self.tick()
            out["obs"][t], out["masks"][t] = self.obs, self.masks
            with torch.no_grad():
                logits, value = self.policy(self.obs)
                action, dist = sample(logits, self.masks, self.gen)
            out["act"][t], out["logp"][t], out["val"][t] = action, dist.log_prob(action), value
            o, r, d, infos = self.game.step(action.numpy())
            r = r * scale
            ep_ret += r
            ep_len += [i["steps"] for i in infos]
            for i, info in enumerate(infos):
                prot_steps += info["steps"]
                if info["attacked"] is not None:
                    attacks[int(action[i])] += 1
                if d[i]:
                    ended.append({"return": ep_ret[i], "steps": ep_len[i], "game_over": info["game_over"]})
                    ep_ret[i] = ep_len[i] = 0
            out["rew"][t] = torch.from_numpy(r)
            out["done"][t] = torch.from_numpy(d.astype(np.float32))
            self.obs = torch.from_numpy(o)
            self.masks = torch.from_numpy(self.game.masks())
        with torch.no_grad():
            _, next_value = self.policy(self.obs)
        out = {k: v.numpy() for k, v in out.items()}
        out.update(next_value=next_value.numpy(), ended=ended, attacks=attacks, prot_steps=prot_steps,
                   skipped=self.game.skipped, pid=os.getpid(), rollout_s=time.time() - t0,
                   cpu_s=time.process_time() - cpu0)
        return out


WORKERS = {"ppo": RolloutWorker, "gtrxl": GTrXLRolloutWorker, "distill": DistillRolloutWorker,
           "adversary": AdversaryRolloutWorker}


def check_reachable(address: str, timeout_s: float = 3.0):
    """A clear error at once when nothing answers at `address` (HOST:PORT), instead of Ray's retries."""
    host, sep, port = address.rpartition(":")
    if not sep or not port.isdigit():
        raise SystemExit(f"--ray-address {address!r}: expected HOST:PORT of a Ray head (`ray start --head "
                         f"--node-ip-address 127.0.0.1 --port 6379` prints it), {INPROCESS!r}, or empty for a "
                         f"local instance")
    try:
        with socket.create_connection((host, int(port)), timeout=timeout_s):
            pass
    except OSError as e:
        raise SystemExit(f"--ray-address {address}: no Ray head reachable there ({e}); start one with `ray start "
                         f"--head --node-ip-address 127.0.0.1 --port {port}`, or leave --ray-address empty to start "
                         f"a local instance") from None


def connect(address: str, num_cpus: int | None, code_paths=()):
    """Join the cluster at `address`, or start a local instance on 127.0.0.1 (address ""; with
    `num_cpus` CPUs, default all). The workers import from tools/train and `code_paths`."""
    import ray

    job = ray.job_config.JobConfig(code_search_path=[str(HERE), *map(str, code_paths)])
    if ray.is_initialized():
        return ray
    if address:
        check_reachable(address)
        ray.init(address=address, job_config=job, log_to_driver=False)
    else:
        ray.init(address="local", _node_ip_address="127.0.0.1", include_dashboard=False, num_cpus=num_cpus,
                 object_store_memory=100 * 1024 * 1024, job_config=job, log_to_driver=False)
    return ray


def map_calls(fn, calls: list, address: str, code_paths=()) -> list:
    """[fn(*call) for call in calls] as Ray tasks of one CPU each, spread over the cluster at
    `address` ("" = a local instance on 127.0.0.1), results in the order of `calls`. A task whose
    worker dies is retried by Ray (max_retries 3); an exception raised by `fn` is raised here."""
    ray = connect(address, None, code_paths)
    try:
        task = ray.remote(num_cpus=1, max_retries=3)(fn)
        return ray.get([task.remote(*c) for c in calls])
    finally:
        ray.shutdown()


class RolloutPool:
    """`workers` rollout workers of `envs_per_worker` envs each, driven synchronously by the learner.

    `rollout(policy, t_len)` broadcasts the policy's weights, gathers every worker's rollout (in
    worker order: env j of worker w is column w·M + j), and returns them concatenated along the env
    axis. A worker that fails during it (its actor died, its node went away, or it raised) is
    replaced by a new incarnation that redoes the whole share; `restarts` counts them.
    `fault_plan` {(worker, epoch), ...}: the fault drill (`--fault-drill`): that worker dies during
    that epoch's rollout (on Ray its actor process is killed with `ray.kill` right after the
    rollout is sent; in process it raises half-way through)."""

    def __init__(self, spec: WorkerSpec, workers: int, seed: int, address: str = "", start_epoch: int = 0,
                 max_restarts: int = 3, fault_plan=()):
        if workers < 1:
            raise SystemExit(f"--workers {workers}: at least 1 (0 = the single-process loop without workers)")
        self.spec, self.workers, self.seed, self.start_epoch = spec, workers, seed, start_epoch
        self.address, self.max_restarts = address, max_restarts
        self.fault_plan = set(fault_plan)
        self.epoch = start_epoch
        self.restarts = 0
        self.last_failure = ""
        self.incarnation = [0] * workers
        self.ray = None if address == INPROCESS else connect(address, num_cpus=workers)
        if spec.kind not in WORKERS:
            raise ValueError(f"worker kind {spec.kind!r}: expected one of {sorted(WORKERS)}")
        self.worker_cls = WORKERS[spec.kind]
        self.remote_cls = None if self.ray is None else self.ray.remote(num_cpus=1, max_restarts=0,
                                                                        max_task_retries=0)(self.worker_cls)
        self.actors = [self._start(w) for w in range(workers)]
        self.nodes = sorted(set(self._call_all("node")))

    @property
    def n_envs(self) -> int:
        return self.workers * self.spec.n_envs

    def describe(self) -> str:
        where = ("in process" if self.ray is None else
                 f"Ray {'local instance' if not self.address else 'cluster ' + self.address}, {len(self.nodes)} node(s)")
        return (f"rollouts on {self.workers} worker(s) x {self.spec.n_envs} env(s) ({where}), worker restarts "
                f"{self.restarts}")

    def _start(self, w: int):
        seed = worker_seed(self.seed, w, self.incarnation[w], self.start_epoch)
        if self.ray is None:
            return self.worker_cls(self.spec, seed, on_ray=False)
        return self.remote_cls.options(scheduling_strategy="SPREAD").remote(self.spec, seed)

    def _call_all(self, method: str):
        if self.ray is None:
            return [getattr(a, method)() for a in self.actors]
        return self.ray.get([getattr(a, method).remote() for a in self.actors])

    def pids(self) -> list:
        return self._call_all("pid")

    def _restart(self, w: int, why: str):
        self.restarts += 1
        self.last_failure = f"worker {w}: {why}"
        if self.ray is not None:
            try:
                self.ray.kill(self.actors[w], no_restart=True)
            except Exception:
                pass
        self.incarnation[w] += 1
        self.actors[w] = self._start(w)

    def rollout(self, policy: torch.nn.Module, t_len: int, **kw) -> dict:
        """Every worker's `rollout(weights, t_len, **kw)`, merged by its class's `merge`."""
        t0 = time.time()
        weights = {k: v.detach().cpu().numpy() for k, v in policy.state_dict().items()}
        drills = {w for (w, e) in self.fault_plan if e == self.epoch}
        parts = [None] * self.workers
        todo = list(range(self.workers))
        attempts = 0
        while todo:
            attempts += 1
            if attempts > self.max_restarts + 1:
                raise RuntimeError(f"epoch {self.epoch}: rollout workers {todo} failed {self.max_restarts + 1} times "
                                   f"(--worker-restarts {self.max_restarts}); last: {self.last_failure}")
            if self.ray is None:
                for w in todo:
                    try:
                        if w in drills:
                            drills.discard(w)
                            self.actors[w].fail_after_steps = self.actors[w].steps_done + t_len // 2
                        parts[w] = self.actors[w].rollout(weights, t_len, **kw)
                    except RuntimeError as e:
                        parts[w] = e
            else:
                ref = self.ray.put(weights)
                pending = {w: self.actors[w].rollout.remote(ref, t_len, **kw) for w in todo}
                for w in drills & set(pending):
                    self.ray.kill(self.actors[w], no_restart=True)  # the drill: its rollout is under way
                drills -= set(pending)
                for w, fut in pending.items():
                    try:
                        parts[w] = self.ray.get(fut)
                    except self.ray.exceptions.RayError as e:  # the actor died, its node left, or it raised
                        parts[w] = e
            todo = [w for w in todo if isinstance(parts[w], Exception)]
            for w in todo:
                self._restart(w, str(parts[w]).splitlines()[0] if str(parts[w]) else type(parts[w]).__name__)
        self.epoch += 1
        merged = self.worker_cls.merge(parts, self.spec.n_envs)
        merged["worker_rollout_s"] = [p["rollout_s"] for p in parts]
        merged["worker_cpu_s"] = [p["cpu_s"] for p in parts]  # the worker process's CPU time (in process: the learner's)
        merged["wall_s"] = time.time() - t0
        return merged

    def rollout_into(self, policy, t_len: int, obs, masks, act, logp, val, rew, done):
        """`rollout` written into the learner's [t_len, n_envs, ...] tensors; returns the episodes
        that ended (their infos: final_reward, final_score, episode_steps, ...), the illegal-step
        count and the bootstrap values [n_envs]."""
        r = self.rollout(policy, t_len)
        for buf, key in ((obs, "obs"), (masks, "masks"), (act, "act"), (logp, "logp"), (val, "val"), (rew, "rew"),
                         (done, "done")):
            buf.copy_(torch.from_numpy(r[key]))
        self.last = r
        return r["finished"], r["illegal"], torch.from_numpy(r["next_value"])

    def metrics(self) -> dict:
        """Per-epoch figures of the workers for the logger."""
        r = getattr(self, "last", None) or {}
        busy = r.get("worker_rollout_s") or [float("nan")]
        playing = sum(busy) if self.ray is None else max(busy)  # in process the workers run one after the other
        return {"workers/restarts": self.restarts, "workers/rollout_wall_s": r.get("wall_s", float("nan")),
                "workers/worker_rollout_s_max": max(busy),
                "workers/broadcast_gather_s": r.get("wall_s", float("nan")) - playing}

    def close(self):
        if self.ray is not None:
            for a in self.actors:
                try:
                    self.ray.kill(a, no_restart=True)
                except Exception:
                    pass
            self.ray.shutdown()
