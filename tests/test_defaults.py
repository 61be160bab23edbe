"""The defaults and settings around the losses: random streams, a shared dataset left alone, observation
normalization on with a dataset, reward scaling in the buffer, and the dataset's own env in the CLI."""

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from algorithms import IDS, MODEL_LIST, ONLINE_IDS, ONLINE_LIST
from stable_baselines3.common.logger import configure

from sb3_offline import CQL, IQL, CalQL
from sb3_offline.common.buffers import OfflineReplayBuffer, discounted_returns_to_go
from sb3_offline.common.dataset_binding import reward_normalizer
from sb3_offline.datasets import load_offline_data


def _buffer(data, seed):
    return OfflineReplayBuffer(10, data.observation_space, data.action_space, "cpu", offline_data=data, seed=seed)


# --- 1. the buffer's random stream ---
def test_unseeded_buffers_draw_different_batches(toy_dataset):
    data = load_offline_data(toy_dataset.id)
    draws = [th.randint(1000, (8,), generator=_buffer(data, None).generator).tolist() for _ in range(3)]
    assert draws[0] != draws[1] != draws[2]


def test_a_seeded_buffer_repeats_itself_and_does_not_share_the_weights_stream(toy_dataset):
    data = load_offline_data(toy_dataset.id)
    a, b = (th.randint(1000, (8,), generator=_buffer(data, 3).generator).tolist() for _ in range(2))
    assert a == b
    th.manual_seed(3)  # what SB3's set_random_seed(3) does before the weights are initialised
    assert th.randint(1000, (8,)).tolist() != a
    other = _buffer(data, 3)
    assert th.randint(1000, (8,), generator=other.count_generator).tolist() != a


@pytest.mark.parametrize(("cls", "kwargs"), MODEL_LIST, ids=IDS)
def test_unseeded_models_sample_different_batches(cls, kwargs, toy_dataset):
    batches = []
    for _ in range(2):
        model = cls("MlpPolicy", None, dataset=toy_dataset.id, offline_steps=1, **kwargs)
        batches.append(model.replay_buffer.sample(16).observations)
    assert not th.equal(*batches)


# --- 2. a shared OfflineData is never written to ---
def test_models_sharing_one_offline_data_keep_their_own_returns(toy_dataset):
    data = load_offline_data(toy_dataset.id)
    before = data.packed.copy()
    far = CalQL("MlpPolicy", None, dataset=data, gamma=0.99, offline_steps=1, batch_size=8, n_actions=2)
    near = CalQL("MlpPolicy", None, dataset=data, gamma=0.5, offline_steps=1, batch_size=8, n_actions=2,
                 sparse_reward=0.0, reward_scale=2.0)  # fmt: skip
    np.testing.assert_array_equal(data.packed[:, :-1], before[:, :-1])
    assert np.isnan(data.mc_returns).all()  # the loader's placeholder: only the buffers fill returns in
    for model, gamma, scale in ((far, 0.99, 1.0), (near, 0.5, 2.0)):
        expected = discounted_returns_to_go(data.rewards * scale, data.episode_ends, gamma)
        column = model.replay_buffer.fields(model.replay_buffer.offline)["mc_returns"].numpy()
        np.testing.assert_allclose(column, expected, rtol=1e-6)
    assert not np.shares_memory(far.replay_buffer.offline.numpy(), data.packed)


# --- observation normalization: on when there is a dataset ---
@pytest.mark.parametrize(("cls", "kwargs"), ONLINE_LIST, ids=ONLINE_IDS)
def test_observations_are_normalized_by_default_with_a_dataset(cls, kwargs, toy_dataset):
    data = load_offline_data(toy_dataset.id)
    model = cls("MlpPolicy", None, dataset=data, offline_steps=1, **kwargs)
    assert model.normalize_observations is True
    extractor = model.policy.features_extractor
    mean, std = data.observation_stats()
    np.testing.assert_allclose(extractor.obs_mean.cpu().numpy(), mean, rtol=1e-6)
    np.testing.assert_allclose(extractor.obs_std.cpu().numpy(), std, rtol=1e-6)
    off = cls("MlpPolicy", None, dataset=data, offline_steps=1, normalize_observations=False, **kwargs)
    assert off.normalize_observations is False
    assert th.equal(off.policy.features_extractor.obs_mean, th.zeros_like(off.policy.features_extractor.obs_mean))


