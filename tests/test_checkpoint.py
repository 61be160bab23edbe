"""Mid-cell checkpoints: a cell killed part way (SIGKILL or SIGTERM of the driver) resumes to the evaluations of an
uninterrupted run, bit for bit on CPU, and a killed driver leaves no process of the run behind."""

from __future__ import annotations

import io
import json
import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

pytest.importorskip("rliable")

from sb3_offline.experiments.cell import Cell  # noqa: E402
from sb3_offline.experiments.training import train_cell  # noqa: E402

TINY = {"policy_kwargs": {"net_arch": [32]}, "batch_size": 32}
CELLS = {
    # SB3's SAC under the uniform protocol: every step an episode of one step
    "uniform": dict(protocol="uniform", algo="sac", env="Pendulum-v1", steps=400),
    # offline steps, then online ones whose checkpoints wait for an episode's end (Pendulum: 200 steps)
    "offline-to-online": dict(protocol="offline-to-online", algo="afu", dataset="tests/pendulum/random-v0", steps=560,
                              hyperparams={**TINY, "offline_steps": 150}),  # fmt: skip
}


def _cell(kind: str) -> Cell:
    spec = dict(CELLS[kind])
    return Cell(spec.pop("protocol"), spec.pop("algo"), 3, spec.pop("steps"), eval_freq=100, eval_episodes=2,
                hyperparams=spec.pop("hyperparams", TINY), **spec)  # fmt: skip


