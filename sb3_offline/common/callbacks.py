"""Callbacks SB3 lacks for a run with an offline phase."""

from __future__ import annotations

from stable_baselines3.common.callbacks import ProgressBarCallback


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
            phase = getattr(self.model, "phase", None)
            if phase is not None and getattr(self, "_shown_phase", None) != phase:
                self.pbar.set_description(phase)
                self._shown_phase = phase
        return True
