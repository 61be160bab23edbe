"""Hyperparameters checked before any work: each error names the key, the value and the allowed range."""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable
from typing import Any

import torch as th
from stable_baselines3.common.vec_env import VecEnv, VecNormalize, is_vecenv_wrapped


class TrainingDivergedError(FloatingPointError, ValueError):
    """A loss or a parameter became NaN or infinite during training; the message names it and the likely causes.

    Also a ``ValueError``, as SB3 raises for NaN values: RL Zoo's ``-optimize`` prunes a trial that raises one."""


def check_not_vec_normalized(env: Any) -> None:
    """Refuse an env wrapped in SB3's ``VecNormalize``: its running statistics would change the observations (and
    rewards) under a model whose offline rows are raw, so the model would train on one scale and act on another."""
    if isinstance(env, VecEnv) and is_vecenv_wrapped(env, VecNormalize):
        raise ValueError(f"The env is wrapped in VecNormalize. {VEC_NORMALIZE_FIX}")


VEC_NORMALIZE_FIX = (
    "VecNormalize's running statistics do not fit here: sb3-offline's replay buffer keeps raw rows (a dataset's and "
    "the online ones alike), so a model would train on one scale and act on another. sb3-offline normalizes observations in "
    "the policy instead, from a dataset's statistics (normalize_observations=True, the default with a dataset; an "
    "online-only run has none to take), and rewards with normalize_reward / reward_scale: remove the VecNormalize "
    "wrapper (with RL Zoo or sb3-offline train, remove `normalize` from the hyperparameters)."
)


def _is_int(value: Any) -> bool:
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)


def _is_number(value: Any) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool) and math.isfinite(float(value))


def _int_at_least(low: int) -> Callable[[Any], bool]:
    return lambda v: _is_int(v) and v >= low


def _number_in(low: float, high: float, low_open: bool, high_open: bool) -> Callable[[Any], bool]:
    def ok(v: Any) -> bool:
        if not _is_number(v):
            return False
        above = v > low if low_open else v >= low
        below = v < high if high_open else v <= high
        return above and below

    return ok


def _positive_or_schedule(v: Any) -> bool:
    return callable(v) or (_is_number(v) and v > 0)


def _ent_coef(v: Any) -> bool:
    if isinstance(v, str):
        if v == "auto":
            return True
        head, _, init = v.partition("_")
        try:
            return head == "auto" and "_" not in init and float(init) > 0
        except ValueError:
            return False
    return _is_number(v) and v > 0


def _optional(rule: Callable[[Any], bool]) -> Callable[[Any], bool]:
    return lambda v: v is None or rule(v)


def _train_freq(v: Any) -> bool:
    if isinstance(v, (tuple, list)):
        return len(v) == 2 and _is_int(v[0]) and v[0] >= 1 and v[1] in ("step", "episode")
    return _is_int(v) and v >= 1


def _not_nan(v: Any) -> bool:
    return isinstance(v, numbers.Real) and not isinstance(v, bool) and not math.isnan(float(v))


_INF = float("inf")
# name -> (check, allowed values as the error message says them)
RULES: dict[str, tuple[Callable[[Any], bool], str]] = {
    "batch_size": (_int_at_least(1), "a positive int"),
    "buffer_size": (_int_at_least(1), "a positive int"),
    "gamma": (_number_in(0, 1, True, False), "a number in (0, 1]"),
    "tau": (_number_in(0, 1, True, False), "a number in (0, 1]"),
    "beta": (_number_in(0, _INF, False, True), "a number >= 0"),
    "max_weight": (_number_in(0, _INF, True, True), "a number > 0"),
    "ent_coef": (_ent_coef, 'a number > 0, "auto", or "auto_<initial value > 0>" (e.g. "auto_0.1")'),
    "learning_rate": (_positive_or_schedule, "a number > 0 or a schedule (a callable of the remaining progress)"),
    "actor_learning_rate": (_optional(_positive_or_schedule), "None, a number > 0 or a schedule"),
    "online_actor_learning_rate": (_optional(_positive_or_schedule), "None, a number > 0 or a schedule"),
    "offline_log_interval": (_int_at_least(1), "an int >= 1"),
    "offline_steps": (_optional(_int_at_least(0)), "an int >= 0"),
    "online_steps": (_int_at_least(0), "an int >= 0"),
    "learning_starts": (_optional(_int_at_least(0)), "an int >= 0"),
    "n_timesteps": (_optional(_int_at_least(0)), "an int >= 0"),
    "gradient_steps": (lambda v: _is_int(v) and v >= -1, "an int >= 0, or -1 (as many as env steps)"),
    "train_freq": (_train_freq, 'an int >= 1 or a pair (n >= 1, "step" or "episode")'),
    "mixing_ratio": (_optional(_number_in(0, 1, False, False)), "None or a number in [0, 1]"),
    "reward_scale": (lambda v: _is_number(v) and v != 0, "a finite number other than 0"),
    "reward_bias": (_is_number, "a finite number"),
    "normalize_reward": (lambda v: isinstance(v, bool), "True or False"),
    "normalize_observations": (lambda v: isinstance(v, bool) or v == "auto", '"auto", True or False'),
    "cql_clip_diff_min": (_not_nan, "a number (-inf allowed)"),
    "cql_clip_diff_max": (_not_nan, "a number (inf allowed)"),
}


