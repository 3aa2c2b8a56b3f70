"""The paper's artifacts as declarations: ``experiments/<artifact>.yaml`` → grids of trials.

Each file declares one figure or table of the paper: its environments, its variants (algorithm,
observation kind and the policy/Q architectures), the algorithm hyperparameters with their
source, the paper's printed numbers (tables) and three budgets (`paper`, `quick`, `smoke`).
This module reads a file strictly (an unknown or repeated key, a wrong type, a bad budget raises
`ConfigError` naming the key, the file and the valid keys; YAML's safe loader: data only, no code)
and turns (artifact, profile) into trials: one `Trial` per grid point (env × variant), all seeds
packed into `cfg.seeds`.

    art = load("table1")
    art.trials("paper")            # 36 trials, each with 5 packed seeds
    art.member_hashes("paper")     # {identity.member_hash(cfg, seed): (variant label, env, seed)}
    art.missing("paper")           # reasons why some trials cannot be built yet ([] = buildable)

Files come from experiments/ unless `directory`, $D2RL_EXPERIMENTS_DIR (or the older $D2RL_EXPERIMENTS) or
`d2rl-sweep reproduce --experiments-dir` names another folder (e.g. a test's tiny grid).

Artifacts that reuse another one's runs (Table 3 uses Figure 4's TD3 runs) declare
`reuses: <artifact>` and no profiles: their trials and hashes are the reused artifact's.

File format (top-level keys; * = required):
  name*, kind* (figure|table), title*, claims* (paper-matrix claim numbers), metric* (e.g. eval/return),
  metrics (all metrics the artifact reads; default [metric]),
  envs* (specs `<family>:<id>`), variants* (list of {label, algo, obs, policy_arch, policy_depth,
  q_arch, q_depth}, all required), baseline*, treatment* (variant labels),
  comparisons ([[baseline, treatment], ...]; default the one pair),
  panels ([{title, env, variants: [labels]}]; when given, only these env x variant pairs run),
  hyperparameters ([{algo, source, values: {name: value}, envs: [specs], note}]: general groups of one
  algorithm may not set a name twice; a group with `envs` overrides the general ones on those envs),
  paper_values ({block: {env: {variant: {mean, sd, bold} | number}}}, block = score step or network;
  needs paper_source), paper_source, reuses, notes (list of strings: every choice the paper leaves open),
  profiles* (paper, quick, smoke; unless reuses) with keys steps*, seeds*, width | policy_width +
  q_width, eval_every*, eval_episodes*, start_steps (null: the algorithm's value), score_steps
  (multiples of eval_every; default [steps]), hp ({name: value} for every algorithm, {algo: {...}} for
  one; the most specific wins), env_steps ({env: steps}), note.
A run's `cfg.hp` = general groups → env groups → profile start_steps → profile hp → profile hp.<algo>.
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from d2rl.config import OBS_KINDS, ConfigError, RunConfig

ARTIFACTS = (
    "figure2", "figure3", "figure4", "figure5", "figure6a", "figure6b", "figure7",
    "table1", "table2", "table3",
)
"""The paper's artifacts, one file each."""
KINDS = ("figure", "table")
PROFILES = ("paper", "quick", "smoke")
"""Every artifact that trains declares all three."""
CLAIMS = range(1, 10)
"""Claim numbers of ../shared/specs/paper-matrix.md."""

EXPERIMENTS_DIR = Path(__file__).resolve().parent.parent / "experiments"
"""The repository's declarations: the default folder."""
EXPERIMENTS_ENV = ("D2RL_EXPERIMENTS_DIR", "D2RL_EXPERIMENTS")
"""Environment variables naming another folder of declarations (first set wins; read at call time)."""


