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

import os
from typing import Any

import numpy as np


def _source_run(env_id: str, algo: str, steps: int, eval_freq: int, eval_episodes: int, seed: int) -> list[Any]:
    """Train ``algo`` online and return the evaluation episodes it played (Minari episode buffers)."""
    import gymnasium as gym
    import torch as th
    from stable_baselines3.common.callbacks import BaseCallback

    from sb3_offline.common.callbacks import OnTimesteps
    from sb3_offline.datasets import rollout_episodes
    from sb3_offline.registry import SB3_ALGOS, algo_class

    th.set_num_threads(1)
    episodes: list[Any] = []

    class Record(BaseCallback):
        def _on_step(self) -> bool:
            played = rollout_episodes(gym.make(env_id), self.model, n_episodes=eval_episodes, deterministic=True,
                                      seed=seed * 1_000_003 + self.num_timesteps, first_episode_id=len(episodes))  # fmt: skip
            episodes.extend(played)
            return True

    from sb3_offline.experiments.study import study_hyperparams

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
    from sb3_offline.datasets import collect
    from sb3_offline.datasets.loading import dataset_exists

    if dataset_exists(dataset_id):
        return dataset_id
    from sb3_offline.experiments.runner import worker_pool

    jobs = min(len(sources), (os.cpu_count() or 1) if jobs is None else max(jobs, 1))
    with worker_pool(jobs) as pool:
        runs = list(pool.map(_source_run, *zip(*[(env_id, s, steps, eval_freq, eval_episodes, seed) for s in sources])))
    import dataclasses

    episodes = [dataclasses.replace(e, id=k) for k, e in enumerate(e for run in runs for e in run)]
    returns = [float(np.sum(e.rewards)) for e in episodes]
    description = (
        f"Evaluation episodes of online runs of {', '.join(sources)} on {env_id} ({steps} steps each, {eval_episodes} "
        f"deterministic episodes every {eval_freq} steps, seed {seed}): the seed study's offline-to-online data."
    )
    metadata = {"sb3_offline_sources": list(sources), "sb3_offline_mean_return": float(np.mean(returns))}
    collect.write_dataset(dataset_id, episodes, env_id, algorithm_name="+".join(sources), description=description,
                          extra_metadata=metadata)  # fmt: skip
    return dataset_id
