"""A cell trained in the process that runs it (a local worker or a Ray node), new or from its last checkpoint, and
the seeds of one setting trained side by side by one update (``--batch-seeds``). Each returns the cell's files as
bytes for the driver to store (:mod:`sb3_offline.experiments.store`): only the driver needs to see the run folder."""

from __future__ import annotations

import json
import os
import pickle
import platform
import re
import tempfile
import time
import zipfile
import zlib
from collections.abc import Collection
from dataclasses import asdict
from typing import Any

import gymnasium as gym
import torch as th
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.monitor import Monitor

from sb3_offline import run
from sb3_offline.common.callbacks import OnTimesteps
from sb3_offline.common.seed_batch import NotBatchable, SeedBatch
from sb3_offline.datasets.ids import DatasetRef, resolve
from sb3_offline.experiments import checkpoint as ckpt
from sb3_offline.experiments.cell import Cell, described_arguments, model_arguments, model_class
from sb3_offline.experiments.checkpoint import ResumableEnv
from sb3_offline.experiments.integrity import resumable_arguments
from sb3_offline.experiments.select import DiscountedReturns, SelectionRecorder
from sb3_offline.experiments.store import checkpoint_folder, group_checkpoint_folder, model_step, replica_to_resume
from sb3_offline.experiments.uniform import UniformTransitions, feed_uniform_transitions
from sb3_offline.files import damaged


def _source(cell: Cell) -> DatasetRef | None:
    """The dataset of a cell, resolved once for its envs, its model and its result (``None``: the uniform protocol)."""
    return resolve(cell.dataset) if cell.dataset is not None and cell.protocol != "uniform" else None


def _envs(cell: Cell, source: DatasetRef | None = None) -> tuple[Any, Any]:
    """The training and evaluation envs of a cell, each inside a :class:`ResumableEnv` (for mid-cell checkpoints)."""
    if cell.protocol == "uniform":
        assert cell.env is not None
        train_env, eval_env = UniformTransitions(gym.make(cell.env)), gym.make(cell.env)
    elif cell.protocol in ("offline", "offline-to-online", "select"):
        assert cell.dataset is not None
        source = source or resolve(cell.dataset)
        eval_env = source.recover_env()
        # SB3's EvalCallback needs a training env even when the run stays offline (it is never stepped then).
        train_env = source.recover_env(eval_env=False)
    else:
        raise ValueError(f"unknown protocol {cell.protocol!r}: uniform, offline, offline-to-online or select")
    return ResumableEnv(train_env), ResumableEnv(eval_env)


def _build(cell: Cell, env: Any, eval_env_id: str | None, source: DatasetRef | None = None):
    """The model of a cell, new, on its training env ``env`` (``source``: its dataset, resolved)."""
    cls = model_class(cell)
    policy, params = model_arguments(cell, eval_env_id)
    if cell.protocol == "uniform":
        return feed_uniform_transitions(cls(policy, env, seed=cell.seed, **params))
    return cls(policy, env, dataset=source or cell.dataset, seed=cell.seed, **params)


def _resume(cell: Cell, checkpoint: str, env: Any, replay_buffer: Any = None):
    """The model of a cell as its checkpoint left it: networks, optimizers, counts and replay buffer (``replay_buffer``:
    given, as a group checkpoint keeps the replicas' buffers in one file)."""
    cls = model_class(cell)
    # force_reset=False: the env is put back where the checkpoint found it, not reset (restore_checkpoint)
    model = cls.load(os.path.join(checkpoint, "model.zip"), env=env, force_reset=False)
    if cell.protocol == "uniform":
        feed_uniform_transitions(model)  # before the buffer: its pickle names the uniform buffer class
    if replay_buffer is not None:
        replay_buffer.device = model.device
        model.replay_buffer = replay_buffer
    else:
        model.load_replay_buffer(os.path.join(checkpoint, "replay_buffer.pkl"))
    return model


def _evaluation(cell: Cell, eval_env: Any, log_path: str) -> tuple[Any, Any, Any, Any]:
    """A cell's evaluation: its env in a ``Monitor``, the callback, and for the select protocol what records the
    candidates and the discounted returns of the episodes (``None`` and ``None`` otherwise)."""
    recorder = returns = None
    if cell.protocol == "select":
        eval_env = returns = DiscountedReturns(eval_env)
        recorder = SelectionRecorder(eval_env, **cell.options)
    eval_env = Monitor(eval_env)
    evaluation = run.evaluation_callback(eval_env, cell.eval_episodes, log_path=log_path, callback_after_eval=recorder,
                                         rule=cell.evaluation)  # fmt: skip
    return eval_env, evaluation, recorder, returns


