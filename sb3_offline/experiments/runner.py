"""A multi-seed experiment runner: one cell per (algorithm, env or dataset, seed), run on local processes.

A run folder holds ``experiment.json`` (what was asked), ``cells/<cell>/`` (each finished cell: ``evaluations.npz``
in SB3's EvalCallback format, ``model.zip``, the trained model, and ``result.json``), ``results.json`` (the
statistics across seeds, from :mod:`sb3_offline.experiments.metrics`) and ``timing.json`` (each invocation's wall
time). A cell is written in a temporary folder and moved in when it ends, so a run killed part way loses at most the
cells in progress, and running the same command again skips the finished cells.

Cells run in parallel on local processes (``jobs``, default: the number of cores), each with one torch thread, so
that the pool keeps the cores busy without oversubscribing them.
"""

from __future__ import annotations

import contextlib
import json
import os
import pickle
import re
import shutil
import signal
import sys
import threading
import time
import zipfile
import zlib
from collections.abc import Collection
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import numpy as np

from sb3_offline.files import (
    Drained,
    atomic_open,
    damaged,
    exclusive_use,
    pid_alive,
    read_json,
    read_npz,
    temp_tag,
    writer_pid,
)
from sb3_offline.registry import SB3_ALGOS, algo_class


@dataclass(frozen=True)
class Cell:
    """One training run of an experiment."""

    # "uniform" (the study's off-policy protocol), "offline" (offline steps on a dataset), "offline-to-online"
    # (hyperparams["offline_steps"] on the dataset, then the rest of ``steps`` online in the dataset's env) or
    # "select" (offline, with held-out episodes and the offline estimators at every evaluation: see select.py)
    protocol: str
    algo: str
    seed: int
    steps: int
    env: str | None = None
    dataset: str | None = None
    eval_freq: int = 1000
    eval_episodes: int = 10
    hyperparams: dict[str, Any] = field(default_factory=dict)
    # A label of the hyperparameters when an experiment trains several settings of one algorithm (a selection grid)
    variant: str = ""
    # The protocol's own settings (select: fqe_steps, soft_opc_threshold)
    options: dict[str, Any] = field(default_factory=dict)
    # How its evaluation episodes start (sb3_offline.registry.EVAL_RULES). In an experiment its folder decides
    # (evaluation_rule): "fixed-starts" for one started now, "continued" for one started before the rule.
    evaluation: str = "fixed-starts"

    @property
    def label(self) -> str:
        """The algorithm, and its variant in brackets when it has one: ``calql[no-max-backup]``."""
        return f"{self.algo}[{self.variant}]" if self.variant else self.algo

    @property
    def name(self) -> str:
        target = (self.dataset or self.env or "").replace("/", "-")
        return f"{self.label}__{target}__seed{self.seed}"


def model_class(cell: Cell):
    """The class a cell trains (and its ``model.zip`` loads with): offline-to-online SAC is SAC-N."""
    return algo_class("sacn" if cell.protocol == "offline-to-online" and cell.algo == "sac" else cell.algo)


def yml_offline_steps(algo: str, dataset: str) -> int:
    """The packaged yml's ``offline_steps`` for ``algo`` on ``dataset`` (by dataset id, then its env's id): the
    offline protocol's budget when none is given."""
    from sb3_offline.datasets import open_dataset
    from sb3_offline.run import hyperparams_for

    spec = open_dataset(dataset).spec.env_spec
    _, params, _ = hyperparams_for(algo, dataset, spec.id if spec is not None else None)
    steps = params.get("offline_steps")
    if not steps:
        raise ValueError(f"{algo}.yml gives no offline_steps for {dataset}: give --steps")
    return int(steps)


def _envs(cell: Cell) -> tuple[Any, Any]:
    """The training and evaluation envs of a cell, each inside a :class:`ResumableEnv` (for mid-cell checkpoints)."""
    import gymnasium as gym

    from sb3_offline.datasets import recover_env
    from sb3_offline.experiments.checkpoint import ResumableEnv

    if cell.protocol == "uniform":
        from sb3_offline.experiments.uniform import UniformTransitions

        assert cell.env is not None
        train_env, eval_env = UniformTransitions(gym.make(cell.env)), gym.make(cell.env)
    elif cell.protocol in ("offline", "offline-to-online", "select"):
        assert cell.dataset is not None
        eval_env = recover_env(cell.dataset)
        # SB3's EvalCallback needs a training env even when the run stays offline (it is never stepped then).
        train_env = recover_env(cell.dataset, eval_env=False)
    else:
        raise ValueError(f"unknown protocol {cell.protocol!r}: uniform, offline, offline-to-online or select")
    return ResumableEnv(train_env), ResumableEnv(eval_env)


