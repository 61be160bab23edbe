import numpy as np
import pytest
import torch as th
from stable_baselines3.common.logger import configure

import sb3_offline.afu.afu as afu_module
from sb3_offline import AFU
from sb3_offline.common.losses import afu_beta_projection, afu_upsilon, afu_z_loss, normalized_bc_loss


def _brute_force(values, advantages, target, rho):
    """Z(Upsilon - y, A) and its gradients w.r.t. V and A, element by element, from the formulas."""
    loss, grad_v, grad_a = 0.0, np.zeros_like(values), np.zeros_like(advantages)
    count = values.size
    for idx in np.ndindex(values.shape):
        v, a, y = values[idx], advantages[idx], target[idx[1:]]
        indicator = float(v + a < y)
        x = v - y  # Upsilon has V's value
        if x >= 0:
            z, dz_dx, dz_da = (x + a) ** 2, 2 * (x + a), 2 * (x + a)
        else:
            z, dz_dx, dz_da = x**2 + a**2, 2 * x, 2 * a
        loss += z / count
        grad_v[idx] = (1 - rho * indicator) * dz_dx / count  # the (1 - rho) scaling only where I = 1
        grad_a[idx] = dz_da / count
    return loss, grad_v, grad_a


@pytest.mark.parametrize("rho", [0.0, 0.2, 0.7])
def test_z_and_upsilon_against_brute_force_with_gradients(rho):
    g = th.Generator().manual_seed(0)
    values = th.randn(2, 64, 1, generator=g, dtype=th.float64).requires_grad_(True)
    # Advantages of both signs: nothing may assume A <= 0 (the networks' outputs are not constrained).
    advantages = th.randn(2, 64, 1, generator=g, dtype=th.float64).requires_grad_(True)
    target = th.randn(64, 1, generator=g, dtype=th.float64)
    loss = afu_z_loss(afu_upsilon(values, advantages, target, rho), advantages, target)
    loss.backward()
    expected, grad_v, grad_a = _brute_force(values.detach().numpy(), advantages.detach().numpy(), target.numpy(), rho)
    assert loss.item() == pytest.approx(expected, rel=1e-10)
    np.testing.assert_allclose(values.grad.numpy(), grad_v, rtol=1e-10, atol=1e-14)
    np.testing.assert_allclose(advantages.grad.numpy(), grad_a, rtol=1e-10, atol=1e-14)
    cases = {(x >= 0, v + a < y) for x, v, a, y in zip((values - target).flatten(), values.flatten(),
                                                        advantages.flatten(), target.repeat(2, 1).flatten())}  # fmt: skip
    assert len(cases) >= 3  # both branches of Z, with and without the indicator, were exercised
    assert (advantages > 0).any()


def test_upsilon_has_the_value_of_v():
    values, advantages, target = th.tensor([1.0, -2.0]), th.tensor([-5.0, 0.5]), th.tensor([0.0, 0.0])
    th.testing.assert_close(afu_upsilon(values, advantages, target, 0.4), values)


def test_beta_projection_with_a_hand_made_gradient():
    actions = th.tensor([[0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0]])
    mu = th.tensor([[-1.0, 0.0], [-1.0, 0.0], [-1.0, 0.0], [1.0, 0.0]])
    grad = th.tensor([[1.0, 0.0], [1.0, 2.0], [1.0, 2.0], [1.0, 2.0]])
    q, min_v = th.tensor([[0.0], [0.0], [5.0], [0.0]]), th.tensor([[1.0], [1.0], [1.0], [1.0]])
    out = afu_beta_projection(grad, actions, mu, q, min_v)
    # Row 0: the gradient points straight away from mu: nothing is left. Row 1: only the component along
    # mu - a (here the first axis) is removed, the orthogonal one stays. Row 2: Q >= min V, untouched.
    # Row 3: the gradient points towards mu (positive dot product), untouched.
    th.testing.assert_close(out, th.tensor([[0.0, 0.0], [0.0, 2.0], [1.0, 2.0], [1.0, 2.0]]))
    # An oblique direction: the removed part is the projection on mu - a, the rest is orthogonal to it.
    d, g = th.tensor([[-1.0, -1.0]]), th.tensor([[3.0, 1.0]])
    out = afu_beta_projection(g, th.zeros(1, 2), d, th.zeros(1, 1), th.ones(1, 1))
    th.testing.assert_close(out, th.tensor([[1.0, -1.0]]))
    assert abs((out * d).sum().item()) < 1e-6


