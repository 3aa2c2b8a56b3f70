"""d2rl.envs: seeding, action rescaling, DMC flattening, action repeat, time limits, pixels, errors.

Fast on purpose (no torch): Pendulum for Gymnasium, short DMC episodes, few pixel renders.
"""

from __future__ import annotations

import os

import numpy as np
import pytest

from d2rl import envs
from d2rl.config import ConfigError
from d2rl.envs import NotBuildable, check_spec, describe, make


def rollout(env, actions, seed=None):
    obs, _ = env.reset(seed=seed)
    out, rewards = [obs], []
    for a in actions:
        obs, r, term, trunc, _ = env.step(a)
        out.append(obs)
        rewards.append(r)
        if term or trunc:
            break
    return np.stack(out), np.array(rewards)


def fixed_actions(env, n, seed=123):
    return np.random.default_rng(seed).uniform(-1, 1, (n, *env.action_space.shape)).astype(np.float32)


def test_mujoco_gl_is_set():
    assert os.environ.get("MUJOCO_GL")  # setdefault: egl unless the user chose one


# ---- seeding ----------------------------------------------------------------------------------
@pytest.mark.parametrize("spec", ["gym:Pendulum-v1", "gym:HalfCheetah-v5", "dmc:cheetah-run"])
def test_same_seed_same_trajectory_different_seed_differs(spec):
    a, b, c = make(spec, 7), make(spec, 7), make(spec, 8)
    acts = fixed_actions(a, 30)
    oa, ra = rollout(a, acts)
    ob, rb = rollout(b, acts)
    oc, _ = rollout(c, acts)
    assert oa.dtype == np.float32 and oa.ndim == 2
    np.testing.assert_array_equal(oa, ob)
    np.testing.assert_array_equal(ra, rb)
    assert not np.array_equal(oa[0], oc[0])
    np.testing.assert_array_equal(a.action_space.sample(), b.action_space.sample())


@pytest.mark.parametrize("spec", ["gym:Pendulum-v1", "dmc:reacher-easy"])
def test_later_resets_continue_the_stream(spec):
    a, b = make(spec, 3), make(spec, 3)
    first_a, first_b = a.reset()[0], b.reset()[0]
    second_a, second_b = a.reset()[0], b.reset()[0]
    np.testing.assert_array_equal(first_a, first_b)
    np.testing.assert_array_equal(second_a, second_b)
    assert not np.array_equal(first_a, second_a)
    # an explicit reset seed restarts the stream: same start as a fresh env of that seed
    np.testing.assert_array_equal(a.reset(seed=3)[0], first_a)


# ---- actions ----------------------------------------------------------------------------------
def test_gym_actions_rescaled_from_unit_box():
    env = make("gym:Pendulum-v1", 0)  # native bounds [-2, 2]
    assert env.action_space.low.tolist() == [-1.0] and env.action_space.high.tolist() == [1.0]
    env.reset()
    for a, torque in [(1.0, 2.0), (-1.0, -2.0), (0.25, 0.5), (5.0, 2.0)]:
        env.step(np.array([a], np.float32))
        assert env.unwrapped.last_u == pytest.approx(torque)


def test_dmc_actions_rescaled_to_spec_bounds():
    env = make("dmc:quadruped-walk", 0)  # bounds differ per actuator: [-1, 1], [-1, 1.1], [-0.8, 0.8]
    spec = env._env.action_spec()
    ctrl = env._physics.data.ctrl
    env.reset()
    for a, want in [(1.0, spec.maximum), (-1.0, spec.minimum), (0.0, (spec.maximum + spec.minimum) / 2)]:
        env.step(np.full(12, a, np.float32))
        np.testing.assert_allclose(ctrl, want, atol=1e-6)
    env.step(np.full(12, 3.0, np.float32))  # outside [-1, 1]: clipped
    np.testing.assert_allclose(ctrl, spec.maximum, atol=1e-6)


def test_discrete_gym_env_rejected():
    with pytest.raises(ConfigError, match="continuous"):
        make("gym:CartPole-v1", 0)


# ---- DMC states ---------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "spec, obs_dim, act_dim",
    [("dmc:cheetah-run", 17, 6), ("dmc:walker-walk", 24, 6), ("dmc:ball_in_cup-catch", 8, 2)],
)
def test_dmc_dims(spec, obs_dim, act_dim):
    env = make(spec, 0)
    obs, _ = env.reset()
    assert obs.shape == env.observation_space.shape == (obs_dim,)
    assert obs.dtype == np.float32
    assert env.action_space.shape == (act_dim,)