def model_arguments(cell: Cell, eval_env_id: str | None) -> tuple[str, dict[str, Any]]:
    """The policy and the keyword arguments a cell's model is built with (``dataset`` and ``seed`` apart): the cell's
    own hyperparameters over the packaged yml's entry for its data (offline protocols), or over the protocol's
    defaults (uniform)."""
    import copy

    kwargs = copy.deepcopy(cell.hyperparams)  # SB3 writes into policy_kwargs: each cell its own copy
    if cell.protocol == "uniform":
        if cell.algo not in SB3_ALGOS:
            kwargs.setdefault("offline_steps", 0)
        # One gradient step per sample from the first on: the data are uniform already, so a random warm-up adds
        # nothing (and AFU's 10,000-step default would leave short runs untrained).
        kwargs.setdefault("learning_starts", 0)
        return "MlpPolicy", kwargs
    from sb3_offline.run import hyperparams_for

    assert cell.dataset is not None
    if cell.protocol in ("offline", "select"):
        _, params, special = hyperparams_for(cell.algo, cell.dataset, eval_env_id, kwargs)
        params.update(offline_steps=cell.steps, online_steps=0)
    else:  # offline-to-online
        if cell.algo == "sac":  # SAC offline is SAC-N with 2 critics, on the same schedule (model_class)
            kwargs.setdefault("n_critics", 2)
        # Online from the offline policy at once: no random warm-up (the yml's online-only entries for the env have
        # one, e.g. AFU's 10,000 steps, which counted from step 0 would swallow a short online phase).
        kwargs.setdefault("learning_starts", 0)
        name = "sacn" if cell.algo == "sac" else cell.algo
        _, params, special = hyperparams_for(cell.algo, cell.dataset, eval_env_id, kwargs, name=name)
        params["online_steps"] = cell.steps - params.get("offline_steps", 0)
    return special.get("policy", "MlpPolicy"), params


def _canonical(value: Any) -> Any:
    """``value`` as JSON that reads the same in every process: dicts by their keys' text, sets sorted, numpy scalars
    as Python's, NaN and infinities as text, and anything else by its repr (memory addresses left out)."""
    import math

    if isinstance(value, dict):
        return {str(k): _canonical(v) for k, v in sorted(value.items(), key=lambda kv: str(kv[0]))}
    if isinstance(value, (list, tuple)):
        return [_canonical(v) for v in value]
    if isinstance(value, (set, frozenset)):
        return sorted((_canonical(v) for v in value), key=lambda v: json.dumps(v, sort_keys=True))
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return repr(value)
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    return re.sub(r" at 0x[0-9a-fA-F]+", "", repr(value))


def described_arguments(cell: Cell, eval_env_id: str | None) -> dict[str, Any]:
    """:func:`model_arguments` as a cell's ``result.json`` records them (``model_arguments``): canonical JSON
    (:func:`_canonical`: classes, schedules and other objects by their repr), the policy under ``policy``."""
    policy, params = model_arguments(cell, eval_env_id)
    return _canonical({"policy": policy, **params})


def _build(cell: Cell, env: Any, eval_env_id: str | None):
    """The model of a cell, new, on its training env ``env``."""
    cls = model_class(cell)
    policy, params = model_arguments(cell, eval_env_id)
    if cell.protocol == "uniform":
        from sb3_offline.experiments.uniform import feed_uniform_transitions

        return feed_uniform_transitions(cls(policy, env, seed=cell.seed, **params))
    return cls(policy, env, dataset=cell.dataset, seed=cell.seed, **params)


def _resume(cell: Cell, checkpoint: str, env: Any, replay_buffer: Any = None):
    """The model of a cell as its checkpoint left it: networks, optimizers, counts and replay buffer (``replay_buffer``:
    given, as a group checkpoint keeps the replicas' buffers in one file)."""
    cls = model_class(cell)
    # force_reset=False: the env is put back where the checkpoint found it, not reset (restore_checkpoint)
    model = cls.load(os.path.join(checkpoint, "model.zip"), env=env, force_reset=False)
    if cell.protocol == "uniform":
        from sb3_offline.experiments.uniform import feed_uniform_transitions

        feed_uniform_transitions(model)  # before the buffer: its pickle names the uniform buffer class
    if replay_buffer is not None:
        replay_buffer.device = model.device
        model.replay_buffer = replay_buffer
    else:
        model.load_replay_buffer(os.path.join(checkpoint, "replay_buffer.pkl"))
    return model


