"""Before launch: can the sweep reach Ray, the tracking store and the results folder? (ConfigError: exit 2)

Every probe ends what it starts before it returns, on every path. The one check that needs Ray's own GCS client
runs it in a child process that is killed on timeout: Ray's C++ client ends the process it lives in when a
server misbehaves (a failed RAY_CHECK in its token-auth interceptor, or `std::_Exit` after
`gcs_rpc_server_reconnect_timeout_s` without a connection), so it never runs in the caller's process.
"""

from __future__ import annotations

import argparse
import os
import select
import signal
import socket
import subprocess
import sys
import tempfile
import time
from contextlib import suppress
from pathlib import Path

from d2rl.config import ConfigError
from d2rl.sweep.checkpoints import is_uri

PROBE_TIMEOUT_S = 3.0
"""How long the pre-launch probes of --address and an http --tracking-uri wait for an answer."""
CHILD_START_S = 10.0
"""Allowance for the GCS probe's child process to start and import Ray's client (0.4 s on an idle machine)."""
HTTP2_PREFACE = b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n" + b"\x00\x00\x00\x04\x00\x00\x00\x00\x00"
"""An HTTP/2 client preface and an empty SETTINGS frame: a gRPC server (Ray's GCS, Ray client) answers SETTINGS."""


def check_ray_address(address: str | None, timeout: float = PROBE_TIMEOUT_S) -> None:
    """An HTTP/2 (gRPC) handshake with `--address` within `timeout` seconds; ray.init retries a dead one ~30 s.

    A handshake, not a bare TCP connect: a proxy or firewall that accepts any connection answers no SETTINGS.
    `auto` and `local` are left to Ray; without --address the sweep starts a local Ray on 127.0.0.1.
    """
    if not address or address in ("auto", "local"):
        return
    forms = "valid forms: <host>:<port> of a running Ray head (ray start --head), ray://<host>:<port>, auto"
    host, sep, port = address.split("://", 1)[-1].rpartition(":")
    if not sep or not host or not port.isdigit():
        raise ConfigError(f"malformed --address {address!r}; {forms}; or leave it out to start a local Ray")
    why = "it answers, but not as a gRPC server"
    try:
        with socket.create_connection((host.strip("[]"), int(port)), timeout=timeout) as conn:
            conn.settimeout(timeout)
            conn.sendall(HTTP2_PREFACE)
            head = conn.recv(9)
            if len(head) >= 4 and head[3] == 0x04:  # the server's SETTINGS frame
                why = None if "://" in address else gcs_answers(f"{host}:{port}", timeout)
    except OSError as e:
        why = e.strerror or str(e) or type(e).__name__
    if why:
        raise ConfigError(f"cannot reach Ray at --address {address!r} ({why}; waited {timeout:g}s); {forms}; "
                          "or leave --address out to start a local Ray on 127.0.0.1")


GCS_CHILD = """
import sys
try:
    from ray._raylet import GcsClient
except ImportError:  # Ray's internals moved: the HTTP/2 handshake has to do
    print("no client", flush=True)
    sys.exit(0)
print("ready", flush=True)
GcsClient(address=sys.argv[1]).cluster_id  # the RPC ray.init makes first; raises or ends this process if not Ray
print("ok", flush=True)
"""


def gcs_answers(address: str, timeout: float) -> str | None:
    """None when a Ray GCS at `address` gives its cluster id within `timeout` seconds, else why not.

    Uses the client that ray.init itself connects with (a proxy may answer HTTP/2 for any address), in a child
    process of its own session: `timeout` counts from when its Ray import is done (at most CHILD_START_S); it is
    killed, with anything it started, when it overruns, and reaped on every path."""
    with tempfile.TemporaryFile() as err:
        child = subprocess.Popen([sys.executable, "-c", GCS_CHILD, address], stdin=subprocess.DEVNULL,
                                 stdout=subprocess.PIPE, stderr=err, start_new_session=True,
                                 env={**os.environ, "PYTHONWARNINGS": "ignore"})
        try:
            said = _read_until_eof(child.stdout.fileno(), CHILD_START_S, timeout)
            if said is None:
                return f"no answer from a Ray GCS within {timeout:g}s"
            child.wait(timeout=CHILD_START_S)
        except subprocess.TimeoutExpired:  # it closed its output but lives on
            return f"no answer from a Ray GCS within {timeout:g}s"
        finally:
            if child.poll() is None:  # overran, or this call was interrupted: end its whole session
                with suppress(ProcessLookupError):
                    os.killpg(child.pid, signal.SIGKILL)
                child.wait()
            child.stdout.close()
        if child.returncode == 0 and said.split()[-1:] in (["ok"], ["client"]):
            return None
        err.seek(0)
        lines = [ln.split("] ", 1)[-1].strip() for ln in err.read().decode(errors="replace").splitlines()
                 if ln.strip() and not ln.startswith(("/", "***"))]
    lines = [ln[ln.index("Check failed"):] if "Check failed" in ln else ln for ln in lines]
    detail = next((ln for ln in lines if "Check failed" in ln), lines[-1] if lines else f"exit {child.returncode}")
    return f"not a Ray GCS: Ray's client ended with {detail[:160]!r}"


