"""What each of the paper's claims tests (docs/paper-matrix.md, "The claims"): the sub-tests of one
claim on one artifact, each an interval against its null, read through ``analysis.verdicts``.

A rule names the variants it compares by their architecture (so a profile that renames or drops variants keeps
its meaning) and reads only the environments that decide at this budget (``Context.split``).
"""

from __future__ import annotations

import re
from collections.abc import Callable
from typing import Any

import pandas as pd

from analysis import efficiency, paper_effect, stats
from analysis.select import env_label
from analysis.stats import NOT_TESTED
from analysis.verdicts import (
    Context,
    SubTest,
    coverage,
    diff_test,
    joint_budget,
    missing_variant,
    moved,
    not_decidable,
    poi_test,
)

CLAIMS: dict[int, str] = {
    1: "A vanilla MLP gets worse beyond 2 layers; 1 layer is too weak (Figure 2).",
    2: "D2RL-4 beats MLP-2 for SAC and TD3 on Gym locomotion (Figures 3, 4).",
    3: "D2RL is more sample-efficient on DM Control from states and pixels, most at the earlier score step "
       "(the paper's 100K) (Table 1).",
    4: "Dense (concatenation) beats residual (addition) connections (Table 1, ResNet columns).",
    5: "D2RL degrades less from \"easy\" to \"medium\" real-world challenges (Table 2).",
    6: "D2RL keeps a higher effective rank of the penultimate layer's learned weights (Table 3).",
    7: "D2RL on both networks beats either alone; Q-only beats policy-only (Figure 6a).",
    8: "Deeper D2RL (8) is only moderately worse than 4 (Figure 6b).",
    9: "D2RL helps on manipulation and hierarchical tasks (Figures 5, 7).",
    10: "Beyond the paper: which architecture wins at this budget (D2RL beside SimBa and BroNet).",
}
SRANK_DECIDING = ("srank/q_weights", "srank/policy_weights")
"""The paper's Φ: the learned weight matrix of the penultimate layer (Section 5.2, Table 3's caption)."""
SRANK_REPORTED = ("srank/q_features", "srank/policy_features")
"""Kumar et al.'s feature srank: reported beside the verdict, never part of it."""
SRANK_METRICS = SRANK_DECIDING + SRANK_REPORTED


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


def _both(sc: pd.DataFrame, x: str, y: str) -> list[str]:
    return sorted(set(sc[sc["variant"] == x]["env"]) & set(sc[sc["variant"] == y]["env"]))


# ---- the rules ---------------------------------------------------------------------------------
def tests_dense(ctx: Context) -> list[SubTest]:
    return [poi_test(ctx, t, b, ctx.final) for t, b in dense_pairs(ctx.artifact)]


def tests_declared(ctx: Context) -> list[SubTest]:
    """Claim 9: each declared comparison [baseline, treatment] as labelled (Figure 5's HER pair has a
    depth-3 baseline, so matching by architecture would drop it)."""
    pairs = list(getattr(ctx.artifact, "comparisons", None) or [(ctx.artifact.baseline, ctx.artifact.treatment)])
    return [poi_test(ctx, t, b, ctx.final) for b, t in pairs]


def tests_claim1(ctx: Context) -> list[SubTest]:
    mlps = {int(v.policy_depth): v.label for v in ctx.artifact.variants
            if v.policy_arch == v.q_arch == "mlp" and v.policy_depth == v.q_depth}
    if 2 not in mlps or len(mlps) < 2:
        return [missing_variant("an MLP of depth 2 plus another MLP depth", ctx)]
    return [poi_test(ctx, mlps[2], mlps[d], ctx.final) for d in sorted(mlps) if d != 2]


