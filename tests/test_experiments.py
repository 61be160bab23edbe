"""The experiment runner: a tiny experiment end to end, the same results in a process pool and in one process,
resuming after a kill, and the offline protocol's table."""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import subprocess
import sys
import time

import numpy as np
import pytest

pytest.importorskip("rliable")

from stops import stop_after_checkpoint

from sb3_offline.cli import main  # noqa: E402
from sb3_offline.experiments import runner  # noqa: E402
from sb3_offline.experiments.cell import Cell, yml_offline_steps  # noqa: E402
from sb3_offline.experiments.runner import run_experiment  # noqa: E402
from sb3_offline.files import HOST  # noqa: E402

TINY = {"policy_kwargs": {"net_arch": [16]}, "batch_size": 32}


def _cells(steps=200):
    return [Cell("uniform", algo, seed, steps, env="Pendulum-v1", eval_freq=100, eval_episodes=1, hyperparams=TINY)
            for algo in ("sac", "afu") for seed in (0, 1)]  # fmt: skip


def _as_json(results: dict) -> dict:
    return json.loads(json.dumps(results))


def test_a_tiny_experiment_from_the_command_line(tmp_path, capsys):
    folder = tmp_path / "run"
    argv = ["experiment", "uniform", "--env", "MountainCarContinuous-v0", "--algos", "sac", "ddpg", "--seeds", "2",
            "--steps", "200", "--eval-freq", "100", "--eval-episodes", "1", "-f", str(folder), "--jobs", "0",
            "-params", "policy_kwargs:dict(net_arch=[16])", "batch_size:32"]  # fmt: skip
    assert main(argv) == 0
    cells = sorted(os.listdir(folder / "cells"))
    assert cells == [f"{a}__MountainCarContinuous-v0__seed{s}" for a in ("ddpg", "sac") for s in (0, 1)]
    for cell in cells:
        evaluations = np.load(folder / "cells" / cell / "evaluations.npz")
        assert evaluations["timesteps"].tolist() == [100, 200] and evaluations["results"].shape == (2, 1)
    results = json.load(open(folder / "results.json"))
    entry = results["sac/MountainCarContinuous-v0"]
    assert entry["seeds"] == [0, 1] and entry["timesteps"] == [100, 200] and len(entry["iqm"]) == 2
    assert entry["final_iqm_low"] <= entry["final_iqm"] <= entry["final_iqm_high"]
    assert "sac/MountainCarContinuous-v0: final IQM" in capsys.readouterr().out


def test_the_regret_against_a_reference_return(tmp_path):
    results = run_experiment(_cells(steps=100), str(tmp_path / "run"), jobs=0, progress=False, reference=-100.0)
    entry = results["sac/Pendulum-v1"]
    assert entry["reference_regret"] == pytest.approx(-100.0 - entry["iqm"][0])  # one evaluation point, at 100


def test_a_cell_records_its_cpu_time_and_the_page_counts_core_hours_by_it(tmp_path):
    """``cpu_seconds`` (the process's CPU time) beside ``seconds`` (wall time): on a shared machine the wall time
    counts what else ran, so the page's core-hours come from the CPU time; cells that predate it count their wall
    time, and the page says how many."""
    from sb3_offline.experiments.cell_records import times

    folder = str(tmp_path / "run")
    cells = _cells(steps=100)
    run_experiment(cells, folder, jobs=0, progress=False)
    results = []
    for cell in cells:
        with open(os.path.join(folder, "cells", cell.name, "result.json")) as f:
            results.append(json.load(f))
    assert all(0 < r["cpu_seconds"] for r in results)
    cpu = sum(r["cpu_seconds"] for r in results)
    stored = [dataclasses.asdict(c) for c in cells]
    assert times(folder, stored).startswith(f"Time: {cpu / 3600:.2f} core-hours of training (CPU time) over its "
                                             "finished cells, ")  # fmt: skip
    path = os.path.join(folder, "cells", cells[0].name, "result.json")
    with open(path, "w") as f:  # a cell of an older version: wall time only
        json.dump({k: v for k, v in results[0].items() if k != "cpu_seconds"}, f)
    assert "(1 of the 4 cells predate CPU time: their wall time counts)" in times(folder, stored)
    assert "offline" not in times(folder, stored)  # uniform cells: one phase
    for cell, result in zip(cells, results):  # offline-to-online cells keep their offline phase's share
        with open(os.path.join(folder, "cells", cell.name, "result.json"), "w") as f:
            json.dump({**result, "offline_cpu_seconds": result["cpu_seconds"] / 4}, f)
    assert times(folder, stored).split(" min of their wall time")[1].startswith(
        f" ({cpu / 4 / 3600:.2f} of the core-hours offline, {(cpu - cpu / 4) / 3600:.2f} online)")  # fmt: skip


def test_a_process_pool_gives_the_results_of_one_process(tmp_path):
    pooled = run_experiment(_cells(), str(tmp_path / "pool"), jobs=2, progress=False)
    alone = run_experiment(_cells(), str(tmp_path / "alone"), jobs=0, progress=False)
    assert _as_json(pooled) == _as_json(alone)  # seeded: the same numbers, whatever runs them
    for cell in _cells():
        a = np.load(tmp_path / "pool" / "cells" / cell.name / "evaluations.npz")
        b = np.load(tmp_path / "alone" / "cells" / cell.name / "evaluations.npz")
        np.testing.assert_array_equal(a["results"], b["results"])


def test_a_local_ray_instance_gives_the_same_results(tmp_path):
    pytest.importorskip("ray")
    import signal

    before = signal.getsignal(signal.SIGTERM), signal.getsignal(signal.SIGINT)
    on_ray = run_experiment(_cells(), str(tmp_path / "ray"), jobs=2, progress=False, ray_address="local")
    # ray.init's own SIGTERM handler does not outlive the instance: a plain kill still ends this process
    assert (signal.getsignal(signal.SIGTERM), signal.getsignal(signal.SIGINT)) == before
    alone = run_experiment(_cells(), str(tmp_path / "alone"), jobs=0, progress=False)
    assert _as_json(on_ray) == _as_json(alone)
    for cell in _cells():
        a = np.load(tmp_path / "ray" / "cells" / cell.name / "evaluations.npz")
        b = np.load(tmp_path / "alone" / "cells" / cell.name / "evaluations.npz")
        np.testing.assert_array_equal(a["results"], b["results"])


def test_resuming_after_a_kill_runs_only_the_unfinished_cells(tmp_path, monkeypatch):
    folder = str(tmp_path / "run")
    cells = _cells(steps=100)
    run_experiment(cells, folder, jobs=0, progress=False)
    kept = os.path.join(folder, "cells", cells[0].name, "result.json")
    stamp = os.stat(kept).st_mtime_ns
    lost = cells[3]
    # A kill: the cell in progress left only its temporary folder (written by a process that no longer lives).
    killed = os.path.join(folder, "cells", f".{lost.name}.tmp-999999-{HOST}-{'0' * 12}")
    os.rename(os.path.join(folder, "cells", lost.name), killed)
    ran = []
    real = runner.train_cell
    monkeypatch.setattr(runner, "train_cell", lambda cell, *a: ran.append(cell.name) or real(cell, *a))
    results = run_experiment(cells, folder, jobs=0, progress=False)
    assert ran == [lost.name]
    assert os.stat(kept).st_mtime_ns == stamp  # a finished cell is not run again
    assert not [e for e in os.listdir(os.path.join(folder, "cells")) if e.startswith(".")]  # the killed one's files are gone
    assert results["afu/Pendulum-v1"]["seeds"] == [0, 1]


def test_the_offline_protocol_gives_normalized_scores(tmp_path, pendulum_small):
    cells = [Cell("offline", algo, 0, 60, dataset=pendulum_small.id, eval_freq=30, eval_episodes=1, hyperparams=TINY)
             for algo in ("iql", "sacn")]  # fmt: skip
    results = run_experiment(cells, str(tmp_path / "table"), jobs=0, progress=False)
    for algo in ("iql", "sacn"):
        entry = results[f"{algo}/{pendulum_small.id}"]
        assert entry["timesteps"] == [30, 60]
        point, low, high = entry["final_normalized_iqm"]
        assert low <= point <= high and np.isfinite(point)
    # The results page shows it D4RL-style: a row per dataset, a column per algorithm, and the time it took.
    timing = json.load(open(tmp_path / "table" / "timing.json"))
    assert [(r["cells_run"], r["jobs"]) for r in timing] == [(2, 0)] and timing[0]["wall_seconds"] > 0
    page = tmp_path / "results.md"
    assert main(["report", str(tmp_path / "table"), "-o", str(page), "--no-figures"]) == 0
    text = page.read_text()
    from sb3_offline.experiments.report import flattened

    entries = [results[f"{a}/{pendulum_small.id}"] for a in ("iql", "sacn")]
    cells_text = [("{:.1f} [{:.1f}, {:.1f}]".format(*e["final_normalized_iqm"]) if flattened(e) else "not flattened")
                  + " · 1 (mean [range])" for e in entries]  # one seed each: its value, labelled so  # fmt: skip
    assert "| dataset | iql | sacn |" in text and f"| {pendulum_small.id} | {' | '.join(cells_text)} |" in text
    assert "core-hours of training (CPU time) over its finished cells" in text and "(in one process)" in text
    # the cells ran 60 steps, not the yml's budget for their data, and the page says what that budget is
    from sb3_offline.experiments.report import _budget_sentence

    assert _budget_sentence(sorted({yml_offline_steps(a, pendulum_small.id) for a in ("iql", "sacn")})) in text
    assert _budget_sentence([20000]).startswith("The packaged yml's own budget for these cells is 20000 offline steps")
    assert _budget_sentence([5000, 20000]).startswith("The packaged yml's own budgets for these cells are 5000-20000")


def test_experiment_errors_are_one_line(tmp_path, capsys):
    assert main(["experiment", "uniform", "--env", "Pendulum-v1", "--algos", "ppo", "--steps", "10", "-f", str(tmp_path)]) == 2
    assert "unknown algorithm 'ppo'" in capsys.readouterr().err
    assert main(["experiment", "offline", "--datasets", "x/y-v0", "--algos", "sac", "--steps", "10", "-f", str(tmp_path)]) == 2
    assert "cannot (use sacn" in capsys.readouterr().err


