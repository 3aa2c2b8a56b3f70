"""Verdicts on the paper's claims (docs: paper-matrix.md, "Paper claims to test"), from the intervals.

Each claim is tested by the artifacts that declare it (``Artifact.claims``). A claim is broken into
sub-tests (a probability of improvement, or a normalised score difference, each an interval against
its null); the claim is `supported` only when every sub-test is, `not supported` when any sub-test is
reversed, and otherwise `inconclusive`, with the interval and the seeds the measured variance says would
decide it. Every verdict states the budget it holds at. No verdict is more confident than its intervals.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from analysis import stats
from analysis.select import budget, env_label, failures, missing, score_step_of, select, unbuilt
from analysis.stats import INCONCLUSIVE, NOT_SUPPORTED, NOT_TESTED, SUPPORTED, Comparison

CLAIMS: dict[int, str] = {
    1: "A vanilla MLP gets worse beyond 2 layers; 1 layer is too weak (Figure 2).",
    2: "D2RL-4 beats MLP-2 for SAC and TD3 on Gym locomotion (Figures 3, 4).",
    3: "D2RL is more sample-efficient on DM Control from states and pixels, most at 100K (Table 1).",
    4: "Dense (concatenation) beats residual (addition) connections (Table 1, ResNet columns).",
    5: "D2RL degrades less from \"easy\" to \"medium\" real-world challenges (Table 2).",
    6: "D2RL keeps a higher effective rank of the penultimate features (Table 3).",
    7: "D2RL on both networks beats either alone; Q-only beats policy-only (Figure 6a).",
    8: "Deeper D2RL (8) is only moderately worse than 4 (Figure 6b).",
    9: "D2RL helps on manipulation and hierarchical tasks (Figures 5, 7).",
    10: "Beyond the paper: which architecture wins at this budget (D2RL beside SimBa and BroNet, issue 18).",
}
SRANK_METRICS = ("srank/policy_features", "srank/policy_weights", "srank/q_features", "srank/q_weights")


@dataclass
class ClaimResult:
    number: int
    text: str
    artifacts: list[str]
    tests: list[SubTest] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    @property
    def verdict(self) -> str:
        return combine([t.verdict for t in self.tests])


def combine(verdicts: list[str]) -> str:
    if not verdicts or all(v == NOT_TESTED for v in verdicts):
        return NOT_TESTED
    if NOT_SUPPORTED in verdicts:
        return NOT_SUPPORTED
    if all(v == SUPPORTED for v in verdicts):
        return SUPPORTED
    return INCONCLUSIVE


# ---- finding variants by their architecture ---------------------------------------------------
def _arch(v: Any) -> tuple:
    return (v.policy_arch, int(v.policy_depth), v.q_arch, int(v.q_depth))


def _variant(artifact: Any, label: str) -> Any:
    return next(v for v in artifact.variants if v.label == label)


def find(variants: list[Any], *, policy: tuple[str, int | None] | None = None,
         q: tuple[str, int | None] | None = None) -> str | None:
    """First variant whose policy/Q (arch, depth) match; depth None matches any."""
    for v in variants:
        if policy and (v.policy_arch != policy[0] or (policy[1] is not None and int(v.policy_depth) != policy[1])):
            continue
        if q and (v.q_arch != q[0] or (q[1] is not None and int(v.q_depth) != q[1])):
            continue
        return v.label
    return None


def groups(artifact: Any) -> list[list[Any]]:
    """Variants grouped by (algo, obs): comparisons never cross algorithms or observation kinds."""
    out: dict[tuple[str, str], list[Any]] = {}
    for v in artifact.variants:
        out.setdefault((v.algo, v.obs), []).append(v)
    return list(out.values())


def dense_pairs(artifact: Any) -> list[tuple[str, str]]:
    """(treatment, baseline) per (algo, obs) group, matched on the declared pair's architectures."""
    t_arch = _arch(_variant(artifact, artifact.treatment))
    b_arch = _arch(_variant(artifact, artifact.baseline))
    gs = groups(artifact)
    if len(gs) == 1:
        return [(artifact.treatment, artifact.baseline)]
    pairs = []
    for g in gs:
        t = next((v.label for v in g if _arch(v) == t_arch), None)
        b = next((v.label for v in g if _arch(v) == b_arch), None)
        if t and b:
            pairs.append((t, b))
    return pairs


