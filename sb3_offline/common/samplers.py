"""What RL Zoo's ``-optimize`` samplers share: each algorithm's sampler (in its folder's declaration) draws its own
values, adds these with :func:`draw_common` (or :func:`draw_discrete_common`), and returns
:func:`convert_common` of the lot.

A sampler draws with ``trial.suggest_*`` (Optuna's trial: nothing here imports Optuna) and returns constructor
arguments; RL Zoo uses :func:`convert_common` alone to rebuild the hyperparameters of a stored trial (``--trial-id``).
The dataset and the schedule (``offline_steps``, ``online_steps``) are not searched: they come from the hyperparameter
file and ``-params``, the same for every trial.
"""

from __future__ import annotations

from typing import Any

NET_ARCH = {"small": [64, 64], "medium": [256, 256], "big": [256, 256, 256]}


def draw_actor_rate(trial, params: dict[str, Any]) -> dict[str, Any]:
    """The actor's own learning rate, for the algorithms that have one (IQL, CQL, Cal-QL)."""
    params["actor_learning_rate"] = trial.suggest_float("actor_learning_rate", 1e-5, 1e-3, log=True)
    return params


def draw_expectile_beta(trial, params: dict[str, Any]) -> dict[str, Any]:
    """IQL's expectile tau and the inverse temperature beta of its advantage weights (IQL, DiscreteIQL)."""
    params["expectile"] = trial.suggest_float("expectile", 0.5, 0.95)
    params["beta"] = trial.suggest_float("beta", 0.5, 10.0, log=True)
    return params


def draw_common(trial, params: dict[str, Any]) -> dict[str, Any]:
    """The learning rate, the batch size, the target rate ``tau`` and the networks' size."""
    params["learning_rate"] = trial.suggest_float("learning_rate", 1e-5, 1e-3, log=True)
    params["batch_size_pow"] = trial.suggest_int("batch_size_pow", 6, 8)  # 64 to 256: tiny datasets hold 256 rows
    params["tau"] = trial.suggest_categorical("tau", [0.001, 0.005, 0.01])
    params["net_arch"] = trial.suggest_categorical("net_arch", list(NET_ARCH))
    return params


def draw_discrete_common(trial, params: dict[str, Any]) -> dict[str, Any]:
    """The DQN family's shared values: a hard target copy every ``target_update_interval`` gradient steps stands where
    the others' ``tau`` does."""
    params["learning_rate"] = trial.suggest_float("learning_rate", 1e-5, 1e-3, log=True)
    params["batch_size_pow"] = trial.suggest_int("batch_size_pow", 5, 8)  # 32 (d3rlpy's default) to 256
    params["target_update_interval"] = trial.suggest_categorical("target_update_interval", [100, 1000, 8000])
    params["net_arch"] = trial.suggest_categorical("net_arch", list(NET_ARCH))
    return params


def convert_common(params: dict[str, Any]) -> dict[str, Any]:
    """The values every sampler draws, as constructor arguments (``batch_size_pow`` -> ``batch_size``,
    ``net_arch`` name -> ``policy_kwargs``); the algorithm's own values pass through."""
    out = dict(params)
    if "batch_size_pow" in out:
        out["batch_size"] = 2 ** out.pop("batch_size_pow")
    if "net_arch" in out:
        out["policy_kwargs"] = {"net_arch": NET_ARCH[out.pop("net_arch")]}
    return out


__all__ = ["NET_ARCH", "convert_common", "draw_actor_rate", "draw_common", "draw_discrete_common", "draw_expectile_beta"]
