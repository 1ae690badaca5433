"""gymnasium wrappers of ``gridsentry.Env`` and ``gridsentry.VecEnv`` (needs ``pip install gymnasium``).

* ``GridSentryEnv(config=None, **overrides)``: a ``gymnasium.Env`` with a ``Box`` observation
  (float32 [obs_size], the ObsSpec encoding) and a ``Discrete(n_actions)`` action (the action
  table). ``terminated`` is a game over, ``truncated`` the end of the chronic or ``max_steps``.
  ``info["action_mask"]`` is the legality mask of the next step. ``reset(options=...)`` accepts
  ``chronic`` and ``start``, or ``episode`` (a split episode id of the ``episodes`` config); without
  them the episode (with ``episodes``: one of the split's; else a chronic among the config's) and
  the adversary's seed are drawn from gymnasium's ``np_random``, so ``reset(seed=s)`` repeats.
* ``GridSentryVectorEnv(config=None, num_envs=1, seed=0)``: a ``gymnasium.vector.VectorEnv`` in
  same-step autoreset mode (the obs of a finished env is the first obs of its next episode;
  ``infos["final_obs"]`` holds the last one). ``infos["action_mask"]`` is [num_envs, n_actions].

Both are registered as ``gridsentry/L2RPN-v0`` (and the vector one as its vector entry point)
when this module is imported.
"""

from __future__ import annotations

import json
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.vector import VectorEnv
from gymnasium.vector.vector_env import AutoresetMode

from gridsentry._native import Env, VecEnv

__all__ = ["GridSentryEnv", "GridSentryVectorEnv"]


# Bounds of the encoded fields that have them (see the ObsSpec docs); the rest are unbounded.
_BOUNDS = {
    "rho": (0.0, 3.0),
    "line_status": (0.0, 1.0),
    "topo_bus2": (0.0, 1.0),
    "topo_disconnected": (0.0, 1.0),
    "timestep_overflow": (0.0, np.inf),
    "cooldown_line": (0.0, np.inf),
    "cooldown_sub": (0.0, np.inf),
}


def _spaces(env):
    spec = json.loads(env.obs_spec_json)
    low = np.full(spec["size"], -np.inf, dtype=np.float32)
    high = np.full(spec["size"], np.inf, dtype=np.float32)
    for f in spec["fields"]:
        lo, hi = _BOUNDS.get(f["name"], (-np.inf, np.inf))
        low[f["offset"] : f["offset"] + f["len"]] = lo
        high[f["offset"] : f["offset"] + f["len"]] = hi
    obs = spaces.Box(low=low, high=high, dtype=np.float32)
    return obs, spaces.Discrete(env.n_actions)


class GridSentryEnv(gymnasium.Env):
    metadata = {"render_modes": []}

    def __init__(self, config: dict | None = None, **overrides: Any):
        self.config = dict(config or {}, **overrides)
        self.env = Env(self.config)
        self.observation_space, self.action_space = _spaces(self.env)
        self.reward_range = self.env.reward_range

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        options = dict(options or {})
        chronic = options.pop("chronic", None)
        episode = options.pop("episode", None)
        start = int(options.pop("start", 0))
        if options:
            raise ValueError(f"reset options: unknown keys {sorted(options)} (known: chronic, start, episode)")
        episodes = self.env.episodes
        if chronic is None and episode is None and episodes:
            # With the `episodes` config: one of the split's episodes, drawn from gymnasium's RNG.
            episode = episodes[int(self.np_random.integers(len(episodes)))]["id"]
        if episode is not None:
            obs = self.env.reset(episode=int(episode), seed=int(self.np_random.integers(2**63)))
        else:
            if chronic is None:
                # Episodes are drawn from gymnasium's seeded RNG, so reset(seed=s) is reproducible.
                names = self.env.chronics
                chronic = names[int(self.np_random.integers(len(names)))]
            obs = self.env.reset(chronic=chronic, start=start, seed=int(self.np_random.integers(2**63)))
        return obs, {"action_mask": self.env.action_mask(), "chronic": self.env.chronic,
                     "episode": self.env.episode}

    def step(self, action):
        if isinstance(action, np.ndarray) and action.shape == ():
            action = action.item()
        obs, reward, done, info = self.env.step(action)
        terminated = bool(info["game_over"])
        truncated = bool(done) and not terminated
        info["action_mask"] = self.env.action_mask()
        return obs, float(reward), terminated, truncated, info

    def action_masks(self) -> np.ndarray:
        """The legality mask (the name sb3-contrib's MaskablePPO looks for)."""
        return self.env.action_mask()

    def __getstate__(self):
        return {"config": self.env.config}

    def __setstate__(self, state):
        self.__init__(state["config"])


class GridSentryVectorEnv(VectorEnv):
    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.SAME_STEP}

    def __init__(
        self, config: dict | None = None, num_envs: int = 1, seed: int = 0, threads: int = 1, **overrides
    ):
        self.config = dict(config or {}, **overrides)
        self.env = VecEnv(self.config, num_envs, seed, threads)
        self.num_envs = num_envs
        self.single_observation_space, self.single_action_space = _spaces(self.env)
        self.observation_space = gymnasium.vector.utils.batch_space(
            self.single_observation_space, num_envs
        )
        self.action_space = gymnasium.vector.utils.batch_space(self.single_action_space, num_envs)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if options:
            raise ValueError("GridSentryVectorEnv.reset takes no options")
        obs = self.env.reset(seed=seed, copy=True)
        return obs, {"action_mask": self.env.action_masks()}

    def step(self, actions):
        obs, rewards, dones, infos = self.env.step(np.asarray(actions, dtype=np.int64), copy=True)
        terminations = np.array([i["game_over"] for i in infos], dtype=bool)
        truncations = dones & ~terminations
        merged: dict[str, Any] = {}
        for k, info in enumerate(infos):
            merged = self._add_info(merged, info, k)
        merged["action_mask"] = self.env.action_masks()
        return obs, rewards.astype(np.float64), terminations, truncations, merged

    def action_masks(self) -> np.ndarray:
        return self.env.action_masks()


def _register() -> None:
    env_id = "gridsentry/L2RPN-v0"
    if env_id not in gymnasium.registry:
        gymnasium.register(
            id=env_id,
            entry_point="gridsentry.gym:GridSentryEnv",
            vector_entry_point="gridsentry.gym:GridSentryVectorEnv",
        )


_register()
