"""Choosing a policy without the env: the validation split, the offline estimators, FQE and the selection metrics."""

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3.common.logger import configure
from toy_env import ConstantPolicy

from sb3_offline import AFU, IQL, SACN, CalQL
from sb3_offline.datasets import collect_dataset
from sb3_offline.datasets.layout import PackedLayout
from sb3_offline.datasets.loading import OfflineData
from sb3_offline.ope import OfflineEvaluationCallback, estimate
from sb3_offline.ope.estimators import ModelFunctions, q_function
from sb3_offline.ope.fqe import FQE
from sb3_offline.ope.selection import absolute_error, bandit_curve, bandit_summary, regret_at_k, spearman


# --- the validation split ---
def _rows(packed: np.ndarray) -> set[bytes]:
    return {row.tobytes() for row in np.ascontiguousarray(packed[:, :3])}  # the observation columns


def test_the_validation_episodes_are_never_sampled_and_survive_save_load(pendulum_small, tmp_path):
    model = IQL("MlpPolicy", None, dataset=pendulum_small.id, offline_steps=20, validation_fraction=0.3, seed=4,
                batch_size=64)  # fmt: skip
    data, held_out = model._offline_data, model.validation_data
    assert len(model.validation_episode_ids) == round(0.3 * data.n_episodes)
    assert len(held_out) + model.replay_buffer.n_offline == len(data)
    validation_rows = _rows(held_out.packed)
    for _ in range(40):  # 40 x 256 draws from a buffer of 1,400 rows: every training row many times over
        batch = model.replay_buffer.sample(256)
        assert not _rows(batch.observations.cpu().numpy()) & validation_rows
    # The observation statistics are the training part's.
    training = [k for k in range(data.n_episodes) if k not in model.validation_episode_ids]
    mean, _ = data.select_episodes(training).observation_stats()
    np.testing.assert_allclose(model.policy.features_extractor.obs_mean.cpu().numpy(), mean, rtol=1e-6)
    model.learn(10)
    model.save(tmp_path / "iql.zip")
    loaded = IQL.load(tmp_path / "iql.zip")
    assert loaded.validation_episode_ids == model.validation_episode_ids
    np.testing.assert_array_equal(loaded.validation_data.packed, held_out.packed)
    loaded.learn(5, reset_num_timesteps=False)  # the reloaded buffer leaves them out again
    assert loaded.replay_buffer.n_offline == model.replay_buffer.n_offline


def test_the_split_is_seeded_and_can_be_given(pendulum_small):
    def ids(**kwargs):
        model = SACN("MlpPolicy", None, dataset=pendulum_small.id, offline_steps=0, n_critics=2, **kwargs)
        return model.validation_episode_ids

    assert ids(validation_fraction=0.3, seed=1) == ids(validation_fraction=0.3, seed=1)
    assert ids(validation_fraction=0.3, seed=1) != ids(validation_fraction=0.3, seed=2)
    assert ids(validation_episodes=2, seed=0) and len(ids(validation_episodes=2, seed=0)) == 2
    assert ids(validation_episodes=[5, 1]) == [1, 5]
    assert ids() == [] and ids(validation_fraction=0.01) != []  # a fraction > 0 holds out one episode at least
    with pytest.raises(ValueError, match="leaves none to train on"):
        ids(validation_episodes=pendulum_small.total_episodes)
    with pytest.raises(ValueError, match="not both"):
        ids(validation_fraction=0.2, validation_episodes=1)
    with pytest.raises(ValueError, match="not both"):
        ids(validation_fraction=0.2, validation_episodes=[])
    with pytest.raises(ValueError, match=r"validation_fraction must be in \[0, 1\)"):
        ids(validation_fraction=1.0)
    with pytest.raises(ValueError, match="distinct episode indices"):
        ids(validation_episodes=[1, 1])
    with pytest.raises(ValueError, match="pass dataset="):
        SACN("MlpPolicy", "Pendulum-v1", offline_steps=0, validation_fraction=0.2)


