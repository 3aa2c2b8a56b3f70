"""SAC update time of two source trees, alternating in separate processes (before/after a change).

    git worktree add /tmp/old <commit>
    python bench/bench_ab.py /tmp/old . --rounds 3 --precision fp32

Each round runs one process per tree; each process times 20 updates per configuration (HalfCheetah-v5
shapes, width 256, batch 256, 1 thread) and prints the medians. Alternating the trees round by round
spreads the machine's load drift over both. Both processes keep freed memory (`d2rl.runtime`) when the
installed package has it, so the comparison is of the training code alone.
"""

from __future__ import annotations

import argparse
import subprocess
import sys

CHILD = r"""
import statistics, sys, time
sys.path.insert(0, sys.argv[1])
import torch
import d2rl
from d2rl.agents import make
from d2rl.config import RunConfig
try:
    from d2rl import runtime
    runtime.keep_freed_memory()
except ImportError:
    pass
torch.set_num_threads(1)
out = []
for arch, depth, k in [("mlp", 2, 1), ("d2rl", 4, 1), ("mlp", 4, 1), ("mlp", 2, 5), ("d2rl", 4, 5)]:
    cfg = RunConfig(algo="sac", policy_arch=arch, policy_depth=depth, q_arch=arch, q_depth=depth,
                    policy_width=256, q_width=256, seeds=tuple(range(k)), hp=(("precision", sys.argv[2]),))
    agent = make(cfg, (17,), 6)
    b = {"obs": torch.randn(k, 256, 17), "act": torch.rand(k, 256, 6) * 2 - 1, "rew": torch.randn(k, 256),
         "next_obs": torch.randn(k, 256, 17), "done": torch.zeros(k, 256)}
    for _ in range(5):
        agent.update(b)
    ts = []
    for _ in range(20):
        t = time.perf_counter()
        agent.update(b)
        ts.append(time.perf_counter() - t)
    out.append(f"{arch}-{depth} x{k} {statistics.median(ts) * 1e3:7.2f}")
print(f"{d2rl.__file__.rsplit('/d2rl/', 1)[0]:<24} {sys.argv[2]}  " + " | ".join(out), flush=True)
"""


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("trees", nargs=2, help="two source trees (each holding a d2rl/ package)")
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--precision", default="fp32", choices=["fp32", "bf16"])
    a = p.parse_args()
    print("update ms, medians of 20 (mlp-2 x1 | d2rl-4 x1 | mlp-4 x1 | mlp-2 x5 | d2rl-4 x5)")
    for _ in range(a.rounds):
        for tree in a.trees:
            subprocess.run([sys.executable, "-c", CHILD, tree, a.precision], check=True)


if __name__ == "__main__":
    main()
