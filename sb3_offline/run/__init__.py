"""The one path by which a run is trained and evaluated: ``sb3-offline train``, the experiments runner's cells and
``sb3-offline evaluate`` all go through it, so that they build their hyperparameters, seed their evaluation envs,
evaluate (periodically, and always once at the end) and sum up a result the same way.

- :func:`hyperparams_for`: the packaged (or a given) yml's entry for an algorithm on a dataset / env, with the user's
  overrides on top and integer-valued floats made ints.
- :func:`make_env` / :func:`dataset_env`: the env a run steps or evaluates in (``--env``, or the dataset's own).
- :func:`evaluation_callback` and :func:`train_and_evaluate`: SB3's ``EvalCallback`` at multiples of
  ``num_timesteps`` in both phases (:class:`~sb3_offline.common.callbacks.OnTimesteps`), the training, and a final
  evaluation at its end whatever ``eval_freq``; Ctrl-C stops the training and keeps what it made.
- :func:`summarize`: the result of a run (``result.json``) from its last evaluation.
"""

from __future__ import annotations

import contextlib
import signal
import sys
import threading
from collections.abc import Iterator
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.callbacks import BaseCallback, EvalCallback
from stable_baselines3.common.monitor import Monitor

from sb3_offline import hyperparams
from sb3_offline.common.callbacks import OnTimesteps
from sb3_offline.datasets.checks import DatasetError
from sb3_offline.datasets.fingerprint import FINGERPRINT_KEY, summary
from sb3_offline.datasets.ids import DatasetRef, recover_env, resolve
from sb3_offline.datasets.loading import normalized_score
from sb3_offline.registry import EVAL_RULES, EVAL_SEED, EVAL_SEED_OFFSET, algo_class, int_steps


def hyperparams_for(
    algo: str,
    dataset: str | None,
    env_id: str | None,
    overrides: dict[str, Any] | None = None,
    conf_file: str | None = None,
    name: str | None = None,
) -> tuple[str, dict[str, Any], dict[str, Any]]:
    """The yml entry of ``algo`` (its class from :func:`~sb3_offline.registry.algo_class`; ``name`` the yml file's
    name when another, e.g. an offline-to-online ``sac`` is ``sacn``) for ``dataset`` / ``env_id``: ``(key, params,
    special)`` as :func:`~sb3_offline.hyperparams.load_hyperparams` gives them, step counts as ints."""
    cls = algo_class(name or algo)
    key, params, special = hyperparams.load_hyperparams(cls, name or algo, dataset, env_id, conf_file, dict(overrides or {}))
    return key, int_steps(params), int_steps(special)


def make_env(
    env_id: str | None,
    dataset: str | DatasetRef | None,
    eval_env: bool,
    env_kwargs: dict[str, Any] | None = None,
    wrapper: Any = None,
    monitor_kwargs: dict[str, Any] | None = None,
):
    """``gym.make(env_id, **env_kwargs)`` when an env id is given, else the dataset's own env as Minari recorded it
    (its env kwargs and step limit; ``eval_env_spec`` for evaluation, ``env_spec`` for online steps; ``env_kwargs``
    on top), in a ``Monitor``, then ``wrapper`` (SB3's ``make_vec_env`` order, as RL Zoo's)."""
    if env_id is not None:
        env = gym.make(env_id, **(env_kwargs or {}))
    else:
        assert dataset is not None
        env = recover_env(dataset, eval_env=eval_env, **(env_kwargs or {}))
    env = Monitor(env, **(monitor_kwargs or {}))
    return wrapper(env) if wrapper is not None else env


