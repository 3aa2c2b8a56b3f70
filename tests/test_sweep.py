"""`d2rl-sweep reproduce`: dry runs, refusals, skip of finished runs, and one smoke sweep through Ray."""

from __future__ import annotations

import argparse
import io
import os
import subprocess
import sys
from pathlib import Path

import pytest

from d2rl import experiments as E
from d2rl import identity, sweep
from d2rl.sweep import store

REPO = Path(__file__).resolve().parent.parent


def _parse(argv: list[str]) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="d2rl-sweep reproduce")
    sweep.add_arguments(p)
    return p.parse_args(argv)


def _run(argv: list[str], tmp_path: Path) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    args = _parse([*argv, "--results-dir", str(tmp_path / "results")])
    rc = sweep.reproduce(args, out=out, err=err)
    return rc, out.getvalue(), err.getvalue()


@pytest.fixture(autouse=True)
def _no_env_uri(monkeypatch):
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)


def test_dry_run_prints_and_writes_nothing(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    rc, out, _ = _run(["--table", "1", "--profile", "paper", "--dry-run"], tmp_path)
    assert "36 cells, 180 runs (5 seeds each)" in out
    assert "90,000,000 env steps" in out and "CPU-hours" in out
    assert rc == (2 if E.load("table1").missing("paper") else 0)
    rc, out, _ = _run(["--figure", "2", "--profile", "paper", "--dry-run"], tmp_path)
    assert rc == 0
    assert "1 env(s) x 5 variant(s) -> 5 cells, 25 runs (5 seeds each)" in out
    assert "to run: 5 trials, 25 runs" in out and "MLP-8" in out and "dry run: nothing launched" in out
    assert list(tmp_path.iterdir()) == []  # no results/, no mlflow.db, no mlruns/


def test_dry_run_seeds_and_no_pack(tmp_path):
    rc, out, _ = _run(["--figure", "2", "--profile", "paper", "--seeds", "0-1", "--no-pack", "--dry-run"], tmp_path)
    assert rc == 0 and "to run: 10 trials, 10 runs" in out
    rc, out, _ = _run(["--table", "3", "--profile", "smoke", "--dry-run"], tmp_path)
    assert rc == 0 and "reuses figure4" in out and "to run: 8 trials, 8 runs" in out


def test_variants_train_only_those_cells_with_the_grids_identities(tmp_path):
    """`--variants MLP-8,MLP-1` plans only those cells, and each planned run has the config_hash the whole grid
    gives it: a run trained alone is the one the figure and its claims read."""
    rc, out, _ = _run(["--figure", "2", "--profile", "paper", "--variants", "MLP-8,MLP-1", "--dry-run"], tmp_path)
    assert rc == 0 and "only MLP-8, MLP-1 of the profile's 5 variants" in out
    planned = out.split("to run: ")[1].split("total to run")[0]
    assert "to run: 2 trials, 10 runs" in out and "MLP-8" in planned and "MLP-2" not in planned

    def hashes(argv):
        plan = sweep.make_plan(_parse([*argv, "--dry-run", "--results-dir", str(tmp_path / "results")]))
        return {identity.member_hash(u.cfg, s) for u in plan.units for s in u.cfg.seeds}

    whole = hashes(["--figure", "2", "--profile", "paper"])
    alone = hashes(["--figure", "2", "--profile", "paper", "--variants", "MLP-8,MLP-1"])
    f2 = E.load("figure2").for_profile("paper")
    expected = {identity.member_hash(t.cfg, s) for t in f2.trials("paper") if t.variant.label in ("MLP-8", "MLP-1")
                for s in t.cfg.seeds}
    assert alone == expected and alone < whole


def test_all_dry_run_lists_refused(tmp_path):
    rc, out, _ = _run(["--all", "--profile", "smoke", "--dry-run"], tmp_path)
    assert rc == 0
    assert "refused (cannot run yet)" not in out or "figure5" not in out.split("refused (cannot run yet): ")[-1]
    assert "unavailable, not run (the other cells run):" in out.split("figure5 [smoke]")[1]  # its unbuilt panels
    assert "shared with an artifact above" in out  # table3's runs are figure4's
    assert not (tmp_path / "results").exists()


def test_all_with_an_optional_profile_runs_where_declared(tmp_path):
    """`--all --profile evidence`: the artifacts that declare no evidence profile are listed as refused, with
    the reason, and the others are planned (a single artifact without it is still an error)."""
    rc, out, _ = _run(["--all", "--profile", "evidence", "--dry-run"], tmp_path)
    assert rc == 0
    assert "figure3 [evidence]" in out and "total to run:" in out
    refused = out.split("refused (cannot run yet): ")[-1].splitlines()[0]
    assert "figure5" in refused and "figure3" not in refused
    assert "declares no 'evidence' profile" in out.split("figure5 [evidence]")[1]
    assert not (tmp_path / "results").exists()


@pytest.mark.parametrize("argv,pattern", [
    (["--table", "4"], "unknown --table '4'; valid choices: 1, 2, 3"),
    (["--figure", "6c"], "unknown --figure '6c'; valid choices: 2, 3, 4, 5, 6a, 6b, 7"),
    (["--table", "1", "--profile", "huge"], "unknown --profile 'huge'; valid profiles: paper, quick, smoke"),
    (["--figure", "2", "--seeds", "1,1"], "duplicate seeds"),
    (["--figure", "2", "--seeds", "x"], "malformed seeds"),
    (["--figure", "2", "--max-concurrent", "0"], "--max-concurrent must be an integer >= 1"),
    (["--figure", "2", "--tracking-uri", "ftp://x"], "unsupported --tracking-uri 'ftp://x'"),
    (["--figure", "2", "--variants", "MLP-9"],
     "unknown --variants 'MLP-9' for figure2 (profile quick); valid choices: MLP-1, MLP-2, MLP-4, MLP-8, D2RL-4"),
    (["--figure", "2", "--variants", "MLP-2,,MLP-8"], "malformed --variants 'MLP-2,,MLP-8'"),
    (["--figure", "2", "--variants", "MLP-8,MLP-8"], "duplicate labels in --variants 'MLP-8,MLP-8'"),
    (["--all", "--variants", "MLP-8"], "--variants picks variants of one artifact"),
])
def test_bad_input_exit_2(tmp_path, argv, pattern):
    rc, out, err = _run([*argv, "--dry-run"], tmp_path)
    assert rc == 2 and pattern in err
    rc, out, err = _run(argv, tmp_path)
    assert rc == 2 and pattern in err
    assert not (tmp_path / "results").exists()


@pytest.mark.parametrize("argv", [[], ["--table", "1", "--figure", "2"], ["--figure", "2", "--max-concurrent", "x"]])
def test_bad_arguments_exit_2(argv, capsys):
    with pytest.raises(SystemExit) as e:
        _parse(argv)
    assert e.value.code == 2


def test_refuses_unbuilt_before_launch(tmp_path):
    """An artifact none of whose trials can be built is refused before launch, listing each missing piece (one
    with some buildable trials runs those: tests/test_experiments.py)."""
    import yaml

    raw = yaml.safe_load((REPO / "experiments" / "figure2.yaml").read_text())
    raw["name"], raw["variants"][0]["algo"] = "figure90", "future_algo"
    raw["variants"][1:], raw["hyperparameters"] = [], []
    raw["baseline"] = raw["treatment"] = raw["variants"][0]["label"]
    raw.pop("comparisons", None)
    exp = tmp_path / "exp"
    exp.mkdir()
    (exp / "figure90.yaml").write_text(yaml.safe_dump(raw))
    rc, out, err = _run(["--figure", "90", "--profile", "smoke", "--experiments-dir", str(exp)], tmp_path)
    assert rc == 2 and "figure90 cannot run yet" in err
    for piece in E.load("figure90", exp).missing("smoke"):
        assert piece in err
    assert "'future_algo' is not built yet" in err
    assert not (tmp_path / "results").exists()


def test_skips_finished_and_packs_the_rest(tmp_path):
    """Runs FINISHED in MLflow are not planned again; a partly finished cell runs only its other seeds."""
    from mlflow.tracking import MlflowClient

    uri = f"sqlite:///{tmp_path / 'results' / 'mlflow.db'}"
    (tmp_path / "results").mkdir()
    client = MlflowClient(uri)
    exp = client.create_experiment("d2rl")
    f2 = E.load("figure2")
    by_label = {t.variant.label: t for t in f2.trials("paper")}
    done = [(by_label["MLP-2"], s) for s in range(5)] + [(by_label["MLP-1"], 0), (by_label["MLP-1"], 1)]
    for t, s in done:
        run = client.create_run(exp, tags={"config_hash": identity.member_hash(t.cfg, s)})
        client.set_terminated(run.info.run_id, "FINISHED")
    failed = client.create_run(exp, tags={"config_hash": identity.member_hash(by_label["MLP-4"].cfg, 0)})
    client.set_terminated(failed.info.run_id, "FAILED")
    args = _parse(["--figure", "2", "--profile", "paper", "--dry-run", "--results-dir", str(tmp_path / "results")])
    plan = sweep.make_plan(args)
    units = {u.trial.variant.label: u.cfg.seeds for u in plan.units}
    assert "MLP-2" not in units and units["MLP-1"] == (2, 3, 4) and units["MLP-4"] == (0, 1, 2, 3, 4)
    assert plan.items[0].finished == 7
    reasons = store.failed_runs(store.runs_by_hash(uri, "d2rl"), {identity.member_hash(by_label["MLP-4"].cfg, 0),
                                                                  identity.member_hash(by_label["MLP-2"].cfg, 0)})
    assert [r[1] for r in reasons] == [failed.info.run_id]


def test_live_view_text():
    f4 = E.load("figure4")
    units = [sweep.Unit(t, t.cfg, sweep.estimate(t.cfg)) for t in f4.trials("smoke")]
    view = sweep.LiveView(units, 1, out=io.StringIO())
    view.started[0] = view.t0
    view.done[0] = view.t0 + 2.0
    view.started[1] = view.t0 + 2.0
    text = view.text()
    assert text.startswith("trials: 1/8 done, 1 running, 6 pending") and "ETA" in text


@pytest.mark.slow
def test_smoke_table_end_to_end_then_skip(tmp_path):
    """Table 3 (Figure 4's TD3 runs) at the smoke profile through Ray; a second call creates nothing."""
    from mlflow.tracking import MlflowClient

    results = tmp_path / "results"
    env = {**os.environ, "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0"}
    env.pop("MLFLOW_TRACKING_URI", None)
    cmd = [sys.executable, "-m", "d2rl.sweep", "--table", "3", "--profile", "smoke", "--results-dir", str(results)]
    first = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)
    assert first.returncode == 0, first.stdout[-3000:] + first.stderr[-3000:]
    assert "finished: 8/8 runs" in first.stdout and "trials: 8/8 done" in first.stdout

    client = MlflowClient(f"sqlite:///{results / 'mlflow.db'}")
    exp = client.get_experiment_by_name("d2rl")
    runs = client.search_runs([exp.experiment_id])
    hashes = E.load("table3").member_hashes("smoke")
    assert {r.data.tags["config_hash"] for r in runs} == set(hashes)
    assert all(r.info.status == "FINISHED" for r in runs)
    assert {(r.data.tags["artifact"], r.data.tags["profile"]) for r in runs} == {("figure4", "smoke")}
    ids = sorted(r.info.run_id for r in runs)

    second = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert second.returncode == 0, second.stderr[-3000:]
    assert "nothing to run" in second.stdout and "MLflow: 8 finished" in second.stdout
    assert sorted(r.info.run_id for r in client.search_runs([exp.experiment_id])) == ids
    assert not (tmp_path / "mlruns").exists()  # artifacts go beside the store, not into the cwd

    # ---- then plot: Table 3 (srank) and Figure 4 (its curves) from the same runs ----------------
    from analysis.cli import main as plot_main

    out = tmp_path / "plots"
    uri = f"sqlite:///{results / 'mlflow.db'}"
    for artifact in ("table3", "figure4"):
        assert plot_main(["all", "--profile", "smoke", "--tracking-uri", uri, "--out", str(out),
                          "--artifact", artifact, "--reps", "50"]) == 0
    for name in ("table3.md", "table3.tex", "figure4.png", "figure4.pdf", "runs.csv", "CLAIMS.md"):
        assert (out / name).stat().st_size > 0, name
    table = (out / "table3.md").read_text()
    assert "features" in table and "weights" in table
    ours = table.split("## Paper")[0]  # our runs first; the paper's printed values follow in their own block
    rows = [line for line in ours.splitlines() if line.startswith(("| Q-network", "| Policy"))]
    assert len(rows) == 4 and all(any(ch.isdigit() for ch in r.split("|", 3)[-1]) for r in rows), rows
    import pandas as pd

    df = pd.read_csv(out / "runs.csv")
    assert set(df["run"]) == set(ids) and set(df["artifact"]) == {"figure4"}
    assert {"eval/return", "srank/q_features"} <= set(df["metric"])


