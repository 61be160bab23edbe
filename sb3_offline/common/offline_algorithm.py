"""OfflineAlgorithm: an SB3 off-policy algorithm that first learns from a dataset, then (optionally) online."""

from __future__ import annotations

import time
import types
import warnings
from collections import deque
from typing import Any, TypeVar

import gymnasium as gym
import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.callbacks import BaseCallback, CallbackList, ConvertCallback
from stable_baselines3.common.noise import ActionNoise
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule
from stable_baselines3.common.utils import configure_logger
from stable_baselines3.common.vec_env import VecEnv

from sb3_offline.common.buffers import OfflineReplayBuffer
from sb3_offline.common.callbacks import ScheduleProgressBarCallback
from sb3_offline.common.checks import TrainingMonitor, check_hyperparameters, check_not_vec_normalized
from sb3_offline.common.dataset_binding import DatasetBinding, check_env_matches_dataset, reward_normalizer
from sb3_offline.common.inference import Inference
from sb3_offline.common.persistence import Persistence
from sb3_offline.common.replica_layers import clip_grad_norm_per_replica
from sb3_offline.datasets.checks import DatasetError, check_spaces
from sb3_offline.datasets.wrappers import dict_observation_space, flatten_dict_env, flatten_observation

SelfOfflineAlgorithm = TypeVar("SelfOfflineAlgorithm", bound="OfflineAlgorithm")


# torch.compile's modes, which ``torch_compile`` takes by name.
COMPILE_MODES = ("default", "reduce-overhead", "max-autotune", "max-autotune-no-cudagraphs")


def _own_code(method: Any) -> Any:
    """``method`` bound to a copy of its function's code object. Dynamo keeps its compiled graphs per code object and
    gives each at most ``recompile_limit`` (8) of them: with one code object for all the models of a class, the
    ninth model compiled in a process ran eagerly, said only in dynamo's log. With its own code, each model has its
    own cache and limit, and the cache goes with the model."""
    if not isinstance(method, types.MethodType) or not isinstance(method.__func__, types.FunctionType):
        return method  # a step that is not a plain method (a partial, a callable object): compiled as it is
    fn = method.__func__
    own = types.FunctionType(fn.__code__.replace(), fn.__globals__, fn.__name__, fn.__defaults__, fn.__closure__)
    own.__kwdefaults__, own.__qualname__ = fn.__kwdefaults__, fn.__qualname__
    return types.MethodType(own, method.__self__)