def train_cell(cell: Cell, checkpoint_dir: str | None = None, checkpoint_freq: int = 0,
               replica: tuple[str, int, list[int]] | None = None) -> dict[str, Any]:  # fmt: skip
    """Train one cell with periodic deterministic evaluation (and a final one, whatever ``eval_freq``), in a temporary
    folder of the process that runs it (a local worker or a Ray node). Returns its ``result``, its
    ``evaluations.npz`` and the trained ``model.zip`` as bytes, for the driver to store: the run folder needs to be
    seen by the driver only.

    ``checkpoint_dir`` and ``checkpoint_freq`` > 0: a checkpoint every ``checkpoint_freq`` timesteps in
    ``checkpoint_dir`` (:mod:`sb3_offline.experiments.checkpoint`), and the cell goes on from the last one there.
    ``replica``: the cell's replica in a checkpoint of seeds trained side by side, newer than any checkpoint of the
    cell's own (:func:`resume_point` decides), which the cell goes on from alone."""
    import tempfile

    import torch as th
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.monitor import Monitor

    from sb3_offline import run
    from sb3_offline.experiments import checkpoint as ckpt

    th.set_num_threads(1)
    start, cpu_start = time.time(), time.process_time()
    with tempfile.TemporaryDirectory(prefix="sb3-offline-cell-") as tmp:
        train_env, eval_env = _envs(cell)
        eval_env_id = eval_env.spec.id if eval_env.spec is not None else cell.env
        recorder = returns = None
        if cell.protocol == "select":
            from sb3_offline.experiments.select import DiscountedReturns, SelectionRecorder

            eval_env = returns = DiscountedReturns(eval_env)
            recorder = SelectionRecorder(eval_env, **cell.options)
        eval_env = Monitor(eval_env)
        evaluation = run.evaluation_callback(eval_env, cell.eval_episodes, log_path=tmp, callback_after_eval=recorder,
                                             rule=cell.evaluation)  # fmt: skip
        checkpoint = ckpt.latest_checkpoint(checkpoint_dir) if checkpoint_dir else None
        resumed_step = model_step(checkpoint)
        buffer, share, batched = None, 1, {}
        if replica is not None:  # the seeds' group checkpoint holds this cell's newest state
            group_step, k, group_seeds = replica
            checkpoint, resumed_step = os.path.join(group_step, f"replica-{k}"), model_step(group_step)
            buffer, share = ckpt.load_group_buffers(group_step)[k], len(group_seeds)
            # trained side by side with these seeds up to batched_until, then alone
            batched = {"batched_with": list(group_seeds), "batched_until": resumed_step}
        spent = cpu_spent = 0.0
        offline_cpu: list[float | None] = [None]  # offline-to-online: the CPU time at the switch, once there
        processor = this_processor()  # what the cell's CPU time was spent on (None: on more than one, or unknown)
        arguments = described_arguments(cell, eval_env_id)  # what the model is (or was) built with
        if checkpoint is not None:
            try:
                state = ckpt.load_checkpoint_state(checkpoint)
                arguments = _resumable_arguments(checkpoint_dir or checkpoint, cell, state, arguments)
                model = _resume(cell, checkpoint, train_env, buffer)
            except (EOFError, pickle.UnpicklingError, zipfile.BadZipFile, zlib.error) as e:  # written whole: damaged since
                raise damaged(checkpoint, e, f"remove {checkpoint_dir or checkpoint} and the cell starts over (or restore "
                              "it from a copy)") from None  # fmt: skip
            ckpt.restore_checkpoint(model, state, evaluation, eval_env)
            spent = float(state["extra"].get("seconds", 0.0)) / share  # (a group's time: the cell's share)
            # (a checkpoint from before CPU time was kept: its wall time stands in)
            cpu_spent = float(state["extra"].get("cpu_seconds", state["extra"].get("seconds", 0.0))) / share
            batched = batched or dict(state["extra"].get("batched", {}))  # (its own checkpoint, after a group's)
            processor = _same_processor(state["extra"], processor)
            offline_cpu[0] = state["extra"].get("offline_cpu_seconds")
            if offline_cpu[0] is not None:
                offline_cpu[0] = float(offline_cpu[0]) / share
            if recorder is not None:
                recorder.candidates = list(state["extra"].get("candidates", []))
        else:
            model = _build(cell, train_env, eval_env_id)
            run.seed_eval_env(eval_env, cell.seed)
        if returns is not None:
            returns.gamma = float(model.gamma)  # before the first evaluation, whatever the cell's gamma

        def extra() -> dict[str, Any]:
            return {"seconds": spent + time.time() - start, "cpu_seconds": cpu_spent + time.process_time() - cpu_start,
                    "processor": processor, "model_arguments": arguments, "batched": batched,
                    **({"offline_cpu_seconds": offline_cpu[0]} if offline_cpu[0] is not None else {}),
                    **({"candidates": recorder.candidates} if recorder else {})}  # fmt: skip

        callbacks: list[Any] = []
        switch = int(getattr(model, "offline_steps", 0)) if cell.protocol == "offline-to-online" else 0
        # (a cell resumed past the switch from a checkpoint without it records none: its CPU time is both phases')
        if 0 < switch < cell.steps and offline_cpu[0] is None:
            if model.num_timesteps == switch:  # resumed from a checkpoint at the switch that predates the field
                offline_cpu[0] = cpu_spent
            elif model.num_timesteps < switch:  # before the checkpoints, so that one at the switch has it

                class PhaseClock(BaseCallback):  # after the evaluation callback: the switch's evaluation is offline
                    def _on_step(self) -> bool:
                        if offline_cpu[0] is None and self.num_timesteps >= switch:
                            offline_cpu[0] = cpu_spent + time.process_time() - cpu_start
                        return True

                callbacks.append(PhaseClock())
        if checkpoint_dir and checkpoint_freq > 0:
            callbacks.append(ckpt.CellCheckpoint(checkpoint_dir, checkpoint_freq, evaluation, eval_env, extra=extra))
        run.train_and_evaluate(model, max(0, cell.steps - model.num_timesteps), evaluation, cell.eval_freq, callbacks,
                               reset_num_timesteps=checkpoint is None)  # fmt: skip
        result: dict[str, Any] = {
            "cell": asdict(cell),
            "env_id": eval_env_id,
            "model_arguments": arguments,
            **run.summarize(model, evaluation, cell.dataset),
            "seconds": round(spent + time.time() - start, 2),
            # the process's CPU time (one torch thread): the cell's core-seconds, whatever else ran on the machine
            "cpu_seconds": round(cpu_spent + time.process_time() - cpu_start, 2),
            "processor": processor,
            # offline-to-online: the offline phase's share of cpu_seconds (its evaluations in it)
            **({"offline_cpu_seconds": round(offline_cpu[0], 2)} if offline_cpu[0] is not None else {}),
            "resumed_from": resumed_step,
            **batched,
            **({"candidates": recorder.candidates} if recorder is not None else {}),
        }
        # From the callback's lists, not its own file: a cell resumed from a checkpoint at its last step evaluates
        # nothing more, and its evaluations so far came with the checkpoint.
        run.write_evaluations(evaluation, os.path.join(tmp, "evaluations.npz"))
        with open(os.path.join(tmp, "evaluations.npz"), "rb") as f:
            npz = f.read()
        model.save(os.path.join(tmp, "model.zip"))
        with open(os.path.join(tmp, "model.zip"), "rb") as f:
            model_zip = f.read()
    return {"result": result, "evaluations": npz, "model": model_zip}


