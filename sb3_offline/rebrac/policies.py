"""ReBRAC's networks: TD3+BC's, 3x256 each, a LayerNorm after each hidden activation of the critics (Flax's epsilon,
1e-6), and the authors' initialization."""

from __future__ import annotations

from typing import Any

import torch as th
from gymnasium import spaces
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from stable_baselines3.common.type_aliases import Schedule
from torch import nn

from sb3_offline.common.torch_layers import EnsembleLinear, NormalizedFlattenExtractor
from sb3_offline.td3_bc.policies import TD3BCPolicy


class ReBRACPolicy(TD3BCPolicy):
    """TD3+BC's actor and twin critics with ReBRAC's choices (Tarasov et al., 2023; CORL's ``rebrac.py``):

    - a LayerNorm (learned scale and shift, epsilon 1e-6 as Flax's) after each hidden ReLU of the critics, none in
      the actor;
    - hidden weights uniform in ``±sqrt(1 / fan_in)`` (PyTorch's default bound), hidden biases 0.1, the output layers'
      weights and biases uniform in ``±1e-3`` (actor) and ``±3e-3`` (critics).

    :param net_arch: hidden layers of the actor and the critics (default [256, 256, 256]), or a dict with ``pi``, ``qf``.
    :param n_critics: Q-networks in the ensemble (2).
    """

    critic_layer_norm_eps = 1e-6

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Box,
        lr_schedule: Schedule,
        net_arch: list[int] | dict[str, list[int]] | None = None,
        activation_fn: type[nn.Module] = nn.ReLU,
        n_critics: int = 2,
        features_extractor_class: type[BaseFeaturesExtractor] = NormalizedFlattenExtractor,
        features_extractor_kwargs: dict[str, Any] | None = None,
        normalize_images: bool = True,
        optimizer_class: type[th.optim.Optimizer] = th.optim.Adam,
        optimizer_kwargs: dict[str, Any] | None = None,
    ):
        super().__init__(observation_space, action_space, lr_schedule, [256, 256, 256] if net_arch is None else net_arch,
                         activation_fn, n_critics, features_extractor_class, features_extractor_kwargs, normalize_images,
                         optimizer_class, optimizer_kwargs)  # fmt: skip

    @th.no_grad()
    def init_weights(self) -> None:
        for module, out_bound in ((self.actor.mu, 1e-3), (self.critic.q_net, 3e-3)):
            linears = [m for m in module.modules() if isinstance(m, (nn.Linear, EnsembleLinear))]
            for layer in linears[:-1]:
                fan_in = layer.in_features
                nn.init.uniform_(layer.weight, -(1.0 / fan_in) ** 0.5, (1.0 / fan_in) ** 0.5)
                nn.init.constant_(layer.bias, 0.1)
            nn.init.uniform_(linears[-1].weight, -out_bound, out_bound)
            nn.init.uniform_(linears[-1].bias, -out_bound, out_bound)


MlpPolicy = ReBRACPolicy
