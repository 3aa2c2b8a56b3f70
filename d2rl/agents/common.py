"""Pieces every actor-critic agent shares: packed actors, twin Q, per-member noise, Polyak, srank.

All tensors carry a leading member axis K (packed seeds). Members never mix: losses are sums of
per-member losses and Adam is elementwise, so K packed members train exactly as K separate runs.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor, nn
from torch.nn import functional as F

from d2rl.nets import PackedLinear, Trunk, make_net
from d2rl.srank import srank

LOG_STD_MIN, LOG_STD_MAX = -5.0, 2.0  # the paper's listing (LOG_SIG_MIN, LOG_SIG_MAX)
_HALF_LOG_2PI = 0.5 * math.log(2 * math.pi)


class GaussianActor(nn.Module):
    """SAC policy: a trunk giving mean and log-std of a tanh-squashed Gaussian."""

    def __init__(self, arch: str, obs_dim: int, act_dim: int, depth: int, width: int, members: int):
        super().__init__()
        self.net = make_net(arch, obs_dim, 2 * act_dim, depth, width, members)

    def forward(self, obs: Tensor) -> Tensor:
        """Deterministic action (the mean, squashed): used for evaluation."""
        mean, _ = self.net(obs).chunk(2, dim=-1)
        return torch.tanh(mean)

    def sample(self, obs: Tensor, noise: Tensor) -> tuple[Tensor, Tensor]:
        """Reparameterised action and its log-probability, given standard-normal ``noise``."""
        mean, log_std = self.net(obs).chunk(2, dim=-1)
        log_std = log_std.clamp(LOG_STD_MIN, LOG_STD_MAX)
        u = mean + log_std.exp() * noise
        # log N(u) - log|d tanh(u)/du|, with log(1 - tanh(u)^2) = 2 (log 2 - u - softplus(-2u))
        log_prob = (-0.5 * noise.pow(2) - log_std - _HALF_LOG_2PI).sum(-1)
        log_prob = log_prob - (2.0 * (math.log(2.0) - u - F.softplus(-2.0 * u))).sum(-1)
        return torch.tanh(u), log_prob


class DeterministicActor(nn.Module):
    """TD3/DDPG policy: tanh of a trunk."""

    def __init__(self, arch: str, obs_dim: int, act_dim: int, depth: int, width: int, members: int):
        super().__init__()
        self.net = make_net(arch, obs_dim, act_dim, depth, width, members)

    def forward(self, obs: Tensor) -> Tensor:
        return torch.tanh(self.net(obs))


class EnsembleQ(nn.Module):
    """``n`` Q functions per member (n=2: the twin Q of SAC and TD3) as one trunk of K*n members."""

    def __init__(self, arch: str, in_dim: int, depth: int, width: int, members: int, n: int = 2):
        super().__init__()
        self.n, self.members = n, members
        self.net = make_net(arch, in_dim, 1, depth, width, members * n)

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
        self.gens = []
        for s in seeds:
            g = torch.Generator()
            g.manual_seed(s * 1_000_003 + salt)
            self.gens.append(g)

    def normal(self, *shape: int) -> Tensor:
        return torch.stack([torch.randn(shape, generator=g) for g in self.gens])

    def state(self) -> list[Tensor]:
        return [g.get_state() for g in self.gens]

    def load(self, states: list[Tensor]) -> None:
        for g, s in zip(self.gens, states):
            g.set_state(s)


@torch.no_grad()
def polyak(target: nn.Module, online: nn.Module, tau: float) -> None:
    """target <- target + tau * (online - target), all tensors in one fused call."""
    torch._foreach_lerp_(list(target.parameters()), list(online.parameters()), tau)


def bf16_layers(module: nn.Module) -> list[PackedLinear]:
    """Hidden layers of the bf16 trunks in ``module`` (`set_precision`); heads stay fp32."""
    return [layer for m in module.modules() if isinstance(m, Trunk) and m.precision == "bf16"
            for layer in m.hidden_layers()]


class FlatParams:
    """Parameters moved into one flat fp32 buffer (each becomes a view of it), for one-kernel updates.

    One buffer turns per-tensor loops (Adam, Polyak averaging) into one kernel each, which at SAC's
    sizes saves more time than the arithmetic they do. Layers in ``low`` (bf16 trunks) also get
    bfloat16 copies of their weights, refreshed by ``sync_low`` after each change: their forward reads
    the copies, so nothing is cast per call. The fp32 buffer stays the master copy that Adam, Polyak
    averaging and checkpoints see. Autograd writes each leaf's gradient as usual (``leaves``: the bf16
    copies and the other parameters); ``gather_grad`` copies them into one fp32 buffer in one call.
    """

    def __init__(self, params, low: list[PackedLinear] = (), grads: bool = True):
        low_tensors = [t for layer in low for t in (layer.weight, layer.bias) if t is not None]
        ids = {id(t) for t in low_tensors}
        self.params = low_tensors + [p for p in params if id(p) not in ids]  # bf16-copied ones first
        with torch.no_grad():
            self.data = torch.cat([p.detach().reshape(-1) for p in self.params])
        self.n_low = sum(t.numel() for t in low_tensors)
        self.low = torch.empty(self.n_low, dtype=torch.bfloat16, device=self.data.device)
        for p, v in zip(self.params, _views(self.data, self.params)):
            p.data = v
        copies = [c.requires_grad_(grads) for c in _views(self.low, low_tensors)]
        it = iter(copies)
        for layer in low:
            layer.low = (next(it), next(it) if layer.bias is not None else None)
        self.leaves = copies + self.params[len(low_tensors):]  # what autograd accumulates into
        self.grad = torch.zeros_like(self.data) if grads else None
        self._slots = _views(self.grad, self.params) if grads else []  # leaf i's gradient goes to slot i
        self.sync_low()

    @torch.no_grad()
    def sync_low(self) -> None:
        if self.n_low:
            self.low.copy_(self.data[: self.n_low])

    def zero_grad(self) -> None:
        for t in self.leaves:
            t.grad = None

    @torch.no_grad()
    def gather_grad(self) -> Tensor:
        """The fp32 gradient buffer, filled from the leaves' gradients (bf16 ones cast); None counts as 0."""
        pairs = [(s, t.grad) for s, t in zip(self._slots, self.leaves) if t.grad is not None]
        if len(pairs) < len(self._slots):
            self.grad.zero_()
        if pairs:
            torch._foreach_copy_([s for s, _ in pairs], [g for _, g in pairs])
        return self.grad


