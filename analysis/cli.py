"""`d2rl-plot figures | tables | claims | all`: MLflow runs -> results/<profile>/ (figures, tables, CLAIMS.md)."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import Any

COMMANDS = ("figures", "tables", "claims", "all")


class UsageError(Exception):
    """Bad input: exit 2 with this message."""


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="d2rl-plot", description=__doc__)
    p.add_argument("command", choices=COMMANDS, help="what to write (all = figures, tables and CLAIMS.md)")
    p.add_argument("--profile", default="quick", help="budget profile declared in experiments/ (default quick)")
    p.add_argument("--tracking-uri", default=None,
                   help="MLflow tracking URI (default: $MLFLOW_TRACKING_URI, else sqlite:///<cwd>/results/mlflow.db)")
    p.add_argument("--experiment", default="d2rl", help="MLflow experiment name (default d2rl)")
    p.add_argument("--out", type=Path, default=None, help="output folder (default results/<profile>/)")
    p.add_argument("--artifact", default=None, help="restrict to one artifact, e.g. figure3 or table1")
    p.add_argument("--reps", type=int, default=None, help="bootstrap resamples (default 2000)")
    return p.parse_args(argv)


def _profile_names(artifacts: dict[str, Any]) -> list[str]:
    names: set[str] = set()
    for a in artifacts.values():
        ps = getattr(a, "profiles", None)
        if isinstance(ps, dict):
            names |= {str(k) for k in ps}
        elif isinstance(ps, (list, tuple, set)):
            names |= {str(getattr(p, "name", p)) for p in ps}
    return sorted(names)


def choose(artifacts: dict[str, Any], artifact: str | None, profile: str) -> dict[str, Any]:
    """The artifacts to build; UsageError for an unknown artifact or a profile no artifact declares."""
    if artifact is not None:
        if artifact not in artifacts:
            raise UsageError(f"unknown artifact {artifact!r}; valid choices: {', '.join(sorted(artifacts))}")
        artifacts = {artifact: artifacts[artifact]}
    ok, errors = {}, []
    for name, a in artifacts.items():
        try:
            a.profile(profile)
            ok[name] = a
        except Exception as e:  # noqa: BLE001 - the declaration module decides its error type
            errors.append(f"{name}: {e}")
    if not ok:
        valid = _profile_names(artifacts)
        hint = f"valid choices: {', '.join(valid)}" if valid else f"errors: {'; '.join(errors[:3])}"
        raise UsageError(f"unknown profile {profile!r} (declared by no artifact); {hint}")
    for msg in errors:
        print(f"skipping {msg}", file=sys.stderr)
    return ok


def run(args: argparse.Namespace) -> list[Path]:
    from analysis import claims, figures, load, stats, tables
    from analysis.select import missing, select

    try:
        from d2rl import experiments
        declared = experiments.load_all()
    except ValueError as e:  # ConfigError from a bad experiment file
        raise UsageError(f"bad experiment declarations: {e}") from e
    arts = choose(declared, args.artifact, args.profile)
    uri = args.tracking_uri or load.default_tracking_uri()
    try:
        df = load.load_runs(uri, args.experiment, args.profile)
    except load.LoadError as e:
        raise UsageError(f"{e}; pass --tracking-uri or set MLFLOW_TRACKING_URI") from e
    out = args.out or Path("results") / args.profile
    written = [load.write_runs_csv(df, out)]
    if df.empty:
        print(f"no runs with tag profile={args.profile!r} in experiment {args.experiment!r} at {uri}",
              file=sys.stderr)

    import pandas as pd

    miss = pd.concat([missing(df, a, args.profile) for a in arts.values()], ignore_index=True)
    miss_path = out / "missing.csv"
    miss.to_csv(miss_path, index=False)
    written.append(miss_path)

    for a in arts.values():
        sel = select(df, a, args.profile)
        if a.kind == "figure" and args.command in ("figures", "all"):
            written += figures.plot_figure(sel, a, out)
        if a.kind == "table" and args.command in ("tables", "all"):
            written += tables.write_table(sel, a, args.profile, out)
    if args.command in ("claims", "all"):
        only = sorted({n for a in arts.values() for n in a.claims}) if args.artifact else None
        reps = args.reps or stats.REPS
        # a claim draws on every artifact that tests it, not only the one asked for
        pool = {k: v for k, v in declared.items() if only is None or set(v.claims) & set(only)}
        written.append(claims.write_claims(df, pool, args.profile, out, reps=reps, only=only))
    return written


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    # an unreachable HTTP tracking server should fail in seconds, not after MLflow's minutes of retries
    os.environ.setdefault("MLFLOW_HTTP_REQUEST_MAX_RETRIES", "2")
    try:
        written = run(args)
    except UsageError as e:
        print(f"d2rl-plot: error: {e}", file=sys.stderr)
        return 2
    for p in written:
        print(f"wrote {p}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
