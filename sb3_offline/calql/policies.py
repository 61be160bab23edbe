"""CQL / Cal-QL networks: SAC's tanh-Gaussian actor and a twin Q (one batched ensemble), 3x256 by default."""

from __future__ import annotations

from typing import Any

import torch as th
from gymnasium import spaces
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from stable_baselines3.common.type_aliases import Schedule
from torch import nn

from sb3_offline.common.torch_layers import NormalizedFlattenExtractor
from sb3_offline.edac.policies import EDACPolicy


class CQLPolicy(EDACPolicy):
    """:class:`~sb3_offline.edac.policies.EDACPolicy` with CQL's defaults: two critics, PyTorch's initialisation."""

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
        corl_init: bool = False,
        features_extractor_class: type[BaseFeaturesExtractor] = NormalizedFlattenExtractor,
        features_extractor_kwargs: dict[str, Any] | None = None,
        normalize_images: bool = True,
        optimizer_class: type[th.optim.Optimizer] = th.optim.Adam,
        optimizer_kwargs: dict[str, Any] | None = None,
    ):
        super().__init__(
            observation_space, action_space, lr_schedule, net_arch, activation_fn, n_critics, log_std_min, log_std_max,
            corl_init, features_extractor_class, features_extractor_kwargs, normalize_images, optimizer_class,
            optimizer_kwargs,
        )  # fmt: skip


MlpPolicy = CQLPolicy
