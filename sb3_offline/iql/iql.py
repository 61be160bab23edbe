"""Implicit Q-Learning (Kostrikov, Nair and Levine, 2021), offline and offline-to-online."""

from __future__ import annotations

import math
from typing import Any, ClassVar, TypeVar

import numpy as np
import torch as th
from stable_baselines3.common.noise import ActionNoise
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule

from sb3_offline.common.buffers import OfflineReplayBufferSamples
from sb3_offline.common.checks import check_hyperparameters
from sb3_offline.common.losses import awr_weights, expectile_loss
from sb3_offline.common.offline_algorithm import OfflineAlgorithm
from sb3_offline.iql.policies import IQLActor, IQLPolicy, MlpPolicy

SelfIQL = TypeVar("SelfIQL", bound="IQL")


class ClippedNormalActionNoise(ActionNoise):
    """``clip(N(0, sigma^2), -clip, clip)`` per action dimension (CORL's exploration noise for IQL's deterministic
    actor), drawn from NumPy's global generator as SB3's own action noises are."""

    def __init__(self, action_dim: int, sigma: float, clip: float):
        super().__init__()
        self.action_dim, self.sigma, self.clip = action_dim, sigma, clip

    def __call__(self) -> np.ndarray:
        noise = np.random.normal(0.0, self.sigma, size=self.action_dim)
        return np.clip(noise, -self.clip, self.clip).astype(np.float32)

    def __repr__(self) -> str:
        return f"ClippedNormalActionNoise(sigma={self.sigma}, clip={self.clip})"


