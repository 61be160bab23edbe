"""CQL / Cal-QL networks: SAC's tanh-Gaussian actor and a twin Q (one batched ensemble), 3x256 by default, built as
the Cal-QL authors and CORL build them: orthogonal initialisation and a learned multiplier and offset on the log-std."""

from __future__ import annotations

from typing import Any

import torch as th
from gymnasium import spaces
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from stable_baselines3.common.type_aliases import Schedule
from torch import nn

from sb3_offline.common.policies import orthogonal_init_
from sb3_offline.common.torch_layers import NormalizedFlattenExtractor
from sb3_offline.edac.policies import EDACPolicy


class CQLPolicy(EDACPolicy):
    """:class:`~sb3_offline.edac.policies.EDACPolicy` with CQL's defaults: two critics, log-std clipped to [-20, 2].

    :param orthogonal_init: orthogonal weights with gain sqrt(2) in hidden layers and ``output_gain`` in the output
        layers (Q and the actor's mean and log-std heads), zero biases: the Cal-QL authors' networks (CORL's
        ``orthogonal_init=True`` uses gain sqrt(2) for the outputs too). ``False``: PyTorch's defaults.
    :param output_gain: gain of the output layers under ``orthogonal_init`` (the authors: 1e-2).
    :param log_std_offset: the initial learned offset of the log-std, whose learned multiplier starts at 1 (the authors
        and CORL: -1); ``None``: the plain log-std head.
    """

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
        orthogonal_init: bool = True,
        output_gain: float = 1e-2,
        log_std_offset: float | None = -1.0,
        features_extractor_class: type[BaseFeaturesExtractor] = NormalizedFlattenExtractor,
        features_extractor_kwargs: dict[str, Any] | None = None,
        normalize_images: bool = True,
        optimizer_class: type[th.optim.Optimizer] = th.optim.Adam,
        optimizer_kwargs: dict[str, Any] | None = None,
    ):
        self.orthogonal_init, self.output_gain = orthogonal_init, output_gain
        super().__init__(
            observation_space, action_space, lr_schedule, net_arch, activation_fn, n_critics, log_std_min, log_std_max,
            False, features_extractor_class, features_extractor_kwargs, normalize_images, optimizer_class,
            optimizer_kwargs, log_std_offset,
        )  # fmt: skip

    def _init_weights(self) -> None:
        if self.orthogonal_init:
            heads = [self.actor.mu, self.actor.log_std, self.critic.q_net[-1]]
            for module in (self.actor, self.critic):
                orthogonal_init_(module, outputs=heads, output_gain=self.output_gain)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.pop("corl_init")
        return {**data, "orthogonal_init": self.orthogonal_init, "output_gain": self.output_gain}


MlpPolicy = CQLPolicy
