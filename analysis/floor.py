"""Did the baseline learn at this budget? Its final score against a uniform-random policy's.

A comparison between two variants that both still act at random decides nothing, whatever its interval says.
Issue 13's bar: the baseline's final mean is at least three times the random policy's on the same evaluation
episodes (`d2rl.random_policy`). For a negative random score (HalfCheetah, Ant) "three times" is read as the
same margin, random + 2·|random|, which equals 3 × random for a positive one. The curve's shape is reported
beside it: the final mean against the mean at half the budget.

The random scores are cached in ``random.csv`` beside the results (columns env, seed, episodes, metric,
value), so figures and claims rebuilt from a committed ``runs.csv`` need no simulator.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from analysis.select import env_label, scores_at, select

COLUMNS = ["env", "seed", "episodes", "metric", "value"]
FACTOR = 3.0
"""The baseline's final score must be this many times the random policy's."""


def bar(random_mean: float) -> float:
    """The score a baseline must reach: FACTOR x random, as a margin when random is negative."""
    return random_mean + (FACTOR - 1.0) * abs(random_mean)


def random_table(artifacts: dict[str, Any], profile: str, cache: Path, compute: bool = True) -> pd.DataFrame:
    """Random-policy scores for every (env, seed, episodes) the artifacts' baselines evaluate on; rows missing
    from ``cache`` are measured (when ``compute``) and the cache rewritten whole."""
    have = pd.read_csv(cache) if cache.is_file() else pd.DataFrame(columns=COLUMNS)
    known = set(zip(have["env"], have["seed"].astype(int), have["episodes"].astype(int)))
    new = []
    if compute:
        from d2rl import envs
        from d2rl.random_policy import random_scores

        for a in artifacts.values():
            for t in _baseline_trials(a, profile):
                seeds = tuple(s for s in t.cfg.seeds if (t.env, s, t.cfg.eval_episodes) not in known)
                if not seeds:
                    continue
                try:
                    got = random_scores(t.cfg.replace(seeds=seeds))
                except (ImportError, envs.NotBuildable):  # unbuilt or uninstalled: no floor, said in CLAIMS.md
                    continue
                for s, (ret, succ) in got.items():
                    known.add((t.env, s, t.cfg.eval_episodes))
                    new.append({"env": t.env, "seed": s, "episodes": t.cfg.eval_episodes,
                                "metric": "eval/return", "value": ret})
                    if np.isfinite(succ):
                        new.append({"env": t.env, "seed": s, "episodes": t.cfg.eval_episodes,
                                    "metric": "eval/success", "value": succ})
    if new:
        have = pd.concat([have, pd.DataFrame(new)], ignore_index=True) if not have.empty else pd.DataFrame(new)
        cache.parent.mkdir(parents=True, exist_ok=True)
        tmp = cache.with_suffix(".csv.tmp")
        have[COLUMNS].sort_values(["env", "metric", "seed"]).to_csv(tmp, index=False)
        tmp.replace(cache)
    return have


def baselines(a: Any) -> dict[str, str]:
    """The baseline of each env: the artifact's, or for a figure of panels each panel's first variant
    (Figure 5: SAC, DDPG-HER, HIRO)."""
    panels = getattr(a, "panels", None) or []
    if panels:
        return {p["env"]: p["variants"][0] for p in reversed(panels)}  # an env's first panel decides
    return {e: a.baseline for e in a.envs}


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


def means(rand: pd.DataFrame, a: Any, profile: str, metric: str | None = None) -> dict[str, float]:
    """env -> the random policy's mean of ``metric`` (default: the artifact's) over the seeds and episodes that
    profile uses."""
    metric = metric or a.metric
    out: dict[str, float] = {}
    if rand.empty:
        return out
    for t in _baseline_trials(a.owner if getattr(a, "reused", None) is not None else a, profile):
        r = rand[(rand["env"] == t.env) & (rand["episodes"] == t.cfg.eval_episodes)
                 & (rand["metric"] == metric) & rand["seed"].isin(t.cfg.seeds)]
        if len(r):
            out[t.env] = float(r["value"].mean())
    return out


@dataclass
class Check:
    """One env of one artifact: the baseline's final and half-budget means against the random policy's."""

    artifact: str
    env: str
    baseline: str
    metric: str
    final_step: int
    final: float | None
    half: float | None
    n: int
    random: float | None

    @property
    def learns(self) -> bool | None:
        if self.final is None or self.random is None:
            return None
        if self.metric == "eval/success":  # a rate: "three times random" of a random rate near 0 is any success
            return self.final >= max(FACTOR * self.random, 0.1)
        return self.final >= bar(self.random)

    @property
    def shape(self) -> str:
        if self.final is None or self.half is None:
            return "no curve"
        return "rising" if self.final > self.half else "flat or falling"

    def line(self) -> str:
        env = env_label(self.env)
        if self.final is None:
            return f"- `{self.artifact}` {env}: no finished {self.baseline} runs"
        if self.random is None:
            return (f"- `{self.artifact}` {env}: {self.baseline} {self.final:.1f} at {self.final_step:,} steps "
                    f"({self.n} seeds); no random-policy score measured (env not installed here)")
        verdict = "learns" if self.learns else "does NOT clear the bar"
        need = max(FACTOR * self.random, 0.1) if self.metric == "eval/success" else bar(self.random)
        half = f"{self.half:.1f}" if self.half is not None else "—"
        return (f"- `{self.artifact}` {env}: {self.baseline} {verdict}: final `{self.metric}` {self.final:.1f} at "
                f"{self.final_step:,} steps ({self.n} seeds; {half} at half the budget: {self.shape}) against "
                f"uniform-random {self.random:.1f} (bar {need:.1f})")


def checks(df: pd.DataFrame, artifacts: dict[str, Any], profile: str, rand: pd.DataFrame) -> list[Check]:
    """One Check per (artifact, env) whose artifact declares ``profile``."""
    out = []
    for name, a in artifacts.items():
        trials = _baseline_trials(a, profile)
        metric = a.metric if not str(a.metric).startswith("srank") else "eval/return"
        sel = select(df, a, profile) if trials and not df.empty else df
        for t in trials:
            runs = sel[(sel["env"] == t.env) & (sel["variant"] == t.variant.label)] if not sel.empty else sel
            steps = t.cfg.steps
            tol = t.cfg.eval_every
            fin = scores_at(runs, metric, steps, tol) if not runs.empty else pd.DataFrame()
            half = scores_at(runs, metric, steps // 2, tol) if not runs.empty else pd.DataFrame()
            r = rand[(rand["env"] == t.env) & (rand["episodes"] == t.cfg.eval_episodes)
                     & (rand["metric"] == metric) & rand["seed"].isin(t.cfg.seeds)] if not rand.empty else rand
            out.append(Check(name, t.env, t.variant.label, metric, steps,
                             float(fin["value"].mean()) if len(fin) else None,
                             float(half["value"].mean()) if len(half) else None, len(fin),
                             float(r["value"].mean()) if len(r) else None))
    return out


def render(cs: list[Check], profile: str) -> list[str]:
    """The CLAIMS.md section: one line per artifact and env."""
    if not cs:
        return []
    out = ["## Does each baseline learn at this budget?", "",
           f"A verdict at profile `{profile}` means something only where the baseline has left the random policy "
           f"behind: its final mean must reach {FACTOR:g} x a uniform-random policy's on the same evaluation "
           f"episodes (random + {FACTOR - 1:g}·|random| where random is negative); random scores in `random.csv`.",
           ""]
    out += [c.line() for c in cs]
    failing = [c for c in cs if c.learns is False]
    measured = [c for c in cs if c.learns is not None]
    if failing:
        out += ["", f"{len(failing)} of {len(measured)} baselines with runs do not clear the bar: verdicts drawn on "
                    "those envs compare variants that have barely learned."]
    return out + [""]