# ---- per-claim sub-tests ----------------------------------------------------------------------
@dataclass
class Context:
    """What a claim test needs about one artifact (``pool``: every artifact's context, for claims that
    compare across artifacts, as claim 8 does with Figure 2)."""

    artifact: Any
    profile: str
    sel: pd.DataFrame
    reps: int
    failed: pd.DataFrame = field(default_factory=pd.DataFrame)
    miss: pd.DataFrame = field(default_factory=pd.DataFrame)
    pool: dict[str, Context] = field(default_factory=dict)
    _cache: dict = field(default_factory=dict)

    @property
    def prof(self) -> Any:
        return self.artifact.profile(self.profile)

    @property
    def members(self) -> dict[str, tuple[str, str, int]]:
        if "members" not in self._cache:
            self._cache["members"] = self.artifact.member_hashes(self.profile)
        return self._cache["members"]

    @property
    def final(self) -> int | None:
        """The final step: one number when every env has the same budget, else None (per env)."""
        steps = set(stats.final_steps(self.artifact, self.prof).values())
        return steps.pop() if len(steps) == 1 else None

    @property
    def steps(self) -> list[int]:
        return sorted(score_step_of(self.prof))

    @property
    def budget(self) -> str:
        return budget(self.sel, failed=self.failed).short()

    def scores(self, step: int | None, metric: str | None = None) -> pd.DataFrame:
        key = ("scores", step, metric or self.artifact.metric)
        if key not in self._cache:
            self._cache[key] = stats.artifact_scores(self.sel, self.artifact, self.profile, step, key[2],
                                                     failed=self.failed)
        return self._cache[key]

    def poi(self, x: str, y: str, step: int | None, metric: str | None = None) -> Comparison:
        """P(x > y); cached, as claims and the evidence section ask for the same pairs."""
        m = metric or self.artifact.metric
        a, b = sorted((x, y))
        key = ("poi", a, b, step, m)
        if key not in self._cache:
            self._cache[key] = stats.poi(self.scores(step, m), a, b, m, step, reps=self.reps)
        c = self._cache[key]
        return c if (a, b) == (x, y) else stats.flip(c)


@dataclass(frozen=True)
class Coverage:
    """Which declared runs behind a sub-test are missing (and why) or FAILED: sets of (artifact, variant, env,
    seed), so that sub-tests reading the same runs add up to those runs once."""

    declared: frozenset = frozenset()
    missing: tuple[tuple[tuple, str], ...] = ()
    failed: frozenset = frozenset()

    def __add__(self, o: Coverage) -> Coverage:
        return Coverage(self.declared | o.declared, tuple(dict([*self.missing, *o.missing]).items()),
                        self.failed | o.failed)

    def text(self) -> str:
        parts = []
        if self.missing:
            reasons: dict[str, int] = {}
            for _, r in self.missing:
                reasons[r] = reasons.get(r, 0) + 1
            why = "; ".join(f"{n} × {r}" for r, n in reasons.items())
            parts.append(f"{len(self.missing)} of {len(self.declared)} declared runs missing ({why})")
        if self.failed:
            n = len(self.failed)
            parts.append(f"{n} FAILED run{'s' if n > 1 else ''} counted as failures (the lowest score of their "
                         "environment)")
        return "; ".join(parts)


def _short_reason(reason: str) -> str:
    """`run abc: run status RUNNING; run def: ...` -> `run status RUNNING` (the first run's reason)."""
    first = str(reason).split("; ")[0]
    return first.split(": ", 1)[1] if first.startswith("run ") and ": " in first else first


def coverage(ctx: Context, sc: pd.DataFrame, variants: list[str], step: int | None) -> Coverage:
    members = [m for m in ctx.members.values() if m[0] in variants]
    scored = {(r.variant, r.env, int(r.seed)) for r in sc.itertuples() if not r.failed}
    failed = {(r.variant, r.env, int(r.seed)) for r in sc.itertuples() if r.failed}
    why: dict[tuple, str] = {}
    if not ctx.miss.empty:
        why = {(r.variant, r.env, int(r.seed)): _short_reason(r.reason) for r in ctx.miss.itertuples()}
    name = ctx.artifact.name
    missing: dict[tuple, str] = {}
    failed_keys = set()
    for v, e, s in members:
        key = (v, e, int(s))
        if key in scored:
            continue
        if key in failed:
            failed_keys.add((name, *key))
            continue
        missing[(name, *key)] = why.get(key, f"finished, but no evaluation at {stats.step_text(step)}")
    return Coverage(frozenset((name, v, e, int(s)) for v, e, s in members), tuple(missing.items()),
                    frozenset(failed_keys))


