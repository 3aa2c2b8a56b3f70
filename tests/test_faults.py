"""Sweeps that survive kills, faults and bad input: real processes, real SIGKILL, real Ray, real MLflow.

Every process a test starts gets a unique short folder `scope.dir` (under /tmp: Ray's socket paths must stay
under 107 bytes) in its environment (D2RL_FAULT_SCOPE, RAY_TMPDIR so Ray's session files go there too, and TMPDIR
so the temporary folders of a trial that a test kills go there, not into /tmp). At
the end the test kills the process groups it started, then every leftover process whose environment, command
line or working directory names that folder (Ray workers start their own process groups and outlive a SIGKILLed
driver), by pid. Nothing else is touched: never `ray stop`, which kills every Ray on the machine.
"""

from __future__ import annotations

import argparse
import io
import os
import re
import shutil
import signal
import socket
import sqlite3
import subprocess
import sys
import tempfile
import time
from contextlib import suppress
from pathlib import Path

import pytest
import yaml

from d2rl import cli, identity, sweep
from d2rl import experiments as E
from d2rl.config import RunConfig
from d2rl.sweep import checkpoints, command

REPO = Path(__file__).resolve().parent.parent
SWEEP_BIN = str(Path(sys.executable).with_name("d2rl-sweep"))
MLFLOW_BIN = str(Path(sys.executable).with_name("mlflow"))


# ---- processes this test started, and nothing else -------------------------------------------------------
class Scope:
    """The processes of one test: spawned in their own sessions, found again by a unique folder."""

    def __init__(self) -> None:
        self.dir = Path(tempfile.mkdtemp(prefix="d2f", dir="/tmp"))
        self.env = {**os.environ, "D2RL_FAULT_SCOPE": str(self.dir), "RAY_TMPDIR": str(self.dir),
                    "TMPDIR": str(self.dir), "PYTHONUNBUFFERED": "1"}
        self.env.pop("MLFLOW_TRACKING_URI", None)
        self.env.pop("D2RL_EXPERIMENTS_DIR", None)
        self.procs: list[subprocess.Popen] = []
        self.killed_leftovers: list[tuple[int, str]] = []

    def spawn(self, cmd: list[str], log: Path, cwd: Path) -> subprocess.Popen:
        cwd.mkdir(parents=True, exist_ok=True)
        p = subprocess.Popen(cmd, cwd=cwd, env=self.env, stdout=open(log, "w"), stderr=subprocess.STDOUT,
                             start_new_session=True)
        self.procs.append(p)
        return p

    def mine(self) -> dict[int, str]:
        """pid → command line of every live process whose environment, command line or cwd names self.dir."""
        key = str(self.dir).encode()
        out = {}
        for pid in os.listdir("/proc"):
            if not pid.isdigit() or int(pid) == os.getpid():
                continue
            try:
                cmdline = Path(f"/proc/{pid}/cmdline").read_bytes()
                environ = Path(f"/proc/{pid}/environ").read_bytes()
                cwd = os.readlink(f"/proc/{pid}/cwd").encode()
                state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
            except OSError:
                continue
            if state != "Z" and (key in cmdline or key in environ or key in cwd):
                out[int(pid)] = cmdline.replace(b"\0", b" ").decode(errors="replace").strip()
        return out

    def kill_group(self, p: subprocess.Popen) -> None:
        with suppress(ProcessLookupError):
            os.killpg(p.pid, signal.SIGKILL)
        p.wait(timeout=30)

    def kill_leftovers(self, wait: float = 20.0) -> list[tuple[int, str]]:
        """SIGKILL, by pid, each process of this scope still alive; returns what was found."""
        found = []
        deadline = time.monotonic() + wait
        while True:
            live = self.mine()
            if not live:
                return found
            for pid, cmd in live.items():
                if (pid, cmd) not in found:
                    found.append((pid, cmd))
                with suppress(ProcessLookupError):
                    os.kill(pid, signal.SIGKILL)
            if time.monotonic() > deadline:
                raise AssertionError(f"processes of {self.dir} survive SIGKILL: {live}")
            time.sleep(0.2)

    def freeze(self) -> list[int]:
        """SIGSTOP, by pid, every process of this scope: what they write holds still while the test reads it."""
        stopped = []
        for pid in self.mine():
            with suppress(ProcessLookupError):
                os.kill(pid, signal.SIGSTOP)
                stopped.append(pid)
        return stopped

    def thaw(self, pids: list[int]) -> None:
        for pid in pids:
            with suppress(ProcessLookupError):
                os.kill(pid, signal.SIGCONT)

    def close(self) -> None:
        for p in self.procs:
            if p.poll() is None:
                self.kill_group(p)
        self.killed_leftovers += self.kill_leftovers()
        shutil.rmtree(self.dir, ignore_errors=True)


@pytest.fixture
def scope():
    s = Scope()
    try:
        yield s
    finally:
        s.close()


@pytest.fixture(autouse=True)
def _no_env_uri(monkeypatch):
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    monkeypatch.delenv("D2RL_EXPERIMENTS_DIR", raising=False)
    monkeypatch.delenv("D2RL_EXPERIMENTS", raising=False)


# ---- tiny artifacts ------------------------------------------------------------------------------------
def write_artifact(folder: Path, name: str, envs: list[str], variants: list[tuple], *, steps: int, eval_every: int,
                   seeds: list[int], hp: dict | None = None, env_steps: dict | None = None,
                   groups: list | None = None) -> dict:
    """A figure declaration small enough for these machines: width 8, batch 16, 50 random steps."""
    folder.mkdir(parents=True, exist_ok=True)
    prof = {"steps": steps, "seeds": seeds, "width": 8, "eval_every": eval_every, "eval_episodes": 1,
            "start_steps": 50, "hp": {"batch_size": 16, **(hp or {})}}
    if env_steps:
        prof["env_steps"] = env_steps
    labels = [v[0] for v in variants]
    d = {"name": name, "kind": "figure", "title": "fault test grid", "claims": [1], "metric": "eval/return",
         "envs": envs,
         "variants": [{"label": lab, "algo": algo, "obs": "states", "policy_arch": arch, "policy_depth": depth,
                       "q_arch": arch, "q_depth": depth} for lab, algo, arch, depth in variants],
         "baseline": labels[0], "treatment": labels[-1], "hyperparameters": groups or [],
         "profiles": {p: dict(prof) for p in E.PROFILES}}
    (folder / f"{name}.yaml").write_text(yaml.safe_dump(d, sort_keys=False))
    return d


def reproduce_cmd(number: str, exp_dir: Path, results: Path, *extra: str) -> list[str]:
    return [SWEEP_BIN, "reproduce", "--figure", number, "--profile", "smoke", "--experiments-dir", str(exp_dir),
            "--results-dir", str(results), *extra]


def grid_hashes(exp_dir: Path, name: str) -> dict[str, tuple[str, str, int]]:
    return E.load(name, exp_dir).member_hashes("smoke")


def trial_ckpt(results: Path, cfg: RunConfig, uri: str | None = None, experiment: str = "d2rl") -> Path:
    """The checkpoint of a trial of a sweep into `uri` (default: the SQLite store under `results`)."""
    root = checkpoints.store_root(results, uri or f"sqlite:///{results.resolve() / 'mlflow.db'}", experiment)
    return checkpoints.trial_dir(root, cfg) / "checkpoint.pt"