def test_plots_with_their_numbers_beside(tmp_path, capsys):
    folder = tmp_path / "run"
    run_experiment(_cells(), str(folder), jobs=0, progress=False)
    assert main(["plot", str(folder)]) == 0
    names = sorted(os.listdir(folder / "plots"))
    kinds = ["curves", "histogram", "regret", "grid"]
    expected = [f"{kind}-Pendulum-v1.{ext}" for kind in kinds[:3] for ext in ("png", "csv")]
    expected += [f"grid-Pendulum-v1-{algo}.{ext}" for algo in ("afu", "sac") for ext in ("png", "csv")]
    assert names == sorted(expected)
    for name in names:
        assert os.path.getsize(folder / "plots" / name) > 0
    results = json.load(open(folder / "results.json"))
    with open(folder / "plots" / "curves-Pendulum-v1.csv") as f:
        rows = [line.strip().split(",") for line in f][1:]
    sac = [r for r in rows if r[0] == "sac"]
    assert [int(r[1]) for r in sac] == [100, 200]
    np.testing.assert_allclose([float(r[2]) for r in sac], results["sac/Pendulum-v1"]["iqm"])
    with open(folder / "plots" / "histogram-Pendulum-v1.csv") as f:
        assert sum(1 for _ in f) == 1 + 2 * 2  # header, then the last point of each of 2 seeds, for 2 algorithms
    assert main(["plot", str(tmp_path)]) == 2 and "holds no experiment.json" in capsys.readouterr().err
    # a run in progress (drained, or stopped) has no results.json yet: its finished cells are plotted
    os.remove(folder / "results.json")
    shutil.rmtree(folder / "plots")
    shutil.rmtree(folder / "cells" / _cells()[0].name)
    assert main(["plot", str(folder)]) == 0
    with open(folder / "plots" / "histogram-Pendulum-v1.csv") as f:
        assert sum(1 for _ in f) == 1 + 2 + 1  # sac now has one finished seed
    for name in os.listdir(folder / "cells"):
        shutil.rmtree(folder / "cells" / name)
    assert main(["plot", str(folder)]) == 2 and "no cell has finished yet" in capsys.readouterr().err


def test_offline_to_online_on_the_evaluation_episodes_of_online_runs(tmp_path, minari_root):
    from sb3_offline.datasets import load_offline_data
    from sb3_offline.experiments.offline_to_online import source_dataset, source_dataset_id

    dataset = source_dataset_id("Pendulum-v1", ("sac", "afu"), 200, eval_freq=100, eval_episodes=1)
    assert dataset == "experiments/pendulum/sac-afu-200-eval1x100-seed0-v0"
    source_dataset(dataset, "Pendulum-v1", ("sac", "afu"), steps=200, eval_freq=100, eval_episodes=1, jobs=2)
    data = load_offline_data(dataset)
    # 2 runs x 2 evaluation points x 1 deterministic episode of 200 steps
    assert data.n_episodes == 4 and len(data) == 800
    cells = [Cell("offline-to-online", algo, 0, 100, dataset=dataset, eval_freq=50, eval_episodes=1,
                  hyperparams={**TINY, "offline_steps": 60}) for algo in ("iql", "sac")]  # fmt: skip
    folder = tmp_path / "o2o"
    results = run_experiment(cells, str(folder), jobs=0, progress=False)
    for algo in ("iql", "sac"):
        assert results[f"{algo}/{dataset}"]["timesteps"] == [50, 100]
        cell = folder / "cells" / f"{algo}__{dataset.replace('/', '-')}__seed0"
        assert json.load(open(cell / "result.json"))["timesteps"] == 100
    from sb3_offline import SACN

    # SAC offline is SAC-N with 2 critics; online training starts at the switch (no random warm-up)
    sac = SACN.load(folder / "cells" / f"sac__{dataset.replace('/', '-')}__seed0" / "model.zip")
    assert sac.policy.n_critics == 2 and sac.learning_starts == 0
    from sb3_offline.experiments.plots import _switch

    assert _switch(str(folder)) == 60  # the curves mark the switch
    entry = results[f"iql/{dataset}"]
    # The study's regret is over the online points only: here the one at 100 (the one at 50 is offline).
    assert entry["regret_from_timestep"] == 60 and entry["study_regret"] == 0.0
    # the page's IQM at the switch: the last offline evaluation, at 50, named since it is not at the switch
    from sb3_offline.experiments.report import _at_switch

    assert _at_switch(entry) == f"{entry['iqm'][0]:.1f} [{entry['iqm_low'][0]:.1f}, {entry['iqm_high'][0]:.1f}] (step 50)"
    # scripts/curve_summary.py: each cell's curve seed by seed, its switch the last offline evaluation
    rows = _load_script("curve_summary").curve_summary(str(folder))
    returns = np.load(folder / "cells" / f"iql__{dataset.replace('/', '-')}__seed0" / "evaluations.npz")["results"].mean(1)
    assert [r["algo"] for r in rows] == ["iql", "sac"] and rows[0]["seed"] == 0
    assert rows[0]["at_switch"] == round(float(returns[0]), 1)  # at 50, the last offline point
    assert rows[0]["mean"] == rows[0]["min"] == rows[0]["max"] == rows[0]["final"] == round(float(returns[1]), 1)


def _load_script(name: str):
    import importlib.util

    spec = importlib.util.spec_from_file_location(name, os.path.join(os.path.dirname(__file__), "..", "scripts",
                                                                      f"{name}.py"))  # fmt: skip
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_curve_summary_gives_where_the_offline_phase_peaked(tmp_path):
    from dataclasses import asdict

    from sb3_offline.experiments.cell import Cell

    cell = Cell("offline-to-online", "calql", 0, 6000, dataset="sb3-offline/pendulum/medium-replay-v0",
                hyperparams={"offline_steps": 4000})  # fmt: skip
    (tmp_path / "experiment.json").write_text(json.dumps({"cells": [asdict(cell)]}))
    (tmp_path / "cells" / cell.name).mkdir(parents=True)
    # two episodes an evaluation: means -900, -700, -800, -1000 offline (the last one the switch), then -300, -200
    results = np.array([[-1000, -800], [-600, -800], [-800, -800], [-1100, -900], [-400, -200], [-200, -200]])
    np.savez(tmp_path / "cells" / cell.name / "evaluations.npz", timesteps=np.arange(1, 7) * 1000, results=results)
    (row,) = _load_script("curve_summary").curve_summary(str(tmp_path))
    assert row["at_switch"] == -1000.0 and row["offline_best"] == -700.0 and row["offline_best_step"] == 2000
    assert (row["mean"], row["min"], row["max"], row["final"]) == (-250.0, -300.0, -200.0, -200.0)


def test_offline_to_online_from_the_command_line(tmp_path, minari_root, capsys):
    folder = tmp_path / "run"
    argv = ["experiment", "offline-to-online", "--env", "MountainCarContinuous-v0", "--algos", "iql", "--seeds", "1",
            "--offline-steps", "50", "--online-steps", "50", "--source-steps", "100", "--sources", "sac",
            "--eval-freq", "50", "--eval-episodes", "1", "-f", str(folder), "--jobs", "0",
            "-params", "policy_kwargs:dict(net_arch=[16])", "batch_size:32"]  # fmt: skip
    assert main(argv) == 0
    dataset = "experiments/mountaincarcontinuous/sac-100-eval1x50-seed0-v0"
    assert f"iql/{dataset}: final IQM" in capsys.readouterr().out
    entry = json.load(open(folder / "results.json"))[f"iql/{dataset}"]
    assert entry["timesteps"] == [50, 100] and entry["regret_from_timestep"] == 50
    # the page puts the IQM at the switch (the last offline evaluation) beside the final one
    from sb3_offline.experiments.report import section

    at = lambda k: f"{entry['iqm'][k]:.1f} [{entry['iqm_low'][k]:.1f}, {entry['iqm_high'][k]:.1f}]"  # noqa: E731
    page = "\n".join(section(str(folder)))
    assert f"| {dataset} | iql | 1 (mean [range]) | {at(0)} | {at(1)} |" in page
    # and the data's own level, from the fingerprint the cell recorded
    fingerprint = json.load(open(folder / "cells" / f"iql__{dataset.replace('/', '-')}__seed0" / "result.json"))[
        "dataset_fingerprint"]  # fmt: skip
    assert f"The data, `{dataset}`: {int(fingerprint['n_episodes'])} episodes" in page
    assert f"mean episode return {float(fingerprint['mean_return']):.1f}" in page


