"""The seed study's off-policy protocol from uniform samples: every stored transition is (s, a, r, s', terminated)
with s and a uniform, for SB3's own algorithms and ours, with one gradient step per sample."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3 import DDPG, SAC, TD3

from sb3_offline import AFU, IQL
from sb3_offline.common.buffers import OfflineReplayBuffer
from sb3_offline.envs import CONTINUOUS_CARTPOLE_ID, StateSettable
from sb3_offline.experiments import UniformTransitions, feed_uniform_transitions

ALGOS = [
    (SAC, {}),
    (TD3, {}),
    (DDPG, {}),
    (AFU, {"offline_steps": 0}),
    (IQL, {"offline_steps": 0}),
]


@pytest.fixture(autouse=True)
def one_thread():
    th.set_num_threads(1)


def _model(cls, kwargs, env_id, seed=0):
    env = UniformTransitions(gym.make(env_id))
    model = cls("MlpPolicy", env, learning_starts=0, batch_size=32, seed=seed, policy_kwargs={"net_arch": [16]}, **kwargs)
    return feed_uniform_transitions(model)


def _stored(model):
    """(observations, actions in [-1, 1], rewards, next observations, terminated) of every stored row."""
    rb = model.replay_buffer
    if isinstance(rb, OfflineReplayBuffer):
        cols = {k: v.cpu().numpy() for k, v in rb.fields(rb.online[: rb.n_online]).items()}
        return cols["observations"], cols["actions"], cols["rewards"], cols["next_observations"], cols["terminations"]
    n = rb.size()
    terminated = rb.dones[:n, 0] * (1 - rb.timeouts[:n, 0])
    return rb.observations[:n, 0], rb.actions[:n, 0], rb.rewards[:n, 0], rb.next_observations[:n, 0], terminated


@pytest.mark.parametrize("cls,kwargs", ALGOS, ids=[c.__name__ for c, _ in ALGOS])
def test_every_stored_transition_is_a_uniform_one_and_each_sample_gets_a_gradient_step(cls, kwargs):
    model = _model(cls, kwargs, "MountainCarContinuous-v0")
    model.learn(200)
    obs, actions, rewards, next_obs, terminated = _stored(model)
    assert len(obs) == 200
    assert model._n_updates == 200  # one gradient step per sample
    # Replay each row: the env set to s, stepped with a, gives the stored r and s'.
    check = StateSettable(gym.make("MountainCarContinuous-v0"))
    check.reset(seed=0)
    low, high = check.action_space.low, check.action_space.high
    for k in range(0, 200, 17):
        check.set_state(obs[k].astype(np.float64))
        replay, reward, done, *_ = check.step(low + (actions[k] + 1.0) * 0.5 * (high - low))
        np.testing.assert_allclose(next_obs[k], replay, rtol=1e-5, atol=1e-6)
        assert rewards[k] == pytest.approx(reward, rel=1e-5, abs=1e-6) and bool(terminated[k]) == done


def test_states_and_actions_cover_their_boxes():
    model = _model(SAC, {}, "MountainCarContinuous-v0")
    model.learning_starts = 10**9  # this check is about the data: no training needed
    model.learn(3000)
    obs, actions, *_ = _stored(model)
    box = StateSettable(gym.make("MountainCarContinuous-v0")).state_space
    for values, low, high in ((obs[:, 0], box.low[0], box.high[0]), (obs[:, 1], box.low[1], box.high[1]),
                              (actions[:, 0], -1.0, 1.0)):  # fmt: skip
        counts = np.histogram(values, bins=10, range=(low, high))[0]
        assert counts.sum() == 3000 and counts.min() > 230 and counts.max() < 370, counts


def test_pendulum_stores_the_observation_of_the_sampled_state():
    model = _model(SAC, {}, "Pendulum-v1")
    model.learn(100)
    obs, *_ = _stored(model)
    np.testing.assert_allclose(obs[:, 0] ** 2 + obs[:, 1] ** 2, 1.0, rtol=1e-5)  # (cos, sin, theta_dot)
    assert np.abs(obs[:, 2]).max() > 6.0  # theta_dot spans the box [-8, 8], not just where episodes go


def test_terminations_stay_terminations_and_one_step_episodes_bootstrap():
    model = _model(SAC, {}, CONTINUOUS_CARTPOLE_ID)
    model.learning_starts = 10**9
    model.learn(500)
    _, _, _, next_obs, terminated = _stored(model)
    outside = (np.abs(next_obs[:, 0]) > 2.4) | (np.abs(next_obs[:, 2]) > 12 * 2 * np.pi / 360)  # CartPole's thresholds
    assert 0.3 < outside.mean() < 0.95
    np.testing.assert_array_equal(terminated.astype(bool), outside)  # the rest: truncated one-step episodes, bootstrapped


def test_the_same_seed_gives_the_same_transitions():
    first, second = _model(SAC, {}, "Pendulum-v1", seed=4), _model(SAC, {}, "Pendulum-v1", seed=4)
    first.learn(50)
    second.learn(50)
    for a, b in zip(_stored(first), _stored(second)):
        np.testing.assert_array_equal(a, b)


def test_lunar_lander_keeps_its_terrain_across_one_step_episodes():
    pytest.importorskip("Box2D")
    model = _model(SAC, {}, "LunarLanderContinuous-v3")
    model.learn(5)
    moon = model.env.envs[0].unwrapped.moon
    model.learn(60, reset_num_timesteps=False)
    assert model.env.envs[0].unwrapped.moon is moon  # reset once: SB3's reset after each transition is free
    obs, *_ = _stored(model)
    assert len(obs) == 65 and np.abs(obs[:, :6]).max() > 2.0  # states from the whole box, not one trajectory


def test_the_uniform_protocol_refuses_discrete_actions_and_names_the_continuous_cartpole():
    with pytest.raises(ValueError, match=r"CartPole-v1 has Discrete\(2\) actions.*continuous") as info:
        UniformTransitions(gym.make("CartPole-v1"))
    assert CONTINUOUS_CARTPOLE_ID in str(info.value)
    # An env without a state adapter: the settable CartPole named is the continuous one.
    with pytest.raises(ValueError, match="ToyEnv has no state adapter") as info:
        UniformTransitions(gym.make("ToyWalk-v0"))
    assert CONTINUOUS_CARTPOLE_ID in str(info.value) and "CartPole-v1" not in str(info.value)
