"""Budgets of an artifact: the `profiles:` block of an experiment file, and the Profile it reads into.

`paper`, `quick` and `smoke` are required in every artifact that trains; `evidence` is optional (an artifact
declares it where a claim needs more seeds or steps than `quick`). `render_quality` defaults to dm_control's
own rendering (`paper`) in the `paper` profile and to `fast` in the reduced ones.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from d2rl.config import RENDER_QUALITIES, RunConfig
from d2rl.experiments.checks import check_keys, check_seeds, fail, hp_values, read_int, read_list
from d2rl.experiments.sizing import SIZING_KEYS, Sizing, parse_sizing

REQUIRED_PROFILES = ("paper", "quick", "smoke")
"""Every artifact that trains declares these."""
OPTIONAL_PROFILES = ("evidence", "paper100k", "workers4", "code1024")
"""Declared per artifact where needed: `evidence` (what 2 cores afford), `paper100k` (the paper's 100K score step
on the cells where its effects are largest), `workers4` (HER's 4-worker schedule, emulated in one process, where
one worker's fails), `code1024` (the authors' DM Control recipe at their width 1024, which overrides the paper's
SAC table: pairlab/d2rl sac/main.py); a file without them still loads."""
PROFILES = REQUIRED_PROFILES + OPTIONAL_PROFILES
"""Every profile name a file may declare and `--profile` may ask for."""
PROFILE_KEYS = (
    "steps", "seeds", "width", "policy_width", "q_width", "eval_every", "eval_episodes", "start_steps",
    "score_steps", "hp", "env_steps", "render_quality", "envs", "variants", *SIZING_KEYS, "note",
)
PROFILE_REQUIRED = ("steps", "seeds", "eval_every", "eval_episodes")


def default_render_quality(profile: str) -> str:
    """dm_control's own rendering for the paper's budget; the fast renderer for reduced budgets."""
    return "paper" if profile == "paper" else RunConfig.render_quality


@dataclass(frozen=True)
class Profile:
    """One budget of an artifact: one of PROFILES, as the experiment file declares it."""

    name: str
    steps: int
    seeds: list[int]
    policy_width: int
    q_width: int
    eval_every: int
    eval_episodes: int
    start_steps: int | None
    """Uniform-random steps before learning; None keeps each algorithm's declared value."""
    score_steps: list[int]
    """Steps at which a table reads its scores (figures: the last step)."""
    hp: dict
    """Hyperparameter overrides of this profile: flat names apply to every algorithm,
    `{<algo>: {name: value}}` to one."""
    env_steps: dict = field(default_factory=dict)
    """Per-environment budgets that replace `steps` (Figure 5: Fetch vs Jaco)."""
    render_quality: str = "fast"
    """Pixel renders of this profile's runs (RunConfig.render_quality)."""
    envs: tuple[str, ...] = ()
    """The artifact's envs this profile runs, when a reduced budget affords only some ((): all of them)."""
    variants: tuple[str, ...] = ()
    """The variant labels this profile runs ((): all); Table 1's evidence leaves out CURL from pixels."""
    sizing: Sizing = field(default_factory=Sizing)
    """Per-variant widths: given (`variant_widths`) or solved to another variant's parameter count (`match_params`);
    d2rl.experiments.sizing."""
    note: str = ""

    def steps_for(self, env: str) -> int:
        return int(self.env_steps.get(env, self.steps))

    def hp_for(self, algo: str) -> dict[str, Any]:
        """This profile's overrides for `algo`: start_steps, then flat hp, then `hp.<algo>` (most specific wins)."""
        out: dict[str, Any] = {} if self.start_steps is None else {"start_steps": self.start_steps}
        out.update({k: v for k, v in self.hp.items() if not isinstance(v, dict)})
        per_algo = self.hp.get(algo)
        if isinstance(per_algo, dict):
            out.update(per_algo)
        return out