def db_runs(db: Path, timeout: float = 30, writable: bool = False) -> list[tuple[str, str, str, str]]:
    """(run id, status, lifecycle stage, config_hash) straight from SQLite: cheap enough to poll. After a SIGKILL,
    read `writable`: only a read-write connection can roll back the journal a killed writer leaves behind."""
    if not db.exists():
        return []
    try:
        con = sqlite3.connect(f"file:{db}?mode={'rw' if writable else 'ro'}", uri=True, timeout=timeout)
        try:
            return con.execute("SELECT r.run_uuid, r.status, r.lifecycle_stage, t.value FROM runs r JOIN tags t "
                               "ON t.run_uuid = r.run_uuid AND t.key = 'config_hash'").fetchall()
        finally:
            con.close()
    except sqlite3.OperationalError as e:  # not ready yet: no tables, or a (frozen) writer holds the lock
        if "no such table" in str(e) or "database is locked" in str(e):
            return []
        raise  # anything else (a read-only connection facing a hot journal, say) is the test's to see


def histories(client, run_id: str) -> dict[str, list[tuple[int, float, int]]]:
    """metric → [(step, value, timestamp)] in step order: every point MLflow holds for the run."""
    keys = client.get_run(run_id).data.metrics
    out = {}
    for k in keys:
        out[k] = sorted((m.step, m.value, m.timestamp) for m in client.get_metric_history(run_id, k))
    return out


def check_complete(hist: dict, steps: int, eval_every: int) -> None:
    """Every evaluation point once, losses and timings at the end, no metric logged twice at one step."""
    evals = list(range(eval_every, steps + 1, eval_every))
    for k in ("eval/return", "eval/return_std", "srank/q_features", "srank/policy_features"):
        assert [s for s, _, _ in hist[k]] == evals, (k, hist[k])
    for k in ("loss/q", "loss/policy"):
        assert steps in [s for s, _, _ in hist[k]], (k, hist[k])
    for k, pts in hist.items():
        st = [s for s, _, _ in pts]
        assert st == sorted(set(st)), f"{k} has a gap-free but repeated or unordered curve: {st}"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_for(pred, timeout: float, what: str, proc: subprocess.Popen | None = None, log: Path | None = None,
             every: float = 0.2):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        v = pred()
        if v:
            return v
        if proc is not None and proc.poll() is not None:
            raise AssertionError(f"process ended (rc {proc.returncode}) before {what}:\n"
                                 + (log.read_text()[-3000:] if log else ""))
        time.sleep(every)
    raise AssertionError(f"timed out after {timeout}s waiting for {what}:\n" + (log.read_text()[-3000:] if log else ""))


def listening_sockets(pids) -> list[tuple[int, str]]:
    """(pid, local address) of every listening TCP socket the given processes hold (from /proc/net/tcp{,6})."""
    owner = {}
    for pid in pids:
        with suppress(OSError):
            for fd in os.listdir(f"/proc/{pid}/fd"):
                with suppress(OSError):
                    link = os.readlink(f"/proc/{pid}/fd/{fd}")
                    if link.startswith("socket:["):
                        owner[link[8:-1]] = pid
    out = []
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        with suppress(OSError):
            for line in Path(table).read_text().splitlines()[1:]:
                f = line.split()
                if f[3] == "0A" and f[9] in owner:  # 0A: LISTEN
                    out.append((owner[f[9]], f[1]))
    return out


def is_loopback(hex_addr: str) -> bool:
    ip = hex_addr.split(":")[0]
    if len(ip) == 8:  # IPv4, little-endian bytes
        return ip.upper() == "0100007F"
    # IPv6: ::1, or ::ffff:127.0.0.1 (IPv4-mapped)
    return ip.upper() in ("00000000000000000000000001000000", "0000000000000000FFFF00000100007F")


# ---- 5. bad input: exit 2, message names the value and the choices, nothing launched or written ------------
GOOD = dict(envs=["gym:Pendulum-v1"], variants=[("MLP-2", "sac", "mlp", 2), ("D2RL-2", "sac", "d2rl", 2)],
            steps=200, eval_every=100, seeds=[0])


def _mutate_file(path: Path, fn) -> None:
    d = yaml.safe_load(path.read_text())
    fn(d)
    path.write_text(yaml.safe_dump(d, sort_keys=False))


def _prof(d: dict) -> dict:
    return d["profiles"]["smoke"]


PORT_HTTP, PORT_RAY = free_port(), free_port()
BAD_CLI = [  # (argv after `reproduce`, what the message must contain)
    (["--table", "4"], ["unknown --table '4'", "valid choices: 1, 2, 3"]),
    (["--figure", "8"], ["unknown --figure '8'", "valid choices: 2, 3, 4, 5, 6a, 6b, 7"]),
    (["--figure", "2", "--profile", "huge"], ["unknown --profile 'huge'", "valid profiles: paper, quick, smoke"]),
    (["--figure", "2", "--seeds", "1,1"], ["duplicate seeds in '1,1'", "each seed may appear once"]),
    (["--figure", "2", "--seeds=-2"], ["seeds must be non-negative integers, got '-2'"]),
    (["--figure", "2", "--seeds", "0,x"], ["malformed seeds '0,x'", "comma-separated integers"]),
    (["--figure", "2", "--max-concurrent", "0"], ["--max-concurrent must be an integer >= 1, got 0"]),
    (["--figure", "2", "--max-concurrent", "1.5"], ["--max-concurrent: expected an integer, got '1.5'"]),
    (["--figure", "2", "--cpus", "-1"], ["--cpus must be an integer >= 1, got -1"]),
    (["--figure", "2", "--tracking-uri", "ftp://x"], ["unsupported --tracking-uri 'ftp://x'", "valid forms"]),
    (["--figure", "2", "--tracking-uri", f"http://127.0.0.1:{PORT_HTTP}"],
     [f"tracking URI 'http://127.0.0.1:{PORT_HTTP}' is unreachable", "sqlite:///path/mlflow.db or http://host:port"]),
    (["--figure", "2", "--address", f"127.0.0.1:{PORT_RAY}", "--shared-storage"],  # past the cluster refusal
     [f"cannot reach Ray at --address '127.0.0.1:{PORT_RAY}'", "valid forms: <host>:<port>"]),
    (["--figure", "2", "--address", "nowhere", "--shared-storage"], ["malformed --address 'nowhere'", "valid forms"]),
    (["--figure", "2", "--experiments-dir", "/nonexistent/d2rl"], ["'/nonexistent/d2rl' is not a folder"]),
]
BAD_FILE = [  # (id, change to a valid tiny file, what the message must contain)
    ("unknown top-level key", lambda d: d.update(colour="red"),
     ["unknown key(s) ['colour']", "valid keys: name, kind"]),
    ("unknown profile key", lambda d: _prof(d).update(stepz=5), ["profiles.smoke", "['stepz']", "valid keys: steps"]),
    ("unknown variant key", lambda d: d["variants"][0].update(widht=3), ["['widht']", "valid keys: label, algo"]),
    ("depth 0", lambda d: d["variants"][1].update(policy_depth=0), ["policy_depth: must be >= 1, got 0"]),
    ("negative budget", lambda d: _prof(d).update(steps=-5), ["profiles.smoke.steps: must be >= 1, got -5"]),
    ("non-integer budget", lambda d: _prof(d).update(eval_every=1.5),
     ["eval_every: expected an integer >= 1, got 1.5"]),
    ("budget as text", lambda d: _prof(d).update(steps="10k"), ["steps: expected an integer >= 1, got '10k'"]),
    ("duplicate seeds", lambda d: _prof(d).update(seeds=[0, 0]), ["duplicate seeds in [0, 0]"]),
    ("unknown profile in file", lambda d: d["profiles"].update(fast=dict(_prof(d))),
     ["['fast']", "valid keys: paper, quick, smoke"]),
    ("unknown arch", lambda d: d["variants"][1].update(policy_arch="densenet"),
     ["unknown policy arch 'densenet'", "valid choices: bronet, d2rl, mlp, resnet, simba"]),
    # one unbuilt algorithm leaves its trials out and runs the rest (named in the plan): with none built, refused
    ("unknown algo", lambda d: [v.update(algo="ppo") for v in d["variants"]], ["algorithm 'ppo' is not built yet",
                                                                     "built: sac, td3, ddpg, curl"]),
    ("unknown env", lambda d: d.update(envs=["gym:NoSuchEnv-v0"]), ["'NoSuchEnv-v0' is not registered"]),
    ("unknown hyperparameter", lambda d: _prof(d)["hp"].update(learning_rate=0.1),
     ["unknown hyperparameter(s) ['learning_rate']", "valid: batch_size"]),
]
BAD_TEXT = [  # (id, raw text appended or written, message)
    ("malformed YAML", "steps: [1, 2\n", ["not valid YAML"]),
    ("duplicate key", "kind: table\n", ["duplicate key 'kind'"]),
    ("python object tag", "notes: !!python/object/apply:os.system ['touch {marker}']\n", ["not valid YAML"]),
]


