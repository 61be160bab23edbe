"""AWAC's networks (CORL's): a Gaussian actor with a linear mean and a state-independent log-std, twin Q (one
batched ensemble) and its Polyak target, 3x256 each."""

from __future__ import annotations

from typing import Any

import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, create_mlp
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule
from torch import nn

from sb3_offline.common.losses import gaussian_log_prob
from sb3_offline.common.policies import OfflinePolicy
from sb3_offline.common.replica_layers import randn
from sb3_offline.common.torch_layers import NormalizedFlattenExtractor


class AWACActor(BasePolicy):
    """``N(mlp(s), exp(clamp(log_std, log_std_min, log_std_max))^2)`` in the scaled action space, the mean linear
    (no tanh) and the log-std one learned vector (initially 0), as CORL's AWAC; actions are clamped to [-1, 1]."""

    def __init__(self, observation_space: spaces.Space, action_space: spaces.Box, net_arch: list[int],
                 features_extractor: BaseFeaturesExtractor, features_dim: int, activation_fn: type[nn.Module] = nn.ReLU,
                 log_std_min: float = -20.0, log_std_max: float = 2.0, normalize_images: bool = True):  # fmt: skip
        super().__init__(observation_space, action_space, features_extractor=features_extractor,
                         normalize_images=normalize_images, squash_output=True)  # fmt: skip
        action_dim = int(action_space.shape[0])
        self.log_std_min, self.log_std_max = log_std_min, log_std_max
        self.mu = nn.Sequential(*create_mlp(features_dim, action_dim, net_arch, activation_fn))
        self.log_std = nn.Parameter(th.zeros(action_dim))

    def clamped_log_std(self) -> th.Tensor:
        return self.log_std.clamp(self.log_std_min, self.log_std_max)

    def log_prob_from_features(self, features: th.Tensor, actions: th.Tensor) -> th.Tensor:
        """``log N(actions; mean(s), std)`` summed over action dimensions, [B, 1] (the unclamped Gaussian)."""
        return self.log_prob_around(self.mu(features), actions)

    def log_prob_around(self, mean: th.Tensor, actions: th.Tensor) -> th.Tensor:
        """:meth:`log_prob_from_features` from the mean ``mu(s)`` already computed."""
        return gaussian_log_prob(actions, mean, self.clamped_log_std())

    def sample_from_features(self, features: th.Tensor, generator: th.Generator | None = None) -> th.Tensor:
        """One action per state from the Gaussian, clamped to [-1, 1]."""
        return self.sample_around(self.mu(features), generator)

    def sample_around(self, mean: th.Tensor, generator: th.Generator | None = None) -> th.Tensor:
        """:meth:`sample_from_features` from the mean ``mu(s)`` already computed."""
        noise = randn(mean.shape, generator, device=mean.device, dtype=mean.dtype)
        return (mean + self.clamped_log_std().exp() * noise).clamp(-1.0, 1.0)

    def forward(self, obs: th.Tensor, deterministic: bool = False) -> th.Tensor:
        features = self.extract_features(obs, self.features_extractor)
        if deterministic:
            return self.mu(features).clamp(-1.0, 1.0)
        return self.sample_from_features(features)

    def _predict(self, observation: PyTorchObs, deterministic: bool = False) -> th.Tensor:
        return self(observation, deterministic)


class AWACPolicy(OfflinePolicy):
    """Actor, twin Q as one ensemble and its target, on one shared observation normalizer; the actor and the critics
    have their own optimizers (the actor steps after the critics, on their updated values).

    :param net_arch: hidden layers of the actor and the critics (default [256, 256, 256], CORL), or a dict with ``pi``
        and ``qf``.
    :param n_critics: Q-networks in the ensemble (2).
    :param log_std_min: lower clamp of the actor's log-std (CORL: -20).
    :param log_std_max: upper clamp (2).
    """

    actor: AWACActor

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Box,
        lr_schedule: Schedule,
        net_arch: list[int] | dict[str, list[int]] | None = None,
        activation_fn: type[nn.Module] = nn.ReLU,
        n_critics: int = 2,
        log_std_min: float = -20.0,
        log_std_max: float = 2.0,
        features_extractor_class: type[BaseFeaturesExtractor] = NormalizedFlattenExtractor,
        features_extractor_kwargs: dict[str, Any] | None = None,
        normalize_images: bool = True,
        optimizer_class: type[th.optim.Optimizer] = th.optim.Adam,
        optimizer_kwargs: dict[str, Any] | None = None,
    ):
        net_arch = [256, 256, 256] if net_arch is None else net_arch
        super().__init__(observation_space, action_space, net_arch, activation_fn, n_critics, log_std_min, log_std_max,
                         features_extractor_class, features_extractor_kwargs, normalize_images, optimizer_class,
                         optimizer_kwargs)  # fmt: skip
        arch = net_arch if isinstance(net_arch, dict) else {"pi": net_arch, "qf": net_arch}
        self.actor = AWACActor(observation_space, action_space, arch["pi"], self.features_extractor,
                               self.features_extractor.features_dim, activation_fn, log_std_min, log_std_max,
                               normalize_images)  # fmt: skip
        self.critic = self._make_critic(arch["qf"])
        self.critic_target = self._make_target(self.critic, arch["qf"])
        self.actor.optimizer = self.optimizer_class(self.actor.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs)
        self.critic.optimizer = self.optimizer_class(self.critic.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs)


MlpPolicy = AWACPolicy
