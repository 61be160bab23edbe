"""Actor and critic building blocks shared by the algorithms."""

from __future__ import annotations

import math
from typing import Any

import torch as th
import torch.nn.functional as F
from gymnasium import spaces
from stable_baselines3.common.policies import BaseModel, BasePolicy
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, create_mlp
from stable_baselines3.common.type_aliases import PyTorchObs
from torch import nn

from sb3_offline.common.replica_layers import per_row, randn
from sb3_offline.common.torch_layers import EnsembleLinear, EnsembleMLP, NormalizedFlattenExtractor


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
        layer_norm: bool = False,
        layer_norm_eps: float = 1e-5,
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
        self.q_net = EnsembleMLP(n_critics, features_dim + action_dim, 1, net_arch, activation_fn, layer_norm,
                                 layer_norm_eps)  # fmt: skip

    def q_values_from_features(self, features: th.Tensor, actions: th.Tensor) -> th.Tensor:
        return self.q_net(th.cat([features, actions], dim=-1))

    def min_q_values_from_features(self, features: th.Tensor, actions: th.Tensor) -> th.Tensor:
        """``min_j Q_j(s, a)`` [B, 1], differentiable like ``q_values_from_features(...).min(0).values``.

        The gradient of a minimum flows only through each row's smallest member, so on a CPU (where arithmetic is
        the cost) the ensemble runs once without a graph to find that member, and each member then recomputes only
        its own rows with a graph: the pass with a graph and its backward cost one member's worth instead of
        ``n_critics``', however the minima are spread (padding the groups into one batched pass was slower here, as
        one member is often the smallest for most rows). On a GPU the extra forward and the per-member launches do not
        pay, so the plain path is used there.
        """
        inputs = th.cat([features, actions], dim=-1)
        if self.n_critics == 1 or inputs.device.type != "cpu" or not th.is_grad_enabled():
            return self.q_net(inputs).min(dim=0).values
        with th.no_grad():
            member = self.q_net(inputs).argmin(dim=0).squeeze(-1)
        # Seeds side by side (sb3_offline.common.seed_batch): member j of replica k is the stacked weight j * K + k.
        replicas, batch = getattr(self, "replicas", 1), getattr(self, "replica_batch", None)
        if batch is not None:
            replica = th.arange(len(member), device=member.device) // batch % replicas
            member = member * replicas + replica
        order = th.argsort(member, stable=True)
        counts = th.bincount(member, minlength=self.n_critics * replicas).tolist()
        pieces = [
            self.q_net.weights_forward(j, inputs.index_select(0, rows))
            for j, rows in enumerate(order.split(counts))
            if len(rows)
        ]
        return inputs.new_zeros(inputs.shape[0], 1).index_copy(0, order, th.cat(pieces))

    def q_values(self, obs: th.Tensor, actions: th.Tensor) -> th.Tensor:
        with th.set_grad_enabled(not self.share_features_extractor):
            features = self.extract_features(obs, self.features_extractor)
        return self.q_values_from_features(features, actions)

    def forward(self, obs: th.Tensor, actions: th.Tensor) -> tuple[th.Tensor, ...]:
        return tuple(self.q_values(obs, actions).unbind(0))

    def q1_forward(self, obs: th.Tensor, actions: th.Tensor) -> th.Tensor:
        return self.q_values(obs, actions)[0]


class DiscreteEnsembleCritic(BaseModel):
    """``n_critics`` Q networks with one output per action (``[n_critics, B, n_actions]``), computed as one batched
    network, with :class:`EnsembleCritic`'s :meth:`q_values` (``[n_critics, B, 1]`` at the index actions given)."""

    features_extractor: BaseFeaturesExtractor

    def __init__(self, observation_space: spaces.Space, action_space: spaces.Discrete, net_arch: list[int],
                 features_extractor: BaseFeaturesExtractor, features_dim: int,
                 activation_fn: type[nn.Module] = nn.ReLU, n_critics: int = 1):  # fmt: skip
        super().__init__(observation_space, action_space, features_extractor=features_extractor)
        self.n_critics = n_critics
        self.q_net = EnsembleMLP(n_critics, features_dim, int(action_space.n), net_arch, activation_fn)

    def all_q_values(self, obs: th.Tensor) -> th.Tensor:
        """``Q_j(s, a)`` for every member ``j`` and action ``a``: [n_critics, B, n_actions]."""
        with th.no_grad():
            features = self.extract_features(obs, self.features_extractor)
        return self.q_net(features)

    def q_values(self, obs: th.Tensor, actions: th.Tensor) -> th.Tensor:
        q = self.all_q_values(obs)
        index = actions.reshape(1, -1, 1).long().expand(q.shape[0], -1, 1)
        return q.gather(2, index)


_HALF_LOG_2PI = 0.5 * math.log(2 * math.pi)
_LOG_2 = math.log(2.0)


