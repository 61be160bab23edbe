"""Minari datasets in: one bulk read per field and episode, straight into preallocated float32 arrays."""

from __future__ import annotations

import json
import os
import shutil
import warnings
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import minari
import numpy as np
from gymnasium import spaces
from minari import MinariDataset

from sb3_offline.common.files import pid_alive, writer_pid


class DatasetError(ValueError):
    """A dataset that cannot be trained on: the message names the problem and the fix."""


class DatasetNotFoundError(DatasetError, FileNotFoundError):
    """A dataset id that is neither on disk nor one of this project's recipes."""


FIELDS = ("observations", "actions", "rewards", "next_observations", "terminations", "truncations")


def packed_width(observation_space: spaces.Box, action_space: spaces.Box) -> int:
    """Columns of the packed transition layout: obs, next_obs, action, reward, terminated, truncated, MC return."""
    return 2 * observation_space.shape[0] + action_space.shape[0] + 4


def split_packed(packed, observation_space: spaces.Box, action_space: spaces.Box) -> dict:
    """Named column views of a packed transition array (numpy or torch): one row gather fetches every field."""
    d, a = observation_space.shape[0], action_space.shape[0]
    return {
        "observations": packed[:, :d],
        "next_observations": packed[:, d : 2 * d],
        "actions": packed[:, 2 * d : 2 * d + a],
        "rewards": packed[:, 2 * d + a],
        "terminations": packed[:, 2 * d + a + 1],
        "truncations": packed[:, 2 * d + a + 2],
        "mc_returns": packed[:, 2 * d + a + 3],
    }


@dataclass
class OfflineData:
    """A dataset as flat transition arrays, in the order of its episodes.

    ``observations[i]`` and ``next_observations[i]`` are rows ``t`` and ``t + 1`` of one episode's
    observations; actions are scaled to [-1, 1] with the dataset's action space (as SB3 stores them);
    ``terminations`` and ``truncations`` are kept apart (a truncation bootstraps, a termination does not).
    ``episode_ends[k]`` is one past the last transition of episode ``k``. All fields are column views of
    one packed float32 array (see :func:`packed_width`), so the replay buffer samples a batch with one gather;
    ``mc_returns`` is filled by the replay buffer, which knows the discount.
    """

    packed: np.ndarray
    episode_ends: np.ndarray
    observation_space: spaces.Box
    action_space: spaces.Box
    dataset_id: str | None = None
    metadata: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self):
        for name, view in split_packed(self.packed, self.observation_space, self.action_space).items():
            setattr(self, name, view)

    def __len__(self) -> int:
        return len(self.packed)

    @property
    def n_episodes(self) -> int:
        return len(self.episode_ends)

    @property
    def ref_min_score(self) -> float | None:
        return self.metadata.get("ref_min_score")

    @property
    def ref_max_score(self) -> float | None:
        return self.metadata.get("ref_max_score")

    def episode_returns(self) -> np.ndarray:
        """Undiscounted return of every episode."""
        sums = np.add.reduceat(self.rewards.astype(np.float64), np.r_[0, self.episode_ends[:-1]])
        return sums

    def observation_stats(self, eps: float = 1e-3) -> tuple[np.ndarray, np.ndarray]:
        """Mean and standard deviation (plus ``eps``) of the observations, as IQL's normalization uses them."""
        mean = self.observations.mean(axis=0, dtype=np.float64)
        std = self.observations.std(axis=0, dtype=np.float64) + eps
        return mean.astype(np.float32), std.astype(np.float32)


def scale_actions(actions: np.ndarray, action_space: spaces.Box) -> np.ndarray:
    """Map actions from the action space's bounds to [-1, 1], clipped, in place when float32."""
    low = action_space.low.astype(np.float32)
    high = action_space.high.astype(np.float32)
    actions -= low
    actions *= 2.0 / (high - low)
    actions -= 1.0
    np.clip(actions, -1.0, 1.0, out=actions)
    return actions


# Out-of-bounds actions in a dataset: clipped with a warning up to this fraction of the transitions, refused above it
# (and refused whatever their number when one lies farther outside than the width of the box: not a rounding slip).
MAX_OUT_OF_BOUNDS_FRACTION = 0.01


