"""The offline estimators as an SB3 callback, beside (or instead of) ``EvalCallback``."""

from __future__ import annotations

import os
from collections.abc import Sequence

import numpy as np
import torch as th
from stable_baselines3.common.callbacks import BaseCallback

from sb3_offline.datasets.loading import OfflineData
from sb3_offline.ope.estimators import ESTIMATORS, ModelFunctions, estimate, model_functions

TRAINING_ROWS = 2048  # training transitions the training TD error is measured on (evenly spaced, fixed)


def training_rows(model, n: int = TRAINING_ROWS) -> OfflineData | None:
    """``n`` evenly spaced rows of the offline part of the model's replay buffer (rewards as stored), as one-step
    episodes: a fixed sample of the training data, taken without touching the buffer's generators."""
    buffer = getattr(model, "replay_buffer", None)
    offline = getattr(buffer, "offline", None)
    if offline is None or len(offline) == 0:
        return None
    index = np.unique(np.linspace(0, len(offline) - 1, min(n, len(offline))).astype(np.int64))
    packed = offline[th.as_tensor(index, device=offline.device)].cpu().numpy()
    return OfflineData(packed, np.arange(1, len(index) + 1), model.observation_space, model.action_space)


class OfflineEvaluationCallback(BaseCallback):
    """Each time ``num_timesteps`` reaches a multiple of ``eval_freq`` (offline gradient steps and online env steps
    alike, as :class:`~sb3_offline.common.callbacks.OnTimesteps` counts them: a loaded model goes on at the next
    multiple, and ``offline_evaluations.npz`` already at ``log_path`` is continued, not replaced), the offline
    estimators of :mod:`sb3_offline.ope.estimators` on ``data`` (default: the model's held-out
    ``validation_data``), logged to SB3's logger as ``offline_eval/<name>`` and, with ``log_path``, saved to
    ``<log_path>/offline_evaluations.npz`` (``timesteps`` and one array per estimate), as ``EvalCallback`` saves
    ``evaluations.npz``.

    Kumar et al.'s (2021) diagnostics come with them: ``offline_eval/dataset_q_peak`` and ``dataset_q_peak_step``
    (the highest ``dataset_q`` so far and when: keep the checkpoint near the peak, before the fall that marks
    overfitting), and ``offline_eval/training_td_error``, the TD error on a fixed sample of the training rows (a
    high one that stays high is underfitting; far below the validation TD error, overfitting). Nothing here draws
    from the training's random generators, so a run with the callback trains the same as one without.

    :param soft_opc_threshold: the return from which an episode counts as a success (default: the 75th percentile of
        the data's episode returns).
    """

    def __init__(
        self,
        eval_freq: int = 10_000,
        data: OfflineData | None = None,
        estimators: Sequence[str] = ESTIMATORS,
        soft_opc_threshold: float | None = None,
        log_path: str | None = None,
        verbose: int = 0,
    ):
        super().__init__(verbose)
        if eval_freq < 1:
            raise ValueError(f"eval_freq must be >= 1, not {eval_freq}")
        unknown = sorted(set(estimators) - set(ESTIMATORS))
        if unknown:
            raise ValueError(f"unknown estimators {unknown}; the estimators are {list(ESTIMATORS)}")
        self.eval_freq, self.data, self.estimators = eval_freq, data, tuple(estimators)
        self.soft_opc_threshold, self.log_path = soft_opc_threshold, log_path
        self.timesteps: list[int] = []
        self.history: dict[str, list[float]] = {}
        self.peak: tuple[float, int] | None = None
        self._next = eval_freq
        self._fns: ModelFunctions | None = None
        self._training: OfflineData | None = None

    def _init_callback(self) -> None:
        if self.data is None:
            self.data = getattr(self.model, "validation_data", None)
            if self.data is None:
                raise ValueError(
                    f"OfflineEvaluationCallback needs held-out episodes: build the {type(self.model).__name__} with "
                    "validation_fraction= (or validation_episodes=), or pass data= (an OfflineData)"
                )
        if self.log_path is not None:
            os.makedirs(self.log_path, exist_ok=True)
            path = os.path.join(self.log_path, "offline_evaluations.npz")
            if os.path.isfile(path) and not self.timesteps:  # a resumed run: its evaluations so far come first
                with np.load(path) as saved:
                    self.timesteps = [int(t) for t in saved["timesteps"]]
                    self.history = {k: [float(v) for v in saved[k]] for k in saved.files if k != "timesteps"}
                if "dataset_q" in self.history and self.history["dataset_q"]:
                    best = int(np.argmax(self.history["dataset_q"]))
                    self.peak = (self.history["dataset_q"][best], self.timesteps[best])

    def _on_training_start(self) -> None:
        self._next = (self.num_timesteps // self.eval_freq + 1) * self.eval_freq

    def _on_step(self) -> bool:
        if self.num_timesteps >= self._next:
            self._next = (self.num_timesteps // self.eval_freq + 1) * self.eval_freq
            self.evaluate()
        return True

    def evaluate(self) -> dict[str, float]:
        """Compute, log and store the estimates now; returns them."""
        self._fns = self._fns or model_functions(self.model)
        values = estimate(self.model, self.data, self.estimators, self.soft_opc_threshold)
        if self._training is None:
            self._training = training_rows(self.model)
        if self._training is not None:
            # The buffer's rewards are stored ones already: no transform again.
            stored = ModelFunctions(self._fns.q, self._fns.pi, self._fns.gamma, device=self._fns.device)
            values["training_td_error"] = estimate(stored, self._training, ("td_error",))["td_error"]
        if "dataset_q" in values and (self.peak is None or values["dataset_q"] > self.peak[0]):
            self.peak = (values["dataset_q"], self.num_timesteps)
        if self.peak is not None:
            values["dataset_q_peak"], values["dataset_q_peak_step"] = self.peak[0], float(self.peak[1])
        self.timesteps.append(self.num_timesteps)
        for name, value in values.items():
            self.history.setdefault(name, []).append(value)
            self.logger.record(f"offline_eval/{name}", value)
        if self.verbose >= 1:
            shown = ", ".join(f"{k}={v:.4g}" for k, v in values.items())
            print(f"Offline evaluation num_timesteps={self.num_timesteps}: {shown}")
        if self.log_path is not None:
            arrays = {k: np.asarray(v, dtype=np.float64) for k, v in self.history.items()}
            np.savez(os.path.join(self.log_path, "offline_evaluations.npz"), timesteps=self.timesteps, **arrays)
        return values
