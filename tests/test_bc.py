"""BC (sb3_offline.bc): its loss as computed by hand, CORL's top-fraction filter, Box and Discrete actions, offline
only. The shared tests (save/load, determinism, callbacks, the checks, the CLI, the Zoo) run it from its declaration."""

from __future__ import annotations

import numpy as np
import pytest
import torch as th
import torch.nn.functional as F

from sb3_offline import BC
from sb3_offline.bc import top_episodes
from sb3_offline.datasets import collect_dataset, load_offline_data

SMALL = {"policy_kwargs": {"net_arch": [32, 32]}, "batch_size": 64}


@pytest.fixture(scope="module")
def reach_expert(minari_root):
    """ToyReach driven at full speed to its goal: a = g."""
    return collect_dataset("tests/toyreach/goal-v0", "ToyReach-v0", lambda obs: np.array([obs[1]], np.float32),
                           n_steps=1500, seed=0)  # fmt: skip


@pytest.fixture(scope="module")
def reach_discrete_expert(minari_root):
    return collect_dataset("tests/toyreachdiscrete/goal-v0", "ToyReachDiscrete-v0", lambda obs: int(obs[1] > 0) * 2,
                           n_steps=1500, seed=0)  # fmt: skip


def test_the_box_loss_is_the_mean_squared_error_to_the_dataset_actions(pendulum_small):
    model = BC("MlpPolicy", None, dataset=pendulum_small.id, offline_steps=1, seed=0, **SMALL)
    data = model.replay_buffer.sample(64)
    features = (data.observations - model.policy.features_extractor.obs_mean) / model.policy.features_extractor.obs_std
    by_hand = ((th.tanh(model.policy.actor.mu[:-1](features)) - data.actions) ** 2).mean()
    assert th.allclose(model.losses(data)["actor_loss"], by_hand, atol=1e-6)


def test_the_discrete_loss_is_the_cross_entropy_and_it_acts_by_the_argmax(cartpole_random):
    model = BC("MlpPolicy", None, dataset=cartpole_random.id, offline_steps=1, seed=0, **SMALL)
    data = model.replay_buffer.sample(64)
    logits = model.policy.actor.logits(model.policy.features_extractor(data.observations))
    by_hand = -F.log_softmax(logits, dim=1).gather(1, data.actions.long()).mean()
    assert th.allclose(model.losses(data)["actor_loss"], by_hand, atol=1e-6)
    obs = data.observations[:8].cpu().numpy()
    actions, _ = model.predict(obs, deterministic=True)
    assert actions.tolist() == logits[:8].argmax(dim=1).tolist()


@pytest.mark.parametrize("fixture", ["reach_expert", "reach_discrete_expert"])
def test_bc_imitates_the_behaviour(fixture, request):
    dataset = request.getfixturevalue(fixture)
    model = BC("MlpPolicy", None, dataset=dataset.id, offline_steps=600, seed=0, learning_rate=3e-3, **SMALL).learn()
    data = load_offline_data(dataset.id)
    predicted, _ = model.predict(data.observations[:200], deterministic=True)
    expected = data.actions[:200]
    if predicted.ndim == 1:  # Discrete: the dataset's indices
        assert (predicted == expected.reshape(-1)).mean() > 0.95
    else:
        assert np.abs(predicted.reshape(-1) - expected.reshape(-1)).mean() < 0.1


def test_top_episodes_keeps_the_best_by_return(toy_dataset):
    data = load_offline_data(toy_dataset.id)
    returns = data.episode_returns()
    kept = top_episodes(data, 0.3)
    n = max(1, int(0.3 * data.n_episodes))
    assert kept.n_episodes == n
    np.testing.assert_allclose(np.sort(kept.episode_returns())[::-1], np.sort(returns)[::-1][:n])
    assert top_episodes(data, 1.0) is data
    # With a discount, the ranking is by sum_t gamma^t r_t of each episode
    gamma = 0.5
    discounted = [
        sum(gamma**t * r for t, r in enumerate(data.rewards[s:e])) for s, e in zip(data.episode_starts, data.episode_ends)
    ]
    best = int(np.argmax(discounted))
    first = top_episodes(data, 1e-9, gamma)
    assert first.n_episodes == 1 and np.allclose(
        first.rewards, data.rewards[data.episode_starts[best] : data.episode_ends[best]]
    )


def test_top_fraction_reaches_the_buffer_and_the_statistics(toy_dataset):
    data = load_offline_data(toy_dataset.id)
    model = BC("MlpPolicy", None, dataset=toy_dataset.id, offline_steps=1, top_fraction=0.25, batch_size=8)
    kept = top_episodes(data, 0.25)
    assert model.replay_buffer.size() == len(kept)
    mean, _ = kept.observation_stats()
    np.testing.assert_allclose(model.policy.features_extractor.obs_mean.numpy(), mean, rtol=1e-5, atol=1e-6)


def test_bc_is_offline_only_and_checks_its_arguments(pendulum_small):
    with pytest.raises(ValueError, match="BC learns from a dataset only"):
        BC("MlpPolicy", "Pendulum-v1", dataset=pendulum_small.id, online_steps=10)
    for value in (0.0, 1.5):
        with pytest.raises(ValueError, match="top_fraction must be in"):
            BC("MlpPolicy", None, dataset=pendulum_small.id, top_fraction=value)
    with pytest.raises(NotImplementedError, match="no Q function"):
        BC("MlpPolicy", None, dataset=pendulum_small.id).policy.q_estimate(th.zeros(1, 3), th.zeros(1, 1))
