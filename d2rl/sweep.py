"""`d2rl-sweep reproduce`: train every run of a paper artifact through Ray Tune, skipping what is done.

    d2rl-sweep reproduce --table 1 --profile quick --dry-run   # the grid, runs, steps, CPU-hours
    d2rl-sweep reproduce --figure 6a --profile quick            # train (or finish) it
    d2rl-sweep reproduce --all --profile smoke                  # every buildable artifact

Order of work: parse and validate everything (bad input: exit 2, naming the bad value and the
choices; an artifact that cannot be built yet is refused before anything starts and its missing
pieces are listed) → look up MLflow for runs already FINISHED (tag `config_hash` =
`identity.member_hash(cfg, seed)`) → pack the unfinished seeds of each grid point into one trial → probe
what the launch needs (Ray `--address`, tracking store, results folder: unreachable or unwritable
is exit 2, in seconds, before anything is written) → create the store and experiment from the
driver → one Ray Tune trial per packed grid point (1 CPU each, at most `--max-concurrent` at once),
each calling `d2rl.train.train` with `ckpt_dir=results/checkpoints/<trial hash>` → a one-line
live view → the list of failed runs (exit 1 if any).

Faults: a trial whose worker dies (SIGKILL, OOM) is restarted up to TRIAL_RETRIES times and resumes
from its last checkpoint with the same MLflow runs; a killed driver is re-run with the same command,
which skips FINISHED runs (never touched), resumes checkpointed trials and replaces runs that died
before their first checkpoint (`d2rl.tracking.retire_unfinished`): the active runs are the grid.
A numerical fault or an exception in training ends only that trial: its runs are FAILED with a
`failure_reason` tag and the rest of the sweep goes on.
"""

from __future__ import annotations

import argparse
import math
import os
import shutil
import socket
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from d2rl import identity
from d2rl.config import ConfigError, RunConfig, parse_seeds
from d2rl.experiments import PROFILES, Artifact, Trial, load, names

EXIT_OK, EXIT_FAILED_RUNS, EXIT_USAGE = 0, 1, 2
TRIAL_RETRIES = 2
"""Restarts of a trial whose worker process died (each resumes from the trial's checkpoint). An exception in
training is not retried: `_run_unit` returns it, its runs are already FAILED with the reason."""
PROBE_TIMEOUT_S = 3.0
"""How long the pre-launch probes of --address and an http --tracking-uri wait for an answer."""


# ---- the cost model behind --dry-run's CPU-hours ----------------------------------------------------
# Measured on this project's machine (2 shared cores, torch 2.13 CPU, 1 thread per process, median of
# 30 updates on random batches, d2rl.agents as of 2026-12-13; the machine is noisy, expect 2x either
# way). SAC, batch 256, members K=1: mlp2 w64 3.7 ms; d2rl4 w64 6.9 ms; mlp2 w256 16 ms; d2rl4 w256
# 44 ms; K=2 packs cost 1.3-2.3x one member. TD3 (delayed actor) ~0.75x SAC. Fit: ms per update =
# UPDATE_OVERHEAD_MS + UPDATE_MS_PER_PARAM * trunk parameters (policy + all Q nets) * batch / 256 * K.
UPDATE_OVERHEAD_MS = 2.6
"""Per packed update, shared by its members (Python and op dispatch)."""
UPDATE_MS_PER_PARAM = 6.3e-5
"""Per trunk parameter, per member, per 256 samples."""
ALGO_FACTOR = {"sac": 1.0, "td3": 0.75, "ddpg": 0.6, "curl": 1.0, "ddpg_her": 0.6, "hiro": 1.5}
PIXEL_UPDATE_MS_PER_SAMPLE = 13.0
"""CURL's conv encoder on 84x84 crops (critic, actor, key encoder, contrastive loss), per sample per
member: measured 13-22 ms (K=1 batch 16: 218 ms; K=2 batch 32: 830 ms; K=1 batch 128 width 1024: 2.8 s)."""
TRAIN_COUNTS_AGENT_STEPS = False
"""False: d2rl.train counts environment steps after action repeat (one agent decision = R steps), so a
pixel run makes cfg.steps / R decisions and updates."""
STEP_MS = 1.0
"""Per member per environment step: policy forward, replay insert and sampling, loop bookkeeping."""
ENV_MS = {"gym": 0.15, "dmc": 0.1, "rwrl": 0.15, "fetch": 1.0, "antmaze": 0.4, "manip": 0.8, "robosuite": 2.0}
"""Simulator cost per step (environment.md: random-action steps per second here)."""
RENDER_MS = 6.0
"""One 100x100 DM Control render at 'fast' quality (about 170 fps)."""
EPISODE_STEPS = {"gym": 1000, "dmc": 1000, "rwrl": 1000, "fetch": 50, "antmaze": 700, "manip": 250, "robosuite": 500}
DIMS = {  # (observation, action) of the trunks' inputs; paper appendix table and environment.md
    "gym:Ant-v5": (105, 8), "gym:HalfCheetah-v5": (17, 6), "gym:Hopper-v5": (11, 3),
    "gym:Humanoid-v5": (348, 17), "gym:Walker2d-v5": (17, 6),
    "dmc:finger-spin": (9, 2), "dmc:cartpole-swingup": (5, 1), "dmc:reacher-easy": (6, 2),
    "dmc:cheetah-run": (17, 6), "dmc:walker-walk": (24, 6), "dmc:ball_in_cup-catch": (8, 2),
}
PIXEL_LATENT = 50
PIXEL_REPEAT = {"finger-spin": 2, "walker-walk": 2, "cartpole-swingup": 8}  # else 4 (paper CURL table)


