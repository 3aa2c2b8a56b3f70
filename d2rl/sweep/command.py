"""The `d2rl-sweep reproduce` command: its arguments, and the order of work from plan to report."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from d2rl.config import ConfigError
from d2rl.experiments import PROFILES
from d2rl.sweep import checkpoints, store
from d2rl.sweep.lock import SweepLock
from d2rl.sweep.plan import Plan, default_tracking_uri, make_plan, refusal
from d2rl.sweep.probes import check_launch, cluster_refusal
from d2rl.sweep.ray_launch import launch
from d2rl.sweep.view import print_plan, print_stale

EXIT_OK, EXIT_FAILED_RUNS, EXIT_USAGE = 0, 1, 2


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
    p.add_argument("--variants", default=None, metavar="LABELS",
                   help="train only these of the artifact's variants, by label, e.g. MLP-8 or SAC,SAC-D2RL "
                        "(default: every variant the profile runs); with --table or --figure. The runs are the "
                        "ones the whole grid would train, so their figures and claims are unchanged")
    p.add_argument("--address", default=None, help="join this Ray cluster (default: start a local one)")
    p.add_argument("--cpus", type=_int, default=None, help="CPUs of the local Ray instance (default: all)")
    p.add_argument("--max-concurrent", type=_int, default=1,
                   help="trials at once (default 1: two cores are shared by env, update and MLflow)")
    p.add_argument("--tracking-uri", default=None,
                   help="MLflow URI (default: $MLFLOW_TRACKING_URI, else sqlite:///<results-dir>/mlflow.db)")
    p.add_argument("--experiment", default="d2rl", help="MLflow experiment name (default d2rl)")
    p.add_argument("--results-dir", default="results",
                   help="checkpoints (<dir>/checkpoints/<store key>/<trial hash>) and Ray files (<dir>/ray); "
                        "default results")
    p.add_argument("--storage", default=None,
                   help="Ray Tune storage for trial checkpoints, so that a trial retried on any node resumes: a "
                        "storage URI (s3://<bucket>/<path>, gs://...) or a folder every node mounts (default: "
                        "<results-dir>/checkpoints on the node that runs the trial)")
    p.add_argument("--shared-storage", action="store_true",
                   help="with --address: the --results-dir/--storage folder and a sqlite: store are on storage "
                        "every node mounts at the same path (NFS, or a cluster of one machine)")
    p.add_argument("--experiments-dir", default=None,
                   help="folder of <artifact>.yaml declarations (default: $D2RL_EXPERIMENTS_DIR, else experiments/)")
    p.add_argument("--finished-in", type=Path, default=None, metavar="RUNS_CSV",
                   help="also count as done the FINISHED runs of this runs.csv (written by d2rl-plot, e.g. "
                        "results/evidence/runs.csv) whose config_hash the plan would run: evidence accumulates "
                        "over sittings even when their store is gone; d2rl-plot --from-csv with --tracking-uri "
                        "then draws both")
    p.add_argument("--dry-run", action="store_true", help="print the grid and the cost; launch and write nothing")
    p.add_argument("--no-pack", action="store_true", help="one trial per seed instead of one per grid point")


def reproduce(args: argparse.Namespace, out=None, err=None) -> int:
    """`d2rl-sweep reproduce`; returns the exit status (0 ok, 1 failed or crashed runs, 2 bad input / refused /
    locked).

    `out` and `err` default to sys.stdout and sys.stderr as they are at the call (not at import)."""
    out, err = out or sys.stdout, err or sys.stderr
    results = Path(args.results_dir).resolve()
    cluster = cluster_refusal(args, args.tracking_uri or default_tracking_uri(results), results)
    if cluster:  # before the store is even asked: a cluster that cannot work is refused as given
        print(f"d2rl-sweep reproduce: error: {cluster}", file=err)
        return EXIT_USAGE
    try:
        plan = make_plan(args)
    except ConfigError as e:
        print(f"d2rl-sweep reproduce: error: {e}", file=err)
        return EXIT_USAGE
    refused = refusal(plan, args.all)
    if args.dry_run:
        print_plan(plan, out=out, detail=True)
        print_stale(plan, out=out)
        print("dry run: nothing launched, nothing written", file=out)
        if refused:
            print(f"d2rl-sweep reproduce: error: {refused}", file=err)
        return EXIT_USAGE if refused else EXIT_OK
    if refused:
        print(f"d2rl-sweep reproduce: error: {refused}", file=err)
        return EXIT_USAGE
    if not plan.units:
        return _nothing_to_run(plan, out)
    root = checkpoints.store_root(plan.results, plan.tracking_uri, plan.experiment)
    lock = SweepLock(checkpoints.lock_folder(plan.results, plan.tracking_uri, plan.experiment), plan.lock_names,
                     plan.tracking_uri)
    try:
        check_launch(plan.tracking_uri, plan.results, args)
        lock.__enter__()
    except ConfigError as e:
        print(f"d2rl-sweep reproduce: error: {e}", file=err)
        return EXIT_USAGE
    try:
        from d2rl.tracking import prepare_store

        prepare_store(plan.tracking_uri, plan.experiment)
        plan = make_plan(args)  # again, under the lock: a sweep that ended meanwhile may have finished some runs
    except ConfigError as e:
        lock.release()
        print(f"d2rl-sweep reproduce: error: {e}", file=err)
        return EXIT_USAGE
    try:
        return _sweep(plan, args, root, lock, out, err)
    finally:
        lock.release()


def _sweep(plan: Plan, args: argparse.Namespace, root, lock: SweepLock, out, err) -> int:
    """Launch under the lock, then report what the store holds for the plan."""
    if not plan.units:
        return _nothing_to_run(plan, out)
    print_plan(plan, out=out, detail=False)
    for note in lock.notes:
        print(note, file=out)
    if plan.left_running:
        print(f"{len(plan.left_running)} run(s) still RUNNING from an earlier sweep that died: each resumes from "
              "its trial's checkpoint, or is replaced by a new run where none was written", file=out)
    if plan.crashed:
        print(f"{len(plan.crashed)} run(s) KILLED by a crash in an earlier sweep (tag crash_reason): each resumes "
              "from its trial's checkpoint, or is replaced by a new run where none was written", file=out)
    print_stale(plan, out=out)
    if not getattr(args, "storage", None):  # on Tune's storage, each trial checks what it resumes from
        checkpoints.describe(root, plan.tracking_uri, plan.experiment)
        for note in checkpoints.set_aside_orphans(root, [u.cfg for u in plan.units],
                                                  store.client(plan.tracking_uri)):
            print(note, file=out)
    errors = launch(plan, args, root, out=out)
    hashes = plan.member_hashes
    try:
        runs = store.runs_by_hash(plan.tracking_uri, plan.experiment, create=False) or {}
    except Exception as e:  # noqa: BLE001 - the store went away during the sweep: say so, do not crash
        for msg in errors:
            print(f"CRASHED trial {msg}", file=out)
        print(f"d2rl-sweep reproduce: error: cannot read MLflow at {plan.tracking_uri!r} after the sweep: {e}",
              file=err)
        return EXIT_FAILED_RUNS
    failed = store.failed_runs(runs, hashes)
    crashed = store.crashed_runs(runs, hashes)
    done = {h for h in hashes if any(st == "FINISHED" for _, st, _ in runs.get(h, []))}
    running = [h for h in hashes - done if any(st == "RUNNING" for _, st, _ in runs.get(h, []))]
    unfinished = len(hashes - done)
    print(f"finished: {len(hashes) - unfinished}/{len(hashes)} runs", file=out)
    _supersede(plan, runs, out)
    for name, rid, reason in failed:
        print(f"FAILED run {name} ({rid}): {reason}", file=out)
    for name, rid, reason in crashed:
        print(f"CRASHED run {name} ({rid}): {reason}", file=out)
    for e in errors:
        print(f"CRASHED trial {e}", file=out)
    if crashed:
        print(f"{len(crashed)} run(s) KILLED by a crash, not by the algorithm (tag crash_reason): run the same "
              "command again to resume them from their checkpoints; until then the analysis counts them as "
              "missing", file=out)
    if running:
        print(f"{len(running)} run(s) left RUNNING (their trial died or could not write to MLflow): run the same "
              "command again to resume them from their checkpoints", file=out)
    if plan.refused:
        print(f"refused (cannot run yet): {', '.join(plan.refused)}", file=out)
    for it in plan.items:
        if it.unavailable:
            print(f"unavailable, not run: {len(it.unavailable)} cell(s) of {it.artifact.name} (reasons in the plan "
                  "above)", file=out)
    if failed or crashed or errors or unfinished:
        if unfinished and not failed and not crashed and not errors:
            print(f"{unfinished} runs did not finish (see {plan.results / 'ray'})", file=out)
        return EXIT_FAILED_RUNS
    return EXIT_OK


def _nothing_to_run(plan: Plan, out) -> int:
    print_plan(plan, out=out, detail=False)
    where = f"MLflow or {plan.finished_in}" if plan.finished_in is not None else "MLflow"
    print(f"nothing to run: every run of the selection is FINISHED in {where}", file=out)
    if plan.stale:  # their new runs finished in a sweep that died before it could tag them
        _supersede(plan, store.runs_by_hash(plan.tracking_uri, plan.experiment) or {}, out)
    return EXIT_OK


def _supersede(plan: Plan, runs: store.Runs, out) -> None:
    tagged, waiting = store.supersede(plan.tracking_uri, plan.stale, runs)
    for s, new in tagged:
        print(f"superseded: stale run {s.name} ({s.run_id}) tagged superseded={new} (kept)", file=out)
    if waiting:
        print(f"{len(waiting)} stale run(s) keep no superseded tag yet: their new runs did not finish", file=out)


def main(argv: list[str] | None = None) -> int:
    """Stand-alone entry point (`python -m d2rl.sweep ...`); the CLI wires `reproduce` as a subcommand."""
    import d2rl.sweep

    p = argparse.ArgumentParser(prog="d2rl-sweep reproduce", description=d2rl.sweep.__doc__.split("\n\n")[0])
    add_arguments(p)
    return reproduce(p.parse_args(argv))
