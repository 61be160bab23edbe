import os

import gymnasium as gym
import numpy as np
import pytest
from algorithms import IDS, MODEL_LIST, ONLINE_IDS, ONLINE_LIST
from stable_baselines3.common.callbacks import (
    BaseCallback,
    CallbackList,
    CheckpointCallback,
    EvalCallback,
    StopTrainingOnRewardThreshold,
)
from stable_baselines3.common.monitor import Monitor


class Recorder(BaseCallback):
    def _on_training_start(self):
        self.steps, self.phases = [], []

    def _on_step(self):
        self.steps.append(self.model.num_timesteps)
        self.phases.append(self.model.phase)
        return True


@pytest.mark.parametrize("cls,kwargs", ONLINE_LIST, ids=ONLINE_IDS)
def test_callbacks_work_in_both_phases(cls, kwargs, pendulum_small, tmp_path):
    model = cls("MlpPolicy", "Pendulum-v1", dataset=pendulum_small.id, offline_steps=40, online_steps=40, **kwargs)
    recorder = Recorder()
    eval_cb = EvalCallback(
        Monitor(gym.make("Pendulum-v1")), eval_freq=20, n_eval_episodes=1, log_path=str(tmp_path), warn=False
    )
    ckpt = CheckpointCallback(save_freq=30, save_path=str(tmp_path / "ckpt"), name_prefix="m")
    model.learn(callback=CallbackList([recorder, eval_cb, ckpt]), progress_bar=True)
    assert recorder.steps == list(range(1, 81))
    assert recorder.phases[:39] == ["offline"] * 39 and recorder.phases[-1] == "online"
    evaluations = np.load(tmp_path / "evaluations.npz")
    assert evaluations["timesteps"].tolist() == [20, 40, 60, 80]  # two offline, two online evaluations
    assert sorted(os.listdir(tmp_path / "ckpt")) == ["m_30_steps.zip", "m_60_steps.zip"]


@pytest.mark.parametrize("cls,kwargs", ONLINE_LIST, ids=ONLINE_IDS)
def test_stop_on_reward_threshold_in_offline_phase(cls, kwargs, pendulum_small):
    model = cls("MlpPolicy", "Pendulum-v1", dataset=pendulum_small.id, offline_steps=100, online_steps=50, **kwargs)
    stop = StopTrainingOnRewardThreshold(reward_threshold=-1e9)
    eval_cb = EvalCallback(
        Monitor(gym.make("Pendulum-v1")), eval_freq=10, n_eval_episodes=1, callback_on_new_best=stop, warn=False
    )
    model.learn(callback=eval_cb)
    assert model.num_timesteps == 10


@pytest.mark.parametrize("cls,kwargs", MODEL_LIST, ids=IDS)
def test_progress_bar_without_env(cls, kwargs, pendulum_small):
    model = cls("MlpPolicy", None, dataset=pendulum_small.id, offline_steps=15, **kwargs)
    model.learn(progress_bar=True)
    assert model.num_timesteps == 15


@pytest.mark.parametrize("cls,kwargs", ONLINE_LIST, ids=ONLINE_IDS)
def test_logger_records_phase_and_losses(cls, kwargs, pendulum_small, tmp_path):
    from stable_baselines3.common.logger import configure

    model = cls(
        "MlpPolicy",
        "Pendulum-v1",
        dataset=pendulum_small.id,
        offline_steps=20,
        online_steps=400,
        offline_log_interval=10,
        tensorboard_log=str(tmp_path),
        **kwargs,
    )
    model.set_logger(configure(str(tmp_path / "csv"), ["csv", "tensorboard"]))
    model.learn(log_interval=1)
    import csv

    rows = list(csv.DictReader(open(tmp_path / "csv" / "progress.csv")))
    online = [r for r in rows if r["train/online"] == "1.0"]
    offline = [r for r in rows if r["train/online"] == "0.0"]
    assert len(offline) == 2 and len(online) >= 1
    assert all(r["train/critic_loss"] not in ("", None) for r in offline + online)
    assert any(name.startswith("events.out.tfevents") for name in os.listdir(tmp_path / "csv"))


def test_on_timesteps_fires_at_multiples_in_both_phases_whatever_the_number_of_envs(pendulum_small):
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.env_util import make_vec_env

    from sb3_offline import IQL
    from sb3_offline.common.callbacks import OnTimesteps

    class Record(BaseCallback):
        def __init__(self):
            super().__init__()
            self.at = []

        def _on_step(self):
            self.at.append(self.num_timesteps)
            return True

    model = IQL("MlpPolicy", make_vec_env("Pendulum-v1", n_envs=3), dataset=pendulum_small.id, offline_steps=20,
                online_steps=12, batch_size=32, policy_kwargs={"net_arch": [8]})  # fmt: skip
    record = Record()
    model.learn(callback=OnTimesteps(10, record))
    assert record.at == [10, 20, 32]  # offline: every 10 gradient steps; online: 3 steps a call, next multiple crossed
    record.at.clear()
    model.learn(9, callback=OnTimesteps(10, record), reset_num_timesteps=False)
    assert record.at == [41]  # goes on from 32: the next multiple is 40


def test_the_progress_bar_names_the_phase_of_the_step_just_taken(pendulum_small, monkeypatch):
    from sb3_offline import IQL
    from sb3_offline.common.callbacks import ScheduleProgressBarCallback

    shown = []
    descriptions = ScheduleProgressBarCallback._on_training_end

    def record(self):
        shown.append(self._shown_phase)
        descriptions(self)

    monkeypatch.setattr(ScheduleProgressBarCallback, "_on_training_end", record)
    kwargs = {"batch_size": 32, "policy_kwargs": {"net_arch": [8]}}
    IQL("MlpPolicy", None, dataset=pendulum_small.id, offline_steps=10, **kwargs).learn(progress_bar=True)
    assert shown == ["offline"]  # an offline-only run ends as "offline", not as the phase after it
    IQL("MlpPolicy", "Pendulum-v1", dataset=pendulum_small.id, offline_steps=5, online_steps=5, **kwargs).learn(
        progress_bar=True
    )
    assert shown == ["offline", "online"]
