"""CQL on QR-DQN (Kumar et al. 2020, the CQL authors' Atari form, built on batch_rl's QR-DQN): sb3-contrib's
quantile network trained offline by the quantile-Huber TD loss plus the conservative penalty on the quantile mean,
``cql_alpha * mean_s[logsumexp_a Q(s, a) - Q(s, a_data)]`` with ``Q(s, a) = mean_tau Z_tau(s, a)``.

The TD part is sb3-contrib's ``QRDQN.train``: the target network's quantile mean picks the next action, the target is
``r + gamma (1 - terminated) Z_target(s', a')``, and the loss is ``quantile_huber_loss(..., sum_over_quantiles=True)``
(kappa 1), computed as :func:`quantile_huber_td` does. Defaults are the authors' Atari settings
(``../shared/research/DISCRETE.md``): 200 quantiles, learning rate 5e-5 with Adam ``eps = 0.01 / batch_size``, batch
32, a hard target copy every 2,000 gradient steps (their 8,000 agent steps at one update per 4), no gradient clipping.
``cql_alpha`` defaults to 1.0, the authors' value on 10 % of the DQN replay data (4.0 on 1 %). Needs sb3-contrib
(``pip install "sb3-offline[contrib]"``).
"""

from __future__ import annotations

from typing import Any

import torch as th
from stable_baselines3.common.torch_layers import NatureCNN
from stable_baselines3.common.type_aliases import GymEnv, Schedule

from sb3_offline.common.buffers import OfflineReplayBufferSamples
from sb3_offline.common.torch_layers import NormalizedFlattenExtractor
from sb3_offline.discrete.base import DiscreteQLearning, DiscreteQMixin

try:
    from sb3_contrib.qrdqn.policies import QRDQNPolicy
except ImportError as e:  # pragma: no cover - exercised only without the extra
    raise ImportError("DiscreteQRCQL builds on sb3-contrib's QR-DQN: pip install 'sb3-offline[contrib]'") from e


class QuantileQPolicy(DiscreteQMixin, QRDQNPolicy):
    """sb3-contrib's ``QRDQNPolicy`` (``quantile_net``, ``quantile_net_target``: ``[B, n_quantiles, n_actions]``), with
    the dataset's observation normalization (:class:`NormalizedFlattenExtractor`) as its default features extractor
    and :class:`~sb3_offline.discrete.base.DiscreteQMixin`'s action rule and Q estimate on the quantile mean."""

    network_names = ("quantile_net", "quantile_net_target")

    def __init__(self, *args: Any, features_extractor_class: type = NormalizedFlattenExtractor, **kwargs: Any):
        super().__init__(*args, features_extractor_class=features_extractor_class, **kwargs)

    def q_values(self, obs: th.Tensor) -> th.Tensor:
        """``Q(s, .)`` [B, n_actions]: the mean over the quantiles."""
        return self.quantile_net(obs).mean(dim=1)


class QuantileCnnPolicy(QuantileQPolicy):
    """sb3-contrib's QR-DQN ``CnnPolicy``: :class:`QuantileQPolicy` on SB3's ``NatureCNN`` features (images)."""

    def __init__(self, *args: Any, features_extractor_class: type = NatureCNN, **kwargs: Any):
        super().__init__(*args, features_extractor_class=features_extractor_class, **kwargs)