@pytest.mark.parametrize(("cls", "kwargs"), MODEL_LIST[:1] + MODEL_LIST[-1:], ids=IDS[:1] + IDS[-1:])
def test_online_only_models_do_not_normalize(cls, kwargs):
    model = cls("MlpPolicy", "Pendulum-v1", offline_steps=0, online_steps=10, **kwargs)
    assert model.normalize_observations is False


def test_normalize_observations_is_checked(toy_dataset):
    with pytest.raises(ValueError, match="normalize_observations"):
        IQL("MlpPolicy", None, dataset=toy_dataset.id, normalize_observations="yes")


# --- reward scaling, in the buffer, offline and online alike ---
@pytest.mark.parametrize(("cls", "kwargs"), ONLINE_LIST, ids=ONLINE_IDS)
def test_reward_scale_and_bias_apply_to_offline_and_online_rows(cls, kwargs, toy_dataset):
    data = load_offline_data(toy_dataset.id)
    model = cls("MlpPolicy", None, dataset=data, offline_steps=1, reward_scale=10.0, reward_bias=-5.0, **kwargs)
    rb = model.replay_buffer
    np.testing.assert_allclose(rb.fields(rb.offline)["rewards"].numpy(), data.rewards * 10.0 - 5.0, rtol=1e-6)
    rb.complete_episodes = False
    obs = np.zeros((1, *data.observation_space.shape), np.float32)
    rb.add(obs, obs, np.zeros((1, *data.action_space.shape), np.float32), np.array([2.0]), np.array([True]), [{}])
    assert rb.fields(rb.online[:1])["rewards"].item() == pytest.approx(15.0)
    assert rb.fields(rb.online[:1])["mc_returns"].item() == pytest.approx(15.0)  # returns from stored rewards


def test_normalize_reward_is_corl_s_factor_and_is_saved(toy_dataset, tmp_path):
    data = load_offline_data(toy_dataset.id)
    returns = data.episode_returns()
    factor = 1000.0 / (returns.max() - returns.min())
    assert reward_normalizer(data) == pytest.approx(factor)
    model = IQL("MlpPolicy", None, dataset=data, offline_steps=1, batch_size=8, normalize_reward=True, reward_bias=-1.0)
    stored = model.replay_buffer.fields(model.replay_buffer.offline)["rewards"].numpy()
    np.testing.assert_allclose(stored, data.rewards * factor - 1.0, rtol=1e-5)
    model.set_logger(configure(None, []))
    model.learn()
    model.save(tmp_path / "m")
    loaded = IQL.load(tmp_path / "m")
    assert loaded.reward_normalizer == pytest.approx(factor) and loaded.reward_bias == -1.0
    loaded._ensure_offline_data()
    rb = loaded.replay_buffer
    np.testing.assert_allclose(rb.fields(rb.offline)["rewards"].numpy(), stored)
    obs = np.zeros((1, *data.observation_space.shape), np.float32)
    rb.add(obs, obs, np.zeros((1, *data.action_space.shape), np.float32), np.array([2.0]), np.array([False]), [{}])
    assert rb.fields(rb.online[:1])["rewards"].item() == pytest.approx(2.0 * factor - 1.0, rel=1e-5)  # online rows too


def test_normalize_reward_needs_a_dataset():
    with pytest.raises(ValueError, match="normalize_reward"):
        IQL("MlpPolicy", "Pendulum-v1", offline_steps=0, online_steps=10, normalize_reward=True)


