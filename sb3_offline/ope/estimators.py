"""Offline estimators of a policy's quality, from data alone (no env).

Each is computed on episodes of a dataset (best: the held-out validation episodes a model never trained on,
``model.validation_data``), from two functions of the model: its Q estimate ``q(s, a)`` and its deterministic
policy ``pi(s)`` (see :func:`model_functions` for which network each algorithm uses). The definitions follow
d3rlpy's evaluators, with two differences that the docs state: every estimator works on whole episodes (d3rlpy cuts
them into windows of 1024 steps, so its initial-state value also averages s_1024, s_2048, ...), and
``soft_opc``'s threshold has a default.

- ``td_error``: mean over transitions of ``(Q(s, a) - r - gamma (1 - terminated) Q(s', pi(s')))^2``, with the reward
  as the critic learned it (``reward_scale`` / ``reward_bias`` / ``normalize_reward`` applied); a time-limit
  truncation bootstraps, as in training.
- ``average_value``: mean over the data's states of ``Q(s, pi(s))``.
- ``initial_state_value``: mean of ``Q(s_0, pi(s_0))`` over the true first state of every episode: the estimate of
  the policy's discounted return from the data's start distribution (Paine et al. 2020).
- ``discounted_advantage``: mean over transitions of ``sum_{t' >= t} gamma^(t'-t) A(s_t', a_t')`` within the episode,
  ``A(s, a) = Q(s, a_data) - Q(s, pi(s))`` (Murphy 2005): the lower, the more the policy prefers its own actions
  to the data's.
- ``soft_opc``: mean ``Q(s, a_data)`` over the transitions of successful episodes (undiscounted return >=
  ``threshold``) minus the mean over all (Irpan et al. 2019). Default threshold: the 75th percentile of the
  episodes' returns, so the best quarter of the episodes counts as successful.
- ``action_difference``: mean over states of ``sum_i (a_data_i - pi(s)_i)^2``, actions in SB3's [-1, 1] scale; for
  Discrete actions, the fraction of states where ``pi(s)`` is not the data's action.
- ``dataset_q``: mean ``Q(s, a_data)``: the value Kumar et al. (2021) watch over training; its peak marks the
  checkpoint to keep before the fall of overfitting (:class:`~sb3_offline.ope.callbacks.OfflineEvaluationCallback`
  tracks it).

Values (``average_value``, ``initial_state_value``, ``dataset_q``) are in the env's reward units: the critic's
``(Q - bias / (1 - gamma)) / scale`` (exact for ``reward_scale`` alone, the infinite-horizon conversion for a bias);
``discounted_advantage`` and ``soft_opc``, differences of Q, are divided by the scale; ``td_error`` stays in the
critic's squared units.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import torch as th
from gymnasium import spaces

from sb3_offline.common.buffers import discounted_returns_to_go, transform_rewards
from sb3_offline.datasets.loading import OfflineData

ESTIMATORS = (
    "td_error",
    "average_value",
    "initial_state_value",
    "discounted_advantage",
    "soft_opc",
    "action_difference",
    "dataset_q",
)
# The estimates where higher should mean a better policy (the others rank the other way round, or not at all).
HIGHER_IS_BETTER = {"average_value": True, "initial_state_value": True, "soft_opc": True, "dataset_q": True,
                    "discounted_advantage": False, "td_error": False, "action_difference": False}  # fmt: skip

QFunction = Callable[[th.Tensor, th.Tensor], th.Tensor]
PolicyFunction = Callable[[th.Tensor], th.Tensor]
CHUNK = 16_384  # rows per forward pass


@dataclass(frozen=True)
class ModelFunctions:
    """What the estimators need of a model: ``q(obs, actions) -> [n]``, ``pi(obs) -> [n, act_dim]`` (deterministic,
    actions in [-1, 1]), the discount, and the reward transform its critic learned under."""

    q: QFunction
    pi: PolicyFunction
    gamma: float
    reward_scale: float = 1.0
    reward_bias: float = 0.0
    device: th.device = th.device("cpu")
    discrete: bool = False  # Discrete actions: pi(s) and the data's actions are indices

    def to_env_units(self, value: float) -> float:
        return (value - self.reward_bias / (1.0 - self.gamma)) / self.reward_scale


def q_function(policy) -> QFunction:
    """The Q estimate each algorithm acts on: ``policy.q_estimate`` where the policy has one (this project's
    policies: the minimum over the ensemble for SAC-N, EDAC, CQL, Cal-QL and IQL; AFU's Q network, member 0 of its
    critic, the others being advantage networks), else the minimum over an SB3 critic's heads (SAC, TD3, DDPG).

    For this project's models it is the estimate ``model.predict_value(obs, action)`` gives
    (:meth:`~sb3_offline.common.inference.Inference.predict_value`), here on tensors already on the device, actions
    in [-1, 1] as the data holds them, with no round trip through numpy and the env's units."""
    if callable(getattr(policy, "q_estimate", None)):
        return lambda obs, actions: policy.q_estimate(obs, actions).reshape(-1)
    critic = getattr(policy, "critic", None)
    if critic is None:
        raise TypeError(f"{type(policy).__name__} has no critic: offline estimators need a Q function")
    return lambda obs, actions: th.cat(critic(obs, actions), dim=1).min(dim=1).values