def test_the_results_page_is_generated_from_run_folders(tmp_path):

    folder = tmp_path / "run"
    argv = ["experiment", "uniform", "--env", "Pendulum-v1", "--algos", "sac", "--seeds", "2", "--steps", "100",
            "--eval-freq", "50", "--eval-episodes", "1", "-f", str(folder), "--jobs", "0", "--quiet",
            "-params", "policy_kwargs:dict(net_arch=[16])"]  # fmt: skip
    assert main(argv) == 0
    command = json.load(open(folder / "experiment.json"))["command"]
    assert command.startswith("sb3-offline experiment uniform") and "'policy_kwargs:dict(net_arch=[16])'" in command
    page = tmp_path / "results.md"
    assert main(["report", str(folder), "-o", str(page)]) == 0
    text = page.read_text()
    entry = json.load(open(folder / "results.json"))["sac/Pendulum-v1"]
    assert command in text and f"sb3-offline report {folder} -o {page}" in text
    row = (f"| Pendulum-v1 | sac | 2 (mean [range]) | {entry['final_iqm']:.1f} [{entry['final_iqm_low']:.1f}, "
           f"{entry['final_iqm_high']:.1f}] |")  # 2 seeds: their mean and range, not an IQM  # fmt: skip
    finals = entry["final_returns"]
    assert entry["statistic"] == "mean" and entry["final_iqm"] == pytest.approx(sum(finals) / 2)
    assert (entry["final_iqm_low"], entry["final_iqm_high"]) == (min(finals), max(finals))
    assert row in text and "| -138.4 |" in text  # ours, and the study's SAC on Pendulum beside it
    assert "Scale: 100 steps, 2 seeds, 1 evaluation episodes every 50 steps; hyperparameters: see the command." in text
    # the curves and the Pendulum grids are drawn and shown beside the page
    figures = sorted(os.listdir(tmp_path / "figures" / "results"))
    assert figures == ["run-curves-Pendulum-v1.png", "run-grid-Pendulum-v1-sac.png"]
    assert "![run: grid-Pendulum-v1-sac](figures/results/run-grid-Pendulum-v1-sac.png)" in text
    # A figure the page no longer shows is removed: of the run folders reported, or of any folder when the page is
    # of a whole store (a run folder that went). The page's own stay, a Pendulum grid included where its model is
    # not on this machine (the results store leaves the model zips out) and it was drawn from the same cell.
    shown = tmp_path / "figures" / "results"
    (shown / "gone-curves-Pendulum-v1.png").write_bytes(b"")
    (shown / "run-longer-curves-Pendulum-v1.png").write_bytes(b"")  # a folder whose name extends this one's
    (shown / "notes.txt").write_text("not an image")
    for model in folder.glob("cells/*/model.zip"):
        model.unlink()
    assert main(["report", str(folder), "-o", str(page), "--no-figures"]) == 0  # touches nothing
    assert main(["report", str(folder), "-o", str(page)]) == 0  # this run folder's page: another folder's image stays
    assert sorted(os.listdir(shown)) == sorted(
        ["gone-curves-Pendulum-v1.png", "notes.txt", "run-longer-curves-Pendulum-v1.png", *figures])
    assert "![run: grid-Pendulum-v1-sac](figures/results/run-grid-Pendulum-v1-sac.png)" in page.read_text()
    assert main(["report", str(tmp_path), "-o", str(page)]) == 0  # the store's page: it goes
    assert sorted(os.listdir(shown)) == ["notes.txt", *figures]
    from sb3_offline.experiments.plots import png_source

    assert png_source(str(shown / "run-grid-Pendulum-v1-sac.png")).startswith("sac__Pendulum-v1__seed0 ")
    # Each page owns a figures folder named after it: a second page, of a whole store with another run folder,
    # written beside this one, removes none of this page's images and puts its own in figures/second/.
    other = tmp_path / "store" / "other"
    other.parent.mkdir()
    shutil.copytree(folder, other)
    second = tmp_path / "second.md"
    assert main(["report", str(other.parent), "-o", str(second)]) == 0  # a page of a whole store
    assert sorted(os.listdir(shown)) == ["notes.txt", *figures]
    assert os.listdir(tmp_path / "figures" / "second") == ["other-curves-Pendulum-v1.png"]
    assert "![other: curves-Pendulum-v1](figures/second/other-curves-Pendulum-v1.png)" in second.read_text()
    import matplotlib.pyplot as plt

    plt.figure().savefig(shown / "run-grid-Pendulum-v1-sac.png", metadata={"Source": "sac__Pendulum-v1__seed0 0000"})
    plt.close("all")
    assert main(["report", str(tmp_path), "-o", str(page)]) == 0  # a grid of another training of the cell: dropped
    assert "run-grid-Pendulum-v1-sac.png" not in os.listdir(shown) and "grid-Pendulum" not in page.read_text()


def test_the_headline_says_pair_by_pair_whether_the_study_s_ordering_holds():
    """The study's order by regret on LunarLander is AFU < SAC < Cal-QL < IQL. Each pair of the algorithms present
    holds, is reversed, or is not separated, by the 95 % intervals of the regret (from 4 seeds on; below, the seeds'
    ranges)."""
    from sb3_offline.experiments.study import study_ordering

    def entry(algo, regret, low, high):
        return {"algo": algo, "target": "experiments/lunarlandercontinuous/x-v0", "seeds": [0, 1, 2],
                "study_regret": regret, "study_regret_low": low, "study_regret_high": high}  # fmt: skip

    results = {"a": entry("afu", 10.0, 8.0, 12.0), "s": entry("sac", 11.0, 9.0, 13.0),
               "c": entry("calql", 5.0, 4.0, 6.0), "i": entry("iql", 30.0, 25.0, 35.0)}  # fmt: skip
    text = study_ordering(results, in_progress=True)[0]
    assert "lowest first: afu < sac < calql < iql. Here (3 seeds): calql < afu < sac < iql so far." in text
    assert "with the seeds' ranges of the regret" in text and "afu < sac is not separated (the ranges overlap)" in text
    assert "afu < calql is reversed" in text and "sac < calql is reversed" in text
    assert "afu < iql holds" in text and "calql < iql holds" in text and text.count(";") == 5  # all 6 pairs
    assert study_ordering({"a": results["a"]}) == []  # one algorithm: nothing to order
    one = {k: {**e, "seeds": [0]} for k, e in results.items() if k in "as"}
    assert "Here (1 seed): afu < sac. Pair by pair, with the seeds' ranges of the regret: afu < sac is not judged yet" in (
        study_ordering(one)[0])  # fmt: skip
    five = {k: {**e, "seeds": [0, 1, 2, 3, 4]} for k, e in results.items()}  # the study's 5: rliable's intervals
    assert "with the 95 % intervals of the regret" in study_ordering(five)[0]
    assert "afu < sac is not separated (the intervals overlap)" in study_ordering(five)[0]
    mixed = {"a": results["a"], "c": {**results["c"], "seeds": [0]}}  # a run in progress: seeds differ
    assert "Here (1 to 3 seeds an algorithm): calql < afu" in study_ordering(mixed)[0]
    assert study_ordering({"a": results["a"], "x": entry("td3", 1.0, 0.0, 2.0)}) == []  # not one of the study's
    other = {"a": results["a"], "s": {**results["s"], "target": "Pendulum-v1"}}
    assert study_ordering(other) == []  # only LunarLander's entries are held against the study's LunarLander order
    # with a fixed return to take the regret against, the same pairs by that regret too
    fixed = {k: {**e, "reference": 200.0, "reference_regret": r, "reference_regret_low": r - 1,
                 "reference_regret_high": r + 1} for (k, e), r in zip(results.items(), (5.0, 20.0, 10.0, 30.0))}  # fmt: skip
    lines = study_ordering(fixed)
    assert len(lines) == 4 and "Here (3 seeds): calql < afu < sac < iql." in lines[0]
    assert lines[2].startswith("By the regret against 200, lowest first here: afu < calql < sac < iql. The study's "
                               "order pair by pair, by it: afu < sac holds; afu < calql holds; afu < iql holds; "
                               "sac < calql is reversed;")  # fmt: skip


def test_the_page_puts_the_headline_first_then_the_offline_tables(tmp_path):
    """Sections go by kind (the study's LunarLander offline-to-online, offline, uniform, other offline-to-online,
    selection), then by folder name."""
    from sb3_offline.experiments.report import _in_page_order

    kinds = {"a-select": ("select", "d/x-v0"), "b-o2o": ("offline-to-online", "sb3-offline/pendulum/medium-v0"),
             "c-headline": ("offline-to-online", "experiments/lunarlandercontinuous/sac-afu-v0"),
             "d-offline": ("offline", "sb3-offline/cartpole/medium-v0"), "e-uniform": ("uniform", None),
             "a-offline": ("offline", "sb3-offline/acrobot/medium-v0")}  # fmt: skip
    for name, (protocol, dataset) in kinds.items():
        os.makedirs(tmp_path / name)
        with open(tmp_path / name / "experiment.json", "w") as f:
            json.dump({"cells": [{"protocol": protocol, "dataset": dataset, "env": "Pendulum-v1"}]}, f)
    order = [os.path.basename(p) for p in _in_page_order([str(tmp_path / n) for n in kinds])]
    assert order == ["c-headline", "a-offline", "d-offline", "e-uniform", "b-o2o", "a-select"]


def test_a_section_shows_its_curves_and_regret_then_its_grids_in_the_table_s_order():
    """Grids drawn here and grids kept from before (their cells' models are not on this machine) go in the table's
    order, after the curves and the regret bars, whichever of them was drawn."""
    from sb3_offline.experiments.page_figures import in_figure_order

    results = {f"{algo}/d": {"algo": algo, "target": "d"} for algo in ("calql", "calql[a]", "calql[b]")}
    drawn = ["curves-d.png", "grid-d-calql-b.png", "regret-d.png"]
    kept = ["grid-d-calql.png", "grid-d-calql-a.png"]
    assert in_figure_order([*drawn, *kept], results) == [
        "curves-d.png", "regret-d.png", "grid-d-calql.png", "grid-d-calql-a.png", "grid-d-calql-b.png"]


def test_the_page_takes_lunarlander_s_regret_against_its_solved_return_too(tmp_path):
    """Offline-to-online, where the command gave no ``--reference-return``: the page's regret is also taken against
    200 for LunarLander (Gymnasium's docstring calls an episode of at least 200 a solution), each entry by its own
    evaluation env; an experiment's own reference wins, and the offline table gets none."""
    from sb3_offline.experiments.cell import Cell
    from sb3_offline.experiments.report import page_reference
    from sb3_offline.experiments.runner import collect_results

    def experiment(protocol="offline-to-online", reference=None):
        return {"reference": reference, "cells": [{"protocol": protocol}]}

    assert page_reference(experiment()) == {"LunarLanderContinuous-v3": 200.0}
    assert page_reference(experiment(reference=-50.0)) == -50.0
    assert page_reference(experiment("offline")) is None
    cells = []
    for algo, env_id in (("afu", "LunarLanderContinuous-v3"), ("sac", "Pendulum-v1")):  # two envs in one experiment
        cell = Cell("offline-to-online", algo, 0, 100, dataset=f"experiments/{algo}-v0")
        os.makedirs(tmp_path / "cells" / cell.name)
        np.savez(tmp_path / "cells" / cell.name / "evaluations.npz", timesteps=np.array([50, 100]),
                 results=np.array([[100.0], [150.0]]), ep_lengths=np.ones((2, 1)))  # fmt: skip
        with open(tmp_path / "cells" / cell.name / "result.json", "w") as f:
            json.dump({"env_id": env_id, "mean_return": 150.0}, f)
        cells.append(cell)
    results = collect_results(cells, str(tmp_path), page_reference(experiment()))
    lunar, pendulum = results["afu/experiments/afu-v0"], results["sac/experiments/sac-v0"]
    assert lunar["env_id"] == "LunarLanderContinuous-v3" and lunar["reference_regret"] == pytest.approx(150.0)
    assert "reference_regret" not in pendulum and pendulum["env_id"] == "Pendulum-v1"
    # the regret bars: the regret against 200 beside the study's where there is one, in the figure's CSV too
    from sb3_offline.experiments.plots import plot_run

    with open(tmp_path / "experiment.json", "w") as f:
        json.dump({"cells": [{"protocol": "offline-to-online", "hyperparams": {}}]}, f)
    plot_run(str(tmp_path), results)
    with open(tmp_path / "plots" / "regret-experiments-afu-v0.csv") as f:
        assert f.readline().strip() == "algo,study_regret,study_regret_low,study_regret_high,reference_regret," \
                                       "reference_regret_low,reference_regret_high"  # fmt: skip
    with open(tmp_path / "plots" / "regret-experiments-sac-v0.csv") as f:
        assert f.readline().strip() == "algo,study_regret,study_regret_low,study_regret_high"