def experiments_dir(directory: str | Path | None = None) -> Path:
    """The folder of declarations: `directory`, else $D2RL_EXPERIMENTS_DIR (or $D2RL_EXPERIMENTS), else
    experiments/. Read at each call, not at import, so a sweep (or a test) can point at its own small files."""
    if directory is None:
        directory = next((os.environ[v] for v in EXPERIMENTS_ENV if os.environ.get(v)), EXPERIMENTS_DIR)
    folder = Path(directory)
    if not folder.is_dir():
        raise ConfigError(f"experiments directory {str(folder)!r} is not a folder; pass a folder of <artifact>.yaml "
                          f"files (--experiments-dir or ${EXPERIMENTS_ENV[0]}), default {EXPERIMENTS_DIR}")
    return folder

_TOP_KEYS_REQUIRED = ("name", "kind", "title", "claims", "metric", "envs", "variants", "baseline", "treatment")
_TOP_KEYS_OPTIONAL = (
    "metrics", "comparisons", "panels", "hyperparameters", "paper_values", "paper_source", "reuses", "profiles",
    "notes",
)
_VARIANT_KEYS = ("label", "algo", "obs", "policy_arch", "policy_depth", "q_arch", "q_depth")
_PROFILE_KEYS = (
    "steps", "seeds", "width", "policy_width", "q_width", "eval_every", "eval_episodes", "start_steps",
    "score_steps", "hp", "env_steps", "note",
)
_PROFILE_REQUIRED = ("steps", "seeds", "eval_every", "eval_episodes")
_HP_GROUP_KEYS = ("algo", "source", "values", "envs", "note")
_PANEL_KEYS = ("title", "env", "variants")


# ---- the objects other code uses ---------------------------------------------------------------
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
class Profile:
    """One budget of an artifact (`paper`, `quick` or `smoke`)."""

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
        use_seeds = tuple(prof.seeds if seeds is None else _check_seeds(list(seeds), f"{self.name}: seeds"))
        out = []
        for env, v in self.grid():
            cfg = RunConfig(
                algo=v.algo, env=env, obs=v.obs,
                policy_arch=v.policy_arch, policy_depth=v.policy_depth, policy_width=prof.policy_width,
                q_arch=v.q_arch, q_depth=v.q_depth, q_width=prof.q_width,
                seeds=use_seeds, steps=prof.steps_for(env), eval_every=prof.eval_every,
                eval_episodes=prof.eval_episodes,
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
        from d2rl.config import validate

        reasons: dict[str, list[str]] = {}
        for t in self.trials(profile_name):
            for msg in _problems(t, validate):
                reasons.setdefault(msg, []).append(t.label)
        return [f"{msg} [{_short(labels)}]" for msg, labels in reasons.items()]


def _problems(t: Trial, validate) -> list[str]:
    """Every reason one trial cannot run: an unbuilt algorithm and an unbuilt env family both show."""
    from d2rl.config import ALGOS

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


# ---- reading the files -------------------------------------------------------------------------
class _StrictLoader(yaml.SafeLoader):
    """YAML's safe loader (plain data only, never Python objects or code) that also refuses a key given twice:
    plain YAML keeps the last one silently, so `steps: 100` then `steps: 5` would hide a typo."""

    def construct_mapping(self, node, deep=False):
        seen: set = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=True)
            try:
                duplicate = key in seen
            except TypeError:  # an unhashable key: the base loader reports it
                continue
            if duplicate:
                raise yaml.constructor.ConstructorError(
                    None, None, f"duplicate key {key!r} (each key may appear once)", key_node.start_mark)
            seen.add(key)
        return super().construct_mapping(node, deep=deep)


def _fail(where: str, msg: str) -> ConfigError:
    return ConfigError(f"{where}: {msg}")


def _check_keys(d: Any, where: str, allowed, required=()) -> dict:
    if not isinstance(d, dict):
        raise _fail(where, f"expected a mapping with keys {', '.join(allowed)}, got {type(d).__name__}")
    unknown = sorted(str(k) for k in d if k not in allowed)
    if unknown:
        raise _fail(where, f"unknown key(s) {unknown}; valid keys: {', '.join(allowed)}")
    absent = [k for k in required if k not in d]
    if absent:
        raise _fail(where, f"missing key(s) {absent}; required: {', '.join(required)}")
    return d


