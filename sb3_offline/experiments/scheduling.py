"""Where and in which order the cells run: which seeds train side by side (:func:`seed_groups`), the longest work
first (:func:`longest_first`, from the rates the finished cells measured), on a pool of one-thread local processes
(:func:`worker_pool`) or as Ray tasks (:func:`run_on_ray`); SIGTERM to the driver ends its workers as Ctrl-C does
(:func:`interrupts_end_workers`), and a killed driver's workers exit by themselves."""

from __future__ import annotations

import contextlib
import json
import multiprocessing
import os
import signal
import threading
import time
from collections.abc import Collection
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import torch as th

from sb3_offline.experiments.cell import Cell
from sb3_offline.experiments.store import group_checkpoints, model_step, resume_point
from sb3_offline.experiments.training import batchable, same_but_seed


def seed_groups(cells: list[Cell], folder: str | None = None,
                algos: Collection[str] | None = None) -> list[list[Cell]]:  # fmt: skip
    """The cells to train side by side: those that differ only by their seed, in their order (a cell that the
    batched path does not take, or with ``algos`` of another algorithm, is a group of its own).

    ``folder``: the run folder, whose checkpoints decide first, so that none is passed over: each cell goes on from
    its newest state (:func:`resume_point`). A group checkpoint that holds the newest state of each of its seeds, all
    among ``cells``, makes its group again, in its order; a cell whose newest state is a checkpoint of its own (it
    ran without ``--batch-seeds``), or a replica whose group cannot be made again (some of its seeds finished, went
    on alone, or are not asked for), trains alone from it."""
    by_name = {c.name: c for c in cells}
    groups: dict[tuple, list[Cell]] = {}
    placed: set[str] = set()
    if folder is not None:
        points = {c.name: resume_point(folder, c) for c in cells}
        newest_first = sorted(group_checkpoints(folder), key=lambda g: -model_step(g[1]))
        for path, latest, seeds in newest_first:
            names = [f"{os.path.basename(path).rpartition('__seeds')[0]}__seed{s}" for s in seeds]
            if all(n in by_name and n not in placed and (points[n] or ("", ""))[1] == latest for n in names) and (
                batchable(by_name[names[0]], algos)  # an algorithm no longer asked to batch: each seed goes on alone
            ):
                groups[("checkpoint", path)] = [by_name[n] for n in names]
                placed.update(names)
        for cell in cells:
            if cell.name not in placed and points[cell.name] is not None:
                groups[("alone", cell.name)] = [cell]
                placed.add(cell.name)
    for cell in cells:
        if cell.name not in placed:
            key = same_but_seed(cell) if batchable(cell, algos) else ("alone", cell.name)
            groups.setdefault(key, []).append(cell)
    return list(groups.values())


def _exit_with_parent(parent: int, every: float = 0.5) -> None:
    """Exit this process as soon as its parent is gone (re-parented: a killed driver's workers must not live on)."""
    while True:
        time.sleep(every)
        if os.getppid() != parent:
            os._exit(1)


def _one_thread_worker() -> None:
    """A pool worker's start: one torch thread, and a watch on the driver (see :func:`_exit_with_parent`)."""
    os.environ["OMP_NUM_THREADS"] = "1"
    th.set_num_threads(1)
    threading.Thread(target=_exit_with_parent, args=(os.getppid(),), daemon=True, name="parent-watch").start()


class Interrupted(KeyboardInterrupt):
    """SIGTERM (or SIGINT) to an experiment's driver: its workers are ended and the run folder stays resumable."""


@contextlib.contextmanager
def interrupts_end_workers():
    """SIGTERM raises :class:`Interrupted` in the driver (as Ctrl-C raises KeyboardInterrupt), so that the code that
    runs the workers ends them on the way out. A no-op outside the main thread."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum, frame):
        raise Interrupted(f"signal {signum}")

    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def end_pool(pool: ProcessPoolExecutor) -> None:
    """Stop a process pool now: its running tasks are killed, not waited for (their cells resume later)."""
    processes = list((getattr(pool, "_processes", None) or {}).values())
    for process in processes:
        with contextlib.suppress(Exception):
            process.terminate()
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        with contextlib.suppress(Exception):
            process.join(5)
            if process.is_alive():
                process.kill()


@contextlib.contextmanager
def worker_pool(jobs: int):
    """A pool of ``jobs`` spawned one-thread processes that all end with the block, whatever ends it: an error, Ctrl-C
    or SIGTERM kills the running tasks (see :func:`end_pool`); a killed driver's workers exit by themselves."""
    context = multiprocessing.get_context("spawn")
    pool = ProcessPoolExecutor(max_workers=jobs, mp_context=context, initializer=_one_thread_worker)
    try:
        with interrupts_end_workers():
            yield pool
    except BaseException:
        end_pool(pool)
        raise
    pool.shutdown(wait=True)


