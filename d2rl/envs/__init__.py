"""Environments: one `make(spec, seed)` for every family, Gymnasium-style envs out.

A spec is `<family>:<id>`: `gym:HalfCheetah-v5` (any registered Gymnasium id) or
`dmc:cheetah-run` (our own wrapper over `dm_control.suite`) or `rwrl:walker-walk-easy` (the Real-World RL
suite's combined challenge easy, medium or hard over a dm_control task: d2rl.envs.rwrl) or `fetch:FetchReach-v4`
(gymnasium-robotics, goal-conditioned: d2rl.envs.fetch) or `manip:reach_site_features` (dm_control's Jaco arm
tasks: d2rl.envs.manip) or `antmaze:AntMaze_UMaze-v5` / `pointmaze:PointMaze_UMaze-v3` (gymnasium-robotics mazes
with HIRO's map and observation layout: d2rl.envs.antmaze). Every env takes actions in
[-1, 1] (rescaled to its bounds), gives flat float32 state observations or uint8 pixel stacks
`[3 * frame_stack, H, W]` (newest frame last), and seeds its first `reset()` from `seed`.

`MUJOCO_GL=egl` is set here, before anything imports MuJoCo rendering: headless machines have
no X11 and GLFW fails there. Import `d2rl.envs` before `dm_control` (or set it yourself).
"""

from __future__ import annotations

import difflib
import math
import os
import re
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium as gym

from d2rl.config import OBS_KINDS, RENDER_QUALITIES, ConfigError

FAMILIES = ("gym", "dmc", "rwrl", "fetch", "manip", "antmaze", "pointmaze")
"""Families that `make` builds (`rwrl:<domain>-<task>-<level>`: d2rl.envs.rwrl; `fetch:<task>-v4`: d2rl.envs.fetch;
`manip:<task>`: dm_control's Jaco tasks, d2rl.envs.manip; `antmaze:<maze>`, `pointmaze:<maze>`: d2rl.envs.antmaze)."""
GOAL_FAMILIES = ("fetch",)
"""Families whose observations end with a desired goal and whose envs report the achieved goal (hindsight replay)."""
MAZE_FAMILIES = ("antmaze", "pointmaze")
"""Families with HIRO's observation layout `[x, y, state, t * 0.001, goal]` (the hierarchical agent needs it)."""
PLANNED_FAMILIES = ("robosuite",)
"""Families the paper needs (Figure 5) that are declared but not built yet."""


class NotBuildable(ConfigError):
    """The family is part of the plan but has no implementation yet."""


def _families_text() -> str:
    return f"valid families: {', '.join(FAMILIES)} (planned, not built yet: {', '.join(PLANNED_FAMILIES)})"


def _split(spec: str) -> tuple[str, str]:
    if not isinstance(spec, str) or ":" not in spec:
        hint = ""
        if isinstance(spec, str) and spec in gym.registry:
            hint = f"; did you mean 'gym:{spec}'?"
        raise ConfigError(
            f"environment spec {spec!r} has no family prefix `<family>:<id>`; {_families_text()}{hint}"
        )
    family, env_id = spec.split(":", 1)
    if family in PLANNED_FAMILIES:
        raise NotBuildable(f"environment family {family!r} is declared but not implemented yet")
    if family not in FAMILIES:
        raise ConfigError(f"unknown environment family {family!r} in {spec!r}; {_families_text()}")
    if not env_id:
        raise ConfigError(f"environment spec {spec!r} names no id after {family + ':'!r}")
    return family, env_id


def _close(word: str, choices) -> str:
    near = difflib.get_close_matches(word, list(choices), n=3, cutoff=0.6)
    return f" (did you mean {' or '.join(near)}?)" if near else ""


# ---- the families: one block of small functions each, and a row in FAMILY_TABLE -----------------------
def _gym_check(env_id: str, obs: str) -> None:
    from d2rl.envs.fetch import gym_id_problem

    problem = gym_id_problem(env_id)  # a goal env's dict observations: refused whatever was imported before
    if problem:
        raise ConfigError(problem)
    if env_id not in gym.registry:
        raise ConfigError(
            f"Gymnasium id {env_id!r} is not registered (gymnasium {gym.__version__}){_close(env_id, gym.registry)}"
        )
    if obs == "pixels":
        raise ConfigError(
            f"obs 'pixels' is not supported for gym environments ('gym:{env_id}'); "
            "use obs 'states', or a dmc:<domain>-<task> spec for pixels"
        )


def _gym_make(env_id: str, seed: int, obs: str, repeat: int, **_: Any) -> gym.Env:
    from d2rl.envs.gym_env import GymAdapter

    return GymAdapter(env_id, seed, action_repeat=repeat)


