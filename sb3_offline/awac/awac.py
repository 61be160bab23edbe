"""Advantage Weighted Actor-Critic (Nair, Gupta, Dalal and Levine, 2020), offline and offline-to-online, with CORL's
defaults."""

from __future__ import annotations

from typing import Any, ClassVar, TypeVar

import torch as th
from stable_baselines3.common.noise import ActionNoise
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule

from sb3_offline.awac.policies import AWACPolicy, MlpPolicy
from sb3_offline.common.buffers import OfflineReplayBufferSamples
from sb3_offline.common.checks import check_hyperparameters
from sb3_offline.common.offline_algorithm import OfflineAlgorithm

SelfAWAC = TypeVar("SelfAWAC", bound="AWAC")


class AWAC(OfflineAlgorithm):
    """AWAC: twin critics learned by TD on the current policy's actions, and an actor learned by advantage-weighted
    maximum likelihood of the dataset's (and online) actions; the same losses offline and online.

    Per batch (docs/modules/awac.md), ``a' ~ pi(.|s')`` and ``a~ ~ pi(.|s)`` each one sample clamped to [-1, 1]:

    - ``L_Q = sum_i mean (Q_i(s, a) - r - gamma (1 - d) min_j Qbar_j(s', a'))^2``
    - then, on the updated critics: ``A = min_j Q_j(s, a) - min_j Q_j(s, a~)``,
      ``L_pi = -mean min(exp(A / lambda), max_weight) log pi(a | s)``, and the Polyak update of the critics' target.

    :param policy: ``"MlpPolicy"`` (an :class:`AWACPolicy`); ``"MultiInputPolicy"`` is the same (dict observations
        flattened).
    :param env: the env for the online phase and for evaluation; ``None`` for pure offline training.
    :param dataset: Minari dataset id, ``MinariDataset`` or :class:`OfflineData`.
    :param offline_steps: gradient steps on the dataset (CORL: 1M).
    :param online_steps: env steps after the offline phase, one gradient step each (CORL's fine-tuning: the actor's
        samples, online rows appended to the same buffer and sampled uniformly with the dataset's).
    :param learning_rate: the actor's and the critics' learning rate (3e-4).
    :param awac_lambda: the temperature dividing the advantage (CORL's Gym-MuJoCo configs: 1/3; its fine-tuning
        configs: 0.1; the class default is CORL's dataclass default, 1).
    :param max_weight: clip of the advantage weights (CORL's ``exp_adv_max``: 100).
    :param mixing_ratio: offline fraction of online batches; ``None`` (default) samples dataset and online rows
        uniformly, as CORL appends online transitions to the same buffer.

    Other parameters as in :class:`~sb3_offline.common.offline_algorithm.OfflineAlgorithm`.
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"MlpPolicy": MlpPolicy, "MultiInputPolicy": MlpPolicy}
    policy: AWACPolicy

    def __init__(
        self,
        policy: str | type[AWACPolicy],
        env: GymEnv | str | None,
        dataset: Any = None,
        offline_steps: int = 1_000_000,
        online_steps: int = 0,
        learning_rate: float | Schedule = 3e-4,
        awac_lambda: float = 1.0,
        max_weight: float = 100.0,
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
        if not awac_lambda > 0:
            raise ValueError(f"awac_lambda must be > 0, not {awac_lambda}")
        if not max_weight > 0:
            raise ValueError(f"max_weight must be > 0, not {max_weight}")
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
        self.awac_lambda, self.max_weight = awac_lambda, max_weight
        if _init_setup_model:
            self._setup_model()

    def _setup_model(self) -> None:
        super()._setup_model()
        self._create_aliases()

    def _create_aliases(self) -> None:
        self.actor, self.critic, self.critic_target = self.policy.actor, self.policy.critic, self.policy.critic_target
        self._target_params = list(self.critic_target.q_net.parameters())
        self._online_params = list(self.critic.q_net.parameters())

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "actor", "critic", "critic_target", "_target_params", "_online_params"]

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        return ["policy", "actor.optimizer", "critic.optimizer"], ["sampler_state"]

    def _optimizers(self) -> list[th.optim.Optimizer]:
        return [self.actor.optimizer, self.critic.optimizer]

    def critic_loss(self, data: OfflineReplayBufferSamples, features: th.Tensor) -> dict[str, th.Tensor]:
        with th.no_grad():
            next_features = self.policy.features_extractor(data.next_observations)
            next_actions = self.actor.sample_from_features(next_features, self.replay_buffer.generator)
            next_q = self.critic_target.q_values_from_features(next_features, next_actions).min(dim=0).values
            target = data.rewards + self.gamma * (1.0 - data.dones) * next_q
        q_values = self.critic.q_values_from_features(features, data.actions)
        return {"critic_loss": (q_values - target).square().mean(dim=(1, 2)).sum(), "q_value": q_values.detach().mean()}

    def actor_loss(self, data: OfflineReplayBufferSamples, features: th.Tensor) -> dict[str, th.Tensor]:
        mean = self.actor.mu(features)  # once, for the sampled actions (detached) and the log-probability
        with th.no_grad():
            actions_pi = self.actor.sample_around(mean.detach(), self.replay_buffer.generator)
            value = self.critic.q_values_from_features(features, actions_pi).min(dim=0).values
            advantage = self.critic.q_values_from_features(features, data.actions).min(dim=0).values - value
            weights = th.exp(advantage / self.awac_lambda).clamp(max=self.max_weight)
        loss = -(weights * self.actor.log_prob_around(mean, data.actions)).mean()
        return {"actor_loss": loss, "advantage": advantage.mean(), "weight": weights.mean()}

    def _gradient_step(self, data: OfflineReplayBufferSamples) -> dict[str, th.Tensor]:
        features = self.policy.features_extractor(data.observations)
        critic = self.critic_loss(data, features)
        self.critic.optimizer.zero_grad(set_to_none=True)
        self._backward(critic["critic_loss"])
        self.critic.optimizer.step()
        actor = self.actor_loss(data, features)  # on the critics just updated, as CORL
        self.actor.optimizer.zero_grad(set_to_none=True)
        self._backward(actor["actor_loss"])
        self.actor.optimizer.step()
        with th.no_grad():
            th._foreach_lerp_(self._target_params, self._online_params, self.tau)
        return {k: v.detach() for k, v in {**critic, **actor}.items()}

    def learn(
        self: SelfAWAC,
        total_timesteps: int | None = None,
        callback: MaybeCallback = None,
        log_interval: int = 4,
        tb_log_name: str = "AWAC",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfAWAC:
        return super().learn(total_timesteps, callback, log_interval, tb_log_name, reset_num_timesteps, progress_bar)
