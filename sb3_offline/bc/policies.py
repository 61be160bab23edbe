"""BC's network: a deterministic tanh actor for Box actions, or the logits of a categorical one for Discrete actions."""

from __future__ import annotations

from typing import Any

import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, create_mlp
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule
from torch import nn

from sb3_offline.common.policies import DeterministicActor, OfflinePolicy
from sb3_offline.common.torch_layers import NormalizedFlattenExtractor


class CategoricalActor(BasePolicy):
    """``logits = mlp(s)`` over the Discrete actions; it acts by the most likely action."""

    def __init__(self, observation_space: spaces.Space, action_space: spaces.Discrete, net_arch: list[int],
                 features_extractor: BaseFeaturesExtractor, features_dim: int, activation_fn: type[nn.Module] = nn.ReLU,
                 normalize_images: bool = True):  # fmt: skip
        super().__init__(observation_space, action_space, features_extractor=features_extractor,
                         normalize_images=normalize_images)  # fmt: skip
        self.logits = nn.Sequential(*create_mlp(features_dim, int(action_space.n), net_arch, activation_fn))

    def logits_from_features(self, features: th.Tensor) -> th.Tensor:
        return self.logits(features)

    def forward(self, obs: th.Tensor, deterministic: bool = True) -> th.Tensor:
        return self.logits(self.extract_features(obs, self.features_extractor)).argmax(dim=-1)

    def _predict(self, observation: PyTorchObs, deterministic: bool = True) -> th.Tensor:
        return self(observation)


class BCPolicy(OfflinePolicy):
    """The actor alone (no critic), on the shared observation normalizer, with one optimizer.

    :param net_arch: the actor's hidden layers (default [256, 256], CORL's BC).
    """

    actor: DeterministicActor | CategoricalActor
    has_values = False  # no critic: predict_value and the offline estimators refuse BC

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Box | spaces.Discrete,
        lr_schedule: Schedule,
        net_arch: list[int] | None = None,
        activation_fn: type[nn.Module] = nn.ReLU,
        features_extractor_class: type[BaseFeaturesExtractor] = NormalizedFlattenExtractor,
        features_extractor_kwargs: dict[str, Any] | None = None,
        normalize_images: bool = True,
        optimizer_class: type[th.optim.Optimizer] = th.optim.Adam,
        optimizer_kwargs: dict[str, Any] | None = None,
    ):
        net_arch = [256, 256] if net_arch is None else net_arch
        super().__init__(observation_space, action_space, net_arch, activation_fn, 0, 0.0, 0.0, features_extractor_class,
                         features_extractor_kwargs, normalize_images, optimizer_class, optimizer_kwargs)  # fmt: skip
        actor_class = CategoricalActor if isinstance(action_space, spaces.Discrete) else DeterministicActor
        self.actor = actor_class(observation_space, action_space, net_arch, self.features_extractor,
                                 self.features_extractor.features_dim, activation_fn, normalize_images)  # fmt: skip
        self.optimizer = self.optimizer_class(self.actor.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs)

    def q_estimate(self, obs: th.Tensor, actions: th.Tensor) -> th.Tensor:
        raise NotImplementedError("BC learns no Q function")

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        for name in ("n_critics", "log_std_min", "log_std_max"):
            data.pop(name)
        return data


MlpPolicy = BCPolicy
