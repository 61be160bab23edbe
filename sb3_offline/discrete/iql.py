"""Discrete IQL: Implicit Q-Learning (Kostrikov et al. 2021) with a categorical policy, as Katakomba's small-scale
IQL has it (read from its source; ../shared/research/DISCRETE.md).

- V: the expectile loss ``|tau - 1(u < 0)| u^2`` on ``u = min(Q1_target, Q2_target)(s, a_data) - V(s)``;
- Q1, Q2 (one network with an output per action, twice): MSE to ``r + gamma (1 - terminated) V(s')``;
- the policy: advantage-weighted log-likelihood of the data's actions, ``-mean(w log pi(a_data | s))`` with
  ``w = min(exp(beta A), max_weight)`` and ``A = min(Q1_target, Q2_target)(s, a_data) - V(s)``;
- the targets follow the critics by Polyak averaging (``tau``) after every update.

Defaults as Katakomba's: expectile 0.8, beta (its temperature) 1.0, learning rate 3e-4, tau 0.005; the weight is
clipped at ``max_weight`` 100 after the exponential, as IQL's authors do (Katakomba clips the advantage at 100
before it). ``predict(deterministic=True)`` is the policy's most likely action; online, actions are drawn from it.
"""

from __future__ import annotations

from typing import Any

import torch as th
import torch.nn.functional as F
from gymnasium import spaces
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, NatureCNN, create_mlp
from stable_baselines3.common.type_aliases import GymEnv, PyTorchObs, Schedule
from torch import nn

from sb3_offline.common.buffers import OfflineReplayBufferSamples
from sb3_offline.common.losses import awr_weights, expectile_loss
from sb3_offline.common.offline_algorithm import OfflineAlgorithm
from sb3_offline.common.torch_layers import EnsembleMLP, NormalizedFlattenExtractor


class DiscreteIQLPolicy(BasePolicy):
    """Twin Q networks with an output per action (``q_net``, one ensemble of 2; ``q_net_target``), a state-value
    network ``value_net`` and a categorical ``actor`` (logits), on one features extractor: the observation normalizer
    by default; a trained one (the ``CnnPolicy``'s ``NatureCNN``) learns from the critics', V's and the actor's losses
    together, with the critics' learning rate."""

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Discrete,
        lr_schedule: Schedule,
        net_arch: list[int] | None = None,
        activation_fn: type[nn.Module] = nn.ReLU,
        optimizer_class: type[th.optim.Optimizer] = th.optim.Adam,
        optimizer_kwargs: dict[str, Any] | None = None,
        features_extractor_class: type[BaseFeaturesExtractor] = NormalizedFlattenExtractor,
        features_extractor_kwargs: dict[str, Any] | None = None,
        normalize_images: bool = True,
    ):
        super().__init__(observation_space, action_space, features_extractor_class, features_extractor_kwargs,
                         optimizer_class=optimizer_class, optimizer_kwargs=optimizer_kwargs,
                         normalize_images=normalize_images)  # fmt: skip
        self.net_arch = [256, 256] if net_arch is None else net_arch
        self.activation_fn = activation_fn
        self.features_extractor = self.make_features_extractor()
        dim, n = self.features_extractor.features_dim, int(action_space.n)
        self.q_net = EnsembleMLP(2, dim, n, self.net_arch, activation_fn)
        self.q_net_target = EnsembleMLP(2, dim, n, self.net_arch, activation_fn)
        self.q_net_target.load_state_dict(self.q_net.state_dict())
        self.q_net_target.requires_grad_(False)
        self.value_net = nn.Sequential(*create_mlp(dim, 1, self.net_arch, activation_fn))
        self.actor = nn.Sequential(*create_mlp(dim, n, self.net_arch, activation_fn))
        self.optimizer = self.optimizer_class(
            [{"params": [*self.features_extractor.parameters(), *self.q_net.parameters(), *self.value_net.parameters()]},
             {"params": list(self.actor.parameters())}],
            lr=lr_schedule(1), **self.optimizer_kwargs,
        )  # fmt: skip

    def features(self, obs: th.Tensor) -> th.Tensor:
        return self.extract_features(obs, self.features_extractor)

    def set_observation_statistics(self, mean, std) -> None:
        if not isinstance(self.features_extractor, NormalizedFlattenExtractor):
            name = type(self.features_extractor).__name__
            raise ValueError(f"normalize_observations needs NormalizedFlattenExtractor, not {name}")
        self.features_extractor.set_statistics(mean, std)

    def q_values(self, obs: th.Tensor) -> th.Tensor:
        """``min(Q1, Q2)(s, .)`` [B, n_actions], the reduction of the targets."""
        return self.q_net(self.features(obs)).min(dim=0).values

    def q_estimate(self, obs: th.Tensor, actions: th.Tensor) -> th.Tensor:
        """``min(Q1, Q2)(s, a)`` [B, 1] of the (index) actions given."""
        return self.q_values(obs).gather(1, actions.reshape(-1, 1).long())

    def logits(self, obs: th.Tensor) -> th.Tensor:
        return self.actor(self.features(obs))

    def _predict(self, observation: PyTorchObs, deterministic: bool = False) -> th.Tensor:
        logits = self.logits(observation)
        if deterministic:
            return logits.argmax(dim=1)
        return th.distributions.Categorical(logits=logits).sample()

    def forward(self, obs: th.Tensor, deterministic: bool = False) -> th.Tensor:
        return self._predict(obs, deterministic)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(features_extractor_class=self.features_extractor_class,
                    features_extractor_kwargs=self.features_extractor_kwargs)  # fmt: skip
        data.update(net_arch=self.net_arch, activation_fn=self.activation_fn, optimizer_class=self.optimizer_class,
                    optimizer_kwargs=self.optimizer_kwargs)  # fmt: skip
        return data