def _reproduce_in_process(argv: list[str], capfd, monkeypatch) -> tuple[int, str, float]:
    """`d2rl-sweep reproduce ...` in this process, with launching forbidden: returns (exit, stderr, seconds)."""
    def no_launch(*a, **k):
        raise AssertionError("bad input reached the launch")

    monkeypatch.setattr(command, "launch", no_launch)
    t0 = time.monotonic()
    try:
        rc = cli.main(["reproduce", *argv])
    except SystemExit as e:  # argparse's own errors
        rc = e.code
    return rc, capfd.readouterr().err, time.monotonic() - t0


def _assert_nothing_written(tmp_path: Path, before: set[Path]) -> None:
    now = {p for p in tmp_path.rglob("*")}
    assert now == before, f"bad input wrote {sorted(map(str, now - before))}"


GIVES_UP_S = 60
"""Bound on a refused command with an unreachable address: the probes give up after a few seconds, MLflow's own
client would retry a dead server for minutes; the margin is for a loaded machine (imports, not waiting)."""


@pytest.mark.parametrize("argv,message", BAD_CLI, ids=[" ".join(a) for a, _ in BAD_CLI])
def test_bad_cli_input_exits_2_and_launches_nothing(argv, message, tmp_path, monkeypatch, capfd):
    monkeypatch.chdir(tmp_path)
    before = set(tmp_path.rglob("*"))
    rc, err, dt = _reproduce_in_process([*argv, "--results-dir", str(tmp_path / "results")], capfd, monkeypatch)
    assert rc == 2, err
    for m in message:
        assert m in err, err
    assert dt < GIVES_UP_S, f"took {dt:.1f}s: unreachable addresses must fail in seconds, not retry for minutes"
    _assert_nothing_written(tmp_path, before)


def test_ray_address_that_answers_but_is_not_ray_exits_2(tmp_path, monkeypatch, capfd):
    """Something listens at --address but is no Ray head: a silent listener, then one that speaks HTTP/2 (as a
    proxy may): exit 2 within seconds, nothing written."""
    import threading

    monkeypatch.chdir(tmp_path)
    before = set(tmp_path.rglob("*"))
    base = ["--figure", "2", "--results-dir", str(tmp_path / "results"), "--shared-storage"]
    with socket.socket() as silent:
        silent.bind(("127.0.0.1", 0))
        silent.listen()
        addr = f"127.0.0.1:{silent.getsockname()[1]}"
        rc, err, dt = _reproduce_in_process([*base, "--address", addr], capfd, monkeypatch)
    assert rc == 2 and f"cannot reach Ray at --address {addr!r} (timed out" in err and dt < GIVES_UP_S, (err, dt)

    with socket.socket() as h2:
        h2.bind(("127.0.0.1", 0))
        h2.listen()
        addr = f"127.0.0.1:{h2.getsockname()[1]}"

        def serve():  # answer every connection with an empty HTTP/2 SETTINGS frame, then hang up
            with suppress(OSError):
                while True:
                    conn, _ = h2.accept()
                    with conn:
                        conn.recv(64)
                        conn.sendall(b"\x00\x00\x00\x04\x00\x00\x00\x00\x00")

        threading.Thread(target=serve, daemon=True).start()
        rc, err, dt = _reproduce_in_process([*base, "--address", addr], capfd, monkeypatch)
    assert rc == 2 and f"cannot reach Ray at --address {addr!r}" in err and "GCS" in err and dt < GIVES_UP_S, (err, dt)
    _assert_nothing_written(tmp_path, before)


# ---- 1. a failed probe never outlives its call, nor ends its caller -----------------------------------------------
PROBED = r"""
import os, socket, sys, threading, time
from d2rl.config import ConfigError
from d2rl.sweep.probes import check_ray_address

def children():
    out = []
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            stat = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(stat[1]) == os.getpid():
            out.append(int(pid))
    return out

def refused(address):
    try:
        check_ray_address(address, timeout=2.0)
    except ConfigError as e:
        return str(e)
    raise SystemExit(f"no ConfigError for {address}")

closed = socket.socket(); closed.bind(("127.0.0.1", 0)); port = closed.getsockname()[1]; closed.close()
print("closed port:", refused(f"127.0.0.1:{port}"), flush=True)
with socket.socket() as silent:
    silent.bind(("127.0.0.1", 0)); silent.listen()
    print("silent listener:", refused(f"127.0.0.1:{silent.getsockname()[1]}"), flush=True)
print("http/2 speaker:", refused(f"127.0.0.1:{sys.argv[2]}"), flush=True)
print("state:", "threads", threading.active_count(), "children", children(), flush=True)
time.sleep(float(sys.argv[1]))  # a leftover Ray client would end this process (auth check, 60 s reconnect)
print("alive", flush=True)
"""
SPEAKER = """
import socket
h2 = socket.socket()
h2.bind(("127.0.0.1", 0))
h2.listen()
print(h2.getsockname()[1], flush=True)
while True:  # an empty HTTP/2 SETTINGS frame to every connection, then hang up: HTTP/2, but not Ray
    conn, _ = h2.accept()
    with conn:
        conn.recv(64)
        conn.sendall(b"\\x00\\x00\\x00\\x04\\x00\\x00\\x00\\x00\\x00")
"""
LIVENESS_S = 120.0


@pytest.fixture(scope="module")
def probed_process():
    """A process that ran each kind of failed probe, then lives on for LIVENESS_S seconds: started once per module
    run, so its wait overlaps the tests in between."""
    d = Path(tempfile.mkdtemp(prefix="d2p", dir="/tmp"))
    log = d / "probed.log"
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    speaker = subprocess.Popen([sys.executable, "-c", SPEAKER], stdout=subprocess.PIPE, text=True,
                               start_new_session=True)  # keeps answering while the probed process lives on
    procs = [speaker]
    try:
        port = speaker.stdout.readline().strip()
        p = subprocess.Popen([sys.executable, "-c", PROBED, str(LIVENESS_S), port], cwd=REPO, env=env,
                             stdout=open(log, "w"), stderr=subprocess.STDOUT, start_new_session=True)
        procs.append(p)
        yield p, log, time.monotonic()
    finally:
        for q in procs:
            if q.poll() is None:
                os.killpg(q.pid, signal.SIGKILL)
            q.wait(timeout=30)
        shutil.rmtree(d, ignore_errors=True)


def test_failed_probes_leave_no_child_and_no_thread(probed_process):
    """Closed port, silent listener, HTTP/2 speaker that is not Ray: each refused naming why, and afterwards the
    caller has no child process (the GCS probe's child is reaped) and no thread but its own."""
    p, log, _ = probed_process
    line = wait_for(lambda: next((ln for ln in log.read_text().splitlines() if ln.startswith("state:")), None),
                    120, "the probes to finish", p, log)
    text = log.read_text()
    assert "closed port: cannot reach Ray" in text and "Connection refused" in text, text
    assert "silent listener: cannot reach Ray" in text and "timed out" in text, text
    h2 = next(ln for ln in text.splitlines() if ln.startswith("http/2 speaker:"))
    assert "cannot reach Ray" in h2 and ("not a Ray GCS" in h2 or "no answer from a Ray GCS" in h2), text
    assert line == "state: threads 1 children []", text


