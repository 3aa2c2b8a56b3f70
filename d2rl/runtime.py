"""Process-wide settings for training speed: intra-op threads (``D2RL_THREADS``).

One thread per trial is the sweep's default: on a shared machine two OpenMP threads wait for each other
whenever another process holds a core (bench/README.md, bench_threads).
"""

from __future__ import annotations

import os

import torch


def configure() -> None:
    """Set intra-op threads: ``D2RL_THREADS`` if set, else torch's default."""
    torch.set_num_threads(int(os.environ.get("D2RL_THREADS", torch.get_num_threads())))