def _resume_point(checkpoint_dir: str | None, replica: tuple[str, int, list[int]] | None) -> tuple[Any, ...]:
    """Where :func:`train_cell` goes on from: (the checkpoint or ``None``, its step, the replay buffer a group
    checkpoint kept for the cell or ``None``, the share of the checkpoint's time that is the cell's, and the
    ``batched_with`` / ``batched_until`` entries of a cell that trained side by side first)."""
    checkpoint = ckpt.latest_checkpoint(checkpoint_dir) if checkpoint_dir else None
    if replica is None:
        return checkpoint, model_step(checkpoint), None, 1, {}
    group_step, k, group_seeds = replica  # the seeds' group checkpoint holds this cell's newest state
    step = model_step(group_step)
    # trained side by side with these seeds up to batched_until, then alone
    batched = {"batched_with": list(group_seeds), "batched_until": step}
    return os.path.join(group_step, f"replica-{k}"), step, ckpt.load_group_buffers(group_step)[k], len(group_seeds), batched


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
    th.set_num_threads(1)
    start, cpu_start = time.time(), time.process_time()
    with tempfile.TemporaryDirectory(prefix="sb3-offline-cell-") as tmp:
        source = _source(cell)
        train_env, eval_env = _envs(cell, source)
        eval_env_id = eval_env.spec.id if eval_env.spec is not None else cell.env
        eval_env, evaluation, recorder, returns = _evaluation(cell, eval_env, tmp)
        checkpoint, resumed_step, buffer, share, batched = _resume_point(checkpoint_dir, replica)
        spent = cpu_spent = 0.0
        offline_cpu: list[float | None] = [None]  # offline-to-online: the CPU time at the switch, once there
        processor = this_processor()  # what the cell's CPU time was spent on (None: on more than one, or unknown)
        arguments = described_arguments(cell, eval_env_id)  # what the model is (or was) built with
        if checkpoint is not None:
            try:
                state = ckpt.load_checkpoint_state(checkpoint)
                arguments = resumable_arguments(checkpoint_dir or checkpoint, cell, state, arguments)
                model = _resume(cell, checkpoint, train_env, buffer)
            except (EOFError, pickle.UnpicklingError, zipfile.BadZipFile, zlib.error) as e:  # written whole: damaged since
                raise damaged(checkpoint, e, f"remove {checkpoint_dir or checkpoint} and the cell starts over (or restore "
                              "it from a copy)") from None  # fmt: skip
            ckpt.restore_checkpoint(model, state, evaluation, eval_env)
            spent = float(state["extra"].get("seconds", 0.0)) / share  # (a group's time: the cell's share)
            # (a checkpoint from before CPU time was kept: its wall time stands in)
            cpu_spent = float(state["extra"].get("cpu_seconds", state["extra"].get("seconds", 0.0))) / share
            batched = batched or dict(state["extra"].get("batched", {}))  # (its own checkpoint, after a group's)
            processor = same_processor(state["extra"], processor)
            offline_cpu[0] = state["extra"].get("offline_cpu_seconds")
            if offline_cpu[0] is not None:
                offline_cpu[0] = float(offline_cpu[0]) / share
            if recorder is not None:
                recorder.candidates = list(state["extra"].get("candidates", []))
        else:
            model = _build(cell, train_env, eval_env_id, source)
            run.seed_eval_env(eval_env, cell.seed)
        if returns is not None:
            returns.gamma = float(model.gamma)  # before the first evaluation, whatever the cell's gamma

        def extra() -> dict[str, Any]:
            return {"seconds": spent + time.time() - start, "cpu_seconds": cpu_spent + time.process_time() - cpu_start,
                    "processor": processor, "model_arguments": arguments, "batched": batched,
                    **({"offline_cpu_seconds": offline_cpu[0]} if offline_cpu[0] is not None else {}),
                    **({"candidates": recorder.candidates} if recorder else {})}  # fmt: skip

        callbacks = _phase_clock(cell, model, offline_cpu, cpu_spent, cpu_start)
        if checkpoint_dir and checkpoint_freq > 0:
            callbacks.append(ckpt.CellCheckpoint(checkpoint_dir, checkpoint_freq, evaluation, eval_env, extra=extra))
        run.train_and_evaluate(model, max(0, cell.steps - model.num_timesteps), evaluation, cell.eval_freq, callbacks,
                               reset_num_timesteps=checkpoint is None)  # fmt: skip
        result: dict[str, Any] = {
            "cell": asdict(cell),
            "env_id": eval_env_id,
            "model_arguments": arguments,
            **run.summarize(model, evaluation, source),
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
        files = _cell_files(model, evaluation, os.path.join(tmp, "evaluations.npz"), os.path.join(tmp, "model.zip"))
    return {"result": result, **files}


def _phase_clock(cell: Cell, model: Any, offline_cpu: list[float | None], cpu_spent: float,
                 cpu_start: float) -> list[BaseCallback]:  # fmt: skip
    """Offline-to-online: what records the cell's CPU time at the switch to online in ``offline_cpu[0]``: at once for
    a cell resumed at the switch from a checkpoint that predates the field, a callback for one before the switch
    (before the checkpoints, so that one at the switch has it), nothing once it is recorded (a cell resumed past the
    switch from a checkpoint without it records none: its CPU time is both phases')."""
    switch = int(getattr(model, "offline_steps", 0)) if cell.protocol == "offline-to-online" else 0
    if not 0 < switch < cell.steps or offline_cpu[0] is not None or model.num_timesteps > switch:
        return []
    if model.num_timesteps == switch:
        offline_cpu[0] = cpu_spent
        return []

    class PhaseClock(BaseCallback):  # after the evaluation callback: the switch's evaluation is offline
        def _on_step(self) -> bool:
            if offline_cpu[0] is None and self.num_timesteps >= switch:
                offline_cpu[0] = cpu_spent + time.process_time() - cpu_start
            return True

    return [PhaseClock()]


def _cell_files(model: Any, evaluation: Any, npz: str, zip_path: str) -> dict[str, bytes]:
    """A trained cell's ``evaluations.npz`` and ``model.zip`` as bytes, written at ``npz`` and ``zip_path`` first.
    The evaluations from the callback's lists, not its own file: a cell resumed from a checkpoint at its last step
    evaluates nothing more, and its evaluations so far came with the checkpoint."""
    run.write_evaluations(evaluation, npz)
    model.save(zip_path)
    with open(npz, "rb") as f, open(zip_path, "rb") as g:
        return {"evaluations": f.read(), "model": g.read()}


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
        source = _source(cells[0])  # one dataset (the group's key), read once for every replica
        for k, cell in enumerate(cells):
            train_env, eval_env = _envs(cell, source)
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
                arguments[-1] = resumable_arguments(checkpoint_dir, cell, state, arguments[-1])
                models.append(_resume(cell, replica, train_env, buffers[k]))
                ckpt.restore_checkpoint(models[-1], state, evaluations[-1], eval_env)
                spent = float(state["extra"].get("seconds", 0.0))
                cpu_spent = float(state["extra"].get("cpu_seconds", spent))
                processor = same_processor(state["extra"], processor)
            else:
                models.append(_build(cell, train_env, env_ids[-1], source))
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
                      **run.summarize(model, evaluation, source),
                      "seconds": seconds, "cpu_seconds": cpu_seconds, "processor": processor,
                      "resumed_from": model_step(checkpoint),
                      "batched_with": [c.seed for c in cells]}  # fmt: skip
            outputs.append({"result": result, **_cell_files(model, evaluation, os.path.join(tmp, f"{k}.npz"),
                                                              os.path.join(tmp, f"{k}.zip"))})  # fmt: skip
    return outputs


