"""Rollout workers for the PPO learners, on Ray or in this process (the same code either way).

Owns: the worker (a `gridsentry.VecEnv` of `envs_per_worker` envs and a CPU copy of the
policy, its own sampling generator), the pool the learner drives each epoch (weights broadcast,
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


class RolloutWorker:
    """A VecEnv + a CPU policy copy. `rollout` plays `t_len` steps of each env with the given
    weights and returns the transitions, the episodes that ended, and the bootstrap values."""

    def __init__(self, spec: WorkerSpec, seed: int, on_ray: bool = True):
        import gridsentry
        import gtrxl

        if on_ray:  # in process, the learner's --threads stay
            torch.set_num_threads(spec.threads)
        self.on_ray = on_ray
        self.spec = spec
        self.seed = seed
        self.venv = gridsentry.VecEnv(spec.env_config, spec.n_envs, seed=seed)
        with torch.random.fork_rng(devices=[]):  # its init draws nothing from the learner's RNG (in process)
            self.policy = gtrxl.FeedForwardPolicy(gtrxl.NetConfig.from_dict(spec.net))
        self.policy.eval()
        self.gen = torch.Generator().manual_seed(seed)
        self.obs = torch.from_numpy(self.venv.reset(copy=True))
        self.masks = self._masks()
        self.fail_after_steps = -1  # the in-process fault drill: raise after this many steps
        self.steps_done = 0

    def pid(self) -> int:
        return os.getpid()

    def node(self) -> str:
        if not self.on_ray:
            return "this process"
        import ray

        return ray.get_runtime_context().get_node_id()

    def _masks(self) -> torch.Tensor:
        import train_common as common

        return torch.from_numpy(common.safe_masks(self.venv.action_masks()))

    def _value(self, obs: torch.Tensor) -> torch.Tensor:
        with torch.no_grad():
            return self.policy(obs)[1]

    def rollout(self, weights: dict, t_len: int) -> dict:
        import gtrxl
        import train_common as common

        t0, cpu0 = time.time(), time.process_time()
        self.policy.load_state_dict({k: torch.tensor(v) for k, v in weights.items()})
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
            if 0 <= self.fail_after_steps <= self.steps_done:
                raise RuntimeError(f"fault drill: worker (seed {self.seed}) stops after {self.steps_done} steps")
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
            self.steps_done += 1
        out["next_value"] = self._value(self.obs)
        out = {k: v.numpy() for k, v in out.items()}
        out.update(finished=finished, illegal=illegal, pid=os.getpid(), rollout_s=time.time() - t0,
                   cpu_s=time.process_time() - cpu0)
        return out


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
        self.remote_cls = None if self.ray is None else self.ray.remote(num_cpus=1, max_restarts=0,
                                                                        max_task_retries=0)(RolloutWorker)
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
            return RolloutWorker(self.spec, seed, on_ray=False)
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

    def rollout(self, policy: torch.nn.Module, t_len: int) -> dict:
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
                        parts[w] = self.actors[w].rollout(weights, t_len)
                    except RuntimeError as e:
                        parts[w] = e
            else:
                ref = self.ray.put(weights)
                pending = {w: self.actors[w].rollout.remote(ref, t_len) for w in todo}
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
        merged = {k: np.concatenate([p[k] for p in parts], axis=1) for k in ("obs", "masks", "act", "logp", "val",
                                                                             "rew", "done")}
        merged["next_value"] = np.concatenate([p["next_value"] for p in parts])
        m = self.spec.n_envs
        merged["finished"] = [{**e, "worker": w, "env": w * m + e["env"]} for w, p in enumerate(parts)
                              for e in p["finished"]]
        merged["illegal"] = sum(p["illegal"] for p in parts)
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
