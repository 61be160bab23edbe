"""AFU networks: Q and two advantage heads on (s, a) as ONE 3-member ensemble, two V on s as one 2-member ensemble
with a Polyak target, and SAC's tanh-Gaussian actor (with AFU-beta's extra head mu(s)); orthogonal init."""

from __future__ import annotations

from typing import Any

import torch as th
from gymnasium import spaces
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from stable_baselines3.common.type_aliases import Schedule
from torch import nn

from sb3_offline.common.policies import OfflinePolicy, TanhGaussianActor, orthogonal_init_
from sb3_offline.common.torch_layers import EnsembleMLP, NormalizedFlattenExtractor


class AFUActor(TanhGaussianActor):
    """SAC's actor, plus (``beta=True``) a head ``mu(s)`` in the action space, clipped to [-1, 1]."""

    def __init__(self, *args: Any, beta: bool = False, **kwargs: Any):
        super().__init__(*args, **kwargs)
        self.beta = beta
        self.mu_head = nn.Linear(self.mu.in_features, self.mu.out_features) if beta else None

    def mu_from_features(self, features: th.Tensor) -> th.Tensor:
        return self.mu_from_latent(self.latent_pi(features))

    def mu_from_latent(self, latent: th.Tensor) -> th.Tensor:
        assert self.mu_head is not None, "mu(s) exists only for variant='beta'"
        return self.mu_head(latent).clamp(-1.0, 1.0)


class AFUPolicy(OfflinePolicy):
    """``critic``: one ensemble of 3 on (s, a), member 0 the Q network, members 1 and 2 the advantage networks
    (``A_i = -output``); ``value_net``: V1, V2 as one ensemble on s, with ``value_target``. No target for Q.

    :param net_arch: hidden layers of every network (2x256), or a dict with keys ``pi``, ``qf``, ``vf``.
    :param log_std_min: lower clip of the actor's log-std (AFU: -10).
    :param orthogonal_init: orthogonal initialisation (gain sqrt(2) for hidden layers, 1 for outputs; zero biases).
    :param beta: add AFU-beta's head ``mu(s)`` to the actor.
    """

    actor: AFUActor

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Box,
        lr_schedule: Schedule,
        net_arch: list[int] | dict[str, list[int]] | None = None,
        activation_fn: type[nn.Module] = nn.ReLU,
        log_std_min: float = -10.0,
        log_std_max: float = 2.0,
        orthogonal_init: bool = True,
        beta: bool = False,
        features_extractor_class: type[BaseFeaturesExtractor] = NormalizedFlattenExtractor,
        features_extractor_kwargs: dict[str, Any] | None = None,
        normalize_images: bool = True,
        optimizer_class: type[th.optim.Optimizer] = th.optim.Adam,
        optimizer_kwargs: dict[str, Any] | None = None,
    ):
        net_arch = [256, 256] if net_arch is None else net_arch
        super().__init__(
            observation_space, action_space, net_arch, activation_fn, 3, log_std_min, log_std_max,
            features_extractor_class, features_extractor_kwargs, normalize_images, optimizer_class, optimizer_kwargs,
        )  # fmt: skip
        arch = net_arch if isinstance(net_arch, dict) else {"pi": net_arch, "qf": net_arch, "vf": net_arch}
        self.orthogonal_init, self.beta = orthogonal_init, beta
        dim = self.features_extractor.features_dim
        self.actor = AFUActor(
            observation_space, action_space, arch["pi"], self.features_extractor, dim, activation_fn, log_std_min,
            log_std_max, beta=beta,
        )  # fmt: skip
        self.critic = self._make_critic(arch["qf"])
        self.value_net = EnsembleMLP(2, dim, 1, arch["vf"], activation_fn)
        if orthogonal_init:
            heads = [self.actor.mu, self.actor.log_std, self.actor.mu_head, self.critic.q_net[-1], self.value_net[-1]]
            for module in (self.actor, self.critic, self.value_net):
                orthogonal_init_(module, outputs=heads)
        self.value_target = EnsembleMLP(2, dim, 1, arch["vf"], activation_fn)
        self.value_target.load_state_dict(self.value_net.state_dict())
        self.value_target.requires_grad_(False)
        self.value_target.train(False)
        self.actor.optimizer = self.optimizer_class(self.actor.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs)
        critic_params = [*self.critic.q_net.parameters(), *self.value_net.parameters()]
        self.critic.optimizer = self.optimizer_class(critic_params, lr=lr_schedule(1), **self.optimizer_kwargs)

    def q_value(self, features: th.Tensor, actions: th.Tensor) -> th.Tensor:
        """``Q_psi(s, a)`` [B, 1] alone (member 0 of the critic), for the actor."""
        return self.critic.q_net.member_forward(0, th.cat([features, actions], dim=-1))

    def q_estimate(self, obs: th.Tensor, actions: th.Tensor) -> th.Tensor:
        """AFU's Q network (member 0 of the critic; the other members are advantage networks)."""
        return self.q_value(self.extract_features(obs, self.features_extractor), actions)

    def value(self, obs: th.Tensor) -> th.Tensor:
        """``V(s) = min(V1, V2)`` [B, 1], the state value AFU learns (as its targets use it)."""
        return self.value_net(self.extract_features(obs, self.features_extractor)).min(dim=0).values

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.pop("n_critics")
        return {**data, "orthogonal_init": self.orthogonal_init, "beta": self.beta}


MlpPolicy = AFUPolicy
