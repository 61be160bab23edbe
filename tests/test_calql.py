import math

import numpy as np
import pytest
import torch as th
from stable_baselines3.common.logger import configure

from sb3_offline import CQL, CalQL
from sb3_offline.common.buffers import discounted_returns_to_go
from sb3_offline.common.losses import conservative_penalty


def _model(cls, dataset_id, **kwargs):
    kwargs.setdefault("policy_kwargs", {"net_arch": [32, 32]})
    kwargs.setdefault("offline_steps", 100)
    model = cls("MlpPolicy", None, dataset=dataset_id, seed=0, **kwargs)
    model.set_logger(configure(None, []))
    return model


def test_conservative_penalty_against_per_state_loop():
    g = th.Generator().manual_seed(0)
    q_ood, log_rho = th.randn(2, 6, 5, generator=g), th.randn(6, 5, generator=g)
    q_data = th.randn(2, 5, generator=g)
    for temperature in (1.0, 0.5):
        got = conservative_penalty(q_ood, log_rho, q_data, temperature)
        for j in range(2):
            per_state = [
                temperature * math.log(sum(math.exp((q_ood[j, k, b] - log_rho[k, b]).item() / temperature) for k in range(6)))
                - q_data[j, b].item()
                for b in range(5)
            ]
            assert got[j].item() == pytest.approx(np.mean(per_state), abs=1e-5)


def _critic_terms(model, batch, mc_returns):
    """Runs the model's critic loss on ``batch`` with given MC returns, and a brute-force recomputation."""
    batch = batch._replace(mc_returns=th.full_like(batch.mc_returns, mc_returns))
    features = model.policy.features_extractor(batch.observations)
    next_features = model.policy.features_extractor(batch.next_observations)
    target = model.td_target(batch, next_features, th.ones(1))
    proposals, log_density = model.sample_conservative_actions(features, next_features)
    losses = model.critic_loss(batch, features, target, proposals, log_density)
    n, size = model.n_actions, batch.observations.shape[0]
    expected = []
    with th.no_grad():
        for j in range(model.n_critics):
            per_state = []
            for b in range(size):
                obs = batch.observations[b : b + 1]

                def q(a, obs=obs, j=j):
                    return model.critic.q_values(obs, a.view(1, -1))[j].item()

                terms = []
                for k in range(3 * n):
                    value = q(proposals[k, b])
                    if k >= n and model.calibrated:
                        value = max(value, mc_returns)
                    terms.append(value - log_density[k, b].item())
                lse = math.log(sum(math.exp(t - max(terms)) for t in terms)) + max(terms)
                per_state.append(lse - q(batch.actions[b]))
            expected.append(np.mean(per_state))
    return losses["cql_loss"].item(), float(np.mean(expected)), losses


@pytest.mark.parametrize("cls", [CQL, CalQL])
def test_conservative_term_against_brute_force(cls, pendulum_small):
    model = _model(cls, pendulum_small.id, n_actions=3)
    model.learn(20)
    batch = model.replay_buffer.sample(8)
    got, expected, _ = _critic_terms(model, batch, mc_returns=-1e9)  # a bound below every Q: no calibration
    assert got == pytest.approx(expected, abs=1e-4)
    # The uniform proposals' log density is log(0.5^|A|), the policy proposals' their log pi.
    _, log_density = model.sample_conservative_actions(th.zeros(4, 3), th.zeros(4, 3))
    assert th.allclose(log_density[:3], th.tensor(math.log(0.5)))