def _trunk_params(arch: str, depth: int, width: int, d_in: int, d_out: int) -> int:
    dense = arch == "d2rl"
    hidden = (depth - 1) * (width + (d_in if dense else 0)) * width
    return d_in * width + hidden + width * d_out


def _dims(cfg: RunConfig) -> tuple[int, int]:
    obs, act = DIMS.get(cfg.env, (32, 6))
    if cfg.obs == "pixels":
        obs = PIXEL_LATENT
    return obs, act


def _hp(cfg: RunConfig, name: str, default: Any) -> Any:
    try:
        from d2rl.agents import hp_class

        return getattr(hp_class(cfg.algo).resolve(cfg.hp_dict), name)
    except Exception:  # noqa: BLE001 - an unbuilt algorithm: the file's value or a default
        return cfg.hp_dict.get(name, default)


def action_repeat(cfg: RunConfig) -> int:
    if cfg.action_repeat:
        return cfg.action_repeat
    if cfg.obs == "pixels":
        return PIXEL_REPEAT.get(cfg.env.split(":", 1)[-1], 4)
    return 1


def estimate(cfg: RunConfig) -> dict[str, float]:
    """Env steps, member-updates and CPU-seconds of one (packed) trial under the cost model above."""
    K = len(cfg.seeds)
    family = cfg.env.split(":", 1)[0]
    obs, act = _dims(cfg)
    batch = int(_hp(cfg, "batch_size", 256))
    start = int(_hp(cfg, "start_steps", 1000))
    per_step = float(_hp(cfg, "updates_per_step", 1))
    n_q = int(_hp(cfg, "n_q", 2))
    repeat = action_repeat(cfg)
    params = (_trunk_params(cfg.policy_arch, cfg.policy_depth, cfg.policy_width, obs, 2 * act)
              + n_q * _trunk_params(cfg.q_arch, cfg.q_depth, cfg.q_width, obs + act, 1))
    div = 1 if TRAIN_COUNTS_AGENT_STEPS else repeat
    updates = max(0, cfg.steps - start) / div * per_step  # per member
    upd_ms = ALGO_FACTOR.get(cfg.algo, 1.0) * (
        UPDATE_OVERHEAD_MS / K + UPDATE_MS_PER_PARAM * params * batch / 256
        + (PIXEL_UPDATE_MS_PER_SAMPLE * batch if cfg.obs == "pixels" else 0.0))
    env_ms = ENV_MS.get(family, 1.0) * repeat + (RENDER_MS if cfg.obs == "pixels" else 0.0)
    agent_steps = cfg.steps / div
    evals = cfg.steps // cfg.eval_every
    eval_steps = evals * cfg.eval_episodes * EPISODE_STEPS.get(family, 1000) / repeat
    ms = updates * upd_ms + (agent_steps + eval_steps) * (STEP_MS + env_ms)
    return {"env_steps": cfg.steps * K, "updates": updates * K, "cpu_s": ms * K / 1000.0}


# ---- the plan ------------------------------------------------------------------------------------
@dataclass
class Unit:
    """One Tune trial: a grid point with the seeds that still need training."""

    trial: Trial
    cfg: RunConfig
    est: dict[str, float]

    @property
    def tags(self) -> dict[str, str]:
        return self.trial.tags


@dataclass
class ArtifactPlan:
    artifact: Artifact
    trials: list[Trial]
    units: list[Unit] = field(default_factory=list)
    missing: list[str] = field(default_factory=list)
    """Why it cannot run yet ([] = it can); a refused artifact is shown by --dry-run, never launched."""
    finished: int = 0
    shared: int = 0
    """Runs that another selected artifact already plans (e.g. Table 3 and Figure 4)."""

    @property
    def runs(self) -> int:
        return sum(len(t.cfg.seeds) for t in self.trials)


