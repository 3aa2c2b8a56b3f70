"""gymnasium-robotics Fetch tasks behind the common contract, with their goals kept apart.

`fetch:FetchReach-v4` (also Push, PickAndPlace, Slide). The observation an agent sees is the
goal-conditioned input ``[observation ‖ desired_goal]`` (float32), which is what the paper's SAC on
Fetch used and what HER relabels (the goal is its last `goal_dim` entries). Every `step` and `reset`
puts the goal achieved so far in ``info["achieved_goal"]`` and, on step, ``info["is_success"]``;
`compute_reward(achieved, desired)` is the task's own vectorised sparse reward (−1 / 0), which
hindsight relabelling calls.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from d2rl.config import ConfigError

TASKS = ("FetchReach", "FetchPush", "FetchPickAndPlace", "FetchSlide")
VERSION = "v4"
"""The newest Fetch version that runs on the `mujoco` bindings (`-v1` needs mujoco-py)."""


def parse_id(env_id: str) -> str:
    """`FetchReach-v4` (or `FetchReach`) -> the Gymnasium id `FetchReach-v4`; ConfigError naming the choices."""
    task, _, version = env_id.partition("-")
    if task not in TASKS:
        raise ConfigError(f"unknown Fetch task {task!r} in fetch:{env_id}; valid tasks: {', '.join(TASKS)} "
                          f"(as fetch:<task>-{VERSION})")
    if version not in ("", VERSION):
        raise ConfigError(f"unsupported Fetch version {version!r} in fetch:{env_id}; valid: {VERSION}")
    return f"{task}-{VERSION}"


def _register() -> None:
    import gymnasium_robotics

    gym.register_envs(gymnasium_robotics)


def gym_id_problem(env_id: str) -> str | None:
    """Why a Gymnasium id cannot run in the `gym` family although Gymnasium knows it: a gymnasium-robotics goal
    env (Fetch, AntMaze, PointMaze, Shadow Hand, ...) gives dict observations (observation, achieved_goal,
    desired_goal) that a goal-less algorithm cannot take. None when there is no such problem."""
    from gymnasium.envs.registration import load_env_creator

    spec = gym.registry.get(env_id)
    if spec is None or str(spec.entry_point).startswith("gymnasium_robotics"):
        _register()  # its ids are known only once gymnasium-robotics is imported
        spec = gym.registry.get(env_id)
    if spec is None or not str(spec.entry_point).startswith("gymnasium_robotics"):
        return None
    from gymnasium_robotics.core import GoalEnv

    creator = load_env_creator(spec.entry_point)
    if not (isinstance(creator, type) and issubclass(creator, GoalEnv)):
        return None
    from d2rl.envs import GOAL_FAMILIES

    task = env_id.split("-", 1)[0]
    use = f"; for this task use fetch:{task}-{VERSION}" if task in TASKS else ""
    return (f"gym:{env_id} is a goal-conditioned env with dict observations (observation, achieved_goal, "
            f"desired_goal), which the gym family does not take{use} (goal-conditioned families: "
            f"{', '.join(GOAL_FAMILIES)})")


def package_version() -> str:
    from importlib.metadata import version

    return version("gymnasium-robotics")


def max_episode_steps(env_id: str) -> int:
    _register()
    return int(gym.spec(parse_id(env_id)).max_episode_steps or 0)


class FetchEnv(gym.Wrapper):
    """One seeded Fetch task: flat ``[observation ‖ desired_goal]`` observations, goals in ``info``."""

    def __init__(self, env_id: str, seed: int, action_repeat: int = 1):
        _register()
        env = gym.make(parse_id(env_id), disable_env_checker=True)
        super().__init__(env)
        spaces = env.observation_space.spaces
        self.obs_dim = int(spaces["observation"].shape[0])
        self.goal_dim = int(spaces["desired_goal"].shape[0])
        n = self.obs_dim + self.goal_dim
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (n,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, env.action_space.shape, np.float32)  # Fetch's own bounds
        self.action_space.seed(seed)
        self._seed: int | None = seed
        self._repeat = action_repeat

    def _flat(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        return np.concatenate([obs["observation"], obs["desired_goal"]]).astype(np.float32)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        if seed is None:  # first reset uses make's seed; later ones continue the env's stream
            seed, self._seed = self._seed, None
        else:
            self._seed = None
        obs, info = self.env.reset(seed=seed, options=options)
        return self._flat(obs), {**info, "achieved_goal": obs["achieved_goal"].astype(np.float32)}

    def step(self, action):
        total = 0.0
        for _ in range(self._repeat):
            obs, reward, terminated, truncated, info = self.env.step(np.clip(action, -1.0, 1.0))
            total += float(reward)
            if terminated or truncated:
                break
        info = {**info, "achieved_goal": obs["achieved_goal"].astype(np.float32)}
        return self._flat(obs), total, terminated, truncated, info

    def compute_reward(self, achieved: np.ndarray, desired: np.ndarray) -> np.ndarray:
        """The task's sparse reward for any batch of (achieved, desired) goal pairs."""
        return np.asarray(self.env.unwrapped.compute_reward(achieved, desired, None), dtype=np.float32)