def same_but_seed(cell: Cell) -> tuple:
    """What the cells trained side by side (``--batch-seeds``) share: all but their seed."""
    return (cell.protocol, cell.algo, cell.variant, cell.env, cell.dataset, cell.steps, cell.eval_freq,
            cell.eval_episodes, json.dumps(cell.hyperparams, sort_keys=True, default=str),
            json.dumps(cell.options, sort_keys=True, default=str))  # fmt: skip


def batchable(cell: Cell, algos: Collection[str] | None = None) -> bool:
    """A cell the batched path may train: the offline protocol (any algorithm; a group whose models ``SeedBatch``
    cannot stack, CNN policies, trains cell by cell), and with ``algos`` one of those algorithms
    (``--batch-seeds iql afu``)."""
    return cell.protocol == "offline" and (algos is None or cell.algo in algos)


def batched_algos(batch_seeds: bool | Collection[str]) -> Collection[str] | None:
    """The algorithms ``batch_seeds`` trains side by side: ``None`` for every one (``True``), else those named (none
    for ``False``)."""
    if batch_seeds is True:
        return None
    return frozenset(batch_seeds) if batch_seeds else frozenset()


def train_cells_together(cells: list[Cell], checkpoint_dir: str | None = None,
                         checkpoint_freq: int = 0) -> list[dict[str, Any]]:  # fmt: skip
    """The cells of one (algorithm, dataset, settings), one per seed, trained side by side by one update
    (:class:`~sb3_offline.common.seed_batch.SeedBatch`), each replica evaluated as :func:`train_cell` evaluates its
    cell; returns each cell's output as :func:`train_cell` does. Each cell's ``seconds`` is its share of the group's
    time, and its result names the seeds it trained with (``batched_with``).

    ``checkpoint_dir`` and ``checkpoint_freq`` > 0: one checkpoint of the whole group every ``checkpoint_freq``
    timesteps (:func:`~sb3_offline.experiments.checkpoint.save_group_checkpoint`), and the group goes on from the last
    one there, to the evaluations of a group that never stopped."""
    import tempfile

    import torch as th
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.monitor import Monitor

    from sb3_offline import run
    from sb3_offline.common.callbacks import OnTimesteps
    from sb3_offline.common.seed_batch import SeedBatch
    from sb3_offline.experiments import checkpoint as ckpt

    if len({same_but_seed(c) for c in cells}) != 1 or not all(batchable(c) for c in cells):
        raise ValueError("cells trained together differ only by their seed, on the offline protocol")
    th.set_num_threads(1)
    start, cpu_start = time.time(), time.process_time()
    checkpoint = ckpt.latest_checkpoint(checkpoint_dir, ckpt.GROUP_MARKER) if checkpoint_dir else None
    buffers = ckpt.load_group_buffers(checkpoint) if checkpoint is not None else None
    if buffers is not None and len(buffers) != len(cells):
        checkpoint = buffers = None  # (another group's: start again)
    spent = cpu_spent = 0.0
    processor = this_processor()
    with tempfile.TemporaryDirectory(prefix="sb3-offline-cells-") as tmp:
        models, evaluations, eval_envs, env_ids, arguments = [], [], [], [], []
        for k, cell in enumerate(cells):
            train_env, eval_env = _envs(cell)
            env_ids.append(eval_env.spec.id if eval_env.spec is not None else cell.env)
            arguments.append(described_arguments(cell, env_ids[-1]))
            eval_env = Monitor(eval_env)
            # (SB3's EvalCallback keeps its evaluations only with a log_path)
            evaluations.append(run.evaluation_callback(eval_env, cell.eval_episodes, log_path=os.path.join(tmp, str(k)),
                                                       rule=cell.evaluation))  # fmt: skip
            eval_envs.append(eval_env)
            if checkpoint is not None:
                replica = os.path.join(checkpoint, f"replica-{k}")
                state = ckpt.load_checkpoint_state(replica)
                arguments[-1] = _resumable_arguments(checkpoint_dir, cell, state, arguments[-1])
                models.append(_resume(cell, replica, train_env, buffers[k]))
                ckpt.restore_checkpoint(models[-1], state, evaluations[-1], eval_env)
                spent = float(state["extra"].get("seconds", 0.0))
                cpu_spent = float(state["extra"].get("cpu_seconds", spent))
                processor = _same_processor(state["extra"], processor)
            else:
                models.append(_build(cell, train_env, env_ids[-1]))
                run.seed_eval_env(eval_env, cell.seed)
        batch = SeedBatch.of_models(models, resume=checkpoint is not None)

        class EvaluateReplicas(BaseCallback):
            def _on_step(self) -> bool:
                for k, evaluation in enumerate(evaluations):
                    model = batch.model(k)
                    if getattr(evaluation, "model", None) is not model:  # (SB3 sets model only in init_callback)
                        evaluation.init_callback(model)
                    evaluation.on_step()
                return True

        def save() -> None:
            ckpt.save_group_checkpoint(checkpoint_dir, batch.models(), evaluations, eval_envs,
                                       {"seconds": spent + time.time() - start, "model_arguments": arguments[0],
                                        "cpu_seconds": cpu_spent + time.process_time() - cpu_start,
                                        "processor": processor})  # fmt: skip

        callbacks: list[Any] = [OnTimesteps(cells[0].eval_freq, EvaluateReplicas())] if cells[0].eval_freq > 0 else []
        if checkpoint_dir and checkpoint_freq > 0:
            callbacks.append(ckpt.CellCheckpoint(checkpoint_dir, checkpoint_freq, None, None, write=save))
        batch.learn(max(0, cells[0].steps - batch.driver.num_timesteps), callback=callbacks,
                    reset_num_timesteps=checkpoint is None)  # fmt: skip
        seconds = round((spent + time.time() - start) / len(cells), 2)
        cpu_seconds = round((cpu_spent + time.process_time() - cpu_start) / len(cells), 2)
        outputs = []
        for k, (cell, evaluation) in enumerate(zip(cells, evaluations)):
            model = batch.model(k)
            run.final_evaluation(model, evaluation)
            result = {"cell": asdict(cell), "env_id": env_ids[k], "model_arguments": arguments[k],
                      **run.summarize(model, evaluation, cell.dataset),
                      "seconds": seconds, "cpu_seconds": cpu_seconds, "processor": processor,
                      "resumed_from": model_step(checkpoint),
                      "batched_with": [c.seed for c in cells]}  # fmt: skip
            npz, zip_path = os.path.join(tmp, f"{k}.npz"), os.path.join(tmp, f"{k}.zip")
            run.write_evaluations(evaluation, npz)
            model.save(zip_path)
            with open(npz, "rb") as f, open(zip_path, "rb") as g:
                outputs.append({"result": result, "evaluations": f.read(), "model": g.read()})
    return outputs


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