@pytest.mark.parametrize("case,change,message", BAD_FILE, ids=[c for c, _, _ in BAD_FILE])
def test_bad_experiment_file_exits_2_and_launches_nothing(case, change, message, tmp_path, monkeypatch, capfd):
    monkeypatch.chdir(tmp_path)
    exp = tmp_path / "exp"
    write_artifact(exp, "figure90", **GOOD)
    _mutate_file(exp / "figure90.yaml", change)
    before = set(tmp_path.rglob("*"))
    rc, err, _ = _reproduce_in_process(["--figure", "90", "--profile", "smoke", "--experiments-dir", str(exp),
                                        "--results-dir", str(tmp_path / "results")], capfd, monkeypatch)
    assert rc == 2, err
    for m in message:
        assert m in err, err
    _assert_nothing_written(tmp_path, before)


@pytest.mark.parametrize("case,text,message", BAD_TEXT, ids=[c for c, _, _ in BAD_TEXT])
def test_malformed_experiment_file_exits_2_and_runs_no_code(case, text, message, tmp_path, monkeypatch, capfd):
    monkeypatch.chdir(tmp_path)
    exp = tmp_path / "exp"
    write_artifact(exp, "figure90", **GOOD)
    marker = tmp_path / "pwned"
    path = exp / "figure90.yaml"
    path.write_text(path.read_text() + text.format(marker=marker))
    before = set(tmp_path.rglob("*"))
    rc, err, _ = _reproduce_in_process(["--figure", "90", "--experiments-dir", str(exp),
                                        "--results-dir", str(tmp_path / "results")], capfd, monkeypatch)
    assert rc == 2, err
    for m in message:
        assert m in err, err
    assert str(path) in err  # names the file
    assert not marker.exists(), "a YAML tag ran code"
    _assert_nothing_written(tmp_path, before)


# ---- 8. unwritable or full store / results folder, before launch -------------------------------------------
def _can_mount() -> bool:
    if os.geteuid() != 0 or shutil.which("mount") is None:
        return False
    d = tempfile.mkdtemp(prefix="d2fm")
    try:
        ok = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", d], capture_output=True).returncode == 0
        if ok:
            subprocess.run(["umount", d], check=True)
        return ok
    finally:
        os.rmdir(d)


CAN_MOUNT = _can_mount()
needs_mount = pytest.mark.skipif(not CAN_MOUNT, reason="needs root and `mount -t tmpfs` for a real full disk")


class Tmpfs:
    """A small tmpfs mounted at `path`; `fill()` writes until the kernel says ENOSPC."""

    def __init__(self, path: Path, size: str) -> None:
        path.mkdir(parents=True, exist_ok=True)
        subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)], check=True)
        self.path = path
        self.filler = path / ".filler"

    def fill(self) -> None:
        with open(self.filler, "ab") as f:
            with suppress(OSError):
                while True:
                    f.write(b"\0" * 65536)
                    f.flush()
            with suppress(OSError):
                os.fsync(f.fileno())
        with pytest.raises(OSError):  # really full
            with open(self.path / ".probe", "wb") as f:
                f.write(b"x" * 4096)
                f.flush()
        (self.path / ".probe").unlink(missing_ok=True)

    def free(self) -> None:
        self.filler.unlink(missing_ok=True)
        (self.path / ".probe").unlink(missing_ok=True)

    def umount(self) -> None:
        subprocess.run(["umount", "-l", str(self.path)], check=False)


@pytest.fixture
def tmpfs(tmp_path):
    mounts = []

    def make(path: Path, size: str = "8m") -> Tmpfs:
        m = Tmpfs(path, size)
        mounts.append(m)
        return m

    yield make
    for m in mounts:
        m.umount()


def _immutable(path: Path) -> bool:
    """Make `path` unwritable even for root (chattr +i); False where the filesystem or user cannot."""
    if os.geteuid() != 0:
        path.chmod(0o555)
        return True
    return shutil.which("chattr") is not None and subprocess.run(["chattr", "+i", str(path)],
                                                                 capture_output=True).returncode == 0


def _mutable(path: Path) -> None:
    if os.geteuid() == 0:
        subprocess.run(["chattr", "-i", str(path)], capture_output=True)
    else:
        path.chmod(0o755)


def test_unwritable_store_and_results_exit_2_before_launch(tmp_path, monkeypatch, capfd):
    """A store or results folder that cannot be written: exit 2 naming it, before Ray starts or a run exists."""
    monkeypatch.chdir(tmp_path)
    exp = tmp_path / "exp"
    write_artifact(exp, "figure90", **GOOD)
    base = ["--figure", "90", "--profile", "smoke", "--experiments-dir", str(exp)]
    (tmp_path / "a_file").write_text("not a folder")

    # results folder below a regular file (an unwritable path whatever the user's rights)
    rc, err, _ = _reproduce_in_process([*base, "--results-dir", str(tmp_path / "a_file" / "results")], capfd,
                                       monkeypatch)
    assert rc == 2 and "is not writable (Not a directory)" in err, err
    # a tracking store below a regular file
    uri = f"sqlite:///{tmp_path / 'a_file' / 'mlflow.db'}"
    rc, err, _ = _reproduce_in_process([*base, "--results-dir", str(tmp_path / "r1"), "--tracking-uri", uri], capfd,
                                       monkeypatch)
    assert rc == 2 and f"tracking URI {uri!r}: its folder" in err and "not writable" in err, err
    assert not (tmp_path / "r1").exists()

    ro = tmp_path / "readonly"
    ro.mkdir()
    ok_uri = f"sqlite:///{tmp_path / 'ok' / 'mlflow.db'}"
    (tmp_path / "ok").mkdir()
    if not _immutable(ro):
        pytest.skip("cannot make a folder unwritable here (root without chattr +i)")
    try:
        before = set(tmp_path.rglob("*"))
        uri = f"sqlite:///{ro / 'mlflow.db'}"
        rc, err, _ = _reproduce_in_process([*base, "--results-dir", str(tmp_path / "r2"), "--tracking-uri", uri],
                                           capfd, monkeypatch)
        assert rc == 2 and "not writable" in err and str(ro) in err, err
        rc, err, _ = _reproduce_in_process([*base, "--results-dir", str(ro / "results"), "--tracking-uri", ok_uri],
                                           capfd, monkeypatch)
        assert rc == 2 and "--results-dir" in err and "not writable (" in err, err
        _assert_nothing_written(tmp_path, before)
    finally:
        _mutable(ro)

    # an existing store whose database file cannot be written (its folder can)
    from d2rl.tracking import prepare_store

    db = tmp_path / "ok" / "mlflow.db"
    prepare_store(ok_uri, "d2rl")
    if not _immutable(db):
        pytest.skip("cannot make a file unwritable here")
    try:
        rc, err, _ = _reproduce_in_process([*base, "--results-dir", str(tmp_path / "r3"), "--tracking-uri", ok_uri],
                                           capfd, monkeypatch)
        assert rc == 2 and f"tracking URI {ok_uri!r} is not writable" in err, err
        assert not (tmp_path / "r3").exists()
    finally:
        _mutable(db)