def tests_claim3(ctx: Context) -> list[SubTest]:
    """Normalised score difference D2RL − baseline at the first and the last score step (the paper: 100K and
    500K), each with a bootstrap interval, and the difference of the two differences (paired by run) for "most
    at the earlier step".

    Both steps are normalised on the last step's anchors (DM Control: its own 0–1000 scale), so that the two
    gains are on one scale (a probability of improvement saturates at 1 and could not rank two clear wins)."""
    first, last = ctx.steps[0], ctx.steps[-1]
    metric = ctx.artifact.metric
    raw = {s: stats.artifact_scores(ctx.sel, ctx.artifact, ctx.profile, s, metric, failed=ctx.failed)
           for s in sorted({first, last})}
    both = pd.concat([ctx.anchored(sc, metric, last).assign(at=s) for s, sc in raw.items()], ignore_index=True)
    out = []
    for t, b in dense_pairs(ctx.artifact):
        cover = coverage(ctx, ctx.scores(first), [t, b], first) + coverage(ctx, ctx.scores(last), [t, b], last)
        for step in sorted({first, last}):
            sc = both[both["at"] == step]
            have = _both(sc, t, b)
            envs, left = ctx.split(have)
            what = f"normalised score difference {t} − {b} at {step:,} steps"
            if not have:
                out.append(SubTest(f"gain of {t} over {b} at {step:,}: no environment has scores for both",
                                   NOT_TESTED))
                continue
            if not envs:
                out.append(not_decidable(what, left, ctx.budget, cover))
                continue
            xs, ys = stats.per_env(sc, t, envs), stats.per_env(sc, b, envs)
            iv = stats.mean_difference(xs, ys, ctx.reps)
            sub = diff_test(f"{what} over {len(envs)} env(s)", iv, min(len(a) for a in xs + ys),
                            f"{t} − {b} @ {step:,}", ctx.budget, cover, left)
            sub.effects = paper_effect.questions(ctx, t, b, step, sc, envs)
            sub.efficiency = efficiency.efficiency(ctx, t, b, step, metric, envs)
            out.append(sub)
        if first == last:
            continue
        wide = both[both["variant"].isin([t, b])].pivot_table(index=["variant", "env", "seed"], columns="at",
                                                               values="norm").dropna().reset_index()
        have = _both(wide, t, b)
        envs, left = ctx.split(have)
        what = (f"largest gain at the earliest score step: ({t} − {b} at {first:,}) − ({t} − {b} at {last:,}), "
                "paired by run")
        if not have:
            out.append(SubTest(f"{what}: no runs scored at both steps", NOT_TESTED))
            continue
        if not envs:
            out.append(not_decidable(what, left, ctx.budget, cover))
            continue

        def stat(s: stats.Samples) -> Any:
            g_first = stats.mean_stat([a[..., 0] for a in s["x"]]) - stats.mean_stat([a[..., 0] for a in s["y"]])
            g_last = stats.mean_stat([a[..., 1] for a in s["x"]]) - stats.mean_stat([a[..., 1] for a in s["y"]])
            return g_first - g_last

        xs, ys = ([wide[(wide["variant"] == v) & (wide["env"] == e)][[first, last]].to_numpy(float) for e in envs]
                  for v in (t, b))
        iv = stats.bootstrap({"x": xs, "y": ys}, stat, ctx.reps)
        out.append(diff_test(what, iv, min(len(a) for a in xs + ys), f"gain @ {first:,} − gain @ {last:,}",
                             ctx.budget, cover, left))
    return out


def tests_claim4(ctx: Context) -> list[SubTest]:
    t_arch = _arch(_variant(ctx.artifact, ctx.artifact.treatment))
    out = []
    for g in groups(ctx.artifact):
        dense = next((v.label for v in g if _arch(v) == t_arch), None)
        res = find(g, policy=("resnet", t_arch[1]), q=("resnet", t_arch[3])) or find(
            g, policy=("resnet", None), q=("resnet", None))
        if dense and res:
            out += [poi_test(ctx, dense, res, s) for s in ctx.steps]
    return out or [missing_variant("a ResNet beside the D2RL variant", ctx)]


_LEVEL = re.compile(r"^(?P<domain>.+?)[-_:](?P<level>easy|medium)$", re.IGNORECASE)


def tests_claim5(ctx: Context) -> list[SubTest]:
    """The drop easy → medium of the baseline minus that of D2RL, on the suite's own 0–1000 scale; a domain
    decides only when the baseline has learned at both of its levels."""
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
            keys = [(v, lvl) for v in (t, b) for lvl in ("easy", "medium")]
            have = sorted(d for d in domains
                          if all(((cells["domain"] == d) & (cells["variant"] == v) & (cells["level"] == lvl)).any()
                                 for v, lvl in keys))
            left = {e: why for d in have for e in (domains[d]["easy"], domains[d]["medium"])
                    if (why := ctx.undecided(e)) is not None}
            doms = [d for d in have if domains[d]["easy"] not in left and domains[d]["medium"] not in left]
            what = (f"drop easy → medium of {b} minus that of {t} (each level's runs of a configuration taken as "
                    f"they are, unpaired), normalised score at {stats.step_text(step)}")
            cover = coverage(ctx, sc, [t, b], step)
            if not have:
                out.append(SubTest(f"{what}: no domain has runs at both levels for both", NOT_TESTED,
                                   budget=ctx.budget, cover=cover))
                continue
            if not doms:
                out.append(not_decidable(what, left, ctx.budget, cover))
                continue
            samples = {f"{v}|{lvl}": [cells[(cells["domain"] == d) & (cells["variant"] == v)
                                            & (cells["level"] == lvl)]["norm"].to_numpy(float) for d in doms]
                       for v, lvl in keys}

            def stat(smp: stats.Samples, t=t, b=b) -> Any:
                m = {k: stats.mean_stat(v) for k, v in smp.items()}
                return (m[f"{b}|easy"] - m[f"{b}|medium"]) - (m[f"{t}|easy"] - m[f"{t}|medium"])

            iv = stats.bootstrap(samples, stat, ctx.reps)
            n = min(len(a) for v in samples.values() for a in v)
            out.append(diff_test(what, iv, n, f"{b} drop − {t} drop", ctx.budget, cover, left))
    return out


