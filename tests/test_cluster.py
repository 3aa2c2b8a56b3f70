"""A sweep on a real two-node Ray cluster on one machine that loses its worker node, as a cluster's nodes may die.

A head and a worker node started with `ray start` (own ports, own --temp-dir, $TMPDIR and folder each, 127.0.0.1
only), a real `mlflow server` (SQLite backend, artifact folder), and `d2rl-sweep reproduce --address ...
--tracking-uri http://... --storage <folder>` over a smoke grid. Nothing is shared between the nodes but the
storage folder (standing in for NFS or an object store) and the tracking server. While a trial runs on the worker
node with a checkpoint in the storage, the worker's raylet is SIGKILLed: the sweep must end with one FINISHED run
per grid point, every evaluation point once, and the killed trial resumed on the head from its stored checkpoint
into the same MLflow run. Every process is started and stopped by this test, by pid (never `ray stop`).

The log (nodes, which trial ran where, the kill, the resume, the wall time) is printed and written to
`cluster.log` in the test's folder, or to $D2RL_CLUSTER_LOG when set.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import signal
import subprocess
import sys
import time
import urllib.request
from contextlib import suppress
from pathlib import Path

import pytest
from test_faults import (
    GIVES_UP_S,
    GOOD,
    MLFLOW_BIN,
    SWEEP_BIN,
    Scope,
    _assert_nothing_written,
    _reproduce_in_process,
    check_complete,
    free_port,
    grid_hashes,
    histories,
    is_loopback,
    listening_sockets,
    wait_for,
    write_artifact,
)

from d2rl import experiments as E
from d2rl import identity
from d2rl.sweep import checkpoints, probes

RAY_START = """
import sys
import ray._private.services as services
services.resolve_ip_for_localhost = lambda host: host
from ray.scripts.scripts import main
sys.argv[0] = "ray"
sys.exit(main())
"""
"""`ray start` that keeps 127.0.0.1: on Linux Ray swaps a loopback --address/--node-ip-address for the host's
own address (it assumes the nodes are separate machines); this test's cluster is reachable from this machine only."""
STEPS, EVAL_EVERY = 1500, 250
"""Per trial: 6 evaluation points (each a checkpoint), long enough that a trial is caught between two of them."""


# ---- refusals: what a cluster of separate machines cannot use is refused before anything starts ---------------
PORT_RAY, PORT_HTTP = free_port(), free_port()
CLUSTER_NEEDS = [  # (id, argv after the artifact, what the message must say)
    ("sqlite store", [], ["a tracking server every node reaches", "is a file on this machine", "mlflow server"]),
    ("checkpoints on the results disk", ["--tracking-uri", f"http://127.0.0.1:{PORT_HTTP}"],
     ["checkpoints any node can read", "--results-dir", "pass --storage with a storage URI (s3://"]),
    ("storage on a local disk", ["--tracking-uri", f"http://127.0.0.1:{PORT_HTTP}", "--storage", "{tmp}/shared"],
     ["--storage '{tmp}/shared' is on a local disk", "pass a storage URI (s3://"]),
]


@pytest.mark.parametrize("case, extra, message", CLUSTER_NEEDS, ids=[c[0] for c in CLUSTER_NEEDS])
def test_cluster_without_shared_store_or_storage_is_refused(case, extra, message, tmp_path, monkeypatch, capfd):
    """--address with a sqlite: store, or with checkpoints on a local disk: exit 2 in seconds, the message says
    what a cluster needs and names --shared-storage, nothing written, nothing launched."""
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    exp = tmp_path / "exp"
    write_artifact(exp, "figure90", **GOOD)
    before = set(tmp_path.rglob("*"))
    extra = [a.replace("{tmp}", str(tmp_path)) for a in extra]
    rc, err, dt = _reproduce_in_process(["--figure", "90", "--profile", "smoke", "--experiments-dir", str(exp),
                                         "--results-dir", str(tmp_path / "results"), "--address",
                                         f"127.0.0.1:{PORT_RAY}", *extra], capfd, monkeypatch)
    assert rc == 2 and dt < GIVES_UP_S, (rc, err)
    assert "--address runs trials on any node of a Ray cluster, which needs" in err, err
    for m in message:
        assert m.replace("{tmp}", str(tmp_path)) in err, (m, err)
    assert "pass --shared-storage" in err, err
    _assert_nothing_written(tmp_path, before)


