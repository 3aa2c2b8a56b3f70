"""Learning-curve figures laid out like the paper's: one panel per environment, one curve per variant,
mean ± SD over seeds shaded, x = environment steps."""

from __future__ import annotations

import math
import textwrap
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import pandas as pd  # noqa: E402
from matplotlib.ticker import FuncFormatter  # noqa: E402

from analysis.savefig import save  # noqa: E402
from analysis.select import budget, env_label  # noqa: E402

METRIC_LABELS = {
    "eval/return": "evaluation return",
    "eval/return_std": "SD of the evaluation return",
    "eval/success": "success rate",
    "eval/success_rate": "success rate",
    "train/episode_return": "training episode return",
    "srank/policy_features": "srank of the policy's last hidden features",
    "srank/q_features": "srank of the Q-network's last hidden features",
    "srank/policy_weights": "srank of the policy's width × width block on h_{L-1}",
    "srank/q_weights": "srank of the Q-network's width × width block on h_{L-1}",
    "perf/sps": "environment steps per second",
}
STEPS_LABEL = "environment steps"


def steps_tick(x: float, _pos: object = None) -> str:
    """A step count as the paper writes it (100K, 1M): six-digit tick labels run into each other."""
    for scale, suffix in ((1e6, "M"), (1e3, "K")):
        if abs(x) >= scale:
            return f"{x / scale:g}{suffix}"
    return f"{x:g}"


def metric_label(metric: str) -> str:
    """Axis words for a metric key (``eval/return`` -> ``evaluation return``); an unknown key becomes its
    last part in words (``loss/q_value`` -> ``q value``)."""
    return METRIC_LABELS.get(metric, str(metric).rsplit("/", 1)[-1].replace("_", " "))


def empty_reason(env: str, labels: list[str], unbuilt: dict[tuple[str, str], list[str]] | None,
                 source: str | None) -> str:
    """Why a panel (or cell) has no data: the artifact's missing pieces if any, else the store read."""
    reasons = list(dict.fromkeys(r for lab in labels for r in (unbuilt or {}).get((env, lab), [])))
    if reasons:
        return "; ".join(reasons)
    return f"no finished runs in {source}" if source else "no finished runs"


def curves(sel: pd.DataFrame, metric: str = "eval/return") -> pd.DataFrame:
    """Mean and SD over seeds per (variant, env, step), on the steps that every seed evaluated at.

    Columns: variant, env, step, mean, sd, n (seeds), dropped (steps not common to all seeds).
    """
    cols = ["variant", "env", "step", "mean", "sd", "n", "dropped"]
    m = sel[sel["metric"] == metric]
    out = []
    for (variant, env), g in m.groupby(["variant", "env"], sort=False):
        wide = g.pivot_table(index="step", columns="seed", values="value", aggfunc="last")
        common = wide.dropna()
        dropped = len(wide) - len(common)
        n = wide.shape[1]
        for step, row in common.iterrows():
            sd = float(row.std(ddof=1)) if n > 1 else 0.0
            out.append((variant, env, int(step), float(row.mean()), sd, n, dropped))
    return pd.DataFrame(out, columns=cols)


def figure_panels(artifact: Any) -> list[tuple[str, str, list[str]]]:
    """(title, env, variant labels) per panel: the declared ``panels`` if any, else one per env."""
    declared = getattr(artifact, "panels", None) or []
    if declared:
        return [(p["title"], p["env"], list(p["variants"])) for p in declared]
    return [(env_label(e), e, [v.label for v in artifact.variants]) for e in artifact.envs]


def plot_figure(sel: pd.DataFrame, artifact: Any, out_dir: Path, metric: str | None = None,
                source: str | None = None, unbuilt: dict[tuple[str, str], list[str]] | None = None,
                floors: dict[str, dict[str, Any]] | None = None) -> list[Path]:
    """Write ``<out_dir>/<artifact.name>.png`` and ``.pdf`` (no timestamps: the same data, the same bytes);
    returns the paths.

    ``source`` (the store or table read) and ``unbuilt`` (``select.unbuilt``) say why a panel or curve is empty;
    ``floors`` (metric -> env -> ``analysis.floor.Floor``) is drawn as a dotted line named after its policy."""
    fig = draw_figure(sel, artifact, metric, source, unbuilt, floors)
    try:
        return [save(fig, out_dir / f"{artifact.name}{x}", dpi=130) for x in (".png", ".pdf")]
    finally:
        plt.close(fig)


