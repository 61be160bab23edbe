"""The selection protocol: how well does each offline estimator pick a policy, measured against the truth.

``sb3-offline experiment select`` trains candidates (algorithms x a small hyperparameter grid x seeds on a dataset,
offline, every one with the same held-out validation episodes) and, at each of ``checkpoints`` evenly spaced points
of every run, records the candidate there: its true return by rollouts in the env (the ground truth: the run's
evaluation, ``eval_episodes`` deterministic episodes, with their discounted returns too), every offline estimator of
:mod:`sb3_offline.ope.estimators` on the validation episodes, and optionally FQE's estimate (``fqe_steps`` > 0). The
candidates go into each cell's ``result.json``; :func:`selection_results` then scores the estimators, per seed (the
candidate pool of a seed: all its algorithms, settings and checkpoints on the dataset), by the Spearman rank
correlation with the true return, regret@1 and regret@3 (in normalized score where the dataset has reference
scores, else in return) and, for the estimates in return units (initial-state value, FQE), the absolute error
against the mean discounted return; each with its mean and a bootstrap 95 % interval over the seeds (rliable).
Unifloral's online-budget curve comes with it: the true score of the policy a UCB bandit recommends after k online
episodes (the candidates' stored evaluation episodes replayed), beside the score each estimator's pick gets with none.
"""

from __future__ import annotations

import itertools
import json
import os
import random
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3.common.callbacks import BaseCallback

from sb3_offline.common.dataset_binding import choose_validation_episodes
from sb3_offline.datasets import load_offline_data
from sb3_offline.datasets.loading import normalized_score
from sb3_offline.datasets.on_disk import dataset_exists
from sb3_offline.experiments.cell import Cell, finished
from sb3_offline.experiments.figures import pyplot, save, write_csv
from sb3_offline.experiments.metrics import mean_intervals
from sb3_offline.ope.estimators import ESTIMATORS, HIGHER_IS_BETTER, estimate
from sb3_offline.ope.fqe import FQE
from sb3_offline.ope.selection import absolute_error, bandit_curve, bandit_summary, regret_at_k, spearman

# The estimates in the env's return units, scored by their absolute error against the discounted return too.
IN_RETURN_UNITS = ("initial_state_value", "fqe")


class DiscountedReturns(gym.Wrapper):
    """Records the discounted return (discount ``gamma``: the runner sets the model's) of every episode that ends."""

    def __init__(self, env: gym.Env, gamma: float = 0.99):
        super().__init__(env)
        self.gamma = gamma
        self.returns: list[float] = []
        self._sum, self._discount = 0.0, 1.0

    def reset(self, **kwargs):
        self._sum, self._discount = 0.0, 1.0
        return self.env.reset(**kwargs)

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._sum += self._discount * float(reward)
        self._discount *= self.gamma
        if terminated or truncated:
            self.returns.append(self._sum)
        return obs, reward, terminated, truncated, info


class SelectionRecorder(BaseCallback):
    """Run after each evaluation of a select cell (``EvalCallback``'s ``callback_after_eval``): records the candidate
    at that timestep (``candidates``: timestep, the evaluation's returns and discounted returns, the offline
    estimates on the model's validation episodes, and FQE's estimate when ``fqe_steps`` > 0). Random states are put
    back after FQE, so the training goes on as without it."""

    def __init__(self, returns: DiscountedReturns, fqe_steps: int = 0, soft_opc_threshold: float | None = None):
        super().__init__()
        self.returns, self.fqe_steps, self.soft_opc_threshold = returns, fqe_steps, soft_opc_threshold
        self.candidates: list[dict[str, Any]] = []

    def _on_step(self) -> bool:
        evaluation = self.parent
        assert evaluation is not None
        episodes = len(evaluation.evaluations_results[-1])
        record: dict[str, Any] = {
            "timestep": int(evaluation.evaluations_timesteps[-1]),
            "returns": [float(r) for r in evaluation.evaluations_results[-1]],
            "discounted_returns": self.returns.returns[-episodes:],
            "estimates": estimate(self.model, self.model.validation_data, ESTIMATORS, self.soft_opc_threshold),
        }
        if self.fqe_steps > 0:
            record["estimates"]["fqe"] = self._fqe()
        self.candidates.append(record)
        return True

    def _fqe(self) -> float:
        states = th.random.get_rng_state(), np.random.get_state(), random.getstate()
        cuda = th.cuda.get_rng_state_all() if th.cuda.is_available() else None
        try:
            fqe = FQE(self.model, offline_steps=self.fqe_steps, seed=self.model.seed, device=self.model.device)
            return fqe.learn().estimate_return(fqe._offline_data)
        finally:
            th.random.set_rng_state(states[0])
            np.random.set_state(states[1])
            random.setstate(states[2])
            if cuda is not None:
                th.cuda.set_rng_state_all(cuda)