class OfflineAlgorithm(DatasetBinding, Persistence, TrainingMonitor, Inference, OffPolicyAlgorithm):
    """Base class of the offline algorithms: a dataset in an :class:`OfflineReplayBuffer`, ``offline_steps``
    gradient steps on it, then online interaction as in SB3's off-policy algorithms.

    ``num_timesteps`` counts both phases (one offline gradient step = one timestep), so ``learn(total_timesteps)``,
    ``EvalCallback(eval_freq=...)``, ``CheckpointCallback``, ``StopTrainingOn...``, ``CallbackList`` and
    ``progress_bar=True`` work unchanged across the switch and a learning curve has one x-axis.

    Besides SB3's ``predict``, a model gives its value estimates (``predict_value(observation, action=None)``) and
    writes its deterministic policy to a TorchScript or ONNX file (``export(path, format=...)``): see
    :class:`~sb3_offline.common.inference.Inference`.

    :param dataset: a Minari dataset id (this project's recipe ids are built on first use), a ``MinariDataset``
        or loaded :class:`OfflineData`. Optional when the env alone is enough (online-only algorithms).
    :param offline_steps: gradient steps on the dataset before any env interaction.
    :param online_steps: env steps after the offline phase; ``learn()`` with no argument runs
        ``offline_steps + online_steps``.
    :param mixing_ratio: fraction of offline rows in each online batch (``None``: uniform over dataset + online data).
    :param normalize_observations: normalize observations by the dataset's mean and std, kept in the policy (so
        ``predict()`` takes raw observations). ``"auto"`` (default): on when the model has a dataset, off for
        online-only runs. ``False`` reproduces references that do not normalize (CORL's EDAC, SAC-N, AFU).
    :param normalize_reward: D4RL-style return normalization (CORL's ``normalize_reward``): every reward is
        multiplied by ``1000 / (max - min)`` of the dataset's episode returns, offline and online rows alike. The
        factor is computed once from the dataset and saved with the model (``reward_normalizer``).
    :param reward_scale: stored rewards are ``reward * reward_scale + reward_bias`` (after ``normalize_reward``),
        offline and online; evaluation and episode statistics keep the env's own rewards.
    :param reward_bias: see ``reward_scale`` (e.g. IQL on AntMaze: -1; Cal-QL on AntMaze: scale 10, bias -5).
    :param validation_fraction: fraction of the dataset's episodes held out of training (whole episodes, at least
        one when > 0), for the offline estimators of :mod:`sb3_offline.ope` (``model.validation_data``). They are
        drawn by a generator seeded from ``seed`` and saved with the model (``validation_episode_ids``), and never
        enter the replay buffer, its observation statistics or ``normalize_reward``'s range.
    :param validation_episodes: instead of a fraction, a number of episodes to hold out, or the list of their
        indices (the same split for every candidate of a selection).
    :param offline_log_interval: gradient steps between two log dumps in the offline phase (online, SB3's
        ``log_interval`` counts episodes as usual).
    :param torch_compile: compile the gradient step (forward, backward, optimizer step, Polyak update) with
        ``torch.compile``, at the cost of a compilation of some seconds at the first update. Learning rates become
        tensors so that schedules do not trigger recompilation. ``True`` is torch's default mode; a mode's name
        (``"reduce-overhead"``: CUDA graphs on a GPU, ``"max-autotune"``, ``"max-autotune-no-cudagraphs"``) is passed
        to ``torch.compile``. Off by default: whether it pays depends on the device and the shapes
        (``benchmarks/seed_batch_updates.py --compile`` times it).

    Other parameters are those of SB3's ``OffPolicyAlgorithm``; ``learning_starts`` counts in ``num_timesteps``,
    offline steps included, so after an offline phase there is no random warm-up unless asked for.
    """

    # The action spaces the algorithm takes (the discrete-action algorithms: spaces.Discrete)
    action_space_types: tuple[type[spaces.Space], ...] = (spaces.Box,)
    # Seeds trained side by side in this model's update (sb3_offline.common.seed_batch.SeedBatch): the batch holds
    # that many replicas' rows, and every loss (a mean over them) is multiplied by it before its backward.
    replicas: int = 1

    def __init__(
        self,
        policy: str | type[BasePolicy],
        env: GymEnv | str | None,
        learning_rate: float | Schedule,
        dataset: Any = None,
        offline_steps: int = 0,
        online_steps: int = 0,
        mixing_ratio: float | None = None,
        normalize_observations: bool | str = "auto",
        normalize_reward: bool = False,
        reward_scale: float = 1.0,
        reward_bias: float = 0.0,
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
        device: th.device | str = "auto",
        seed: int | None = None,
        support_multi_env: bool = True,
    ):
        check_hyperparameters(**locals())  # each algorithm checks its own first; this covers direct subclasses
        if isinstance(device, str) and device.startswith("cuda") and not th.cuda.is_available():
            warnings.warn(f"device={device!r} was asked for but CUDA is not available: the model runs on the CPU.")
        if isinstance(env, str):
            env = gym.make(env)
        check_not_vec_normalized(env)
        # A Dict (goal-conditioned) env is wrapped so that its observations come flat, in the datasets' order; its
        # own space is kept for predict() on dict observations.
        self.source_observation_space: spaces.Dict | None = dict_observation_space(env)
        env = flatten_dict_env(env)
        if env is not None:
            where = f"Env {getattr(env, 'spec', None) and env.spec.id}"
            check_spaces(env.observation_space, env.action_space, where, discrete=spaces.Discrete in self.action_space_types)
        self._bind_dataset(dataset, env, offline_steps, batch_size, validation_fraction, validation_episodes, seed)
        if self._offline_data is not None:  # a Discrete dataset for a continuous algorithm (or the reverse): why not
            data = self._offline_data
            if not isinstance(data.action_space, self.action_space_types):
                check_spaces(data.observation_space, data.action_space, f"Dataset {data.dataset_id!r}",
                             discrete=spaces.Discrete in self.action_space_types)  # fmt: skip
                raise DatasetError(f"Dataset {data.dataset_id!r} has {data.action_space} actions: "
                                   f"{type(self).__name__} takes {[t.__name__ for t in self.action_space_types]}")  # fmt: skip
        self.offline_steps = offline_steps
        self.online_steps = online_steps
        self.mixing_ratio = mixing_ratio
        if normalize_observations == "auto":  # images: SB3's policies scale them by 1/255 themselves
            normalize_observations = self._offline_data is not None and not self._offline_data.is_image
        elif normalize_observations and self._offline_data is None:
            raise ValueError(
                "normalize_observations=True takes the statistics from a dataset, and there is none: pass dataset=, "
                "or leave normalize_observations='auto' (on with a dataset, off without one)."
            )
        elif normalize_observations and self._offline_data.is_image:
            raise ValueError(
                f"normalize_observations=True: dataset {self._offline_data.dataset_id!r} has image observations, which "
                "SB3's policies scale by 1/255 (normalize_images) rather than by per-feature statistics; leave it 'auto'."
            )
        self.normalize_observations = normalize_observations
        self.normalize_reward, self.reward_scale, self.reward_bias = normalize_reward, reward_scale, reward_bias
        self.reward_normalizer = 1.0
        if normalize_reward:
            if self._offline_data is None:
                raise ValueError(
                    "normalize_reward=True scales rewards by the dataset's range of episode returns, and there is no "
                    "dataset: pass dataset=, or set reward_scale yourself."
                )
            self.reward_normalizer = reward_normalizer(self._split(self._offline_data)[0])
        self.offline_log_interval = offline_log_interval
        if isinstance(torch_compile, str) and torch_compile not in COMPILE_MODES:
            raise ValueError(f"torch_compile is True, False or one of torch.compile's modes {COMPILE_MODES}, "
                             f"not {torch_compile!r}")  # fmt: skip
        self.torch_compile = torch_compile
        self._step_fn = None
        self._log_keys: list[str] = []
        self._log_sums: th.Tensor | None = None
        self._log_count = 0
        self._running_phase = "offline" if offline_steps > 0 else "online"
        rb_kwargs = {
            "mixing_ratio": mixing_ratio,
            "gamma": gamma,
            "seed": seed,
            "reward_scale": self.reward_normalizer * reward_scale,
            "reward_bias": reward_bias,
            **(replay_buffer_kwargs or {}),
        }
        super().__init__(
            policy,
            env,
            learning_rate,
            buffer_size=buffer_size,
            learning_starts=learning_starts,
            batch_size=batch_size,
            tau=tau,
            gamma=gamma,
            train_freq=train_freq,
            gradient_steps=gradient_steps,
            action_noise=action_noise,
            replay_buffer_class=OfflineReplayBuffer,
            replay_buffer_kwargs=rb_kwargs,
            policy_kwargs=policy_kwargs,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            verbose=verbose,
            device=device,
            seed=seed,
            support_multi_env=support_multi_env,
            sde_support=False,
            supported_action_spaces=self.action_space_types,
        )
        if self.source_observation_space is None and self._offline_data is not None:
            self.source_observation_space = self._offline_data.source_observation_space
        if self.env is not None and self._offline_data is not None:
            check_env_matches_dataset(
                self.observation_space, self.action_space, self._offline_data, dict_observation_space(self.env)
            )

    # --- dict (goal-conditioned) observations ---
    @staticmethod
    def _wrap_env(env: GymEnv, verbose: int = 0, monitor_wrapper: bool = True) -> VecEnv:
        """SB3's wrapping, after a Dict-observation env (gymnasium or VecEnv) is wrapped to give flat observations
        (:mod:`sb3_offline.datasets.wrappers`), so that ``load(path, env=dict_env)`` and ``set_env(dict_env)`` work."""
        return OffPolicyAlgorithm._wrap_env(flatten_dict_env(env), verbose, monitor_wrapper)

    def predict(
        self,
        observation: np.ndarray | dict[str, np.ndarray],
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        """SB3's ``predict``. A dict observation, one as a gymnasium env gives it or a batch as a VecEnv gives them,
        is flattened first (``observation`` then ``desired_goal``, as the model's dataset was), so
        ``model.predict(env.reset()[0])`` and ``evaluate_policy(model, dict_env)`` take the env's own observations."""
        return super().predict(self._flat_observation(observation), state, episode_start, deterministic)

    def _flat_observation(self, observation: np.ndarray | dict[str, np.ndarray]) -> np.ndarray:
        """A dict observation (or batch of them) flattened as the model's dataset was; anything else as it is."""
        if not isinstance(observation, dict):
            return observation
        space = getattr(self, "source_observation_space", None) or dict_observation_space(self.env)
        if space is None:
            raise ValueError(
                f"This {type(self).__name__} was trained on flat observations {self.observation_space}, and got a "
                f"dict observation (keys {sorted(observation)}): pass the flat array."
            )
        return flatten_observation(space, observation)

    # --- setup ---
    def _setup_model(self) -> None:
        super()._setup_model()
        self._step_fn = None
        self.sampler_state = self._sampler_state()
        if self._offline_data is not None:
            self._attach_offline_data(self._offline_data, set_statistics=self.normalize_observations)

    @property
    def phase(self) -> str:
        """``"offline"`` while ``num_timesteps < offline_steps``, then ``"online"``."""
        return "offline" if self.num_timesteps < self.offline_steps else "online"

    def set_env(self, env: GymEnv, force_reset: bool = True) -> None:
        """SB3's ``set_env``; a ``VecNormalize`` env is refused (see :func:`check_not_vec_normalized`)."""
        check_not_vec_normalized(env)
        super().set_env(env, force_reset)

    # --- the gradient step ---
    def _gradient_step(self, data) -> dict[str, th.Tensor]:
        """One update on a batch (losses, backward, optimizer step, target update); returns the scalars to log.

        Pure tensor work, so that ``torch_compile=True`` can compile it whole."""
        raise NotImplementedError

    def _backward(self, loss: th.Tensor) -> None:
        """``loss.backward()``; with replicas side by side, the batch mean times their count: the sum of each
        replica's own loss, so that each gets the gradient its one-seed run would."""
        (loss if self.replicas == 1 else loss * self.replicas).backward()

    def train(self, gradient_steps: int, batch_size: int = 256) -> None:
        if self.replay_buffer.size() == 0:  # online only, rows held until their episode ends: nothing to learn from yet
            return
        self.policy.set_training_mode(True)
        self._set_learning_rates()
        for _ in range(gradient_steps):
            self._update(self.replay_buffer.sample(batch_size))
        self._n_updates += gradient_steps
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")

    def _set_learning_rates(self) -> None:
        """Every optimizer follows ``learning_rate``'s schedule (algorithms with their own schedules override this)."""
        lr = self.lr_schedule(self._current_progress_remaining)
        for optimizer in self._optimizers():
            for group in optimizer.param_groups:
                self._set_lr(group, lr)
        self.logger.record("train/learning_rate", lr)

    def _update(self, data) -> None:
        if self._step_fn is None:
            self._step_fn = self._compiled(self._gradient_step)
        self._accumulate_logs(**self._step_fn(data))

    def _compiled(self, step: Any) -> Any:
        """``step`` (a bound method), compiled when ``torch_compile`` asks (its optimizers' rates made tensors first)."""
        if not self.torch_compile:
            return step
        for optimizer in self._optimizers():
            for group in optimizer.param_groups:
                if not isinstance(group["lr"], th.Tensor):
                    group["lr"] = th.tensor(float(group["lr"]), device=self.device)
        mode = self.torch_compile if isinstance(self.torch_compile, str) else None
        return th.compile(_own_code(step), mode=mode)

    def _step_on(self, terms: dict[str, th.Tensor], optimizer: th.optim.Optimizer, max_grad_norm: float | None = None):
        """One optimizer step on the sum of ``terms``' ``loss/<name>`` entries (gradients clipped to
        ``max_grad_norm`` when given); returns the scalars to log: ``train/<name>_loss`` and the other entries."""
        loss = sum(v for k, v in terms.items() if k.startswith("loss/"))
        optimizer.zero_grad(set_to_none=True)
        self._backward(loss)
        if max_grad_norm is not None:
            params = [p for group in optimizer.param_groups for p in group["params"]]
            if self.replicas == 1:
                th.nn.utils.clip_grad_norm_(params, max_grad_norm)
            else:  # each replica's own norm (SeedBatch's driver knows the ensemble parameters' layout)
                clip_grad_norm_per_replica(params, max_grad_norm, self.replicas, self._replica_members)
        optimizer.step()
        return {("train/" + k[5:] + "_loss" if k.startswith("loss/") else k): v.detach() for k, v in terms.items()}

    def _step_with_frozen(self, loss_fn: Any, optimizer: th.optim.Optimizer, frozen: th.nn.Module) -> th.Tensor:
        """One step of ``optimizer`` on ``loss_fn()``, computed with ``frozen``'s weights out of the graph (an actor's
        loss through a critic: its backward then costs the input gradients only). Returns the loss, detached."""
        frozen.requires_grad_(False)
        try:
            loss = loss_fn()
            optimizer.zero_grad(set_to_none=True)
            self._backward(loss)
            optimizer.step()
        finally:
            frozen.requires_grad_(True)
        return loss.detach()

    def _copy_target_every(self, updates_before: int, every: int, target: th.nn.Module, online: th.nn.Module) -> None:
        """A hard copy of ``online`` into ``target`` when the updates since ``updates_before`` crossed a multiple of
        ``every`` (target networks counted in gradient steps)."""
        if self._n_updates // every > updates_before // every:
            target.load_state_dict(online.state_dict())

    def _optimizers(self) -> list[th.optim.Optimizer]:
        return [self.policy.optimizer]

    @staticmethod
    def _set_lr(group: dict[str, Any], value: float) -> None:
        """Set a parameter group's learning rate in place (a tensor under ``torch_compile``, so no recompilation)."""
        if isinstance(group["lr"], th.Tensor):
            group["lr"].fill_(value)
        else:
            group["lr"] = value

    # --- the schedule ---
    def _init_callback(self, callback: MaybeCallback, progress_bar: bool = False) -> BaseCallback:
        if isinstance(callback, list):
            callback = CallbackList(callback)
        if not isinstance(callback, BaseCallback):
            callback = ConvertCallback(callback)
        if progress_bar:
            callback = CallbackList([callback, ScheduleProgressBarCallback()])
        callback.init_callback(self)
        return callback

    def _setup_learn(
        self,
        total_timesteps: int,
        callback: MaybeCallback = None,
        reset_num_timesteps: bool = True,
        tb_log_name: str = "run",
        progress_bar: bool = False,
    ) -> tuple[int, BaseCallback]:
        if self.env is not None:
            if reset_num_timesteps or self._last_obs is None:  # SB3 resets the env: unfinished episodes end here
                assert isinstance(self.replay_buffer, OfflineReplayBuffer)
                self.replay_buffer.end_unfinished_episodes()
            return super()._setup_learn(total_timesteps, callback, reset_num_timesteps, tb_log_name, progress_bar)
        # No env: the same bookkeeping as SB3's, without the env reset.
        self.start_time = time.time_ns()
        if self.ep_info_buffer is None or reset_num_timesteps:
            self.ep_info_buffer = deque(maxlen=self._stats_window_size)
            self.ep_success_buffer = deque(maxlen=self._stats_window_size)
        if reset_num_timesteps:
            self.num_timesteps = 0
            self._episode_num = 0
        else:
            total_timesteps += self.num_timesteps
        self._total_timesteps = total_timesteps
        self._num_timesteps_at_start = self.num_timesteps
        if not self._custom_logger:
            self._logger = configure_logger(self.verbose, self.tensorboard_log, tb_log_name, reset_num_timesteps)
        return total_timesteps, self._init_callback(callback, progress_bar)

    def learn(
        self: SelfOfflineAlgorithm,
        total_timesteps: int | None = None,
        callback: MaybeCallback = None,
        log_interval: int = 4,
        tb_log_name: str | None = None,
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfOfflineAlgorithm:
        """Offline gradient steps until ``num_timesteps == offline_steps``, then env steps up to ``total_timesteps``.

        :param total_timesteps: offline gradient steps plus online env steps; ``None`` runs the configured schedule
            (``offline_steps + online_steps``, or what is left of it when ``reset_num_timesteps=False``).
        """
        schedule_end = self.offline_steps + self.online_steps
        # With reset_num_timesteps (SB3's default), the count restarts where the offline phase stands: a model loaded
        # after (part of) its offline phase goes on from there and never trains on the dataset's steps twice.
        start = min(self.offline_steps_done, self.offline_steps) if reset_num_timesteps else self.num_timesteps
        if total_timesteps is None:
            total_timesteps = max(0, schedule_end - start)
        if start + total_timesteps > self.offline_steps and self.env is None:
            raise ValueError(
                f"learn({total_timesteps}) goes {start + total_timesteps - self.offline_steps} steps past the "
                f"{self.offline_steps} offline steps, and online steps need an env: pass env= (or lower total_timesteps)."
            )
        if min(start + total_timesteps, self.offline_steps) > start:
            self._ensure_offline_data()
            assert isinstance(self.replay_buffer, OfflineReplayBuffer)
            if self.replay_buffer.n_offline == 0:
                raise DatasetError(
                    f"{type(self).__name__} has {self.offline_steps - start} offline steps to run "
                    "but no dataset: pass dataset=."
                )
        elif self._trained_on_data():
            self._ensure_offline_data()
        total_timesteps, callback = self._setup_learn(
            total_timesteps, callback, reset_num_timesteps, tb_log_name or type(self).__name__, progress_bar
        )
        if reset_num_timesteps and start:
            self.num_timesteps = self._num_timesteps_at_start = start
            total_timesteps = self._total_timesteps = start + total_timesteps
        callback.on_training_start(locals(), globals())
        if self._run_offline(min(total_timesteps, self.offline_steps), callback) and self.num_timesteps < total_timesteps:
            self._run_online(total_timesteps, callback, log_interval)
        callback.on_training_end()
        return self

    def _run_offline(self, until: int, callback: BaseCallback) -> bool:
        """Gradient steps on the dataset, one callback step each; False if a callback stopped training."""
        if self.num_timesteps >= until:
            return True
        if self.verbose >= 1:
            print(f"Offline phase: {until - self.num_timesteps} gradient steps on {self.dataset or 'the dataset'}")
        phase = self._running_phase = "offline"
        while self.num_timesteps < until:
            self.train(gradient_steps=1, batch_size=self.batch_size)
            self.num_timesteps += 1
            self.offline_steps_done = max(self.offline_steps_done, self.num_timesteps)
            self._update_current_progress_remaining(self.num_timesteps, self._total_timesteps)
            callback.update_locals({"phase": phase, "gradient_steps": 1})
            if not callback.on_step():
                return False
            if self.num_timesteps % self.offline_log_interval == 0 or self.num_timesteps == until:
                self.dump_logs()
        return True

    def _run_online(self, total_timesteps: int, callback: BaseCallback, log_interval: int) -> None:
        """SB3's off-policy loop: collect with the current policy into the buffer's online part, then train."""
        if self.verbose >= 1:
            print(f"Online phase from step {self.num_timesteps} to {total_timesteps}")
        assert self.env is not None
        if self._running_phase == "offline":
            self.logger.record("train/switch_to_online_at", self.num_timesteps)
        self._running_phase = "online"
        callback.update_locals({"phase": "online"})  # SB3's loop adds its own locals to these, never this key
        while self.num_timesteps < total_timesteps:
            rollout = self.collect_rollouts(
                self.env,
                train_freq=self.train_freq,
                action_noise=self.action_noise,
                callback=callback,
                learning_starts=self.learning_starts,
                replay_buffer=self.replay_buffer,
                log_interval=log_interval,
            )
            if not rollout.continue_training:
                break
            if self.num_timesteps > 0 and self.num_timesteps > self.learning_starts:
                gradient_steps = self.gradient_steps if self.gradient_steps >= 0 else rollout.episode_timesteps
                if gradient_steps > 0:
                    self.train(batch_size=self.batch_size, gradient_steps=gradient_steps)