@needs_mount
def test_full_disk_before_launch_exits_2(tmp_path, tmpfs, monkeypatch, capfd):
    """A tracking store or results folder on a full filesystem (a real tmpfs filled to ENOSPC): exit 2."""
    monkeypatch.chdir(tmp_path)
    exp = tmp_path / "exp"
    write_artifact(exp, "figure90", **GOOD)
    full = tmpfs(tmp_path / "full", "1m")
    full.fill()
    base = ["--figure", "90", "--profile", "smoke", "--experiments-dir", str(exp)]
    uri = f"sqlite:///{full.path / 'mlflow.db'}"
    rc, err, _ = _reproduce_in_process([*base, "--results-dir", str(tmp_path / "r"), "--tracking-uri", uri], capfd,
                                       monkeypatch)
    assert rc == 2 and "No space left on device" in err and uri in err, err
    ok_uri = f"sqlite:///{tmp_path / 'ok' / 'mlflow.db'}"
    rc, err, _ = _reproduce_in_process([*base, "--results-dir", str(full.path / "results"), "--tracking-uri", ok_uri],
                                       capfd, monkeypatch)
    assert rc == 2 and "--results-dir" in err and "No space left on device" in err, err
    assert sorted(p.name for p in full.path.iterdir()) == [".filler"]
    assert not (tmp_path / "r").exists()


# ---- 7. files we read run no code; what we start listens on 127.0.0.1 -------------------------------------
def test_checkpoint_with_code_is_refused_and_runs_nothing(tmp_path):
    """A checkpoint whose pickle would run a command: loading it (as a resume does) refuses, nothing runs."""
    import torch

    from d2rl.tracking import MemorySink
    from d2rl.train import train

    marker = tmp_path / "pwned"

    class Evil:
        def __reduce__(self):
            return (os.system, (f"touch {marker}",))

    cfg = RunConfig(env="gym:Pendulum-v1", policy_width=8, q_width=8, steps=100, eval_every=100, eval_episodes=1,
                    hp=(("batch_size", 16), ("start_steps", 50)))
    ck = tmp_path / "ck"
    ck.mkdir()
    torch.save({"step": 50, "config_hash": identity.trial_hash(cfg), "agent": Evil()}, ck / "checkpoint.pt")
    with pytest.raises(Exception, match="Weights only load failed|Unsupported global"):
        train(cfg, MemorySink(), ckpt_dir=ck, progress=False)
    assert not marker.exists()


def test_no_code_loading_in_the_sources():
    """Static guard: no eval/exec, no pickle loads, torch.load only with weights_only=True, YAML only safely."""
    bad = []
    for path in [*REPO.glob("d2rl/**/*.py"), *REPO.glob("analysis/**/*.py")]:
        for i, line in enumerate(path.read_text().splitlines(), 1):
            code = line.split("#", 1)[0]
            if re.search(r"(?<![\w.])(eval|exec)\(|pickle\.loads?\(|cloudpickle\.loads?\(|yaml\.unsafe_load|"
                         r"yaml\.full_load|Loader=yaml\.(Unsafe|Full)?Loader\b", code):
                bad.append(f"{path.relative_to(REPO)}:{i}: {line.strip()}")
            if "torch.load(" in code and "weights_only=True" not in code:
                bad.append(f"{path.relative_to(REPO)}:{i}: {line.strip()}")
            if re.search(r"yaml\.load\(", code) and not re.search(r"Loader=(_?StrictLoader|yaml\.SafeLoader)\b", code):
                bad.append(f"{path.relative_to(REPO)}:{i}: {line.strip()}")
    assert not bad, "\n".join(bad)
    assert issubclass(E.StrictLoader, yaml.SafeLoader)


# ---- 3. concurrent writers on one SQLite store ----------------------------------------------------------
WRITER = r"""
import sys, time
from pathlib import Path
from d2rl.config import RunConfig
from d2rl.tracking import MLflowSink
uri, seed, go, flushes = sys.argv[1], int(sys.argv[2]), Path(sys.argv[3]), int(sys.argv[4])
cfg = RunConfig(seeds=(seed, seed + 100), steps=10)
sink = MLflowSink(uri, "stress")
sink.experiment_id()
(go.parent / f"ready-{seed}").touch()
while not go.exists():
    time.sleep(0.01)
ids = sink.open(cfg, {"artifact": "stress"}, {"p": 1})
for step in range(1, flushes + 1):
    for k in range(2):
        sink.log(k, {f"m{i}": step * 1000.0 + i + k for i in range(8)}, step)
    sink.flush()
for k in range(2):
    sink.close(k)
import d2rl.tracking
print("ok", *ids, "lock_waits", d2rl.tracking.LOCK_WAITS)
"""


@pytest.mark.slow
def test_concurrent_writers_lose_no_point_on_sqlite(tmp_path, scope):
    """5 processes (10 runs) write to one SQLite store at the same moment: no lock error, every point stored."""
    from mlflow.tracking import MlflowClient

    from d2rl.tracking import prepare_store

    uri = f"sqlite:///{tmp_path / 'store' / 'mlflow.db'}"
    prepare_store(uri, "stress")  # what reproduce does from its driver before trials start
    script = tmp_path / "writer.py"
    script.write_text(WRITER)
    go, n, flushes = tmp_path / "go", 5, 25
    procs = [scope.spawn([sys.executable, str(script), uri, str(i), str(go), str(flushes)], tmp_path / f"w{i}.log",
                         tmp_path) for i in range(n)]
    wait_for(lambda: all((tmp_path / f"ready-{i}").exists() for i in range(n)), 240, "writers ready")
    go.touch()
    for i, p in enumerate(procs):
        assert p.wait(timeout=300) == 0, (tmp_path / f"w{i}.log").read_text()[-3000:]
    waits = sum(int(re.findall(r"lock_waits (\d+)", (tmp_path / f"w{i}.log").read_text())[-1]) for i in range(n))
    print(f"{n} writers: waited {waits} times for a locked database, no failure")
    client = MlflowClient(uri)
    runs = client.search_runs([client.get_experiment_by_name("stress").experiment_id])
    assert len(runs) == 2 * n and all(r.info.status == "FINISHED" for r in runs)
    for r in runs:
        k = 0 if int(r.data.tags["seed"]) < 100 else 1
        for i in range(8):
            pts = sorted((m.step, m.value) for m in client.get_metric_history(r.info.run_id, f"m{i}"))
            assert pts == [(s, s * 1000.0 + i + k) for s in range(1, flushes + 1)]


