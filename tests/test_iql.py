import math

import gymnasium as gym
import numpy as np
import pytest
import torch as th
import torch.nn.functional as F
from stable_baselines3.common.logger import configure

from sb3_offline import IQL


def _model(dataset_id, **kwargs):
    model = IQL("MlpPolicy", None, dataset=dataset_id, offline_steps=100, seed=0, **kwargs)
    model.set_logger(configure(None, []))
    return model


@pytest.mark.parametrize("nonpositive", [False, True])
def test_losses_match_formulas(pendulum_small, nonpositive):
    model = _model(pendulum_small.id, expectile=0.8, beta=2.0, nonpositive_advantage=nonpositive)
    model.learn(20)  # move away from the initial weights
    batch = model.replay_buffer.sample(64)
    losses = model.losses(batch)
    p = model.policy
    with th.no_grad():
        q_target_min = th.min(*p.critic_target(batch.observations, batch.actions))
        next_v = p.value(batch.next_observations)
    v = p.value(batch.observations)
    u = q_target_min - v
    v_loss = th.mean(th.where(u < 0, 0.2, 0.8) * u**2)
    y = batch.rewards + model.gamma * (1 - batch.dones) * next_v
    q_loss = sum(F.mse_loss(q, y) for q in p.critic(batch.observations, batch.actions)) / 2
    adv = (u.clamp(max=0) if nonpositive else u).detach()
    weights = th.clamp(th.exp(2.0 * adv), max=100.0)
    features = p.features_extractor(batch.observations)
    std = p.actor.log_std.clamp(-20, 2).exp()
    log_prob = th.distributions.Normal(p.actor.mu(features), std).log_prob(batch.actions).sum(-1, keepdim=True)
    actor_loss = -(weights * log_prob).mean()
    th.testing.assert_close(losses["value_loss"], v_loss)
    th.testing.assert_close(losses["critic_loss"], q_loss)
    th.testing.assert_close(losses["actor_loss"], actor_loss)


def test_deterministic_actor_loss(pendulum_small):
    model = _model(pendulum_small.id, policy_kwargs={"deterministic_actor": True})
    batch = model.replay_buffer.sample(32)
    losses = model.losses(batch)
    p = model.policy
    with th.no_grad():
        adv = th.min(*p.critic_target(batch.observations, batch.actions)) - p.value(batch.observations)
    mean = p.actor(batch.observations, deterministic=True)
    expected = (th.exp(3.0 * adv).clamp(max=100) * ((mean - batch.actions) ** 2).sum(-1, keepdim=True)).mean()
    th.testing.assert_close(losses["actor_loss"], expected)
    assert p.actor.log_std is None
    action, _ = model.predict(np.zeros(3, np.float32), deterministic=False)
    action2, _ = model.predict(np.zeros(3, np.float32), deterministic=False)
    np.testing.assert_array_equal(action, action2)


def test_one_update_moves_only_what_each_loss_owns(pendulum_small):
    """The summed backward equals separate updates: each loss reaches only its own network."""
    model = _model(pendulum_small.id)
    batch = model.replay_buffer.sample(32)
    p = model.policy
    for name, owned in (("value_loss", p.value_net), ("critic_loss", p.critic.q_net), ("actor_loss", p.actor)):
        p.optimizer.zero_grad(set_to_none=True)
        model.losses(batch)[name].backward()
        touched = {id(q) for q in p.parameters() if q.grad is not None and q.grad.abs().sum() > 0}
        assert touched and touched <= {id(q) for q in owned.parameters()}, name


