"""SAC-N and EDAC (An et al., NeurIPS 2021): pessimism from the minimum of a large Q ensemble, made diverse."""

from __future__ import annotations

from typing import Any, ClassVar, TypeVar

import torch as th
from stable_baselines3.common.noise import ActionNoise
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule

from sb3_offline.common.buffers import OfflineReplayBufferSamples
from sb3_offline.common.checks import check_hyperparameters
from sb3_offline.common.losses import ensemble_diversity_loss
from sb3_offline.common.sac_base import SACStyleAlgorithm
from sb3_offline.edac.policies import EDACPolicy, MlpPolicy

SelfEDAC = TypeVar("SelfEDAC", bound="EDAC")


class EDAC(SACStyleAlgorithm):
    """Ensemble-Diversified Actor Critic: SAC with N critics, the minimum over the ensemble in the target and the
    actor objective, and a term that keeps the critics' action gradients apart (docs/modules/edac.md):

    - ``y = r + gamma (1 - d) (min_j Qbar_j(s', a') - alpha log pi(a'|s'))``, ``a' ~ pi(.|s')``
    - ``L_Q = sum_j mean_B (Q_j(s, a) - y)^2 + eta * L_div``, with ``L_div`` from the gradients
      ``grad_a Q_j(s, a)`` at the dataset actions (:func:`~sb3_offline.common.losses.ensemble_diversity_loss`)
    - ``L_pi = mean_B (alpha log pi(a~|s) - min_j Q_j(s, a~))``, ``a~ ~ pi(.|s)`` reparameterised
    - temperature: ``log alpha`` learned towards the target entropy ``-|A|``, ``alpha`` starting at 1.

    The update runs in CORL's order, temperature, then actor, then critic. The actor step does not compute
    gradients for the critic's weights, and the TD and diversity terms share one ensemble forward.

    :param n_critics: N, the ensemble size (10; the paper's per-dataset values are in ``edac.yml``).
    :param eta: weight of the diversity term (1.0; 0 is SAC-N).
    :param ent_coef: ``"auto"`` (learned, optionally ``"auto_0.5"`` for another initial value) or a fixed float.
    :param target_entropy: ``"auto"`` is ``-|A|``.
    :param offline_steps: gradient steps on the dataset (the paper and CORL: 3M).

    Other parameters as in :class:`~sb3_offline.iql.IQL` and SB3's SAC.
    """

    # "MultiInputPolicy" is the same MLP policy: dict observations are flattened (observation, desired_goal)
    # before the MLP (see sb3_offline.datasets.wrappers), so SB3 users can keep the name they use for dict envs.
    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"MlpPolicy": MlpPolicy, "MultiInputPolicy": MlpPolicy}
    policy: EDACPolicy
    default_eta = 1.0

    def __init__(
        self,
        policy: str | type[EDACPolicy],
        env: GymEnv | str | None,
        dataset: Any = None,
        offline_steps: int = 3_000_000,
        online_steps: int = 0,
        n_critics: int = 10,
        eta: float | None = None,
        learning_rate: float | Schedule = 3e-4,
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
        eta = self.default_eta if eta is None else eta
        if eta < 0:
            raise ValueError(f"eta must be >= 0, not {eta}")
        if n_critics < 1 or (eta > 0 and n_critics < 2):
            raise ValueError(f"n_critics must be >= 1 (>= 2 with a diversity term), not {n_critics}")
        if torch_compile and eta > 0:
            raise ValueError(
                "torch_compile=True does not support EDAC's diversity term (it needs a double backward, which "
                "torch.compile cannot trace); use eta=0 (SAC-N) or torch_compile=False"
            )
        policy_kwargs = {**(policy_kwargs or {}), "n_critics": n_critics}
        super().__init__(
            policy,
            env,
            learning_rate,
            ent_coef=ent_coef,
            target_entropy=target_entropy,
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
        self.n_critics = n_critics
        self.eta = eta
        if _init_setup_model:
            self._setup_model()

    @th.no_grad()
    def td_target(self, data: OfflineReplayBufferSamples, next_features: th.Tensor, alpha: th.Tensor) -> th.Tensor:
        """``r + gamma (1 - d) (min_j Qbar_j(s', a') - alpha log pi(a'|s'))`` with ``a' ~ pi(.|s')``, [B, 1]."""
        next_actions, next_log_prob = self.actor.action_log_prob_from_features(next_features, self.replay_buffer.generator)
        next_q = self.critic_target.q_values_from_features(next_features, next_actions).min(dim=0).values
        return data.rewards + self.gamma * (1.0 - data.dones) * (next_q - alpha * next_log_prob)

    def critic_loss(self, data: OfflineReplayBufferSamples, features: th.Tensor, next_features: th.Tensor, alpha: th.Tensor):
        """TD loss summed over the ensemble and the diversity term, from one ensemble forward at (s, a)."""
        target = self.td_target(data, next_features, alpha)
        if self.eta > 0:
            # One copy of the actions per member, so that d(sum Q)/d(actions) holds every member's own gradient.
            actions = data.actions.expand(self.n_critics, *data.actions.shape).clone().requires_grad_(True)
            inputs = th.cat([features.expand(self.n_critics, *features.shape), actions], dim=-1)
            q_values = self.critic.q_net(inputs)
            (action_grads,) = th.autograd.grad(q_values.sum(), actions, create_graph=True)
            diversity = ensemble_diversity_loss(action_grads)
        else:
            q_values = self.critic.q_values_from_features(features, data.actions)
            diversity = th.zeros((), device=q_values.device)
        td = (q_values - target).square().mean(dim=(1, 2)).sum()
        return td + self.eta * diversity, td, diversity, q_values

    def _gradient_step(self, data: OfflineReplayBufferSamples) -> dict[str, th.Tensor]:
        features = self.policy.features_extractor(data.observations)
        next_features = self.policy.features_extractor(data.next_observations)

        # Temperature, from the same policy sample as the actor step; then the actor.
        actions_pi, log_prob = self.actor.action_log_prob_from_features(features, self.replay_buffer.generator)
        alpha, ent_coef_loss = self.temperature_step(log_prob)
        actor_loss = self.actor_step(features, actions_pi, log_prob, alpha)

        critic_loss, td, diversity, q_values = self.critic_loss(data, features, next_features, alpha)
        self.critic.optimizer.zero_grad(set_to_none=True)
        self._backward(critic_loss)
        self.critic.optimizer.step()
        self.polyak_update()
        return {
            "critic_loss": td,
            "diversity_loss": diversity.detach(),
            "actor_loss": actor_loss,
            "ent_coef": alpha.mean(),
            "ent_coef_loss": ent_coef_loss,
            "q_value": q_values.detach().mean(),
        }

    def learn(
        self: SelfEDAC,
        total_timesteps: int | None = None,
        callback: MaybeCallback = None,
        log_interval: int = 4,
        tb_log_name: str | None = None,
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfEDAC:
        return super().learn(total_timesteps, callback, log_interval, tb_log_name, reset_num_timesteps, progress_bar)


class SACN(EDAC):
    """SAC-N: EDAC without the diversity term (``eta = 0``), the paper's first baseline. ``eta`` may still be set."""

    default_eta = 0.0
