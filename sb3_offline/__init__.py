"""Offline and offline-to-online reinforcement learning for Stable-Baselines3."""

from sb3_offline.afu import AFU
from sb3_offline.calql import CQL, CalQL
from sb3_offline.common.seed_batch import SeedBatch
from sb3_offline.datasets import collect_dataset, load_offline_data, make_dataset, normalized_score
from sb3_offline.discrete import DiscreteBCQ, DiscreteCQL, DiscreteIQL
from sb3_offline.edac import EDAC, SACN
from sb3_offline.iql import IQL

__version__ = "0.1.0"

__all__ = [
    "AFU",
    "CQL",
    "EDAC",
    "CalQL",
    "DiscreteBCQ",
    "DiscreteCQL",
    "DiscreteIQL",
    "IQL",
    "SACN",
    "SeedBatch",
    "collect_dataset",
    "load_offline_data",
    "make_dataset",
    "normalized_score",
]
