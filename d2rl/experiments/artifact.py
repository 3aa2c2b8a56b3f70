"""An artifact of the paper as declared: its variants and environments, and the grid of trials they give.

    art.trials("paper")            # one Trial per grid point (env x variant), all seeds packed into cfg.seeds
    art.member_hashes("paper")     # {identity.member_hash(cfg, seed): (variant label, env, seed)}
    art.missing("paper")           # reasons why some trials cannot be built yet ([] = buildable)
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from d2rl.config import ConfigError, RunConfig
from d2rl.experiments.checks import check_seeds
from d2rl.experiments.profiles import Profile


@dataclass(frozen=True)
class Variant:
    """One column/curve of an artifact: algorithm, observation kind, policy and Q architectures."""

    label: str
    algo: str
    obs: str
    policy_arch: str
    policy_depth: int
    q_arch: str
    q_depth: int


@dataclass(frozen=True)
class HPGroup:
    """Hyperparameter values of one algorithm from one source (optionally only for some envs)."""

    algo: str
    source: str
    values: dict
    envs: tuple[str, ...] = ()
    note: str = ""


@dataclass(frozen=True)
class Trial:
    """One grid point (variant × env) with all its seeds packed into `cfg.seeds`."""

    cfg: RunConfig
    variant: Variant
    env: str
    tags: dict

    @property
    def label(self) -> str:
        return f"{self.variant.label} @ {self.env}"


@dataclass
class Artifact:
    """One figure or table of the paper, as declared in experiments/<name>.yaml."""

    name: str
    kind: str
    title: str
    claims: list[int]
    variants: list[Variant]
    baseline: str
    treatment: str
    envs: list[str]
    metric: str
    paper_values: dict | None
    """The paper's printed numbers (not ours): {block: {env: {variant: {mean, sd} | number}}}, where a
    block is a score step (Tables 1, 2) or a network (`policy`, `q`: Table 3)."""
    reuses: str | None
    paper_source: str = ""
    metrics: list[str] = field(default_factory=list)
    comparisons: list[tuple[str, str]] = field(default_factory=list)
    panels: list[dict] = field(default_factory=list)
    """Figure panels: {title, env, variants}; when given, only these (env, variant) pairs run."""
    hyperparameters: list[HPGroup] = field(default_factory=list)
    profiles: dict[str, Profile] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    path: Path | None = None
    reused: Artifact | None = field(default=None, repr=False)

    # ---- lookups -------------------------------------------------------------------------------
    def variant(self, label: str) -> Variant:
        for v in self.variants:
            if v.label == label:
                return v
        raise ConfigError(f"{self.name}: no variant {label!r}; variants: {', '.join(self.labels)}")

    @property
    def labels(self) -> list[str]:
        return [v.label for v in self.variants]

    @property
    def owner(self) -> Artifact:
        """The artifact whose runs these are (itself, or the reused one)."""
        return self.reused.owner if self.reused is not None else self

    def profile(self, name: str) -> Profile:
        if self.reused is not None:
            return self.reused.profile(name)
        if name not in self.profiles:
            raise ConfigError(
                f"unknown profile {name!r} for {self.name}; valid profiles: {', '.join(self.profiles)}"
            )
        return self.profiles[name]

    def grid(self) -> list[tuple[str, Variant]]:
        """(env, variant) pairs in display order: env-major, variants in declaration order."""
        if self.panels:
            return [(p["env"], self.variant(lab)) for p in self.panels for lab in p["variants"]]
        return [(env, v) for env in self.envs for v in self.variants]

    def hp_for(self, algo: str, env: str, profile: Profile | None = None) -> dict[str, Any]:
        """File values (general groups, then env-specific groups), then the profile's overrides."""
        out: dict[str, Any] = {}
        for g in self.hyperparameters:
            if g.algo == algo and not g.envs:
                out.update(g.values)
        for g in self.hyperparameters:
            if g.algo == algo and env in g.envs:
                out.update(g.values)
        if profile is not None:
            out.update(profile.hp_for(algo))
        return out

    # ---- the grid --------------------------------------------------------------------------------
    def trials(self, profile_name: str, seeds=None) -> list[Trial]:
        """One trial per grid point, all seeds packed (`seeds` replaces the profile's seeds)."""
        if self.reused is not None:
            wanted = {(env, v.label) for env, v in self.grid()}
            return [t for t in self.reused.trials(profile_name, seeds) if (t.env, t.variant.label) in wanted]
        prof = self.profile(profile_name)
        use_seeds = tuple(prof.seeds if seeds is None else check_seeds(list(seeds), f"{self.name}: seeds"))
        out = []
        for env, v in self.grid():
            cfg = RunConfig(
                algo=v.algo, env=env, obs=v.obs,
                policy_arch=v.policy_arch, policy_depth=v.policy_depth, policy_width=prof.policy_width,
                q_arch=v.q_arch, q_depth=v.q_depth, q_width=prof.q_width,
                seeds=use_seeds, steps=prof.steps_for(env), eval_every=prof.eval_every,
                eval_episodes=prof.eval_episodes, render_quality=prof.render_quality,
            ).replace(hp=self.hp_for(v.algo, env, prof))
            tags = {"artifact": self.name, "profile": prof.name, "variant": v.label}
            out.append(Trial(cfg=cfg, variant=v, env=env, tags=tags))
        return out

    def member_hashes(self, profile_name: str, seeds=None) -> dict[str, tuple[str, str, int]]:
        """`identity.member_hash(cfg, seed)` → (variant label, env, seed): how analysis finds this artifact's runs."""
        from d2rl import identity

        out = {}
        for t in self.trials(profile_name, seeds):
            for s in t.cfg.seeds:
                out[identity.member_hash(t.cfg, s)] = (t.variant.label, t.env, s)
        return out

    def missing(self, profile_name: str) -> list[str]:
        """Why (parts of) this artifact cannot run yet: one line per distinct reason; [] = buildable."""
        from d2rl.validate import validate

        reasons: dict[str, list[str]] = {}
        for t in self.trials(profile_name):
            for msg in _problems(t, validate):
                reasons.setdefault(msg, []).append(t.label)
        return [f"{msg} [{_short(labels)}]" for msg, labels in reasons.items()]


def _problems(t: Trial, validate) -> list[str]:
    """Every reason one trial cannot run: an unbuilt algorithm and an unbuilt env family both show."""
    from d2rl.agents import ALGOS

    out = []
    if t.cfg.algo not in ALGOS:
        out.append(f"algorithm {t.cfg.algo!r} is not built yet (built: {', '.join(ALGOS)})")
    try:
        from d2rl import envs

        envs.check_spec(t.cfg.env, t.cfg.obs)
    except ConfigError as e:
        out.append(str(e))
    except ImportError as e:
        out.append(f"cannot import {e.name or e}: not built yet")
    if out:
        return out
    try:
        validate(t.cfg)
    except ConfigError as e:
        out.append(str(e))
    except ImportError as e:  # a module another engineer has not written yet
        out.append(f"cannot import {e.name or e}: not built yet")
    return out


def _short(labels: list[str], n: int = 4) -> str:
    if len(labels) <= n:
        return "; ".join(labels)
    return "; ".join(labels[:n]) + f"; and {len(labels) - n} more"
