"""Widths per variant within a profile: given explicitly (a paper's published sizes) or solved so that a variant
has another variant's parameter count.

A profile's width applies to every variant unless the profile declares

    match_params: {to: D2RL-4, variants: [MLP-2, SimBa]}    # each one's width solved to D2RL-4's count
    variant_widths: {SimBa: {policy_width: 128, q_width: 512}, BroNet: {width: 256}}

A solved variant gets one width for its policy and Q trunks: the integer width whose trainable trunk parameters
per seed (policy + every Q net, targets excluded, for the env's observation and action sizes) are nearest the
target's at the target's own widths; ties go to the smaller width. A width more than `MATCH_TOLERANCE` away from
the target's count is refused. The widths go into RunConfig.policy_width/q_width, so a run's identity, the plan
and the logged params carry them; `sizes` gives the lines `--dry-run` prints.

    python -m d2rl.experiments sizes modern --profile evidence   # the sizes, as --dry-run prints them
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cache
from typing import Any

from d2rl.config import ConfigError
from d2rl.experiments.checks import check_keys, fail, read_int, read_list, read_str

MATCH_TOLERANCE = 0.05
"""The largest relative difference |count - target| / target a solved width may leave."""
MAX_WIDTH = 1 << 16
"""The search for a solved width stops here (a target no width below reaches is refused)."""
SIZING_KEYS = ("match_params", "variant_widths")
"""The profile keys this module reads."""
_MATCH_KEYS = ("to", "variants")
_WIDTH_KEYS = ("width", "policy_width", "q_width")


@dataclass(frozen=True)
class Sizing:
    """A profile's per-variant widths: `widths` {label: (policy width, Q width)} given, and `matched` labels whose
    width is solved to `to`'s parameter count."""

    to: str = ""
    matched: tuple[str, ...] = ()
    widths: dict[str, tuple[int, int]] = field(default_factory=dict)

    @property
    def declared(self) -> bool:
        return bool(self.matched or self.widths)


def parse_sizing(d: dict, where: str, labels) -> Sizing:
    """The `match_params` and `variant_widths` keys of a profile (`labels`: the artifact's variant labels)."""
    valid = ", ".join(sorted(labels)) if labels is not None else ""

    def label(v: Any, at: str) -> str:
        v = read_str(v, at)
        if labels is not None and v not in labels:
            raise fail(at, f"{v!r} is not one of this artifact's variants: {valid}")
        return v

    widths: dict[str, tuple[int, int]] = {}
    raw = d.get("variant_widths")
    if raw is not None:
        if not isinstance(raw, dict) or not raw:
            raise fail(f"{where}.variant_widths", f"expected a mapping variant label -> {{width}} or "
                                                  f"{{policy_width, q_width}}, got {raw!r}")
        for lab, w in raw.items():
            at = f"{where}.variant_widths.{lab}"
            lab = label(lab, f"{where}.variant_widths")
            w = check_keys(w, at, _WIDTH_KEYS)
            if "width" in w and ("policy_width" in w or "q_width" in w):
                raise fail(at, "give either width or policy_width and q_width, not both")
            if "width" in w:
                widths[lab] = (read_int(w["width"], f"{at}.width"),) * 2
            elif "policy_width" in w and "q_width" in w:
                widths[lab] = (read_int(w["policy_width"], f"{at}.policy_width"),
                               read_int(w["q_width"], f"{at}.q_width"))
            else:
                raise fail(at, "missing key(s): width (or both policy_width and q_width)")
    raw = d.get("match_params")
    if raw is None:
        return Sizing(widths=widths)
    at = f"{where}.match_params"
    raw = check_keys(raw, at, _MATCH_KEYS, _MATCH_KEYS)
    to = label(raw["to"], f"{at}.to")
    matched = tuple(label(v, f"{at}.variants[{i}]")
                    for i, v in enumerate(read_list(raw["variants"], f"{at}.variants")))
    if len(set(matched)) != len(matched):
        raise fail(f"{at}.variants", f"duplicate variants in {list(matched)}")
    if to in matched:
        raise fail(f"{at}.variants", f"{to!r} is the variant matched to (`to`); it cannot also be solved")
    both = [v for v in matched if v in widths]
    if both:
        raise fail(at, f"{both[0]!r} has both a solved width (match_params) and a given one (variant_widths); "
                       "keep one")
    return Sizing(to=to, matched=matched, widths=widths)


# ---- counting and solving ------------------------------------------------------------------------------------
_POLICY_OUT = {"sac": 2, "sac_her": 2, "td3": 1, "ddpg": 1}
"""Policy outputs per action dimension of the algorithms whose trunks this module can count (SAC: mean and
log-std; TD3/DDPG: the action); their Q nets per seed come from the hyperparameter `n_q` (SAC: twin Q, 2)."""


@cache
def env_dims(spec: str) -> tuple[int, int]:
    """(observation size, action size) of a state-observation env, read from one env built and closed (cached)."""
    from d2rl import envs

    env = envs.make(spec, seed=0)
    try:
        return int(env.observation_space.shape[0]), int(env.action_space.shape[0])
    finally:
        env.close()


