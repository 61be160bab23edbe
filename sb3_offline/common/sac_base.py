"""What the SAC-style algorithms share (EDAC / SAC-N, CQL / Cal-QL): a tanh-Gaussian actor with a learned
temperature, an ensemble critic with a Polyak target, and the temperature and actor steps."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import torch as th
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, Schedule

from sb3_offline.common.offline_algorithm import OfflineAlgorithm
from sb3_offline.common.replica_layers import per_row


class SACStyleAlgorithm(OfflineAlgorithm):
    """SAC's temperature and actor updates on a policy with ``actor`` (``TanhGaussianActor``), ``critic`` and
    ``critic_target`` (``EnsembleCritic``), each network with its own optimizer.

    :param ent_coef: ``"auto"`` (learned, optionally ``"auto_0.5"`` for another initial value) or a fixed float.
    :param target_entropy: ``"auto"`` is ``-|A|``.
    :param actor_learning_rate: learning rate of the actor and the temperature (constant); ``None``: follow
        ``learning_rate``.

    The other arguments go to :class:`~sb3_offline.common.offline_algorithm.OfflineAlgorithm`.
    """

    def __init__(
        self,
        policy: str | type[BasePolicy],
        env: GymEnv | str | None,
        learning_rate: float | Schedule,
        ent_coef: str | float = "auto",
        target_entropy: str | float = "auto",
        actor_learning_rate: float | None = None,
        **kwargs: Any,
    ):
        super().__init__(policy, env, learning_rate, **kwargs)
        self.ent_coef = ent_coef
        self.target_entropy = target_entropy
        self.actor_learning_rate = actor_learning_rate
        self.log_ent_coef: th.Tensor | None = None
        self.ent_coef_optimizer: th.optim.Optimizer | None = None

    def _setup_model(self) -> None:
        super()._setup_model()
        self._create_aliases()
        if self.target_entropy == "auto":
            self.target_entropy = -float(np.prod(self.action_space.shape))
        self.target_entropy = float(self.target_entropy)
        if isinstance(self.ent_coef, str) and self.ent_coef.startswith("auto"):
            init = float(self.ent_coef.split("_")[1]) if "_" in self.ent_coef else 1.0
            self.log_ent_coef = th.log(th.full((1,), init, device=self.device)).requires_grad_(True)
            self.ent_coef_optimizer = th.optim.Adam([self.log_ent_coef], lr=self._actor_lr())
        else:
            self.log_ent_coef = th.log(th.full((1,), float(self.ent_coef), device=self.device))

    def _create_aliases(self) -> None:
        self.actor = self.policy.actor
        self.critic = self.policy.critic
        self.critic_target = self.policy.critic_target
        self._target_params = list(self.critic_target.q_net.parameters())
        self._online_params = list(self.critic.q_net.parameters())

    def _excluded_save_params(self) -> list[str]:
        aliases = ["actor", "critic", "critic_target", "_target_params", "_online_params"]
        return [*super()._excluded_save_params(), *aliases]

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        state_dicts = ["policy", "actor.optimizer", "critic.optimizer"]
        if self.ent_coef_optimizer is not None:
            state_dicts.append("ent_coef_optimizer")
        return state_dicts, ["log_ent_coef", "sampler_state"]

    def _optimizers(self) -> list[th.optim.Optimizer]:
        optimizers = [self.actor.optimizer, self.critic.optimizer]
        return optimizers + ([self.ent_coef_optimizer] if self.ent_coef_optimizer is not None else [])

    def _actor_lr(self) -> float:
        if self.actor_learning_rate is not None:
            return self.actor_learning_rate
        return self.lr_schedule(getattr(self, "_current_progress_remaining", 1.0))

    def _set_learning_rates(self) -> None:
        if self.actor_learning_rate is None:
            super()._set_learning_rates()
            return
        lr = self.lr_schedule(self._current_progress_remaining)
        for optimizer in self._optimizers():
            for group in optimizer.param_groups:
                self._set_lr(group, lr if optimizer is self.critic.optimizer else self.actor_learning_rate)
        self.logger.record("train/learning_rate", lr)
        self.logger.record("train/actor_learning_rate", self.actor_learning_rate)

    def temperature_step(self, log_prob: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        """One step on ``-log_alpha (log pi + target_entropy)`` (when learned); returns ``alpha`` (detached) and the loss.

        With replicas side by side, ``log_alpha`` is one per replica and ``alpha`` one per row of the batch."""
        rows = log_prob.shape[-2]
        if self.ent_coef_optimizer is not None:
            log_alpha = per_row(self.log_ent_coef, rows, self.replicas)
            ent_coef_loss = -(log_alpha * (log_prob.detach() + self.target_entropy)).mean()
            self.ent_coef_optimizer.zero_grad(set_to_none=True)
            self._backward(ent_coef_loss)
            self.ent_coef_optimizer.step()
        else:
            ent_coef_loss = th.zeros((), device=log_prob.device)
        return per_row(self.log_ent_coef.detach().exp(), rows, self.replicas), ent_coef_loss.detach()  # after the step

    def actor_step(self, features: th.Tensor, actions_pi: th.Tensor, log_prob: th.Tensor, alpha: th.Tensor) -> th.Tensor:
        """One step on ``mean(alpha log pi(a~|s) - min_j Q_j(s, a~))``: gradients reach the actions, not the critic's
        weights (frozen for this step), and only each row's smallest member is differentiated."""

        def loss() -> th.Tensor:
            return (alpha * log_prob - self.critic.min_q_values_from_features(features, actions_pi)).mean()

        return self.step_actor_on_frozen_critic(loss)

    def step_actor_on_frozen_critic(self, loss_fn: Callable[[], th.Tensor]) -> th.Tensor:
        """One actor optimizer step on ``loss_fn()``, computed with the critic's weights frozen (no gradients for
        them, so the actor's backward through Q costs input gradients only). Returns the loss, detached."""
        return self._step_with_frozen(loss_fn, self.actor.optimizer, self.critic.q_net)

    def polyak_update(self) -> None:
        with th.no_grad():
            th._foreach_lerp_(self._target_params, self._online_params, self.tau)
