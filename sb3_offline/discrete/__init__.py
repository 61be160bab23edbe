"""Offline and offline-to-online RL with Discrete actions, on SB3's DQN networks."""

from sb3_offline.discrete.cql import DiscreteCQL, DiscreteQPolicy

__all__ = ["DiscreteCQL", "DiscreteQPolicy"]
