"""Where a sweep's trial checkpoints live: `<results>/checkpoints/<store key>/<trial hash>/`.

A checkpoint names the MLflow runs it continues, so it belongs to one store (tracking URI and experiment): the
store key keeps the checkpoints of two stores apart. A checkpoint that still names runs its store does not hold
(the store was replaced, or the folder copied from elsewhere) is set aside, kept under a new name, and its trial
starts fresh: it never fails the sweep.
"""

from __future__ import annotations

import hashlib
import json
import time
from contextlib import suppress
from pathlib import Path

from d2rl import identity
from d2rl.config import RunConfig


def store_key(uri: str, experiment: str) -> str:
    """A short folder name for one (tracking URI, experiment)."""
    return hashlib.sha256(f"{uri}\n{experiment}".encode()).hexdigest()[:12]


def store_root(results: Path, uri: str, experiment: str) -> Path:
    """The folder of one store's checkpoints."""
    return Path(results) / "checkpoints" / store_key(uri, experiment)


def lock_folder(results: Path, uri: str, experiment: str) -> Path:
    """The folder of one store's sweep locks: in the results folder the probes checked, not beside the checkpoints
    (a full checkpoint disk fails the trials' runs with the reason, it does not refuse the sweep)."""
    return Path(results) / "locks" / store_key(uri, experiment)


def trial_dir(root: Path, cfg: RunConfig) -> Path:
    return Path(root) / identity.trial_hash(cfg)


def describe(root: Path, uri: str, experiment: str) -> None:
    """Write `store.json`: which store the folder's checkpoints belong to (for a reader; nothing reads it)."""
    path = root / "store.json"
    with suppress(OSError):  # a full or read-only checkpoint disk: the trials report it on their runs
        root.mkdir(parents=True, exist_ok=True)
        if not path.exists():
            path.write_text(json.dumps({"tracking_uri": uri, "experiment": experiment}, indent=2) + "\n")


def _run_ids(ckpt: Path) -> list[str]:
    import torch

    return [str(r) for r in torch.load(ckpt, map_location="cpu", weights_only=True, mmap=True)["run_ids"]]


def _missing(client, run_ids: list[str]) -> list[str]:
    from mlflow.exceptions import MlflowException

    out = []
    for rid in run_ids:
        try:
            client.get_run(rid)  # a deleted (retired) run is still held: the resume restores it
        except MlflowException:
            out.append(rid)
    return out


def set_aside_orphans(root: Path, cfgs: list[RunConfig], client) -> list[str]:
    """Rename each checkpoint folder of `cfgs` that names runs absent from the store (or cannot be read) to
    `<trial hash>.orphaned-<time>`; returns one line per folder set aside, for the sweep's output."""
    notes = []
    for cfg in cfgs:
        folder = trial_dir(root, cfg)
        ckpt = folder / "checkpoint.pt"
        if not ckpt.exists():
            continue
        try:
            missing = _missing(client, _run_ids(ckpt))
            why = f"names MLflow run(s) {', '.join(missing)} that the store does not hold" if missing else None
        except Exception as e:  # noqa: BLE001 - truncated or foreign file: train could not resume from it either
            why = f"cannot be read ({type(e).__name__}: {str(e)[:200]})"
        if why:
            aside = folder.with_name(f"{folder.name}.orphaned-{time.strftime('%Y%m%d-%H%M%S')}")
            folder.rename(aside)
            notes.append(f"checkpoint {ckpt} {why}: set aside as {aside}; that trial starts fresh")
    return notes