def resume_point(folder: str, cell: Cell) -> tuple[str, str, Any] | None:
    """Where ``cell`` of the run folder ``folder`` goes on from: its newest whole state, a checkpoint of its own
    (``("own", path, None)``) or its replica in a group checkpoint (``("replica", step folder, (step folder, index,
    seeds))``, :func:`replica_checkpoint`), the later step winning (its own on a tie); ``None`` when it has none."""
    from sb3_offline.experiments.checkpoint import latest_checkpoint

    own = latest_checkpoint(checkpoint_folder(folder, cell))
    replica = replica_checkpoint(folder, cell)
    if replica is not None and (own is None or model_step(replica[0]) > model_step(own)):
        return "replica", replica[0], replica
    return ("own", own, None) if own is not None else None


def _replica_to_resume(folder: str, cell: Cell) -> tuple[str, int, list[int]] | None:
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
    from sb3_offline.experiments.checkpoint import GROUP_MARKER, latest_checkpoint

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


def _train_group(group: list[Cell], folder: str, checkpoint_freq: int) -> list[dict[str, Any]]:
    """A group's outputs: side by side when it has several cells, else (or when ``SeedBatch`` cannot stack its
    models: CNN policies) each cell by :func:`train_cell`, with checkpoints."""
    if len(group) > 1:
        from sb3_offline.common.seed_batch import NotBatchable

        try:
            return train_cells_together(group, group_checkpoint_folder(folder, group), checkpoint_freq)
        except NotBatchable:
            pass
    return [train_cell(cell, checkpoint_folder(folder, cell), checkpoint_freq, _replica_to_resume(folder, cell))
            for cell in group]  # fmt: skip


