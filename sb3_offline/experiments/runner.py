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

import json
import os
import shutil
import sys
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from sb3_offline.common.files import atomic_open, pid_alive, temp_tag, writer_pid

SB3_ALGOS = {"sac": "SAC", "td3": "TD3", "ddpg": "DDPG"}
# Evaluation envs are reset first with EVAL_SEED_OFFSET + seed (apart from the training env's seed), as in the CLI.
EVAL_SEED_OFFSET = 10_000


@dataclass(frozen=True)
class Cell:
    """One training run of an experiment."""

    # "uniform" (the study's off-policy protocol), "offline" (offline steps on a dataset) or "offline-to-online"
    # (hyperparams["offline_steps"] on the dataset, then the rest of ``steps`` online in the dataset's env)
    protocol: str
    algo: str
    seed: int
    steps: int
    env: str | None = None
    dataset: str | None = None
    eval_freq: int = 1000
    eval_episodes: int = 10
    hyperparams: dict[str, Any] = field(default_factory=dict)

    @property
    def name(self) -> str:
        target = (self.dataset or self.env or "").replace("/", "-")
        return f"{self.algo}__{target}__seed{self.seed}"


def algo_class(name: str):
    """SB3's SAC / TD3 / DDPG, or one of this project's algorithms."""
    if name in SB3_ALGOS:
        import stable_baselines3

        return getattr(stable_baselines3, SB3_ALGOS[name])
    from sb3_offline.cli import algo_class as ours

    return ours(name)


def model_class(cell: Cell):
    """The class a cell trains (and its ``model.zip`` loads with): offline-to-online SAC is SAC-N."""
    return algo_class("sacn" if cell.protocol == "offline-to-online" and cell.algo == "sac" else cell.algo)


def yml_offline_steps(algo: str, dataset: str) -> int:
    """The packaged yml's ``offline_steps`` for ``algo`` on ``dataset`` (by dataset id, then its env's id): the
    offline protocol's budget when none is given."""
    from sb3_offline.datasets import open_dataset
    from sb3_offline.hyperparams import load_hyperparams

    spec = open_dataset(dataset).spec.env_spec
    cls = algo_class(algo)
    _, params, _ = load_hyperparams(cls, algo, dataset, spec.id if spec is not None else None, None, {})
    steps = params.get("offline_steps")
    if not steps:
        raise ValueError(f"{algo}.yml gives no offline_steps for {dataset}: give --steps")
    return int(steps)


def _build(cell: Cell):
    """The model and the evaluation env of a cell."""
    import copy

    import gymnasium as gym

    from sb3_offline.datasets import recover_env

    cls = model_class(cell)
    kwargs = copy.deepcopy(cell.hyperparams)  # SB3 writes into policy_kwargs: each cell its own copy
    if cell.protocol == "uniform":
        from sb3_offline.experiments.uniform import UniformTransitions, feed_uniform_transitions

        assert cell.env is not None
        if cell.algo not in SB3_ALGOS:
            kwargs.setdefault("offline_steps", 0)
        # One gradient step per sample from the first on: the data are uniform already, so a random warm-up adds
        # nothing (and AFU's 10,000-step default would leave short runs untrained).
        kwargs.setdefault("learning_starts", 0)
        model = cls("MlpPolicy", UniformTransitions(gym.make(cell.env)), seed=cell.seed, **kwargs)
        return feed_uniform_transitions(model), gym.make(cell.env)
    if cell.protocol == "offline":
        from sb3_offline.hyperparams import load_hyperparams

        assert cell.dataset is not None
        eval_env = recover_env(cell.dataset)
        _, params, special = load_hyperparams(cls, cell.algo, cell.dataset, eval_env.spec.id, None, kwargs)
        params.update(offline_steps=cell.steps, online_steps=0)
        # SB3's EvalCallback needs a training env even when the run stays offline (it is never stepped then).
        env = recover_env(cell.dataset, eval_env=False)
        model = cls(special.get("policy", "MlpPolicy"), env, dataset=cell.dataset, seed=cell.seed, **params)
        return model, eval_env
    if cell.protocol == "offline-to-online":
        from sb3_offline.hyperparams import load_hyperparams

        assert cell.dataset is not None
        if cell.algo == "sac":  # SAC offline is SAC-N with 2 critics, on the same schedule (model_class)
            kwargs.setdefault("n_critics", 2)
        # Online from the offline policy at once: no random warm-up (the yml's online-only entries for the env have
        # one, e.g. AFU's 10,000 steps, which counted from step 0 would swallow a short online phase).
        kwargs.setdefault("learning_starts", 0)
        eval_env = recover_env(cell.dataset)
        name = "sacn" if cell.algo == "sac" else cell.algo
        _, params, special = load_hyperparams(cls, name, cell.dataset, eval_env.spec.id, None, kwargs)
        params["online_steps"] = cell.steps - params.get("offline_steps", 0)
        env = recover_env(cell.dataset, eval_env=False)
        model = cls(special.get("policy", "MlpPolicy"), env, dataset=cell.dataset, seed=cell.seed, **params)
        return model, eval_env
    raise ValueError(f"unknown protocol {cell.protocol!r}: uniform, offline or offline-to-online")