def grid_points(grid: dict[str, list[Any]] | None) -> list[dict[str, Any]]:
    """Every combination of a ``{name: [values]}`` grid (``[{}]`` for none)."""
    if not grid:
        return [{}]
    names = sorted(grid)
    return [dict(zip(names, values)) for values in itertools.product(*(grid[n] for n in names))]


def variant_label(point: dict[str, Any]) -> str:
    return ",".join(f"{k}={v}" for k, v in sorted(point.items()))


def select_cells(
    dataset: str,
    algos: list[str],
    seeds: list[int],
    steps: int,
    checkpoints: int = 5,
    grids: dict[str, dict[str, list[Any]]] | None = None,
    validation_fraction: float = 0.2,
    eval_episodes: int = 10,
    fqe_steps: int = 0,
    soft_opc_threshold: float | None = None,
    hyperparams: dict[str, Any] | None = None,
):
    """The cells of a selection on ``dataset``: each algorithm x its grid's points (``grids[algo]``) x seed, trained
    ``steps`` offline steps and recorded at ``checkpoints`` evenly spaced points; the same validation episodes
    (``validation_fraction`` of the dataset's, drawn with seed 0) are held out of every run."""
    if checkpoints < 1 or steps % checkpoints:
        raise ValueError(
            f"--steps must be a multiple of --checkpoints (the candidates are evenly spaced, the last at the end), got "
            f"{steps} steps for {checkpoints} checkpoints"
        )
    if not 0 < validation_fraction < 1:
        raise ValueError(f"the selection needs held-out episodes: validation_fraction in (0, 1), not {validation_fraction}")
    unknown = sorted(set(grids or {}) - set(algos))
    if unknown:
        raise ValueError(f"grids for algorithms that are not selected: {unknown}")
    held_out = choose_validation_episodes(load_offline_data(dataset).n_episodes, validation_fraction, seed=0)
    options: dict[str, Any] = {"fqe_steps": fqe_steps}
    if soft_opc_threshold is not None:
        options["soft_opc_threshold"] = soft_opc_threshold
    cells = []
    for seed in seeds:
        for algo in algos:
            for point in grid_points((grids or {}).get(algo)):
                params = {**(hyperparams or {}), **point, "validation_episodes": held_out}
                cells.append(Cell("select", algo, seed, steps, dataset=dataset, eval_freq=steps // checkpoints,
                                  eval_episodes=eval_episodes, hyperparams=params, variant=variant_label(point),
                                  options=options))  # fmt: skip
    return cells


def _intervals(series: dict[str, list[float]]) -> dict[str, list[float]]:
    """Each series' mean over the seeds and its bootstrap 95 % interval (rliable's, seeds resampled): the series
    without a NaN in one bootstrap, each other one on its finite values alone (all NaN: NaN)."""
    complete = [k for k, v in series.items() if v and np.all(np.isfinite(v))]
    out: dict[str, list[float]] = {}
    if complete:
        for key, row in zip(complete, mean_intervals(np.array([series[k] for k in complete]).T)):
            out[key] = list(row)
    for key, values in series.items():
        if key not in out:
            finite = [v for v in values if np.isfinite(v)]
            out[key] = list(mean_intervals(np.array(finite)[:, None])[0]) if finite else [float("nan")] * 3
    return out


def load_candidates(folder: str) -> list[dict[str, Any]]:
    """Every recorded candidate of a select run folder's finished cells, with its cell's algorithm, variant, seed and
    dataset."""
    with open(os.path.join(folder, "experiment.json")) as f:
        cells = [Cell(**c) for c in json.load(f)["cells"]]
    out = []
    for cell in cells:
        if cell.protocol != "select" or not finished(folder, cell):
            continue
        with open(os.path.join(folder, "cells", cell.name, "result.json")) as f:
            result = json.load(f)
        behaviour = (result.get("dataset_fingerprint") or {}).get("behaviour")  # a recipe's: pinned or local
        for record in result.get("candidates", []):
            out.append({"algo": cell.algo, "variant": cell.variant, "seed": cell.seed, "dataset": cell.dataset,
                        "behaviour": behaviour, **record})  # fmt: skip
    return out


