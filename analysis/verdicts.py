"""The verdict engine: one artifact's view of its runs (``Context``), sub-tests (an interval against its null),
which environments may decide them, and how a claim's sub-tests combine into one verdict.

A sub-test reads only environments where the artifact's baseline has learned at this budget (it beats the floor,
``analysis.floor.decidable``): a comparison between two variants that both still act like the floor policy
decides nothing, whatever its interval says. Environments left out are listed with the reason; a sub-test left
with none is `not decidable at this budget`, and it does not enter its claim's verdict. A claim is `supported`
only when every deciding sub-test is, `not supported` when one is reversed, `not decidable at this budget` when
none could be decided, else `inconclusive`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from analysis import anchors, efficiency, stats
from analysis.select import budget, env_label, score_step_of
from analysis.stats import INCONCLUSIVE, NOT_SUPPORTED, NOT_TESTED, SUPPORTED, Comparison

NOT_DECIDABLE = "not decidable at this budget"
VERDICTS = (SUPPORTED, NOT_SUPPORTED, INCONCLUSIVE, NOT_DECIDABLE, NOT_TESTED)


# ---- which runs a sub-test reads, and which are missing -----------------------------------------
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


# ---- one artifact's view -----------------------------------------------------------------------
@dataclass
class Context:
    """What a claim test needs about one artifact (``pool``: every artifact's context, for claims that
    compare across artifacts, as claim 8 does with Figure 2).

    ``decidable``: env -> None where the baseline has learned, else the reason it has not (None for the whole
    map: no floor was checked, every env decides). ``floors``: env -> the floor (``analysis.floor.Floor``), the
    lower anchor. ``init_srank``: srank of the freshly initialised nets (env, variant, seed, metric, value) for
    runs that did not log step 0."""

    artifact: Any
    profile: str
    sel: pd.DataFrame
    reps: int
    failed: pd.DataFrame = field(default_factory=pd.DataFrame)
    miss: pd.DataFrame = field(default_factory=pd.DataFrame)
    pool: dict[str, Context] = field(default_factory=dict)
    decidable: dict[str, str | None] | None = None
    floors: dict[str, Any] = field(default_factory=dict)
    init_srank: pd.DataFrame | None = None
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

    def step_of(self, env: str, step: int | None) -> int:
        return int(step) if step is not None else stats.final_steps(self.artifact, self.prof)[env]

    # ---- anchors and scores ----
    def anchor(self, env: str, metric: str, step: int | None) -> anchors.Anchor | None:
        key = ("anchor", env, metric, step)
        if key not in self._cache:
            at = self.step_of(env, step)
            if ("raw", metric, at) not in self._cache:
                self._cache[("raw", metric, at)] = stats.artifact_scores(self.sel, self.artifact, self.profile, at,
                                                                         metric, failed=self.failed)
            raw = self._cache[("raw", metric, at)]
            base = anchors.baseline_of(self.artifact, env)
            vals = raw[(raw["env"] == env) & (raw["variant"] == base) & ~raw["failed"].astype(bool)]["value"]
            f = self.floors.get(env)
            f_value = None if f is None else f.value
            f_from = "" if f is None else floor_text(f)
            self._cache[key] = anchors.anchor(self.artifact, env, metric, at, f_value, f_from,
                                              vals.to_numpy(float))
        return self._cache[key]

    def anchored(self, sc: pd.DataFrame, metric: str, step: int | None) -> pd.DataFrame:
        """``sc`` normalised on the fixed anchors of each env at ``step`` (min–max where an env has none)."""
        fixed = {}
        for e in sorted(set(sc["env"])):
            a = self.anchor(e, metric, step)
            if a is not None:
                fixed[e] = (a.lower, a.upper)
        return stats.normalize(sc.drop(columns="norm"), anchors=fixed)

    def scores(self, step: int | None, metric: str | None = None) -> pd.DataFrame:
        key = ("scores", step, metric or self.artifact.metric)
        if key not in self._cache:
            sc = stats.artifact_scores(self.sel, self.artifact, self.profile, step, key[2], failed=self.failed)
            self._cache[key] = self.anchored(sc, key[2], step)
        return self._cache[key]

    # ---- decidability ----
    def undecided(self, env: str) -> str | None:
        """Why ``env`` cannot decide a sub-test of this artifact (its baseline has not learned), else None."""
        if self.decidable is None:
            return None
        if env not in self.decidable:
            return "no floor check for this environment (no floor measured, or no baseline run)"
        return self.decidable[env]

    def split(self, envs: list[str]) -> tuple[list[str], dict[str, str]]:
        """(envs that decide, {env left out: why})."""
        keep, out = [], {}
        for e in envs:
            why = self.undecided(e)
            if why is None:
                keep.append(e)
            else:
                out[e] = why
        return keep, out

    def poi(self, x: str, y: str, step: int | None, metric: str | None = None,
            envs: list[str] | None = None) -> Comparison:
        """P(x > y) over ``envs`` (default: every env with scores); cached, as claims and the evidence section
        ask for the same pairs."""
        m = metric or self.artifact.metric
        a, b = sorted((x, y))
        key = ("poi", a, b, step, m, tuple(envs) if envs is not None else None)
        if key not in self._cache:
            sc = self.scores(step, m)
            if envs is not None:
                sc = sc[sc["env"].isin(envs)]
            self._cache[key] = stats.poi(sc, a, b, m, step, reps=self.reps)
        c = self._cache[key]
        return c if (a, b) == (x, y) else stats.flip(c)


def joint_budget(ctxs: list[Context]) -> str:
    """One budget for a sub-test that reads several artifacts (claim 8's two, claim 2's pool): their runs' steps,
    the seeds per cell over every artifact's cells (a cell is an artifact's variant on an env) and widths."""
    sel = pd.concat([c.sel.assign(variant=c.artifact.name + ":" + c.sel["variant"]) for c in ctxs],
                    ignore_index=True)
    failed = [c.failed.assign(variant=c.artifact.name + ":" + c.failed["variant"]) for c in ctxs
              if not c.failed.empty]
    return budget(sel, failed=pd.concat(failed, ignore_index=True) if failed else None).short()


def floor_text(f: Any) -> str:
    """`the do-nothing floor (uniform random -66.3, do-nothing 990.1)`: which policy is the floor, and both."""
    both = ", ".join(f"{w} {v:.1f}" for w, v in (("uniform random", f.random), ("do-nothing", f.do_nothing))
                     if v is not None)
    return f"the {f.label} floor" + (f" ({both})" if both else "")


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


# ---- sub-tests ---------------------------------------------------------------------------------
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
    left_out: dict[str, str] = field(default_factory=dict)
    """{env: why} for the envs this sub-test would read but may not (not decidable at this budget)."""
    decides: bool = True
    """False: reported beside the verdict, never part of it (claim 6's feature srank)."""
    effects: list[Any] = field(default_factory=list)
    """The paper's-effect question, where the paper prints this difference (``analysis.paper_effect``)."""
    efficiency: Any = None
    """X − Y of the normalised area under the evaluation curve (``analysis.efficiency``): describes only."""

    @property
    def too_few(self) -> bool:
        """Under MIN_SEEDS in a cell: no variance worth scaling, so no estimate of the seeds that would decide it."""
        return self.n < stats.MIN_SEEDS

    @property
    def needed(self) -> int | None:
        """Seeds per cell that the measured variance says would decide an inconclusive sub-test."""
        if self.verdict != INCONCLUSIVE or self.too_few:
            return None
        return stats.seeds_to_decide(self.interval, self.null, self.n)

    def rules_out(self) -> str:
        """What an inconclusive interval still excludes at 95%: gains above its upper end. Nothing under MIN_SEEDS
        in a cell: a bootstrap over one or two seeds has no such coverage (one seed gives a zero-width interval)."""
        if self.verdict != INCONCLUSIVE or self.interval is None or self.too_few:
            return ""
        hi = self.interval.hi
        if self.kind == "poi":
            if hi >= 1.0:
                return "it excludes no probability of improvement"
            return f"a probability of improvement above {hi:.2f} is excluded at 95%"
        return f"gains above {hi:+.3f} (normalised) are excluded at 95%"

    def decide_text(self) -> str:
        if self.verdict != INCONCLUSIVE or self.interval is None:
            return ""
        if self.too_few:
            return (f"{self.n} seed(s) in its smallest cell: too few for its interval to hold at 95%, and too few to "
                    "estimate how many would decide it")
        n = self.needed
        if n is None:
            return (f"{self.rules_out()}; its estimate sits on {self.null:g}, so no number of seeds decides it at "
                    f"this effect size ({self.n} seeds per cell now)")
        return f"{self.rules_out()}; about {n} seeds per cell would decide it at the measured variance ({self.n} now)"

    def left_text(self) -> str:
        if not self.left_out or self.verdict == NOT_DECIDABLE:
            return ""
        return "left out, not decidable at this budget: " + "; ".join(
            f"{env_label(e)}: {why}" for e, why in self.left_out.items())

    def line(self) -> str:
        extra = [t for t in (self.decide_text(), self.left_text(), self.cover.text()) if t]
        out = self.text + (f" ({'; '.join(extra)})" if extra else "")
        if self.efficiency is not None:
            out += f"; {self.efficiency.text()}"
        return out


def not_decidable(what: str, left_out: dict[str, str], budget_: str = "", cover: Coverage | None = None,
                  decides: bool = True) -> SubTest:
    why = "; ".join(f"{env_label(e)}: {r}" for e, r in left_out.items()) or "no environment decides"
    return SubTest(f"{what}: {NOT_DECIDABLE} ({why})", NOT_DECIDABLE, budget=budget_, cover=cover or Coverage(),
                   left_out=dict(left_out), decides=decides)


def poi_test(ctx: Context, x: str, y: str, step: int | None, metric: str | None = None, prefix: str = "",
             decides: bool = True, extra_left: dict[str, str] | None = None) -> SubTest:
    """P(x > y) over the envs that decide; a sub-test with none is not decidable."""
    m = metric or ctx.artifact.metric
    sc = ctx.scores(step, m)
    have = sorted(set(sc[sc["variant"] == x]["env"]) | set(sc[sc["variant"] == y]["env"]))
    keep, left = ctx.split(have)
    left.update(extra_left or {})
    keep = [e for e in keep if e not in left]
    at = f" @ {step:,}" if step is not None and len(ctx.steps) > 1 else ""
    tag = f" [{m}]" if m != ctx.artifact.metric else ""
    cover = coverage(ctx, sc, [x, y], step)
    name = f"P({x} > {y}){at}{tag}"
    if have and not keep:
        return not_decidable(f"{prefix}{name} on `{m}` at {stats.step_text(step)}", left, ctx.budget, cover,
                             decides)
    c = ctx.poi(x, y, step, m, envs=keep if left else None)
    return SubTest(f"{prefix}{c.text()}", c.verdict, c.poi, 0.5, c.n, "poi", f"{x}{at}{tag},{y}", ctx.budget,
                   cover, name=name, left_out=left, decides=decides,
                   efficiency=efficiency.efficiency(ctx, x, y, step, m, keep))


def diff_test(text: str, iv: stats.Interval | None, n: int, label: str, budget_: str, cover: Coverage,
              left_out: dict[str, str] | None = None) -> SubTest:
    v = stats.interval_verdict(iv, 0.0, n)
    body = f"{iv.text(3)}" if iv is not None else "no data"
    note = f"; fewer than {stats.MIN_SEEDS} seeds: no verdict" if iv is not None and n < stats.MIN_SEEDS else ""
    return SubTest(f"{text}: {body}{note} → {v}", v, iv, 0.0, n, "diff", label, budget_, cover,
                   left_out=dict(left_out or {}))


def missing_variant(what: str, ctx: Context) -> SubTest:
    return SubTest(f"{ctx.artifact.name}: no declared variant is {what}", NOT_TESTED)


# ---- claims ------------------------------------------------------------------------------------
@dataclass
class ClaimResult:
    number: int
    text: str
    artifacts: list[str]
    tests: list[SubTest] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    @property
    def deciding(self) -> list[SubTest]:
        return [t for t in self.tests if t.decides]

    @property
    def verdict(self) -> str:
        return combine([t.verdict for t in self.deciding])


def combine(verdicts: list[str]) -> str:
    """Not-decidable sub-tests are left out; a claim left with none (beside untested ones) is not decidable."""
    if not verdicts or all(v == NOT_TESTED for v in verdicts):
        return NOT_TESTED
    live = [v for v in verdicts if v != NOT_DECIDABLE]
    if all(v == NOT_TESTED for v in live):
        return NOT_DECIDABLE
    if NOT_SUPPORTED in live:
        return NOT_SUPPORTED
    if all(v == SUPPORTED for v in live):
        return SUPPORTED
    return INCONCLUSIVE


# ---- srank: have the weights moved from their initialisation? --------------------------------------
def moved(ctx: Context, env: str, variant: str, metric: str, step: int | None) -> str | None:
    """None when ``variant``'s ``metric`` on ``env`` has moved from its value at initialisation, else why not.

    Moved: |mean over seeds of (srank at the scored step − srank at initialisation)| exceeds the seed-to-seed
    spread, the sample SD (n−1) over seeds of that same difference. The srank at initialisation is the run's
    step-0 value where it logged one, else the freshly initialised nets' (``analysis.init_srank``)."""
    sc = ctx.scores(step, metric)
    mine = sc[(sc["env"] == env) & (sc["variant"] == variant) & ~sc["failed"].astype(bool)]
    trained = {int(r.seed): float(r.value) for r in mine.itertuples()}
    s0 = ctx.sel[(ctx.sel["env"] == env) & (ctx.sel["variant"] == variant) & (ctx.sel["metric"] == metric)
                 & (ctx.sel["step"] == 0)]
    init = {int(r.seed): float(r.value) for r in s0.itertuples()}
    t = ctx.init_srank
    if t is not None and not t.empty:
        rows = t[(t["env"] == env) & (t["variant"] == variant) & (t["metric"] == metric)]
        for r in rows.itertuples():
            init.setdefault(int(r.seed), float(r.value))
    seeds = sorted(set(trained) & set(init))
    if len(seeds) < 2:
        return (f"`{metric}` of {variant}: srank at initialisation known for {len(seeds)} scored seed(s), "
                "need 2 to compare the change with the seed-to-seed spread")
    d = np.array([trained[s] - init[s] for s in seeds])
    change, spread = float(d.mean()), float(d.std(ddof=1))
    if abs(change) > spread:
        return None
    return (f"`{metric}` of {variant} has not moved from initialisation: mean change {change:+.2f} over "
            f"{len(seeds)} seeds, within the seed-to-seed SD {spread:.2f}")
