"""Plots of an experiment's run folder (matplotlib, PNG), each with its raw numbers beside it as CSV.

- ``curves-<target>.png``: per algorithm, the IQM across seeds of every evaluation with the Q1-Q3 band (with more
  than :data:`MAX_BANDS_IN_ONE` algorithms, a panel each); the switch from offline to online steps is marked when the
  cells have one;
- ``histogram-<target>.png``: the evaluations of the last 1 % of the points, every seed (the study's histograms);
- ``regret-<target>.png``: the study's regret per algorithm (sum over the points of its best Q3 minus its IQM), and
  beside it the regret against a fixed return where the results have one.

- ``grid-<target>-<algo>.png`` (Pendulum only): the learned value (left) and the deterministic policy's action
  (right) over the (theta, theta_dot) grid, from the first seed's ``model.zip``, as in the seed study's figures
  22-31 (:func:`pendulum_grid`).

- ``aggregate-<group>.png``, ``profile-<group>.png``, ``improvement-<group>.png``: rliable's aggregate metrics,
  performance profiles and probabilities of improvement of the final scores, for the algorithms with at least 4 seeds
  (:mod:`~sb3_offline.experiments.aggregates`).

``sb3-offline plot RUN_FOLDER`` writes them into ``RUN_FOLDER/plots/``.
"""

from __future__ import annotations

import hashlib
import json
import os
from typing import Any

import numpy as np
import torch as th
from PIL import Image

from sb3_offline.experiments.aggregates import folder_aggregates, plot_aggregates
from sb3_offline.experiments.cell import Cell, model_class
from sb3_offline.experiments.figures import pyplot, save, write_csv
from sb3_offline.experiments.metrics import last_evaluations


def _regret_bars(ax, entries: list[dict], key: str, rows: list[list]) -> list[str]:
    """Bars of the regret ``key`` per algorithm (with its 95 % interval where every entry has one) on ``ax``; appends
    each algorithm's values to its row of ``rows`` and returns their column names."""
    algos, regrets = [e["algo"] for e in entries], [e[key] for e in entries]
    if not all(f"{key}_low" in e for e in entries):  # (results of older versions have no interval)
        ax.bar(algos, regrets)
        for row, r in zip(rows, regrets):
            row.append(r)
        return [key]
    lows, highs = [e[f"{key}_low"] for e in entries], [e[f"{key}_high"] for e in entries]
    errors = [[max(0.0, r - lo) for r, lo in zip(regrets, lows)], [max(0.0, hi - r) for r, hi in zip(regrets, highs)]]
    ax.bar(algos, regrets, yerr=errors, capsize=4)
    for row, values in zip(rows, zip(regrets, lows, highs)):
        row.extend(values)
    return [key, f"{key}_low", f"{key}_high"]


def _title(target: str, width: int = 48) -> str:
    """A plot's title: a long dataset id broken after its ``/`` so that it fits above the axes."""
    if len(target) <= width or "/" not in target:
        return target
    head, _, tail = target.rpartition("/")
    return f"{head}/\n{tail}"



def _switch(folder: str) -> int | None:
    """The timestep of the offline-to-online switch, when the experiment's cells have one."""
    with open(os.path.join(folder, "experiment.json")) as f:
        cells = json.load(f)["cells"]
    switches = {c["hyperparams"].get("offline_steps") for c in cells if c["protocol"] != "offline"}
    switches.discard(None)
    switches.discard(0)
    return switches.pop() if len(switches) == 1 else None


def _read_results(path: str) -> dict[str, Any]:
    """A run folder's ``results.json``; one that does not parse is a ValueError naming it."""
    with open(path) as f:
        try:
            return json.load(f)
        except (json.JSONDecodeError, UnicodeDecodeError) as e:
            raise ValueError(
                f"{path} is not valid JSON ({e}): rerun the experiment command to rewrite it (its finished cells are "
                "kept and not run again)."
            ) from e


