"""Minari datasets in: one bulk read per field and episode, straight into preallocated float32 arrays."""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import socket
import warnings
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import Any

import minari
import numpy as np
from gymnasium import spaces
from minari import MinariDataset

from sb3_offline.datasets.fingerprint import FINGERPRINT_KEY, Fingerprinter
from sb3_offline.datasets.layout import PackedLayout, channels_first, is_image_observation
from sb3_offline.datasets.references import NAMESPACE, reference_scores
from sb3_offline.datasets.wrappers import (
    flat_observation_space,
    flatten_keys,
    leaf_columns,
    leaf_rows,
    observation_leaves,
    text_leaves,
)
from sb3_offline.files import pid_alive, writer_pid


class DatasetError(ValueError):
    """A dataset that cannot be trained on: the message names the problem and the fix."""


class DatasetNotFoundError(DatasetError, FileNotFoundError):
    """A dataset id that is neither on disk nor one of this project's recipes."""


FIELDS = ("observations", "actions", "rewards", "next_observations", "terminations", "truncations")


@dataclass
class OfflineData:
    """A dataset as flat transition arrays, in the order of its episodes.

    ``observations[i]`` and ``next_observations[i]`` are rows ``t`` and ``t + 1`` of one episode's
    observations; actions are scaled to [-1, 1] with the dataset's action space (as SB3 stores them);
    ``terminations`` and ``truncations`` are kept apart (a truncation bootstraps, a termination does not).
    ``episode_ends[k]`` is one past the last transition of episode ``k``. All fields are column views of
    one packed float32 array (see :class:`.layout.PackedLayout`), so the replay buffer samples a batch with one gather;
    ``mc_returns`` is filled by the replay buffer, which knows the discount.

    A dataset with ``Dict`` observations (goal-conditioned: PointMaze, AntMaze, Kitchen) is flattened when loaded
    (see :mod:`sb3_offline.datasets.wrappers`): ``observation_space`` is then the flat float32 Box,
    ``observation_keys`` the top-level keys its columns hold, in order (e.g. ``("observation", "desired_goal")``),
    and ``source_observation_space`` the dataset's own Dict space. Both are ``None`` for a Box dataset.

    A dataset of image observations (Atari's ``uint8`` frames) keeps them in ``frames`` ``[n_frames, C, H, W]``
    (channel-first, as SB3's ``CnnPolicy`` takes them; an ``[H, W, C]`` dataset is transposed once when loaded), each
    once: ``observations`` and ``next_observations`` then hold frame indices (:mod:`.layout`), ``observation_space``
    is the channel-first ``uint8`` space, and :meth:`observation_frames` gives the images of rows.
    """

    packed: np.ndarray
    episode_ends: np.ndarray
    observation_space: spaces.Box
    action_space: spaces.Box
    dataset_id: str | None = None
    metadata: dict[str, Any] = field(default_factory=dict)
    # True only for the rows of ``dataset_id`` as ``load_offline_data`` read them: a model trained on them can read
    # them again from the id after ``load()``. Data filtered or built in code keeps False and must be passed again.
    from_id: bool = False
    observation_keys: tuple[str, ...] | None = None
    source_observation_space: spaces.Dict | None = None
    frames: np.ndarray | None = None
    # The fingerprint (sb3_offline.datasets.fingerprint) of the episodes as read to make these rows: what a result
    # records it was trained on. None for data built or filtered in code.
    fingerprint: dict[str, Any] | None = None

    def __post_init__(self):
        for name, view in PackedLayout.of(self.observation_space, self.action_space).fields(self.packed).items():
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

    @property
    def episode_starts(self) -> np.ndarray:
        """Index of the first transition of every episode."""
        return np.r_[0, self.episode_ends[:-1]].astype(np.int64)

    def select_episodes(self, episodes: Sequence[int]) -> OfflineData:
        """The data of ``episodes`` (indices in ``0 .. n_episodes - 1``, kept in the order given), as a new
        :class:`OfflineData` of the same spaces and metadata. It is not the id's stored rows (``from_id=False``)."""
        index = np.asarray(episodes, dtype=np.int64).reshape(-1)
        if len(index) and (index.min() < 0 or index.max() >= self.n_episodes):
            raise IndexError(f"episode indices must be in [0, {self.n_episodes - 1}], got {index.tolist()}")
        starts, lengths = self.episode_starts[index], (self.episode_ends - self.episode_starts)[index]
        rows = np.concatenate([np.arange(s, s + n) for s, n in zip(starts, lengths)]) if len(index) else np.zeros(0, int)
        return OfflineData(
            np.ascontiguousarray(self.packed[rows]), np.cumsum(lengths).astype(self.episode_ends.dtype),
            self.observation_space, self.action_space, self.dataset_id, dict(self.metadata), False,
            self.observation_keys, self.source_observation_space, self.frames,
        )  # fmt: skip

    @property
    def is_image(self) -> bool:
        """Image observations, held as ``frames`` (the packed observation columns are frame indices)."""
        return self.frames is not None

    def observation_frames(self, index: np.ndarray, next_observations: bool = False) -> np.ndarray:
        """The images ``[len(index), C, H, W]`` (``uint8``) of the rows ``index``: their observations, or their next
        observations."""
        if self.frames is None:
            raise ValueError(f"Dataset {self.dataset_id!r} has flat observations, not image frames.")
        column = self.next_observations if next_observations else self.observations
        return self.frames[column[np.asarray(index)].reshape(-1).astype(np.int64)]

    def observation_stats(self, eps: float = 1e-3) -> tuple[np.ndarray, np.ndarray]:
        """Mean and standard deviation (plus ``eps``) of the observations, as IQL's normalization uses them."""
        if self.is_image:
            raise ValueError(
                f"Dataset {self.dataset_id!r} has image observations: SB3's CnnPolicy scales them by 1/255 itself, and "
                "there is no per-feature normalization of images (normalize_observations=False)."
            )
        mean = self.observations.mean(axis=0, dtype=np.float64)
        std = self.observations.std(axis=0, dtype=np.float64) + eps
        return mean.astype(np.float32), std.astype(np.float32)