def dataset_env(dataset: str | DatasetRef, eval_env: bool = False) -> tuple[str, dict[str, Any]]:
    """The env id of a dataset and the env kwargs that make ``gym.make(id, **kwargs)`` the env Minari recorded
    (``env_spec``, or ``eval_env_spec`` with ``eval_env=True``: its own kwargs, and its step limit where that differs
    from the registered one); builds a recipe on first use."""
    try:
        env = recover_env(dataset, eval_env=eval_env)
    except ValueError as e:  # Minari: no env spec recorded
        raise DatasetError(f"dataset {getattr(dataset, 'id', dataset)!r} records no env ({e}): give --env") from e
    spec = env.spec
    env.close()
    if spec is None:
        raise DatasetError(f"dataset {getattr(dataset, 'id', dataset)!r} records no env: give --env")
    kwargs = dict(spec.kwargs)
    registered = gym.spec(spec.id) if spec.id in gym.registry else None
    if spec.max_episode_steps is not None and (registered is None or registered.max_episode_steps != spec.max_episode_steps):
        kwargs["max_episode_steps"] = spec.max_episode_steps
    return spec.id, kwargs


def seed_eval_env(eval_env: Any, seed: int) -> None:
    """Seed an evaluation env (a gym env or a VecEnv) with ``EVAL_SEED_OFFSET + seed``: evaluation episodes are
    reproducible for a run's seed, and apart from its training env's (the ``"continued"`` rule's start; under
    ``"fixed-starts"`` every evaluation episode is reset with its own seed anyway)."""
    if hasattr(eval_env, "num_envs"):
        eval_env.seed(EVAL_SEED_OFFSET + seed)
    else:
        eval_env.reset(seed=EVAL_SEED_OFFSET + seed)
        eval_env.action_space.seed(EVAL_SEED_OFFSET + seed)


class FixedStarts(gym.Wrapper):
    """Evaluation episodes from a fixed list of reset seeds: after :meth:`restart`, the ``k``-th reset uses seed
    ``first_seed + k % episodes`` (a seed passed to ``reset`` is ignored). Restarted before every evaluation, each
    evaluation's episodes start from the same states, whatever was evaluated before."""

    def __init__(self, env: gym.Env, episodes: int, first_seed: int = EVAL_SEED):
        super().__init__(env)
        self.first_seed, self.episodes, self._next = first_seed, max(1, int(episodes)), 0

    @property
    def seeds(self) -> list[int]:
        return [self.first_seed + k for k in range(self.episodes)]

    def restart(self) -> None:
        self._next = 0

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        seed, self._next = self.first_seed + self._next % self.episodes, self._next + 1
        return self.env.reset(seed=seed, options=options)


class VecFixedStarts:
    """The fixed starts of a VecEnv (``sb3-offline train``'s ``n_envs`` / ``frame_stack``), whose workers reset
    themselves: before every evaluation, sub-env ``i`` is reseeded with ``first_seed + i``, so each evaluation's
    episodes are the same (a single env's, :class:`FixedStarts`, are so episode by episode)."""

    def __init__(self, venv: Any, first_seed: int = EVAL_SEED):
        self.venv, self.first_seed = venv, first_seed

    @property
    def seeds(self) -> list[int]:
        return [self.first_seed + k for k in range(self.venv.num_envs)]

    def restart(self) -> None:
        self.venv.seed(self.first_seed)


class FixedStartsEvalCallback(EvalCallback):
    """SB3's ``EvalCallback`` whose every evaluation restarts its fixed starts first."""

    def __init__(self, eval_env: Any, starts: FixedStarts | VecFixedStarts, **kwargs: Any):
        super().__init__(eval_env, **kwargs)
        self.starts = starts

    def _on_step(self) -> bool:
        if self.eval_freq > 0 and self.n_calls % self.eval_freq == 0:
            self.starts.restart()
        return super()._on_step()


def check_rule(rule: str) -> str:
    if rule not in EVAL_RULES:
        raise ValueError(f"unknown evaluation rule {rule!r}: one of {', '.join(EVAL_RULES)}")
    return rule