@dataclass
class SubTest:
    """One interval tested against its null: a probability of improvement (null 0.5) or a normalised
    score difference (null 0)."""

    text: str
    verdict: str
    interval: stats.Interval | None = None
    null: float = 0.5
    n: int = 0
    """Fewest seeds per cell behind the interval."""
    kind: str = "poi"
    """How rliable draws it: `poi` (plot_probability_of_improvement) or `diff` (plot_interval_estimates)."""
    label: str = ""
    """Short name: `X,Y` for a POI, the quantity for a difference."""
    budget: str = ""
    cover: Coverage = field(default_factory=Coverage)
    name: str = ""
    """How a verdict sentence names it (``P(X > Y) @ step``); default the label."""

    @property
    def needed(self) -> int | None:
        """Seeds per cell that the measured variance says would decide an inconclusive sub-test."""
        if self.verdict != INCONCLUSIVE:
            return None
        return stats.seeds_to_decide(self.interval, self.null, self.n)

    def decide_text(self) -> str:
        if self.verdict != INCONCLUSIVE or self.interval is None:
            return ""
        n = self.needed
        if n is None:
            return (f"its estimate sits on {self.null:g}, so no number of seeds decides it at this effect size "
                    f"({self.n} seeds per cell now)")
        return f"about {n} seeds per cell would decide it at the measured variance ({self.n} now)"

    def line(self) -> str:
        extra = [t for t in (self.decide_text(), self.cover.text()) if t]
        return self.text + (f" ({'; '.join(extra)})" if extra else "")


def _sub(c: Comparison, ctx: Context, prefix: str = "") -> SubTest:
    sc = ctx.scores(c.step, c.metric)
    step = f" @ {c.step:,}" if c.step is not None and len(ctx.steps) > 1 else ""
    metric = f" [{c.metric}]" if c.metric != ctx.artifact.metric else ""
    return SubTest(f"{prefix}{c.text()}", c.verdict, c.poi, 0.5, c.n, "poi", f"{c.x}{step}{metric},{c.y}",
                   ctx.budget, coverage(ctx, sc, [c.x, c.y], c.step), name=f"P({c.x} > {c.y}){step}{metric}")


def _missing_variant(what: str, ctx: Context) -> SubTest:
    return SubTest(f"{ctx.artifact.name}: no declared variant is {what}", NOT_TESTED)


def tests_dense(ctx: Context) -> list[SubTest]:
    return [_sub(ctx.poi(t, b, ctx.final), ctx) for t, b in dense_pairs(ctx.artifact)]


def tests_declared(ctx: Context) -> list[SubTest]:
    """Claim 9: each declared comparison [baseline, treatment] as labelled (Figure 5's HER pair has a
    depth-3 baseline, so matching by architecture would drop it)."""
    pairs = list(getattr(ctx.artifact, "comparisons", None) or [(ctx.artifact.baseline, ctx.artifact.treatment)])
    return [_sub(ctx.poi(t, b, ctx.final), ctx) for b, t in pairs]


def tests_claim1(ctx: Context) -> list[SubTest]:
    mlps = {int(v.policy_depth): v.label for v in ctx.artifact.variants
            if v.policy_arch == v.q_arch == "mlp" and v.policy_depth == v.q_depth}
    if 2 not in mlps or len(mlps) < 2:
        return [_missing_variant("an MLP of depth 2 plus another MLP depth", ctx)]
    return [_sub(ctx.poi(mlps[2], mlps[d], ctx.final), ctx) for d in sorted(mlps) if d != 2]


def _arrays(sc: pd.DataFrame, variant: str, envs: list[str]) -> list:
    return stats.per_env(sc, variant, envs)


def _diff_sub(text: str, iv: stats.Interval | None, n: int, label: str, budget_: str, cover: Coverage) -> SubTest:
    v = stats.interval_verdict(iv, 0.0, n)
    body = f"{iv.text(3)}" if iv is not None else "no data"
    note = f"; fewer than {stats.MIN_SEEDS} seeds: no verdict" if iv is not None and n < stats.MIN_SEEDS else ""
    return SubTest(f"{text}: {body}{note} → {v}", v, iv, 0.0, n, "diff", label, budget_, cover)


