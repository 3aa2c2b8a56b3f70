"""Aggregate statistics with rliable: IQM with stratified-bootstrap 95% intervals, and the probability
of improvement of one variant over another with its interval.

Scores are normalised per environment by min–max over all runs of that environment in the artifact
(at the step being scored), so that IQM can pool environments. The probability of improvement is
rank based per environment, so the normalisation does not change it.
"""

from __future__ import annotations

import dataclasses
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from analysis.select import scores_at

REPS = 2000
"""Bootstrap replications (rliable's default is 50 000; 2 000 keeps a full report fast)."""
MIN_SEEDS = 3
"""Below this many seeds per environment a bootstrap interval is degenerate or nearly so (with one
seed every resample is the same run), so no verdict other than inconclusive is drawn from it."""
SEED = 0

SUPPORTED = "supported"
NOT_SUPPORTED = "not supported"
INCONCLUSIVE = "inconclusive at this budget"
NOT_TESTED = "not tested (no runs)"


@dataclass(frozen=True)
class Interval:
    point: float
    lo: float
    hi: float

    def text(self, d: int = 2) -> str:
        return f"{self.point:.{d}f} [{self.lo:.{d}f}, {self.hi:.{d}f}]"


@dataclass(frozen=True)
class Comparison:
    """P(x > y) over the environments where both have scores, with its 95% interval."""

    x: str
    y: str
    metric: str
    step: int | None
    """None: each environment's final step."""
    envs: tuple[str, ...]
    n_x: int
    n_y: int
    poi: Interval | None
    note: str | None = None

    @property
    def verdict(self) -> str:
        return poi_verdict(self.poi, min(self.n_x, self.n_y))

    def text(self) -> str:
        head = f"P({self.x} > {self.y}) on `{self.metric}` at {step_text(self.step)}"
        if self.poi is None:
            return f"{head}: {self.note or 'no data'} → {self.verdict}"
        extra = f"; {self.note}" if self.note else ""
        return (f"{head} over {len(self.envs)} env(s), {self.n_x} vs {self.n_y} seeds per env: "
                f"{self.poi.text()}{extra} → {self.verdict}")


def step_text(step: int | None) -> str:
    return "the final step" if step is None else f"step {step:,}"


def poi_verdict(poi: Interval | None, n_min: int) -> str:
    """supported if the 95% CI lies above 0.5, not supported if below, else inconclusive."""
    if poi is None:
        return NOT_TESTED
    if n_min < MIN_SEEDS:
        return INCONCLUSIVE
    if poi.lo > 0.5:
        return SUPPORTED
    if poi.hi < 0.5:
        return NOT_SUPPORTED
    return INCONCLUSIVE


@contextmanager
def _seeded(seed: int) -> Iterator[None]:
    """rliable's bootstraps draw from numpy's global generator: seed it, then restore it."""
    state = np.random.get_state()
    np.random.seed(seed)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            yield
    finally:
        np.random.set_state(state)


def final_steps(artifact: Any, profile: Any) -> dict[str, int]:
    """Each env's last step: its own budget (``Profile.steps_for``), else the profile's steps."""
    steps_for = getattr(profile, "steps_for", None)
    return {e: int(steps_for(e)) if steps_for else int(profile.steps) for e in artifact.envs}


def artifact_scores(sel: pd.DataFrame, artifact: Any, profile: str, step: int | None,
                    metric: str | None = None) -> pd.DataFrame:
    """One score per run at ``step`` (None: each env's final step), with a ``norm`` column
    (min–max per env over the artifact's runs)."""
    prof = artifact.profile(profile)
    tol = getattr(prof, "eval_every", None)
    metric = metric or artifact.metric
    if step is not None:
        return normalize(scores_at(sel, metric, step, tol))
    parts = [scores_at(sel[sel["env"] == e], metric, s, tol) for e, s in final_steps(artifact, prof).items()]
    parts = [p for p in parts if not p.empty]
    sc = pd.concat(parts, ignore_index=True) if parts else scores_at(sel.iloc[0:0], metric, 0, tol)
    return normalize(sc)


