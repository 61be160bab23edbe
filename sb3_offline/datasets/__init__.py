"""Minari datasets in and out: loading into arrays, collecting from SB3 agents, D4RL-style recipes."""

from sb3_offline.datasets.checks import DatasetError
from sb3_offline.datasets.collect import collect_dataset, rollout_episodes, write_dataset
from sb3_offline.datasets.ids import DatasetRef, load_offline_data, open_dataset, recover_env, resolve
from sb3_offline.datasets.loading import OfflineData, normalized_score
from sb3_offline.datasets.on_disk import DatasetNotFoundError, download_dataset
from sb3_offline.datasets.recipes import make_dataset
from sb3_offline.datasets.references import RECIPE_ENVS, recipe_ids
from sb3_offline.datasets.wrappers import (
    FlattenGoalObservation,
    VecFlattenGoalObservation,
    flat_observation_space,
    flatten_dict_env,
    flatten_keys,
    flatten_observation,
)

__all__ = [
    "DatasetError",
    "DatasetRef",
    "DatasetNotFoundError",
    "FlattenGoalObservation",
    "OfflineData",
    "RECIPE_ENVS",
    "VecFlattenGoalObservation",
    "collect_dataset",
    "download_dataset",
    "flat_observation_space",
    "flatten_dict_env",
    "flatten_keys",
    "flatten_observation",
    "load_offline_data",
    "make_dataset",
    "normalized_score",
    "open_dataset",
    "recipe_ids",
    "recover_env",
    "resolve",
    "rollout_episodes",
    "write_dataset",
]
