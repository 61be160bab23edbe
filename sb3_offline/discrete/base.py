"""The discrete-action offline algorithms' common part: SB3's DQN network (``DiscreteQPolicy``), trained offline
with the Double-DQN loss (Huber, target ``r + gamma (1 - terminated) Q_target(s', argmax_a Q(s', a))``, an action
rule of the subclass's choosing), then online with DQN's epsilon-greedy exploration.

Defaults are d3rlpy's discrete ones (learning rate 6.25e-5, batch 32, a hard target copy every 8,000 gradient steps;
SB3's DQN counts env steps, 10,000) and SB3's DQN gradient clipping (norm 10). Online, actions are epsilon-greedy and
epsilon follows SB3's DQN schedule over the online steps (1.0 to 0.05 over their first 10 %);
``predict(deterministic=True)`` is greedy (under the algorithm's action rule).
"""
from __future__ import annotations

from typing import Any

import numpy as np
import torch as th
import torch.nn.functional as F
from gymnasium import spaces
from stable_baselines3.common.torch_layers import NatureCNN
from stable_baselines3.common.type_aliases import GymEnv, Schedule
from stable_baselines3.dqn.policies import DQNPolicy

from sb3_offline.common.buffers import OfflineReplayBufferSamples
from sb3_offline.common.offline_algorithm import OfflineAlgorithm
from sb3_offline.common.torch_layers import NormalizedFlattenExtractor


class DiscreteQMixin:
    """The action rule, the Q estimate and the observation statistics of a policy with one Q value per action:
    shared by :class:`DiscreteQPolicy` (SB3's ``QNetwork``) and the QR-DQN policy (quantile means). A subclass names
    its online and target networks (``network_names``) and gives ``Q(s, .)`` (:meth:`q_values`)."""

    network_names = ("q_net", "q_net_target")

    def set_observation_statistics(self, mean, std) -> None:
        for name in self.network_names:
            extractor = getattr(self, name).features_extractor
            if not isinstance(extractor, NormalizedFlattenExtractor):
                raise ValueError(f"normalize_observations needs NormalizedFlattenExtractor, not {type(extractor).__name__}")
            extractor.set_statistics(mean, std)

    def q_values(self, obs: th.Tensor) -> th.Tensor:
        """``Q(s, .)`` [B, n_actions]."""
        return self.q_net(obs)

    def greedy_actions(self, obs: th.Tensor) -> th.Tensor:
        """The action rule [B, 1]: the argmax of ``Q`` (a subclass may restrict it, as BCQ does)."""
        return self.q_values(obs).argmax(dim=1, keepdim=True)

    def _predict(self, obs: th.Tensor, deterministic: bool = True) -> th.Tensor:
        return self.greedy_actions(obs).reshape(-1)

    def q_estimate(self, obs: th.Tensor, actions: th.Tensor) -> th.Tensor:
        """``Q(s, a)`` [B, 1] of the (index) actions given: what the offline estimators score with."""
        return self.q_values(obs).gather(1, actions.reshape(-1, 1).long())


class DiscreteQPolicy(DiscreteQMixin, DQNPolicy):
    """SB3's ``DQNPolicy`` (``q_net``, ``q_net_target``: ``QNetwork``), with the dataset's observation normalization
    (:class:`NormalizedFlattenExtractor`, statistics saved with the policy) as its default features extractor."""

    def __init__(self, *args: Any, features_extractor_class: type = NormalizedFlattenExtractor, **kwargs: Any):
        super().__init__(*args, features_extractor_class=features_extractor_class, **kwargs)


class DiscreteCnnPolicy(DiscreteQPolicy):
    """SB3's DQN ``CnnPolicy``: :class:`DiscreteQPolicy` on SB3's ``NatureCNN`` features, for image observations
    (``uint8`` ``[C, H, W]``, scaled by 1/255 by SB3's ``preprocess_obs``; an ``[H, W, C]`` env is transposed by SB3)."""

    def __init__(self, *args: Any, features_extractor_class: type = NatureCNN, **kwargs: Any):
        super().__init__(*args, features_extractor_class=features_extractor_class, **kwargs)