def test_calibration_floors_policy_actions_at_the_mc_return(pendulum_small):
    """With V_mu above every Q value, Cal-QL's penalty is exactly the one of max(Q, V_mu); CQL's does not move."""
    # Same target rule for both (Cal-QL's default is the max backup), so both draw the same proposals.
    calql, cql = (_model(cls, pendulum_small.id, n_actions=3, max_target_backup=True) for cls in (CalQL, CQL))
    cql.policy.load_state_dict(calql.policy.state_dict())
    batch = calql.replay_buffer.sample(8)
    state = calql.replay_buffer.generator.get_state()
    results = {}
    for name, model in (("calql", calql), ("cql", cql)):
        for bound in (-1e9, 50.0):
            model.replay_buffer.generator.set_state(state)
            got, expected, _ = _critic_terms(model, batch, bound)
            assert got == pytest.approx(expected, abs=1e-4)
            results[name, bound] = got
    assert results["cql", 50.0] == pytest.approx(results["cql", -1e9], abs=1e-6)
    assert results["calql", -1e9] == pytest.approx(results["cql", -1e9], abs=1e-6)
    assert results["calql", 50.0] > results["calql", -1e9] + 10  # Q at policy actions raised to 50 inside the logsumexp


def test_mc_returns_by_hand_with_a_termination_and_a_truncation():
    # Episode 1 ends by termination after 3 steps, episode 2 by truncation after 2: no bootstrap in either.
    rewards = np.array([1.0, 2.0, 3.0, -1.0, 4.0])
    returns = discounted_returns_to_go(rewards, np.array([3, 5]), gamma=0.5)
    np.testing.assert_allclose(returns, [1 + 0.5 * 2 + 0.25 * 3, 2 + 0.5 * 3, 3, -1 + 0.5 * 4, 4])
    # The sparse-reward rule: an episode that never left the failure reward r gets r / (1 - gamma) throughout.
    sparse = discounted_returns_to_go(np.array([-1.0, -1.0, -1.0, 0.0]), np.array([2, 4]), 0.9, sparse_reward=-1.0)
    np.testing.assert_allclose(sparse, [-10, -10, -1.0, 0.0])


def test_online_mc_returns_with_termination_and_truncation(pendulum_small):
    from sb3_offline.common.buffers import OfflineReplayBuffer
    from sb3_offline.datasets import load_offline_data

    data = load_offline_data(pendulum_small.id)
    rb = OfflineReplayBuffer(10, data.observation_space, data.action_space, "cpu", gamma=0.5, seed=0)
    obs = np.zeros((1, 3), np.float32)
    act = np.zeros((1, 1), np.float32)
    steps = [(1.0, False, {}), (2.0, True, {}), (3.0, False, {}), (4.0, True, {"TimeLimit.truncated": True})]
    for reward, done, info in steps:
        rb.add(obs, obs, act, np.array([reward]), np.array([done]), [info])
    mc = rb.fields(rb.online[:4])["mc_returns"].squeeze(-1)
    np.testing.assert_allclose(mc.numpy(), [1 + 0.5 * 2, 2, 3 + 0.5 * 4, 4])
    terminated = rb.fields(rb.online[:4])["terminations"].squeeze(-1)
    np.testing.assert_allclose(terminated.numpy(), [0, 1, 0, 0])


def test_offline_to_online_keeps_the_mixing_ratio_in_every_batch(pendulum_small):
    """Online rows come in whole episodes (complete MC returns): until the first one ends every batch is offline,
    then half of each batch is online."""
    import gymnasium as gym

    env = gym.make("Pendulum-v1", max_episode_steps=20)
    model = CalQL("MlpPolicy", env, dataset=pendulum_small.id, offline_steps=30, online_steps=50,
                  batch_size=32, cql_alpha=5.0, cql_alpha_online=1.0, seed=0, policy_kwargs={"net_arch": [16]})  # fmt: skip
    assert model.replay_buffer.mixing_ratio == 0.5
    seen = []
    sample = model.replay_buffer._sample_parts  # each batch's offline and online rows (what sample() draws)
    n_offline = model.replay_buffer.n_offline

    def spy(batch_size):
        parts, stores = sample(batch_size)
        if model.replay_buffer.online is None:  # the offline phase: no online part to mix with yet
            return parts, stores
        rows = th.cat(parts)
        # Offline rows are the dataset's: find each whole row (observation, action, reward, ...) in it.
        offline = model.replay_buffer.offline[:, :-1]  # not the MC return column
        in_offline = (rows[:, None, :-1] == offline[None]).all(-1).any(-1)
        seen.append((int(in_offline.sum()), model.current_cql_alpha))
        return parts, stores

    model.replay_buffer._sample_parts = spy
    model.learn()
    rb = model.replay_buffer
    assert rb.n_offline == n_offline and rb.n_online == 40 and rb.n_pending == 10  # 2 whole episodes, 1 under way
    assert len(seen) == 50 and all(alpha == 1.0 for _, alpha in seen)
    assert [count for count, _ in seen] == [32] * 19 + [16] * 31  # the first episode ends at the 20th step
    mc = rb.fields(rb.online[:40])["mc_returns"]
    assert th.isfinite(mc).all()  # every sampleable online row has its complete return
    assert CQL("MlpPolicy", None, dataset=pendulum_small.id).replay_buffer.mixing_ratio is None


