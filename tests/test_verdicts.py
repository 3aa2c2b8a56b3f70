"""The verdict engine on small synthetic tables: only envs where the baseline has learned decide, scores sit on
fixed anchors (the floor, a declared reference), a variant added to an artifact moves no other verdict, claim 6
reads the weight srank once the weights have moved, and the one ledger shows its evidence."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest
import yaml
from test_analysis import FakeArtifact
from test_analysis_rules import ANT, HOP, SEEDS5, V, grid, prof, table

from analysis import claims, load, stats
from analysis.floor import Floor
from analysis.verdicts import NOT_DECIDABLE, combine
from d2rl import experiments as E
from d2rl.config import ConfigError
from d2rl.experiments.artifact import Reference

REPO = Path(__file__).resolve().parent.parent
CHEETAH, CARTPOLE = "dmc:cheetah-run", "dmc:cartpole-swingup"
NOT_LEARNED = "baseline `SAC` scores 10.0, the do-nothing policy 990.0"


def _fig3() -> dict:
    return {"figure3": FakeArtifact("figure3", "figure", claims=[2], envs=[ANT, HOP], profiles=prof())}


def _claim(df, arts, n, **kw):
    res, ev = claims.evaluate(df, arts, "quick", reps=400, only=[n], **kw)
    return res[0]


# ---- decidability --------------------------------------------------------------------------------------------
def test_an_env_whose_baseline_has_not_learned_is_left_out_of_a_pooled_sub_test():
    # D2RL wins on Hopper, loses on Ant: pooled, the two cancel; with Ant not decidable only Hopper decides
    df = table(grid({("SAC", ANT): 50, ("SAC-D2RL", ANT): 10, ("SAC", HOP): 10, ("SAC-D2RL", HOP): 50}))
    assert _claim(df, _fig3(), 2).verdict == stats.INCONCLUSIVE
    r = _claim(df, _fig3(), 2, decidable={("figure3", ANT): NOT_LEARNED, ("figure3", HOP): None})
    assert r.verdict == stats.SUPPORTED, [t.line() for t in r.tests]
    (t,) = r.tests
    assert "over 1 env(s)" in t.text and t.left_out == {ANT: NOT_LEARNED}
    assert f"left out, not decidable at this budget: Ant-v5: {NOT_LEARNED}" in t.line()
    assert "not decidable at this budget and left out: Ant-v5" in claims.verdict_sentence(r)


def test_a_claim_with_no_decidable_env_is_not_decidable_never_not_supported():
    df = table(grid({("SAC", ANT): 50, ("SAC-D2RL", ANT): 10, ("SAC", HOP): 50, ("SAC-D2RL", HOP): 10}))
    assert _claim(df, _fig3(), 2).verdict == stats.NOT_SUPPORTED  # reversed on both, were they decidable
    r = _claim(df, _fig3(), 2, decidable={("figure3", ANT): NOT_LEARNED, ("figure3", HOP): NOT_LEARNED})
    assert r.verdict == NOT_DECIDABLE and r.tests[0].verdict == NOT_DECIDABLE and r.tests[0].interval is None
    sentence = claims.verdict_sentence(r)
    assert sentence.startswith(NOT_DECIDABLE) and NOT_LEARNED in sentence
    # an env missing from the floor check does not decide either
    r = _claim(df, _fig3(), 2, decidable={("figure3", ANT): NOT_LEARNED})
    assert r.verdict == NOT_DECIDABLE and "no floor check" in r.tests[0].text


def test_a_claim_waiting_only_for_runs_names_the_sub_tests_without_data():
    """Claim 1 with MLP-1 run and MLP-8 not: the verdict gives the decided interval and names what has no runs."""
    fig2 = FakeArtifact("figure2", "figure", claims=[1], variants=[V("MLP-1", "mlp", 1), V("MLP-2", "mlp", 2),
                                                                    V("MLP-8", "mlp", 8)],
                        baseline="MLP-2", treatment="MLP-8", envs=[ANT], profiles=prof())
    r = _claim(table(grid({("MLP-2", ANT): 100, ("MLP-1", ANT): 10})), {"figure2": fig2}, 1)
    assert r.verdict == stats.INCONCLUSIVE, [t.line() for t in r.tests]
    sentence = claims.verdict_sentence(r)
    assert "P(MLP-2 > MLP-1) 1.00 [" in sentence, sentence
    assert "(null 0.5) beyond the null, but no data yet for P(MLP-2 > MLP-8)" in sentence, sentence


def test_a_verdict_keeps_its_decided_sub_tests_beside_an_open_one_on_too_few_seeds():
    """Claim 1 with MLP-1 decided, MLP-8 at 1 seed and MLP-4 without runs: the sentence gives all three, and a
    1-seed cell estimates no number of seeds (its variance is unmeasured), nor gets an area interval."""
    fig2 = FakeArtifact("figure2", "figure", claims=[1], variants=[V("MLP-1", "mlp", 1), V("MLP-2", "mlp", 2),
                                                                    V("MLP-4", "mlp", 4), V("MLP-8", "mlp", 8)],
                        baseline="MLP-2", treatment="MLP-8", envs=[ANT], profiles=prof())
    runs = grid({("MLP-2", ANT): 100, ("MLP-1", ANT): 10}, steps=(1000, 2000))
    runs |= grid({("MLP-8", ANT): 102}, seeds=[0], steps=(1000, 2000))
    r = _claim(table(runs), {"figure2": fig2}, 1)
    assert r.verdict == stats.INCONCLUSIVE, [t.line() for t in r.tests]
    sentence = claims.verdict_sentence(r)
    assert "P(MLP-2 > MLP-8) " in sentence and "includes its null" in sentence, sentence
    assert "under 3 seeds in a cell, too few to estimate how many would decide it" in sentence, sentence
    assert "seeds per cell would decide it" not in sentence, sentence
    assert "; P(MLP-2 > MLP-1) 1.00 [" in sentence, sentence
    assert "(null 0.5) beyond the null, but no data yet for P(MLP-2 > MLP-4)" in sentence, sentence
    (t8,) = [t for t in r.tests if "MLP-8" in t.text]
    assert t8.n == 1 and t8.needed is None and "too few to estimate how many would decide it" in t8.line()
    assert "1 curve(s) in a cell, too few for an interval" in t8.line(), t8.line()
    # a bootstrap over one seed has zero width: it excludes nothing at 95%, and neither line says it does
    assert t8.rules_out() == "" and "too few for its interval to hold at 95%" in t8.line(), t8.line()
    assert "excluded at 95%" not in t8.line() and "excluded at 95%" not in sentence, sentence


def test_a_phrase_every_open_sub_test_shares_is_said_once():
    """Claim 1 with MLP-1 and MLP-8 each tied with MLP-2 on 3 seeds: both intervals span [0, 1], and the sentence
    says once that neither excludes any probability of improvement; the per-sub-test lines still say it each."""
    fig2 = FakeArtifact("figure2", "figure", claims=[1], variants=[V("MLP-1", "mlp", 1), V("MLP-2", "mlp", 2),
                                                                    V("MLP-8", "mlp", 8)],
                        baseline="MLP-2", treatment="MLP-8", envs=[ANT], profiles=prof())
    runs = grid({("MLP-2", ANT): 100}, spread=30.0)
    runs |= grid({("MLP-1", ANT): 100, ("MLP-8", ANT): 100}, seeds=[0, 1, 2], spread=60.0)
    r = _claim(table(runs), {"figure2": fig2}, 1)
    assert r.verdict == stats.INCONCLUSIVE and all(t.interval.hi >= 1.0 for t in r.tests), [t.line() for t in r.tests]
    sentence = claims.verdict_sentence(r)
    assert "include their null (each excludes no probability of improvement);" in sentence, sentence
    assert sentence.count("probability of improvement") == 1, sentence
    assert all("(it excludes no probability of improvement;" in t.line() for t in r.tests)


def test_an_interval_beyond_its_null_on_one_seed_is_not_said_to_include_it():
    """Claim 8 with D2RL-8 at 1 seed: its interval excludes 0, yet at 1 seed it decides nothing. The sentence says
    both, with the two artifacts' shared budget given once."""
    from test_analysis_rules import _claim8_arts

    runs = grid({("D2RL-4", ANT): 100, ("MLP-2", ANT): 100, ("MLP-8", ANT): 90})
    runs |= grid({("D2RL-8", ANT): 10}, seeds=[0])
    r = _claim(table(runs), _claim8_arts(), 8)
    (t,) = r.tests
    assert r.verdict == stats.INCONCLUSIVE and t.n == 1 and not t.interval.lo <= 0 <= t.interval.hi, t.line()
    sentence = claims.verdict_sentence(r)
    assert "includes its null" not in sentence, sentence
    assert "excludes its null, but on under 3 seeds in a cell, too few for a verdict" in sentence, sentence
    assert "figure6b: " not in sentence.split(":")[0] and sentence.count(t.budget) == 1, sentence


