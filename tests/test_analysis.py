"""analysis/: tables, figures, rliable statistics and claims from a synthetic long table, and a
round trip through a real (temporary SQLite) MLflow store and the d2rl-plot CLI."""

from __future__ import annotations

import sys
import types
from dataclasses import dataclass, field

import pandas as pd
import pytest

from analysis import claims, figures, stats, tables
from analysis.load import COLUMNS
from analysis.select import budget, missing, select

ENVS = ["gym:Ant-v5", "gym:Hopper-v5"]
SEEDS = [0, 1, 2]
STEPS = [1000, 2000]


# ---- a fake of d2rl.experiments' interface ----------------------------------------------------
@dataclass(frozen=True)
class FakeVariant:
    label: str
    algo: str
    obs: str
    policy_arch: str
    policy_depth: int
    q_arch: str
    q_depth: int


@dataclass(frozen=True)
class FakeProfile:
    name: str
    steps: int
    seeds: list[int]
    policy_width: int
    q_width: int
    eval_every: int
    score_steps: list[int]


MLP = FakeVariant("SAC", "sac", "states", "mlp", 2, "mlp", 2)
D2RL = FakeVariant("SAC-D2RL", "sac", "states", "d2rl", 4, "d2rl", 4)


@dataclass
class FakeArtifact:
    name: str
    kind: str
    title: str = "Fake artifact"
    claims: list[int] = field(default_factory=lambda: [2])
    variants: list[FakeVariant] = field(default_factory=lambda: [MLP, D2RL])
    baseline: str = "SAC"
    treatment: str = "SAC-D2RL"
    envs: list[str] = field(default_factory=lambda: list(ENVS))
    metric: str = "eval/return"
    paper_values: dict | None = None
    profiles: dict = field(default_factory=lambda: {
        "quick": FakeProfile("quick", 2000, SEEDS, 256, 256, 1000, [1000, 2000])})

    def profile(self, name: str) -> FakeProfile:
        if name not in self.profiles:
            raise KeyError(f"unknown profile {name!r}; valid: {', '.join(self.profiles)}")
        return self.profiles[name]

    def member_hashes(self, profile_name: str) -> dict[str, tuple[str, str, int]]:
        self.profile(profile_name)
        return {hash_of(v.label, e, s): (v.label, e, s) for v in self.variants for e in self.envs
                for s in self.profile(profile_name).seeds}


def hash_of(variant: str, env: str, seed: int) -> str:
    return f"{variant}|{env}|{seed}"


def value(variant: str, env: str, seed: int, step: int, gap: float) -> float:
    """Known values: 10·seed + step/100 (+100 on Hopper), plus ``gap`` for the D2RL variant."""
    return 10.0 * seed + step / 100 + (100.0 if "Hopper" in env else 0.0) + (gap if "D2RL" in variant else 0.0)


def long_table(gap: float = 50.0, drop: tuple = (), metric: str = "eval/return") -> pd.DataFrame:
    rows = []
    for v in (MLP, D2RL):
        for e in ENVS:
            for s in SEEDS:
                if (v.label, e) in drop:
                    continue
                run = f"run-{v.label}-{e}-{s}"
                for step in STEPS:
                    if (v.label, e, step) in drop:
                        continue
                    rows.append({
                        "run": run, "artifact": "fake", "profile": "quick", "algo": v.algo, "env": e,
                        "obs": v.obs, "policy_arch": v.policy_arch, "policy_depth": v.policy_depth,
                        "q_arch": v.q_arch, "q_depth": v.q_depth, "width": 256, "seed": s,
                        "config_hash": hash_of(v.label, e, s), "status": "FINISHED", "step": step,
                        "metric": metric, "value": value(v.label, e, s, step, gap), "policy_width": 256,
                        "q_width": 256, "reason": None})
    df = pd.DataFrame(rows, columns=COLUMNS)
    for c in ("policy_depth", "q_depth", "width", "seed", "step", "policy_width", "q_width"):
        df[c] = df[c].astype("Int64")
    return df


# ---- tables -----------------------------------------------------------------------------------
def test_table_cells_bold_missing_and_latex(tmp_path):
    art = FakeArtifact("table9", "table")
    df = long_table(drop=(("SAC-D2RL", "gym:Hopper-v5"), ("SAC", "gym:Hopper-v5", 1000)))
    sel = select(df, art, "quick")
    md_path, tex_path = tables.write_table(sel, art, "quick", tmp_path)
    md, tx = md_path.read_text(), tex_path.read_text()
    # Ant at 2000 steps: SAC seeds 20, 30, 40 -> 30 ± 10; SAC-D2RL +50 -> bold 80 ± 10
    # (one precision per table: integers, as its largest mean is >= 100)
    assert "| Ant-v5 | 30 ± 10 | **80** ± 10 |" in md
    assert "| Ant-v5 | 20 ± 10 | **70** ± 10 |" in md  # the 1K block
    assert "1K step score" in md and "2K step score" in md
    # Hopper: D2RL never ran; SAC has no eval at 1000 -> dashes with the reasons
    assert "| Hopper-v5 | — (a) | — (b) |" in md and "| Hopper-v5 | **130** ± 10 | — (b) |" in md
    assert "(a) no eval at step 1,000" in md and "(b) no finished run" in md
    assert "seeds {0, 1, 2}" in md and "width 256" in md and "2,000 environment steps" in md
    assert r"\toprule" in tx and r"\bottomrule" in tx and r"\textbf{80} $\pm$ 10" in tx
    assert r"---\textsuperscript{" in tx


