"""Callbacks SB3 lacks for a run with an offline phase."""

from __future__ import annotations

from stable_baselines3.common.callbacks import BaseCallback, EventCallback, ProgressBarCallback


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