def check_action_bounds(actions: np.ndarray, action_space: spaces.Box, where: str) -> int:
    """Count the actions outside the action space (beyond a 1e-5 relative tolerance); warn or refuse.

    :return: the number of transitions whose action is out of bounds (they are clipped when scaled).
    :raises DatasetError: more than :data:`MAX_OUT_OF_BOUNDS_FRACTION` of them, or one farther outside than the
        box's width.
    """
    low = action_space.low.astype(np.float64)
    high = action_space.high.astype(np.float64)
    width = np.where(high > low, high - low, 1.0)  # a zero-width dimension: compared in absolute terms
    count, largest, worst_ratio = 0, 0.0, 0.0
    for i in range(0, len(actions), 65536):
        block = actions[i : i + 65536].astype(np.float64)
        over = np.maximum(block - high, low - block)
        out = over > 1e-5 * width
        count += int(out.any(axis=1).sum())
        if out.any():
            largest = max(largest, float(over[out].max()))
            worst_ratio = max(worst_ratio, float((over / width).max()))
    if count == 0:
        return 0
    fraction = count / len(actions)
    message = (
        f"{where}: {count} of {len(actions)} transitions ({fraction:.2%}) have actions outside the action space "
        f"[{np.round(low, 4).tolist()}, {np.round(high, 4).tolist()}], by up to {largest:.4g}"
    )
    if fraction > MAX_OUT_OF_BOUNDS_FRACTION or worst_ratio > 1.0:
        raise DatasetError(
            f"{message}. Refused: more than {MAX_OUT_OF_BOUNDS_FRACTION:.0%} of the transitions, or an action farther "
            "outside than the width of the box, is not rounding. Clean the actions (or fix the dataset's action space)."
        )
    warnings.warn(f"{message}; they are clipped to the bounds.", stacklevel=3)
    return count


def check_spaces(observation_space: spaces.Space, action_space: spaces.Space, where: str) -> None:
    """Refuse the spaces this project does not support yet, with the reason."""
    if isinstance(observation_space, (spaces.Dict, spaces.Tuple)):
        raise DatasetError(
            f"{where} has {type(observation_space).__name__} observations: only Box observations are supported yet. "
            "Flatten them (gymnasium.wrappers.FlattenObservation) before collecting the dataset."
        )
    if not isinstance(observation_space, spaces.Box):
        raise DatasetError(f"{where} has {observation_space} observations: only Box observations are supported yet.")
    if len(observation_space.shape) != 1:
        raise DatasetError(
            f"{where} has observations of shape {observation_space.shape}: only flat (1-D) Box observations are "
            "supported yet. Flatten them (gymnasium.wrappers.FlattenObservation) before collecting the dataset."
        )
    if not isinstance(action_space, spaces.Box):
        raise DatasetError(
            f"{where} has {type(action_space).__name__} actions ({action_space}): only continuous Box actions "
            "are supported yet."
        )
    if not (np.all(np.isfinite(action_space.low)) and np.all(np.isfinite(action_space.high))):
        raise DatasetError(f"{where} has an unbounded action space {action_space}: actions cannot be scaled to [-1, 1].")


def list_local_ids() -> list[str]:
    return sorted(minari.list_local_datasets().keys())


def datasets_root() -> str:
    return os.environ.get("MINARI_DATASETS_PATH", os.path.join(os.path.expanduser("~"), ".minari", "datasets"))


def dataset_folder(dataset_id: str) -> str:
    return os.path.join(datasets_root(), dataset_id)


def _metadata_problem(dataset_id: str) -> str | None:
    """Why the dataset's ``metadata.json`` cannot be read, or ``None`` when it reads as a JSON object."""
    path = os.path.join(dataset_folder(dataset_id), "data", "metadata.json")
    try:
        with open(path) as f:
            content = json.load(f)
    except FileNotFoundError:
        return f"{path} is missing"
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        return f"{path} is not valid JSON ({e})"
    if not isinstance(content, dict):
        return f"{path} does not hold a JSON object"
    return None


def _holds_files(folder: str) -> bool:
    return any(files for _, _, files in os.walk(folder))


def dataset_state(dataset_id: str) -> str:
    """``"absent"`` (no folder, or one without any file), ``"ok"`` (its metadata reads) or ``"broken"``."""
    recover_interrupted_writes()
    folder = dataset_folder(dataset_id)
    if not os.path.isdir(folder) or not _holds_files(folder):
        return "absent"
    return "ok" if _metadata_problem(dataset_id) is None else "broken"


def dataset_exists(dataset_id: str) -> bool:
    """Whether ``dataset_id`` is on disk and its metadata reads, without reading every local dataset's metadata."""
    return dataset_state(dataset_id) == "ok"


def _fix_hint(dataset_id: str) -> str:
    from sb3_offline.datasets.recipes import is_recipe_id

    if is_recipe_id(dataset_id):
        return (
            f"rebuild it with make_dataset({dataset_id!r}, overwrite=True) or "
            f"`sb3-offline collect --recipe --dataset-id {dataset_id} --overwrite`"
        )
    if dataset_id.split("/")[0] in ("mujoco", "D4RL", "minigrid", "atari"):
        return f"download it again where a network is available: `minari download {dataset_id} --force`"
    return "collect it again with overwrite=True (or `sb3-offline collect ... --overwrite`), or delete the folder"