def tests_claim3(ctx: Context) -> list[SubTest]:
    """Normalised score difference D2RL − baseline at the first and the last score step (100K, 500K), each
    with a bootstrap interval, and the difference of the two differences (paired by run) for "most at 100K".

    Scores are min–max normalised per environment over every run of the artifact at both steps together,
    so that the two gains are on one scale (a probability of improvement saturates at 1 and could not rank
    two clear wins)."""
    first, last = ctx.steps[0], ctx.steps[-1]
    both = pd.concat([ctx.scores(first).assign(at=first), ctx.scores(last).assign(at=last)], ignore_index=True)
    both = stats.normalize(both.drop(columns="norm"), by=["env"])
    out = []
    for t, b in dense_pairs(ctx.artifact):
        cover = coverage(ctx, ctx.scores(first), [t, b], first) + coverage(ctx, ctx.scores(last), [t, b], last)
        gains = {}
        for step in sorted({first, last}):
            sc = both[both["at"] == step]
            envs = sorted(set(sc[sc["variant"] == t]["env"]) & set(sc[sc["variant"] == b]["env"]))
            if not envs:
                out.append(SubTest(f"gain of {t} over {b} at {step:,}: no environment has scores for both",
                                   NOT_TESTED))
                continue
            xs, ys = _arrays(sc, t, envs), _arrays(sc, b, envs)
            iv = stats.bootstrap({"x": xs, "y": ys}, lambda s: stats.mean_stat(s["x"]) - stats.mean_stat(s["y"]),
                                 ctx.reps)
            n = min(len(a) for a in xs + ys)
            gains[step] = iv
            out.append(_diff_sub(f"normalised score difference {t} − {b} at {step:,} steps over {len(envs)} env(s)",
                                 iv, n, f"{t} − {b} @ {step:,}", ctx.budget, cover))
        if first == last or len(gains) < 2:
            continue
        # paired: a run's two scores stay together in the resample
        wide = both.pivot_table(index=["variant", "env", "seed"], columns="at", values="norm").dropna().reset_index()
        envs = sorted(set(wide[wide["variant"] == t]["env"]) & set(wide[wide["variant"] == b]["env"]))
        if not envs:
            continue

        def stat(s: stats.Samples) -> Any:
            g_first = stats.mean_stat([a[..., 0] for a in s["x"]]) - stats.mean_stat([a[..., 0] for a in s["y"]])
            g_last = stats.mean_stat([a[..., 1] for a in s["x"]]) - stats.mean_stat([a[..., 1] for a in s["y"]])
            return g_first - g_last

        xs, ys = ([wide[(wide["variant"] == v) & (wide["env"] == e)][[first, last]].to_numpy(float) for e in envs]
                  for v in (t, b))
        iv = stats.bootstrap({"x": xs, "y": ys}, stat, ctx.reps)
        out.append(_diff_sub(f"largest gain at the earliest score step: ({t} − {b} at {first:,}) − ({t} − {b} at "
                             f"{last:,}), paired by run", iv, min(len(a) for a in xs + ys),
                             f"gain @ {first:,} − gain @ {last:,}", ctx.budget, cover))
    return out


def tests_claim4(ctx: Context) -> list[SubTest]:
    t_arch = _arch(_variant(ctx.artifact, ctx.artifact.treatment))
    out = []
    for g in groups(ctx.artifact):
        dense = next((v.label for v in g if _arch(v) == t_arch), None)
        res = find(g, policy=("resnet", t_arch[1]), q=("resnet", t_arch[3])) or find(
            g, policy=("resnet", None), q=("resnet", None))
        if dense and res:
            out += [_sub(ctx.poi(dense, res, s), ctx) for s in ctx.steps]
    return out or [_missing_variant("a ResNet beside the D2RL variant", ctx)]


_LEVEL = re.compile(r"^(?P<domain>.+?)[-_:](?P<level>easy|medium)$", re.IGNORECASE)


def tests_claim5(ctx: Context) -> list[SubTest]:
    levels: dict[str, dict[str, str]] = {}
    for e in ctx.artifact.envs:
        m = _LEVEL.match(env_label(e))
        if m:
            levels.setdefault(m["domain"], {})[m["level"].lower()] = e
    domains = {d: lv for d, lv in levels.items() if {"easy", "medium"} <= set(lv)}
    if not domains:
        return [SubTest(f"{ctx.artifact.name}: no environment pair named *-easy / *-medium", NOT_TESTED)]
    domain_of = {e: d for d, lv in domains.items() for lvl, e in lv.items() if lvl in ("easy", "medium")}
    level_of = {e: lvl for lv in domains.values() for lvl, e in lv.items() if lvl in ("easy", "medium")}
    out = []
    for t, b in dense_pairs(ctx.artifact):
        for step in ctx.steps:
            sc = ctx.scores(step)
            cells = sc[sc["variant"].isin([t, b]) & sc["env"].isin(domain_of)].copy()
            cells["domain"] = cells["env"].map(domain_of)
            cells["level"] = cells["env"].map(level_of)
            # one scale per domain over both levels and both variants, so that the two drops compare
            cells = stats.normalize(cells.drop(columns="norm"), by=["domain"])
            keys = [(v, lvl) for v in (t, b) for lvl in ("easy", "medium")]
            doms = sorted(d for d in domains
                          if all(((cells["domain"] == d) & (cells["variant"] == v) & (cells["level"] == lvl)).any()
                                 for v, lvl in keys))
            what = (f"drop easy → medium of {b} minus that of {t} (each level's runs of a configuration taken as "
                    f"they are, unpaired), normalised score at {stats.step_text(step)}")
            cover = coverage(ctx, sc, [t, b], step)
            if not doms:
                out.append(SubTest(f"{what}: no domain has runs at both levels for both", NOT_TESTED,
                                   budget=ctx.budget, cover=cover))
                continue
            samples = {f"{v}|{lvl}": [cells[(cells["domain"] == d) & (cells["variant"] == v)
                                            & (cells["level"] == lvl)]["norm"].to_numpy(float) for d in doms]
                       for v, lvl in keys}

            def stat(smp: stats.Samples, t=t, b=b) -> Any:
                m = {k: stats.mean_stat(v) for k, v in smp.items()}
                return (m[f"{b}|easy"] - m[f"{b}|medium"]) - (m[f"{t}|easy"] - m[f"{t}|medium"])

            iv = stats.bootstrap(samples, stat, ctx.reps)
            n = min(len(a) for v in samples.values() for a in v)
            out.append(_diff_sub(what, iv, n, f"{b} drop − {t} drop", ctx.budget, cover))
    return out