def scale_actions(actions: np.ndarray, action_space: spaces.Space) -> np.ndarray:
    """Map actions from the action space's bounds to [-1, 1], clipped, in place when float32. A Discrete action is
    kept as its index from 0 (``start`` subtracted), as SB3's buffers store it."""
    if isinstance(action_space, spaces.Discrete):
        actions -= float(action_space.start)
        return actions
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


def _first_at(row: int, episode_ends: np.ndarray | None) -> str:
    """`` (the first at episode k, step t)`` of a transition row, or nothing without the episode ends."""
    if episode_ends is None:
        return ""
    k = int(np.searchsorted(episode_ends, row, side="right"))
    return f" (the first at episode {k}, step {row - (int(episode_ends[k - 1]) if k else 0)})"


def check_discrete_actions(actions: np.ndarray, action_space: spaces.Discrete, where: str,
                           episode_ends: np.ndarray | None = None, fix: str = "Clean the actions.") -> int:
    """Every action of a Discrete space is one of its ``n`` indices (``start`` .. ``start + n - 1``); refused
    otherwise, naming the first. Returns 0 (nothing is clipped)."""
    values = actions.reshape(len(actions), -1)[:, 0].astype(np.float64) - int(action_space.start)
    bad = (values != np.round(values)) | (values < 0) | (values >= action_space.n)
    if bad.any():
        first = int(np.argmax(bad))
        raise DatasetError(
            f"{where}: {int(bad.sum())} of {len(actions)} transitions have actions that are not indices of "
            f"{action_space}, e.g. {actions.reshape(len(actions), -1)[first, 0]!r}{_first_at(first, episode_ends)}. {fix}"
        )
    return 0


def check_action_bounds(
    actions: np.ndarray,
    action_space: spaces.Space,
    where: str,
    episode_ends: np.ndarray | None = None,
    fix: str = "Clean the actions (or fix the dataset's action space).",
) -> int:
    """Count the actions outside the action space (beyond a 1e-5 relative tolerance); warn or refuse.

    :param episode_ends: the transitions' episode ends (see :class:`OfflineData`): the message then names the
        episode and step of the first action out of bounds.
    :return: the number of transitions whose action is out of bounds (they are clipped when scaled).
    :raises DatasetError: more than :data:`MAX_OUT_OF_BOUNDS_FRACTION` of them, or one farther outside than the
        box's width.
    """
    if isinstance(action_space, spaces.Discrete):
        return check_discrete_actions(actions, action_space, where, episode_ends, fix)
    low = action_space.low.astype(np.float64)
    high = action_space.high.astype(np.float64)
    width = np.where(high > low, high - low, 1.0)  # a zero-width dimension: compared in absolute terms
    count, largest, worst_ratio, first = 0, 0.0, 0.0, None
    for i in range(0, len(actions), 65536):
        block = actions[i : i + 65536].astype(np.float64)
        over = np.maximum(block - high, low - block)
        out = over > 1e-5 * width
        rows = out.any(axis=1)
        count += int(rows.sum())
        if out.any():
            largest = max(largest, float(over[out].max()))
            worst_ratio = max(worst_ratio, float((over / width).max()))
            first = i + int(np.argmax(rows)) if first is None else first
    if count == 0:
        return 0
    fraction = count / len(actions)
    message = (
        f"{where}: {count} of {len(actions)} transitions ({fraction:.2%}) have actions outside the action space "
        f"[{np.round(low, 4).tolist()}, {np.round(high, 4).tolist()}], by up to {largest:.4g}{_first_at(first, episode_ends)}"
    )
    if fraction > MAX_OUT_OF_BOUNDS_FRACTION or worst_ratio > 1.0:
        raise DatasetError(
            f"{message}. Refused: more than {MAX_OUT_OF_BOUNDS_FRACTION:.0%} of the transitions, or an action farther "
            f"outside than the width of the box, is not rounding. {fix}"
        )
    warnings.warn(f"{message}; they are clipped to the bounds when loaded.", stacklevel=4)
    return count


