"""What the sweep prints: the plan (grid, runs, cost), stale runs, and the one-line live view of a running sweep."""

from __future__ import annotations

import math
import sys
import time

from d2rl.experiments.sizing import size_lines
from d2rl.sweep.cost import estimate
from d2rl.sweep.plan import Plan, Unit


def fmt_seeds(seeds) -> str:
    s = list(seeds)
    if len(s) > 2 and s == list(range(s[0], s[-1] + 1)):
        return f"{s[0]}-{s[-1]}"
    return ",".join(map(str, s))


def fmt_time(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "?"
    seconds = int(round(seconds))
    h, rem = divmod(seconds, 3600)
    m, s = divmod(rem, 60)
    return f"{h}h{m:02d}m" if h else f"{m}m{s:02d}s" if m else f"{s}s"


def print_plan(plan: Plan, out=sys.stdout, detail: bool = True) -> None:
    keys = ("env_steps", "updates", "cpu_s")
    tot = {"trials": 0, "runs": 0, **{k: 0.0 for k in keys}}
    for it in plan.items:
        a = it.artifact
        src = f" (reuses {a.reuses}'s runs)" if a.reuses else ""
        todo_runs = sum(len(u.cfg.seeds) for u in it.units)
        est = {k: sum(u.est[k] for u in it.units) for k in keys}
        full = {k: sum(estimate(t.cfg)[k] for t in it.trials) for k in keys}
        n_seeds = len(it.trials[0].cfg.seeds) if it.trials else 0
        print(f"{a.name} [{plan.profile}]{src}: {a.title}", file=out)
        left_out = f" (+{len(it.unavailable)} unavailable)" if it.unavailable else ""
        print(f"  grid: {len(a.envs)} env(s) x {len(a.variants)} variant(s) -> {len(it.trials)} cells{left_out}, "
              f"{it.runs} runs ({n_seeds} seeds each); {full['env_steps']:,.0f} env steps, "
              f"{full['updates']:,.0f} member-updates, ~{full['cpu_s'] / 3600:.2f} CPU-hours in all", file=out)
        if it.only is not None:
            print(f"  --variants: only {', '.join(it.only)} of the profile's {len(a.variants)} variants (the "
                  "others are neither trained nor counted here)", file=out)
        sized = size_lines(it.trials)
        if sized:
            print("  widths per variant (the profile's match_params / variant_widths):", file=out)
            for line in sized:
                print(f"    - {line}", file=out)
        if it.missing:
            print("  REFUSED, cannot run yet:", file=out)
            for m in it.missing:
                print(f"    - {m}", file=out)
            continue
        if it.unavailable:
            print("  unavailable, not run (the other cells run):", file=out)
            for m in unavailable_lines(it.unavailable):
                print(f"    - {m}", file=out)
        status = f"MLflow: {it.finished} finished" if plan.store_checked else "MLflow: no store yet"
        if plan.finished_in is not None:
            status += f", {it.in_table} finished in {plan.finished_in}"
        print(f"  to run: {len(it.units)} trials, {todo_runs} runs; {status}"
              + (f", {it.shared} shared with an artifact above" if it.shared else "")
              + f"; ~{est['cpu_s'] / 3600:.2f} CPU-hours", file=out)
        if detail and it.units:
            print(f"    {'variant':<14} {'env':<28} {'seeds':<9} {'steps':>9} {'CPU-h':>7}", file=out)
            for u in it.units:
                print(f"    {u.trial.variant.label:<14} {u.trial.env:<28} {fmt_seeds(u.cfg.seeds):<9} "
                      f"{u.cfg.steps:>9,} {u.est['cpu_s'] / 3600:>7.3f}", file=out)
        tot["trials"] += len(it.units)
        tot["runs"] += todo_runs
        for k in keys:
            tot[k] += est[k]
    conc = max(1, min(plan.concurrency, tot["trials"] or 1))
    print(f"total to run: {tot['trials']} trials, {tot['runs']} runs, {tot['env_steps']:,.0f} env steps, "
          f"{tot['updates']:,.0f} member-updates, ~{tot['cpu_s'] / 3600:.2f} CPU-hours "
          f"(~{fmt_time(tot['cpu_s'] / conc)} wall at {conc} concurrent; cost model in d2rl/sweep/cost.py, +-2x)",
          file=out)
    if plan.refused:
        print(f"refused (cannot run yet): {', '.join(plan.refused)}", file=out)


def unavailable_lines(left_out: dict[tuple[str, str], list[str]]) -> list[str]:
    """One line per reason: `<reason> [<variant> @ <env>; ...]`."""
    by_reason: dict[str, list[str]] = {}
    for (env, label), reasons in left_out.items():
        for r in reasons:
            by_reason.setdefault(r, []).append(f"{label} @ {env}")
    return [f"{r} [{'; '.join(trials)}]" for r, trials in by_reason.items()]


def print_stale(plan: Plan, out=sys.stdout) -> None:
    """The FINISHED runs that a changed identity (a default, an architecture version, the env as built) makes
    stale: which, and what happens to them."""
    if not plan.stale:
        return
    print(f"stale: {len(plan.stale)} FINISHED run(s) were computed under an older identity (config_hash differs "
          "from the planned run's): their points run again, then each is tagged superseded=<new run id> (kept)",
          file=out)
    for s in plan.stale:
        print(f"  stale run {s.name} ({s.run_id}): config_hash {s.old_hash} -> {s.new_hash}", file=out)


class LiveView:
    """One status line: trials done / running / pending / failed, elapsed and ETA (cost-weighted)."""

    def __init__(self, units: list[Unit], concurrency: int, out=sys.stdout, every: float = 3.0):
        self.units, self.conc, self.out, self.every = units, max(1, concurrency), out, every
        self.t0 = time.monotonic()
        self.last = 0.0
        self.last_line = ""
        self.tty = hasattr(out, "isatty") and out.isatty()
        self.every = every if self.tty else max(every, 30.0)
        self.started: dict[int, float] = {}
        self.done: dict[int, float] = {}
        self.failed: set[int] = set()

    def text(self) -> str:
        now = time.monotonic()
        n = len(self.units)
        running = [i for i in self.started if i not in self.done]
        pending = n - len(self.done) - len(running)
        est = [u.est["cpu_s"] for u in self.units]
        spent_est = sum(est[i] for i in self.done if i not in self.failed)
        spent_real = sum(self.done[i] - self.started.get(i, self.t0) for i in self.done if i not in self.failed)
        scale = spent_real / spent_est if spent_est > 0 and spent_real > 0 else 1.0
        left = sum(est[i] for i in range(n) if i not in self.done and i not in self.started)
        left += sum(max(0.0, est[i] * scale - (now - self.started[i])) / scale for i in running)
        eta = left * scale / self.conc
        return (f"trials: {len(self.done) - len(self.failed)}/{n} done, {len(running)} running, {pending} pending"
                + (f", {len(self.failed)} failed" if self.failed else "")
                + f" | elapsed {fmt_time(now - self.t0)} | ETA {fmt_time(eta)}")

    def show(self, force: bool = False) -> None:
        now = time.monotonic()
        if not force and now - self.last < self.every:
            return
        self.last = now
        line = self.text()
        if line == self.last_line and not self.tty:
            return
        self.last_line = line
        if self.tty:
            self.out.write("\r\033[K" + line)
        else:
            self.out.write(line + "\n")
        self.out.flush()

    def close(self) -> None:
        self.show(force=True)
        if self.tty:
            self.out.write("\n")
            self.out.flush()
