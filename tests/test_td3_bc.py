"""TD3+BC (sb3_offline.td3_bc): the losses as computed by hand, the delayed actor and targets, the paper's defaults."""

from __future__ import annotations

import inspect

import torch as th

from sb3_offline import TD3BC
from sb3_offline.common.losses import q_normalized_actor_loss

SMALL = {"policy_kwargs": {"net_arch": [32, 32]}, "batch_size": 32}


def _flat(module) -> th.Tensor:
    return th.cat([p.detach().flatten() for p in module.parameters()])


def test_the_defaults_are_the_papers():
    defaults = {k: p.default for k, p in inspect.signature(TD3BC).parameters.items()}
    assert (defaults["alpha"], defaults["policy_noise"], defaults["noise_clip"], defaults["policy_delay"]) == (
        2.5,
        0.2,
        0.5,
        2,
    )
    assert (defaults["learning_rate"], defaults["batch_size"], defaults["tau"], defaults["gamma"]) == (3e-4, 256, 0.005, 0.99)
    assert defaults["normalize_observations"] == "auto"


def test_q_normalized_actor_loss_by_hand():
    g = th.Generator().manual_seed(0)
    q, pi, a = th.randn(8, 1, generator=g), th.randn(8, 3, generator=g), th.randn(8, 3, generator=g)
    lam = 2.5 / q.abs().mean()
    td3_bc = -lam * q.mean() + ((pi - a) ** 2).mean()
    assert th.allclose(q_normalized_actor_loss(q, pi, a, 2.5, 1.0), td3_bc)
    rebrac = (0.1 * ((pi - a) ** 2).sum(dim=1)).mean() - q.mean() / q.abs().mean()
    assert th.allclose(q_normalized_actor_loss(q, pi, a, 1.0, 0.1, bc_sum_dims=True), rebrac)
    halves = [q_normalized_actor_loss(q[rows], pi[rows], a[rows], 2.5, 1.0) for rows in (slice(0, 4), slice(4, 8))]
    assert th.allclose(q_normalized_actor_loss(q, pi, a, 2.5, 1.0, replicas=2), (halves[0] + halves[1]) / 2)
    pi.requires_grad_(True)  # lambda is a constant: the gradient of the Q term is -lambda dQ
    q_of_pi = (pi * 2.0).sum(dim=1, keepdim=True)
    q_normalized_actor_loss(q_of_pi, pi, a, 2.5, 0.0).backward()
    assert th.allclose(pi.grad, th.full_like(pi, -2.5 * 2.0 / q_of_pi.detach().abs().mean() / 8))


def test_the_critic_loss_by_hand(pendulum_small):
    model = TD3BC("MlpPolicy", None, dataset=pendulum_small.id, offline_steps=1, seed=0, **SMALL)
    data = model.replay_buffer.sample(32)
    state = model.replay_buffer.generator.get_state()
    features = model.policy.features_extractor(data.observations)
    got = model.critic_loss(data, features)["critic_loss"]
    model.replay_buffer.generator.set_state(state)  # the same smoothing noise
    next_features = model.policy.features_extractor(data.next_observations)
    noise = th.randn((32, 1), generator=model.replay_buffer.generator)
    next_actions = (model.actor_target(next_features) + (0.2 * noise).clamp(-0.5, 0.5)).clamp(-1, 1)
    q_next = model.critic_target.q_values_from_features(next_features, next_actions)
    y = data.rewards + 0.99 * (1 - data.dones) * th.minimum(q_next[0], q_next[1])
    q = model.critic.q_values_from_features(features, data.actions)
    by_hand = ((q[0] - y) ** 2).mean() + ((q[1] - y) ** 2).mean()
    assert th.allclose(got, by_hand, atol=1e-5)


def test_the_actor_and_the_targets_move_every_second_update(pendulum_small):
    model = TD3BC("MlpPolicy", None, dataset=pendulum_small.id, offline_steps=4, seed=0, **SMALL)
    actor, actor_target, critic, critic_target = (
        _flat(m) for m in (model.actor, model.actor_target, model.critic, model.critic_target)
    )
    model.learn(1)
    assert th.equal(_flat(model.actor), actor) and th.equal(_flat(model.actor_target), actor_target)
    assert th.equal(_flat(model.critic_target), critic_target) and not th.equal(_flat(model.critic), critic)
    model.learn(1, reset_num_timesteps=False)
    assert not th.equal(_flat(model.actor), actor) and not th.equal(_flat(model.actor_target), actor_target)
    assert not th.equal(_flat(model.critic_target), critic_target)
    assert model.critic_updates == 2


def test_a_loaded_model_keeps_the_delay_s_count(pendulum_small, tmp_path):
    model = TD3BC("MlpPolicy", None, dataset=pendulum_small.id, offline_steps=3, seed=0, **SMALL).learn()
    model.save(tmp_path / "m.zip")
    loaded = TD3BC.load(tmp_path / "m.zip", dataset=pendulum_small.id)
    assert loaded.critic_updates == 3
    actor = _flat(loaded.actor)
    loaded.offline_steps = 4
    loaded.learn(1, reset_num_timesteps=False)
    assert not th.equal(_flat(loaded.actor), actor)  # the 4th update is an actor update