def tests_claim6(ctx: Context) -> list[SubTest]:
    return [_sub(ctx.poi(t, b, ctx.final, m), ctx) for m in SRANK_METRICS for t, b in dense_pairs(ctx.artifact)]


def tests_claim7(ctx: Context) -> list[SubTest]:
    vs = ctx.artifact.variants
    both = find(vs, policy=("d2rl", None), q=("d2rl", None))
    q_only = find(vs, policy=("mlp", None), q=("d2rl", None))
    pol_only = find(vs, policy=("d2rl", None), q=("mlp", None))
    pairs = [(both, pol_only), (both, q_only), (q_only, pol_only)]
    out = [_sub(ctx.poi(x, y, ctx.final), ctx) for x, y in pairs if x and y]
    if len(out) < len(pairs):
        out.append(_missing_variant("one of D2RL on both / Q only / policy only", ctx))
    return out


def _same_kind(a: Any, b: Any) -> bool:
    return (a.algo, a.obs) == (b.algo, b.obs)


def mlp_depth_reference(ctx: Context, like: Any) -> tuple[Context, str, str] | None:
    """The artifact (Figure 2) holding MLP-2 and MLP-8 of the same algorithm and observations as ``like``,
    on one of ``ctx``'s environments: (its context, MLP-2 label, MLP-8 label)."""
    for other in ctx.pool.values():
        vs = [v for v in other.artifact.variants if _same_kind(v, like)]
        m2 = find(vs, policy=("mlp", 2), q=("mlp", 2))
        m8 = find(vs, policy=("mlp", 8), q=("mlp", 8))
        if m2 and m8 and set(other.artifact.envs) & set(ctx.artifact.envs):
            return other, m2, m8
    return None


def tests_claim8(ctx: Context) -> list[SubTest]:
    """"Only moderately worse": the drop from D2RL-4 to D2RL-8 is smaller than the drop from MLP-2 to
    MLP-8 (Figure 2's runs). Tested as (MLP-2 − MLP-8) − (D2RL-4 − D2RL-8) > 0 on scores min–max
    normalised per environment over the four variants together, with a bootstrap interval. A collapse of
    D2RL-8 makes its drop as large as MLP's or larger, so it cannot support the claim."""
    vs = ctx.artifact.variants
    d4 = find(vs, policy=("d2rl", 4), q=("d2rl", 4))
    d8 = find(vs, policy=("d2rl", 8), q=("d2rl", 8))
    if not (d4 and d8):
        return [_missing_variant("D2RL depth 4 and depth 8", ctx)]
    ref = mlp_depth_reference(ctx, _variant(ctx.artifact, d4))
    if ref is None:
        return [SubTest(f"{ctx.artifact.name}: needs the MLP-2 and MLP-8 runs of a depth sweep (Figure 2) on the "
                        "same environment; none is declared beside it", NOT_TESTED)]
    rctx, m2, m8 = ref
    if rctx.sel.empty:
        return [SubTest(f"{ctx.artifact.name}: the MLP-2 → MLP-8 drop comes from {rctx.artifact.name}, which has "
                        "no finished runs", NOT_TESTED)]
    sd = ctx.scores(ctx.final)
    sm = rctx.scores(rctx.final)
    sd = sd[sd["variant"].isin([d4, d8])].assign(group=lambda d: ctx.artifact.name + ":" + d["variant"])
    sm = sm[sm["variant"].isin([m2, m8])].assign(group=lambda d: rctx.artifact.name + ":" + d["variant"])
    both = stats.normalize(pd.concat([sd, sm], ignore_index=True).drop(columns="norm"), by=["env"])
    keys = {"d4": f"{ctx.artifact.name}:{d4}", "d8": f"{ctx.artifact.name}:{d8}",
            "m2": f"{rctx.artifact.name}:{m2}", "m8": f"{rctx.artifact.name}:{m8}"}
    envs = sorted(set.intersection(*(set(both[both["group"] == g]["env"]) for g in keys.values())))
    cover = coverage(ctx, ctx.scores(ctx.final), [d4, d8], ctx.final) + coverage(rctx, rctx.scores(rctx.final),
                                                                                   [m2, m8], rctx.final)
    budgets = f"{ctx.artifact.name}: {ctx.budget}; {rctx.artifact.name}: {rctx.budget}"
    what = (f"drop {m2} → {m8} ({rctx.artifact.name}) minus drop {d4} → {d8} ({ctx.artifact.name}), "
            "normalised score at each artifact's final step")
    if not envs:
        return [SubTest(f"{what}: no environment has scores for all four", NOT_TESTED, budget=budgets, cover=cover)]
    samples = {k: [both[(both["group"] == g) & (both["env"] == e)].sort_values("seed")["norm"].to_numpy(float)
                   for e in envs] for k, g in keys.items()}

    def stat(s: stats.Samples) -> Any:
        m = {k: stats.mean_stat(v) for k, v in s.items()}
        return (m["m2"] - m["m8"]) - (m["d4"] - m["d8"])

    iv = stats.bootstrap(samples, stat, ctx.reps)
    n = min(len(a) for v in samples.values() for a in v)
    steps = {ctx.final, rctx.final}
    if len(steps) > 1:
        what += f" (the two artifacts end at different steps: {', '.join(f'{s:,}' for s in sorted(steps))})"
    return [_diff_sub(what, iv, n, "MLP drop − D2RL drop", budgets, cover)]


