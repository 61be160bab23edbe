"""IQL's networks: a Gaussian (or deterministic) actor, twin Q as one ensemble, and V."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, create_mlp
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule
from torch import nn

from sb3_offline.common.policies import EnsembleCritic
from sb3_offline.common.torch_layers import NormalizedFlattenExtractor

_HALF_LOG_2PI = 0.5 * math.log(2 * math.pi)


class IQLActor(BasePolicy):
    """``mean = tanh(mlp(s))`` in the scaled action space, with a state-independent log-std (CORL's IQL actor).

    Deterministic (``deterministic_actor=True``): the mean alone, trained by advantage-weighted squared error.
    """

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
        log_std = self.log_std.clamp(self.log_std_min, self.log_std_max)
        z = (actions - self.mean_from_features(features)) * th.exp(-log_std)
        return (-0.5 * z.square() - log_std - _HALF_LOG_2PI).sum(dim=-1, keepdim=True)

    def forward(self, obs: th.Tensor, deterministic: bool = False) -> th.Tensor:
        mean = self.mean_from_features(self.extract_features(obs, self.features_extractor))
        if deterministic or self.log_std is None:
            return mean
        std = self.log_std.clamp(self.log_std_min, self.log_std_max).exp()
        return (mean + std * th.randn_like(mean)).clamp(-1.0, 1.0)

    def _predict(self, observation: PyTorchObs, deterministic: bool = False) -> th.Tensor:
        return self(observation, deterministic)


class IQLPolicy(BasePolicy):
    """Actor, twin Q (one batched ensemble), its Polyak target, and V, on one shared observation normalizer.

    The normalizer has no trainable parameters, so sharing it costs nothing and keeps one set of statistics.
    One optimizer holds two parameter groups, critics (Q and V) then actor, so an IQL update is one backward
    and one (fused where available) optimizer step; the groups keep their own learning rates.

    :param net_arch: hidden layers of every network (default [256, 256]), or a dict with keys ``pi``, ``qf``, ``vf``.
    :param n_critics: Q-networks in the ensemble (IQL: 2).
    :param deterministic_actor: IQL's deterministic policy variant.
    """

    actor: IQLActor
    critic: EnsembleCritic
    critic_target: EnsembleCritic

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
        if optimizer_kwargs is None:
            optimizer_kwargs = {"fused": True} if optimizer_class is th.optim.Adam else {}
        super().__init__(
            observation_space,
            action_space,
            features_extractor_class,
            features_extractor_kwargs,
            optimizer_class=optimizer_class,
            optimizer_kwargs=optimizer_kwargs,
            squash_output=True,
            normalize_images=normalize_images,
        )
        if net_arch is None:
            net_arch = [256, 256]
        arch = net_arch if isinstance(net_arch, dict) else {"pi": net_arch, "qf": net_arch, "vf": net_arch}
        self.net_arch = net_arch
        self.activation_fn = activation_fn
        self.n_critics = n_critics
        self.deterministic_actor = deterministic_actor
        self.log_std_min, self.log_std_max = log_std_min, log_std_max
        self.features_extractor = self.make_features_extractor()
        dim = self.features_extractor.features_dim
        self.actor = IQLActor(
            observation_space,
            action_space,
            arch["pi"],
            self.features_extractor,
            dim,
            activation_fn,
            deterministic_actor,
            log_std_min,
            log_std_max,
            normalize_images,
        )
        self.critic = self._make_critic(arch["qf"])
        self.critic_target = self._make_critic(arch["qf"])
        self.critic_target.load_state_dict(self.critic.state_dict())
        self.critic_target.requires_grad_(False)
        self.critic_target.set_training_mode(False)
        self.value_net = nn.Sequential(*create_mlp(dim, 1, arch["vf"], activation_fn))
        self._arch = arch
        self.optimizer = self.optimizer_class(
            [
                {"params": [*self.critic.parameters(), *self.value_net.parameters()]},
                {"params": list(self.actor.parameters())},
            ],
            lr=lr_schedule(1),
            **self.optimizer_kwargs,
        )

    def _make_critic(self, net_arch: list[int]) -> EnsembleCritic:
        return EnsembleCritic(
            self.observation_space,
            self.action_space,
            net_arch,
            self.features_extractor,
            self.features_extractor.features_dim,
            self.activation_fn,
            self.normalize_images,
            self.n_critics,
        )

    def set_observation_statistics(self, mean: np.ndarray, std: np.ndarray) -> None:
        assert isinstance(self.features_extractor, NormalizedFlattenExtractor)
        self.features_extractor.set_statistics(mean, std)

    def value(self, obs: th.Tensor) -> th.Tensor:
        return self.value_net(self.extract_features(obs, self.features_extractor))

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            net_arch=self.net_arch,
            activation_fn=self.activation_fn,
            n_critics=self.n_critics,
            deterministic_actor=self.deterministic_actor,
            log_std_min=self.log_std_min,
            log_std_max=self.log_std_max,
            features_extractor_class=self.features_extractor_class,
            features_extractor_kwargs=self.features_extractor_kwargs,
            optimizer_class=self.optimizer_class,
            optimizer_kwargs=self.optimizer_kwargs,
        )
        return data

    def forward(self, obs: th.Tensor, deterministic: bool = False) -> th.Tensor:
        return self._predict(obs, deterministic)

    def _predict(self, observation: PyTorchObs, deterministic: bool = False) -> th.Tensor:
        return self.actor(observation, deterministic)

    def set_training_mode(self, mode: bool) -> None:
        if mode == self.training:  # called before every gradient step: walking every module costs more than the check
            return
        self.actor.set_training_mode(mode)
        self.critic.set_training_mode(mode)
        self.value_net.train(mode)
        self.training = mode


MlpPolicy = IQLPolicy