def evaluation_callback(
    eval_env: Any,
    episodes: int,
    log_path: str | None,
    best_model_save_path: str | None = None,
    callback_after_eval: BaseCallback | None = None,
    rule: str = "fixed-starts",
):
    """SB3's ``EvalCallback`` as every run uses it: deterministic, ``episodes`` episodes, called at each evaluation
    point by :func:`train_and_evaluate` (so its own ``eval_freq`` is 1), writing ``evaluations.npz`` to ``log_path``;
    ``callback_after_eval`` runs after each evaluation (SB3's).

    ``rule`` (:data:`~sb3_offline.registry.EVAL_RULES`): ``"fixed-starts"`` resets the evaluation's episodes with the
    seeds ``EVAL_SEED, EVAL_SEED + 1, ...`` at every evaluation (:class:`FixedStarts`); ``"continued"`` (the
    experiments started before that rule) lets each evaluation continue the env's stream, seeded once by
    :func:`seed_eval_env`."""
    kwargs = dict(n_eval_episodes=episodes, eval_freq=1, log_path=log_path, best_model_save_path=best_model_save_path,
                  deterministic=True, verbose=0, warn=False, callback_after_eval=callback_after_eval)  # fmt: skip
    if check_rule(rule) == "fixed-starts":
        if hasattr(eval_env, "num_envs"):  # a VecEnv
            return FixedStartsEvalCallback(eval_env, VecFixedStarts(eval_env), **kwargs)
        env = FixedStarts(eval_env, episodes)
        return FixedStartsEvalCallback(env, env, **kwargs)
    return EvalCallback(eval_env, **kwargs)


@contextlib.contextmanager
def finishing(what: str = "saving the model and its result") -> Iterator[None]:
    """Hold Ctrl-C back while a run finishes (its final evaluation, the model's save, ``result.json``): a Ctrl-C
    then prints one line and is otherwise ignored, so the files are written whole and the process ends as the first
    Ctrl-C asked (a kill still stops it: every file is written beside its target and moved in). Only the main
    thread can hold signals; elsewhere the block runs as it is."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    told = []

    def hold(signum: int, frame: Any) -> None:
        if not told:
            told.append(signum)
            print(f"sb3-offline: {what}: Ctrl-C is held until that is done", file=sys.stderr, flush=True)

    previous = signal.signal(signal.SIGINT, hold)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def train_and_evaluate(
    model: Any,
    total_timesteps: int | None,
    evaluation: EvalCallback,
    eval_freq: int,
    callbacks: list[BaseCallback] | tuple = (),
    progress_bar: bool = False,
    reset_num_timesteps: bool = True,
    stop_on_interrupt: bool = False,
) -> bool:
    """Train ``model`` for ``total_timesteps`` (``None``: its configured schedule) with ``evaluation`` every
    ``eval_freq`` timesteps (none if ``eval_freq`` <= 0) and ``callbacks``, then evaluate once more at the end unless
    the last evaluation was at that step.

    ``stop_on_interrupt``: Ctrl-C (KeyboardInterrupt) stops the training instead of the program, and the final
    evaluation still comes, with Ctrl-C held (:func:`finishing`). Returns whether the training was interrupted."""
    every = [OnTimesteps(eval_freq, evaluation)] if eval_freq > 0 else []
    interrupted = False
    try:
        model.learn(total_timesteps, callback=[*every, *callbacks], progress_bar=progress_bar,
                    reset_num_timesteps=reset_num_timesteps)  # fmt: skip
    except BaseException as error:  # noqa: BLE001 - re-raised unless it is a Ctrl-C (see _from_interrupt)
        if not (stop_on_interrupt and _from_interrupt(error)):
            raise
        interrupted = True
    with finishing("evaluating the model a last time") if stop_on_interrupt else contextlib.nullcontext():
        final_evaluation(model, evaluation)
    return interrupted


def _from_interrupt(error: BaseException) -> bool:
    """A Ctrl-C, or an error raised while one was being handled: a KeyboardInterrupt inside ``torch.save`` (an
    evaluation saving the best model) surfaces as the zip writer's RuntimeError, with the interrupt as its context."""
    seen = set()
    while error is not None and id(error) not in seen:
        if isinstance(error, KeyboardInterrupt):
            return True
        seen.add(id(error))
        error = error.__cause__ or error.__context__
    return False


