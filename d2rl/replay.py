"""Preallocated replay with a member axis: member k stores and samples only its own transitions.

Sampling uses one NumPy generator per member, so a member's minibatches depend on its seed alone.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import Tensor


class ReplayBuffer:
    """Ring buffer of ``[K, capacity, ...]`` tensors on the training device."""

    def __init__(self, members: int, capacity: int, obs_shape: tuple[int, ...], act_dim: int,
                 seeds: list[int], device: str | torch.device = "cpu", obs_dtype: torch.dtype = torch.float32):
        self.K, self.capacity, self.device = members, capacity, torch.device(device)
        shape = (members, capacity)
        self.obs = torch.zeros(shape + tuple(obs_shape), dtype=obs_dtype, device=self.device)
        self.next_obs = torch.zeros_like(self.obs)
        self.act = torch.zeros(shape + (act_dim,), device=self.device)
        self.rew = torch.zeros(shape, device=self.device)
        self.done = torch.zeros(shape, device=self.device)
        self.ptr = 0
        self.size = 0
        self.rngs = [np.random.default_rng([s, 0x5EED]) for s in seeds]
        self._rows = torch.arange(members, device=self.device)[:, None]

    def add(self, obs: Tensor, act: Tensor, rew: Tensor, next_obs: Tensor, done: Tensor,
            first: object = None) -> None:
        """Append one transition per member (tensors ``[K, ...]``); ``done`` means terminated, not truncated.

        ``first`` (episode starts) matters only to the pixel buffer, which stores frames once.
        """
        i = self.ptr
        self.obs[:, i] = obs
        self.act[:, i] = act
        self.rew[:, i] = rew
        self.next_obs[:, i] = next_obs
        self.done[:, i] = done
        self.ptr = (i + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def sample_indices(self, batch: int) -> Tensor:
        idx = np.stack([rng.integers(0, self.size, size=batch) for rng in self.rngs])
        return torch.from_numpy(idx).to(self.device)

    def sample(self, batch: int) -> dict[str, Tensor]:
        idx = self.sample_indices(batch)
        r = self._rows
        return {"obs": self.obs[r, idx], "act": self.act[r, idx], "rew": self.rew[r, idx],
                "next_obs": self.next_obs[r, idx], "done": self.done[r, idx]}

    def state_dict(self) -> dict:
        n = self.size
        return {"obs": self.obs[:, :n].clone(), "next_obs": self.next_obs[:, :n].clone(),
                "act": self.act[:, :n].clone(), "rew": self.rew[:, :n].clone(), "done": self.done[:, :n].clone(),
                "ptr": self.ptr, "size": n, "rngs": [rng.bit_generator.state for rng in self.rngs]}

    def load_state_dict(self, sd: dict) -> None:
        n = int(sd["size"])
        for name in ("obs", "next_obs", "act", "rew", "done"):
            getattr(self, name)[:, :n] = sd[name].to(self.device)
        self.ptr, self.size = int(sd["ptr"]), n
        for rng, st in zip(self.rngs, sd["rngs"]):
            rng.bit_generator.state = st