def test_the_pendulum_grid_shows_each_algorithm_s_own_value_and_its_policy(tmp_path, pendulum_small):
    """Figures 22-31 of the study: V over (theta, theta_dot) and the deterministic action; V is AFU's and IQL's own
    state-value network, the critic at the policy's action for the others."""
    import torch as th
    from stable_baselines3 import DDPG, SAC

    from sb3_offline import AFU, IQL
    from sb3_offline.experiments.plots import pendulum_grid, plot_pendulum_grid

    models = {
        "sac": SAC("MlpPolicy", "Pendulum-v1", policy_kwargs={"net_arch": [16]}, seed=0),
        "ddpg": DDPG("MlpPolicy", "Pendulum-v1", policy_kwargs={"net_arch": [16]}, seed=0),
        "afu": AFU("MlpPolicy", "Pendulum-v1", policy_kwargs={"net_arch": [16]}, seed=0),
        "iql": IQL("MlpPolicy", "Pendulum-v1", dataset=pendulum_small, policy_kwargs={"net_arch": [16]}, seed=0),
    }
    for name, model in models.items():
        grid = pendulum_grid(model, resolution=5)
        assert grid["value"].shape == grid["action"].shape == (5, 5)
        assert grid["theta"][0].tolist() == pytest.approx(np.linspace(-np.pi, np.pi, 5).tolist())
        assert grid["theta_dot"][:, 0].tolist() == pytest.approx([-8.0, -4.0, 0.0, 4.0, 8.0])
        # the grid's centre is the upright pendulum at rest: observation (cos 0, sin 0, 0)
        obs = np.array([[1.0, 0.0, 0.0]], dtype=np.float32)
        action, _ = model.predict(obs, deterministic=True)
        assert grid["action"][2, 2] == pytest.approx(float(action[0, 0]), abs=1e-5)
        assert np.all(np.abs(grid["action"]) <= 2.0)
        policy = model.policy
        with th.no_grad():
            tensor = th.as_tensor(obs)
            if name in ("afu", "iql"):
                expected = policy.value(tensor)
            else:
                expected = th.stack(policy.critic(tensor, policy._predict(tensor, deterministic=True))).min(dim=0).values
        assert grid["value"][2, 2] == pytest.approx(float(expected), abs=1e-5)
    with th.no_grad():  # AFU's V is not its critic's output at the policy's action
        tensor = th.as_tensor(np.array([[1.0, 0.0, 0.0]], dtype=np.float32))
        afu = models["afu"].policy
        q_at_pi = th.stack(afu.critic(tensor, afu._predict(tensor, deterministic=True))).min(dim=0).values
    assert float(q_at_pi) != pytest.approx(pendulum_grid(models["afu"], resolution=5)["value"][2, 2])
    written = plot_pendulum_grid(models["sac"], str(tmp_path), "grid-sac", "sac", resolution=5)
    assert sorted(os.path.basename(p) for p in written) == ["grid-sac.csv", "grid-sac.png"]
    with open(tmp_path / "grid-sac.csv") as f:
        assert next(f).strip() == "theta,theta_dot,value,action" and sum(1 for _ in f) == 25



def _tiny_uniform(folder, algos: list[str], seeds: int, eval_freq: int) -> list[str]:
    """A uniform experiment on Pendulum of 100 steps, tiny networks, in this process."""
    return ["experiment", "uniform", "--env", "Pendulum-v1", "--algos", *algos, "--seeds", str(seeds), "--steps", "100",
            "--eval-freq", str(eval_freq), "--eval-episodes", "1", "-f", str(folder), "--jobs", "0", "--quiet",
            "-params", "policy_kwargs:dict(net_arch=[16])", "batch_size:32"]  # fmt: skip

def test_the_study_s_protocols_use_its_hyperparameters_under_the_user_s(tmp_path):
    from sb3_offline import AFU
    from sb3_offline.experiments.study import study_hyperparams

    folder = tmp_path / "run"
    argv = _tiny_uniform(folder, ["afu", "sac"], seeds=1, eval_freq=100)
    assert main(argv) == 0
    cells = {c["algo"]: c["hyperparams"] for c in json.load(open(folder / "experiment.json"))["cells"]}
    assert cells["afu"] == {**study_hyperparams("afu"), "policy_kwargs": {"net_arch": [16]}, "batch_size": 32}
    assert cells["afu"]["rho"] == 0.5 and "rho" not in cells["sac"] and cells["sac"]["tau"] == 0.01
    model = AFU.load(folder / "cells" / "afu__Pendulum-v1__seed0" / "model.zip")
    assert (model.rho, model.tau, model.batch_size, model.buffer_size) == (0.5, 0.01, 32, 200_000)
    bare = tmp_path / "bare"
    assert main([*argv[:-8], "-f", str(bare), "--jobs", "0", "--quiet", "--no-study-hyperparams"]) == 0
    cells = {c["algo"]: c["hyperparams"] for c in json.load(open(bare / "experiment.json"))["cells"]}
    assert cells == {"afu": {}, "sac": {}}
    assert AFU.load(bare / "cells" / "afu__Pendulum-v1__seed0" / "model.zip").rho == 0.2  # AFU-alpha's default


def test_the_offline_protocol_s_budget_defaults_to_the_yml_s(tmp_path, pendulum_small):
    from sb3_offline.experiments.cell import yml_offline_steps

    # by the dataset's env (Pendulum-v1) in iql.yml and edac.yml
    assert yml_offline_steps("iql", pendulum_small.id) == 20_000 and yml_offline_steps("edac", pendulum_small.id) == 12_000
    folder = tmp_path / "run"
    argv = ["experiment", "offline", "--datasets", pendulum_small.id, "--algos", "iql", "--seeds", "1",
            "--eval-freq", "30", "--eval-episodes", "1", "-f", str(folder), "--jobs", "0", "--quiet",
            "-params", "offline_steps:60", "policy_kwargs:dict(net_arch=[16])", "batch_size:32"]  # fmt: skip
    assert main(argv) == 0  # no --steps: -params offline_steps, else the yml's
    (cell,) = json.load(open(folder / "experiment.json"))["cells"]
    assert cell["steps"] == 60
    assert json.load(open(folder / "results.json"))[f"iql/{pendulum_small.id}"]["timesteps"] == [30, 60]


def test_the_flattened_rule_of_the_page():
    from sb3_offline.experiments.report import flattened

    entry = {"final_iqm": -150.0, "final_iqm_low": -160.0, "final_iqm_high": -140.0}
    assert flattened({**entry, "iqm": [-1500.0, -900.0, -400.0, -200.0, -155.0, -152.0, -149.0, -151.0, -148.0, -150.0]})
    assert not flattened({**entry, "iqm": [-1500.0, -1400.0, -1300.0, -1200.0, -1100.0, -900.0, -700.0, -500.0,
                                           -300.0, -150.0]})  # fmt: skip
    assert not flattened({**entry, "iqm": [-150.0]})  # one point says nothing of a curve


def test_the_offline_table_shows_the_data_s_own_return_beside_the_algorithms():
    """A recipe dataset's row carries its episodes' mean return, from the pinned reference (no dataset needed); a
    dataset that is not a recipe has the column empty, and a table without recipes has none."""
    import json as json_

    from sb3_offline.datasets.references import pinned_folder
    from sb3_offline.experiments.report import _offline_pivot

    def entry(algo, target):
        return {"algo": algo, "target": target, "final_iqm": 200.0, "final_iqm_low": 190.0, "final_iqm_high": 210.0,
                "iqm": [200.0, 200.0], "seeds": [0, 1, 2]}  # fmt: skip

    with open(os.path.join(pinned_folder("cartpole"), "reference.json")) as f:
        returns = json_.load(f)["fingerprints"]["medium"]["episode_returns"]
    results = {"a": entry("discrete_cql", "sb3-offline/cartpole/medium-v0"), "b": entry("discrete_cql", "d/x-v0")}
    text = "\n".join(_offline_pivot(results))
    shown = "200.0 [190.0, 210.0] · 3 (mean [range])"  # three seeds: their mean and range, labelled so
    row = f"| sb3-offline/cartpole/medium-v0 | {np.mean(returns):.1f} ({len(returns)} episodes) | {shown} |"
    assert row in text and f"{np.mean(returns):.1f}" == "216.5"  # (the medium data's mean, as the docs say)
    assert f"| d/x-v0 |  | {shown} |" in text and "the data (mean episode return)" in text
    assert "the data (mean episode return)" not in "\n".join(_offline_pivot({"b": results["b"]}))


