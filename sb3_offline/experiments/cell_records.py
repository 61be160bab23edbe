"""What a run folder's finished cells recorded, as the results page tells it (:mod:`~sb3_offline.experiments.report`):
the time they took, the data they trained on (its level, and whether those were the pinned reference's bytes) and
the model arguments they trained with (and whether the packaged yml gives others now)."""

from __future__ import annotations

import json
import os
from typing import Any

from sb3_offline.datasets.references import reference_sha256
from sb3_offline.experiments.cell import Cell
from sb3_offline.experiments.integrity import differing_arguments, recorded_arguments


def times(folder: str, cells: list[dict]) -> str:
    """The cells' summed training time, and the wall time when timing.json covers every cell. Core-hours are the
    cells' CPU time (``cpu_seconds``) where they recorded it, and their wall time where they did not (older cells:
    on a shared machine that counts the time other work took); split into the offline and the online phase where
    every cell kept the switch's CPU time (``offline_cpu_seconds``)."""
    seconds = cpu = offline = 0.0
    without_cpu = finished = split = 0
    cells_dir = os.path.join(folder, "cells")
    for entry in os.listdir(cells_dir) if os.path.isdir(cells_dir) else []:
        path = os.path.join(folder, "cells", entry, "result.json")
        if os.path.isfile(path):
            with open(path) as f:
                result = json.load(f)
            finished += 1
            seconds += result["seconds"]
            cpu += result.get("cpu_seconds", result["seconds"])
            without_cpu += "cpu_seconds" not in result
            if result.get("offline_cpu_seconds") is not None:  # (counted only where every cell has cpu_seconds)
                offline += float(result["offline_cpu_seconds"])
                split += 1
    if without_cpu == finished:
        text = f"Time: {seconds / 60:.1f} min of training ({seconds / 3600:.2f} core-hours) over its finished cells"
    else:
        text = (f"Time: {cpu / 3600:.2f} core-hours of training (CPU time) over its finished cells, "
                f"{seconds / 60:.1f} min of their wall time")  # fmt: skip
        if without_cpu:
            text += f" ({without_cpu} of the {finished} cells predate CPU time: their wall time counts)"
        elif split == finished:  # offline-to-online cells that kept the switch's CPU time
            text += f" ({offline / 3600:.2f} of the core-hours offline, {(cpu - offline) / 3600:.2f} online)"
    timing = os.path.join(folder, "timing.json")
    if os.path.isfile(timing):
        with open(timing) as f:
            runs = json.load(f)
        if sum(r["cells_run"] for r in runs) == len(cells):
            how = sorted({"in one process" if r["jobs"] == 0 else f"{r['jobs']} cells at once" for r in runs})
            wall = sum(r["wall_seconds"] for r in runs)
            text += f", {wall / 60:.1f} min wall ({', '.join(how)})"
    return text + "."


def off_reference(folder: str, cells: list[dict]) -> dict[str, dict[str, list[str]]]:
    """For each pinned recipe dataset that finished ``cells`` of ``folder`` were trained on other bytes of than its
    pinned reference (each ``result.json``'s ``dataset_fingerprint``): their sha256 and the cells that have it. A
    cell on data from a behaviour trained locally (``make_dataset(..., train_behaviour=True)``) is not counted: that
    is other data by choice, and its fingerprint says so."""
    off: dict[str, dict[str, list[str]]] = {}
    for cell in cells:
        path = os.path.join(folder, "cells", Cell(**cell).name, "result.json")
        if not os.path.isfile(path):
            continue
        with open(path) as f:
            fingerprint = json.load(f).get("dataset_fingerprint") or {}
        dataset, sha = fingerprint.get("dataset"), fingerprint.get("sha256")
        local = fingerprint.get("behaviour") == "trained locally"
        reference = reference_sha256(dataset) if dataset and sha and not local else None
        if reference is not None and sha != reference:
            off.setdefault(dataset, {}).setdefault(sha, []).append(Cell(**cell).name)
    return off