def train_cell(cell: Cell) -> dict[str, Any]:
    """Train one cell with periodic deterministic evaluation, in a temporary folder of the process that runs it (a
    local worker or a Ray node). Returns its ``result``, its ``evaluations.npz`` and the trained ``model.zip`` as
    bytes, for the driver to store: the run folder needs to be seen by the driver only."""
    import tempfile

    import torch as th
    from stable_baselines3.common.callbacks import EvalCallback
    from stable_baselines3.common.monitor import Monitor

    from sb3_offline.common.callbacks import OnTimesteps

    th.set_num_threads(1)
    start = time.time()
    with tempfile.TemporaryDirectory(prefix="sb3-offline-cell-") as tmp:
        model, eval_env = _build(cell)
        eval_env = Monitor(eval_env)
        eval_env.reset(seed=EVAL_SEED_OFFSET + cell.seed)
        evaluation = EvalCallback(eval_env, n_eval_episodes=cell.eval_episodes, eval_freq=1, log_path=tmp,
                                  deterministic=True, verbose=0, warn=False)  # fmt: skip
        model.learn(cell.steps, callback=OnTimesteps(cell.eval_freq, evaluation))
        path = os.path.join(tmp, "evaluations.npz")
        evaluations = np.load(path)
        result: dict[str, Any] = {
            "cell": asdict(cell),
            "env_id": eval_env.spec.id if eval_env.spec is not None else cell.env,
            "final_mean_return": float(np.mean(evaluations["results"][-1])),
            "timesteps": int(model.num_timesteps),
            "seconds": round(time.time() - start, 2),
        }
        with open(path, "rb") as f:
            npz = f.read()
        model.save(os.path.join(tmp, "model.zip"))
        with open(os.path.join(tmp, "model.zip"), "rb") as f:
            model_zip = f.read()
    if cell.dataset is not None:
        from sb3_offline.datasets import normalized_score

        try:
            result["final_normalized_score"] = float(normalized_score(cell.dataset, result["final_mean_return"]))
        except ValueError:
            result["final_normalized_score"] = None
    return {"result": result, "evaluations": npz, "model": model_zip}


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


def run_cell(cell: Cell, folder: str) -> dict[str, Any]:
    """Train one cell here and store it in ``folder``; returns its ``result.json``."""
    return store_cell(folder, cell, train_cell(cell))


def _one_thread_worker() -> None:
    os.environ["OMP_NUM_THREADS"] = "1"
    import torch as th

    th.set_num_threads(1)


def finished(folder: str, cell: Cell) -> bool:
    return os.path.isfile(os.path.join(folder, "cells", cell.name, "result.json"))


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


def _run_on_ray(todo: list[Cell], folder: str, address: str, jobs: int, on_done) -> None:
    """Each cell as a Ray task of one CPU (one torch thread); the driver stores the results as they come.

    ``address``: ``"auto"`` (the cluster this machine belongs to), a ``ray://`` URL, or ``"local"`` (start a local
    instance of ``jobs`` CPUs, as the tests do)."""
    try:
        import ray
    except ImportError as e:
        raise ImportError("--ray-address needs Ray: pip install 'sb3-offline[ray]'") from e
    started = not ray.is_initialized()
    if started:
        runtime = {"env_vars": {"OMP_NUM_THREADS": "1"}}
        if address == "local":
            ray.init(num_cpus=jobs, include_dashboard=False, log_to_driver=False, runtime_env=runtime)
        else:
            ray.init(address=address, log_to_driver=False, runtime_env=runtime)
    try:
        remote = ray.remote(num_cpus=1)(train_cell)
        pending = {remote.remote(cell): cell for cell in todo}
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            for ref in ready:
                cell = pending.pop(ref)
                store_cell(folder, cell, ray.get(ref))
                on_done(len(pending))
    finally:
        if started:
            ray.shutdown()