def model_step(checkpoint: str | None) -> int | None:
    """The timestep of a checkpoint folder (``step-<N>``), or ``None``."""
    return int(os.path.basename(checkpoint).split("-", 1)[1]) if checkpoint else None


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


def checkpoint_folder(folder: str, cell: Cell) -> str:
    """Where a cell of the run folder ``folder`` keeps its mid-cell checkpoints while it runs."""
    return os.path.join(os.path.abspath(folder), "checkpoints", cell.name)


def group_checkpoint_folder(folder: str, group: list[Cell]) -> str:
    """Where seeds trained side by side keep their group's checkpoints (``<algo>__<data>__seeds0-1-2``)."""
    name = group[0].name.rsplit("__seed", 1)[0] + "__seeds" + "-".join(str(c.seed) for c in group)
    return os.path.join(os.path.abspath(folder), "checkpoints", name)


def store_and_clean(folder: str, cell: Cell, output: dict[str, Any], cells: list[Cell] | None = None) -> dict[str, Any]:
    """:func:`store_cell`, then the cell's checkpoints go: the finished cell supersedes them. ``cells``: the
    experiment's, whose finished ones the new cell's data must match (:func:`check_stored_data`)."""
    check_stored_data(folder, cells or [], cell, output["result"])
    result = store_cell(folder, cell, output)
    shutil.rmtree(checkpoint_folder(folder, cell), ignore_errors=True)
    return result


