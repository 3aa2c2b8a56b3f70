"""DM Control suite tasks as Gymnasium envs (our own wrapper; no shimmy).

States: the observation dict flattened to float32 in sorted key order (fixed, documented, and
independent of dm_control's dict order). Pixels: one `[3, H, W]` uint8 render per (repeated) step,
stacked by `d2rl.envs.pixels.FrameStack`. DMC tasks end only by their time limit, so the last step
is `truncated=True, terminated=False` (a task that reports discount 0 would give terminated=True).
"""

from __future__ import annotations

import math
import os
from functools import cache
from typing import Any, ClassVar

os.environ.setdefault("MUJOCO_GL", "egl")  # before dm_control picks its GL backend

import gymnasium as gym
import numpy as np

from d2rl.config import ConfigError

PIXEL_REPEAT = {"finger-spin": 2, "walker-walk": 2, "cartpole-swingup": 8}
"""The paper's (CURL's) action repeat for pixels; every other task uses 4."""
PIXEL_CAMERA = {"quadruped": 2}
"""Camera per domain for pixels, as CURL; every other domain uses camera 0."""


def default_pixel_repeat(env_id: str) -> int:
    """The paper's action repeat for pixels on this task."""
    return PIXEL_REPEAT.get(env_id, 4)


def dm_control_version() -> str:
    """The installed dm-control version: part of a run's identity."""
    from importlib.metadata import version

    return version("dm-control")


@cache
def step_limit(env_id: str) -> int:
    """The task's own time limit in control steps (before action repeat); 0 if unlimited."""
    from dm_control import suite

    domain, task = env_id.split("-", 1)
    env = suite.load(domain, task, task_kwargs={"random": 0})
    limit = env._step_limit
    env.close()
    return 0 if math.isinf(limit) else round(limit)


class DMCEnv(gym.Env):
    """`dm_control.suite.load(domain, task, task_kwargs={"random": seed})` behind the Gymnasium API."""

    metadata: ClassVar[dict] = {"render_modes": ["rgb_array"]}

    def __init__(
        self,
        env_id: str,
        seed: int,
        action_repeat: int = 1,
        pixels: bool = False,
        render_quality: str = "fast",
        image_size: int = 100,
    ):
        from dm_control import suite

        domain, task = env_id.split("-", 1)
        self.env_id = env_id
        self._env = suite.load(domain, task, task_kwargs={"random": seed})
        self._physics = self._env.physics
        if render_quality == "fast":  # must precede the first render: the GL context reads it once
            self._physics.model.vis.quality.shadowsize = 0
            self._physics.model.vis.quality.offsamples = 0
        self.render_mode = "rgb_array"
        self.camera_id = PIXEL_CAMERA.get(domain, 0)
        self._size = image_size
        self._camera = None  # built at the first render; reusing it is ~2.5x faster than physics.render
        self._pixels = pixels
        self._repeat = action_repeat
        limit = self._env._step_limit
        self.max_episode_steps = 0 if math.isinf(limit) else math.ceil(round(limit) / action_repeat)

        spec = self._env.observation_spec()
        self._keys = tuple(sorted(spec))  # fixed flatten order, whatever dm_control's dict order
        dim = sum(int(np.prod(spec[k].shape)) for k in self._keys)
        if pixels:
            self.observation_space = gym.spaces.Box(0, 255, (3, image_size, image_size), np.uint8)
        else:
            self.observation_space = gym.spaces.Box(-np.inf, np.inf, (dim,), np.float32)
        aspec = self._env.action_spec()
        lo = np.broadcast_to(aspec.minimum, aspec.shape).astype(np.float64)
        hi = np.broadcast_to(aspec.maximum, aspec.shape).astype(np.float64)
        if np.any(np.abs(np.concatenate([lo, hi])) > 1e6):
            self._env.close()
            raise ConfigError(
                f"dmc:{env_id} has (practically) unbounded actions; cannot rescale [-1, 1] to them"
            )
        self._scale, self._offset = (hi - lo) / 2.0, (hi + lo) / 2.0
        self._identity = bool(np.all(lo == -1.0) and np.all(hi == 1.0))  # most suite tasks: skip the affine
        self.action_space = gym.spaces.Box(-1.0, 1.0, aspec.shape, np.float32)
        self.action_space.seed(seed)
        self.observation_space.seed(seed)

    # ---- observations ---------------------------------------------------------------------
    def _flat(self, obs: dict[str, Any]) -> np.ndarray:
        return np.concatenate([np.ravel(obs[k]) for k in self._keys], dtype=np.float32)

    def _frame(self) -> np.ndarray:
        """The pixel camera's `[H, W, 3]` buffer (reused by the next render: copy to keep)."""
        if self._camera is None:
            from dm_control.mujoco.engine import Camera

            self._camera = Camera(self._physics, self._size, self._size, self.camera_id)
        return self._camera.render()

    def render(self) -> np.ndarray:
        """RGB frame `[H, W, 3]` uint8 from the pixel camera (a fresh array, safe to keep)."""
        return self._frame().copy()

    def _observe(self, ts) -> np.ndarray:
        if self._pixels:  # one copy: HWC buffer -> fresh CHW array
            return np.ascontiguousarray(self._frame().transpose(2, 0, 1))
        return self._flat(ts.observation)

    # ---- Gymnasium API ---------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """`seed=None` continues the task's own random stream (seeded at construction)."""
        if seed is not None:
            self._env.task._random = np.random.RandomState(seed)
        return self._observe(self._env.reset()), {}

    def step(self, action):
        """One agent decision: `action_repeat` control steps with summed reward; info says how many were taken."""
        a = np.clip(action, -1.0, 1.0)
        if not self._identity:
            a = a * self._scale + self._offset
        total, n = 0.0, 0
        for _ in range(self._repeat):
            n += 1
            ts = self._env.step(a)
            total += ts.reward or 0.0
            if ts.last():
                break
        last = ts.last()
        terminated = last and ts.discount == 0.0
        info = {"env_steps": n}  # fewer than the repeat when the episode ends inside it
        return self._observe(ts), float(total), terminated, last and not terminated, info

    def close(self) -> None:
        self._camera = None
        self._env.close()
