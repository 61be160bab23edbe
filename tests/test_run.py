import gymnasium as gym
import numpy as np
import pytest
import torch as th
from algorithms import IDS, MODEL_LIST, ONLINE_IDS, ONLINE_LIST

from sb3_offline import CalQL
from sb3_offline.datasets import DatasetError
from sb3_offline.iql import IQL


@pytest.mark.parametrize("cls,kwargs", MODEL_LIST, ids=IDS)
def test_pure_offline_without_env(cls, kwargs, pendulum_small):
    model = cls("MlpPolicy", None, dataset=pendulum_small.id, offline_steps=30, **kwargs)
    assert model.observation_space == pendulum_small.observation_space and model.n_envs == 1
    model.learn()
    assert model.num_timesteps == 30 and model.env is None
    action, _ = model.predict(np.zeros(3, np.float32), deterministic=True)
    assert action.shape == (1,) and -2 <= action[0] <= 2  # unscaled to the env's bounds


@pytest.mark.parametrize("cls,kwargs", ONLINE_LIST, ids=ONLINE_IDS)
def test_offline_then_online(cls, kwargs, pendulum_small):
    model = cls("MlpPolicy", "Pendulum-v1", dataset=pendulum_small.id, offline_steps=30, online_steps=40, **kwargs)
    model.learn()
    assert model.num_timesteps == 70
    rb = model.replay_buffer  # Cal-QL holds the rows of an unfinished episode until it ends (complete MC returns)
    assert rb.n_online + rb.n_pending == 40 and rb.n_pending == (40 if cls is CalQL else 0) and model._n_updates == 70
    model.learn(20, reset_num_timesteps=False)
    assert model.num_timesteps == 90


@pytest.mark.parametrize("cls,kwargs", MODEL_LIST, ids=IDS)
def test_online_needs_an_env(cls, kwargs, pendulum_small):
    model = cls("MlpPolicy", None, dataset=pendulum_small.id, offline_steps=10, **kwargs)
    with pytest.raises(ValueError, match="online steps need an env"):
        model.learn(20)


@pytest.mark.parametrize("cls,kwargs", MODEL_LIST, ids=IDS)
def test_env_dataset_mismatch_shows_both(cls, kwargs, pendulum_small):
    with pytest.raises(DatasetError) as info:
        cls("MlpPolicy", "MountainCarContinuous-v0", dataset=pendulum_small.id, **kwargs)
    message = str(info.value)
    assert "observations: env Box(shape=(2,)" in message and "dataset Box(shape=(3,)" in message
    assert "actions: env" in message and "high=[1.0]" in message and "high=[2.0]" in message


@pytest.mark.parametrize(
    "option",
    [
        {"actor_lr_schedule": "constant"},
        {"nonpositive_advantage": True},
        {"policy_kwargs": {"deterministic_actor": True, "net_arch": [16]}},
        {"mixing_ratio": 0.5},
        {"normalize_observations": False},
    ],
)
def test_iql_options_run(option, pendulum_small):
    model = IQL(
        "MlpPolicy", "Pendulum-v1", dataset=pendulum_small.id, offline_steps=10, online_steps=10, batch_size=16, **option
    )
    model.learn()
    assert model.num_timesteps == 20
    assert all(th.isfinite(p).all() for p in model.policy.parameters())


def test_bad_arguments():
    with pytest.raises(ValueError, match="expectile"):
        IQL("MlpPolicy", "Pendulum-v1", expectile=1.5)
    with pytest.raises(DatasetError, match="no dataset: pass dataset="):
        IQL("MlpPolicy", gym.make("Pendulum-v1"), offline_steps=10).learn()
