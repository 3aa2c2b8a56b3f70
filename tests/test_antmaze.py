"""The maze families: HIRO's observation layout, reward and success, the built env's description, seeding,
episode length and bad names."""

import numpy as np
import pytest

from d2rl import envs
from d2rl.config import ConfigError
from d2rl.envs.antmaze import HIRO_U_MAP, TIME_SCALE

ANT, POINT = "antmaze:AntMaze_UMaze-v5", "pointmaze:PointMaze_UMaze-v3"


@pytest.mark.parametrize("spec,dim,state", [(ANT, 32, 29), (POINT, 7, 4)])
def test_observation_is_position_state_time_goal(spec, dim, state):
    env = envs.make(spec, seed=3)
    obs, info = env.reset()
    assert obs.shape == (dim,) and obs.dtype == np.float32 and env.observation_space.shape == (dim,)
    assert np.allclose(obs[:2], info["achieved_goal"])  # x, y first
    assert obs[state] == 0.0  # t = 0 at the reset
    goal = obs[-2:].copy()
    for t in range(1, 4):
        obs, r, term, trunc, info = env.step(env.action_space.sample())
        assert obs[state] == pytest.approx(t * TIME_SCALE)
        assert np.allclose(obs[-2:], goal)  # the goal stays
        assert np.allclose(obs[:2], info["achieved_goal"])
        assert r == pytest.approx(-np.linalg.norm(obs[:2] - goal), rel=1e-5)  # HIRO's reward
        assert info["is_success"] == (info["distance"] <= env.success_radius)
    env.close()


def test_ant_state_is_hiro_29_and_no_contact_forces():
    env = envs.make(ANT, seed=0)
    assert env.state_dim == 29 and env.action_space.shape == (8,)  # x, y + 27: qpos[:15] and qvel[:14]
    assert env.env.unwrapped.maze.maze_map == HIRO_U_MAP
    env.close()


def test_describe_records_id_version_scale_and_radius():
    d = envs.describe(ANT)
    assert d["env_family"] == "antmaze" and d["env_id"] == "AntMaze_UMaze-v5" and d["env_version"] == "v5"
    assert d["env_backend"].startswith("gymnasium-robotics==") and d["env_max_episode_steps"] == 500
    assert d["env_maze_scale"] == 4.0 and d["env_success_radius"] == 2.5  # HIRO's 5 at scale 8
    p = envs.describe(POINT)
    assert p["env_version"] == "v3" and p["env_maze_scale"] == 1.0 and p["env_max_episode_steps"] == 300


def test_open_room_has_start_and_goal_in_opposite_corners():
    env = envs.make("pointmaze:PointMaze_Open-v3", seed=0)
    obs, _ = env.reset()
    assert obs.shape == (7,) and np.linalg.norm(obs[:2] - obs[-2:]) > 3.0  # about 4.5 apart, cells of 1
    assert envs.describe("pointmaze:PointMaze_Open-v3")["env_maze"] == "open room, opposite corners"
    env.close()


def test_seeded_episodes_repeat():
    a, b = envs.make(POINT, seed=5), envs.make(POINT, seed=5)
    oa, ob = a.reset()[0], b.reset()[0]
    assert np.array_equal(oa, ob)
    act = np.array([0.5, -0.3], dtype=np.float32)
    assert np.array_equal(a.step(act)[0], b.step(act)[0])
    assert not np.array_equal(envs.make(POINT, seed=6).reset()[0], oa)


def test_point_episode_ends_by_its_time_limit_or_at_the_goal():
    env = envs.make(POINT, seed=0)
    env.reset()
    n = 0
    while True:
        _, _, term, trunc, info = env.step(np.zeros(2, dtype=np.float32))
        n += 1
        if term or trunc:
            break
    assert trunc and not term and n == 300 and not info["is_success"]


@pytest.mark.parametrize("spec,message", [
    ("antmaze:AntMaze_Medium-v5", "unknown maze 'AntMaze_Medium-v5' in antmaze:AntMaze_Medium-v5; valid mazes: "
                                  "AntMaze_UMaze-v5"),
    ("pointmaze:AntMaze_UMaze-v5", "valid mazes: PointMaze_UMaze-v3"),
])
def test_unknown_maze_names_the_choices(spec, message):
    with pytest.raises(ConfigError) as e:
        envs.check_spec(spec)
    assert message in str(e.value)


def test_mazes_are_states_only():
    with pytest.raises(ConfigError, match="obs 'pixels' is not supported"):
        envs.check_spec(POINT, obs="pixels")


@pytest.mark.parametrize("spec", [ANT, POINT])
def test_building_a_maze_leaves_no_mjcf_file_in_the_temporary_directory(spec, tmp_path, monkeypatch):
    """gymnasium-robotics writes each maze's model to <tmp>/ant_maze<time>.xml and leaves it there."""
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    env = envs.make(spec, seed=0)
    env.reset()
    env.close()
    assert list(tmp_path.iterdir()) == []
