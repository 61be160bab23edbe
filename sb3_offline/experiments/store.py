"""The run folder: where a finished cell's files go (``cells/<cell>/``, whole or not at all), where a running cell
keeps its checkpoints (``checkpoints/<cell>/``, or one folder for seeds trained side by side), from which state each
cell goes on (:func:`resume_point`), what a killed or finished run leaves to clean, and the records that say what
the folder's experiment asked (``experiment.json``: its evaluation rule) and how long it took (``timing.json``)."""

from __future__ import annotations

import json
import os
import shutil
from typing import Any

from sb3_offline.experiments.cell import Cell, finished
from sb3_offline.experiments.checkpoint import GROUP_MARKER, latest_checkpoint
from sb3_offline.files import atomic_open, pid_alive, read_json, temp_tag, writer_pid

# ``touch RUN_FOLDER/DRAIN``: the running cells finish and are stored, no new one starts, and the run ends (local
# processes; the same command goes on later). For a machine or a job whose time is about to run out.
DRAIN_FILE = "DRAIN"


# Held by the run that uses the folder (its pid and host): a second run of the command into it is refused.
LOCK_FILE = ".running"


def model_step(checkpoint: str | None) -> int | None:
    """The timestep of a checkpoint folder (``step-<N>``), or ``None``."""
    return int(os.path.basename(checkpoint).split("-", 1)[1]) if checkpoint else None


def checkpoint_folder(folder: str, cell: Cell) -> str:
    """Where a cell of the run folder ``folder`` keeps its mid-cell checkpoints while it runs."""
    return os.path.join(os.path.abspath(folder), "checkpoints", cell.name)


def group_checkpoint_folder(folder: str, group: list[Cell]) -> str:
    """Where seeds trained side by side keep their group's checkpoints (``<algo>__<data>__seeds0-1-2``)."""
    name = group[0].name.rsplit("__seed", 1)[0] + "__seeds" + "-".join(str(c.seed) for c in group)
    return os.path.join(os.path.abspath(folder), "checkpoints", name)


def store_cell(folder: str, cell: Cell, output: dict[str, Any]) -> dict[str, Any]:
    """Write a trained cell's files into ``folder/cells/<cell>/``, whole: in a temporary folder moved in at once."""
    cells = os.path.join(folder, "cells")
    os.makedirs(cells, exist_ok=True)
    tmp = os.path.join(cells, f".{cell.name}{temp_tag()}")
    os.makedirs(tmp)
    try:
        with open(os.path.join(tmp, "evaluations.npz"), "wb") as f:
            f.write(output["evaluations"])
        if output.get("model") is not None:
            with open(os.path.join(tmp, "model.zip"), "wb") as f:
                f.write(output["model"])
        with open(os.path.join(tmp, "result.json"), "w") as f:
            json.dump(output["result"], f, indent=2)
        target = os.path.join(cells, cell.name)
        shutil.rmtree(target, ignore_errors=True)
        os.replace(tmp, target)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return output["result"]


def resume_point(folder: str, cell: Cell) -> tuple[str, str, Any] | None:
    """Where ``cell`` of the run folder ``folder`` goes on from: its newest whole state, a checkpoint of its own
    (``("own", path, None)``) or its replica in a group checkpoint (``("replica", step folder, (step folder, index,
    seeds))``, :func:`replica_checkpoint`), the later step winning (its own on a tie); ``None`` when it has none."""
    own = latest_checkpoint(checkpoint_folder(folder, cell))
    replica = replica_checkpoint(folder, cell)
    if replica is not None and (own is None or model_step(replica[0]) > model_step(own)):
        return "replica", replica[0], replica
    return ("own", own, None) if own is not None else None


def replica_to_resume(folder: str, cell: Cell) -> tuple[str, int, list[int]] | None:
    """The replica :func:`train_cell` goes on from, when it is newer than the cell's own checkpoint."""
    point = resume_point(folder, cell)
    return point[2] if point is not None and point[0] == "replica" else None


def _group_seeds(entry: str) -> tuple[str, list[int]] | None:
    """``<algo>__<data>__seeds0-1-2`` (a group checkpoint folder's name) as ``(<algo>__<data>, [0, 1, 2])``."""
    base, _, seeds = entry.rpartition("__seeds")
    parts = seeds.split("-")
    if base and seeds and all(part.isdigit() for part in parts):
        return base, [int(part) for part in parts]
    return None


