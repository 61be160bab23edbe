"""What rliable (Agarwal et al. 2021, "Deep RL at the edge of the statistical precipice") reports of a run folder's
final scores, for the algorithms with at least :data:`~sb3_offline.experiments.metrics.MIN_RUNS_FOR_IQM` seeds:

- the aggregate metrics (median, IQM, mean, optimality gap) with their stratified-bootstrap 95 % intervals,
  ``aggregate-<group>.png`` (``rliable.plot_utils.plot_interval_estimates``);
- the performance profiles (the fraction of runs above each score) with their bands, ``profile-<group>.png``
  (``plot_performance_profiles``);
- the probability of improvement of each pair (the chance that a run of X beats a run of Y), ``improvement-<group>.png``
  (``plot_probability_of_improvement``), and in the page's text.

The scores are each seed's final return (``final_returns`` in ``results.json``: the last evaluation's mean return), or,
where every cell of the folder has one, its normalized score (its ``result.json``). A group is one target (dataset or
env), or with normalized scores on several datasets all of them as rliable's tasks. Below 4 seeds an algorithm is
left out (the page then shows the mean and range, not these), and a group with none left has none of these.

Each interval comes from its own bootstrap (2000 resamples, NumPy seeded with 0 before each algorithm and each
pair), so a number does not move when another algorithm joins the folder.
"""

from __future__ import annotations

import json
import os
from typing import Any

import numpy as np

from sb3_offline.experiments.cell import Cell
from sb3_offline.experiments.figures import pyplot, save, write_csv
from sb3_offline.experiments.metrics import (
    AGGREGATE_METRICS,
    MIN_RUNS_FOR_IQM,
    aggregate_intervals,
    improvement_probability,
    performance_profile,
)

# The thresholds of a performance profile: this many between the lowest and the highest score of the group.
PROFILE_POINTS = 101
# The optimality gap's threshold on normalized scores: the dataset's expert reference.
NORMALIZED_GAMMA = 100.0
ALL_DATASETS = "all-datasets"
ALL_PAIRS_UP_TO = 4


def _normalized_finals(folder: str, entry: dict[str, Any]) -> list[float] | None:
    """The normalized score of each seed of an entry (its cells' ``result.json``), or None if a cell has none."""
    scores = []
    for seed in entry["seeds"]:
        name = Cell("", entry["algo"], seed, 0, dataset=entry["target"]).name
        path = os.path.join(folder, "cells", name, "result.json")
        if not os.path.isfile(path):
            return None
        with open(path) as f:
            result = json.load(f)
        score = result.get("normalized_score", result.get("final_normalized_score"))
        if score is None:
            return None
        scores.append(float(score))
    return scores


def final_scores(folder: str, results: dict[str, Any]) -> tuple[dict[str, dict[str, dict[int, float]]], bool]:
    """Each target's final score of each seed of each algorithm (``{target: {algo: {seed: score}}}``) and whether they
    are normalized scores (where every entry's cells have one) rather than returns."""
    normalized = {key: _normalized_finals(folder, e) for key, e in results.items()}
    use_normalized = bool(normalized) and all(v is not None for v in normalized.values())
    out: dict[str, dict[str, dict[int, float]]] = {}
    for key, entry in results.items():
        values = normalized[key] if use_normalized else entry["final_returns"]
        out.setdefault(entry["target"], {})[entry["algo"]] = {int(s): float(v) for s, v in zip(entry["seeds"], values)}
    return out, use_normalized


def _groups(scores: dict[str, dict[str, dict[int, float]]], normalized: bool) -> dict[str, list[str]]:
    """The groups of targets aggregated together: every dataset at once with normalized scores (comparable across
    datasets), else each target apart (returns of different envs are not)."""
    if normalized and len(scores) > 1:
        return {ALL_DATASETS: sorted(scores)}
    return {target.replace("/", "-"): [target] for target in sorted(scores)}


