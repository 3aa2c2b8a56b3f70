"""Aggregate statistics: IQM, probability of improvement and normalised score differences, each with a
95% stratified-bootstrap percentile interval.

The statistics are rliable's (IQM = ``metrics.aggregate_iqm``: the 25%-trimmed mean of all scores pooled;
P(X > Y) = ``metrics.probability_of_improvement``: the Mann–Whitney U over n·m per environment, ties half,
averaged over environments). The bootstrap is done here, stratified like rliable's (runs resampled within
each environment, independently per variant), so that environments may hold different numbers of seeds:
a missing run shrinks its own cell only, it never cuts every cell to the fewest seeds.

Scores are normalised per environment by min–max over all runs of that environment in the artifact
(at the step being scored), so that environments can be pooled. A FAILED run (a diverged seed) is a
failure of its variant: it scores the lowest score of its environment, never counts as absent.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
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
INCONCLUSIVE = "inconclusive"
NOT_TESTED = "not tested (no runs)"
SCORE_COLUMNS = ["variant", "env", "seed", "run", "step", "value", "failed"]


@dataclass(frozen=True)
class Interval:
    point: float
    lo: float
    hi: float

    def text(self, d: int = 2) -> str:
        def f(x: float) -> str:
            return f"{round(x, d) + 0.0:.{d}f}"  # + 0.0: no "-0.00"

        return f"{f(self.point)} [{f(self.lo)}, {f(self.hi)}]"


def seeds_to_decide(iv: Interval | None, null: float, n: int) -> int | None:
    """Seeds per cell at which an interval like ``iv`` (measured on ``n`` seeds) would exclude ``null``.

    The interval's half-width on the side of the null shrinks as 1/sqrt(n) at the measured variance, so
    n' = ceil(n · (half-width / |point − null|)²), and never fewer than MIN_SEEDS. None: the point
    estimate sits on the null, so no number of seeds decides it at this effect size.
    """
    if iv is None or n < 1:
        return None
    gap = iv.point - null
    if math.isclose(gap, 0.0, abs_tol=1e-12):
        return None
    half = (iv.point - iv.lo) if gap > 0 else (iv.hi - iv.point)
    return max(MIN_SEEDS, n, math.ceil(n * (max(half, 0.0) / abs(gap)) ** 2 - 1e-9))


def interval_verdict(iv: Interval | None, null: float, n_min: int) -> str:
    """supported if the 95% CI lies above ``null``, not supported if below, else inconclusive."""
    if iv is None:
        return NOT_TESTED
    if n_min < MIN_SEEDS:
        return INCONCLUSIVE
    if iv.lo > null:
        return SUPPORTED
    if iv.hi < null:
        return NOT_SUPPORTED
    return INCONCLUSIVE


def poi_verdict(poi: Interval | None, n_min: int) -> str:
    return interval_verdict(poi, 0.5, n_min)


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
    """Fewest scored seeds (failures included) in any environment, per variant."""
    poi: Interval | None
    note: str | None = None
    ragged: bool = False
    """Some environment holds more seeds than the fewest (none is cut to the fewest)."""

    @property
    def n(self) -> int:
        return min(self.n_x, self.n_y)

    @property
    def verdict(self) -> str:
        return poi_verdict(self.poi, self.n)

    def text(self) -> str:
        head = f"P({self.x} > {self.y}) on `{self.metric}` at {step_text(self.step)}"
        if self.poi is None:
            return f"{head}: {self.note or 'no data'} → {self.verdict}"
        extra = f"; {self.note}" if self.note else ""
        seeds = f"at least {self.n_x} vs {self.n_y}" if self.ragged else f"{self.n_x} vs {self.n_y}"
        return (f"{head} over {len(self.envs)} env(s), {seeds} seeds per env: "
                f"{self.poi.text()}{extra} → {self.verdict}")


def step_text(step: int | None) -> str:
    return "the final step" if step is None else f"step {step:,}"


# ---- the bootstrap ----------------------------------------------------------------------------
Samples = dict[str, list[np.ndarray]]
"""Per group (a variant, or a variant at a step), one array per environment; axis 0 = runs."""


def bootstrap(samples: Samples, stat: Callable[[Samples], np.ndarray], reps: int = REPS,
              seed: int = SEED) -> Interval:
    """Point estimate and 95% percentile interval of ``stat`` under a stratified bootstrap.

    Every array is resampled along axis 0 (runs) independently (per group and environment): ``stat``
    receives arrays of shape (reps, n, ...) and returns shape (reps,); the point estimate is ``stat``
    on the data itself (shape (1, n, ...)). A paired design (one run scored at two steps) keeps the
    pairing by putting both scores of a run on axis 1.
    """
    rng = np.random.default_rng(seed)
    point = float(stat({k: [a[None] for a in arrs] for k, arrs in samples.items()})[0])
    res = {k: [a[rng.integers(0, len(a), size=(reps, len(a)))] for a in arrs] for k, arrs in samples.items()}
    dist = stat(res)
    lo, hi = np.percentile(dist, [2.5, 97.5])
    return Interval(point, float(lo), float(hi))


def poi_stat(x: list[np.ndarray], y: list[np.ndarray]) -> np.ndarray:
    """rliable's probability of improvement on (reps, n) arrays per env: mean over envs of P(X_e > Y_e)."""
    per_env = []
    for a, b in zip(x, y, strict=True):
        gt = (a[:, :, None] > b[:, None, :]).mean(axis=(1, 2))
        eq = (a[:, :, None] == b[:, None, :]).mean(axis=(1, 2))
        per_env.append(gt + 0.5 * eq)
    return np.mean(per_env, axis=0)