@cache
def agent_params(algo: str, hp: tuple, policy: tuple[str, int, int], q: tuple[str, int, int], obs: int,
                 act: int) -> int:
    """Trainable trunk parameters per seed of `algo`: the policy `(arch, depth, width)` and every Q net `q`."""
    from d2rl import agents, nets

    if algo not in _POLICY_OUT:
        raise ConfigError(f"match_params counts the networks of {', '.join(_POLICY_OUT)}; {algo!r} is none of them")
    n_q = int(dict(hp).get("n_q", getattr(agents.hp_class(algo), "n_q", 2)))  # the file's value, else the default
    (pa, pd, pw), (qa, qd, qw) = policy, q
    policy_params = nets.trunk_params(pa, pd, pw, obs, _POLICY_OUT[algo] * act)
    return policy_params + n_q * nets.trunk_params(qa, qd, qw, obs + act, 1)


@cache
def solve_width(algo: str, hp: tuple, policy: tuple[str, int], q: tuple[str, int], obs: int, act: int,
                target: int) -> tuple[int, int]:
    """(width, parameters): the width, shared by policy and Q, whose count is nearest `target` (ties: the smaller)."""
    def count(w: int) -> int:
        return agent_params(algo, hp, (*policy, w), (*q, w), obs, act)

    hi = 1
    while count(hi) < target and hi < MAX_WIDTH:
        hi *= 2
    lo = max(1, hi // 2)
    while lo < hi:  # smallest width whose count reaches the target (counts grow with width)
        mid = (lo + hi) // 2
        lo, hi = (mid + 1, hi) if count(mid) < target else (lo, mid)
    best = min((w for w in (lo - 1, lo) if w >= 1), key=lambda w: (abs(count(w) - target), w))
    return best, count(best)


# ---- the widths of one trial ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class Size:
    """One (variant, env)'s widths and where they come from, with its parameter count when it was computed."""

    policy_width: int
    q_width: int
    params: int | None = None
    how: str = ""
    """'matched to D2RL-4 (54,670 at width 64; +0.3%)', 'given (variant_widths)', '' (the profile's width)."""

    def line(self, label: str, env: str) -> str:
        w = (f"width {self.policy_width}" if self.policy_width == self.q_width
             else f"policy width {self.policy_width}, Q width {self.q_width}")
        n = f", {self.params:,} trunk parameters per seed" if self.params is not None else ""
        return f"{label} @ {env}: {w}{n}" + (f", {self.how}" if self.how else "")


def size(sizing: Sizing, profile_widths: tuple[int, int], variant, env: str, variant_of, hp_of,
         where: str) -> Size:
    """The widths of `variant` on `env` under `sizing`; `variant_of(label)` and `hp_of(variant)` give the target's
    declaration and a variant's hyperparameters. Without sizing declarations: the profile's widths, nothing counted."""
    own = sizing.widths.get(variant.label)
    given = own or profile_widths
    if not sizing.declared:
        return Size(*given)
    if variant.obs != "states":
        if variant.label in sizing.matched:
            raise fail(f"{where}.match_params", f"{variant.label!r} learns from {variant.obs!r}: parameter counts "
                                                "are defined here for state observations only")
        return Size(*given, how="given (variant_widths)" if own else "")
    try:
        obs, act = env_dims(env)
    except Exception as e:  # noqa: BLE001 - not built, a bad id, a missing simulator: the trial's own checks say so
        return Size(*given, how=f"not counted ({type(e).__name__}: {e})")

    def count(v, widths: tuple[int, int]) -> int:
        return agent_params(v.algo, _hashable(hp_of(v)), (v.policy_arch, v.policy_depth, widths[0]),
                            (v.q_arch, v.q_depth, widths[1]), obs, act)

    if variant.label not in sizing.matched:
        return Size(*given, params=count(variant, given), how="given (variant_widths)" if own else "")
    target_v = variant_of(sizing.to)
    if target_v.obs != "states":
        raise fail(f"{where}.match_params.to", f"{sizing.to!r} learns from {target_v.obs!r}: parameter counts are "
                                               "defined here for state observations only")
    target_w = sizing.widths.get(sizing.to, profile_widths)
    target = count(target_v, target_w)
    width, n = solve_width(variant.algo, _hashable(hp_of(variant)), (variant.policy_arch, variant.policy_depth),
                           (variant.q_arch, variant.q_depth), obs, act, target)
    off = (n - target) / target
    at = (f"width {target_w[0]}" if target_w[0] == target_w[1]
          else f"policy width {target_w[0]}, Q width {target_w[1]}")
    if abs(off) > MATCH_TOLERANCE:
        raise fail(f"{where}.match_params", f"{variant.label!r} cannot match {sizing.to!r} on {env}: {sizing.to} "
                                            f"has {target:,} parameters at {at}, the nearest width {width} gives "
                                            f"{n:,} ({off:+.1%}; tolerance {MATCH_TOLERANCE:.0%})")
    return Size(width, width, params=n, how=f"matched to {sizing.to} ({target:,} at {at}; {off:+.2%})")


def _hashable(hp: dict) -> tuple:
    return tuple(sorted(hp.items()))


def size_lines(trials) -> list[str]:
    """One line per trial whose widths its profile declares per variant (every trial of a profile that declares
    any): what `--dry-run` prints."""
    return [t.size.line(t.variant.label, t.env) for t in trials
            if t.size is not None and (t.size.params is not None or t.size.how)]


def sizes(art, profile: str) -> list[str]:
    """`size_lines` of every trial of `art` under `profile`."""
    return size_lines(art.trials(profile))
