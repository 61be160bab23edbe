"""What may be added to a run folder: cells whose data are the same bytes (:func:`check_same_data`), whose settings
are those its finished cells were trained with (:func:`check_same_cells`), and whose model arguments (the
hyperparameter yml entries they read) have not changed since (:func:`resumable_arguments`). Each refusal names the
folder, what differs and the fix, before anything is written."""

from __future__ import annotations

import json
import os
from dataclasses import asdict, replace
from typing import Any

from sb3_offline.datasets.ids import resolve
from sb3_offline.experiments.cell import Cell, described_arguments, finished
from sb3_offline.experiments.store import evaluation_rule, read_cell_json, rerun_fix
from sb3_offline.files import read_json


def _recorded_fingerprints(folder: str, cells: list[Cell], dataset: str) -> set[str]:
    """The sha256 of ``dataset`` as the finished cells of ``folder`` among ``cells`` recorded it."""
    recorded = set()
    for cell in (c for c in cells if c.dataset == dataset and finished(folder, c)):
        sha = (read_cell_json(folder, cell).get("dataset_fingerprint") or {}).get("sha256")
        if sha:
            recorded.add(sha)
    return recorded


def _other_bytes(folder: str, dataset: str, recorded: set[str], current: str) -> ValueError:
    return ValueError(
        f"{folder}: its finished cells were trained on dataset {dataset!r} with fingerprint "
        f"{', '.join(sorted(recorded))[:16]}..., and the dataset of that id here is {current[:16]}...: other "
        "bytes under one name. Restore the dataset they used, or run into a new folder (-f)."
    )


def check_same_data(folder: str, cells: list[Cell]) -> None:
    """Refuse to add cells to a run folder whose finished cells were trained on other bytes of the same dataset id
    (each ``result.json`` records the data's fingerprint): a fresh clone that rebuilt a dataset differently, or a
    dataset collected again, would mix two datasets under one name; the bytes are those read now, not what the
    dataset's metadata says it holds. A missing recipe dataset is built first (here, not in the workers after this
    check, and not in several of them at once); an id that is neither on disk nor a recipe is refused."""
    for dataset in sorted({c.dataset for c in cells if c.dataset is not None}):
        source = resolve(dataset)
        if not source.on_disk:  # once here, not in each worker at once
            source.open(build=source.kind == "recipe")  # (an unknown id: its error, before any record)
        recorded = _recorded_fingerprints(folder, cells, dataset)
        if not recorded or not source.on_disk:
            continue
        current = source.load().fingerprint["sha256"]
        if recorded - {current}:
            raise _other_bytes(folder, dataset, recorded, current)


def check_stored_data(folder: str, cells: list[Cell], cell: Cell, result: dict[str, Any]) -> None:
    """A trained cell's data against the folder's finished cells before it is stored (its worker may have built the
    dataset itself, or run on another node)."""
    current = (result.get("dataset_fingerprint") or {}).get("sha256")
    recorded = _recorded_fingerprints(folder, cells, cell.dataset) if cell.dataset and current else set()
    if recorded - {current}:
        raise _other_bytes(folder, cell.dataset, recorded, current)


def _as_stored(cell: Cell) -> dict[str, Any]:
    """A cell as its ``result.json`` holds it (JSON's types: tuples as lists)."""
    return json.loads(json.dumps(asdict(cell), default=str))


def check_same_cells(folder: str, cells: list[Cell]) -> None:
    """Refuse to count a finished cell as done when it was trained with other settings than the command asks for now
    (its folder is named by algorithm, label, data and seed only, so another ``--steps``, ``-params`` value or
    ``--ablate`` value under a label that is there already would be skipped as finished)."""
    # for the fields a result of an older version does not have (one without a rule was evaluated under "continued")
    defaults = {**asdict(Cell("", "", 0, 0)), "evaluation": "continued"}
    rule = evaluation_rule(folder)  # the cells are asked for under the folder's rule (run_experiment sets it)
    for cell in (replace(c, evaluation=rule) for c in cells):
        path = os.path.join(folder, "cells", cell.name, "result.json")
        if not os.path.isfile(path):
            continue
        result = read_json(path, rerun_fix(folder, cell))
        stored_cell = result.get("cell")
        if stored_cell is None:  # a result from before cells were recorded: nothing to compare with
            continue
        stored = json.loads(json.dumps({**defaults, **stored_cell}, default=str))
        asked = _as_stored(cell)
        differ = sorted(k for k in asked if stored.get(k) != asked[k])
        if differ:
            details = "; ".join(f"{k}: {stored.get(k)!r} there, {asked[k]!r} asked" for k in differ)
            raise ValueError(
                f"{folder}: the finished cell {cell.name} was trained with other settings than this command asks for "
                f"({details}). Give the new setting its own label (--ablate label=algo.key:value), or run into a new "
                "folder (-f)."
            )
        if (recorded := recorded_arguments(cell, result)) is not None:
            _check_same_arguments(folder, cell, *recorded)


def resumable_arguments(where: str, cell: Cell, state: dict[str, Any], now: dict[str, Any]) -> dict[str, Any]:
    """The model arguments a checkpointed cell was built with, refused (:func:`_check_same_arguments`) when its yml
    entry gives others now: the rest of the cell would train under other settings than its first part."""
    stored = state["extra"].get("model_arguments")
    if stored is None:  # a checkpoint of an older version: nothing to compare with
        return now
    _check_same_arguments(where, cell, stored, now, finished=False)
    return stored


def recorded_arguments(cell: Cell, result: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]] | None:
    """A finished cell's model arguments as its ``result.json`` (``result``) records them, and as its settings give
    them now (:func:`described_arguments`); ``None`` for a result of an older version, which recorded none."""
    if result.get("model_arguments") is None:
        return None
    return result["model_arguments"], described_arguments(cell, result.get("env_id"))


def differing_arguments(stored: dict[str, Any], now: dict[str, Any]) -> list[str]:
    """The keys of two :func:`described_arguments` (a cell's as recorded, and as its settings give them now) whose
    values differ, sorted."""
    same = lambda k: json.dumps(stored.get(k), sort_keys=True) == json.dumps(now.get(k), sort_keys=True)  # noqa: E731
    return sorted(k for k in {*stored, *now} if not same(k))


def _check_same_arguments(folder: str, cell: Cell, stored: dict[str, Any], now: dict[str, Any],
                          finished: bool = True) -> None:  # fmt: skip
    """The same cell settings can build another model when a yml entry it reads changed since it was trained."""
    differ = differing_arguments(stored, now)
    if differ:
        details = "; ".join(f"{k}: {stored.get(k, '(not set)')!r} there, {now.get(k, '(not set)')!r} now" for k in differ)
        what = "the finished cell" if finished else "the checkpoint of the cell"
        raise ValueError(
            f"{folder}: {what} {cell.name} was trained with other model arguments than its settings give "
            f"now ({details}): the hyperparameter yml entry it reads has changed since. Put the entry back, or run "
            "into a new folder (-f) so that the table does not mix the two."
        )