def test_cql_pushes_down_q_at_uniform_actions_on_a_narrow_dataset(minari_root):
    """The point of CQL: on a deterministic controller's data, Q at uniform random actions ends up lower than
    with ``cql_alpha=0`` (the same run otherwise), while Q at the data's own actions stays comparable."""
    from sb3_offline.datasets import collect_dataset

    def controller(obs):
        cos, sin, speed = obs
        return np.array([np.clip(-2.0 * sin - 0.5 * speed, -2.0, 2.0)], np.float32)

    ds = collect_dataset("tests/pendulum/narrow-v0", "Pendulum-v1", controller, n_steps=3000, seed=1)
    th.set_num_threads(1)
    q_uniform, q_data = {}, {}
    for alpha in (0.0, 5.0):
        # gamma 0.9 and a learning rate of 1e-3: Q settles within a few hundred updates (at gamma 0.99 it was still
        # falling after 1,500, and the test took 70 s)
        model = _model(CQL, ds.id, cql_alpha=alpha, n_actions=4, offline_steps=500, gamma=0.9, learning_rate=1e-3,
                       policy_kwargs={"net_arch": [64, 64]})  # fmt: skip
        model.learn()
        batch = model.replay_buffer.sample(512)
        with th.no_grad():
            uniform = th.rand(batch.actions.shape, generator=th.Generator().manual_seed(0)) * 2 - 1
            q_uniform[alpha] = model.critic.q_values(batch.observations, uniform).mean().item()
            q_data[alpha] = model.critic.q_values(batch.observations, batch.actions).mean().item()
    gap = {a: q_data[a] - q_uniform[a] for a in q_uniform}
    # Measured (seed 0): Q at uniform actions -37.3 (alpha 5) vs -18.6 (alpha 0), Q(data) - Q(uniform) 16.6 vs 0.0.
    assert q_uniform[5.0] < q_uniform[0.0] - 5.0, q_uniform
    assert gap[5.0] > gap[0.0] + 4.0, gap


def test_lagrange_version_learns_alpha_prime(pendulum_small):
    model = _model(CQL, pendulum_small.id, lagrange=True, target_action_gap=1e6, n_actions=2)
    assert model.log_alpha_prime.item() == 1.0  # where the authors' code and CORL start it
    model.learn(30)
    assert model.log_alpha_prime.item() < 1.0  # the penalty is far below the target gap: alpha' shrinks
    model = _model(CQL, pendulum_small.id, lagrange=True, target_action_gap=-1e6, n_actions=2)
    model.learn(30)
    assert model.log_alpha_prime.item() > 1.0  # far above: alpha' grows, the penalty weighs more


