"""``--plan``: an experiment's cells and what they will cost on this machine, measured, before anything runs.

A cell still to run costs its timesteps after its newest mid-cell checkpoint. Where the run folder has finished cells
of the same label (algorithm and variant) on the same target, trained the same way (alone, or in a group of as many
seeds), on this processor (:func:`~sb3_offline.experiments.training.this_processor`: cells of another, or from before
processors were recorded, are not counted), their CPU time a timestep is the rate: measured over whole cells, their
evaluations in it. Else the plan
times a short run of the cell's own model on one torch thread (a few warm-up steps, then ``n`` timed steps in each
phase the cell has), and one evaluation step of its policy in the evaluation env, by the process's CPU time (what a
cell records: a plan beside a running campaign does not count the time it waits for a core, only what sharing the
caches and memory costs), and the cell costs its steps at those rates plus its evaluations at the env's longest
episode (an upper bound: early episodes often end sooner). The cells still to run and the finished ones are told
apart, a finished one with what it took. With ``batch_seeds`` (``--batch-seeds``), each group of seeds still to run
and not yet measured by the folder is timed as it will train, side by side
(:class:`~sb3_offline.common.seed_batch.SeedBatch`), and each of its cells costs its share of the group's steps.
"""

from __future__ import annotations

import dataclasses
import json
import os
import time
from collections.abc import Collection
from typing import Any

import numpy as np
import torch as th

from sb3_offline.common.seed_batch import NotBatchable, SeedBatch
from sb3_offline.datasets.on_disk import dataset_exists
from sb3_offline.experiments.cell import Cell, finished, model_arguments
from sb3_offline.experiments.integrity import check_same_cells
from sb3_offline.experiments.scheduling import rate_key, seconds_per_step, seed_groups
from sb3_offline.experiments.store import model_step, resume_point
from sb3_offline.experiments.training import _build, _envs, batchable, batched_algos, this_processor


def _timed_learn(model: Any, steps: int) -> float:
    start = time.process_time()
    model.learn(steps, reset_num_timesteps=False)
    return (time.process_time() - start) / steps


def measure_rates(cell: Cell, steps: int = 100, warmup: int = 20) -> dict[str, float]:
    """CPU seconds per timestep of ``cell``'s model in each of its phases (``offline``, ``online``) and per step of a
    deterministic evaluation (``evaluation``), on this process's torch threads."""
    rates: dict[str, float] = {}
    if cell.protocol == "offline-to-online":  # one model through both phases: offline_steps = warmup + steps
        hyperparams = {**cell.hyperparams, "offline_steps": warmup + steps}
        probe = dataclasses.replace(cell, steps=2 * (warmup + steps), hyperparams=hyperparams)
    else:
        probe = dataclasses.replace(cell, steps=warmup + steps)
    train_env, eval_env = _envs(probe)
    model = _build(probe, train_env, eval_env.spec.id if eval_env.spec is not None else cell.env)
    model.learn(warmup)
    phase = "online" if cell.protocol == "uniform" else "offline"
    rates[phase] = _timed_learn(model, steps)
    if cell.protocol == "offline-to-online":
        model.learn(warmup, reset_num_timesteps=False)
        rates["online"] = _timed_learn(model, steps)
    obs, _ = eval_env.reset(seed=0)
    start, n = time.process_time(), 0
    while n < steps:
        action, _ = model.predict(obs, deterministic=True)
        obs, _, terminated, truncated, _ = eval_env.step(np.asarray(action))
        n += 1
        if terminated or truncated:
            obs, _ = eval_env.reset()
    rates["evaluation"] = (time.process_time() - start) / n
    return rates


