"""Has the baseline learned at this budget? Its final score against the floor: the better of two policies that
learn nothing.

A comparison between two variants that both still score what a policy without learning scores decides nothing,
whatever its interval says. Two such policies are measured on the runs' own evaluation episodes
(`d2rl.random_policy`): the uniform-random policy, and the do-nothing policy that holds the middle of the action
box (on Ant-v5 it collects the healthy reward, about 1000, far above random's 66). The **floor** of an env is the
better of their two means over the profile's seeds.

**The rule.** A baseline has learned when both hold:

- its final mean beats the floor by the margin ``max(10% of |floor|, 5% of the env's scale)``, and
- the 95% interval of (baseline final mean − floor mean) lies above zero (Welch's t interval of
  `analysis.stats.bootstrap`, the baseline's seeds and the floor policy's seeds apart: it holds at 5 seeds, where
  a percentile bootstrap is too narrow).

The scale is what a score of the metric can span: 1 for a success rate; for a return, the episode's time limit in
simulator steps, the most a reward of at most one per step sums to. That is DM Control's (and RWRL's) own 0-1000
range exactly, and for Gym's MuJoCo tasks the order of their returns: the healthy reward is exactly one per
step, the forward and control terms of that order; Fetch's -1-per-step reward spans its 50 steps. 5% of the
scale is a gain no evaluation noise of a policy without learning reaches (50 of DM Control's 1000); 10% of
|floor| keeps the bar clear of a high floor (Ant's 1000 healthy reward) by more than its seed-to-seed spread.

Where the baseline has not learned, every sub-test on that env is not decidable at this budget (`decidable`).

The floor scores are cached in ``floor.csv`` beside the results (columns env, policy, seed, episodes, metric,
value), so figures and claims rebuilt from a committed ``runs.csv`` need no simulator. Rows are measured only
when missing and the file is written sorted with a fixed float format, so re-running writes identical bytes
(and nothing at all when nothing is missing). A legacy ``random.csv`` (the same columns without ``policy``) is
read as the random policy's rows, carried into ``floor.csv`` and then removed.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from analysis import cache as cache_io
from analysis import stats
from analysis.select import env_label, scores_at, select
from d2rl.random_policy import DO_NOTHING, POLICIES, RANDOM

COLUMNS = ["env", "policy", "seed", "episodes", "metric", "value"]
CACHE = "floor.csv"
LEGACY = "random.csv"
"""The cache of earlier versions: the random policy's rows alone."""
ORDER = ["env", "policy", "metric", "episodes", "seed"]
"""Row order of the cache."""
RELATIVE_MARGIN = 0.10
"""Share of |floor| the baseline must beat the floor by."""
SCALE_MARGIN = 0.05
"""Share of the env's score scale the baseline must beat the floor by (whichever share is larger)."""
RATES = ("eval/success", "eval/success_rate")
MIN_SEEDS = 2
"""Finished baseline seeds (and floor seeds) a check needs: with one, the baseline's seed-to-seed spread is unknown,
so no interval can tell its score from a policy's evaluation noise (one Fetch seed at 0.1 success looks like
learning against a floor measured on other episodes)."""
POLICY_WORDS = {RANDOM: "uniform random", DO_NOTHING: "do-nothing"}
"""How a floor policy is named in text and on figures."""


# ---- the cache -----------------------------------------------------------------------------------------------
def read_cache(cache: Path) -> tuple[pd.DataFrame, bool]:
    """(rows, whether they came from a legacy ``random.csv`` beside ``cache``). No file: no rows."""
    legacy = cache.parent / LEGACY
    if cache.is_file():
        have, migrated = pd.read_csv(cache, float_precision="round_trip"), False
    elif legacy.is_file():
        have, migrated = pd.read_csv(legacy, float_precision="round_trip").assign(policy=RANDOM), True
    else:
        return pd.DataFrame({c: pd.Series(dtype=object if c in ("env", "policy", "metric") else float)
                             for c in COLUMNS}), False
    have = have[COLUMNS].astype({"seed": int, "episodes": int, "value": float})
    return have, migrated


def write_cache(table: pd.DataFrame, cache: Path) -> Path:
    """Write ``table`` as the cache: sorted, fixed float format, atomically (`analysis.cache`)."""
    return cache_io.write(table, cache, COLUMNS, ORDER)


def _sorted(table: pd.DataFrame) -> pd.DataFrame:
    return cache_io.sorted_rows(table, COLUMNS, ORDER)