def parse_profile(name: str, d: Any, where: str, algos: set[str], envs: set[str],
                  labels: set[str] | None = None) -> Profile:
    d = check_keys(d, where, PROFILE_KEYS, PROFILE_REQUIRED)
    steps = read_int(d["steps"], f"{where}.steps")
    seeds = check_seeds(d["seeds"], f"{where}.seeds")
    if "width" in d and ("policy_width" in d or "q_width" in d):
        raise fail(where, "give either width or policy_width and q_width, not both")
    if "width" in d:
        pw = qw = read_int(d["width"], f"{where}.width")
    else:
        if "policy_width" not in d or "q_width" not in d:
            raise fail(where, "missing key(s): width (or both policy_width and q_width)")
        pw = read_int(d["policy_width"], f"{where}.policy_width")
        qw = read_int(d["q_width"], f"{where}.q_width")
    eval_every = read_int(d["eval_every"], f"{where}.eval_every")
    eval_episodes = read_int(d["eval_episodes"], f"{where}.eval_episodes")
    start = d.get("start_steps")
    if start is not None:
        start = read_int(start, f"{where}.start_steps", minimum=0)
    env_steps = d.get("env_steps") or {}
    if not isinstance(env_steps, dict):
        raise fail(f"{where}.env_steps", f"expected a mapping env -> steps, got {env_steps!r}")
    for e, s in env_steps.items():
        if e not in envs:
            raise fail(f"{where}.env_steps", f"{e!r} is not one of this artifact's envs: {', '.join(sorted(envs))}")
        read_int(s, f"{where}.env_steps.{e}")
    only = tuple(read_list(d.get("envs", []), f"{where}.envs", False))
    for e in only:
        if e not in envs:
            raise fail(f"{where}.envs", f"{e!r} is not one of this artifact's envs: {', '.join(sorted(envs))}")
    if len(set(only)) != len(only):
        raise fail(f"{where}.envs", f"duplicate envs in {list(only)}")
    kept = tuple(read_list(d.get("variants", []), f"{where}.variants", False))
    for lab in kept:
        if labels is not None and lab not in labels:
            raise fail(f"{where}.variants",
                       f"{lab!r} is not one of this artifact's variants: {', '.join(sorted(labels))}")
    if len(set(kept)) != len(kept):
        raise fail(f"{where}.variants", f"duplicate variants in {list(kept)}")
    all_steps = {steps, *env_steps.values()}
    score = d.get("score_steps", [max(all_steps)])
    score = [read_int(s, f"{where}.score_steps[{i}]") for i, s in enumerate(read_list(score, f"{where}.score_steps"))]
    if len(set(score)) != len(score):
        raise fail(f"{where}.score_steps", f"duplicate steps in {score}")
    for s in score:
        if s > max(all_steps):
            raise fail(f"{where}.score_steps", f"{s} is beyond the budget of {max(all_steps)} steps")
        if s % eval_every:
            raise fail(f"{where}.score_steps",
                        f"{s} is not a multiple of eval_every {eval_every}: no evaluation there")
    if eval_every > min(all_steps):
        raise fail(f"{where}.eval_every", f"{eval_every} exceeds the budget of {min(all_steps)} steps")
    if start is not None and start >= min(all_steps):
        raise fail(f"{where}.start_steps", f"{start} leaves no learning steps within {min(all_steps)} steps")
    quality = d.get("render_quality", default_render_quality(name))
    if quality not in RENDER_QUALITIES:
        raise fail(f"{where}.render_quality",
                   f"unknown render_quality {quality!r}; valid choices: {', '.join(RENDER_QUALITIES)}")
    hp = d.get("hp") or {}
    if not isinstance(hp, dict):
        raise fail(f"{where}.hp", f"expected a mapping, got {hp!r}")
    flat = {k: v for k, v in hp.items() if not isinstance(v, dict)}
    hp_values(flat, f"{where}.hp") if flat else None
    for k, v in hp.items():
        if isinstance(v, dict):
            if k not in algos:
                raise fail(f"{where}.hp.{k}", f"{k!r} is no variant's algo; variants use: {', '.join(sorted(algos))}")
            hp_values(v, f"{where}.hp.{k}")
    return Profile(name=name, steps=steps, seeds=seeds, policy_width=pw, q_width=qw, eval_every=eval_every,
                   eval_episodes=eval_episodes, start_steps=start, score_steps=score, hp=dict(hp),
                   env_steps={k: int(v) for k, v in env_steps.items()}, render_quality=quality,
                   envs=only, variants=kept, sizing=parse_sizing(d, where, labels), note=str(d.get("note", "")))
