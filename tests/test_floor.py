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
    assert "1 of 1 baselines do not clear the bar" in text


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