def corrupt_dataset_error(dataset_id: str, problem: str) -> DatasetError:
    """The error of a dataset whose files are damaged: the id, the file and what to do."""
    return DatasetError(
        f"Dataset {dataset_id!r} at {dataset_folder(dataset_id)} cannot be read: {problem}. To fix it, "
        f"{_fix_hint(dataset_id)}."
    )


def check_not_broken(dataset_id: str, overwrite: bool, state: str | None = None) -> None:
    """Refuse to write over a folder that holds data but does not load, unless ``overwrite``."""
    if not overwrite and (state or dataset_state(dataset_id)) == "broken":
        raise DatasetError(
            f"Dataset folder {dataset_folder(dataset_id)} holds files but does not load "
            f"({_metadata_problem(dataset_id)}): it is kept as it is. Pass overwrite=True to replace it, or move it away."
        )


def recover_interrupted_writes() -> list[str]:
    """Clean the temporary folders of dataset writers that died (see ``write_dataset``).

    A writer killed between moving the old dataset aside and moving the new one in left the old one in its temporary
    folder: it is moved back when its place is still empty. Returns the ids restored.
    """
    root = datasets_root()
    restored = []
    try:
        entries = os.listdir(root)
    except (FileNotFoundError, NotADirectoryError):
        return restored
    for entry in entries:
        pid = writer_pid(entry)
        if not entry.startswith(".tmp-") or pid is None or pid_alive(pid):
            continue
        tmp = os.path.join(root, entry)
        replaced = os.path.join(tmp, "replaced")
        try:
            with open(os.path.join(tmp, "target.json")) as f:
                target = json.load(f)["dataset_id"]
            if os.path.isdir(replaced) and not os.path.exists(dataset_folder(target)):
                os.replace(replaced, dataset_folder(target))
                restored.append(target)
        except (OSError, ValueError, KeyError, TypeError) as e:
            if os.path.isdir(replaced):
                warnings.warn(f"{tmp} holds a dataset a killed writer moved aside; it could not be put back ({e}).")
                continue
        shutil.rmtree(tmp, ignore_errors=True)
    return restored


def open_dataset(dataset: str | MinariDataset, build: bool = True) -> MinariDataset:
    """A :class:`MinariDataset` from an id (built first if it is one of this project's recipes) or as given.

    Never downloads: a remote id that is not on disk is an error that says how to get it.
    """
    if isinstance(dataset, MinariDataset):
        return dataset
    if not isinstance(dataset, str):
        raise TypeError(f"dataset must be a Minari dataset id or a MinariDataset, not {type(dataset).__name__}")
    state = dataset_state(dataset)
    if state == "broken":
        raise corrupt_dataset_error(dataset, _metadata_problem(dataset) or "its metadata does not read")
    if state == "absent":
        from sb3_offline.datasets.recipes import is_recipe_id, make_dataset

        if build and is_recipe_id(dataset):
            return make_dataset(dataset)
        from sb3_offline.datasets.recipes import recipe_ids

        local = list_local_ids()

        raise DatasetNotFoundError(
            f"Dataset {dataset!r} is not on disk under {datasets_root()}.\n"
            f"Local datasets: {', '.join(local) if local else '(none)'}.\n"
            f"Datasets this project builds on first use: {', '.join(recipe_ids())}.\n"
            "Make your own with `sb3_offline.datasets.collect_dataset(...)` or `sb3-offline collect`, "
            "or fetch a published one where a network is available with `minari download <id>`."
        )
    try:
        return minari.load_dataset(dataset, download=False)
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as e:  # Minari's errors on damaged files
        raise corrupt_dataset_error(dataset, f"{type(e).__name__}: {e}") from e


def _episode_reader(dataset: MinariDataset):
    """Yield each episode's raw fields as numpy arrays, reading hdf5 directly when the storage is hdf5."""
    storage = dataset.storage
    indices = dataset.episode_indices
    file_path = getattr(storage, "_file_path", None)
    if file_path is not None and str(file_path).endswith(".hdf5"):
        import h5py

        with h5py.File(file_path, "r") as f:
            for idx in indices:
                group = f[f"episode_{idx}"]
                yield {key: group[key][()] for key in ("observations", "actions", "rewards", "terminations", "truncations")}
    else:
        yield from storage.get_episodes(indices)