def check_transitions(
    packed: np.ndarray,
    episode_ends: np.ndarray,
    observation_space: spaces.Box,
    action_space: spaces.Box,
    where: str,
    fix: str | None = None,
) -> int:
    """The rule a dataset's transitions must pass, applied when one is loaded (:func:`read_offline_data`) and
    before one is collected is written (:func:`check_episodes`): every value of :data:`FIELDS` finite, then the
    actions within the action space (:func:`check_action_bounds`: a few near misses are clipped, with a warning).

    :param packed: the transitions in the packed layout (see :func:`pack_episodes`), actions not yet scaled.
    :param observation_space: the flat observation Box.
    :param fix: what to do, at the end of an error (default: clean the dataset).
    :return: the number of transitions whose action is out of bounds (clipped when loaded).
    :raises DatasetError: naming the field, the count of bad values and the episode and step of the first.
    """
    layout = PackedLayout.of(observation_space, action_space)
    arrays = layout.fields(packed)
    stored = layout.slices["mc_returns"].start  # the columns before the MC returns, which the buffer fills later
    n = len(packed)
    # Checked in blocks (a mask of the whole array would cost a byte per value); counted per field only on failure.
    if not all(np.isfinite(packed[i : i + 65536, :stored]).all() for i in range(0, n, 65536)):
        for name in FIELDS:
            finite = np.isfinite(arrays[name])
            bad = int(finite.size - np.count_nonzero(finite))
            if bad:
                first = int(np.argmin(finite.reshape(n, -1).all(axis=1)))
                raise DatasetError(
                    f"{where}: field {name!r} holds {bad} NaN or inf values{_first_at(first, episode_ends)}; "
                    f"{fix or 'clean the dataset first.'}"
                )
    if fix is None:
        return check_action_bounds(arrays["actions"], action_space, where, episode_ends)
    return check_action_bounds(arrays["actions"], action_space, where, episode_ends, fix[:1].upper() + fix[1:])


def check_spaces(observation_space: spaces.Space, action_space: spaces.Space, where: str, discrete: bool = False) -> None:
    """Refuse the spaces this project does not support yet, with the reason; ``discrete``: Discrete actions are
    supported (datasets, and the discrete-action algorithms), otherwise refused with a pointer to those.

    ``Dict`` observations are accepted when every entry is a Box, a Discrete or a Text: they are flattened (see
    :mod:`sb3_offline.datasets.wrappers`: Box entries raveled, Discrete ones one-hot, Text ones left out) and the flat
    Box is checked like any other.
    """
    if isinstance(observation_space, spaces.Dict):
        try:
            leaves = observation_leaves(observation_space)
        except ValueError as e:
            raise DatasetError(f"{where} has Dict observations that cannot be flattened: {e}") from e
        if not leaves:
            raise DatasetError(f"{where} has Dict observations with no entry to train on ({observation_space}).")
        observation_space = flat_observation_space(observation_space)
    if isinstance(observation_space, spaces.Tuple):
        raise DatasetError(
            f"{where} has Tuple observations: only Box (and Dict, flattened) observations are supported yet. "
            "Flatten them (gymnasium.wrappers.FlattenObservation) before collecting the dataset."
        )
    if not isinstance(observation_space, spaces.Box):
        raise DatasetError(f"{where} has {observation_space} observations: only Box observations are supported yet.")
    if is_image_observation(observation_space):
        if not discrete:
            raise DatasetError(
                f"{where} has image observations {observation_space}: the discrete-action algorithms take them (their "
                "CnnPolicy, as SB3's DQN); this algorithm's networks take flat (1-D) observations."
            )
    elif len(observation_space.shape) != 1:
        raise DatasetError(
            f"{where} has observations of shape {observation_space.shape}: only flat (1-D) Box observations, Dict ones "
            "(flattened) and uint8 images (a Box of 3 dimensions, bounds 0 and 255: Atari's frames) are supported. "
            "Flatten other ones (gymnasium.wrappers.FlattenObservation) before collecting the dataset."
        )
    if isinstance(action_space, spaces.Discrete):
        if int(action_space.start) != 0:
            raise DatasetError(
                f"{where} has Discrete actions starting at {action_space.start} ({action_space}): only Discrete spaces "
                "from 0 are supported yet (SB3's DQN assumes them)."
            )
        if not discrete:
            raise DatasetError(
                f"{where} has Discrete actions ({action_space}): this algorithm takes continuous Box actions; for "
                "Discrete ones use DiscreteCQL (sb3_offline.discrete)."
            )
        return
    if not isinstance(action_space, spaces.Box):
        raise DatasetError(
            f"{where} has {type(action_space).__name__} actions ({action_space}): only Box and Discrete actions "
            "are supported yet."
        )
    if not (np.all(np.isfinite(action_space.low)) and np.all(np.isfinite(action_space.high))):
        raise DatasetError(f"{where} has an unbounded action space {action_space}: actions cannot be scaled to [-1, 1].")


