"""Discrete CQL (Kumar et al. 2020): Double DQN on the data plus a conservative penalty, as d3rlpy's
``DiscreteCQL`` (read from its source; ../shared/research/DISCRETE.md): ``cql_alpha * mean_s[logsumexp_a Q(s, a) -
Q(s, a_data)]``, which pushes down the values of the actions the data does not take. ``cql_alpha`` defaults to 1.0
(d3rlpy; the CQL authors' Atari runs use 4.0 on 1 % of the DQN replay data, 1.0 on 10 %). The rest is
:class:`~sb3_offline.discrete.base.DiscreteQLearning`'s."""

from __future__ import annotations

from typing import Any

import torch as th
from stable_baselines3.common.type_aliases import GymEnv, Schedule

from sb3_offline.common.buffers import OfflineReplayBufferSamples
from sb3_offline.discrete.base import DiscreteCnnPolicy, DiscreteQLearning, DiscreteQPolicy


class DiscreteCQL(DiscreteQLearning):
    """Discrete-action CQL on SB3's DQN network.

    :param cql_alpha: weight of the conservative penalty (0: offline Double DQN).

    Other parameters: :class:`~sb3_offline.discrete.base.DiscreteQLearning`'s.
    """

    # "MultiInputPolicy" is the same MLP policy: dict observations (MiniGrid's) are flattened
    policy_aliases = {"MlpPolicy": DiscreteQPolicy, "MultiInputPolicy": DiscreteQPolicy,  # noqa: RUF012
                      "CnnPolicy": DiscreteCnnPolicy}  # fmt: skip

    def __init__(
        self,
        policy: str | type[DiscreteQPolicy],
        env: GymEnv | str | None,
        dataset: Any = None,
        offline_steps: int = 100_000,
        online_steps: int = 0,
        learning_rate: float | Schedule = 6.25e-5,
        cql_alpha: float = 1.0,
        buffer_size: int = 1_000_000,
        learning_starts: int = 0,
        batch_size: int = 32,
        gamma: float = 0.99,
        train_freq: int | tuple[int, str] = 4,
        gradient_steps: int = 1,
        target_update_interval: int = 8000,
        max_grad_norm: float | None = 10.0,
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
        if cql_alpha < 0:
            raise ValueError(f"cql_alpha must be >= 0, not {cql_alpha}")
        self.cql_alpha = cql_alpha
        super().__init__(
            policy, env,
            dataset=dataset, offline_steps=offline_steps, online_steps=online_steps, learning_rate=learning_rate,
            buffer_size=buffer_size, learning_starts=learning_starts, batch_size=batch_size, gamma=gamma,
            train_freq=train_freq, gradient_steps=gradient_steps, target_update_interval=target_update_interval,
            max_grad_norm=max_grad_norm, exploration_fraction=exploration_fraction,
            exploration_initial_eps=exploration_initial_eps, exploration_final_eps=exploration_final_eps,
            normalize_observations=normalize_observations, normalize_reward=normalize_reward,
            reward_scale=reward_scale, reward_bias=reward_bias, mixing_ratio=mixing_ratio,
            replay_buffer_kwargs=replay_buffer_kwargs, policy_kwargs=policy_kwargs,
            offline_log_interval=offline_log_interval, torch_compile=torch_compile,
            validation_fraction=validation_fraction, validation_episodes=validation_episodes,
            stats_window_size=stats_window_size, tensorboard_log=tensorboard_log, verbose=verbose, seed=seed,
            device=device, _init_setup_model=_init_setup_model,
        )  # fmt: skip

    def losses(self, data: OfflineReplayBufferSamples) -> dict[str, th.Tensor]:
        q_all = self.policy.q_net(data.observations)
        q_data = q_all.gather(1, data.actions.long())
        penalty = (th.logsumexp(q_all, dim=1, keepdim=True) - q_data).mean()
        td = th.nn.functional.smooth_l1_loss(q_data, self.td_target(data))
        return {"loss/td": td, "loss/cql": self.cql_alpha * penalty, "train/cql_penalty": penalty.detach(),
                "train/q": q_data.detach().mean()}  # fmt: skip


MlpPolicy = DiscreteQPolicy