def _children(pid: int) -> list[int]:
    """Every descendant of ``pid``, from /proc."""
    parents: dict[int, list[int]] = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as f:
                    ppid = int(f.read().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            parents.setdefault(ppid, []).append(int(entry))
    out, todo = [], [pid]
    while todo:
        kids = parents.get(todo.pop(), [])
        out += kids
        todo += kids
    return out


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def _driver(folder: str, kind: str) -> list[str]:
    code = textwrap.dedent(f"""
        from sb3_offline.experiments.cell import Cell
        from sb3_offline.experiments.runner import run_experiment
        from tests.test_checkpoint import _cell
        run_experiment([_cell({kind!r})], {folder!r}, jobs=1, progress=False, checkpoint_freq=100)
    """)
    return [sys.executable, "-c", code]


@pytest.mark.parametrize("kind,signum", [("uniform", signal.SIGKILL), ("offline-to-online", signal.SIGKILL),
                                         ("offline-to-online", signal.SIGTERM)])  # fmt: skip
def test_a_cell_killed_mid_run_resumes_to_the_same_evaluations(tmp_path, pendulum_small, kind, signum):
    import torch as th

    th.set_num_threads(1)
    cell = _cell(kind)
    uninterrupted = np.load(io.BytesIO(train_cell(cell)["evaluations"]))
    folder = str(tmp_path / "run")
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": root}
    driver = subprocess.Popen(_driver(folder, kind), env=env, cwd=root)
    latest = os.path.join(folder, "checkpoints", cell.name, "latest.json")
    deadline = time.time() + 240
    while not os.path.isfile(latest) and driver.poll() is None and time.time() < deadline:
        time.sleep(0.02)
    assert driver.poll() is None, "the cell ended before its first checkpoint: nothing was interrupted"
    workers = _children(driver.pid)
    assert workers, "the driver runs its cell in a worker process"
    os.kill(driver.pid, signum)
    driver.wait(30)
    deadline = time.time() + 10
    while any(_alive(p) for p in workers) and time.time() < deadline:
        time.sleep(0.1)
    assert not [p for p in workers if _alive(p)], "processes of the killed run are still alive"
    assert not os.path.exists(os.path.join(folder, "cells", cell.name))  # the cell did not finish
    with open(latest) as f:
        interrupted_at = int(json.load(f)["step"].split("-")[1])
    assert 0 < interrupted_at < cell.steps

    rerun = subprocess.run(_driver(folder, kind), env=env, cwd=root, timeout=300)
    assert rerun.returncode == 0
    resumed = np.load(os.path.join(folder, "cells", cell.name, "evaluations.npz"))
    with open(os.path.join(folder, "cells", cell.name, "result.json")) as f:
        assert json.load(f)["resumed_from"] >= interrupted_at
    assert resumed["timesteps"].tolist() == uninterrupted["timesteps"].tolist()
    np.testing.assert_array_equal(resumed["results"], uninterrupted["results"])  # bit for bit
    assert not os.path.exists(os.path.join(folder, "checkpoints", cell.name))  # a finished cell drops its checkpoints


def test_a_checkpoint_due_mid_episode_waits_for_the_episode_s_end(pendulum_small, tmp_path):
    """Online, a checkpoint is taken only after an episode's last step (the env's state is then what a reset made)."""
    from sb3_offline.experiments import checkpoint

    saved = []
    real = checkpoint.save_checkpoint
    checkpoint.save_checkpoint = lambda folder, model, *a: saved.append(model.num_timesteps) or real(folder, model, *a)
    try:
        train_cell(_cell("offline-to-online"), str(tmp_path / "ck"), 100)
    finally:
        checkpoint.save_checkpoint = real
    # offline (0-150): at 100; online episodes of 200 steps end at 350 and 550
    assert saved == [100, 350, 550]


def test_an_offline_to_online_cell_keeps_its_offline_cpu_time_across_a_resume(pendulum_small, tmp_path):
    """An offline-to-online cell records the CPU time its offline phase took (``offline_cpu_seconds``, the switch's
    evaluation in it); resumed from an online checkpoint, it keeps the value its checkpoint carried."""
    from sb3_offline.experiments import checkpoint

    cell = _cell("offline-to-online")  # 150 offline steps, then online; checkpoints at 100, 350 and 550 (above)
    whole = train_cell(cell)["result"]
    assert 0 < whole["offline_cpu_seconds"] < whole["cpu_seconds"]

    class Stop(Exception):
        pass

    real = checkpoint.save_checkpoint

    def stopped_at(step: int, freq: int, name: str) -> str:  # a cell stopped after its checkpoint at ``step``
        def save_then_stop(folder, model, *args):
            real(folder, model, *args)
            if model.num_timesteps >= step:
                raise Stop

        folder = str(tmp_path / name)
        checkpoint.save_checkpoint = save_then_stop
        try:
            with pytest.raises(Stop):
                train_cell(cell, folder, freq)
        finally:
            checkpoint.save_checkpoint = real
        return folder

    for step, freq in ((350, 100), (150, 150)):  # online, and at the switch itself (after the switch's evaluation)
        folder = stopped_at(step, freq, f"at-{step}")
        state = checkpoint.load_checkpoint_state(checkpoint.latest_checkpoint(folder))
        carried = state["extra"]["offline_cpu_seconds"]
        resumed = train_cell(cell, folder, freq)["result"]
        assert resumed["resumed_from"] == step and resumed["offline_cpu_seconds"] == round(carried, 2) > 0
        assert resumed["cpu_seconds"] > resumed["offline_cpu_seconds"]

    # a checkpoint past the switch from before the field: no split rather than a wrong one
    import pickle

    folder = stopped_at(350, 100, "older")
    latest = checkpoint.latest_checkpoint(folder)
    state = checkpoint.load_checkpoint_state(latest)
    del state["extra"]["offline_cpu_seconds"]
    with open(os.path.join(latest, "state.pkl"), "wb") as f:
        pickle.dump(state, f)
    assert "offline_cpu_seconds" not in train_cell(cell, folder, 100)["result"]


def test_the_final_evaluation_comes_whatever_eval_freq(pendulum_small):
    cell = Cell("uniform", "sac", 0, 150, env="Pendulum-v1", eval_freq=1000, eval_episodes=1, hyperparams=TINY)
    evaluations = np.load(io.BytesIO(train_cell(cell)["evaluations"]))
    assert evaluations["timesteps"].tolist() == [150]


def test_no_checkpoint_at_the_last_step_and_a_resume_there_still_stores_the_cell(pendulum_small, tmp_path, monkeypatch):
    """A checkpoint due at the last step is not taken (the cell stores itself next); a folder holding one anyway (as an
    older version wrote, killed right after it) resumes to the same evaluations."""
    from sb3_offline.experiments import checkpoint

    cell = Cell("offline", "iql", 0, 200, dataset=pendulum_small.id, eval_freq=100, eval_episodes=1, hyperparams=TINY)
    saved = []
    real = checkpoint.save_checkpoint

    def record(folder, model, *a):
        saved.append(model.num_timesteps)
        return real(folder, model, *a)

    monkeypatch.setattr(checkpoint, "save_checkpoint", record)
    whole = np.load(io.BytesIO(train_cell(cell, str(tmp_path / "ck"), 100)["evaluations"]))
    assert saved == [100]

    class Killed(Exception):
        pass

    def killed_after_the_last(folder, model, *a):
        real(folder, model, *a)
        if model.num_timesteps == 200:
            raise Killed

    monkeypatch.setattr(checkpoint.CellCheckpoint, "_at_end", lambda self: False)  # as before the rule
    monkeypatch.setattr(checkpoint, "save_checkpoint", killed_after_the_last)
    with pytest.raises(Killed):
        train_cell(cell, str(tmp_path / "ck2"), 100)
    monkeypatch.undo()
    assert checkpoint.latest_checkpoint(str(tmp_path / "ck2")).endswith("step-200")
    resumed = train_cell(cell, str(tmp_path / "ck2"), 100)
    assert resumed["result"]["resumed_from"] == 200
    np.testing.assert_array_equal(np.load(io.BytesIO(resumed["evaluations"]))["results"], whole["results"])


def _group() -> list[Cell]:
    return [Cell("offline", "iql", seed, 800, dataset="tests/pendulum/random-v0", eval_freq=100, eval_episodes=1,
                 hyperparams=TINY) for seed in (0, 1)]  # fmt: skip


def test_a_batched_group_killed_mid_run_resumes_to_the_same_evaluations(tmp_path, pendulum_small):
    """``--batch-seeds``: the group's driver killed (SIGKILL) after the group's first checkpoint; the same command
    goes on from it, and every seed ends with the evaluations of a group that never stopped, bit for bit."""
    import torch as th

    from sb3_offline.experiments.store import group_checkpoint_folder
    from sb3_offline.experiments.training import train_cells_together

    th.set_num_threads(1)
    cells = _group()
    uninterrupted = [np.load(io.BytesIO(o["evaluations"])) for o in train_cells_together(cells)]
    folder = str(tmp_path / "run")
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": root}
    code = textwrap.dedent(f"""
        from sb3_offline.experiments.runner import run_experiment
        from tests.test_checkpoint import _group
        run_experiment(_group(), {folder!r}, jobs=1, progress=False, checkpoint_freq=100, batch_seeds=True)
    """)
    driver = subprocess.Popen([sys.executable, "-c", code], env=env, cwd=root)
    latest = os.path.join(group_checkpoint_folder(folder, cells), "latest.json")
    deadline = time.time() + 240
    while not os.path.isfile(latest) and driver.poll() is None and time.time() < deadline:
        time.sleep(0.02)
    assert driver.poll() is None, "the group ended before its first checkpoint: nothing was interrupted"
    workers = _children(driver.pid)
    os.kill(driver.pid, signal.SIGKILL)
    driver.wait(30)
    deadline = time.time() + 10
    while any(_alive(p) for p in workers) and time.time() < deadline:
        time.sleep(0.1)
    assert not [p for p in workers if _alive(p)], "processes of the killed run are still alive"
    with open(latest) as f:
        interrupted_at = int(json.load(f)["step"].split("-")[1])
    assert 0 < interrupted_at < 800 and not os.path.exists(os.path.join(folder, "cells", cells[0].name))

    rerun = subprocess.run([sys.executable, "-c", code], env=env, cwd=root, timeout=300)
    assert rerun.returncode == 0
    for cell, expected in zip(cells, uninterrupted):
        with open(os.path.join(folder, "cells", cell.name, "result.json")) as f:
            assert json.load(f)["resumed_from"] >= interrupted_at
        resumed = np.load(os.path.join(folder, "cells", cell.name, "evaluations.npz"))
        assert resumed["timesteps"].tolist() == expected["timesteps"].tolist()
        np.testing.assert_array_equal(resumed["results"], expected["results"])  # bit for bit
    assert not os.path.exists(group_checkpoint_folder(folder, cells))  # the stored group drops its checkpoints


def _fake_checkpoint(folder: str, name: str, step: int, marker: str = "state.pkl") -> None:
    """The files :func:`~sb3_offline.experiments.checkpoint.latest_checkpoint` looks for, without a model."""
    where = os.path.join(folder, "checkpoints", name, f"step-{step}")
    os.makedirs(where)
    open(os.path.join(where, marker), "w").close()
    with open(os.path.join(folder, "checkpoints", name, "latest.json"), "w") as f:
        json.dump({"step": f"step-{step}"}, f)


def test_parallel_runs_start_the_cells_with_the_most_work_left(tmp_path):
    """On several workers, the tasks go seed by seed as the command gave them, and within a seed longest first: the
    steps left after a cell's newest checkpoint (its own, or its replica's in a group), at the seconds a step that the
    folder's finished cells of its label or algorithm took (CPU time where any recorded it)."""
    from sb3_offline.experiments.checkpoint import GROUP_MARKER
    from sb3_offline.experiments.scheduling import longest_first, seconds_per_step, work_left

    folder = str(tmp_path)
    cell = lambda algo, seed, **kw: Cell("offline", algo, seed, 100, dataset="d/x-v0", **kw)  # noqa: E731
    done = [(cell("calql", 0), {"cpu_seconds": 100.0, "seconds": 900.0}), (cell("calql", 1), {"seconds": 500.0}),
            (cell("iql", 0), {"seconds": 10.0}), (cell("iql", 0, variant="slow"), {"cpu_seconds": 30.0})]  # fmt: skip
    for finished_cell, seconds in done:
        os.makedirs(os.path.join(folder, "cells", finished_cell.name))
        with open(os.path.join(folder, "cells", finished_cell.name, "result.json"), "w") as f:
            json.dump({"timesteps": 100, **seconds}, f)
    todo = [cell("iql", 2), cell("calql", 2), cell("afu", 2), cell("iql", 3), cell("iql", 2, variant="slow"),
            cell("calql", 3), cell("iql", 4), cell("calql", 4)]  # fmt: skip
    cells = [c for c, _ in done] + todo
    rates = seconds_per_step(folder, cells)
    # Cal-QL: seed 0's CPU time, not seed 1's wall time; IQL's label "slow" has its own rate (and IQL's whole rate is
    # its CPU time, from that label's cell)
    assert rates[("offline", "calql")] == 1.0 and rates[("offline", "iql", "slow")] == 0.3
    assert rates[("offline", "iql", "")] == 0.1 and rates[("offline", "iql")] == 0.3
    _fake_checkpoint(folder, "calql__d-x-v0__seed3", 50)  # half of Cal-QL seed 3 is done
    _fake_checkpoint(folder, "calql__d-x-v0__seeds4-2", 90, GROUP_MARKER)  # seeds 4 and 2 in a group, at step 90
    assert work_left(folder, cell("calql", 3), rates) == 50.0
    assert work_left(folder, cell("calql", 4), rates) == pytest.approx(10.0)  # from the group's replica
    assert work_left(folder, cell("afu", 2), rates) == pytest.approx(65.0)  # no AFU cell finished: the mean rate
    assert work_left(folder, cell("iql", 2, variant="slow"), rates) == pytest.approx(30.0)
    names = lambda tasks: [[c.name for c in g] for _, _, g in tasks]  # noqa: E731
    tasks = [(None, (), [c]) for c in todo]
    assert names(longest_first(tasks, folder, cells)) == names([tasks[i] for i in (2, 4, 0, 1, 5, 3, 6, 7)])
    # no measured rate, equal steps: seed by seed, each seed's tasks in their order
    assert names(longest_first(tasks, str(tmp_path / "empty"), todo)) == names([tasks[i] for i in (0, 1, 2, 4, 3, 5, 6, 7)])
    # a group task counts its cells' work together, and goes by its first seed
    group = [(None, (), [cell("iql", 3), cell("iql", 4)]), (None, (), [cell("calql", 3), cell("calql", 4)])]
    assert names(longest_first(group, folder, cells)) == names(group[::-1])  # 60 s of Cal-QL against 20 s of IQL


@pytest.mark.parametrize("jobs, ray, reordered", [(2, False, True), (1, False, False), (1, True, True)])
def test_several_workers_submit_in_longest_first_s_order(tmp_path, monkeypatch, jobs, ray, reordered):
    """What :func:`longest_first` returns is what the run submits, on several local workers and on Ray; one local
    worker keeps the command's order."""
    from contextlib import contextmanager

    from sb3_offline.experiments import runner

    class Submitted(Exception):
        pass

    monkeypatch.setattr(runner, "longest_first", lambda tasks, folder, cells: tasks[::-1])

    class Pool:
        def submit(self, function, *arguments):
            raise Submitted([arguments[0].seed])

    monkeypatch.setattr(runner, "worker_pool", contextmanager(lambda jobs: (yield Pool())))

    def on_ray(tasks, *rest):
        raise Submitted([arguments[0].seed for _, arguments, _ in tasks])

    monkeypatch.setattr(runner, "run_on_ray", on_ray)
    cells = [Cell("uniform", "sac", s, 100, env="Pendulum-v1") for s in range(3)]
    with pytest.raises(Submitted) as submitted:
        runner.run_experiment(cells, str(tmp_path), jobs=jobs, progress=False, ray_address="auto" if ray else None)
    first = submitted.value.args[0]
    assert first[0] == (2 if reordered else 0) and (not ray or first == [2, 1, 0])


def test_seed_groups_pass_over_no_checkpoint(tmp_path):
    """With ``--batch-seeds``, the checkpoints decide the groups first: a group checkpoint makes its group again when
    all its seeds are asked for; a cell with a checkpoint of its own, or whose group cannot be made again, trains
    alone (from its checkpoint); the rest group as usual."""
    import shutil

    from sb3_offline.experiments.checkpoint import GROUP_MARKER
    from sb3_offline.experiments.scheduling import seed_groups
    from sb3_offline.experiments.store import replica_checkpoint, resume_point

    folder = str(tmp_path)
    iql = [Cell("offline", "iql", s, 100, dataset="d/x-v0") for s in range(5)]
    afu = [Cell("offline", "afu", s, 100, dataset="d/x-v0") for s in range(3)]
    seeds = lambda groups: [[(c.algo, c.seed) for c in g] for g in groups]  # noqa: E731
    assert seeds(seed_groups(iql + afu, folder)) == [[("iql", s) for s in range(5)], [("afu", s) for s in range(3)]]
    # --batch-seeds iql: AFU's seeds one by one
    assert seeds(seed_groups(iql + afu, folder, {"iql"})) == [[("iql", s) for s in range(5)], *[[("afu", s)]
                                                                                            for s in range(3)]]  # fmt: skip

    _fake_checkpoint(folder, "iql__d-x-v0__seeds2-0", 300, GROUP_MARKER)  # a group of seeds 2 and 0, in that order
    _fake_checkpoint(folder, "iql__d-x-v0__seed4", 200)  # seed 4 ran without --batch-seeds
    _fake_checkpoint(folder, "afu__d-x-v0__seeds0-1", 100, GROUP_MARKER)  # seed 0 of it is not asked for below
    os.makedirs(os.path.join(folder, "checkpoints", "afu__d-x-v0__seeds1-2"))  # no whole checkpoint: not one
    groups = seed_groups(iql + afu[1:], folder)
    assert seeds(groups) == [[("iql", 2), ("iql", 0)], [("iql", 4)], [("afu", 1)], [("iql", 1), ("iql", 3)],
                             [("afu", 2)]]  # fmt: skip
    step, k, group = replica_checkpoint(folder, afu[1])
    assert step.endswith(os.path.join("afu__d-x-v0__seeds0-1", "step-100")) and (k, group) == (1, [0, 1])
    assert replica_checkpoint(folder, afu[2]) is None and replica_checkpoint(folder, iql[4]) is None
    assert replica_checkpoint(folder, iql[0])[1:] == (1, [2, 0])

    # seed 0's own checkpoint, older than the group's: the group's state is the newest, and the group goes on
    _fake_checkpoint(folder, "iql__d-x-v0__seed0", 100)
    assert seeds(seed_groups(iql, folder))[0] == [("iql", 2), ("iql", 0)]
    assert resume_point(folder, iql[0])[0] == "replica"
    # newer than the group's (seed 0 went on alone from it): seed 0 alone from its own, seed 2 alone from its replica
    shutil.rmtree(os.path.join(folder, "checkpoints", "iql__d-x-v0__seed0"))
    _fake_checkpoint(folder, "iql__d-x-v0__seed0", 400)
    assert seeds(seed_groups(iql, folder)) == [[("iql", 0)], [("iql", 2)], [("iql", 4)], [("iql", 1), ("iql", 3)]]
    assert resume_point(folder, iql[0])[0] == "own" and resume_point(folder, iql[2])[0] == "replica"
    assert seeds(seed_groups(iql)) == [[("iql", s) for s in range(5)]]  # (no folder: the settings alone)

    # two group checkpoints over the same seeds: the one further on makes its group, whatever the names' order
    _fake_checkpoint(folder, "afu__d-x-v0__seeds1-2", 4000, GROUP_MARKER)
    assert seeds(seed_groups(afu, folder)) == [[("afu", 1), ("afu", 2)], [("afu", 0)]]
    # AFU no longer batched: its group checkpoint makes no group, and each of its seeds goes on alone from its replica
    assert seeds(seed_groups(afu, folder, {"iql"})) == [[("afu", 0)], [("afu", 1)], [("afu", 2)]]  # (0: from seeds0-1)
    assert resume_point(folder, afu[1])[0] == "replica"
    assert replica_checkpoint(folder, afu[1])[0].endswith(os.path.join("afu__d-x-v0__seeds1-2", "step-4000"))


def _short_group(seeds=(0, 1)) -> list[Cell]:
    return [Cell("offline", "iql", seed, 200, dataset="tests/pendulum/random-v0", eval_freq=50, eval_episodes=1,
                 hyperparams=TINY) for seed in seeds]  # fmt: skip


def test_a_group_checkpoint_goes_on_cell_by_cell_without_batch_seeds(tmp_path, pendulum_small, monkeypatch):
    """A group stopped after its checkpoint, then run without ``--batch-seeds``: each cell goes on alone from its
    replica (nothing trained is lost), with the group's evaluations up to there, and says so in its result, also
    after a second stop past a checkpoint of its own."""
    import torch as th
    from stops import stop_after_checkpoint  # (tests/; imported here: a driver subprocess imports this module)

    from sb3_offline.experiments.runner import run_experiment
    from sb3_offline.experiments.store import group_checkpoint_folder
    from sb3_offline.experiments.training import train_cells_together

    th.set_num_threads(1)
    cells = _short_group()
    whole = [np.load(io.BytesIO(o["evaluations"])) for o in train_cells_together(cells)]
    folder = str(tmp_path / "run")
    Stopped = stop_after_checkpoint(monkeypatch, group=True, step=100)
    with pytest.raises(Stopped):
        run_experiment(cells, folder, jobs=0, progress=False, checkpoint_freq=50, batch_seeds=True)
    monkeypatch.undo()
    assert os.path.isdir(group_checkpoint_folder(folder, cells))

    Stopped = stop_after_checkpoint(monkeypatch, step=150)  # the first cell, alone, after its own checkpoint at 150
    with pytest.raises(Stopped):
        run_experiment(cells, folder, jobs=0, progress=False, checkpoint_freq=50)
    monkeypatch.undo()
    run_experiment(cells, folder, jobs=0, progress=False, checkpoint_freq=50)
    for cell, expected, resumed_from in zip(cells, whole, (150, 100)):
        with open(os.path.join(folder, "cells", cell.name, "result.json")) as f:
            result = json.load(f)
        assert result["resumed_from"] == resumed_from and result["timesteps"] == 200
        assert result["batched_with"] == [0, 1] and result["batched_until"] == 100
        resumed = np.load(os.path.join(folder, "cells", cell.name, "evaluations.npz"))
        assert resumed["timesteps"].tolist() == expected["timesteps"].tolist() == [50, 100, 150, 200]
        np.testing.assert_array_equal(resumed["results"][:2], expected["results"][:2])  # the group's, up to there
    assert os.listdir(os.path.join(folder, "checkpoints")) == []  # every seed in: the group's checkpoint goes


def test_a_cell_s_own_checkpoint_trains_it_alone_under_batch_seeds(tmp_path, pendulum_small, monkeypatch):
    """A cell stopped after a checkpoint of its own, then run with ``--batch-seeds`` beside another seed: it goes on
    alone from its checkpoint (to the evaluations of a run that never stopped), and the other trains anew."""
    import torch as th
    from stops import stop_after_checkpoint  # (tests/; imported here: a driver subprocess imports this module)

    from sb3_offline.experiments.runner import run_experiment

    th.set_num_threads(1)
    cells = _short_group()
    uninterrupted = np.load(io.BytesIO(train_cell(cells[0])["evaluations"]))

    Stopped = stop_after_checkpoint(monkeypatch)
    folder = str(tmp_path / "run")
    with pytest.raises(Stopped):
        run_experiment(cells[:1], folder, jobs=0, progress=False, checkpoint_freq=100)
    monkeypatch.undo()
    from sb3_offline.experiments import training

    # resumed on another processor: the resumed cell's CPU time was spent on two, the new one's on that one
    monkeypatch.setattr(training, "this_processor", lambda: "Another CPU (avx2)")
    run_experiment(cells, folder, jobs=0, progress=False, checkpoint_freq=100, batch_seeds=True)
    results = []
    for cell in cells:
        with open(os.path.join(folder, "cells", cell.name, "result.json")) as f:
            results.append(json.load(f))
    assert [r["resumed_from"] for r in results] == [100, None]
    assert [r["processor"] for r in results] == [None, "Another CPU (avx2)"]
    assert "batched_with" not in results[0] and "batched_with" not in results[1]  # (a group of one: alone)
    resumed = np.load(os.path.join(folder, "cells", cells[0].name, "evaluations.npz"))
    np.testing.assert_array_equal(resumed["results"], uninterrupted["results"])


def test_a_group_checkpoint_resumes_beside_a_new_seed(tmp_path, pendulum_small, monkeypatch):
    """A group of seeds 0 and 1 stopped after its checkpoint, then run with ``--seeds 3``: seeds 0 and 1 go on as the
    group they were (to the evaluations of a group that never stopped, bit for bit), and seed 2 trains anew."""
    import torch as th
    from stops import stop_after_checkpoint  # (tests/; imported here: a driver subprocess imports this module)

    from sb3_offline.experiments.runner import run_experiment
    from sb3_offline.experiments.training import train_cells_together

    th.set_num_threads(1)
    pair = _short_group()
    whole = [np.load(io.BytesIO(o["evaluations"])) for o in train_cells_together(pair)]
    folder = str(tmp_path / "run")
    Stopped = stop_after_checkpoint(monkeypatch, group=True, step=100)
    with pytest.raises(Stopped):
        run_experiment(pair, folder, jobs=0, progress=False, checkpoint_freq=100, batch_seeds=True)
    monkeypatch.undo()
    three = _short_group((0, 1, 2))
    run_experiment(three, folder, jobs=0, progress=False, checkpoint_freq=100, batch_seeds=True)
    results = []
    for cell in three:
        with open(os.path.join(folder, "cells", cell.name, "result.json")) as f:
            results.append(json.load(f))
    assert [r["resumed_from"] for r in results] == [100, 100, None] and all(r["cpu_seconds"] > 0 for r in results)
    from sb3_offline.experiments.training import this_processor

    assert {r["processor"] for r in results} == {this_processor()}
    assert [r.get("batched_with") for r in results] == [[0, 1], [0, 1], None]
    for cell, expected in zip(pair, whole):
        resumed = np.load(os.path.join(folder, "cells", cell.name, "evaluations.npz"))
        np.testing.assert_array_equal(resumed["results"], expected["results"])  # bit for bit