# Up to this many curves share one axes; from one more on, each algorithm has its own panel (their bands overlap).
MAX_BANDS_IN_ONE = 3


def _curves(plt, entries: list[dict[str, Any]], switch: int | None, target: str):
    """The learning curves' figure and its CSV rows: every algorithm's IQM and Q1-Q3 band on one axes, or, with more
    than :data:`MAX_BANDS_IN_ONE` algorithms, one panel each (shared axes, the others' IQM in grey behind it); the
    switch from offline to online steps marked on each."""
    n = len(entries)
    panels = n > MAX_BANDS_IN_ONE
    cols = int(np.ceil(np.sqrt(n))) if panels else 1
    rows_n = int(np.ceil(n / cols)) if panels else 1
    fig, axes = plt.subplots(rows_n, cols, figsize=(6, 4) if not panels else (4 * cols, 3 * rows_n), squeeze=False,
                             sharex=True, sharey=True)  # fmt: skip
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    rows = []
    for k, entry in enumerate(entries):
        ax = axes.flat[k] if panels else axes[0, 0]
        t = np.array(entry["timesteps"])
        if panels:
            for other in entries:
                if other is not entry:
                    ax.plot(other["timesteps"], other["iqm"], color="0.75", linewidth=0.8)
        color = colors[k % len(colors)]
        ax.plot(t, entry["iqm"], label=entry["algo"], color=color)
        ax.fill_between(t, entry["q1"], entry["q3"], alpha=0.2, color=color)
        rows += [[entry["algo"], int(t[i]), entry["iqm"][i], entry["q1"][i], entry["q3"][i]] for i in range(len(t))]
    for k, ax in enumerate(axes.flat):
        if k >= n:
            ax.axis("off")
            continue
        if switch is not None:
            ax.axvline(switch, color="k", linestyle="--", linewidth=1, label="offline -> online")
        if panels:
            ax.set_title(entries[k]["algo"] + ("" if k else " (grey: the others' IQM)"))
        ax.legend(fontsize="small" if panels else None)
    label = "evaluation return (IQM, Q1-Q3)"
    if panels:
        for ax in axes[:, 0]:
            ax.set_ylabel(label)
        for ax in axes[-1, :]:
            ax.set_xlabel("timesteps")
        fig.suptitle(_title(target, width=80))
    else:
        axes[0, 0].set(xlabel="timesteps", ylabel=label, title=_title(target))
    return fig, rows


