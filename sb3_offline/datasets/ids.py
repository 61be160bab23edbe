"""Dataset ids to datasets: the one place that knows the three kinds of id.

- this project's recipes (``sb3-offline/<env>/<kind>-v0``), built on first use (:mod:`.recipes`);
- datasets on disk under ``MINARI_DATASETS_PATH`` (collected with :mod:`.collect`, or downloaded before);
- published Minari datasets, fetched from Minari's server only when asked (``download=True``).

:mod:`.loading` reads what is on disk and :mod:`.recipes` builds; neither resolves an id, so the import arrows of
the package run one way: ids -> recipes -> collect -> loading -> references (the recipes' catalogue and their pinned
reference scores).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
from minari import MinariDataset

from sb3_offline.datasets.loading import OfflineData, read_offline_data
from sb3_offline.datasets.on_disk import dataset_exists, dataset_state, list_local_ids, local_datasets, open_stored
from sb3_offline.datasets.recipes import make_dataset
from sb3_offline.datasets.references import RECIPE_ENVS, check_stored, closest, is_recipe_id, recipe_ids, recipe_size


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
    ds = open_stored(dataset, download=download, missing_hint=_suggestion(dataset) if isinstance(dataset, str) else "")
    if isinstance(dataset, str) and is_recipe_id(dataset):
        check_stored(dataset, ds)  # a pinned recipe on disk from an older build: a warning says how to rebuild it
    return ds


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
