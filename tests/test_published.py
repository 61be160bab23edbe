"""Published Minari datasets beyond MuJoCo: dict (goal-conditioned) observations, the hdf5 fast path and its
fallback, download=True, normalized scores through Minari, and record_infos.

ToyGoal-v0 (tests/toy_env.py) stands in for PointMaze: Dict observations {observation: Box(4), achieved_goal: Box(2),
desired_goal: Box(2)}, Box(2) actions, reward -distance, 50 steps. No test reaches a network.
"""

import dataclasses
import shutil

import gymnasium as gym
import h5py
import minari
import minari.storage.hosting
import numpy as np
import pytest
import torch as th
from algorithms import MODEL_LIST
from gymnasium import spaces
from stable_baselines3.common.callbacks import EvalCallback
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.vec_env import DummyVecEnv

from sb3_offline import CQL, EDAC, IQL
from sb3_offline.datasets import (
    DatasetError,
    DatasetNotFoundError,
    FlattenGoalObservation,
    VecFlattenGoalObservation,
    collect_dataset,
    flat_observation_space,
    flatten_keys,
    flatten_observation,
    load_offline_data,
    loading,
    normalized_score,
    open_dataset,
)
from sb3_offline.datasets.checks import check_spaces
from sb3_offline.datasets.collect import _datasets_path
from sb3_offline.datasets.on_disk import dataset_folder

if "ToyGoal-v0" not in gym.registry:
    gym.register("ToyGoal-v0", entry_point="toy_env:ToyGoalEnv", max_episode_steps=50)

GOAL_ID = "tests/toygoal/random-v0"
KWARGS = {cls: kwargs for cls, kwargs in MODEL_LIST}


@pytest.fixture(scope="module")
def box_dataset(minari_root):
    """A Box-observation dataset (ToyWalk, random policy) to compare with."""
    return collect_dataset("tests/toywalk/published-v0", "ToyWalk-v0", "random", n_steps=300, seed=1).id


@pytest.fixture(scope="module")
def goal_dataset(minari_root):
    """400 random ToyGoal transitions (dict observations), with reference scores."""
    return collect_dataset(GOAL_ID, "ToyGoal-v0", "random", n_steps=400, seed=0, ref_min_score=-60.0, ref_max_score=-5.0)


def _vec(n_envs):
    """A DummyVecEnv of raw ToyGoal envs: dict observations batched per key."""
    venv = DummyVecEnv([lambda: gym.make("ToyGoal-v0")] * n_envs)
    venv.seed(0)
    return venv


def _goal_space():
    return gym.make("ToyGoal-v0").observation_space


# --- the flattening order ---


def test_flattening_order_and_space():
    space = _goal_space()
    assert flatten_keys(space) == ("observation", "desired_goal")  # achieved_goal dropped
    flat = flat_observation_space(space)
    assert flat.shape == (6,) and flat.dtype == np.float32
    obs = space.sample()
    row = flatten_observation(space, obs)
    expected = np.concatenate([obs["observation"], obs["desired_goal"]]).astype(np.float32)
    np.testing.assert_array_equal(row, expected)
    assert row.dtype == np.float32 and row.shape == (6,)
    # a batch (dict of arrays with a leading batch dimension, as a VecEnv gives it)
    batch = {key: np.stack([o[key] for o in (obs, space.sample(), space.sample())]) for key in space.spaces}
    rows = flatten_observation(space, batch)
    assert rows.shape == (3, 6)
    np.testing.assert_array_equal(rows[0], expected)
    # without an `observation` key: every key, in the space's (sorted) order; nested Dicts as gymnasium flattens them
    nested = spaces.Dict(
        {"b": spaces.Box(0, 1, (2,)), "a": spaces.Dict({"y": spaces.Box(0, 1, (1,)), "x": spaces.Box(0, 1, (3,))})}
    )
    assert flatten_keys(nested) == ("a", "b")
    sample = nested.sample()
    np.testing.assert_allclose(
        flatten_observation(nested, sample),
        np.concatenate([spaces.flatten(nested["a"], sample["a"]), spaces.flatten(nested["b"], sample["b"])]),
    )
    assert flat_observation_space(nested).shape == (6,)
    # kitchen-like: goals are Dicts of Box
    kitchen = spaces.Dict(
        {
            "observation": spaces.Box(-1, 1, (5,)),
            "achieved_goal": spaces.Dict({"kettle": spaces.Box(-1, 1, (2,)), "microwave": spaces.Box(-1, 1, (1,))}),
            "desired_goal": spaces.Dict({"kettle": spaces.Box(-1, 1, (2,)), "microwave": spaces.Box(-1, 1, (1,))}),
        }
    )
    sample = kitchen.sample()
    np.testing.assert_allclose(
        flatten_observation(kitchen, sample),
        np.concatenate([sample["observation"], sample["desired_goal"]["kettle"], sample["desired_goal"]["microwave"]]),
    )
    # a Discrete entry is one-hot, as gymnasium flattens it (MiniGrid's direction); other spaces are refused
    direction = spaces.Dict({"observation": spaces.Discrete(3, start=1)})
    assert flat_observation_space(direction) == spaces.Box(0.0, 1.0, (3,), np.float32)
    np.testing.assert_array_equal(flatten_observation(direction, {"observation": 2}), [0.0, 1.0, 0.0])
    np.testing.assert_array_equal(flatten_observation(direction, {"observation": np.array([3, 1])}), [[0, 0, 1], [1, 0, 0]])
    with pytest.raises(ValueError, match="MultiDiscrete"):
        flat_observation_space(spaces.Dict({"observation": spaces.MultiDiscrete([3, 2])}))