class TanhGaussianActor(BasePolicy):
    """SAC's actor: an MLP trunk, mean and log-std heads, ``a = tanh(mean + std * eps)`` in the scaled action space.

    The log-std is clipped to ``[log_std_min, log_std_max]`` (CORL's EDAC: [-5, 2]). The log-probability uses the
    tanh change of variables in its stable form ``log(1 - tanh(z)^2) = 2 (log 2 - z - softplus(-2 z))``, exact where
    CORL's EDAC and the official AFU add 1e-6 inside a ``log(1 - tanh(z)^2 + 1e-6)``.

    :param log_std_offset: ``None``: the log-std is the head's output. A number: the log-std is
        ``m * head(s) + c`` with a learned scalar multiplier ``m`` (initially 1) and offset ``c`` (initially this
        number), the parameterisation of the Cal-QL authors and CORL's CQL / Cal-QL (offset -1, so the initial std is
        near ``exp(-1)`` rather than 1).
    """

    replicas = 1  # seeds side by side (sb3_offline.common.seed_batch): the learned log-std scalars are per replica

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Box,
        net_arch: list[int],
        features_extractor: BaseFeaturesExtractor,
        features_dim: int,
        activation_fn: type[nn.Module] = nn.ReLU,
        log_std_min: float = -5.0,
        log_std_max: float = 2.0,
        normalize_images: bool = True,
        log_std_offset: float | None = None,
    ):
        super().__init__(
            observation_space,
            action_space,
            features_extractor=features_extractor,
            normalize_images=normalize_images,
            squash_output=True,
        )
        action_dim = int(action_space.shape[0])
        self.log_std_min, self.log_std_max = log_std_min, log_std_max
        self.latent_pi = nn.Sequential(*create_mlp(features_dim, -1, net_arch, activation_fn))
        last = net_arch[-1] if net_arch else features_dim
        self.mu = nn.Linear(last, action_dim)
        self.log_std = nn.Linear(last, action_dim)
        self.log_std_multiplier = self.log_std_offset = None
        if log_std_offset is not None:
            self.log_std_multiplier = nn.Parameter(th.ones(()))
            self.log_std_offset = nn.Parameter(th.tensor(float(log_std_offset)))

    def log_std_from_latent(self, latent: th.Tensor) -> th.Tensor:
        """The clipped log-std of the Gaussian before the tanh."""
        log_std = self.log_std(latent)
        if self.log_std_multiplier is not None:
            rows, k = latent.shape[-2], self.replicas
            log_std = per_row(self.log_std_multiplier, rows, k) * log_std + per_row(self.log_std_offset, rows, k)
        return log_std.clamp(self.log_std_min, self.log_std_max)

    def action_log_prob_from_features(
        self, features: th.Tensor, generator: th.Generator | None = None, n_samples: int | None = None
    ) -> tuple[th.Tensor, th.Tensor]:
        """A reparameterised sample ``a ~ pi(.|s)`` [B, |A|] and ``log pi(a|s)`` [B, 1].

        :param generator: the noise source (training passes the model's own, saved with it; default: torch's global one).
        :param n_samples: draw that many actions per state from one trunk forward: [n, B, |A|] and [n, B, 1].
        """
        return self.action_log_prob_from_latent(self.latent_pi(features), generator, n_samples)

    def action_log_prob_from_latent(
        self, latent: th.Tensor, generator: th.Generator | None = None, n_samples: int | None = None
    ) -> tuple[th.Tensor, th.Tensor]:
        """As :meth:`action_log_prob_from_features`, from the trunk's output (for losses that reuse the trunk)."""
        mean = self.mu(latent)
        log_std = self.log_std_from_latent(latent)
        shape = mean.shape if n_samples is None else (n_samples, *mean.shape)
        noise = randn(shape, generator, device=mean.device, dtype=mean.dtype)
        z = mean + log_std.exp() * noise
        log_prob = -0.5 * noise.square() - log_std - _HALF_LOG_2PI - 2.0 * (_LOG_2 - z - F.softplus(-2.0 * z))
        return th.tanh(z), log_prob.sum(dim=-1, keepdim=True)

    def forward(self, obs: th.Tensor, deterministic: bool = False) -> th.Tensor:
        features = self.extract_features(obs, self.features_extractor)
        if deterministic:
            return th.tanh(self.mu(self.latent_pi(features)))
        return self.action_log_prob_from_features(features)[0]

    def _predict(self, observation: PyTorchObs, deterministic: bool = False) -> th.Tensor:
        return self(observation, deterministic)