# --- the estimators against hand-computed values ---
def _tiny_data() -> OfflineData:
    """Two episodes of 1-D observations and actions: [0, 1, 2] (terminated), then [10, 11] (truncated)."""
    obs = np.array([0.0, 1.0, 2.0, 10.0, 11.0])
    next_obs = np.array([1.0, 2.0, 3.0, 11.0, 12.0])
    actions = np.array([0.5, -0.5, 0.0, 1.0, 0.2])
    rewards = np.array([1.0, 2.0, 3.0, 4.0, 5.0])
    terminations = np.array([0.0, 0.0, 1.0, 0.0, 0.0])
    truncations = np.array([0.0, 0.0, 0.0, 0.0, 1.0])
    box = spaces.Box(-np.inf, np.inf, (1,), np.float32)
    act = spaces.Box(-1.0, 1.0, (1,), np.float32)
    packed = np.zeros((5, PackedLayout.of(box, act).width), np.float32)
    packed[:, 0], packed[:, 1], packed[:, 2] = obs, next_obs, actions
    packed[:, 3], packed[:, 4], packed[:, 5] = rewards, terminations, truncations
    return OfflineData(packed, np.array([3, 5]), box, act)


def _known(reward_scale: float = 1.0) -> ModelFunctions:
    """Q(s, a) = s + 2 a and pi(s) = 0.1 s, with gamma 0.5."""
    return ModelFunctions(q=lambda o, a: (o + 2 * a).reshape(-1), pi=lambda o: 0.1 * o, gamma=0.5,
                          reward_scale=reward_scale)  # fmt: skip


def test_each_estimator_against_its_value_by_hand():
    data, gamma = _tiny_data(), 0.5
    s, a = np.array([0.0, 1.0, 2.0, 10.0, 11.0]), np.array([0.5, -0.5, 0.0, 1.0, 0.2])
    s2, r, term = np.array([1.0, 2.0, 3.0, 11.0, 12.0]), np.array([1.0, 2.0, 3.0, 4.0, 5.0]), np.array([0, 0, 1, 0, 0])
    q_data, q_pi, q_next = s + 2 * a, s + 0.2 * s, s2 + 0.2 * s2  # [1, 0, 2, 12, 11.4], [0, 1.2, 2.4, 12, 13.2], ...
    np.testing.assert_allclose(q_data - q_pi, [1, -1.2, -0.4, 0, -1.8])  # the advantages the sums below use
    # The discounted sums within each episode, backwards: episode 1 [1 + .5(-1.2 + .5(-.4)), -1.2 + .5(-.4), -.4].
    sums = [1 + 0.5 * (-1.2 + 0.5 * -0.4), -1.2 + 0.5 * -0.4, -0.4, 0 + 0.5 * -1.8, -1.8]
    returns = [6.0, 9.0]  # episode returns; the 75th percentile is 8.25, so only episode 2 succeeds
    got = estimate(_known(), data)
    assert got["td_error"] == pytest.approx(np.mean((q_data - (r + gamma * (1 - term) * q_next)) ** 2))
    assert got["average_value"] == pytest.approx(np.mean(q_pi))
    assert got["initial_state_value"] == pytest.approx((q_pi[0] + q_pi[3]) / 2)  # true episode starts: s = 0 and 10
    assert got["discounted_advantage"] == pytest.approx(np.mean(sums))
    assert np.percentile(returns, 75) == 8.25
    assert got["soft_opc"] == pytest.approx(np.mean(q_data[3:]) - np.mean(q_data))
    assert got["action_difference"] == pytest.approx(np.mean((a - 0.1 * s) ** 2))
    assert got["dataset_q"] == pytest.approx(np.mean(q_data))
    assert estimate(_known(), data, ["soft_opc"], soft_opc_threshold=5.0)["soft_opc"] == pytest.approx(0.0)
    assert np.isnan(estimate(_known(), data, ["soft_opc"], soft_opc_threshold=100.0)["soft_opc"])
    # A critic trained on rewards x 2: its values come back in the env's units, its TD error uses the stored rewards.
    scaled = estimate(_known(reward_scale=2.0), data)
    assert scaled["average_value"] == pytest.approx(np.mean(q_pi) / 2)
    assert scaled["td_error"] == pytest.approx(np.mean((q_data - (2 * r + gamma * (1 - term) * q_next)) ** 2))
    with pytest.raises(ValueError, match="unknown estimators"):
        estimate(_known(), data, ["nope"])


