"""Optuna samplers for RL Zoo's ``-optimize``, one per algorithm, in RL Zoo's form.

Each sampler draws its values with ``trial.suggest_*`` and hands them to its converter, which turns them into
constructor arguments; RL Zoo uses the converter alone to rebuild the hyperparameters of a stored trial
(``--trial-id``). The dataset and the schedule (``offline_steps``, ``online_steps``) are not searched: they come
from the hyperparameter file and ``-params``, the same for every trial.
"""

from __future__ import annotations

from typing import Any

NET_ARCH = {"small": [64, 64], "medium": [256, 256], "big": [256, 256, 256]}


def _actor_rate(trial, params: dict[str, Any]) -> dict[str, Any]:
    """The actor's own learning rate, for the algorithms that have one (IQL, CQL, Cal-QL)."""
    params["actor_learning_rate"] = trial.suggest_float("actor_learning_rate", 1e-5, 1e-3, log=True)
    return params


def _common(trial, params: dict[str, Any]) -> dict[str, Any]:
    params["learning_rate"] = trial.suggest_float("learning_rate", 1e-5, 1e-3, log=True)
    params["batch_size_pow"] = trial.suggest_int("batch_size_pow", 6, 8)  # 64 to 256: tiny datasets hold 256 rows
    params["tau"] = trial.suggest_categorical("tau", [0.001, 0.005, 0.01])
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


def sample_iql_params(trial, n_actions: int, n_envs: int, additional_args: dict) -> dict[str, Any]:
    """IQL: the expectile tau and the inverse temperature beta of the advantage weights."""
    params = {
        "expectile": trial.suggest_float("expectile", 0.5, 0.95),
        "beta": trial.suggest_float("beta", 0.5, 10.0, log=True),
    }
    return convert_common(_common(trial, _actor_rate(trial, params)))


def sample_edac_params(trial, n_actions: int, n_envs: int, additional_args: dict) -> dict[str, Any]:
    """EDAC: the ensemble size N and the diversity weight eta."""
    params = {
        "n_critics": trial.suggest_int("n_critics", 2, 20),
        "eta": trial.suggest_float("eta", 0.1, 10.0, log=True),
    }
    return convert_common(_common(trial, params))


def sample_sacn_params(trial, n_actions: int, n_envs: int, additional_args: dict) -> dict[str, Any]:
    """SAC-N: the ensemble size N."""
    return convert_common(_common(trial, {"n_critics": trial.suggest_int("n_critics", 2, 20)}))


def sample_cql_params(trial, n_actions: int, n_envs: int, additional_args: dict) -> dict[str, Any]:
    """CQL: the penalty weight alpha and the number of sampled actions."""
    params = {
        "cql_alpha": trial.suggest_float("cql_alpha", 0.5, 20.0, log=True),
        "n_actions": trial.suggest_categorical("n_actions", [4, 10]),
    }
    return convert_common(_common(trial, _actor_rate(trial, params)))


def sample_calql_params(trial, n_actions: int, n_envs: int, additional_args: dict) -> dict[str, Any]:
    """Cal-QL: CQL's values, plus the fraction of offline rows in online batches."""
    params = {
        "cql_alpha": trial.suggest_float("cql_alpha", 0.5, 20.0, log=True),
        "n_actions": trial.suggest_categorical("n_actions", [4, 10]),
        "mixing_ratio": trial.suggest_float("mixing_ratio", 0.25, 0.75),
    }
    return convert_common(_common(trial, _actor_rate(trial, params)))


def sample_afu_params(trial, n_actions: int, n_envs: int, additional_args: dict) -> dict[str, Any]:
    """AFU: the gradient-stopping parameter rho."""
    return convert_common(_common(trial, {"rho": trial.suggest_float("rho", 0.05, 0.9)}))


def _discrete_common(trial, params: dict[str, Any]) -> dict[str, Any]:
    """DiscreteCQL's and DiscreteBCQ's shared values: a hard target copy every ``target_update_interval`` gradient
    steps stands where the others' ``tau`` does."""
    params["learning_rate"] = trial.suggest_float("learning_rate", 1e-5, 1e-3, log=True)
    params["batch_size_pow"] = trial.suggest_int("batch_size_pow", 5, 8)  # 32 (d3rlpy's default) to 256
    params["target_update_interval"] = trial.suggest_categorical("target_update_interval", [100, 1000, 8000])
    params["net_arch"] = trial.suggest_categorical("net_arch", list(NET_ARCH))
    return params


def sample_discrete_cql_params(trial, n_actions: int, n_envs: int, additional_args: dict) -> dict[str, Any]:
    """DiscreteCQL: the penalty weight alpha."""
    params = {"cql_alpha": trial.suggest_float("cql_alpha", 0.1, 10.0, log=True)}
    return convert_common(_discrete_common(trial, params))


def sample_discrete_qrcql_params(trial, n_actions: int, n_envs: int, additional_args: dict) -> dict[str, Any]:
    """DiscreteQRCQL: the penalty weight alpha (the number of quantiles stays the yml's)."""
    params = {"cql_alpha": trial.suggest_float("cql_alpha", 0.1, 10.0, log=True)}
    return convert_common(_discrete_common(trial, params))


def sample_discrete_bcq_params(trial, n_actions: int, n_envs: int, additional_args: dict) -> dict[str, Any]:
    """DiscreteBCQ: the imitation threshold and the imitator's logit regularizer."""
    params = {
        "threshold": trial.suggest_float("threshold", 0.05, 0.6),
        "imitation_beta": trial.suggest_float("imitation_beta", 1e-3, 0.5, log=True),
    }
    return convert_common(_discrete_common(trial, params))


def sample_discrete_iql_params(trial, n_actions: int, n_envs: int, additional_args: dict) -> dict[str, Any]:
    """DiscreteIQL: the expectile and the inverse temperature, as IQL (one learning rate for all its networks)."""
    params = {
        "expectile": trial.suggest_float("expectile", 0.5, 0.95),
        "beta": trial.suggest_float("beta", 0.5, 10.0, log=True),
    }
    return convert_common(_common(trial, params))


SAMPLERS = {
    "iql": sample_iql_params,
    "edac": sample_edac_params,
    "sacn": sample_sacn_params,
    "cql": sample_cql_params,
    "calql": sample_calql_params,
    "afu": sample_afu_params,
    "discrete_cql": sample_discrete_cql_params,
    "discrete_bcq": sample_discrete_bcq_params,
    "discrete_iql": sample_discrete_iql_params,
    "discrete_qrcql": sample_discrete_qrcql_params,
}
CONVERTERS = dict.fromkeys(SAMPLERS, convert_common)
