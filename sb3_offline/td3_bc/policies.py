"""TD3+BC's networks: a deterministic tanh actor and its target, twin Q (one batched ensemble) and its target."""

from __future__ import annotations

import copy
from typing import Any

import torch as th
from gymnasium import spaces
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from stable_baselines3.common.type_aliases import Schedule
from torch import nn

from sb3_offline.common.policies import DeterministicActor, OfflinePolicy
from sb3_offline.common.torch_layers import NormalizedFlattenExtractor


class TD3BCPolicy(OfflinePolicy):
    """Actor, actor target, twin Q as one ensemble and its target, on one shared observation normalizer; the actor
    and the critics have their own optimizers (the actor steps every ``policy_delay`` updates). PyTorch's default
    init, no LayerNorm (Fujimoto & Gu's and CORL's networks).

    :param net_arch: hidden layers of the actor and the critics (default [256, 256]), or a dict with ``pi``, ``qf``.
    :param n_critics: Q-networks in the ensemble (TD3: 2).
    """

    actor: DeterministicActor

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
        net_arch = [256, 256] if net_arch is None else net_arch
        super().__init__(observation_space, action_space, net_arch, activation_fn, n_critics, 0.0, 0.0,
                         features_extractor_class, features_extractor_kwargs, normalize_images, optimizer_class,
                         optimizer_kwargs)  # fmt: skip
        arch = net_arch if isinstance(net_arch, dict) else {"pi": net_arch, "qf": net_arch}
        self.actor = DeterministicActor(observation_space, action_space, arch["pi"], self.features_extractor,
                                        self.features_extractor.features_dim, activation_fn, normalize_images)  # fmt: skip
        self.critic = self._make_critic(arch["qf"])
        self.init_weights()
        self.actor_target = copy.deepcopy(self.actor.mu).requires_grad_(False)
        self.critic_target = self._make_target(self.critic, arch["qf"])
        self.actor.optimizer = self.optimizer_class(self.actor.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs)
        self.critic.optimizer = self.optimizer_class(self.critic.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs)

    def init_weights(self) -> None:
        """The networks' initialization before their targets are copied (PyTorch's default here)."""

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        for name in ("log_std_min", "log_std_max"):
            data.pop(name)
        return data


MlpPolicy = TD3BCPolicy