def list_local_ids() -> list[str]:
    return sorted(minari.list_local_datasets().keys())


def local_datasets() -> dict[str, dict[str, Any]]:
    """The datasets on disk, by id: ``env`` (its env id, if recorded), ``transitions`` and ``episodes`` (from their
    metadata; no data read)."""
    out = {}
    for dataset_id, metadata in sorted(minari.list_local_datasets().items()):
        spec = metadata.get("env_spec")
        env = getattr(spec, "id", None)
        if env is None and isinstance(spec, str):
            with contextlib.suppress(ValueError, TypeError):
                env = json.loads(spec).get("id")
        out[dataset_id] = {"env": env, "transitions": metadata.get("total_steps"), "episodes": metadata.get("total_episodes")}
    return out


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
    if dataset_id.startswith(f"{NAMESPACE}/"):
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


# Exceptions of the HTTP stacks Minari's remotes use (requests, urllib3, httpx, huggingface_hub, google-cloud): a
# failure of one of them during a download means the server could not be reached (or answered with an error).
_NETWORK_ERROR_NAMES = frozenset(
    {
        "ConnectError", "ConnectTimeout", "ConnectionError", "HTTPError", "HTTPException", "HTTPStatusError",
        "MaxRetryError", "NetworkError", "NewConnectionError", "ProtocolError", "ProxyError", "ReadTimeout",
        "RemoteDisconnected", "RequestError", "RequestException", "RetryError", "SSLError", "Timeout",
        "TimeoutException", "TransportError", "URLError", "OfflineModeIsEnabled",
    }
)
_NETWORK_MODULES = frozenset({"requests", "urllib3", "httpx", "httpx2", "httpcore", "huggingface_hub", "google", "aiohttp"})


def is_network_error(error: BaseException) -> bool:
    """Whether an exception (or one it was raised from) is a failure to reach or hear from a server."""
    seen = set()
    while error is not None and id(error) not in seen:
        seen.add(id(error))
        if isinstance(error, (ConnectionError, TimeoutError, socket.gaierror, socket.herror)):
            return True
        if type(error).__module__.split(".")[0] in _NETWORK_MODULES:
            return True
        if any(cls.__name__ in _NETWORK_ERROR_NAMES for cls in type(error).__mro__):
            return True
        error = error.__cause__ or error.__context__
    return False


def download_dataset(dataset_id: str) -> MinariDataset:
    """Fetch ``dataset_id`` from Minari's server into ``MINARI_DATASETS_PATH`` (``minari.load_dataset(id,
    download=True)``) and open it.

    :raises DatasetError: the server could not be reached (what to do instead: copy the dataset folder into
        ``MINARI_DATASETS_PATH``, or run ``minari download <id>`` where a network is available), or Minari refused
        the id (not on the server, or no version compatible with the installed Minari).
    """
    try:
        return minari.load_dataset(dataset_id, download=True)
    except Exception as e:
        root = datasets_root()
        if is_network_error(e):
            raise DatasetError(
                f"Dataset {dataset_id!r} is not on disk under {root} and Minari's server could not be reached to "
                f"download it ({type(e).__name__}: {e}). To get it: on a machine with a network run "
                f"`minari download {dataset_id}`, then copy its folder (<datasets root>/{dataset_id}) into "
                f"MINARI_DATASETS_PATH here ({os.path.join(root, dataset_id)}); or point MINARI_DATASETS_PATH at a "
                "folder that already holds it."
            ) from e
        if isinstance(e, ValueError):  # Minari's refusals: unknown id, no compatible version
            raise DatasetNotFoundError(f"Dataset {dataset_id!r} could not be downloaded: {e}") from e
        raise