@dataclass
class Plan:
    profile: str
    items: list[ArtifactPlan]
    tracking_uri: str
    experiment: str
    results: Path
    concurrency: int = 1
    store_checked: bool = False
    stale: list[str] = field(default_factory=list)
    """config_hash of planned runs that MLflow shows RUNNING: left by a killed sweep (resumed or replaced)."""

    @property
    def units(self) -> list[Unit]:
        """What would launch: the units of the artifacts that can run."""
        return [u for it in self.items if not it.missing for u in it.units]

    @property
    def refused(self) -> dict[str, list[str]]:
        return {it.artifact.name: it.missing for it in self.items if it.missing}


def _fmt_seeds(seeds) -> str:
    s = list(seeds)
    if len(s) > 2 and s == list(range(s[0], s[-1] + 1)):
        return f"{s[0]}-{s[-1]}"
    return ",".join(map(str, s))


def _fmt_time(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "?"
    seconds = int(round(seconds))
    h, rem = divmod(seconds, 3600)
    m, s = divmod(rem, 60)
    return f"{h}h{m:02d}m" if h else f"{m}m{s:02d}s" if m else f"{s}s"


def _select(args: argparse.Namespace) -> list[str]:
    available = names(getattr(args, "experiments_dir", None))
    if args.all:
        return available
    kind, value = ("table", args.table) if args.table is not None else ("figure", args.figure)
    value = str(value).strip().lower()
    name = f"{kind}{value}"
    if name not in available:
        choices = [n[len(kind):] for n in available if n.startswith(kind)]
        raise ConfigError(f"unknown --{kind} {value!r}; valid choices: {', '.join(choices)}")
    return [name]


def default_tracking_uri(results: Path) -> str:
    return os.environ.get("MLFLOW_TRACKING_URI") or f"sqlite:///{(results / 'mlflow.db').resolve()}"


def _check_uri_form(uri: str) -> None:
    if not uri.startswith(("sqlite:///", "http://", "https://")):
        raise ConfigError(f"unsupported --tracking-uri {uri!r}; valid forms: sqlite:///<path>.db, http://<host>:<port>")


def make_plan(args: argparse.Namespace) -> Plan:
    """Everything checked, nothing launched or written (except the MLflow lookup, which only reads)."""
    if args.profile not in PROFILES:
        raise ConfigError(f"unknown --profile {args.profile!r}; valid profiles: {', '.join(PROFILES)}")
    seeds = parse_seeds(args.seeds) if args.seeds is not None else None
    if isinstance(args.max_concurrent, bool) or not isinstance(args.max_concurrent, int) or args.max_concurrent < 1:
        raise ConfigError(f"--max-concurrent must be an integer >= 1, got {args.max_concurrent!r}")
    if args.cpus is not None and args.cpus < 1:
        raise ConfigError(f"--cpus must be an integer >= 1, got {args.cpus!r}")
    selected = _select(args)
    results = Path(args.results_dir).resolve()
    uri = args.tracking_uri or default_tracking_uri(results)
    _check_uri_form(uri)

    items = []
    for name in selected:
        art = load(name, getattr(args, "experiments_dir", None))
        art.profile(args.profile)
        items.append(ArtifactPlan(art, art.trials(args.profile, seeds), missing=art.missing(args.profile)))
    plan = Plan(args.profile, items, uri, args.experiment, results, concurrency=args.max_concurrent)
    try:
        if uri.startswith(("http://", "https://")):
            from d2rl.tracking import probe_http

            probe_http(uri, timeout=PROBE_TIMEOUT_S)  # MLflow's client would retry a dead server for minutes
        runs = _runs_by_hash(plan.tracking_uri, plan.experiment, create=False)
    except Exception as e:  # noqa: BLE001 - an unreachable store: a dry run still shows the grid
        if not args.dry_run:
            msg = str(e) if isinstance(e, ConfigError) else f"cannot read MLflow at {uri!r}: {e}"
            raise ConfigError(msg) from None
        print(f"warning: cannot read MLflow at {uri!r} ({type(e).__name__}); counting nothing as finished",
              file=sys.stderr)
        runs = None
    finished = None if runs is None else {h for h, rs in runs.items() if any(st == "FINISHED" for _, st, _ in rs)}
    _pack(plan, finished, pack=not args.no_pack)
    planned = {identity.member_hash(u.cfg, s) for u in plan.units for s in u.cfg.seeds}
    plan.stale = sorted({h for h in planned for _, st, _ in (runs or {}).get(h, []) if st == "RUNNING"})
    return plan


def refusal(plan: Plan, all_selected: bool) -> str | None:
    """The error that stops a launch: the one selected artifact is refused, or every one is."""
    refused = plan.refused
    if refused and not all_selected:
        name, miss = next(iter(refused.items()))
        return f"{name} cannot run yet (profile {plan.profile}); missing:\n  - " + "\n  - ".join(miss)
    if len(refused) == len(plan.items):
        return "no selected artifact can run yet; missing pieces:\n" + "\n".join(
            f"  {n}:\n    - " + "\n    - ".join(m) for n, m in refused.items())
    return None


def _pack(plan: Plan, finished: set[str] | None, pack: bool) -> None:
    seen: set[str] = set()
    plan.store_checked = finished is not None
    finished = finished or set()
    for it in sorted(plan.items, key=lambda it: bool(it.missing)):
        for t in it.trials:
            todo = []
            for s in t.cfg.seeds:
                h = identity.member_hash(t.cfg, s)
                if h in finished:
                    it.finished += 1
                elif h in seen:
                    it.shared += 1
                else:
                    todo.append(s)
                seen.add(h)
            groups = [todo] if pack else [[s] for s in todo]
            for g in groups:
                if g:
                    cfg = t.cfg.replace(seeds=tuple(g))
                    it.units.append(Unit(t, cfg, estimate(cfg)))


# ---- before launch: can the sweep reach and write what it needs? -----------------------------------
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
                why = None if "://" in address else _gcs_answers(f"{host}:{port}", timeout)
    except OSError as e:
        why = e.strerror or str(e) or type(e).__name__
    if why:
        raise ConfigError(f"cannot reach Ray at --address {address!r} ({why}; waited {timeout:g}s); {forms}; "
                          "or leave --address out to start a local Ray on 127.0.0.1")


def _gcs_answers(address: str, timeout: float) -> str | None:
    """None when a Ray GCS at `address` gives its cluster id within `timeout` seconds, else why not.

    Uses the client that ray.init itself connects with (a proxy may answer HTTP/2 for any address)."""
    import threading

    try:
        from ray._raylet import GcsClient
    except ImportError:  # Ray's internals moved: the handshake above has to do
        return None
    answer: list[str | None] = []

    def ask() -> None:
        try:
            GcsClient(address=address).cluster_id  # noqa: B018 - the RPC is the point
            answer.append(None)
        except Exception as e:  # noqa: BLE001 - RpcError and friends
            answer.append(f"not a Ray GCS: {type(e).__name__}: {str(e)[:200]}")

    t = threading.Thread(target=ask, daemon=True)
    t.start()
    t.join(timeout)
    return answer[0] if answer else "no answer from a Ray GCS"


def check_launch(plan: Plan, args: argparse.Namespace) -> None:
    """Probe Ray, the tracking store and the results folder (ConfigError: exit 2, nothing launched).

    Only the probes write, and only a small temporary file (folders they create stay only if writable).
    """
    from d2rl.tracking import check_tracking_uri, probe_writable

    check_ray_address(args.address)
    check_tracking_uri(plan.tracking_uri)
    probe_writable(plan.results, "--results-dir")


# ---- MLflow lookups ------------------------------------------------------------------------------
def _store_exists(uri: str) -> bool:
    return not uri.startswith("sqlite:///") or Path(uri[len("sqlite:///"):]).exists()


def _runs_by_hash(uri: str, experiment: str, create: bool) -> dict[str, list[tuple[str, str, dict]]] | None:
    """config_hash → [(run_id, status, tags)], or None when there is no store yet (nothing is finished)."""
    if not create and not _store_exists(uri):
        return None
    import logging

    logging.getLogger("mlflow").setLevel(logging.WARNING)
    from mlflow.tracking import MlflowClient

    client = MlflowClient(tracking_uri=uri)
    exp = client.get_experiment_by_name(experiment)
    if exp is None:
        return {}
    out: dict[str, list[tuple[str, str, dict]]] = {}
    token = None
    while True:
        page = client.search_runs([exp.experiment_id], filter_string="", max_results=1000, page_token=token)
        for r in page:
            h = r.data.tags.get("config_hash")
            if h:
                out.setdefault(h, []).append((r.info.run_id, r.info.status, dict(r.data.tags)))
        token = page.token
        if not token:
            return out


def finished_hashes(plan: Plan, create: bool = False) -> set[str] | None:
    runs = _runs_by_hash(plan.tracking_uri, plan.experiment, create)
    if runs is None:
        return None
    return {h for h, rs in runs.items() if any(st == "FINISHED" for _, st, _ in rs)}


def failed_runs(plan: Plan, hashes: set[str], runs: dict | None = None) -> list[tuple[str, str, str]]:
    """(run name, run id, reason) of the planned runs that have no FINISHED run and a FAILED one."""
    if runs is None:
        runs = _runs_by_hash(plan.tracking_uri, plan.experiment, create=False) or {}
    out = []
    for h in sorted(hashes):
        rs = runs.get(h, [])
        if any(st == "FINISHED" for _, st, _ in rs):
            continue
        for rid, st, tags in rs:
            if st == "FAILED":
                out.append((tags.get("mlflow.runName", h), rid, tags.get("failure_reason", "(no failure_reason tag)")))
    return out


# ---- printing --------------------------------------------------------------------------------------
def print_plan(plan: Plan, out=sys.stdout, detail: bool = True) -> None:
    keys = ("env_steps", "updates", "cpu_s")
    tot = {"trials": 0, "runs": 0, **{k: 0.0 for k in keys}}
    for it in plan.items:
        a = it.artifact
        src = f" (reuses {a.reuses}'s runs)" if a.reuses else ""
        todo_runs = sum(len(u.cfg.seeds) for u in it.units)
        est = {k: sum(u.est[k] for u in it.units) for k in keys}
        full = {k: sum(estimate(t.cfg)[k] for t in it.trials) for k in keys}
        n_seeds = len(it.trials[0].cfg.seeds) if it.trials else 0
        print(f"{a.name} [{plan.profile}]{src}: {a.title}", file=out)
        print(f"  grid: {len(a.envs)} env(s) x {len(a.variants)} variant(s) -> {len(it.trials)} cells, "
              f"{it.runs} runs ({n_seeds} seeds each); {full['env_steps']:,.0f} env steps, "
              f"{full['updates']:,.0f} member-updates, ~{full['cpu_s'] / 3600:.2f} CPU-hours in all", file=out)
        if it.missing:
            print("  REFUSED, cannot run yet:", file=out)
            for m in it.missing:
                print(f"    - {m}", file=out)
            continue
        status = f"MLflow: {it.finished} finished" if plan.store_checked else "MLflow: no store yet"
        print(f"  to run: {len(it.units)} trials, {todo_runs} runs; {status}"
              + (f", {it.shared} shared with an artifact above" if it.shared else "")
              + f"; ~{est['cpu_s'] / 3600:.2f} CPU-hours", file=out)
        if detail and it.units:
            print(f"    {'variant':<14} {'env':<28} {'seeds':<9} {'steps':>9} {'CPU-h':>7}", file=out)
            for u in it.units:
                print(f"    {u.trial.variant.label:<14} {u.trial.env:<28} {_fmt_seeds(u.cfg.seeds):<9} "
                      f"{u.cfg.steps:>9,} {u.est['cpu_s'] / 3600:>7.3f}", file=out)
        tot["trials"] += len(it.units)
        tot["runs"] += todo_runs
        for k in keys:
            tot[k] += est[k]
    conc = max(1, min(plan.concurrency, tot["trials"] or 1))
    print(f"total to run: {tot['trials']} trials, {tot['runs']} runs, {tot['env_steps']:,.0f} env steps, "
          f"{tot['updates']:,.0f} member-updates, ~{tot['cpu_s'] / 3600:.2f} CPU-hours "
          f"(~{_fmt_time(tot['cpu_s'] / conc)} wall at {conc} concurrent; cost model in d2rl/sweep.py, +-2x)",
          file=out)
    if plan.refused:
        print(f"refused (cannot run yet): {', '.join(plan.refused)}", file=out)


class LiveView:
    """One status line: trials done / running / pending / failed, elapsed and ETA (cost-weighted)."""

    def __init__(self, units: list[Unit], concurrency: int, out=sys.stdout, every: float = 3.0):
        self.units, self.conc, self.out, self.every = units, max(1, concurrency), out, every
        self.t0 = time.monotonic()
        self.last = 0.0
        self.last_line = ""
        self.tty = hasattr(out, "isatty") and out.isatty()
        self.every = every if self.tty else max(every, 30.0)
        self.started: dict[int, float] = {}
        self.done: dict[int, float] = {}
        self.failed: set[int] = set()

    def text(self) -> str:
        now = time.monotonic()
        n = len(self.units)
        running = [i for i in self.started if i not in self.done]
        pending = n - len(self.done) - len(running)
        est = [u.est["cpu_s"] for u in self.units]
        spent_est = sum(est[i] for i in self.done if i not in self.failed)
        spent_real = sum(self.done[i] - self.started.get(i, self.t0) for i in self.done if i not in self.failed)
        scale = spent_real / spent_est if spent_est > 0 and spent_real > 0 else 1.0
        left = sum(est[i] for i in range(n) if i not in self.done and i not in self.started)
        left += sum(max(0.0, est[i] * scale - (now - self.started[i])) / scale for i in running)
        eta = left * scale / self.conc
        return (f"trials: {len(self.done) - len(self.failed)}/{n} done, {len(running)} running, {pending} pending"
                + (f", {len(self.failed)} failed" if self.failed else "")
                + f" | elapsed {_fmt_time(now - self.t0)} | ETA {_fmt_time(eta)}")

    def show(self, force: bool = False) -> None:
        now = time.monotonic()
        if not force and now - self.last < self.every:
            return
        self.last = now
        line = self.text()
        if line == self.last_line and not self.tty:
            return
        self.last_line = line
        if self.tty:
            self.out.write("\r\033[K" + line)
        else:
            self.out.write(line + "\n")
        self.out.flush()

    def close(self) -> None:
        self.show(force=True)
        if self.tty:
            self.out.write("\n")
            self.out.flush()


def _make_callback(view: LiveView):
    from ray import tune

    class _Cb(tune.Callback):
        def _index(self, trial) -> int:
            return int(trial.config["unit"])

        def on_trial_start(self, iteration, trials, trial, **info):
            view.started[self._index(trial)] = time.monotonic()
            view.show(force=view.tty)

        def on_trial_complete(self, iteration, trials, trial, **info):
            i = self._index(trial)
            view.done[i] = time.monotonic()
            if (trial.last_result or {}).get("error"):
                view.failed.add(i)
            view.show(force=True)

        def on_trial_error(self, iteration, trials, trial, **info):
            i = self._index(trial)
            view.done[i] = time.monotonic()
            view.failed.add(i)
            view.show(force=True)

        def on_step_begin(self, iteration, trials, **info):
            view.show()

    return _Cb()


# ---- the Tune trial ---------------------------------------------------------------------------------
def _run_unit(config: dict, units: list[dict], tracking_uri: str, experiment: str, ckpt_root: str) -> dict:
    """Body of one Tune trial (in a Ray worker): train one packed grid point."""
    from d2rl.tracking import MLflowSink
    from d2rl.train import train

    u = units[int(config["unit"])]
    cfg = RunConfig.from_dict(u["cfg"])
    try:
        sink = MLflowSink(tracking_uri, experiment)
        out = train(cfg, sink, ckpt_dir=Path(ckpt_root) / identity.trial_hash(cfg), resume=True, progress=False,
                    tags=u["tags"])
    except Exception as e:  # noqa: BLE001 - train marked the runs FAILED; returned so that Tune does not retry
        import traceback

        traceback.print_exc()  # into the trial's log under <results>/ray
        return {"members": len(cfg.seeds), "failed": len(cfg.seeds), "error": f"{type(e).__name__}: {e}"[:2000]}
    return {"members": len(out), "failed": sum(1 for o in out if o.get("status") != "FINISHED")}


def _worker_env(threads: int) -> dict[str, str]:
    return {
        "D2RL_THREADS": str(threads), "OMP_NUM_THREADS": str(threads), "MKL_NUM_THREADS": str(threads),
        "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"), "RAY_CHDIR_TO_TRIAL_DIR": "0",
        "PYTHONWARNINGS": "ignore",
    }


