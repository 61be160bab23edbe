"""A multi-seed experiment runner: one cell per (algorithm, env or dataset, seed), run on local processes.

A run folder holds ``experiment.json`` (what was asked), ``cells/<cell>/`` (each finished cell: ``evaluations.npz``
in SB3's EvalCallback format, ``model.zip``, the trained model, and ``result.json``), ``results.json`` (the
statistics across seeds, from :mod:`sb3_offline.experiments.metrics`) and ``timing.json`` (each invocation's wall
time). A cell is written in a temporary folder and moved in when it ends, so a run killed part way loses at most the
cells in progress, and running the same command again skips the finished cells.

Cells run in parallel on local processes (``jobs``, default: the number of cores), each with one torch thread, so
that the pool keeps the cores busy without oversubscribing them.

This module is the driver; the jobs it drives each have their own: the cell and its arguments
(:mod:`~sb3_offline.experiments.cell`), training it (:mod:`~sb3_offline.experiments.training`), the order and the
processes it runs on (:mod:`~sb3_offline.experiments.scheduling`), the run folder (:mod:`~sb3_offline.experiments.store`)
and what may be added to it (:mod:`~sb3_offline.experiments.integrity`).
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import sys
import time
from collections.abc import Collection
from concurrent.futures import FIRST_COMPLETED, wait
from dataclasses import asdict, replace
from typing import Any

import numpy as np

from sb3_offline.experiments.cell import Cell, finished
from sb3_offline.experiments.integrity import check_same_cells, check_same_data, check_stored_data
from sb3_offline.experiments.metrics import center_interval, summary
from sb3_offline.experiments.scheduling import interrupts_end_workers, longest_first, run_on_ray, seed_groups, worker_pool
from sb3_offline.experiments.store import (
    DRAIN_FILE,
    LOCK_FILE,
    checkpoint_folder,
    clean_finished_checkpoints,
    clean_killed_cells,
    evaluation_rule,
    read_cell_json,
    record_timing,
    replica_to_resume,
    rerun_fix,
    store_cell,
)
from sb3_offline.experiments.training import batched_algos, train_cell, train_group
from sb3_offline.files import Drained, atomic_open, exclusive_use, read_npz


def store_and_clean(folder: str, cell: Cell, output: dict[str, Any], cells: list[Cell] | None = None) -> dict[str, Any]:
    """:func:`store_cell`, then the cell's checkpoints go: the finished cell supersedes them. ``cells``: the
    experiment's, whose finished ones the new cell's data must match (:func:`check_stored_data`)."""
    check_stored_data(folder, cells or [], cell, output["result"])
    result = store_cell(folder, cell, output)
    shutil.rmtree(checkpoint_folder(folder, cell), ignore_errors=True)
    return result


def run_experiment(
    cells: list[Cell],
    folder: str,
    jobs: int | None = None,
    progress: bool = True,
    ray_address: str | None = None,
    command: str | None = None,
    reference: float | None = None,
    checkpoint_freq: int = 0,
    batch_seeds: bool | Collection[str] = False,
) -> dict[str, Any]:
    """Run the cells that are not finished yet in ``folder``, ``jobs`` at a time on local processes (0: in this
    process) or as Ray tasks (``ray_address``), then write ``results.json``. Returns the results; raises
    :class:`Drained` when a drain request (:data:`DRAIN_FILE` in ``folder``) stopped it before every cell had finished.

    ``batch_seeds``: the unfinished cells that differ only by their seed (offline protocol) train
    side by side, one group per job (:func:`train_cells_together`), with one checkpoint for the whole group in
    ``folder/checkpoints/<algo>__<data>__seeds<s1-s2-...>/``; a collection of algorithm names: only theirs, the
    others' seeds one by one (on a CPU, batching costs CQL time on HalfCheetah's shapes: ``docs/guide/seeds.md``).

    ``checkpoint_freq`` > 0: each running cell saves a checkpoint every that many timesteps in
    ``folder/checkpoints/<cell>/`` and a rerun goes on from there (on Ray, the nodes must see ``folder``).

    ``command``: the command line that made the experiment, kept in ``experiment.json`` (the CLI gives it).
    ``reference``: a fixed reference return of the env, for the regret against it (``reference_regret``)."""
    made = not os.path.exists(folder)
    os.makedirs(folder, exist_ok=True)
    try:
        return _locked_run(cells, folder, jobs, progress, ray_address, command, reference, checkpoint_freq, batch_seeds)
    finally:
        if made and not os.listdir(folder):  # refused before anything was written: no empty folder left either
            os.rmdir(folder)


def _locked_run(cells, folder, jobs, progress, ray_address, command, reference, checkpoint_freq, batch_seeds):
    # SIGTERM raises from here on, so that the lock goes whatever ends the run
    with interrupts_end_workers(), exclusive_use(os.path.join(folder, LOCK_FILE), f"the run folder {folder}") as taken:
        if taken:  # a drain request is for the run it was made to: not this one (an outer holder removed its own)
            with contextlib.suppress(FileNotFoundError):
                os.remove(os.path.join(folder, DRAIN_FILE))
        return _run_experiment(cells, folder, jobs, progress, ray_address, command, reference, checkpoint_freq,
                               batch_seeds)  # fmt: skip


def _run_experiment(cells, folder, jobs, progress, ray_address, command, reference, checkpoint_freq, batch_seeds):
    started = time.time()
    rule = evaluation_rule(folder)
    cells = [replace(c, evaluation=rule) for c in cells]
    clean_killed_cells(folder)
    clean_finished_checkpoints(folder, cells)
    check_same_data(folder, cells)
    check_same_cells(folder, cells)
    with atomic_open(os.path.join(folder, "experiment.json")) as f:  # a refused command leaves the record as it was
        json.dump({"command": command, "reference": reference, "evaluation": rule, "cells": [asdict(c) for c in cells]},
                  f, indent=2)  # fmt: skip
    todo = [c for c in cells if not finished(folder, c)]
    jobs = (os.cpu_count() or 1) if jobs is None else jobs
    done = len(cells) - len(todo)

    last = [""]

    def report(running: int) -> None:
        line = f"cells: {done} done, {running} running, {len(cells) - done - running} left"
        if progress and line != last[0]:
            print(line, file=sys.stderr, flush=True)
            last[0] = line

    report(0)

    drain = os.path.join(folder, DRAIN_FILE)

    def store_group(group: list[Cell], outputs: list[dict[str, Any]]) -> None:
        nonlocal done
        for cell, output in zip(group, outputs):
            store_and_clean(folder, cell, output, cells)
            done += 1
        clean_finished_checkpoints(folder, cells)  # a group's, once all its seeds are in (together or alone)

    if batch_seeds:  # one task per group of seeds, each task's cells stored as one
        # (the folder made absolute here: a Ray worker's working directory may be another)
        tasks = [(train_group, (g, os.path.abspath(folder), checkpoint_freq), g)
                 for g in seed_groups(todo, folder, batched_algos(batch_seeds))]  # fmt: skip
    else:
        tasks = [(train_cell, (c, checkpoint_folder(folder, c), checkpoint_freq, replica_to_resume(folder, c)), [c])
                 for c in todo]  # fmt: skip
    if (jobs > 1 or ray_address is not None) and len(tasks) > 1:  # the longest first (one worker: the command's order)
        tasks = longest_first(tasks, folder, cells)
    _run_tasks(tasks, drain, jobs, ray_address, store_group, report)
    report(0)
    if done < len(cells) and os.path.exists(drain):
        record_timing(folder, {"cells_run": done - (len(cells) - len(todo)), "jobs": jobs, "ray": ray_address is not None,
                                "wall_seconds": round(time.time() - started, 1), "drained": True})  # fmt: skip
        raise Drained(f"stopped as {drain} asked: {done} of {len(cells)} cells finished; the same command goes on")
    results = collect_results(cells, folder, reference)
    with atomic_open(os.path.join(folder, "results.json")) as f:
        json.dump(results, f, indent=2)
    record_timing(folder, {"cells_run": len(todo), "jobs": jobs, "ray": ray_address is not None,
                            "wall_seconds": round(time.time() - started, 1)})  # fmt: skip
    return results


def _run_tasks(tasks: list[tuple[Any, tuple, list[Cell]]], drain: str, jobs: int, ray_address: str | None, store,
               report) -> None:  # fmt: skip
    """Each task (``(function, arguments, cells)``: a cell, or with ``--batch-seeds`` a group of seeds) as a Ray task
    (``ray_address``), in this process (``jobs`` 0) or on a pool of ``jobs`` local processes, handed out as workers
    free up so that a drain request (the file ``drain``) starts no new one. ``store(cells, outputs)`` as each ends;
    ``report(running)`` says how many cells are running."""
    if ray_address is not None:
        if tasks:
            left = sum(len(group) for _, _, group in tasks)

            def store_and_report(group: list[Cell], outputs: list[dict[str, Any]]) -> None:
                nonlocal left
                store(group, outputs)
                left -= len(group)
                report(min(jobs or 1, left))

            run_on_ray(tasks, drain, ray_address, jobs or 1, store_and_report)
    elif jobs == 0:
        with interrupts_end_workers():
            for function, arguments, group in tasks:
                if os.path.exists(drain):
                    break
                report(len(group))
                outputs = function(*arguments)
                store(group, outputs if isinstance(outputs, list) else [outputs])  # (a group's task: a list)
    elif tasks:
        with worker_pool(min(jobs, len(tasks))) as pool:
            pending: dict[Any, list[Cell]] = {}
            while tasks or pending:
                # Submitted as workers free up, not all at once: a drain request then starts nothing new.
                while tasks and len(pending) < jobs and not os.path.exists(drain):
                    function, arguments, group = tasks.pop(0)
                    pending[pool.submit(function, *arguments)] = group
                report(sum(len(g) for g in pending.values()))
                if not pending:
                    break
                finished_now, _ = wait(pending, timeout=5.0, return_when=FIRST_COMPLETED)
                for future in finished_now:
                    group = pending.pop(future)
                    # a failed cell stops the experiment with its error (the others' checkpoints stay)
                    outputs = future.result()
                    store(group, outputs if isinstance(outputs, list) else [outputs])


def collect_results(cells: list[Cell], folder: str, reference: float | dict[str, float] | None = None) -> dict[str, Any]:
    """Per (algorithm, env or dataset): the curves of every seed, and their statistics across seeds (with the regret
    against ``reference``, a fixed return for the env, when given: one for all, or per evaluation env id)."""
    groups: dict[tuple[str, str], list[Cell]] = {}
    for cell in cells:  # one group per algorithm and setting (a selection grid's variants apart)
        algo = cell.label
        groups.setdefault((algo, cell.dataset or cell.env or ""), []).append(cell)
    out: dict[str, Any] = {}
    for (algo, target), members in sorted(groups.items()):
        curves, timesteps, finals, normalized, env_ids = [], None, [], [], []
        for cell in sorted(members, key=lambda c: c.seed):
            evaluations = read_npz(os.path.join(folder, "cells", cell.name, "evaluations.npz"), rerun_fix(folder, cell))
            curves.append(evaluations["results"].mean(axis=1))
            timesteps = evaluations["timesteps"].tolist()
            result = read_cell_json(folder, cell)
            # (``final_*``: the keys of cells finished before one training path summed up every run)
            finals.append(result["mean_return"] if "mean_return" in result else result["final_mean_return"])
            normalized.append(result.get("normalized_score", result.get("final_normalized_score")))
            env_ids.append(result.get("env_id"))
        length = min(len(c) for c in curves)
        scores = np.array([c[:length] for c in curves])
        # The study's regret sums over the online evaluation points: after the offline steps, when there are some.
        offline = members[0].hyperparams.get("offline_steps", 0) if members[0].protocol == "offline-to-online" else 0
        online_from = int(np.sum(np.asarray(timesteps[:length]) <= offline)) if offline else 0
        entry = {"algo": algo, "target": target, "env_id": env_ids[0],
                 "seeds": [c.seed for c in sorted(members, key=lambda c: c.seed)], "timesteps": timesteps[:length],
                 "final_returns": finals, "regret_from_timestep": offline,
                 **summary(scores, online_from=online_from,
                           reference=reference.get(env_ids[0]) if isinstance(reference, dict) else reference)}  # fmt: skip
        if all(v is not None for v in normalized):
            entry["final_normalized_iqm"] = center_interval(normalized)
        out[f"{algo}/{target}"] = entry
    return out