def quantile_huber_td(current: th.Tensor, target: th.Tensor) -> th.Tensor:
    """sb3-contrib's ``quantile_huber_loss(current, target, sum_over_quantiles=True)`` for ``[B, N]`` quantiles
    (kappa 1): ``mean_{b, j} sum_i |tau_i - 1{target_j < current_i}| huber(target_j - current_i)``, in fewer passes
    over the ``[B, N, N]`` pairs: ``F.huber_loss`` on broadcast views is one fused kernel forward and one backward, and
    the asymmetric weight one comparison and one ``where``. The value and the gradient are sb3-contrib's (equal to the
    bit on the inputs ``tests/test_discrete.py`` draws); at 200 quantiles the loss and its backward take a fraction
    of the time (``python benchmarks/qr_loss.py``)."""
    n, m = current.shape[-1], target.shape[-1]
    tau = (th.arange(n, device=current.device, dtype=current.dtype) + 0.5) / n  # the current quantiles' levels
    pairs = current.unsqueeze(-1).expand(*current.shape, m)  # [B, N, M], views: nothing is copied
    targets = target.unsqueeze(-2).expand_as(pairs)
    huber = th.nn.functional.huber_loss(pairs, targets, reduction="none", delta=1.0)
    weight = th.where(targets < pairs, 1.0 - tau[:, None], tau[:, None])
    return (weight * huber).sum() / (current.shape[0] * m)


class DiscreteQRCQL(DiscreteQLearning):
    """CQL on sb3-contrib's QR-DQN network (see the module's docstring).

    :param cql_alpha: weight of the conservative penalty (0: offline QR-DQN).

    Other parameters: :class:`~sb3_offline.discrete.base.DiscreteQLearning`'s; ``policy_kwargs`` takes
    ``n_quantiles`` (200) as sb3-contrib's does.
    """

    policy_aliases = {"MlpPolicy": QuantileQPolicy, "MultiInputPolicy": QuantileQPolicy,  # noqa: RUF012
                      "CnnPolicy": QuantileCnnPolicy}  # fmt: skip
    policy: QuantileQPolicy

    def __init__(
        self,
        policy: str | type[QuantileQPolicy],
        env: GymEnv | str | None,
        dataset: Any = None,
        offline_steps: int = 100_000,
        online_steps: int = 0,
        learning_rate: float | Schedule = 5e-5,
        cql_alpha: float = 1.0,
        buffer_size: int = 1_000_000,
        learning_starts: int = 0,
        batch_size: int = 32,
        gamma: float = 0.99,
        train_freq: int | tuple[int, str] = 4,
        gradient_steps: int = 1,
        target_update_interval: int = 2000,
        max_grad_norm: float | None = None,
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
        policy_kwargs = dict(policy_kwargs or {})
        if "optimizer_class" not in policy_kwargs:  # sb3-contrib's QRDQN and the authors: Adam, eps 0.01 / batch
            policy_kwargs.setdefault("optimizer_kwargs", {"eps": 0.01 / batch_size})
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
        n_quantiles = self.policy.n_quantiles
        with th.no_grad():
            next_quantiles = self.policy.quantile_net_target(data.next_observations)
            next_actions = next_quantiles.mean(dim=1, keepdim=True).argmax(dim=2, keepdim=True)
            next_quantiles = next_quantiles.gather(2, next_actions.expand(-1, n_quantiles, 1)).squeeze(2)
            discounts = self.gamma if data.discounts is None else data.discounts
            target = data.rewards + (1.0 - data.dones) * discounts * next_quantiles  # [B, n_quantiles]
        quantiles = self.policy.quantile_net(data.observations)  # [B, n_quantiles, n_actions]
        current = quantiles.gather(2, data.actions.long()[..., None].expand(-1, n_quantiles, 1)).squeeze(2)
        q_all = quantiles.mean(dim=1)
        q_data = q_all.gather(1, data.actions.long())
        penalty = (th.logsumexp(q_all, dim=1, keepdim=True) - q_data).mean()
        td = quantile_huber_td(current, target)
        return {"loss/td": td, "loss/cql": self.cql_alpha * penalty, "train/cql_penalty": penalty.detach(),
                "train/q": q_data.detach().mean()}  # fmt: skip

    def _target_and_online(self) -> tuple[th.nn.Module, th.nn.Module]:
        return self.policy.quantile_net_target, self.policy.quantile_net


MlpPolicy = QuantileQPolicy
