"""Minari datasets in: one bulk read per field and episode, straight into preallocated float32 arrays."""

from __future__ import annotations

import os
import warnings
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import Any

import minari
import numpy as np
from gymnasium import spaces
from minari import MinariDataset

from sb3_offline.datasets.checks import DatasetError, check_observation_shape, check_spaces, check_transitions
from sb3_offline.datasets.fingerprint import FINGERPRINT_KEY, Fingerprinter
from sb3_offline.datasets.layout import PackedLayout, channels_first, is_image_observation
from sb3_offline.datasets.on_disk import (
    corrupt_dataset_error,
    dataset_folder,
    dataset_state,
    fix_hint,
    open_stored,
)
from sb3_offline.datasets.references import reference_scores
from sb3_offline.datasets.wrappers import (
    flat_observation_space,
    flatten_keys,
    leaf_columns,
    leaf_rows,
    observation_leaves,
    text_leaves,
)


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


_EPISODE_FIELDS = ("observations", "actions", "rewards", "terminations", "truncations")


def _is_minari_hdf5_storage(storage) -> bool:
    try:
        from minari.dataset._storages.hdf5_storage import HDF5Storage  # (imports h5py: see below)
    except ImportError:  # h5py (or pillow) missing: Minari could not have opened an hdf5 dataset either
        return False
    return isinstance(storage, HDF5Storage) and getattr(storage, "FORMAT", None) == "hdf5"


def _hdf5_layout_problem(group, observation_space: spaces.Space, action_space: spaces.Space) -> str | None:
    """Why one ``episode_{idx}`` group does not have the layout the fast path reads, or ``None`` when it does:
    the five fields as datasets (a Dict space's observations as nested groups, ``observations/<key>``), one row
    per observation / step, of the spaces' shapes."""
    import h5py  # (here: 0.8 s to import, and only the fast path reads with it)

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
    import h5py  # (here: 0.8 s to import, and only the fast path reads with it)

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
    import h5py  # (here: 0.8 s to import, and only the fast path reads with it)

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
            check_observation_shape(values, arrays["observations"][pos:end, cols].shape[1:], observation_space, where, k)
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
        raise DatasetError(f"{problem}. A pinned recipe must be its reference's bytes: {fix_hint(ds.id)}.")
    warnings.warn(f"{problem}; results record the bytes read ({computed[:16]}...).", stacklevel=3)


def normalized_score(dataset: str | MinariDataset | OfflineData, returns) -> np.ndarray | float:
    """D4RL's normalized score, ``100 * (R - ref_min) / (ref_max - ref_min)``, from the dataset's reference scores.

    Computed by ``minari.get_normalized_score`` (which reads ``ref_min_score`` / ``ref_max_score`` from the
    dataset's storage metadata and returns the 0-1 fraction), times 100: the 0-100 scale papers report.

    :param dataset: a dataset id or ``MinariDataset`` (never built nor downloaded here), or :class:`OfflineData`:
        Minari's function is applied to the reference scores the data was read (or built) with, without opening the
        dataset again. A pinned recipe's id that is
        not on this machine takes the reference scores a build of it from the shipped behaviour writes (the default
        build; one from a behaviour trained here, ``seed != 0`` or ``train_behaviour=True``, writes its own).
    :param returns: one undiscounted episode return or an array of them.
    :return: a float for a single return, an array otherwise.
    :raises DatasetError: the dataset has no reference scores, or equal ones.
    """
    # what get_normalized_score reads of a MinariDataset: its storage's metadata (and its id, for errors)
    def metadata_only(name: str | None, metadata: dict[str, Any]) -> Any:
        return SimpleNamespace(storage=SimpleNamespace(metadata=metadata), spec=SimpleNamespace(dataset_id=name))

    if isinstance(dataset, OfflineData):  # the metadata it was read with: the dataset is not opened again
        name = dataset.dataset_id
        ds = metadata_only(name, dict(dataset.metadata))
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
