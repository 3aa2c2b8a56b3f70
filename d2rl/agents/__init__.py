"""Agent registry: ``make(cfg, obs_shape, act_dim)`` builds the agent named by ``cfg.algo``.

Agents are imported lazily so that `d2rl-sweep --help` and validation stay fast.
"""

from __future__ import annotations

import importlib
from typing import Any

from d2rl.config import ConfigError, HParams, RunConfig

_REGISTRY: dict[str, str] = {
    "sac": "d2rl.agents.sac:SAC",
    "td3": "d2rl.agents.td3:TD3",
    "ddpg": "d2rl.agents.td3:DDPG",
    "curl": "d2rl.agents.curl:CURL",
    "ddpg_her": "d2rl.agents.ddpg_her:DDPGHER",
    "sac_her": "d2rl.agents.sac:SACHER",
    "hiro": "d2rl.agents.hiro:HIRO",
}
ALGOS = tuple(_REGISTRY)
"""The algorithms that can run: a new one is its module and one row above."""


def agent_class(algo: str) -> Any:
    if algo not in _REGISTRY:
        raise ConfigError(f"unknown algo {algo!r}; valid choices: {', '.join(_REGISTRY)}")
    module, name = _REGISTRY[algo].split(":")
    return getattr(importlib.import_module(module), name)


def hp_class(algo: str) -> type[HParams]:
    return agent_class(algo).Params


def goal_conditioned(algo: str) -> bool:
    """The algorithm learns from hindsight replay on a goal-conditioned env (`envs.GOAL_FAMILIES`)."""
    return bool(getattr(agent_class(algo), "goal_conditioned", False))


def make(cfg: RunConfig, obs_shape: tuple[int, ...], act_dim: int) -> Any:
    cls = agent_class(cfg.algo)
    obs = obs_shape if cfg.obs == "pixels" else obs_shape[0]
    return cls(cfg, obs, act_dim)


def start_env_steps(hp: HParams, repeat: int) -> int:
    """The random start of ``hp`` in environment steps: CURL counts ``start_steps`` in agent decisions
    (``start_unit = "decisions"``, as CURL's init_steps), the others in environment steps."""
    return hp.start_steps * repeat if getattr(hp, "start_unit", "env steps") == "decisions" else hp.start_steps
