"""Behaviour cloning, and CORL's "any percent" BC: the actor regressed onto the dataset's actions, on all of its
episodes or on its best ``top_fraction`` of them."""

from __future__ import annotations

from typing import Any, ClassVar, TypeVar

import numpy as np
import torch as th
import torch.nn.functional as F
from gymnasium import spaces
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule

from sb3_offline.bc.policies import BCPolicy, MlpPolicy
from sb3_offline.common.buffers import OfflineReplayBufferSamples
from sb3_offline.common.checks import check_hyperparameters
from sb3_offline.common.offline_algorithm import OfflineAlgorithm
from sb3_offline.datasets.loading import OfflineData

SelfBC = TypeVar("SelfBC", bound="BC")


def top_episodes(data: OfflineData, fraction: float, discount: float = 1.0) -> OfflineData:
    """The best ``max(1, int(fraction * n_episodes))`` episodes of ``data`` by their return ``sum_t discount^t r_t``,
    best first (CORL's ``keep_best_trajectories``, its 10 % BC configs taking ``discount`` 1)."""
    if fraction >= 1.0:
        return data
    starts = data.episode_starts
    step = np.arange(len(data)) - np.repeat(starts, data.episode_ends - starts)  # t within its episode
    returns = np.add.reduceat(data.rewards.astype(np.float64) * discount**step, starts)
    keep = max(1, int(fraction * data.n_episodes))
    return data.select_episodes(np.argsort(-returns, kind="stable")[:keep])


class BC(OfflineAlgorithm):
    """Behaviour cloning: ``L = mean_{B, |A|} (pi(s) - a)^2`` for Box actions (a deterministic tanh actor, CORL's
    BC), ``L = -mean_B log softmax(logits(s))_a`` for Discrete ones (it acts by the most likely action). No critic,
    no reward: the floor every offline table shows.

    :param policy: ``"MlpPolicy"`` (a :class:`BCPolicy`); ``"MultiInputPolicy"`` is the same (dict observations
        flattened).
    :param env: the env for evaluation (optional: spaces from the dataset).
    :param dataset: Minari dataset id, ``MinariDataset`` or :class:`OfflineData`.
    :param offline_steps: gradient steps on the dataset (CORL: 1M).
    :param online_steps: must be 0: BC learns from a dataset only.
    :param learning_rate: Adam's learning rate (CORL: 3e-4).
    :param top_fraction: clone only the best ``top_fraction`` of the dataset's episodes (CORL's any-percent BC:
        0.1 for "10 % BC"); 1 keeps all. Episodes are ranked by ``sum_t top_discount^t r_t``; the observation
        statistics are the kept episodes'.
    :param top_discount: the discount of that ranking (CORL's 10 % BC configs: 1, the undiscounted return).

    Other parameters as in :class:`~sb3_offline.common.offline_algorithm.OfflineAlgorithm`.
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"MlpPolicy": MlpPolicy, "MultiInputPolicy": MlpPolicy}
    action_space_types = (spaces.Box, spaces.Discrete)
    policy: BCPolicy

    def __init__(
        self,
        policy: str | type[BCPolicy],
        env: GymEnv | str | None,
        dataset: Any = None,
        offline_steps: int = 1_000_000,
        online_steps: int = 0,
        learning_rate: float | Schedule = 3e-4,
        top_fraction: float = 1.0,
        top_discount: float = 1.0,
        normalize_observations: bool | str = "auto",
        buffer_size: int = 1_000_000,
        batch_size: int = 256,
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
            raise ValueError(f"online_steps={online_steps}: BC learns from a dataset only; give online_steps=0")
        if not 0.0 < top_fraction <= 1.0:
            raise ValueError(f"top_fraction must be in (0, 1], not {top_fraction}")
        if not 0.0 < top_discount <= 1.0:
            raise ValueError(f"top_discount must be in (0, 1], not {top_discount}")
        self.top_fraction, self.top_discount = top_fraction, top_discount  # read by _split, inside super().__init__
        super().__init__(
            policy, env, learning_rate, dataset=dataset, offline_steps=offline_steps, online_steps=0,
            normalize_observations=normalize_observations, buffer_size=buffer_size, batch_size=batch_size,
            replay_buffer_kwargs=replay_buffer_kwargs, policy_kwargs=policy_kwargs,
            offline_log_interval=offline_log_interval, torch_compile=torch_compile,
            validation_fraction=validation_fraction, validation_episodes=validation_episodes,
            stats_window_size=stats_window_size, tensorboard_log=tensorboard_log, verbose=verbose, device=device,
            seed=seed,
        )  # fmt: skip
        if _init_setup_model:
            self._setup_model()

    def _split(self, data: OfflineData) -> tuple[OfflineData, OfflineData | None]:
        training, validation = super()._split(data)
        return top_episodes(training, self.top_fraction, self.top_discount), validation

    def losses(self, data: OfflineReplayBufferSamples) -> dict[str, th.Tensor]:
        features = self.policy.features_extractor(data.observations)
        if isinstance(self.action_space, spaces.Discrete):
            logits = self.policy.actor.logits_from_features(features)
            return {"actor_loss": F.cross_entropy(logits, data.actions.long().reshape(-1))}
        return {"actor_loss": (self.policy.actor.action_from_features(features) - data.actions).square().mean()}

    def _gradient_step(self, data: OfflineReplayBufferSamples) -> dict[str, th.Tensor]:
        losses = self.losses(data)
        self.policy.optimizer.zero_grad(set_to_none=True)
        self._backward(losses["actor_loss"])
        self.policy.optimizer.step()
        return {"actor_loss": losses["actor_loss"].detach()}

    def learn(
        self: SelfBC,
        total_timesteps: int | None = None,
        callback: MaybeCallback = None,
        log_interval: int = 4,
        tb_log_name: str = "BC",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfBC:
        return super().learn(total_timesteps, callback, log_interval, tb_log_name, reset_num_timesteps, progress_bar)