def folder_aggregates(folder: str, results: dict[str, Any], reps: int = 2000, seed: int = 0) -> dict[str, Any]:
    """rliable's aggregates of a run folder's final scores, per group (see the module's docstring): for each group its
    targets, its algorithms' ``(seeds, targets)`` scores, the aggregate metrics, the performance profiles and the
    probability of improvement of each pair (the algorithm of higher IQM first), and the algorithms left out (fewer
    than :data:`MIN_RUNS_FOR_IQM` seeds on every target). A group with no algorithm of enough seeds is not there."""
    scores, normalized = final_scores(folder, results)
    out: dict[str, Any] = {}
    for group, targets in _groups(scores, normalized).items():
        matrices, left_out = {}, []
        for algo in dict.fromkeys(a for t in targets for a in scores[t]):
            runs = [scores[t].get(algo, {}) for t in targets]
            seeds = sorted(set.intersection(*(set(r) for r in runs)))
            if len(seeds) >= MIN_RUNS_FOR_IQM:
                matrices[algo] = np.array([[r[s] for r in runs] for s in seeds])
            else:
                left_out.append(algo)
        if not matrices:
            continue
        every = np.concatenate([m.ravel() for m in matrices.values()])
        fixed = {e.get("reference") for e in results.values() if e["target"] in targets}
        if normalized:
            gamma, gamma_source = NORMALIZED_GAMMA, "the expert reference"
        elif len(fixed) == 1 and None not in fixed:
            gamma, gamma_source = float(next(iter(fixed))), "the page's fixed return"
        else:
            gamma, gamma_source = float(every.max()), "the best run"
        aggregates = {a: aggregate_intervals(m, gamma, reps=reps, seed=seed) for a, m in matrices.items()}
        margin = 0.02 * (np.ptp(every) or 1.0)  # (from below the lowest run, where every run is above tau)
        taus = np.linspace(every.min() - margin, every.max() + margin, PROFILE_POINTS)
        profiles = {a: performance_profile(m, taus, reps=reps, seed=seed) for a, m in matrices.items()}
        by_iqm = sorted(matrices, key=lambda a: -aggregates[a][0][1])
        pairs = {(x, y): improvement_probability(matrices[x], matrices[y], reps=reps, seed=seed)
                 for x, y in improvement_pairs(by_iqm)}  # fmt: skip
        out[group] = {"targets": targets, "normalized": normalized, "scores": matrices, "left_out": left_out,
                      "gamma": gamma, "gamma_source": gamma_source, "aggregates": aggregates, "taus": taus,
                      "profiles": profiles, "improvement": pairs}  # fmt: skip
    return out


def improvement_pairs(by_iqm: list[str]) -> list[tuple[str, str]]:
    """The pairs whose probability of improvement is given, each the algorithm of higher IQM first: every pair up to
    :data:`ALL_PAIRS_UP_TO` algorithms, else the best against each other (each pair's bootstrap takes seconds:
    rliable's Mann-Whitney U in each of its replicates)."""
    if len(by_iqm) <= ALL_PAIRS_UP_TO:
        return [(x, y) for i, x in enumerate(by_iqm) for y in by_iqm[i + 1 :]]
    return [(by_iqm[0], y) for y in by_iqm[1:]]


def _unit(group: dict[str, Any]) -> str:
    return "normalized score" if group["normalized"] else "final return"


