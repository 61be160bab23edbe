"""The seed study's off-policy protocol from uniform samples, for any SB3 off-policy algorithm, without forking
``learn()``.

Each step: a state s ~ U(state box) and an action a ~ U(action box); the env is set to s and steps once with a; the
algorithm receives (s, a, r, s', terminated) and takes its gradient step(s) as usual (``train_freq=1``,
``gradient_steps=1``: one per sample).

Two pieces, because SB3 stores the observation it saw before the step and the action its policy chose:

- :class:`UniformTransitions`, an env wrapper: its ``step`` ignores the policy's action, makes the uniform transition
  and returns s' with ``truncated=True`` (each transition is an episode of one step; a termination stays a
  termination), and puts s's observation and a (scaled to [-1, 1], as SB3's buffers hold actions) in the step's info;
- :func:`feed_uniform_transitions`, which makes the model's replay buffer store that observation and action in place
  of the ones SB3 passes it. It swaps the buffer's class for a subclass of its own class whose ``add`` reads them from
  the infos, so it works for SB3's ``ReplayBuffer`` and this project's ``OfflineReplayBuffer`` alike.

Why not a data source that bypasses ``collect_rollouts``: SB3's loop (callbacks, logging, ``num_timesteps``, the
training schedule) stays exactly SB3's, and the policy's forward pass per step is the only wasted work.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.envs.classic_control.cartpole import CartPoleEnv

from sb3_offline.envs import CONTINUOUS_CARTPOLE_ID, StateSettable
from sb3_offline.envs.state import settable_envs

UNIFORM_OBSERVATION = "uniform_observation"
UNIFORM_ACTION = "uniform_action"


class UniformTransitions(gym.Wrapper):
    """Every ``step`` is one uniform transition of the seed study's protocol (see the module's docstring).

    ``reset(seed=...)`` resets the env once (LunarLander draws its terrain there) and seeds the state and action
    draws; later resets, which SB3 makes after every one-step episode, only return the current observation.
    """

    def __init__(self, env: gym.Env):
        if not isinstance(env.action_space, spaces.Box):
            name = env.spec.id if env.spec is not None else type(env.unwrapped).__name__
            cartpole = isinstance(env.unwrapped, CartPoleEnv)
            hint = f" For CartPole use {CONTINUOUS_CARTPOLE_ID} (registered by sb3_offline.envs)." if cartpole else ""
            raise ValueError(
                f"{name} has {env.action_space} actions: the uniform protocol needs continuous (Box) actions, drawn "
                f"uniformly from their box.{hint} The state-settable envs: {settable_envs()}."
            )
        env = env if isinstance(env, StateSettable) else StateSettable(env)
        super().__init__(env)
        self._rng = np.random.default_rng()
        self._obs: Any = None
        low, high = env.action_space.low.astype(np.float64), env.action_space.high.astype(np.float64)
        self._low, self._high = low, high

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        if self._obs is None or seed is not None:
            self._rng = np.random.default_rng(seed)
            self._obs, info = self.env.reset(seed=seed, options=options)
            return self._obs, info
        return self._obs, {}

    def step(self, action):
        state = self.env.sample_state()
        observation = self.env.set_state(state)
        scaled = self._rng.uniform(-1.0, 1.0, size=self._low.shape)
        uniform = (self._low + (scaled + 1.0) * 0.5 * (self._high - self._low)).astype(self.env.action_space.dtype)
        next_obs, reward, terminated, _, info = self.env.step(uniform)
        self._obs = next_obs
        info = {**info, UNIFORM_OBSERVATION: np.asarray(observation), UNIFORM_ACTION: scaled.astype(np.float32)}
        return next_obs, reward, terminated, True, info


_BUFFER_CLASSES: dict[type, type] = {}


def _uniform_buffer_class(base: type) -> type:
    if base not in _BUFFER_CLASSES:

        def add(self, obs, next_obs, action, reward, done, infos):
            if all(UNIFORM_OBSERVATION in info for info in infos):
                obs = np.stack([info[UNIFORM_OBSERVATION] for info in infos]).reshape(np.shape(obs))
                action = np.stack([info[UNIFORM_ACTION] for info in infos]).reshape(np.shape(action))
            return base.add(self, obs, next_obs, action, reward, done, infos)

        name = f"Uniform{base.__name__}"
        _BUFFER_CLASSES[base] = globals()[name] = type(name, (base,), {"add": add, "__module__": __name__})
    return _BUFFER_CLASSES[base]  # a module attribute of its name: a checkpoint's pickled buffer finds its class


def feed_uniform_transitions(model):
    """Make ``model``'s replay buffer store each step's uniform (s, a) from :class:`UniformTransitions`' infos (rows
    without them are stored as given). Returns the model. Apply again after ``load()``, which builds a new buffer."""
    buffer = model.replay_buffer
    if type(buffer) not in _BUFFER_CLASSES.values():
        buffer.__class__ = _uniform_buffer_class(type(buffer))
    return model
