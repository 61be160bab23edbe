"""The seed study's offline-to-online protocol, first stage: a dataset made of the evaluation episodes of online runs.

The study trained SAC and AFU online, kept every deterministic evaluation episode they played (about 200k
transitions in all), and trained each algorithm on that data offline, then online. :func:`source_dataset` does the
first part: it trains each source algorithm online for ``steps`` env steps (with the study's hyperparameters,
:mod:`sb3_offline.experiments.study`, after ``min(10_000, steps // 10)`` random steps), plays ``eval_episodes``
deterministic episodes every ``eval_freq`` steps, and writes all of them as one Minari dataset (through
``sb3_offline.datasets``).
The cells of the experiment then name it like any dataset (``Cell("offline-to-online", ...)``, see the runner).
"""

from __future__ import annotations

import dataclasses
import json
import os
import zipfile
import zlib
from typing import Any

import gymnasium as gym
import minari
import numpy as np
import torch as th
from stable_baselines3.common.callbacks import BaseCallback

from sb3_offline.common.callbacks import OnTimesteps
from sb3_offline.datasets import collect, rollout_episodes
from sb3_offline.datasets.checks import DatasetError
from sb3_offline.datasets.on_disk import dataset_exists, open_stored
from sb3_offline.experiments.scheduling import worker_pool
from sb3_offline.experiments.study import study_hyperparams
from sb3_offline.files import atomic_open
from sb3_offline.registry import SB3_ALGOS, algo_class
from sb3_offline.run import dataset_summary