def floor_table(artifacts: dict[str, Any], profile: str, cache: Path, compute: bool = True) -> pd.DataFrame:
    """Both floor policies' scores for every (env, seed, episodes) the artifacts' baselines evaluate on.

    Rows missing from ``cache`` (``floor.csv``) are measured when ``compute``, and the cache is then written
    whole; with nothing missing it is not touched. An env that cannot be built here (a family not installed)
    gets no rows, and its check says so."""
    have, migrated = read_cache(cache)
    if not compute:
        return _sorted(have)
    done = have[have["metric"] == "eval/return"]
    known = set(zip(done["env"], done["policy"], done["seed"].astype(int), done["episodes"].astype(int)))
    new: list[dict[str, Any]] = []
    from d2rl import envs
    from d2rl.random_policy import policy_scores

    for a in artifacts.values():
        for t in _baseline_trials(a, profile):
            for policy in POLICIES:
                seeds = tuple(s for s in t.cfg.seeds if (t.env, policy, s, t.cfg.eval_episodes) not in known)
                if not seeds:
                    continue
                try:
                    got = policy_scores(t.cfg.replace(seeds=seeds), policy)
                except (ImportError, envs.NotBuildable):  # unbuilt or uninstalled: no floor, said in CLAIMS.md
                    continue
                for s, (ret, succ) in got.items():
                    known.add((t.env, policy, s, t.cfg.eval_episodes))
                    row = {"env": t.env, "policy": policy, "seed": s, "episodes": t.cfg.eval_episodes}
                    new.append(row | {"metric": "eval/return", "value": ret})
                    if np.isfinite(succ):
                        new.append(row | {"metric": "eval/success", "value": succ})
    if new:
        have = pd.concat([have, pd.DataFrame(new)], ignore_index=True) if len(have) else pd.DataFrame(new)
    if new or migrated:
        write_cache(have, cache)
        if migrated:
            (cache.parent / LEGACY).unlink()
        have = read_cache(cache)[0]  # what a later run reads: the same rounding either way
    return _sorted(have)


# ---- which runs are the baseline -----------------------------------------------------------------------------
def baselines(a: Any) -> dict[str, str]:
    """The baseline of each env: the artifact's, or for a figure of panels each panel's first variant
    (Figure 5: SAC, DDPG-HER, HIRO)."""
    panels = getattr(a, "panels", None) or []
    if panels:
        return {p["env"]: p["variants"][0] for p in reversed(panels)}  # an env's first panel decides
    return {e: a.baseline for e in a.envs}


def _owner(a: Any) -> Any:
    return a.owner if getattr(a, "reused", None) is not None else a


def _baseline_trials(a: Any, profile: str) -> list[Any]:
    """The baseline trials of an artifact that owns its runs (one that reuses another's is checked there)."""
    if getattr(a, "reused", None) is not None:
        return []
    try:
        trials = a.trials(profile)
    except Exception:  # noqa: BLE001 - an artifact without this profile has no floor to measure
        return []
    base = baselines(a)
    return [t for t in trials if base.get(t.env) == t.variant.label]


def check_metric(a: Any) -> str:
    """The score a baseline is checked on: the artifact's metric, or the return where that is an srank."""
    return a.metric if not str(a.metric).startswith("srank") else "eval/return"


# ---- the floor -----------------------------------------------------------------------------------------------
@dataclass
class Floor:
    """The floor of one env: the better policy's mean, which policy that is, and both means (None: not measured).

    ``per_seed`` holds the better policy's score per evaluation seed (what the bootstrap resamples)."""

    value: float
    policy: str
    random: float | None
    do_nothing: float | None
    per_seed: dict[int, float] = field(default_factory=dict)

    @property
    def label(self) -> str:
        """``do-nothing`` or ``uniform random``: the policy's name on figures and in text."""
        return POLICY_WORDS[self.policy]


def _policy_rows(table: pd.DataFrame, env: str, policy: str, episodes: int, metric: str,
                 seeds: Iterable[int]) -> dict[int, float]:
    if table.empty:
        return {}
    r = table[(table["env"] == env) & (table["policy"] == policy) & (table["episodes"] == episodes)
              & (table["metric"] == metric) & table["seed"].isin(list(seeds))]
    return {int(s): float(v) for s, v in zip(r["seed"], r["value"], strict=True)}


