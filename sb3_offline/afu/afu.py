"""AFU (Perrin-Gilbert, 2024): Actor-Free critic Updates. The critic solves the max-Q problem with a value and an
advantage network instead of the actor, so it learns the same from any data: online, offline and offline-to-online."""

from __future__ import annotations

import warnings
from typing import Any, ClassVar, TypeVar

import torch as th
from stable_baselines3.common.noise import ActionNoise
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule

from sb3_offline.afu.policies import AFUPolicy, MlpPolicy
from sb3_offline.common.buffers import OfflineReplayBufferSamples
from sb3_offline.common.checks import check_hyperparameters
from sb3_offline.common.losses import afu_beta_projection, afu_upsilon, afu_z_loss, normalized_bc_loss
from sb3_offline.common.replica_layers import per_row
from sb3_offline.common.sac_base import SACStyleAlgorithm

SelfAFU = TypeVar("SelfAFU", bound="AFU")


class AFU(SACStyleAlgorithm):
    """Actor-Free critic Updates, following the official code (perrin-isir/afu; docs/modules/afu.md):

    - ``y = r + gamma (1 - d) min_j Vbar_j(s')``; ``L_Q = mean_B (Q(s, a) - y)^2`` (no target network for Q)
    - ``A_i = -output_i`` of the advantage networks, ``I_i = 1[V_i(s) + A_i(s, a) < y]``,
      ``Upsilon_i = (1 - rho I_i) V_i + rho I_i sg(V_i)`` (V's gradient scaled by ``1 - rho`` where ``I_i = 1``)
    - ``L_VA = mean_i mean_B Z(Upsilon_i - y, A_i)``, ``Z(x, A) = (x + A)^2`` if ``x >= 0`` else ``x^2 + A^2``;
      one optimizer step on ``L_Q + L_VA``
    - actor (``variant="alpha"``): ``mean_B (sg(alpha) log pi(a~|s) - Q(s, a~))``, temperature as in SAC;
      ``variant="beta"`` adds a head ``mu(s)`` regressed onto the buffer action and ``a~`` wherever their Q is at
      least ``min_i V_i(s)``, and removes from ``grad_a Q(s, a~)`` its component pointing away from ``mu(s)`` where
      ``Q(s, a~) < min_i V_i(s)``.

    Q and the two advantage networks (all on (s, a)) are one batched 3-member ensemble, V1 and V2 one 2-member
    ensemble. Online it is used like SB3's SAC (``AFU("MlpPolicy", "Pendulum-v1").learn(30_000)``); with a
    ``dataset`` it trains offline first, then online.

    :param rho: the paper's rho (0.2 for alpha, 0.3 for beta by default). The official code's
        ``gradient_reduction`` is ``1 - rho``.
    :param variant: ``"alpha"`` or ``"beta"``.
    :param offline_steps: gradient steps on the dataset (default: 0 without a dataset, 1M with one).
    :param learning_starts: random env steps before the first update (default: 10,000 without a dataset, as the
        paper; 0 after an offline phase).
    :param tau: Polyak rate of the V targets (0.01).
    :param bc_coef: weight of a behaviour-cloning term added to the actor's loss in the offline phase,
        ``bc_coef * sg(mean_B |Q(s, a~)|) * mean_{B, |A|} (a~ - a)^2`` (TD3+BC's scaling; their alpha = 1 / bc_coef).
        **Not part of AFU** (0, the default, is the paper's AFU): AFU's critic is trained on the data's actions only,
        but its actor maximises Q everywhere, and on narrow datasets it follows Q's extrapolation (see the docs'
        offline section for measured figures).
    :param bc_coef_online: the same weight once online (default 0: plain AFU after the switch).

    Other parameters as in SB3's SAC and :class:`~sb3_offline.common.sac_base.SACStyleAlgorithm`.
    """

    # "MultiInputPolicy" is the same MLP policy: dict observations are flattened (observation, desired_goal)
    # before the MLP (see sb3_offline.datasets.wrappers), so SB3 users can keep the name they use for dict envs.
    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"MlpPolicy": MlpPolicy, "MultiInputPolicy": MlpPolicy}
    policy: AFUPolicy

    def __init__(
        self,
        policy: str | type[AFUPolicy],
        env: GymEnv | str | None,
        dataset: Any = None,
        offline_steps: int | None = None,
        online_steps: int = 0,
        variant: str = "alpha",
        rho: float | None = None,
        bc_coef: float = 0.0,
        bc_coef_online: float = 0.0,
        learning_rate: float | Schedule = 3e-4,
        ent_coef: str | float = "auto",
        target_entropy: str | float = "auto",
        normalize_observations: bool | str = "auto",
        normalize_reward: bool = False,
        reward_scale: float = 1.0,
        reward_bias: float = 0.0,
        mixing_ratio: float | None = None,
        buffer_size: int = 1_000_000,
        learning_starts: int | None = None,
        batch_size: int = 256,
        tau: float = 0.01,
        gamma: float = 0.99,
        train_freq: int | tuple[int, str] = 1,
        gradient_steps: int = 1,
        action_noise: ActionNoise | None = None,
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
        check_hyperparameters(**locals())
        if variant not in ("alpha", "beta"):
            raise ValueError(f"variant must be 'alpha' or 'beta', not {variant!r}")
        rho = (0.2 if variant == "alpha" else 0.3) if rho is None else rho
        if not 0.0 <= rho <= 1.0:
            raise ValueError(f"rho must be in [0, 1], not {rho}")
        if bc_coef < 0 or bc_coef_online < 0:
            raise ValueError(f"bc_coef and bc_coef_online must be >= 0, not {bc_coef} and {bc_coef_online}")
        if bc_coef > 0 and (dataset is None or offline_steps == 0):
            warnings.warn(
                f"bc_coef={bc_coef} applies to the offline phase only, and this model has none; "
                "set bc_coef_online for a behaviour-cloning term online",
                stacklevel=2,
            )
        if torch_compile and variant == "beta":
            raise ValueError("torch_compile=True is not supported with variant='beta' (its projection is an autograd hook)")
        if offline_steps is None:
            offline_steps = 0 if dataset is None else 1_000_000
        if learning_starts is None:
            learning_starts = 10_000 if dataset is None else 0
        policy_kwargs = {**(policy_kwargs or {}), "beta": variant == "beta"}
        super().__init__(
            policy,
            env,
            learning_rate,
            ent_coef=ent_coef,
            target_entropy=target_entropy,
            dataset=dataset,
            offline_steps=offline_steps,
            online_steps=online_steps,
            mixing_ratio=mixing_ratio,
            normalize_observations=normalize_observations,
            normalize_reward=normalize_reward,
            reward_scale=reward_scale,
            reward_bias=reward_bias,
            buffer_size=buffer_size,
            learning_starts=learning_starts,
            batch_size=batch_size,
            tau=tau,
            gamma=gamma,
            train_freq=train_freq,
            gradient_steps=gradient_steps,
            action_noise=action_noise,
            replay_buffer_kwargs=replay_buffer_kwargs,
            policy_kwargs=policy_kwargs,
            offline_log_interval=offline_log_interval,
            torch_compile=torch_compile,
            validation_fraction=validation_fraction,
            validation_episodes=validation_episodes,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            verbose=verbose,
            device=device,
            seed=seed,
        )
        self.variant = variant
        self.rho = rho
        self.bc_coef = bc_coef
        self.bc_coef_online = bc_coef_online
        if _init_setup_model:
            self._setup_model()

    def _create_aliases(self) -> None:
        self.actor = self.policy.actor
        self.critic = self.policy.critic
        self.value_net = self.policy.value_net
        self.value_target = self.policy.value_target
        self._target_params = list(self.value_target.parameters())
        self._online_params = list(self.value_net.parameters())

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "value_net", "value_target"]

    def critic_losses(self, data: OfflineReplayBufferSamples, features: th.Tensor, next_features: th.Tensor):
        """``L_Q`` and ``L_VA`` from one forward of the (s, a) ensemble and one of the V ensemble."""
        with th.no_grad():
            target = data.rewards + self.gamma * (1.0 - data.dones) * self.value_target(next_features).min(dim=0).values
        outputs = self.critic.q_values_from_features(features, data.actions)  # [3, B, 1]: Q, -A1, -A2
        q_values, advantages = outputs[0], -outputs[1:]
        values = self.value_net(features)  # [2, B, 1]
        q_loss = (q_values - target).square().mean()
        upsilon = afu_upsilon(values, advantages, target, self.rho)
        va_loss = afu_z_loss(upsilon, advantages, target)
        return q_loss, va_loss, q_values, values

    def _running_bc_coef(self) -> float:
        return self.bc_coef_online if self._running_phase == "online" else self.bc_coef

    def actor_loss(self, data: OfflineReplayBufferSamples, features: th.Tensor, alpha: th.Tensor):
        """The actor's loss (critic weights frozen by the caller), ``log pi`` of its sample and the BC term."""
        latent = self.actor.latent_pi(features)  # one trunk pass for the sample and (beta) mu(s)
        actions_pi, log_prob = self.actor.action_log_prob_from_latent(latent, self.replay_buffer.generator)
        actions_q = actions_pi.view_as(actions_pi)  # the sample as Q sees it: beta's projection hooks here only
        q_pi = self.policy.q_value(features, actions_q)
        loss = (alpha * log_prob - q_pi).mean()
        if self.variant == "beta":
            loss = loss + self._beta_terms(data, features, actions_q, q_pi, latent)
        bc_loss = None
        if (bc_coef := self._running_bc_coef()) > 0:
            bc_loss = normalized_bc_loss(q_pi, actions_pi, data.actions, bc_coef, self.replicas)
            loss = loss + bc_loss
        return loss, log_prob, bc_loss

    def _beta_terms(
        self, data, features: th.Tensor, actions: th.Tensor, q_pi: th.Tensor, latent: th.Tensor | None = None
    ) -> th.Tensor:
        """mu(s)'s regression loss; and a hook on ``actions`` (which must feed nothing but ``-mean_B Q(s, a~)``) that
        replaces their gradient ``-grad_a Q / B`` by ``-projected / B``, so the actor's backward through Q is the one
        it runs anyway (no second differentiation). ``latent``: the actor trunk's output, when already computed."""
        mu = self.actor.mu_from_features(features) if latent is None else self.actor.mu_from_latent(latent)
        with th.no_grad():
            min_values = self.value_net(features).min(dim=0).values
            q_data = self.policy.q_value(features, data.actions)
        targets = th.cat([actions.detach(), data.actions])
        active = th.cat([q_pi.detach() >= min_values, q_data >= min_values]).to(mu.dtype)
        errors = active * (mu.repeat(2, 1) - targets).square()
        if self.replicas == 1:
            mu_loss = errors.sum() / (active.sum() + 1e-8)
        else:  # each replica's own ratio (rows: [2, K, B]), averaged, so the K-scaled backward gives their sum
            k = self.replicas
            per = errors.view(2, k, -1).sum(dim=(0, 2)) / (active.view(2, k, -1).sum(dim=(0, 2)) + 1e-8)
            mu_loss = per.mean()
        values = (actions.detach(), mu.detach(), q_pi.detach(), min_values)
        # The incoming gradient is a positive multiple of -grad_a Q row by row; the projection is linear and its mask
        # depends on signs only, so projecting the negated gradient and negating back is exact.
        if actions.requires_grad:  # not when the loss is only evaluated (no_grad)
            actions.register_hook(lambda grad: -afu_beta_projection(-grad, *values))
        return mu_loss

    def _gradient_step(self, data: OfflineReplayBufferSamples) -> dict[str, th.Tensor]:
        features = self.policy.features_extractor(data.observations)
        next_features = self.policy.features_extractor(data.next_observations)
        # Critic (Q, V, A): one step on L_Q + L_VA; the actor plays no part in it.
        q_loss, va_loss, q_values, values = self.critic_losses(data, features, next_features)
        self.critic.optimizer.zero_grad(set_to_none=True)
        self._backward(q_loss + va_loss)
        self.critic.optimizer.step()
        # Actor on the updated Q (weights frozen), then the temperature from the actor's sample.
        alpha = per_row(self.log_ent_coef.detach().exp(), len(features), self.replicas)
        extras = []

        def loss() -> th.Tensor:
            actor_loss, log_prob, bc_loss = self.actor_loss(data, features, alpha)
            extras.extend((log_prob, bc_loss))
            return actor_loss

        actor_loss = self.step_actor_on_frozen_critic(loss)
        log_prob, bc_loss = extras
        _, ent_coef_loss = self.temperature_step(log_prob)
        self.polyak_update()
        logs = {} if bc_loss is None else {"bc_loss": bc_loss.detach()}
        return logs | {
            "critic_loss": q_loss.detach(),
            "value_advantage_loss": va_loss.detach(),
            "actor_loss": actor_loss,
            "ent_coef": alpha.squeeze(),
            "ent_coef_loss": ent_coef_loss,
            "q_value": q_values.detach().mean(),
            "value": values.detach().mean(),
        }

    def learn(
        self: SelfAFU,
        total_timesteps: int | None = None,
        callback: MaybeCallback = None,
        log_interval: int = 4,
        tb_log_name: str | None = None,
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfAFU:
        return super().learn(total_timesteps, callback, log_interval, tb_log_name, reset_num_timesteps, progress_bar)