def draw_figure(sel: pd.DataFrame, artifact: Any, metric: str | None = None, source: str | None = None,
                unbuilt: dict[tuple[str, str], list[str]] | None = None,
                floors: dict[str, dict[str, Any]] | None = None) -> Any:
    """The figure of ``plot_figure``, not saved (the caller closes it). A panel that declares its own
    ``metric`` (Figure 5's success rates) plots that one; the others plot ``metric`` (the artifact's). A success
    rate's panel spans [0, 1] whatever its curves reach."""
    metric = metric or artifact.metric
    panels = figure_panels(artifact)
    declared = getattr(artifact, "panels", None) or []
    panel_metrics = [(declared[i].get("metric") if declared else None) or metric for i in range(len(panels))]
    data_of = {m: curves(sel, m) for m in set(panel_metrics)}
    ncols = min(len(panels), 3) or 1
    nrows = max(1, math.ceil(len(panels) / ncols))
    b = budget(sel, metric)
    caption_lines = textwrap.wrap(artifact.title, width=60 * ncols)
    caption_lines += textwrap.wrap(f"used: {b.text()}; mean ± SD (sample) over seeds, shaded; curves on the "
                                   "evaluation steps common to all seeds of a curve", width=60 * ncols)
    fig_h = 3.5 * nrows
    cap_h = 0.22 * (len(caption_lines) + 1)
    fig, axes = plt.subplots(nrows, ncols, figsize=(4.6 * ncols, fig_h + cap_h), squeeze=False,
                             layout="constrained")
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    notes: list[str] = []
    unavailable: list[str] = []
    color_of = {v.label: colors[j % len(colors)] for j, v in enumerate(artifact.variants)}
    for i, (title, env, labels) in enumerate(panels):
        ax = axes[i // ncols][i % ncols]
        data = data_of[panel_metrics[i]]
        d_env = data[(data["env"] == env) & data["variant"].isin(labels)]
        for label in labels:
            d = d_env[d_env["variant"] == label].sort_values("step")
            if d.empty:
                if not d_env.empty:
                    notes.append(f"{title}/{label}: {empty_reason(env, [label], unbuilt, source)}")
                continue
            c = color_of[label]
            n = int(d["n"].iloc[0])
            ax.plot(d["step"], d["mean"], color=c, label=f"{label} (n={n})", lw=1.6,
                    marker="o" if len(d) < 15 else None, ms=3)
            ax.fill_between(d["step"], d["mean"] - d["sd"], d["mean"] + d["sd"], color=c, alpha=0.2, lw=0)
            if len(d) == 1:  # a band of one point is invisible: draw the SD as an error bar
                ax.errorbar(d["step"], d["mean"], yerr=d["sd"], color=c, capsize=3, lw=1)
            if int(d["dropped"].iloc[0]):
                notes.append(f"{env_label(env)}/{label}: {int(d['dropped'].iloc[0])} evaluation step(s) "
                             "not shared by all seeds left out")
        level = (floors or {}).get(panel_metrics[i], {}).get(env)
        if not d_env.empty and level is not None:
            ax.axhline(level.value, color="gray", ls=":", lw=1.2, label=level.label)
        if d_env.empty:
            why = empty_reason(env, labels, unbuilt, source)
            if all((env, lab) in (unbuilt or {}) for lab in labels):
                unavailable.append(f"{title} ({why})")
            ax.text(0.5, 0.5, textwrap.fill(why, width=40), ha="center", va="center", transform=ax.transAxes,
                    color="gray", fontsize=8)
        ax.set_title(textwrap.fill(title, width=50), fontsize=10)  # long panel titles must not run into the next
        ax.set_xlabel(STEPS_LABEL)
        ax.xaxis.set_major_formatter(FuncFormatter(steps_tick))
        ax.set_ylabel(metric_label(panel_metrics[i]))
        if metric_label(panel_metrics[i]) == "success rate":  # a rate: the whole [0, 1] range, so 0 reads as 0
            ax.set_ylim(-0.05, 1.05)
        ax.grid(alpha=0.3)
        if not d_env.empty:
            ax.legend(fontsize=7, loc="best")
    for k in range(len(panels), nrows * ncols):
        axes[k // ncols][k % ncols].axis("off")
    if unavailable:
        notes.insert(0, "unavailable panels, left empty: " + "; ".join(unavailable))
    if notes:
        caption_lines += textwrap.wrap("; ".join(notes), width=60 * ncols)
        cap_h = 0.22 * (len(caption_lines) + 1)
        fig.set_size_inches(4.6 * ncols, fig_h + cap_h)
    fig.suptitle("\n".join(caption_lines), fontsize=9)
    return fig
