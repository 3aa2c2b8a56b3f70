"""SAC update time of two source trees in one process, updates interleaved in pairs (before/after a change).

    git worktree add /tmp/old <commit>
    python bench/bench_ab.py /tmp/old . --rounds 40

Each tree's ``d2rl`` package is imported under its own name (a copy whose imports are renamed), so both
run in this process; every round times one update of the old agent and one of the new, per configuration
(HalfCheetah-v5 shapes, width 256, batch 256, fp32 or ``--precision bf16``, 1 thread). The ratio is the
median of the paired new/old ratios, which cancels most of a shared machine's load drift. A tree whose library has
``d2rl.runtime.keep_freed_memory`` gets it switched on before its updates and off (glibc's defaults)
before the other tree's, as its training would run.
"""

from __future__ import annotations

import argparse
import ctypes
import ctypes.util
import importlib
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import torch

CONFIGS = [("mlp", 2, 1), ("mlp", 2, 5), ("d2rl", 4, 1), ("d2rl", 4, 5)]
OBS, ACT = 17, 6
_LIBC = ctypes.CDLL(ctypes.util.find_library("c"))


def import_tree(tree: Path, name: str, into: Path):
    """Tree's ``d2rl`` package as package ``name`` (imports and registry strings renamed)."""
    shutil.copytree(tree / "d2rl", into / name)
    for f in (into / name).rglob("*.py"):
        f.write_text(re.sub(r"\bd2rl(?=\.|\s+import\b)", name, f.read_text()))
    return importlib.import_module(name)


def tree_agents(pkg_name: str, members: int, arch: str, depth: int, width: int, precision: str):
    make = importlib.import_module(f"{pkg_name}.agents").make
    RunConfig = importlib.import_module(f"{pkg_name}.config").RunConfig  # noqa: N806
    cfg = RunConfig(algo="sac", policy_arch=arch, policy_depth=depth, q_arch=arch, q_depth=depth,
                    policy_width=width, q_width=width, seeds=tuple(range(members)), hp=(("precision", precision),))
    return make(cfg, (OBS,), ACT)


def glibc(keep: bool) -> None:
    _LIBC.mallopt(-3, (32 << 20) if keep else (128 << 10))  # M_MMAP_THRESHOLD
    _LIBC.mallopt(-1, (256 << 20) if keep else (128 << 10))  # M_TRIM_THRESHOLD


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("trees", nargs=2, type=Path, help="old and new source trees (each holding a d2rl/ package)")
    p.add_argument("--rounds", type=int, default=40)
    p.add_argument("--width", type=int, default=256)
    p.add_argument("--batch", type=int, default=256)
    p.add_argument("--precision", default="fp32", choices=["fp32", "bf16"])
    a = p.parse_args()
    torch.set_num_threads(1)
    heads = [subprocess.run(["git", "-C", str(t), "log", "--oneline", "-1"], capture_output=True, text=True)
             .stdout.strip() for t in a.trees]
    print(f"{time.strftime('%Y-%m-%d %H:%M:%S %Z')}, load {os.getloadavg()[0]:.2f}, torch {torch.__version__}, "
          f"1 thread\nold: {a.trees[0]} ({heads[0]})\nnew: {a.trees[1]} ({heads[1]})")
    with tempfile.TemporaryDirectory() as tmp:
        sys.path.insert(0, tmp)
        pkgs = [import_tree(t.resolve(), n, Path(tmp)) for t, n in zip(a.trees, ("d2rl_old", "d2rl_new"))]
        keeps = [hasattr(importlib.import_module(f"{pkg.__name__}.runtime"), "keep_freed_memory") for pkg in pkgs]
        print(f"keeps freed memory: old {keeps[0]}, new {keeps[1]}")
        print(f"\nSAC update ms, HalfCheetah shapes, width {a.width}, batch {a.batch}, {a.precision}; "
              f"medians of {a.rounds}")
        print(f"{'config':<12}{'old ms':>9}{'new ms':>9}{'new / old':>11}   quartiles of the paired ratio")
        g = torch.Generator().manual_seed(0)
        for arch, depth, k in CONFIGS:
            agents = [tree_agents(pkg.__name__, k, arch, depth, a.width, a.precision) for pkg in pkgs]
            b = {"obs": torch.randn(k, a.batch, OBS, generator=g), "act": torch.rand(k, a.batch, ACT, generator=g),
                 "rew": torch.randn(k, a.batch, generator=g), "next_obs": torch.randn(k, a.batch, OBS, generator=g),
                 "done": torch.zeros(k, a.batch)}
            times: list[list[float]] = [[], []]
            for r in range(a.rounds + 3):
                for i in ((0, 1) if r % 2 == 0 else (1, 0)):
                    glibc(keeps[i])
                    t = time.perf_counter()
                    agents[i].update(b)
                    if r >= 3:  # 3 warm-up rounds
                        times[i].append(time.perf_counter() - t)
            ratios = [n / o for o, n in zip(*times)]
            q1, q2, q3 = statistics.quantiles(ratios, n=4)
            print(f"{arch}-{depth} x{k:<5}{statistics.median(times[0]) * 1e3:>9.2f}"
                  f"{statistics.median(times[1]) * 1e3:>9.2f}{q2:>11.3f}   {q1:.3f} .. {q3:.3f}")
        glibc(False)
    print(f"load at the end {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
