"""HIRO's cheap learning check: HIRO against flat TD3 (same budget, nets, seeds, evaluation) and a random policy.

On `pointmaze:PointMaze_Open-v3` (a point mass in an open room, start and goal in opposite corners, with HIRO's
observation and reward: d2rl.envs.antmaze; `--env pointmaze:PointMaze_UMaze-v3` for HIRO's U map), both agents
train through `d2rl.train` unchanged, K seeds packed, evaluated every ``--eval-every`` environment steps on the
same seeded evaluation episodes; then a uniform-random policy is evaluated on those episodes, seeded and consumed
as the loop consumes them. The figures are success rate (final distance to the goal within the radius) and return
(−distance per step). Everything written to ``--out`` (curve.csv, README.md) comes from this process.

    D2RL_THREADS=1 nohup .venv/bin/python bench/hiro_learning.py > /tmp/hiro_learning.log 2>&1 &
    .venv/bin/python bench/hiro_learning.py --steps 2000 --eval-every 1000 --out /tmp/hiro-dry   # a dry test

The settings HIRO's AntMaze defaults leave for the point (subgoal on x, y with a range of 1, exploration scaled
to that range, TD3's 0.1 on the point's forces) are the check's own and are written to the README.
"""

from __future__ import annotations

import argparse
import csv
import datetime as dt
import os
import platform
import shlex
import sys
import time
from pathlib import Path

import numpy as np
import torch

from d2rl import envs
from d2rl.config import RunConfig
from d2rl.tracking import MemorySink, versions
from d2rl.train import build, evaluate, train

HIRO_POINT = {"subgoal_dims": 2, "subgoal_xy_range": 1.0, "meta_exploration_noise": 0.2, "exploration_noise": 0.1}
"""HIRO on a point: subgoals on x, y within +-1 (about what the point covers in c steps), high-level noise a fifth
of that range (HIRO's ant: 1.0 on a range of 10), low-level noise TD3's 0.1 (HIRO's ant: 1/30)."""


class RandomPolicy:
    """Uniform actions in [-1, 1], one seeded stream per member."""

    def __init__(self, seeds: list[int], act_dim: int):
        self.rngs = [np.random.default_rng([s, 0xBA5E]) for s in seeds]
        self.act_dim = act_dim

    def act(self, obs: torch.Tensor, explore: bool) -> torch.Tensor:
        lead = obs.shape[1:-1]
        return torch.as_tensor(np.stack([r.uniform(-1.0, 1.0, (*lead, self.act_dim)) for r in self.rngs]),
                               dtype=torch.float32)


def run(algo: str, a: argparse.Namespace, hp: dict) -> tuple[MemorySink, float, RunConfig]:
    cfg = RunConfig(algo=algo, env=a.env, seeds=tuple(a.seeds), steps=a.steps, eval_every=a.eval_every,
                    eval_episodes=a.eval_episodes, action_repeat=a.repeat, policy_width=a.width, q_width=a.width,
                    srank_samples=64, hp=tuple(sorted(({"start_steps": a.start} | hp).items())))
    sink, t0 = MemorySink(), time.perf_counter()
    train(cfg, sink, progress=False)
    wall = time.perf_counter() - t0
    for k in range(len(a.seeds)):
        last = sink.curve(k, "eval/success")[-1]
        print(f"{algo} seed {a.seeds[k]}: success {last[1]:.2f} at {last[0]}, {wall:.0f} s", flush=True)
    return sink, wall, cfg


