"""The state adapters' interface and the wrapper that exposes them."""

from __future__ import annotations

import importlib
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces


class StateAdapter:
    """How to read and set the physical state of one kind of env (its unwrapped class).

    ``state_space`` is the box the seed study sampled states from; ``set_state`` puts the unwrapped env in a state
    and returns the observation the env would give there, so that the next ``step`` is the one the env takes from
    that state.
    """

    env_class: type
    state_space: spaces.Box
    # The env id to name for it (for CartPole the continuous-action one: the protocols need Box actions).
    env_id: str | None = None

    def get_state(self, env: gym.Env) -> np.ndarray:
        raise NotImplementedError

    def set_state(self, env: gym.Env, state: np.ndarray) -> np.ndarray:
        raise NotImplementedError


# Filled by the adapters' modules: unwrapped env class -> adapter.
STATE_ADAPTERS: dict[type, StateAdapter] = {}
# Adapters whose module needs an optional package, imported by name on first use (their module registers them): the
# adapters sit above this interface, and no import runs back down to them.
LAZY_ADAPTERS = {"LunarLander": "sb3_offline.envs.lunar_lander"}  # box2d


def register_adapter(adapter: StateAdapter) -> StateAdapter:
    STATE_ADAPTERS[adapter.env_class] = adapter
    return adapter


def adapter_for(env: gym.Env) -> StateAdapter:
    """The adapter of ``env``'s unwrapped class (LunarLander's is loaded on first use: it needs box2d)."""
    unwrapped = env.unwrapped
    module = LAZY_ADAPTERS.get(type(unwrapped).__name__)
    if module is not None and type(unwrapped) not in STATE_ADAPTERS:
        importlib.import_module(module)  # registers its adapter
    for cls in type(unwrapped).__mro__:
        if cls in STATE_ADAPTERS:
            return STATE_ADAPTERS[cls]
    raise ValueError(f"{type(unwrapped).__name__} has no state adapter: the state-settable envs are {settable_envs()}")


def settable_envs() -> str:
    """The state-settable envs, by id and class, for messages (LunarLander's even before its adapter is loaded)."""
    names = [f"{a.env_id} ({cls.__name__})" if a.env_id else cls.__name__ for cls, a in STATE_ADAPTERS.items()]
    if not any(cls.__name__ == "LunarLander" for cls in STATE_ADAPTERS):
        names.append("LunarLanderContinuous-v3 (LunarLander, with box2d)")
    return ", ".join(names)


class StateSettable(gym.Wrapper):
    """An env that can be set to a state: ``set_state(state)`` returns the observation of that state.

    ``state_space`` is the box of states (the seed study's), seeded by ``reset(seed=...)`` like the action space, so
    ``sample_state()`` draws reproducible uniform states. The wrapper changes nothing else: ``step`` is the env's own,
    and a ``TimeLimit`` below it keeps counting steps across ``set_state`` calls (reset the env to restart it).
    """

    def __init__(self, env: gym.Env):
        super().__init__(env)
        self.adapter = adapter_for(env)
        self.state_space = spaces.Box(
            self.adapter.state_space.low, self.adapter.state_space.high, dtype=self.adapter.state_space.dtype
        )

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        if seed is not None:
            self.state_space.seed(seed)
        return super().reset(seed=seed, options=options)

    def get_state(self) -> np.ndarray:
        return self.adapter.get_state(self.env.unwrapped)

    def set_state(self, state) -> np.ndarray:
        state = np.asarray(state, dtype=np.float64)
        if state.shape != self.state_space.shape:
            name = type(self.env.unwrapped).__name__
            raise ValueError(f"a state of {name} has shape {self.state_space.shape}, not {state.shape}")
        return self.adapter.set_state(self.env.unwrapped, state)

    def sample_state(self) -> np.ndarray:
        """A state drawn uniformly from ``state_space``."""
        return self.state_space.sample().astype(np.float64)