def _str(v: Any, where: str) -> str:
    if not isinstance(v, str) or not v.strip():
        raise _fail(where, f"expected a non-empty string, got {v!r}")
    return v


def _int(v: Any, where: str, minimum: int = 1) -> int:
    if isinstance(v, bool) or not isinstance(v, int):
        raise _fail(where, f"expected an integer >= {minimum}, got {v!r}")
    if v < minimum:
        raise _fail(where, f"must be >= {minimum}, got {v}")
    return v


def _list(v: Any, where: str, nonempty: bool = True) -> list:
    if not isinstance(v, list) or (nonempty and not v):
        raise _fail(where, f"expected a {'non-empty ' if nonempty else ''}list, got {v!r}")
    return v


def _check_seeds(seeds: Any, where: str) -> list[int]:
    seeds = _list(seeds, where)
    out = [_int(s, f"{where}[{i}]", minimum=0) for i, s in enumerate(seeds)]
    if len(set(out)) != len(out):
        raise _fail(where, f"duplicate seeds in {out}; each seed may appear once")
    return out


def _check_env(spec: Any, where: str) -> str:
    spec = _str(spec, where)
    family, _, ident = spec.partition(":")
    if not family or not ident:
        raise _fail(where, f"environment spec {spec!r} must be `<family>:<id>`, e.g. gym:Ant-v5, dmc:cheetah-run")
    return spec


def _variant(d: Any, where: str) -> Variant:
    d = _check_keys(d, where, _VARIANT_KEYS, _VARIANT_KEYS)
    obs = _str(d["obs"], f"{where}.obs")
    if obs not in OBS_KINDS:
        raise _fail(f"{where}.obs", f"unknown obs {obs!r}; valid choices: {', '.join(OBS_KINDS)}")
    return Variant(
        label=_str(d["label"], f"{where}.label"),
        algo=_str(d["algo"], f"{where}.algo"),
        obs=obs,
        policy_arch=_str(d["policy_arch"], f"{where}.policy_arch"),
        policy_depth=_int(d["policy_depth"], f"{where}.policy_depth"),
        q_arch=_str(d["q_arch"], f"{where}.q_arch"),
        q_depth=_int(d["q_depth"], f"{where}.q_depth"),
    )


def _paper_values(pv: Any, where: str, envs: list[str], labels: list[str]) -> dict | None:
    if pv is None:
        return None
    if not isinstance(pv, dict) or not pv:
        raise _fail(where, "expected {block: {env: {variant: value}}}, block = score step or network")
    for block, per_env in pv.items():
        if not isinstance(per_env, dict):
            raise _fail(f"{where}.{block}", f"expected a mapping env -> {{variant: value}}, got {per_env!r}")
        for env, cells in per_env.items():
            if env not in envs:
                raise _fail(f"{where}.{block}", f"{env!r} is not one of envs: {', '.join(envs)}")
            if not isinstance(cells, dict):
                raise _fail(f"{where}.{block}.{env}", f"expected a mapping variant -> value, got {cells!r}")
            for lab, val in cells.items():
                cw = f"{where}.{block}.{env}.{lab}"
                if lab not in labels:
                    raise _fail(cw, f"{lab!r} is not a variant label; labels: {', '.join(labels)}")
                if isinstance(val, dict):
                    _check_keys(val, cw, ("mean", "sd", "bold"), ("mean",))
                    val = val["mean"]
                if isinstance(val, bool) or not isinstance(val, (int, float)):
                    raise _fail(cw, f"expected a number or {{mean, sd, bold}}, got {val!r}")
    return pv


def _hp_values(d: Any, where: str) -> dict:
    if not isinstance(d, dict) or not d:
        raise _fail(where, f"expected a non-empty mapping of hyperparameter names to values, got {d!r}")
    for k, v in d.items():
        if not isinstance(k, str):
            raise _fail(where, f"hyperparameter names must be strings, got {k!r}")
        if isinstance(v, str):
            raise _fail(
                f"{where}.{k}",
                f"expected a number or boolean, got the string {v!r} (YAML reads 3e-4 as a string: write 3.0e-4)",
            )
        if not isinstance(v, (int, float, bool)):
            raise _fail(f"{where}.{k}", f"expected a number or boolean, got {v!r}")
    return dict(d)