def tests_claim6(ctx: Context) -> list[SubTest]:
    """P(D2RL > MLP) of the srank of the penultimate layer's learned weights (Q and policy) decides; on an env
    it decides only once both nets' weights have moved from their initialisation (``verdicts.moved``). The
    feature srank is reported beside it."""
    out = []
    for t, b in dense_pairs(ctx.artifact):
        for m in SRANK_DECIDING:
            sc = ctx.scores(ctx.final, m)
            still = {}
            for e in _both(sc, t, b):
                why = [w for v in (t, b) if (w := moved(ctx, e, v, m, ctx.final)) is not None]
                if why:
                    still[e] = "; ".join(why)
            out.append(poi_test(ctx, t, b, ctx.final, m, extra_left=still))
        out += [poi_test(ctx, t, b, ctx.final, m, decides=False) for m in SRANK_REPORTED]
    return out


def tests_claim7(ctx: Context) -> list[SubTest]:
    vs = ctx.artifact.variants
    both = find(vs, policy=("d2rl", None), q=("d2rl", None))
    q_only = find(vs, policy=("mlp", None), q=("d2rl", None))
    pol_only = find(vs, policy=("d2rl", None), q=("mlp", None))
    pairs = [(both, pol_only), (both, q_only), (q_only, pol_only)]
    out = [poi_test(ctx, x, y, ctx.final) for x, y in pairs if x and y]
    if len(out) < len(pairs):
        out.append(missing_variant("one of D2RL on both / Q only / policy only", ctx))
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
    MLP-8 (Figure 2's runs). Tested as (MLP-2 − MLP-8) − (D2RL-4 − D2RL-8) > 0 on scores normalised on this
    artifact's anchors (both artifacts' runs on one scale), with a bootstrap interval; an env decides only where
    both artifacts' baselines have learned. A collapse of D2RL-8 makes its drop as large as MLP's or larger, so
    it cannot support the claim."""
    vs = ctx.artifact.variants
    d4 = find(vs, policy=("d2rl", 4), q=("d2rl", 4))
    d8 = find(vs, policy=("d2rl", 8), q=("d2rl", 8))
    if not (d4 and d8):
        return [missing_variant("D2RL depth 4 and depth 8", ctx)]
    ref = mlp_depth_reference(ctx, _variant(ctx.artifact, d4))
    if ref is None:
        return [SubTest(f"{ctx.artifact.name}: needs the MLP-2 and MLP-8 runs of a depth sweep (Figure 2) on the "
                        "same environment; none is declared beside it", NOT_TESTED)]
    rctx, m2, m8 = ref
    if rctx.sel.empty:
        return [SubTest(f"{ctx.artifact.name}: the MLP-2 → MLP-8 drop comes from {rctx.artifact.name}, which has "
                        "no finished runs", NOT_TESTED)]
    metric = ctx.artifact.metric
    sd = ctx.scores(ctx.final)
    # Figure 2's runs on this artifact's anchors: the four variants on one scale
    sm = ctx.anchored(stats.artifact_scores(rctx.sel, rctx.artifact, rctx.profile, rctx.final, metric,
                                            failed=rctx.failed), metric, ctx.final)
    sd = sd[sd["variant"].isin([d4, d8])].assign(group=lambda d: ctx.artifact.name + ":" + d["variant"])
    sm = sm[sm["variant"].isin([m2, m8])].assign(group=lambda d: rctx.artifact.name + ":" + d["variant"])
    both = pd.concat([sd, sm], ignore_index=True)
    keys = {"d4": f"{ctx.artifact.name}:{d4}", "d8": f"{ctx.artifact.name}:{d8}",
            "m2": f"{rctx.artifact.name}:{m2}", "m8": f"{rctx.artifact.name}:{m8}"}
    have = sorted(set.intersection(*(set(both[both["group"] == g]["env"]) for g in keys.values())))
    cover = coverage(ctx, ctx.scores(ctx.final), [d4, d8], ctx.final) + coverage(rctx, rctx.scores(rctx.final),
                                                                                   [m2, m8], rctx.final)
    budgets = joint_budget([ctx, rctx])
    what = (f"drop {m2} → {m8} ({rctx.artifact.name}) minus drop {d4} → {d8} ({ctx.artifact.name}), "
            "normalised score at each artifact's final step")
    if not have:
        return [SubTest(f"{what}: no environment has scores for all four", NOT_TESTED, budget=budgets, cover=cover)]
    left = {}
    for e in have:
        why = [f"{c.artifact.name}: {w}" for c in (ctx, rctx) if (w := c.undecided(e)) is not None]
        if why:
            left[e] = "; ".join(why)
    envs = [e for e in have if e not in left]
    if not envs:
        return [not_decidable(what, left, budgets, cover)]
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
    return [diff_test(what, iv, n, "MLP drop − D2RL drop", budgets, cover, left)]


def tests_winner(ctx: Context) -> list[SubTest]:
    """Claim 10: per (algo, obs) group, the variant of highest IQM (anchored normalised score, final step, the
    envs that decide) wins if P(it > Y) lies above 0.5 for every other variant Y; a reversed P would mean it was
    not the best. Fixed anchors: a variant added to the race moves no other variant's IQM."""
    sc = ctx.scores(ctx.final)
    envs, left = ctx.split(sorted(set(sc["env"])))
    out = []
    for g in groups(ctx.artifact):
        if not envs and left:
            out.append(not_decidable(f"{ctx.artifact.name}: highest IQM among {', '.join(v.label for v in g)}",
                                     left, ctx.budget))
            continue
        mine = sc[sc["env"].isin(envs)]
        iqms = {v.label: stats.iqm(mine, v.label, reps=ctx.reps)[0] for v in g}
        scored = [label for label, iv in iqms.items() if iv is not None]
        if len(scored) < 2:
            out.append(missing_variant("two scored variants of one algorithm", ctx))
            continue
        best = max(scored, key=lambda label: iqms[label].point)
        out += [poi_test(ctx, best, y, ctx.final, prefix=f"highest IQM {best}: ") for y in scored if y != best]
    return out


