"""The plan of a sweep: which artifacts, which grid points, which seeds still need training (nothing launched).

Everything is validated here (bad input: ConfigError, exit 2); the store is only read. The unfinished seeds of
a grid point are packed into one trial (`Unit`); a run FINISHED in MLflow under the planned `config_hash` is
skipped, one FINISHED under an older identity is listed as stale (`store.stale_runs`) and planned again.
"""

from __future__ import annotations

import argparse
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path

from d2rl import identity
from d2rl.config import ConfigError, RunConfig, parse_seeds
from d2rl.experiments import PROFILES, Artifact, Trial, load, names
from d2rl.sweep import store
from d2rl.sweep.cost import estimate
from d2rl.sweep.probes import PROBE_TIMEOUT_S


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
    unavailable: dict[tuple[str, str], list[str]] = field(default_factory=dict)
    """Trials left out of a runnable artifact: (env, variant label) -> reasons; `trials` holds the others."""
    finished: int = 0
    in_table: int = 0
    """Runs skipped because `--finished-in` holds them FINISHED (their store is elsewhere or gone)."""
    shared: int = 0
    """Runs that another selected artifact already plans (e.g. Table 3 and Figure 4)."""
    only: list[str] | None = None
    """`--variants`: the variants kept of the profile's grid (None: all of them)."""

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
    finished_in: Path | None = None
    """The runs.csv whose FINISHED runs count as done (`--finished-in`), or None."""
    left_running: list[str] = field(default_factory=list)
    """config_hash of planned runs that MLflow shows RUNNING: left by a killed sweep (resumed or replaced)."""
    crashed: list[str] = field(default_factory=list)
    """Run ids of planned runs KILLED by a crash in training (tag `crash_reason`): resumed from their checkpoint."""
    stale: list[store.Stale] = field(default_factory=list)
    """FINISHED runs of planned points under an older identity: rerun, then tagged `superseded`."""

    @property
    def units(self) -> list[Unit]:
        """What would launch: the units of the artifacts that can run."""
        return [u for it in self.items if not it.missing for u in it.units]

    @property
    def refused(self) -> dict[str, list[str]]:
        return {it.artifact.name: it.missing for it in self.items if it.missing}

    @property
    def member_hashes(self) -> set[str]:
        """config_hash of every run that would launch."""
        return {identity.member_hash(u.cfg, s) for u in self.units for s in u.cfg.seeds}

    @property
    def lock_names(self) -> list[str]:
        """The artifacts whose runs would launch (a reusing artifact's runs are the reused one's)."""
        return sorted({u.tags.get("artifact", it.artifact.name) for it in self.items if not it.missing
                       for u in it.units})


def select(args: argparse.Namespace) -> list[str]:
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


def check_uri_form(uri: str) -> None:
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
    selected = select(args)
    labels = parse_labels(getattr(args, "variants", None), args.all)
    results = Path(args.results_dir).resolve()
    uri = args.tracking_uri or default_tracking_uri(results)
    check_uri_form(uri)

    items = []
    for name in selected:
        art = load(name, getattr(args, "experiments_dir", None))
        if args.all and args.profile not in art.owner.profiles:  # --all: an optional profile runs where declared
            items.append(ArtifactPlan(art, [], missing=[f"declares no {args.profile!r} profile"]))
            continue
        items.append(artifact_plan(art.for_profile(args.profile), args.profile, seeds, labels))
    plan = Plan(args.profile, items, uri, args.experiment, results, concurrency=args.max_concurrent)
    try:
        if uri.startswith(("http://", "https://")):
            from d2rl.tracking import probe_http

            probe_http(uri, timeout=PROBE_TIMEOUT_S)  # MLflow's client would retry a dead server for minutes
        runs = store.runs_by_hash(plan.tracking_uri, plan.experiment, create=False)
    except Exception as e:  # noqa: BLE001 - an unreachable store: a dry run still shows the grid
        if not args.dry_run:
            msg = str(e) if isinstance(e, ConfigError) else f"cannot read MLflow at {uri!r}: {e}"
            raise ConfigError(msg) from None
        print(f"warning: cannot read MLflow at {uri!r} ({type(e).__name__}); counting nothing as finished",
              file=sys.stderr)
        runs = None
    table = getattr(args, "finished_in", None)
    if table is not None:
        plan.finished_in = Path(table)
    pack(plan, store.finished(runs), pack=not args.no_pack,
         in_table=store.finished_in_table(table) if table is not None else set())
    plan.left_running = store.running(runs, plan.member_hashes)
    plan.crashed = [rid for _, rid, _ in store.crashed_runs(runs or {}, plan.member_hashes)]
    points = {identity.point_hash(t.cfg, s): identity.member_hash(t.cfg, s)
              for it in plan.items if not it.missing for t in it.trials for s in t.cfg.seeds}
    plan.stale = store.stale_runs(runs, points)
    return plan


def parse_labels(text: str | None, all_selected: bool) -> list[str] | None:
    """`--variants A,B` -> ["A", "B"] (None: every variant). Labels name one artifact's variants, so `--all`
    refuses them."""
    if text is None:
        return None
    labels = [s.strip() for s in text.split(",")]
    if all_selected:
        raise ConfigError("--variants picks variants of one artifact: give --table N or --figure N, not --all")
    if not all(labels):
        raise ConfigError(f"malformed --variants {text!r}: expected labels separated by commas, e.g. MLP-2,MLP-8")
    if len(set(labels)) != len(labels):
        raise ConfigError(f"duplicate labels in --variants {text!r}")
    return labels


def artifact_plan(art: Artifact, profile: str, seeds, labels: list[str] | None = None) -> ArtifactPlan:
    """The trials of `art` that can run, the others in `unavailable` with their reasons; a bad declaration, or
    nothing buildable, refuses the whole artifact (`missing`). `labels` keeps only those variants' trials (each
    must be one the profile runs); their configurations are the full grid's, so a run trained this way is the
    one the whole grid would train."""
    left_out = art.unavailable(profile)
    trials = art.trials(profile, seeds)
    if labels is not None:
        valid = [v.label for v in art.variants]
        unknown = [lab for lab in labels if lab not in valid]
        if unknown:
            raise ConfigError(f"unknown --variants {', '.join(map(repr, unknown))} for {art.name} (profile "
                              f"{profile}); valid choices: {', '.join(valid)}")
        trials = [t for t in trials if t.variant.label in labels]
    runnable = [t for t in trials if (t.env, t.variant.label) not in left_out]
    missing = art.errors(profile) or ([] if runnable else art.missing(profile))
    if missing:  # refused: the plan shows its whole grid
        return ArtifactPlan(art, trials, missing=missing, only=labels)
    return ArtifactPlan(art, runnable, unavailable={k: v for k, v in left_out.items()
                                                    if labels is None or k[1] in labels}, only=labels)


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


def pack(plan: Plan, finished: set[str] | None, pack: bool, in_table: set[str] = frozenset()) -> None:
    """Fill each artifact's units with the seeds neither FINISHED (in the store, or in the `--finished-in`
    table) nor planned by an artifact above."""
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
                elif h in in_table:
                    it.in_table += 1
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
