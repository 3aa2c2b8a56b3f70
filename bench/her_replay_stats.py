"""Does hindsight replay see the object move? Reads DDPG+HER / SAC+HER checkpoints and counts the stored episodes
in which the achieved goal (the object, on Push and PickAndPlace) moved.

    python bench/her_replay_stats.py ~/d2rl-her/checkpoints            # every checkpoint.pt below the folder
    python bench/her_replay_stats.py path/to/checkpoint.pt --moved 0.01 --parts 4

HER learns to push only from episodes where the object moved: relabelled with the goal the object reached, they are
the transitions whose reward depends on the action. If none of the stored episodes moves the object, a critic that
ignores the object is right and nothing about pushing can be learnt; if many do and the policy still never pushes,
the failure is in learning from them. Per checkpoint and member: its step, the number of stored episodes, and the
fraction of them, in ``--parts`` consecutive parts of the replay (oldest first), whose achieved goal left its first
position by more than ``--moved`` metres.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np


def moved_fractions(next_achieved: np.ndarray, episode_steps: int, moved: float, parts: int) -> list[list[float]]:
    """``next_achieved`` [K, n, G] of a replay holding whole episodes of ``episode_steps`` transitions from its
    start: per member, the fraction of episodes whose achieved goal moved more than ``moved``, per part."""
    n = next_achieved.shape[1] // episode_steps * episode_steps
    eps = next_achieved[:, :n].reshape(next_achieved.shape[0], -1, episode_steps, next_achieved.shape[-1])
    went = np.linalg.norm(eps - eps[:, :, :1], axis=-1).max(-1) > moved  # [K, episodes]
    return [[float(part.mean()) for part in np.array_split(row, parts)] for row in went]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("paths", nargs="+", help="checkpoint.pt files, or folders searched for them")
    p.add_argument("--episode-steps", type=int, default=50, help="transitions per episode (Fetch: 50)")
    p.add_argument("--moved", type=float, default=0.01, help="metres the goal must move (default 0.01)")
    p.add_argument("--parts", type=int, default=4, help="consecutive parts of the replay (default 4)")
    a = p.parse_args(argv)
    import torch

    files = [f for q in map(Path, a.paths) for f in (sorted(q.rglob("checkpoint.pt")) if q.is_dir() else [q])]
    if not files:
        p.error(f"no checkpoint.pt in {', '.join(a.paths)}")
    for f in files:
        ck = torch.load(f, map_location="cpu", weights_only=True)
        replay = ck.get("replay", {})
        if "next_achieved" not in replay:
            print(f"{f}: not a hindsight-replay checkpoint (no next_achieved), skipped")
            continue
        if replay["count"] > replay["next_achieved"].shape[1]:
            print(f"{f}: the replay has wrapped (episodes no longer start at slot 0), skipped")
            continue
        ag = replay["next_achieved"].numpy()
        for k, row in enumerate(moved_fractions(ag, a.episode_steps, a.moved, a.parts)):
            print(f"{f} member {k}: step {ck['step']:,}, {ag.shape[1] // a.episode_steps:,} episodes, moved > "
                  f"{a.moved} m (oldest part first): {', '.join(f'{x:.3f}' for x in row)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