def seconds_per_step(folder: str, cells: list[Cell], processor: str | None = None) -> dict[tuple[str, ...], float]:
    """The seconds a timestep took in the finished cells of ``cells`` in the run folder ``folder``, keyed by (protocol,
    algorithm, label), by (protocol, algorithm), and by (protocol, algorithm, label, target, seeds side by side: 1 for a
    cell trained alone): under each key the mean of its cells' CPU time a step where any recorded it, else of their
    wall time (older cells; on a shared machine it counts other work too). A cell trained in a group of seeds records
    its share of the group's time. With ``processor``, only the cells that recorded it (:func:`this_processor`)."""
    spent: dict[tuple[str, ...], tuple[list[float], list[float]]] = {}
    for cell in cells:
        try:
            with open(os.path.join(folder, "cells", cell.name, "result.json")) as f:
                result = json.load(f)
            if processor is not None and result.get("processor") != processor:
                continue
            steps = max(int(result.get("timesteps") or cell.steps), 1)
            kind = 0 if "cpu_seconds" in result else 1
            value = float(result["cpu_seconds"] if kind == 0 else result["seconds"]) / steps
            way = rate_key(cell, len(result.get("batched_with") or ()) or 1)
        except (OSError, ValueError, KeyError, TypeError, AttributeError):
            continue
        for key in ((cell.protocol, cell.algo, cell.variant), (cell.protocol, cell.algo), way):
            spent.setdefault(key, ([], []))[kind].append(value)
    return {key: sum(cpu or wall) / len(cpu or wall) for key, (cpu, wall) in spent.items()}


def rate_key(cell: Cell, group_size: int = 1) -> tuple[Any, ...]:
    """The most specific key of :func:`seconds_per_step`: a cell's label and target, and how it trains
    (``group_size`` seeds side by side, 1 alone)."""
    return (cell.protocol, cell.algo, cell.variant, cell.dataset or cell.env or "", group_size)


def work_left(folder: str, cell: Cell, rates: dict[tuple[str, ...], float]) -> float:
    """The seconds ``cell`` still needs, estimated: its timesteps after its newest checkpoint (:func:`resume_point`:
    its own or its replica's in a group) at its rate in ``rates`` (:func:`seconds_per_step`): its label's, else its
    algorithm's, else the mean of the folder's algorithms (1 s a step when the folder has none: steps alone decide)."""
    point = resume_point(folder, cell)
    left = cell.steps - ((model_step(point[1]) or 0) if point is not None else 0)
    rate = rates.get((cell.protocol, cell.algo, cell.variant), rates.get((cell.protocol, cell.algo)))
    if rate is None:
        per_algo = [value for key, value in rates.items() if len(key) == 2]
        rate = sum(per_algo) / len(per_algo) if per_algo else 1.0
    return max(left, 0) * rate


def longest_first(tasks: list[tuple[Any, tuple, list[Cell]]], folder: str,
                  cells: list[Cell]) -> list[tuple[Any, tuple, list[Cell]]]:  # fmt: skip
    """``tasks`` (each training a group of cells) seed by seed as the command gave them, and within each seed (the
    tasks whose cells share a target and a first seed) by the work they have left (:func:`work_left`), the most first,
    ties in their order. A run cut short still has every algorithm's first seeds, and on several workers the last
    seed's long cells no longer start last beside idle workers."""
    rates = seconds_per_step(folder, cells)
    blocks: dict[tuple[Any, int], int] = {}
    keys = []
    for i, (_, _, group) in enumerate(tasks):
        block = blocks.setdefault((group[0].dataset or group[0].env, min(c.seed for c in group)), len(blocks))
        keys.append((block, -sum(work_left(folder, c, rates) for c in group), i))
    return [tasks[i] for _, _, i in sorted(keys)]


def run_on_ray(tasks: list[tuple[Any, tuple, list[Cell]]], drain: str, address: str, jobs: int, store) -> None:
    """Each task (a cell, or with ``--batch-seeds`` a group of seeds: ``(function, arguments, cells)``) as a Ray task
    of one CPU (one torch thread); the driver stores the outputs as they come (``store(cells, outputs)``).

    ``address``: ``"auto"`` (the cluster this machine belongs to), a ``ray://`` URL, or ``"local"`` (start a local
    instance of ``jobs`` CPUs, as the tests do). Tasks are handed out as the cluster's CPUs free up (at most as many
    at once as it has, or ``jobs`` when that is more), so that a drain request (the file ``drain``) starts no new
    one."""
    try:
        import ray
    except ImportError as e:
        raise ImportError("--ray-address needs Ray: pip install 'sb3-offline[ray]'") from e
    started = not ray.is_initialized()
    # ray.init installs its own SIGTERM handler and leaves it after ray.shutdown(): the process would then ignore a
    # plain kill. The handlers are put back when the instance this function started is shut down.
    handlers = {sig: signal.getsignal(sig) for sig in (signal.SIGTERM, signal.SIGINT)}
    if started:
        runtime = {"env_vars": {"OMP_NUM_THREADS": "1"}}
        if address == "local":
            ray.init(num_cpus=jobs, include_dashboard=False, log_to_driver=False, runtime_env=runtime)
        else:
            ray.init(address=address, log_to_driver=False, runtime_env=runtime)
    try:
        remotes: dict[Any, Any] = {}
        waiting, pending = list(tasks), {}
        while waiting or pending:
            at_once = max(jobs, int(ray.cluster_resources().get("CPU", 0)))  # (a cluster that scales grows it)
            while waiting and len(pending) < at_once and not os.path.exists(drain):
                function, arguments, group = waiting.pop(0)
                if function not in remotes:  # (one remote function each: made once, exported once)
                    remotes[function] = ray.remote(num_cpus=1)(function)
                pending[remotes[function].remote(*arguments)] = group
            if not pending:
                break
            ready, _ = ray.wait(list(pending), num_returns=1, timeout=5.0)
            for ref in ready:
                group = pending.pop(ref)
                output = ray.get(ref)
                store(group, output if isinstance(output, list) else [output])  # (a group's task: a list)
    finally:
        if started:
            ray.shutdown()
            if threading.current_thread() is threading.main_thread():  # signal.signal works only there
                for sig, handler in handlers.items():
                    if handler is not None:
                        signal.signal(sig, handler)