def launch(plan: Plan, args: argparse.Namespace, out=sys.stdout) -> list[str]:
    """Run the plan's units through Ray Tune; returns descriptions of trials Tune saw fail."""
    units = plan.units
    if not args.address:  # a local Ray advertises and binds 127.0.0.1 only with this off (read at `import ray`)
        os.environ["RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"] = "0"
    os.environ.setdefault("RAY_AIR_NEW_OUTPUT", "0")  # with verbose=0: no tables of Ray's own
    os.environ.setdefault("RAY_DEDUP_LOGS", "0")
    os.environ["RAY_CHDIR_TO_TRIAL_DIR"] = "0"
    import logging

    import ray
    from ray import tune

    storage = plan.results / "ray"
    ckpt_root = plan.results / "checkpoints"
    storage.mkdir(parents=True, exist_ok=True)
    ckpt_root.mkdir(parents=True, exist_ok=True)
    started_here, temp = False, None
    if not ray.is_initialized():
        common = dict(include_dashboard=False, log_to_driver=False, logging_level=logging.WARNING,
                      configure_logging=True, runtime_env={"env_vars": _worker_env(1)})
        if args.address:
            ray.init(address=args.address, **common)
        else:
            # Ray's sockets live under it (a path of at most 107 bytes): a short root, $RAY_TMPDIR or /tmp
            temp = tempfile.mkdtemp(prefix="d2rl-ray-", dir=os.environ.get("RAY_TMPDIR") or "/tmp")
            from ray._private import ray_constants

            # else Ray replaces 127.0.0.1 by the host's public address and listens on every interface
            ray_constants.ENABLE_RAY_CLUSTER = False  # (ray imported earlier in this process read the env var)
            ray.init(num_cpus=args.cpus or os.cpu_count() or 2, _temp_dir=temp,
                     _node_ip_address="127.0.0.1", **common)
            host = ray.get_runtime_context().gcs_address.rsplit(":", 1)[0]
            if host not in ("127.0.0.1", "localhost", "::1"):
                ray.shutdown()
                raise RuntimeError(f"the local Ray came up on {host}, not 127.0.0.1; pass --address to use a "
                                   "cluster on purpose")
        started_here = True
    logging.getLogger("ray.tune").setLevel(logging.CRITICAL)  # trial errors: reported below, with their logs
    errors: list[str] = []
    try:
        payload = [{"cfg": u.cfg.to_dict(), "tags": dict(u.tags)} for u in units]
        fn = tune.with_parameters(_run_unit, units=payload, tracking_uri=plan.tracking_uri,
                                  experiment=plan.experiment, ckpt_root=str(ckpt_root))
        fn = tune.with_resources(fn, {"cpu": 1})
        view = LiveView(units, min(args.max_concurrent, len(units)), out=out)
        label = "-".join(it.artifact.name for it in plan.items) if len(plan.items) <= 3 else "all"
        tuner = tune.Tuner(
            fn,
            param_space={"unit": tune.grid_search(list(range(len(units))))},
            tune_config=tune.TuneConfig(max_concurrent_trials=args.max_concurrent, reuse_actors=True),
            run_config=tune.RunConfig(
                name=f"{label}-{plan.profile}-{time.strftime('%Y%m%d-%H%M%S')}",
                storage_path=str(storage), verbose=0, callbacks=[_make_callback(view)],
                failure_config=tune.FailureConfig(max_failures=TRIAL_RETRIES),
                checkpoint_config=tune.CheckpointConfig(num_to_keep=1),
            ),
        )
        view.show(force=True)
        grid = tuner.fit()
        view.close()
        for r in grid:
            i = int(r.config["unit"]) if r.config else -1
            what = f"{units[i].trial.label} seeds {_fmt_seeds(units[i].cfg.seeds)}" if i >= 0 else "?"
            if r.error is not None:
                first = str(r.error).strip().splitlines()
                errors.append(f"{what}: {first[-1] if first else type(r.error).__name__} (log: {r.path})")
            elif (r.metrics or {}).get("error"):
                errors.append(f"{what}: {_summary(r.metrics['error'])} (log: {r.path})")
    finally:
        if started_here:
            ray.shutdown()
        if temp is not None:  # Ray's session files of a local instance; trial logs stay under <results>/ray
            if errors:
                print(f"Ray session files kept for inspection: {temp}", file=out)
            else:
                shutil.rmtree(temp, ignore_errors=True)
    return errors