# ---- 1. + 3. kill the driver with 4 trials logging at once, re-run the same command ----------------------
@pytest.mark.slow
def test_kill_sweep_driver_then_rerun_gives_exactly_the_grid(tmp_path, scope):
    """SIGKILL `d2rl-sweep reproduce` (up to 4 trials at once on SQLite) once the store holds a FINISHED run and a
    RUNNING one; the same command again: one FINISHED run per grid point, earlier FINISHED runs untouched, the trial
    that had a checkpoint continues its runs, the one that had none gets fresh runs (the stale ones deleted)."""
    from mlflow.tracking import MlflowClient

    exp, results = tmp_path / "exp", tmp_path / "results"
    short, long_env = "gym:InvertedPendulum-v5", "gym:Pendulum-v1"
    write_artifact(exp, "figure91", [short, long_env], [("MLP-1", "sac", "mlp", 1), ("D2RL-2", "sac", "d2rl", 2)],
                   steps=450, eval_every=150, seeds=[0], env_steps={short: 300})
    trials = E.load("figure91", exp).trials("smoke")
    assert [t.env for t in trials] == [short] * 2 + [long_env] * 2  # all 4 at once: the short ones finish first
    grid = grid_hashes(exp, "figure91")
    db = results / "mlflow.db"
    cmd = reproduce_cmd("91", exp, results, "--max-concurrent", "4", "--cpus", "4")

    log1 = tmp_path / "first.log"
    p = scope.spawn(cmd, log1, tmp_path / "cwd")
    most = [0]  # most runs RUNNING (logging) at one moment

    def finished_and_running(timeout: float = 30) -> bool:
        rs = [st for _, st, stage, _ in db_runs(db, timeout) if stage == "active"]
        most[0] = max(most[0], rs.count("RUNNING"))
        return "FINISHED" in rs and "RUNNING" in rs

    while True:  # the state the kill needs, held still (SIGSTOP) while it is checked: no moment in time
        wait_for(finished_and_running, 900, "a FINISHED run and a RUNNING one", p, log1, every=0.1)
        frozen = scope.freeze()
        if finished_and_running(timeout=5):
            break
        scope.thaw(frozen)
    scope.kill_group(p)
    orphans = scope.kill_leftovers()  # Ray workers live in their own process groups
    at_kill = [r for r in db_runs(db, writable=True) if r[2] == "active"]
    ckpt_at_kill = {identity.member_hash(t.cfg, 0): trial_ckpt(results, t.cfg).exists() for t in trials}
    finished = {h: rid for rid, st, _, h in at_kill if st == "FINISHED"}
    running = {h: rid for rid, st, _, h in at_kill if st == "RUNNING"}
    assert finished and running, at_kill
    assert set(finished) | set(running) <= set(grid), at_kill
    print(f"at kill: {len(finished)} FINISHED, {len(running)} RUNNING "
          f"({sum(ckpt_at_kill[h] for h in running)} with a checkpoint); at most {most[0]} RUNNING at once; "
          f"orphans killed: {len(orphans)}")

    client = MlflowClient(f"sqlite:///{db}")
    before = {rid: (client.get_run(rid).info.end_time, histories(client, rid)) for rid in finished.values()}

    log2 = tmp_path / "second.log"
    t0 = time.monotonic()
    p2 = scope.spawn(cmd, log2, tmp_path / "cwd")
    assert p2.wait(timeout=600) == 0, log2.read_text()[-4000:]
    print(f"re-run took {time.monotonic() - t0:.0f}s")
    out = log2.read_text()
    assert f"MLflow: {len(finished)} finished" in out and "still RUNNING from an earlier sweep" in out, out
    assert f"finished: {len(grid) - len(finished)}/{len(grid) - len(finished)} runs" in out, out

    exp_id = client.get_experiment_by_name("d2rl").experiment_id
    active = client.search_runs([exp_id])
    by_hash = {}
    for r in active:
        by_hash.setdefault(r.data.tags["config_hash"], []).append(r)
    assert sorted(by_hash) == sorted(grid) and all(len(v) == 1 for v in by_hash.values()), by_hash
    assert all(r.info.status == "FINISHED" for r in active)
    for h, (r,) in by_hash.items():
        t = next(t for t in trials if identity.member_hash(t.cfg, 0) == h)
        check_complete(histories(client, r.info.run_id), t.cfg.steps, t.cfg.eval_every)
        if h in finished:  # untouched: same id, same end, same points (values and timestamps)
            assert r.info.run_id == finished[h]
            assert (r.info.end_time, histories(client, r.info.run_id)) == before[r.info.run_id]
        elif h in running and ckpt_at_kill[h]:  # resumed from its checkpoint: the same run continues
            assert r.info.run_id == running[h] and r.data.tags.get("resumed") == "true"
        elif h in running:  # died before its first checkpoint: replaced, the stale run deleted
            assert r.info.run_id != running[h]
            old = client.get_run(running[h])
            assert old.info.lifecycle_stage == "deleted" and "stale" in old.data.tags["retired"]
    assert not (tmp_path / "cwd" / "mlruns").exists()


# ---- 2. kill one trial's worker: it resumes from its checkpoint, same runs, no gap, no restart ---------------
@pytest.mark.slow
def test_killed_trial_resumes_from_its_checkpoint(tmp_path, scope):
    import torch
    from mlflow.tracking import MlflowClient

    exp, results = tmp_path / "exp", tmp_path / "results"
    write_artifact(exp, "figure92", ["gym:Pendulum-v1"], [("MLP-2", "sac", "mlp", 2)], steps=600, eval_every=150,
                   seeds=[0, 1])
    (trial,) = E.load("figure92", exp).trials("smoke")
    ck = trial_ckpt(results, trial.cfg)
    log = tmp_path / "sweep.log"
    p = scope.spawn(reproduce_cmd("92", exp, results), log, tmp_path / "cwd")

    def ckpt_step():
        with suppress(Exception):  # absent, or being replaced this instant
            return int(torch.load(ck, map_location="cpu", weights_only=True)["step"])
        return 0

    def mid_run():
        s = ckpt_step()
        return s if 300 <= s < trial.cfg.steps else 0

    wait_for(mid_run, 900, "a checkpoint at >= 300 steps, before the last", p, log)
    workers = {pid: c for pid, c in scope.mine().items() if c.startswith("ray::ImplicitFunc")}
    sockets = listening_sockets(scope.mine())
    assert len(workers) == 1, scope.mine()
    (pid,) = workers
    os.kill(pid, signal.SIGSTOP)  # held still: the checkpoint read next is the one it resumes from
    step = ckpt_step()
    os.kill(pid, signal.SIGKILL)
    client = MlflowClient(f"sqlite:///{results / 'mlflow.db'}")
    exp_id = client.get_experiment_by_name("d2rl").experiment_id
    ids_at_kill = sorted(r.info.run_id for r in client.search_runs([exp_id]))
    assert step < trial.cfg.steps, "the trial finished before it could be killed"
    hist_at_kill = {rid: histories(client, rid) for rid in ids_at_kill}

    assert p.wait(timeout=600) == 0, log.read_text()[-4000:]
    runs = client.search_runs([exp_id])
    assert sorted(r.info.run_id for r in runs) == ids_at_kill and len(runs) == 2
    state = torch.load(ck, map_location="cpu", weights_only=True)
    assert state["step"] == trial.cfg.steps and state["resets"] >= 1 and sorted(state["run_ids"]) == ids_at_kill
    for r in runs:
        assert r.info.status == "FINISHED" and r.data.tags.get("resumed") == "true"
        hist = histories(client, r.info.run_id)
        check_complete(hist, trial.cfg.steps, trial.cfg.eval_every)
        for k, pts in hist_at_kill[r.info.run_id].items():  # points written before the kill stay as they were
            assert hist[k][: len(pts)] == pts, k
    # 7. everything the sweep started listens on the loopback interface only
    assert sockets and all(is_loopback(a) for _, a in sockets), sockets


# ---- 4. + 6. numerical fault, against a real `mlflow server` on 127.0.0.1 ------------------------------------
@pytest.mark.slow
def test_nan_fault_against_a_tracking_server(tmp_path, scope):
    """`mlflow server` (SQLite backend) on 127.0.0.1; a smoke sweep with one healthy cell (2 seeds) and one whose
    learning rate blows up: the faulty run is FAILED with the reason tag, the others FINISHED with every metric,
    `reproduce` lists the failed run and exits 1; the test stops the server it started."""
    from mlflow.tracking import MlflowClient

    port = free_port()
    uri = f"http://127.0.0.1:{port}"
    srv_log = tmp_path / "server.log"
    server = scope.spawn([MLFLOW_BIN, "server", "--host", "127.0.0.1", "--port", str(port), "--workers", "1",
                          "--backend-store-uri", f"sqlite:///{tmp_path / 'srv' / 'mlflow.db'}",
                          "--artifacts-destination", str(tmp_path / "srv" / "artifacts")], srv_log, tmp_path / "srv")

    def healthy():
        with suppress(OSError):
            import urllib.request

            return urllib.request.urlopen(f"{uri}/health", timeout=2).status == 200
        return False

    wait_for(healthy, 180, "mlflow server /health", server, srv_log, every=0.5)

    exp, results = tmp_path / "exp", tmp_path / "results"
    write_artifact(exp, "figure93", ["gym:Pendulum-v1"], [("SAC", "sac", "mlp", 2), ("TD3", "td3", "mlp", 2)],
                   steps=300, eval_every=150, seeds=[0, 1], hp={"td3": {"lr_q": 1.0e30, "lr_policy": 1.0e30}})
    trials = {t.variant.label: t for t in E.load("figure93", exp).trials("smoke")}
    log = tmp_path / "sweep.log"
    p = scope.spawn(reproduce_cmd("93", exp, results, "--tracking-uri", uri, "--max-concurrent", "2", "--cpus", "2"),
                    log, tmp_path / "cwd")
    rc = p.wait(timeout=600)
    out = log.read_text()
    assert rc == 1, out[-4000:]

    client = MlflowClient(uri)
    runs = client.search_runs([client.get_experiment_by_name("d2rl").experiment_id])
    by = {(r.data.tags["variant"], r.data.tags["seed"]): r for r in runs}
    assert sorted(by) == [("SAC", "0"), ("SAC", "1"), ("TD3", "0"), ("TD3", "1")]
    for seed in ("0", "1"):
        ok, bad = by["SAC", seed], by["TD3", seed]
        assert ok.info.status == "FINISHED"
        check_complete(histories(client, ok.info.run_id), trials["SAC"].cfg.steps, trials["SAC"].cfg.eval_every)
        assert {a.path for a in client.list_artifacts(ok.info.run_id)} == {"weights.safetensors", "config.json"}
        assert bad.info.status == "FAILED" and "non-finite" in bad.data.tags["failure_reason"], bad.data.tags
        assert f"FAILED run {bad.info.run_name} ({bad.info.run_id}): " in out, out
    assert "finished: 2/4 runs" in out, out
    assert not (results / "mlflow.db").exists()  # everything went to the server

    scope.kill_group(server)
    scope.kill_leftovers()
    assert not healthy() and not scope.mine()