def _read_episodes(dataset: MinariDataset):
    """:func:`_episode_reader`, with a damaged data file reported as a :class:`DatasetError` naming it."""
    try:
        yield from _episode_reader(dataset)
    except (OSError, KeyError, ValueError, RuntimeError) as e:
        file_path = getattr(dataset.storage, "_file_path", None) or dataset_folder(dataset.id)
        raise corrupt_dataset_error(dataset.id, f"its data file {file_path} is damaged ({type(e).__name__}: {e})") from e


def load_offline_data(dataset: str | MinariDataset, build: bool = True) -> OfflineData:
    """Read a Minari dataset into :class:`OfflineData` (float32 transition arrays), validating it.

    :param dataset: a dataset id (this project's recipes are built on first use) or a ``MinariDataset``.
    :param build: build a missing recipe dataset instead of raising.
    :raises DatasetError: unsupported spaces, an empty dataset, NaN or inf values (field and count).
    """
    ds = open_dataset(dataset, build=build)
    where = f"Dataset {ds.id!r}"
    check_spaces(ds.observation_space, ds.action_space, where)
    n = int(ds.total_steps)
    if n == 0 or ds.total_episodes == 0:
        raise DatasetError(f"{where} is empty (0 transitions): there is nothing to train on.")
    packed = np.empty((n, packed_width(ds.observation_space, ds.action_space)), dtype=np.float32)
    arrays = split_packed(packed, ds.observation_space, ds.action_space)
    ends = np.empty(ds.total_episodes, dtype=np.int64)
    pos = 0
    for k, ep in enumerate(_read_episodes(ds)):
        obs = ep["observations"]
        t = len(ep["rewards"])
        if len(obs) != t + 1:
            raise DatasetError(f"{where}: episode {k} has {len(obs)} observations for {t} steps (expected {t + 1}).")
        end = pos + t
        if end > n:
            raise DatasetError(f"{where}: episodes hold more steps than the metadata's total_steps={n}.")
        arrays["observations"][pos:end] = obs[:-1]
        arrays["next_observations"][pos:end] = obs[1:]
        arrays["actions"][pos:end] = ep["actions"]
        arrays["rewards"][pos:end] = ep["rewards"]
        arrays["terminations"][pos:end] = ep["terminations"]
        arrays["truncations"][pos:end] = ep["truncations"]
        ends[k] = end
        pos = end
    if pos != n:
        raise DatasetError(f"{where}: episodes hold {pos} steps but the metadata says total_steps={n}.")
    # Checked in blocks (a mask of the whole array would cost a byte per value); counted per field only on failure.
    if not all(np.isfinite(packed[i : i + 65536, :-1]).all() for i in range(0, n, 65536)):
        for name in FIELDS:
            bad = int(arrays[name].size - np.count_nonzero(np.isfinite(arrays[name])))
            if bad:
                raise DatasetError(f"{where}: field {name!r} holds {bad} NaN or inf values; clean the dataset first.")
    check_action_bounds(arrays["actions"], ds.action_space, where)
    scale_actions(arrays["actions"], ds.action_space)
    metadata = dict(ds.storage.metadata)
    arrays["mc_returns"][:] = np.nan
    return OfflineData(
        packed=packed,
        episode_ends=ends,
        observation_space=ds.observation_space,
        action_space=ds.action_space,
        dataset_id=ds.id,
        metadata=metadata,
    )


def recover_env(dataset: str | MinariDataset | OfflineData, eval_env: bool = True, **kwargs) -> gym.Env:
    """The (evaluation) environment stored with a dataset."""
    if isinstance(dataset, OfflineData):
        dataset = dataset.dataset_id
    return open_dataset(dataset).recover_environment(eval_env=eval_env, **kwargs)


def normalized_score(dataset: str | MinariDataset | OfflineData, returns) -> np.ndarray | float:
    """D4RL's normalized score, ``100 * (R - ref_min) / (ref_max - ref_min)``, from the dataset's reference scores.

    (``minari.get_normalized_score`` returns the 0-1 fraction; this is the 0-100 scale papers report.)
    """
    if isinstance(dataset, OfflineData):
        metadata = dataset.metadata
        name = dataset.dataset_id
    else:
        ds = open_dataset(dataset, build=False)
        metadata = ds.storage.metadata
        name = ds.id
    lo, hi = metadata.get("ref_min_score"), metadata.get("ref_max_score")
    if lo is None or hi is None:
        raise DatasetError(f"Dataset {name!r} has no reference scores (ref_min_score/ref_max_score) to normalize with.")
    if hi == lo:
        raise DatasetError(f"Dataset {name!r} has equal reference scores ({lo}): normalized scores would divide by zero.")
    score = 100.0 * (np.asarray(returns, dtype=np.float64) - lo) / (hi - lo)
    return float(score) if score.ndim == 0 else score