def _source_run(env_id: str, algo: str, steps: int, eval_freq: int, eval_episodes: int, seed: int) -> list[Any]:
    """Train ``algo`` online and return the evaluation episodes it played (Minari episode buffers)."""
    th.set_num_threads(1)
    episodes: list[Any] = []

    class Record(BaseCallback):
        def _on_step(self) -> bool:
            played = rollout_episodes(gym.make(env_id), self.model, n_episodes=eval_episodes, deterministic=True,
                                      seed=seed * 1_000_003 + self.num_timesteps, first_episode_id=len(episodes))  # fmt: skip
            episodes.extend(played)
            return True

    # The study's settings, and the same random warm-up for every source: a tenth of the run, at most AFU's 10,000.
    kwargs: dict[str, Any] = {**study_hyperparams(algo), "learning_starts": min(10_000, steps // 10)}
    if algo not in SB3_ALGOS:
        kwargs["offline_steps"] = 0
    model = algo_class(algo)("MlpPolicy", gym.make(env_id), seed=seed, **kwargs)
    model.learn(steps, callback=OnTimesteps(eval_freq, Record()))
    return episodes


def source_dataset_id(
    env_id: str, sources: tuple[str, ...], steps: int, eval_freq: int, eval_episodes: int, seed: int = 0
) -> str:
    """The Minari id of a source dataset, which names everything that makes it:
    ``experiments/<env>/<sources>-<steps>-eval<episodes>x<freq>-seed<k>-v0``."""
    env = env_id.split("/")[-1].rsplit("-v", 1)[0].lower()
    return f"experiments/{env}/{'-'.join(sources)}-{steps}-eval{eval_episodes}x{eval_freq}-seed{seed}-v0"


def source_dataset(
    dataset_id: str,
    env_id: str,
    sources: tuple[str, ...] = ("sac", "afu"),
    steps: int = 200_000,
    eval_freq: int = 1000,
    eval_episodes: int = 10,
    seed: int = 0,
    jobs: int | None = None,
) -> str:
    """The dataset of the evaluation episodes of online runs of ``sources`` (one run each, in parallel); built
    once: an existing ``dataset_id`` is returned as it is. Returns the id."""
    if dataset_exists(dataset_id):
        return dataset_id
    jobs = min(len(sources), (os.cpu_count() or 1) if jobs is None else max(jobs, 1))
    with worker_pool(jobs) as pool:
        runs = list(pool.map(_source_run, *zip(*[(env_id, s, steps, eval_freq, eval_episodes, seed) for s in sources])))
    episodes = [dataclasses.replace(e, id=k) for k, e in enumerate(e for run in runs for e in run)]
    description = (
        f"Evaluation episodes of online runs of {', '.join(sources)} on {env_id} ({steps} steps each, {eval_episodes} "
        f"deterministic episodes every {eval_freq} steps, seed {seed}): the seed study's offline-to-online data."
    )
    _write_source(dataset_id, episodes, env_id, sources, description)
    return dataset_id


def _write_source(dataset_id: str, episodes: list[Any], env_id: str, sources, description: str) -> None:
    returns = [float(np.sum(e.rewards)) for e in episodes]
    metadata = {"sb3_offline_sources": list(sources), "sb3_offline_mean_return": float(np.mean(returns))}
    collect.write_dataset(dataset_id, episodes, env_id, algorithm_name="+".join(sources), description=description,
                          extra_metadata=metadata)  # fmt: skip


# A source dataset is the work of two online runs (about 1.3 core-hours for the LunarLander headline), and their
# float32 training goes another way on another processor: a fresh clone elsewhere cannot train the same source again.
# What makes its bytes is small, though: each episode's reset seed and its actions. The run folder keeps those
# (``source.npz``, a few MB), and any machine plays them again in the env to write the same dataset, which is checked
# against the sha256 of the original.
SOURCE_FILE = "source.npz"


def _packed_actions(actions: np.ndarray) -> dict[str, np.ndarray]:
    """``actions`` as ``source.npz`` stores them: their bytes split into planes (every value's first byte, then every
    value's second, ...), which compress a quarter better than the values side by side (float32 actions' exponent
    bytes repeat; their last mantissa bytes do not)."""
    actions = np.ascontiguousarray(actions)
    planes = actions.view(np.uint8).reshape(-1, actions.dtype.itemsize).T
    return {"action_planes": np.ascontiguousarray(planes), "action_shape": np.array(actions.shape, dtype=np.int64),
            "action_dtype": np.array(actions.dtype.str)}  # fmt: skip


def source_actions(saved: Any) -> np.ndarray:
    """The actions of a ``source.npz`` (an open ``np.load``): packed (:func:`_packed_actions`), or as an earlier
    version stored them (``actions``)."""
    if "actions" in saved:
        return saved["actions"]
    planes, dtype = saved["action_planes"], np.dtype(str(saved["action_dtype"]))
    return np.ascontiguousarray(planes.T).view(dtype).reshape(tuple(saved["action_shape"]))


def save_source(dataset_id: str, path: str) -> str:
    """Write what makes the source dataset ``dataset_id`` (its episodes' seeds and actions, its env, description and
    sha256) to ``path``, atomically. Returns ``path``."""
    dataset = open_stored(dataset_id)
    episodes = list(dataset.iterate_episodes())
    seeds = [m.get("seed") for m in dataset.storage.get_episode_metadata([ep.id for ep in episodes])]
    if any(seed is None for seed in seeds):
        raise ValueError(f"{dataset_id}: an episode without its reset seed cannot be played again")
    metadata = dataset.storage.metadata
    spec = dataset.spec.env_spec
    about = {
        "dataset": dataset_id, "env_id": spec.id if spec is not None else None,
        "sources": list(metadata.get("sb3_offline_sources", [])), "description": metadata.get("description") or "",
        "sha256": (dataset_summary(dataset_id) or {}).get("sha256"),
    }  # fmt: skip
    with atomic_open(path, "wb") as f:
        np.savez_compressed(
            f,
            about=np.array(json.dumps(about)),
            seeds=np.array(seeds, dtype=np.int64),
            lengths=np.array([len(ep.actions) for ep in episodes], dtype=np.int64),
            **_packed_actions(np.concatenate([np.asarray(ep.actions) for ep in episodes])),
        )
    return path


def check_source_file(path: str) -> None:
    """Refuse a damaged ``source.npz`` (a bit flipped, a truncated copy) as such, before its content is trusted: every
    member's CRC-32 is checked (``np.load`` reads a member's bytes without checking it), so damage is not mistaken
    for an env that computes otherwise."""
    try:
        with zipfile.ZipFile(path) as archive:
            bad = archive.testzip()
            problem = None if bad is None else f"its member {bad} fails its CRC-32 check"
    except (zipfile.BadZipFile, EOFError, zlib.error, ValueError) as e:
        problem = f"it does not read as a zip file ({type(e).__name__}: {e})"
    if problem is not None:
        raise DatasetError(
            f"{path} is damaged: {problem}. Restore it (it is committed with the results: git checkout -- {path}), "
            "or remove it and the command trains the source again"
        )


def replay_source(path: str) -> str:
    """Write the source dataset that ``path`` (:func:`save_source`) describes, by playing its actions again from each
    episode's seed; returns its id. Raises :class:`~sb3_offline.datasets.checks.DatasetError` when an episode ends
    at another step than it did, or the dataset written is not the original's bytes (this machine's env computes
    otherwise)."""
    check_source_file(path)
    with np.load(path) as saved:
        about = json.loads(str(saved["about"]))
        seeds, lengths, actions = saved["seeds"], saved["lengths"], source_actions(saved)
    env = gym.make(about["env_id"])
    starts = np.concatenate([[0], np.cumsum(lengths)])
    episodes = []
    for k, (seed, length) in enumerate(zip(seeds.tolist(), lengths.tolist())):
        recorded = iter(actions[starts[k] : starts[k + 1]])

        def act(obs, recorded=recorded, k=k, length=length):
            action = next(recorded, None)
            if action is None:
                raise DatasetError(f"{path}: episode {k} did not end after its {length} recorded actions here")
            return action

        (episode,) = rollout_episodes(env, act, n_episodes=1, seed=seed, first_episode_id=k)
        if len(episode.actions) != length:
            raise DatasetError(f"{path}: episode {k} ended after {len(episode.actions)} of its {length} steps here")
        episodes.append(episode)
    _write_source(about["dataset"], episodes, about["env_id"], about["sources"], about["description"])
    sha = (dataset_summary(about["dataset"]) or {}).get("sha256")
    if sha != about["sha256"]:  # (a source without a recorded sha256 is not checked: it is refused as other bytes)
        minari.delete_dataset(about["dataset"])
        raise DatasetError(
            f"{path}: playing its actions again wrote other bytes (sha256 {str(sha)[:16]}... for "
            f"{str(about['sha256'])[:16]}...): this machine's {about['env_id']} computes otherwise"
        )
    return about["dataset"]


def folder_source(folder: str, dataset_id: str, env_id: str, sources: tuple[str, ...], steps: int, eval_freq: int,
                  eval_episodes: int, jobs: int | None = None) -> str:  # fmt: skip
    """The source dataset of the run folder ``folder``: on this machine already, else played again from the folder's
    ``source.npz`` (a fresh clone, another machine), else trained by :func:`source_dataset`; the folder then keeps
    its seeds and actions (:func:`save_source`). Returns its id."""
    path = os.path.join(folder, SOURCE_FILE)
    if os.path.isfile(path):
        check_source_file(path)
        with np.load(path) as saved:
            about = json.loads(str(saved["about"]))
        if about["dataset"] != dataset_id:
            raise ValueError(f"{path} makes the source {about['dataset']!r}, and this command's is {dataset_id!r}: run "
                             "into a new folder (-f)")  # fmt: skip
        if not dataset_exists(dataset_id):
            return replay_source(path)
        here = (dataset_summary(dataset_id) or {}).get("sha256")
        if here != about["sha256"]:
            raise ValueError(
                f"the dataset {dataset_id} here (sha256 {str(here)[:16]}...) is not the source {path} keeps "
                f"({about['sha256'][:16]}...): remove it (minari.delete_dataset) and the command plays the kept one "
                "again, or run into a new folder (-f)"
            )
    source_dataset(dataset_id, env_id, sources, steps, eval_freq, eval_episodes, jobs=jobs)
    if not os.path.isfile(path):
        os.makedirs(folder, exist_ok=True)
        save_source(dataset_id, path)
    return dataset_id

