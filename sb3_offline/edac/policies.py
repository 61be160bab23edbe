"""EDAC / SAC-N networks: a tanh-Gaussian actor and an N-member Q ensemble computed as one batched network."""

from __future__ import annotations

from typing import Any

import torch as th
from gymnasium import spaces
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from stable_baselines3.common.type_aliases import Schedule
from torch import nn

from sb3_offline.common.policies import OfflinePolicy, TanhGaussianActor
from sb3_offline.common.torch_layers import EnsembleLinear, NormalizedFlattenExtractor


class EDACPolicy(OfflinePolicy):
    """Actor and ensemble critic (default 3x256 each, ``n_critics=10``) on one shared observation normalizer.

    :param net_arch: hidden layers of both networks, or a dict with keys ``pi`` and ``qf``.
    :param n_critics: Q-networks in the ensemble (N of SAC-N / EDAC).
    :param log_std_min: lower clip of the actor's log-std (CORL: -5).
    :param log_std_max: upper clip of the actor's log-std (2).
    :param corl_init: CORL's initialisation (hidden biases 0.1, output layers uniform in +-3e-3 for Q and +-1e-3
        for the actor's heads); otherwise PyTorch's ``nn.Linear`` defaults.
    :param log_std_offset: ``None``: the log-std head as is; a number: a learned multiplier and offset on it (see
        :class:`~sb3_offline.common.policies.TanhGaussianActor`).
    """

    actor: TanhGaussianActor

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Box,
        lr_schedule: Schedule,
        net_arch: list[int] | dict[str, list[int]] | None = None,
        activation_fn: type[nn.Module] = nn.ReLU,
        n_critics: int = 10,
        log_std_min: float = -5.0,
        log_std_max: float = 2.0,
        corl_init: bool = True,
        features_extractor_class: type[BaseFeaturesExtractor] = NormalizedFlattenExtractor,
        features_extractor_kwargs: dict[str, Any] | None = None,
        normalize_images: bool = True,
        optimizer_class: type[th.optim.Optimizer] = th.optim.Adam,
        optimizer_kwargs: dict[str, Any] | None = None,
        log_std_offset: float | None = None,
    ):
        net_arch = [256, 256, 256] if net_arch is None else net_arch
        super().__init__(
            observation_space, action_space, net_arch, activation_fn, n_critics, log_std_min, log_std_max,
            features_extractor_class, features_extractor_kwargs, normalize_images, optimizer_class, optimizer_kwargs,
        )  # fmt: skip
        arch = net_arch if isinstance(net_arch, dict) else {"pi": net_arch, "qf": net_arch}
        self.corl_init, self.log_std_offset = corl_init, log_std_offset
        dim = self.features_extractor.features_dim
        self.actor = TanhGaussianActor(
            observation_space, action_space, arch["pi"], self.features_extractor, dim, activation_fn, log_std_min,
            log_std_max, log_std_offset=log_std_offset,
        )  # fmt: skip
        self.critic = self._make_critic(arch["qf"])
        self._init_weights()
        self.critic_target = self._make_target(self.critic, arch["qf"])
        self.actor.optimizer = self.optimizer_class(self.actor.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs)
        self.critic.optimizer = self.optimizer_class(
            self.critic.q_net.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs
        )

    def _init_weights(self) -> None:
        """Before the target copies the critic: CORL's initialisation with ``corl_init``, else PyTorch's."""
        if self.corl_init:
            self._corl_init()

    @th.no_grad()
    def _corl_init(self) -> None:
        ensemble = [m for m in self.critic.q_net if isinstance(m, EnsembleLinear)]
        for layer in ensemble[:-1]:
            layer.bias.fill_(0.1)
        nn.init.uniform_(ensemble[-1].weight, -3e-3, 3e-3)
        nn.init.uniform_(ensemble[-1].bias, -3e-3, 3e-3)
        for layer in self.actor.latent_pi:
            if isinstance(layer, nn.Linear):
                layer.bias.fill_(0.1)
        for head in (self.actor.mu, self.actor.log_std):
            nn.init.uniform_(head.weight, -1e-3, 1e-3)
            nn.init.uniform_(head.bias, -1e-3, 1e-3)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        return {**super()._get_constructor_parameters(), "corl_init": self.corl_init, "log_std_offset": self.log_std_offset}


MlpPolicy = EDACPolicy
