"""ReBRAC (sb3_offline.rebrac): the buffer's next actions, the critic's and the actor's penalties by hand, the
authors' networks and initialization, the delayed actor from the first update, CORL's defaults and per-dataset
coefficients."""

from __future__ import annotations

import inspect

import numpy as np
import pytest
import torch as th

from sb3_offline import ReBRAC
from sb3_offline.common.buffers import next_actions_of
from sb3_offline.common.torch_layers import EnsembleLayerNorm
from sb3_offline.datasets import load_offline_data
from sb3_offline.hyperparams import load_hyperparams

SMALL = {"policy_kwargs": {"net_arch": [32, 32]}, "batch_size": 32}


def _flat(module) -> th.Tensor:
    return th.cat([p.detach().flatten() for p in module.parameters()])


def test_next_actions_stay_in_their_episode():
    actions = np.arange(10, dtype=np.float32).reshape(5, 2)
    out = next_actions_of(actions, np.array([2, 5]))  # episodes: rows 0-1 and 2-4
    np.testing.assert_array_equal(out[:, :2], [[2, 3], [0, 0], [6, 7], [8, 9], [0, 0]])
    np.testing.assert_array_equal(out[:, 2], [1, 0, 1, 1, 0])


def test_the_buffer_gives_each_row_its_next_action(pendulum_small):
    model = ReBRAC("MlpPolicy", None, dataset=pendulum_small.id, offline_steps=1, seed=0, **SMALL)
    data = load_offline_data(pendulum_small.id)
    batch = model.replay_buffer.sample(256)
    rows = {tuple(np.round(o, 5)): i for i, o in enumerate(data.observations)}
    for obs, next_action, has in zip(batch.observations.numpy(), batch.next_actions.numpy(), batch.has_next_action.numpy()):
        i = rows[tuple(np.round(obs, 5))]
        last = i + 1 in set(data.episode_ends)
        assert has[0] == (0.0 if last else 1.0)
        if not last:
            np.testing.assert_allclose(next_action, data.actions[i + 1], atol=1e-6)


def test_the_defaults_and_networks_are_the_authors():
    defaults = {k: p.default for k, p in inspect.signature(ReBRAC).parameters.items()}
    names = ("learning_rate", "batch_size", "tau", "gamma", "policy_noise", "noise_clip", "policy_delay", "normalize_q",
             "normalize_observations")  # fmt: skip
    assert [defaults[k] for k in names] == [1e-3, 1024, 0.005, 0.99, 0.2, 0.5, 2, True, False]
    model = ReBRAC("MlpPolicy", "Pendulum-v1")
    norms = [m for m in model.critic.q_net if isinstance(m, EnsembleLayerNorm)]
    assert len(norms) == 3 and all(m.eps == 1e-6 for m in norms)
    assert not any(isinstance(m, th.nn.LayerNorm) for m in model.actor.modules())
    actor_linears = [m for m in model.actor.mu if isinstance(m, th.nn.Linear)]
    assert [m.out_features for m in actor_linears] == [256, 256, 256, 1]
    assert all(th.all(m.bias == 0.1) for m in actor_linears[:-1])
    assert actor_linears[-1].weight.abs().max() <= 1e-3 and model.critic.q_net[-1].weight.abs().max() <= 3e-3
    assert th.equal(_flat(model.actor_target), _flat(model.actor.mu))  # targets copied after the init
    assert th.equal(_flat(model.critic_target), _flat(model.critic))


def test_the_losses_by_hand(pendulum_small):
    model = ReBRAC("MlpPolicy", None, dataset=pendulum_small.id, offline_steps=1, seed=0, actor_bc_coef=0.3,
                   critic_bc_coef=0.7, **SMALL)  # fmt: skip
    data = model.replay_buffer.sample(32)
    features = model.policy.features_extractor(data.observations)
    generator = model.replay_buffer.generator
    state = generator.get_state()
    critic = model.critic_loss(data, features)["critic_loss"]
    generator.set_state(state)
    next_actions = (
        model.actor_target(data.next_observations) + (0.2 * th.randn((32, 1), generator=generator)).clamp(-0.5, 0.5)
    ).clamp(-1, 1)
    q_next = model.critic_target.q_values_from_features(data.next_observations, next_actions)
    penalty = 0.7 * ((next_actions - data.next_actions) ** 2).sum(dim=1, keepdim=True) * data.has_next_action
    y = data.rewards + 0.99 * (1 - data.dones) * (th.minimum(q_next[0], q_next[1]) - penalty)
    q = model.critic.q_values_from_features(features, data.actions)
    assert th.allclose(critic, ((q[0] - y) ** 2).mean() + ((q[1] - y) ** 2).mean(), atol=1e-5)
    actor = model.actor_loss(data, features)
    pi = model.actor.mu(features)
    q_pi = model.critic.q_values_from_features(features, pi)
    q_min = th.minimum(q_pi[0], q_pi[1])
    by_hand = (0.3 * ((pi - data.actions) ** 2).sum(dim=1)).mean() - q_min.mean() / q_min.abs().mean()
    assert th.allclose(actor, by_hand, atol=1e-5)


def test_the_actor_steps_at_the_first_update_and_every_second(pendulum_small):
    model = ReBRAC("MlpPolicy", None, dataset=pendulum_small.id, offline_steps=3, seed=0, **SMALL)
    actor = _flat(model.actor)
    model.learn(1)
    first = _flat(model.actor)
    assert not th.equal(first, actor)
    model.learn(1, reset_num_timesteps=False)
    assert th.equal(_flat(model.actor), first)
    model.learn(1, reset_num_timesteps=False)
    assert not th.equal(_flat(model.actor), first)


def test_corl_s_coefficients_per_dataset():
    expected = {"mujoco/halfcheetah/medium-v0": (0.001, 0.01), "mujoco/hopper/medium-replay-v0": (0.05, 0.5),
                "mujoco/walker2d/expert-v0": (0.01, 0.5), "mujoco/halfcheetah/medium-expert-v0": (0.01, 0.1)}  # fmt: skip
    for key, (actor, critic) in expected.items():
        _, params, _ = load_hyperparams(ReBRAC, "rebrac", key, None)
        assert (params["actor_bc_coef"], params["critic_bc_coef"]) == (actor, critic), key
        assert params["batch_size"] == 1024 and params["normalize_observations"] is False


def test_rebrac_is_offline_only(pendulum_small):
    with pytest.raises(ValueError, match="offline only"):
        ReBRAC("MlpPolicy", "Pendulum-v1", dataset=pendulum_small.id, online_steps=5)