def model_functions(model) -> ModelFunctions:
    """:class:`ModelFunctions` of an SB3 model (ours, or SAC / TD3 / DDPG)."""
    policy = model.policy
    buffer = getattr(model, "replay_buffer", None)
    scale, bias = getattr(buffer, "reward_scale", 1.0), getattr(buffer, "reward_bias", 0.0)
    if buffer is None:  # a loaded model before its buffer exists: the saved settings
        scale = getattr(model, "reward_normalizer", 1.0) * getattr(model, "reward_scale", 1.0)
        bias = getattr(model, "reward_bias", 0.0)
    return ModelFunctions(
        q=q_function(policy), pi=lambda obs: policy._predict(obs, deterministic=True), gamma=float(model.gamma),
        reward_scale=float(scale), reward_bias=float(bias), device=policy.device,
        discrete=isinstance(model.action_space, spaces.Discrete),
    )  # fmt: skip


@dataclass
class Pass:
    """One pass of the networks over the data: ``Q(s, a_data)``, ``Q(s, pi(s))``, ``Q(s', pi(s'))`` and ``pi(s)``."""

    q_data: np.ndarray
    q_pi: np.ndarray
    q_next_pi: np.ndarray
    pi: np.ndarray


def network_pass(fns: ModelFunctions, data: OfflineData) -> Pass:
    outs: dict[str, list[np.ndarray]] = {"q_data": [], "q_pi": [], "q_next_pi": [], "pi": []}
    with th.no_grad():
        for start in range(0, len(data), CHUNK):
            rows = slice(start, start + CHUNK)
            obs = th.as_tensor(data.observations[rows], device=fns.device)
            next_obs = th.as_tensor(data.next_observations[rows], device=fns.device)
            actions = th.as_tensor(data.actions[rows], device=fns.device)
            pi = fns.pi(obs).reshape(actions.shape)
            outs["q_data"].append(fns.q(obs, actions).cpu().numpy())
            outs["q_pi"].append(fns.q(obs, pi).cpu().numpy())
            outs["q_next_pi"].append(fns.q(next_obs, fns.pi(next_obs).reshape(actions.shape)).cpu().numpy())
            outs["pi"].append(pi.cpu().numpy())
    return Pass(**{k: np.concatenate(v).astype(np.float64) for k, v in outs.items()})


def default_soft_opc_threshold(data: OfflineData) -> float:
    """The 75th percentile of the episodes' undiscounted returns."""
    return float(np.percentile(data.episode_returns(), 75))


def td_error(fns: ModelFunctions, data: OfflineData, p: Pass) -> float:
    rewards = transform_rewards(data.rewards.astype(np.float64), fns.reward_scale, fns.reward_bias)
    target = rewards + fns.gamma * (1.0 - data.terminations) * p.q_next_pi
    return float(np.mean((p.q_data - target) ** 2))


def estimate(
    model_or_functions,
    data: OfflineData,
    estimators: Sequence[str] = ESTIMATORS,
    soft_opc_threshold: float | None = None,
) -> dict[str, float]:
    """The ``estimators`` (names of :data:`ESTIMATORS`) of a model (or :class:`ModelFunctions`) on ``data``."""
    unknown = sorted(set(estimators) - set(ESTIMATORS))
    if unknown:
        raise ValueError(f"unknown estimators {unknown}; the estimators are {list(ESTIMATORS)}")
    if len(data) == 0:
        raise ValueError("the offline estimators need data: the episodes given hold no transition")
    fns = model_or_functions if isinstance(model_or_functions, ModelFunctions) else model_functions(model_or_functions)
    policy = getattr(model_or_functions, "policy", None)
    was_training = getattr(policy, "training", False)
    if policy is not None:
        policy.set_training_mode(False)
    try:
        p = network_pass(fns, data)
    finally:
        if policy is not None:
            policy.set_training_mode(was_training)
    out: dict[str, float] = {}
    for name in estimators:
        if name == "td_error":
            out[name] = td_error(fns, data, p)
        elif name == "average_value":
            out[name] = fns.to_env_units(float(np.mean(p.q_pi)))
        elif name == "initial_state_value":
            out[name] = fns.to_env_units(float(np.mean(p.q_pi[data.episode_starts])))
        elif name == "discounted_advantage":
            sums = discounted_returns_to_go(p.q_data - p.q_pi, data.episode_ends, fns.gamma)
            out[name] = float(np.mean(sums)) / fns.reward_scale
        elif name == "soft_opc":
            threshold = default_soft_opc_threshold(data) if soft_opc_threshold is None else soft_opc_threshold
            success = np.repeat(data.episode_returns() >= threshold, data.episode_ends - data.episode_starts)
            if not success.any():
                out[name] = float("nan")
            else:
                out[name] = float(np.mean(p.q_data[success]) - np.mean(p.q_data)) / fns.reward_scale
        elif name == "action_difference":
            if fns.discrete:  # the fraction of states where the policy's action is not the data's
                out[name] = float(np.mean(data.actions[:, 0] != p.pi[:, 0]))
            else:
                out[name] = float(np.mean(np.sum((data.actions - p.pi) ** 2, axis=1)))
        elif name == "dataset_q":
            out[name] = fns.to_env_units(float(np.mean(p.q_data)))
    return out
