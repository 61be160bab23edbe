import numpy as np
import pytest
import torch as th

from sb3_offline.common.buffers import OfflineReplayBuffer
from sb3_offline.datasets import load_offline_data


@pytest.fixture()
def buffer(toy_dataset):
    data = load_offline_data(toy_dataset.id)
    return OfflineReplayBuffer(
        100, data.observation_space, data.action_space, "cpu", offline_data=data, gamma=0.9, seed=0
    ), data


def _add(rb, n, done_at=(), offset=100.0):
    for t in range(n):
        obs = np.full((1, 2), offset + t, np.float32)
        done = np.array([t in done_at])
        infos = [{"TimeLimit.truncated": False}]
        rb.add(obs, obs + 1, np.zeros((1, 1), np.float32), np.array([1.0]), done, infos)


def test_sample_returns_dataset_rows_as_tensors(buffer):
    rb, data = buffer
    batch = rb.sample(64)
    assert isinstance(batch.observations, th.Tensor) and batch.observations.shape == (64, 2)
    assert batch.rewards.shape == batch.dones.shape == batch.mc_returns.shape == (64, 1)
    rows = {tuple(r) for r in data.packed[:, :7].tolist()}  # obs, next_obs, action, reward, terminated
    packed = th.cat([batch.observations, batch.next_observations, batch.actions, batch.rewards, batch.dones], 1)
    for row in packed.tolist():
        assert tuple(row) in rows
    # dones are terminations only: a truncation bootstraps.
    assert set(batch.dones.flatten().tolist()) <= {0.0, 1.0}


def test_offline_mc_returns_are_per_episode(buffer):
    rb, data = buffer
    start, end = 0, int(data.episode_ends[0])
    r = data.rewards[start:end].astype(np.float64)
    expected = [sum(0.9**k * r[t + k] for k in range(end - t)) for t in range(end - start)]
    np.testing.assert_allclose(rb.offline[start:end, -1].numpy(), expected, rtol=1e-5)


def test_mixing_ratio_holds_in_every_batch(toy_dataset):
    data = load_offline_data(toy_dataset.id)
    rb = OfflineReplayBuffer(
        50, data.observation_space, data.action_space, "cpu", offline_data=data, mixing_ratio=0.25, seed=0
    )
    _add(rb, 20)
    for _ in range(20):
        obs = rb.sample(64).observations[:, 0]
        assert int((obs >= 100).sum()) == 48  # online rows are marked by observations >= 100


def test_union_sampling_is_proportional(toy_dataset):
    data = load_offline_data(toy_dataset.id)
    rb = OfflineReplayBuffer(1000, data.observation_space, data.action_space, "cpu", offline_data=data, seed=0)
    _add(rb, 500)
    online = np.mean([(rb.sample(256).observations[:, 0] >= 100).float().mean().item() for _ in range(50)])
    assert abs(online - 0.5) < 0.03


def test_online_fifo_and_mc_returns_when_episode_ends(toy_dataset):
    data = load_offline_data(toy_dataset.id)
    rb = OfflineReplayBuffer(8, data.observation_space, data.action_space, "cpu", offline_data=data, gamma=0.5, seed=0)
    _add(rb, 3)
    assert th.isinf(rb.online[:3, -1]).all()  # episode still running: unknown
    _add(rb, 1, done_at=(0,), offset=103.0)
    np.testing.assert_allclose(rb.online[:4, -1].numpy(), [1 + 0.5 + 0.25 + 0.125, 1 + 0.5 + 0.25, 1.5, 1.0])
    _add(rb, 6, offset=200.0)
    assert rb.n_online == 8 and rb.full
    assert rb.online[0, 0] == 204.0 and rb.online[1, 0] == 205.0  # oldest rows overwritten first
    assert rb.size() == len(data) + 8


def test_timeouts_are_not_terminations(toy_dataset):
    data = load_offline_data(toy_dataset.id)
    rb = OfflineReplayBuffer(8, data.observation_space, data.action_space, "cpu", seed=0)
    obs = np.zeros((1, 2), np.float32)
    rb.add(obs, obs, np.zeros((1, 1)), np.array([1.0]), np.array([True]), [{"TimeLimit.truncated": True}])
    rb.add(obs, obs, np.zeros((1, 1)), np.array([1.0]), np.array([True]), [{}])
    f = rb.fields(rb.online[:2])
    assert f["terminations"].tolist() == [0.0, 1.0] and f["truncations"].tolist() == [1.0, 0.0]


def test_seeded_sampling_is_reproducible(toy_dataset):
    data = load_offline_data(toy_dataset.id)
    a = OfflineReplayBuffer(8, data.observation_space, data.action_space, "cpu", offline_data=data, seed=5)
    b = OfflineReplayBuffer(8, data.observation_space, data.action_space, "cpu", offline_data=data, seed=5)
    assert th.equal(a.sample(32).observations, b.sample(32).observations)


def test_save_and_load_replay_buffer(tmp_path, toy_dataset):
    from sb3_offline import IQL

    model = IQL("MlpPolicy", "ToyWalk-v0", dataset=toy_dataset.id, offline_steps=5, seed=0)
    model.learn(20)
    model.save_replay_buffer(tmp_path / "rb.pkl")
    other = IQL("MlpPolicy", "ToyWalk-v0", dataset=toy_dataset.id, offline_steps=5, seed=1)
    other.load_replay_buffer(tmp_path / "rb.pkl")
    assert isinstance(other.replay_buffer, OfflineReplayBuffer)
    assert th.equal(other.replay_buffer.online, model.replay_buffer.online)
    assert th.equal(other.replay_buffer.offline, model.replay_buffer.offline)
    assert th.equal(other.replay_buffer.sample(16).observations, model.replay_buffer.sample(16).observations)