def _read_until_eof(fd: int, start_s: float, timeout: float) -> str | None:
    """The child's stdout up to its end; None if it is not "ready" within `start_s`, or not ended `timeout` after."""
    text, deadline, ready = b"", time.monotonic() + start_s, False
    while True:
        left = deadline - time.monotonic()
        if left <= 0 or not select.select([fd], [], [], left)[0]:
            return None
        chunk = os.read(fd, 4096)
        if not chunk:
            return text.decode(errors="replace")
        text += chunk
        if not ready and b"ready\n" in text:
            ready, deadline = True, time.monotonic() + timeout


def check_launch(tracking_uri: str, results, args: argparse.Namespace) -> None:
    """Probe Ray, the tracking store, the results folder and a --storage folder (ConfigError: exit 2, nothing
    launched).

    Only the probes write, and only a small temporary file (folders they create stay only if writable).
    """
    from d2rl.tracking import check_tracking_uri, probe_writable

    check_ray_address(args.address)
    check_tracking_uri(tracking_uri)
    probe_writable(results, "--results-dir")
    storage = getattr(args, "storage", None)
    if storage and not is_uri(storage):
        probe_writable(Path(storage.removeprefix("file://")), "--storage")


# ---- what a cluster needs (read, never written: a refusal creates nothing) ----------------------------------
STORAGE_SCHEMES = ("s3", "gs", "gcs", "hdfs", "viewfs", "abfs", "abfss")
"""URI schemes of --storage that Ray Tune's storage (pyarrow's filesystems) reads and writes."""
NETWORK_FS = ("nfs", "nfs4", "cifs", "smb3", "lustre", "gpfs", "beegfs", "glusterfs", "ceph", "fuse.sshfs",
              "fuse.s3fs", "fuse.gcsfuse", "fuse.juicefs", "fuse.glusterfs", "fuse.ceph-fuse")
"""Filesystem types (/proc/mounts) that other machines can mount too: such a folder counts as shared."""


def fs_type(folder) -> str:
    """The filesystem type of the mount that holds `folder` (its nearest existing parent), from /proc/mounts."""
    path = Path(folder).resolve()
    best, kind = "", "unknown"
    try:
        lines = Path("/proc/self/mounts").read_text().splitlines()
    except OSError:
        return kind
    for line in lines:
        fields = line.split()
        if len(fields) < 3:
            continue
        mount = fields[1].replace("\\040", " ")
        if (path == Path(mount) or Path(mount) in path.parents) and len(mount) > len(best):
            best, kind = mount, fields[2]
    return kind


def cluster_refusal(args: argparse.Namespace, tracking_uri: str, results) -> str | None:
    """Why this sweep cannot run on a Ray cluster of separate machines as given, else None.

    With --address, each trial may run on any node: it must reach the tracking store, and a trial retried on
    another node must find its checkpoint. A sqlite: store is a file on one machine, and so are checkpoints on a
    local disk; --shared-storage says that the folders are on storage every node mounts at the same path.
    """
    storage = getattr(args, "storage", None)
    if storage and is_uri(storage) and storage.split("://", 1)[0] not in STORAGE_SCHEMES:
        return (f"unsupported --storage scheme in {storage!r}; valid forms: a folder every node mounts, or a URI "
                f"with one of {', '.join(s + '://' for s in STORAGE_SCHEMES)}")
    if not args.address or args.address == "local" or getattr(args, "shared_storage", False):
        return None
    needs = []
    if not tracking_uri.startswith(("http://", "https://")):
        needs.append(f"a tracking server every node reaches (--tracking-uri {tracking_uri!r} is a file on this "
                     "machine): start `mlflow server --backend-store-uri sqlite:///<db> --artifacts-destination "
                     "<folder> --host <ip> --port 5000` and pass --tracking-uri http://<ip>:5000")
    if storage is None and fs_type(results) not in NETWORK_FS:
        needs.append(f"checkpoints any node can read (without --storage they go to --results-dir {str(results)!r} "
                     f"on the disk ({fs_type(results)}) of whichever node runs the trial): pass --storage with a "
                     "storage URI (s3://<bucket>/<path>, gs://...) or a folder every node mounts")
    elif storage and not is_uri(storage) and fs_type(storage) not in NETWORK_FS:
        needs.append(f"--storage {storage!r} is on a local disk ({fs_type(storage)}), which other nodes cannot "
                     "read: pass a storage URI (s3://<bucket>/<path>, gs://...) or a folder every node mounts")
    if not needs:
        return None
    return ("--address runs trials on any node of a Ray cluster, which needs " + "; and ".join(needs)
            + "; if these are on storage every node mounts at the same path (NFS, or a cluster of one machine), "
            "pass --shared-storage")
