"""What ratio to the matmul floor can an eager-PyTorch SAC update reach on this CPU?  (speed issue, target 1)

`bench_update.py` compares an update with its floor: the update's matmuls timed alone, warm. This script
splits the update's own time into three parts, in one process per configuration:

- **matmuls in context**: the update's matmuls timed where they run, inside the update (a dispatch mode
  times each call), so with the caches as the rest of the update leaves them;
- **fixed cost**: the same update at width 8 and batch 8, where the arithmetic is negligible and what is
  left is dispatching its ~600 ops; its own matmuls are taken out, since the first part already counts them;
- **the rest**: the arithmetic of everything that is not a matmul (ReLU and its backward, bias copies,
  Adam, casts, the loss and log-probability maths).

``bound = (matmuls in context + fixed cost) / floor`` is the ratio this update would have if the rest
took no time at all. Where the bound is above the 1.5x target, no removal of elementwise work reaches the
target: only fewer ops (fusing them into kernels of our own) or matmuls that run nearer their warm speed.

    python bench/bench_bound.py                     # fp32, the five bench_update configurations
    python bench/bench_bound.py --precision bf16
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import torch
from bench_update import MATMULS, batch, make_agent
from bench_update import measure as measure_floor
from torch.utils._python_dispatch import TorchDispatchMode

from d2rl import runtime


class TimeMatmuls(TorchDispatchMode):
    """Sum the wall time of every matmul dispatched while active (the rest of the ops run untimed)."""

    def __init__(self) -> None:
        super().__init__()
        self.seconds = 0.0

    def __torch_dispatch__(self, func, types, args=(), kwargs=None):
        if func not in MATMULS:
            return func(*args, **(kwargs or {}))
        t = time.perf_counter()
        out = func(*args, **(kwargs or {}))
        self.seconds += time.perf_counter() - t
        return out


def split(arch: str, depth: int, members: int, width: int, bsize: int, repeats: int, precision: str):
    """Median update time and median in-context matmul time (seconds), interleaved round by round."""
    agent = make_agent(arch, depth, members, width, precision)
    b = batch(members, bsize)
    for _ in range(5):
        agent.update(b)
    plain, mm = [], []
    for _ in range(repeats):
        t = time.perf_counter()
        agent.update(b)
        plain.append(time.perf_counter() - t)
        timer = TimeMatmuls()
        with timer:
            agent.update(b)
        mm.append(timer.seconds)
    return statistics.median(plain), statistics.median(mm)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--width", type=int, default=256)
    p.add_argument("--batch", type=int, default=256)
    p.add_argument("--repeats", type=int, default=20)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--precision", default="fp32", choices=["fp32", "bf16"])
    p.add_argument("--target", type=float, default=1.5, help="the issue's ratio to compare the bound with")
    a = p.parse_args()
    runtime.keep_freed_memory()
    torch.set_num_threads(a.threads)
    print(f"SAC update, HalfCheetah-v5 shapes, width {a.width}, batch {a.batch}, {a.precision}, {a.threads} "
          f"thread(s), torch {torch.__version__}, load {os.getloadavg()[0]:.2f}; medians of {a.repeats}; ms per update")
    print(f"{'config':<12}{'floor':>8}{'update':>8}{'ratio':>7}{'mm ctx':>8}{'mm/floor':>9}{'fixed':>7}"
          f"{'rest':>7}{'bound':>7}")
    for arch, depth, k in [("mlp", 2, 1), ("d2rl", 4, 1), ("mlp", 4, 1), ("mlp", 2, 5), ("d2rl", 4, 5)]:
        floor = measure_floor(arch, depth, k, a.width, a.batch, a.repeats, a.precision)["floor_ms"] / 1e3
        t_update, t_mm = split(arch, depth, k, a.width, a.batch, a.repeats, a.precision)
        t_tiny, t_mm_tiny = split(arch, depth, k, 8, 8, 3 * a.repeats, a.precision)
        fixed = t_tiny - t_mm_tiny
        rest = t_update - t_mm - fixed
        bound = (t_mm + fixed) / floor
        print(f"{arch}-{depth} x{k:<4}{floor * 1e3:>8.2f}{t_update * 1e3:>8.2f}{t_update / floor:>7.2f}"
              f"{t_mm * 1e3:>8.2f}{t_mm / floor:>9.2f}{fixed * 1e3:>7.2f}{rest * 1e3:>7.2f}{bound:>7.2f}"
              f"{'  > target' if bound > a.target else ''}", flush=True)
    print(f"load at end {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