def test_wrappers_flatten_env_and_vecenv_observations():
    env = FlattenGoalObservation(gym.make("ToyGoal-v0"))
    raw = gym.make("ToyGoal-v0")
    assert env.observation_space == flat_observation_space(raw.observation_space)
    assert env.observation_keys == ("observation", "desired_goal")
    obs, _ = env.reset(seed=4)
    raw_obs, _ = raw.reset(seed=4)
    np.testing.assert_array_equal(obs, flatten_observation(raw.observation_space, raw_obs))
    assert env.observation_space.contains(obs)

    venv = VecFlattenGoalObservation(DummyVecEnv([lambda: gym.make("ToyGoal-v0")] * 2))
    assert venv.observation_space.shape == (6,)
    obs = venv.reset()
    assert obs.shape == (2, 6) and obs.dtype == np.float32
    for _ in range(50):  # an episode ends: SB3's terminal_observation comes flat too
        obs, _, dones, infos = venv.step(np.zeros((2, 2), np.float32))
        if dones.any():
            break
    assert dones.any()
    terminal = infos[int(np.flatnonzero(dones)[0])]["terminal_observation"]
    assert terminal.shape == (6,) and terminal.dtype == np.float32


def test_unsupported_dict_and_tuple_spaces_are_refused():
    box = spaces.Box(-1, 1, (2,))
    with pytest.raises(DatasetError, match="Tuple observations"):
        check_spaces(spaces.Tuple((box, box)), box, "Env X")
    # a small grid entry (MiniGrid's 7x7x3 symbolic view) is raveled; a MultiBinary one cannot be flattened
    check_spaces(spaces.Dict({"observation": spaces.Box(0, 255, (7, 7, 3), np.uint8)}), box, "Env X")
    with pytest.raises(DatasetError, match="cannot be flattened"):
        check_spaces(spaces.Dict({"observation": box, "desired_goal": spaces.MultiBinary(4)}), box, "Env X")
    with pytest.raises(DatasetError, match="Discrete actions"):
        check_spaces(_goal_space(), spaces.Discrete(2), "Env X")
    check_spaces(_goal_space(), box, "Env X")  # accepted


# --- loading a dict dataset ---


def test_dict_dataset_loads_in_documented_order(goal_dataset, box_dataset):
    data = load_offline_data(GOAL_ID)
    assert len(data) == 400
    assert data.observation_keys == ("observation", "desired_goal")
    assert isinstance(data.source_observation_space, spaces.Dict)
    assert data.observation_space == flat_observation_space(goal_dataset.observation_space)
    assert data.observations.shape == (400, 6) and data.observations.dtype == np.float32
    pos = 0
    for ep in goal_dataset.iterate_episodes():
        t = len(ep.rewards)
        rows = np.concatenate([ep.observations["observation"], ep.observations["desired_goal"]], axis=1).astype(np.float32)
        np.testing.assert_array_equal(data.observations[pos : pos + t], rows[:-1])
        np.testing.assert_array_equal(data.next_observations[pos : pos + t], rows[1:])
        np.testing.assert_array_equal(data.rewards[pos : pos + t], ep.rewards.astype(np.float32))
        pos += t
    assert pos == 400
    # A Box dataset records no layout.
    box = load_offline_data(box_dataset)
    assert box.observation_keys is None and box.source_observation_space is None




def _assert_same(a, b):
    np.testing.assert_array_equal(a.packed, b.packed)  # NaN (the unfilled MC returns) compare equal
    np.testing.assert_array_equal(a.episode_ends, b.episode_ends)
    assert a.observation_space == b.observation_space and a.action_space == b.action_space
    assert a.observation_keys == b.observation_keys and a.metadata == b.metadata


