"""dm_control's Jaco-arm manipulation tasks from features, behind the common contract.

`manip:reach_site_features` is Figure 5's "Jaco Reach": the paper ran the same robot and task family
in another simulator (clvrai furniture), so this is a stated substitute. Observations: the dict
flattened to float32 in sorted key order (45 values for reach_site_features); actions in [-1, 1]
rescaled to the arm's bounds (9 values); 250 control steps of 0.04 s per episode, which end by the
time limit (truncated). The task's random stream is the composer environment's own, seeded at
construction; a reset with a seed rebuilds the environment under that seed.
"""

from __future__ import annotations

import math
import os
from functools import cache
from typing import Any

os.environ.setdefault("MUJOCO_GL", "egl")  # before dm_control picks its GL backend

import gymnasium as gym
import numpy as np

from d2rl.config import ConfigError

TASKS = ("reach_site_features", "reach_duplo_features")
"""Jaco tasks from features whose reward a policy can learn from states (the paper's panel: reach_site)."""


def parse_id(env_id: str) -> str:
    if env_id not in TASKS:
        raise ConfigError(f"unknown manipulation task {env_id!r}; valid tasks: {', '.join(TASKS)}")
    return env_id


def _load(env_id: str, seed: int):
    from dm_control import manipulation

    return manipulation.load(parse_id(env_id), seed=seed)


@cache
def max_episode_steps(env_id: str) -> int:
    env = _load(env_id, 0)
    try:
        return round(env._time_limit / env.control_timestep())  # composer keeps the limit in seconds
    finally:
        env.close()


class ManipEnv(gym.Env):
    """`dm_control.manipulation.load(task, seed=seed)` behind the Gymnasium API."""

    def __init__(self, env_id: str, seed: int, action_repeat: int = 1):
        self.env_id, self._repeat = parse_id(env_id), action_repeat
        self._env = _load(env_id, seed)
        spec = self._env.observation_spec()
        self._keys = tuple(sorted(spec))
        dim = sum(int(np.prod(spec[k].shape)) for k in self._keys)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (dim,), np.float32)
        aspec = self._env.action_spec()
        lo, hi = aspec.minimum.astype(np.float64), aspec.maximum.astype(np.float64)
        self._scale, self._offset = (hi - lo) / 2.0, (hi + lo) / 2.0
        self.action_space = gym.spaces.Box(-1.0, 1.0, aspec.shape, np.float32)
        self.action_space.seed(seed)
        limit = self._env._time_limit / self._env.control_timestep()
        self.max_episode_steps = 0 if math.isinf(limit) else math.ceil(round(limit) / action_repeat)

    def _flat(self, obs: dict[str, Any]) -> np.ndarray:
        return np.concatenate([np.ravel(obs[k]) for k in self._keys], dtype=np.float32)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """`seed=None` continues the task's own random stream; a seed rebuilds the task under it."""
        if seed is not None:
            self._env.close()
            self._env = _load(self.env_id, seed)
        return self._flat(self._env.reset().observation), {}

    def step(self, action):
        a = np.clip(action, -1.0, 1.0) * self._scale + self._offset
        total = 0.0
        for _ in range(self._repeat):
            ts = self._env.step(a)
            total += ts.reward or 0.0
            if ts.last():
                break
        last = ts.last()
        terminated = last and ts.discount == 0.0
        return self._flat(ts.observation), float(total), terminated, last and not terminated, {}

    def close(self) -> None:
        self._env.close()
