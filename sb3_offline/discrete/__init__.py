"""Offline and offline-to-online RL with Discrete actions, on SB3's DQN networks: :class:`DiscreteCQL`,
:class:`DiscreteBCQ`, :class:`DiscreteIQL`, and offline Double DQN (:class:`DiscreteQLearning`); and CQL on
sb3-contrib's QR-DQN network, :class:`DiscreteQRCQL` (imported on first use: it needs sb3-contrib)."""

from typing import Any

from sb3_offline.discrete.base import DiscreteQLearning, DiscreteQPolicy
from sb3_offline.discrete.bcq import DiscreteBCQ, DiscreteBCQPolicy
from sb3_offline.discrete.cql import DiscreteCQL
from sb3_offline.discrete.iql import DiscreteIQL, DiscreteIQLPolicy


def __getattr__(name: str) -> Any:
    if name in ("DiscreteQRCQL", "QuantileQPolicy"):
        from sb3_offline.discrete import qrcql

        return getattr(qrcql, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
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