def _exit_with_parent(parent: int, every: float = 0.5) -> None:
    """Exit this process as soon as its parent is gone (re-parented: a killed driver's workers must not live on)."""
    while True:
        time.sleep(every)
        if os.getppid() != parent:
            os._exit(1)


def _one_thread_worker() -> None:
    """A pool worker's start: one torch thread, and a watch on the driver (see :func:`_exit_with_parent`)."""
    os.environ["OMP_NUM_THREADS"] = "1"
    import torch as th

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
    import multiprocessing

    context = multiprocessing.get_context("spawn")
    pool = ProcessPoolExecutor(max_workers=jobs, mp_context=context, initializer=_one_thread_worker)
    try:
        with interrupts_end_workers():
            yield pool
    except BaseException:
        end_pool(pool)
        raise
    pool.shutdown(wait=True)


# ``touch RUN_FOLDER/DRAIN``: the running cells finish and are stored, no new one starts, and the run ends (local
# processes; the same command goes on later). For a machine or a job whose time is about to run out.
DRAIN_FILE = "DRAIN"


# Held by the run that uses the folder (its pid and host): a second run of the command into it is refused.
LOCK_FILE = ".running"


def finished(folder: str, cell: Cell) -> bool:
    return os.path.isfile(os.path.join(folder, "cells", cell.name, "result.json"))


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


def this_processor(cpuinfo: str = "/proc/cpuinfo") -> str:
    """The processor a cell's CPU time is spent on, as rates are compared: its model name and its widest vector
    extension, e.g. ``"AMD EPYC (avx512f)"`` (machines of one model name differ there, and so does the time of a step:
    their matrix kernels are others). From ``/proc/cpuinfo`` where there is one, else :func:`platform.processor`."""
    import platform

    try:
        with open(cpuinfo) as f:
            text = f.read()
    except OSError:
        text = ""
    model = re.search(r"^(?:model name|Model|Hardware)\s*:\s*(.+)$", text, re.M)
    flags = re.search(r"^(?:flags|Features)\s*:\s*(.+)$", text, re.M)
    name = model.group(1).strip() if model else (platform.processor() or platform.machine() or "unknown")
    present = set(flags.group(1).split()) if flags else set()
    widest = next((f for f in ("avx512f", "avx2", "avx", "sve", "asimd") if f in present), None)
    return f"{name} ({widest})" if widest else name


def _same_processor(extra: dict[str, Any], processor: str | None) -> str | None:
    """The processor of a cell resumed from a checkpoint (its ``extra``): this one's when the checkpoint's time was
    spent on the same, else ``None`` (more than one, or a checkpoint from before processors were recorded)."""
    return processor if extra.get("processor") == processor else None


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
    from sb3_offline.datasets import load_offline_data, open_dataset
    from sb3_offline.datasets.loading import dataset_exists
    from sb3_offline.datasets.recipes import is_recipe_id

    for dataset in sorted({c.dataset for c in cells if c.dataset is not None}):
        if not dataset_exists(dataset):  # once here, not in each worker at once
            open_dataset(dataset, build=is_recipe_id(dataset))  # (an unknown id: its error, before any record)
        recorded = _recorded_fingerprints(folder, cells, dataset)
        if not recorded or not dataset_exists(dataset):
            continue
        current = load_offline_data(dataset).fingerprint["sha256"]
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
        result = read_json(path, _rerun_fix(folder, cell))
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


def _resumable_arguments(where: str, cell: Cell, state: dict[str, Any], now: dict[str, Any]) -> dict[str, Any]:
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


def _run_on_ray(tasks: list[tuple[Any, tuple, list[Cell]]], drain: str, address: str, jobs: int, store) -> None:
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
                pending[remotes[function].remote(*arguments)] = (function, group)
            if not pending:
                break
            ready, _ = ray.wait(list(pending), num_returns=1, timeout=5.0)
            for ref in ready:
                function, group = pending.pop(ref)
                output = ray.get(ref)
                store(group, output if function is _train_group else [output])
    finally:
        if started:
            ray.shutdown()
            if threading.current_thread() is threading.main_thread():  # signal.signal works only there
                for sig, handler in handlers.items():
                    if handler is not None:
                        signal.signal(sig, handler)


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


def _rerun_fix(folder: str, cell: Cell) -> str:
    return (f"restore it (git checkout, where it is committed), or remove {os.path.join(folder, 'cells', cell.name)} "
            "and the same command runs that cell again")


def _record_fix(folder: str) -> str:
    return f"restore it (git checkout, where it is committed); without it {folder}'s cells cannot be told apart"