# ---- 8. the store's disk fills mid-run: a clear error now, the run resumed by the next reproduce -------------
@needs_mount
@pytest.mark.veryslow  # long; the checkpoint disk-full test stays in the default run
def test_store_disk_full_mid_run_then_resumed(tmp_path, scope, tmpfs):
    """The SQLite store's filesystem fills after the first checkpoint: the sweep ends with the error named and
    exit 1; the run the store could not even mark FAILED is RUNNING, and the next `reproduce` (space freed)
    says so and resumes it from its checkpoint into the same run: complete curve, no duplicate."""
    import torch
    from mlflow.tracking import MlflowClient

    exp, results = tmp_path / "exp", tmp_path / "results"
    write_artifact(exp, "figure94", ["gym:Pendulum-v1"], [("MLP-2", "sac", "mlp", 2)], steps=450, eval_every=150,
                   seeds=[0])
    (trial,) = E.load("figure94", exp).trials("smoke")
    store = tmpfs(tmp_path / "store", "64m")
    uri = f"sqlite:///{store.path / 'mlflow.db'}"
    ck = trial_ckpt(results, trial.cfg, uri)
    cmd = reproduce_cmd("94", exp, results, "--tracking-uri", uri)
    log = tmp_path / "first.log"
    p = scope.spawn(cmd, log, tmp_path / "cwd")
    wait_for(ck.exists, 900, "the first checkpoint", p, log)
    frozen = scope.freeze()  # no step is taken while the disk fills
    store.fill()
    scope.thaw(frozen)
    rc = p.wait(timeout=600)
    out = log.read_text()
    assert rc == 1 and re.search("disk is full|disk I/O error", out), out[-4000:]
    assert "1 run(s) left RUNNING (their trial died or could not write to MLflow)" in out, out
    assert int(torch.load(ck, map_location="cpu", weights_only=True)["step"]) < trial.cfg.steps

    store.free()
    client = MlflowClient(uri)
    exp_id = client.get_experiment_by_name("d2rl").experiment_id
    (r0,) = client.search_runs([exp_id])
    assert r0.info.status == "RUNNING"  # the store refused even the FAILED mark
    log2 = tmp_path / "second.log"
    p2 = scope.spawn(cmd, log2, tmp_path / "cwd")
    assert p2.wait(timeout=600) == 0, log2.read_text()[-4000:]
    assert "1 run(s) still RUNNING from an earlier sweep that died" in log2.read_text()
    (r,) = client.search_runs([exp_id])
    assert r.info.run_id == r0.info.run_id and r.info.status == "FINISHED" and r.data.tags["resumed"] == "true"
    check_complete(histories(client, r.info.run_id), trial.cfg.steps, trial.cfg.eval_every)


@needs_mount
@pytest.mark.slow
def test_checkpoint_disk_full_ends_runs_killed_with_the_reason(tmp_path, scope, tmpfs):
    """Checkpoints on a full filesystem: a crash, not a divergence. The trial's runs end KILLED with the OSError as
    `crash_reason` (none FAILED, none left RUNNING), `reproduce` lists them and exits 1."""
    from mlflow.tracking import MlflowClient

    exp, results = tmp_path / "exp", tmp_path / "results"
    write_artifact(exp, "figure95", ["gym:Pendulum-v1"], [("MLP-2", "sac", "mlp", 2)], steps=300, eval_every=150,
                   seeds=[0, 1])
    tmpfs(results / "checkpoints", "1m").fill()
    log = tmp_path / "sweep.log"
    p = scope.spawn(reproduce_cmd("95", exp, results), log, tmp_path / "cwd")
    rc = p.wait(timeout=600)
    out = log.read_text()
    assert rc == 1, out[-4000:]
    client = MlflowClient(f"sqlite:///{results / 'mlflow.db'}")
    runs = client.search_runs([client.get_experiment_by_name("d2rl").experiment_id])
    assert len(runs) == 2
    for r in runs:
        assert r.info.status == "KILLED" and "failure_reason" not in r.data.tags, r.data.tags
        assert f"CRASHED run {r.info.run_name} ({r.info.run_id}): " in out, out
    assert "No space left on device" in runs[0].data.tags["crash_reason"]


# ---- a crash in training is not a divergence: KILLED, resumed by the next sweep ---------------------------------
CRASH_HOOK = r"""
# Loaded by every Python process of the test (PYTHONPATH): once d2rl.train is imported, its evaluation raises
# at the first evaluation at or past $D2RL_CRASH_STEP while the file $D2RL_CRASH_FILE exists, removing it.
import importlib.abc, importlib.machinery, os, sys


def _patch(module):
    orig = module.evaluate_members

    def evaluate_or_crash(m, p):
        flag = os.environ.get("D2RL_CRASH_FILE")
        if flag and os.path.exists(flag) and p.step >= int(os.environ["D2RL_CRASH_STEP"]):
            os.unlink(flag)
            raise RuntimeError(f"injected crash at step {p.step}")
        return orig(m, p)

    module.evaluate_members = evaluate_or_crash


class _Hook(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path, target=None):
        if name != "d2rl.train":
            return None
        sys.meta_path.remove(self)
        spec = importlib.machinery.PathFinder.find_spec(name, path)
        run = spec.loader.exec_module
        spec.loader.exec_module = lambda module: (run(module), _patch(module))
        return spec


sys.meta_path.insert(0, _Hook())
"""