def _views(flat: Tensor, like: list[Tensor]) -> list[Tensor]:
    """Consecutive views of ``flat`` shaped like ``like``."""
    out, o = [], 0
    for t in like:
        out.append(flat[o : o + t.numel()].view_as(t))
        o += t.numel()
    return out


class FlatAdam:
    """Adam over a ``FlatParams``: one call of the fused kernel that ``torch.optim.Adam(fused=True)`` runs.

    The same arithmetic per element, on a single tensor, without the optimizer's per-call Python
    (~100 us, as much as the kernel itself at SAC's sizes). The ``torch.optim.Adam`` object holds the
    state, so checkpoints use its ``state_dict``. Backward passes that feed a step must use
    ``params`` (the autograd leaves) as their ``inputs``, or reach them all.
    """

    def __init__(self, params, lr: float, betas: tuple[float, float] = (0.9, 0.999), eps: float = 1e-8,
                 low: list[PackedLinear] = ()):
        self.flat = FlatParams(params, low)
        self.params = self.flat.leaves  # pass as backward(inputs=...)
        self.master = nn.Parameter(self.flat.data)  # shares the buffer
        self.master.grad = self.flat.grad
        self.lr, self.betas, self.eps = lr, betas, eps
        self.fused = self.master.device.type in ("cpu", "cuda")
        self.opt = torch.optim.Adam([self.master], lr=lr, betas=betas, eps=eps, fused=self.fused)
        if self.fused:  # the state torch's fused Adam would create on its first step, created now
            zeros = lambda: torch.zeros_like(self.master, memory_format=torch.preserve_format)  # noqa: E731
            self.opt.state[self.master] = {"step": torch.zeros((), device=self.master.device),
                                           "exp_avg": zeros(), "exp_avg_sq": zeros()}

    def zero_grad(self) -> None:
        self.flat.zero_grad()

    @torch.no_grad()
    def step(self) -> None:
        self.flat.gather_grad()
        if self.fused:
            st = self.opt.state[self.master]  # looked up each time: load_state_dict replaces these tensors
            st["step"].add_(1)
            torch._fused_adam_([self.master], [self.master.grad], [st["exp_avg"]], [st["exp_avg_sq"]], [],
                               [st["step"]], lr=self.lr, beta1=self.betas[0], beta2=self.betas[1],
                               weight_decay=0.0, eps=self.eps, amsgrad=False, maximize=False)
        else:
            self.opt.step()
        self.flat.sync_low()

    def state_dict(self) -> dict:
        return self.opt.state_dict()

    def load_state_dict(self, sd: dict) -> None:
        self.opt.load_state_dict(sd)
        self.flat.sync_low()  # the modules' fp32 weights were loaded first


def frozen(module: nn.Module):
    """Context: no weight gradients for ``module`` (the actor's pass through Q needs only input grads)."""

    class _Frozen:
        def __enter__(self):
            for p in module.parameters():
                p.requires_grad_(False)

        def __exit__(self, *exc):
            for p in module.parameters():
                p.requires_grad_(True)

    return _Frozen()


def adam(params, lr: float, betas: tuple[float, float] = (0.9, 0.999)) -> torch.optim.Adam:
    params = list(params)
    fused = all(p.device.type in ("cpu", "cuda") for p in params)
    return torch.optim.Adam(params, lr=lr, betas=betas, fused=fused)


@torch.no_grad()
def trunk_sranks(trunk, x: Tensor, members: list[int]) -> tuple[list[int], list[int]]:
    """srank of penultimate features over a fixed batch, and of the penultimate weight, per member.

    ``x`` is the trunk's own packed input ``[M, N, in]``; ``members`` picks which trunk members
    report (member k*n for the first Q of seed k).
    """
    feats = trunk.packed_features(x)
    f = [srank(torch.linalg.svdvals(feats[m])) for m in members]
    w = [srank(torch.linalg.svdvals(trunk.penultimate_weight(m))) for m in members]
    return f, w
