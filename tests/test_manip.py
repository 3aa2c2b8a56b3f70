"""Jaco reach from features: 45 flat observations in a fixed order, 9 rescaled actions, 250 steps."""

from __future__ import annotations

import numpy as np
import pytest

from d2rl.config import ConfigError
from d2rl.envs.manip import ManipEnv, max_episode_steps, parse_id


def test_bad_task_names_the_choices():
    with pytest.raises(ConfigError, match="unknown manipulation task 'reach_site'.*reach_site_features"):
        parse_id("reach_site")


def test_reach_site_features_sizes_order_and_seeding():
    env = ManipEnv("reach_site_features", seed=0)
    obs, _ = env.reset()
    assert obs.shape == (45,) and obs.dtype == np.float32 and env.action_space.shape == (9,)
    keys = list(env._keys)
    assert keys == sorted(keys) and "target_position" in keys
    twin = ManipEnv("reach_site_features", seed=0)
    assert np.array_equal(twin.reset()[0], obs)
    other = ManipEnv("reach_site_features", seed=1)
    assert not np.array_equal(other.reset()[0], obs)  # the target site moves with the seed
    for e in (env, twin, other):
        e.close()


def test_actions_are_rescaled_to_the_arm_bounds_and_episode_is_250_steps():
    env = ManipEnv("reach_site_features", seed=2)
    spec = env._env.action_spec()
    assert np.allclose(np.ones(9) * env._scale + env._offset, spec.maximum)
    assert np.allclose(-np.ones(9) * env._scale + env._offset, spec.minimum)
    env.reset()
    n, trunc, total = 0, False, 0.0
    while not trunc:
        _, r, term, trunc, _ = env.step(env.action_space.sample())
        total += r
        n += 1
        assert not term
    assert n == 250 == max_episode_steps("reach_site_features")
    assert 0.0 <= total <= 250.0
    env.close()


def test_reset_with_a_seed_repeats_the_episode():
    env = ManipEnv("reach_site_features", seed=5)
    first = env.reset()[0]
    env.reset()
    assert np.array_equal(env.reset(seed=5)[0], first)
    env.close()
