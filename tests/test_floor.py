"""The floor: has a baseline learned at a reduced budget (analysis.floor, d2rl.random_policy)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pandas as pd
import pytest

from analysis import floor
from d2rl import experiments as E
from d2rl import identity, random_policy
from d2rl.config import RunConfig
from d2rl.random_policy import DO_NOTHING, RANDOM, policy_scores, random_scores


# ---- the policies ----------------------------------------------------------------------------------------------
def test_random_scores_are_seeded_and_per_member():
    cfg = RunConfig(algo="sac", env="gym:Pendulum-v1", seeds=(0, 1), eval_episodes=2)
    a, b = random_scores(cfg), random_scores(cfg)
    assert {s: r for s, (r, _) in a.items()} == {s: r for s, (r, _) in b.items()} and set(a) == {0, 1}
    assert a[0][0] != a[1][0]  # each member its own episodes and action stream
    assert -2000 < a[0][0] < 0 and np.isnan(a[0][1])  # Pendulum's reward is a cost; it reports no success
    one = random_scores(cfg.replace(seeds=(1,)))
    assert one[1][0] == a[1][0]  # a member's floor does not depend on which others are measured with it


class _Recorder(gym.Env):
    """Three steps on an asymmetric action box, recording each action."""

    def __init__(self, seen: list):
        self.action_space = gym.spaces.Box(np.array([0.0, -3.0], np.float32), np.array([2.0, 1.0], np.float32))
        self.observation_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
        self.seen, self.t = seen, 0

    def reset(self, *, seed=None, options=None):
        self.t = 0
        return np.zeros(1, np.float32), {}

    def step(self, action):
        self.seen.append(np.array(action))
        self.t += 1
        return np.zeros(1, np.float32), 1.0, False, self.t >= 3, {"is_success": 1.0}


def test_do_nothing_holds_the_middle_of_the_action_box(monkeypatch):
    seen: list = []
    monkeypatch.setattr(random_policy.envs, "make", lambda *a, **k: _Recorder(seen))
    cfg = RunConfig(algo="sac", env="gym:Pendulum-v1", seeds=(0,), eval_episodes=2)
    assert policy_scores(cfg, DO_NOTHING) == {0: (3.0, 1.0)}
    assert len(seen) == 6 and all(np.array_equal(a, [1.0, -1.0]) for a in seen)
    seen.clear()
    policy_scores(cfg, RANDOM)
    assert not all(np.array_equal(a, [1.0, -1.0]) for a in seen)
    with pytest.raises(ValueError, match="'nope'.*random, do-nothing"):
        policy_scores(cfg, "nope")


def test_on_ant_doing_nothing_beats_random():
    """Ant's healthy reward alone: zero torque scores about 1000 a 1000-step episode, random far less."""
    cfg = RunConfig(algo="sac", env="gym:Ant-v5", seeds=(0,), eval_episodes=1)
    still, rand = policy_scores(cfg, DO_NOTHING)[0][0], random_scores(cfg)[0][0]
    assert 900 < still <= 1000 and rand < 500
    table = pd.DataFrame([{"env": cfg.env, "policy": p, "seed": 0, "episodes": 1, "metric": "eval/return",
                           "value": v} for p, v in ((RANDOM, rand), (DO_NOTHING, still))])
    f = floor.floor_of(table, cfg.env, 1, (0,), "eval/return")
    assert f.policy == DO_NOTHING and f.label == "do-nothing" and f.value == still and f.random == rand


# ---- the floor and the rule ------------------------------------------------------------------------------------
def _table(env: str, random: list[float], still: list[float], metric: str = "eval/return", episodes: int = 2):
    rows = [{"env": env, "policy": p, "seed": s, "episodes": episodes, "metric": metric, "value": v}
            for p, vs in ((RANDOM, random), (DO_NOTHING, still)) for s, v in enumerate(vs)]
    return pd.DataFrame(rows)