def _shift_values_to_the_median_gap(model, features, actions):
    """Move V's output so that ``Q(s, a~) < min_i V_i(s)`` holds on about half the rows: both of beta's masks (the
    projection's, and mu's regression onto a~) then select some rows and leave others."""
    with th.no_grad():
        gap = model.policy.q_value(features, actions) - model.value_net(features).min(0).values
        model.value_net[-1].bias.add_(gap.median())


def test_beta_actor_gradient_is_the_projected_one(pendulum_small):
    """The hook ``_beta_terms`` puts on the action makes its gradient ``-projected / B`` (the reference ``grad_a Q``
    from a hook-free copy of the action)."""
    model = AFU("MlpPolicy", None, dataset=pendulum_small.id, variant="beta", offline_steps=30, seed=0,
                policy_kwargs={"net_arch": [32, 32]})  # fmt: skip
    model.set_logger(configure(None, []))
    model.learn()
    batch = model.replay_buffer.sample(64)
    features = model.policy.features_extractor(batch.observations)
    actions = (th.rand(64, 1, generator=th.Generator().manual_seed(0)) * 2 - 1).requires_grad_(True)
    _shift_values_to_the_median_gap(model, features, actions)
    q_pi = model.policy.q_value(features, actions)
    surrogate = model._beta_terms(batch, features, actions, q_pi) - q_pi.mean()
    (grad,) = th.autograd.grad(surrogate, actions)
    plain = actions.detach().clone().requires_grad_(True)
    (grad_q,) = th.autograd.grad(model.policy.q_value(features, plain).sum(), plain)
    with th.no_grad():
        mu = model.actor.mu_from_features(features)
        min_v = model.value_net(features).min(0).values
    projected = afu_beta_projection(grad_q, actions.detach(), mu, q_pi.detach(), min_v)
    assert 0 < (projected != grad_q).any(-1).sum() < 64  # some rows projected, not all
    th.testing.assert_close(grad, -projected / 64)


def test_networks_are_batched_and_defaults(pendulum_small):
    model = AFU("MlpPolicy", "Pendulum-v1")
    assert model.offline_steps == 0 and model.learning_starts == 10_000 and model.rho == 0.2 and model.tau == 0.01
    assert model.critic.q_net.n == 3 and model.value_net.n == 2  # Q, A1, A2 as one ensemble; V1, V2 as one
    assert AFU("MlpPolicy", "Pendulum-v1", variant="beta").rho == 0.3
    model = AFU("MlpPolicy", None, dataset=pendulum_small.id)
    assert model.offline_steps == 1_000_000 and model.learning_starts == 0
    with pytest.raises(ValueError, match="variant"):
        AFU("MlpPolicy", "Pendulum-v1", variant="gamma")


def test_actor_step_leaves_q_alone_and_critic_step_ignores_the_actor(pendulum_small):
    model = AFU("MlpPolicy", None, dataset=pendulum_small.id, offline_steps=10, seed=0, policy_kwargs={"net_arch": [16]})
    model.set_logger(configure(None, []))
    batch = model.replay_buffer.sample(32)
    features = model.policy.features_extractor(batch.observations)
    q_loss, va_loss, _, _ = model.critic_losses(batch, features, model.policy.features_extractor(batch.next_observations))
    grads = th.autograd.grad(q_loss + va_loss, list(model.actor.parameters()), allow_unused=True)
    assert all(g is None for g in grads)  # actor-free critic updates
    before = [p.clone() for p in model.critic.q_net.parameters()]
    model.critic.optimizer.step = lambda *a, **k: None
    model._gradient_step(batch)
    assert all(th.equal(a, b) for a, b in zip(before, model.critic.q_net.parameters()))


