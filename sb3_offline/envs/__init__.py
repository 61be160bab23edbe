"""State-settable envs for the seed study's protocols: set the env to any state of a box, then step once.

``StateSettable(env)`` wraps a gymnasium env whose unwrapped class has a state adapter here: Pendulum,
MountainCarContinuous, the continuous-action CartPole registered by this module (``sb3-offline/ContinuousCartPole-v0``)
and LunarLanderContinuous (``pip install -e ".[box2d]"``). Each adapter knows the env's physical state, the box the
study sampled it from (``state_space``), how to read it and how to set it::

    env = StateSettable(gym.make("Pendulum-v1"))
    env.reset(seed=0)
    obs = env.set_state(env.state_space.sample())    # the observation of that state
    obs, reward, terminated, truncated, info = env.step(action)

``gym.make("sb3_offline.envs:sb3-offline/ContinuousCartPole-v0")`` imports this module, which registers the env.
"""

from __future__ import annotations

import gymnasium as gym

from sb3_offline.envs.classic import CONTINUOUS_CARTPOLE_ID, ContinuousCartPoleEnv
from sb3_offline.envs.state import STATE_ADAPTERS, StateAdapter, StateSettable, adapter_for

if CONTINUOUS_CARTPOLE_ID not in gym.registry:
    gym.register(CONTINUOUS_CARTPOLE_ID, entry_point="sb3_offline.envs.classic:ContinuousCartPoleEnv", max_episode_steps=500)

__all__ = [
    "CONTINUOUS_CARTPOLE_ID",
    "STATE_ADAPTERS",
    "ContinuousCartPoleEnv",
    "StateAdapter",
    "StateSettable",
    "adapter_for",
]
