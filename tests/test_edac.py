import pytest
import torch as th
from stable_baselines3.common.logger import configure

from sb3_offline import EDAC, SACN
from sb3_offline.common.losses import ensemble_diversity_loss


def _model(cls, dataset_id, **kwargs):
    kwargs.setdefault("policy_kwargs", {"net_arch": [32, 32]})
    model = cls("MlpPolicy", None, dataset=dataset_id, offline_steps=100, seed=0, **kwargs)
    model.set_logger(configure(None, []))
    return model


def test_diversity_loss_against_per_critic_autograd(pendulum_small):
    model = _model(EDAC, pendulum_small.id, n_critics=4)
    model.learn(10)
    batch = model.replay_buffer.sample(16)
    features = model.policy.features_extractor(batch.observations)
    _, _, diversity, _ = model.critic_loss(batch, features, features, th.ones(1))
    # Brute force: each critic alone, its own autograd call, then every ordered pair.
    q_net = model.critic.q_net
    grads = []
    for j in range(4):
        actions = batch.actions.clone().requires_grad_(True)
        x = th.cat([features, actions], -1)
        for layer in q_net:
            x = x @ layer.weight[j] + layer.bias[j] if hasattr(layer, "weight") else layer(x)
        (g,) = th.autograd.grad(x.sum(), actions)
        grads.append(g / (g.norm(dim=-1, keepdim=True) + 1e-10))
    pairs = [(grads[i] * grads[j]).sum(-1) for i in range(4) for j in range(4) if i != j]
    expected = th.stack(pairs).sum(0).mean() / 3
    assert diversity.item() == pytest.approx(expected.item(), abs=1e-5)
    assert diversity.requires_grad  # it trains the critics (create_graph=True)


def test_diversity_loss_extremes():
    same = th.tensor([1.0, 0.0]).expand(3, 5, 2)
    assert ensemble_diversity_loss(same).item() == pytest.approx(3.0)  # 6 aligned ordered pairs / (N - 1)
    opposite = th.stack([th.tensor([[1.0, 0.0]]), th.tensor([[-1.0, 0.0]])])
    assert ensemble_diversity_loss(opposite).item() == pytest.approx(-2.0)


def test_sacn_target_is_min_of_two_critic_targets(pendulum_small):
    model = _model(SACN, pendulum_small.id, n_critics=2)
    model.learn(10)
    batch = model.replay_buffer.sample(32)
    next_features = model.policy.features_extractor(batch.next_observations)
    alpha = th.tensor([0.3])
    state = model.replay_buffer.generator.get_state()
    target = model.td_target(batch, next_features, alpha)
    model.replay_buffer.generator.set_state(state)
    with th.no_grad():
        next_actions, log_prob = model.actor.action_log_prob_from_features(next_features, model.replay_buffer.generator)
        q1, q2 = model.critic_target(batch.next_observations, next_actions)
        per_critic = [batch.rewards + model.gamma * (1 - batch.dones) * (q - alpha * log_prob) for q in (q1, q2)]
    th.testing.assert_close(target, th.min(*per_critic))
    assert model.eta == 0 and not th.equal(q1, q2)


def test_actor_step_leaves_critic_weights_alone(pendulum_small):
    model = _model(EDAC, pendulum_small.id, n_critics=3)
    batch = model.replay_buffer.sample(16)
    before = [p.clone() for p in model.critic.q_net.parameters()]
    model.critic.optimizer.step = lambda *a, **k: None  # only the actor and temperature steps move weights
    model._gradient_step(batch)
    assert all(th.equal(a, b) for a, b in zip(before, model.critic.q_net.parameters()))
    assert model.log_ent_coef.item() != 0.0


def test_sacn_and_edac_defaults():
    assert SACN.default_eta == 0.0 and EDAC.default_eta == 1.0
    with pytest.raises(ValueError, match="n_critics"):
        EDAC("MlpPolicy", "Pendulum-v1", n_critics=1)


@pytest.mark.parametrize("n_critics", [1, 3, 7])
def test_min_q_matches_the_plain_minimum_in_value_and_gradient(pendulum_small, n_critics):
    """The CPU path (argmin without a graph, then each member on its own rows) == ``q_values(...).min(0)``."""
    model = _model(SACN, pendulum_small.id, n_critics=n_critics)
    batch = model.replay_buffer.sample(64)
    features = model.policy.features_extractor(batch.observations)
    results = []
    for fast in (True, False):
        actions = batch.actions.clone().requires_grad_(True)
        if fast:
            q = model.critic.min_q_values_from_features(features, actions)
        else:
            q = model.critic.q_values_from_features(features, actions).min(dim=0).values
        (grad,) = th.autograd.grad((q * th.arange(64.0).view(64, 1)).sum(), actions)
        results.append((q.detach(), grad))
    th.testing.assert_close(results[0][0], results[1][0])
    th.testing.assert_close(results[0][1], results[1][1])
    assert results[0][1].abs().sum() > 0


def test_ensemble_mlp_in_place_activation_keeps_gradients():
    from torch import nn

    from sb3_offline.common.torch_layers import EnsembleMLP

    th.manual_seed(0)
    in_place = EnsembleMLP(3, 5, 1, [8, 8], nn.ReLU)
    plain = EnsembleMLP(3, 5, 1, [8, 8], nn.Tanh)
    plain.load_state_dict(in_place.state_dict())
    plain[1], plain[3] = nn.ReLU(), nn.ReLU()
    x = th.randn(3, 4, 5)
    for net in (in_place, plain):
        net(x).sum().backward()
    assert in_place[1].inplace
    for a, b in zip(in_place.parameters(), plain.parameters()):
        th.testing.assert_close(a.grad, b.grad)


def test_edac_refuses_torch_compile_with_a_diversity_term(pendulum_small):
    with pytest.raises(ValueError, match="torch_compile"):
        EDAC("MlpPolicy", None, dataset=pendulum_small.id, torch_compile=True)
    SACN("MlpPolicy", None, dataset=pendulum_small.id, torch_compile=True)  # no double backward: allowed