def _looks_numeric(value: Any) -> bool:
    if not isinstance(value, str):
        return False
    try:
        number = float(value)
    except ValueError:
        return False
    return math.isfinite(number)  # ("nan" and "inf" parse, and are no numbers to suggest)


def check_hyperparameters(**values: Any) -> None:
    """Check the values of the hyperparameters that :data:`RULES` knows; other keys are left to their owner.

    :raises ValueError: the first value out of its range, with the range (and a hint for numbers given as
        strings, as YAML 1.1 reads ``3e-4``).
    """
    for name, value in values.items():
        if name not in RULES:
            continue
        ok, allowed = RULES[name]
        if ok(value):
            continue
        message = f"{name}={value!r} is not allowed: {name} must be {allowed}."
        if _looks_numeric(value):
            message += (
                f" It is a string: YAML 1.1 reads numbers such as 3e-4 (no dot in the mantissa) as strings; "
                f"write {float(value)!r} (e.g. 3.0e-4 in YAML) or pass a number."
            )
        elif isinstance(value, bool):
            message += " (got a bool)"
        raise ValueError(message)


class TrainingMonitor:
    """An offline algorithm's training statistics, summed on the device and read once per log dump, and the
    divergence checks on them and on the parameters (:class:`TrainingDivergedError`). One of
    :class:`~sb3_offline.common.offline_algorithm.OfflineAlgorithm`'s bases."""

    def _accumulate_logs(self, **values: th.Tensor) -> None:
        """Running sums of scalar training statistics, on the device; read once per log dump."""
        # (one value per replica's row, with replicas side by side: their mean)
        stacked = th.stack([(v if v.dim() == 0 else v.mean()).detach().float() for v in values.values()])
        if self._log_sums is None or self._log_keys != list(values):
            self._flush_logs()
            self._log_keys = list(values)
            self._log_sums = th.zeros_like(stacked)
        self._log_sums += stacked
        self._log_count += 1

    def _flush_logs(self) -> None:
        if self._log_sums is not None and self._log_count:
            means = (self._log_sums / self._log_count).tolist()
            bad = [f"{key}={value}" for key, value in zip(self._log_keys, means) if not math.isfinite(value)]
            if bad:
                self._diverged(f"{', '.join(bad)} (mean over the window)")
            for key, value in zip(self._log_keys, means):
                self.logger.record(f"train/{key}", value)
            self._log_sums.zero_()
            self._log_count = 0

    def _diverged(self, what: str, when: str | None = None) -> None:
        last = self._n_updates  # the updates of the window being logged end here (SB3 counts them after train())
        phase = self._running_phase
        when = when or f"in gradient steps {last - self._log_count + 1}-{last} (timestep {self.num_timesteps}, {phase} phase)"
        lr = self.learning_rate if not callable(self.learning_rate) else "a schedule"
        causes = [f"a learning rate too high (learning_rate={lr})", f"a batch too small (batch_size={self.batch_size})"]
        if hasattr(self, "ent_coef"):
            causes.insert(1, f"the entropy coefficient (ent_coef={self.ent_coef!r})")
        raise TrainingDivergedError(
            f"{type(self).__name__} diverged: {what} {when}. Training was stopped before a broken model could be saved. "
            f"Likely causes: {'; '.join(causes)}; or rewards on a large scale. Lower the learning rate first."
        )

    def _check_finite_parameters(self, when: str) -> None:
        """One device sync: every parameter and tensor of the saved state is finite, or TrainingDivergedError."""
        tensors = {name: p for name, p in self.policy.named_parameters()}
        for name in self._get_torch_save_params()[1]:
            value = getattr(self, name, None)
            if isinstance(value, th.Tensor) and value.is_floating_point():
                tensors[name] = value
        if not tensors:
            return
        finite = th.stack([th.isfinite(t).all() for t in tensors.values()]).tolist()
        bad = [name for name, ok in zip(tensors, finite) if not ok]
        if bad:
            self._diverged(f"parameters {', '.join(bad[:5])}{' ...' if len(bad) > 5 else ''} hold NaN or inf", f"({when})")

    def dump_logs(self) -> None:
        self._flush_logs()
        self._check_finite_parameters(f"checked at timestep {self.num_timesteps}, {self._running_phase} phase")
        self.logger.record("train/phase", self._running_phase, exclude="tensorboard")
        self.logger.record("train/online", float(self._running_phase == "online"))
        super().dump_logs()
