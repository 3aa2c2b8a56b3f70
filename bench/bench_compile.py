"""Does `torch.compile` make a SAC update faster on this CPU?  (speed issue, "what limits the gap")

Two identical agents; in the second, every trunk (policy, Q, target Q) is replaced by
``torch.compile(trunk)``, so Inductor fuses the ReLUs, bias adds and their backward passes with
the surrounding elementwise work while ``SAC.update`` itself is unchanged. Their updates are timed
interleaved in one process (eager, compiled, eager, ...), so machine noise hits both alike; the
compile time is printed apart.

    python bench/bench_compile.py                          # fp32 and bf16, mlp-2 and d2rl-4, 1 thread
    python bench/bench_compile.py --precision fp32 --configs mlp-2x1
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import torch
from bench_update import batch, make_agent


def compare(arch: str, depth: int, members: int, width: int, bsize: int, precision: str, repeats: int) -> str:
    # Every trunk shares Trunk.forward's code object, so Dynamo counts each trunk and input shape as a
    # recompile of one function; past the limit it would silently run eager. Start clean per config.
    torch._dynamo.reset()
    torch._dynamo.config.recompile_limit = 64
    eager = make_agent(arch, depth, members, width, precision)
    compiled = make_agent(arch, depth, members, width, precision)
    for m in (compiled.actor, compiled.q, compiled.q_target):
        m.net = torch.compile(m.net, dynamic=False)
    b = batch(members, bsize)
    t0 = time.perf_counter()
    for _ in range(3):
        compiled.update(b)
    compile_s = time.perf_counter() - t0
    for _ in range(3):
        eager.update(b)
    times: dict[str, list[float]] = {"eager": [], "compiled": []}
    for _ in range(repeats):
        for name, agent in (("eager", eager), ("compiled", compiled)):
            t = time.perf_counter()
            agent.update(b)
            times[name].append(time.perf_counter() - t)
    e, c = statistics.median(times["eager"]), statistics.median(times["compiled"])
    return (f"{arch}-{depth} x{members:<3}{precision:>6}{e * 1e3:>10.2f}{c * 1e3:>13.2f}{c / e:>8.2f}"
            f"{compile_s:>11.1f}")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--width", type=int, default=256)
    p.add_argument("--batch", type=int, default=256)
    p.add_argument("--repeats", type=int, default=40)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--precision", nargs="+", default=["fp32", "bf16"], choices=["fp32", "bf16"])
    p.add_argument("--configs", nargs="+", default=["mlp-2x1", "d2rl-4x1"], help="arch-depth x members")
    a = p.parse_args()
    torch.set_num_threads(a.threads)
    print(f"SAC update, HalfCheetah-v5 shapes, width {a.width}, batch {a.batch}, {a.threads} thread(s), "
          f"torch {torch.__version__}, load {os.getloadavg()[0]:.2f}; medians of {a.repeats} interleaved updates")
    print(f"{'config':<12}{'prec':>6}{'eager ms':>10}{'compiled ms':>13}{'ratio':>8}{'compile s':>11}")
    for precision in a.precision:
        for spec in a.configs:
            net, members = spec.split("x")
            arch, depth = net.rsplit("-", 1)
            print(compare(arch, int(depth), int(members), a.width, a.batch, precision, a.repeats), flush=True)
    print(f"load at end {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
