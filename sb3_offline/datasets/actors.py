"""What acts in a collection: a random policy, an SB3 model, or any callable, as one function from an observation to
an env action (:func:`make_actor`). Where a processor's float32 rounding would change an action (and with it the rest
of an episode), the model acts in float64: DQN's argmax (:func:`_float64_greedy`), and for the pinned HalfCheetah
recipe SAC's stochastic action on a grid (:func:`float64_gridded_sac`), so that every machine collects the same
bytes."""

from __future__ import annotations

import copy
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3 import DQN, SAC
from stable_baselines3.common.preprocessing import is_image_space
from stable_baselines3.common.torch_layers import FlattenExtractor
from stable_baselines3.sac.policies import LOG_STD_MAX, LOG_STD_MIN

PolicyLike = Any  # "random", None, an SB3 BaseAlgorithm, or a callable obs -> action


def _float64_greedy(model: Any) -> Callable[[np.ndarray], np.ndarray] | None:
    """The greedy action of an SB3 DQN on flat observations, from its Q-values in float64 (``None`` for anything
    else). Its float32 Q-values of two actions can be one ulp apart (on the Acrobot recipe, 3 of 380 medium episodes
    have such a step: ``scripts/q_ties.py``), and which one is larger then depends on the processor's matrix kernels:
    one flipped action and the rest of the episode differs. In float64 a tie that close is about 10^9 times rarer.

    Only where SB3's preprocessing is a cast to float32 and a flatten (a float32, non-image ``Box``, as the
    recipes' envs have); anything else acts through ``predict``."""
    if not isinstance(model, DQN) or not isinstance(model.q_net.features_extractor, FlattenExtractor):
        return None
    space = model.observation_space
    if not isinstance(space, spaces.Box) or space.dtype != np.float32 or is_image_space(space):
        return None
    q_net = copy.deepcopy(model.q_net).to("cpu").double()

    def act(obs: np.ndarray) -> np.ndarray:
        with th.no_grad():  # SB3 casts the observation to float32 first: so does this
            x = th.as_tensor(np.asarray(obs, dtype=np.float32).reshape(1, -1)).double()
            return np.asarray(int(q_net.q_net(q_net.features_extractor(x)).argmax(dim=1)[0]))

    return act


def float64_gridded_sac(model: Any, bits: int) -> Callable[[np.ndarray], np.ndarray]:
    """An SB3 SAC's stochastic action (``predict(obs, deterministic=False)``'s distribution) computed in float64
    and rounded to a multiple of ``2**-bits`` in the policy's [-1, 1] scale, then mapped to the action space.

    The float32 action ``predict`` gives depends on the processor: its matrix kernels round otherwise, and on
    HalfCheetah's checkpoints a one-row and a batched forward give other float32 actions in 45 to 60 % of the
    dimensions (up to 2.5e-6 apart). In float64 they are at most about 1e-14 apart, so rounding to the grid moves an
    action only when it lies that close to a rounding boundary: an expected 4e-11 an action at ``bits=16`` (a grid
    of 1.5e-5). ``scripts/action_rounding.py`` measures both. The network runs in NumPy (its BLAS, not torch's:
    another implementation, which the grid absorbs too), faster than torch on one row. The noise is drawn from
    torch's RNG as a float64 normal, one per dimension, so a collection seeded per episode (:func:`rollout_episodes`)
    draws the same noise everywhere (below 16 dimensions torch draws float32 and float64 normals one by one from the
    same uniforms, so the noise is also ``predict``'s to about 1e-7; from 16 on it draws them otherwise). For a SAC on a Box
    observation that SB3 only casts to float32 and flattens, with an ``MlpPolicy`` and no gSDE."""
    if not isinstance(model, SAC) or model.use_sde or not isinstance(model.actor.features_extractor, FlattenExtractor):
        raise TypeError(f"a float64 gridded actor needs an SB3 SAC with an MlpPolicy and no gSDE, not {model!r}")
    if not isinstance(model.action_space, spaces.Box):
        raise TypeError(f"a float64 gridded actor needs a Box action space, not {model.action_space}")
    obs_space = model.observation_space
    if not isinstance(obs_space, spaces.Box) or is_image_space(obs_space):
        raise TypeError(f"a float64 gridded actor needs a non-image Box observation space, not {obs_space}")
    layers: list[Any] = []  # the actor's MLP in NumPy float64: (weight.T, bias), or an activation
    for module in model.actor.latent_pi:
        if isinstance(module, th.nn.Linear):
            layers.append(_float64_linear(module))
        elif isinstance(module, (th.nn.ReLU, th.nn.Tanh)):
            layers.append(np.tanh if isinstance(module, th.nn.Tanh) else _relu)
        else:
            raise TypeError(f"a float64 gridded actor takes Linear, ReLU and Tanh layers, not {module}")
    mu, log_std = _float64_linear(model.actor.mu), _float64_linear(model.actor.log_std)
    head = (np.concatenate([mu[0], log_std[0]], axis=1), np.concatenate([mu[1], log_std[1]]))
    space = model.action_space
    n = mu[1].shape[0]
    low, high = space.low.astype(np.float64), space.high.astype(np.float64)
    step = 2.0**-bits

    def act(obs: np.ndarray) -> np.ndarray:
        h = np.asarray(obs, dtype=np.float32).reshape(-1).astype(np.float64)  # SB3 casts to float32 first: so does this
        for layer in layers:
            h = layer(h) if callable(layer) else h @ layer[0] + layer[1]
        out = h @ head[0] + head[1]
        noise = th.randn(1, n, dtype=th.float64).numpy()[0]
        scaled = np.tanh(out[:n] + np.exp(np.clip(out[n:], LOG_STD_MIN, LOG_STD_MAX)) * noise)
        scaled = np.clip(np.round(scaled / step) * step, -1.0, 1.0).reshape(space.shape)
        return (low + 0.5 * (scaled + 1.0) * (high - low)).astype(space.dtype)

    return act


def _float64_linear(layer: th.nn.Linear) -> tuple[np.ndarray, np.ndarray]:
    """A torch ``Linear`` as NumPy float64 arrays: its weight transposed (``x @ w``) and its bias."""
    weight = layer.weight.detach().cpu().double().numpy()
    bias = layer.bias.detach().cpu().double().numpy() if layer.bias is not None else np.zeros(weight.shape[0])
    return np.ascontiguousarray(weight.T), bias


def _relu(x: np.ndarray) -> np.ndarray:
    return np.maximum(x, 0.0)


def _epsilon_greedy(model: Any, greedy: Callable[[np.ndarray], np.ndarray]) -> Callable[[np.ndarray], np.ndarray]:
    """``DQN.predict(obs, deterministic=False)``, the same draws in the same order, with ``greedy`` for its argmax."""

    def act(obs: np.ndarray) -> np.ndarray:
        if np.random.rand() < model.exploration_rate:
            return np.array(model.action_space.sample())
        return greedy(obs)

    return act


def make_actor(policy: PolicyLike, env: gym.Env, deterministic: bool = False) -> Callable[[np.ndarray], np.ndarray]:
    """Turn ``policy`` into a function from one observation to one env action."""
    if policy is None or (isinstance(policy, str) and policy == "random"):
        return lambda obs: env.action_space.sample()
    greedy = _float64_greedy(policy)
    if greedy is not None:
        return greedy if deterministic else _epsilon_greedy(policy, greedy)
    if hasattr(policy, "predict"):
        return lambda obs: policy.predict(obs, deterministic=deterministic)[0]
    if callable(policy):
        return policy
    raise TypeError(f"policy must be 'random', an SB3 model or a callable, not {policy!r}")
