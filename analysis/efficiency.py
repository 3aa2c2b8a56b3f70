"""Sample efficiency beside the final score: the normalised area under the evaluation curve up to the scored step.

Two variants can tie at the scored step while one of them got there sooner (on HalfCheetah at 100K, D2RL-4's mean
curve lies below MLP-2's at every evaluation while the final scores tie). Each run's area is the mean of its
normalised evaluation scores at every evaluation at or below the step: the evaluations are evenly spaced, so this is
the area under the curve divided by the steps it spans, on the same 0–1 scale as the final score (the anchors of
the scored step). A pairwise difference of these areas gets the same interval as a score difference
(``stats.bootstrap``: Welch's t with the stratified jackknife). It describes and never decides a verdict.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import pandas as pd

from analysis import stats

MIN_POINTS = 2
"""A curve needs at least this many evaluations at or below the step to have an area (one point is a score)."""


@dataclass(frozen=True)
class Efficiency:
    """X − Y of the normalised area under the evaluation curve up to ``step``, over ``envs``."""

    x: str
    y: str
    step: int
    envs: tuple[str, ...]
    interval: stats.Interval | None
    n: int
    """Fewest runs per cell behind the interval."""

    def text(self) -> str:
        if self.interval is None:
            why = f"{self.n} curve(s) in a cell, too few for an interval" if self.envs else "no curves for both"
            return (f"sample efficiency ({self.x} − {self.y}, normalised area under the evaluation curve to "
                    f"{self.step:,} steps): {why}")
        return (f"sample efficiency, {self.x} − {self.y} of the normalised area under the evaluation curve to "
                f"{self.step:,} steps over {len(self.envs)} env(s): {self.interval.text(3)} (describes; does not "
                "decide)")


def areas(ctx: Any, metric: str, step: int) -> pd.DataFrame:
    """One normalised area per run (columns variant, env, seed, run, value): the mean normalised score of its
    evaluations at or below ``step``, on the anchors of ``step``. Runs with fewer than MIN_POINTS evaluations there,
    or whose last one is more than one evaluation interval before ``step``, have none."""
    sel = ctx.sel
    m = sel[(sel["metric"] == metric) & sel["step"].notna() & (sel["step"] <= step)]
    tol = getattr(ctx.prof, "eval_every", None)
    rows = []
    for (variant, env, seed, run), g in m.groupby(["variant", "env", "seed", "run"]):
        g = g.sort_values("step")
        if len(g) < MIN_POINTS or (tol is not None and g["step"].iloc[-1] <= step - tol):
            continue
        a = ctx.anchor(env, metric, step)
        lower, span = (a.lower, a.span) if a is not None else (0.0, 1.0)
        rows.append((variant, env, int(seed), run, float(((g["value"].to_numpy(float) - lower) / span).mean())))
    return pd.DataFrame(rows, columns=["variant", "env", "seed", "run", "value"])


def efficiency(ctx: Any, x: str, y: str, step: int | None, metric: str | None = None,
               envs: list[str] | None = None) -> Efficiency | None:
    """X − Y of the normalised area to ``step`` (None: each env's final step) over ``envs`` (default: every env
    where both have curves); None for a metric without a learning curve (srank)."""
    metric = metric or ctx.artifact.metric
    if str(metric).startswith("srank"):
        return None
    finals = stats.final_steps(ctx.artifact, ctx.prof)
    parts = []
    for env in envs if envs is not None else list(ctx.artifact.envs):
        at = int(step) if step is not None else finals.get(env)
        if at is None:
            continue
        key = ("areas", metric, at)
        if key not in ctx._cache:
            ctx._cache[key] = areas(ctx, metric, at)
        parts.append(ctx._cache[key][lambda d, e=env: d["env"] == e])
    shown = step if step is not None else max(finals.values(), default=0)
    ar = pd.concat(parts, ignore_index=True) if parts else pd.DataFrame(columns=["variant", "env", "value"])
    both = sorted(set(ar[ar["variant"] == x]["env"]) & set(ar[ar["variant"] == y]["env"]))
    if not both:
        return Efficiency(x, y, int(shown), (), None, 0)
    xs, ys = stats.per_env(ar, x, both, "value"), stats.per_env(ar, y, both, "value")
    n = min(len(a) for a in xs + ys)
    iv = stats.mean_difference(xs, ys, ctx.reps) if n >= 2 else None
    return Efficiency(x, y, int(shown), tuple(both), iv, n)