def floor_of(table: pd.DataFrame, env: str, episodes: int, seeds: Iterable[int], metric: str) -> Floor | None:
    """The Floor of ``env`` over ``seeds`` and ``episodes`` evaluation episodes; None where neither policy was
    measured. A tie goes to the policy listed first in ``POLICIES`` (uniform random)."""
    seeds = list(seeds)
    per = {p: _policy_rows(table, env, p, episodes, metric, seeds) for p in POLICIES}
    means = {p: float(np.mean(list(v.values()))) if v else None for p, v in per.items()}
    measured = [p for p in POLICIES if means[p] is not None]
    if not measured:
        return None
    best = max(measured, key=lambda p: (means[p], -POLICIES.index(p)))
    return Floor(means[best], best, means[RANDOM], means[DO_NOTHING], per[best])


def floors(table: pd.DataFrame, artifact: Any, profile: str, metric: str | None = None) -> dict[str, Floor]:
    """env -> the Floor of ``metric`` (default: what the baseline is checked on, `check_metric`) over the seeds
    and evaluation episodes ``profile`` uses; an artifact that reuses another's runs has that one's floors."""
    metric = metric or check_metric(artifact)
    out: dict[str, Floor] = {}
    for t in _baseline_trials(_owner(artifact), profile):
        f = floor_of(table, t.env, t.cfg.eval_episodes, t.cfg.seeds, metric)
        if f is not None:
            out[t.env] = f
    return out


def score_scale(cfg: Any, metric: str) -> float | None:
    """What a score of ``metric`` can span on ``cfg``'s env: 1 for a rate, else the time limit in simulator
    steps (DM Control: 1000); None where the env has no time limit."""
    if metric in RATES:
        return 1.0
    from d2rl import envs
    from d2rl.train import env_kwargs

    about = envs.describe(cfg.env, **env_kwargs(cfg))
    limit = int(about["env_max_episode_steps"]) * int(about["env_action_repeat"])
    return float(limit) if limit > 0 else None


def margin(floor_value: float, scale: float | None) -> float:
    """The margin the baseline's final mean must beat the floor by: max(10% |floor|, 5% of the scale)."""
    return max(RELATIVE_MARGIN * abs(floor_value), SCALE_MARGIN * (scale or 0.0))


# ---- the check -----------------------------------------------------------------------------------------------
def _fmt(metric: str, x: float) -> str:
    return f"{x:.2f}" if metric in RATES else f"{x:.1f}"


@dataclass
class Check:
    """One env of one artifact: the baseline's final scores (one per seed) against the env's floor.

    ``learned`` is None where it cannot be measured (no finished baseline run, or no floor measured);
    ``reason`` is "" where the env's sub-tests are decidable, else why not, in words."""

    artifact: str
    env: str
    baseline: str
    metric: str
    final_step: int
    finals: tuple[float, ...]
    floor: Floor | None
    margin: float | None = None
    difference: stats.Interval | None = None
    learned: bool | None = None
    reason: str = ""

    @property
    def final(self) -> float | None:
        return float(np.mean(self.finals)) if self.finals else None

    def _compared(self) -> str:
        f = self.floor
        assert f is not None and self.final is not None and self.margin is not None
        both = ", ".join(f"{POLICY_WORDS[p]} {_fmt(self.metric, v)}"
                         for p, v in ((RANDOM, f.random), (DO_NOTHING, f.do_nothing)) if v is not None)
        diff = f"; difference {self.difference.text(2 if self.metric in RATES else 1)}" if self.difference else ""
        return (f"final `{self.metric}` {_fmt(self.metric, self.final)} at {self.final_step:,} steps "
                f"({len(self.finals)} seeds) against the {f.label} floor {_fmt(self.metric, f.value)} ({both}), "
                f"margin {_fmt(self.metric, self.margin)}{diff}")

    def line(self) -> str:
        head = f"- `{self.artifact}` {env_label(self.env)}: baseline variant `{self.baseline}`"
        if self.learned is None:
            return f"{head}: not decidable at this budget: {self.reason}"
        if self.learned:
            return f"{head} has learned: {self._compared()}"
        return f"{head} has NOT learned, not decidable at this budget: {self._compared()}"


