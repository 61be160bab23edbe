"""AWAC (sb3_offline.awac): the losses as computed by hand, the actor's step on the updated critics, CORL's defaults,
and offline then online on one buffer."""

from __future__ import annotations

import inspect
import math

import torch as th

from sb3_offline import AWAC
from sb3_offline.common.losses import gaussian_log_prob

SMALL = {"policy_kwargs": {"net_arch": [32, 32]}, "batch_size": 32}


def test_the_defaults_are_corls():
    defaults = {k: p.default for k, p in inspect.signature(AWAC).parameters.items()}
    names = ("awac_lambda", "max_weight", "learning_rate", "batch_size", "tau", "gamma")
    assert [defaults[k] for k in names] == [1.0, 100.0, 3e-4, 256, 0.005, 0.99]
    model = AWAC("MlpPolicy", "Pendulum-v1")
    assert [m.out_features for m in model.actor.mu if isinstance(m, th.nn.Linear)] == [256, 256, 256, 1]
    assert th.equal(model.actor.log_std.detach(), th.zeros(1))


def test_gaussian_log_prob_by_hand():
    a, mean, log_std = th.tensor([[0.3, -0.2]]), th.tensor([[0.1, 0.0]]), th.tensor([-1.0, 0.5])
    std = log_std.exp()
    by_hand = sum(
        -0.5 * ((a[0, i] - mean[0, i]) / std[i]) ** 2 - math.log(std[i]) - 0.5 * math.log(2 * math.pi) for i in (0, 1)
    )
    assert th.allclose(gaussian_log_prob(a, mean, log_std), th.tensor([[by_hand]]), atol=1e-6)


def test_the_losses_by_hand(pendulum_small):
    model = AWAC("MlpPolicy", None, dataset=pendulum_small.id, offline_steps=1, seed=0, awac_lambda=0.5, **SMALL)
    data = model.replay_buffer.sample(32)
    features = model.policy.features_extractor(data.observations)
    generator = model.replay_buffer.generator
    state = generator.get_state()
    critic = model.critic_loss(data, features)["critic_loss"]
    actor = model.actor_loss(data, features)["actor_loss"]
    generator.set_state(state)  # the same samples, by hand
    std = model.actor.clamped_log_std().exp()
    next_features = model.policy.features_extractor(data.next_observations)
    next_actions = (model.actor.mu(next_features) + std * th.randn((32, 1), generator=generator)).clamp(-1, 1)
    q_next = model.critic_target.q_values_from_features(next_features, next_actions)
    y = data.rewards + 0.99 * (1 - data.dones) * th.minimum(q_next[0], q_next[1])
    q = model.critic.q_values_from_features(features, data.actions)
    assert th.allclose(critic, ((q[0] - y) ** 2).mean() + ((q[1] - y) ** 2).mean(), atol=1e-5)
    actions_pi = (model.actor.mu(features) + std * th.randn((32, 1), generator=generator)).clamp(-1, 1)
    q_pi = model.critic.q_values_from_features(features, actions_pi)
    advantage = th.minimum(q[0], q[1]) - th.minimum(q_pi[0], q_pi[1])
    weights = th.exp(advantage / 0.5).clamp(max=100.0)
    mean, log_std = model.actor.mu(features), model.actor.clamped_log_std()
    log_prob = (-0.5 * ((data.actions - mean) / log_std.exp()) ** 2 - log_std - 0.5 * math.log(2 * math.pi)).sum(
        -1, keepdim=True
    )
    assert th.allclose(actor, -(weights.detach() * log_prob).mean(), atol=1e-5)


def test_the_weights_are_clipped_and_need_a_positive_lambda(pendulum_small):
    model = AWAC("MlpPolicy", None, dataset=pendulum_small.id, offline_steps=1, seed=0, awac_lambda=1e-6, **SMALL)
    data = model.replay_buffer.sample(32)
    weights = model.actor_loss(data, model.policy.features_extractor(data.observations))["weight"]
    assert float(weights) <= 100.0
    for bad in ({"awac_lambda": 0.0}, {"max_weight": -1.0}):
        try:
            AWAC("MlpPolicy", "Pendulum-v1", **bad)
        except ValueError as e:
            assert next(iter(bad)) in str(e)
        else:
            raise AssertionError(f"{bad} was accepted")


def test_offline_then_online_appends_to_the_one_buffer(pendulum_small):
    model = AWAC("MlpPolicy", "Pendulum-v1", dataset=pendulum_small.id, offline_steps=20, online_steps=30, seed=0, **SMALL)
    model.learn()
    assert model.num_timesteps == 50 and model.replay_buffer.n_online == 30
    assert model.mixing_ratio is None  # sampled uniformly over the dataset's rows and the online ones, as CORL
