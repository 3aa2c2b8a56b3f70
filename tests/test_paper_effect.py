"""The paper's-effect question, sample efficiency and the page of findings, on small synthetic long tables."""

from __future__ import annotations

import pandas as pd
from test_analysis import FakeArtifact, FakeProfile
from test_analysis_rules import SEEDS5, V, grid, table

from analysis import claims, efficiency, findings, paper_effect, stats
from analysis.ledger import header, verdict_sentence

CHEETAH, WALKER = "dmc:cheetah-run", "dmc:walker-walk"


def _table1(paper: dict) -> dict:
    prof = {"quick": FakeProfile("quick", 2000, SEEDS5, 64, 64, 1000, [2000])}
    art = FakeArtifact("table1", "table", claims=[3], variants=[V("SAC", "mlp", 2), V("SAC-D2RL", "d2rl", 4)],
                       envs=[CHEETAH, WALKER], profiles=prof, paper_values={2000: paper})
    return {"table1": art}


PAPER = {CHEETAH: {"SAC": {"mean": 587, "sd": 58}, "SAC-D2RL": {"mean": 721, "sd": 43}},
         WALKER: {"SAC": {"mean": 132, "sd": 43}, "SAC-D2RL": {"mean": 354, "sd": 159}}}


def _claim3(levels: dict, spread: float = 20.0):
    df = table(grid(levels, steps=(1000, 2000), spread=spread))
    res, _ = claims.evaluate(df, _table1(PAPER), "quick", reps=200, only=[3])
    return res[0]


def test_a_tie_excludes_the_papers_gain_and_a_full_baseline_has_no_headroom():
    # cheetah-run: both at ~300 (the paper: +134); walker-walk: the baseline at ~850, where +222 passes 1000
    r = _claim3({("SAC", CHEETAH): 300, ("SAC-D2RL", CHEETAH): 300, ("SAC", WALKER): 850, ("SAC-D2RL", WALKER): 860})
    answers = {e.where: e for t in r.tests for e in t.effects}
    assert answers["cheetah-run"].answer == paper_effect.EXCLUDED
    assert answers["cheetah-run"].ours.hi < 0.134 and 0 < answers["cheetah-run"].power <= 1
    assert answers["walker-walk"].answer == paper_effect.NO_HEADROOM
    pooled = next(e for w, e in answers.items() if w.startswith("pooled"))
    assert pooled.left_out == {WALKER: "no headroom"} and pooled.answer == paper_effect.EXCLUDED
    assert "721 − 587" in answers["cheetah-run"].text() and "exceeds the score's maximum 1000" in \
        answers["walker-walk"].text()
    assert r.verdict == stats.INCONCLUSIVE  # a second question: the verdict is the one against zero


def test_a_gain_like_the_papers_is_consistent_and_a_larger_one_is_above():
    r = _claim3({("SAC", CHEETAH): 300, ("SAC-D2RL", CHEETAH): 430, ("SAC", WALKER): 100, ("SAC-D2RL", WALKER): 330})
    got = {e.where: e.answer for t in r.tests for e in t.effects}
    assert got["cheetah-run"] == got["walker-walk"] == paper_effect.CONSISTENT
    r = _claim3({("SAC", CHEETAH): 100, ("SAC-D2RL", CHEETAH): 600, ("SAC", WALKER): 100, ("SAC-D2RL", WALKER): 700},
                spread=5.0)
    assert {e.answer for t in r.tests for e in t.effects} == {paper_effect.ABOVE}


def test_one_seed_of_d2rl_says_why_the_papers_effect_has_no_answer():
    runs = grid({("SAC", WALKER): 300}, steps=(1000, 2000)) | grid({("SAC-D2RL", WALKER): 500}, seeds=[0],
                                                                   steps=(1000, 2000))
    res, _ = claims.evaluate(table(runs), _table1(PAPER), "quick", reps=200, only=[3])
    (e,) = [e for t in res[0].tests for e in t.effects]
    assert e.ours is None and e.answer == paper_effect.TOO_FEW, e.text()
    assert "walker-walk, SAC-D2RL − SAC at 2,000 steps: not decided (fewer than 3 seeds): no interval yet; the " \
           "paper's +222 (354 − 132)" in e.text(), e.text()


def test_no_printed_values_asks_no_question():
    df = table(grid({("SAC", CHEETAH): 300, ("SAC-D2RL", CHEETAH): 300}, steps=(1000, 2000)))
    res, _ = claims.evaluate(df, _table1({}), "quick", reps=200, only=[3])
    assert all(not t.effects for t in res[0].tests)


