"""Two changes to the trunks that looked faster in isolation, A/B-tested inside whole SAC updates.

Neither is in the library, because neither made updates faster. This script keeps the evidence
repeatable. Each variant is swapped in and out of one agent, update by update (plain, variant,
plain, ...), and the figure is the median over rounds of t(variant) / t(plain).

- ``relu-bits``: bf16 ReLU on the int16 bit pattern. A bfloat16 is negative exactly when its int16
  bits are, so ``clamp_min_(0)`` on the bits is ReLU, and its backward is ``threshold_backward`` on the
  bits. Alone, on one [2, 256, 256] tensor, this is ~3x faster than torch's bf16 kernels, which
  convert each element to fp32 and back. Inside an update, the custom autograd Function's overhead
  takes most of that back (bf16 only).
- ``bias-in-matmul``: layers with a narrow input (the first layer, D2RL's x-terms) as
  ``bmm([x, 1], [W; b])`` instead of ``baddbmm(b, x, W)``. This removes the copy of the bias into the
  output, which torch.profiler shows at 80-90 us per [2, 256, 256] layer. But the matmul then writes
  that fresh output itself, so the memory traffic only moves.

    python bench/bench_variants.py
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import torch
from bench_update import batch, make_agent
from torch import Tensor

import d2rl.nets as nets
from d2rl import runtime

PLAIN_FORWARD, TORCH_RELU_ = nets.PackedLinear.forward, torch.relu_  # the library's own, before any swap


class ReLUBits(torch.autograd.Function):
    @staticmethod
    def forward(ctx, h: Tensor) -> Tensor:
        h.view(torch.int16).clamp_min_(0)
        ctx.mark_dirty(h)
        ctx.save_for_backward(h)
        return h

    @staticmethod
    def backward(ctx, grad: Tensor) -> Tensor:
        (h,) = ctx.saved_tensors
        return torch.ops.aten.threshold_backward(grad.view(torch.int16), h.view(torch.int16), 0).view(h.dtype)


def relu_bits(h: Tensor) -> Tensor:
    if h.dtype != torch.bfloat16:
        return TORCH_RELU_(h)
    if not (torch.is_grad_enabled() and h.requires_grad):
        h.view(torch.int16).clamp_min_(0)
        return h
    return ReLUBits.apply(h)


def linear_bias_in_matmul(self: nets.PackedLinear, x: Tensor, acc: Tensor | None = None) -> Tensor:
    w, b = self.low if self.low is not None else (self.weight, self.bias)
    if acc is None and b is not None and x.shape[-1] < 64:
        return torch.bmm(torch.cat([x, x.new_ones(*x.shape[:-1], 1)], -1), torch.cat([w, b], -2))
    return PLAIN_FORWARD(self, x, acc)


def use(variant: str | None) -> None:
    """Swap a variant in (or ``None``: the library's own code) for the trunks' next calls."""
    nets.PackedLinear.forward = linear_bias_in_matmul if variant == "bias-in-matmul" else PLAIN_FORWARD
    torch.relu_ = relu_bits if variant == "relu-bits" else TORCH_RELU_  # the trunks look it up at each call


def lone_relu_times(members: int = 2, n: int = 200) -> str:
    """Median us of bf16 ReLU forward and backward on one [members, 256, 256] tensor, torch's and on the bits."""

    def med(f) -> float:
        for _ in range(10):
            f()
        ts = []
        for _ in range(n):
            t = time.perf_counter()
            f()
            ts.append(time.perf_counter() - t)
        return statistics.median(ts) * 1e6

    h = torch.randn(members, 256, 256, dtype=torch.bfloat16).relu_()
    g = torch.randn_like(h)
    hi, gi = h.view(torch.int16), g.view(torch.int16)
    tb = torch.ops.aten.threshold_backward
    return (f"bf16 ReLU alone on [{members}, 256, 256], us: forward torch {med(lambda: h.relu_()):.1f}, bits "
            f"{med(lambda: hi.clamp_min_(0)):.1f}; backward torch {med(lambda: tb(g, h, 0)):.1f}, bits "
            f"{med(lambda: tb(gi, hi, 0)):.1f}")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--rounds", type=int, default=40)
    p.add_argument("--threads", type=int, default=1)
    a = p.parse_args()
    runtime.keep_freed_memory()
    torch.set_num_threads(a.threads)
    print(f"SAC update, HalfCheetah-v5 shapes, width 256, batch 256, {a.threads} thread(s), torch {torch.__version__}, "
          f"load {os.getloadavg()[0]:.2f}; medians of {a.rounds} paired updates")
    print(lone_relu_times())
    print(f"{'variant':<16}{'prec':>6}{'config':>12}{'plain ms':>10}{'variant ms':>12}{'ratio':>8}")
    for variant, precisions in (("relu-bits", ["bf16"]), ("bias-in-matmul", ["fp32", "bf16"])):
        for precision in precisions:
            for arch, depth, k in [("mlp", 2, 1), ("d2rl", 4, 1), ("mlp", 2, 5), ("d2rl", 4, 5)]:
                agent, b = make_agent(arch, depth, k, 256, precision), batch(k, 256)
                for _ in range(5):
                    agent.update(b)
                times: dict[str | None, list[float]] = {None: [], variant: []}
                for _ in range(a.rounds):
                    for v in (None, variant):
                        use(v)
                        t = time.perf_counter()
                        agent.update(b)
                        times[v].append(time.perf_counter() - t)
                use(None)
                ratio = statistics.median(x / y for x, y in zip(times[variant], times[None]))
                plain, changed = (statistics.median(times[v]) * 1e3 for v in (None, variant))
                print(f"{variant:<16}{precision:>6}{f'{arch}-{depth} x{k}':>12}{plain:>10.2f}{changed:>12.2f}"
                      f"{ratio:>8.3f}", flush=True)
    print(f"load at end {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
