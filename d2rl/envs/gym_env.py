"""Gymnasium envs behind the common contract: actions in [-1, 1], flat float32 observations.

One wrapper does rescaling, casting, action repeat and first-reset seeding, instead of a stack of
Gymnasium wrappers: `step` runs once per packed env per training step, in Python.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from d2rl.config import ConfigError


class GymAdapter(gym.Wrapper):
    """`gym.make(env_id)` with actions in [-1, 1], flat float32 obs, and seeded first reset."""

    def __init__(self, env_id: str, seed: int, action_repeat: int = 1):
        env = gym.make(env_id, disable_env_checker=True)
        super().__init__(env)
        act, ob = env.action_space, env.observation_space
        if not isinstance(act, gym.spaces.Box):
            env.close()
            raise ConfigError(
                f"{env_id!r} has {type(act).__name__} actions; d2rl agents need continuous (Box) actions"
            )
        if not isinstance(ob, gym.spaces.Box):
            env.close()
            raise ConfigError(
                f"{env_id!r} has {type(ob).__name__} observations; the gym family needs Box observations"
            )
        lo, hi = act.low.astype(np.float64), act.high.astype(np.float64)
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
            env.close()
            raise ConfigError(f"{env_id!r} has unbounded actions; cannot rescale [-1, 1] to them")
        # a in [-1, 1] -> lo + (a + 1) / 2 * (hi - lo)
        self._scale = ((hi - lo) / 2.0).astype(act.dtype)
        self._offset = ((hi + lo) / 2.0).astype(act.dtype)
        self.action_space = gym.spaces.Box(-1.0, 1.0, act.shape, np.float32)
        self.observation_space = gym.spaces.Box(
            ob.low.astype(np.float32).ravel(), ob.high.astype(np.float32).ravel(), dtype=np.float32
        )
        self.action_space.seed(seed)
        self.observation_space.seed(seed)
        self._seed: int | None = seed
        self._repeat = action_repeat

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        if seed is None:  # first reset uses make's seed; later ones continue the env's stream
            seed, self._seed = self._seed, None
        else:
            self._seed = None
        obs, info = self.env.reset(seed=seed, options=options)
        return np.asarray(obs, dtype=np.float32).ravel(), info

    def step(self, action):
        """One agent decision: `action_repeat` steps with summed reward; info says how many were taken."""
        a = np.clip(action, -1.0, 1.0) * self._scale + self._offset
        total, n = 0.0, 0
        for _ in range(self._repeat):
            n += 1
            obs, reward, terminated, truncated, info = self.env.step(a)
            total += float(reward)
            if terminated or truncated:
                break
        info = {**info, "env_steps": n}  # fewer than the repeat when the episode ends inside it
        return np.asarray(obs, dtype=np.float32).ravel(), total, terminated, truncated, info