def test_sparse_reward_rule_is_in_the_env_s_units(toy_dataset):
    data = load_offline_data(toy_dataset.id)
    rb = OfflineReplayBuffer(10, data.observation_space, data.action_space, "cpu", gamma=0.5, sparse_reward=0.0,
                             reward_scale=10.0, reward_bias=-5.0)  # fmt: skip
    obs = np.zeros((1, *data.observation_space.shape), np.float32)
    act = np.zeros((1, *data.action_space.shape), np.float32)
    for done in (False, True):  # an episode of failures (reward 0 in the env, -5 stored)
        rb.add(obs, obs, act, np.array([0.0]), np.array([done]), [{}])
    np.testing.assert_allclose(rb.fields(rb.online[:2])["mc_returns"].numpy(), [-10.0, -10.0])  # -5 / (1 - 0.5)


# --- Cal-QL: online rows wait for their episode's end ---
def test_calql_holds_online_rows_until_the_episode_ends(toy_dataset):
    model = CalQL("MlpPolicy", None, dataset=toy_dataset.id, offline_steps=1, batch_size=8, n_actions=2, gamma=0.5)
    rb = model.replay_buffer
    obs = np.zeros((1, *rb.observation_space.shape), np.float32)
    act = np.zeros((1, *rb.action_space.shape), np.float32)
    for t, done in enumerate((False, False, True)):
        rb.add(obs, obs, act, np.array([1.0]), np.array([done]), [{}])
        assert rb.n_online == (3 if done else 0) and rb.n_pending == (0 if done else t + 1)
    np.testing.assert_allclose(rb.fields(rb.online[:3])["mc_returns"].numpy(), [1.75, 1.5, 1.0])
    assert all(rb.sample(8).mc_returns.isfinite())
    assert CQL("MlpPolicy", None, dataset=toy_dataset.id, batch_size=8).replay_buffer.complete_episodes is False


# --- 3. the CLI evaluates and fine-tunes in the dataset's own env ---
def test_cli_uses_the_dataset_s_env_kwargs_and_step_limit(minari_root, tmp_path):
    import json
    import os
    import subprocess
    import sys

    import yaml

    from sb3_offline.datasets import collect_dataset

    env = gym.make("Pendulum-v1", g=4.0, max_episode_steps=40)
    ds = collect_dataset("tests/pendulum/g4-short-v0", env, "random", n_steps=400, seed=0, overwrite=True)
    command = [sys.executable, "-m", "sb3_offline.cli", "train", "--algo", "iql", "--dataset", ds.id, "--threads", "1",
               "--offline-steps", "20", "--online-steps", "45", "--eval-freq", "1000", "--eval-episodes", "2",
               "--no-progress", "-f", str(tmp_path), "-params", "batch_size:16"]  # fmt: skip
    out = subprocess.run(command, capture_output=True, text=True, env={**os.environ, "OMP_NUM_THREADS": "1"})
    assert out.returncode == 0, out.stderr
    (folder,) = [line.removeprefix("run folder: ") for line in out.stdout.splitlines() if line.startswith("run folder: ")]
    config = yaml.safe_load(open(f"{folder}/config.yml"))
    for key in ("env_spec", "eval_env_spec"):
        assert config[key]["kwargs"] == {"g": 4.0} and config[key]["max_episode_steps"] == 40
    result = json.load(open(f"{folder}/result.json"))
    assert result["episode_lengths"] == [40, 40]  # the dataset's limit (Pendulum-v1 alone: 200)
    model_file = f"{folder}/Pendulum-v1.zip"  # RL Zoo's naming: <env>.zip
    evaluate = [
        sys.executable,
        "-m",
        "sb3_offline.cli",
        "evaluate",
        "--algo",
        "iql",
        "--model",
        model_file,
        "--n-episodes",
        "1",
    ]
    out = subprocess.run(evaluate, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout.strip().splitlines()[-1])["episode_lengths"] == [40]


def test_an_episode_cut_by_an_env_reset_ends_there(pendulum_small):
    """A new ``learn()`` resets the env: the held rows of the interrupted episode are added as an episode that ends
    there, and the next episode's rows never join it."""
    env = gym.make("Pendulum-v1", max_episode_steps=10)
    model = CalQL("MlpPolicy", env, dataset=pendulum_small.id, offline_steps=0, batch_size=8, n_actions=2, gamma=0.5,
                  policy_kwargs={"net_arch": [8]})  # fmt: skip
    model.learn(5)
    rb = model.replay_buffer
    assert (rb.n_online, rb.n_pending) == (0, 5)
    model.learn(10)
    assert (rb.n_online, rb.n_pending) == (15, 0)
    rows = rb.fields(rb.online[:15])
    rewards = rows["rewards"].numpy()
    expected = np.r_[
        discounted_returns_to_go(rewards[:5], np.array([5]), 0.5), discounted_returns_to_go(rewards[5:], np.array([10]), 0.5)
    ]
    np.testing.assert_allclose(rows["mc_returns"].numpy(), expected, rtol=1e-5)


