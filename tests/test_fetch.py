"""Fetch tasks: goal-conditioned flat observations, goals in info, the task's own reward."""

from __future__ import annotations

import numpy as np
import pytest

from d2rl.config import ConfigError
from d2rl.envs.fetch import TASKS, FetchEnv, max_episode_steps, parse_id


def test_ids_and_bad_tasks():
    assert parse_id("FetchReach-v4") == parse_id("FetchReach") == "FetchReach-v4"
    with pytest.raises(ConfigError, match="unknown Fetch task 'FetchPull'.*FetchReach, FetchPush"):
        parse_id("FetchPull-v4")
    with pytest.raises(ConfigError, match="unsupported Fetch version 'v1'.*v4"):
        parse_id("FetchSlide-v1")
    assert max_episode_steps("FetchReach-v4") == 50


@pytest.mark.parametrize("task", TASKS)
def test_observation_is_observation_and_desired_goal(task):
    env = FetchEnv(f"{task}-v4", seed=0)
    obs, info = env.reset()
    raw = env.unwrapped._get_obs()
    assert obs.dtype == np.float32 and obs.shape == env.observation_space.shape
    assert env.goal_dim == 3 and env.obs_dim == (10 if task == "FetchReach" else 25)
    assert np.allclose(obs[-3:], raw["desired_goal"]) and np.allclose(obs[:-3], raw["observation"])
    assert np.allclose(info["achieved_goal"], raw["achieved_goal"])
    o, r, term, trunc, info = env.step(env.action_space.sample())
    assert np.allclose(info["achieved_goal"], env.unwrapped._get_obs()["achieved_goal"])
    assert r == env.compute_reward(info["achieved_goal"][None], o[None, -3:])[0]
    assert "is_success" in info and not term
    env.close()


def test_seeded_first_reset_and_vectorised_reward():
    a, b = FetchEnv("FetchPush-v4", seed=3), FetchEnv("FetchPush-v4", seed=3)
    assert np.array_equal(a.reset()[0], b.reset()[0])
    g = np.zeros((4, 3), np.float32)
    near = g + np.array([0.01, 0, 0], np.float32)
    far = g + np.array([0.5, 0, 0], np.float32)
    assert a.compute_reward(np.r_[near, far], np.r_[g, g]).tolist() == [0.0] * 4 + [-1.0] * 4
    a.close()
    b.close()


def test_episode_is_fifty_steps():
    env = FetchEnv("FetchReach-v4", seed=1)
    env.reset()
    n, trunc = 0, False
    while not trunc:
        _, _, term, trunc, _ = env.step(np.zeros(4, np.float32))
        n += 1
        assert not term
    assert n == 50
    env.close()


def test_gym_family_refuses_goal_envs_whatever_was_imported():
    """A goal-less algorithm never gets a goal env's dict observations through `gym:`: refused before and after
    gymnasium-robotics has registered its ids in this process (a fetch env built first registers them)."""
    from d2rl import envs

    for spec in ("gym:FetchReach-v4", "gym:AntMaze_UMaze-v5"):
        with pytest.raises(ConfigError, match="goal-conditioned env with dict observations.*families: fetch"):
            envs.check_spec(spec)
    FetchEnv("FetchReach-v4", seed=0).close()
    with pytest.raises(ConfigError, match="for this task use fetch:FetchReach-v4"):
        envs.check_spec("gym:FetchReach-v4")
    assert envs.check_spec("gym:Pendulum-v1") == ("gym", "Pendulum-v1")