@pytest.mark.parametrize("kind", ["box", "dict"])
def test_fast_path_and_fallback_give_identical_data(kind, goal_dataset, box_dataset, monkeypatch):
    dataset_id = GOAL_ID if kind == "dict" else box_dataset
    used = []
    real_fast, real_public = loading._hdf5_episodes, loading._public_episodes

    def fast_path(*args):
        used.append("fast")
        yield from real_fast(*args)

    def public_api(*args):
        used.append("public")
        yield from real_public(*args)

    monkeypatch.setattr(loading, "_hdf5_episodes", fast_path)
    monkeypatch.setattr(loading, "_public_episodes", public_api)
    fast = load_offline_data(dataset_id)
    assert used == ["fast"]
    monkeypatch.setattr(loading, "_fast_path_file", lambda ds: None)  # force the public API
    public = load_offline_data(dataset_id)
    assert used == ["fast", "public"]
    _assert_same(fast, public)


class _StorageWithoutFilePath:
    """A storage that does everything Minari's does but has no ``_file_path`` (e.g. a later Minari, or arrow)."""

    def __init__(self, inner):
        self._inner = inner

    def __getattr__(self, name):
        if name == "_file_path":
            raise AttributeError(name)
        return getattr(self._inner, name)


@pytest.mark.parametrize("kind", ["box", "dict"])
def test_storage_without_file_path_uses_the_fallback(kind, goal_dataset, box_dataset, monkeypatch):
    dataset_id = GOAL_ID if kind == "dict" else box_dataset
    expected = load_offline_data(dataset_id)
    ds = minari.load_dataset(dataset_id)
    ds._data = _StorageWithoutFilePath(ds._data)
    assert not hasattr(ds.storage, "_file_path") and loading._fast_path_file(ds) is None

    def no_fast_path(*args):
        raise AssertionError("the fast path must not run without _file_path")

    monkeypatch.setattr(loading, "_hdf5_episodes", no_fast_path)
    _assert_same(load_offline_data(ds), expected)


def test_unexpected_hdf5_layout_is_not_read_by_the_fast_path(goal_dataset, minari_root):
    bad_id = "tests/toygoal/layout-v0"
    shutil.rmtree(dataset_folder(bad_id), ignore_errors=True)
    shutil.copytree(dataset_folder(GOAL_ID), dataset_folder(bad_id))
    try:
        ds = minari.load_dataset(bad_id)
        assert loading._fast_path_file(ds) is not None
        with h5py.File(ds.storage._file_path, "a") as f:
            del f["episode_0/observations/desired_goal"]
        assert loading._fast_path_file(ds) is None
        # The public API then reads the file, and the missing entry is reported.
        with pytest.raises(DatasetError, match="episode 0's observations have no 'desired_goal' entry"):
            load_offline_data(ds)
    finally:
        shutil.rmtree(dataset_folder(bad_id), ignore_errors=True)


# --- training on a dict dataset, in a dict env ---


@pytest.mark.parametrize("cls", [IQL, EDAC, CQL], ids=lambda c: c.__name__)
def test_train_predict_evaluate_save_load_in_dict_env(cls, goal_dataset, tmp_path):
    th.set_num_threads(1)
    kwargs = {**KWARGS[cls], "policy_kwargs": {"net_arch": [32, 32]}, "batch_size": 32}
    eval_callback = EvalCallback(gym.make("ToyGoal-v0"), eval_freq=40, n_eval_episodes=1, log_path=str(tmp_path), verbose=0)
    model = cls(
        "MultiInputPolicy", gym.make("ToyGoal-v0"), dataset=GOAL_ID, offline_steps=50, online_steps=50, seed=0, **kwargs
    )
    assert model.observation_space == flat_observation_space(_goal_space())
    model.learn(callback=eval_callback)
    assert model.num_timesteps == 100 and model.replay_buffer.size() > 400  # online rows joined the dataset
    assert len(eval_callback.evaluations_results) == 2

    env = gym.make("ToyGoal-v0")
    obs, _ = env.reset(seed=7)
    action, _ = model.predict(obs, deterministic=True)  # the env's own dict observation
    assert action.shape == (2,) and env.action_space.contains(action)
    flat_action, _ = model.predict(flatten_observation(env.observation_space, obs), deterministic=True)
    np.testing.assert_array_equal(action, flat_action)
    vec = _vec(2)
    batch = vec.reset()
    actions, _ = model.predict(batch, deterministic=True)
    assert actions.shape == (2, 2)
    mean, _ = evaluate_policy(model, gym.make("ToyGoal-v0"), n_eval_episodes=2, warn=False)
    assert np.isfinite(mean)

    model.save(tmp_path / "model.zip")
    loaded = cls.load(tmp_path / "model.zip", env=gym.make("ToyGoal-v0"))
    assert loaded.observation_space == model.observation_space
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], action)
    np.testing.assert_array_equal(loaded.predict(batch, deterministic=True)[0], actions)
    without_env = cls.load(tmp_path / "model.zip")
    np.testing.assert_array_equal(without_env.predict(obs, deterministic=True)[0], action)
    without_env.set_env(_vec(1))
    assert without_env.env.observation_space.shape == (6,)
    loaded.learn(20, reset_num_timesteps=False)  # online again after load, in the dict env
    # A model trained on dict observations can collect a dict dataset (predict takes the env's dicts).
    collected = collect_dataset(f"tests/toygoal/{cls.__name__.lower()}-v0", "ToyGoal-v0", loaded, n_episodes=1, overwrite=True)
    assert collected.total_episodes == 1