def test_a_run_in_progress_is_reported_from_its_finished_cells(tmp_path):
    folder = str(tmp_path / "run")
    cells = _cells(steps=100)
    run_experiment(cells[:2], folder, jobs=0, progress=False)  # the sac cells only
    with open(os.path.join(folder, "experiment.json")) as f:
        experiment = json.load(f)
    experiment["cells"] = [runner.asdict(c) for c in cells]  # as the whole command left it, killed after two cells
    with open(os.path.join(folder, "experiment.json"), "w") as f:
        json.dump(experiment, f)
    page = tmp_path / "page.md"
    assert main(["report", folder, "-o", str(page), "--no-figures"]) == 0
    text = page.read_text()
    assert "In progress: 2 of its 4 cells have finished" in text
    assert "| Pendulum-v1 | sac |" in text and "| Pendulum-v1 | afu |" not in text
    # a hand-written reading of the numbers (NOTES.md) goes into the section, saying when cells finished since
    with open(os.path.join(folder, "NOTES.md"), "w") as f:
        f.write("<!-- written at 1 cells -->\nSAC learns here.\n")
    assert main(["report", folder, "-o", str(page), "--no-figures"]) == 0
    text = page.read_text()
    assert "written at 1 finished cells, 2 now: its figures may have moved" in text and "\nSAC learns here.\n" in text
    assert "<!--" not in text
    with open(os.path.join(folder, "NOTES.md"), "w") as f:
        f.write("<!-- written at 2 cells -->\nSAC learns here.\n")
    assert main(["report", folder, "-o", str(page), "--no-figures"]) == 0
    assert "may have moved" not in page.read_text() and "run/NOTES.md`):**" in page.read_text()
    # a folder whose command has started but no cell finished: named in a line, no section of its own
    os.makedirs(tmp_path / "store")
    shutil.copytree(folder, tmp_path / "store" / "run")
    shutil.copytree(folder, tmp_path / "store" / "fresh")
    shutil.rmtree(tmp_path / "store" / "fresh" / "cells")
    assert main(["report", str(tmp_path / "store"), "-o", str(page), "--no-figures"]) == 0
    text = page.read_text()
    assert "Started, with no cell finished yet: fresh." in text and "(fresh)" not in text and "(run)" in text


def test_the_results_store_is_small_and_every_folder_in_it_makes_the_page():
    """``results/`` (committed): under 20 MB, no model zips or checkpoints, and the page generator reads all of it
    (``folder_results`` is what each of the page's sections reads and computes; the page's own assembly is checked on
    small run folders above, so the store's statistics are not computed a second time here)."""
    root = os.path.join(os.path.dirname(__file__), "..")
    store = os.path.join(root, "results")
    tracked = subprocess.run(["git", "ls-files", "results"], capture_output=True, text=True, cwd=root).stdout.split()
    assert tracked, "the results store is empty"
    # what the repository holds (a checkout may also have the ignored model zips and checkpoints beside)
    assert sum(os.path.getsize(os.path.join(root, t)) for t in tracked if os.path.isfile(os.path.join(root, t))) < 20 * 2**20
    assert not [t for t in tracked if t.endswith((".zip", ".pkl")) or "/checkpoints/" in t or "/plots/" in t]
    from sb3_offline.datasets.references import is_recipe_id
    from sb3_offline.experiments.cell_records import off_reference
    from sb3_offline.experiments.report import folder_results, run_folders

    finished = 0
    for folder in run_folders([store]):
        experiment, results, done = folder_results(folder)  # every folder reads, a run in progress included
        assert experiment["cells"] and experiment["command"].startswith("sb3-offline experiment")
        # every cell on a pinned recipe recorded its data's sha256, the bytes a build of it writes today
        assert off_reference(folder, experiment["cells"]) == {}, folder
        for cell in experiment["cells"]:
            path = os.path.join(folder, "cells", Cell(**cell).name, "result.json")
            if cell.get("dataset") and is_recipe_id(cell["dataset"]) and os.path.isfile(path):
                assert len(json.load(open(path))["dataset_fingerprint"]["sha256"]) == 64, path
        finished += done
    assert finished >= 1, "no finished cell in the results store"


def test_plot_run_names_a_results_json_that_is_not_json(tmp_path):
    from sb3_offline.experiments.plots import plot_run

    (tmp_path / "results.json").write_text('{"sac/Pendulum-v1": {"iqm": [1.0,')  # cut short
    with pytest.raises(ValueError, match=r"results\.json is not valid JSON.*rerun the experiment command"):
        plot_run(str(tmp_path))


def test_a_run_folder_refuses_cells_on_other_bytes_of_its_dataset(tmp_path, pendulum_small):
    """Each cell records its data's fingerprint; more cells on a dataset of the same id and other bytes are refused."""
    folder = str(tmp_path / "run")
    cells = [Cell("offline", "iql", seed, 20, dataset=pendulum_small.id, eval_freq=20, eval_episodes=1, hyperparams=TINY)
             for seed in (0, 1)]  # fmt: skip
    run_experiment(cells[:1], folder, jobs=0, progress=False)
    path = os.path.join(folder, "cells", cells[0].name, "result.json")
    result = json.load(open(path))
    assert len(result["dataset_fingerprint"]["sha256"]) == 64
    run_experiment(cells, folder, jobs=0, progress=False)  # the same bytes: goes on
    result["dataset_fingerprint"]["sha256"] = "0" * 64  # as if it had been trained on another build of the id
    json.dump(result, open(path, "w"))
    with pytest.raises(ValueError, match="other bytes under one name"):
        run_experiment([*cells, dataclasses.replace(cells[0], seed=2)], folder, jobs=0, progress=False)


def test_the_page_names_cells_trained_on_other_bytes_than_a_pinned_recipe_s_reference(tmp_path):
    """A cell whose data's fingerprint is not the pinned reference of its recipe id (another machine's build, or an
    older pinning) is named on its section; one on the reference's bytes is not."""
    from sb3_offline.datasets.references import reference_sha256
    from sb3_offline.experiments.cell_records import off_reference
    from sb3_offline.experiments.report import section

    folder = str(tmp_path / "run")
    cells = _cells(steps=100)[:2]
    run_experiment(cells, folder, jobs=0, progress=False)
    recipe = "sb3-offline/pendulum/medium-v0"
    assert len(reference_sha256(recipe)) == 64 and reference_sha256("Pendulum-v1") is None
    for cell, sha in zip(cells, (reference_sha256(recipe), "ab" * 32)):
        path = os.path.join(folder, "cells", cell.name, "result.json")
        result = json.load(open(path))
        result["dataset_fingerprint"] = {"dataset": recipe, "sha256": sha, "total_steps": 50000, "n_episodes": 250}
        json.dump(result, open(path, "w"))
    stored = [runner.asdict(c) for c in cells]
    assert off_reference(folder, stored) == {recipe: {"ab" * 32: [cells[1].name]}}
    text = "\n".join(section(folder))
    assert "**Not the published data:** 1 of its cells was trained on bytes of `sb3-offline/pendulum/medium-v0` " \
           "(sha256 abababababababab...) other than its pinned reference's" in text  # fmt: skip
    assert "sb3-offline collect --recipe --dataset-id sb3-offline/pendulum/medium-v0 --overwrite" in text
    assert f"remove those cells ({cells[1].name})" in text
    # data from a behaviour trained locally is other data by choice: not flagged
    result["dataset_fingerprint"]["behaviour"] = "trained locally"
    json.dump(result, open(path, "w"))
    assert off_reference(folder, stored) == {} and "Not the published data" not in "\n".join(section(folder))


def test_the_page_names_cells_trained_under_an_earlier_yml_entry(tmp_path, pendulum_small):
    """A finished cell whose recorded model arguments are not what its settings give now (its yml entry changed
    since) is named on its section, with the keys that moved, and the command refuses it as the note says."""
    from sb3_offline.experiments.cell_records import moved_arguments
    from sb3_offline.experiments.report import section

    folder = str(tmp_path / "run")
    cells = [Cell("offline", "iql", seed, 20, dataset=pendulum_small.id, eval_freq=20, eval_episodes=1, hyperparams=TINY)
             for seed in (0, 1)]  # fmt: skip
    run_experiment(cells, folder, jobs=0, progress=False)
    stored = [runner.asdict(c) for c in cells]
    assert moved_arguments(folder, stored) == {} and "earlier yml entry" not in "\n".join(section(folder))
    path = os.path.join(folder, "cells", cells[1].name, "result.json")
    result = json.load(open(path))
    result["model_arguments"]["tau"] = result["model_arguments"]["tau"] * 2  # as the entry gave it then
    json.dump(result, open(path, "w"))
    assert moved_arguments(folder, stored) == {cells[1].name: ["tau"]}
    text = "\n".join(section(folder))
    assert "**Trained under an earlier yml entry:** 1 of its cells was trained with other model arguments (`tau`) " \
           f"than the packaged yml gives it now ({cells[1].name})" in text  # fmt: skip
    with pytest.raises(ValueError, match="other model arguments"):
        run_experiment(cells, folder, jobs=0, progress=False)


