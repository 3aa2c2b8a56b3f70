"""Threads and process layout on this machine: packed seeds in one process vs trials in parallel.

The same work, S seeds of SAC (HalfCheetah-v5, width 256, batch 256, ``--start`` random steps then
``--steps`` learning steps), laid out four ways on the machine's cores:

- one process, S packed seeds, T intra-op threads (T = 1 .. cores)
- S processes at once, one seed each, 1 thread each, or `cores` threads each (oversubscribed)

Printed: wall time and aggregate seed-steps per second of each layout (medians of ``--repeats``).
This is what sets `d2rl-sweep reproduce`'s default of 1 CPU per trial and `D2RL_THREADS`.

    python bench/bench_threads.py --seeds 2 --start 1000 --steps 1000   # rates: 1000-step windows after the start
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
CHILD = """
import json, sys, torch
sys.path.insert(0, {here!r})
from bench_vs_sb3 import ours
torch.set_num_threads({threads})
sps, split = ours({start}, {steps}, tuple({seeds}))
print(json.dumps({{"sps": sps}}))
"""


def spawn(seeds: list[int], threads: int, start: int, steps: int) -> subprocess.Popen:
    env = {**os.environ, "D2RL_THREADS": str(threads), "OMP_NUM_THREADS": str(threads)}
    code = CHILD.format(here=HERE, threads=threads, start=start, steps=steps, seeds=seeds)
    return subprocess.Popen([sys.executable, "-c", code], env=env, stdout=subprocess.PIPE, text=True)


def layout(procs: list[tuple[list[int], int]], start: int, steps: int) -> tuple[float, float]:
    """Run the processes at once; wall seconds and aggregate learning-phase seed-steps/s."""
    t = time.perf_counter()
    ps = [(spawn(s, th, start, steps), len(s)) for s, th in procs]
    rates = []
    for p, n in ps:
        out, _ = p.communicate()
        if p.returncode != 0:
            raise SystemExit(f"benchmark child failed with exit {p.returncode}")
        rates.append(json.loads(out.strip().splitlines()[-1])["sps"] * n)
    return time.perf_counter() - t, sum(rates)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seeds", type=int, default=2)
    p.add_argument("--start", type=int, default=1000)
    p.add_argument("--steps", type=int, default=1000)
    p.add_argument("--repeats", type=int, default=1)
    a = p.parse_args()
    cores = os.cpu_count() or 2
    S = list(range(a.seeds))
    layouts = {f"1 process, {a.seeds} packed, {t} thread(s)": [(S, t)] for t in range(1, cores + 1)}
    layouts[f"{a.seeds} processes x 1 seed, 1 thread each"] = [([s], 1) for s in S]
    layouts[f"{a.seeds} processes x 1 seed, {cores} threads each"] = [([s], cores) for s in S]
    res: dict[str, list[tuple[float, float]]] = {k: [] for k in layouts}
    for r in range(a.repeats):
        for name, procs in (layouts.items() if r % 2 == 0 else reversed(list(layouts.items()))):
            res[name].append(layout(procs, a.start, a.steps))
            print(f"  repeat {r}: {name}: {res[name][-1][1]:.1f} seed-steps/s", flush=True)
    print(f"\n{a.seeds} seeds of SAC mlp-2 x 256, HalfCheetah-v5, {a.start} random + {a.steps} learning steps each, "
          f"{cores} cores, load {os.getloadavg()[0]:.2f}; median of {a.repeats}")
    print(f"{'layout':<46}{'wall s':>8}{'seed-steps/s (learning)':>25}")
    for name, rows in res.items():
        print(f"{name:<46}{statistics.median(w for w, _ in rows):>8.1f}{statistics.median(s for _, s in rows):>25.1f}")


if __name__ == "__main__":
    main()
