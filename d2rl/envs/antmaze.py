"""gymnasium-robotics mazes laid out as HIRO's (Nachum et al. 2018) ant maze, behind the common contract.

`antmaze:AntMaze_UMaze-v5` is Figure 5's "AntMaze": the U-maze of HIRO's code (tensorflow/models
research/efficient-hrl, maze_env.py) with its map (start in one arm, goal at the end of the other), 500 steps per
episode and no contact forces in the observation. `pointmaze:PointMaze_UMaze-v3` is the same map with a point mass:
a goal-reaching task for HIRO's cheap learning check, as is `pointmaze:PointMaze_Open-v3` (an open room, start and
goal in opposite corners).

The differences from HIRO's maze are stated (describe(), Figure 5's caption): the maze scale is 4 (HIRO's 8; the
point maze's 1), so HIRO's success radius of 5 becomes 5 * scale / 8; the episode ends early when the agent comes
within gymnasium-robotics' 0.45 of the goal (`continuing_task=False`); the evaluation goal is the maze's goal cell
with gymnasium-robotics' uniform noise of a quarter cell.

Observation (float32), HIRO's layout: ``[x, y, rest of the robot state, t * 0.001, goal x, goal y]``. For the ant
that is x, y, then gymnasium's 27 values (z, orientation, 8 joint angles, 14 velocities): HIRO's 29-d ant state,
plus the time entry of efficient-hrl's maze env (the paper's table: 30 inputs), plus the goal (HIRO's context). t
counts agent decisions since the reset. Reward: HIRO's −‖(x, y) − goal‖ per environment step.
`info["is_success"]`: the distance is within the success radius (train.evaluate reads it at the last step: final
distance).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from d2rl.config import ConfigError

HIRO_U_MAP = [[1, 1, 1, 1, 1], [1, "r", 0, 0, 1], [1, 1, 1, 0, 1], [1, "g", 0, 0, 1], [1, 1, 1, 1, 1]]
"""HIRO's U-maze (efficient-hrl maze_env_utils: U_MAZE): reset cell r, goal cell g at the end of the other arm."""
OPEN_MAP = ((1, 1, 1, 1, 1, 1, 1), (1, "r", 0, 0, 0, 0, 1), (1, 0, 0, 0, 0, 0, 1), (1, 0, 0, 0, 0, "g", 1),
            (1, 1, 1, 1, 1, 1, 1))
"""gymnasium-robotics' open 5 x 7 room with the start and the goal in opposite corners (4.5 apart at scale 1)."""
TIME_SCALE = 0.001
"""The time entry is t * TIME_SCALE (efficient-hrl maze_env._get_obs)."""
HIRO_SCALE, HIRO_SUCCESS = 8.0, 5.0
"""HIRO's maze scale and success radius (final distance <= 5 at scale 8)."""


@dataclass(frozen=True)
class Maze:
    """One maze task: its gymnasium-robotics id, robot and episode length."""

    gym_id: str
    robot: str
    """`ant` (the observation lacks x, y: they come from the achieved goal) or `point` (x, y first already)."""
    max_episode_steps: int
    maze_map: tuple = ()
    """The map it is built with (HIRO's U unless given)."""

    @property
    def version(self) -> str:
        return self.gym_id.rsplit("-", 1)[1]


TASKS: dict[str, dict[str, Maze]] = {
    "antmaze": {"AntMaze_UMaze-v5": Maze("AntMaze_UMaze-v5", "ant", 500)},  # HIRO: 500 steps
    "pointmaze": {"PointMaze_UMaze-v3": Maze("PointMaze_UMaze-v3", "point", 300),  # gymnasium-robotics' 300
                  "PointMaze_Open-v3": Maze("PointMaze_Open-v3", "point", 300, OPEN_MAP)},
}
"""Mazes per family: HIRO's U, and an open room (a goal-reaching task without walls in the way)."""


def parse_id(family: str, env_id: str) -> Maze:
    """The maze of `<family>:<env_id>`; ConfigError naming the bad name and the valid ones."""
    tasks = TASKS[family]
    if env_id not in tasks:
        raise ConfigError(f"unknown maze {env_id!r} in {family}:{env_id}; valid mazes: {', '.join(tasks)}")
    return tasks[env_id]