@pytest.mark.parametrize("cls,kwargs", MODEL_LIST, ids=[f"{c.__name__}{i}" for i, (c, _) in enumerate(MODEL_LIST)])
def test_multi_input_policy_alias_works_for_every_algorithm(cls, kwargs, goal_dataset):
    th.set_num_threads(1)
    assert cls.policy_aliases["MultiInputPolicy"] is cls.policy_aliases["MlpPolicy"]
    model = cls("MultiInputPolicy", _vec(1), dataset=GOAL_ID, offline_steps=5, **kwargs)
    model.learn(8)  # 5 offline steps, 3 online in a dict VecEnv
    assert model.predict(gym.make("ToyGoal-v0").reset(seed=0)[0])[0].shape == (2,)


def test_offline_only_model_from_dict_dataset_predicts_dict_observations(goal_dataset, box_dataset):
    model = IQL("MlpPolicy", None, dataset=GOAL_ID, offline_steps=5, batch_size=32, policy_kwargs={"net_arch": [32, 32]})
    model.learn()
    assert model.source_observation_space == goal_dataset.observation_space
    obs, _ = gym.make("ToyGoal-v0").reset(seed=0)
    assert model.predict(obs)[0].shape == (2,)
    box_model = IQL("MlpPolicy", None, dataset=box_dataset, batch_size=32)
    with pytest.raises(ValueError, match="dict observation"):
        box_model.predict(obs)


def test_env_with_other_dict_entries_is_refused(goal_dataset):
    base = gym.make("ToyGoal-v0")
    other = spaces.Dict({"a": spaces.Box(-np.inf, np.inf, (4,)), "b": spaces.Box(-np.inf, np.inf, (2,))})
    env = gym.wrappers.TransformObservation(base, lambda o: {"a": o["observation"], "b": o["desired_goal"]}, other)
    with pytest.raises(DatasetError, match="dict observations flattened"):
        IQL("MlpPolicy", env, dataset=GOAL_ID, batch_size=32)


# --- download=True ---


def test_download_flag_reaches_minari(minari_root, monkeypatch, tmp_path):
    remote_id = "tests/remote/toywalk-v0"
    shutil.rmtree(dataset_folder(remote_id), ignore_errors=True)
    with _datasets_path(str(tmp_path)):  # "the server": a datasets root of its own
        collect_dataset(remote_id, "ToyWalk-v0", "random", n_steps=30, seed=0)
    downloads, loads = [], []

    def fake_download(dataset_id, force_download=False):  # what Minari's load_dataset(download=True) calls
        downloads.append(dataset_id)
        shutil.copytree(tmp_path / dataset_id, dataset_folder(dataset_id))

    real_load = minari.load_dataset

    def spy_load(dataset_id, download=False):
        loads.append(download)
        return real_load(dataset_id, download=download)

    monkeypatch.setattr(minari.storage.hosting, "download_dataset", fake_download)
    monkeypatch.setattr(minari, "load_dataset", spy_load)
    with pytest.raises(DatasetNotFoundError, match="download=True"):
        load_offline_data(remote_id)  # the default never downloads
    assert downloads == [] and loads == []
    data = load_offline_data(remote_id, download=True)
    assert downloads == [remote_id] and loads == [True] and len(data) == 30
    # On disk now: opened without downloading again.
    assert open_dataset(remote_id, download=True).id == remote_id
    assert downloads == [remote_id] and loads == [True, False]