@pytest.mark.veryslow  # long; test_crash_status covers both paths through a real store in the default run
def test_a_crash_in_training_is_killed_not_failed_and_the_next_sweep_resumes_it(tmp_path, scope):
    """An exception in training (injected after the first checkpoint): the trial's runs end KILLED with
    `crash_reason`, never FAILED; `reproduce` names them and exits 1. The same command again resumes them from
    their checkpoint into the same runs, which finish with every evaluation once."""
    from mlflow.tracking import MlflowClient

    hook = tmp_path / "hook"
    hook.mkdir()
    (hook / "sitecustomize.py").write_text(CRASH_HOOK)
    flag = tmp_path / "crash-once"
    flag.touch()
    scope.env.update(PYTHONPATH=os.pathsep.join(filter(None, [str(hook), scope.env.get("PYTHONPATH")])),
                     D2RL_CRASH_FILE=str(flag), D2RL_CRASH_STEP="200")
    exp, results = tmp_path / "exp", tmp_path / "results"
    write_artifact(exp, "figure97", ["gym:Pendulum-v1"], [("MLP-2", "sac", "mlp", 2)], steps=300, eval_every=100,
                   seeds=[0, 1])
    (trial,) = E.load("figure97", exp).trials("smoke")
    log = tmp_path / "first.log"
    p = scope.spawn(reproduce_cmd("97", exp, results), log, tmp_path / "cwd")
    rc = p.wait(timeout=600)
    out = log.read_text()
    assert rc == 1 and not flag.exists(), out[-4000:]
    client = MlflowClient(f"sqlite:///{results / 'mlflow.db'}")
    exp_id = client.get_experiment_by_name("d2rl").experiment_id
    runs = client.search_runs([exp_id])
    assert len(runs) == 2
    for r in runs:
        assert r.info.status == "KILLED" and "failure_reason" not in r.data.tags, r.data.tags
        assert r.data.tags["crash_reason"] == "RuntimeError: injected crash at step 200"
        assert f"CRASHED run {r.info.run_name} ({r.info.run_id}): RuntimeError: injected crash" in out, out
    assert "FAILED run" not in out and "run the same command again to resume them" in out, out
    assert trial_ckpt(results, trial.cfg).exists()

    log2 = tmp_path / "second.log"
    p2 = scope.spawn(reproduce_cmd("97", exp, results), log2, tmp_path / "cwd")
    assert p2.wait(timeout=600) == 0, log2.read_text()[-4000:]
    assert "2 run(s) KILLED by a crash in an earlier sweep" in log2.read_text()
    again = client.search_runs([exp_id])
    assert sorted(r.info.run_id for r in again) == sorted(r.info.run_id for r in runs)
    for r in again:
        assert r.info.status == "FINISHED" and r.data.tags["resumed"] == "true", r.data.tags
        assert "crash_reason" not in r.data.tags and r.data.tags["crashed_before"].startswith("RuntimeError")
        check_complete(histories(client, r.info.run_id), trial.cfg.steps, trial.cfg.eval_every)


# ---- the stale-run bookkeeping itself (fast, one process) ------------------------------------------------------
def test_fresh_start_retires_unfinished_runs_and_never_touches_finished(tmp_uri):
    """A fresh start of a config deletes its earlier unfinished runs (tagged why); a FINISHED run stays as is;
    a resume restores its own run if it was retired and retires any other unfinished run of the config."""
    from d2rl.tracking import MLflowSink

    cfg = RunConfig(seeds=(0,), steps=10)
    h = identity.member_hash(cfg, 0)
    sink = MLflowSink(tmp_uri, "t")
    exp_id = sink.experiment_id()
    c = sink.client
    done = c.create_run(exp_id, tags={"config_hash": "other"}).info.run_id
    c.set_terminated(done, "FINISHED")
    stale = c.create_run(exp_id, tags={"config_hash": h}).info.run_id  # RUNNING, its process gone
    failed = c.create_run(exp_id, tags={"config_hash": h}).info.run_id
    c.set_terminated(failed, "FAILED")
    (new,) = sink.open(cfg, {}, {})
    active = {r.info.run_id for r in c.search_runs([exp_id])}
    assert active == {done, new}
    assert c.get_run(stale).info.status == "KILLED" and "stale" in c.get_run(stale).data.tags["retired"]
    assert c.get_run(failed).info.lifecycle_stage == "deleted"
    # resume a retired run (say a differently packed attempt replaced it): it comes back, the other goes
    c.delete_run(new)
    other = c.create_run(exp_id, tags={"config_hash": h}).info.run_id
    MLflowSink(tmp_uri, "t").open(cfg, {}, {}, run_ids=[new])
    assert {r.info.run_id for r in c.search_runs([exp_id])} == {done, new}
    assert c.get_run(other).info.lifecycle_stage == "deleted"


def test_dry_run_of_a_custom_experiments_dir(tmp_path, capfd):
    exp = tmp_path / "exp"
    write_artifact(exp, "figure90", **GOOD)
    out = io.StringIO()
    p = argparse.ArgumentParser()
    sweep.add_arguments(p)
    args = p.parse_args(["--figure", "90", "--profile", "smoke", "--experiments-dir", str(exp), "--dry-run",
                         "--results-dir", str(tmp_path / "results")])
    assert sweep.reproduce(args, out=out) == 0
    assert "figure90 [smoke]: fault test grid" in out.getvalue() and "to run: 2 trials, 2 runs" in out.getvalue()
    assert not (tmp_path / "results").exists()


# ---- checkpoints belong to a store -------------------------------------------------------------------------------
@pytest.mark.veryslow  # long: run with -m veryslow
def test_a_fresh_store_finishes_every_run_whatever_checkpoints_the_results_folder_holds(tmp_path, scope):
    """A smoke sweep into store A, then the same command into a fresh store B whose checkpoint folder holds copies
    of A's checkpoints (naming A's runs, as every trial met them before checkpoints were keyed by store): B
    sets them aside (kept, named), finishes every run, and A keeps its runs and checkpoints."""
    from mlflow.tracking import MlflowClient

    exp, results = tmp_path / "exp", tmp_path / "results"
    write_artifact(exp, "figure96", ["gym:Pendulum-v1"], [("MLP-1", "sac", "mlp", 1), ("MLP-2", "sac", "mlp", 2)],
                   steps=100, eval_every=50, seeds=[0])
    trials = E.load("figure96", exp).trials("smoke")
    grid = grid_hashes(exp, "figure96")
    uri_a, uri_b = (f"sqlite:///{tmp_path / name / 'mlflow.db'}" for name in ("a", "b"))
    log_a, log_b = tmp_path / "a.log", tmp_path / "b.log"
    p = scope.spawn(reproduce_cmd("96", exp, results, "--tracking-uri", uri_a), log_a, tmp_path / "cwd")
    assert p.wait(timeout=600) == 0, log_a.read_text()[-4000:]
    assert all(trial_ckpt(results, t.cfg, uri_a).exists() for t in trials)

    root_a, root_b = (checkpoints.store_root(results, u, "d2rl") for u in (uri_a, uri_b))
    shutil.copytree(root_a, root_b)
    p = scope.spawn(reproduce_cmd("96", exp, results, "--tracking-uri", uri_b), log_b, tmp_path / "cwd")
    assert p.wait(timeout=600) == 0, log_b.read_text()[-4000:]
    out = log_b.read_text()
    assert f"finished: {len(grid)}/{len(grid)} runs" in out, out
    assert out.count("that the store does not hold: set aside as") == len(trials), out
    assert len(list(root_b.glob("*.orphaned-*"))) == len(trials)
    for uri in (uri_a, uri_b):
        client = MlflowClient(uri)
        runs = client.search_runs([client.get_experiment_by_name("d2rl").experiment_id])
        assert sorted(r.data.tags["config_hash"] for r in runs) == sorted(grid)
        assert all(r.info.status == "FINISHED" for r in runs)
    assert all(trial_ckpt(results, t.cfg, uri_a).exists() for t in trials)


# ---- last in the module: its wait overlaps every test above --------------------------------------------------
@pytest.mark.slow
def test_caller_still_alive_120s_after_failed_probes(probed_process):
    """The process that ran the failed probes above is alive LIVENESS_S seconds later and exits 0 by itself: no
    Ray client was left in it to end it (one left behind once ended the whole test run midway). Placed last."""
    p, log, t0 = probed_process
    rc = p.wait(timeout=LIVENESS_S + 300)
    assert rc == 0 and log.read_text().rstrip().endswith("alive"), (rc, log.read_text()[-3000:])
    assert time.monotonic() - t0 >= LIVENESS_S
