"""Short seeded runs of every algorithm whose curves pin the library's numerical behaviour, so that a change made
for speed that also changes the numbers fails a test.

``python tests/golden_curves.py`` rewrites this machine kind's entry of ``tests/data/golden_curves.json``;
``tests/test_golden.py`` reruns the same configurations and compares. Regenerate only for an intended numerical
change (every recorded kind, on a machine of that kind), and say so in the commit. Recorded: evaluation returns,
losses and srank at every logged step but 0 (not the per-episode train returns, whose logging step is the training
loop's business; nor the untrained nets' srank at step 0, which tests/test_train.py pins).

Curves are kept per machine kind (`machine_kind`: architecture, torch's CPU kernel level, CPU vendor and model),
because a seeded CPU run repeats bit for bit on one kind of machine but not across kinds: MKL and oneDNN pick other
kernels on an AVX2 CPU than on an AVX-512 one, and on an AMD AVX-512 CPU than on an Intel one; the sums round
differently, and training amplifies the difference. Entries recorded before the model was part of the kind are
keyed by vendor alone (`x86_64-AVX2-AuthenticAMD`); `recorded_kind` finds the most specific entry.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import torch

from d2rl.config import RunConfig
from d2rl.tracking import machine_kind

PATH = Path(__file__).parent / "data" / "golden_curves.json"
_STATE = dict(env="gym:Pendulum-v1", policy_arch="mlp", policy_depth=2, q_arch="d2rl", q_depth=3, policy_width=32,
              q_width=32, seeds=(0, 1), steps=2000, eval_every=1000, eval_episodes=2, srank_samples=64)
CONFIGS: dict[str, RunConfig] = {
    algo: RunConfig(algo=algo, **_STATE, hp=(("batch_size", 32), ("start_steps", 300)))
    for algo in ("sac", "td3", "ddpg")
}
CONFIGS["curl"] = RunConfig(
    algo="curl", obs="pixels", env="dmc:cartpole-swingup", policy_arch="d2rl", policy_depth=2, q_arch="mlp",
    q_depth=2, policy_width=32, q_width=32, seeds=(0,), steps=480, eval_every=240, eval_episodes=1,
    srank_samples=32, hp=(("batch_size", 8), ("conv_filters", 8), ("start_steps", 10)),
)


def recorded_kind(data: dict, kind: str) -> str | None:
    """The key of ``data`` that holds this machine kind's curves: the kind itself, else its vendor-level prefix
    (`x86_64-AVX512-GenuineIntel` for `x86_64-AVX512-GenuineIntel-6.143`), else None."""
    arch_cap_vendor = "-".join(kind.split("-")[:3])
    return next((k for k in (kind, arch_cap_vendor) if k in data), None)


def curves(cfg: RunConfig) -> dict[str, dict[str, list[list[float]]]]:
    """``{member: {metric: [[step, value], ...]}}`` of one training run into a MemorySink."""
    from d2rl.tracking import MemorySink
    from d2rl.train import train

    sink = MemorySink()
    n = torch.get_num_threads()
    torch.set_num_threads(1)  # one thread: the same reduction order on every machine of this kind
    try:
        with torch.random.fork_rng(devices=[]):
            train(cfg, sink, progress=False)
    finally:
        torch.set_num_threads(n)
    out: dict[str, dict[str, list[list[float]]]] = {}
    for k, rows in sink.metrics.items():
        per: dict[str, list[list[float]]] = {}
        for name, value, step in rows:
            if step == 0 and name.startswith("srank/"):
                continue  # the untrained nets' srank: pinned by tests/test_train.py, and recorded kinds predate it
            if name.startswith(("eval/", "loss/", "srank/")) or name in ("alpha", "entropy"):
                per.setdefault(name, []).append([step, value])
        out[str(k)] = per
    return out


def main(names: list[str]) -> None:
    data = json.loads(PATH.read_text()) if PATH.exists() else {}
    kind = data.setdefault(recorded_kind(data, machine_kind()) or machine_kind(), {})
    for name in names or list(CONFIGS):
        kind[name] = {"config": CONFIGS[name].to_dict(), "curves": curves(CONFIGS[name])}
        evals = kind[name]["curves"]["0"]["eval/return"]
        print(f"{machine_kind()} {name}: " + ", ".join(f"{s}: {v:.4f}" for s, v in evals))
    PATH.parent.mkdir(parents=True, exist_ok=True)
    PATH.write_text(json.dumps(data, indent=1, sort_keys=True) + "\n")


if __name__ == "__main__":
    main(sys.argv[1:])