def group_checkpoints(folder: str) -> list[tuple[str, str, list[int]]]:
    """The checkpoints of seed groups in the run folder ``folder``: (the group's checkpoint folder, its newest whole
    checkpoint, its seeds in replica order), by name."""
    root = os.path.join(os.path.abspath(folder), "checkpoints")
    out = []
    for entry in sorted(os.listdir(root)) if os.path.isdir(root) else []:
        parsed = _group_seeds(entry)
        latest = latest_checkpoint(os.path.join(root, entry), GROUP_MARKER) if parsed else None
        if latest is not None:
            out.append((os.path.join(root, entry), latest, parsed[1]))
    return out


def replica_checkpoint(folder: str, cell: Cell) -> tuple[str, int, list[int]] | None:
    """The newest whole group checkpoint in the run folder ``folder`` with a replica of ``cell``: (its step folder,
    the replica's index, the group's seeds), or ``None``. A cell trained side by side and then run without
    ``--batch-seeds``, or with seeds that make other groups, goes on from there (:func:`train_cell`)."""
    base = cell.name.rsplit("__seed", 1)[0]
    found = [(model_step(latest), latest, seeds) for path, latest, seeds in group_checkpoints(folder)
             if os.path.basename(path).rpartition("__seeds")[0] == base and cell.seed in seeds]  # fmt: skip
    if not found:
        return None
    _, latest, seeds = max(found, key=lambda f: f[0])
    return latest, seeds.index(cell.seed), seeds


def clean_killed_cells(folder: str) -> list[str]:
    """Remove the temporary folders of cells whose process died (a killed run); returns their names."""
    cells = os.path.join(folder, "cells")
    removed = []
    for entry in os.listdir(cells) if os.path.isdir(cells) else []:
        pid = writer_pid(entry)
        if entry.startswith(".") and pid is not None and not pid_alive(pid):
            shutil.rmtree(os.path.join(cells, entry), ignore_errors=True)
            removed.append(entry)
    return removed


def clean_finished_checkpoints(folder: str, cells: list[Cell]) -> list[str]:
    """Remove the checkpoints that finished cells supersede: a cell's own, and a seed group's whose cells have all
    finished (left when a group was stored part way, or when its cells were finished another way). Returns their
    names. A checkpoint of an unfinished cell stays, whatever command runs now."""
    root = os.path.join(folder, "checkpoints")
    done = {c.name for c in cells if finished(folder, c)}
    removed = []
    for entry in os.listdir(root) if os.path.isdir(root) else []:
        parsed = _group_seeds(entry)
        names = {f"{parsed[0]}__seed{s}" for s in parsed[1]} if parsed else {entry}
        if names <= done:
            shutil.rmtree(os.path.join(root, entry), ignore_errors=True)
            removed.append(entry)
    return removed


def rerun_fix(folder: str, cell: Cell) -> str:
    return (f"restore it (git checkout, where it is committed), or remove {os.path.join(folder, 'cells', cell.name)} "
            "and the same command runs that cell again")


def _record_fix(folder: str) -> str:
    return f"restore it (git checkout, where it is committed); without it {folder}'s cells cannot be told apart"


def read_cell_json(folder: str, cell: Cell) -> dict[str, Any]:
    """A finished cell's ``result.json``; a damaged one raises a one-line error naming it and the fix."""
    return read_json(os.path.join(folder, "cells", cell.name, "result.json"), rerun_fix(folder, cell))


def evaluation_rule(folder: str) -> str:
    """The evaluation rule of the experiment in ``folder``: the one its ``experiment.json`` records, ``"continued"``
    for one started before the rules were recorded, and ``"fixed-starts"`` for a new one. New seeds of a stored
    experiment are thus evaluated as its old ones were, and no table mixes the two rules."""
    path = os.path.join(folder, "experiment.json")
    if not os.path.isfile(path):
        return "fixed-starts"
    return read_json(path, _record_fix(folder)).get("evaluation", "continued")


def record_timing(folder: str, run: dict[str, Any]) -> None:
    """Append one invocation's wall time to ``timing.json`` (a resumed experiment has one entry per invocation)."""
    path = os.path.join(folder, "timing.json")
    runs = []
    if os.path.isfile(path):
        runs = read_json(path, "restore it (git checkout, where it is committed) or remove it: it only adds up the runs' time")
    with atomic_open(path) as f:
        json.dump([*runs, run], f, indent=2)
