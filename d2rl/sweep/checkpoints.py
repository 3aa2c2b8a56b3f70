"""Where a sweep's trial checkpoints live.

On one machine (the default): `<results>/checkpoints/<store key>/<trial hash>/checkpoint.pt`, written in place.
With `--storage` (a cluster): Ray Tune's storage, `<storage>/<store key>/<sweep>/<trial hash>/checkpoint_<n>/`.
The trial trains into a folder on its own node and reports each checkpoint to Tune (`tune.report(...,
checkpoint=...)`), which copies it to the storage (a folder every node mounts, or an object-store URI); a trial
Tune retries, on any node, starts from `tune.get_checkpoint()`, and a trial of a later sweep from the newest
checkpoint of its trial hash that an earlier sweep of the store left there (`newest_stored`).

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


# ---- on Ray Tune's storage (--storage) ----------------------------------------------------------------------
CHECKPOINT_FILE = "checkpoint.pt"


def is_uri(storage: str) -> bool:
    """An object-store or remote filesystem URI (s3://, gs://, hdfs://, ...), not a folder path."""
    return "://" in storage and not storage.startswith("file://")


def storage_root(storage: str, uri: str, experiment: str) -> str:
    """Tune's `storage_path` for one store's sweeps: `<storage>/<store key>` (a folder is made absolute)."""
    base = storage.rstrip("/") if is_uri(storage) else str(Path(storage.removeprefix("file://")).resolve())
    return f"{base}/{store_key(uri, experiment)}"


def to_report(folder: Path, step: int, trial_hash: str):
    """The local checkpoint folder as a Tune checkpoint, its step and trial in its metadata (`newest_stored`)."""
    from ray import tune

    ckpt = tune.Checkpoint.from_directory(folder)
    ckpt.set_metadata({"step": int(step), "trial_hash": trial_hash})
    return ckpt


def newest_stored(root: str, trial_hash: str):
    """The checkpoint with the most steps among those earlier sweeps left for `trial_hash` under `root`
    (`<root>/<sweep>/<trial hash>/checkpoint_<n>`), read through Ray's checkpoint class; None if there is none."""
    import pyarrow.fs as pafs
    from ray import tune

    fs, base = pafs.FileSystem.from_uri(root)

    def folders(path: str) -> list[str]:
        try:
            return [i.path for i in fs.get_file_info(pafs.FileSelector(path)) if i.type == pafs.FileType.Directory]
        except (FileNotFoundError, OSError):
            return []

    best, best_step = None, -1
    for sweep in folders(base):
        for folder in folders(f"{sweep}/{trial_hash}"):
            if not folder.rsplit("/", 1)[-1].startswith("checkpoint_"):
                continue
            ckpt = tune.Checkpoint(folder, filesystem=fs)
            try:
                meta = ckpt.get_metadata()
            except (OSError, ValueError):  # a copy cut short: the next one will do
                continue
            if meta.get("trial_hash") == trial_hash and int(meta.get("step", -1)) > best_step:
                best, best_step = ckpt, int(meta["step"])
    return best


def check_runs(folder: Path, client) -> str | None:
    """None when the checkpoint in `folder` names runs the store holds, else why it cannot continue them."""
    try:
        missing = _missing(client, _run_ids(folder / CHECKPOINT_FILE))
    except Exception as e:  # noqa: BLE001 - truncated or foreign file: train could not resume from it either
        return f"cannot be read ({type(e).__name__}: {str(e)[:200]})"
    return f"names MLflow run(s) {', '.join(missing)} that the store does not hold" if missing else None
