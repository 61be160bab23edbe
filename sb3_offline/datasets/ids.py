"""Dataset ids to datasets: the one place that knows the three kinds of id.

- this project's recipes (``sb3-offline/<env>/<kind>-v0``), built on first use (:mod:`.recipes`);
- datasets on disk under ``MINARI_DATASETS_PATH`` (collected with :mod:`.collect`, or downloaded before);
- published Minari datasets, fetched from Minari's server only when asked (``download=True``).

:mod:`.loading` reads what is on disk and :mod:`.recipes` builds; neither resolves an id, so the import arrows of
the package run one way: ids -> recipes -> collect -> loading.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
from minari import MinariDataset

from sb3_offline.datasets.loading import OfflineData, dataset_state, open_stored, read_offline_data
from sb3_offline.datasets.recipes import check_stored, is_recipe_id, make_dataset, recipe_ids


def open_dataset(dataset: str | MinariDataset, build: bool = True, download: bool = False) -> MinariDataset:
    """A :class:`MinariDataset` from an id (built first if it is one of this project's recipes) or as given.

    :param build: build a missing recipe dataset instead of raising.
    :param download: fetch an id that is neither on disk nor a recipe from Minari's server
        (``minari.load_dataset(id, download=True)``). Off by default: a remote id that is not on disk is then an
        error that says how to get it. When the server cannot be reached, a :class:`DatasetError` says how to get the
        dataset another way.
    """
    if isinstance(dataset, str) and build and is_recipe_id(dataset) and dataset_state(dataset) == "absent":
        return make_dataset(dataset)
    ds = open_stored(dataset, download=download,
                     missing_hint=f"Datasets this project builds on first use: {', '.join(recipe_ids())}.")  # fmt: skip
    if isinstance(dataset, str) and is_recipe_id(dataset):
        check_stored(dataset, ds)  # a pinned recipe on disk from an older build: a warning says how to rebuild it
    return ds


def load_offline_data(dataset: str | MinariDataset, build: bool = True, download: bool = False) -> OfflineData:
    """Read a Minari dataset into :class:`OfflineData` (float32 transition arrays), validating it (see
    :func:`~sb3_offline.datasets.loading.read_offline_data`).

    :param dataset: a dataset id (this project's recipes are built on first use) or a ``MinariDataset``.
    :param build: build a missing recipe dataset instead of raising.
    :param download: download an id that is not on disk from Minari's server (see :func:`open_dataset`).
    :raises DatasetError: unsupported spaces, an empty dataset, NaN or inf values (field and count).
    """
    return read_offline_data(open_dataset(dataset, build=build, download=download))


def recover_env(dataset: str | MinariDataset | OfflineData, eval_env: bool = True, **kwargs: Any) -> gym.Env:
    """The (evaluation) environment stored with a dataset (a recipe id is built first)."""
    if isinstance(dataset, OfflineData):
        dataset = dataset.dataset_id
    return open_dataset(dataset).recover_environment(eval_env=eval_env, **kwargs)
