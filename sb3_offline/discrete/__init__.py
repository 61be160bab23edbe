"""Offline and offline-to-online RL with Discrete actions, on SB3's DQN networks: :class:`DiscreteCQL`,
:class:`DiscreteBCQ`, :class:`DiscreteIQL`, and offline Double DQN (:class:`DiscreteQLearning`); and CQL on
sb3-contrib's QR-DQN network, :class:`DiscreteQRCQL` (imported on first use: it needs sb3-contrib)."""

from typing import Any

from sb3_offline.common.declaration import Algorithm
from sb3_offline.common.samplers import convert_common, draw_common, draw_discrete_common, draw_expectile_beta
from sb3_offline.discrete.base import DiscreteQLearning, DiscreteQPolicy
from sb3_offline.discrete.bcq import DiscreteBCQ, DiscreteBCQPolicy
from sb3_offline.discrete.cql import DiscreteCQL
from sb3_offline.discrete.iql import DiscreteIQL, DiscreteIQLPolicy


def sample_discrete_cql_params(trial, n_actions: int, n_envs: int, additional_args: dict) -> dict:
    """DiscreteCQL: the penalty weight alpha."""
    params = {"cql_alpha": trial.suggest_float("cql_alpha", 0.1, 10.0, log=True)}
    return convert_common(draw_discrete_common(trial, params))


def sample_discrete_qrcql_params(trial, n_actions: int, n_envs: int, additional_args: dict) -> dict:
    """DiscreteQRCQL: the penalty weight alpha (the number of quantiles stays the yml's)."""
    params = {"cql_alpha": trial.suggest_float("cql_alpha", 0.1, 10.0, log=True)}
    return convert_common(draw_discrete_common(trial, params))


def sample_discrete_bcq_params(trial, n_actions: int, n_envs: int, additional_args: dict) -> dict:
    """DiscreteBCQ: the imitation threshold and the imitator's logit regularizer."""
    params = {"threshold": trial.suggest_float("threshold", 0.05, 0.6),
              "imitation_beta": trial.suggest_float("imitation_beta", 1e-3, 0.5, log=True)}  # fmt: skip
    return convert_common(draw_discrete_common(trial, params))


def sample_discrete_iql_params(trial, n_actions: int, n_envs: int, additional_args: dict) -> dict:
    """DiscreteIQL: the expectile and the inverse temperature, as IQL (one learning rate for all its networks)."""
    return convert_common(draw_common(trial, draw_expectile_beta(trial, {})))


ALGORITHMS = (
    Algorithm("discrete_cql", DiscreteCQL, sample_discrete_cql_params, box=False, discrete=True, seed_batch=True,
              tiny={"target_update_interval": 50}),
    Algorithm("discrete_bcq", DiscreteBCQ, sample_discrete_bcq_params, box=False, discrete=True, seed_batch=True,
              tiny={"target_update_interval": 50}),
    Algorithm("discrete_iql", DiscreteIQL, sample_discrete_iql_params, box=False, discrete=True, seed_batch=True),
    Algorithm("discrete_qrcql", "sb3_offline.discrete.qrcql:DiscreteQRCQL", sample_discrete_qrcql_params, box=False,
              discrete=True, seed_batch=True, extra="contrib",
              tiny={"target_update_interval": 50, "policy_kwargs": {"n_quantiles": 8}}),
)


def __getattr__(name: str) -> Any:
    if name in ("DiscreteQRCQL", "QuantileQPolicy"):
        from sb3_offline.discrete import qrcql  # on sb3-contrib, the [contrib] extra: imported when it is asked for

        return getattr(qrcql, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "ALGORITHMS",
    "DiscreteBCQ",
    "DiscreteBCQPolicy",
    "DiscreteCQL",
    "DiscreteIQL",
    "DiscreteIQLPolicy",
    "DiscreteQLearning",
    "DiscreteQRCQL",
    "DiscreteQPolicy",
    "QuantileQPolicy",
]