def test_table_ties_bold_both_and_paper_block(tmp_path):
    art = FakeArtifact("table9", "table", paper_values={100000: {"gym:Ant-v5": {"SAC": [767, 57]}}})
    sel = select(long_table(gap=0.0), art, "quick")
    md = tables.render_markdown(tables.build_table(sel, art, "quick"))
    assert "| Ant-v5 | **30** ± 10 | **30** ± 10 |" in md
    assert "printed values, not our runs" in md and "100K step score (paper)" in md and "767 ± 57" in md


def test_srank_table_rows_and_definitions():
    art = FakeArtifact("table3", "table", metric="srank/*", claims=[6])
    df = pd.concat([long_table(metric=m) for m, _, _ in tables.SRANK_ROWS], ignore_index=True)
    md = tables.render_markdown(tables.build_table(select(df, art, "quick"), art, "quick"))
    # each row says which matrix it measures: Table 3's weight rows are the width x width block on h_{L-1}
    assert "| Q-network: weights, the 256 × 256 block acting on h_{L-1} of the last hidden layer |" in md
    assert "| Policy: weights, the 256 × 256 block acting on h_{L-1} of the last hidden layer |" in md
    assert "Kumar et al. 2020" in md and "skip input x are left out" in md
    # srank: mean over seeds rounded, no SD: Ant MLP 30, D2RL 80 (bold)
    assert "| Policy: features h_L of the last hidden layer (replay batch) | 30 | **80** | 130 | **180** |" in md


# ---- figures ----------------------------------------------------------------------------------
def test_figure_files_and_curve_alignment(tmp_path):
    art = FakeArtifact("figure9", "figure")
    df = long_table(drop=(("SAC-D2RL", "gym:Hopper-v5"),))
    # seed 2 of SAC on Ant misses the 1000-step eval: curves keep only steps common to all seeds
    df = df[~((df["run"] == "run-SAC-gym:Ant-v5-2") & (df["step"] == 1000))]
    sel = select(df, art, "quick")
    c = figures.curves(sel)
    ant = c[(c["variant"] == "SAC") & (c["env"] == "gym:Ant-v5")]
    assert ant["step"].tolist() == [2000] and ant["mean"].tolist() == [30.0] and ant["n"].tolist() == [3]
    paths = figures.plot_figure(sel, art, tmp_path)
    assert [p.name for p in paths] == ["figure9.png", "figure9.pdf"]
    assert all(p.stat().st_size > 1000 for p in paths)
    assert budget(sel).seeds == (0, 1, 2)


def test_step_ticks_read_as_the_paper_writes_them():
    assert [figures.steps_tick(x) for x in (0, 500, 20_000, 100_000, 250_000, 1_000_000, 1_500_000)] == [
        "0", "500", "20K", "100K", "250K", "1M", "1.5M"]


# ---- statistics and claims --------------------------------------------------------------------
def test_rliable_iqm_and_poi():
    art = FakeArtifact("figure9", "figure")
    sc = stats.artifact_scores(select(long_table(), art, "quick"), art, "quick", 2000)
    assert sc["norm"].between(0, 1).all()
    iq_mlp, n, envs = stats.iqm(sc, "SAC", reps=300)
    iq_d2, _, _ = stats.iqm(sc, "SAC-D2RL", reps=300)
    assert n == 3 and envs == ENVS and iq_d2.point > iq_mlp.point
    assert iq_mlp.lo <= iq_mlp.point <= iq_mlp.hi
    c = stats.poi(sc, "SAC-D2RL", "SAC", "eval/return", 2000, reps=300)
    assert c.poi.point == 1.0 and c.poi.lo > 0.5 and c.verdict == stats.SUPPORTED
    rev = stats.poi(sc, "SAC", "SAC-D2RL", "eval/return", 2000, reps=300)
    assert rev.poi.hi < 0.5 and rev.verdict == stats.NOT_SUPPORTED