def run_experiment(
    cells: list[Cell],
    folder: str,
    jobs: int | None = None,
    progress: bool = True,
    ray_address: str | None = None,
    command: str | None = None,
    reference: float | None = None,
) -> dict[str, Any]:
    """Run the cells that are not finished yet in ``folder``, ``jobs`` at a time on local processes (0: in this
    process) or as Ray tasks (``ray_address``), then write ``results.json``. Returns the results.

    ``command``: the command line that made the experiment, kept in ``experiment.json`` (the CLI gives it).
    ``reference``: a fixed reference return of the env, for the regret against it (``reference_regret``)."""
    import multiprocessing

    started = time.time()
    os.makedirs(folder, exist_ok=True)
    with atomic_open(os.path.join(folder, "experiment.json")) as f:
        json.dump({"command": command, "reference": reference, "cells": [asdict(c) for c in cells]}, f, indent=2)
    clean_killed_cells(folder)
    todo = [c for c in cells if not finished(folder, c)]
    jobs = (os.cpu_count() or 1) if jobs is None else jobs
    done = len(cells) - len(todo)

    def report(running: int) -> None:
        if progress:
            print(f"cells: {done} done, {running} running, {len(cells) - done - running} left", file=sys.stderr, flush=True)

    report(0)

    def cell_done(still_pending: int) -> None:
        nonlocal done
        done += 1
        report(min(jobs or 1, still_pending))

    if ray_address is not None:
        if todo:
            _run_on_ray(todo, folder, ray_address, jobs or 1, cell_done)
    elif jobs == 0:
        for cell in todo:
            report(1)
            run_cell(cell, folder)
            done += 1
    elif todo:
        context = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(max_workers=min(jobs, len(todo)), mp_context=context, initializer=_one_thread_worker) as pool:
            pending = {pool.submit(train_cell, cell): cell for cell in todo}
            report(min(jobs, len(pending)))
            while pending:
                finished_now, _ = wait(pending, return_when=FIRST_COMPLETED)
                for future in finished_now:
                    cell = pending.pop(future)
                    store_cell(folder, cell, future.result())  # a failed cell stops the experiment with its error
                    cell_done(len(pending))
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
        with open(path) as f:
            runs = json.load(f)
    with atomic_open(path) as f:
        json.dump([*runs, run], f, indent=2)


def collect_results(cells: list[Cell], folder: str, reference: float | None = None) -> dict[str, Any]:
    """Per (algorithm, env or dataset): the curves of every seed, and their statistics across seeds (with the regret
    against ``reference``, a fixed return for the env, when given)."""
    from sb3_offline.experiments.metrics import summary

    groups: dict[tuple[str, str], list[Cell]] = {}
    for cell in cells:
        groups.setdefault((cell.algo, cell.dataset or cell.env or ""), []).append(cell)
    out: dict[str, Any] = {}
    for (algo, target), members in sorted(groups.items()):
        curves, timesteps, finals, normalized = [], None, [], []
        for cell in sorted(members, key=lambda c: c.seed):
            evaluations = np.load(os.path.join(folder, "cells", cell.name, "evaluations.npz"))
            curves.append(evaluations["results"].mean(axis=1))
            timesteps = evaluations["timesteps"].tolist()
            with open(os.path.join(folder, "cells", cell.name, "result.json")) as f:
                result = json.load(f)
            finals.append(result["final_mean_return"])
            normalized.append(result.get("final_normalized_score"))
        length = min(len(c) for c in curves)
        scores = np.array([c[:length] for c in curves])
        # The study's regret sums over the online evaluation points: after the offline steps, when there are some.
        offline = members[0].hyperparams.get("offline_steps", 0) if members[0].protocol == "offline-to-online" else 0
        online_from = int(np.sum(np.asarray(timesteps[:length]) <= offline)) if offline else 0
        entry = {"algo": algo, "target": target, "seeds": [c.seed for c in sorted(members, key=lambda c: c.seed)],
                 "timesteps": timesteps[:length], "final_returns": finals, "regret_from_timestep": offline,
                 **summary(scores, online_from=online_from, reference=reference)}  # fmt: skip
        if all(v is not None for v in normalized):
            from sb3_offline.experiments.metrics import iqm_interval

            entry["final_normalized_iqm"] = iqm_interval(np.array(normalized)[:, None])
        out[f"{algo}/{target}"] = entry
    return out
