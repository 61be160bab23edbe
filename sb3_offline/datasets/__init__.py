"""Minari datasets in and out: loading into arrays, collecting from SB3 agents, D4RL-style recipes."""

from sb3_offline.datasets.collect import collect_dataset, rollout_episodes, write_dataset
from sb3_offline.datasets.loading import (
    DatasetError,
    DatasetNotFoundError,
    OfflineData,
    load_offline_data,
    normalized_score,
    recover_env,
)
from sb3_offline.datasets.recipes import RECIPE_ENVS, make_dataset, recipe_ids

__all__ = [
    "DatasetError",
    "DatasetNotFoundError",
    "OfflineData",
    "RECIPE_ENVS",
    "collect_dataset",
    "load_offline_data",
    "make_dataset",
    "normalized_score",
    "recipe_ids",
    "recover_env",
    "rollout_episodes",
    "write_dataset",
]
