"""Discrete BCQ (Fujimoto et al. 2019, "Benchmarking Batch Deep Reinforcement Learning Algorithms"): Double DQN whose
action rule keeps to the actions an imitator of the data finds likely enough.

An imitator ``G(a | s)`` (a categorical policy on its own MLP, as the authors' code has it for vector observations;
d3rlpy shares the Q network's encoder by default) learns the data's actions by negative log-likelihood plus
``imitation_beta * mean(logits^2)``; the allowed actions are those with ``G(a | s) / max_a G(a | s) > threshold``, and
both the policy and the TD target's next action are the argmax of Q among them; one optimizer for Q and G.
Defaults: ``threshold`` 0.3 (the authors' and d3rlpy's ``action_flexibility``) and ``imitation_beta`` 0.01, the
authors' code's regularizer weight and d3rlpy's own Atari reproduction's. d3rlpy's class default is 0.5, which on a
two-action task caps the imitator's logit gap so low (about 1.04, a probability ratio of 0.35) that an action the data
never takes stays allowed at threshold 0.3 (``tests/test_discrete.py`` shows it). The rest is
:class:`~sb3_offline.discrete.base.DiscreteQLearning`'s.
"""

from __future__ import annotations

from typing import Any

import torch as th
import torch.nn.functional as F
from stable_baselines3.common.torch_layers import NatureCNN, create_mlp
from stable_baselines3.common.type_aliases import GymEnv, Schedule
from torch import nn

from sb3_offline.common.buffers import OfflineReplayBufferSamples
from sb3_offline.discrete.base import DiscreteQLearning, DiscreteQPolicy


class DiscreteBCQPolicy(DiscreteQPolicy):
    """:class:`DiscreteQPolicy` plus the imitator ``imitator`` (features extractor and MLP of its own) and the
    threshold of the action rule.

    :param threshold: an action is allowed where ``G(a | s) / max_a G(a | s) > threshold``.
    """

    def __init__(self, *args: Any, threshold: float = 0.3, **kwargs: Any):
        self.threshold = threshold
        super().__init__(*args, **kwargs)

    def _build(self, lr_schedule: Schedule) -> None:
        super()._build(lr_schedule)
        extractor = self.make_features_extractor()
        layers = create_mlp(extractor.features_dim, int(self.action_space.n), self.net_arch, self.activation_fn)
        self.imitator_extractor = extractor.to(self.device)
        self.imitator = nn.Sequential(*layers).to(self.device)
        params = [*self.q_net.parameters(), *self.imitator_extractor.parameters(), *self.imitator.parameters()]
        self.optimizer = self.optimizer_class(params, lr=lr_schedule(1), **self.optimizer_kwargs)

    def set_observation_statistics(self, mean, std) -> None:
        super().set_observation_statistics(mean, std)
        self.imitator_extractor.set_statistics(mean, std)

    def imitator_logits(self, obs: th.Tensor) -> th.Tensor:
        return self.imitator(self.extract_features(obs, self.imitator_extractor))

    def greedy_actions(self, obs: th.Tensor) -> th.Tensor:
        """The argmax of Q among the allowed actions (``G(a|s) / max G > threshold``, computed from log-probabilities)."""
        log_probs = F.log_softmax(self.imitator_logits(obs), dim=1)
        allowed = (log_probs - log_probs.max(dim=1, keepdim=True).values).exp() > self.threshold
        q = self.q_net(obs)
        return q.masked_fill(~allowed, -th.inf).argmax(dim=1, keepdim=True)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        return {**super()._get_constructor_parameters(), "threshold": self.threshold}


class DiscreteBCQCnnPolicy(DiscreteBCQPolicy):
    """:class:`DiscreteBCQPolicy` on SB3's ``NatureCNN`` features (a CNN of its own for the Q network and for the
    imitator), for image observations, as SB3's DQN ``CnnPolicy``."""

    def __init__(self, *args: Any, features_extractor_class: type = NatureCNN, **kwargs: Any):
        super().__init__(*args, features_extractor_class=features_extractor_class, **kwargs)


class DiscreteBCQ(DiscreteQLearning):
    """Discrete-action BCQ on SB3's DQN network (see the module's docstring).

    :param threshold: the imitator's threshold of the allowed actions (d3rlpy's ``action_flexibility``).
    :param imitation_beta: weight of the imitator's logit regularizer ``mean(logits^2)``.

    Other parameters: :class:`~sb3_offline.discrete.base.DiscreteQLearning`'s.
    """

    policy_aliases = {"MlpPolicy": DiscreteBCQPolicy, "MultiInputPolicy": DiscreteBCQPolicy,  # noqa: RUF012
                      "CnnPolicy": DiscreteBCQCnnPolicy}  # fmt: skip
    policy: DiscreteBCQPolicy

    def __init__(
        self,
        policy: str | type[DiscreteBCQPolicy],
        env: GymEnv | str | None,
        dataset: Any = None,
        offline_steps: int = 100_000,
        online_steps: int = 0,
        learning_rate: float | Schedule = 6.25e-5,
        threshold: float = 0.3,
        imitation_beta: float = 0.01,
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
        if not 0.0 <= threshold < 1.0:
            raise ValueError(f"threshold must be in [0, 1), not {threshold}")
        if imitation_beta < 0:
            raise ValueError(f"imitation_beta must be >= 0, not {imitation_beta}")
        self.threshold, self.imitation_beta = threshold, imitation_beta
        policy_kwargs = {**(policy_kwargs or {}), "threshold": threshold}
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
        q_data = self.policy.q_net(data.observations).gather(1, data.actions.long())
        td = F.smooth_l1_loss(q_data, self.td_target(data))
        logits = self.policy.imitator_logits(data.observations)
        nll = F.cross_entropy(logits, data.actions.long().reshape(-1))
        imitation = nll + self.imitation_beta * logits.pow(2).mean()
        return {"loss/td": td, "loss/imitation": imitation, "train/imitation_nll": nll.detach(),
                "train/q": q_data.detach().mean()}  # fmt: skip


MlpPolicy = DiscreteBCQPolicy