def test_max_target_backup_takes_the_best_next_action(pendulum_small):
    model = _model(CQL, pendulum_small.id, max_target_backup=True, n_actions=5)
    batch = model.replay_buffer.sample(16)
    next_features = model.policy.features_extractor(batch.next_observations)
    state = model.replay_buffer.generator.get_state()
    target = model.td_target(batch, next_features, th.ones(1))
    model.replay_buffer.generator.set_state(state)
    with th.no_grad():
        actions, _ = model.actor.action_log_prob_from_features(next_features, model.replay_buffer.generator, 5)
        per_action = th.stack([model.critic_target.q_values(batch.next_observations, a).min(0).values for a in actions])
        expected = batch.rewards + model.gamma * (1 - batch.dones) * per_action.max(0).values
    th.testing.assert_close(target, expected)


def test_arguments_are_checked(pendulum_small):
    with pytest.raises(ValueError, match="n_actions"):
        CQL("MlpPolicy", None, dataset=pendulum_small.id, n_actions=0)
    with pytest.raises(ValueError, match="cql_temperature"):
        CalQL("MlpPolicy", None, dataset=pendulum_small.id, cql_temperature=0.0)


def test_networks_are_built_as_the_references_build_them(pendulum_small):
    """Orthogonal init (gain sqrt(2) hidden, 1e-2 output, zero biases) and a learned log-std multiplier and offset,
    the offset starting at -1: the initial std is near exp(-1), not near 1."""
    model = _model(CalQL, pendulum_small.id, policy_kwargs={"net_arch": [64, 64]})
    actor, q_net = model.actor, model.critic.q_net
    hidden = actor.latent_pi[2].weight  # [64, 64]
    th.testing.assert_close(hidden @ hidden.T, 2.0 * th.eye(64), atol=1e-4, rtol=0)
    th.testing.assert_close(actor.mu.weight @ actor.mu.weight.T, 1e-4 * th.eye(1), atol=1e-8, rtol=0)
    for member in q_net[-1].weight:  # [64, 1] per critic
        assert member.norm().item() == pytest.approx(1e-2, rel=1e-4)
    assert all((layer.bias == 0).all() for layer in (actor.mu, actor.log_std, actor.latent_pi[0]))
    assert (actor.log_std_multiplier.item(), actor.log_std_offset.item()) == (1.0, -1.0)
    assert actor.log_std_multiplier.requires_grad and any(
        p is actor.log_std_offset for p in actor.optimizer.param_groups[0]["params"]
    )
    batch = model.replay_buffer.sample(64)
    log_std = actor.log_std_from_latent(actor.latent_pi(model.policy.features_extractor(batch.observations)))
    assert log_std.mean().item() == pytest.approx(-1.0, abs=0.1)
    plain = _model(CQL, pendulum_small.id, policy_kwargs={"net_arch": [64], "orthogonal_init": False, "log_std_offset": None})
    assert plain.actor.log_std_multiplier is None and (plain.actor.mu.bias != 0).any()


def test_calql_defaults_follow_the_authors_and_cql_follows_corl_offline(pendulum_small):
    calql, cql = _model(CalQL, pendulum_small.id), _model(CQL, pendulum_small.id)
    assert calql.max_target_backup and not cql.max_target_backup
    assert calql.replay_buffer.complete_episodes and not cql.replay_buffer.complete_episodes
    assert (cql.cql_clip_diff_min, cql.cql_clip_diff_max) == (-math.inf, math.inf)


def test_conservative_difference_is_clipped_per_row():
    g = th.Generator().manual_seed(1)
    q_ood, log_rho, q_data = th.randn(2, 4, 6, generator=g) * 50, th.zeros(4, 6), th.randn(2, 6, generator=g) * 50
    diff = th.logsumexp(q_ood - log_rho, dim=1) - q_data
    got = conservative_penalty(q_ood, log_rho, q_data, 1.0, clip_min=-10.0, clip_max=20.0)
    th.testing.assert_close(got, diff.clamp(-10.0, 20.0).mean(-1))
    assert not th.allclose(got, diff.mean(-1))
    model_kwargs = {"cql_clip_diff_min": float("nan")}
    with pytest.raises(ValueError, match="cql_clip_diff_min"):
        CQL("MlpPolicy", "Pendulum-v1", offline_steps=0, online_steps=1, **model_kwargs)