class DiscreteIQLCnnPolicy(DiscreteIQLPolicy):
    """:class:`DiscreteIQLPolicy` on SB3's ``NatureCNN`` features, for image observations."""

    def __init__(self, *args: Any, features_extractor_class: type[BaseFeaturesExtractor] = NatureCNN, **kwargs: Any):
        super().__init__(*args, features_extractor_class=features_extractor_class, **kwargs)


class DiscreteIQL(OfflineAlgorithm):
    """Discrete-action IQL (see the module's docstring).

    :param expectile: the expectile of V's loss.
    :param beta: the inverse temperature of the policy's advantage weights.
    :param max_weight: the weights are clipped to this.
    """

    policy_aliases = {"MlpPolicy": DiscreteIQLPolicy, "MultiInputPolicy": DiscreteIQLPolicy,  # noqa: RUF012
                      "CnnPolicy": DiscreteIQLCnnPolicy}  # fmt: skip
    action_space_types = (spaces.Discrete,)
    policy: DiscreteIQLPolicy

    def __init__(
        self,
        policy: str | type[DiscreteIQLPolicy],
        env: GymEnv | str | None,
        dataset: Any = None,
        offline_steps: int = 100_000,
        online_steps: int = 0,
        expectile: float = 0.8,
        beta: float = 1.0,
        max_weight: float = 100.0,
        learning_rate: float | Schedule = 3e-4,
        buffer_size: int = 1_000_000,
        learning_starts: int = 0,
        batch_size: int = 256,
        tau: float = 0.005,
        gamma: float = 0.99,
        train_freq: int | tuple[int, str] = 1,
        gradient_steps: int = 1,
        normalize_observations: bool | str = "auto",
        normalize_reward: bool = False,
        reward_scale: float = 1.0,
        reward_bias: float = 0.0,
        mixing_ratio: float | None = None,
        replay_buffer_kwargs: dict[str, Any] | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        offline_log_interval: int = 1000,
        torch_compile: bool | str = False,
        validation_fraction: float = 0.0,
        validation_episodes: int | list[int] | None = None,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        _init_setup_model: bool = True,
    ):
        if not 0.0 < expectile < 1.0:
            raise ValueError(f"expectile must be in (0, 1), not {expectile}")
        super().__init__(
            policy, env, learning_rate, dataset=dataset, offline_steps=offline_steps, online_steps=online_steps,
            mixing_ratio=mixing_ratio, normalize_observations=normalize_observations, normalize_reward=normalize_reward,
            reward_scale=reward_scale, reward_bias=reward_bias, buffer_size=buffer_size, learning_starts=learning_starts,
            batch_size=batch_size, tau=tau, gamma=gamma, train_freq=train_freq, gradient_steps=gradient_steps,
            replay_buffer_kwargs=replay_buffer_kwargs, policy_kwargs=policy_kwargs,
            offline_log_interval=offline_log_interval, torch_compile=torch_compile,
            validation_fraction=validation_fraction, validation_episodes=validation_episodes,
            stats_window_size=stats_window_size, tensorboard_log=tensorboard_log, verbose=verbose, device=device,
            seed=seed,
        )  # fmt: skip
        self.expectile, self.beta, self.max_weight = expectile, beta, max_weight
        if _init_setup_model:
            self._setup_model()

    def _setup_model(self) -> None:
        super()._setup_model()
        self._create_aliases()

    def _create_aliases(self) -> None:
        """The target and online Q parameters, for the Polyak update (again when the policy is replaced)."""
        self._target_params = list(self.policy.q_net_target.parameters())
        self._online_params = list(self.policy.q_net.parameters())

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "_target_params", "_online_params"]

    def losses(self, data: OfflineReplayBufferSamples) -> dict[str, th.Tensor]:
        """The value, Q and policy losses (``loss/...``) and the statistics to log."""
        policy = self.policy
        features = policy.features(data.observations)
        actions = data.actions.long()
        with th.no_grad():
            target_q = policy.q_net_target(features).min(dim=0).values.gather(1, actions)
            next_v = policy.value_net(policy.features(data.next_observations))
            discounts = self.gamma if data.discounts is None else data.discounts
            q_target = data.rewards + (1.0 - data.dones) * discounts * next_v
        v = policy.value_net(features)
        value_loss = expectile_loss(target_q - v, self.expectile)
        q = policy.q_net(features).gather(2, actions.unsqueeze(0).expand(2, -1, -1))  # [2, B, 1]
        q_loss = ((q - q_target) ** 2).mean(dim=(1, 2)).sum()
        weights = awr_weights(target_q - v, self.beta, self.max_weight)
        log_prob = F.log_softmax(policy.actor(features), dim=1).gather(1, actions)
        actor_loss = -(weights * log_prob).mean()
        return {"loss/value": value_loss, "loss/q": q_loss, "loss/actor": actor_loss,
                "train/advantage": (target_q - v).detach().mean(), "train/q": q.detach().mean()}  # fmt: skip

    def _gradient_step(self, data: OfflineReplayBufferSamples) -> dict[str, th.Tensor]:
        logs = self._step_on(self.losses(data), self.policy.optimizer)
        with th.no_grad():
            th._foreach_lerp_(self._target_params, self._online_params, self.tau)
        return logs


MlpPolicy = DiscreteIQLPolicy