def test_claim8_gives_one_budget_when_its_two_artifacts_have_different_seeds():
    """Claim 8 with MLP-8 at 2 seeds and D2RL-8 at 1: the sentence gives one budget, the seeds per cell over the
    cells of both artifacts, not each artifact's budget by name."""
    from test_analysis_rules import _claim8_arts

    runs = grid({("D2RL-4", ANT): 100, ("MLP-2", ANT): 100})
    runs |= grid({("MLP-8", ANT): 90}, seeds=[0, 1]) | grid({("D2RL-8", ANT): 10}, seeds=[0])
    r = _claim(table(runs), _claim8_arts(), 8)
    (t,) = r.tests
    assert t.budget.startswith("2,000 environment steps, 1–5 seeds per cell"), t.budget
    sentence = claims.verdict_sentence(r)
    assert sentence.startswith(f"inconclusive at {t.budget}: "), sentence
    assert "figure6b: " not in sentence and "figure2: " not in sentence, sentence


def test_an_artifact_without_the_profile_is_not_named_as_waiting_for_data():
    """Figure 4 not declared at this profile never gets runs there: the sentence names nothing as "no data yet"."""
    fig4 = FakeArtifact("figure4", "figure", claims=[2], envs=[HOP], profiles=prof(name="paper"))
    df = table(grid({("SAC", ANT): 100, ("SAC-D2RL", ANT): 101, ("SAC", HOP): 100, ("SAC-D2RL", HOP): 101},
                    spread=3.0))
    r = _claim(df, {**_fig3(), "figure4": fig4}, 2)
    assert r.verdict == stats.INCONCLUSIVE and any(t.verdict == stats.NOT_TESTED for t in r.tests), \
        [t.line() for t in r.tests]
    assert "no data yet" not in claims.verdict_sentence(r), claims.verdict_sentence(r)