def open_stored(dataset: str | MinariDataset, download: bool = False, missing_hint: str = "") -> MinariDataset:
    """A :class:`MinariDataset` that is on disk (or, with ``download``, fetched from Minari's server), or as given.
    Builds nothing: ids are resolved, recipes included, by :func:`sb3_offline.datasets.ids.open_dataset`.

    :param missing_hint: a line added to the error for an id that is not on disk (the resolver names its recipes).
    """
    if isinstance(dataset, MinariDataset):
        return dataset
    if not isinstance(dataset, str):
        raise TypeError(f"dataset must be a Minari dataset id or a MinariDataset, not {type(dataset).__name__}")
    state = dataset_state(dataset)
    if state == "broken":
        raise corrupt_dataset_error(dataset, _metadata_problem(dataset) or "its metadata does not read")
    if state == "absent":
        if download:
            return download_dataset(dataset)
        local = list_local_ids()
        listed = ", ".join(local) if len(local) <= 5 else f"{len(local)} datasets"  # more: the hint names the nearest
        raise DatasetNotFoundError(
            f"Dataset {dataset!r} is not on disk under {datasets_root()}.\n"
            f"Local datasets: {listed or '(none)'}.\n"
            + (f"{missing_hint}\n" if missing_hint else "")
            + "Make your own with `sb3_offline.datasets.collect_dataset(...)` or `sb3-offline collect`, "
            "or fetch a published one where a network is available with `minari download <id>` "
            "(or load it with download=True)."
        )
    try:
        return minari.load_dataset(dataset, download=False)
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as e:  # Minari's errors on damaged files
        raise corrupt_dataset_error(dataset, f"{type(e).__name__}: {e}") from e


_EPISODE_FIELDS = ("observations", "actions", "rewards", "terminations", "truncations")


def _is_minari_hdf5_storage(storage) -> bool:
    try:
        from minari.dataset._storages.hdf5_storage import HDF5Storage
    except ImportError:  # h5py (or pillow) missing: Minari could not have opened an hdf5 dataset either
        return False
    return isinstance(storage, HDF5Storage) and getattr(storage, "FORMAT", None) == "hdf5"


def _hdf5_layout_problem(group, observation_space: spaces.Space, action_space: spaces.Space) -> str | None:
    """Why one ``episode_{idx}`` group does not have the layout the fast path reads, or ``None`` when it does:
    the five fields as datasets (a Dict space's observations as nested groups, ``observations/<key>``), one row
    per observation / step, of the spaces' shapes."""
    import h5py

    for name in _EPISODE_FIELDS:
        if name not in group:
            return f"no {name!r} field"
    if isinstance(observation_space, spaces.Dict):
        if not isinstance(group["observations"], h5py.Group):
            return "observations are not a group of the Dict space's keys"
        needed = [("observations/" + "/".join(path), leaf.shape) for path, leaf in observation_leaves(observation_space)]
    else:
        needed = [("observations", observation_space.shape)]
    needed += [("actions", action_space.shape), ("rewards", ()), ("terminations", ()), ("truncations", ())]
    for name, shape in needed:
        node = group.get(name)
        if not isinstance(node, h5py.Dataset):
            return f"{name} is missing or not a dataset"
        if tuple(node.shape[1:]) != tuple(shape):
            return f"{name} has rows of shape {tuple(node.shape[1:])}, not {tuple(shape)}"
    return None


def _fast_path_file(dataset: MinariDataset) -> str | None:
    """The hdf5 file the fast path may read, or ``None`` (then Minari's public API reads the episodes).

    The fast path reads Minari's HDF5 storage directly (through its private ``_file_path``); it is used only when
    the storage is Minari's ``HDF5Storage``, the file exists, every episode has its ``episode_{idx}`` group and the
    first one has the expected layout (:func:`_hdf5_layout_problem`). Anything else, a later Minari that stores its
    files differently included, goes through ``dataset.iterate_episodes()``.
    """
    storage = dataset.storage
    file_path = getattr(storage, "_file_path", None)
    if file_path is None or not _is_minari_hdf5_storage(storage) or not os.path.isfile(file_path):
        return None
    import h5py

    indices = dataset.episode_indices
    try:
        with h5py.File(file_path, "r") as f:
            names = set(f.keys())
            if any(f"episode_{idx}" not in names for idx in indices):
                return None
            if len(indices) and _hdf5_layout_problem(
                f[f"episode_{indices[0]}"], dataset.observation_space, dataset.action_space
            ):
                return None
    except (OSError, KeyError, ValueError):  # unreadable: the public API reads it (and reports the damage)
        return None
    return str(file_path)


def _hdf5_episodes(dataset: MinariDataset, file_path: str):
    """The fast path: each episode's fields read straight from the hdf5 file, one bulk read per field. A Dict
    space's observations come as a nested dict holding only the entries a flat row needs."""
    import h5py

    space = dataset.observation_space
    paths = None
    if isinstance(space, spaces.Dict):  # the entries a flat row holds, and the Text ones (checked, then left out)
        paths = [path for path, _ in observation_leaves(space)] + text_leaves(space)
    with h5py.File(file_path, "r") as f:
        for idx in dataset.episode_indices:
            group = f[f"episode_{idx}"]
            episode = {key: group[key][()] for key in _EPISODE_FIELDS if key != "observations"}
            if paths is None:
                episode["observations"] = group["observations"][()]
            else:
                observations: dict = {}
                for path in paths:
                    node = observations
                    for key in path[:-1]:
                        node = node.setdefault(key, {})
                    node[path[-1]] = group["observations/" + "/".join(path)][()]
                episode["observations"] = observations
            yield episode