def test_ablate_adds_one_run_per_changed_setting_beside_the_unchanged_one(tmp_path, capsys):
    folder = tmp_path / "run"
    argv = ["experiment", "uniform", "--env", "Pendulum-v1", "--algos", "sac", "ddpg", "--seeds", "1", "--steps", "100",
            "--eval-freq", "100", "--eval-episodes", "1", "-f", str(folder), "--jobs", "0", "--quiet",
            "-params", "policy_kwargs:dict(net_arch=[16])", "batch_size:32",
            "--ablate", "sac.gamma:0.9", "wide=sac.policy_kwargs:dict(net_arch=[24, 8])"]  # fmt: skip
    assert main(argv) == 0
    cells = sorted(os.listdir(folder / "cells"))
    assert cells == ["ddpg__Pendulum-v1__seed0", "sac[gamma=0.9]__Pendulum-v1__seed0", "sac[wide]__Pendulum-v1__seed0",
                     "sac__Pendulum-v1__seed0"]  # fmt: skip
    from stable_baselines3 import SAC

    def trained(cell):
        return SAC.load(folder / "cells" / cell / "model.zip")

    plain, gamma, wide = (trained(f"sac{v}__Pendulum-v1__seed0") for v in ("", "[gamma=0.9]", "[wide]"))
    assert (plain.gamma, gamma.gamma, wide.gamma) == (0.99, 0.9, 0.99)
    assert [layer.out_features for layer in wide.actor.latent_pi if hasattr(layer, "out_features")] == [24, 8]
    assert [layer.out_features for layer in plain.actor.latent_pi if hasattr(layer, "out_features")] == [16]
    results = json.load(open(folder / "results.json"))
    assert {"sac/Pendulum-v1", "sac[gamma=0.9]/Pendulum-v1", "sac[wide]/Pendulum-v1", "ddpg/Pendulum-v1"} == set(results)
    # each variant has its Pendulum grid, named without the label's brackets (a Markdown link would escape them)
    from sb3_offline.experiments.plots import plot_run

    grids = sorted(os.path.basename(p) for p in plot_run(str(folder)) if os.path.basename(p).startswith("grid-"))
    assert [g for g in grids if g.endswith(".png")] == ["grid-Pendulum-v1-ddpg.png", "grid-Pendulum-v1-sac-gamma=0.9.png",
                                                        "grid-Pendulum-v1-sac-wide.png", "grid-Pendulum-v1-sac.png"]
    # Refused, each with its reason: an algorithm not in --algos, the schedule, a label twice, a value with no name.
    base = argv[: argv.index("--ablate")]
    for ablate, reason in ((["td3.gamma:0.9"], "td3 is not among --algos"),
                           (["sac.offline_steps:10"], "cannot be ablated"),
                           (["x=sac.gamma:0.9", "x=sac.tau:0.1"], "the same label")):  # fmt: skip
        assert main([*base, "--ablate", *ablate]) == 2
        assert reason in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main([*base, "--ablate", "sac.policy_kwargs:dict(net_arch=[8])"])
    assert "name this change" in capsys.readouterr().err
    # --ablate given twice keeps both; one default label for two algorithms names two different variants
    from sb3_offline.cli import build_parser

    args = build_parser().parse_args([*base, "--ablate", "sac.gamma:0.9", "--ablate", "ddpg.gamma:0.9"])
    assert args.ablate == [("gamma=0.9", "sac", "gamma", 0.9), ("gamma=0.9", "ddpg", "gamma", 0.9)]


def _finished_as(folder, cell, stored_cell):
    """A finished cell's folder whose ``result.json`` records ``stored_cell`` (nothing trained)."""
    path = os.path.join(folder, "cells", cell.name)
    os.makedirs(path)
    json.dump({"cell": stored_cell}, open(os.path.join(path, "result.json"), "w"))


def test_a_finished_cell_of_other_settings_is_not_counted_as_done(tmp_path):
    """Cell folders are named by algorithm, label, data and seed: a finished cell trained with another --steps or
    -params value under the same name must stop the run, not be skipped as done."""
    from sb3_offline.experiments.integrity import check_same_cells

    folder = str(tmp_path / "run")
    cell = _cells()[0]
    stored = json.loads(json.dumps(dataclasses.asdict(cell)))
    _finished_as(folder, cell, stored)
    check_same_cells(folder, [cell])  # the same settings: done
    older = {k: v for k, v in stored.items() if k not in ("variant", "options")}  # a result of an older version
    check_same_cells(folder, [dataclasses.replace(cell, hyperparams={**TINY, "policy_kwargs": {"net_arch": (16,)}})])
    with pytest.raises(ValueError, match=r"steps: 200 there, 400 asked"):
        run_experiment([dataclasses.replace(cell, steps=400)], folder, jobs=0, progress=False)
    with pytest.raises(ValueError, match=r"hyperparams: .*batch_size.*64.*asked"):
        check_same_cells(folder, [dataclasses.replace(cell, hyperparams={**TINY, "batch_size": 64})])
    os.remove(os.path.join(folder, "cells", cell.name, "result.json"))
    json.dump({"cell": older}, open(os.path.join(folder, "cells", cell.name, "result.json"), "w"))
    check_same_cells(folder, [cell])


def test_a_finished_cell_whose_yml_entry_changed_since_is_not_counted_as_done(tmp_path, pendulum_small, monkeypatch):
    """A cell records the model arguments it was built with (its settings over the yml entry it read). The same
    settings with an edited yml entry build another model: the rerun stops, naming the key, instead of mixing the two
    in one table."""
    import sb3_offline.hyperparams as hyperparams

    folder = str(tmp_path / "run")
    cell = Cell("offline", "iql", 0, 20, dataset=pendulum_small.id, eval_freq=0, eval_episodes=1, hyperparams=TINY)
    run_experiment([cell], folder, jobs=0, progress=False)
    result = json.load(open(os.path.join(folder, "cells", cell.name, "result.json")))
    arguments = result["model_arguments"]
    assert arguments["policy"] == "MlpPolicy" and arguments["offline_steps"] == 20 and arguments["batch_size"] == 32
    assert "expectile" in arguments  # from the yml entry, not the cell's own hyperparameters
    run_experiment([cell], folder, jobs=0, progress=False)  # unchanged: done

    real = hyperparams.load_hyperparams

    def edited(*args, **kwargs):
        key, params, special = real(*args, **kwargs)
        return key, {**params, "expectile": params["expectile"] + 0.05}, special

    monkeypatch.setattr(hyperparams, "load_hyperparams", edited)
    with pytest.raises(ValueError, match=r"other model arguments .*expectile: 0\.7 there, 0\.75 now"):
        run_experiment([cell], folder, jobs=0, progress=False)


def test_model_arguments_read_the_same_in_every_process():
    """The record compares as text: sets sorted, numpy scalars as Python's, NaN equal to itself, keys of mixed types
    sorted by their text, objects by their repr without the memory address."""
    from sb3_offline.experiments.cell import _canonical
    from sb3_offline.experiments.integrity import _check_same_arguments

    class Thing:
        pass

    value = {"s": {3, 1, 2}, "n": np.float32(0.5), "i": np.int64(3), "nan": float("nan"), 2: "two", "b": True,
             "t": (1, 2), "o": Thing()}  # fmt: skip
    out = _canonical(value)
    assert out["s"] == [1, 2, 3] and out["n"] == 0.5 and type(out["i"]) is int and out["nan"] == "nan"
    assert list(out) == ["2", "b", "i", "n", "nan", "o", "s", "t"] and " at 0x" not in out["o"]
    assert json.dumps(out) == json.dumps(_canonical(dict(reversed(list(value.items())))))
    _check_same_arguments("run", _cells()[0], out, _canonical(value))  # the same: no error


def test_a_checkpoint_keeps_the_model_arguments_it_was_built_with(tmp_path, pendulum_small, monkeypatch):
    """A cell resumed from a checkpoint records the arguments its model was built with, and one whose yml entry was
    edited since its checkpoint stops instead of training its second part under other settings."""
    import sb3_offline.hyperparams as hyperparams
    from sb3_offline.experiments import checkpoint

    cell = Cell("offline", "iql", 0, 200, dataset=pendulum_small.id, eval_freq=100, eval_episodes=1, hyperparams=TINY)
    folder = str(tmp_path / "ck")

    Stopped = stop_after_checkpoint(monkeypatch)
    with pytest.raises(Stopped):
        runner.train_cell(cell, folder, 100)
    monkeypatch.undo()
    state = checkpoint.load_checkpoint_state(checkpoint.latest_checkpoint(folder))
    assert state["extra"]["model_arguments"]["expectile"] == 0.7
    real_load = hyperparams.load_hyperparams

    def edited(*args, **kwargs):
        key, params, special = real_load(*args, **kwargs)
        return key, {**params, "expectile": 0.9}, special

    monkeypatch.setattr(hyperparams, "load_hyperparams", edited)
    with pytest.raises(ValueError, match=r"the checkpoint of the cell .*\(expectile: 0\.7 there, 0\.9 now\)"):
        runner.train_cell(cell, folder, 100)
    monkeypatch.setattr(hyperparams, "load_hyperparams", real_load)
    result = runner.train_cell(cell, folder, 100)["result"]
    assert result["resumed_from"] == 100 and result["model_arguments"] == state["extra"]["model_arguments"]


def test_checkpoints_that_finished_cells_supersede_are_removed_at_the_start(tmp_path):
    """A group stored part way (or cells finished another way) leaves checkpoints nothing resumes: the next run removes
    those whose cells have all finished, and keeps those of unfinished cells."""
    folder = tmp_path / "run"
    cells = [Cell("offline", "iql", s, 10, dataset="d/x-v0") for s in (0, 1, 2)]
    for cell in cells[:2]:
        _finished_as(str(folder), cell, dataclasses.asdict(cell))
    root = folder / "checkpoints"
    for name in ("iql__d-x-v0__seeds0-1", "iql__d-x-v0__seeds0-1-2", cells[0].name, cells[2].name, "other__seeds"):
        (root / name).mkdir(parents=True)
    removed = runner.clean_finished_checkpoints(str(folder), cells)
    assert sorted(removed) == sorted(["iql__d-x-v0__seeds0-1", cells[0].name])
    assert sorted(p.name for p in root.iterdir()) == sorted(["iql__d-x-v0__seeds0-1-2", cells[2].name, "other__seeds"])


def test_the_settings_check_comes_before_the_source_runs(tmp_path, minari_root, capsys):
    """offline-to-online --env trains its sources (as long as a cell) only once the run folder is known to fit."""
    from sb3_offline.datasets.on_disk import dataset_exists

    folder = tmp_path / "run"
    argv = ["experiment", "offline-to-online", "--env", "MountainCarContinuous-v0", "--algos", "iql", "--seeds", "1",
            "--offline-steps", "50", "--online-steps", "50", "--source-steps", "120", "--sources", "sac",
            "--eval-freq", "50", "--eval-episodes", "1", "-f", str(folder), "--jobs", "0"]  # fmt: skip
    dataset = "experiments/mountaincarcontinuous/sac-120-eval1x50-seed0-v0"
    cell = Cell("offline-to-online", "iql", 0, 100, dataset=dataset, eval_freq=50, eval_episodes=1)
    _finished_as(str(folder), cell, {**dataclasses.asdict(cell), "steps": 60})
    assert main(argv) == 2
    assert "trained with other settings" in capsys.readouterr().err
    assert not dataset_exists(dataset)