def test_combining_leaves_not_decidable_sub_tests_out():
    assert combine([NOT_DECIDABLE, stats.SUPPORTED]) == stats.SUPPORTED
    assert combine([NOT_DECIDABLE, stats.NOT_TESTED]) == NOT_DECIDABLE
    assert combine([NOT_DECIDABLE, stats.INCONCLUSIVE]) == stats.INCONCLUSIVE
    assert combine([stats.NOT_TESTED]) == stats.NOT_TESTED


def test_claim8_needs_both_artifacts_baselines_to_have_learned():
    from test_analysis_rules import _claim8_arts

    df = table(grid({("D2RL-4", ANT): 100, ("D2RL-8", ANT): 90, ("MLP-2", ANT): 100, ("MLP-8", ANT): 10}))
    assert _claim(df, _claim8_arts(), 8).verdict == stats.SUPPORTED
    r = _claim(df, _claim8_arts(), 8, decidable={("figure6b", ANT): None, ("figure2", ANT): NOT_LEARNED})
    assert r.verdict == NOT_DECIDABLE and "figure2: " + NOT_LEARNED in r.tests[0].text


# ---- anchors -------------------------------------------------------------------------------------------------
def _ref(env: str, value: float, step=None, metric: str = "eval/return") -> Reference:
    return Reference(env, step, value, f"a published score for {env}", metric)


def _floor(value: float) -> Floor:
    return Floor(value, "do-nothing", value - 50.0, value)