def _public_episodes(dataset: MinariDataset):
    """The fallback: Minari's public API (``iterate_episodes()``, ``EpisodeData`` fields)."""
    for episode in dataset.iterate_episodes():
        yield {key: getattr(episode, key) for key in _EPISODE_FIELDS}


def _episode_reader(dataset: MinariDataset):
    """Yield each episode's raw fields as numpy arrays (observations as a nested dict for a Dict space): straight
    from the hdf5 file when :func:`_fast_path_file` allows it, else through Minari's public API."""
    file_path = _fast_path_file(dataset)
    if file_path is not None:
        yield from _hdf5_episodes(dataset, file_path)
    else:
        yield from _public_episodes(dataset)


def _read_episodes(dataset: MinariDataset):
    """:func:`_episode_reader`, with a damaged data file reported as a :class:`DatasetError` naming it."""
    try:
        yield from _episode_reader(dataset)
    except (OSError, KeyError, ValueError, RuntimeError, AssertionError) as e:  # Minari's decoder asserts its layout
        file_path = getattr(dataset.storage, "_file_path", None) or dataset_folder(dataset.id)
        raise corrupt_dataset_error(dataset.id, f"its data file {file_path} is damaged ({type(e).__name__}: {e})") from e


def _observation_columns(obs, columns: list[tuple[tuple[str, ...], slice]] | None, where: str, k: int,
                         leaves: dict[tuple[str, ...], spaces.Space] | None):  # fmt: skip
    """One episode's observations as ``(array or entry, columns)`` pairs: the whole array for a Box space, each
    Box or Discrete entry of a Dict space (nested dicts, as Minari stores them; see ``leaves``) as the float rows
    (``leaf_rows``) of the flat row's columns it fills."""
    if columns is None:
        return [(np.asarray(obs), slice(None))]
    pairs = []
    for path, cols in columns:
        node = obs
        for key in path:
            if not isinstance(node, dict) or key not in node:
                raise DatasetError(f"{where}: episode {k}'s observations have no {'/'.join(path)!r} entry.")
            node = node[key]
        pairs.append((leaf_rows(leaves[path], node), cols))
    return pairs


