"""Callbacks SB3 lacks for a run with an offline phase."""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable
from typing import TextIO

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback, EvalCallback, EventCallback, ProgressBarCallback

# The environment variable that sets the seconds between two status lines (StatusLineCallback; 0: none).
STATUS_INTERVAL_ENV = "SB3_OFFLINE_STATUS_INTERVAL"
DEFAULT_STATUS_INTERVAL = 30.0


class ScheduleProgressBarCallback(ProgressBarCallback):
    """SB3's progress bar, advanced by ``num_timesteps`` itself rather than by the number of envs.

    In the offline phase one ``on_step`` is one gradient step (and there may be no env at all); online it is
    one step of every env, as in SB3. The bar also shows the current phase.
    """

    def _on_training_start(self) -> None:
        super()._on_training_start()
        self._last = self.model.num_timesteps

    def _on_step(self) -> bool:
        now = self.model.num_timesteps
        if now != self._last:
            self.pbar.update(now - self._last)
            self._last = now
            # the phase of the step just taken (``phase`` is already the next one's after the last offline step)
            phase = getattr(self.model, "_running_phase", None)
            if phase is not None and getattr(self, "_shown_phase", None) != phase:
                self.pbar.set_description(phase)
                self._shown_phase = phase
        return True


class OnTimesteps(EventCallback):
    """Runs ``callback`` each time ``num_timesteps`` reaches a multiple of ``every``: one x-axis for both phases.

    SB3's ``EvalCallback(eval_freq=N)`` and ``CheckpointCallback(save_freq=N)`` count calls, and a call is one
    offline gradient step but ``n_envs`` online timesteps, so no single ``N`` fits both phases with several envs
    (RL Zoo divides by ``n_envs``, which makes the offline phase evaluate ``n_envs`` times too often). Give the inner
    callback a frequency of 1: ``OnTimesteps(5000, EvalCallback(eval_env, eval_freq=1))``. A model loaded part way
    goes on to the next multiple after its own ``num_timesteps``.
    """

    def __init__(self, every: int, callback: BaseCallback):
        super().__init__(callback)
        self.every = every
        self._next = every

    def _upcoming(self) -> int:
        return (self.num_timesteps // self.every + 1) * self.every

    def _on_training_start(self) -> None:
        super()._on_training_start()
        self._next = self._upcoming()

    def _on_step(self) -> bool:
        if self.num_timesteps < self._next:
            return True
        self._next = self._upcoming()
        return self._on_event()


def status_interval(given: float | None = None) -> float:
    """The seconds between two status lines: ``given``, else :data:`STATUS_INTERVAL_ENV`'s value, else
    :data:`DEFAULT_STATUS_INTERVAL`. A value that is not a number of seconds >= 0 is a ValueError naming it."""
    source, value = ("--status-interval", given) if given is not None else (
        STATUS_INTERVAL_ENV, os.environ.get(STATUS_INTERVAL_ENV))  # fmt: skip
    if value is None:
        return DEFAULT_STATUS_INTERVAL
    try:
        seconds = float(value)
    except ValueError:
        seconds = float("nan")
    if not np.isfinite(seconds) or seconds < 0:
        raise ValueError(f"{source} {value!r}: give the seconds between two status lines (0: none)")
    return seconds


def _duration(seconds: float) -> str:
    seconds = int(round(seconds))
    if seconds < 60:
        return f"{seconds} s"
    if seconds < 3600:
        return f"{seconds // 60} min {seconds % 60:02d} s"
    return f"{seconds // 3600} h {seconds % 3600 // 60:02d} min"


class StatusLineCallback(BaseCallback):
    """One line every ``interval`` seconds, for a run whose output goes to a log file (no progress bar there):

        step 12,000 / 40,000 (30 %, offline), 410 steps/s, last evaluation -152.3 at step 10,000, about 1 min 08 s left

    The rate is that since the line before (the offline phase's gradient steps and the online phase's env steps run
    at their own rates), and the time left is the steps left at that rate. ``evaluation``: the run's EvalCallback,
    whose last mean return the line names. ``file``: where the lines go (stdout, flushed: ``nohup`` and CI show them
    as they come); ``clock``: seconds, for tests."""

    def __init__(self, interval: float = DEFAULT_STATUS_INTERVAL, evaluation: EvalCallback | None = None,
                 file: TextIO | None = None, clock: Callable[[], float] = time.monotonic):  # fmt: skip
        super().__init__()
        self.interval = interval
        self.evaluation = evaluation
        self.file = file
        self.clock = clock

    def _on_training_start(self) -> None:
        self._last_time, self._last_steps = self.clock(), self.num_timesteps

    def _on_step(self) -> bool:
        now = self.clock()
        if self.interval > 0 and now - self._last_time >= self.interval:
            print(self.line(now), file=self.file or sys.stdout, flush=True)
            self._last_time, self._last_steps = now, self.num_timesteps
        return True

    def line(self, now: float) -> str:
        """The status at ``now`` (the clock's seconds)."""
        steps, total = self.num_timesteps, getattr(self.model, "_total_timesteps", 0)
        rate = (steps - self._last_steps) / max(now - self._last_time, 1e-9)
        phase = getattr(self.model, "_running_phase", None)
        text = f"step {steps:,} / {total:,} ({100 * steps / total:.0f} %{f', {phase}' if phase else ''})" if total else (
            f"step {steps:,}")  # fmt: skip
        text += f", {rate:,.0f} steps/s"
        evaluation = self.evaluation
        if evaluation is not None and getattr(evaluation, "evaluations_timesteps", None):
            text += f", last evaluation {evaluation.last_mean_reward:.1f} at step {evaluation.evaluations_timesteps[-1]:,}"
        if total and rate > 0 and steps < total:
            text += f", about {_duration((total - steps) / rate)} left"
        return text
