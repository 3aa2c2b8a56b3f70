"""Our SAC against Stable-Baselines3's, side by side in one process (bench/README.md, speed targets).

Both: SAC, two hidden layers of 256, batch 256, HalfCheetah-v5, ``--start`` uniform-random steps
without updates, then ``--steps`` steps with one update each. Reported: environment steps per
second over the learning phase only (timed from the first learning step), for SB3 one seed, ours
one seed, and ours with 5 packed seeds (aggregate = 5 x per-seed rate). Repeats alternate the order
and the medians are printed with their ratios. Needs the bench extra: `pip install -e '.[bench]'`.

    python bench/bench_vs_sb3.py --steps 2000 --repeats 3
    python bench/bench_vs_sb3.py --split     # also: one run with default evaluation and MLflow on
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time

import torch

from d2rl.config import RunConfig
from d2rl.tracking import MemorySink, MLflowSink
from d2rl.train import train

ENV = "HalfCheetah-v5"


def sb3_sps(start: int, steps: int, seed: int) -> float:
    import gymnasium as gym
    from stable_baselines3 import SAC
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.logger import Logger

    class Clock(BaseCallback):
        t0 = None

        def _on_step(self) -> bool:
            if self.num_timesteps == start + 1:
                self.t0 = time.perf_counter()
            return True

    model = SAC("MlpPolicy", gym.make(ENV), learning_starts=start, batch_size=256, buffer_size=start + steps,
                train_freq=1, gradient_steps=1, ent_coef="auto_0.1", seed=seed, device="cpu",
                policy_kwargs={"net_arch": [256, 256]}, verbose=0)
    model.set_logger(Logger(None, []))  # SB3's default makes an empty /tmp/SB3-<date> folder per learn()
    clock = Clock()
    model.learn(total_timesteps=start + steps, callback=clock)
    return (steps - 1) / (time.perf_counter() - clock.t0)


def ours(start: int, steps: int, seeds: tuple[int, ...], arch: str = "mlp", depth: int = 2,
         sink=None, eval_every: int | None = None, eval_episodes: int = 1,
         precision: str = "fp32", device: str = "cpu") -> tuple[float, dict]:
    """Per-seed env steps/s over the learning phase, and the run's time split."""
    cfg = RunConfig(algo="sac", env=f"gym:{ENV}", policy_arch=arch, policy_depth=depth, q_arch=arch, q_depth=depth,
                    policy_width=256, q_width=256, seeds=seeds, steps=start + steps, device=device,
                    eval_every=eval_every or start + steps, eval_episodes=eval_episodes,
                    hp=(("start_steps", start), ("batch_size", 256), ("update_during_start", False),
                        ("precision", precision)))
    sink = sink or MemorySink()
    out = train(cfg, sink, ckpt_dir=None, progress=False)
    split = out[0]["time"]
    # learning-phase rate: time in act + env + update after the start steps is what perf/sps measures
    # per 1000-step window; use the windows that lie wholly after the start
    if isinstance(sink, MemorySink):
        rates = [v for s, v in sink.curve(0, "perf/sps") if s - 1000 >= start]
    else:
        hist = sink.client.get_metric_history(sink.run_ids[0], "perf/sps")
        rates = [m.value for m in hist if m.step - 1000 >= start]
    return statistics.median(rates), split


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--start", type=int, default=1000)
    p.add_argument("--steps", type=int, default=3000)
    p.add_argument("--repeats", type=int, default=1)
    p.add_argument("--threads", type=int, default=torch.get_num_threads())
    p.add_argument("--split", action="store_true", help="also time a run with default eval and MLflow")
    p.add_argument("--bf16", action="store_true", help="also ours with bf16 hidden layers (AMX CPUs)")
    a = p.parse_args()
    torch.set_num_threads(a.threads)
    names = ["sb3", "ours", "ours5"] + (["ours_bf16", "ours5_bf16"] if a.bf16 else [])
    res: dict[str, list[float]] = {n: [] for n in names}
    for r in range(a.repeats):
        for name in (names if r % 2 == 0 else names[::-1]):
            prec = "bf16" if name.endswith("bf16") else "fp32"
            if name == "sb3":
                res[name].append(sb3_sps(a.start, a.steps, seed=r))
            elif name.startswith("ours5"):
                res[name].append(5 * ours(a.start, a.steps, tuple(range(5)), precision=prec)[0])
            else:
                res[name].append(ours(a.start, a.steps, (r,), precision=prec)[0])
            print(f"  repeat {r}: {name} {res[name][-1]:.1f} steps/s", flush=True)
    med = {k: statistics.median(v) for k, v in res.items()}
    print(f"\nSAC 256x2, batch 256, {ENV}, {a.start} random steps then {a.steps} learning steps, "
          f"{a.threads} threads, torch {torch.__version__}; median of {a.repeats}")
    print(f"{'':<30}{'env steps/s':>12}{'vs SB3':>8}")
    print(f"{'Stable-Baselines3, 1 seed':<30}{med['sb3']:>12.1f}{1.0:>8.2f}")
    print(f"{'d2rl, 1 seed':<30}{med['ours']:>12.1f}{med['ours'] / med['sb3']:>8.2f}")
    print(f"{'d2rl, 5 packed seeds (sum)':<30}{med['ours5']:>12.1f}{med['ours5'] / med['sb3']:>8.2f}")
    if a.bf16:
        print(f"{'d2rl bf16, 1 seed':<30}{med['ours_bf16']:>12.1f}{med['ours_bf16'] / med['sb3']:>8.2f}")
        print(f"{'d2rl bf16, 5 packed (sum)':<30}{med['ours5_bf16']:>12.1f}{med['ours5_bf16'] / med['sb3']:>8.2f}")
    print(f"load average {os.getloadavg()[0]:.2f}; repeats: " + "; ".join(
        f"{n} " + ",".join(f"{v:.0f}" for v in vs) for n, vs in res.items()))
    if a.split:
        steps = max(a.steps, 10_000)
        with tempfile.TemporaryDirectory() as tmp:
            sink = MLflowSink(f"sqlite:///{tmp}/mlflow.db", "bench")
            _, split = ours(a.start, steps - a.start, (0,), sink=sink, eval_every=5000, eval_episodes=10)
        total = sum(split.values())
        print(f"\nTime split, one seed, {steps} steps, eval every 5000 steps x 10 episodes, MLflow (SQLite) on:")
        for n, v in split.items():
            print(f"  {n.removeprefix('perf/time_'):<8}{v:>9.1f} s {100 * v / total:>6.1f} %")
        outside = split["perf/time_eval"] + split["perf/time_log"]
        print(f"  outside updates and environment steps: {100 * outside / total:.1f} %")


if __name__ == "__main__":
    main()
