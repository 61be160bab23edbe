"""The algorithms by name, once for every front end: ``sb3-offline``'s verbs, the experiments runner, RL Zoo.

Names are RL Zoo's style (lower case). This package's classes are imported on first use, so that naming one does not
import them all; SB3's own off-policy algorithms (``sac``, ``td3``, ``ddpg``) are there for the seed study's
protocols, which compare against them.
"""

from __future__ import annotations

import importlib
from typing import Any

# This package's algorithms: name -> "module:class".
ALGOS = {
    "iql": "sb3_offline.iql:IQL",
    "edac": "sb3_offline.edac:EDAC",
    "sacn": "sb3_offline.edac:SACN",
    "cql": "sb3_offline.calql:CQL",
    "calql": "sb3_offline.calql:CalQL",
    "afu": "sb3_offline.afu:AFU",
}
# This package's Discrete-action algorithms (SB3's DQN network), apart: the continuous ones' checks and RL Zoo
# samplers iterate over ALGOS.
DISCRETE_ALGOS = {
    "discrete_cql": "sb3_offline.discrete:DiscreteCQL",
    "discrete_bcq": "sb3_offline.discrete:DiscreteBCQ",
    "discrete_iql": "sb3_offline.discrete:DiscreteIQL",
    "discrete_qrcql": "sb3_offline.discrete.qrcql:DiscreteQRCQL",
}
# SB3's off-policy algorithms the experiments compare against (online only: they train on no dataset).
SB3_ALGOS = {"sac": "stable_baselines3:SAC", "td3": "stable_baselines3:TD3", "ddpg": "stable_baselines3:DDPG"}

# Step counts that a YAML file may write as integer-valued floats (RL Zoo's `n_timesteps: !!float 1e6`).
INT_KEYS = ("offline_steps", "online_steps", "learning_starts", "buffer_size", "batch_size", "gradient_steps", "n_timesteps")

# Evaluation envs are reset first with EVAL_SEED_OFFSET + the run's seed (apart from the training env's seed).
EVAL_SEED_OFFSET = 10_000


class UnknownAlgorithmError(ValueError):
    """An algorithm name that is in neither table."""


def algo_class(name: str, sb3: bool = True) -> type:
    """The class of the algorithm ``name`` (one of :data:`ALGOS` or :data:`DISCRETE_ALGOS`, or with ``sb3`` one of
    :data:`SB3_ALGOS`)."""
    table = {**ALGOS, **DISCRETE_ALGOS, **(SB3_ALGOS if sb3 else {})}
    if name not in table:
        raise UnknownAlgorithmError(f"unknown algorithm {name!r}; available: {', '.join(table)}")
    module, _, attr = table[name].partition(":")
    return getattr(importlib.import_module(module), attr)


def int_steps(params: dict[str, Any]) -> dict[str, Any]:
    """``params`` with the :data:`INT_KEYS` that a YAML file wrote as integer-valued floats made ints."""
    return {k: int(v) if k in INT_KEYS and isinstance(v, float) and v.is_integer() else v for k, v in params.items()}