def pack_episodes(
    episodes: Iterable[dict[str, Any]],
    observation_space: spaces.Space,
    action_space: spaces.Box,
    n: int,
    n_episodes: int,
    where: str,
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Episodes' raw fields (``observations``, one row more than the steps, nested dicts for a Dict space;
    ``actions``, ``rewards``, ``terminations``, ``truncations``) as one packed float32 array (actions not scaled,
    MC returns not filled), the episode ends (``n`` transitions in ``n_episodes`` episodes) and, for image
    observations, their frames (``[n + n_episodes, C, H, W]`` uint8; the packed observations are their indices)."""
    source_space = observation_space if isinstance(observation_space, spaces.Dict) else None
    columns = leaf_columns(source_space) if source_space is not None else None
    leaves = dict(observation_leaves(source_space)) if source_space is not None else None
    texts = {path: set() for path in text_leaves(source_space)} if source_space is not None else {}
    layout = PackedLayout.of(flat_observation_space(observation_space), action_space)
    packed = np.empty((n, layout.width), dtype=np.float32)
    arrays = layout.fields(packed)
    ends = np.empty(n_episodes, dtype=np.int64)
    frames = _FrameStore(observation_space, n + n_episodes) if is_image_observation(observation_space) else None
    pos = 0
    for k, ep in enumerate(episodes):
        if frames is not None:  # the episode's frames stored once; its rows' observation columns index them
            obs = [(frames.add(ep["observations"], where, k), slice(None))]
        else:
            obs = _observation_columns(ep["observations"], columns, where, k, leaves)
        for path, seen in texts.items():
            seen.update(_text_values(ep["observations"], path))
        t = len(ep["rewards"])
        for values, _ in obs:
            if len(values) != t + 1:
                raise DatasetError(f"{where}: episode {k} has {len(values)} observations for {t} steps (expected {t + 1}).")
        end = pos + t
        if end > n:
            raise DatasetError(f"{where}: episodes hold more steps than the metadata's total_steps={n}.")
        for values, cols in obs:
            arrays["observations"][pos:end, cols] = values[:-1]
            arrays["next_observations"][pos:end, cols] = values[1:]
        arrays["actions"][pos:end] = np.asarray(ep["actions"]).reshape(t, -1)  # a Discrete action: one column
        arrays["rewards"][pos:end] = ep["rewards"]
        arrays["terminations"][pos:end] = ep["terminations"]
        arrays["truncations"][pos:end] = ep["truncations"]
        ends[k] = end
        pos = end
    if pos != n:
        raise DatasetError(f"{where}: episodes hold {pos} steps but the metadata says total_steps={n}.")
    if frames is not None and frames.count != n + n_episodes:
        raise DatasetError(f"{where}: episodes hold {frames.count} frames for {n} steps in {n_episodes} episodes.")
    for path, seen in texts.items():
        if len(seen) > 1:
            examples = ", ".join(repr(v) for v in sorted(seen)[:3])
            raise DatasetError(
                f"{where} has a Text observation entry {'/'.join(path)!r} with {len(seen)} different values ({examples}"
                ", ...): the flat rows this package trains on leave Text out (SB3's policies have no text encoder), so "
                "the task it names would be hidden from the policy. A dataset whose text is the same in every step "
                "(MiniGrid's FourRooms: one mission) loads; for BabyAI-style missions, encode them as a Box entry "
                "(e.g. a one-hot of the mission) before collecting."
            )
    return packed, ends, None if frames is None else frames.array


class _FrameStore:
    """The frames of image observations, filled episode by episode, channel-first (``uint8``)."""

    def __init__(self, space: spaces.Box, capacity: int):
        self.shape = tuple(space.shape)
        self.transpose = channels_first(space) is not space  # an [H, W, C] dataset
        self.array = np.empty((capacity, *channels_first(space).shape), dtype=np.uint8)
        self.count = 0

    def add(self, observations: Any, where: str, k: int) -> np.ndarray:
        """Store an episode's frames; returns their indices ``[T + 1, 1]`` (float32, the packed columns' type)."""
        values = np.asarray(observations)
        if values.ndim != 4 or tuple(values.shape[1:]) != self.shape:
            raise DatasetError(f"{where}: episode {k}'s observations have shape {values.shape[1:]}, not {self.shape}.")
        end = self.count + len(values)
        if end > len(self.array):
            raise DatasetError(f"{where}: episodes hold more frames than their steps allow (one more per episode).")
        self.array[self.count : end] = values.transpose(0, 3, 1, 2) if self.transpose else values
        index = np.arange(self.count, end, dtype=np.float32).reshape(-1, 1)
        self.count = end
        return index


def _text_values(obs, path: tuple[str, ...]) -> set:
    """The distinct strings of one episode's Text entry at ``path`` (bytes decoded), or none when it is absent."""
    node = obs
    for key in path:
        if not isinstance(node, dict) or key not in node:
            return set()
        node = node[key]
    return {v.decode() if isinstance(v, bytes) else str(v) for v in np.asarray(node, dtype=object).reshape(-1)}


def check_episodes(episodes: Sequence[Any], observation_space: spaces.Space, action_space: spaces.Box, where: str) -> int:
    """The loader's rule (:func:`check_transitions`) on episodes about to be written (Minari ``EpisodeBuffer``
    objects): a dataset that would not load is refused before anything is written. Returns the count of actions out
    of bounds (a few near misses, clipped when loaded)."""
    fields = [{key: getattr(ep, key) for key in _EPISODE_FIELDS} for ep in episodes]
    n = sum(len(ep["rewards"]) for ep in fields)
    packed, ends, _ = pack_episodes(fields, observation_space, action_space, n, len(fields), where)
    fix = "nothing was written: fix the env or the policy that gave them."
    return check_transitions(packed, ends, flat_observation_space(observation_space), action_space, where, fix)


def read_offline_data(ds: MinariDataset) -> OfflineData:
    """Read a Minari dataset into :class:`OfflineData` (float32 transition arrays), validating it.

    ``Dict`` observations (goal-conditioned datasets: PointMaze, AntMaze, Kitchen) are flattened into the same
    packed float32 layout, ``observation`` then ``desired_goal`` (see :mod:`sb3_offline.datasets.wrappers`); the
    result's ``observation_keys`` and ``source_observation_space`` record it.

    Ids are resolved (and recipes built) by :func:`sb3_offline.datasets.load_offline_data`, which calls this.

    :raises DatasetError: unsupported spaces, an empty dataset, NaN or inf values or actions out of bounds (see
        :func:`check_transitions`: the field, the count and the episode and step of the first).
    """
    where = f"Dataset {ds.id!r}"
    check_spaces(ds.observation_space, ds.action_space, where, discrete=True)
    source_space = ds.observation_space if isinstance(ds.observation_space, spaces.Dict) else None
    observation_space = channels_first(flat_observation_space(ds.observation_space))
    n = int(ds.total_steps)
    if n == 0 or ds.total_episodes == 0:
        raise DatasetError(f"{where} is empty (0 transitions): there is nothing to train on.")
    prints = Fingerprinter()  # of the bytes read, as they are read (cheap beside the training)
    episodes = (prints.add(ep) for ep in _read_episodes(ds))
    packed, ends, frames = pack_episodes(episodes, ds.observation_space, ds.action_space, n, ds.total_episodes, where)
    check_transitions(packed, ends, observation_space, ds.action_space, where)
    arrays = PackedLayout.of(observation_space, ds.action_space).fields(packed)
    scale_actions(arrays["actions"], ds.action_space)
    metadata = dict(ds.storage.metadata)
    computed = prints.result()
    recorded = metadata.get(FINGERPRINT_KEY) or {}
    # (a Dict space's rows read only the entries they hold, so its bytes read are not all the bytes written)
    if recorded.get("sha256") not in (None, computed["sha256"]) and source_space is None:
        _changed_since_written(ds, recorded["sha256"], computed["sha256"])
    arrays["mc_returns"][:] = np.nan
    return OfflineData(
        packed=packed,
        episode_ends=ends,
        observation_space=observation_space,
        action_space=ds.action_space,
        dataset_id=ds.id,
        metadata=metadata,
        from_id=True,
        observation_keys=flatten_keys(source_space) if source_space is not None else None,
        source_observation_space=source_space,
        frames=frames,
        fingerprint=computed,
    )