def read_cell_json(folder: str, cell: Cell) -> dict[str, Any]:
    """A finished cell's ``result.json``; a damaged one raises a one-line error naming it and the fix."""
    return read_json(os.path.join(folder, "cells", cell.name, "result.json"), _rerun_fix(folder, cell))


def evaluation_rule(folder: str) -> str:
    """The evaluation rule of the experiment in ``folder``: the one its ``experiment.json`` records, ``"continued"``
    for one started before the rules were recorded, and ``"fixed-starts"`` for a new one. New seeds of a stored
    experiment are thus evaluated as its old ones were, and no table mixes the two rules."""
    path = os.path.join(folder, "experiment.json")
    if not os.path.isfile(path):
        return "fixed-starts"
    return read_json(path, _record_fix(folder)).get("evaluation", "continued")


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
        tasks = [(_train_group, (g, os.path.abspath(folder), checkpoint_freq), g)
                 for g in seed_groups(todo, folder, batched_algos(batch_seeds))]  # fmt: skip
    else:
        tasks = [(train_cell, (c, checkpoint_folder(folder, c), checkpoint_freq, _replica_to_resume(folder, c)), [c])
                 for c in todo]  # fmt: skip
    if (jobs > 1 or ray_address is not None) and len(tasks) > 1:  # the longest first (one worker: the command's order)
        tasks = longest_first(tasks, folder, cells)
    if ray_address is not None:
        if tasks:
            def store_and_report(group: list[Cell], outputs: list[dict[str, Any]]) -> None:
                store_group(group, outputs)
                report(min(jobs or 1, len(todo) - (done - (len(cells) - len(todo)))))

            _run_on_ray(tasks, drain, ray_address, jobs or 1, store_and_report)
    elif jobs == 0:
        with interrupts_end_workers():
            for function, arguments, group in tasks:
                if os.path.exists(drain):
                    break
                report(len(group))
                outputs = function(*arguments)
                store_group(group, outputs if batch_seeds else [outputs])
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
                    store_group(group, outputs if batch_seeds else [outputs])
    report(0)
    if done < len(cells) and os.path.exists(drain):
        _record_timing(folder, {"cells_run": done - (len(cells) - len(todo)), "jobs": jobs, "ray": ray_address is not None,
                                "wall_seconds": round(time.time() - started, 1), "drained": True})  # fmt: skip
        raise Drained(f"stopped as {drain} asked: {done} of {len(cells)} cells finished; the same command goes on")
    results = collect_results(cells, folder, reference)
    with atomic_open(os.path.join(folder, "results.json")) as f:
        json.dump(results, f, indent=2)
    _record_timing(folder, {"cells_run": len(todo), "jobs": jobs, "ray": ray_address is not None,
                            "wall_seconds": round(time.time() - started, 1)})  # fmt: skip
    return results


def _record_timing(folder: str, run: dict[str, Any]) -> None:
    """Append one invocation's wall time to ``timing.json`` (a resumed experiment has one entry per invocation)."""
    path = os.path.join(folder, "timing.json")
    runs = []
    if os.path.isfile(path):
        runs = read_json(path, "restore it (git checkout, where it is committed) or remove it: it only adds up the runs' time")
    with atomic_open(path) as f:
        json.dump([*runs, run], f, indent=2)


def collect_results(cells: list[Cell], folder: str, reference: float | dict[str, float] | None = None) -> dict[str, Any]:
    """Per (algorithm, env or dataset): the curves of every seed, and their statistics across seeds (with the regret
    against ``reference``, a fixed return for the env, when given: one for all, or per evaluation env id)."""
    from sb3_offline.experiments.metrics import summary

    groups: dict[tuple[str, str], list[Cell]] = {}
    for cell in cells:  # one group per algorithm and setting (a selection grid's variants apart)
        algo = cell.label
        groups.setdefault((algo, cell.dataset or cell.env or ""), []).append(cell)
    out: dict[str, Any] = {}
    for (algo, target), members in sorted(groups.items()):
        curves, timesteps, finals, normalized, env_ids = [], None, [], [], []
        for cell in sorted(members, key=lambda c: c.seed):
            evaluations = read_npz(os.path.join(folder, "cells", cell.name, "evaluations.npz"), _rerun_fix(folder, cell))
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
            from sb3_offline.experiments.metrics import center_interval

            entry["final_normalized_iqm"] = center_interval(normalized)
        out[f"{algo}/{target}"] = entry
    return out
