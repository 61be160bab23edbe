"""Plots of an experiment's run folder (matplotlib, PNG), each with its raw numbers beside it as CSV.

- ``curves-<target>.png``: per algorithm, the IQM across seeds of every evaluation with the Q1-Q3 band; the switch
  from offline to online steps is marked when the cells have one;
- ``histogram-<target>.png``: the evaluations of the last 1 % of the points, every seed (the study's histograms);
- ``regret-<target>.png``: the study's regret per algorithm (sum over the points of its best Q3 minus its IQM).

``sb3-offline plot RUN_FOLDER`` writes them into ``RUN_FOLDER/plots/``.
"""

from __future__ import annotations

import csv
import json
import os
from typing import Any

import numpy as np


def _pyplot():
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as e:  # pragma: no cover - exercised only without the extra
        raise ImportError("plots need matplotlib: pip install 'sb3-offline[experiments]'") from e
    return plt


def _write_csv(path: str, header: list[str], rows: list[list[Any]]) -> None:
    with open(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(header)
        writer.writerows(rows)


def _switch(folder: str) -> int | None:
    """The timestep of the offline-to-online switch, when the experiment's cells have one."""
    with open(os.path.join(folder, "experiment.json")) as f:
        cells = json.load(f)["cells"]
    switches = {c["hyperparams"].get("offline_steps") for c in cells if c["protocol"] != "offline"}
    switches.discard(None)
    switches.discard(0)
    return switches.pop() if len(switches) == 1 else None


def plot_run(folder: str) -> list[str]:
    """Write the plots and their CSV files of the run folder ``folder``; returns the paths written."""
    from sb3_offline.experiments.metrics import last_evaluations

    plt = _pyplot()
    with open(os.path.join(folder, "results.json")) as f:
        results = json.load(f)
    out_dir = os.path.join(folder, "plots")
    os.makedirs(out_dir, exist_ok=True)
    by_target: dict[str, list[dict[str, Any]]] = {}
    for entry in results.values():
        by_target.setdefault(entry["target"], []).append(entry)
    switch = _switch(folder)
    written: list[str] = []
    for target, entries in sorted(by_target.items()):
        name = target.replace("/", "-")
        # Learning curves: IQM and the Q1-Q3 band.
        fig, ax = plt.subplots(figsize=(6, 4))
        rows = []
        for entry in entries:
            t = np.array(entry["timesteps"])
            (line,) = ax.plot(t, entry["iqm"], label=entry["algo"])
            ax.fill_between(t, entry["q1"], entry["q3"], alpha=0.2, color=line.get_color())
            rows += [[entry["algo"], int(t[i]), entry["iqm"][i], entry["q1"][i], entry["q3"][i]] for i in range(len(t))]
        if switch is not None:
            ax.axvline(switch, color="k", linestyle="--", linewidth=1, label="offline -> online")
        ax.set(xlabel="timesteps", ylabel="evaluation return (IQM, Q1-Q3)", title=target)
        ax.legend()
        written += _save(fig, plt, out_dir, f"curves-{name}")
        _write_csv(os.path.join(out_dir, f"curves-{name}.csv"), ["algo", "timestep", "iqm", "q1", "q3"], rows)
        written.append(os.path.join(out_dir, f"curves-{name}.csv"))
        # Histograms of the last 1 % of the evaluations (per-seed means of each evaluation).
        fig, ax = plt.subplots(figsize=(6, 4))
        rows = []
        for entry in entries:
            curves = _seed_curves(folder, entry)
            values = last_evaluations(curves)
            ax.hist(values, bins=20, alpha=0.5, label=entry["algo"])
            rows += [[entry["algo"], float(v)] for v in values]
        ax.set(xlabel="evaluation return, last 1 % of the points", ylabel="count", title=target)
        ax.legend()
        written += _save(fig, plt, out_dir, f"histogram-{name}")
        _write_csv(os.path.join(out_dir, f"histogram-{name}.csv"), ["algo", "return"], rows)
        written.append(os.path.join(out_dir, f"histogram-{name}.csv"))
        # Regret bars.
        fig, ax = plt.subplots(figsize=(6, 4))
        algos = [e["algo"] for e in entries]
        regrets = [e["study_regret"] for e in entries]
        ax.bar(algos, regrets)
        ax.set(ylabel="regret (sum of best Q3 - IQM)", title=target)
        written += _save(fig, plt, out_dir, f"regret-{name}")
        regret_rows = [list(r) for r in zip(algos, regrets)]
        _write_csv(os.path.join(out_dir, f"regret-{name}.csv"), ["algo", "study_regret"], regret_rows)
        written.append(os.path.join(out_dir, f"regret-{name}.csv"))
    return written


def _seed_curves(folder: str, entry: dict[str, Any]) -> np.ndarray:
    """The per-seed curves of a results entry, read back from its cells."""
    target = entry["target"].replace("/", "-")
    curves = []
    for seed in entry["seeds"]:
        evaluations = np.load(os.path.join(folder, "cells", f"{entry['algo']}__{target}__seed{seed}", "evaluations.npz"))
        curves.append(evaluations["results"].mean(axis=1)[: len(entry["timesteps"])])
    return np.array(curves)


def _save(fig, plt, out_dir: str, name: str) -> list[str]:
    path = os.path.join(out_dir, f"{name}.png")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return [path]
