"""Frame stacking for pixel envs: `[3, H, W]` frames -> `[3 * k, H, W]`, newest frame last.

The replay buffer keeps only the last frame (`obs[-3:]`) of each stacked observation.
"""

from __future__ import annotations

from collections import deque

import gymnasium as gym
import numpy as np


class FrameStack(gym.Wrapper):
    """Stack the last `k` frames along channels; reset fills the stack with the first frame (as CURL)."""

    def __init__(self, env: gym.Env, k: int = 3):
        super().__init__(env)
        c, h, w = env.observation_space.shape
        self._k = k
        self._frames: deque[np.ndarray] = deque(maxlen=k)
        self.observation_space = gym.spaces.Box(0, 255, (c * k, h, w), np.uint8)

    def reset(self, **kwargs):
        frame, info = self.env.reset(**kwargs)
        for _ in range(self._k):
            self._frames.append(frame)
        return np.concatenate(self._frames, axis=0), info

    def step(self, action):
        frame, reward, terminated, truncated, info = self.env.step(action)
        self._frames.append(frame)
        return np.concatenate(self._frames, axis=0), reward, terminated, truncated, info