def test_the_floor_is_the_better_policy_over_the_profiles_seeds():
    t = _table("gym:Hopper-v5", [10.0, 20.0, 90.0], [160.0, 150.0, 0.0])
    f = floor.floor_of(t, "gym:Hopper-v5", 2, (0, 1), "eval/return")
    assert (f.policy, f.value, f.random, f.do_nothing) == (DO_NOTHING, 155.0, 15.0, 155.0)
    assert f.per_seed == {0: 160.0, 1: 150.0}  # seed 2 is not one of the profile's
    assert floor.floor_of(t, "gym:Hopper-v5", 5, (0, 1), "eval/return") is None  # other episodes: not measured
    tie = floor.floor_of(_table("fetch:FetchReach-v4", [0.0], [0.0], "eval/success"), "fetch:FetchReach-v4", 2, (0,),
                         "eval/success")
    assert tie.policy == RANDOM and tie.label == "uniform random"
    only = floor.floor_of(t[t["policy"] == RANDOM], "gym:Hopper-v5", 2, (0, 1), "eval/return")
    assert only.policy == RANDOM and only.do_nothing is None


def test_margin_and_scale():
    assert floor.margin(990.0, 1000.0) == pytest.approx(99.0)  # a high floor: 10% of it
    assert floor.margin(-280.0, 1000.0) == pytest.approx(50.0)  # 5% of the scale
    assert floor.margin(0.0, 1.0) == pytest.approx(0.05)
    dmc = RunConfig(algo="sac", env="dmc:cheetah-run")
    assert floor.score_scale(dmc, "eval/return") == 1000.0  # DM Control's own 0-1000 range
    assert floor.score_scale(RunConfig(algo="sac", env="gym:Pendulum-v1"), "eval/return") == 200.0
    assert floor.score_scale(RunConfig(algo="sac", env="gym:Hopper-v5"), "eval/return") == 1000.0
    assert floor.score_scale(dmc, "eval/success") == 1.0


def _judge(finals, still=(990.0, 985.0, 992.0), metric="eval/return", scale=1000.0, random=(60.0, 70.0, 66.0)):
    f = floor.floor_of(_table("gym:Ant-v5", list(random), list(still), metric), "gym:Ant-v5", 2, (0, 1, 2), metric)
    c = floor.Check("figure3", "gym:Ant-v5", "MLP-2", metric, 30_000, tuple(finals), f)
    return floor.judge(c, scale, reps=500)


def test_a_baseline_learns_only_past_the_margin_with_the_interval_above_zero():
    low = _judge([412.0, 380.0, 450.0, 400.0, 420.0])  # far above random, far below doing nothing
    assert low.learned is False and low.margin == pytest.approx(98.9)
    assert all(w in low.reason for w in ("`MLP-2`", "412.4", "do-nothing", "989.0", "98.9"))
    assert "has NOT learned, not decidable at this budget" in low.line() and "uniform random 65.3" in low.line()
    near = _judge([1040.0, 1050.0, 1045.0, 1048.0, 1042.0])  # above the floor, interval too, but not by the margin
    assert near.difference.lo > 0 and near.learned is False
    noisy = _judge([300.0, 2000.0, 400.0, 2100.0, 1000.0])  # mean 1160 clears the margin; its interval crosses 0
    assert noisy.difference.point > noisy.margin and noisy.difference.lo < 0 and noisy.learned is False
    good = _judge([1500.0, 1600.0, 1550.0, 1580.0, 1520.0])
    assert good.learned is True and good.reason == "" and "has learned" in good.line()
    again = _judge([300.0, 2000.0, 400.0, 2100.0, 1000.0])
    assert again.difference == noisy.difference  # a seeded bootstrap: the same interval every time