def tests_winner(ctx: Context) -> list[SubTest]:
    """Claim 10: per (algo, obs) group, the variant of highest IQM (normalised score, final step) wins if
    P(it > Y) lies above 0.5 for every other variant Y; a reversed P would mean it was not the best."""
    sc = ctx.scores(ctx.final)
    out = []
    for g in groups(ctx.artifact):
        iqms = {v.label: stats.iqm(sc, v.label, reps=ctx.reps)[0] for v in g}
        scored = [label for label, iv in iqms.items() if iv is not None]
        if len(scored) < 2:
            out.append(_missing_variant("two scored variants of one algorithm", ctx))
            continue
        best = max(scored, key=lambda label: iqms[label].point)
        out += [_sub(ctx.poi(best, y, ctx.final), ctx, prefix=f"highest IQM {best}: ") for y in scored if y != best]
    return out


TESTS: dict[int, Callable[[Context], list[SubTest]]] = {
    1: tests_claim1, 2: tests_dense, 3: tests_claim3, 4: tests_claim4, 5: tests_claim5,
    6: tests_claim6, 7: tests_claim7, 8: tests_claim8, 9: tests_declared, 10: tests_winner,
}


# ---- evaluation and report --------------------------------------------------------------------
@dataclass
class ArtifactEvidence:
    name: str
    title: str
    budget: str
    n_missing: int
    n_declared: int
    n_failed: int
    step: int | None
    metric: str
    iqm: list[tuple[str, stats.Interval | None, int, list[str]]]
    means: pd.DataFrame
    comparisons: list[Comparison]
    unavailable: list[str] = field(default_factory=list)
    """`<variant> @ <env>: <why>` for each grid point that cannot run here (not built, or declared unavailable)."""


def _usable(artifact: Any, profile: str) -> str | None:
    try:
        artifact.profile(profile)
        artifact.member_hashes(profile)
    except Exception as e:  # noqa: BLE001 - a declaration without this profile is reported, not fatal
        return f"profile {profile!r} not declared for {artifact.name} ({e})"
    return None


def evidence(ctx: Context) -> ArtifactEvidence:
    a = ctx.artifact
    metric = "srank/q_features" if str(a.metric).startswith("srank") else a.metric
    sc = ctx.scores(ctx.final, metric)
    iq = [(v.label, *stats.iqm(sc, v.label, reps=ctx.reps)) for v in a.variants]
    declared = getattr(a, "comparisons", None) or [(a.baseline, a.treatment)]
    comps = [ctx.poi(t, b, ctx.final, metric) for b, t in declared]
    n_failed = len(ctx.failed)
    gone = [f"{label} @ {env_label(env)}: {'; '.join(why)}" for (env, label), why in unbuilt(a, ctx.profile).items()]
    return ArtifactEvidence(a.name, a.title, budget(ctx.sel, metric, ctx.failed).text(), len(ctx.miss) - n_failed,
                            len(ctx.members), n_failed, ctx.final, metric, iq, stats.env_means(sc), comps, gone)


def context(df: pd.DataFrame, artifact: Any, profile: str, reps: int) -> Context:
    """The claim tests' view of one artifact; a member of an unavailable grid point is missing for that reason."""
    miss = missing(df, artifact, profile)
    gone = unbuilt(artifact, profile)
    if gone and not miss.empty:
        miss["reason"] = [f"unavailable: {'; '.join(gone[(r.env, r.variant)])}" if (r.env, r.variant) in gone
                          else r.reason for r in miss.itertuples()]
    return Context(artifact, profile, select(df, artifact, profile), reps, failed=failures(df, artifact, profile),
                   miss=miss)