@pytest.mark.parametrize("words", [
    ["offline-to-online", "--env", "MountainCarContinuous-v0", "--offline-steps", "50", "--online-steps", "50",
     "--source-steps", "130", "--sources", "sac", "--ablate", "iql.expectle:0.8"],
    ["offline-to-online", "--env", "MountainCarContinuous-v0", "--offline-steps", "50", "--online-steps", "50",
     "--source-steps", "130", "--sources", "sac", "-params", "batchsize:32"],
    ["select", "--datasets", "sb3-offline/mountaincar-continuous/expert-v0", "--steps", "50",
     "--grid", "iql.expectle:0.7,0.9"],
])  # fmt: skip
def test_a_misspelled_hyperparameter_is_refused_before_anything_runs(tmp_path, minari_root, capsys, words):
    from sb3_offline.datasets.on_disk import dataset_exists

    argv = ["experiment", *words, "--algos", "iql", "--seeds", "1", "-f", str(tmp_path / "run"), "--jobs", "0"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "unknown hyperparameter(s) " in err and "for IQL" in err and "Valid keys:" in err
    assert not dataset_exists("experiments/mountaincarcontinuous/sac-130-eval10x1000-seed0-v0")
    assert not dataset_exists("sb3-offline/mountaincar-continuous/expert-v0") and not (tmp_path / "run").exists()


def test_a_run_folder_keeps_its_source_and_another_machine_plays_it_again(tmp_path, minari_root, monkeypatch, capsys):
    """The source's seeds and actions go into the run folder; in a datasets root without the source, the same command
    writes it again by playing them (the same sha256), and a changed action is detected, not trained on."""
    from sb3_offline.datasets.checks import DatasetError
    from sb3_offline.datasets.on_disk import dataset_exists
    from sb3_offline.experiments.offline_to_online import SOURCE_FILE, folder_source, replay_source, source_actions
    from sb3_offline.run import dataset_summary

    folder = str(tmp_path / "run")
    dataset = "experiments/mountaincarcontinuous/sac-140-eval2x70-seed0-v0"
    args = (dataset, "MountainCarContinuous-v0", ("sac",), 140, 70, 2)
    folder_source(folder, *args, jobs=0)
    original = dataset_summary(dataset)["sha256"]
    saved = dict(np.load(os.path.join(folder, SOURCE_FILE)))
    actions = source_actions(saved)
    assert saved["lengths"].tolist() == [999] * 4 and actions.shape == (3996, 1) and actions.dtype == np.float32
    assert "actions" not in saved and saved["action_planes"].shape == (4, 3996)  # stored as byte planes
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "elsewhere"))
    assert not dataset_exists(dataset)
    argv = ["experiment", "offline-to-online", "--env", "MountainCarContinuous-v0", "--algos", "iql", "--seeds", "1",
            "--offline-steps", "70", "--online-steps", "70", "--source-steps", "140", "--sources", "sac",
            "--eval-freq", "70", "--eval-episodes", "2", "-f", folder, "--plan"]  # fmt: skip
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert f"source: played again from {os.path.join(folder, SOURCE_FILE)}" in out
    assert "source_runs" not in json.loads(out.strip().splitlines()[-1]) and not dataset_exists(dataset)
    folder_source(folder, *args, jobs=0)  # played again: no source run (it would take minutes on a real source)
    assert dataset_summary(dataset)["sha256"] == original
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "third"))
    actions[5] = -actions[5]  # (written in the earlier layout, which is still read: plain actions)
    np.savez(tmp_path / "tampered.npz", **{k: v for k, v in saved.items() if not k.startswith("action_")},
             actions=actions)  # fmt: skip
    with pytest.raises(DatasetError, match="other bytes"):
        replay_source(str(tmp_path / "tampered.npz"))
    assert not dataset_exists(dataset)
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "elsewhere"))  # the source there, and other bytes kept
    np.savez(os.path.join(folder, SOURCE_FILE), **{**dict(np.load(os.path.join(folder, SOURCE_FILE))),
             "about": np.array(json.dumps({**json.loads(str(saved["about"])), "sha256": "0" * 64}))})  # fmt: skip
    with pytest.raises(ValueError, match="is not the source"):
        folder_source(folder, *args, jobs=0)
    with pytest.raises(ValueError, match="makes the source"):
        folder_source(folder, "experiments/mountaincarcontinuous/sac-150-eval2x70-seed0-v0", *args[1:], jobs=0)


def test_a_cell_on_other_bytes_is_refused_when_stored_and_a_missing_recipe_is_built_before_the_check(
    tmp_path, pendulum_small, monkeypatch
):
    """A worker may build a recipe dataset itself (after the driver's check) or run on another node: the driver
    checks each trained cell's fingerprint again before it stores it; and a missing recipe is built by the driver,
    so that the check before the run sees it."""
    from sb3_offline.experiments.integrity import check_same_data, check_stored_data
    from sb3_offline.experiments.runner import store_and_clean

    folder = str(tmp_path / "run")
    cells = [Cell("offline", "iql", seed, 20, dataset=pendulum_small.id, eval_freq=20, eval_episodes=1, hyperparams=TINY)
             for seed in (0, 1)]  # fmt: skip
    run_experiment(cells[:1], folder, jobs=0, progress=False)
    recorded = json.load(open(os.path.join(folder, "cells", cells[0].name, "result.json")))["dataset_fingerprint"]
    check_stored_data(folder, cells, cells[1], {"dataset_fingerprint": recorded})
    other = {"result": {"dataset_fingerprint": {**recorded, "sha256": "1" * 64}}, "evaluations": b""}
    with pytest.raises(ValueError, match="other bytes under one name"):
        store_and_clean(folder, cells[1], other, cells)
    assert not os.path.exists(os.path.join(folder, "cells", cells[1].name))
    absent = dataclasses.replace(cells[0], dataset="sb3-offline/pendulum/expert-v0")
    os.makedirs(os.path.join(folder, "cells", absent.name))
    json.dump({"dataset_fingerprint": recorded}, open(os.path.join(folder, "cells", absent.name, "result.json"), "w"))
    built = []
    from sb3_offline.datasets.ids import DatasetRef

    monkeypatch.setattr(DatasetRef, "open", lambda ref, build=True: built.append((ref.id, build)))
    check_same_data(folder, [absent])
    assert built == [(absent.dataset, True)]  # a recipe missing here: built by the driver, before the check


def test_a_drain_request_finishes_the_running_cells_and_starts_no_more(tmp_path, monkeypatch, capsys):
    """``touch RUN_FOLDER/DRAIN``: the cell in progress is stored, no new one starts, nothing is lost, the command
    ends with status 3; the next run of the command removes the request and goes on."""
    from sb3_offline.files import Drained

    folder = str(tmp_path / "run")
    cells = _cells(steps=100)
    real = runner.train_cell

    def first_then_drain(cell, *a):
        output = real(cell, *a)
        open(os.path.join(folder, runner.DRAIN_FILE), "w").close()
        return output

    monkeypatch.setattr(runner, "train_cell", first_then_drain)
    with pytest.raises(Drained, match="1 of 4 cells finished"):
        run_experiment(cells, folder, jobs=0, progress=False)
    assert sorted(os.listdir(os.path.join(folder, "cells"))) == [cells[0].name]
    assert not os.path.exists(os.path.join(folder, "results.json"))
    argv = ["experiment", "uniform", "--env", "Pendulum-v1", "--algos", "sac", "afu", "--seeds", "2", "--steps", "100",
            "--eval-freq", "100", "--eval-episodes", "1", "-f", folder, "--jobs", "0", "--no-study-hyperparams",
            "-params", "policy_kwargs:dict(net_arch=[16])", "batch_size:32"]  # fmt: skip
    assert main(argv) == 3  # the request is removed at the start; the next cell asks again
    assert "stopped as" in capsys.readouterr().err and len(os.listdir(os.path.join(folder, "cells"))) == 2
    monkeypatch.setattr(runner, "train_cell", real)
    results = run_experiment(cells, folder, jobs=0, progress=False)
    assert not os.path.exists(os.path.join(folder, runner.DRAIN_FILE))
    assert results["afu/Pendulum-v1"]["seeds"] == [0, 1] and len(os.listdir(os.path.join(folder, "cells"))) == 4


@pytest.mark.parametrize("ray_address", [None, "local"])
def test_a_drain_request_reaches_a_process_pool_and_ray(tmp_path, ray_address):
    """With worker processes (or Ray tasks), cells are handed out as workers (CPUs) free up: a request made while the
    first one runs (its first checkpoint is there) lets it finish and be stored, and starts no other."""
    import threading

    from sb3_offline.files import Drained

    if ray_address is not None:
        pytest.importorskip("ray")
    folder = str(tmp_path / "run")
    cells = _cells(steps=400)

    def request_once_running():
        while not os.path.isdir(os.path.join(folder, "checkpoints")):
            time.sleep(0.01)
        open(os.path.join(folder, runner.DRAIN_FILE), "w").close()

    threading.Thread(target=request_once_running, daemon=True).start()
    with pytest.raises(Drained, match="1 of 4 cells finished"):
        run_experiment(cells, folder, jobs=1, progress=False, checkpoint_freq=100, ray_address=ray_address)
    assert os.listdir(os.path.join(folder, "cells")) == [cells[0].name]
    timing = json.load(open(os.path.join(folder, "timing.json")))[-1]
    assert timing["drained"] is True and timing["ray"] is (ray_address is not None)


HOLD_LOCK = """
import sys, time
from sb3_offline.files import exclusive_use
with exclusive_use(sys.argv[1], "the run folder"):
    print("held", flush=True)
    time.sleep(60)
"""