def pooled_dense(ctxs: list[Context]) -> SubTest | None:
    """Claim 2 over every artifact that tests it (SAC's Figure 3 and TD3's Figure 4): P(D2RL > MLP) averaged over
    the (artifact, env) strata that decide, as rliable averages over environments. None unless two artifacts have
    a stratum: one alone is its own sub-test."""
    xs: list = []
    ys: list = []
    parts, left, cover, deciding = [], {}, None, []
    for ctx in ctxs:
        sc = ctx.scores(ctx.final)
        for t, b in dense_pairs(ctx.artifact):
            keep, out = ctx.split(_both(sc, t, b))
            left.update({e: f"{ctx.artifact.name}: {w}" for e, w in out.items()})
            c = coverage(ctx, sc, [t, b], ctx.final)
            cover = c if cover is None else cover + c
            if keep:
                xs += stats.per_env(sc, t, keep)
                ys += stats.per_env(sc, b, keep)
                parts.append(f"{ctx.artifact.name} {t} vs {b} on {', '.join(env_label(e) for e in keep)}")
                if not any(c is ctx for c in deciding):
                    deciding.append(ctx)
    if len(parts) < 2:
        return None
    iv = stats.poi_interval(xs, ys, ctxs[0].reps)
    n = min(len(a) for a in xs + ys)
    v = stats.poi_verdict(iv, n)
    name = "P(D2RL-4 > MLP-2) pooled"
    return SubTest(f"{name} over {len(xs)} (artifact, env) strata ({'; '.join(parts)}): {iv.text()} → {v}", v, iv,
                   0.5, n, "poi", "D2RL-4 pooled,MLP-2", joint_budget(deciding), cover,
                   name=name, left_out=left)


POOLED: dict[int, Callable[[list[Context]], SubTest | None]] = {2: pooled_dense}
"""Claims whose artifacts pool into one deciding sub-test (claim 2: SAC and TD3); each artifact's own sub-test is
then reported beside it."""

TESTS: dict[int, Callable[[Context], list[SubTest]]] = {
    1: tests_claim1, 2: tests_dense, 3: tests_claim3, 4: tests_claim4, 5: tests_claim5,
    6: tests_claim6, 7: tests_claim7, 8: tests_claim8, 9: tests_declared, 10: tests_winner,
}