def off_reference_lines(folder: str, cells: list[dict]) -> list[str]:
    """The section's warning, one paragraph per dataset, for cells on other bytes than its pinned reference
    (:func:`off_reference`); none when there are none."""
    lines = [f"**Not the published data:** {_count(sum(map(len, shas.values())), 'of its cells was', 'of its cells were')} "
             f"trained on bytes of `{d}` (sha256 {', '.join(s[:16] + '...' for s in sorted(shas))}) other than its "
             f"pinned reference's ({str(reference_sha256(d))[:16]}...), which a build of `{d}` writes today: their "
             f"numbers are of other data under that name. Rebuild the dataset (`sb3-offline collect --recipe "
             f"--dataset-id {d} --overwrite`), remove those cells ({', '.join(sorted(sum(shas.values(), [])))}) and "
             "run the command again."
             for d, shas in sorted(off_reference(folder, cells).items())]  # fmt: skip
    return [*lines, ""] if lines else []


def moved_arguments(folder: str, cells: list[dict]) -> dict[str, list[str]]:
    """The finished ``cells`` of ``folder`` whose model arguments as their ``result.json`` records them
    (``model_arguments``) are not what their settings give now, each with the keys that differ: a packaged yml entry
    they read has changed since they trained, and the command refuses them (the same comparison,
    :func:`~sb3_offline.experiments.integrity.recorded_arguments`). Cells that recorded none are not counted."""
    moved: dict[str, list[str]] = {}
    for cell in map(lambda c: Cell(**c), cells):
        path = os.path.join(folder, "cells", cell.name, "result.json")
        if not os.path.isfile(path):
            continue
        with open(path) as f:
            recorded = recorded_arguments(cell, json.load(f))
        if recorded is not None and (differ := differing_arguments(*recorded)):
            moved[cell.name] = differ
    return moved


def moved_arguments_lines(folder: str, cells: list[dict]) -> list[str]:
    """The section's note on cells trained under an earlier yml entry (:func:`moved_arguments`); none when there are
    none."""
    moved = moved_arguments(folder, cells)
    if not moved:
        return []
    keys = sorted({k for differ in moved.values() for k in differ})
    return [f"**Trained under an earlier yml entry:** {_count(len(moved), 'of its cells was', 'of its cells were')} "
            f"trained with other model arguments ({', '.join(f'`{k}`' for k in keys)}) than the packaged yml gives "
            f"{'it' if len(moved) == 1 else 'them'} now ({', '.join(sorted(moved))}). Their numbers are of the "
            "arguments each `result.json` records (`model_arguments`); the command, run again, refuses them "
            "(`git log -p sb3_offline/hyperparams` shows the change).", ""]  # fmt: skip


def _count(n: int, one: str, many: str) -> str:
    return f"{n} {one if n == 1 else many}"


def data_levels(folder: str, cells: list[dict]) -> list[str]:
    """Each dataset's own level, as the experiment's finished ``cells`` recorded it (``dataset_fingerprint``: its
    episodes and their mean return), one sentence per dataset."""
    levels: dict[str, dict[str, Any]] = {}
    for cell in cells:
        path = os.path.join(folder, "cells", Cell(**cell).name, "result.json")
        if os.path.isfile(path):
            with open(path) as f:
                fingerprint = json.load(f).get("dataset_fingerprint") or {}
            try:
                levels.setdefault(fingerprint["dataset"], {"episodes": int(fingerprint["n_episodes"]),
                                                           "steps": int(fingerprint["total_steps"]),
                                                           "mean": float(fingerprint["mean_return"])})  # fmt: skip
            except (KeyError, TypeError, ValueError):  # an older record, or none
                continue
    return [f"The data, `{d}`: {p['episodes']:,} episodes, {p['steps']:,} steps, mean episode return {p['mean']:.1f} "
            f"(each cell's `dataset_fingerprint`; where the dataset is on disk, `python scripts/data_returns.py {d}` "
            "prints it too)." for d, p in sorted(levels.items()) if p["mean"] == p["mean"]]  # fmt: skip