def _changed_since_written(ds: MinariDataset, recorded: str, computed: str) -> None:
    """The dataset's arrays are not the bytes its writer fingerprinted (edited in place, or damaged so that it still
    reads): a pinned recipe's is refused (its results would be reported under the reference's hash); another is
    used with a warning, and results record the bytes read."""
    file_path = _fast_path_file(ds) or getattr(ds.storage, "_file_path", None) or dataset_folder(ds.id)
    problem = (f"Dataset {ds.id!r} ({file_path}) is not the bytes it was written with: the arrays read have sha256 "
               f"{computed[:16]}..., its metadata records {recorded[:16]}... (the file was changed after it was "
               "written)")  # fmt: skip
    if ds.storage.metadata.get("sb3_offline_behaviour") == "pinned":
        raise DatasetError(f"{problem}. A pinned recipe must be its reference's bytes: {_fix_hint(ds.id)}.")
    warnings.warn(f"{problem}; results record the bytes read ({computed[:16]}...).", stacklevel=3)


def normalized_score(dataset: str | MinariDataset | OfflineData, returns) -> np.ndarray | float:
    """D4RL's normalized score, ``100 * (R - ref_min) / (ref_max - ref_min)``, from the dataset's reference scores.

    Computed by ``minari.get_normalized_score`` (which reads ``ref_min_score`` / ``ref_max_score`` from the
    dataset's storage metadata and returns the 0-1 fraction), times 100: the 0-100 scale papers report.

    :param dataset: a dataset id or ``MinariDataset`` (never built nor downloaded here), or :class:`OfflineData`:
        its dataset is opened by id when it is on disk; otherwise (data built in code, or a dataset since removed)
        Minari's function is applied to the reference scores the data was loaded with. A pinned recipe's id that is
        not on this machine takes the reference scores a build of it from the shipped behaviour writes (the default
        build; one from a behaviour trained here, ``seed != 0`` or ``train_behaviour=True``, writes its own).
    :param returns: one undiscounted episode return or an array of them.
    :return: a float for a single return, an array otherwise.
    :raises DatasetError: the dataset has no reference scores, or equal ones.
    """
    # what get_normalized_score reads of a MinariDataset: its storage's metadata (and its id, for errors)
    def metadata_only(name: str | None, metadata: dict[str, Any]) -> Any:
        return SimpleNamespace(storage=SimpleNamespace(metadata=metadata), spec=SimpleNamespace(dataset_id=name))

    if isinstance(dataset, OfflineData):
        name = dataset.dataset_id
        ds = open_stored(name) if name is not None and dataset_exists(name) else metadata_only(name, dict(dataset.metadata))
    elif isinstance(dataset, str) and dataset_state(dataset) == "absent" and (pinned := reference_scores(dataset)):
        name = dataset
        ds = metadata_only(name, dict(zip(("ref_min_score", "ref_max_score"), pinned)))
    else:
        ds = open_stored(dataset)
        name = ds.id
    metadata = ds.storage.metadata
    lo, hi = metadata.get("ref_min_score"), metadata.get("ref_max_score")
    if lo is None or hi is None:
        raise DatasetError(f"Dataset {name!r} has no reference scores (ref_min_score/ref_max_score) to normalize with.")
    if hi == lo:
        raise DatasetError(f"Dataset {name!r} has equal reference scores ({lo}): normalized scores would divide by zero.")
    score = 100.0 * np.asarray(minari.get_normalized_score(ds, np.asarray(returns, dtype=np.float64)), dtype=np.float64)
    return float(score) if score.ndim == 0 else score