def _hp_groups(raw: Any, where: str, algos: set[str], envs: set[str]) -> list[HPGroup]:
    groups = []
    general: dict[tuple[str, str], str] = {}
    for i, g in enumerate(_list(raw, where, nonempty=False)):
        gw = f"{where}[{i}]"
        g = _check_keys(g, gw, _HP_GROUP_KEYS, ("algo", "source", "values"))
        algo = _str(g["algo"], f"{gw}.algo")
        if algo not in algos:
            raise _fail(f"{gw}.algo", f"{algo!r} is no variant's algo; variants use: {', '.join(sorted(algos))}")
        g_envs = tuple(_check_env(e, f"{gw}.envs[{j}]") for j, e in enumerate(_list(g.get("envs", []), gw, False)))
        for e in g_envs:
            if e not in envs:
                raise _fail(f"{gw}.envs", f"{e!r} is not one of this artifact's envs: {', '.join(sorted(envs))}")
        values = _hp_values(g["values"], f"{gw}.values")
        if not g_envs:  # two general sources for one value would hide which one holds
            for k in values:
                if (algo, k) in general:
                    raise _fail(f"{gw}.values.{k}", f"{k} for {algo} is already set by group {general[algo, k]}")
                general[algo, k] = gw
        groups.append(HPGroup(algo=algo, source=_str(g["source"], f"{gw}.source"), values=values, envs=g_envs,
                              note=str(g.get("note", ""))))
    return groups


def _profile(name: str, d: Any, where: str, algos: set[str], envs: set[str]) -> Profile:
    d = _check_keys(d, where, _PROFILE_KEYS, _PROFILE_REQUIRED)
    steps = _int(d["steps"], f"{where}.steps")
    seeds = _check_seeds(d["seeds"], f"{where}.seeds")
    if "width" in d and ("policy_width" in d or "q_width" in d):
        raise _fail(where, "give either width or policy_width and q_width, not both")
    if "width" in d:
        pw = qw = _int(d["width"], f"{where}.width")
    else:
        if "policy_width" not in d or "q_width" not in d:
            raise _fail(where, "missing key(s): width (or both policy_width and q_width)")
        pw = _int(d["policy_width"], f"{where}.policy_width")
        qw = _int(d["q_width"], f"{where}.q_width")
    eval_every = _int(d["eval_every"], f"{where}.eval_every")
    eval_episodes = _int(d["eval_episodes"], f"{where}.eval_episodes")
    start = d.get("start_steps")
    if start is not None:
        start = _int(start, f"{where}.start_steps", minimum=0)
    env_steps = d.get("env_steps") or {}
    if not isinstance(env_steps, dict):
        raise _fail(f"{where}.env_steps", f"expected a mapping env -> steps, got {env_steps!r}")
    for e, s in env_steps.items():
        if e not in envs:
            raise _fail(f"{where}.env_steps", f"{e!r} is not one of this artifact's envs: {', '.join(sorted(envs))}")
        _int(s, f"{where}.env_steps.{e}")
    all_steps = {steps, *env_steps.values()}
    score = d.get("score_steps", [max(all_steps)])
    score = [_int(s, f"{where}.score_steps[{i}]") for i, s in enumerate(_list(score, f"{where}.score_steps"))]
    if len(set(score)) != len(score):
        raise _fail(f"{where}.score_steps", f"duplicate steps in {score}")
    for s in score:
        if s > max(all_steps):
            raise _fail(f"{where}.score_steps", f"{s} is beyond the budget of {max(all_steps)} steps")
        if s % eval_every:
            raise _fail(f"{where}.score_steps",
                        f"{s} is not a multiple of eval_every {eval_every}: no evaluation there")
    if eval_every > min(all_steps):
        raise _fail(f"{where}.eval_every", f"{eval_every} exceeds the budget of {min(all_steps)} steps")
    if start is not None and start >= min(all_steps):
        raise _fail(f"{where}.start_steps", f"{start} leaves no learning steps within {min(all_steps)} steps")
    hp = d.get("hp") or {}
    if not isinstance(hp, dict):
        raise _fail(f"{where}.hp", f"expected a mapping, got {hp!r}")
    flat = {k: v for k, v in hp.items() if not isinstance(v, dict)}
    _hp_values(flat, f"{where}.hp") if flat else None
    for k, v in hp.items():
        if isinstance(v, dict):
            if k not in algos:
                raise _fail(f"{where}.hp.{k}", f"{k!r} is no variant's algo; variants use: {', '.join(sorted(algos))}")
            _hp_values(v, f"{where}.hp.{k}")
    return Profile(name=name, steps=steps, seeds=seeds, policy_width=pw, q_width=qw, eval_every=eval_every,
                   eval_episodes=eval_episodes, start_steps=start, score_steps=score, hp=dict(hp),
                   env_steps={k: int(v) for k, v in env_steps.items()}, note=str(d.get("note", "")))