def test_shared_storage_flag_lifts_the_refusal(tmp_path, monkeypatch, capfd):
    """With --shared-storage the same command goes on to the launch probes (here: no Ray at the address)."""
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    exp = tmp_path / "exp"
    write_artifact(exp, "figure90", **GOOD)
    before = set(tmp_path.rglob("*"))
    rc, err, _ = _reproduce_in_process(["--figure", "90", "--profile", "smoke", "--experiments-dir", str(exp),
                                        "--results-dir", str(tmp_path / "results"), "--address",
                                        f"127.0.0.1:{PORT_RAY}", "--shared-storage"], capfd, monkeypatch)
    assert rc == 2 and "cannot reach Ray at --address" in err and "which needs" not in err, err
    _assert_nothing_written(tmp_path, before)


def test_storage_uri_scheme_is_checked(tmp_path, monkeypatch, capfd):
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    exp = tmp_path / "exp"
    write_artifact(exp, "figure90", **GOOD)
    before = set(tmp_path.rglob("*"))
    rc, err, _ = _reproduce_in_process(["--figure", "90", "--profile", "smoke", "--experiments-dir", str(exp),
                                        "--results-dir", str(tmp_path / "results"), "--storage", "ftp://host/x"],
                                       capfd, monkeypatch)
    assert rc == 2 and "unsupported --storage scheme in 'ftp://host/x'" in err and "s3://" in err, err
    _assert_nothing_written(tmp_path, before)


def test_what_a_cluster_accepts(tmp_path, monkeypatch):
    """A tracking server with a storage URI, or with a results folder on a network filesystem; no --address at
    all (a local Ray) needs neither."""
    def args(**kw):
        return argparse.Namespace(**{"address": "10.0.0.1:6379", "storage": None, "shared_storage": False, **kw})

    http = "http://10.0.0.2:5000"
    assert probes.cluster_refusal(args(storage="s3://bucket/d2rl"), http, tmp_path) is None
    assert probes.cluster_refusal(args(storage="gs://bucket/d2rl"), http, tmp_path) is None
    assert probes.cluster_refusal(args(address=None), f"sqlite:///{tmp_path}/m.db", tmp_path) is None
    assert probes.cluster_refusal(args(), http, tmp_path) is not None
    monkeypatch.setattr(probes, "fs_type", lambda folder: "nfs4")
    assert probes.cluster_refusal(args(), http, tmp_path) is None
    assert "tracking server" in probes.cluster_refusal(args(), f"sqlite:///{tmp_path}/m.db", tmp_path)


def test_fs_type_reads_the_mount_of_the_nearest_existing_folder(tmp_path):
    mounts = {ln.split()[1]: ln.split()[2] for ln in Path("/proc/self/mounts").read_text().splitlines()}
    assert probes.fs_type("/") == mounts["/"]
    assert probes.fs_type(tmp_path / "not" / "yet") == probes.fs_type(tmp_path)
    if "/proc" in mounts:
        assert probes.fs_type("/proc/self") == "proc"


def test_newest_stored_checkpoint_of_a_trial_across_sweeps(tmp_path):
    """A later sweep resumes from the checkpoint with the most steps that any earlier sweep stored for its trial
    hash (read through Ray's Checkpoint class); other trials' checkpoints and unreadable metadata are passed over."""
    root = tmp_path / "storage" / "key"

    def put(sweep: str, h: str, n: int, meta: str) -> Path:
        d = root / sweep / h / f"checkpoint_{n:06d}"
        d.mkdir(parents=True)
        (d / ".metadata.json").write_text(meta)
        return d

    put("fig-20260101-000000", "aaaa", 0, json.dumps({"step": 250, "trial_hash": "aaaa"}))
    best = put("fig-20260102-000000", "aaaa", 3, json.dumps({"step": 1000, "trial_hash": "aaaa"}))
    put("fig-20260103-000000", "aaaa", 0, json.dumps({"step": 500, "trial_hash": "aaaa"}))
    put("fig-20260103-000000", "aaaa", 1, "{not json")
    put("fig-20260104-000000", "bbbb", 0, json.dumps({"step": 5000, "trial_hash": "bbbb"}))
    found = checkpoints.newest_stored(str(root), "aaaa")
    assert found is not None and Path(found.path) == best and found.get_metadata()["step"] == 1000
    assert checkpoints.newest_stored(str(root), "cccc") is None
    assert checkpoints.newest_stored(str(tmp_path / "nothing"), "aaaa") is None