def _gym_about(env_id: str) -> dict[str, Any]:
    m = re.search(r"-(v\d+)$", env_id)
    return {"env_version": m.group(1) if m else "unversioned", "env_backend": f"gymnasium=={gym.__version__}",
            "limit": gym.spec(env_id).max_episode_steps or 0}


@lru_cache(maxsize=1)
def _dmc_tasks() -> tuple[str, ...]:
    from dm_control import suite

    return tuple(sorted(f"{d}-{t}" for d, t in suite.ALL_TASKS))


def _dmc_check(env_id: str, obs: str) -> None:
    tasks = _dmc_tasks()
    if env_id not in tasks:
        raise ConfigError(
            f"unknown DM Control domain-task {env_id!r}{_close(env_id, tasks)}; valid: {', '.join(tasks)}"
        )


def _dmc_make(env_id: str, seed: int, obs: str, repeat: int, render_quality: str, frame_stack: int,
              image_size: int) -> gym.Env:
    from d2rl.envs.dmc import DMCEnv

    env = DMCEnv(env_id, seed, action_repeat=repeat, pixels=obs == "pixels", render_quality=render_quality,
                 image_size=image_size)
    if obs == "pixels":
        from d2rl.envs.pixels import FrameStack

        return FrameStack(env, frame_stack)
    return env


def _dmc_about(env_id: str) -> dict[str, Any]:
    from d2rl.envs.dmc import dm_control_version, step_limit

    version = dm_control_version()
    return {"env_version": version, "env_backend": f"dm-control=={version}", "limit": step_limit(env_id)}


def _rwrl_check(env_id: str, obs: str) -> None:
    from d2rl.envs.rwrl import parse_id

    parse_id(env_id, obs)


def _rwrl_make(env_id: str, seed: int, obs: str, repeat: int, **_: Any) -> gym.Env:
    from d2rl.envs import rwrl

    return rwrl.make(env_id, seed, action_repeat=repeat)


def _rwrl_about(env_id: str) -> dict[str, Any]:
    from d2rl.envs import rwrl

    return {**_dmc_about(env_id.rsplit("-", 1)[0]), **rwrl.describe(env_id)}


def _states_only(spec: str, obs: str) -> None:
    if obs == "pixels":
        raise ConfigError(f"obs 'pixels' is not supported for {spec!r}; use obs 'states'")


def _fetch_check(env_id: str, obs: str) -> None:
    from d2rl.envs.fetch import parse_id

    parse_id(env_id)
    _states_only(f"fetch:{env_id}", obs)


def _fetch_make(env_id: str, seed: int, obs: str, repeat: int, **_: Any) -> gym.Env:
    from d2rl.envs.fetch import FetchEnv

    return FetchEnv(env_id, seed, action_repeat=repeat)


def _fetch_about(env_id: str) -> dict[str, Any]:
    from d2rl.envs import fetch

    return {"env_version": fetch.VERSION, "env_backend": f"gymnasium-robotics=={fetch.package_version()}",
            "limit": fetch.max_episode_steps(env_id), "env_gym_id": fetch.parse_id(env_id)}


def _manip_check(env_id: str, obs: str) -> None:
    from d2rl.envs.manip import parse_id

    parse_id(env_id)
    _states_only(f"manip:{env_id}", obs)


def _manip_make(env_id: str, seed: int, obs: str, repeat: int, **_: Any) -> gym.Env:
    from d2rl.envs.manip import ManipEnv

    return ManipEnv(env_id, seed, action_repeat=repeat)


def _manip_about(env_id: str) -> dict[str, Any]:
    from d2rl.envs.dmc import dm_control_version
    from d2rl.envs.manip import max_episode_steps

    version = dm_control_version()
    return {"env_version": version, "env_backend": f"dm-control=={version}", "limit": max_episode_steps(env_id)}


def _maze_check(family: str) -> Callable[[str, str], None]:
    def check(env_id: str, obs: str) -> None:
        from d2rl.envs.antmaze import parse_id

        parse_id(family, env_id)
        _states_only(f"{family}:{env_id}", obs)

    return check


def _maze_make(family: str) -> Callable[..., gym.Env]:
    def build(env_id: str, seed: int, obs: str, repeat: int, **_: Any) -> gym.Env:
        from d2rl.envs.antmaze import MazeEnv

        return MazeEnv(family, env_id, seed, action_repeat=repeat)

    return build


def _maze_about(family: str) -> Callable[[str], dict[str, Any]]:
    def about(env_id: str) -> dict[str, Any]:
        from d2rl.envs import antmaze

        return antmaze.describe(family, env_id)

    return about