class ConnectError(Exception):
    """Stands for httpx's ConnectError (what Minari's Hugging Face remote raises without a network)."""


ConnectError.__module__ = "httpx"


@pytest.mark.parametrize(
    "error", [ConnectionError("Name or service not known"), ConnectError("[Errno -2] Name or service not known")]
)
def test_unreachable_server_gives_a_clear_error(error, minari_root, monkeypatch):
    def unreachable(dataset_id, force_download=False):
        raise error

    monkeypatch.setattr(minari.storage.hosting, "download_dataset", unreachable)
    with pytest.raises(DatasetError) as info:
        load_offline_data("D4RL/pointmaze/umaze-v2", download=True)
    message = str(info.value)
    assert "could not be reached" in message and "minari download D4RL/pointmaze/umaze-v2" in message
    assert "MINARI_DATASETS_PATH" in message


def test_id_unknown_to_the_server_is_not_found(minari_root, monkeypatch):
    def unknown(dataset_id, force_download=False):
        raise ValueError(f"Couldn't find any version for dataset {dataset_id} in the remote Farama server.")

    monkeypatch.setattr(minari.storage.hosting, "download_dataset", unknown)
    with pytest.raises(DatasetNotFoundError, match="remote Farama server"):
        open_dataset("nobody/nothing/none-v0", download=True)


# --- normalized_score through Minari ---


def test_normalized_score_delegates_to_minari(goal_dataset, monkeypatch):
    calls = []
    real = minari.get_normalized_score

    def spy(dataset, returns):
        calls.append(dataset)
        return real(dataset, returns)

    monkeypatch.setattr(minari, "get_normalized_score", spy)
    np.testing.assert_allclose(normalized_score(GOAL_ID, [-60.0, -32.5, -5.0]), [0.0, 50.0, 100.0])
    assert calls[-1].id == GOAL_ID
    data = load_offline_data(GOAL_ID)
    assert normalized_score(data, -5.0) == pytest.approx(100.0)
    assert isinstance(normalized_score(data, -5.0), float)
    # An OfflineData whose dataset is not on disk: Minari's formula on the reference scores it was loaded with.
    detached = dataclasses.replace(data, dataset_id="gone/toygoal/random-v0")
    assert normalized_score(detached, -32.5) == pytest.approx(50.0)
    assert len(calls) == 4
    with pytest.raises(DatasetError, match="no reference scores"):
        normalized_score(dataclasses.replace(data, dataset_id=None, metadata={}), 1.0)
    with pytest.raises(DatasetError, match="equal reference scores"):
        normalized_score(dataclasses.replace(data, dataset_id=None, metadata={"ref_min_score": 1, "ref_max_score": 1}), 1.0)


# --- record_infos ---


def test_record_infos_only_when_asked(minari_root):
    plain = collect_dataset("tests/toygoal/noinfos-v0", "ToyGoal-v0", n_steps=60, seed=0, overwrite=True)
    assert all(not ep.infos for ep in plain.iterate_episodes())
    with_infos = collect_dataset("tests/toygoal/infos-v0", "ToyGoal-v0", n_steps=60, seed=0, overwrite=True, record_infos=True)
    for ep in with_infos.iterate_episodes():
        assert set(ep.infos) == {"success"}
        assert len(ep.infos["success"]) == len(ep.rewards) + 1  # the reset's info, then every step's
    # The data itself is the same either way.
    np.testing.assert_array_equal(load_offline_data(plain.id).packed, load_offline_data(with_infos.id).packed)


class _StepOnlyInfo(gym.Wrapper):
    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        return obs, reward, terminated, truncated, {**info, "extra": 1.0}


def test_record_infos_refuses_infos_that_change_keys(minari_root):
    env = _StepOnlyInfo(gym.make("ToyGoal-v0"))
    with pytest.raises(DatasetError, match="entries change within an episode"):
        collect_dataset("tests/toygoal/badinfos-v0", env, n_steps=10, record_infos=True)


def test_record_infos_ignores_rl_zoo_s_time_limit_key(minari_root):
    """RL Zoo's gym patch (imported with sb3_offline.zoo) adds ``TimeLimit.truncated`` to the last step's info only."""
    pytest.importorskip("rl_zoo3.gym_patches")  # patches gymnasium's TimeLimit, as importing RL Zoo does

    env = gym.make("ToyGoal-v0")
    assert type(env).__name__ == "PatchedTimeLimit"
    ds = collect_dataset("tests/toygoal/zooinfos-v0", env, n_steps=120, seed=0, overwrite=True, record_infos=True)
    assert all(set(ep.infos) == {"success"} for ep in ds.iterate_episodes())
