"""Wall time per SAC update of each architecture at equal parameter count (issue 18), 1 seed and 5 packed.

Each architecture gets the width whose SAC trunk parameters per seed (policy + twin Q, `d2rl.nets.sac_params`)
come closest to the reference's (default: d2rl-4 at ``--ref-width``); ``simba-noLN`` is SimBa at its width with
every LayerNorm replaced by the identity, so the LayerNorms' share of SimBa's update shows as a ratio. Updates
of all variants alternate round by round (the machine is shared: compare ratios within one run).

    python bench/bench_modern.py                      # HalfCheetah-v5 shapes, d2rl-4 at width 256, batch 256
    python bench/bench_modern.py --ref-width 64 --rounds 40
    python bench/bench_modern.py --equal-width 64     # the artifact's variants at one width (evidence profile)
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import torch

from d2rl import nets
from d2rl.agents import make
from d2rl.config import RunConfig

OBS, ACT = 17, 6  # HalfCheetah-v5
ARCHS = (("mlp", 2), ("d2rl", 4), ("resnet", 4), ("simba", 1), ("bronet", 1), ("bronet", 2))
ARTIFACT = (("mlp-2", "mlp", 2, 2), ("d2rl-4", "d2rl", 4, 4), ("resnet-4", "resnet", 4, 4), ("simba-1", "simba", 1, 1),
            ("bronet-1/2", "bronet", 1, 2))
"""experiments/modern.yaml's variants: (name, arch, policy depth, Q depth)."""


def matched_width(arch: str, depth: int, target: int) -> int:
    """The width whose SAC parameter count per seed is closest to ``target``."""
    best, w = None, 1
    while True:
        n = nets.sac_params(arch, depth, w, OBS, ACT)["total"]
        if best is None or abs(n - target) < abs(best[1] - target):
            best = (w, n)
        if n > target:
            return best[0]
        w += 1


def agent_for(arch: str, depth: int, width: int, members: int, q_depth: int | None = None):
    cfg = RunConfig(algo="sac", policy_arch=arch, policy_depth=depth, q_arch=arch, q_depth=q_depth or depth,
                    policy_width=width, q_width=width, seeds=tuple(range(members)))
    return make(cfg, (OBS,), ACT)


def batch(members: int, size: int) -> dict[str, torch.Tensor]:
    return {"obs": torch.randn(members, size, OBS), "act": torch.rand(members, size, ACT) * 2 - 1,
            "rew": torch.randn(members, size), "next_obs": torch.randn(members, size, OBS),
            "done": torch.zeros(members, size)}


def without_layernorm(agent) -> None:
    """Replace every PackedLayerNorm's forward with the identity (same weights otherwise)."""
    for module in agent.modules().values():
        for m in module.modules():
            if isinstance(m, nets.PackedLayerNorm):
                m.forward = lambda x: x


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--ref-width", type=int, default=256, help="width of the reference d2rl-4")
    p.add_argument("--batch", type=int, default=256)
    p.add_argument("--rounds", type=int, default=30, help="timed updates per variant (interleaved)")
    p.add_argument("--members", type=int, nargs="+", default=[1, 5])
    p.add_argument("--threads", type=int, default=1, help="intra-op threads (sweep trials use 1)")
    p.add_argument("--equal-width", type=int, default=None,
                   help="instead: the artifact's variants (policy/Q depths as declared) all at this width")
    a = p.parse_args()
    torch.set_num_threads(a.threads)
    target = nets.sac_params("d2rl", 4, a.ref_width, OBS, ACT)["total"]
    if a.equal_width:
        variants = [(name, arch, pd, qd, a.equal_width) for name, arch, pd, qd in ARTIFACT]
    else:
        variants = [(f"{arch}-{d}", arch, d, d, matched_width(arch, d, target)) for arch, d in ARCHS]
        variants.append(("simba-1-noLN", "simba", 1, 1, variants[3][4]))
    torch.manual_seed(0)
    load0 = os.getloadavg()[0]
    results: dict[tuple[str, int], list[float]] = {}
    for K in a.members:
        agents, batches = {}, {}
        for name, arch, depth, q_depth, width in variants:
            agents[name] = agent_for(arch, depth, width, K, q_depth)
            if name.endswith("noLN"):
                without_layernorm(agents[name])
            batches[name] = batch(K, a.batch)
            for _ in range(3):  # warm-up
                agents[name].update(batches[name])
        for _ in range(a.rounds):
            for name in agents:
                t = time.perf_counter()
                agents[name].update(batches[name])
                results.setdefault((name, K), []).append(time.perf_counter() - t)
    print(f"SAC update, HalfCheetah-v5 shapes (obs {OBS}, act {ACT}), batch {a.batch}, fp32, "
          f"{torch.get_num_threads()} threads, torch {torch.__version__}, {a.rounds} interleaved rounds, "
          f"load {load0:.2f} -> {os.getloadavg()[0]:.2f}")
    print(f"every variant at width {a.equal_width}" if a.equal_width else
          f"widths matched to d2rl-4 at width {a.ref_width}: {target} SAC trunk parameters per seed")
    head = f"{'arch':<14}{'width':>6}{'params/seed':>13}"
    for K in a.members:
        head += f"{f'ms x{K}':>10}{f'/ d2rl x{K}':>12}"
    print(head)
    for name, arch, depth, q_depth, width in variants:
        n = (nets.sac_params(arch, depth, width, OBS, ACT)["policy"]
             + nets.sac_params(arch, q_depth, width, OBS, ACT)["q"])
        row = f"{name:<14}{width:>6}{n:>13}"
        for K in a.members:
            ms = 1e3 * statistics.median(results[(name, K)])
            ref = 1e3 * statistics.median(results[("d2rl-4", K)])
            row += f"{ms:>10.1f}{ms / ref:>12.2f}"
        print(row)


if __name__ == "__main__":
    main()