def plot_aggregates(aggregates: dict[str, Any], out_dir: str) -> list[str]:
    """Draw each group's three figures with ``rliable.plot_utils`` into ``out_dir``, each with its CSV beside it;
    returns the paths written."""
    plt = pyplot()  # (the Agg backend first: plot_utils imports pyplot)
    from rliable import plot_utils  # rliable is the [experiments] extra

    written: list[str] = []
    for name, group in aggregates.items():
        algos = list(group["aggregates"])
        colors = {a: plt.cm.tab10(k % 10) for k, a in enumerate(algos)}
        unit = _unit(group)
        title = ", ".join(group["targets"]) if len(group["targets"]) == 1 else f"{len(group['targets'])} datasets"
        points = {a: group["aggregates"][a][0] for a in algos}
        intervals = {a: group["aggregates"][a][1] for a in algos}
        metric_names = [*AGGREGATE_METRICS[:-1], f"{AGGREGATE_METRICS[-1]} (below {group['gamma']:g})"]
        height = max(1.6, 0.45 * len(algos))  # (rliable sizes the figure by its rows: one row is too thin to read)
        fig, _ = plot_utils.plot_interval_estimates(points, intervals, metric_names, algorithms=algos, colors=colors,
                                                    xlabel=f"{unit} (95 % interval)", xlabel_y_coordinate=-0.35 / height * 1.6,
                                                    row_height=height / len(algos))  # fmt: skip
        fig.suptitle(title, y=1 + 0.55 / height, fontsize="x-large")
        written += save(fig, plt, out_dir, f"aggregate-{name}", whole=True)
        rows = [[a, m, points[a][k], intervals[a][0, k], intervals[a][1, k]] for a in algos
                for k, m in enumerate(AGGREGATE_METRICS)]  # fmt: skip
        written.append(_csv(out_dir, f"aggregate-{name}", ["algo", "metric", "value", "low", "high"], rows))

        fig, ax = plt.subplots(figsize=(6, 4))
        taus = group["taus"]
        plot_utils.plot_performance_profiles({a: group["profiles"][a][0] for a in algos}, taus,
                                             performance_profile_cis={a: group["profiles"][a][1] for a in algos},
                                             colors=colors, ax=ax, xlabel=f"{unit} (tau)",
                                             ylabel="fraction of runs above tau", labelsize="medium",
                                             ticklabelsize="medium")  # fmt: skip
        ax.legend(fontsize="small")
        ax.set_title(title)
        written += save(fig, plt, out_dir, f"profile-{name}", whole=True)
        rows = [[a, float(t), group["profiles"][a][0][i], group["profiles"][a][1][0, i], group["profiles"][a][1][1, i]]
                for a in algos for i, t in enumerate(taus)]  # fmt: skip
        written.append(_csv(out_dir, f"profile-{name}", ["algo", "tau", "fraction", "low", "high"], rows))

        if group["improvement"]:
            pairs = group["improvement"]
            estimates = {f"{x},{y}": p[0] for (x, y), p in pairs.items()}
            bounds = {f"{x},{y}": np.array(p[1:]) for (x, y), p in pairs.items()}
            fig, ax = plt.subplots(figsize=(5, 1 + 0.5 * len(pairs)))
            plot_utils.plot_probability_of_improvement(estimates, bounds, ax=ax, xlabel="P(X > Y)", labelsize="medium",
                                                       ticklabelsize="medium")  # fmt: skip
            ax.set_xlim(0, 1)
            ax.set_title(title, pad=24)
            written += save(fig, plt, out_dir, f"improvement-{name}", whole=True)
            rows = [[x, y, *p] for (x, y), p in pairs.items()]
            written.append(_csv(out_dir, f"improvement-{name}", ["x", "y", "probability", "low", "high"], rows))
    return written


def _csv(out_dir: str, name: str, header: list[str], rows: list[list[Any]]) -> str:
    path = os.path.join(out_dir, f"{name}.csv")
    write_csv(path, header, rows)
    return path


def _fmt(point: float, low: float, high: float, digits: int) -> str:
    return f"{point:.{digits}f} [{low:.{digits}f}, {high:.{digits}f}]"


def improvement_sentence(x: str, y: str, probability: tuple[float, float, float]) -> str:
    """``afu beats sac with probability 0.83 [0.60, 1.00]``."""
    return f"{x} beats {y} with probability {_fmt(*probability, 2)}"