def test_a_success_rate_is_checked_against_the_better_policys_rate():
    rate = {"metric": "eval/success", "scale": 1.0, "random": (0.0, 0.0, 0.0)}
    f = _judge([0.5, 0.6, 0.7], still=(0.0, 0.1, 0.0), **rate)
    assert f.floor.policy == DO_NOTHING and f.floor.value == pytest.approx(1 / 30)
    assert f.margin == pytest.approx(0.05) and f.learned is True and "0.60" in f.line()
    assert _judge([0.05, 0.0, 0.1], still=(0.0, 0.0, 0.0), **rate).learned is False  # 0.05 above: not past 0.05


def test_one_seed_cannot_show_learning():
    # one seed far above the floor: its spread is unknown, so no interval can say it learned
    one = _judge([0.2], still=(0.0, 0.1, 0.0, 0.0, 0.1), metric="eval/success", scale=1.0,
                 random=(0.0, 0.0, 0.1, 0.0, 0.0))
    assert one.learned is None and "1 finished `MLP-2` seed(s)" in one.reason and "at least 2" in one.reason
    assert "not decidable at this budget" in one.line()
    assert _judge([0.2, 0.3], still=(0.0, 0.1, 0.0, 0.0, 0.1), metric="eval/success", scale=1.0,
                  random=(0.0, 0.0, 0.1, 0.0, 0.0)).learned is not None


def test_unmeasurable_checks_say_why_and_are_not_decidable():
    none = floor.judge(floor.Check("figure3", "gym:Ant-v5", "SAC", "eval/return", 600, (), None), None)
    assert none.learned is None and "no finished `SAC` run" in none.reason
    nofloor = floor.judge(floor.Check("figure3", "gym:Ant-v5", "SAC", "eval/return", 600, (5.0,), None), None)
    assert nofloor.learned is None and "no floor measured" in nofloor.reason
    good = floor.Check("table2", "dmc:x", "B", "eval/return", 1, (1.0,), None, learned=True)
    d = floor.decidable([_judge([412.0, 380.0, 450.0]), good, nofloor.__class__(**{**nofloor.__dict__, "env": "e"})])
    assert d[("figure3", "gym:Ant-v5")].startswith("baseline `MLP-2` scores 414.0") and d[("table2", "dmc:x")] is None
    assert d[("figure3", "e")] == nofloor.reason and len(d) == 3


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
                             "value": v + s})
    return pd.DataFrame(rows)


