"""The random-policy floor: does a baseline learn at a reduced budget (analysis.floor, d2rl.random_policy)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from analysis import floor
from d2rl import experiments as E
from d2rl import identity
from d2rl.config import RunConfig
from d2rl.random_policy import random_scores


def test_bar_is_three_times_random_or_the_same_margin_below_zero():
    assert floor.bar(10.0) == pytest.approx(30.0)
    assert floor.bar(-280.0) == pytest.approx(280.0)  # HalfCheetah's random policy: the same 2 |random| margin
    assert floor.bar(0.0) == 0.0


def test_random_scores_are_seeded_and_per_member():
    cfg = RunConfig(algo="sac", env="gym:Pendulum-v1", seeds=(0, 1), eval_episodes=2)
    a, b = random_scores(cfg), random_scores(cfg)
    assert {s: r for s, (r, _) in a.items()} == {s: r for s, (r, _) in b.items()} and set(a) == {0, 1}
    assert a[0][0] != a[1][0]  # each member its own episodes and action stream
    assert -2000 < a[0][0] < 0 and np.isnan(a[0][1])  # Pendulum's reward is a cost; it reports no success
    one = random_scores(cfg.replace(seeds=(1,)))
    assert one[1][0] == a[1][0]  # a member's floor does not depend on which others are measured with it


def _runs(art, profile, variant, env, values_at):
    """A tidy table of FINISHED runs of `variant` on `env`, one per declared seed: {step: value}."""
    rows = []
    for t in art.trials(profile):
        if t.variant.label != variant or t.env != env:
            continue
        for s in t.cfg.seeds:
            h = identity.member_hash(t.cfg, s)
            for step, v in values_at.items():
                rows.append({"run": f"r{s}", "status": "FINISHED", "config_hash": h, "artifact": art.name,
                             "profile": profile, "env": env, "seed": s, "step": step, "metric": "eval/return",
                             "value": v})
    return pd.DataFrame(rows)


def test_checks_compare_the_final_mean_with_the_bar(tmp_path):
    art = E.load("figure3").for_profile("smoke")
    env = art.envs[0]
    prof = art.profile("smoke")
    steps = prof.steps_for(env)
    rand = pd.DataFrame([{"env": env, "seed": s, "episodes": prof.eval_episodes, "metric": "eval/return",
                          "value": -100.0} for s in prof.seeds])
    good = _runs(art, "smoke", art.baseline, env, {steps // 2: 50.0, steps: 150.0})
    (c,) = [c for c in floor.checks(good, {"figure3": art}, "smoke", rand) if c.env == env]
    assert c.learns and c.final == 150.0 and c.random == -100.0 and c.shape == "rising"
    assert "learns" in c.line() and "bar 100.0" in c.line()
    weak = _runs(art, "smoke", art.baseline, env, {steps // 2: 50.0, steps: 90.0})
    (c,) = [c for c in floor.checks(weak, {"figure3": art}, "smoke", rand) if c.env == env]
    assert c.learns is False and "does NOT clear the bar" in c.line()
    text = "\n".join(floor.render([c], "smoke"))
    assert "1 of 1 baselines with runs do not clear the bar" in text


def test_random_table_is_cached_and_only_missing_rows_measured(tmp_path):
    art = E.load("figure3").for_profile("smoke")
    one = {"figure3": art}
    cache = tmp_path / "random.csv"
    t1 = floor.random_table(one, "smoke", cache)
    prof = art.profile("smoke")
    assert set(t1["env"]) == set(art.envs) and len(t1) == len(art.envs) * len(prof.seeds)
    stamp = cache.stat().st_mtime_ns
    t2 = floor.random_table(one, "smoke", cache)
    assert cache.stat().st_mtime_ns == stamp and t2.equals(pd.read_csv(cache))  # nothing new: not rewritten


def test_a_panel_plots_its_own_metric_with_the_random_level():
    """Figure 5's Fetch panels plot success rate (their `metric`), the Jaco panel the artifact's return; each
    draws the random policy's level of the metric it plots."""
    import matplotlib.pyplot as plt

    from analysis import figures

    art = E.load("figure5")
    rows = []
    for env, metric, v in [("fetch:FetchReach-v4", "eval/success", 0.8), ("fetch:FetchReach-v4", "eval/return", -9.0),
                           ("manip:reach_site_features", "eval/return", 120.0)]:
        for s in (0, 1):
            for step in (1000, 2000):
                rows.append({"variant": "SAC", "env": env, "seed": s, "step": step, "metric": metric, "value": v,
                             "run": f"{env}{s}", "status": "FINISHED", "width": 64, "policy_width": 64,
                             "q_width": 64})
    sel = pd.DataFrame(rows)
    fig = figures.draw_figure(sel, art, random={"eval/success": {"fetch:FetchReach-v4": 0.05},
                                                "eval/return": {"manip:reach_site_features": 3.0}})
    try:
        axes = {ax.get_title(): ax for ax in fig.axes}
        reach, jaco = axes["Fetch Reach SAC"], next(a for t, a in axes.items() if t.startswith("Jaco"))
        assert reach.get_ylabel() == "success rate" and jaco.get_ylabel() == "evaluation return"
        assert [ln.get_ydata()[0] for ln in reach.get_lines() if ln.get_label() == "uniform random"] == [0.05]
        assert max(reach.get_lines()[0].get_ydata()) == pytest.approx(0.8)  # the success curve, not the return
        assert [ln.get_ydata()[0] for ln in jaco.get_lines() if ln.get_label() == "uniform random"] == [3.0]
    finally:
        plt.close(fig)
