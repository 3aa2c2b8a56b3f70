"""Process-wide settings that decide CPU training speed: intra-op threads and the allocator.

glibc returns freed blocks above 128 KiB to the kernel (and trims the heap top) by default, so every
activation of a SAC update (a [2, 256, 256] float tensor is 512 KiB) comes back as fresh pages, and
each page faults on first touch: ~2,000 faults per update for 5 packed seeds. Raising glibc's mmap and
trim thresholds keeps those blocks in the heap for reuse; `python bench/bench_update.py` prints the
faults, and `--glibc-default` leaves glibc as it is. The cost is memory: the process keeps its
high-water heap.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os

import torch

_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3  # mallopt parameters, <malloc.h>
MMAP_THRESHOLD = 32 << 20  # glibc's upper limit for this parameter on 64-bit
TRIM_THRESHOLD = 256 << 20


def keep_freed_memory() -> bool:
    """Ask glibc to reuse freed blocks up to 32 MiB instead of unmapping them; False where not glibc."""
    name = ctypes.util.find_library("c")
    if name is None:
        return False
    try:
        libc = ctypes.CDLL(name)
        mallopt = libc.mallopt
    except (OSError, AttributeError):  # musl, macOS: no mallopt, and no per-block unmapping to avoid
        return False
    return bool(mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD)) and bool(mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD))


def configure() -> None:
    """Set intra-op threads (``D2RL_THREADS`` if set, else torch's default) and the allocator."""
    torch.set_num_threads(int(os.environ.get("D2RL_THREADS", torch.get_num_threads())))
    keep_freed_memory()
