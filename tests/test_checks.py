"""Nothing silent: hyperparameters checked at construction, a diverging run stopped, out-of-bounds actions counted."""

from __future__ import annotations

import os
import warnings

import numpy as np
import pytest
import torch as th
from stable_baselines3.common.callbacks import CheckpointCallback

from sb3_offline import AFU, CQL, EDAC, IQL, SACN, CalQL
from sb3_offline.common.checks import TrainingDivergedError
from sb3_offline.datasets import collect_dataset, load_offline_data, normalized_score
from sb3_offline.datasets.checks import DatasetError
from sb3_offline.hyperparams import constructor_parameters
from sb3_offline.registry import DECLARATIONS

TINY = dict(policy_kwargs=dict(net_arch=[16, 16]))
ALGOS = [a.load() for a in DECLARATIONS.values() if a.box]  # every Box-action algorithm declared


@pytest.mark.parametrize(
    "key, value, allowed",
    [
        ("batch_size", 0, "a positive int"),
        ("batch_size", 32.0, "a positive int"),
        ("gamma", 0.0, r"in \(0, 1\]"),
        ("gamma", 1.01, r"in \(0, 1\]"),
        ("tau", 0, r"in \(0, 1\]"),
        ("tau", 2.0, r"in \(0, 1\]"),
        ("learning_rate", -1e-4, "a number > 0 or a schedule"),
        ("learning_rate", 0, "a number > 0 or a schedule"),
        ("offline_log_interval", 0, ">= 1"),
        ("offline_steps", -1, "an int >= 0"),
        ("offline_steps", 1.5, "an int >= 0"),
        ("online_steps", "10", "an int >= 0"),
        ("learning_starts", -5, "an int >= 0"),
        ("buffer_size", 0, "a positive int"),
        ("gradient_steps", -2, "-1"),
    ],
)
@pytest.mark.parametrize("cls", ALGOS)
def test_hyperparameters_are_checked_at_construction(cls, key, value, allowed):
    if key not in constructor_parameters(cls):  # BC has no gamma, tau or online schedule
        with pytest.raises(TypeError, match=key):
            cls("MlpPolicy", "Pendulum-v1", **{key: value}, **TINY)
        return
    with pytest.raises(ValueError, match=rf"{key}={value!r} is not allowed: {key} must be .*{allowed}"):
        cls("MlpPolicy", "Pendulum-v1", **{key: value}, **TINY)


def test_algorithm_specific_hyperparameters():
    with pytest.raises(ValueError, match=r"beta=-0.5 is not allowed: beta must be a number >= 0"):
        IQL("MlpPolicy", "Pendulum-v1", beta=-0.5)
    for cls in (EDAC, SACN, CQL, CalQL, AFU):
        for bad in (0.0, -0.1, "autox", "auto_-1", "auto_abc"):
            with pytest.raises(ValueError, match=r"ent_coef=.* must be a number > 0, \"auto\""):
                cls("MlpPolicy", "Pendulum-v1", ent_coef=bad)
        cls("MlpPolicy", "Pendulum-v1", ent_coef="auto_0.1", **TINY)
        cls("MlpPolicy", "Pendulum-v1", ent_coef=0.2, **TINY)
    IQL("MlpPolicy", "Pendulum-v1", beta=0.0, learning_rate=lambda progress: 1e-4 * progress, **TINY)


def test_a_number_read_as_a_string_gets_a_hint():
    with pytest.raises(ValueError, match=r"learning_rate='3e-4'.*YAML 1.1.*write 0.0003"):
        IQL("MlpPolicy", "Pendulum-v1", learning_rate="3e-4")
    with pytest.raises(ValueError, match=r"gamma='0.99'.*string"):
        AFU("MlpPolicy", "Pendulum-v1", gamma="0.99")


def test_batch_size_cannot_exceed_the_dataset_offline(toy_dataset):
    n = len(load_offline_data(toy_dataset.id))
    with pytest.raises(ValueError, match=rf"batch_size={n + 1} .*holds {n} transitions.*\[1, {n}\]"):
        IQL("MlpPolicy", None, dataset=toy_dataset.id, offline_steps=10, batch_size=n + 1, **TINY)
    IQL("MlpPolicy", None, dataset=toy_dataset.id, offline_steps=10, batch_size=n, **TINY)


@pytest.mark.parametrize("cls", ALGOS)
def test_a_diverging_run_stops_with_the_loss_and_the_step(cls, pendulum_small):
    model = cls(
        "MlpPolicy", None, dataset=pendulum_small.id, offline_steps=30, offline_log_interval=10, learning_rate=1e30,
        batch_size=32, seed=0, **TINY,
    )  # fmt: skip
    with pytest.raises(TrainingDivergedError, match=r"diverged: \w+=(nan|inf).* gradient steps 1-10 \(timestep 10") as info:
        model.learn()
    assert "learning rate" in str(info.value) and "batch_size=32" in str(info.value)
    assert model.num_timesteps == 10  # stopped at the first log dump, not run to the end
    if hasattr(model, "ent_coef"):  # the SAC family: the temperature is one of the causes named
        assert "ent_coef" in str(info.value)


def test_a_diverged_model_is_not_saved(tmp_path, pendulum_small):
    model = EDAC("MlpPolicy", None, dataset=pendulum_small.id, offline_steps=30, learning_rate=1e30, batch_size=32, **TINY)
    checkpoints = CheckpointCallback(save_freq=5, save_path=str(tmp_path), name_prefix="edac")
    with pytest.raises(TrainingDivergedError, match="parameters .* hold NaN or inf"):
        model.learn(callback=checkpoints)
    assert os.listdir(tmp_path) == []
    assert model.num_timesteps == 5


