"""Dataset ids to datasets: the one place that knows the three kinds of id, and resolves one once.

- this project's recipes (``sb3-offline/<env>/<kind>-v0``), built on first use (:mod:`.recipes`);
- datasets on disk under ``MINARI_DATASETS_PATH`` (collected with :mod:`.collect`, or downloaded before);
- published Minari datasets, fetched from Minari's server only when asked (``download=True``).

:func:`resolve` turns an id (or a ``MinariDataset``) into a :class:`DatasetRef`: what it is, its env, its reference
scores, and, once read, its rows and their fingerprint. Commands resolve an id once and pass the object down, so a
dataset is opened and read at most once a process. :mod:`.loading` reads what is on disk and :mod:`.recipes` builds;
neither resolves an id, so the import arrows of the package run one way: ids -> recipes -> collect -> loading ->
references (the recipes' catalogue and their pinned reference scores).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal

import gymnasium as gym
from minari import MinariDataset

from sb3_offline.datasets.checks import DatasetError
from sb3_offline.datasets.loading import OfflineData, normalized_score, read_offline_data
from sb3_offline.datasets.on_disk import dataset_exists, dataset_state, list_local_ids, local_datasets, open_stored
from sb3_offline.datasets.recipes import make_dataset
from sb3_offline.datasets.references import (
    RECIPE_ENVS,
    check_stored,
    closest,
    is_recipe_id,
    parse_recipe_id,
    recipe_ids,
    recipe_size,
    reference_scores,
)

Kind = Literal["recipe", "local", "remote"]


@dataclass
class DatasetRef:
    """A dataset resolved once: its id and kind, and (opened, read) at most once each.

    ``kind`` is ``"recipe"`` (one of this project's, built on first use), ``"local"`` (on disk, not a recipe) or
    ``"remote"`` (neither: only ``download=True`` fetches it). :meth:`open` gives the ``MinariDataset``, :meth:`load`
    the :class:`OfflineData` rows, whose ``fingerprint`` records the bytes read; both are kept, so later questions
    (the env, the reference scores, a result's summary) ask this object, not the disk again. A pickled ref (a cell
    sent to a worker process) carries its id and kind only: the worker opens and reads its own copy.
    """

    id: str
    kind: Kind
    download: bool = False
    _dataset: MinariDataset | None = field(default=None, repr=False, compare=False)
    _data: OfflineData | None = field(default=None, repr=False, compare=False)

    def __getstate__(self) -> dict[str, Any]:
        return {"id": self.id, "kind": self.kind, "download": self.download, "_dataset": None, "_data": None}

    @property
    def on_disk(self) -> bool:
        """Whether the dataset is on disk now (a recipe not yet built, or a remote id, is not)."""
        return self._dataset is not None or dataset_exists(self.id)

    @property
    def env_id(self) -> str | None:
        """The id of the env the dataset was collected in, without building a recipe or downloading a dataset."""
        if self.kind == "recipe" and self._dataset is None and not dataset_exists(self.id):
            return RECIPE_ENVS[parse_recipe_id(self.id)[0]].env_id
        spec = self.open(build=False).spec.env_spec
        if spec is None:
            raise DatasetError(f"dataset {self.id!r} records no env: give the env (--env)")
        return spec.id

    @property
    def fingerprint(self) -> dict[str, Any] | None:
        """The fingerprint of the bytes :meth:`load` read; ``None`` before."""
        return None if self._data is None else self._data.fingerprint

    @property
    def metadata(self) -> dict[str, Any]:
        """The dataset's metadata as read (its rows' when they are loaded, else its storage's)."""
        return dict(self._data.metadata) if self._data is not None else dict(self.open(build=False).storage.metadata)

    def open(self, build: bool = True) -> MinariDataset:
        """The ``MinariDataset`` (a missing recipe is built first unless ``build=False``); opened once."""
        if self._dataset is None:
            if build and self.kind == "recipe" and dataset_state(self.id) == "absent":
                self._dataset = make_dataset(self.id)
            else:
                hint = "" if self.kind == "local" else _suggestion(self.id)
                self._dataset = open_stored(self.id, download=self.download, missing_hint=hint)
                if self.kind == "recipe":
                    check_stored(self.id, self._dataset)  # an older build on disk: a warning says how to rebuild it
        return self._dataset

    def load(self, build: bool = True) -> OfflineData:
        """The dataset's rows (see :func:`~sb3_offline.datasets.loading.read_offline_data`); read once."""
        if self._data is None:
            self._data = read_offline_data(self.open(build=build))
        return self._data

    def reference_scores(self) -> tuple[float, float] | None:
        """(random, expert) reference scores: the dataset's own where it is on disk, else a pinned recipe's."""
        if not self.on_disk:
            return reference_scores(self.id) if self.kind == "recipe" else None
        scores = (self.metadata.get("ref_min_score"), self.metadata.get("ref_max_score"))
        return None if None in scores else (float(scores[0]), float(scores[1]))

    def normalized_score(self, returns) -> Any:
        """D4RL's normalized score of ``returns`` (see :func:`~sb3_offline.datasets.loading.normalized_score`)."""
        if self._data is not None:
            return normalized_score(self._data, returns)
        return normalized_score(self._dataset if self._dataset is not None else self.id, returns)

    def recover_env(self, eval_env: bool = True, **kwargs: Any) -> gym.Env:
        """The (evaluation) environment stored with the dataset (a recipe is built first)."""
        return self.open().recover_environment(eval_env=eval_env, **kwargs)


def resolve(dataset: str | MinariDataset | OfflineData | DatasetRef, download: bool = False) -> DatasetRef:
    """``dataset`` as a :class:`DatasetRef`: an id is classified (recipe, on disk, remote) without opening it; a
    ``MinariDataset`` or ``OfflineData`` read from an id is kept inside, so nothing is opened or read again."""
    if isinstance(dataset, DatasetRef):
        dataset.download = dataset.download or download  # (asked once: it stays asked)
        return dataset
    if isinstance(dataset, MinariDataset):
        return DatasetRef(dataset.id, "recipe" if is_recipe_id(dataset.id) else "local", _dataset=dataset)
    if isinstance(dataset, OfflineData):
        if dataset.dataset_id is None or not dataset.from_id:
            raise ValueError("OfflineData built or filtered in code has no dataset id to resolve: pass it as it is")
        ref = resolve(dataset.dataset_id)
        ref._data = dataset
        return ref
    if not isinstance(dataset, str):
        raise TypeError(f"dataset must be a Minari dataset id or a MinariDataset, not {type(dataset).__name__}")
    kind: Kind = "recipe" if is_recipe_id(dataset) else "local" if dataset_state(dataset) != "absent" else "remote"
    return DatasetRef(dataset, kind, download=download)


def open_dataset(dataset: str | MinariDataset | DatasetRef, build: bool = True, download: bool = False) -> MinariDataset:
    """A :class:`MinariDataset` from an id (built first if it is one of this project's recipes) or as given.

    :param build: build a missing recipe dataset instead of raising.
    :param download: fetch an id that is neither on disk nor a recipe from Minari's server
        (``minari.load_dataset(id, download=True)``). Off by default: a remote id that is not on disk is then an
        error that says how to get it. When the server cannot be reached, a :class:`DatasetError` says how to get the
        dataset another way.
    """
    if isinstance(dataset, MinariDataset):
        return dataset
    return resolve(dataset, download=download).open(build=build)


def _suggestion(dataset_id: str) -> str:
    """The known ids (recipes, datasets on disk) nearest to an unknown one, and where to see them all."""
    near = closest(dataset_id, sorted({*recipe_ids(), *list_local_ids()}))
    return (f"Did you mean: {', '.join(near)}? " if near else "") + (
        f"sb3-offline datasets lists this project's {len(recipe_ids())} recipes (built on first use) and the datasets "
        "on disk."
    )


def known_datasets() -> list[dict[str, Any]]:
    """The datasets this package knows without a network: its recipes (on disk or not; their size as the pinned
    reference built them), then the other datasets on disk. Each row: ``id``, ``source`` (``"recipe"`` or
    ``"local"``), ``env``, ``transitions``, ``episodes`` (``None`` where unknown) and ``on_disk``."""
    local = local_datasets()
    rows = []
    for dataset_id in recipe_ids():
        size = (local[dataset_id]["transitions"], local[dataset_id]["episodes"]) if dataset_id in local else None
        size = size or recipe_size(dataset_id) or (None, None)
        env = RECIPE_ENVS[dataset_id.split("/")[1]].env_id
        rows.append({"id": dataset_id, "source": "recipe", "env": env, "transitions": size[0], "episodes": size[1],
                     "on_disk": dataset_id in local and dataset_exists(dataset_id)})  # fmt: skip
    for dataset_id, entry in local.items():
        if not is_recipe_id(dataset_id):
            rows.append({"id": dataset_id, "source": "local", **entry, "on_disk": True})
    return rows


def load_offline_data(dataset: str | MinariDataset | DatasetRef, build: bool = True, download: bool = False) -> OfflineData:
    """Read a Minari dataset into :class:`OfflineData` (float32 transition arrays), validating it (see
    :func:`~sb3_offline.datasets.loading.read_offline_data`).

    :param dataset: a dataset id (this project's recipes are built on first use), a ``MinariDataset`` or a
        :class:`DatasetRef` (read once: a second call gives the same rows).
    :param build: build a missing recipe dataset instead of raising.
    :param download: download an id that is not on disk from Minari's server (see :func:`open_dataset`).
    :raises DatasetError: unsupported spaces, an empty dataset, NaN or inf values (field and count).
    """
    if isinstance(dataset, MinariDataset):
        return read_offline_data(dataset)
    return resolve(dataset, download=download).load(build=build)


def recover_env(dataset: str | MinariDataset | OfflineData | DatasetRef, eval_env: bool = True, **kwargs: Any) -> gym.Env:
    """The (evaluation) environment stored with a dataset (a recipe id is built first)."""
    if isinstance(dataset, OfflineData):
        dataset = dataset.dataset_id
    return resolve(dataset).recover_env(eval_env=eval_env, **kwargs)