def test_storage_root_keys_the_store():
    a = checkpoints.storage_root("s3://bucket/d2rl/", "http://h:5000", "d2rl")
    assert a == f"s3://bucket/d2rl/{checkpoints.store_key('http://h:5000', 'd2rl')}"
    assert checkpoints.storage_root("rel/dir", "http://h:5000", "d2rl").startswith(str(Path("rel/dir").resolve()))
    assert checkpoints.storage_root("s3://b", "http://h:5000", "other") != checkpoints.storage_root(
        "s3://b", "http://h:5000", "d2rl")


# ---- the cluster ------------------------------------------------------------------------------------------------
class Log:
    """Timestamped lines, printed and kept for the file."""

    def __init__(self) -> None:
        self.t0, self.lines = time.monotonic(), []

    def __call__(self, msg: str) -> None:
        line = f"[{time.monotonic() - self.t0:6.1f}s] {msg}"
        self.lines.append(line)
        print(line, flush=True)


class Cluster:
    """The nodes of one test: a folder, an environment (with the node's name, to find its processes) and ports
    each; processes found again through the scope (see test_faults.Scope) and by their node's name."""

    def __init__(self, scope: Scope) -> None:
        self.scope, self.address, self.env = scope, None, {}

    def folder(self, name: str) -> Path:
        return self.scope.dir / name

    def start(self, name: str) -> subprocess.CompletedProcess:
        d = self.folder(name)
        (d / "tmp").mkdir(parents=True, exist_ok=True)
        self.env[name] = {**self.scope.env, "TMPDIR": str(d / "tmp"), "D2RL_CLUSTER_NODE": name}
        ports = [f"--{p}={free_port()}" for p in ("node-manager-port", "object-manager-port", "metrics-export-port",
                                                  "dashboard-agent-listen-port", "dashboard-agent-grpc-port",
                                                  "runtime-env-agent-port")]
        cmd = [sys.executable, "-c", RAY_START, "start", "--node-ip-address=127.0.0.1", "--num-cpus=1",
               f"--temp-dir={d / 'ray'}", "--disable-usage-stats", *ports]
        if self.address is None:
            port = free_port()
            cmd += ["--head", f"--port={port}", "--include-dashboard=false", f"--dashboard-port={free_port()}"]
        else:
            cmd += [f"--address={self.address}"]
        out = subprocess.run(cmd, cwd=d, env=self.env[name], capture_output=True, text=True, timeout=300,
                             start_new_session=True)
        assert out.returncode == 0, f"ray start of the {name} node failed:\n{out.stdout[-3000:]}\n{out.stderr[-3000:]}"
        if self.address is None:
            self.address = f"127.0.0.1:{port}"
        return out

    def pids(self, name: str) -> dict[int, str]:
        """pid → command line of the live processes of node `name` (its daemons and workers)."""
        mark = f"D2RL_CLUSTER_NODE={name}\0".encode()
        out = {}
        for pid, cmd in self.scope.mine().items():
            with suppress(OSError):
                if mark in Path(f"/proc/{pid}/environ").read_bytes():
                    out[pid] = cmd
        return out

    def raylet(self, name: str) -> int:
        (pid,) = [p for p, c in self.pids(name).items() if c.split(" ", 1)[0].endswith("/raylet")]
        return pid

    def trial_workers(self, name: str) -> list[int]:
        return [p for p, c in self.pids(name).items() if c.startswith("ray::ImplicitFunc")]

    def running_trials(self, name: str) -> set[str]:
        """Trial hashes with a training folder on the node now (`d2rl-trial-<hash>-*` under its $TMPDIR)."""
        return {p.name.split("-")[2] for p in (self.folder(name) / "tmp").glob("d2rl-trial-*")}

    def node_id(self, name: str) -> str:
        """The node's id (its first 12 digits), from its raylet's log."""
        for f in (self.folder(name) / "ray").glob("session_2*/logs/raylet.out"):
            m = re.search(r"Setting node ID node_id=([0-9a-f]{12})", f.read_text(errors="replace"))
            if m:
                return m.group(1)
        return "?"

    def trial_lines(self, name: str) -> list[str]:
        """What the trials that ran on the node said about their checkpoint (ray_launch.run_unit)."""
        out = []
        for f in sorted((self.folder(name) / "ray").glob("session_2*/logs/worker-*.out")):
            lines = f.read_text(errors="replace").splitlines()
            out += [ln.strip() for ln in lines if re.match(r"trial \w+ on node", ln)]
        return out

    def spawn(self, name: str, cmd: list[str], log: Path) -> subprocess.Popen:
        """A process on node `name`'s machine (its environment), in a session of its own, stopped by the scope."""
        cwd = self.folder(name) / "cwd"
        cwd.mkdir(parents=True, exist_ok=True)
        env = self.env.get(name) or {**self.scope.env, "TMPDIR": str(self.folder(name) / "tmp")}
        p = subprocess.Popen(cmd, cwd=cwd, env=env, stdout=open(log, "w"), stderr=subprocess.STDOUT,
                             start_new_session=True)
        self.scope.procs.append(p)
        return p