def test_scores_sit_on_the_floor_and_the_declared_reference():
    art = FakeArtifact("figure3", "figure", envs=[ANT, HOP, CHEETAH], profiles=prof())
    art.references = {ANT: {"final": _ref(ANT, 1100.0)},
                      HOP: {"final": _ref(HOP, 9999.0), 2000: _ref(HOP, 600.0, 2000)}}
    df = table(grid({(v, e): lvl for v, lvl in (("SAC", 300.0), ("SAC-D2RL", 500.0)) for e in (ANT, HOP, CHEETAH)},
                    spread=0.0))
    ctx = claims.context(df, art, "quick", 100, floors={ANT: _floor(100.0), HOP: _floor(200.0)})
    sc = ctx.scores(2000).set_index(["variant", "env", "seed"])["norm"]
    assert sc[("SAC", ANT, 0)] == pytest.approx((300 - 100) / 1000)            # floor 100, reference 1100
    assert sc[("SAC-D2RL", HOP, 0)] == pytest.approx((500 - 200) / 400)        # a reference at the step wins
    assert sc[("SAC-D2RL", CHEETAH, 0)] == pytest.approx(0.5)                  # DM Control: its own 0-1000
    assert "published score at the end of training" in ctx.anchor(ANT, "eval/return", 2000).upper_from
    assert "do-nothing floor" in ctx.anchor(ANT, "eval/return", 2000).lower_from
    # no reference: the best run of the baseline (never of another variant), said so
    art.references = {}
    ctx = claims.context(df, art, "quick", 100, floors={ANT: _floor(100.0)})
    a = ctx.anchor(ANT, "eval/return", 2000)
    assert (a.lower, a.upper) == (100.0, 300.0) and "best run of baseline `SAC`" in a.upper_from
    # the paper's printed score at that step comes before the fallback
    art.paper_values = {2000: {ANT: {"SAC": {"mean": 700}, "SAC-D2RL": 900}}}
    assert claims.context(df, art, "quick", 100, floors={ANT: _floor(100.0)}).anchor(ANT, "eval/return", 2000).upper \
        == 900.0


def test_a_variant_added_to_an_artifact_leaves_the_others_verdicts_unchanged():
    """Claim 3 (normalised differences) and claim 10 (the highest IQM) on Gym (floor and reference) and DM Control
    (its own scale): a new variant far above and below the others changes none of the other sub-tests."""
    pair = [V("SAC", "mlp", 2), V("SAC-D2RL", "d2rl", 4)]
    extra = V("SAC-ResNet", "resnet", 4)
    levels = {("SAC", e): {1000: 100.0, 2000: 300.0} for e in (ANT, CHEETAH)} | {
        ("SAC-D2RL", e): {1000: 160.0, 2000: 330.0} for e in (ANT, CHEETAH)}
    wild = {("SAC-ResNet", e): {1000: -900.0, 2000: 5000.0} for e in (ANT, CHEETAH)}

    def run(variants, per):
        art = FakeArtifact("table1", "table", claims=[3, 10], variants=variants, envs=[ANT, CHEETAH],
                           profiles=prof(score_steps=[1000, 2000]))
        art.references = {ANT: {"final": _ref(ANT, 4372.44)}}
        df = table(grid({k: 0 for k in per}, steps=(1000, 2000), per_step=per, spread=7.0))
        res, ev = claims.evaluate(df, {"table1": art}, "quick", reps=300, floors={"table1": {ANT: _floor(-50.0)}})
        return {r.number: r for r in res}, ev["table1"], df

    before, ev_before, df_before = run(pair, levels)
    after, ev_after, df_after = run(pair + [extra], levels | wild)
    key = lambda t: (t.label, t.interval, t.verdict)  # noqa: E731
    assert [key(t) for t in before[3].tests] == [key(t) for t in after[3].tests]
    assert before[3].verdict == after[3].verdict
    iqm = lambda ev: {label: iv for label, iv, _, _ in ev.iqm}  # noqa: E731
    assert iqm(ev_after)["SAC"] == iqm(ev_before)["SAC"] and iqm(ev_after)["SAC-D2RL"] == iqm(ev_before)["SAC-D2RL"]
    winner = next(t for t in after[10].tests if "P(SAC-ResNet > SAC-D2RL)" in t.text)
    assert winner.interval is not None  # the new best wins the race; the others' scores did not move
    # the test can fail: min-max over the artifact's runs would have rescaled SAC's scores
    minmax = lambda df: stats.normalize(df[df["metric"] == "eval/return"].rename(  # noqa: E731
        columns={"config_hash": "variant"}).assign(variant=lambda d: d["variant"].str.split("|").str[0]))
    assert not minmax(df_before).query("variant == 'SAC'")["norm"].reset_index(drop=True).equals(
        minmax(df_after).query("variant == 'SAC'")["norm"].reset_index(drop=True))