def judge(c: Check, scale: float | None, reps: int = stats.REPS) -> Check:
    """Fill in ``c``'s margin, difference interval, ``learned`` and ``reason`` by the rule of this module."""
    if not c.finals:
        c.learned, c.reason = None, f"no finished `{c.baseline}` run scored at {c.final_step:,} steps"
        return c
    if c.floor is None or not c.floor.per_seed:
        c.learned, c.reason = None, (f"no floor measured for {env_label(c.env)} (the env cannot be built here), so "
                                     f"`{c.baseline}`'s {_fmt(c.metric, c.final or 0.0)} cannot be told from "
                                     "a policy that learns nothing")
        return c
    if min(len(c.finals), len(c.floor.per_seed)) < MIN_SEEDS:
        c.learned, c.reason = None, (f"{len(c.finals)} finished `{c.baseline}` seed(s) and {len(c.floor.per_seed)} "
                                     f"floor seed(s): at least {MIN_SEEDS} of each are needed to tell a score from "
                                     "evaluation noise")
        return c
    c.margin = margin(c.floor.value, scale)
    samples = {"baseline": [np.asarray(c.finals, dtype=float)],
               "floor": [np.asarray(list(c.floor.per_seed.values()), dtype=float)]}
    c.difference = stats.bootstrap(samples, lambda s: s["baseline"][0].mean(axis=1) - s["floor"][0].mean(axis=1),
                                   reps=reps, seed=stats.SEED)
    c.learned = bool(c.difference.point > c.margin and c.difference.lo > 0)
    c.reason = "" if c.learned else (
        f"baseline `{c.baseline}` scores {_fmt(c.metric, c.final or 0.0)}, the {c.floor.label} policy "
        f"{_fmt(c.metric, c.floor.value)}: it must beat that floor by {_fmt(c.metric, c.margin)} with the "
        f"difference's 95% interval above 0 (difference {c.difference.text(2 if c.metric in RATES else 1)})")
    return c


def checks(df: pd.DataFrame, artifacts: dict[str, Any], profile: str, table: pd.DataFrame,
           reps: int = stats.REPS) -> list[Check]:
    """One judged Check per (artifact, env) of the artifacts that own their runs under ``profile``."""
    out = []
    for name, a in artifacts.items():
        trials = _baseline_trials(a, profile)
        metric = check_metric(a)
        sel = select(df, a, profile) if trials and not df.empty else df
        for t in trials:
            runs = sel[(sel["env"] == t.env) & (sel["variant"] == t.variant.label)] if not sel.empty else sel
            fin = scores_at(runs, metric, t.cfg.steps, t.cfg.eval_every) if not runs.empty else pd.DataFrame()
            finals = tuple(float(v) for v in fin["value"]) if len(fin) else ()
            f = floor_of(table, t.env, t.cfg.eval_episodes, t.cfg.seeds, metric)
            c = Check(name, t.env, t.variant.label, metric, t.cfg.steps, finals, f)
            out.append(judge(c, score_scale(t.cfg, metric) if finals and f else None, reps))
    return out


def decidable(cs: list[Check]) -> dict[tuple[str, str], str | None]:
    """(artifact, env) -> None where the baseline has learned (sub-tests there are decidable), else the reason."""
    return {(c.artifact, c.env): None if c.learned else (c.reason or "baseline not checked") for c in cs}


def render(cs: list[Check], profile: str) -> list[str]:
    """The CLAIMS.md section: the rule, then one line per artifact and env."""
    if not cs:
        return []
    out = ["## Has each baseline learned at this budget?", "",
           f"At profile `{profile}` a sub-test is decidable only on an env where the artifact's baseline has "
           "learned: its final mean must beat the floor (the better of a uniform-random policy and a do-nothing "
           "policy that holds the middle of the action box, both measured on the runs' own evaluation episodes, "
           f"in `{CACHE}`) by max({RELATIVE_MARGIN:.0%} of |floor|, {SCALE_MARGIN:.0%} of the score's scale), and "
           "the 95% interval of (baseline − floor), Welch's t, must lie above zero. The scale is 1 for a success "
           "rate and the episode's time limit in steps for a return (DM Control's 0–1000). Where the baseline "
           "has not learned, every sub-test on that env is not decidable at this budget and enters no verdict.",
           ""]
    out += [c.line() for c in cs]
    failing = [c for c in cs if c.learned is False]
    measured = [c for c in cs if c.learned is not None]
    if failing:
        out += ["", f"{len(failing)} of {len(measured)} baselines with runs have not learned at this budget: "
                    "their envs decide nothing."]
    return out + [""]