def load_file(path: str | Path, directory: str | Path | None = None, _stack: tuple[str, ...] = ()) -> Artifact:
    """Read and validate one declaration; `reuses:` is resolved from `directory` (default: its folder)."""
    path = Path(path)
    where = str(path)
    try:
        raw = yaml.load(path.read_text(), Loader=_StrictLoader)  # a SafeLoader: data only, no Python objects
    except FileNotFoundError:
        raise ConfigError(f"no experiment file {where}") from None
    except yaml.YAMLError as e:
        raise ConfigError(f"{where}: not valid YAML: {e}") from None
    d = _check_keys(raw, where, _TOP_KEYS_REQUIRED + _TOP_KEYS_OPTIONAL, _TOP_KEYS_REQUIRED)
    name = _str(d["name"], f"{where}: name")
    if name != path.stem:
        raise _fail(where, f"name {name!r} differs from the file name {path.stem!r}")
    kind = _str(d["kind"], f"{where}: kind")
    if kind not in KINDS:
        raise _fail(where, f"kind {kind!r}; valid choices: {', '.join(KINDS)}")
    claims = [_int(c, f"{where}: claims[{i}]") for i, c in enumerate(_list(d["claims"], f"{where}: claims"))]
    for c in claims:
        if c not in CLAIMS:
            raise _fail(where, f"claim {c} is not one of the paper-matrix claims {CLAIMS.start}-{CLAIMS.stop - 1}")
    envs = [_check_env(e, f"{where}: envs[{i}]") for i, e in enumerate(_list(d["envs"], f"{where}: envs"))]
    if len(set(envs)) != len(envs):
        raise _fail(where, f"duplicate envs in {envs}")
    raw_variants = _list(d["variants"], f"{where}: variants")
    variants = [_variant(v, f"{where}: variants[{i}]") for i, v in enumerate(raw_variants)]
    labels = [v.label for v in variants]
    if len(set(labels)) != len(labels):
        raise _fail(where, f"duplicate variant labels in {labels}")
    for key in ("baseline", "treatment"):
        if d[key] not in labels:
            raise _fail(where, f"{key} {d[key]!r} is not a variant label; labels: {', '.join(labels)}")
    comparisons = []
    for i, c in enumerate(d.get("comparisons") or [[d["baseline"], d["treatment"]]]):
        if not isinstance(c, list) or len(c) != 2 or any(x not in labels for x in c):
            raise _fail(where, f"comparisons[{i}] must be [baseline label, treatment label] from {labels}, got {c!r}")
        comparisons.append((c[0], c[1]))
    metric = _str(d["metric"], f"{where}: metric")
    metrics = [_str(m, f"{where}: metrics[{i}]") for i, m in enumerate(_list(d.get("metrics", [metric]), where))]
    if metric not in metrics:
        raise _fail(where, f"metric {metric!r} must be one of metrics {metrics}")
    panels = []
    for i, p in enumerate(_list(d.get("panels", []), f"{where}: panels", nonempty=False)):
        pw = f"{where}: panels[{i}]"
        p = _check_keys(p, pw, _PANEL_KEYS, _PANEL_KEYS)
        if p["env"] not in envs:
            raise _fail(pw, f"env {p['env']!r} is not one of envs: {', '.join(envs)}")
        for lab in _list(p["variants"], f"{pw}.variants"):
            if lab not in labels:
                raise _fail(pw, f"variant {lab!r} is not a variant label; labels: {', '.join(labels)}")
        panels.append({"title": _str(p["title"], f"{pw}.title"), "env": p["env"], "variants": list(p["variants"])})
    if panels:
        unused = [e for e in envs if e not in {p["env"] for p in panels}]
        if unused:
            raise _fail(where, f"envs {unused} appear in no panel")
    paper_values = _paper_values(d.get("paper_values"), f"{where}: paper_values", envs, labels)
    if paper_values is not None and "paper_source" not in d:
        raise _fail(where, "paper_values need a paper_source saying where in the paper they are printed")
    notes = [str(n) for n in _list(d.get("notes", []), f"{where}: notes", nonempty=False)]
    algos = {v.algo for v in variants}
    hps = _hp_groups(d.get("hyperparameters", []), f"{where}: hyperparameters", algos, set(envs))

    reuses = d.get("reuses")
    reused = None
    if reuses is not None:
        reuses = _str(reuses, f"{where}: reuses")
        if "profiles" in d or "hyperparameters" in d:
            raise _fail(where, f"an artifact that reuses {reuses!r} has no own profiles or hyperparameters")
        if reuses in _stack or reuses == name:
            raise _fail(where, f"reuse cycle: {' -> '.join((*_stack, name, reuses))}")
        folder = Path(directory) if directory is not None else path.parent
        reused = load_file(folder / f"{reuses}.yaml", folder, (*_stack, name))
        for v in variants:
            if v not in reused.variants:
                raise _fail(where, f"variant {v.label!r} differs from every variant of {reuses}: {reused.variants}")
        for e in envs:
            if e not in reused.envs:
                raise _fail(where, f"env {e!r} is not one of {reuses}'s envs {reused.envs}")
        profiles: dict[str, Profile] = {}
    else:
        raw_profiles = d.get("profiles")
        if not isinstance(raw_profiles, dict):
            raise _fail(where, f"profiles must be a mapping with profiles {', '.join(PROFILES)}")
        _check_keys(raw_profiles, f"{where}: profiles", PROFILES, PROFILES)
        profiles = {p: _profile(p, raw_profiles[p], f"{where}: profiles.{p}", algos, set(envs)) for p in PROFILES}

    return Artifact(
        name=name, kind=kind, title=_str(d["title"], f"{where}: title"), claims=claims, variants=variants,
        baseline=d["baseline"], treatment=d["treatment"], envs=envs, metric=metric, paper_values=paper_values,
        reuses=reuses, paper_source=str(d.get("paper_source", "")), metrics=metrics, comparisons=comparisons,
        panels=panels, hyperparameters=hps,
        profiles=profiles, notes=notes, path=path, reused=reused,
    )


def load(name: str, directory: str | Path | None = None) -> Artifact:
    """The artifact `name` (e.g. `table1`, `figure6a`) from experiments/<name>.yaml."""
    folder = experiments_dir(directory)
    available = names(folder)
    if name not in available:
        raise ConfigError(f"unknown artifact {name!r}; valid artifacts: {', '.join(available)}")
    return load_file(folder / f"{name}.yaml", folder)


def names(directory: str | Path | None = None) -> list[str]:
    folder = experiments_dir(directory)
    found = sorted(p.stem for p in folder.glob("*.yaml"))
    order = {n: i for i, n in enumerate(ARTIFACTS)}
    return sorted(found, key=lambda n: (order.get(n, len(order)), n))


def load_all(directory: str | Path | None = None) -> dict[str, Artifact]:
    return {n: load(n, directory) for n in names(directory)}


_ = dataclasses  # re-exported for callers that copy profiles (dataclasses.replace)