def measure_batched_rate(cells: list[Cell], steps: int = 100, warmup: int = 20,
                         rounds: int = 4) -> tuple[float, float] | None:  # fmt: skip
    """CPU seconds per timestep of each of ``cells`` (a group of seeds) trained side by side (the group's time per
    offline step over its size), and of the first of them trained alone: ``(side by side, alone)``. The two are
    timed in alternating rounds (alone, side by side, alone, ...; ``steps`` in all each way, rounded down to whole
    rounds), so that a change of the machine's load while it measures weighs on both alike. ``None`` when
    ``SeedBatch`` cannot stack the models (they train one by one)."""
    def build(cell: Cell) -> Any:
        probe = dataclasses.replace(cell, steps=warmup + steps)
        train_env, eval_env = _envs(probe)
        return _build(probe, train_env, eval_env.spec.id if eval_env.spec is not None else cell.env)

    try:
        batch = SeedBatch.of_models([build(cell) for cell in cells])
    except NotBatchable:
        return None
    alone = build(cells[0])
    batch.learn(warmup)
    alone.learn(warmup)
    rounds = max(min(rounds, steps), 1)
    chunk = max(steps // rounds, 1)
    alone_rates, together_rates = [], []
    for _ in range(rounds):
        alone_rates.append(_timed_learn(alone, chunk))
        together_rates.append(_timed_learn(batch, chunk))
    return sum(together_rates) / rounds / len(cells), sum(alone_rates) / rounds


def cell_seconds(cell: Cell, rates: dict[str, float], episode_steps: int, start: int = 0) -> float:
    """The estimated seconds of one cell at ``rates`` (see :func:`measure_rates`), from timestep ``start`` on (a
    mid-cell checkpoint's step: what is done before it, evaluations included, costs nothing)."""
    offline = min(cell.steps, int(cell.hyperparams.get("offline_steps", 0))) if cell.protocol == "offline-to-online" else 0
    if cell.protocol in ("offline", "select"):
        offline = cell.steps
    start = min(max(start, 0), cell.steps)
    freq = max(cell.eval_freq, 1)
    # one evaluation every eval_freq steps and a last one at the end when it falls between them (none at step 0);
    # a checkpoint's step has had its own
    evaluations = -(-cell.steps // freq) - start // freq if start < cell.steps else 0
    # select: FQE fitted at every candidate, taken at the cell's own offline rate (an upper bound: one critic)
    fqe = cell.options.get("fqe_steps", 0) * evaluations if cell.protocol == "select" else 0
    return (
        (max(offline - start, 0) + fqe) * rates.get("offline", 0.0)
        + (cell.steps - max(offline, start)) * rates.get("online", 0.0)
        + evaluations * cell.eval_episodes * episode_steps * rates["evaluation"]
    )


def online_probe(cell: Cell, env_id: str) -> Cell:
    """The uniform protocol's cell that stands in for ``cell`` (offline-to-online) while its dataset is not made: the
    model ``cell`` will train (SAC-N for ``sac``), with the hyperparameters it will get (the yml's entry for its data
    or env, and its own on top), learning online in ``env_id``, with no observation statistics (they come from the
    dataset). Its networks and its per-step work are the cell's; an env step stands in for each sampled offline
    batch."""
    _, params = model_arguments(cell, env_id)
    for key in ("offline_steps", "online_steps", "normalize_observations"):  # no dataset: no statistics either
        params.pop(key, None)
    algo = "sacn" if cell.algo in ("sac", "sacn") else cell.algo
    return Cell("uniform", algo, cell.seed, cell.steps, env=env_id, hyperparams=params)


def plan(cells: list[Cell], folder: str, steps: int = 100, env_id: str | None = None,
         batch_seeds: bool | Collection[str] = False) -> dict[str, Any]:  # fmt: skip
    """The plan of an experiment: per cell its estimate (and whether it is finished in ``folder``), and the total
    core-hours of the cells still to run.

    A cell still to run costs its timesteps after its newest mid-cell checkpoint (:func:`resume_point`). Their rate
    is what the folder's finished cells of its label, on its target, trained the same way and on this processor,
    took a timestep (:func:`seconds_per_step` under :func:`rate_key`: their CPU time, their evaluations in it) where
    it has any, else a measurement: each (protocol, algorithm, target) that needs one is measured once, and with
    ``batch_seeds`` each group of seeds still to run once per group size (a collection of algorithm names: only
    theirs are grouped, as the runner groups them). A finished cell shows what it took. For each group measured,
    ``side_by_side`` gives its rate a seed and a seed's alone, timed in alternating rounds, and their ratio
    (``speedup``: above 1, batching pays on this machine).

    A cell whose dataset is not made yet (an offline-to-online source) is measured online on ``env_id``, on the model
    it will train (:func:`online_probe`), for both phases: an upper bound, as an offline step makes no env step."""
    check_same_cells(folder, cells)  # a plan that counts a cell of other settings as done would be wrong too
    th.set_num_threads(1)
    processor = this_processor()
    took = seconds_per_step(folder, cells, processor)
    done = {cell.name: finished(folder, cell) for cell in cells}
    # how each cell still to run will train: in a group of seeds side by side (its size), or alone (1), as the runner
    # makes the groups (checkpoints first)
    size = {cell.name: 1 for cell in cells}
    algos = batched_algos(batch_seeds)
    groups = seed_groups([c for c in cells if not done[c.name]], folder, algos) if batch_seeds else []
    for group in (g for g in groups if len(g) > 1 and batchable(g[0], algos)):
        size.update({c.name: len(group) for c in group})

    def known(cell: Cell) -> float | None:  # the rate of the folder's finished cells of its label, target and way
        return took.get(rate_key(cell, size[cell.name]))

    measured: dict[tuple[str, str, str], tuple[dict[str, float], int]] = {}
    # per (label, data, group size): each seed's offline rate side by side, and a seed's alone in the same rounds
    group_rates: dict[str, tuple[float, float] | None] = {}
    batched: dict[str, float] = {}  # a cell still to run, in a group of seeds -> that rate
    for group in (g for g in groups if size[g[0].name] > 1 and any(known(c) is None for c in g)):
        first = group[0]
        key = f"{first.protocol}/{first.label}/{first.dataset}/{len(group)} seeds side by side"
        if key not in group_rates:
            group_rates[key] = measure_batched_rate(group, steps)
        if group_rates[key] is not None:
            batched.update({c.name: group_rates[key][0] for c in group})
    rows = []
    for cell in cells:
        row: dict[str, Any] = {"cell": cell.name, "steps": cell.steps, "done": done[cell.name]}
        if done[cell.name]:
            row["seconds"] = took_by(folder, cell)
            rows.append(row)
            continue
        point = resume_point(folder, cell)
        start = (model_step(point[1]) or 0) if point is not None else 0
        if start:
            row["from_step"] = start
        if known(cell) is not None:
            row["seconds"] = round(max(cell.steps - start, 0) * known(cell), 1)
            row["rate"] = "finished cells"
            rows.append(row)
            continue
        # a variant (a selection grid's point, an --ablate change) may cost otherwise: each is measured on its own
        key = (cell.protocol, cell.label, cell.dataset or cell.env or "")
        if key not in measured:
            probe = cell
            if cell.dataset is not None and not dataset_exists(cell.dataset) and env_id is not None:
                probe = online_probe(cell, env_id)
            _, eval_env = _envs(probe)
            limit = eval_env.spec.max_episode_steps if eval_env.spec is not None else None
            rates = measure_rates(probe, steps)
            if probe is not cell:
                rates["offline"] = rates["online"]
            measured[key] = (rates, int(limit or 1000))
        rates, episode_steps = measured[key]
        if cell.name in batched:
            rates = {**rates, "offline": batched[cell.name]}
        row["seconds"] = round(cell_seconds(cell, rates, episode_steps, start), 1)
        row["rate"] = "measured"
        rows.append(row)
    todo = sum(r["seconds"] for r in rows if not r["done"])
    side_by_side = {}
    for key, rates in group_rates.items():
        if rates is not None and rates[0] > 0:
            together, alone = rates
            side_by_side[key] = {"alone": alone, "side_by_side": together, "speedup": round(alone / together, 2)}
    return {
        "folder": os.path.abspath(folder),
        "processor": processor,
        "cells": rows,
        "rates": {**{"/".join(k): v[0] for k, v in measured.items()},
                  **{k: {"offline": r[0]} for k, r in group_rates.items() if r is not None},
                  **{_label(k): {"step": r} for k, r in took.items() if len(k) == 5}},
        **({"side_by_side": side_by_side} if side_by_side else {}),
        "cells_to_run": sum(not r["done"] for r in rows),
        "core_hours": round(todo / 3600, 2),
    }


def _label(key: tuple[Any, ...]) -> str:
    protocol, algo, variant, target, group_size = key
    name = f"{algo}[{variant}]" if variant else algo
    way = f", {group_size} seeds side by side" if group_size > 1 else ""
    return f"{protocol}/{name}/{target} (finished cells{way})"


def took_by(folder: str, cell: Cell) -> float | None:
    """The seconds a finished cell took: its CPU time where it recorded it, else its wall time (``None`` when its
    result gives neither)."""
    try:
        with open(os.path.join(folder, "cells", cell.name, "result.json")) as f:
            result = json.load(f)
        return round(float(result["cpu_seconds"] if result.get("cpu_seconds") is not None else result["seconds"]), 1)
    except (OSError, ValueError, KeyError, TypeError):
        return None


def source_plan(env_id: str, sources: tuple[str, ...], steps: int, eval_freq: int, eval_episodes: int) -> dict[str, Any]:
    """The estimate of an offline-to-online experiment's source runs (online, measured as the uniform protocol's steps
    of the same algorithm: one env step and one gradient step each)."""
    seconds = 0.0
    for algo in sources:
        cell = Cell("uniform", algo, 0, steps, env=env_id, eval_freq=eval_freq, eval_episodes=eval_episodes)
        _, eval_env = _envs(cell)
        limit = int((eval_env.spec.max_episode_steps if eval_env.spec is not None else None) or 1000)
        seconds += cell_seconds(cell, measure_rates(cell), limit)
    return {"sources": list(sources), "steps": steps, "core_hours": round(seconds / 3600, 2)}