def plot_run(folder: str, results: dict[str, Any] | None = None, aggregates: dict[str, Any] | None = None) -> list[str]:
    """Write the plots and their CSV files of the run folder ``folder`` (from its ``results.json``, or from
    ``results``: the statistics of its finished cells, for a run in progress), rliable's among them from 4 seeds on
    (:mod:`~sb3_offline.experiments.aggregates`; ``aggregates``: already computed); returns the paths written."""
    plt = pyplot()
    if results is None:
        results = _read_results(os.path.join(folder, "results.json"))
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
        fig, rows = _curves(plt, entries, switch, target)
        written += save(fig, plt, out_dir, f"curves-{name}")
        write_csv(os.path.join(out_dir, f"curves-{name}.csv"), ["algo", "timestep", "iqm", "q1", "q3"], rows)
        written.append(os.path.join(out_dir, f"curves-{name}.csv"))
        # Histograms of the last 1 % of the evaluations (per-seed means of each evaluation).
        fig, ax = plt.subplots(figsize=(6, 4))
        rows = []
        for entry in entries:
            curves = _seed_curves(folder, entry)
            values = last_evaluations(curves)
            ax.hist(values, bins=20, alpha=0.5, label=entry["algo"])
            rows += [[entry["algo"], float(v)] for v in values]
        ax.set(xlabel="evaluation return, last 1 % of the points", ylabel="count", title=_title(target))
        ax.legend()
        written += save(fig, plt, out_dir, f"histogram-{name}")
        write_csv(os.path.join(out_dir, f"histogram-{name}.csv"), ["algo", "return"], rows)
        written.append(os.path.join(out_dir, f"histogram-{name}.csv"))
        # Regret bars: the study's, and beside them the regret against a fixed return where the results have one.
        algos = [e["algo"] for e in entries]
        keys = ["study_regret"] + (["reference_regret"] if all("reference_regret" in e for e in entries) else [])
        fig, axes = plt.subplots(1, len(keys), figsize=(6 * len(keys), 4), squeeze=False)
        columns, regret_rows = ["algo"], [[a] for a in algos]
        for ax, key in zip(axes[0], keys):
            fixed = entries[0].get("reference", 0.0)
            label = f"regret against {fixed:g} (sum of {fixed:g} - IQM)"
            if key == "study_regret":
                label = "regret (sum of best Q3 - IQM)"
            columns += _regret_bars(ax, entries, key, regret_rows)
            ax.set(ylabel=label + (", 95 % CI" if all(f"{key}_low" in e for e in entries) else ""), title=_title(target))
        written += save(fig, plt, out_dir, f"regret-{name}")
        write_csv(os.path.join(out_dir, f"regret-{name}.csv"), columns, regret_rows)
        written.append(os.path.join(out_dir, f"regret-{name}.csv"))
        for entry in entries:
            written += _grid_plots(folder, entry, out_dir)
    return written + plot_aggregates(folder_aggregates(folder, results) if aggregates is None else aggregates, out_dir)


PENDULUM_ENVS = ("Pendulum-v1",)
# The state box the study sampled Pendulum from (and its environment's limits): theta in [-pi, pi], theta_dot in [-8, 8].
PENDULUM_MAX_SPEED = 8.0


def state_values(model, observations: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The learned value of each observation and the action the deterministic policy takes there (env units).

    The value is the one the algorithm learns: ``V(s)`` where it has a state-value network (AFU: ``min(V1, V2)``;
    IQL), otherwise the critic's ``min_i Q_i(s, pi(s))`` at the deterministic action (SAC, TD3, DDPG, SAC-N, EDAC,
    CQL, Cal-QL)."""
    policy = model.policy
    policy.set_training_mode(False)
    obs = th.as_tensor(np.asarray(observations, dtype=np.float32), device=policy.device)
    with th.no_grad():
        actions = policy._predict(obs, deterministic=True)
        if callable(getattr(policy, "value", None)):
            values = policy.value(obs)
        else:
            values = th.stack(policy.critic(obs, actions)).min(dim=0).values
    return values.reshape(-1).cpu().numpy(), policy.unscale_action(actions.cpu().numpy())


def pendulum_grid(model, resolution: int = 101) -> dict[str, np.ndarray]:
    """``state_values`` over a ``resolution`` x ``resolution`` grid of theta in [-pi, pi] (0: upright) and theta_dot
    in [-8, 8]; the arrays are indexed ``[theta_dot, theta]``."""
    theta, theta_dot = np.meshgrid(
        np.linspace(-np.pi, np.pi, resolution), np.linspace(-PENDULUM_MAX_SPEED, PENDULUM_MAX_SPEED, resolution)
    )
    observations = np.stack([np.cos(theta), np.sin(theta), theta_dot], axis=-1).reshape(-1, 3)
    values, actions = state_values(model, observations)
    shape = theta.shape
    return {"theta": theta, "theta_dot": theta_dot, "value": values.reshape(shape), "action": actions[:, 0].reshape(shape)}


def plot_pendulum_grid(
    model, out_dir: str, name: str, title: str, resolution: int = 101, source: str | None = None
) -> list[str]:
    """Write ``<name>.png`` (value left, action right) and ``<name>.csv`` (theta, theta_dot, value, action).
    ``source``: what the grid was drawn from, kept in the PNG's ``Source`` text (:func:`png_source`)."""
    plt = pyplot()
    grid = pendulum_grid(model, resolution)
    extent = (-np.pi, np.pi, -PENDULUM_MAX_SPEED, PENDULUM_MAX_SPEED)
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for ax, key, label in ((axes[0], "value", "learned value"), (axes[1], "action", "action (torque)")):
        image = ax.imshow(grid[key], origin="lower", extent=extent, aspect="auto", cmap="viridis")
        fig.colorbar(image, ax=ax, label=label)
        ax.set(xlabel="theta (0: upright)", ylabel="theta_dot", title=f"{title}: {label}")
    written = save(fig, plt, out_dir, name, {"Source": source} if source else None)
    rows = [[float(grid[k].flat[i]) for k in ("theta", "theta_dot", "value", "action")] for i in range(grid["theta"].size)]
    write_csv(os.path.join(out_dir, f"{name}.csv"), ["theta", "theta_dot", "value", "action"], rows)
    return written + [os.path.join(out_dir, f"{name}.csv")]


