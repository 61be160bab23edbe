"""Offline and offline-to-online RL with Discrete actions, on SB3's DQN networks: :class:`DiscreteCQL`,
:class:`DiscreteBCQ`, :class:`DiscreteIQL`, and offline Double DQN (:class:`DiscreteQLearning`)."""

from sb3_offline.discrete.base import DiscreteQLearning, DiscreteQPolicy
from sb3_offline.discrete.bcq import DiscreteBCQ, DiscreteBCQPolicy
from sb3_offline.discrete.cql import DiscreteCQL
from sb3_offline.discrete.iql import DiscreteIQL, DiscreteIQLPolicy

__all__ = [
    "DiscreteBCQ",
    "DiscreteBCQPolicy",
    "DiscreteCQL",
    "DiscreteIQL",
    "DiscreteIQLPolicy",
    "DiscreteQLearning",
    "DiscreteQPolicy",
]
