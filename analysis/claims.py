"""Verdicts on the paper's claims (docs: paper-matrix.md, "Paper claims to test"), from the intervals.

Each claim is tested by the artifacts that declare it (``Artifact.claims``). A claim is broken into
sub-tests (a probability of improvement, or two intervals that should separate); the claim is
`supported` only when every sub-test is, `not supported` when any sub-test is reversed, and
otherwise `inconclusive at this budget`. No verdict is more confident than its intervals.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from analysis import stats
from analysis.select import budget, env_label, missing, score_step_of, select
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
}
SRANK_METRICS = ("srank/policy_features", "srank/policy_weights", "srank/q_features", "srank/q_weights")


@dataclass
class SubTest:
    text: str
    verdict: str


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
    """What a claim test needs about one artifact."""

    artifact: Any
    profile: str
    sel: pd.DataFrame
    reps: int
    _cache: dict = field(default_factory=dict)

    @property
    def prof(self) -> Any:
        return self.artifact.profile(self.profile)

    @property
    def final(self) -> int | None:
        """The final step: one number when every env has the same budget, else None (per env)."""
        steps = set(stats.final_steps(self.artifact, self.prof).values())
        return steps.pop() if len(steps) == 1 else None

    @property
    def steps(self) -> list[int]:
        return sorted(score_step_of(self.prof))

    def scores(self, step: int | None, metric: str | None = None) -> pd.DataFrame:
        key = ("scores", step, metric or self.artifact.metric)
        if key not in self._cache:
            self._cache[key] = stats.artifact_scores(self.sel, self.artifact, self.profile, step, key[2])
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


def _sub(c: Comparison, prefix: str = "") -> SubTest:
    return SubTest(f"{prefix}{c.text()}", c.verdict)


def _missing_variant(what: str, ctx: Context) -> SubTest:
    return SubTest(f"{ctx.artifact.name}: no declared variant is {what}", NOT_TESTED)


def tests_dense(ctx: Context) -> list[SubTest]:
    return [_sub(ctx.poi(t, b, ctx.final)) for t, b in dense_pairs(ctx.artifact)]


def tests_claim1(ctx: Context) -> list[SubTest]:
    mlps = {int(v.policy_depth): v.label for v in ctx.artifact.variants
            if v.policy_arch == v.q_arch == "mlp" and v.policy_depth == v.q_depth}
    if 2 not in mlps or len(mlps) < 2:
        return [_missing_variant("an MLP of depth 2 plus another MLP depth", ctx)]
    return [_sub(ctx.poi(mlps[2], mlps[d], ctx.final)) for d in sorted(mlps) if d != 2]


def tests_claim3(ctx: Context) -> list[SubTest]:
    first, last = ctx.steps[0], ctx.steps[-1]
    out = []
    for t, b in dense_pairs(ctx.artifact):
        early = ctx.poi(t, b, first)
        out.append(_sub(early))
        if last != first:
            late = ctx.poi(t, b, last)
            v = stats.separation_verdict(early.poi, late.poi)
            if v != NOT_TESTED and min(early.n_x, early.n_y, late.n_x, late.n_y) < stats.MIN_SEEDS:
                v = INCONCLUSIVE
            late_txt = late.poi.text() if late.poi else "no data"
            early_txt = early.poi.text() if early.poi else "no data"
            out.append(SubTest(f"largest gain at the earliest score step: P({t} > {b}) at {first:,} "
                               f"{early_txt} above the one at {last:,} {late_txt} (intervals must "
                               f"separate) → {v}", v))
    return out


def tests_claim4(ctx: Context) -> list[SubTest]:
    t_arch = _arch(_variant(ctx.artifact, ctx.artifact.treatment))
    out = []
    for g in groups(ctx.artifact):
        dense = next((v.label for v in g if _arch(v) == t_arch), None)
        res = find(g, policy=("resnet", t_arch[1]), q=("resnet", t_arch[3])) or find(
            g, policy=("resnet", None), q=("resnet", None))
        if dense and res:
            out += [_sub(ctx.poi(dense, res, s)) for s in ctx.steps]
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
    out = []
    for t, b in dense_pairs(ctx.artifact):
        for step in ctx.steps:
            sc = ctx.scores(step)
            rows = []
            for d, lv in domains.items():
                for variant in (t, b):
                    mine = sc[sc["variant"] == variant]
                    easy = mine[mine["env"] == lv["easy"]].set_index("seed")["value"]
                    med = mine[mine["env"] == lv["medium"]].set_index("seed")["value"]
                    for seed in sorted(set(easy.index) & set(med.index)):
                        rows.append({"variant": variant, "env": d, "seed": seed,
                                     "value": float(med[seed] - easy[seed])})
            change = stats.normalize(pd.DataFrame(rows, columns=["variant", "env", "seed", "value"]))
            c = stats.poi(change, t, b, "medium − easy score (same seed)", step, reps=ctx.reps)
            out.append(_sub(c, "smaller loss from easy to medium: "))
    return out


def tests_claim6(ctx: Context) -> list[SubTest]:
    return [_sub(ctx.poi(t, b, ctx.final, m)) for m in SRANK_METRICS for t, b in dense_pairs(ctx.artifact)]


def tests_claim7(ctx: Context) -> list[SubTest]:
    vs = ctx.artifact.variants
    both = find(vs, policy=("d2rl", None), q=("d2rl", None))
    q_only = find(vs, policy=("mlp", None), q=("d2rl", None))
    pol_only = find(vs, policy=("d2rl", None), q=("mlp", None))
    pairs = [(both, pol_only), (both, q_only), (q_only, pol_only)]
    out = [_sub(ctx.poi(x, y, ctx.final)) for x, y in pairs if x and y]
    if len(out) < len(pairs):
        out.append(_missing_variant("one of D2RL on both / Q only / policy only", ctx))
    return out


def tests_claim8(ctx: Context) -> list[SubTest]:
    vs = ctx.artifact.variants
    d4 = find(vs, policy=("d2rl", 4), q=("d2rl", 4))
    d8 = find(vs, policy=("d2rl", 8), q=("d2rl", 8))
    if not (d4 and d8):
        return [_missing_variant("D2RL depth 4 and depth 8", ctx)]
    c = ctx.poi(d4, d8, ctx.final)
    return [_sub(c, "direction only (the paper gives no threshold for 'moderately'; see the IQMs): ")]


TESTS: dict[int, Callable[[Context], list[SubTest]]] = {
    1: tests_claim1, 2: tests_dense, 3: tests_claim3, 4: tests_claim4, 5: tests_claim5,
    6: tests_claim6, 7: tests_claim7, 8: tests_claim8, 9: tests_dense,
}


# ---- evaluation and report --------------------------------------------------------------------
@dataclass
class ArtifactEvidence:
    name: str
    title: str
    budget: str
    n_missing: int
    n_declared: int
    step: int | None
    metric: str
    iqm: list[tuple[str, stats.Interval | None, int, list[str]]]
    means: pd.DataFrame
    comparisons: list[Comparison]


def _usable(artifact: Any, profile: str) -> str | None:
    try:
        artifact.profile(profile)
        artifact.member_hashes(profile)
    except Exception as e:  # noqa: BLE001 - a declaration without this profile is reported, not fatal
        return f"profile {profile!r} not declared for {artifact.name} ({e})"
    return None


def evidence(ctx: Context, df: pd.DataFrame) -> ArtifactEvidence:
    a = ctx.artifact
    metric = "srank/q_features" if str(a.metric).startswith("srank") else a.metric
    sc = ctx.scores(ctx.final, metric)
    iq = [(v.label, *stats.iqm(sc, v.label, reps=ctx.reps)) for v in a.variants]
    miss = missing(df, a, ctx.profile)
    declared = getattr(a, "comparisons", None) or [(a.baseline, a.treatment)]
    comps = [ctx.poi(t, b, ctx.final, metric) for b, t in declared]
    return ArtifactEvidence(a.name, a.title, budget(ctx.sel, metric).text(), len(miss),
                            len(a.member_hashes(ctx.profile)), ctx.final, metric, iq, stats.env_means(sc), comps)


def evaluate(df: pd.DataFrame, artifacts: dict[str, Any], profile: str, reps: int = stats.REPS,
             only: list[int] | None = None) -> tuple[list[ClaimResult], dict[str, ArtifactEvidence]]:
    """Verdict of each claim (or only those numbered in ``only``) and the evidence per artifact."""
    ctxs: dict[str, Context] = {}
    ev: dict[str, ArtifactEvidence] = {}
    skipped: dict[str, str] = {}
    for name, a in artifacts.items():
        why = _usable(a, profile)
        if why:
            skipped[name] = why
            continue
        ctxs[name] = Context(a, profile, select(df, a, profile), reps)
        ev[name] = evidence(ctxs[name], df)
    results = []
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
            if ctx.sel.empty:
                r.tests.append(SubTest(f"{name}: no finished runs", NOT_TESTED))
                continue
            r.tests += [SubTest(f"{name}: {t.text}", t.verdict) for t in TESTS[n](ctx)]
        results.append(r)
    return results, ev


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
           reps: int = stats.REPS) -> str:
    out = [
        f"# Paper claims: verdicts at profile `{profile}`", "",
        "Generated by `d2rl-plot all` from logged MLflow runs (finished runs only).", "",
        "How verdicts are drawn:",
        f"- Probability of improvement P(X > Y) (rliable, Mann–Whitney per environment, averaged) with a "
        f"95% stratified-bootstrap interval ({reps} resamples). A sub-test is `{SUPPORTED}` if the lower "
        f"bound > 0.5, `{NOT_SUPPORTED}` if the upper bound < 0.5, else `{INCONCLUSIVE}`; orderings between "
        "two intervals need the intervals to separate.",
        f"- With fewer than {stats.MIN_SEEDS} seeds per environment the bootstrap interval is (near) "
        f"degenerate, so such a sub-test is `{INCONCLUSIVE}` whatever its interval says; with few seeds "
        "(below the paper's 5) percentile bootstrap intervals are still on the narrow side.",
        f"- A claim is `{SUPPORTED}` only if all its sub-tests are, `{NOT_SUPPORTED}` if any is reversed, "
        f"`{NOT_TESTED}` when none had data.",
        "- Scores: the evaluation at or just below the step (within one evaluation interval); IQM is over "
        "scores normalised per environment by min–max over all runs of that environment in the artifact.",
        "",
        "| claim | verdict | artifacts |", "| --- | --- | --- |",
    ]
    out += [f"| {r.number} | {r.verdict} | {', '.join(r.artifacts) or '—'} |" for r in results]
    out.append("")
    for r in results:
        out += [f"## Claim {r.number}: {r.text}", "", f"**Verdict: {r.verdict}**", ""]
        for name in r.artifacts:
            if name in ev:
                e = ev[name]
                out.append(f"- `{name}` budget used: {e.budget}; {e.n_missing} of {e.n_declared} declared "
                           "runs missing (see missing.csv).")
        out += [f"- note: {n}" for n in r.notes]
        if r.tests:
            out += ["", "Sub-tests:"] + [f"- {t.text}" for t in r.tests]
        out.append("")
    out += ["## Evidence per artifact", ""]
    for e in ev.values():
        step = stats.step_text(e.step)
        out += [f"### {e.name}: {e.title}", "", f"Budget used: {e.budget}.", "",
                f"IQM of normalised `{e.metric}` at {step} (95% CI):"]
        for label, iv, n, envs in e.iqm:
            txt = iv.text() if iv else "no scores"
            out.append(f"- {label}: {txt}" + (f" ({n} seeds × {len(envs)} envs)" if iv else ""))
        if e.comparisons:
            out += ["", "Declared comparisons (P(treatment > baseline), 95% CI):"]
            out += [f"- {c.text()}" for c in e.comparisons]
        means = _means_md(e)
        if means:
            out += ["", f"Per-environment mean ± SD (sample) of raw `{e.metric}` at {step}:", ""] + means
        out.append("")
    return "\n".join(out)


def write_claims(df: pd.DataFrame, artifacts: dict[str, Any], profile: str, out_dir: Path,
                 reps: int = stats.REPS, only: list[int] | None = None) -> Path:
    results, ev = evaluate(df, artifacts, profile, reps=reps, only=only)
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / "CLAIMS.md"
    path.write_text(render(results, ev, profile, reps))
    return path