def _summary(error: str, limit: int = 400) -> str:
    """An error on one line, without SQL and parameter dumps (an MlflowException's cause is on its 2nd line)."""
    skip = ("[SQL", "[parameters", "(Background")
    return " ".join(ln.strip() for ln in error.splitlines() if ln.strip() and not ln.startswith(skip))[:limit]


# ---- the command ----------------------------------------------------------------------------------
def _int(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of `d2rl-sweep reproduce`."""
    what = p.add_mutually_exclusive_group(required=True)
    what.add_argument("--table", metavar="N", help="a table of the paper: 1, 2 or 3")
    what.add_argument("--figure", metavar="N", help="a figure of the paper: 2, 3, 4, 5, 6a, 6b or 7")
    what.add_argument("--all", action="store_true", help="every artifact that can be built (lists the others)")
    p.add_argument("--profile", default="quick", help=f"budget: one of {', '.join(PROFILES)} (default quick)")
    p.add_argument("--seeds", default=None, help="replace the profile's seeds, e.g. 0,1 or 0-4")
    p.add_argument("--address", default=None, help="join this Ray cluster (default: start a local one)")
    p.add_argument("--cpus", type=_int, default=None, help="CPUs of the local Ray instance (default: all)")
    p.add_argument("--max-concurrent", type=_int, default=1,
                   help="trials at once (default 1: two cores are shared by env, update and MLflow)")
    p.add_argument("--tracking-uri", default=None,
                   help="MLflow URI (default: $MLFLOW_TRACKING_URI, else sqlite:///<results-dir>/mlflow.db)")
    p.add_argument("--experiment", default="d2rl", help="MLflow experiment name (default d2rl)")
    p.add_argument("--results-dir", default="results",
                   help="checkpoints (<dir>/checkpoints/<trial hash>) and Ray files (<dir>/ray); default results")
    p.add_argument("--experiments-dir", default=None,
                   help="folder of <artifact>.yaml declarations (default: $D2RL_EXPERIMENTS_DIR, else experiments/)")
    p.add_argument("--dry-run", action="store_true", help="print the grid and the cost; launch and write nothing")
    p.add_argument("--no-pack", action="store_true", help="one trial per seed instead of one per grid point")


def reproduce(args: argparse.Namespace, out=None, err=None) -> int:
    """`d2rl-sweep reproduce`; returns the exit status (0 ok, 1 failed runs, 2 bad input / refused).

    `out` and `err` default to sys.stdout and sys.stderr as they are at the call (not at import)."""
    out, err = out or sys.stdout, err or sys.stderr
    try:
        plan = make_plan(args)
    except ConfigError as e:
        print(f"d2rl-sweep reproduce: error: {e}", file=err)
        return EXIT_USAGE
    refused = refusal(plan, args.all)
    if args.dry_run:
        print_plan(plan, out=out, detail=True)
        print("dry run: nothing launched, nothing written", file=out)
        if refused:
            print(f"d2rl-sweep reproduce: error: {refused}", file=err)
        return EXIT_USAGE if refused else EXIT_OK
    if refused:
        print(f"d2rl-sweep reproduce: error: {refused}", file=err)
        return EXIT_USAGE
    if not plan.units:
        print_plan(plan, out=out, detail=False)
        print("nothing to run: every run of the selection is FINISHED in MLflow", file=out)
        return EXIT_OK
    try:
        check_launch(plan, args)
        from d2rl.tracking import prepare_store

        prepare_store(plan.tracking_uri, plan.experiment)
    except ConfigError as e:
        print(f"d2rl-sweep reproduce: error: {e}", file=err)
        return EXIT_USAGE
    print_plan(plan, out=out, detail=False)
    if plan.stale:
        print(f"{len(plan.stale)} run(s) still RUNNING from an earlier sweep that died: each resumes from its "
              "trial's checkpoint, or is replaced by a new run where none was written", file=out)
    errors = launch(plan, args, out=out)
    hashes = {identity.member_hash(u.cfg, s) for u in plan.units for s in u.cfg.seeds}
    try:
        runs = _runs_by_hash(plan.tracking_uri, plan.experiment, create=False) or {}
    except Exception as e:  # noqa: BLE001 - the store went away during the sweep: say so, do not crash
        for msg in errors:
            print(f"FAILED trial {msg}", file=out)
        print(f"d2rl-sweep reproduce: error: cannot read MLflow at {plan.tracking_uri!r} after the sweep: {e}",
              file=err)
        return EXIT_FAILED_RUNS
    failed = failed_runs(plan, hashes, runs)
    done = {h for h in hashes if any(st == "FINISHED" for _, st, _ in runs.get(h, []))}
    running = [h for h in hashes - done if any(st == "RUNNING" for _, st, _ in runs.get(h, []))]
    unfinished = len(hashes - done)
    print(f"finished: {len(hashes) - unfinished}/{len(hashes)} runs", file=out)
    for name, rid, reason in failed:
        print(f"FAILED run {name} ({rid}): {reason}", file=out)
    for e in errors:
        print(f"FAILED trial {e}", file=out)
    if running:
        print(f"{len(running)} run(s) left RUNNING (their trial died or could not write to MLflow): run the same "
              "command again to resume them from their checkpoints", file=out)
    if plan.refused:
        print(f"refused (cannot run yet): {', '.join(plan.refused)}", file=out)
    if failed or errors or unfinished:
        if unfinished and not failed and not errors:
            print(f"{unfinished} runs did not finish (see {plan.results / 'ray'})", file=out)
        return EXIT_FAILED_RUNS
    return EXIT_OK


def main(argv: list[str] | None = None) -> int:
    """Stand-alone entry point (`python -m d2rl.sweep ...`); the CLI wires `reproduce` as a subcommand."""
    p = argparse.ArgumentParser(prog="d2rl-sweep reproduce", description=__doc__.split("\n\n")[0])
    add_arguments(p)
    return reproduce(p.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
