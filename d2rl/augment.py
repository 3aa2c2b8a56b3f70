"""Image crops for pixel agents (CURL, Laskin et al. 2020): random crops to train, the centre to act.

Images are ``uint8 [..., C, H, W]``; cropping happens before the float conversion, so it moves
bytes, not floats. Random offsets come from one ``torch.Generator`` per member, so a packed run of
seeds crops member k exactly as a single run of seed k would.
"""

from __future__ import annotations

import torch
from torch import Tensor


def center_crop(x: Tensor, size: int) -> Tensor:
    """The central ``size x size`` window of ``x [..., H, W]`` (CURL's ``center_crop_image``); a view."""
    h, w = x.shape[-2:]
    top, left = (h - size) // 2, (w - size) // 2
    return x[..., top : top + size, left : left + size]


def crop_at(x: Tensor, top: Tensor, left: Tensor, size: int) -> Tensor:
    """Crop image n of ``x [N, C, H, W]`` at ``(top[n], left[n])``: ``[N, C, size, size]`` in one gather.

    ``unfold`` views every ``size x size`` window without copying; indexing picks one per image.
    """
    windows = x.unfold(2, size, 1).unfold(3, size, 1)  # [N, C, H-size+1, W-size+1, size, size]
    n = torch.arange(x.shape[0], device=x.device)
    return windows[n, :, top.to(x.device), left.to(x.device)]


def random_crop(x: Tensor, size: int, gens: list[torch.Generator]) -> Tensor:
    """Random ``size`` crops of ``x [K, B, C, H, W]``, member k's offsets drawn from ``gens[k]``.

    Offsets are uniform in ``[0, H - size)`` as in CURL's ``fast_random_crop``
    (``np.random.randint(0, crop_max)``: the last offset, ``H - size``, is never drawn).
    """
    k, b, c, h, w = x.shape
    if len(gens) != k:
        raise ValueError(f"need one generator per member: {len(gens)} generators for {k} members")
    if h == size and w == size:
        return x
    top = torch.stack([torch.randint(0, h - size, (b,), generator=g) for g in gens]).reshape(-1)
    left = torch.stack([torch.randint(0, w - size, (b,), generator=g) for g in gens]).reshape(-1)
    return crop_at(x.reshape(k * b, c, h, w), top, left, size).reshape(k, b, c, size, size)


def member_generators(seeds: list[int], salt: int) -> list[torch.Generator]:
    """One CPU generator per seed, seeded as a single run of that seed would seed it."""
    gens = []
    for s in seeds:
        g = torch.Generator()
        g.manual_seed(s * 1_000_003 + salt)
        gens.append(g)
    return gens