def evaluate(df: pd.DataFrame, artifacts: dict[str, Any], profile: str, reps: int = stats.REPS,
             only: list[int] | None = None) -> tuple[list[ClaimResult], dict[str, ArtifactEvidence]]:
    """Verdict of each claim (or only those numbered in ``only``) and the evidence per artifact that tests one.

    ``artifacts`` may hold more than the claims' own artifacts: claim 8 reads Figure 2's MLP runs."""
    ctxs: dict[str, Context] = {}
    skipped: dict[str, str] = {}
    for name, a in artifacts.items():
        why = _usable(a, profile)
        if why:
            skipped[name] = why
            continue
        ctxs[name] = context(df, a, profile, reps)
    for c in ctxs.values():
        c.pool = ctxs
    results, ev = [], {}
    for n, text in CLAIMS.items():
        if only is not None and n not in only:
            continue
        names = [name for name, a in artifacts.items() if n in list(a.claims)]
        r = ClaimResult(n, text, names)
        if not names:
            r.notes.append("no declared artifact tests this claim")
        for name in names:
            if name in skipped:
                r.notes.append(skipped[name])
                r.tests.append(SubTest(f"{name}: {skipped[name]}", NOT_TESTED))
                continue
            ctx = ctxs[name]
            if name not in ev:
                ev[name] = evidence(ctx)
            if ctx.sel.empty and ctx.failed.empty:
                r.tests.append(SubTest(f"{name}: no finished runs", NOT_TESTED,
                                       cover=coverage(ctx, ctx.scores(ctx.final), ctx.artifact.labels
                                                      if hasattr(ctx.artifact, "labels") else
                                                      [v.label for v in ctx.artifact.variants], ctx.final)))
                continue
            for t in TESTS[n](ctx):
                t.text = f"{name}: {t.text}"
                t.budget = t.budget or ctx.budget
                r.tests.append(t)
        results.append(r)
    return results, ev


def verdict_sentence(r: ClaimResult) -> str:
    """The claim's verdict, the budget it holds at, and (inconclusive) the interval and the seeds that would
    decide it, in one sentence; then what is missing."""
    v = r.verdict
    budgets = "; ".join(dict.fromkeys(t.budget for t in r.tests if t.budget)) or "no finished runs"
    if v == NOT_TESTED:
        head = f"{v}: {'; '.join(t.text for t in r.tests) or 'no declared artifact tests it'}"
    elif v == SUPPORTED:
        ivs = ", ".join(f"{t.name or t.label} {t.interval.text()}" for t in r.tests if t.interval is not None)
        head = f"{v} at {budgets}: every interval lies beyond its null ({ivs})"
    elif v == NOT_SUPPORTED:
        bad = [t for t in r.tests if t.verdict == NOT_SUPPORTED and t.interval is not None]
        ivs = ", ".join(f"{t.name or t.label} {t.interval.text()} (null {t.null:g})" for t in bad)
        head = f"{v} at {budgets}: reversed, {ivs}"
    else:
        open_ = [t for t in r.tests if t.verdict == INCONCLUSIVE and t.interval is not None]
        needs = [t.needed for t in open_]
        ivs = ", ".join(f"{t.name or t.label} {t.interval.text()} (null {t.null:g})" for t in open_)
        if open_ and all(n is not None for n in needs):
            decide = f"about {max(needs)} seeds per cell would decide it at the measured variance"
        elif open_:
            decide = ("at least one estimate sits on its null, so more seeds alone would not decide it at this "
                      "effect size")
        else:
            decide = "some sub-tests had no data"
        verb = "includes its" if len(open_) == 1 else "include their"
        head = f"{v} at {budgets}: {ivs or 'no interval'} {verb} null; {decide}"
    cover = Coverage()
    for t in r.tests:
        cover = cover + t.cover
    extra = cover.text()
    return head + (f"; {extra}" if extra else "") + "."


def _means_md(e: ArtifactEvidence) -> list[str]:
    if e.means.empty:
        return []
    variants = [label for label, *_ in e.iqm]
    envs = list(dict.fromkeys(e.means["env"]))
    lines = ["| env | " + " | ".join(variants) + " |", "| --- |" + " ---: |" * len(variants)]
    for env in envs:
        cells = []
        for v in variants:
            r = e.means[(e.means["env"] == env) & (e.means["variant"] == v)]
            if r.empty:
                cells.append("—")
            else:
                m, s, k = r.iloc[0]["mean"], r.iloc[0]["sd"], int(r.iloc[0]["n"])
                cells.append(f"{m:.1f} ± {s:.1f} (n={k})" if pd.notna(s) else f"{m:.1f} (n={k})")
        lines.append(f"| {env_label(env)} | " + " | ".join(cells) + " |")
    return lines


