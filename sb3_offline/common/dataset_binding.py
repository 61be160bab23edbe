"""Binding a dataset to an offline algorithm: reading it (or taking it as given), checking it against the env, and
reading it again after ``load()`` when training needs it. :class:`DatasetBinding` is one of
:class:`~sb3_offline.common.offline_algorithm.OfflineAlgorithm`'s bases."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium import spaces

from sb3_offline.common.buffers import OfflineReplayBuffer
from sb3_offline.datasets.checks import DatasetError
from sb3_offline.datasets.ids import load_offline_data
from sb3_offline.datasets.loading import OfflineData
from sb3_offline.datasets.wrappers import observation_leaves


def _describe(space: spaces.Space) -> str:
    if isinstance(space, spaces.Box):
        return f"Box(shape={space.shape}, low={np.round(space.low, 3).tolist()}, high={np.round(space.high, 3).tolist()})"
    return repr(space)


def check_env_matches_dataset(
    env_obs: spaces.Space, env_act: spaces.Space, data: OfflineData, env_dict_space: spaces.Dict | None = None
) -> None:
    """The env must see the dataset's observations and take its actions with the same bounds.

    The spaces compared are the flat ones (a Dict env's and a Dict dataset's observations are flattened in the same
    order); when both were Dict spaces (``env_dict_space`` and ``data.source_observation_space``), their flattened
    entries must be the same keys with the same shapes too.
    """
    problems = []
    if env_obs.shape != data.observation_space.shape:
        problems.append(f"observations: env {_describe(env_obs)} vs dataset {_describe(data.observation_space)}")
    elif env_dict_space is not None and data.source_observation_space is not None:
        env_entries = [("/".join(path), box.shape) for path, box in observation_leaves(env_dict_space)]
        data_entries = [("/".join(path), box.shape) for path, box in observation_leaves(data.source_observation_space)]
        if env_entries != data_entries:
            problems.append(f"dict observations flattened: env {env_entries} vs dataset {data_entries}")
    if isinstance(env_act, spaces.Discrete) or isinstance(data.action_space, spaces.Discrete):
        same_bounds = env_act == data.action_space
    else:
        same_bounds = env_act.shape == data.action_space.shape and (
            np.allclose(env_act.low, data.action_space.low) and np.allclose(env_act.high, data.action_space.high)
        )
    if not same_bounds:
        problems.append(f"actions: env {_describe(env_act)} vs dataset {_describe(data.action_space)}")
    if problems:
        raise DatasetError(
            f"The env does not match dataset {data.dataset_id!r}:\n  " + "\n  ".join(problems) + "\n"
            "Pass the env the dataset was collected in (sb3_offline.datasets.recover_env(dataset) rebuilds it)."
        )


def reward_normalizer(data: OfflineData, episode_length: float = 1000.0) -> float:
    """CORL's ``normalize_reward`` factor: ``1000 / (max - min)`` of the dataset's episode returns (1000: the D4RL
    locomotion episode length, so an episode's return spans about 1000 units)."""
    returns = data.episode_returns()
    spread = float(returns.max() - returns.min()) if len(returns) else 0.0
    if not spread > 0:
        raise DatasetError(
            f"normalize_reward=True needs episodes of different returns; every episode of {data.dataset_id!r} "
            f"returns {returns[0] if len(returns) else 'nothing'}. Use reward_scale / reward_bias instead."
        )
    return episode_length / spread


VALIDATION_STREAM = 0x5B3D  # the spawn key of the validation split's generator (apart from the buffer's and torch's)


def choose_validation_episodes(
    n_episodes: int, fraction: float = 0.0, episodes: int | Sequence[int] | None = None, seed: int | None = None
) -> list[int]:
    """The indices of the episodes held out for validation, sorted: ``episodes`` itself when it is a list of
    indices; otherwise ``episodes`` (a count) or ``round(fraction * n_episodes)`` (at least one when
    ``fraction > 0``) episodes drawn without replacement by a generator seeded from ``seed`` (through NumPy's
    ``SeedSequence`` with a spawn key of its own, so it draws apart from the weights' and the batches' streams).
    At least one episode is left for training."""
    if episodes is not None and fraction > 0:
        raise ValueError("pass validation_fraction or validation_episodes, not both")
    if episodes is not None and not isinstance(episodes, (int, np.integer)):
        chosen = sorted(int(k) for k in episodes)
        if len(set(chosen)) != len(chosen) or (chosen and (chosen[0] < 0 or chosen[-1] >= n_episodes)):
            raise ValueError(
                f"validation_episodes must be distinct episode indices in [0, {n_episodes - 1}], got {list(episodes)}"
            )
        count = len(chosen)
    else:
        if not 0.0 <= fraction < 1.0:
            raise ValueError(f"validation_fraction must be in [0, 1), not {fraction}")
        count = int(episodes) if episodes is not None else (max(1, round(fraction * n_episodes)) if fraction else 0)
        if count < 0:
            raise ValueError(f"validation_episodes must be >= 0, not {count}")
        chosen = []
    if count >= n_episodes and count > 0:
        raise ValueError(f"holding out {count} of the dataset's {n_episodes} episodes for validation leaves none to train on")
    if not chosen and count:
        generator = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(VALIDATION_STREAM,)))
        chosen = sorted(int(k) for k in generator.choice(n_episodes, size=count, replace=False))
    return chosen


