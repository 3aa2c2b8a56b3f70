"""CLAIMS.md: the verdict of each claim in words, next to the evidence it reads (its rliable plot, the figure or
table of the paper it tests), then the evidence per artifact. Rendering only: every number comes from
``analysis.claims.evaluate``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import pandas as pd

from analysis import stats
from analysis.claim_rules import SRANK_DECIDING, SRANK_REPORTED
from analysis.select import env_label
from analysis.stats import INCONCLUSIVE, NOT_SUPPORTED, NOT_TESTED, SUPPORTED, Comparison
from analysis.verdicts import NOT_DECIDABLE, ClaimResult, Coverage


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
    anchors: list[str] = field(default_factory=list)
    """`<env>: <how its score is normalised>`, one per env."""
    undecided: list[str] = field(default_factory=list)
    """`<env>: <why>` for each env that decides no sub-test at this budget."""


def _intervals(tests: list) -> str:
    """`name point [lo, hi] (null n)` of each sub-test, comma-separated."""
    return ", ".join(f"{t.name or t.label} {t.interval.text()} (null {t.null:g})" for t in tests)


def verdict_sentence(r: ClaimResult) -> str:
    """The claim's verdict, the budget it holds at, and (inconclusive) the interval and the seeds that would
    decide it, in one sentence; then what was left out as not decidable, and what is missing."""
    v = r.verdict
    tests = r.deciding
    budgets = "; ".join(dict.fromkeys(t.budget for t in tests if t.budget)) or "no finished runs"
    if v == NOT_TESTED:
        head = f"{v}: {'; '.join(t.text for t in tests) or 'no declared artifact tests it'}"
    elif v == NOT_DECIDABLE:
        why = "; ".join(dict.fromkeys(f"{env_label(e)}: {w}" for t in tests for e, w in t.left_out.items()))
        head = f"{v} ({budgets}): no sub-test has an environment that decides at this budget ({why})"
    elif v == SUPPORTED:
        ivs = ", ".join(f"{t.name or t.label} {t.interval.text()}" for t in tests if t.interval is not None)
        head = f"{v} at {budgets}: every interval lies beyond its null ({ivs})"
    elif v == NOT_SUPPORTED:
        bad = [t for t in tests if t.verdict == NOT_SUPPORTED and t.interval is not None]
        head = f"{v} at {budgets}: reversed, {_intervals(bad)}"
    else:
        open_ = [t for t in tests if t.verdict == INCONCLUSIVE and t.interval is not None]
        done = [t for t in tests if t.verdict == SUPPORTED and t.interval is not None]
        # sub-tests waiting for runs (a profile the artifact does not declare names none: it never gets data)
        empty = [t.name or t.label for t in tests if t.verdict == NOT_TESTED and (t.name or t.label)]
        # open only for want of seeds (the same interval would decide at MIN_SEEDS): it does not hold its null
        thin = [t for t in open_ if stats.interval_verdict(t.interval, t.null, stats.MIN_SEEDS) != INCONCLUSIVE]
        open_ = [t for t in open_ if t not in thin]
        parts = []
        if open_:
            needs = [t.needed for t in open_]
            if any(t.too_few for t in open_):
                decide = f"under {stats.MIN_SEEDS} seeds in a cell, too few to estimate how many would decide it"
            elif all(n is not None for n in needs):
                decide = f"about {max(needs)} seeds per cell would decide it at the measured variance"
            else:
                decide = ("at least one estimate sits on its null, so more seeds alone would not decide it at this "
                          "effect size")
            verb = "includes its" if len(open_) == 1 else "include their"
            rules = _rules_out(open_)
            parts.append(f"{_intervals(open_)} {verb} null" + (f" ({rules})" if rules else "") + f"; {decide}")
        if thin:
            verb = "excludes its" if len(thin) == 1 else "exclude their"
            parts.append(f"{_intervals(thin)} {verb} null, but on under {stats.MIN_SEEDS} seeds in a cell, too few "
                         "for a verdict")
        known = []  # what is already decided stays in the sentence beside what is not
        if done:
            known.append(f"{_intervals(done)} beyond the null")
        if empty:
            known.append(f"no data yet for {', '.join(empty)}")
        if known:
            parts.append(", but ".join(known))
        head = f"{v} at {budgets}: " + ("; ".join(parts) or "no interval includes its null; some sub-tests had no data")
    left = sorted({env_label(e) for t in tests for e in t.left_out} if v != NOT_DECIDABLE else set())
    if left:
        head += f"; not decidable at this budget and left out: {', '.join(left)}"
    cover = Coverage()
    for t in tests:
        cover = cover + t.cover
    extra = cover.text()
    return head + (f"; {extra}" if extra else "") + "."


def _rules_out(open_: list) -> str:
    """What the open intervals still exclude, each named; a phrase that every one of them shares is said once."""
    whys = [(t.name or t.label, why) for t in open_ if (why := t.rules_out())]
    if len(whys) == 1 and len(open_) == 1:
        return whys[0][1]
    if len(whys) == len(open_) and len({w for _, w in whys}) == 1:
        why = whys[0][1]
        return "each " + why.removeprefix("it ") if why.startswith("it ") else f"each: {why}"
    return "; ".join(f"{name}: {why}" for name, why in whys)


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


def header(profile: str, reps: int, floor_checked: bool) -> list[str]:
    """What a reader needs to read a verdict: the data, the rule that makes an env decide, the statistics."""
    floor_rule = (
        f"- **Verdicts only where something has learned.** A sub-test reads only the environments where the "
        f"artifact's baseline has learned at this budget (the floor check below). Every sub-test on an env where "
        f"it has not is `{NOT_DECIDABLE}`: it is listed with the reason and enters no verdict, and a pooled "
        f"sub-test keeps only the envs that decide. A claim with no decidable env is `{NOT_DECIDABLE}`, never "
        f"`{NOT_SUPPORTED}`." if floor_checked else
        "- No floor was checked for this ledger (no floor table given): every environment decides.")
    return [
        f"# Paper claims: verdicts at profile `{profile}`", "",
        "Generated by `d2rl-plot` from the tidy run table (`runs.csv` beside this file, and the `runs.csv` of an "
        "artifact swept in a store of its own, in its folder here): FINISHED runs are scored, a FAILED run "
        "counts as a failure of its variant (the lowest score of its environment), and a verdict drawn on fewer "
        "runs than declared says how many are missing and why.", "",
        "How verdicts are drawn:",
        floor_rule,
        f"- Probability of improvement P(X > Y) (rliable's definition: Mann–Whitney per environment, "
        f"averaged) or a normalised score difference. {stats.INTERVAL_RULE} A sub-test is `{SUPPORTED}` if the "
        f"interval lies above its null (0.5 for P(X > Y), 0 for a difference), `{NOT_SUPPORTED}` if below, else "
        f"`{INCONCLUSIVE}` ({reps} relabellings or resamples).",
        f"- An `{INCONCLUSIVE}` sub-test names what its interval still excludes at 95% (gains above its upper "
        "end) and the seeds per cell that would decide it at the measured variance: the smallest n′ at which the "
        "interval's half-width on the null's side, shrunk as √(n/n′) and, for a t interval, with the critical "
        "value t(0.975, ν′) of the degrees of freedom n′ brings (ν′ = ν·(n′ − 1)/(n − 1)) in place of today's, falls "
        "below the distance of the estimate from the null. Without that second factor it is "
        f"n · (half-width / distance)², an upper bound. Under {stats.MIN_SEEDS} seeds in a cell it names neither: a "
        "bootstrap over one or two seeds has no 95% coverage.",
        "- **The paper's effect**, where the paper prints both variants at the scored step (Table 1): our 95% "
        "interval of D2RL − baseline is read against the paper's printed difference on the same scale: `the "
        "paper's effect is excluded` when its upper end lies below it, `consistent with the paper's effect` when "
        "it holds it, `above the paper's effect` when it lies above it, and `no headroom` (not decided) when our "
        "baseline's mean plus the paper's difference exceeds the score's maximum (1000 on DM Control); a pooled "
        "answer pools the environments with headroom. When the true effect equals the paper's, `excluded` reads "
        "in at most 2.5% of trials at 5 seeds for continuous scores (`bench/calibration.py --effect`); each "
        "answer prints its power (the chance of `excluded` if the true effect were 0, at the measured standard "
        "error) and the settings that differ from the paper's. It is a second question: it never changes the verdict.",
        "- **Sample efficiency** beside each pairwise sub-test: X − Y of the normalised area under the evaluation "
        "curve up to the scored step (the mean normalised score over the evaluations at or below it), with the "
        "same interval as a score difference. It describes and does not decide.",
        f"- With fewer than {stats.MIN_SEEDS} seeds per environment the interval is (near) "
        f"degenerate, so such a sub-test is `{INCONCLUSIVE}` whatever its interval says.",
        f"- A claim is `{SUPPORTED}` only if all its deciding sub-tests are, `{NOT_SUPPORTED}` if any is reversed, "
        f"`{NOT_DECIDABLE}` if none could be decided, `{NOT_TESTED}` when none had data.",
        "- Scores: the evaluation at or just below the step (within one evaluation interval), normalised per "
        "environment on fixed anchors that no variant's runs can move: DM Control and the Real-World RL suite "
        "on their own 0–1000 scale, success rates on 0–1, srank raw; otherwise 0 = the floor and 1 = a reference "
        "declared in the experiment file (the paper's printed score at that step, else a published score with "
        "its source, else the best run of the artifact's baseline). Each artifact's anchors are listed under "
        "\"Evidence per artifact\".",
        "- Claim 3 compares normalised score differences at the first and last score steps (100K and 500K in "
        "the paper) and their difference, paired by run; claim 8 compares the drop D2RL-4 → D2RL-8 with the "
        "drop MLP-2 → MLP-8 of the depth sweep (Figure 2).",
        f"- Claim 6 is decided by the srank of the penultimate layer's learned weights (`{SRANK_DECIDING[0]}`, "
        f"`{SRANK_DECIDING[1]}`), the paper's Φ; the feature srank (`{SRANK_REPORTED[0]}`, "
        f"`{SRANK_REPORTED[1]}`) is reported and does not decide. An env decides a weight srank only once both "
        "nets' weights have moved: |mean over seeds of (srank at the scored step − srank at initialisation)| "
        "must exceed the sample SD over seeds of that difference (initialisation: the run's step 0, else the "
        "freshly initialised nets', `init_srank.csv`).",
        "- Each claim shows its rliable plot (under `rliable/`) and the figure or table it reads beside its "
        "verdict.",
        "",
    ]


def render(results: list[ClaimResult], ev: dict[str, ArtifactEvidence], profile: str,
           reps: int = stats.REPS, floor: list[str] | None = None, floor_checked: bool = False,
           plots: dict[int, list[str]] | None = None, shows: dict[str, list[str]] | None = None) -> str:
    """The ledger. ``plots``: claim number -> relative paths of its rliable plots; ``shows``: artifact name ->
    Markdown lines that show it (its figure embedded, its table inlined)."""
    out = header(profile, reps, floor_checked)
    out += ["| claim | verdict | artifacts |", "| --- | --- | --- |"]
    out += [f"| {r.number} | {r.verdict} | {', '.join(r.artifacts) or '—'} |" for r in results]
    out.append("")
    out += floor or []  # has each baseline learned at this budget (analysis.floor)
    for r in results:
        out += [f"## Claim {r.number}: {r.text}", "", f"**Verdict: {verdict_sentence(r)}**", ""]
        effects = [e for t in r.tests for e in t.effects]
        if effects:
            out += ["The paper's effect at the step it prints (a second question; it does not change the verdict):",
                    ""] + [f"- {e.text()}" for e in effects] + [""]
        for p in (plots or {}).get(r.number, []):
            out += [f"![claim {r.number}: rliable intervals]({p})", ""]
        for name in r.artifacts:
            if name in ev:
                e = ev[name]
                failed = f", {e.n_failed} FAILED" if e.n_failed else ""
                out.append(f"- `{name}` budget used: {e.budget}; {e.n_missing} of {e.n_declared} declared "
                           f"runs missing{failed} (see missing.csv).")
                out += [f"- `{name}` unavailable here, not run: {u}" for u in e.unavailable]
        out += [f"- note: {n}" for n in r.notes]
        deciding = [t for t in r.tests if t.decides]
        reported = [t for t in r.tests if not t.decides]
        if deciding:
            out += ["", "Sub-tests:"] + [f"- {t.line()}" for t in deciding]
        if reported:
            out += ["", "Reported beside the verdict, not deciding it:"] + [f"- {t.line()}" for t in reported]
        out.append("")
        for name in r.artifacts:
            out += (shows or {}).get(name, [])
    out += ["## Evidence per artifact", ""]
    for e in ev.values():
        step = stats.step_text(e.step)
        out += [f"### {e.name}: {e.title}", "", f"Budget used: {e.budget}.", ""]
        if e.unavailable:
            out += ["Unavailable here, not run:"] + [f"- {u}" for u in e.unavailable] + [""]
        if e.undecided:
            out += ["Not decidable at this budget (the baseline has not learned there):"]
            out += [f"- {u}" for u in e.undecided] + [""]
        if e.anchors:
            out += [f"Normalised `{e.metric}` at {step}, per environment:"] + [f"- {a}" for a in e.anchors] + [""]
        out.append(f"IQM of normalised `{e.metric}` at {step} over every env (95% CI):")
        for label, iv, n, envs in e.iqm:
            txt = iv.text() if iv else "no scores"
            out.append(f"- {label}: {txt}" + (f" (≥{n} seeds × {len(envs)} envs)" if iv else ""))
        if e.comparisons:
            out += ["", "Declared comparisons (P(treatment > baseline), 95% CI, every env):"]
            out += [f"- {c.text()}" for c in e.comparisons]
        means = _means_md(e)
        if means:
            out += ["", f"Per-environment mean ± SD (sample) of raw `{e.metric}` at {step}:", ""] + means
        out.append("")
    return "\n".join(out)


def demote(markdown: str, levels: int = 3) -> list[str]:
    """A table's Markdown as lines inside a claim's section: its headings pushed down ``levels`` levels."""
    return [("#" * levels + line) if line.startswith("#") else line for line in markdown.splitlines()]