def test_each_algorithm_is_scored_through_its_own_q(pendulum_small):
    obs = th.as_tensor(pendulum_small.sample_episodes(1)[0].observations[:8], dtype=th.float32)
    actions = th.zeros(8, 1)
    afu = AFU("MlpPolicy", None, dataset=pendulum_small.id, offline_steps=0, seed=0)
    features = afu.policy.extract_features(obs, afu.policy.features_extractor)
    with th.no_grad():
        member0 = afu.policy.critic.q_values_from_features(features, actions)[0].reshape(-1)
        ensemble_min = afu.policy.critic.q_values_from_features(features, actions).min(0).values.reshape(-1)
        np.testing.assert_allclose(q_function(afu.policy)(obs, actions), member0, rtol=1e-5, atol=1e-7)  # not the A networks
        assert not th.allclose(member0, ensemble_min)
        calql = CalQL("MlpPolicy", None, dataset=pendulum_small.id, offline_steps=0, seed=0)
        both = calql.policy.critic.q_values(obs, actions)
        np.testing.assert_allclose(q_function(calql.policy)(obs, actions), both.min(0).values.reshape(-1), rtol=1e-6)


def test_the_callback_logs_saves_and_leaves_training_as_it_was(pendulum_small, tmp_path):
    def run(with_callback: bool):
        model = IQL("MlpPolicy", None, dataset=pendulum_small.id, offline_steps=30, validation_fraction=0.2, seed=7,
                    batch_size=64)  # fmt: skip
        model.set_logger(configure(str(tmp_path / f"log{with_callback}"), ["csv"]))
        callback = OfflineEvaluationCallback(eval_freq=10, log_path=str(tmp_path / "ope")) if with_callback else None
        model.learn(callback=callback)
        return model, callback

    plain, _ = run(False)
    model, callback = run(True)
    for p, q in zip(plain.policy.parameters(), model.policy.parameters()):
        th.testing.assert_close(p, q, rtol=0, atol=0)
    saved = np.load(tmp_path / "ope" / "offline_evaluations.npz")
    assert saved["timesteps"].tolist() == [10, 20, 30]
    assert saved["initial_state_value"].tolist() == callback.history["initial_state_value"]
    assert saved["initial_state_value"][-1] == pytest.approx(estimate(model, model.validation_data)["initial_state_value"])
    peak = int(np.argmax(saved["dataset_q"]))
    assert saved["dataset_q_peak"][-1] == saved["dataset_q"][peak]
    assert saved["dataset_q_peak_step"][-1] == saved["timesteps"][peak]
    assert np.all(np.isfinite(saved["training_td_error"]))
    logged = open(tmp_path / "logTrue" / "progress.csv").readline()
    assert "offline_eval/soft_opc" in logged and "offline_eval/training_td_error" in logged
    with pytest.raises(ValueError, match="validation_fraction="):
        IQL("MlpPolicy", None, dataset=pendulum_small.id, offline_steps=2, batch_size=64).learn(
            callback=OfflineEvaluationCallback(eval_freq=1)
        )


# --- FQE ---
@pytest.fixture(scope="module")
def chain_dataset(minari_root):
    """2,000 random transitions of ToyChain (about 200 episodes of 7-15 steps)."""
    return collect_dataset("tests/chain/random-v0", "ToyChain-v0", "random", n_steps=2000, seed=0)


