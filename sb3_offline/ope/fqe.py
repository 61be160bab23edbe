"""Fitted Q Evaluation (Le et al. 2019): a fresh critic fitted to a fixed policy on a dataset, an SB3 algorithm.

``FQE(model, dataset=...)`` fits ``Q(s, a) <- r + gamma (1 - terminated) Q_target(s', pi(s'))`` on the data, with
``pi`` the deterministic action of ``model``'s policy (a frozen copy, saved inside the FQE zip) and a target network
copied every ``target_update_interval`` gradient steps; ``learn()``, ``save`` / ``load``, callbacks and the logger
work as for the other algorithms. The defaults are d3rlpy's ``FQEConfig`` (learning rate 1e-4, batch 100, one
critic, a hard target copy every 100 steps, Adam); d3rlpy sets no number of steps, ``offline_steps`` here defaults to
20,000. :meth:`FQE.estimate_return` is the estimate of the policy's discounted return from the data's initial states,
in the env's reward units; the offline estimators of :mod:`sb3_offline.ope.estimators` run on an FQE object score
the policy through FQE's independent critic (``q_estimate``).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule
from torch import nn

from sb3_offline.common.buffers import OfflineReplayBufferSamples
from sb3_offline.common.offline_algorithm import OfflineAlgorithm
from sb3_offline.common.policies import DiscreteEnsembleCritic, EnsembleCritic
from sb3_offline.common.torch_layers import NormalizedFlattenExtractor
from sb3_offline.datasets.loading import OfflineData
from sb3_offline.ope.estimators import estimate


class FQEPolicy(BasePolicy):
    """FQE's critic (an ensemble of ``n_critics`` Q networks, target reduction: the minimum) and its target, beside a
    frozen copy of the evaluated policy (``target_policy``, built from ``target_policy_class`` and
    ``target_policy_kwargs``), which is what ``predict`` runs."""

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Box,
        lr_schedule: Schedule,
        target_policy_class: type[BasePolicy],
        target_policy_kwargs: dict[str, Any],
        net_arch: list[int] | None = None,
        n_critics: int = 1,
        activation_fn: type[nn.Module] = nn.ReLU,
        optimizer_class: type[th.optim.Optimizer] = th.optim.Adam,
        optimizer_kwargs: dict[str, Any] | None = None,
    ):
        target_policy = target_policy_class(observation_space, action_space, lr_schedule, **target_policy_kwargs)
        super().__init__(
            observation_space, action_space, NormalizedFlattenExtractor, None, optimizer_class=optimizer_class,
            optimizer_kwargs=optimizer_kwargs, squash_output=target_policy.squash_output,
        )  # fmt: skip
        self.target_policy_class, self.target_policy_kwargs = target_policy_class, target_policy_kwargs
        self.net_arch = [256, 256] if net_arch is None else net_arch
        self.n_critics, self.activation_fn = n_critics, activation_fn
        self.features_extractor = self.make_features_extractor()
        dim = self.features_extractor.features_dim
        def critic():  # Q(s, a) for Box actions; one output per action for Discrete ones
            if isinstance(action_space, spaces.Discrete):
                return DiscreteEnsembleCritic(observation_space, action_space, self.net_arch, self.features_extractor,
                                              dim, activation_fn, n_critics)  # fmt: skip
            return EnsembleCritic(observation_space, action_space, self.net_arch, self.features_extractor, dim,
                                  activation_fn, True, n_critics)  # fmt: skip

        self.critic, self.critic_target = critic(), critic()
        self.critic_target.load_state_dict(self.critic.state_dict())
        self.critic_target.requires_grad_(False)
        self.target_policy = target_policy
        self.target_policy.requires_grad_(False)
        self.target_policy.set_training_mode(False)
        self.critic.optimizer = self.optimizer_class(
            self.critic.q_net.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs
        )
        self.optimizer = self.critic.optimizer

    def set_observation_statistics(self, mean, std) -> None:
        """FQE's critic normalizes by the statistics of the data it is fitted on (the evaluated policy keeps its own)."""
        assert isinstance(self.features_extractor, NormalizedFlattenExtractor)
        self.features_extractor.set_statistics(mean, std)

    def q_estimate(self, obs: th.Tensor, actions: th.Tensor) -> th.Tensor:
        return self.critic.q_values(obs, actions).min(dim=0).values

    def q_values(self, obs: th.Tensor) -> th.Tensor:
        """``Q(s, .)`` [B, n_actions] (Discrete actions): the minimum over the critic's members."""
        return self.critic.all_q_values(obs).min(dim=0).values

    def _predict(self, observation: PyTorchObs, deterministic: bool = False) -> th.Tensor:
        return self.target_policy._predict(observation, deterministic=True)

    def policy_actions(self, obs: th.Tensor) -> th.Tensor:
        """The evaluated policy's deterministic actions, [B, act_dim] (an index column for Discrete actions)."""
        actions = self.target_policy._predict(obs, deterministic=True)
        return actions.reshape(-1, 1) if isinstance(self.action_space, spaces.Discrete) else actions

    def forward(self, obs: th.Tensor, deterministic: bool = False) -> th.Tensor:
        return self._predict(obs, deterministic)

    def set_training_mode(self, mode: bool) -> None:
        self.critic.train(mode)
        self.training = mode

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            target_policy_class=self.target_policy_class,
            target_policy_kwargs=self.target_policy_kwargs,
            net_arch=self.net_arch,
            n_critics=self.n_critics,
            activation_fn=self.activation_fn,
            optimizer_class=self.optimizer_class,
            optimizer_kwargs=self.optimizer_kwargs,
        )
        for key in ("features_extractor_class", "features_extractor_kwargs", "normalize_images"):
            data.pop(key, None)
        return data


