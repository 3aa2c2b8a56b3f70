"""Is the paper's effect there? A second question beside a verdict, where the paper prints its numbers.

At 5 seeds, "inconclusive" against zero is the most that a small true effect can give, but a reader asks whether
the effect the paper prints is there. Where the paper prints both variants at the step we score (Table 1's
100K and 500K), our 95% interval of D2RL − baseline (normalised, as the verdict's) is read against the paper's
printed difference, on the same anchors:

- "the paper's effect is excluded": the interval's upper end lies below the paper's difference;
- "consistent with the paper's effect": the interval holds it;
- "above the paper's effect": the interval lies above it;
- "no headroom": our baseline's mean plus the paper's difference exceeds the score's maximum (1000 on DM
  Control), so the paper's gain cannot happen on top of our baseline and the question is not decided.

Each answer names the settings of our runs that differ from the paper's (the artifact's `paper` profile: width,
recipe) and prints the power of the rule: the chance that it excludes the paper's difference when the true
effect is zero, at the measured standard error. The interval is two-sided 95%, so when the true effect equals
the paper's, "excluded" reads in at most 2.5% of trials at 5 seeds for continuous scores (``bench/calibration.py
--effect``, ``tests/test_calibration.py``; its log ``bench/logs/calibration_effect_2026-12-23.txt`` also shows
3.2% for a 0/1 success rate in one environment, where Welch's t is slightly liberal).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from analysis import stats
from analysis.select import env_label

EXCLUDED = "the paper's effect is excluded"
CONSISTENT = "consistent with the paper's effect"
ABOVE = "above the paper's effect"
NO_HEADROOM = "no headroom"
TOO_FEW = "not decided (fewer than 3 seeds)"


def answer(iv: stats.Interval | None, paper: float, baseline_mean: float, top: float | None, n: int) -> str:
    """The reading of ``iv`` (ours, D2RL − baseline; None: too few runs for one) against the paper's difference
    ``paper`` (same scale); ``top``: the score's maximum on that scale (None: unbounded, no headroom rule)."""
    if top is not None and baseline_mean + paper > top:
        return NO_HEADROOM
    if iv is None or n < stats.MIN_SEEDS:
        return TOO_FEW
    if iv.hi < paper:
        return EXCLUDED
    if iv.lo > paper:
        return ABOVE
    return CONSISTENT


def power(iv: stats.Interval, paper: float) -> float | None:
    """P(the upper end lies below ``paper`` | true effect 0), at the standard error ``iv`` implies: with
    se = half-width / t(0.975, ν), the upper end d̂ + t·se falls below δ when d̂/se < δ/se − t, d̂/se ~ t(ν)."""
    from scipy.stats import norm, t

    df = iv.df
    q = t.ppf((1 + stats.LEVEL) / 2, df) if df else norm.ppf((1 + stats.LEVEL) / 2)
    half = iv.hi - iv.point
    if not half > 0:
        return None
    se = half / q
    z = paper / se - q
    return float(t.cdf(z, df) if df else norm.cdf(z))


@dataclass(frozen=True)
class EffectAnswer:
    """Our interval of ``treatment − baseline`` at ``step`` against the paper's printed difference."""

    where: str
    """An env's label, or `pooled over N envs`."""
    treatment: str
    baseline: str
    step: int
    ours: stats.Interval | None
    paper: float
    """The paper's difference on the normalised scale."""
    answer: str
    power: float | None
    scale: float
    """Normalised → raw (DM Control: 1000), to print the paper's difference in its own units."""
    settings: str
    baseline_mean: float
    left_out: dict[str, str] = field(default_factory=dict)
    """Pooled only: {env: why it is not in the pool}."""
    printed: str = ""
    """The paper's two printed means (`721 − 587`), per env."""

    def text(self) -> str:
        raw = f"{self.paper * self.scale:+.0f}" + (f" ({self.printed})" if self.printed else "")
        head = f"{self.where}, {self.treatment} − {self.baseline} at {self.step:,} steps"
        if self.answer == NO_HEADROOM and self.where.startswith("pooled"):
            body = f"{NO_HEADROOM} in any of them; not decided"
        elif self.answer == NO_HEADROOM:
            body = (f"{NO_HEADROOM}: our {self.baseline} scores {self.baseline_mean * self.scale:.0f}, and "
                    f"{self.baseline_mean * self.scale:.0f} {raw} exceeds the score's maximum "
                    f"{self.scale:g}; not decided")
        elif self.ours is None:
            body = f"{self.answer}: no interval yet; the paper's {raw}"
        else:
            pw = f"; power {self.power:.2f} to exclude it if the true effect were 0" if self.power is not None else ""
            o = self.ours
            body = (f"ours {o.point * self.scale:+.0f} [{o.lo * self.scale:+.0f}, {o.hi * self.scale:+.0f}] "
                    f"(normalised {o.text(3)}) against the paper's {raw}: **{self.answer}**{pw}")
        left = ("; left out of the pool: " + "; ".join(f"{env_label(e)}: {w}" for e, w in self.left_out.items())
                if self.left_out else "")
        return f"{head}: {body}{left}. Settings that differ from the paper's: {self.settings}."