def iqm_stat(x: list[np.ndarray]) -> np.ndarray:
    """rliable's aggregate IQM: the 25%-trimmed mean of every score pooled, per resample."""
    from scipy.stats import trim_mean

    return trim_mean(np.concatenate(x, axis=1), proportiontocut=0.25, axis=1)


def mean_stat(x: list[np.ndarray]) -> np.ndarray:
    """Mean over envs of the mean score per env, per resample."""
    return np.mean([a.mean(axis=1) for a in x], axis=0)


# ---- scores -----------------------------------------------------------------------------------
def final_steps(artifact: Any, profile: Any) -> dict[str, int]:
    """Each env's last step: its own budget (``Profile.steps_for``), else the profile's steps."""
    steps_for = getattr(profile, "steps_for", None)
    return {e: int(steps_for(e)) if steps_for else int(profile.steps) for e in artifact.envs}


def artifact_scores(sel: pd.DataFrame, artifact: Any, profile: str, step: int | None,
                    metric: str | None = None, failed: pd.DataFrame | None = None) -> pd.DataFrame:
    """One score per run at ``step`` (None: each env's final step), with a ``norm`` column
    (min–max per env over the artifact's runs) and a ``failed`` column.

    ``failed`` (columns variant, env, seed, run) lists FAILED members: each scores the lowest score
    of its environment at this step (norm 0).
    """
    prof = artifact.profile(profile)
    tol = getattr(prof, "eval_every", None)
    metric = metric or artifact.metric
    if step is not None:
        sc = scores_at(sel, metric, step, tol)
    else:
        parts = [scores_at(sel[sel["env"] == e], metric, s, tol) for e, s in final_steps(artifact, prof).items()]
        parts = [p for p in parts if not p.empty]
        sc = pd.concat(parts, ignore_index=True) if parts else scores_at(sel.iloc[0:0], metric, 0, tol)
    return normalize(with_failures(sc, failed, step))


def with_failures(scores: pd.DataFrame, failed: pd.DataFrame | None, step: int | None) -> pd.DataFrame:
    """Add one row per FAILED member: the lowest score of its environment (NaN when the env has none)."""
    sc = scores.copy()
    sc["failed"] = False
    if failed is None or failed.empty:
        return sc[SCORE_COLUMNS]
    lowest = sc.groupby("env")["value"].min()
    rows = pd.DataFrame({"variant": failed["variant"], "env": failed["env"], "seed": failed["seed"],
                         "run": failed["run"], "step": step, "failed": True,
                         "value": failed["env"].map(lowest).astype(float)})
    rows = rows[~rows.set_index(["variant", "env", "seed"]).index.isin(
        sc.set_index(["variant", "env", "seed"]).index)]
    out = pd.concat([sc, rows], ignore_index=True) if not sc.empty else rows.reset_index(drop=True)
    return out[SCORE_COLUMNS].sort_values(["variant", "env", "seed"]).reset_index(drop=True)