def test_online_with_vectorized_envs_like_sac():
    from stable_baselines3.common.env_util import make_vec_env

    env = make_vec_env("Pendulum-v1", n_envs=2, seed=0)
    model = AFU("MlpPolicy", env, learning_starts=20, train_freq=2, gradient_steps=3, batch_size=16, seed=0,
                policy_kwargs={"net_arch": [16]})  # fmt: skip
    model.learn(60)
    assert model.num_timesteps == 60 and model.replay_buffer.n_online == 60
    # SB3's schedule: one rollout of train_freq=2 steps per env (4 transitions), then 3 gradient steps, after warm-up.
    assert model._n_updates == 3 * ((60 - 20) // 4)


def test_normalized_bc_loss_formula_and_gradient():
    g = th.Generator().manual_seed(0)
    q_pi = (th.randn(8, 1, generator=g) - 5.0).requires_grad_(True)
    actions_pi = th.rand(8, 2, generator=g).requires_grad_(True)
    actions = th.rand(8, 2, generator=g)
    loss = normalized_bc_loss(q_pi, actions_pi, actions, 0.4)
    scale = q_pi.detach().abs().mean()
    # Averaged over the batch and the action dimensions, as TD3+BC's mse_loss: with |A| = 2, half the per-row sum.
    th.testing.assert_close(loss, 0.4 * scale * ((actions_pi - actions) ** 2).sum(dim=1).mean() / 2)
    grad_a, grad_q = th.autograd.grad(loss, [actions_pi, q_pi], allow_unused=True)
    th.testing.assert_close(grad_a, 0.4 * scale * 2 * (actions_pi - actions).detach() / 16)
    assert grad_q is None  # the scale is a constant: the BC term never pushes Q


def test_bc_coef_pulls_the_actor_to_the_data_offline_only(minari_root, monkeypatch):
    """``bc_coef`` (not part of AFU, 0 by default) draws the offline actor towards the dataset's actions (here a
    deterministic function of the state, so they can be matched), and stops at the switch unless ``bc_coef_online``
    is set."""
    from stable_baselines3.common.callbacks import BaseCallback

    from sb3_offline.datasets import collect_dataset

    data = collect_dataset("tests/pendulum/linear-v0", "Pendulum-v1", lambda obs: np.clip(obs[:1] + obs[2:] / 8, -1, 1) * 2,
                           n_steps=1000, seed=0, ref_min_score=-1200.0, ref_max_score=-150.0)  # fmt: skip

    def run(bc_coef):
        model = AFU("MlpPolicy", "Pendulum-v1", dataset=data.id, bc_coef=bc_coef, offline_steps=300,
                    online_steps=5, batch_size=64, seed=0, policy_kwargs={"net_arch": [32, 32]})  # fmt: skip
        coefs, used = [], []

        class Record(BaseCallback):
            def _on_step(self) -> bool:
                coefs.append(used.pop() if used else 0.0)  # the coefficient the last gradient step's loss used
                return True

        def spy(q_pi, actions_pi, actions, coef, replicas=1):
            used.append(coef)
            return normalized_bc_loss(q_pi, actions_pi, actions, coef, replicas)

        monkeypatch.setattr(afu_module, "normalized_bc_loss", spy)
        model.set_logger(configure(None, []))
        model.learn(callback=Record())
        batch = model.replay_buffer.sample(512)
        with th.no_grad():
            actions = model.policy._predict(batch.observations, deterministic=True)
        return model, coefs, (actions - batch.actions).square().mean().item()

    plain, plain_coefs, plain_gap = run(0.0)
    cloned, coefs, gap = run(10.0)
    print(f"mean squared gap to the data actions: plain {plain_gap:.4f}, bc_coef=10 {gap:.4f}")
    assert gap < 0.2 * plain_gap, (gap, plain_gap)
    # Online, SB3 calls the callback once per env step (5 of them, 1 gradient step each after the offline phase).
    assert set(plain_coefs) == {0.0} and coefs[:300] == [10.0] * 300 and coefs[300:] == [0.0] * 5
    with pytest.raises(ValueError, match="bc_coef"):
        AFU("MlpPolicy", "Pendulum-v1", bc_coef=-1.0)
    with pytest.warns(UserWarning, match="bc_coef_online"):
        AFU("MlpPolicy", "Pendulum-v1", bc_coef=1.0)  # no offline phase: say so rather than ignore it


def test_bc_coef_online_and_save_load(pendulum_small, tmp_path, monkeypatch):
    model = AFU("MlpPolicy", "Pendulum-v1", dataset=pendulum_small.id, bc_coef=0.5, bc_coef_online=0.1,
                offline_steps=3, online_steps=3, learning_starts=0, batch_size=16, seed=0,
                policy_kwargs={"net_arch": [16]})  # fmt: skip
    used = []

    def spy(q_pi, actions_pi, actions, coef, replicas=1):
        used.append(coef)
        return normalized_bc_loss(q_pi, actions_pi, actions, coef, replicas)

    monkeypatch.setattr(afu_module, "normalized_bc_loss", spy)
    model.learn()
    assert used == [0.5] * 3 + [0.1] * 3 and model.phase == "online"
    model.save(tmp_path / "afu")
    loaded = AFU.load(tmp_path / "afu")
    assert (loaded.bc_coef, loaded.bc_coef_online) == (0.5, 0.1)


@pytest.mark.parametrize("bc_coef", [0.0, 2.0])
def test_beta_actor_loss_gradients_match_the_explicit_surrogate(pendulum_small, bc_coef):
    """The hook-based projection, with the trunk shared by the sample and mu(s), gives the actor's parameters the
    gradient of the explicit surrogate ``alpha log pi - Q(s, a~) + mu_loss + <grad_a Q - projected, a~>`` (grad_a Q
    by a second differentiation, mu from its own trunk pass), plus the BC term, which the projection leaves alone."""
    model = AFU("MlpPolicy", None, dataset=pendulum_small.id, variant="beta", bc_coef=bc_coef, offline_steps=50,
                seed=0, policy_kwargs={"net_arch": [32, 32]})  # fmt: skip
    model.set_logger(configure(None, []))
    model.learn()
    batch = model.replay_buffer.sample(64)
    features = model.policy.features_extractor(batch.observations)
    alpha = th.tensor(0.3)
    params = list(model.actor.parameters())
    state = model.replay_buffer.generator.get_state()
    with th.no_grad():
        sample, _ = model.actor.action_log_prob_from_features(features, model.replay_buffer.generator)
    _shift_values_to_the_median_gap(model, features, sample)
    model.replay_buffer.generator.set_state(state)
    loss, _, _ = model.actor_loss(batch, features, alpha)
    grads = th.autograd.grad(loss, params, allow_unused=True)
    model.replay_buffer.generator.set_state(state)
    actions, log_prob = model.actor.action_log_prob_from_features(features, model.replay_buffer.generator)
    th.testing.assert_close(actions, sample)
    q_pi = model.policy.q_value(features, actions)
    (grad_q,) = th.autograd.grad(q_pi.sum(), actions, retain_graph=True)
    mu = model.actor.mu_from_features(features)
    with th.no_grad():
        min_v = model.value_net(features).min(0).values
        q_data = model.policy.q_value(features, batch.actions)
    active = th.cat([q_pi.detach() >= min_v, q_data >= min_v]).float()
    targets = th.cat([actions.detach(), batch.actions])
    mu_loss = (active * (mu.repeat(2, 1) - targets).square()).sum() / (active.sum() + 1e-8)
    projected = afu_beta_projection(grad_q, actions.detach(), mu.detach(), q_pi.detach(), min_v)
    surrogate = (alpha * log_prob - q_pi).mean() + mu_loss + ((grad_q - projected) * actions).sum(-1).mean()
    if bc_coef:
        surrogate = surrogate + normalized_bc_loss(q_pi, actions, batch.actions, bc_coef)
    expected = th.autograd.grad(surrogate, params, allow_unused=True)
    acted = (grad_q - projected).abs().sum(-1) > 0
    assert 0 < acted.sum() < 64 and 0 < active[:64].sum() < 64  # both masks select some rows, not all
    for got, want in zip(grads, expected):
        if want is None:
            assert got is None or got.abs().max() == 0
        else:
            th.testing.assert_close(got, want)