def test_dmc_flatten_in_sorted_key_order():
    from dm_control import suite

    env = make("dmc:walker-walk", 5)
    raw = suite.load("walker", "walk", task_kwargs={"random": 5})
    obs, _ = env.reset()
    ts = raw.reset()
    assert list(ts.observation) == ["orientations", "height", "velocity"]  # dm_control's own order
    want = np.concatenate([np.ravel(ts.observation[k]) for k in ("height", "orientations", "velocity")])
    np.testing.assert_array_equal(obs, want.astype(np.float32))


def test_dmc_time_limit_truncates():
    env = make("dmc:cheetah-run", 0)
    env.reset()
    a = np.zeros(6, np.float32)
    for t in range(1, 1001):
        _, _, term, trunc, _ = env.step(a)
        assert not term
        assert trunc == (t == 1000)
    assert describe("dmc:cheetah-run")["env_max_episode_steps"] == 1000


def test_gym_time_limit_truncates():
    env = make("gym:Pendulum-v1", 0)
    _, rew = rollout(env, np.zeros((500, 1), np.float32))
    assert len(rew) == 200


@pytest.mark.parametrize("repeat", [4, 3])
def test_dmc_action_repeat_sums_rewards(repeat):
    from dm_control import suite

    env = make("dmc:cartpole-swingup", 2, action_repeat=repeat)
    raw = suite.load("cartpole", "swingup", task_kwargs={"random": 2})
    acts = fixed_actions(env, 2000)
    _, rewards = rollout(env, acts)
    assert len(rewards) == -(-1000 // repeat) == env.max_episode_steps
    raw.reset()
    raw_rewards = [raw.step(acts[i // repeat]).reward for i in range(1000)]
    want = [sum(raw_rewards[i : i + repeat]) for i in range(0, 1000, repeat)]
    np.testing.assert_allclose(rewards, want, rtol=1e-10)
    assert describe("dmc:cartpole-swingup", action_repeat=repeat)["env_action_repeat"] == repeat


def test_gym_action_repeat():
    env = make("gym:Pendulum-v1", 0, action_repeat=2)
    _, rewards = rollout(env, np.zeros((500, 1), np.float32))
    assert len(rewards) == 100
    assert describe("gym:Pendulum-v1", action_repeat=2)["env_max_episode_steps"] == 100


@pytest.mark.parametrize("spec,limit", [("gym:Pendulum-v1", 200), ("dmc:cartpole-swingup", 1000)])
def test_step_reports_the_environment_steps_it_took(spec, limit):
    """Repeat 3 does not divide the time limit: the episode's last decision takes fewer steps, and says so."""
    env = make(spec, 0, action_repeat=3)
    env.reset()
    taken, done = [], False
    while not done:
        _, _, term, trunc, info = env.step(np.zeros(env.action_space.shape, np.float32))
        taken.append(info["env_steps"])
        done = term or trunc
    assert sum(taken) == limit and taken[-1] == limit % 3 and set(taken[:-1]) == {3}


# ---- pixels -------------------------------------------------------------------------------------
def test_pixels_shape_dtype_and_default_repeat():
    env = make("dmc:cartpole-swingup", 0, obs="pixels")
    obs, _ = env.reset()
    assert obs.shape == env.observation_space.shape == (9, 100, 100)
    assert obs.dtype == np.uint8
    np.testing.assert_array_equal(obs[:3], obs[6:])  # reset fills the stack with the first frame
    obs1, *_ = env.step(np.ones(1, np.float32))
    obs2, *_ = env.step(np.ones(1, np.float32))
    assert not np.array_equal(obs1[-3:], obs[-3:])
    np.testing.assert_array_equal(obs2[3:6], obs1[-3:])  # frames shift towards the front, newest last
    np.testing.assert_array_equal(obs2[:3], obs1[3:6])
    np.testing.assert_array_equal(obs, make("dmc:cartpole-swingup", 0, obs="pixels").reset()[0])
    d = describe("dmc:cartpole-swingup", obs="pixels")
    assert d["env_action_repeat"] == 8 and d["env_max_episode_steps"] == 125
    assert d["env_camera"] == 0 and d["env_render_quality"] == "fast" and d["env_obs"] == "pixels"


@pytest.mark.parametrize(
    "spec, repeat, camera",
    [
        ("dmc:finger-spin", 2, 0),
        ("dmc:walker-walk", 2, 0),
        ("dmc:cheetah-run", 4, 0),
        ("dmc:quadruped-walk", 4, 2),
    ],
)
def test_pixel_defaults_per_task(spec, repeat, camera):
    d = describe(spec, obs="pixels")
    assert (d["env_action_repeat"], d["env_camera"]) == (repeat, camera)
    assert describe(spec)["env_action_repeat"] == 1  # states: no repeat by default


def test_render_quality_fast_and_paper():
    frames = {}
    for q in ("fast", "paper"):
        env = make("dmc:cheetah-run", 0, obs="pixels", render_quality=q, frame_stack=2, image_size=64)
        obs, _ = env.reset()
        assert obs.shape == (6, 64, 64) and obs.dtype == np.uint8
        env.step(np.zeros(6, np.float32))
        frames[q] = obs[-3:]
        assert describe("dmc:cheetah-run", obs="pixels", render_quality=q)["env_render_quality"] == q
        assert env.unwrapped.render().shape == (64, 64, 3)
    assert frames["fast"].mean() > 10 and frames["paper"].mean() > 10  # not blank
    assert not np.array_equal(frames["fast"], frames["paper"])  # shadows / multisampling differ
    with pytest.raises(ConfigError, match="render_quality"):
        make("dmc:cheetah-run", 0, obs="pixels", render_quality="ultra")


# ---- errors -------------------------------------------------------------------------------------
def test_missing_family():
    with pytest.raises(ConfigError) as e:
        check_spec("HalfCheetah-v5")
    msg = str(e.value)
    assert "HalfCheetah-v5" in msg and "gym, dmc" in msg and "fetch" in msg and "gym:HalfCheetah-v5" in msg


def test_unknown_family():
    with pytest.raises(ConfigError) as e:
        check_spec("atari:Pong-v5")
    assert not isinstance(e.value, NotBuildable)
    msg = str(e.value)
    assert "'atari'" in msg and "gym, dmc" in msg and "robosuite" in msg


def test_unknown_gym_id():
    with pytest.raises(ConfigError, match="'HalfCheetah-v99' is not registered"):
        check_spec("gym:HalfCheetah-v99")


@pytest.mark.parametrize("bad", ["cheetah-walk", "cheetah", "cheetah_run"])
def test_unknown_dmc_task(bad):
    with pytest.raises(ConfigError) as e:
        check_spec(f"dmc:{bad}")
    msg = str(e.value)
    assert repr(bad) in msg and "cheetah-run" in msg and "walker-walk" in msg


def test_pixels_on_gym_rejected():
    with pytest.raises(ConfigError, match="not supported"):
        check_spec("gym:HalfCheetah-v5", obs="pixels")


def test_unknown_obs_kind():
    with pytest.raises(ConfigError, match="'rgb'.*states, pixels"):
        check_spec("dmc:cheetah-run", obs="rgb")


@pytest.mark.parametrize("family", envs.PLANNED_FAMILIES)
def test_planned_families_not_buildable(family):
    with pytest.raises(NotBuildable) as e:
        make(f"{family}:FetchReach-v4", 0)
    assert isinstance(e.value, ConfigError)
    assert str(e.value) == f"environment family '{family}' is declared but not implemented yet"


def test_families_and_describe_gym():
    assert envs.FAMILIES == ("gym", "dmc", "rwrl", "fetch", "manip", "antmaze", "pointmaze")
    assert set(envs.PLANNED_FAMILIES) == {"robosuite"} and envs.GOAL_FAMILIES == ("fetch",)
    d = describe("gym:HalfCheetah-v5")
    assert d["env_family"] == "gym" and d["env_id"] == "HalfCheetah-v5" and d["env_version"] == "v5"
    assert d["env_action_repeat"] == 1 and d["env_max_episode_steps"] == 1000 and d["env_obs"] == "states"
    assert "env_camera" not in d
    assert all(isinstance(v, (str, int)) for v in d.values())
    assert describe("dmc:reacher-easy")["env_version"].count(".") == 2  # dm_control's version