def test_held_episodes_of_several_envs_and_longer_than_the_buffer(toy_dataset):
    data = load_offline_data(toy_dataset.id)
    rb = OfflineReplayBuffer(4, data.observation_space, data.action_space, "cpu", n_envs=2, gamma=1.0,
                             complete_episodes=True)  # fmt: skip
    obs = np.zeros((2, *data.observation_space.shape), np.float32)
    act = np.zeros((2, *data.action_space.shape), np.float32)
    rb.add(obs, obs, act, np.array([1.0, 10.0]), np.array([False, False]), [{}, {}])
    rb.add(obs, obs, act, np.array([2.0, 20.0]), np.array([True, False]), [{}, {}])
    assert (rb.n_online, rb.n_pending) == (2, 2)
    np.testing.assert_allclose(rb.fields(rb.online[:2])["mc_returns"].numpy(), [3.0, 2.0])  # env 0's episode alone
    for step in range(4):  # env 1's episode reaches 6 rows, more than the 4 the FIFO holds: its last 4 stay
        rb.add(obs, obs, act, np.array([0.0, 30.0 + step]), np.array([False, step == 3]), [{}, {}])
    assert (rb.n_online, rb.n_pending, rb.n_added, rb.pos) == (4, 4, 8, 0)  # env 0's new episode is still held
    stored = rb.fields(rb.online)
    order = np.argsort(stored["rewards"].numpy())
    np.testing.assert_allclose(stored["rewards"].numpy()[order], [30.0, 31.0, 32.0, 33.0])
    np.testing.assert_allclose(stored["mc_returns"].numpy()[order], [126.0, 96.0, 65.0, 33.0])


def test_a_cql_model_saved_before_the_reference_networks_still_loads(pendulum_small, tmp_path):
    import json
    import zipfile

    old = CQL("MlpPolicy", None, dataset=pendulum_small.id, batch_size=8, n_actions=2, seed=0,
              policy_kwargs={"net_arch": [16], "orthogonal_init": False, "log_std_offset": None})  # fmt: skip
    old.save(tmp_path / "new-format.zip")
    with zipfile.ZipFile(tmp_path / "new-format.zip") as source, zipfile.ZipFile(tmp_path / "old.zip", "w") as target:
        for item in source.infolist():
            content = source.read(item)
            if item.filename == "data":  # as an earlier version wrote it: only the user's policy_kwargs
                data = json.loads(content)
                drop = ("orthogonal_init", "log_std_offset")
                data["policy_kwargs"] = {k: v for k, v in data["policy_kwargs"].items() if k not in drop}
                content = json.dumps(data)
            target.writestr(item, content)
    with pytest.warns(UserWarning, match="earlier sb3-offline"):
        loaded = CQL.load(tmp_path / "old.zip")
    assert loaded.actor.log_std_multiplier is None
    obs = np.zeros((4, 3), np.float32)
    np.testing.assert_allclose(loaded.predict(obs, deterministic=True)[0], old.predict(obs, deterministic=True)[0])


def test_afu_output_layers_keep_gain_one(toy_dataset):
    from sb3_offline import AFU

    model = AFU("MlpPolicy", None, dataset=toy_dataset.id, batch_size=8, policy_kwargs={"net_arch": [16, 16]})
    for member in model.critic.q_net[-1].weight:  # [16, 1] per member, orthogonal with gain 1
        assert member.norm().item() == pytest.approx(1.0, rel=1e-4)
    hidden = model.actor.latent_pi[2].weight
    th.testing.assert_close(hidden @ hidden.T, 2.0 * th.eye(16), atol=1e-4, rtol=0)