@pytest.mark.parametrize("action, steps, reward", [(0.0, 10, 1.0), (0.8, 7, 0.36)])
def test_fqe_estimates_the_true_discounted_return_of_a_fixed_policy(chain_dataset, action, steps, reward, tmp_path):
    """From random data, FQE (1,500 steps, 64x64, learning rate 1e-3) estimates a constant policy's discounted return
    within 5 %; measured (seed 0): 9.29 for 9.56 (2.8 % off) at action 0, 2.432 for 2.446 (0.5 %) at action 0.8."""
    env = gym.make("ToyChain-v0")
    policy = ConstantPolicy(env.observation_space, env.action_space, action=action)
    truth = reward * sum(0.99**t for t in range(steps))
    fqe = FQE(policy, dataset=chain_dataset.id, offline_steps=1500, gamma=0.99, learning_rate=1e-3, seed=0,
              policy_kwargs={"net_arch": [64, 64]})  # fmt: skip
    fqe.learn()
    assert fqe.estimate_return() == pytest.approx(truth, rel=0.05)
    fqe.save(tmp_path / "fqe.zip")
    loaded = FQE.load(tmp_path / "fqe.zip")
    assert loaded.estimate_return() == pytest.approx(fqe.estimate_return(), rel=1e-6)
    obs = np.array([[0.3], [0.7]], np.float32)
    np.testing.assert_allclose(loaded.predict(obs, deterministic=True)[0], [[action], [action]], rtol=1e-6)


def test_fqe_takes_a_model_and_its_zip_is_its_own(pendulum_small, tmp_path):
    model = IQL("MlpPolicy", None, dataset=pendulum_small.id, offline_steps=5, seed=0, batch_size=64).learn()
    fqe = FQE(model, offline_steps=5, seed=0)
    assert fqe.dataset == model.dataset and fqe.gamma == model.gamma
    obs = pendulum_small.sample_episodes(1)[0].observations[:4].astype(np.float32)
    np.testing.assert_allclose(fqe.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0])
    fqe.learn().save(tmp_path / "fqe.zip")
    with pytest.raises(ValueError, match="saved by FQE"):
        IQL.load(tmp_path / "fqe.zip")
    with pytest.raises(ValueError, match="evaluates a fixed policy"):
        FQE("MlpPolicy", dataset=pendulum_small.id)


# --- selection metrics ---
def test_rank_correlation_regret_and_error_against_values_by_hand():
    truth = [10.0, 20.0, 30.0, 40.0]
    assert spearman([1, 2, 3, 4], truth) == pytest.approx(1.0)
    assert spearman([4, 3, 2, 1], truth) == pytest.approx(-1.0)
    # Ranks [2, 1, 4, 3] against [1, 2, 3, 4]: 1 - 6 * (1 + 1 + 1 + 1) / (4 * 15) = 0.6.
    assert spearman([2, 1, 4, 3], truth) == pytest.approx(0.6)
    assert np.isnan(spearman([1, 1, 1, 1], truth))
    assert regret_at_k([2, 1, 4, 3], truth, 1) == pytest.approx(10.0)  # picks 30 of a best 40
    assert regret_at_k([2, 1, 4, 3], truth, 2) == pytest.approx(0.0)
    assert regret_at_k([5, 5, 5, 5], truth, 1) == pytest.approx(30.0)  # a constant estimate gets the worst of a tie
    assert absolute_error([12, 18, 30, 45], truth) == pytest.approx((2 + 2 + 0 + 5) / 4)


def test_the_bandit_finds_one_clearly_best_candidate():
    rng = np.random.default_rng(0)
    rollouts = rng.normal(0.0, 1.0, (6, 50))
    rollouts[3] += 5.0  # candidate 3 is clearly best
    scores = bandit_curve(rollouts, max_pulls=60, n_trials=300, seed=1)
    true_means = rollouts.mean(axis=1)
    assert scores.shape == (300, 60)
    assert scores[:, -1].mean() == pytest.approx(true_means[3], abs=1e-9)  # every trial recommends it by 60 pulls
    assert scores[:, 0].mean() < true_means[3] - 2.0  # after one pull, it is a guess
    summary = bandit_summary(scores, n_bootstrap=200)
    assert summary["low"][0] <= summary["mean"][0] <= summary["high"][0]
    assert summary["pulls"].tolist() == list(range(1, 61))