def test_finished_in_a_committed_table_counts_as_done(tmp_path):
    """`--finished-in runs.csv`: a run FINISHED in the committed table is not planned again (its store is gone),
    one RUNNING or FAILED there is; a file that is not a runs.csv is refused with its name."""
    t, u = E.load("figure2").trials("smoke")[:2]
    done, running = identity.member_hash(t.cfg, t.cfg.seeds[0]), identity.member_hash(u.cfg, u.cfg.seeds[0])
    table = tmp_path / "runs.csv"
    table.write_text("run,config_hash,status,step,metric,value\n"
                     f"r1,{done},FINISHED,600,eval/return,1.0\n"
                     f"r2,{running},RUNNING,300,eval/return,0.5\n")
    rc, base, _ = _run(["--figure", "2", "--profile", "smoke", "--dry-run"], tmp_path)
    rc2, out, _ = _run(["--figure", "2", "--profile", "smoke", "--dry-run", "--finished-in", str(table)], tmp_path)
    assert rc == rc2 == 0
    n = int(base.split("to run: ")[1].split(" trials, ")[1].split(" runs")[0])
    assert f"trials, {n - 1} runs" in out.split("to run: ")[1] and f"1 finished in {table}" in out

    for bad, why in ((tmp_path / "nope.csv", "no such file"), (REPO / "README.md", "lacks column(s)")):
        rc, _, err = _run(["--figure", "2", "--profile", "smoke", "--dry-run", "--finished-in", str(bad)], tmp_path)
        assert rc == 2 and str(bad) in err and why in err


def test_committed_evidence_table_still_matches_the_declared_runs(tmp_path):
    """Figure 6a's evidence profile shares Neither and Both with Figure 2's committed runs: with the committed
    table they count as done (their identities have not drifted), and nothing of them is planned again."""
    table = REPO / "results" / "evidence" / "runs.csv"
    in_table = store.finished_in_table(table)
    art = E.load("figure6a")
    hashes = {label: {identity.member_hash(t.cfg, s) for s in t.cfg.seeds}
              for t in art.trials("evidence") for label in [t.variant.label]}
    assert hashes["Neither"] <= in_table and hashes["Both"] <= in_table
    done = sum(len(h & in_table) for h in hashes.values())
    rc, out, _ = _run(["--figure", "6a", "--profile", "evidence", "--dry-run", "--finished-in", str(table)], tmp_path)
    assert rc == 0 and f"{done} finished in" in out
    planned = out.split("to run: ")[1].split("total to run")[0]
    assert "Neither" not in planned and "Both" not in planned