def train_group(group: list[Cell], folder: str, checkpoint_freq: int) -> list[dict[str, Any]]:
    """A group's outputs: side by side when it has several cells, else (or when ``SeedBatch`` cannot stack its
    models: CNN policies) each cell by :func:`train_cell`, with checkpoints."""
    if len(group) > 1:
        try:
            return train_cells_together(group, group_checkpoint_folder(folder, group), checkpoint_freq)
        except NotBatchable:
            pass
    return [train_cell(cell, checkpoint_folder(folder, cell), checkpoint_freq, replica_to_resume(folder, cell))
            for cell in group]  # fmt: skip


def this_processor(cpuinfo: str = "/proc/cpuinfo") -> str:
    """The processor a cell's CPU time is spent on, as rates are compared: its model name and its widest vector
    extension, e.g. ``"AMD EPYC (avx512f)"`` (machines of one model name differ there, and so does the time of a step:
    their matrix kernels are others). From ``/proc/cpuinfo`` where there is one, else :func:`platform.processor`."""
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


def same_processor(extra: dict[str, Any], processor: str | None) -> str | None:
    """The processor of a cell resumed from a checkpoint (its ``extra``): this one's when the checkpoint's time was
    spent on the same, else ``None`` (more than one, or a checkpoint from before processors were recorded)."""
    return processor if extra.get("processor") == processor else None