def normalize(scores: pd.DataFrame) -> pd.DataFrame:
    out = scores.copy()
    if out.empty:
        out["norm"] = pd.Series(dtype=float)
        return out
    g = out.groupby("env")["value"]
    lo, hi = g.transform("min"), g.transform("max")
    span = (hi - lo).where(hi > lo)
    out["norm"] = ((out["value"] - lo) / span).fillna(0.0)
    return out


def score_matrix(scores: pd.DataFrame, variant: str, envs: list[str], col: str = "norm") -> np.ndarray:
    """(runs × envs) for rliable: the first n seeds (sorted) of each env, n = the fewest seeds of any env."""
    mine = scores[scores["variant"] == variant]
    per_env = [mine[mine["env"] == e].sort_values("seed")[col].to_numpy(dtype=float) for e in envs]
    n = min((len(v) for v in per_env), default=0)
    if n == 0:
        return np.zeros((0, len(envs)))
    return np.stack([v[:n] for v in per_env], axis=1)


def iqm(scores: pd.DataFrame, variant: str, reps: int = REPS) -> tuple[Interval | None, int, list[str]]:
    """IQM of the normalised scores of ``variant`` over its envs: (interval, seeds per env, envs)."""
    from rliable import library as rly
    from rliable import metrics

    envs = sorted(scores[scores["variant"] == variant]["env"].unique())
    m = score_matrix(scores, variant, envs)
    if m.size == 0:
        return None, 0, envs
    with _seeded(SEED):
        point, ci = rly.get_interval_estimates({variant: m}, lambda x: np.array([metrics.aggregate_iqm(x)]),
                                               reps=reps)
    return Interval(float(point[variant][0]), float(ci[variant][0][0]), float(ci[variant][1][0])), m.shape[0], envs


def poi(scores: pd.DataFrame, x: str, y: str, metric: str, step: int | None, reps: int = REPS,
        col: str = "norm") -> Comparison:
    """Probability that ``x`` beats ``y`` (rliable), over the envs where both have scores."""
    from rliable import library as rly
    from rliable import metrics

    ex = set(scores[scores["variant"] == x]["env"])
    ey = set(scores[scores["variant"] == y]["env"])
    envs = sorted(ex & ey)
    if not envs:
        missing = [v for v, e in ((x, ex), (y, ey)) if not e]
        note = f"no scores for {', '.join(missing)}" if missing else "no environment has scores for both"
        return Comparison(x, y, metric, step, (), 0, 0, None, note)
    mx, my = score_matrix(scores, x, envs, col), score_matrix(scores, y, envs, col)
    key = f"{x},{y}"
    with _seeded(SEED):
        point, ci = rly.get_interval_estimates(
            {key: [mx, my]}, lambda a, b: np.array([metrics.probability_of_improvement(a, b)]), reps=reps)
    interval = Interval(float(point[key][0]), float(ci[key][0][0]), float(ci[key][1][0]))
    n = min(mx.shape[0], my.shape[0])
    note = f"fewer than {MIN_SEEDS} seeds: no verdict" if n < MIN_SEEDS else None
    return Comparison(x, y, metric, step, tuple(envs), mx.shape[0], my.shape[0], interval, note)


def flip(c: Comparison) -> Comparison:
    """P(y > x) from P(x > y): rliable's POI counts ties as half, so P(y > x) = 1 − P(x > y) on the
    same data, and the bootstrap interval flips with it."""
    iv = None if c.poi is None else Interval(1 - c.poi.point, 1 - c.poi.hi, 1 - c.poi.lo)
    return dataclasses.replace(c, x=c.y, y=c.x, n_x=c.n_y, n_y=c.n_x, poi=iv)


def separation_verdict(a: Interval | None, b: Interval | None) -> str:
    """a above b: supported if a's interval lies wholly above b's, not supported if wholly below."""
    if a is None or b is None:
        return NOT_TESTED
    if a.lo > b.hi:
        return SUPPORTED
    if a.hi < b.lo:
        return NOT_SUPPORTED
    return INCONCLUSIVE


def env_means(scores: pd.DataFrame) -> pd.DataFrame:
    """Mean, SD (sample) and n of the raw scores per (env, variant)."""
    if scores.empty:
        return pd.DataFrame(columns=["env", "variant", "mean", "sd", "n"])
    g = scores.groupby(["env", "variant"])["value"]
    return pd.DataFrame({"mean": g.mean(), "sd": g.std(ddof=1), "n": g.size()}).reset_index()
