"""Pixel replay that stores every rendered frame once, with a member axis (one ring per member).

A stacked observation ``[3 * S, H, W]`` (S frames, newest last) shares S - 1 frames with the next
one, and ``next_obs`` of a transition is ``obs`` of the following one. Storing both stacks would keep
each frame 2 * S times; here a transition keeps only the S + 1 frame numbers of ``obs`` and
``next_obs`` (``ids[:S]`` and ``ids[1:]``) and the frames live once in ``frames``. An episode's first
transition also stores its starting stack (a reset stack of S copies of one frame takes one slot).

Frames are a ring slightly larger than the transition ring (``FRAME_RESERVE``) so that the starting
stacks of short episodes fit. Should a frame still in use be overwritten anyway (episodes of a few
steps), the oldest transitions that use it are dropped from that member's window, never returned
with a wrong frame.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import Tensor

FRAME_CHANNELS = 3
FRAME_RESERVE = 0.10
"""Extra frame slots, as a fraction of capacity: room for the starting stacks of episodes."""


class FrameReplay:
    """Ring buffer of ``K`` members; frames ``uint8 [K, F, 3, H, W]`` on the training device."""

    def __init__(self, members: int, capacity: int, obs_shape: tuple[int, ...], act_dim: int,
                 seeds: list[int], device: str | torch.device = "cpu"):
        c, h, w = obs_shape
        if c % FRAME_CHANNELS:
            raise ValueError(f"pixel observations need 3 channels per frame, got shape {tuple(obs_shape)}")
        self.K, self.capacity, self.device = members, capacity, torch.device(device)
        self.stack = c // FRAME_CHANNELS
        self.frame_capacity = capacity + int(FRAME_RESERVE * capacity) + 2 * self.stack
        self.frames = torch.zeros((members, self.frame_capacity, FRAME_CHANNELS, h, w), dtype=torch.uint8,
                                  device=self.device)
        self.act = torch.zeros((members, capacity, act_dim), device=self.device)
        self.rew = torch.zeros((members, capacity), device=self.device)
        self.done = torch.zeros((members, capacity), device=self.device)
        # Absolute frame numbers (frame n lives in slot n % F) of obs (ids[:S]) and next_obs (ids[1:]).
        self.ids = np.zeros((members, capacity, self.stack + 1), dtype=np.int64)
        self.n_frames = np.zeros(members, dtype=np.int64)  # frames written so far, per member
        self.valid = np.zeros(members, dtype=np.int64)  # newest transitions whose frames are all held
        self.stack_ids = np.full((members, self.stack), -1, dtype=np.int64)  # frames of the latest next_obs
        self.ptr, self.added = 0, 0
        self.rngs = [np.random.default_rng([s, 0x5EED]) for s in seeds]
        self._rows = torch.arange(members, device=self.device)[:, None, None]

    # ---- writing -------------------------------------------------------------------------------
    @property
    def size(self) -> int:
        """Transitions every member can sample (the members' windows differ only after evictions)."""
        return int(self.valid.min())

    def _put(self, k: int, frame: Tensor) -> int:
        n = int(self.n_frames[k])
        self.frames[k, n % self.frame_capacity] = frame
        self.n_frames[k] = n + 1
        return n

    def add(self, obs: Tensor, act: Tensor, rew: Tensor, next_obs: Tensor, done: Tensor,
            first: object = None) -> None:
        """Append one transition per member (tensors ``[K, ...]``); ``done`` means terminated, not truncated.

        ``first[k]``: ``obs[k]`` starts an episode, so its stack is stored; otherwise ``obs[k]`` is the
        previous ``next_obs[k]`` and only the newest frame of ``next_obs[k]`` is new.
        """
        S, fc = self.stack, FRAME_CHANNELS
        first = np.ones(self.K, bool) if first is None else np.asarray(first, dtype=bool).reshape(self.K)
        first = first | (self.stack_ids[:, 0] < 0)  # nothing to continue from: store the stack
        for k in np.flatnonzero(first):
            ids = []
            for j in range(S):
                frame = obs[k, j * fc : (j + 1) * fc]
                if ids and torch.equal(frame, self.frames[k, ids[-1] % self.frame_capacity]):
                    ids.append(ids[-1])  # a reset stack repeats its first frame: keep it once
                else:
                    ids.append(self._put(k, frame))
            self.stack_ids[k] = ids
        # The newest frame of every member's next_obs, in one indexed write.
        new = self.n_frames.copy()
        slots = torch.as_tensor(new % self.frame_capacity, device=self.device)
        self.frames[torch.arange(self.K, device=self.device), slots] = next_obs[:, -fc:].to(self.frames.dtype)
        self.n_frames += 1

        i = self.ptr
        self.ids[:, i, :S] = self.stack_ids
        self.ids[:, i, S] = new
        self.stack_ids = self.ids[:, i, 1:].copy()
        self.act[:, i] = act
        self.rew[:, i] = rew
        self.done[:, i] = done
        self.ptr, self.added = (i + 1) % self.capacity, self.added + 1
        self.valid = np.minimum(self.valid + 1, self.capacity)
        self._evict()

    def _evict(self) -> None:
        """Drop each member's oldest transitions whose oldest frame has been overwritten."""
        for k in range(self.K):
            oldest_held = self.n_frames[k] - self.frame_capacity
            while self.valid[k] > 1 and self.ids[k, (self.ptr - self.valid[k]) % self.capacity, 0] < oldest_held:
                self.valid[k] -= 1

    # ---- reading -------------------------------------------------------------------------------
    def _slots(self, idx: np.ndarray) -> np.ndarray:
        """Logical indices ``[K, N]`` (0 = member's oldest held transition) -> ring slots."""
        return (self.ptr - self.valid[:, None] + idx) % self.capacity

    def _stacks(self, frame_ids: np.ndarray) -> Tensor:
        """Frame numbers ``[K, N, S]`` -> stacked observations ``uint8 [K, N, 3 * S, H, W]``."""
        k, n, s = frame_ids.shape
        slots = torch.as_tensor(frame_ids % self.frame_capacity, device=self.device)
        return self.frames[self._rows, slots].reshape(k, n, s * FRAME_CHANNELS, *self.frames.shape[-2:])

    def sample_indices(self, batch: int) -> np.ndarray:
        return np.stack([rng.integers(0, int(v), size=batch) for rng, v in zip(self.rngs, self.valid)])

    def sample(self, batch: int) -> dict[str, Tensor]:
        slots = self._slots(self.sample_indices(batch))
        ids = self.ids[np.arange(self.K)[:, None], slots]  # [K, B, S + 1]
        r, t = self._rows[:, :, 0], torch.as_tensor(slots, device=self.device)
        return {"obs": self._stacks(ids[..., :-1]), "act": self.act[r, t], "rew": self.rew[r, t],
                "next_obs": self._stacks(ids[..., 1:]), "done": self.done[r, t]}

    def gather(self, idx: Tensor) -> dict[str, Tensor]:
        """Observations and actions of logical rows ``idx [K, N]`` (the fixed srank batch)."""
        slots = self._slots(idx.cpu().numpy())
        ids = self.ids[np.arange(self.K)[:, None], slots]
        t = torch.as_tensor(slots, device=self.device)
        return {"obs": self._stacks(ids[..., :-1]), "act": self.act[self._rows[:, :, 0], t]}

    def nbytes(self) -> int:
        """Bytes held by the buffer's arrays (frames, frame numbers, actions, rewards, dones)."""
        tensors = (self.frames, self.act, self.rew, self.done)
        return sum(t.nbytes for t in tensors) + self.ids.nbytes

    # ---- checkpoints ---------------------------------------------------------------------------
    def state_dict(self) -> dict:
        n_tr = min(self.added, self.capacity)  # rows ever written (the ring fills from slot 0)
        n_fr = int(min(self.n_frames.max(), self.frame_capacity))
        return {"frames": self.frames[:, :n_fr].clone(), "ids": torch.from_numpy(self.ids[:, :n_tr].copy()),
                "act": self.act[:, :n_tr].clone(), "rew": self.rew[:, :n_tr].clone(),
                "done": self.done[:, :n_tr].clone(), "n_frames": torch.from_numpy(self.n_frames.copy()),
                "valid": torch.from_numpy(self.valid.copy()), "stack_ids": torch.from_numpy(self.stack_ids.copy()),
                "ptr": self.ptr, "added": self.added, "rngs": [rng.bit_generator.state for rng in self.rngs]}

    def load_state_dict(self, sd: dict) -> None:
        n_fr, n_tr = sd["frames"].shape[1], sd["ids"].shape[1]
        self.frames[:, :n_fr] = sd["frames"].to(self.device)
        self.ids[:, :n_tr] = sd["ids"].numpy()
        for name in ("act", "rew", "done"):
            getattr(self, name)[:, :n_tr] = sd[name].to(self.device)
        self.n_frames = sd["n_frames"].numpy().copy()
        self.valid = sd["valid"].numpy().copy()
        self.stack_ids = sd["stack_ids"].numpy().copy()
        self.ptr, self.added = int(sd["ptr"]), int(sd["added"])
        for rng, st in zip(self.rngs, sd["rngs"]):
            rng.bit_generator.state = st