def render(results: list[ClaimResult], ev: dict[str, ArtifactEvidence], profile: str,
           reps: int = stats.REPS, floor: list[str] | None = None) -> str:
    out = [
        f"# Paper claims: verdicts at profile `{profile}`", "",
        "Generated by `d2rl-plot` from the tidy run table (`runs.csv` beside this file): FINISHED runs are "
        "scored, a FAILED run counts as a failure of its variant (the lowest score of its environment), "
        "and a verdict drawn on fewer runs than declared says how many are missing and why.", "",
        "How verdicts are drawn:",
        f"- Probability of improvement P(X > Y) (rliable's definition: Mann–Whitney per environment, "
        f"averaged) or a normalised score difference, each with a 95% stratified-bootstrap interval ({reps} "
        f"resamples; runs resampled within each environment, so environments may hold different numbers of "
        f"seeds). A sub-test is `{SUPPORTED}` if the interval lies above its null (0.5 for P(X > Y), 0 for a "
        f"difference), `{NOT_SUPPORTED}` if below, else `{INCONCLUSIVE}`.",
        f"- An `{INCONCLUSIVE}` sub-test names the seeds per cell that would decide it at the measured variance: "
        "n · (half-width / distance of the estimate from the null)², the interval shrinking as 1/√n.",
        f"- With fewer than {stats.MIN_SEEDS} seeds per environment the bootstrap interval is (near) "
        f"degenerate, so such a sub-test is `{INCONCLUSIVE}` whatever its interval says.",
        f"- A claim is `{SUPPORTED}` only if all its sub-tests are, `{NOT_SUPPORTED}` if any is reversed, "
        f"`{NOT_TESTED}` when none had data.",
        "- Scores: the evaluation at or just below the step (within one evaluation interval), normalised per "
        "environment by min–max over all runs of that environment in the artifact.",
        "- Claim 3 compares normalised score differences at the first and last score steps (100K and 500K in "
        "the paper) and their difference, paired by run; claim 8 compares the drop D2RL-4 → D2RL-8 with the "
        "drop MLP-2 → MLP-8 of the depth sweep (Figure 2).",
        "- The rliable plots of each claim's intervals are under `rliable/`.",
        "",
        "| claim | verdict | artifacts |", "| --- | --- | --- |",
    ]
    out += [f"| {r.number} | {r.verdict} | {', '.join(r.artifacts) or '—'} |" for r in results]
    out.append("")
    out += floor or []  # does each baseline learn at this budget (analysis.floor)
    for r in results:
        out += [f"## Claim {r.number}: {r.text}", "", f"**Verdict: {verdict_sentence(r)}**", ""]
        for name in r.artifacts:
            if name in ev:
                e = ev[name]
                failed = f", {e.n_failed} FAILED" if e.n_failed else ""
                out.append(f"- `{name}` budget used: {e.budget}; {e.n_missing} of {e.n_declared} declared "
                           f"runs missing{failed} (see missing.csv).")
                out += [f"- `{name}` unavailable here, not run: {u}" for u in e.unavailable]
        out += [f"- note: {n}" for n in r.notes]
        if r.tests:
            out += ["", "Sub-tests:"] + [f"- {t.line()}" for t in r.tests]
        out.append("")
    out += ["## Evidence per artifact", ""]
    for e in ev.values():
        step = stats.step_text(e.step)
        out += [f"### {e.name}: {e.title}", "", f"Budget used: {e.budget}.", ""]
        if e.unavailable:
            out += ["Unavailable here, not run:"] + [f"- {u}" for u in e.unavailable] + [""]
        out.append(f"IQM of normalised `{e.metric}` at {step} (95% CI):")
        for label, iv, n, envs in e.iqm:
            txt = iv.text() if iv else "no scores"
            out.append(f"- {label}: {txt}" + (f" (≥{n} seeds × {len(envs)} envs)" if iv else ""))
        if e.comparisons:
            out += ["", "Declared comparisons (P(treatment > baseline), 95% CI):"]
            out += [f"- {c.text()}" for c in e.comparisons]
        means = _means_md(e)
        if means:
            out += ["", f"Per-environment mean ± SD (sample) of raw `{e.metric}` at {step}:", ""] + means
        out.append("")
    return "\n".join(out)


def write_claims(df: pd.DataFrame, artifacts: dict[str, Any], profile: str, out_dir: Path,
                 reps: int = stats.REPS, only: list[int] | None = None, plots: bool = False) -> Path:
    """Write ``<out_dir>/CLAIMS.md`` (and, with ``plots``, the rliable plots under ``<out_dir>/rliable/``)."""
    return write_claims_and_plots(df, artifacts, profile, out_dir, reps, only, plots)[0]


def write_claims_and_plots(df: pd.DataFrame, artifacts: dict[str, Any], profile: str, out_dir: Path,
                           reps: int = stats.REPS, only: list[int] | None = None,
                           plots: bool = True, floor: list[str] | None = None) -> list[Path]:
    results, ev = evaluate(df, artifacts, profile, reps=reps, only=only)
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / "CLAIMS.md"
    path.write_text(render(results, ev, profile, reps, floor=floor))
    written = [path]
    if plots:
        from analysis import rliable_plots

        written += rliable_plots.plot_all(results, ev, out_dir / "rliable")
    return written
