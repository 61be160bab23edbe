"""CQL (Kumar et al., 2020) and Cal-QL (Nakamoto et al., 2023): conservative Q-learning on a SAC backbone, with
Cal-QL's Monte-Carlo calibration of the conservative term, offline and offline-to-online."""

from __future__ import annotations

import math
import warnings
from typing import Any, ClassVar, TypeVar

import torch as th
from stable_baselines3.common.noise import ActionNoise
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.save_util import load_from_zip_file
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule

from sb3_offline.calql.policies import CQLPolicy, MlpPolicy
from sb3_offline.common.buffers import OfflineReplayBufferSamples
from sb3_offline.common.checks import check_hyperparameters
from sb3_offline.common.losses import conservative_penalty
from sb3_offline.common.replica_layers import per_row, rand
from sb3_offline.common.sac_base import SACStyleAlgorithm

SelfCQL = TypeVar("SelfCQL", bound="CQL")


class CQL(SACStyleAlgorithm):
    """Conservative Q-Learning: SAC with twin critics whose TD loss is joined by a term that pushes Q down at
    actions from a uniform proposal and from the policy, and up at the dataset's actions (docs/modules/calql.md):

    - ``L_con_j = mean_B [T logsumexp_k ((Q_j(s, a_k) - log rho(a_k)) / T) - Q_j(s, a)]`` over ``n_actions`` uniform
      actions (``log rho = log 0.5^|A|``), ``n_actions`` from ``pi(.|s)`` and ``n_actions`` from ``pi(.|s')``
      (``log rho = log pi``), every one evaluated at ``s``
    - ``L_Q = sum_j [mean_B (Q_j(s, a) - y)^2 + cql_alpha * L_con_j]``,
      ``y = r + gamma (1 - d) min_j Qbar_j(s', a')`` (``- alpha log pi(a'|s')`` with ``backup_entropy``)
    - actor and temperature as in SAC: ``mean_B (alpha log pi(a~|s) - min_j Q_j(s, a~))``, target entropy ``-|A|``.

    Every sampled action (the ``3 n_actions`` of the conservative term and the dataset action) goes through the
    critics in one batched forward. All samples are drawn from the policy before its update, as in the authors'
    code, where every loss is taken at the same parameters.

    :param cql_alpha: weight of the conservative term offline (the papers: 10 for CQL-style MuJoCo, the seed
        study: 5). With ``lagrange=True`` it multiplies the learned ``alpha'``.
    :param cql_alpha_online: the weight once online (default: ``cql_alpha``).
    :param n_actions: actions of each kind per state (10; the seed study: 4).
    :param cql_temperature: T of the logsumexp (1).
    :param lagrange: learn ``alpha'`` so that ``L_con`` approaches ``target_action_gap`` (CQL's Lagrange version);
        ``log alpha'`` starts at 1, as in the authors' code and CORL.
    :param target_action_gap: the Lagrange version's target for ``L_con``.
    :param backup_entropy: subtract ``alpha log pi(a'|s')`` in the TD target (the authors: no).
    :param max_target_backup: the target takes the best of ``n_actions`` next actions (the authors' option; off for
        CQL as in CORL's offline configs, on for Cal-QL as in the authors' default and CORL's Cal-QL configs).
    :param cql_clip_diff_min: lower clip of each row's ``logsumexp - Q(s, a)`` before the batch mean (the references'
        ``cql_clip_diff_min``; CORL's Cal-QL configs: -200).
    :param cql_clip_diff_max: upper clip of it.
    :param learning_rate: the critics' learning rate (3e-4; ``alpha'`` uses it too).
    :param actor_learning_rate: the actor's and temperature's learning rate (1e-4).
    :param n_critics: critics in the ensemble (2).
    :param mixing_ratio: offline fraction of every online batch (``None``: uniform over the union).

    Other parameters as in :class:`~sb3_offline.edac.EDAC` and SB3's SAC.
    """

    # "MultiInputPolicy" is the same MLP policy: dict observations are flattened (observation, desired_goal)
    # before the MLP (see sb3_offline.datasets.wrappers), so SB3 users can keep the name they use for dict envs.
    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"MlpPolicy": MlpPolicy, "MultiInputPolicy": MlpPolicy}
    policy: CQLPolicy
    calibrated = False

    def __init__(
        self,
        policy: str | type[CQLPolicy],
        env: GymEnv | str | None,
        dataset: Any = None,
        offline_steps: int = 1_000_000,
        online_steps: int = 0,
        cql_alpha: float = 10.0,
        cql_alpha_online: float | None = None,
        n_actions: int = 10,
        cql_temperature: float = 1.0,
        lagrange: bool = False,
        target_action_gap: float = 1.0,
        backup_entropy: bool = False,
        max_target_backup: bool = False,
        cql_clip_diff_min: float = -math.inf,
        cql_clip_diff_max: float = math.inf,
        n_critics: int = 2,
        learning_rate: float | Schedule = 3e-4,
        actor_learning_rate: float | None = 1e-4,
        ent_coef: str | float = "auto",
        target_entropy: str | float = "auto",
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
        if n_actions < 1:
            raise ValueError(f"n_actions must be >= 1, not {n_actions}")
        if cql_temperature <= 0:
            raise ValueError(f"cql_temperature must be > 0, not {cql_temperature}")
        if n_critics < 1:
            raise ValueError(f"n_critics must be >= 1, not {n_critics}")
        if cql_clip_diff_min > cql_clip_diff_max:
            raise ValueError(f"cql_clip_diff_min={cql_clip_diff_min} is above cql_clip_diff_max={cql_clip_diff_max}")
        policy_kwargs = {**(policy_kwargs or {}), "n_critics": n_critics}
        super().__init__(
            policy,
            env,
            learning_rate,
            ent_coef=ent_coef,
            target_entropy=target_entropy,
            actor_learning_rate=actor_learning_rate,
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
        self.cql_alpha = cql_alpha
        self.cql_alpha_online = cql_alpha_online
        self.n_actions = n_actions
        self.cql_temperature = cql_temperature
        self.lagrange = lagrange
        self.target_action_gap = target_action_gap
        self.backup_entropy = backup_entropy
        self.max_target_backup = max_target_backup
        self.cql_clip_diff_min, self.cql_clip_diff_max = cql_clip_diff_min, cql_clip_diff_max
        self.n_critics = n_critics
        self.log_alpha_prime: th.Tensor | None = None
        self.alpha_prime_optimizer: th.optim.Optimizer | None = None
        if _init_setup_model:
            self._setup_model()

    @classmethod
    def load(cls, path, env=None, device="auto", custom_objects=None, print_system_info=False, force_reset=True, **kwargs):
        """SB3's ``load``; a model saved before the networks followed the references (no learned log-std multiplier
        and offset) is rebuilt with its own architecture, with a warning."""
        try:
            return super().load(path, env, device, custom_objects, print_system_info, force_reset, **kwargs)
        except RuntimeError as error:
            if "log_std_multiplier" not in str(error) or "policy_kwargs" in (custom_objects or {}):
                raise
        if hasattr(path, "seek"):
            path.seek(0)
        data, _, _ = load_from_zip_file(path, device="cpu", custom_objects=custom_objects)
        if hasattr(path, "seek"):
            path.seek(0)
        policy_kwargs = {**(data.get("policy_kwargs") or {}), "orthogonal_init": False, "log_std_offset": None}
        warnings.warn(
            f"{path} was saved by an earlier sb3-offline, whose {cls.__name__} actor had no learned log-std multiplier "
            "and offset: it is loaded with that architecture (policy_kwargs orthogonal_init=False, log_std_offset=None)."
        )
        custom_objects = {**(custom_objects or {}), "policy_kwargs": policy_kwargs}
        return super().load(path, env, device, custom_objects, print_system_info, force_reset, **kwargs)

    def _setup_model(self) -> None:
        super()._setup_model()
        if self.lagrange:
            self.log_alpha_prime = th.ones(1, device=self.device, requires_grad=True)  # the references start at 1
            self.alpha_prime_optimizer = th.optim.Adam([self.log_alpha_prime], lr=self.lr_schedule(1))

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        state_dicts, variables = super()._get_torch_save_params()
        if self.lagrange:
            state_dicts, variables = [*state_dicts, "alpha_prime_optimizer"], [*variables, "log_alpha_prime"]
        return state_dicts, variables

    def _optimizers(self) -> list[th.optim.Optimizer]:
        extra = [self.alpha_prime_optimizer] if self.alpha_prime_optimizer is not None else []
        return [*super()._optimizers(), *extra]

    def _set_learning_rates(self) -> None:
        super()._set_learning_rates()
        if self.alpha_prime_optimizer is not None:  # alpha' follows the critics' learning rate
            for group in self.alpha_prime_optimizer.param_groups:
                self._set_lr(group, self.lr_schedule(self._current_progress_remaining))

    @property
    def current_cql_alpha(self) -> float:
        """The conservative weight of the running phase (``cql_alpha_online`` once online, when set)."""
        if self._running_phase == "online" and self.cql_alpha_online is not None:
            return self.cql_alpha_online
        return self.cql_alpha

    @th.no_grad()
    def td_target(self, data: OfflineReplayBufferSamples, next_features: th.Tensor, alpha: th.Tensor) -> th.Tensor:
        """``r + gamma (1 - d) min_j Qbar_j(s', a')`` [B, 1] (see ``backup_entropy`` and ``max_target_backup``)."""
        generator = self.replay_buffer.generator
        if self.max_target_backup:
            actions, log_prob = self.actor.action_log_prob_from_features(next_features, generator, self.n_actions)
            n, batch = actions.shape[:2]
            feats = next_features.expand(n, *next_features.shape).reshape(n * batch, -1)
            q = self.critic_target.q_values_from_features(feats, actions.reshape(n * batch, -1)).min(dim=0).values
            next_q, best = q.view(n, batch, 1).max(dim=0)
            next_log_prob = log_prob.gather(0, best.unsqueeze(0)).squeeze(0)
        else:
            actions, next_log_prob = self.actor.action_log_prob_from_features(next_features, generator)
            next_q = self.critic_target.q_values_from_features(next_features, actions).min(dim=0).values
        if self.backup_entropy:
            next_q = next_q - alpha * next_log_prob
        return data.rewards + self.gamma * (1.0 - data.dones) * next_q

    @th.no_grad()
    def sample_conservative_actions(self, features: th.Tensor, next_features: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        """The ``3 n`` proposal actions per state and their log densities: uniform, ``pi(.|s)``, ``pi(.|s')``.

        Returns actions ``[3n, B, |A|]`` and ``log rho`` ``[3n, B]`` (all taken at ``s`` by the conservative term).
        """
        n, batch = self.n_actions, features.shape[0]
        act_dim = self.action_space.shape[0]
        generator = self.replay_buffer.generator
        uniform = rand((n, batch, act_dim), generator, device=features.device) * 2.0 - 1.0
        pi_s, log_pi_s = self.actor.action_log_prob_from_features(features, generator, n)
        pi_next, log_pi_next = self.actor.action_log_prob_from_features(next_features, generator, n)
        log_uniform = th.full((n, batch), act_dim * math.log(0.5), device=features.device)
        actions = th.cat([uniform, pi_s, pi_next])
        log_density = th.cat([log_uniform, log_pi_s.squeeze(-1), log_pi_next.squeeze(-1)])
        return actions, log_density

    def calibrate(self, q_pi: th.Tensor, mc_returns: th.Tensor) -> th.Tensor:
        """Cal-QL: the policy actions' Q values floored at the Monte-Carlo return-to-go; CQL: unchanged."""
        return q_pi

    def critic_loss(
        self,
        data: OfflineReplayBufferSamples,
        features: th.Tensor,
        target: th.Tensor,
        proposals: th.Tensor,
        log_density: th.Tensor,
    ) -> dict[str, th.Tensor]:
        """TD and conservative terms from ONE batched forward of the dataset action and the ``3 n`` proposals."""
        k, batch = proposals.shape[:2]
        actions = th.cat([data.actions.unsqueeze(0), proposals])  # [1 + 3n, B, |A|]
        feats = features.expand(k + 1, *features.shape).reshape((k + 1) * batch, -1)
        q = self.critic.q_values_from_features(feats, actions.reshape((k + 1) * batch, -1)).view(-1, k + 1, batch)
        q_data, q_ood = q[:, 0], q[:, 1:]  # [N, B], [N, 3n, B]
        n = self.n_actions
        q_pi = self.calibrate(q_ood[:, n:], data.mc_returns.reshape(1, 1, batch))
        q_ood = th.cat([q_ood[:, :n], q_pi], dim=1)
        td = (q_data - target.view(1, batch)).square().mean(dim=1).sum()
        cql_alpha = self.current_cql_alpha
        if self.lagrange:
            assert self.log_alpha_prime is not None
            # Each replica's own gap (rows k * B .. (k + 1) * B - 1 are replica k's), for its own alpha'.
            r = self.replicas
            gap = conservative_penalty(
                q_ood.view(*q_ood.shape[:2], r, -1), log_density.view(log_density.shape[0], r, -1),
                q_data.view(q_data.shape[0], r, -1), self.cql_temperature, self.cql_clip_diff_min, self.cql_clip_diff_max,
            )  # [N, replicas]
            alpha_prime = self.log_alpha_prime.exp().clamp(0.0, 1e6).view(-1)  # [replicas]
            conservative = (alpha_prime.detach() * cql_alpha * (gap - self.target_action_gap)).sum(dim=0).mean()
            alpha_prime_loss = -(alpha_prime * cql_alpha * (gap.detach() - self.target_action_gap)).mean()
        else:
            gap = conservative_penalty(
                q_ood, log_density, q_data, self.cql_temperature, self.cql_clip_diff_min, self.cql_clip_diff_max
            )  # [N]
            alpha_prime = th.ones(1, device=q.device)
            conservative = cql_alpha * gap.sum()
            alpha_prime_loss = th.zeros((), device=q.device)
        return {
            "loss": td + conservative + alpha_prime_loss,
            "critic_loss": td.detach(),
            "cql_loss": gap.detach().mean(),
            "alpha_prime": alpha_prime.detach().squeeze(),
            "q_value": q_data.detach().mean(),
            "q_uniform": q_ood[:, :n].detach().mean(),
        }

    def _gradient_step(self, data: OfflineReplayBufferSamples) -> dict[str, th.Tensor]:
        features = self.policy.features_extractor(data.observations)
        next_features = self.policy.features_extractor(data.next_observations)
        # Everything the critic step samples comes from the policy before its update (the authors' order).
        alpha = per_row(self.log_ent_coef.detach().exp(), len(features), self.replicas)
        target = self.td_target(data, next_features, alpha)
        proposals, log_density = self.sample_conservative_actions(features, next_features)

        # The temperature's step does not change the alpha of this update's actor loss (the authors' and CORL's CQL).
        actions_pi, log_prob = self.actor.action_log_prob_from_features(features, self.replay_buffer.generator)
        _, ent_coef_loss = self.temperature_step(log_prob)
        actor_loss = self.actor_step(features, actions_pi, log_prob, alpha)

        losses = self.critic_loss(data, features, target, proposals, log_density)
        self.critic.optimizer.zero_grad(set_to_none=True)
        if self.alpha_prime_optimizer is not None:
            self.alpha_prime_optimizer.zero_grad(set_to_none=True)
        self._backward(losses.pop("loss"))
        self.critic.optimizer.step()
        if self.alpha_prime_optimizer is not None:
            self.alpha_prime_optimizer.step()
        self.polyak_update()
        return {**losses, "actor_loss": actor_loss, "ent_coef": alpha.squeeze(), "ent_coef_loss": ent_coef_loss}

    def learn(
        self: SelfCQL,
        total_timesteps: int | None = None,
        callback: MaybeCallback = None,
        log_interval: int = 4,
        tb_log_name: str | None = None,
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfCQL:
        return super().learn(total_timesteps, callback, log_interval, tb_log_name, reset_num_timesteps, progress_bar)


class CalQL(CQL):
    """Calibrated Q-Learning: CQL whose conservative term floors the policy actions' Q values at the behaviour's
    Monte-Carlo return-to-go, ``max(Q(s, a_pi), V_mu(s))``, so pre-trained Q values stay on the scale of real
    returns and online fine-tuning does not start with an "unlearning" dip.

    ``V_mu(s)`` is the discounted return-to-go of the data from ``s``: computed per episode when the dataset is
    loaded, and for online episodes when they end. Calibration stays on online, as the authors do, and as they add
    whole trajectories to their buffer, an online episode's transitions are sampled only once it has ended, each with
    its complete return (``complete_episodes`` of the replay buffer). Uniform actions are not calibrated. Online
    batches are half dataset, half online (``mixing_ratio=0.5``). The target takes the best of ``n_actions`` next
    actions by default (``max_target_backup=True``, the authors' default).

    :param sparse_reward: for sparse-reward tasks, the reward of failure (the paper's rule): an episode whose
        rewards all equal it gets the return ``sparse_reward / (1 - gamma)`` at every step, as if it went on failing
        forever. ``None`` (default): plain discounted returns.

    Other parameters as in :class:`CQL`.
    """

    calibrated = True

    def __init__(
        self,
        policy: str | type[CQLPolicy],
        env: GymEnv | str | None,
        dataset: Any = None,
        offline_steps: int = 1_000_000,
        online_steps: int = 0,
        sparse_reward: float | None = None,
        cql_alpha: float = 10.0,
        cql_alpha_online: float | None = None,
        n_actions: int = 10,
        cql_temperature: float = 1.0,
        lagrange: bool = False,
        target_action_gap: float = 1.0,
        backup_entropy: bool = False,
        max_target_backup: bool = True,
        cql_clip_diff_min: float = -math.inf,
        cql_clip_diff_max: float = math.inf,
        n_critics: int = 2,
        learning_rate: float | Schedule = 3e-4,
        actor_learning_rate: float | None = 1e-4,
        ent_coef: str | float = "auto",
        target_entropy: str | float = "auto",
        normalize_observations: bool | str = "auto",
        normalize_reward: bool = False,
        reward_scale: float = 1.0,
        reward_bias: float = 0.0,
        mixing_ratio: float | None = 0.5,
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
        buffer_kwargs = {"complete_episodes": True, **(replay_buffer_kwargs or {})}
        if sparse_reward is not None:
            buffer_kwargs["sparse_reward"] = sparse_reward
        self.sparse_reward = sparse_reward
        super().__init__(
            policy, env,
            dataset=dataset, offline_steps=offline_steps, online_steps=online_steps, cql_alpha=cql_alpha,
            cql_alpha_online=cql_alpha_online, n_actions=n_actions, cql_temperature=cql_temperature,
            lagrange=lagrange, target_action_gap=target_action_gap, backup_entropy=backup_entropy,
            max_target_backup=max_target_backup, cql_clip_diff_min=cql_clip_diff_min,
            cql_clip_diff_max=cql_clip_diff_max, n_critics=n_critics, learning_rate=learning_rate,
            actor_learning_rate=actor_learning_rate, ent_coef=ent_coef, target_entropy=target_entropy,
            normalize_observations=normalize_observations, normalize_reward=normalize_reward,
            reward_scale=reward_scale, reward_bias=reward_bias, mixing_ratio=mixing_ratio, buffer_size=buffer_size,
            learning_starts=learning_starts, batch_size=batch_size, tau=tau, gamma=gamma, train_freq=train_freq,
            gradient_steps=gradient_steps, action_noise=action_noise, replay_buffer_kwargs=buffer_kwargs,
            policy_kwargs=policy_kwargs, offline_log_interval=offline_log_interval, torch_compile=torch_compile,
            validation_fraction=validation_fraction, validation_episodes=validation_episodes,
            stats_window_size=stats_window_size, tensorboard_log=tensorboard_log, verbose=verbose, seed=seed,
            device=device, _init_setup_model=_init_setup_model,
        )  # fmt: skip

    def calibrate(self, q_pi: th.Tensor, mc_returns: th.Tensor) -> th.Tensor:
        return th.maximum(q_pi, mc_returns)