def test_checks_read_each_envs_final_scores_and_floor():
    art = E.load("figure3").for_profile("quick")
    env = "gym:Hopper-v5"
    prof = art.profile("quick")
    steps = prof.steps_for(env)
    t = _table(env, [20.0] * len(prof.seeds), [160.0] * len(prof.seeds), episodes=prof.eval_episodes)
    weak = _runs(art, "quick", art.baseline, env, {steps // 2: 50.0, steps: 200.0})
    (c,) = [c for c in floor.checks(weak, {"figure3": art}, "quick", t, reps=200) if c.env == env]
    assert c.finals == tuple(200.0 + s for s in prof.seeds) and c.floor.policy == DO_NOTHING
    assert c.margin == pytest.approx(50.0) and c.learned is False  # 5% of Hopper's 1000 steps
    good = _runs(art, "quick", art.baseline, env, {steps: 400.0})
    cs = floor.checks(good, {"figure3": art}, "quick", t, reps=200)
    (c,) = [c for c in cs if c.env == env]
    assert c.learned is True
    others = [c for c in cs if c.env != env]
    assert others and all(c.learned is None for c in others)  # no runs and no floor there
    text = "\n".join(floor.render(cs, "quick"))
    assert "do-nothing policy that holds the middle of the action box" in text and "max(10% of |floor|" in text
    assert "baseline variant `SAC`" in text


# ---- the cache -------------------------------------------------------------------------------------------------
@pytest.fixture
def counted(monkeypatch):
    """policy_scores replaced by a counted stand-in (seed + 100 for do-nothing): the cache's logic alone."""
    calls: list = []

    def fake(cfg, policy):
        calls.append((cfg.env, policy, cfg.seeds))
        return {s: (s + (100.0 if policy == DO_NOTHING else 0.0) + 1 / 3, np.nan) for s in cfg.seeds}

    monkeypatch.setattr(random_policy, "policy_scores", fake)
    return calls


def test_floor_table_measures_only_missing_rows_and_writes_the_same_bytes(tmp_path, counted):
    art = E.load("figure3").for_profile("smoke")
    one = {"figure3": art}
    cache = tmp_path / "floor.csv"
    t1 = floor.floor_table(one, "smoke", cache)
    prof = art.profile("smoke")
    assert len(counted) == 2 * len(art.envs) and len(t1) == 2 * len(art.envs) * len(prof.seeds)
    assert list(t1.columns) == floor.COLUMNS and set(t1["policy"]) == {RANDOM, DO_NOTHING}
    first = cache.read_bytes()
    assert b"0.333333" in first  # the fixed float format
    stamp = cache.stat().st_mtime_ns
    t2 = floor.floor_table(one, "smoke", cache)
    assert len(counted) == 2 * len(art.envs) and cache.stat().st_mtime_ns == stamp  # nothing missing: untouched
    assert t2.equals(t1)
    cache.unlink()
    floor.floor_table(one, "smoke", cache)
    assert cache.read_bytes() == first  # measured again from nothing: the same bytes
    # one row lost: only that (env, policy) is measured again
    lines = first.decode().splitlines()
    cache.write_text("\n".join(lines[:1] + lines[2:]) + "\n")
    counted.clear()
    floor.floor_table(one, "smoke", cache)
    assert len(counted) == 1 and cache.read_bytes() == first


def test_a_legacy_random_csv_is_carried_into_floor_csv(tmp_path, counted):
    art = E.load("figure3").for_profile("smoke")
    prof = art.profile("smoke")
    legacy = tmp_path / "random.csv"
    pd.DataFrame([{"env": e, "seed": s, "episodes": prof.eval_episodes, "metric": "eval/return", "value": -7.0}
                  for e in art.envs for s in prof.seeds]).to_csv(legacy, index=False)
    unread = floor.floor_table({"figure3": art}, "smoke", tmp_path / "floor.csv", compute=False)
    assert set(unread["policy"]) == {RANDOM} and legacy.is_file() and not (tmp_path / "floor.csv").exists()
    t = floor.floor_table({"figure3": art}, "smoke", tmp_path / "floor.csv")
    assert {p for _, p, _ in counted} == {DO_NOTHING}  # the random rows are not measured again
    assert not legacy.exists() and (tmp_path / "floor.csv").is_file()
    assert (t.loc[t["policy"] == RANDOM, "value"] == -7.0).all()


def test_figures_draw_the_floor_named_after_its_policy():
    """Figure 5's Fetch panels plot success rate on [0, 1] with the better policy's rate; the Jaco panel the
    artifact's return with its own floor."""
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
    fl = {"eval/success": {"fetch:FetchReach-v4": floor.Floor(0.05, RANDOM, 0.05, 0.0)},
          "eval/return": {"manip:reach_site_features": floor.Floor(3.0, DO_NOTHING, 1.0, 3.0)}}
    fig = figures.draw_figure(sel, art, floors=fl)
    try:
        axes = {ax.get_title(): ax for ax in fig.axes}
        reach, jaco = axes["Fetch Reach SAC"], next(a for t, a in axes.items() if t.startswith("Jaco"))
        assert reach.get_ylabel() == "success rate" and jaco.get_ylabel() == "evaluation return"
        lo, hi = reach.get_ylim()
        assert lo <= 0 and hi >= 1 and hi - lo < 1.2
        assert [ln.get_ydata()[0] for ln in reach.get_lines() if ln.get_label() == "uniform random"] == [0.05]
        assert max(reach.get_lines()[0].get_ydata()) == pytest.approx(0.8)  # the success curve, not the return
        assert [ln.get_ydata()[0] for ln in jaco.get_lines() if ln.get_label() == "do-nothing"] == [3.0]
    finally:
        plt.close(fig)