# ---- references in experiment files ----------------------------------------------------------------------------
def _write(tmp_path: Path, references) -> Path:
    raw = yaml.safe_load((REPO / "experiments" / "figure2.yaml").read_text())
    raw["references"] = references
    (tmp_path / "figure2.yaml").write_text(yaml.safe_dump(raw, sort_keys=False))
    return tmp_path


def test_references_are_read_from_the_experiment_file(tmp_path):
    good = {"gym:Ant-v5": {"final": {"value": 4372.44, "source": "TD3 paper, Table 1"},
                           30000: {"value": 2000, "source": "a curve at 30K"}}}
    art = E.load("figure2", _write(tmp_path, good))
    assert art.references["gym:Ant-v5"]["final"] == Reference("gym:Ant-v5", None, 4372.44, "TD3 paper, Table 1",
                                                              "eval/return")
    assert art.references["gym:Ant-v5"][30000].step == 30000
    assert E.load("figure2").references["gym:Ant-v5"]["final"].value == 4372.44  # the committed declaration


@pytest.mark.parametrize("refs, field, says", [
    ({"gym:Hopper-v5": {"final": {"value": 1.0, "source": "x"}}}, r"references\.gym:Hopper-v5",
     "not one of envs: gym:Ant-v5"),
    ({"gym:Ant-v5": {12345: {"value": 1.0, "source": "x"}}}, r"references\.gym:Ant-v5\.12345",
     "not a score step of gym:Ant-v5 in any profile; valid choices: final, 600, 16000, 30000, 1000000"),
    ({"gym:Ant-v5": {"final": {"value": 1.0}}}, r"references\.gym:Ant-v5\.final", r"missing key\(s\) \['source'\]"),
    ({"gym:Ant-v5": {"final": {"value": "high", "source": "x"}}}, r"references\.gym:Ant-v5\.final\.value",
     "expected a number"),
    ({"gym:Ant-v5": {"final": {"value": 1.0, "source": "x", "metric": "eval/success"}}},
     r"references\.gym:Ant-v5\.final\.metric", "not one of metrics"),
])
def test_a_bad_reference_names_its_field(tmp_path, refs, field, says):
    with pytest.raises(ConfigError, match=rf"figure2\.yaml: {field}: .*{says}"):
        E.load("figure2", _write(tmp_path, refs))


def test_a_bad_reference_exits_2_from_the_cli(tmp_path, monkeypatch, capsys):
    from analysis import cli

    folder = tmp_path / "exp"
    folder.mkdir()
    _write(folder, {"gym:Ant-v5": {"final": {"value": 1.0}}})
    monkeypatch.setenv("D2RL_EXPERIMENTS_DIR", str(folder))
    assert cli.main(["claims", "--profile", "evidence", "--from-csv", str(tmp_path / "runs.csv")]) == 2
    assert "references.gym:Ant-v5.final: missing key(s) ['source']" in capsys.readouterr().err


# ---- claim 6: the weight srank, once the weights have moved ---------------------------------------------------
SRANKS = ("srank/q_weights", "srank/policy_weights", "srank/q_features", "srank/policy_features")


def _table3():
    variants = [V("TD3", "mlp", 2, "td3"), V("TD3-D2RL", "d2rl", 4, "td3")]
    art = FakeArtifact("table3", "table", claims=[6], variants=variants, baseline="TD3", treatment="TD3-D2RL",
                       metric="srank/policy_features", envs=[ANT, HOP], profiles=prof())
    return {"table3": art}


def _sranks(init: float, trained: dict[str, float], features_reversed: bool = True, log_init: bool = True):
    parts = []
    for m in SRANKS:
        levels = dict(trained)
        if "features" in m and features_reversed:
            levels = {"TD3": trained["TD3-D2RL"], "TD3-D2RL": trained["TD3"]}
        pts = {(v, e, s): ({0: init + 0.3 * (s % 2)} if log_init else {}) | {2000: levels[v] + 0.5 * s}
               for v in levels for e in (ANT, HOP) for s in SEEDS5}
        parts.append(table(pts, metric=m))
    return pd.concat(parts, ignore_index=True)