def test_a_second_run_into_a_folder_in_use_is_refused(tmp_path, capsys):
    """Two drivers on one folder would train the same cells twice: the second is refused while the first lives; a
    lock whose process is gone (a killed driver) is taken over; another machine's is refused with how to remove it.
    The lock is filelock's MarkerSoftFileLock: its file records the holder."""
    from sb3_offline.files import InUseError

    folder = tmp_path / "run"
    folder.mkdir()
    lock = folder / runner.LOCK_FILE
    cells = _cells(steps=100)[:1]
    alive = subprocess.Popen([sys.executable, "-c", HOLD_LOCK, str(lock)], stdout=subprocess.PIPE, text=True)
    try:
        assert alive.stdout.readline().strip() == "held"
        with pytest.raises(InUseError, match=rf"in use by process {alive.pid} on this machine since 20"):
            run_experiment(cells, str(folder), jobs=0, progress=False)
        argv = ["experiment", "uniform", "--env", "Pendulum-v1", "--algos", "sac", "--seeds", "1", "--steps", "100",
                "-f", str(folder), "--jobs", "0"]  # fmt: skip
        assert main(argv) == 2 and "in use by process" in capsys.readouterr().err
        assert not (folder / "cells").exists()
    finally:
        alive.kill()  # as a crash or kill -9 would: its lock file stays, naming a process that is gone
        alive.wait()
    assert lock.exists()
    run_experiment(cells, str(folder), jobs=0, progress=False)
    assert (folder / "cells" / cells[0].name / "result.json").exists() and not lock.exists()
    lock.write_text("filelock/2\npid=1\nhost=elsewhere\nmode=exclusive\n")  # another machine's record
    with pytest.raises(InUseError, match=r"on another machine \(elsewhere\).*If it is gone, remove .*\.running"):
        run_experiment(cells, str(folder), jobs=0, progress=False)
    lock.write_text("")
    with pytest.raises(InUseError, match=r"an unknown process \(its lock file does not read\)"):
        run_experiment(cells, str(folder), jobs=0, progress=False)
    assert lock.read_text() == ""  # refused, not removed


def test_a_lock_file_of_the_version_before_filelock_is_taken_over_or_refused_as_it_was(tmp_path):
    from sb3_offline.files import InUseError, exclusive_use

    lock = tmp_path / ".running"
    dead = subprocess.Popen(["true"])
    dead.wait()
    lock.write_text(json.dumps({"pid": dead.pid, "host": HOST, "started": "then"}))
    with exclusive_use(lock, "the run folder") as taken:
        assert taken and "filelock" in lock.read_text()
    alive = subprocess.Popen(["sleep", "60"])
    try:
        lock.write_text(json.dumps({"pid": alive.pid, "host": HOST, "started": "then"}))
        with pytest.raises(InUseError, match=rf"in use by process {alive.pid} on this machine since then"):
            with exclusive_use(lock, "the run folder"):
                pass
    finally:
        alive.kill()
        alive.wait()


def test_a_lock_of_another_container_on_this_machine_is_named_so(tmp_path):
    import socket

    from sb3_offline.files import InUseError, exclusive_use

    lock = tmp_path / ".running"
    lock.write_text(f"filelock/2\npid=7\nhost={socket.gethostname()}?pidns-abc\nmode=exclusive\n")
    with pytest.raises(InUseError, match="in use by process 7 of another container on this machine since 20"):
        with exclusive_use(lock, "the run folder"):
            pass


def test_a_lock_is_held_once_in_a_process_and_released_by_the_outer_block(tmp_path):
    from sb3_offline.files import exclusive_use

    lock = tmp_path / ".running"
    with exclusive_use(lock, "the run folder") as outer:
        with exclusive_use(lock, "the run folder") as inner:
            assert (outer, inner) == (True, False) and lock.exists()
        assert lock.exists()  # the inner block leaves it held
    assert not lock.exists()


def _rliable_row(algo: str, scores: np.ndarray, gamma: float) -> str:
    """The page's row of rliable's aggregates, recomputed here with rliable itself (seeded as the page seeds it)."""
    from rliable import library, metrics

    def aggregates(x):
        return np.array([metrics.aggregate_median(x), metrics.aggregate_iqm(x), metrics.aggregate_mean(x),
                         metrics.aggregate_optimality_gap(x, gamma)])  # fmt: skip

    np.random.seed(0)
    point, interval = library.get_interval_estimates({algo: scores}, aggregates, reps=2000)
    cells = [f"{p:.1f} [{lo:.1f}, {hi:.1f}]" for p, lo, hi in zip(point[algo], *interval[algo])]
    return f"| {algo} | {len(scores)} | " + " | ".join(cells) + " |"


def _rliable_improvement(x: np.ndarray, y: np.ndarray) -> tuple[float, float, float]:
    from rliable import library, metrics

    np.random.seed(0)
    point, interval = library.get_interval_estimates({"x,y": (x, y)}, metrics.probability_of_improvement, reps=2000)
    return float(point["x,y"]), *np.asarray(interval["x,y"]).reshape(2)


def test_from_4_seeds_the_page_shows_rliable_s_aggregates_profiles_and_probability_of_improvement(tmp_path):
    folder = tmp_path / "run"
    assert main(_tiny_uniform(folder, ["sac", "afu"], seeds=4, eval_freq=50)) == 0
    page = tmp_path / "results.md"
    assert main(["report", str(folder), "-o", str(page)]) == 0
    text = page.read_text()
    figures = tmp_path / "figures" / "results"
    for kind in ("aggregate", "profile", "improvement"):  # drawn beside the page and shown on it
        assert (figures / f"run-{kind}-Pendulum-v1.png").stat().st_size > 0
        assert f"![run: {kind}-Pendulum-v1](figures/results/run-{kind}-Pendulum-v1.png)" in text
        assert (folder / "plots" / f"{kind}-Pendulum-v1.csv").is_file()
    # the numbers in the text are rliable's, from results.json's final returns (no reference: the gap below the best run)
    results = json.load(open(folder / "results.json"))
    scores = {a: np.array(results[f"{a}/Pendulum-v1"]["final_returns"])[:, None] for a in ("sac", "afu")}
    gamma = max(float(s.max()) for s in scores.values())
    assert f"mean shortfall below {gamma:g} (the best run)" in text
    for algo, s in scores.items():
        assert _rliable_row(algo, s, gamma) in text
    from rliable import metrics

    first, second = sorted(scores, key=lambda a: -metrics.aggregate_iqm(scores[a]))  # the higher IQM first
    p, low, high = _rliable_improvement(scores[first], scores[second])
    assert f"{first} beats {second} with probability {p:.2f} [{low:.2f}, {high:.2f}]" in text
    with open(folder / "plots" / "improvement-Pendulum-v1.csv") as f:
        assert next(iter(f)).strip() == "x,y,probability,low,high"
        assert [float(v) for v in next(iter(f)).strip().split(",")[2:]] == pytest.approx([p, low, high])
    # Below 4 seeds an algorithm is left out; with none of 4 seeds, a folder has none of these (its mean and range)
    os.remove(folder / "results.json")
    shutil.rmtree(folder / "cells" / "afu__Pendulum-v1__seed3")
    assert main(["report", str(folder), "-o", str(page)]) == 0
    text = page.read_text()
    assert "left out, with fewer than 4 seeds: afu" in text and "| sac | 4 | " in text and "| afu | 3 | " not in text
    assert "beats" not in text and not (figures / "run-improvement-Pendulum-v1.png").exists()
    shutil.rmtree(folder / "cells" / "sac__Pendulum-v1__seed3")
    assert main(["report", str(folder), "-o", str(page)]) == 0
    text = page.read_text()
    assert "rliable's aggregates" not in text and "| 3 (mean [range]) |" in text
    assert sorted(os.listdir(figures)) == ["run-curves-Pendulum-v1.png", "run-grid-Pendulum-v1-afu.png",
                                           "run-grid-Pendulum-v1-sac.png"]  # fmt: skip


def test_normalized_scores_on_several_datasets_are_aggregated_as_rliable_s_tasks(tmp_path):
    """Where every cell has a normalized score, the datasets are one group (rliable's tasks), the gap below 100 (the
    expert reference); an algorithm short of 4 seeds on one dataset is left out."""
    from sb3_offline.experiments.aggregates import ALL_DATASETS, folder_aggregates

    rng = np.random.default_rng(0)
    results, normalized = {}, {}
    for algo, seeds in (("iql", 5), ("cql", 4), ("bc", 3)):
        for dataset in ("d/a-v0", "d/b-v0"):
            scores = rng.uniform(0, 120, seeds)
            for seed, score in enumerate(scores):
                cell = Cell("offline", algo, seed, 10, dataset=dataset)
                os.makedirs(tmp_path / "cells" / cell.name)
                with open(tmp_path / "cells" / cell.name / "result.json", "w") as f:
                    json.dump({"mean_return": -1.0, "normalized_score": float(score)}, f)
            results[f"{algo}/{dataset}"] = {"algo": algo, "target": dataset, "seeds": list(range(seeds)),
                                            "final_returns": [-1.0] * seeds}  # fmt: skip
            normalized[(algo, dataset)] = scores
    aggregates = folder_aggregates(str(tmp_path), results)
    assert list(aggregates) == [ALL_DATASETS]
    group = aggregates[ALL_DATASETS]
    assert group["normalized"] and group["gamma"] == 100.0 and group["left_out"] == ["bc"]
    iql = np.stack([normalized[("iql", "d/a-v0")], normalized[("iql", "d/b-v0")]], axis=1)
    np.testing.assert_array_equal(group["scores"]["iql"], iql)
    from sb3_offline.experiments.report import aggregate_lines

    text = "\n".join(aggregate_lines(aggregates))
    assert _rliable_row("iql", iql, 100.0) in text and "the 2 datasets as rliable's tasks" in text
    pair = next(iter(group["improvement"]))
    cql = group["scores"]["cql"]
    x, y = (iql, cql) if pair == ("iql", "cql") else (cql, iql)
    assert group["improvement"][pair] == pytest.approx(_rliable_improvement(x, y))


def test_four_learning_curves_get_a_panel_each_with_the_switch_marked(monkeypatch):
    from sb3_offline.experiments import plots
    from sb3_offline.experiments.figures import pyplot

    plt = pyplot()
    entries = [{"algo": a, "timesteps": [50, 100, 150], "iqm": [k, k + 1, k + 2], "q1": [k - 1] * 3, "q3": [k + 3] * 3}
               for k, a in enumerate(("afu", "sac", "iql", "calql"))]  # fmt: skip
    for n, panels in ((3, 1), (4, 4)):
        fig, rows = plots._curves(plt, entries[:n], 100, "t")
        shown = [ax for ax in fig.axes if ax.axison]
        assert len(shown) == panels and len(rows) == 3 * n
        for ax in shown:  # the switch line on every panel
            assert any(list(line.get_xdata()) == [100, 100] for line in ax.get_lines())
        plt.close(fig)
