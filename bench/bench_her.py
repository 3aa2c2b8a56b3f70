"""Wall time per 1,000 environment steps of DDPG+HER on FetchPush-v4, one seed and five packed seeds.

HER's own schedule (40 updates after every 2 episodes = 100 steps, batch 256), width 256: the baseline's
`mlp` depth 3 (HER's 3 x 256) and `d2rl` depth 4. The figure is the median over the 1,000-step windows
that `perf/sps` reports, leaving out the first (warm-up: the replay is nearly empty, the first updates
allocate); evaluation runs only at the last step (one episode). Beside it, the process CPU time of the
whole run per 1,000 steps (one thread: the work done, which the other jobs' load inflates far less than wall
time). Configurations alternate order between repeats, so a change of load hits all of them.

    python bench/bench_her.py                  # 3,000 steps per run, 1 repeat, 1 thread
    python bench/bench_her.py --steps 5000 --repeats 2
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import torch

from d2rl.config import RunConfig
from d2rl.tracking import MemorySink
from d2rl.train import train

ENV = "fetch:FetchPush-v4"
NETS = (("mlp", 3), ("d2rl", 4))


def seconds_per_1000(arch: str, depth: int, seeds: tuple[int, ...], steps: int) -> tuple[float, float]:
    """(median wall seconds per 1,000 steps of the packed run, each step moving every seed; CPU seconds per 1,000
    steps over the whole run)."""
    cfg = RunConfig(algo="ddpg_her", env=ENV, policy_arch=arch, policy_depth=depth, q_arch=arch, q_depth=depth,
                    policy_width=256, q_width=256, seeds=seeds, steps=steps, eval_every=steps, eval_episodes=1)
    sink = MemorySink()
    cpu0 = time.process_time()
    out = train(cfg, sink, ckpt_dir=None, progress=False)
    cpu = (time.process_time() - cpu0) * 1000.0 / steps
    assert all(r["status"] == "FINISHED" for r in out), out
    rates = [v for s, v in sink.curve(0, "perf/sps") if s > 1000]
    return 1000.0 / statistics.median(rates), cpu


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--steps", type=int, default=3000, help="environment steps per run (>= 2000)")
    p.add_argument("--repeats", type=int, default=1)
    p.add_argument("--threads", type=int, default=1, help="intra-op threads (default 1, the sweep's per trial)")
    a = p.parse_args()
    torch.set_num_threads(a.threads)
    if a.steps < 2000:
        p.error(f"--steps must be >= 2000 (the first 1,000-step window is left out), got {a.steps}")
    configs = [(arch, depth, K) for arch, depth in NETS for K in (1, 5)]
    res: dict[tuple[str, int, int], list[float]] = {c: [] for c in configs}
    cpu: dict[tuple[str, int, int], list[float]] = {c: [] for c in configs}
    load0 = os.getloadavg()[0]
    for r in range(a.repeats):
        for arch, depth, K in configs if r % 2 == 0 else configs[::-1]:
            s, c = seconds_per_1000(arch, depth, tuple(range(K)), a.steps)
            res[(arch, depth, K)].append(s)
            cpu[(arch, depth, K)].append(c)
            print(f"  repeat {r}: {arch}-{depth} x{K}: {s:.1f} s per 1000 steps, {c:.1f} CPU s "
                  f"(load {os.getloadavg()[0]:.1f})", flush=True)
    print(f"\nDDPG+HER {ENV}, width 256, batch 256, 40 updates per 100 steps, {a.steps} steps per run, "
          f"{a.repeats} repeat(s), {torch.get_num_threads()} threads, torch {torch.__version__}, "
          f"load {load0:.1f} at the start, {os.getloadavg()[0]:.1f} at the end")
    med = {c: statistics.median(v) for c, v in res.items()}
    med_cpu = {c: statistics.median(v) for c, v in cpu.items()}
    print(f"{'net':<10}{'seeds':>6}{'s / 1000 steps':>16}{'per seed':>10}{'x5 / x1':>9}{'CPU s / 1000':>14}"
          f"{'CPU x5 / x1':>13}")
    for arch, depth, K in configs:
        c = (arch, depth, K)
        one = (arch, depth, 1)
        print(f"{f'{arch}-{depth}':<10}{K:>6}{med[c]:>16.1f}{med[c] / K:>10.1f}{med[c] / med[one]:>9.2f}"
              f"{med_cpu[c]:>14.1f}{med_cpu[c] / med_cpu[one]:>13.2f}")
    for K in (1, 5):
        print(f"d2rl-4 / mlp-3, {K} seed(s): wall {med[('d2rl', 4, K)] / med[('mlp', 3, K)]:.2f}, "
              f"CPU {med_cpu[('d2rl', 4, K)] / med_cpu[('mlp', 3, K)]:.2f}")


if __name__ == "__main__":
    main()