def random_curve(cfg: RunConfig, n_evals: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """The random policy on the loop's evaluation envs, evaluation i starting where the loop's i-th does."""
    m = build(cfg)
    pol = RandomPolicy(list(cfg.seeds), m.train_envs[0].action_space.shape[0])
    out = []  # fresh eval envs: their first reset takes make's seed, as the loop's do
    for _ in range(n_evals):
        mean, _, success = evaluate(pol, m.eval_envs, cfg.eval_episodes, m.device)
        out.append((mean, success))
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--env", default="pointmaze:PointMaze_Open-v3")
    p.add_argument("--steps", type=int, default=30_000)
    p.add_argument("--start", type=int, default=1000)
    p.add_argument("--repeat", type=int, default=2, help="action repeat (budgets count environment steps)")
    p.add_argument("--width", type=int, default=64)
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--eval-every", type=int, default=2000)
    p.add_argument("--eval-episodes", type=int, default=10)
    p.add_argument("--out", type=Path, default=Path("results/quick/hiro-pointmaze"))
    a = p.parse_args()
    t0 = time.time()
    runs = {"hiro": run("hiro", a, HIRO_POINT), "td3": run("td3", a, {})}
    cfg = runs["hiro"][2]
    steps = [s for s, _ in runs["hiro"][0].curve(0, "eval/return")]
    rand = random_curve(cfg, len(steps))
    a.out.mkdir(parents=True, exist_ok=True)
    rows = []
    for algo, (sink, _, _) in runs.items():
        for k, seed in enumerate(a.seeds):
            for (s, ret), (_, suc) in zip(sink.curve(k, "eval/return"), sink.curve(k, "eval/success")):
                rows.append((algo, seed, s, ret, suc))
    for i, s in enumerate(steps):
        for k, seed in enumerate(a.seeds):
            rows.append(("random", seed, s, float(rand[i][0][k]), float(rand[i][1][k])))
    with open(a.out / "curve.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["algo", "seed", "step", "eval/return", "eval/success"])
        w.writerows(rows)
    table = {}
    for algo, _seed, s, ret, suc in rows:
        table.setdefault((algo, s), []).append((ret, suc))
    lines = [f"| {s} | " + " | ".join(
        f"{np.mean([x[1] for x in table[(al, s)]]):.2f} / {np.mean([x[0] for x in table[(al, s)]]):.0f}"
        for al in ("hiro", "td3", "random")) + " |" for s in steps]
    final = {al: np.mean([x[1] for x in table[(al, steps[-1])]]) for al in ("hiro", "td3", "random")}
    about = envs.describe(a.env, action_repeat=a.repeat)
    cmd = shlex.join([os.path.relpath(sys.executable), *sys.argv])
    readme = f"""# HIRO's cheap learning check: {a.env}

Written by `bench/hiro_learning.py` ({dt.datetime.now(dt.UTC):%Y-%m-%d %H:%M} UTC, {time.time() - t0:.0f} s in all;
HIRO {runs['hiro'][1]:.0f} s, TD3 {runs['td3'][1]:.0f} s of training). Command:

    {cmd}

Budget: {a.steps:,} environment steps per seed (action repeat {a.repeat}: {a.steps // a.repeat:,} agent decisions),
{a.start:,} of them uniform-random; seeds {a.seeds} packed in one process per algorithm; networks MLP 2 x {a.width}
at both HIRO levels and for TD3; evaluation every {a.eval_every:,} steps, {a.eval_episodes} deterministic episodes
per seed on seeded evaluation envs (the random policy on the same episodes). The maze: {about['env_maze']} at scale
{about['env_maze_scale']:g} ({about['env_gym_id']}, {about['env_backend']}, {about['env_max_episode_steps']} decisions
per episode); success = final distance <= {about['env_success_radius']:g} (HIRO's 5 at scale 8).
HIRO: the dataclass's efficient-hrl settings with `{HIRO_POINT}` for the point;
TD3: its sfujim/TD3 defaults. Both with start_steps {a.start}.

Final success rate (mean over seeds): HIRO {final['hiro']:.2f}, TD3 {final['td3']:.2f}, random {final['random']:.2f}.

Mean over seeds, success rate / return (return = minus the summed distance to the goal; higher is better):

| step | HIRO | TD3 | random |
|---|---|---|---|
""" + "\n".join(lines) + f"""

Per seed and step: `curve.csv`. Machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores shared
with other jobs (load {os.getloadavg()[0]:.1f} at the end), {torch.get_num_threads()} thread(s); versions:
{versions()}.
"""
    (a.out / "README.md").write_text(readme)
    print(readme)


if __name__ == "__main__":
    main()
