"""ReBRAC (Tarasov, Kurenkov, Nikulin and Kolesnikov, 2023): TD3+BC revisited, with behaviour-cloning penalties in
the actor and the critic, LayerNorm in the critics, larger batches and networks."""

from __future__ import annotations

from typing import Any, ClassVar, TypeVar

import torch as th
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule

from sb3_offline.common.buffers import OfflineReplayBufferSamples
from sb3_offline.common.checks import check_hyperparameters
from sb3_offline.common.losses import q_normalized_actor_loss
from sb3_offline.rebrac.policies import MlpPolicy, ReBRACPolicy
from sb3_offline.td3_bc.td3_bc import TD3BC

SelfReBRAC = TypeVar("SelfReBRAC", bound="ReBRAC")


class ReBRAC(TD3BC):
    """ReBRAC: TD3+BC's update with a penalty on the critic's target and another on the actor, each against the
    dataset's actions, and the minimum of the twin critics in the actor.

    Per batch (docs/modules/rebrac.md), ``a' = clip(pi_targ(s') + clip(N(0, 0.2^2), -0.5, 0.5), -1, 1)`` and
    ``a'_D`` the dataset's next action (the buffer holds it: ``next_actions``):

    - ``y = r + gamma (1 - d) (min_j Qbar_j(s', a') - critic_bc_coef sum_{|A|} (a' - a'_D)^2)`` (no penalty on the last
      row of an episode, which has no next action)
    - ``L_Q = sum_i mean (Q_i(s, a) - y)^2``
    - every ``policy_delay`` updates, the first one included: ``L_pi = mean_B [actor_bc_coef sum_{|A|} (pi(s) - a)^2]
      - mean_B min_j Q_j(s, pi(s)) / sg(mean_B |min_j Q_j(s, pi(s))|)``, then the Polyak update of both targets.

    :param policy: ``"MlpPolicy"`` (a :class:`ReBRACPolicy`); ``"MultiInputPolicy"`` is the same.
    :param env: the env for evaluation (optional: spaces from the dataset).
    :param dataset: Minari dataset id, ``MinariDataset`` or :class:`OfflineData`.
    :param offline_steps: gradient steps on the dataset (CORL: 1000 epochs of 1000 updates).
    :param online_steps: must be 0: this ReBRAC trains offline (CORL's fine-tuning variant is not here).
    :param learning_rate: the actor's and the critics' learning rate (1e-3).
    :param actor_bc_coef: the actor's penalty weight beta_actor (CORL's default 1; per dataset in the yml).
    :param critic_bc_coef: the critic's penalty weight beta_critic (CORL's default 1; per dataset in the yml).
    :param normalize_q: divide the actor's Q term by ``sg(mean |Q|)`` (on in every CORL config).
    :param policy_noise: std of the target policy's smoothing noise (0.2).
    :param noise_clip: its clip (0.5).
    :param policy_delay: the actor and the targets are updated every ``policy_delay`` critic updates (2), from the first.
    :param normalize_observations: by the dataset's statistics; off by default (ReBRAC does not normalize states).

    Other parameters as in :class:`~sb3_offline.td3_bc.TD3BC`.
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"MlpPolicy": MlpPolicy, "MultiInputPolicy": MlpPolicy}
    policy: ReBRACPolicy

    def __init__(
        self,
        policy: str | type[ReBRACPolicy],
        env: GymEnv | str | None,
        dataset: Any = None,
        offline_steps: int = 1_000_000,
        online_steps: int = 0,
        learning_rate: float | Schedule = 1e-3,
        actor_bc_coef: float = 1.0,
        critic_bc_coef: float = 1.0,
        normalize_q: bool = True,
        policy_noise: float = 0.2,
        noise_clip: float = 0.5,
        policy_delay: int = 2,
        normalize_observations: bool | str = False,
        normalize_reward: bool = False,
        reward_scale: float = 1.0,
        reward_bias: float = 0.0,
        buffer_size: int = 1_000_000,
        batch_size: int = 1024,
        tau: float = 0.005,
        gamma: float = 0.99,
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
        if online_steps != 0:
            raise ValueError(f"online_steps={online_steps}: ReBRAC here trains offline only; give online_steps=0")
        if not (actor_bc_coef >= 0 and critic_bc_coef >= 0):
            raise ValueError(f"actor_bc_coef={actor_bc_coef} and critic_bc_coef={critic_bc_coef} must be >= 0")
        self.actor_bc_coef, self.critic_bc_coef, self.normalize_q = actor_bc_coef, critic_bc_coef, normalize_q
        super().__init__(
            policy, env, dataset=dataset, offline_steps=offline_steps, online_steps=0, learning_rate=learning_rate,
            policy_noise=policy_noise, noise_clip=noise_clip, policy_delay=policy_delay,
            normalize_observations=normalize_observations, normalize_reward=normalize_reward, reward_scale=reward_scale,
            reward_bias=reward_bias, buffer_size=buffer_size, batch_size=batch_size, tau=tau, gamma=gamma,
            replay_buffer_kwargs={**(replay_buffer_kwargs or {}), "next_actions": True}, policy_kwargs=policy_kwargs,
            offline_log_interval=offline_log_interval, torch_compile=torch_compile,
            validation_fraction=validation_fraction, validation_episodes=validation_episodes,
            stats_window_size=stats_window_size, tensorboard_log=tensorboard_log, verbose=verbose, seed=seed,
            device=device, _init_setup_model=_init_setup_model,
        )  # fmt: skip

    def next_value(self, data: OfflineReplayBufferSamples, next_actions: th.Tensor, next_q: th.Tensor) -> th.Tensor:
        penalty = (next_actions - data.next_actions).square().sum(dim=-1, keepdim=True) * data.has_next_action
        return next_q - self.critic_bc_coef * penalty

    def actor_due(self) -> bool:
        return (self.critic_updates - 1) % self.policy_delay == 0  # CORL's step_in_epoch % 2 == 0: the first is one

    def actor_loss(self, data: OfflineReplayBufferSamples, features: th.Tensor) -> th.Tensor:
        actions_pi = self.actor.action_from_features(features)
        q_pi = self.critic.min_q_values_from_features(features, actions_pi)
        return q_normalized_actor_loss(q_pi, actions_pi, data.actions, 1.0, self.actor_bc_coef, bc_sum_dims=True,
                                       replicas=self.replicas, normalize=self.normalize_q)  # fmt: skip

    def learn(
        self: SelfReBRAC,
        total_timesteps: int | None = None,
        callback: MaybeCallback = None,
        log_interval: int = 4,
        tb_log_name: str = "ReBRAC",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfReBRAC:
        return super().learn(total_timesteps, callback, log_interval, tb_log_name, reset_num_timesteps, progress_bar)