def _score_scale(dataset: str, normalized_score, pinned: bool = True):
    """Returns -> the scale regret is measured in: normalized score where the dataset has reference scores. Where
    the dataset is not on this machine, a pinned recipe's are the shipped behaviour's, which are the cells' data's
    only when they were trained on its build (``pinned``): else regret is in return units."""
    if not pinned and not dataset_exists(dataset):
        return (lambda r: np.asarray(r, float)), "return"
    try:
        normalized_score(dataset, np.zeros(1))
    except Exception:  # no reference scores: regret in return units
        return (lambda r: np.asarray(r, float)), "return"
    return (lambda r: np.asarray(normalized_score(dataset, np.asarray(r, float)), float)), "normalized score"


def selection_results(folder: str, bandit_pulls: int = 200, bandit_trials: int = 1000) -> dict[str, Any]:
    """Per dataset: each estimator's rank correlation, regret@1, regret@3 and (in return units) absolute error,
    per seed and as mean [95 % interval] over seeds; the online-budget curve of the bandit and each estimator's pick
    with no online episode (true score, mean over seeds)."""
    out: dict[str, Any] = {}
    candidates = load_candidates(folder)
    for dataset in sorted({c["dataset"] for c in candidates}):
        pool = [c for c in candidates if c["dataset"] == dataset]
        scale, unit = _score_scale(dataset, normalized_score, all(c["behaviour"] == "pinned" for c in pool))
        names = sorted({k for c in pool for k in c["estimates"]}, key=lambda n: (ESTIMATORS + ("fqe",)).index(n))
        seeds = sorted({c["seed"] for c in pool})
        per_seed: dict[str, dict[str, list[float]]] = {n: {"spearman": [], "regret@1": [], "regret@3": [],
                                                          "absolute_error": []} for n in names}  # fmt: skip
        picks: dict[str, list[float]] = {n: [] for n in names}
        curves, best, average = [], [], []
        for seed in seeds:
            members = [c for c in pool if c["seed"] == seed]
            truth = np.array([np.mean(c["returns"]) for c in members])
            score = scale(truth)
            discounted = np.array([np.mean(c["discounted_returns"]) for c in members])
            best.append(float(score.max()))
            average.append(float(score.mean()))
            for name in names:
                sign = 1.0 if HIGHER_IS_BETTER.get(name, True) else -1.0
                values = sign * np.array([c["estimates"].get(name, np.nan) for c in members], float)
                ok = np.isfinite(values)
                metrics = per_seed[name]
                metrics["spearman"].append(spearman(values[ok], truth[ok]) if ok.sum() >= 2 else float("nan"))
                metrics["regret@1"].append(regret_at_k(values[ok], score[ok], 1) if ok.any() else float("nan"))
                metrics["regret@3"].append(regret_at_k(values[ok], score[ok], 3) if ok.any() else float("nan"))
                if name in IN_RETURN_UNITS:
                    metrics["absolute_error"].append(absolute_error(sign * values[ok], discounted[ok]))
                picks[name].append(float(score[ok][np.lexsort((score[ok], -values[ok]))[0]]) if ok.any() else np.nan)
            rollouts = np.array([scale(c["returns"]) for c in members])
            curves.append(bandit_curve(rollouts, max_pulls=bandit_pulls, n_trials=bandit_trials, seed=seed))
        bandit = bandit_summary(np.concatenate(curves))
        series = {f"{n}/{m}": v for n, metrics in per_seed.items() for m, v in metrics.items() if v}
        series.update({f"pick/{n}": v for n, v in picks.items()}, best=best, average=average)
        # Within one algorithm's candidates (its grid x checkpoints, per seed): Q estimates of different critics are
        # not on one scale, so the pool of every algorithm can hide an estimator that ranks one algorithm well.
        algos = sorted({c["algo"] for c in pool})
        for algo in algos:
            for seed in seeds:
                members = [c for c in pool if c["seed"] == seed and c["algo"] == algo]
                truth = np.array([np.mean(c["returns"]) for c in members])
                for name in names:
                    sign = 1.0 if HIGHER_IS_BETTER.get(name, True) else -1.0
                    values = sign * np.array([c["estimates"].get(name, np.nan) for c in members], float)
                    ok = np.isfinite(values)
                    rho = spearman(values[ok], truth[ok]) if ok.sum() >= 2 else float("nan")
                    series.setdefault(f"{algo}/{name}/spearman", []).append(rho)
                    regret = regret_at_k(values[ok], scale(truth)[ok], 1) if ok.any() else float("nan")
                    series.setdefault(f"{algo}/{name}/regret@1", []).append(regret)
        means = _intervals(series)
        out[dataset] = {
            "unit": unit,
            "seeds": seeds,
            "candidates_per_seed": len(pool) // max(len(seeds), 1),
            "estimators": {
                name: {m: {"per_seed": v, "mean": means[f"{name}/{m}"]} for m, v in metrics.items() if v}
                for name, metrics in per_seed.items()
            },
            "picks": {name: means[f"pick/{name}"] for name in picks},
            "by_algorithm": {
                algo: {name: {m: means[f"{algo}/{name}/{m}"] for m in ("spearman", "regret@1")} for name in names}
                for algo in algos
            },
            "best": means["best"],
            "average": means["average"],
            "bandit": {k: v.tolist() for k, v in bandit.items()},
        }
    return out


