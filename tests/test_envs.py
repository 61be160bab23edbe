"""State-settable envs (the seed study's protocols): set_state gives the state's observation, and a step from a set
state is the step from reaching that state naturally; uniform samples cover the study's box."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

from sb3_offline.envs import CONTINUOUS_CARTPOLE_ID, StateSettable

CLASSIC = ["Pendulum-v1", "MountainCarContinuous-v0", CONTINUOUS_CARTPOLE_ID]


def _expected_observation(env_id: str, state: np.ndarray) -> np.ndarray:
    if env_id == "Pendulum-v1":
        return np.array([math.cos(state[0]), math.sin(state[0]), state[1]], dtype=np.float32)
    return state.astype(np.float32)


@pytest.mark.parametrize("env_id", CLASSIC)
def test_set_state_gives_the_observation_of_that_state(env_id):
    env = StateSettable(gym.make(env_id))
    env.reset(seed=0)
    for _ in range(20):
        state = env.sample_state()
        obs = env.set_state(state)
        np.testing.assert_allclose(obs, _expected_observation(env_id, state), rtol=1e-6, atol=1e-7)
        np.testing.assert_array_equal(env.get_state(), state)


@pytest.mark.parametrize("env_id", CLASSIC)
def test_a_step_from_a_set_state_is_the_step_from_reaching_it(env_id):
    natural, teleported = StateSettable(gym.make(env_id)), StateSettable(gym.make(env_id))
    natural.reset(seed=1)
    teleported.reset(seed=2)  # another start: only set_state brings it to the same state
    natural.action_space.seed(3)
    for _ in range(7):
        obs, *_ = natural.step(natural.action_space.sample())
    obs_set = teleported.set_state(natural.get_state())
    np.testing.assert_array_equal(obs_set, obs)
    for _ in range(5):
        action = natural.action_space.sample()
        a, b = natural.step(action), teleported.step(action)
        np.testing.assert_array_equal(a[0], b[0])
        assert a[1:3] == b[1:3]  # reward, terminated


def test_continuous_cartpole_pushes_as_the_discrete_one_at_full_force():
    continuous = gym.make(CONTINUOUS_CARTPOLE_ID)
    assert continuous.action_space == gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
    assert continuous.spec.max_episode_steps == 500
    discrete = gym.make("CartPole-v1")
    for push, discrete_action in ((1.0, 1), (-1.0, 0)):
        continuous.reset(seed=4)
        discrete.reset(seed=4)  # the same start
        for _ in range(5):
            a, b = continuous.step(np.array([push])), discrete.step(discrete_action)
            np.testing.assert_allclose(a[0], b[0], rtol=1e-6)
            assert a[1] == b[1] == 1.0 and a[2] == b[2]
    continuous.reset(seed=4)
    start = continuous.unwrapped.state.copy()
    half = continuous.step(np.array([0.5]))[0]
    continuous.unwrapped.state = start
    full = continuous.step(np.array([1.0]))[0]
    continuous.unwrapped.state = start
    none = continuous.step(np.array([0.0]))[0]
    np.testing.assert_allclose(half[1] - none[1], (full[1] - none[1]) / 2, rtol=1e-5)  # force proportional to action


@pytest.mark.parametrize("env_id", [*CLASSIC, "LunarLanderContinuous-v3"])
def test_uniform_samples_cover_the_box(env_id):
    if env_id.startswith("Lunar"):
        pytest.importorskip("Box2D")
    env = StateSettable(gym.make(env_id))
    env.reset(seed=5)
    samples = np.array([env.sample_state() for _ in range(5000)])
    low, high = env.state_space.low, env.state_space.high
    assert (samples >= low).all() and (samples <= high).all()
    width = high - low
    np.testing.assert_array_less(samples.min(axis=0) - low, 0.01 * width)
    np.testing.assert_array_less(high - samples.max(axis=0), 0.01 * width)
    for d in range(samples.shape[1]):  # every tenth of every coordinate holds about a tenth of the samples
        counts = np.histogram(samples[:, d], bins=10, range=(low[d], high[d]))[0]
        assert counts.min() > 400 and counts.max() < 600, (d, counts)
    env.reset(seed=5)
    again = np.array([env.sample_state() for _ in range(5000)])
    np.testing.assert_array_equal(samples, again)  # reset(seed) seeds the state space too


def test_the_study_s_boxes():
    boxes = {
        "Pendulum-v1": ([-math.pi, -8], [math.pi, 8]),
        "MountainCarContinuous-v0": ([-1.2, -0.07], [0.6, 0.07]),
        CONTINUOUS_CARTPOLE_ID: ([-4.8, -8, -0.418, -8], [4.8, 8, 0.418, 8]),
    }
    for env_id, (low, high) in boxes.items():
        space = StateSettable(gym.make(env_id)).state_space
        np.testing.assert_allclose(space.low, low)
        np.testing.assert_allclose(space.high, high)


def test_errors_name_the_problem():
    with pytest.raises(ValueError, match="Acrobot.*no state adapter.*PendulumEnv"):
        StateSettable(gym.make("Acrobot-v1"))
    env = StateSettable(gym.make("Pendulum-v1"))
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(2,\), not \(3,\)"):
        env.set_state([0.0, 0.0, 0.0])


# --- LunarLander: the whole body moves, velocities in physical units, contacts from the pose, shaping reset ---


@pytest.fixture
def lander():
    pytest.importorskip("Box2D")
    env = StateSettable(gym.make("LunarLanderContinuous-v3"))
    env.reset(seed=1)
    for _ in range(30):  # let the legs settle against their joints, as in flight
        env.step(np.zeros(2))
    return env


def test_lunar_lander_moves_the_whole_body_with_its_legs(lander):
    from gymnasium.envs.box2d import lunar_lander as ll

    u = lander.unwrapped
    before = [(u.lander.GetLocalPoint(leg.position), leg.angle - u.lander.angle) for leg in u.legs]
    state = np.array([0.4, 1.2, 0.5, -0.8, 0.7, 2.0])
    obs = lander.set_state(state)
    np.testing.assert_allclose(obs[:6], state, rtol=1e-5, atol=1e-6)
    assert obs[6:].tolist() == [0.0, 0.0]  # in the air: no leg touches
    for leg, (local, relative_angle) in zip(u.legs, before):
        np.testing.assert_allclose(tuple(u.lander.GetLocalPoint(leg.position)), tuple(local), atol=1e-5)
        assert leg.angle - u.lander.angle == pytest.approx(relative_angle, abs=1e-6)
        rigid = u.lander.GetLinearVelocityFromWorldPoint(leg.position)
        np.testing.assert_allclose(tuple(leg.linearVelocity), tuple(rigid), atol=1e-5)
        assert leg.angularVelocity == pytest.approx(u.lander.angularVelocity)
    half_w, half_h = ll.VIEWPORT_W / ll.SCALE / 2, ll.VIEWPORT_H / ll.SCALE / 2
    # velocities in physical units: the inverse of the observation's scaling
    assert u.lander.linearVelocity.x == pytest.approx(0.5 * ll.FPS / half_w)
    assert u.lander.linearVelocity.y == pytest.approx(-0.8 * ll.FPS / half_h)
    assert u.lander.angularVelocity == pytest.approx(2.0 * ll.FPS / 20.0)


def test_lunar_lander_contacts_come_from_the_pose(lander):
    assert lander.set_state([0.0, -0.02, 0.0, 0.0, 0.0, 0.0])[6:].tolist() == [1.0, 1.0]  # standing on the helipad
    assert lander.set_state([0.0, 1.0, 0.0, 0.0, 0.0, 0.0])[6:].tolist() == [0.0, 0.0]  # lifted: contacts end
    assert not lander.unwrapped.game_over


def test_lunar_lander_shaping_restarts_from_the_set_state(lander):
    from sb3_offline.envs.lunar_lander import shaping

    obs = lander.set_state([0.3, 1.0, 0.1, -0.2, 0.1, 0.0])
    assert lander.unwrapped.prev_shaping == pytest.approx(shaping(obs))
    following, reward, terminated, *_ = lander.step(np.zeros(2))  # engines off: no fuel cost, the reward is shaping
    assert not terminated and reward == pytest.approx(shaping(following) - shaping(obs), abs=1e-4)


def test_lunar_lander_step_from_a_set_state_is_the_step_from_reaching_it():
    pytest.importorskip("Box2D")
    natural = StateSettable(gym.make("LunarLanderContinuous-v3"))
    teleported = StateSettable(gym.make("LunarLanderContinuous-v3"))
    natural.reset(seed=3)
    teleported.reset(seed=3)  # the same terrain; its engines then take it elsewhere
    for _ in range(40):
        natural.step(np.zeros(2))  # engines off
        teleported.step(np.array([0.8, 0.9]))  # main and side engines on
    assert np.abs(teleported.get_state() - natural.get_state()).max() > 0.1
    obs = teleported.set_state(natural.get_state())
    np.testing.assert_allclose(obs[:6], natural.get_state(), atol=1e-6)
    for _ in range(5):
        a, b = natural.step(np.zeros(2)), teleported.step(np.zeros(2))
        np.testing.assert_allclose(a[0], b[0], atol=1e-4)
        assert a[1] == pytest.approx(b[1], abs=1e-3) and a[2] == b[2]


def test_lunar_lander_needs_a_reset_first():
    pytest.importorskip("Box2D")
    env = StateSettable(gym.make("LunarLanderContinuous-v3"))
    with pytest.raises(RuntimeError, match="reset"):
        env.set_state(np.zeros(6))
