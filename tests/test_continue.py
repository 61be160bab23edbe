"""A loaded model goes on from where it stopped: the offline phase is never run twice, and data that the dataset id
does not hold (filtered or built in code) must be passed again rather than silently re-read from the id."""

import dataclasses

import pytest
import torch as th
from algorithms import ONLINE_IDS, ONLINE_LIST, settings_of
from stable_baselines3.common.callbacks import BaseCallback

from sb3_offline import IQL, CalQL
from sb3_offline.datasets import DatasetError, OfflineData, load_offline_data


class PhaseCounter(BaseCallback):
    """Counts the callback steps of each phase (the offline loop passes ``phase`` in the locals)."""

    def __init__(self):
        super().__init__()
        self.steps = {"offline": 0, "online": 0}

    def _on_step(self) -> bool:
        self.steps[self.locals.get("phase", "online")] += 1
        return True


@pytest.mark.parametrize("cls,kwargs", ONLINE_LIST, ids=ONLINE_IDS)
def test_a_loaded_model_does_not_run_its_offline_phase_again(cls, kwargs, pendulum_small, tmp_path):
    th.set_num_threads(1)
    model = cls("MlpPolicy", "Pendulum-v1", dataset=pendulum_small.id, offline_steps=30, online_steps=10, seed=1, **kwargs)
    model.learn()
    assert model.offline_steps_done == 30
    model.save(tmp_path / "m")
    loaded = cls.load(tmp_path / "m", env="Pendulum-v1")
    updates = loaded._n_updates
    counter = PhaseCounter()
    loaded.learn(20, callback=counter)  # SB3's default reset_num_timesteps=True, as RL Zoo's --trained-agent calls it
    assert counter.steps == {"offline": 0, "online": 20}
    assert loaded.num_timesteps == 50 and loaded.offline_steps_done == 30
    assert loaded._n_updates - updates == 20  # one gradient step per online step, none on the offline schedule
    assert loaded.replay_buffer.n_offline == pendulum_small.total_steps  # online batches still draw from the dataset


def test_a_model_stopped_inside_its_offline_phase_finishes_it_then_goes_online(pendulum_small, tmp_path):
    th.set_num_threads(1)
    model = IQL("MlpPolicy", "Pendulum-v1", dataset=pendulum_small.id, offline_steps=30, online_steps=10, **settings_of("iql"))
    model.learn(12)
    model.save(tmp_path / "m")
    loaded = IQL.load(tmp_path / "m", env="Pendulum-v1")
    counter = PhaseCounter()
    loaded.learn(callback=counter)  # the rest of the configured schedule
    assert counter.steps == {"offline": 18, "online": 10}
    assert loaded.num_timesteps == 40


def test_learn_twice_goes_on_through_the_offline_phase(pendulum_small):
    model = IQL("MlpPolicy", None, dataset=pendulum_small.id, offline_steps=50, **settings_of("iql"))
    model.learn(20)
    model.learn(20)
    assert model.num_timesteps == 40 and model.offline_steps_done == 40 and model._n_updates == 40
    model.learn(reset_num_timesteps=False)
    assert model.num_timesteps == 50 and model._n_updates == 50


def test_a_model_saved_before_the_count_takes_it_from_its_timesteps(pendulum_small, tmp_path):
    model = IQL("MlpPolicy", None, dataset=pendulum_small.id, offline_steps=30, **settings_of("iql"))
    model.learn(30)
    del model.offline_steps_done  # as in a zip written before the attribute existed
    model.save(tmp_path / "old")
    loaded = IQL.load(tmp_path / "old")
    assert loaded.offline_steps_done == 30
    counter = PhaseCounter()
    loaded.learn(callback=counter)
    assert counter.steps["offline"] == 0


def _first_episodes(data: OfflineData, k: int) -> OfflineData:
    end = int(data.episode_ends[k - 1])
    return OfflineData(
        packed=data.packed[:end].copy(),
        episode_ends=data.episode_ends[:k].copy(),
        observation_space=data.observation_space,
        action_space=data.action_space,
        dataset_id=data.dataset_id,
        metadata=dict(data.metadata),
    )


@pytest.mark.parametrize("make_subset", ["constructor", "dataclasses.replace"])
def test_a_model_trained_on_filtered_data_asks_for_it_again(make_subset, pendulum_small, tmp_path):
    th.set_num_threads(1)
    full = load_offline_data(pendulum_small.id)
    subset = _first_episodes(full, 5)
    if make_subset == "dataclasses.replace":  # keeps from_id=True: the row count tells
        subset = dataclasses.replace(full, packed=subset.packed, episode_ends=subset.episode_ends)
    kwargs = settings_of("calql")
    model = CalQL("MlpPolicy", "Pendulum-v1", dataset=subset, offline_steps=20, online_steps=10, **kwargs)
    model.learn()
    model.save(tmp_path / "m")
    loaded = CalQL.load(tmp_path / "m", env="Pendulum-v1")
    with pytest.raises(DatasetError, match=r"(filtered|built in code).*dataset=data"):
        loaded.learn(10)
    with pytest.raises(DatasetError, match="cannot be read again from the id|filtered before training"):  # the id alone
        CalQL.load(tmp_path / "m", env="Pendulum-v1", dataset=pendulum_small.id)
    with pytest.raises(DatasetError, match="cannot be read again from the id|filtered before training"):
        CalQL.load(tmp_path / "m", env="Pendulum-v1", dataset=full)  # the id's whole rows, loaded: refused too
    again = CalQL.load(tmp_path / "m", env="Pendulum-v1", dataset=subset)
    assert again.replay_buffer.n_offline == len(subset)
    again.learn(10)
    assert again.num_timesteps == 30  # reset_num_timesteps: the online count starts again after the offline phase
    # The observation statistics stay those the model was trained with.
    mean = model.policy.features_extractor.obs_mean
    assert th.equal(again.policy.features_extractor.obs_mean, mean) and not th.equal(mean, th.zeros_like(mean))


def test_the_whole_dataset_is_read_again_from_its_id(pendulum_small, tmp_path):
    model = IQL("MlpPolicy", "Pendulum-v1", dataset=pendulum_small.id, offline_steps=20, online_steps=10, **settings_of("iql"))
    assert model.dataset_reloadable and model.dataset_transitions == pendulum_small.total_steps
    model.learn()
    model.save(tmp_path / "m")
    loaded = IQL.load(tmp_path / "m", env="Pendulum-v1")
    loaded.learn(5)
    assert loaded.replay_buffer.n_offline == pendulum_small.total_steps


def test_an_online_model_given_a_dataset_later_runs_its_offline_steps(pendulum_small, tmp_path):
    online = IQL("MlpPolicy", "Pendulum-v1", offline_steps=0, online_steps=30, **settings_of("iql"))
    online.learn()
    online.save(tmp_path / "online")
    loaded = IQL.load(tmp_path / "online", env="Pendulum-v1", dataset=pendulum_small.id, offline_steps=20)
    assert loaded.offline_steps_done == 0  # saved with the count: 0, whatever its 30 timesteps
    counter = PhaseCounter()
    loaded.learn(25, callback=counter)
    assert counter.steps == {"offline": 20, "online": 5}