class IQL(OfflineAlgorithm):
    """Implicit Q-Learning: expectile regression of V onto Q, TD learning of Q onto V, and advantage-weighted
    regression of the actor, never querying Q at actions outside the data.

    Per batch (docs/modules/iql.md):

    - ``L_V = mean L2^tau(min_i Qbar_i(s, a) - V(s))`` with ``L2^tau(u) = |tau - 1(u < 0)| u^2``
    - ``L_Q = mean_i mean (Q_i(s, a) - r - gamma (1 - d) V(s'))^2``
    - ``L_pi = -mean min(exp(beta (Qbar(s, a) - V(s))), 100) log pi(a | s)`` at the dataset actions

    :param policy: ``"MlpPolicy"`` or an :class:`IQLPolicy` subclass; ``"MultiInputPolicy"`` is the same policy
        (dict observations are flattened, ``observation`` then ``desired_goal``, before the MLP).
    :param env: the env for the online phase and for evaluation; ``None`` for pure offline training (spaces
        from the dataset).
    :param dataset: Minari dataset id, ``MinariDataset`` or :class:`OfflineData`; recipe ids are built on first use.
    :param offline_steps: gradient steps on the dataset (CORL: 1M).
    :param online_steps: env steps after the offline phase (``learn()`` runs both).
    :param learning_rate: Q and V learning rate (schedule allowed, SB3-style, over the whole run).
    :param actor_learning_rate: the actor's initial learning rate (default: ``learning_rate``'s initial value).
    :param actor_lr_schedule: ``"cosine"``: ``lr * (1 + cos(pi t / offline_steps)) / 2`` at every update ``t``, as
        CORL's ``CosineAnnealingLR(T_max=offline_steps)`` stepped through both phases: annealed to 0 at the switch,
        then rising back along the same cosine online, so fresh online data meets a small actor step at first
        (CORL's fine-tuning script; a jump back to the full rate at the switch caused a dip). ``"constant"``: fixed.
    :param online_actor_learning_rate: a constant actor learning rate for the whole online phase, in place of the
        schedule's (default ``None``: the schedule goes on).
    :param exploration_noise: with a deterministic actor (``policy_kwargs=dict(deterministic_actor=True)``), the std of
        the Gaussian noise added to its actions online (CORL: 0.03), in the [-1, 1] action scale; ignored when
        ``action_noise`` is given or the actor is Gaussian (it samples its own actions).
    :param exploration_noise_clip: the noise is clipped to ``[-clip, clip]`` (CORL: 0.5).
    :param expectile: tau of the expectile loss (CORL MuJoCo 0.7; the seed study 0.9).
    :param beta: inverse temperature of the advantage weights (3.0).
    :param max_weight: clip of the advantage weights (100).
    :param nonpositive_advantage: use ``exp(beta * min(0, A))`` (the seed study's appendix C variant).
    :param mixing_ratio: offline fraction of online batches; ``None`` (default) samples dataset and online data
        uniformly, as CORL appends online transitions to the same buffer.

    Other parameters as in SB3's SAC.
    """

    # "MultiInputPolicy" is the same MLP policy: dict observations are flattened (observation, desired_goal)
    # before the MLP (see sb3_offline.datasets.wrappers), so SB3 users can keep the name they use for dict envs.
    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"MlpPolicy": MlpPolicy, "MultiInputPolicy": MlpPolicy}
    policy: IQLPolicy
    actor: IQLActor

    def __init__(
        self,
        policy: str | type[IQLPolicy],
        env: GymEnv | str | None,
        dataset: Any = None,
        offline_steps: int = 1_000_000,
        online_steps: int = 0,
        learning_rate: float | Schedule = 3e-4,
        actor_learning_rate: float | None = None,
        actor_lr_schedule: str = "cosine",
        online_actor_learning_rate: float | None = None,
        exploration_noise: float = 0.03,
        exploration_noise_clip: float = 0.5,
        expectile: float = 0.7,
        beta: float = 3.0,
        max_weight: float = 100.0,
        nonpositive_advantage: bool = False,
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
        if actor_lr_schedule not in ("cosine", "constant"):
            raise ValueError(f"actor_lr_schedule must be 'cosine' or 'constant', not {actor_lr_schedule!r}")
        if not 0.0 < expectile < 1.0:
            raise ValueError(f"expectile must be in (0, 1), not {expectile}")
        if not (exploration_noise >= 0 and exploration_noise_clip >= 0):
            raise ValueError(
                f"exploration_noise={exploration_noise} and exploration_noise_clip={exploration_noise_clip} must be >= 0"
            )
        super().__init__(
            policy,
            env,
            learning_rate,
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
        self.actor_learning_rate = actor_learning_rate
        self.actor_lr_schedule = actor_lr_schedule
        self.online_actor_learning_rate = online_actor_learning_rate
        self.exploration_noise, self.exploration_noise_clip = exploration_noise, exploration_noise_clip
        self.expectile = expectile
        self.beta = beta
        self.max_weight = max_weight
        self.nonpositive_advantage = nonpositive_advantage
        if _init_setup_model:
            self._setup_model()

    def _setup_model(self) -> None:
        super()._setup_model()
        self._create_aliases()
        if self.actor.deterministic_actor and self.action_noise is None and self.exploration_noise > 0:
            action_dim = int(self.action_space.shape[0])
            self.action_noise = ClippedNormalActionNoise(action_dim, self.exploration_noise, self.exploration_noise_clip)

    def _create_aliases(self) -> None:
        self.actor = self.policy.actor
        self.critic = self.policy.critic
        self.critic_target = self.policy.critic_target
        self.value_net = self.policy.value_net
        self._target_params = list(self.critic_target.q_net.parameters())
        self._online_params = list(self.critic.q_net.parameters())

    def _excluded_save_params(self) -> list[str]:
        aliases = ["actor", "critic", "critic_target", "value_net", "_target_params", "_online_params"]
        return [*super()._excluded_save_params(), *aliases]

    def actor_lr(self) -> float:
        """The actor's learning rate at the current ``num_timesteps`` (see ``actor_lr_schedule``)."""
        base = self.actor_learning_rate if self.actor_learning_rate is not None else self.lr_schedule(1.0)
        if self.phase == "online" and self.online_actor_learning_rate is not None:
            return self.online_actor_learning_rate
        if self.actor_lr_schedule == "constant" or self.offline_steps == 0:
            return base
        return base * 0.5 * (1.0 + math.cos(math.pi * self.num_timesteps / self.offline_steps))

    def _set_learning_rates(self) -> None:
        critic_lr, actor_lr = self.lr_schedule(self._current_progress_remaining), self.actor_lr()
        critic_group, actor_group = self.policy.optimizer.param_groups
        self._set_lr(critic_group, critic_lr)
        self._set_lr(actor_group, actor_lr)
        self.logger.record("train/learning_rate", critic_lr)
        self.logger.record("train/actor_learning_rate", actor_lr)

    def losses(self, data: OfflineReplayBufferSamples) -> dict[str, th.Tensor]:
        """IQL's three losses on one batch, all at the current parameters (they touch disjoint parameters)."""
        policy = self.policy
        features = policy.features_extractor(data.observations)
        with th.no_grad():
            target_q = self.critic_target.q_values_from_features(features, data.actions).min(dim=0).values
            next_v = self.value_net(policy.features_extractor(data.next_observations))
            q_target = data.rewards + self.gamma * (1.0 - data.dones) * next_v
        advantage = target_q - self.value_net(features)
        value_loss = expectile_loss(advantage, self.expectile)
        q_values = self.critic.q_values_from_features(features, data.actions)
        critic_loss = (q_values - q_target).square().mean()
        weights = awr_weights(advantage, self.beta, self.max_weight, self.nonpositive_advantage)
        if self.actor.deterministic_actor:
            error = (self.actor.mean_from_features(features) - data.actions).square().sum(dim=-1, keepdim=True)
            actor_loss = (weights * error).mean()
        else:
            actor_loss = -(weights * self.actor.log_prob_from_features(features, data.actions)).mean()
        return {
            "value_loss": value_loss,
            "critic_loss": critic_loss,
            "actor_loss": actor_loss,
            "advantage": advantage.detach().mean(),
            "q_value": target_q.mean(),
        }

    def _gradient_step(self, data: OfflineReplayBufferSamples) -> dict[str, th.Tensor]:
        losses = self.losses(data)
        optimizer = self.policy.optimizer
        optimizer.zero_grad(set_to_none=True)
        self._backward(losses["value_loss"] + losses["critic_loss"] + losses["actor_loss"])
        optimizer.step()
        with th.no_grad():
            th._foreach_lerp_(self._target_params, self._online_params, self.tau)
        return losses

    def learn(
        self: SelfIQL,
        total_timesteps: int | None = None,
        callback: MaybeCallback = None,
        log_interval: int = 4,
        tb_log_name: str = "IQL",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfIQL:
        return super().learn(total_timesteps, callback, log_interval, tb_log_name, reset_num_timesteps, progress_bar)