def test_an_inconclusive_verdict_names_what_it_rules_out():
    r = _claim3({("SAC", CHEETAH): 300, ("SAC-D2RL", CHEETAH): 300, ("SAC", WALKER): 500, ("SAC-D2RL", WALKER): 500},
                spread=40.0)
    assert r.verdict == stats.INCONCLUSIVE
    (t,) = r.deciding
    assert f"gains above {t.interval.hi:+.3f} (normalised) are excluded at 95%" in verdict_sentence(r)
    assert "are excluded at 95%" in t.line()


def test_sample_efficiency_sees_a_faster_curve_that_ties_at_the_end():
    fast = {("SAC-D2RL", CHEETAH, s): {1000: 500.0 + s, 2000: 600.0 + s} for s in SEEDS5}
    slow = {("SAC", CHEETAH, s): {1000: 100.0 + 3 * s, 2000: 600.0 + 3 * s} for s in SEEDS5}
    df = table({**fast, **slow})
    arts = _table1({})
    res, _ = claims.evaluate(df, arts, "quick", reps=200, only=[3])
    (t,) = res[0].deciding
    assert t.interval.lo < 0 < t.interval.hi  # the final scores tie
    e = t.efficiency
    assert e is not None and e.interval.lo > 0  # the area does not: (500 + 600)/2 against (100 + 600)/2, / 1000
    assert abs(e.interval.point - 0.2 + 0.001 * 2) < 0.01
    assert "does not decide" in e.text()


def test_srank_has_no_efficiency():
    df = table(grid({("SAC", CHEETAH): 3, ("SAC-D2RL", CHEETAH): 4}), metric="srank/q_weights")
    ctx = claims.context(df, _table1({})["table1"], "quick", 100)
    assert efficiency.efficiency(ctx, "SAC-D2RL", "SAC", 2000, "srank/q_weights") is None


def test_the_page_of_findings_lists_every_ledger_with_its_link(tmp_path):
    r = _claim3({("SAC", CHEETAH): 300, ("SAC-D2RL", CHEETAH): 300, ("SAC", WALKER): 850, ("SAC-D2RL", WALKER): 860})
    for prof in ("paper100k", "code1024"):
        (tmp_path / prof).mkdir()
        findings.write_summary([r], prof, tmp_path / prof)
    page = findings.write_findings(tmp_path).read_text()
    assert "[`paper100k`](paper100k/CLAIMS.md)" in page and "[`code1024`](code1024/CLAIMS.md)" in page
    assert "cheetah-run: the paper's effect is excluded" in page and "walker-walk: no headroom" in page
    row = pd.read_csv(tmp_path / "paper100k" / findings.SUMMARY).iloc[0]
    assert row["verdict"] == stats.INCONCLUSIVE and "5 seeds" in row["budget"]


def test_the_ledger_states_the_seeds_rule_the_code_uses():
    # seeds_to_decide lets the t critical value shrink as seeds are added, so it can answer fewer seeds than the
    # plain n·(half-width/distance)² the header calls an upper bound
    iv = stats.Interval(0.05, -0.02, 0.12, df=4.0)
    plain = 5 * ((0.05 + 0.02) / 0.05) ** 2
    assert stats.seeds_to_decide(iv, 0.0, 5) < plain
    text = " ".join(header("quick", 200, False))
    assert "ν′" in text and "an upper bound" in text


def test_claim2_pools_sac_and_td3_into_the_deciding_sub_test():
    from test_analysis_rules import HOP, prof

    f3 = FakeArtifact("figure3", "figure", claims=[2], variants=[V("SAC", "mlp", 2), V("SAC-D2RL", "d2rl", 4)],
                      envs=[HOP], profiles=prof())
    f4 = FakeArtifact("figure4", "figure", claims=[2], envs=[HOP], profiles=prof(),
                      variants=[V("TD3", "mlp", 2, "td3"), V("TD3-D2RL", "d2rl", 4, "td3")], baseline="TD3",
                      treatment="TD3-D2RL")
    df = table(grid({("SAC", HOP): 100, ("SAC-D2RL", HOP): 200}))
    td3 = table(grid({("TD3", HOP): 100, ("TD3-D2RL", HOP): 200})).assign(artifact="figure4", algo="td3")
    both = pd.concat([df, td3], ignore_index=True)
    res, _ = claims.evaluate(both, {"figure3": f3, "figure4": f4}, "quick", reps=200, only=[2])
    r = res[0]
    (pooled,) = r.deciding
    assert pooled.name == "P(D2RL-4 > MLP-2) pooled" and "2 (artifact, env) strata" in pooled.text
    assert pooled.verdict == stats.SUPPORTED and len([t for t in r.tests if not t.decides]) == 2
    # one artifact alone: its own sub-test decides, nothing is pooled
    res, _ = claims.evaluate(df, {"figure3": f3, "figure4": f4}, "quick", reps=200, only=[2])
    assert [t.name for t in res[0].deciding if t.interval is not None] == ["P(SAC-D2RL > SAC)"]
