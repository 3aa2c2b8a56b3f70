"""Pieces every actor-critic agent shares: packed actors, twin Q, per-member noise, Adam(W), Polyak, srank.

All tensors carry a leading member axis K (packed seeds). Members never mix: losses are sums of
per-member losses and Adam (and AdamW's decoupled decay) is elementwise, so K packed members train exactly as
K separate runs.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor, nn
from torch.nn import functional as F

from d2rl.augment import member_generators
from d2rl.config import ConfigError
from d2rl.nets import INITS, make_net
from d2rl.srank import srank

LOG_STD_MIN, LOG_STD_MAX = -5.0, 2.0  # the paper's listing (LOG_SIG_MIN, LOG_SIG_MAX)
_HALF_LOG_2PI = 0.5 * math.log(2 * math.pi)


class GaussianActor(nn.Module):
    """Policy of SAC and CURL: a trunk giving the mean and log-std of a tanh-squashed Gaussian.

    The log-std is bounded to ``log_std_range`` by clamping (SAC, pranz24) or, with ``tanh_log_std``, by
    tanh rescaling (CURL's actor)."""

    def __init__(self, arch: str, obs_dim: int, act_dim: int, depth: int, width: int, members: int,
                 init: str = "default", log_std_range: tuple[float, float] = (LOG_STD_MIN, LOG_STD_MAX),
                 tanh_log_std: bool = False):
        super().__init__()
        self.net = make_net(arch, obs_dim, 2 * act_dim, depth, width, members, init=init)
        self.log_std_min, self.log_std_max = log_std_range
        self.tanh_log_std = tanh_log_std

    def forward(self, obs: Tensor) -> Tensor:
        """Deterministic action (the mean, squashed): used for evaluation."""
        mean, _ = self.net(obs).chunk(2, dim=-1)
        return torch.tanh(mean)

    def sample(self, obs: Tensor, noise: Tensor) -> tuple[Tensor, Tensor]:
        """Reparameterised action and its log-probability, given standard-normal ``noise``."""
        mean, log_std = self.net(obs).chunk(2, dim=-1)
        lo, hi = self.log_std_min, self.log_std_max
        log_std = lo + 0.5 * (hi - lo) * (torch.tanh(log_std) + 1.0) if self.tanh_log_std else log_std.clamp(lo, hi)
        u = mean + log_std.exp() * noise
        # log N(u) - log|d tanh(u)/du|, with log(1 - tanh(u)^2) = 2 (log 2 - u - softplus(-2u))
        log_prob = (-0.5 * noise.pow(2) - log_std - _HALF_LOG_2PI).sum(-1)
        log_prob = log_prob - (2.0 * (math.log(2.0) - u - F.softplus(-2.0 * u))).sum(-1)
        return torch.tanh(u), log_prob


class DeterministicActor(nn.Module):
    """TD3/DDPG policy: tanh of a trunk."""

    def __init__(self, arch: str, obs_dim: int, act_dim: int, depth: int, width: int, members: int,
                 init: str = "default"):
        super().__init__()
        self.net = make_net(arch, obs_dim, act_dim, depth, width, members, init=init)

    def forward(self, obs: Tensor) -> Tensor:
        return torch.tanh(self.net(obs))


class EnsembleQ(nn.Module):
    """``n`` Q functions per member (n=2: the twin Q of SAC and TD3) as one trunk of K*n members."""

    def __init__(self, arch: str, in_dim: int, depth: int, width: int, members: int, n: int = 2,
                 init: str = "default"):
        super().__init__()
        self.n, self.members = n, members
        self.net = make_net(arch, in_dim, 1, depth, width, members * n, init=init)

    def inputs(self, obs: Tensor, act: Tensor) -> Tensor:
        x = torch.cat([obs, act], dim=-1)  # [K, B, d]
        k, b, d = x.shape
        return x.unsqueeze(1).expand(k, self.n, b, d).reshape(k * self.n, b, d)

    def forward(self, obs: Tensor, act: Tensor) -> Tensor:
        """Q values ``[K, n, B]``."""
        k, b = obs.shape[:2]
        return self.net(self.inputs(obs, act)).view(k, self.n, b)


class MemberNoise:
    """One torch.Generator per member: each seed has its own random stream, as a single run would."""

    def __init__(self, seeds: list[int], salt: int = 7):
        self.gens = member_generators(seeds, salt)

    def normal(self, *shape: int) -> Tensor:
        return torch.stack([torch.randn(shape, generator=g) for g in self.gens])

    def state(self) -> list[Tensor]:
        return [g.get_state() for g in self.gens]

    def load(self, states: list[Tensor]) -> None:
        for g, s in zip(self.gens, states):
            g.set_state(s)


@torch.no_grad()
def polyak(target: nn.Module, online: nn.Module, tau: float) -> None:
    """Polyak averaging: target <- target + tau * (online - target), parameter by parameter."""
    for t, o in zip(target.parameters(), online.parameters()):
        t.lerp_(o, tau)


def check_init(init: str) -> None:
    """A hyperparameter dataclass's ``init`` must name a scheme of `INITS`."""
    if init not in INITS:
        raise ConfigError(f"unknown init {init!r}; valid choices: {', '.join(INITS)}")


def adam(params, lr: float, betas: tuple[float, float] = (0.9, 0.999)) -> torch.optim.Adam:
    """The optimiser of every agent: torch's Adam with its fused kernel (CPU and CUDA, the supported devices)."""
    return torch.optim.Adam(params, lr=lr, betas=betas, fused=True)


OPTIMIZERS = ("adam", "adamw")
"""Optimisers an agent's ``optimizer`` hyperparameter may name: Adam (the paper's) or AdamW (Loshchilov & Hutter
2019: decoupled weight decay, SimBa's and BRO's)."""


def check_optimizer(name: str, weight_decay: float) -> None:
    """``optimizer`` names one of `OPTIMIZERS`; ``weight_decay`` is a number >= 0, and > 0 only with AdamW."""
    if name not in OPTIMIZERS:
        raise ConfigError(f"unknown optimizer {name!r}; valid choices: {', '.join(OPTIMIZERS)}")
    if isinstance(weight_decay, bool) or not isinstance(weight_decay, (int, float)) or not weight_decay >= 0:
        raise ConfigError(f"weight_decay must be a number >= 0, got {weight_decay!r}")
    if weight_decay and name != "adamw":
        raise ConfigError(f"weight_decay {weight_decay!r} needs optimizer 'adamw' (decoupled decay); optimizer "
                          f"{name!r} has none (torch's Adam would add an L2 term to the gradient instead)")


def make_optimizer(params, name: str, lr: float, weight_decay: float = 0.0,
                   betas: tuple[float, float] = (0.9, 0.999)) -> torch.optim.Optimizer:
    """Adam (`adam`) or AdamW with decoupled weight decay, both fused. AdamW shrinks each parameter by
    ``lr * weight_decay`` of itself, elementwise, before its Adam step (optax.adamw's rule): packed members stay
    independent, as under Adam."""
    check_optimizer(name, weight_decay)
    if name == "adam":
        return adam(params, lr, betas)
    return torch.optim.AdamW(params, lr=lr, betas=betas, weight_decay=float(weight_decay), fused=True)


@torch.no_grad()
def trunk_sranks(trunk, x: Tensor, members: list[int]) -> tuple[list[int], list[int]]:
    """srank of penultimate features over a fixed batch, and of the width x width weight block acting on
    h_{L-1} (`Trunk.hidden_weight`, the same shape for every architecture), per member.

    ``x`` is the trunk's own packed input ``[M, N, in]``; ``members`` picks which trunk members
    report (member k*n for the first Q of seed k).
    """
    feats = trunk.packed_features(x)
    f = [srank(torch.linalg.svdvals(feats[m])) for m in members]
    w = [srank(torch.linalg.svdvals(trunk.hidden_weight(m))) for m in members]
    return f, w