def test_claim6_is_decided_by_the_weight_srank_once_the_weights_have_moved():
    r = _claim(_sranks(57.0, {"TD3": 40.0, "TD3-D2RL": 50.0}), _table3(), 6)
    assert r.verdict == stats.SUPPORTED, [t.line() for t in r.tests]
    deciding = [t for t in r.tests if t.decides]
    assert {t.name.split("[")[1] for t in deciding} == {"srank/q_weights]", "srank/policy_weights]"}
    reported = [t for t in r.tests if not t.decides]
    assert len(reported) == 2 and all(t.verdict == stats.NOT_SUPPORTED for t in reported)  # reversed, not deciding


def test_claim6_is_not_decidable_while_the_weights_sit_at_their_initialisation():
    # trained sranks within the seed-to-seed spread of the srank at step 0: the weights have not moved
    df = _sranks(57.0, {"TD3": 56.0, "TD3-D2RL": 57.0})
    r = _claim(df, _table3(), 6)
    assert r.verdict == NOT_DECIDABLE, [t.line() for t in r.tests]
    assert "has not moved from initialisation" in r.tests[0].text
    # the srank at initialisation from the fresh nets' table when the runs did not log step 0
    late = _sranks(57.0, {"TD3": 40.0, "TD3-D2RL": 50.0}, log_init=False)
    assert _claim(late, _table3(), 6).verdict == NOT_DECIDABLE  # nothing to compare with
    init = pd.DataFrame([{"env": e, "variant": v, "seed": s, "metric": m, "value": 57.0}
                         for e in (ANT, HOP) for v in ("TD3", "TD3-D2RL") for s in SEEDS5 for m in SRANKS])
    assert _claim(late, _table3(), 6, init_srank=init).verdict == stats.SUPPORTED


# ---- one ledger that shows its evidence ------------------------------------------------------------------------
def test_an_artifact_in_a_folder_of_its_own_is_read_into_the_one_ledger(tmp_path):
    variants = [V("MLP-2", "mlp", 2), V("SimBa", "simba", 1)]
    modern = FakeArtifact("modern", "figure", claims=[10], variants=variants, baseline="MLP-2", treatment="SimBa",
                          envs=[ANT, HOP], profiles=prof())
    arts = _fig3() | {"modern": modern}
    main = table(grid({("SAC", ANT): 10, ("SAC-D2RL", ANT): 50, ("SAC", HOP): 10, ("SAC-D2RL", HOP): 50}))
    load.write_runs_csv(table(grid({("MLP-2", ANT): 10, ("SimBa", ANT): 90, ("MLP-2", HOP): 10,
                                    ("SimBa", HOP): 90})), tmp_path / "modern")
    assert claims.evaluate(main, arts, "quick", reps=200, only=[10])[0][0].verdict == stats.NOT_TESTED
    both = claims.runs_beside(main, arts, "quick", [tmp_path])
    assert claims.evaluate(both, arts, "quick", reps=200, only=[10])[0][0].verdict == stats.SUPPORTED
    text = claims.write_claims_and_plots(main, arts, "quick", tmp_path / "out", reps=200,
                                         beside=[tmp_path])[0].read_text()
    assert "| 10 | supported | modern |" in text and "| 2 | supported | figure3 |" in text
    # each claim shows its rliable plot and the figure it reads, by relative links
    assert "![claim 2: rliable intervals](rliable/claim2-poi.png)" in text
    assert "![figure3: Fake artifact](figure3.png)" in text
    assert (tmp_path / "out" / "rliable" / "claim2-poi.png").is_file()


def test_the_ledger_inlines_the_table_a_claim_reads_and_states_the_rule(tmp_path):
    art = FakeArtifact("table9", "table", claims=[2], envs=[ANT, HOP], profiles=prof())
    df = table(grid({("SAC", ANT): 10, ("SAC-D2RL", ANT): 50, ("SAC", HOP): 10, ("SAC-D2RL", HOP): 50}))
    text = claims.write_claims_and_plots(df, {"table9": art}, "quick", tmp_path, reps=200, plots=False,
                                         floor_table=pd.DataFrame(columns=["env", "policy", "seed", "episodes",
                                                                           "metric", "value"]))[0].read_text()
    assert "<details open><summary>table9" in text
    assert "#### Fake artifact: scores at 2K steps (profile `quick`)" in text  # the title states the budget
    assert "| Ant-v5 |" in text.split("## Claim 2")[1]
    assert f"A claim with no decidable env is `{NOT_DECIDABLE}`, never `not supported`" in text
    assert "no floor check covers `table9`" in text  # a fake declares no baseline trials to check
