"""IQL's networks: a Gaussian (or deterministic) actor, twin Q as one ensemble, and V."""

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
from sb3_offline.common.replica_layers import per_row
from sb3_offline.common.torch_layers import NormalizedFlattenExtractor


class IQLActor(BasePolicy):
    """``mean = tanh(mlp(s))`` in the scaled action space, with a state-independent log-std (CORL's IQL actor).

    Deterministic (``deterministic_actor=True``): the mean alone, trained by advantage-weighted squared error.
    """

    replicas = 1  # seeds side by side (sb3_offline.common.seed_batch): log_std is then [replicas, |A|]

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Box,
        net_arch: list[int],
        features_extractor: BaseFeaturesExtractor,
        features_dim: int,
        activation_fn: type[nn.Module] = nn.ReLU,
        deterministic_actor: bool = False,
        log_std_min: float = -20.0,
        log_std_max: float = 2.0,
        normalize_images: bool = True,
    ):
        super().__init__(
            observation_space,
            action_space,
            features_extractor=features_extractor,
            normalize_images=normalize_images,
            squash_output=True,
        )
        action_dim = int(action_space.shape[0])
        self.deterministic_actor = deterministic_actor
        self.log_std_min, self.log_std_max = log_std_min, log_std_max
        self.mu = nn.Sequential(*create_mlp(features_dim, action_dim, net_arch, activation_fn, squash_output=True))
        self.log_std = None if deterministic_actor else nn.Parameter(th.zeros(action_dim))

    def mean_from_features(self, features: th.Tensor) -> th.Tensor:
        return self.mu(features)

    def log_prob_from_features(self, features: th.Tensor, actions: th.Tensor) -> th.Tensor:
        """``log N(actions; mean(s), std)`` summed over action dimensions, [B, 1]."""
        assert self.log_std is not None, "a deterministic actor has no log-probability"
        log_std = per_row(self.log_std, len(actions), self.replicas).clamp(self.log_std_min, self.log_std_max)
        return gaussian_log_prob(actions, self.mean_from_features(features), log_std)

    def forward(self, obs: th.Tensor, deterministic: bool = False) -> th.Tensor:
        mean = self.mean_from_features(self.extract_features(obs, self.features_extractor))
        if deterministic or self.log_std is None:
            return mean
        std = self.log_std.clamp(self.log_std_min, self.log_std_max).exp()
        return (mean + std * th.randn_like(mean)).clamp(-1.0, 1.0)

    def _predict(self, observation: PyTorchObs, deterministic: bool = False) -> th.Tensor:
        return self(observation, deterministic)


class IQLPolicy(OfflinePolicy):
    """Actor, twin Q (one batched ensemble), its Polyak target, and V, on one shared observation normalizer.

    One optimizer holds two parameter groups, critics (Q and V) then actor, so an IQL update is one backward
    and one (fused where available) optimizer step; the groups keep their own learning rates.

    :param net_arch: hidden layers of every network (default [256, 256]), or a dict with keys ``pi``, ``qf``, ``vf``.
    :param n_critics: Q-networks in the ensemble (IQL: 2).
    :param deterministic_actor: IQL's deterministic policy variant.
    :param log_std_min: lower clip of the actor's state-independent log-std (CORL: -20).
    :param log_std_max: upper clip of the log-std (2).
    """

    actor: IQLActor

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Box,
        lr_schedule: Schedule,
        net_arch: list[int] | dict[str, list[int]] | None = None,
        activation_fn: type[nn.Module] = nn.ReLU,
        n_critics: int = 2,
        deterministic_actor: bool = False,
        log_std_min: float = -20.0,
        log_std_max: float = 2.0,
        features_extractor_class: type[BaseFeaturesExtractor] = NormalizedFlattenExtractor,
        features_extractor_kwargs: dict[str, Any] | None = None,
        normalize_images: bool = True,
        optimizer_class: type[th.optim.Optimizer] = th.optim.Adam,
        optimizer_kwargs: dict[str, Any] | None = None,
    ):
        net_arch = [256, 256] if net_arch is None else net_arch
        super().__init__(
            observation_space, action_space, net_arch, activation_fn, n_critics, log_std_min, log_std_max,
            features_extractor_class, features_extractor_kwargs, normalize_images, optimizer_class, optimizer_kwargs,
        )  # fmt: skip
        arch = net_arch if isinstance(net_arch, dict) else {"pi": net_arch, "qf": net_arch, "vf": net_arch}
        self.deterministic_actor = deterministic_actor
        dim = self.features_extractor.features_dim
        self.actor = IQLActor(
            observation_space, action_space, arch["pi"], self.features_extractor, dim, activation_fn, deterministic_actor,
            log_std_min, log_std_max, normalize_images,
        )  # fmt: skip
        self.critic = self._make_critic(arch["qf"])
        self.critic_target = self._make_target(self.critic, arch["qf"])
        self.value_net = nn.Sequential(*create_mlp(dim, 1, arch["vf"], activation_fn))
        self.optimizer = self.optimizer_class(
            [
                {"params": [*self.critic.parameters(), *self.value_net.parameters()]},
                {"params": list(self.actor.parameters())},
            ],
            lr=lr_schedule(1),
            **self.optimizer_kwargs,
        )

    def value(self, obs: th.Tensor) -> th.Tensor:
        return self.value_net(self.extract_features(obs, self.features_extractor))

    def _get_constructor_parameters(self) -> dict[str, Any]:
        return {**super()._get_constructor_parameters(), "deterministic_actor": self.deterministic_actor}


MlpPolicy = IQLPolicy