class DeterministicActor(BasePolicy):
    """``a = tanh(mlp(s))`` in the scaled action space: TD3's actor, and BC's, TD3+BC's and ReBRAC's (PyTorch's
    default init; ``layer_norm`` puts a LayerNorm after each hidden layer's activation, as ReBRAC's option does)."""

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Box,
        net_arch: list[int],
        features_extractor: BaseFeaturesExtractor,
        features_dim: int,
        activation_fn: type[nn.Module] = nn.ReLU,
        normalize_images: bool = True,
        layer_norm: bool = False,
    ):
        super().__init__(observation_space, action_space, features_extractor=features_extractor,
                         normalize_images=normalize_images, squash_output=True)  # fmt: skip
        layers: list[nn.Module] = []
        width = features_dim
        for hidden in net_arch:
            layers += [nn.Linear(width, hidden), activation_fn(), *([nn.LayerNorm(hidden)] if layer_norm else [])]
            width = hidden
        self.mu = nn.Sequential(*layers, nn.Linear(width, int(action_space.shape[0])), nn.Tanh())

    def action_from_features(self, features: th.Tensor) -> th.Tensor:
        return self.mu(features)

    def forward(self, obs: th.Tensor, deterministic: bool = True) -> th.Tensor:
        return self.mu(self.extract_features(obs, self.features_extractor))

    def _predict(self, observation: PyTorchObs, deterministic: bool = True) -> th.Tensor:
        return self(observation)


@th.no_grad()
def orthogonal_init_(module: nn.Module, outputs: list[nn.Module | None], output_gain: float = 1.0) -> None:
    """Orthogonal weights (gain sqrt(2); ``output_gain`` for the ``outputs`` layers; per member in an ensemble) and
    zero biases, for every linear layer of ``module``."""
    output_ids = {id(m) for m in outputs if m is not None}
    for layer in module.modules():
        if not isinstance(layer, (nn.Linear, EnsembleLinear)):
            continue
        gain = output_gain if id(layer) in output_ids else math.sqrt(2.0)
        for weight in layer.weight if isinstance(layer, EnsembleLinear) else [layer.weight]:
            nn.init.orthogonal_(weight, gain)
        nn.init.zeros_(layer.bias)


class OfflinePolicy(BasePolicy):
    """What this project's policies share: one observation normalizer for every network (it has no trainable
    parameters, so sharing costs nothing and keeps one set of statistics), an actor that acts, an ensemble critic
    and its target, and SB3's save/load plumbing.

    Subclasses build ``self.actor``, ``self.critic``, ``self.critic_target`` (with :meth:`_make_critic`) and their
    optimizers after calling this ``__init__``; the arguments are stored under the same names.
    """

    actor: BasePolicy
    critic: EnsembleCritic
    critic_target: EnsembleCritic
    # A LayerNorm after each hidden activation of the critics (ReBRAC's), with this epsilon (None: none)
    critic_layer_norm_eps: float | None = None

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Box,
        net_arch: list[int] | dict[str, list[int]],
        activation_fn: type[nn.Module],
        n_critics: int,
        log_std_min: float,
        log_std_max: float,
        features_extractor_class: type[BaseFeaturesExtractor],
        features_extractor_kwargs: dict[str, Any] | None,
        normalize_images: bool,
        optimizer_class: type[th.optim.Optimizer],
        optimizer_kwargs: dict[str, Any] | None,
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
        self.net_arch, self.activation_fn, self.n_critics = net_arch, activation_fn, n_critics
        self.log_std_min, self.log_std_max = log_std_min, log_std_max
        self.features_extractor = self.make_features_extractor()

    def _make_critic(self, net_arch: list[int]) -> EnsembleCritic:
        dim = self.features_extractor.features_dim
        eps = self.critic_layer_norm_eps
        return EnsembleCritic(
            self.observation_space, self.action_space, net_arch, self.features_extractor, dim, self.activation_fn,
            self.normalize_images, self.n_critics, layer_norm=eps is not None, layer_norm_eps=eps or 1e-5,
        )  # fmt: skip

    def _make_target(self, critic: EnsembleCritic, net_arch: list[int]) -> EnsembleCritic:
        target = self._make_critic(net_arch)
        target.load_state_dict(critic.state_dict())
        target.requires_grad_(False)
        target.set_training_mode(False)
        return target

    def q_estimate(self, obs: th.Tensor, actions: th.Tensor) -> th.Tensor:
        """The Q estimate the algorithm acts on, [B, 1]: the minimum over the critic's ensemble (the offline
        estimators of :mod:`sb3_offline.ope` use it)."""
        return self.critic.q_values(obs, actions).min(dim=0).values

    def set_observation_statistics(self, mean, std) -> None:
        """Normalize observations by ``(obs - mean) / std`` in every network (saved with the policy)."""
        assert isinstance(self.features_extractor, NormalizedFlattenExtractor)
        self.features_extractor.set_statistics(mean, std)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            net_arch=self.net_arch,
            activation_fn=self.activation_fn,
            n_critics=self.n_critics,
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
        self.train(mode)
        for name, module in self.named_children():
            if name.endswith("_target"):  # as in SB3: target networks are always in evaluation mode
                module.train(False)