def _register() -> None:
    import gymnasium_robotics

    gym.register_envs(gymnasium_robotics)


def package_version() -> str:
    from importlib.metadata import version

    return version("gymnasium-robotics")


def _gym_make(maze: Maze) -> gym.Env:
    _register()
    kwargs: dict[str, Any] = {"maze_map": [list(r) for r in maze.maze_map] or HIRO_U_MAP, "continuing_task": False,
                              "reward_type": "dense", "max_episode_steps": maze.max_episode_steps}
    if maze.robot == "ant":
        kwargs["include_cfrc_ext_in_observation"] = False
    env = gym.make(maze.gym_id, disable_env_checker=True, **kwargs)
    # gymnasium-robotics writes the maze's MJCF to <tmp>/ant_maze<time>.xml and never removes it; MuJoCo has
    # compiled it by now, so it goes (else every env, in every trial and test, leaves one behind)
    Path(env.unwrapped.tmp_xml_file_path).unlink(missing_ok=True)
    return env


def maze_scale(maze: Maze) -> float:
    """gymnasium-robotics' cell size of this maze (4 for the ant, 1 for the point)."""
    env = _gym_make(maze)
    try:
        return float(env.unwrapped.maze.maze_size_scaling)
    finally:
        env.close()


def describe(family: str, env_id: str) -> dict[str, Any]:
    """The env as built, for the run's params: id, version, map, scale and success radius."""
    maze = parse_id(family, env_id)
    scale = maze_scale(maze)
    return {"env_version": maze.version, "env_backend": f"gymnasium-robotics=={package_version()}",
            "limit": maze.max_episode_steps, "env_gym_id": maze.gym_id,
            "env_maze": "open room, opposite corners" if maze.maze_map else "HIRO U-maze",
            "env_maze_scale": scale, "env_success_radius": HIRO_SUCCESS * scale / HIRO_SCALE,
            "env_reward": "-distance to goal (HIRO)", "env_obs_layout": "[x, y, state, t*0.001, goal]"}


class MazeEnv(gym.Env):
    """One seeded maze with HIRO's observation layout, reward and success measure."""

    def __init__(self, family: str, env_id: str, seed: int, action_repeat: int = 1):
        self.maze = parse_id(family, env_id)
        self.env = _gym_make(self.maze)
        self._repeat = action_repeat
        spaces = self.env.observation_space.spaces
        extra = 2 if self.maze.robot == "ant" else 0  # the ant's observation leaves out x, y
        self.state_dim = extra + int(spaces["observation"].shape[0])
        self.goal_dim = int(spaces["desired_goal"].shape[0])
        dim = self.state_dim + 1 + self.goal_dim
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (dim,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, self.env.action_space.shape, np.float32)  # the robots' bounds
        self.action_space.seed(seed)
        self.success_radius = HIRO_SUCCESS * float(self.env.unwrapped.maze.maze_size_scaling) / HIRO_SCALE
        self._seed: int | None = seed
        self._t = 0
        self._goal = np.zeros(self.goal_dim)

    def _flat(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        parts = [obs["achieved_goal"]] if self.maze.robot == "ant" else []
        return np.concatenate([*parts, obs["observation"], [self._t * TIME_SCALE], obs["desired_goal"]],
                              dtype=np.float32)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        if seed is None:  # the first reset uses make's seed; later ones continue the env's stream
            seed, self._seed = self._seed, None
        else:
            self._seed = None
        obs, info = self.env.reset(seed=seed, options=options)
        self._t = 0
        return self._flat(obs), {**info, "achieved_goal": obs["achieved_goal"].astype(np.float32)}

    def step(self, action):
        total = 0.0
        steps = 0
        for _ in range(self._repeat):
            obs, _, terminated, truncated, info = self.env.step(np.clip(action, -1.0, 1.0))
            dist = float(np.linalg.norm(obs["achieved_goal"] - obs["desired_goal"]))
            total -= dist  # HIRO's reward: the negative distance to the goal
            steps += 1
            if terminated or truncated:
                break
        self._t += 1
        info = {**info, "env_steps": steps, "distance": dist, "is_success": dist <= self.success_radius,
                "achieved_goal": obs["achieved_goal"].astype(np.float32)}
        return self._flat(obs), total, terminated, truncated, info

    def close(self) -> None:
        self.env.close()