def test_the_callback_counts_timesteps_and_goes_on_after_load(pendulum_small, tmp_path):
    log = str(tmp_path / "ope")
    model = IQL("MlpPolicy", None, dataset=pendulum_small.id, offline_steps=50, validation_fraction=0.2, seed=1,
                batch_size=64)  # fmt: skip
    model.learn(25, callback=OfflineEvaluationCallback(eval_freq=10, log_path=log))
    model.save(tmp_path / "iql.zip")
    loaded = IQL.load(tmp_path / "iql.zip")
    loaded.learn(20, reset_num_timesteps=False, callback=OfflineEvaluationCallback(eval_freq=10, log_path=log))
    saved = np.load(tmp_path / "ope" / "offline_evaluations.npz")
    assert saved["timesteps"].tolist() == [10, 20, 30, 40]  # at multiples of 10, the first run's kept
    assert len(saved["td_error"]) == 4


def test_the_bandit_pulls_every_arm_first_whatever_the_scale():
    rng = np.random.default_rng(0)
    rollouts = 1e7 * rng.normal(0.0, 1.0, (5, 30))
    rollouts[2] += 5e7
    scores = bandit_curve(rollouts, max_pulls=40, n_trials=100, seed=0)
    assert scores[:, -1].mean() == pytest.approx(rollouts[2].mean())


def _action_paid_data() -> OfflineData:
    """Discrete(2) data of 300 ten-step episodes, random actions; the state is the time (t / 10), action 0 pays 1 and
    action 1 pays 0.5, and the episode terminates after its tenth step whatever the actions."""
    rng = np.random.default_rng(0)
    obs_space, act_space = spaces.Box(-np.inf, np.inf, (1,), np.float32), spaces.Discrete(2)
    layout = PackedLayout.of(obs_space, act_space)
    n = 3000
    packed = np.zeros((n, layout.width), np.float32)
    cols = layout.fields(packed)
    t = np.tile(np.arange(10), n // 10)
    cols["observations"][:, 0] = t / 10
    cols["next_observations"][:, 0] = (t + 1) / 10
    cols["actions"][:, 0] = rng.integers(0, 2, n)
    cols["rewards"][:] = np.where(cols["actions"][:, 0] == 0, 1.0, 0.5)
    cols["terminations"][t == 9] = 1.0
    return OfflineData(packed, np.arange(10, n + 1, 10), obs_space, act_space, "tests/action-paid")


@pytest.mark.parametrize("action, reward", [(0, 1.0), (1, 0.5)])
def test_discrete_fqe_estimates_a_fixed_policy_s_return(action, reward, tmp_path):
    """FQE with one output per action, for a Discrete policy (a DiscreteCQL whose Q prefers ``action`` everywhere):
    within 5 % of ``reward * sum_{t<10} 0.99^t`` from random data. Measured (seed 0): 9.561 for 9.562 at action 0,
    4.785 for 4.781 at action 1."""
    from sb3_offline.discrete import DiscreteCQL

    data = _action_paid_data()
    model = DiscreteCQL("MlpPolicy", None, dataset=data, offline_steps=0, seed=0)
    with th.no_grad():  # a constant greedy action: the last layer's weights zero, its bias preferring `action`
        last = model.policy.q_net.q_net[-1]
        last.weight.zero_()
        last.bias.copy_(th.tensor([1.0, 0.0] if action == 0 else [0.0, 1.0]))
    fqe = FQE(model, dataset=data, offline_steps=2000, gamma=0.99, learning_rate=1e-3, seed=0,
              policy_kwargs={"net_arch": [64, 64]})  # fmt: skip
    fqe.learn()
    truth = reward * sum(0.99**t for t in range(10))
    print(f"discrete FQE, action {action}: {fqe.estimate_return():.3f} for {truth:.3f}")
    assert fqe.estimate_return() == pytest.approx(truth, rel=0.05)
    assert (fqe.predict(data.observations[:5], deterministic=True)[0] == action).all()
    fqe.save(tmp_path / "fqe.zip")
    loaded = FQE.load(tmp_path / "fqe.zip", dataset=data)  # data built in code is passed again
    assert loaded.estimate_return() == pytest.approx(fqe.estimate_return(), rel=1e-6)


def test_fqe_is_imported_as_d3rlpy_users_write_it():
    from sb3_offline import ope

    assert ope.FQE is FQE and "FQE" in ope.__all__
