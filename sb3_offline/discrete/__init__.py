"""Offline and offline-to-online RL with Discrete actions, on SB3's DQN networks: :class:`DiscreteCQL`,
:class:`DiscreteBCQ`, and offline Double DQN (:class:`DiscreteQLearning`)."""

from sb3_offline.discrete.base import DiscreteQLearning, DiscreteQPolicy
from sb3_offline.discrete.bcq import DiscreteBCQ, DiscreteBCQPolicy
from sb3_offline.discrete.cql import DiscreteCQL

__all__ = ["DiscreteBCQ", "DiscreteBCQPolicy", "DiscreteCQL", "DiscreteQLearning", "DiscreteQPolicy"]