def test_a_healthy_run_is_not_stopped(pendulum_small):
    model = SACN("MlpPolicy", None, dataset=pendulum_small.id, offline_steps=20, offline_log_interval=5, batch_size=32, **TINY)
    model.learn()
    assert model.num_timesteps == 20


def _actions_dataset(dataset_id: str, bad_rows: int, value: float, n_steps: int = 400, checked: bool = True) -> str:
    """A Pendulum dataset whose first ``bad_rows`` actions are ``value``: collected (``checked``: refused before it
    is written when the loader would refuse it) or written as it is (``write_dataset``), for the loader to judge."""
    count = [0]

    def policy(obs):
        count[0] += 1
        return np.array([value if count[0] <= bad_rows else 0.5], dtype=np.float32)

    if checked:
        collect_dataset(dataset_id, "Pendulum-v1", policy, n_steps=n_steps, seed=0, overwrite=True)
    else:
        import gymnasium as gym

        from sb3_offline.datasets import rollout_episodes, write_dataset

        episodes = rollout_episodes(gym.make("Pendulum-v1"), policy, n_steps=n_steps, seed=0)
        write_dataset(dataset_id, episodes, "Pendulum-v1", overwrite=True)
    return dataset_id


def test_out_of_bounds_actions_are_counted_and_clipped_with_a_warning(minari_root):
    with pytest.warns(UserWarning, match=r"2 of 400 transitions .* \(the first at episode 0, step 0\)"):
        dataset_id = _actions_dataset("tests/oob/small-v0", bad_rows=2, value=2.5)  # collect warns as the loader will
    with pytest.warns(UserWarning, match=r"2 of 400 transitions \(0.50%\) have actions outside .* by up to 0.5"):
        data = load_offline_data(dataset_id)
    assert data.actions.max() == 1.0
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        load_offline_data(_actions_dataset("tests/oob/none-v0", bad_rows=0, value=0.0))


@pytest.mark.parametrize("bad_rows, value", [(40, 2.5), (1, 1e30)])
def test_many_or_wild_out_of_bounds_actions_are_refused(minari_root, bad_rows, value):
    dataset_id = f"tests/oob/bad{bad_rows}-v0"
    with pytest.raises(DatasetError, match=rf"{bad_rows} of 400 transitions.*episode 0, step 0.*Refused.*Nothing was written"):
        _actions_dataset(dataset_id, bad_rows=bad_rows, value=value)  # collect refuses what the loader would refuse
    _actions_dataset(dataset_id, bad_rows=bad_rows, value=value, checked=False)
    with pytest.raises(DatasetError, match=rf"{bad_rows} of 400 transitions.*Refused"):
        load_offline_data(dataset_id)


def test_reference_scores_must_come_as_a_distinct_pair(minari_root):
    with pytest.raises(ValueError, match="ref_min_score=-5.0 was given without ref_max_score"):
        collect_dataset("tests/refs/a-v0", "Pendulum-v1", "random", n_steps=10, ref_min_score=-5.0)
    with pytest.raises(ValueError, match="both 3.0"):
        collect_dataset("tests/refs/b-v0", "Pendulum-v1", "random", n_steps=10, ref_min_score=3.0, ref_max_score=3.0)
    ds = collect_dataset("tests/refs/c-v0", "Pendulum-v1", "random", n_steps=10, ref_min_score=-9.0, ref_max_score=1.0)
    assert normalized_score(ds.id, -4.0) == pytest.approx(50.0)


def test_collect_records_the_callers_algorithm_name(minari_root):
    ds = collect_dataset("tests/names/a-v0", "Pendulum-v1", "random", n_steps=10, algorithm_name="my-random")
    assert ds.storage.metadata["algorithm_name"] == "my-random"
    ds = collect_dataset("tests/names/b-v0", "Pendulum-v1", None, n_steps=10)
    assert ds.storage.metadata["algorithm_name"] == "random"
    model = IQL("MlpPolicy", "Pendulum-v1", **TINY)
    ds = collect_dataset("tests/names/c-v0", "Pendulum-v1", model, n_steps=10)
    assert ds.storage.metadata["algorithm_name"] == "IQL"


@pytest.mark.skipif(th.cuda.is_available(), reason="checks the CPU-only fallback")
def test_asking_for_cuda_without_it_warns():
    with pytest.warns(UserWarning, match="CUDA is not available"):
        model = IQL("MlpPolicy", "Pendulum-v1", device="cuda", **TINY)
    assert model.device.type == "cpu"


def test_vec_normalize_is_refused_with_the_fix(pendulum_small, tmp_path):
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import VecNormalize

    from sb3_offline import IQL

    def normalized():
        return VecNormalize(make_vec_env("Pendulum-v1", n_envs=1))

    fix = r"VecNormalize.*normalize_observations=True.*remove the VecNormalize wrapper"
    with pytest.raises(ValueError, match=fix):
        IQL("MlpPolicy", normalized(), dataset=pendulum_small.id, offline_steps=10)
    model = IQL("MlpPolicy", "Pendulum-v1", dataset=pendulum_small.id, offline_steps=10, batch_size=32)
    with pytest.raises(ValueError, match=fix):
        model.set_env(normalized())
    model.save(tmp_path / "m")
    with pytest.raises(ValueError, match=fix):
        IQL.load(tmp_path / "m", env=normalized())
    IQL.load(tmp_path / "m", env=make_vec_env("Pendulum-v1", n_envs=1))  # the same env without it loads