@pytest.fixture
def scope():
    s = Scope()
    try:
        yield s
    finally:
        s.close()


def stored_steps(root: Path, h: str) -> dict[Path, int]:
    """checkpoint folder → its step, for every checkpoint of trial `h` in Tune's storage (all sweeps)."""
    out = {}
    for meta in root.glob(f"*/{h}/checkpoint_*/.metadata.json"):
        with suppress(OSError, ValueError):
            out[meta.parent] = int(json.loads(meta.read_text())["step"])
    return out


@pytest.mark.veryslow  # long; the --storage resume stays in the default run (killed driver, below)
def test_sweep_survives_losing_a_node_and_resumes_its_trial_from_shared_storage(tmp_path, scope):
    from mlflow.tracking import MlflowClient

    log = Log()
    cl = Cluster(scope)
    try:
        _run(tmp_path, scope, cl, log, MlflowClient)
    finally:
        log(f"wall time of the test: {time.monotonic() - log.t0:.0f}s")
        text = "\n".join(log.lines) + "\n"
        (tmp_path / "cluster.log").write_text(text)
        if os.environ.get("D2RL_CLUSTER_LOG"):
            Path(os.environ["D2RL_CLUSTER_LOG"]).write_text(text)


def _run(tmp_path: Path, scope: Scope, cl: Cluster, log: Log, MlflowClient) -> None:  # noqa: N803
    # the tracking server: a real `mlflow server` with a SQLite backend and an artifact folder
    port = free_port()
    uri = f"http://127.0.0.1:{port}"
    srv = scope.dir / "mlflow"
    server = cl.spawn("mlflow", [MLFLOW_BIN, "server", "--host", "127.0.0.1", "--port", str(port), "--workers", "1",
                                 "--backend-store-uri", f"sqlite:///{srv / 'mlflow.db'}",
                                 "--artifacts-destination", str(srv / "artifacts")], tmp_path / "server.log")

    def healthy() -> bool:
        with suppress(OSError):
            return urllib.request.urlopen(f"{uri}/health", timeout=2).status == 200
        return False

    # the nodes: head, then a worker joining it; one CPU each, so that each runs one trial at a time
    cl.start("head")
    log(f"head node up: ray start --head at {cl.address}, --temp-dir {cl.folder('head') / 'ray'}, 1 CPU")
    cl.start("worker")
    log(f"worker node up: ray start --address {cl.address}, --temp-dir {cl.folder('worker') / 'ray'}, 1 CPU")
    wait_for(lambda: cl.node_id("head") != "?" and cl.node_id("worker") != "?", 120, "both raylets logging")
    nodes = {cl.node_id(n): n for n in ("head", "worker")}
    log(f"node ids: {', '.join(f'{n} {i}' for i, n in nodes.items())}")
    wait_for(healthy, 180, "mlflow server /health", server, tmp_path / "server.log", every=0.5)
    log(f"mlflow server up at {uri} (SQLite {srv / 'mlflow.db'}, artifacts {srv / 'artifacts'})")

    exp, shared = tmp_path / "exp", scope.dir / "shared"
    write_artifact(exp, "figure97", ["gym:Pendulum-v1"],
                   [("MLP-1", "sac", "mlp", 1), ("MLP-2", "sac", "mlp", 2), ("D2RL-2", "sac", "d2rl", 2)],
                   steps=STEPS, eval_every=EVAL_EVERY, seeds=[0])
    trials = {identity.trial_hash(t.cfg): t for t in E.load("figure97", exp).trials("smoke")}
    grid = grid_hashes(exp, "figure97")
    root = Path(checkpoints.storage_root(str(shared), uri, "d2rl"))
    cmd = [SWEEP_BIN, "reproduce", "--figure", "97", "--profile", "smoke", "--experiments-dir", str(exp),
           "--results-dir", str(cl.folder("head") / "results"), "--address", cl.address, "--tracking-uri", uri,
           "--storage", str(shared), "--shared-storage", "--max-concurrent", "2"]
    sweep_log = tmp_path / "sweep.log"
    log("sweep: " + " ".join(["d2rl-sweep", *cmd[1:]]))
    p = cl.spawn("head", cmd, sweep_log)
    seen: dict[str, set[str]] = {"head": set(), "worker": set()}

    def watch() -> None:
        for n in seen:
            new = cl.running_trials(n) - seen[n]
            for h in sorted(new):
                log(f"trial {h} ({trials[h].label if h in trials else '?'}) running on the {n} node")
            seen[n] |= new

    def caught() -> tuple[str, int] | None:
        """A trial on the worker node whose newest stored checkpoint is past the first evaluation, not the last."""
        watch()
        for h in cl.running_trials("worker"):
            steps = stored_steps(root, h).values()
            if steps and EVAL_EVERY <= max(steps) < STEPS:
                return h, max(steps)
        return None

    while True:  # the state the kill needs, held still (SIGSTOP on the worker's trial) while it is checked
        wait_for(caught, 900, "a trial on the worker node with a stored checkpoint", p, sweep_log, every=0.2)
        frozen = cl.trial_workers("worker")
        for pid in frozen:
            os.kill(pid, signal.SIGSTOP)
        state = caught()
        if state and len(frozen) == 1:
            break
        scope.thaw(frozen)
    h, step = state
    sockets = listening_sockets(scope.mine())
    client = MlflowClient(uri)
    exp_id = client.get_experiment_by_name("d2rl").experiment_id
    (run,) = [r for r in client.search_runs([exp_id]) if r.data.tags.get("config_hash") in
              {identity.member_hash(trials[h].cfg, s) for s in trials[h].cfg.seeds}]
    hist_at_kill = histories(client, run.info.run_id)
    evals_at_kill = [s for s, _, _ in hist_at_kill.get("eval/return", [])]
    raylet = cl.raylet("worker")
    os.kill(raylet, signal.SIGKILL)
    scope.thaw(frozen)  # what a raylet's death does to its node's workers, Ray decides
    log(f"KILL: SIGKILL to the worker node's raylet (pid {raylet}) while trial {h} ({trials[h].label}) ran there "
        f"(worker pid {frozen[0]}); its newest stored checkpoint: step {step}; MLflow run {run.info.run_id} "
        f"had eval/return at steps {evals_at_kill}")

    def worker_gone() -> bool:
        watch()
        return not cl.trial_workers("worker")

    wait_for(worker_gone, 300, "the worker node's trial process to end", p, sweep_log)
    log(f"worker node's trial process ended; worker node processes left: {len(cl.pids('worker'))}")
    wait_for(lambda: (watch(), h in cl.running_trials("head"))[1] or p.poll() is not None, 900,
             f"trial {h} to start again on the head node", p, sweep_log)
    log(f"trial {h} retried on the head node")
    rc = p.wait(timeout=900)
    out = sweep_log.read_text()
    log(f"sweep exited {rc}: " + " | ".join(ln for ln in out.splitlines() if ln.startswith(("finished:", "FAILED"))))
    for n in ("head", "worker"):
        for ln in cl.trial_lines(n):
            log(f"{n} node said: {ln}")
    assert rc == 0, out[-4000:]

    # one FINISHED run per grid point, every evaluation point once
    runs = client.search_runs([exp_id])
    by_hash: dict[str, list] = {}
    for r in runs:
        by_hash.setdefault(r.data.tags["config_hash"], []).append(r)
    assert sorted(by_hash) == sorted(grid) and all(len(v) == 1 for v in by_hash.values()), by_hash
    for (r,) in by_hash.values():
        assert r.info.status == "FINISHED", r.info
        check_complete(histories(client, r.info.run_id), STEPS, EVAL_EVERY)
    # the killed trial resumed (not restarted) on the head, from the checkpoint it had stored, into the same run
    resumed = by_hash[run.data.tags["config_hash"]][0]
    assert resumed.info.run_id == run.info.run_id and resumed.data.tags.get("resumed") == "true", resumed.data.tags
    hist = histories(client, run.info.run_id)
    for k, pts in hist_at_kill.items():  # points written before the kill stay as they were
        assert hist[k][: len(pts)] == pts, k
    said = [ln for ln in cl.trial_lines("head") if ln.startswith(f"trial {h} ") and "Tune restored the trial" in ln]
    assert len(said) == 1, cl.trial_lines("head")
    restored, from_step = re.search(r"Tune restored the trial\) (\S+) \(step (\d+)\)", said[0]).groups()
    assert Path(restored).is_relative_to(root) and int(from_step) == step, said
    log(f"RESUME: trial {h} continued on the head node from {Path(restored).relative_to(root)} (step {step}) into the "
        f"same MLflow run {run.info.run_id} (tag resumed=true); eval/return now at "
        f"{[s for s, _, _ in hist['eval/return']]}")
    for r in runs:
        log(f"run {r.info.run_name} {r.info.run_id}: {r.info.status}, resumed={r.data.tags.get('resumed', 'false')}")
    assert {n for n in seen if seen[n]} == {"head", "worker"}, seen
    # everything the test started listened on the loopback interface only; nothing crossed the nodes' folders
    assert sockets and all(is_loopback(a) for _, a in sockets), sockets
    left = [c.parent.name.split("-")[2] for c in cl.folder("worker").rglob("checkpoint.pt")]
    assert left == [h], left  # only the killed trial's working copy, on the dead node's own disk
    assert not (cl.folder("head") / "results" / "checkpoints").exists()