MlpPolicy = FQEPolicy


def _evaluated_policy(policy: Any) -> BasePolicy | None:
    if isinstance(policy, BaseAlgorithm):
        return policy.policy
    return policy if isinstance(policy, BasePolicy) and not isinstance(policy, FQEPolicy) else None


class FQE(OfflineAlgorithm):
    """Fitted Q Evaluation of a fixed policy on a dataset.

    :param policy: the model to evaluate (any SB3 model with a deterministic ``predict``: ours, SAC, TD3, ...) or its
        policy; ``FQEPolicy`` itself when SB3's ``load`` rebuilds a saved FQE.
    :param dataset: the data to fit on (default: the evaluated model's own dataset, all of it: its validation
        episodes too, as FQE is an evaluator and Paine et al. (2020) fit it on the whole data).
    :param gamma: the discount (default: the evaluated model's, else 0.99).
    :param target_update_interval: gradient steps between two hard copies of the critic into its target.
    :param n_critics: Q networks in FQE's critic (the target takes their minimum).
    """

    policy_aliases = {"MlpPolicy": FQEPolicy}  # noqa: RUF012 (SB3's convention)
    action_space_types = (spaces.Box, spaces.Discrete)
    policy: FQEPolicy

    def __init__(
        self,
        policy: Any,
        env: Any = None,
        dataset: Any = None,
        offline_steps: int = 20_000,
        learning_rate: float | Schedule = 1e-4,
        batch_size: int = 100,
        gamma: float | None = None,
        target_update_interval: int = 100,
        n_critics: int = 1,
        normalize_observations: bool | str = "auto",
        validation_fraction: float = 0.0,
        validation_episodes: int | list[int] | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        offline_log_interval: int = 1000,
        tensorboard_log: str | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        _init_setup_model: bool = True,
    ):
        if target_update_interval < 1:
            raise ValueError(f"target_update_interval must be >= 1, not {target_update_interval}")
        evaluated = _evaluated_policy(policy)
        model = policy if isinstance(policy, BaseAlgorithm) else None
        if evaluated is not None and not isinstance(evaluated.action_space, (spaces.Box, spaces.Discrete)):
            raise ValueError(f"FQE evaluates policies with Box or Discrete actions; this one has {evaluated.action_space}")
        if evaluated is not None:
            if dataset is None and model is not None:
                dataset = getattr(model, "_offline_data", None) or getattr(model, "dataset", None)
            if gamma is None:
                gamma = getattr(model, "gamma", None)
            params = evaluated._get_constructor_parameters()
            for key in ("observation_space", "action_space", "lr_schedule"):
                params.pop(key, None)
            policy_kwargs = {
                **(policy_kwargs or {}), "target_policy_class": type(evaluated), "target_policy_kwargs": params,
                "n_critics": n_critics,
            }  # fmt: skip
            policy = FQEPolicy
            if env is None and dataset is None:
                raise ValueError("FQE needs data to fit on: pass dataset=")
        elif policy in ("MlpPolicy", FQEPolicy) and _init_setup_model:
            raise ValueError(
                "FQE evaluates a fixed policy: pass the model to evaluate (FQE(model, dataset=...)), or its policy"
            )
        super().__init__(
            policy,
            env,
            learning_rate,
            dataset=dataset,
            offline_steps=offline_steps,
            normalize_observations=normalize_observations,
            batch_size=batch_size,
            gamma=0.99 if gamma is None else gamma,
            policy_kwargs=policy_kwargs,
            offline_log_interval=offline_log_interval,
            validation_fraction=validation_fraction,
            validation_episodes=validation_episodes,
            tensorboard_log=tensorboard_log,
            verbose=verbose,
            device=device,
            seed=seed,
        )
        self.target_update_interval = target_update_interval
        self.n_critics = n_critics
        if _init_setup_model:
            self._setup_model()
            if evaluated is not None:
                self.policy.target_policy.load_state_dict(evaluated.state_dict())

    def _gradient_step(self, data: OfflineReplayBufferSamples) -> dict[str, th.Tensor]:
        policy = self.policy
        with th.no_grad():
            next_actions = policy.policy_actions(data.next_observations)
            next_q = policy.critic_target.q_values(data.next_observations, next_actions).min(dim=0).values
            discounts = self.gamma if data.discounts is None else data.discounts
            target = data.rewards + (1.0 - data.dones) * discounts * next_q
        q = policy.critic.q_values(data.observations, data.actions)
        terms = {"loss/fqe": ((q - target) ** 2).mean(dim=(1, 2)).sum(), "train/q": q.detach().mean()}
        return self._step_on(terms, policy.critic.optimizer)

    def train(self, gradient_steps: int, batch_size: int = 100) -> None:
        before = self._n_updates
        super().train(gradient_steps, batch_size)
        self._copy_target_every(before, self.target_update_interval, self.policy.critic_target, self.policy.critic)

    def estimate_return(self, data: OfflineData | None = None) -> float:
        """FQE's estimate of the evaluated policy's discounted return (discount ``gamma``) in the env's reward units:
        the mean of ``Q(s_0, pi(s_0))`` over the first state of every episode of ``data`` (default: the data FQE
        was fitted on, or its validation episodes when it has them)."""
        if data is None:
            data = self.validation_data
        if data is None:
            self._ensure_offline_data()
            data = self._offline_data
        if data is None:
            raise ValueError("estimate_return needs episodes: pass data= (an OfflineData)")
        return estimate(self, data, ("initial_state_value",))["initial_state_value"]


def fqe_returns(models: list[Any], dataset: Any, offline_steps: int = 20_000, seed: int = 0, **kwargs: Any) -> np.ndarray:
    """:meth:`FQE.estimate_return` of each model, each fitted on ``dataset`` with the same seed and settings."""
    return np.array([FQE(m, dataset=dataset, offline_steps=offline_steps, seed=seed, **kwargs).learn().estimate_return()
                     for m in models])  # fmt: skip