def _grid_plots(folder: str, entry: dict[str, Any], out_dir: str) -> list[str]:
    """The Pendulum grid of an entry's first seed, when its env is Pendulum and the cell kept its model."""
    cell_dir = _cell_dir(folder, entry, entry["seeds"][0])
    with open(os.path.join(cell_dir, "result.json")) as f:
        result = json.load(f)
    env_id = result.get("env_id") or result["cell"].get("env")
    if env_id not in PENDULUM_ENVS or not os.path.isfile(os.path.join(cell_dir, "model.zip")):
        return []
    cell = Cell(**result["cell"])
    model = model_class(cell).load(os.path.join(cell_dir, "model.zip"), device="cpu")
    if not callable(getattr(model.policy, "value", None)) and not hasattr(model.policy, "critic"):
        return []  # no value to draw (BC)
    title = f"{entry['algo']} (seed {cell.seed})"
    return plot_pendulum_grid(model, out_dir, grid_name(entry), title, source=grid_source(folder, entry))


def grid_source(folder: str, entry: dict[str, Any]) -> str:
    """What an entry's Pendulum grid is drawn from: its first seed's cell, by name and the sha256 of its
    ``result.json`` (a cell trained again is another source)."""
    cell_dir = _cell_dir(folder, entry, entry["seeds"][0])
    with open(os.path.join(cell_dir, "result.json"), "rb") as f:
        return f"{os.path.basename(cell_dir)} {hashlib.sha256(f.read()).hexdigest()[:16]}"


def png_source(path: str) -> str | None:
    """The ``Source`` text a plot of this module wrote into a PNG (:func:`plot_pendulum_grid`), if any."""
    try:
        with Image.open(path) as image:
            return getattr(image, "text", {}).get("Source")
    except (OSError, ValueError):
        return None


def grid_name(entry: dict[str, Any]) -> str:
    """The name of a results entry's Pendulum grid: its target and label, the label without its brackets (which a
    Markdown image link would have to escape)."""
    label = entry["algo"].replace("[", "-").replace("]", "")
    return f"grid-{entry['target'].replace('/', '-')}-{label}"


def _cell_dir(folder: str, entry: dict[str, Any], seed: int) -> str:
    """The folder of a results entry's cell of ``seed`` (named as ``Cell.name``)."""
    name = Cell("", entry["algo"], seed, 0, dataset=entry["target"]).name
    return os.path.join(folder, "cells", name)


def _seed_curves(folder: str, entry: dict[str, Any]) -> np.ndarray:
    """The per-seed curves of a results entry, read back from its cells."""
    curves = []
    for seed in entry["seeds"]:
        evaluations = np.load(os.path.join(_cell_dir(folder, entry, seed), "evaluations.npz"))
        curves.append(evaluations["results"].mean(axis=1)[: len(entry["timesteps"])])
    return np.array(curves)

