"""One sweep at a time per (tracking store, artifact): two sweeps of one artifact would retire each other's runs.

The lock is a file `<results>/locks/<store key>/<artifact>.lock` held with `flock` for the sweep's life and
naming its holder (pid, host, start time). The kernel drops the flock when the holder dies, so a lock left by a
killed sweep on this host is taken over; a lock file written on another host (a shared results folder) whose
flock is free is refused, since its process cannot be checked from here.
"""

from __future__ import annotations

import fcntl
import json
import os
import socket
import time
from pathlib import Path

from d2rl.config import ConfigError


class SweepLock:
    """Holds the locks of `artifacts` (sorted, so two sweeps never wait on each other in a circle)."""

    def __init__(self, folder: Path, artifacts: list[str], uri: str) -> None:
        self.folder, self.artifacts, self.uri = Path(folder), sorted(set(artifacts)), uri
        self.held: list[tuple[Path, int]] = []
        self.notes: list[str] = []
        """Locks taken over from dead holders, for the sweep's output."""

    def __enter__(self) -> SweepLock:
        try:
            for name in self.artifacts:
                self.held.append(self._take(name))
        except OSError as e:
            self.release()
            raise ConfigError(f"cannot write the sweep lock in {str(self.folder)!r} ({e.strerror or e})") from None
        except BaseException:
            self.release()
            raise
        return self

    def __exit__(self, *exc) -> None:
        self.release()

    def _take(self, name: str) -> tuple[Path, int]:
        self.folder.mkdir(parents=True, exist_ok=True)
        path = self.folder / f"{name}.lock"
        while True:
            fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = _read(fd)
                os.close(fd)
                raise ConfigError(self._busy(name, path, holder)) from None
            if os.path.exists(path) and os.stat(path).st_ino == os.fstat(fd).st_ino:
                break
            os.close(fd)  # the holder removed the file between our open and flock: take the new one
        old = _read(fd)
        if old and old.get("host") != socket.gethostname():
            os.close(fd)
            raise ConfigError(self._busy(name, path, old) + "; it was taken on another host, so this one cannot tell "
                              "whether it still runs: remove the lock file if it does not")
        if old:
            self.notes.append(f"took over the lock of {name} from pid {old.get('pid')} (started {old.get('started')}), "
                              "which is gone")
        me = {"pid": os.getpid(), "host": socket.gethostname(), "started": time.strftime("%Y-%m-%d %H:%M:%S %Z"),
              "artifact": name, "tracking_uri": self.uri}
        os.ftruncate(fd, 0)
        os.pwrite(fd, (json.dumps(me) + "\n").encode(), 0)
        os.fsync(fd)
        return path, fd

    def _busy(self, name: str, path: Path, holder: dict | None) -> str:
        h = holder or {}
        return (f"another sweep holds {name} on the tracking store {self.uri!r}: pid {h.get('pid', '?')} on host "
                f"{h.get('host', '?')}, started {h.get('started', '?')} (lock {path}); wait for it to end")

    def release(self) -> None:
        while self.held:
            path, fd = self.held.pop()
            try:
                os.unlink(path)  # while still holding it: a later sweep opens a fresh file
            except OSError:
                pass
            os.close(fd)


def _read(fd: int) -> dict | None:
    try:
        text = os.pread(fd, 4096, 0).decode()
        return json.loads(text) if text.strip() else None
    except (OSError, ValueError):
        return {}