def normalize(scores: pd.DataFrame, by: list[str] | None = None) -> pd.DataFrame:
    """Min–max per env (or per ``by`` groups); failures (value NaN or the env minimum) get 0."""
    out = scores.copy()
    if "failed" not in out.columns:
        out["failed"] = False
    if out.empty:
        out["norm"] = pd.Series(dtype=float)
        return out
    g = out.groupby(by or ["env"])["value"]
    lo, hi = g.transform("min"), g.transform("max")
    span = (hi - lo).where(hi > lo)
    out["norm"] = ((out["value"] - lo) / span).fillna(0.0)
    out.loc[out["failed"].astype(bool), "norm"] = 0.0
    return out


def per_env(scores: pd.DataFrame, variant: str, envs: list[str], col: str = "norm") -> list[np.ndarray]:
    """The scores of ``variant`` per env (seed order), every seed kept: environments may differ in n."""
    mine = scores[scores["variant"] == variant]
    return [mine[mine["env"] == e].sort_values("seed")[col].to_numpy(dtype=float) for e in envs]


def iqm(scores: pd.DataFrame, variant: str, reps: int = REPS) -> tuple[Interval | None, int, list[str]]:
    """IQM of the normalised scores of ``variant`` over its envs: (interval, fewest seeds per env, envs)."""
    envs = sorted(scores[scores["variant"] == variant]["env"].unique())
    x = per_env(scores, variant, envs)
    if not x or min(len(a) for a in x) == 0:
        return None, 0, envs
    return bootstrap({"x": x}, lambda s: iqm_stat(s["x"]), reps), min(len(a) for a in x), envs


def poi(scores: pd.DataFrame, x: str, y: str, metric: str, step: int | None, reps: int = REPS,
        col: str = "norm") -> Comparison:
    """Probability that ``x`` beats ``y``, over the envs where both have scores."""
    ex = set(scores[scores["variant"] == x]["env"])
    ey = set(scores[scores["variant"] == y]["env"])
    envs = sorted(ex & ey)
    if not envs:
        missing = [v for v, e in ((x, ex), (y, ey)) if not e]
        note = f"no scores for {', '.join(missing)}" if missing else "no environment has scores for both"
        return Comparison(x, y, metric, step, (), 0, 0, None, note)
    mx, my = per_env(scores, x, envs, col), per_env(scores, y, envs, col)
    iv = bootstrap({"x": mx, "y": my}, lambda s: poi_stat(s["x"], s["y"]), reps)
    nx, ny = min(len(a) for a in mx), min(len(a) for a in my)
    note = f"fewer than {MIN_SEEDS} seeds: no verdict" if min(nx, ny) < MIN_SEEDS else None
    ragged = len({len(a) for a in mx}) > 1 or len({len(a) for a in my}) > 1
    return Comparison(x, y, metric, step, tuple(envs), nx, ny, iv, note, ragged)


def flip(c: Comparison) -> Comparison:
    """P(y > x) from P(x > y): ties count half, so P(y > x) = 1 − P(x > y) on the same data, and the
    bootstrap interval flips with it."""
    iv = None if c.poi is None else Interval(1 - c.poi.point, 1 - c.poi.hi, 1 - c.poi.lo)
    return dataclasses.replace(c, x=c.y, y=c.x, n_x=c.n_y, n_y=c.n_x, poi=iv)


def env_means(scores: pd.DataFrame) -> pd.DataFrame:
    """Mean, SD (sample) and n of the raw scores per (env, variant); failures counted at their score."""
    if scores.empty:
        return pd.DataFrame(columns=["env", "variant", "mean", "sd", "n"])
    g = scores.groupby(["env", "variant"])["value"]
    return pd.DataFrame({"mean": g.mean(), "sd": g.std(ddof=1), "n": g.size()}).reset_index()
