"""Effective rank (Kumar et al. 2020): srank_δ(Φ) = min{k : Σ_{i≤k} σ_i / Σ_i σ_i ≥ 1 − δ}."""

from __future__ import annotations

import torch
from torch import Tensor


def srank(singular_values: Tensor, delta: float = 0.01) -> int:
    """srank from singular values (plain, not squared), in any order; 0 for an all-zero matrix."""
    sv = torch.sort(singular_values.detach().double().flatten(), descending=True).values
    total = sv.sum()
    if total <= 0:
        return 0
    cum = torch.cumsum(sv, 0) / total
    return int((cum < 1.0 - delta).sum().item()) + 1


def srank_of(matrix: Tensor, delta: float = 0.01) -> int:
    return srank(torch.linalg.svdvals(matrix.detach().double()), delta)