def test_experiments_d2rl_creates_are_model_training_experiments(tmp_path):
    """MLflow's UI shows an experiment tagged this way as runs and metric charts (README, docs/mlflow-ui.png)."""
    from d2rl.tracking import MLflowSink

    sink = MLflowSink(f"sqlite:///{tmp_path / 'mlflow.db'}", "d2rl")
    exp = sink.client.get_experiment(sink.experiment_id())
    assert exp.tags.get("mlflow.experimentKind") == "custom_model_development", exp.tags


@pytest.mark.slow
def test_rerun_after_a_killed_driver_resumes_from_the_storage(tmp_path, scope):
    """With --storage (here a local Ray): SIGKILL the sweep's driver once a checkpoint is in the storage, run the
    same command again: the trial resumes from the newest stored checkpoint into its run (same id, resumed=true,
    the points before the kill as they were), nothing under <results>/checkpoints."""
    from mlflow.tracking import MlflowClient

    exp, results, shared = tmp_path / "exp", tmp_path / "results", scope.dir / "shared"
    write_artifact(exp, "figure98", ["gym:Pendulum-v1"], [("MLP-2", "sac", "mlp", 2)], steps=STEPS,
                   eval_every=EVAL_EVERY, seeds=[0])
    (trial,) = E.load("figure98", exp).trials("smoke")
    h, uri = identity.trial_hash(trial.cfg), f"sqlite:///{results / 'mlflow.db'}"
    root = Path(checkpoints.storage_root(str(shared), uri, "d2rl"))
    cmd = [SWEEP_BIN, "reproduce", "--figure", "98", "--profile", "smoke", "--experiments-dir", str(exp),
           "--results-dir", str(results), "--storage", str(shared)]

    def mid_run() -> int:
        steps = stored_steps(root, h).values()
        return max(steps) if steps and EVAL_EVERY <= max(steps) < STEPS else 0

    log1 = tmp_path / "first.log"
    p = scope.spawn(cmd, log1, tmp_path / "cwd")
    while True:  # held still while checked, as in test_faults
        wait_for(mid_run, 900, "a stored checkpoint before the last step", p, log1)
        frozen = scope.freeze()
        if mid_run():
            break
        scope.thaw(frozen)
    scope.kill_group(p)
    scope.kill_leftovers()
    client = MlflowClient(uri)
    exp_id = client.get_experiment_by_name("d2rl").experiment_id
    (run,) = client.search_runs([exp_id])
    assert run.info.status == "RUNNING"
    hist_at_kill = histories(client, run.info.run_id)

    log2 = tmp_path / "second.log"
    p2 = scope.spawn(cmd, log2, tmp_path / "cwd")
    assert p2.wait(timeout=900) == 0, log2.read_text()[-4000:]
    assert "1 run(s) still RUNNING from an earlier sweep that died" in log2.read_text()
    (r,) = client.search_runs([exp_id])
    assert r.info.run_id == run.info.run_id and r.info.status == "FINISHED" and r.data.tags["resumed"] == "true"
    hist = histories(client, r.info.run_id)
    check_complete(hist, STEPS, EVAL_EVERY)
    for k, pts in hist_at_kill.items():
        assert hist[k][: len(pts)] == pts, k
    assert len({m.parent.parent for m in root.glob(f"*/{h}/checkpoint_*")}) == 2  # one trial folder per sweep
    assert not (results / "checkpoints").exists()