@dataclass(frozen=True)
class Family:
    """How one family is checked (registry lookup only), built and described (its version and time limit)."""

    check: Callable[[str, str], None]
    """(id, obs) -> None; raises ConfigError naming the bad id or obs and the valid ones."""
    make: Callable[..., gym.Env]
    """(id, seed, obs, repeat, render_quality=, frame_stack=, image_size=) -> env."""
    about: Callable[[str], dict[str, Any]]
    """id -> {env_version, env_backend, limit (control steps, 0 = none), and any family-specific env_* params}."""


FAMILY_TABLE: dict[str, Family] = {
    "gym": Family(_gym_check, _gym_make, _gym_about),
    "dmc": Family(_dmc_check, _dmc_make, _dmc_about),
    "rwrl": Family(_rwrl_check, _rwrl_make, _rwrl_about),
    "fetch": Family(_fetch_check, _fetch_make, _fetch_about),
    "manip": Family(_manip_check, _manip_make, _manip_about),
    **{f: Family(_maze_check(f), _maze_make(f), _maze_about(f)) for f in MAZE_FAMILIES},
}
"""A new family: its module under d2rl/envs/, three small functions above and a row here."""
assert set(FAMILY_TABLE) == set(FAMILIES), "FAMILIES and FAMILY_TABLE must name the same families"


# ---- the one entry point per job --------------------------------------------------------------------------
def check_spec(spec: str, obs: str = "states") -> tuple[str, str]:
    """Validate a spec without building the env (registry lookup only); returns (family, id)."""
    if obs not in OBS_KINDS:
        raise ConfigError(f"unknown obs {obs!r}; valid choices: {', '.join(OBS_KINDS)}")
    family, env_id = _split(spec)
    FAMILY_TABLE[family].check(env_id, obs)
    return family, env_id


def _check_args(action_repeat: int, render_quality: str, frame_stack: int, image_size: int) -> None:
    for name, value, lo in (
        ("action_repeat", action_repeat, 0),
        ("frame_stack", frame_stack, 1),
        ("image_size", image_size, 1),
    ):
        if isinstance(value, bool) or not isinstance(value, int) or value < lo:
            raise ConfigError(f"{name} must be an integer >= {lo}, got {value!r}")
    if render_quality not in RENDER_QUALITIES:
        raise ConfigError(
            f"unknown render_quality {render_quality!r}; valid choices: {', '.join(RENDER_QUALITIES)}"
        )


def _repeat(family: str, env_id: str, obs: str, action_repeat: int) -> int:
    if action_repeat:
        return action_repeat
    if family == "dmc" and obs == "pixels":
        from d2rl.envs.dmc import default_pixel_repeat

        return default_pixel_repeat(env_id)
    return 1


def make(
    spec: str,
    seed: int,
    obs: str = "states",
    action_repeat: int = 0,
    render_quality: str = "fast",
    frame_stack: int = 3,
    image_size: int = 100,
) -> gym.Env:
    """Build one seeded env; `action_repeat=0` picks the family default (pixels: the paper's per task)."""
    family, env_id = check_spec(spec, obs)
    _check_args(action_repeat, render_quality, frame_stack, image_size)
    repeat = _repeat(family, env_id, obs, action_repeat)
    return FAMILY_TABLE[family].make(env_id, seed, obs, repeat, render_quality=render_quality,
                                     frame_stack=frame_stack, image_size=image_size)


def describe(
    spec: str,
    obs: str = "states",
    action_repeat: int = 0,
    render_quality: str = "fast",
    frame_stack: int = 3,
    image_size: int = 100,
) -> dict[str, str | int]:
    """What `make` with these arguments builds, as run params (keys prefixed `env_` so they
    never collide with RunConfig's own `env`, `obs`, `action_repeat`)."""
    family, env_id = check_spec(spec, obs)
    _check_args(action_repeat, render_quality, frame_stack, image_size)
    repeat = _repeat(family, env_id, obs, action_repeat)
    about = dict(FAMILY_TABLE[family].about(env_id))
    limit = about.pop("limit")
    out: dict[str, str | int] = {
        "env_family": family,
        "env_id": env_id,
        "env_version": about.pop("env_version"),
        "env_backend": about.pop("env_backend"),
        "env_obs": obs,
        "env_action_repeat": repeat,
        "env_max_episode_steps": math.ceil(limit / repeat) if limit else 0,
    }
    if obs == "pixels":
        from d2rl.envs.dmc import PIXEL_CAMERA

        out |= {
            "env_render_quality": render_quality,
            "env_camera": PIXEL_CAMERA.get(env_id.split("-", 1)[0], 0),
            "env_image_size": image_size,
            "env_frame_stack": frame_stack,
        }
    return out | about


__all__ = [
    "FAMILIES",
    "GOAL_FAMILIES",
    "MAZE_FAMILIES",
    "PLANNED_FAMILIES",
    "FAMILY_TABLE",
    "RENDER_QUALITIES",
    "Family",
    "NotBuildable",
    "check_spec",
    "describe",
    "make",
]