def final_evaluation(model: Any, evaluation: EvalCallback) -> None:
    """Evaluate ``model`` now through ``evaluation`` unless its last evaluation was at ``model.num_timesteps``."""
    if getattr(evaluation, "model", None) is None:  # no training ran (nothing left of the schedule): set up as learn() would
        evaluation.init_callback(model)
    if not evaluation.evaluations_timesteps or evaluation.evaluations_timesteps[-1] != model.num_timesteps:
        evaluation.on_step()


def write_evaluations(evaluation: EvalCallback, path: str) -> None:
    """``evaluation``'s evaluations so far as SB3's ``evaluations.npz`` (``timesteps``, ``results``, ``ep_lengths``,
    and ``successes`` where there are some), whatever its own ``log_path``."""
    extra = {"successes": evaluation.evaluations_successes} if evaluation.evaluations_successes else {}
    np.savez(path, timesteps=evaluation.evaluations_timesteps, results=evaluation.evaluations_results,
             ep_lengths=evaluation.evaluations_length, **extra)  # fmt: skip


def dataset_summary(data: Any) -> dict[str, Any] | None:
    """The data a result was measured on (an ``OfflineData``, a dataset id, or ``None`` for an online-only run): the
    dataset's id, fingerprint hash and size, and where its behaviour came from."""
    if data is None:
        return None
    if isinstance(data, (str, DatasetRef)):
        data = resolve(data)
        if data.fingerprint is None and data.on_disk:  # (a resumed cell's model read its rows itself)
            data.load(build=False)  # the bytes read, as a fresh run records them, whatever its writer recorded
        dataset_id, metadata = data.id, data.metadata
    else:
        dataset_id, metadata = data.dataset_id, data.metadata
    # the bytes trained on, as they were read; else (an id, data built in code) what the dataset's writer recorded
    recorded = getattr(data, "fingerprint", None) or metadata.get(FINGERPRINT_KEY)
    return {
        "dataset": dataset_id,
        **(summary(recorded) if recorded else {"sha256": None}),
        "behaviour": metadata.get("sb3_offline_behaviour"),
    }


def normalized(data: Any, mean_return: float) -> float | None:
    """The D4RL-style normalized score of ``mean_return`` on ``data`` (an id or an ``OfflineData``), or ``None``
    where there is no dataset or it has no reference scores."""
    if data is None:
        return None
    try:
        if isinstance(data, (str, DatasetRef)):
            return float(resolve(data).normalized_score(mean_return))
        return float(normalized_score(data, mean_return))
    except (ValueError, FileNotFoundError):
        return None


def summarize(model: Any, evaluation: EvalCallback, data: Any = None) -> dict[str, Any]:
    """A run's result from its last evaluation: ``timesteps``, ``mean_return`` / ``std_return`` over the episodes,
    ``episode_lengths``, ``normalized_score`` (``None`` without reference scores), ``dataset_fingerprint`` and the
    ``evaluation`` rule (with its seeds under ``"fixed-starts"``)."""
    returns = np.asarray(evaluation.evaluations_results[-1], dtype=float)
    mean = float(np.mean(returns))
    starts = getattr(evaluation, "starts", None)
    rule = {"rule": "fixed-starts", "seeds": starts.seeds} if starts is not None else {"rule": "continued"}
    return {
        "timesteps": int(model.num_timesteps),
        "mean_return": mean,
        "std_return": float(np.std(returns)),
        "episode_lengths": [int(n) for n in evaluation.evaluations_length[-1]],
        "normalized_score": normalized(data, mean),
        "dataset_fingerprint": dataset_summary(data),
        "evaluation": rule,
    }