def test_claims_supported_inconclusive_and_not_tested(tmp_path):
    arts = {"figure3": FakeArtifact("figure3", "figure", claims=[2])}
    res, _ = claims.evaluate(long_table(gap=50.0), arts, "quick", reps=300, only=[2])
    assert res[0].verdict == stats.SUPPORTED
    res, _ = claims.evaluate(long_table(gap=0.0), arts, "quick", reps=300, only=[2])
    assert res[0].verdict == stats.INCONCLUSIVE
    path = claims.write_claims(long_table(gap=50.0).iloc[0:0], arts, "quick", tmp_path, reps=100)
    text = path.read_text()
    assert "| 2 | not tested (no runs) | figure3 |" in text
    assert "| 9 | not tested (no runs) |" in text  # no artifact declares claim 9


def test_few_seeds_do_not_crash_and_give_no_verdict():
    art = FakeArtifact("figure3", "figure")
    df = long_table()
    df = df[df["seed"] == 0]
    res, ev = claims.evaluate(df, {"figure3": art}, "quick", reps=100, only=[2])
    assert res[0].verdict == stats.INCONCLUSIVE
    assert ev["figure3"].n_missing == 8


# ---- MLflow round trip and CLI ----------------------------------------------------------------
def _log_runs(uri: str, tmp_path) -> None:
    from mlflow import MlflowClient
    from mlflow.entities import Metric

    client = MlflowClient(tracking_uri=uri)
    exp = client.create_experiment("d2rl", artifact_location=(tmp_path / "artifacts").as_uri())
    for v, status in ((MLP, "FINISHED"), (D2RL, "FAILED")):
        tags = {"algo": v.algo, "env": ENVS[0], "obs": v.obs, "policy_arch": v.policy_arch,
                "policy_depth": str(v.policy_depth), "q_arch": v.q_arch, "q_depth": str(v.q_depth),
                "policy_width": "256", "q_width": "256", "width": "256", "seed": "0",
                "config_hash": hash_of(v.label, ENVS[0], 0), "artifact": "figure3", "profile": "quick"}
        run = client.create_run(exp, tags=tags, run_name=f"{v.label}-s0")
        ms = [Metric("eval/return", value(v.label, ENVS[0], 0, s, 50.0), 1000 + s, s) for s in STEPS]
        ms.append(Metric("srank/q_features", 17.0, 2000, 2000))
        client.log_batch(run.info.run_id, metrics=ms)
        client.set_terminated(run.info.run_id, status)
    other = client.create_run(exp, tags={"profile": "full", "config_hash": "x"})
    client.set_terminated(other.info.run_id, "FINISHED")


@pytest.fixture
def fake_experiments(monkeypatch):
    import d2rl

    arts = {"figure3": FakeArtifact("figure3", "figure"), "table9": FakeArtifact("table9", "table", claims=[3])}
    mod = types.ModuleType("d2rl.experiments")
    mod.load_all = lambda: arts
    monkeypatch.setitem(sys.modules, "d2rl.experiments", mod)
    monkeypatch.setattr(d2rl, "experiments", mod, raising=False)
    return arts


def test_mlflow_round_trip_and_cli(tmp_path, fake_experiments, capsys):
    from analysis import cli, load

    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    _log_runs(uri, tmp_path)
    df = load.load_runs(uri, "d2rl", "quick")
    assert list(df.columns) == COLUMNS
    assert df["run"].nunique() == 2 and set(df["status"]) == {"FINISHED", "FAILED"}
    ev = df[(df["metric"] == "eval/return") & (df["status"] == "FINISHED")]
    assert ev["step"].tolist() == STEPS and ev["value"].tolist() == [10.0, 20.0]
    assert ev["seed"].tolist() == [0, 0] and ev["policy_depth"].tolist() == [2, 2]
    art = fake_experiments["figure3"]
    assert select(df, art, "quick")["run"].nunique() == 1
    miss = missing(df, art, "quick")
    assert len(miss) == 11 and "status FAILED" in " ".join(miss["reason"])

    out = tmp_path / "out"
    assert cli.main(["all", "--tracking-uri", uri, "--out", str(out), "--reps", "100"]) == 0
    printed = capsys.readouterr().out
    for name in ("runs.csv", "missing.csv", "figure3.png", "figure3.pdf", "table9.md", "table9.tex", "CLAIMS.md"):
        assert (out / name).is_file() and f"wrote {out / name}" in printed
    text = (out / "CLAIMS.md").read_text()
    # the FAILED D2RL run counts as a failure of its variant (the lowest score), never as absent
    assert "| 2 | inconclusive | figure3 |" in text and "1 FAILED run counted as failures" in text
    assert "10 of 12 declared runs missing, 1 FAILED" in text

    for argv, bad, choices in (
            (["tables", "--artifact", "nope"], "'nope'", "figure3, table9"),
            (["tables", "--profile", "huge"], "'huge'", "quick"),
            (["tables", "--tracking-uri", f"sqlite:///{tmp_path / 'absent.db'}"], "absent.db", "--tracking-uri")):
        code = cli.main(argv + ([] if "--tracking-uri" in argv else ["--tracking-uri", uri]))
        err = capsys.readouterr().err
        assert code == 2 and bad in err and choices in err, err