def split_validation(data: OfflineData, held_out: Sequence[int]) -> tuple[OfflineData, OfflineData | None]:
    """``data`` without the episodes ``held_out``, and those episodes (``None`` when there are none)."""
    if not len(held_out):
        return data, None
    keep = np.setdiff1d(np.arange(data.n_episodes), np.asarray(held_out, dtype=np.int64))
    return data.select_episodes(keep), data.select_episodes(held_out)


class DatasetBinding:
    """The dataset side of an offline algorithm: ``dataset``, ``dataset_reloadable``, ``dataset_transitions``, the
    offline part of its replay buffer, and the validation episodes held out of it (``validation_episode_ids``, saved
    with the model; ``validation_data``)."""

    def _bind_dataset(
        self,
        dataset: Any,
        env: Any,
        offline_steps: int,
        batch_size: int,
        validation_fraction: float = 0.0,
        validation_episodes: int | Sequence[int] | None = None,
        seed: int | None = None,
    ) -> None:
        """Read (or take) the dataset at construction; without an env, the spaces come from it. The validation
        episodes are chosen here, once, and never reach the replay buffer."""
        self.validation_fraction = validation_fraction
        self.validation_episodes = None if validation_episodes is None else (
            int(validation_episodes) if isinstance(validation_episodes, (int, np.integer))
            else [int(k) for k in validation_episodes]
        )  # fmt: skip
        self.validation_episode_ids: list[int] = []
        self._validation_data: OfflineData | None = None
        self._offline_data: OfflineData | None = None
        self.dataset: str | None = None
        # Whether a loaded model can read its dataset again from ``dataset`` (an id, read whole), or was given rows
        # that the id does not hold (an OfflineData filtered or built in code): those must be passed again.
        self.dataset_reloadable = True
        # Offline gradient steps done so far: a loaded model goes on from here and never reruns its offline phase.
        self.offline_steps_done = 0
        self.dataset_transitions: int | None = None
        if dataset is not None:
            self._offline_data = dataset if isinstance(dataset, OfflineData) else load_offline_data(dataset)
            self.dataset = self._offline_data.dataset_id
            self.dataset_reloadable = self._offline_data.from_id
            self.dataset_transitions = len(self._offline_data)
            self.validation_episode_ids = choose_validation_episodes(
                self._offline_data.n_episodes, validation_fraction, validation_episodes, seed
            )
            training = self._split(self._offline_data)[0]
            if offline_steps > 0 and batch_size > len(training):
                held_out = f" (after the {len(self.validation_episode_ids)} validation episodes)"
                raise ValueError(
                    f"batch_size={batch_size} is not allowed: the offline phase samples batches from dataset "
                    f"{self.dataset!r}, which holds {len(training)} transitions"
                    f"{held_out if self.validation_episode_ids else ''}; batch_size must be an int in "
                    f"[1, {len(training)}]."
                )
            if env is None:
                self.observation_space = self._offline_data.observation_space
                self.action_space = self._offline_data.action_space
                self.n_envs = 1
        elif validation_fraction or validation_episodes:
            raise ValueError("validation_fraction / validation_episodes hold out episodes of a dataset: pass dataset=")

    def _split(self, data: OfflineData) -> tuple[OfflineData, OfflineData | None]:
        return split_validation(data, getattr(self, "validation_episode_ids", []))

    @property
    def validation_data(self) -> OfflineData | None:
        """The held-out validation episodes (``None`` without a split); a loaded model reads its dataset again for
        them."""
        if getattr(self, "_validation_data", None) is None and getattr(self, "validation_episode_ids", []):
            self._ensure_offline_data(for_validation=True)
        return getattr(self, "_validation_data", None)

    def _attach_offline_data(self, data: OfflineData, set_statistics: bool) -> None:
        """The training part of ``data`` goes into the replay buffer (and gives the observation statistics); the
        validation part is kept apart."""
        assert isinstance(self.replay_buffer, OfflineReplayBuffer)
        training, self._validation_data = self._split(data)
        self.replay_buffer.set_offline_data(training)
        if set_statistics:
            self.policy.set_observation_statistics(*training.observation_stats())

    def _ensure_offline_data(self, for_validation: bool = False) -> None:
        """After ``load()`` the dataset is read again, lazily, the first time training (or the validation data)
        needs it."""
        assert isinstance(self.replay_buffer, OfflineReplayBuffer)
        if not self._trained_on_data():
            return
        if self.replay_buffer.n_offline > 0 and not (for_validation and self._validation_data is None):
            return
        if not getattr(self, "dataset_reloadable", True):
            raise self._not_reloadable_error()
        data = load_offline_data(self.dataset)
        expected = getattr(self, "dataset_transitions", None)
        if expected is not None and len(data) != expected:
            raise self._changed_dataset_error(expected, len(data))
        self._offline_data = data
        self._attach_offline_data(data, set_statistics=False)

    def _not_reloadable_error(self) -> DatasetError:
        return DatasetError(
            f"This {type(self).__name__} was trained on an OfflineData that is not dataset {self.dataset!r} as stored "
            "(its rows were filtered or built in code), so it cannot be read again from the id. Pass the same data "
            f"again: {type(self).__name__}.load(path, env, dataset=data), or model.set_dataset(data)."
        )

    def _changed_dataset_error(self, expected: int, found: int) -> DatasetError:
        return DatasetError(
            f"This {type(self).__name__} was trained on {expected} transitions of {self.dataset!r}, and the dataset "
            f"now holds {found}: it was filtered before training, or it changed on disk. Pass the data it was "
            f"trained on: {type(self).__name__}.load(path, env, dataset=data), or model.set_dataset(data)."
        )

    def _trained_on_data(self) -> bool:
        return self.dataset is not None or not getattr(self, "dataset_reloadable", True)

    def set_dataset(self, dataset: Any) -> None:
        """Give a loaded model its offline data (an id, a ``MinariDataset`` or an :class:`OfflineData`): the data it
        was trained on, passed again (needed when that was an OfflineData filtered or built in code). The model's
        observation statistics are kept as trained."""
        if isinstance(dataset, str) and dataset == self.dataset:  # its own id: read again, checked as after load()
            self._ensure_offline_data()
            return
        data = dataset if isinstance(dataset, OfflineData) else load_offline_data(dataset)
        if self._trained_on_data() and data.from_id and data.dataset_id == self.dataset:
            if not getattr(self, "dataset_reloadable", True):  # the id's whole rows, for a model trained on others
                raise self._not_reloadable_error()
            expected = getattr(self, "dataset_transitions", None)
            if expected is not None and len(data) != expected:
                raise self._changed_dataset_error(expected, len(data))
        dict_space = getattr(self, "source_observation_space", None)
        check_env_matches_dataset(self.observation_space, self.action_space, data, dict_space)
        if not (data.dataset_id == self.dataset and len(data) == getattr(self, "dataset_transitions", None)):
            # Other data than the model's own: its validation episodes are chosen again, by the same rule.
            self.validation_episode_ids = choose_validation_episodes(
                data.n_episodes, getattr(self, "validation_fraction", 0.0), getattr(self, "validation_episodes", None),
                self.seed,
            )  # fmt: skip
        self._offline_data = data
        self.dataset, self.dataset_reloadable, self.dataset_transitions = data.dataset_id, data.from_id, len(data)
        assert isinstance(self.replay_buffer, OfflineReplayBuffer)
        self._attach_offline_data(data, set_statistics=False)
