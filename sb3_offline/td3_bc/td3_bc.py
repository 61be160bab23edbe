"""TD3+BC (Fujimoto and Gu, 2021): TD3 with a behaviour-cloning term in the actor's loss and Q's scale divided out."""

from __future__ import annotations

from typing import Any, ClassVar, TypeVar

import torch as th
from stable_baselines3.common.noise import ActionNoise
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule

from sb3_offline.common.buffers import OfflineReplayBufferSamples
from sb3_offline.common.checks import check_hyperparameters
from sb3_offline.common.losses import q_normalized_actor_loss
from sb3_offline.common.offline_algorithm import OfflineAlgorithm
from sb3_offline.common.replica_layers import randn
from sb3_offline.td3_bc.policies import MlpPolicy, TD3BCPolicy

SelfTD3BC = TypeVar("SelfTD3BC", bound="TD3BC")


class TD3BC(OfflineAlgorithm):
    """TD3+BC: TD3's twin critics, target policy smoothing and delayed actor, and an actor held near the data.

    Per batch (docs/modules/td3_bc.md):

    - ``a' = clip(pi_targ(s') + clip(N(0, policy_noise^2), -noise_clip, noise_clip), -1, 1)``
    - ``L_Q = sum_i mean (Q_i(s, a) - r - gamma (1 - d) min_j Qbar_j(s', a'))^2``
    - every ``policy_delay`` updates: ``L_pi = -alpha mean Q_1(s, pi(s)) / sg(mean |Q_1(s, pi(s))|)
      + mean_{B, |A|} (pi(s) - a)^2``, then the Polyak update of the actor's and the critics' targets.

    :param policy: ``"MlpPolicy"`` (a :class:`TD3BCPolicy`); ``"MultiInputPolicy"`` is the same (dict observations
        flattened).
    :param env: the env for the online phase and for evaluation; ``None`` for pure offline training.
    :param dataset: Minari dataset id, ``MinariDataset`` or :class:`OfflineData`.
    :param offline_steps: gradient steps on the dataset (the paper and CORL: 1M).
    :param online_steps: env steps after the offline phase (exploration by ``action_noise``, as SB3's TD3).
    :param learning_rate: the actor's and the critics' learning rate (3e-4).
    :param alpha: the weight of the normalized Q term against the behaviour-cloning term (2.5).
    :param policy_noise: std of the target policy's smoothing noise, in the [-1, 1] action scale (0.2).
    :param noise_clip: the smoothing noise is clipped to ``[-noise_clip, noise_clip]`` (0.5).
    :param policy_delay: the actor and the targets are updated every ``policy_delay`` critic updates (2), the first
        at the ``policy_delay``-th.
    :param normalize_observations: ``"auto"``: by the dataset's mean and std (+1e-3), the paper's state
        normalization.

    Other parameters as in SB3's TD3 and :class:`~sb3_offline.common.offline_algorithm.OfflineAlgorithm`.
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"MlpPolicy": MlpPolicy, "MultiInputPolicy": MlpPolicy}
    policy: TD3BCPolicy

    def __init__(
        self,
        policy: str | type[TD3BCPolicy],
        env: GymEnv | str | None,
        dataset: Any = None,
        offline_steps: int = 1_000_000,
        online_steps: int = 0,
        learning_rate: float | Schedule = 3e-4,
        alpha: float = 2.5,
        policy_noise: float = 0.2,
        noise_clip: float = 0.5,
        policy_delay: int = 2,
        normalize_observations: bool | str = "auto",
        normalize_reward: bool = False,
        reward_scale: float = 1.0,
        reward_bias: float = 0.0,
        mixing_ratio: float | None = None,
        buffer_size: int = 1_000_000,
        learning_starts: int = 0,
        batch_size: int = 256,
        tau: float = 0.005,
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
        if not alpha >= 0:
            raise ValueError(f"alpha must be >= 0, not {alpha}")
        if not (policy_noise >= 0 and noise_clip >= 0):
            raise ValueError(f"policy_noise={policy_noise} and noise_clip={noise_clip} must be >= 0")
        if not (isinstance(policy_delay, int) and policy_delay >= 1):
            raise ValueError(f"policy_delay must be an int >= 1, not {policy_delay!r}")
        super().__init__(
            policy, env, learning_rate, dataset=dataset, offline_steps=offline_steps, online_steps=online_steps,
            mixing_ratio=mixing_ratio, normalize_observations=normalize_observations, normalize_reward=normalize_reward,
            reward_scale=reward_scale, reward_bias=reward_bias, buffer_size=buffer_size, learning_starts=learning_starts,
            batch_size=batch_size, tau=tau, gamma=gamma, train_freq=train_freq, gradient_steps=gradient_steps,
            action_noise=action_noise, replay_buffer_kwargs=replay_buffer_kwargs, policy_kwargs=policy_kwargs,
            offline_log_interval=offline_log_interval, torch_compile=torch_compile,
            validation_fraction=validation_fraction, validation_episodes=validation_episodes,
            stats_window_size=stats_window_size, tensorboard_log=tensorboard_log, verbose=verbose, device=device,
            seed=seed,
        )  # fmt: skip
        self.alpha, self.policy_noise, self.noise_clip, self.policy_delay = alpha, policy_noise, noise_clip, policy_delay
        self.critic_updates = 0  # the critics' updates so far: the actor steps at every policy_delay-th
        if _init_setup_model:
            self._setup_model()

    def _setup_model(self) -> None:
        super()._setup_model()
        self._create_aliases()
        self._actor_logs: dict[str, th.Tensor] | None = None
        self._step_fns = None

    def _create_aliases(self) -> None:
        self.actor, self.actor_target = self.policy.actor, self.policy.actor_target
        self.critic, self.critic_target = self.policy.critic, self.policy.critic_target
        self._target_params = [*self.critic_target.q_net.parameters(), *self.actor_target.parameters()]
        self._online_params = [*self.critic.q_net.parameters(), *self.actor.mu.parameters()]

    def _excluded_save_params(self) -> list[str]:
        aliases = ["actor", "actor_target", "critic", "critic_target", "_target_params", "_online_params", "_actor_logs",
                   "_step_fns"]  # fmt: skip
        return [*super()._excluded_save_params(), *aliases]

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        return ["policy", "actor.optimizer", "critic.optimizer"], ["sampler_state"]

    def _optimizers(self) -> list[th.optim.Optimizer]:
        return [self.actor.optimizer, self.critic.optimizer]

    def target_actions(self, next_features: th.Tensor) -> th.Tensor:
        """The target policy's actions at ``s'`` with the clipped smoothing noise, clipped to the action bounds."""
        actions = self.actor_target(next_features)
        noise = randn(actions.shape, self.replay_buffer.generator, device=actions.device, dtype=actions.dtype)
        return (actions + (noise * self.policy_noise).clamp(-self.noise_clip, self.noise_clip)).clamp(-1.0, 1.0)

    def critic_loss(self, data: OfflineReplayBufferSamples, features: th.Tensor) -> dict[str, th.Tensor]:
        with th.no_grad():
            next_features = self.policy.features_extractor(data.next_observations)
            next_actions = self.target_actions(next_features)
            next_q = self.critic_target.q_values_from_features(next_features, next_actions).min(dim=0).values
            target = data.rewards + self.gamma * (1.0 - data.dones) * self.next_value(data, next_actions, next_q)
        q_values = self.critic.q_values_from_features(features, data.actions)
        # The sum over the critics of each one's batch mean: TD3's MSE(Q_1, y) + MSE(Q_2, y)
        return {"critic_loss": (q_values - target).square().mean(dim=(1, 2)).sum(), "q_value": q_values.detach().mean()}

    def next_value(self, data: OfflineReplayBufferSamples, next_actions: th.Tensor, next_q: th.Tensor) -> th.Tensor:
        """The value bootstrapped from ``s'``: ``min_j Qbar_j(s', a')`` (ReBRAC subtracts its penalty)."""
        return next_q

    def actor_due(self) -> bool:
        """Whether the update just counted in ``critic_updates`` is also the actor's: every ``policy_delay``-th, the
        first at the ``policy_delay``-th (the authors' counter is incremented before its check)."""
        return self.critic_updates % self.policy_delay == 0

    def actor_loss(self, data: OfflineReplayBufferSamples, features: th.Tensor) -> th.Tensor:
        actions_pi = self.actor.action_from_features(features)
        q_pi = self.critic.q_net.member_forward(0, th.cat([features, actions_pi], dim=-1))  # Q_1 alone, as the paper
        return q_normalized_actor_loss(q_pi, actions_pi, data.actions, self.alpha, 1.0, replicas=self.replicas)

    def _critic_step(self, data: OfflineReplayBufferSamples) -> dict[str, th.Tensor]:
        losses = self.critic_loss(data, self.policy.features_extractor(data.observations))
        self.critic.optimizer.zero_grad(set_to_none=True)
        self._backward(losses["critic_loss"])
        self.critic.optimizer.step()
        return {k: v.detach() for k, v in losses.items()}

    def _actor_step(self, data: OfflineReplayBufferSamples) -> dict[str, th.Tensor]:
        features = self.policy.features_extractor(data.observations)
        loss = self._step_with_frozen(lambda: self.actor_loss(data, features), self.actor.optimizer, self.critic.q_net)
        with th.no_grad():
            th._foreach_lerp_(self._target_params, self._online_params, self.tau)
        return {"actor_loss": loss}

    def _gradient_step(self, data: OfflineReplayBufferSamples) -> dict[str, th.Tensor]:
        critic_step, actor_step = self._step_fns or (self._critic_step, self._actor_step)
        logs = critic_step(data)
        self.critic_updates += 1
        if self.actor_due():
            self._actor_logs = actor_step(data)
        return {**logs, **(self._actor_logs or {"actor_loss": th.zeros((), device=self.device)})}

    def _update(self, data) -> None:
        # Two steps, each compiled whole under torch_compile (the actor's runs every policy_delay-th update only).
        if self._step_fns is None:
            self._step_fns = (self._compiled(self._critic_step), self._compiled(self._actor_step))
        self._accumulate_logs(**self._gradient_step(data))

    def learn(
        self: SelfTD3BC,
        total_timesteps: int | None = None,
        callback: MaybeCallback = None,
        log_interval: int = 4,
        tb_log_name: str = "TD3BC",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfTD3BC:
        return super().learn(total_timesteps, callback, log_interval, tb_log_name, reset_num_timesteps, progress_bar)
