"""Wall time per 1,000 environment steps of Figure 5's two new panels: HIRO on AntMaze and SAC on Jaco reach.

One seed, width 256 (the figure's paper profile), the baseline (`mlp` depth 2) and D2RL (`d2rl` depth 4) networks.
Each run is `d2rl.train` unchanged: ``--start`` uniform-random steps without updates, then ``--steps`` learning
steps (HIRO: one low-level update per step and one corrected high-level update per 10; SAC: one update per step),
no evaluation until the end. The figure is the median of the learning phase's 1,000-step windows that `perf/sps`
reports (act + env + store + update).

    .venv/bin/python bench/bench_hiro.py                       # start 1000, 2000 learning steps, both nets
    .venv/bin/python bench/bench_hiro.py --steps 1000 --archs mlp
"""

from __future__ import annotations

import argparse
import os
import statistics

import torch

from d2rl.config import RunConfig
from d2rl.tracking import MemorySink
from d2rl.train import train

PANELS = {"HIRO AntMaze": ("hiro", "antmaze:AntMaze_UMaze-v5"), "SAC Jaco reach": ("sac", "manip:reach_site_features")}
"""label -> (algo, env); every other setting is the algorithm's default (HIRO batch 100, SAC batch 256)."""
NETS = {"mlp": 2, "d2rl": 4}


def seconds_per_1000(algo: str, env: str, arch: str, start: int, steps: int, device: str) -> float:
    """Median wall time of the learning phase's 1,000-step windows (one seed, width 256)."""
    depth = NETS[arch]
    cfg = RunConfig(algo=algo, env=env, policy_arch=arch, policy_depth=depth, q_arch=arch, q_depth=depth,
                    policy_width=256, q_width=256, seeds=(0,), steps=start + steps, eval_every=start + steps,
                    eval_episodes=1, srank_samples=64, device=device,
                    hp=(("start_steps", start), ("update_during_start", False)))
    sink = MemorySink()
    train(cfg, sink, progress=False)
    rates = [v for s, v in sink.curve(0, "perf/sps") if s - 1000 >= start]
    return 1000.0 / statistics.median(rates)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--start", type=int, default=1000)
    p.add_argument("--steps", type=int, default=2000)
    p.add_argument("--archs", nargs="+", default=list(NETS), choices=list(NETS))
    p.add_argument("--device", default="cpu")
    a = p.parse_args()
    rows = []
    for label, (algo, env) in PANELS.items():
        for arch in a.archs:
            s = seconds_per_1000(algo, env, arch, a.start, a.steps, a.device)
            rows.append((label, env, f"{arch}-{NETS[arch]}", s))
            print(f"  {label} {arch}-{NETS[arch]}: {s:.1f} s per 1000 steps", flush=True)
    print(f"\n1 seed, width 256, {a.start} random steps then {a.steps} learning steps, device {a.device}, "
          f"{torch.get_num_threads()} threads, torch {torch.__version__}, load {os.getloadavg()[0]:.2f}")
    print(f"{'panel':<16}{'env':<30}{'net':<8}{'s / 1000 steps':>16}")
    for label, env, net, s in rows:
        print(f"{label:<16}{env:<30}{net:<8}{s:>16.1f}")


if __name__ == "__main__":
    main()