def plot_selection(folder: str, results: dict[str, Any]) -> list[str]:
    """Per dataset: the estimate against the truth for every estimator (``select-<dataset>.png``) and the
    online-budget curve (``budget-<dataset>.png``), each with its CSV beside it."""
    plt = pyplot()
    out_dir = os.path.join(folder, "plots")
    os.makedirs(out_dir, exist_ok=True)
    written: list[str] = []
    candidates = load_candidates(folder)
    for dataset, entry in results.items():
        name = dataset.replace("/", "-")
        pool = [c for c in candidates if c["dataset"] == dataset]
        estimators = list(entry["estimators"])
        cols = 4
        rows_n = (len(estimators) + cols - 1) // cols
        fig, axes = plt.subplots(rows_n, cols, figsize=(4 * cols, 3.2 * rows_n), squeeze=False)
        rows = []
        for ax, est in zip(axes.flat, estimators):
            for algo in sorted({c["algo"] for c in pool}):
                mine = [c for c in pool if c["algo"] == algo]
                x = [c["estimates"].get(est, np.nan) for c in mine]
                y = [float(np.mean(c["returns"])) for c in mine]
                ax.scatter(x, y, s=12, label=algo)
                rows += [[est, c["algo"], c["variant"], c["seed"], c["timestep"], xv, yv] for c, xv, yv in zip(mine, x, y)]
            rho = entry["estimators"][est]["spearman"]["mean"][0]
            ax.set(xlabel=est, ylabel="true return", title=f"{est} (Spearman {rho:.2f})")
        for ax in list(axes.flat)[len(estimators) :]:
            ax.axis("off")
        axes.flat[0].legend(fontsize=7)
        fig.suptitle(dataset)
        written += save(fig, plt, out_dir, f"select-{name}")
        path = os.path.join(out_dir, f"select-{name}.csv")
        write_csv(path, ["estimator", "algo", "variant", "seed", "timestep", "estimate", "true_return"], rows)
        written.append(path)
        # The online-budget curve.
        bandit = entry["bandit"]
        fig, ax = plt.subplots(figsize=(8.5, 4))
        ax.plot(bandit["pulls"], bandit["mean"], color="k", label="UCB bandit")
        ax.fill_between(bandit["pulls"], bandit["low"], bandit["high"], color="k", alpha=0.15)
        for k, (est, (mean, _, _)) in enumerate(entry["picks"].items()):
            ax.axhline(mean, linestyle=":", linewidth=1, label=f"{est} (k = 0)", color=plt.cm.tab10(k % 10))
        ax.axhline(entry["best"][0], color="g", linewidth=1, label="best candidate")
        ax.axhline(entry["average"][0], color="r", linewidth=1, label="average candidate")
        ylabel = f"true {entry['unit']} of the pick"
        ax.set(xscale="log", xlabel="online evaluation episodes (k)", ylabel=ylabel, title=dataset)
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0)  # beside the lines, not on them
        written += save(fig, plt, out_dir, f"budget-{name}")
        path = os.path.join(out_dir, f"budget-{name}.csv")
        columns = ("pulls", "mean", "low", "high")
        write_csv(path, list(columns), [list(r) for r in zip(*(bandit[k] for k in columns))])
        written.append(path)
    return written
