"""The plot of one ``sb3-offline train`` run folder (RL Zoo's layout, ``<algo>/<env>_<k>/``): what it has.

RL Zoo's ``plot_train`` draws the training episodes of a run's Monitor files, and an offline phase plays none: on
such a run it draws nothing. ``sb3-offline plot RUN_FOLDER`` draws its evaluations instead (``evaluations.npz``,
SB3's EvalCallback format, written in both phases): the mean return of each evaluation with the episodes' standard
deviation as a band and their lowest and highest, the switch from offline to online steps (``config.yml``'s
``offline_steps``) marked, and the training episodes beside them where Monitor files exist (``*.monitor.csv``: a run
of ``python -m sb3_offline.zoo.train`` writes them online). ``plots/evaluations.png``, its numbers in
``plots/evaluations.csv``.
"""

from __future__ import annotations

import glob
import os

import numpy as np
import yaml

from sb3_offline.experiments.figures import pyplot, save, write_csv


def is_train_run(folder: str) -> bool:
    """Whether ``folder`` is a training run's folder (it has ``evaluations.npz``) rather than an experiment's."""
    return os.path.isfile(os.path.join(folder, "evaluations.npz")) and not os.path.isfile(
        os.path.join(folder, "experiment.json"))  # fmt: skip


def _config(folder: str) -> dict:
    path = os.path.join(folder, "config.yml")
    if not os.path.isfile(path):
        return {}
    with open(path) as f:
        return yaml.safe_load(f) or {}


def _training_episodes(folder: str) -> tuple[np.ndarray, np.ndarray]:
    """The timestep at which each training episode of the run's Monitor files ended, and its return (none: empty)."""
    if not glob.glob(os.path.join(folder, "*monitor.csv")):
        return np.zeros(0), np.zeros(0)
    from stable_baselines3.common.monitor import load_results

    frame = load_results(folder)
    return np.cumsum(frame["l"].to_numpy()), frame["r"].to_numpy()


def plot_train_run(folder: str) -> list[str]:
    """Write ``plots/evaluations.png`` and ``plots/evaluations.csv`` of a training run's folder; returns their paths."""
    plt = pyplot()
    evaluations = np.load(os.path.join(folder, "evaluations.npz"))
    timesteps, returns = evaluations["timesteps"], np.asarray(evaluations["results"], dtype=np.float64)
    if returns.ndim == 1:
        returns = returns[:, None]
    config = _config(folder)
    offline = int((config.get("hyperparams") or {}).get("offline_steps") or 0)
    out_dir = os.path.join(folder, "plots")
    os.makedirs(out_dir, exist_ok=True)
    mean, std = returns.mean(axis=1), returns.std(axis=1)
    fig, ax = plt.subplots(figsize=(7, 4))
    episodes_t, episodes_r = _training_episodes(folder)
    if len(episodes_t):  # (online: an offline phase plays no episode, so they start after the switch)
        ax.plot(episodes_t + offline, episodes_r, ".", color="0.6", markersize=3, label="training episodes")
    (line,) = ax.plot(timesteps, mean, marker="o", markersize=3, label="evaluation (mean return)")
    ax.fill_between(timesteps, mean - std, mean + std, alpha=0.2, color=line.get_color(), label="+/- std of its episodes")
    ax.plot(timesteps, returns.min(axis=1), ":", color=line.get_color(), linewidth=0.8, label="lowest / highest episode")
    ax.plot(timesteps, returns.max(axis=1), ":", color=line.get_color(), linewidth=0.8)
    if 0 < offline < (timesteps[-1] if len(timesteps) else 0):
        ax.axvline(offline, color="k", linestyle="--", linewidth=1, label="offline -> online")
    target = config.get("dataset") or config.get("env") or os.path.basename(os.path.normpath(folder))
    ax.set(xlabel="timesteps", ylabel="return", title=f"{config.get('algo', '')} on {target}".strip())
    ax.legend(fontsize="small", loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0)
    written = save(fig, plt, out_dir, "evaluations")
    path = os.path.join(out_dir, "evaluations.csv")
    rows = [[int(t), float(m), float(s), float(lo), float(hi)]
            for t, m, s, lo, hi in zip(timesteps, mean, std, returns.min(axis=1), returns.max(axis=1))]  # fmt: skip
    write_csv(path, ["timestep", "mean", "std", "lowest", "highest"], rows)
    return [*written, path]