class DiscreteQLearning(OfflineAlgorithm):
    """Double DQN on a dataset, then online (see the module's docstring): the base of :class:`DiscreteCQL` and
    :class:`DiscreteBCQ`, and offline Double DQN itself. Subclasses change :meth:`losses` and the action rule
    (:meth:`greedy_actions`).

    :param target_update_interval: gradient steps between two hard copies of ``q_net`` into ``q_net_target``.
    :param max_grad_norm: gradients clipped to this norm.
    :param exploration_fraction: fraction of the online steps over which epsilon falls.
    :param exploration_initial_eps: epsilon when the online phase starts.
    :param exploration_final_eps: epsilon after that fraction.
    """

    # "MultiInputPolicy" is the same MLP policy: dict observations (MiniGrid's) are flattened; "CnnPolicy" for images
    policy_aliases = {"MlpPolicy": DiscreteQPolicy, "MultiInputPolicy": DiscreteQPolicy,  # noqa: RUF012
                      "CnnPolicy": DiscreteCnnPolicy}  # fmt: skip
    action_space_types = (spaces.Discrete,)
    policy: DiscreteQPolicy

    def __init__(
        self,
        policy: str | type[DiscreteQPolicy],
        env: GymEnv | str | None,
        dataset: Any = None,
        offline_steps: int = 100_000,
        online_steps: int = 0,
        learning_rate: float | Schedule = 6.25e-5,
        buffer_size: int = 1_000_000,
        learning_starts: int = 0,
        batch_size: int = 32,
        gamma: float = 0.99,
        train_freq: int | tuple[int, str] = 4,
        gradient_steps: int = 1,
        target_update_interval: int = 8000,
        max_grad_norm: float = 10.0,
        exploration_fraction: float = 0.1,
        exploration_initial_eps: float = 1.0,
        exploration_final_eps: float = 0.05,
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
        if target_update_interval < 1:
            raise ValueError(f"target_update_interval must be >= 1, not {target_update_interval}")
        if not 0.0 <= exploration_final_eps <= 1.0 or not 0.0 <= exploration_initial_eps <= 1.0:
            raise ValueError("exploration_initial_eps and exploration_final_eps must be in [0, 1]")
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
            tau=1.0,
            gamma=gamma,
            train_freq=train_freq,
            gradient_steps=gradient_steps,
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
        self.target_update_interval = target_update_interval
        self.max_grad_norm = max_grad_norm
        self.exploration_fraction = exploration_fraction
        self.exploration_initial_eps, self.exploration_final_eps = exploration_initial_eps, exploration_final_eps
        self.exploration_rate = 0.0  # greedy until the online phase starts (SB3's DQN starts at 0 too)
        if _init_setup_model:
            self._setup_model()

    # --- the loss ---
    def td_target(self, data: OfflineReplayBufferSamples) -> th.Tensor:
        """Double DQN: the online network (under the action rule) picks the next action, the target network values
        it."""
        with th.no_grad():
            next_actions = self.policy.greedy_actions(data.next_observations)
            next_q = self.policy.q_net_target(data.next_observations).gather(1, next_actions)
            discounts = self.gamma if data.discounts is None else data.discounts
            return data.rewards + (1.0 - data.dones) * discounts * next_q

    def losses(self, data: OfflineReplayBufferSamples) -> dict[str, th.Tensor]:
        """The losses to sum (``loss/...``) and the statistics to log."""
        q_data = self.policy.q_net(data.observations).gather(1, data.actions.long())
        return {"loss/td": F.smooth_l1_loss(q_data, self.td_target(data)), "train/q": q_data.detach().mean()}

    def _gradient_step(self, data: OfflineReplayBufferSamples) -> dict[str, th.Tensor]:
        return self._step_on(self.losses(data), self.policy.optimizer, self.max_grad_norm)

    def _target_and_online(self) -> tuple[th.nn.Module, th.nn.Module]:
        """The network the hard copy writes into, and the one it copies."""
        return self.policy.q_net_target, self.policy.q_net

    def train(self, gradient_steps: int, batch_size: int = 32) -> None:
        before = self._n_updates
        super().train(gradient_steps, batch_size)
        self._copy_target_every(before, self.target_update_interval, *self._target_and_online())

    # --- acting ---
    def _exploration_eps(self) -> float:
        """SB3's DQN schedule over the online steps: ``exploration_initial_eps`` at the switch, down to
        ``exploration_final_eps`` after ``exploration_fraction`` of them."""
        online_total = max(1, self._total_timesteps - self.offline_steps)
        elapsed = max(0, self.num_timesteps - self.offline_steps) / online_total
        if self.exploration_fraction <= 0 or elapsed >= self.exploration_fraction:
            return self.exploration_final_eps
        start, end = self.exploration_initial_eps, self.exploration_final_eps
        return start + (end - start) * elapsed / self.exploration_fraction

    def _on_step(self) -> None:
        self.exploration_rate = self._exploration_eps()
        self.logger.record("rollout/exploration_rate", self.exploration_rate)

    def _run_online(self, total_timesteps: int, callback, log_interval: int) -> None:
        self.exploration_rate = self._exploration_eps()  # the schedule's value at the switch, before the first action
        super()._run_online(total_timesteps, callback, log_interval)

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = False):
        """Greedy with ``deterministic=True``; otherwise epsilon-greedy with the current ``exploration_rate`` (as
        SB3's DQN)."""
        observation = self._flat_observation(observation)
        if deterministic or np.random.rand() >= self.exploration_rate:
            return super().predict(observation, state, episode_start, deterministic=True)
        n = np.asarray(observation).shape[0] if self.policy.is_vectorized_observation(observation) else 0
        action = np.array([self.action_space.sample() for _ in range(n)]) if n else np.array(self.action_space.sample())
        return action, state