def test_cosine_actor_schedule_goes_on_through_the_switch_as_corl_s(pendulum_small):
    """CORL's CosineAnnealingLR(T_max=offline steps), stepped at every update of both phases: near 0 at the switch,
    then rising back along the cosine online (no jump to the full rate on fresh online data)."""
    model = IQL("MlpPolicy", gym.make("Pendulum-v1"), dataset=pendulum_small.id, offline_steps=40, online_steps=40,
                seed=0, actor_learning_rate=1e-3, batch_size=16, policy_kwargs={"net_arch": [16]})  # fmt: skip
    model.set_logger(configure(None, []))
    for step in (0, 10, 39, 40, 41, 60, 79):
        model.num_timesteps = step
        assert model.actor_lr() == pytest.approx(1e-3 * 0.5 * (1 + math.cos(math.pi * step / 40)))
    model.num_timesteps = 0
    rates = []
    model.learn(callback=lambda _locals, _globals: rates.append(model.policy.optimizer.param_groups[1]["lr"]) or True)
    online = rates[40:]
    assert online[0] < 0.01 * 1e-3 and online[-1] > 0.9e-3  # small at first, then growing
    assert all(later >= earlier - 1e-15 for earlier, later in zip(online, online[1:]))


def test_deterministic_actor_explores_with_corl_s_clipped_noise(pendulum_small):
    from sb3_offline.iql.iql import ClippedNormalActionNoise

    model = IQL("MlpPolicy", gym.make("Pendulum-v1"), dataset=pendulum_small.id, offline_steps=5, online_steps=5,
                policy_kwargs={"deterministic_actor": True}, seed=0)  # fmt: skip
    noise = model.action_noise
    assert isinstance(noise, ClippedNormalActionNoise) and (noise.sigma, noise.clip) == (0.03, 0.5)
    draws = np.stack([noise() for _ in range(4000)])
    assert draws.std() == pytest.approx(0.03, rel=0.05) and abs(draws).max() <= 0.5
    wide = ClippedNormalActionNoise(1, sigma=1.0, clip=0.5)
    assert abs(np.stack([wide() for _ in range(200)])).max() == pytest.approx(0.5)
    assert IQL("MlpPolicy", None, dataset=pendulum_small.id).action_noise is None  # a Gaussian actor samples itself
    assert IQL("MlpPolicy", None, dataset=pendulum_small.id, exploration_noise=0.0,
               policy_kwargs={"deterministic_actor": True}).action_noise is None  # fmt: skip


def test_online_actor_learning_rate_replaces_the_schedule_online(pendulum_small):
    env = gym.make("Pendulum-v1")
    model = IQL(
        "MlpPolicy",
        env,
        dataset=pendulum_small.id,
        offline_steps=40,
        online_steps=20,
        seed=0,
        actor_learning_rate=1e-3,
        online_actor_learning_rate=2e-4,
    )
    model.set_logger(configure(None, []))
    for step in (0, 10, 20, 39):
        model.num_timesteps = step
        assert model.actor_lr() == pytest.approx(1e-3 * 0.5 * (1 + math.cos(math.pi * step / 40)))
    model.num_timesteps = 0
    model.learn()
    assert model.num_timesteps == 60
    critic_group, actor_group = model.policy.optimizer.param_groups
    assert actor_group["lr"] == pytest.approx(2e-4) and critic_group["lr"] == pytest.approx(3e-4)
    model.num_timesteps = 500
    assert model.actor_lr() == pytest.approx(2e-4)  # no restart, however long the online phase runs


def test_observation_normalization_is_in_the_policy(pendulum_small, tmp_path):
    model = _model(pendulum_small.id)
    stats = model.policy.features_extractor
    obs = model.replay_buffer.offline[:, :3]
    th.testing.assert_close(stats.obs_mean, obs.mean(0), rtol=1e-4, atol=1e-4)
    assert model.policy.critic.features_extractor is stats and model.policy.actor.features_extractor is stats
    model.save(tmp_path / "m")
    loaded = IQL.load(tmp_path / "m")
    th.testing.assert_close(loaded.policy.features_extractor.obs_std, stats.obs_std)
    unnormalized = _model(pendulum_small.id, normalize_observations=False)
    assert th.all(unnormalized.policy.features_extractor.obs_std == 1)