# ---- the settings that differ ---------------------------------------------------------------------
def differing_settings(artifact: Any, profile: str, labels: list[str], envs: list[str]) -> str:
    """What our runs of ``labels`` on ``envs`` set otherwise than the artifact's `paper` profile (the paper's
    text): widths, action repeat and every resolved hyperparameter that differs, from the declarations."""
    from d2rl import agents

    if profile == "paper":
        return "none (the `paper` profile)"
    if not hasattr(artifact, "trials"):
        return "unknown (the declaration builds no runs to compare)"
    ours = {(t.env, t.variant.label): t.cfg for t in artifact.trials(profile)}
    try:
        paper = {(t.env, t.variant.label): t.cfg for t in artifact.trials("paper")}
    except Exception:  # noqa: BLE001 - an artifact without a paper profile has nothing to compare
        return "unknown (no `paper` profile declared)"
    diffs: dict[str, tuple[Any, Any]] = {}
    for key in ((e, v) for e in envs for v in labels):
        a, b = ours.get(key), paper.get(key)
        if a is None or b is None:
            continue
        pairs = {"width": (a.policy_width, b.policy_width), "Q width": (a.q_width, b.q_width),
                 "action repeat": (a.action_repeat, b.action_repeat)}
        ha = agents.hp_class(a.algo).resolve(a.hp_dict).to_dict()
        hb = agents.hp_class(b.algo).resolve(b.hp_dict).to_dict()
        pairs.update({k: (ha.get(k), hb.get(k)) for k in sorted(set(ha) | set(hb))})
        for k, (x, y) in pairs.items():
            if x != y:
                diffs.setdefault(k, (x, y))
    if "Q width" in diffs and diffs.get("width") == diffs["Q width"]:
        del diffs["Q width"]
    if not diffs:
        return f"none (profile `{profile}` resolves to the `paper` profile's settings)"
    return f"profile `{profile}`: " + ", ".join(f"{k} {x} (paper {y})" for k, (x, y) in diffs.items())


# ---- the questions of one sub-test ---------------------------------------------------------------
def printed(artifact: Any, step: int, env: str, label: str) -> float | None:
    cell = ((getattr(artifact, "paper_values", None) or {}).get(step) or {}).get(env, {}).get(label)
    if cell is None:
        return None
    return float(cell["mean"] if isinstance(cell, dict) else cell)


def questions(ctx: Any, t: str, b: str, step: int, sc: Any, envs: list[str]) -> list[EffectAnswer]:
    """The paper's-effect question for ``t − b`` at ``step``: per env of ``envs`` that the paper prints both
    variants for at that step, then pooled over the envs with headroom (when more than one env is asked).
    ``sc``: the normalised scores at ``step`` (``Context.anchored``)."""
    metric = ctx.artifact.metric
    per: list[tuple[str, float, float, float | None, float, str]] = []  # env, paper, base mean, top, scale, printed
    for e in envs:
        pt, pb = printed(ctx.artifact, step, e, t), printed(ctx.artifact, step, e, b)
        if pt is None or pb is None:
            continue
        a = ctx.anchor(e, metric, ctx.steps[-1])
        span, lower = (a.span, a.lower) if a is not None else (1.0, 0.0)
        own = a is not None and a.lower_from == a.upper_from  # a scale of its own: its maximum is the upper anchor
        top = (a.upper - lower) / span if own else None
        base = sc[(sc["variant"] == b) & (sc["env"] == e)]["norm"].to_numpy(float)
        per.append((e, (pt - pb) / span, float(base.mean()) if len(base) else float("nan"), top, span,
                    f"{pt:g} − {pb:g}"))
    if not per:
        return []
    settings = differing_settings(ctx.artifact, ctx.profile, [t, b], [p[0] for p in per])
    out = []

    def interval(es: list[str]) -> tuple[stats.Interval | None, int]:
        xs, ys = stats.per_env(sc, t, es), stats.per_env(sc, b, es)
        n = min(len(x) for x in xs + ys)
        return (stats.mean_difference(xs, ys, ctx.reps) if n >= 2 else None), n

    def power_of(iv: stats.Interval | None, paper: float, ans: str) -> float | None:
        return power(iv, paper) if iv is not None and ans != NO_HEADROOM else None

    for e, paper, base, top, span, txt in per:
        iv, n = interval([e])
        ans = answer(iv, paper, base, top, n)
        out.append(EffectAnswer(env_label(e), t, b, step, iv, paper, ans, power_of(iv, paper, ans), span,
                                settings, base, printed=txt))
    if len(per) > 1:
        room = [p for p in per if not (p[3] is not None and p[2] + p[1] > p[3])]
        left = {p[0]: "no headroom" for p in per if p not in room}
        if room:
            es = [p[0] for p in room]
            iv, n = interval(es)
            paper = sum(p[1] for p in room) / len(room)
            base = sum(p[2] for p in room) / len(room)
            tops = [p[3] for p in room]
            top = sum(tops) / len(tops) if all(x is not None for x in tops) else None
            spans = {p[4] for p in room}
            ans = answer(iv, paper, base, top, n)
            out.append(EffectAnswer(f"pooled over {len(room)} env(s) with headroom", t, b, step, iv, paper, ans,
                                    power_of(iv, paper, ans),
                                    spans.pop() if len(spans) == 1 else 1.0, settings, base, left))
        else:
            out.append(EffectAnswer(f"pooled over {len(per)} env(s)", t, b, step, None, 0.0, NO_HEADROOM, None,
                                    1.0, settings, float("nan"), left))
    return out
