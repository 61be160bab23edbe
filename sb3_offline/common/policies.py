"""Actor and critic building blocks shared by the algorithms."""

from __future__ import annotations

import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import BaseModel
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

from sb3_offline.common.torch_layers import EnsembleMLP


class EnsembleCritic(BaseModel):
    """``n_critics`` Q-networks computed as one batched network, with the interface of SB3's ``ContinuousCritic``.

    ``forward(obs, actions)`` returns a tuple of ``n_critics`` tensors [B, 1] and ``q1_forward`` the first, as SB3
    code expects; :meth:`q_values` returns the stacked [n_critics, B, 1] tensor without splitting it, and
    :meth:`q_values_from_features` skips the features extractor when the caller already ran it.
    """

    features_extractor: BaseFeaturesExtractor

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Box,
        net_arch: list[int],
        features_extractor: BaseFeaturesExtractor,
        features_dim: int,
        activation_fn: type[nn.Module] = nn.ReLU,
        normalize_images: bool = True,
        n_critics: int = 2,
        share_features_extractor: bool = True,
    ):
        super().__init__(
            observation_space,
            action_space,
            features_extractor=features_extractor,
            normalize_images=normalize_images,
        )
        action_dim = int(action_space.shape[0])
        self.share_features_extractor = share_features_extractor
        self.n_critics = n_critics
        self.q_net = EnsembleMLP(n_critics, features_dim + action_dim, 1, net_arch, activation_fn)

    def q_values_from_features(self, features: th.Tensor, actions: th.Tensor) -> th.Tensor:
        return self.q_net(th.cat([features, actions], dim=-1))

    def q_values(self, obs: th.Tensor, actions: th.Tensor) -> th.Tensor:
        with th.set_grad_enabled(not self.share_features_extractor):
            features = self.extract_features(obs, self.features_extractor)
        return self.q_values_from_features(features, actions)

    def forward(self, obs: th.Tensor, actions: th.Tensor) -> tuple[th.Tensor, ...]:
        return tuple(self.q_values(obs, actions).unbind(0))

    def q1_forward(self, obs: th.Tensor, actions: th.Tensor) -> th.Tensor:
        return self.q_values(obs, actions)[0]
