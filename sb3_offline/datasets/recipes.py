"""D4RL-style dataset recipes whose behaviour policies are trained with SB3's SAC, built on first use.

For an env, one SAC run (seeded) is evaluated every ``checkpoint_every`` steps. Its best checkpoint is the
*expert*; the checkpoint whose score is closest to one third of the way from the random to the expert score is
the *medium* policy (D4RL: "about 1/3 the performance of the expert"). Then, as D4RL defines them:

- ``random``: a uniform random policy; ``medium`` / ``expert``: the stochastic medium / expert policy;
- ``medium-replay``: every transition of the SAC run up to the medium checkpoint;
- ``medium-expert``: the medium and expert datasets together.

Reference scores (for :func:`normalized_score`) are the random policy's and the expert's mean returns. The trained
behaviour is cached beside the datasets, so building a second recipe of the same env costs only its collection.
"""

from __future__ import annotations

import copy
import json
import os
import time
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np
from minari import MinariDataset
from minari.data_collector import EpisodeBuffer

from sb3_offline.datasets.collect import mean_return, rollout_episodes, write_dataset
from sb3_offline.datasets.loading import check_not_broken, dataset_exists, datasets_root

KINDS = ("random", "medium", "expert", "medium-replay", "medium-expert")
NAMESPACE = "sb3-offline"


@dataclass(frozen=True)
class EnvRecipe:
    """Budgets for one env. ``sac_kwargs`` follow RL Zoo's tuned SAC settings where the defaults fail."""

    env_id: str
    sac_steps: int
    dataset_steps: int
    checkpoint_every: int
    eval_episodes: int = 5
    ref_episodes: int = 20
    sac_kwargs: dict[str, Any] = field(default_factory=dict)


RECIPE_ENVS: dict[str, EnvRecipe] = {
    "pendulum": EnvRecipe(
        "Pendulum-v1", sac_steps=10_000, dataset_steps=50_000, checkpoint_every=500, sac_kwargs={"learning_starts": 500}
    ),
    "mountaincar-continuous": EnvRecipe(
        "MountainCarContinuous-v0",
        sac_steps=50_000,
        dataset_steps=100_000,
        checkpoint_every=2_500,
        eval_episodes=3,
        # RL Zoo's SAC hyperparameters for this env (gSDE exploration; plain SAC rarely finds the goal).
        sac_kwargs={
            "learning_rate": 3e-4,
            "buffer_size": 50_000,
            "batch_size": 512,
            "ent_coef": 0.1,
            "train_freq": 32,
            "gradient_steps": 32,
            "gamma": 0.9999,
            "tau": 0.01,
            "learning_starts": 0,
            "use_sde": True,
            "policy_kwargs": {"log_std_init": -3.67, "net_arch": [64, 64]},
        },
    ),
    "halfcheetah": EnvRecipe(
        "HalfCheetah-v5",
        sac_steps=100_000,
        dataset_steps=200_000,
        checkpoint_every=10_000,
        sac_kwargs={"learning_starts": 10_000},
    ),
}


def recipe_ids() -> list[str]:
    return [f"{NAMESPACE}/{env}/{kind}-v0" for env in RECIPE_ENVS for kind in KINDS]


def parse_recipe_id(dataset_id: str) -> tuple[str, str]:
    parts = dataset_id.split("/")
    if len(parts) != 3 or parts[0] != NAMESPACE or parts[1] not in RECIPE_ENVS:
        raise ValueError(f"{dataset_id!r} is not a recipe id; recipe ids are {', '.join(recipe_ids())}")
    kind, _, version = parts[2].rpartition("-")
    if kind not in KINDS or version != "v0":
        raise ValueError(f"{dataset_id!r} is not a recipe id; recipe ids are {', '.join(recipe_ids())}")
    return parts[1], kind


def is_recipe_id(dataset_id: str) -> bool:
    try:
        parse_recipe_id(dataset_id)
    except ValueError:
        return False
    return True


def behaviour_dir(env_key: str, seed: int) -> str:
    return os.path.join(datasets_root(), f".{NAMESPACE}-behaviour", f"{env_key}-seed{seed}")


def _log(verbose: int, message: str) -> None:
    if verbose:
        print(f"[sb3-offline] {message}", flush=True)


def train_behaviour(env_key: str, seed: int = 0, verbose: int = 1) -> str:
    """Train (once) and cache the SAC behaviour policies of ``env_key``; returns the cache folder."""
    from stable_baselines3 import SAC
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.monitor import Monitor

    folder = behaviour_dir(env_key, seed)
    if os.path.isfile(os.path.join(folder, "scores.json")):
        return folder
    recipe = RECIPE_ENVS[env_key]
    start = time.time()
    _log(verbose, f"training the {recipe.env_id} behaviour policy: SAC, {recipe.sac_steps} steps, seed {seed}")
    eval_env = Monitor(gym.make(recipe.env_id))  # SB3's evaluate_policy warns at every call on a bare env
    eval_env.reset(seed=40_000 + seed)  # later resets continue this stream: checkpoint scores are reproducible
    eval_env.action_space.seed(40_000 + seed)
    checkpoints: list[tuple[int, float, dict]] = []

    class Checkpoints(BaseCallback):
        def _on_step(self) -> bool:
            if self.num_timesteps % recipe.checkpoint_every == 0:
                score, _ = evaluate_policy(self.model, eval_env, n_eval_episodes=recipe.eval_episodes, deterministic=True)
                checkpoints.append((self.num_timesteps, float(score), copy.deepcopy(self.model.policy.state_dict())))
                _log(verbose, f"  step {self.num_timesteps}: return {score:.1f}")
            return True

    kwargs = copy.deepcopy(recipe.sac_kwargs)
    model = SAC("MlpPolicy", recipe.env_id, seed=seed, device="cpu", **kwargs)
    model.learn(recipe.sac_steps, callback=Checkpoints())

    random_score = mean_return(eval_env, "random", recipe.ref_episodes, seed=20_000 + seed)
    best = max(range(len(checkpoints)), key=lambda i: checkpoints[i][1])
    model.policy.load_state_dict(checkpoints[best][2])
    expert_score = mean_return(eval_env, model, recipe.ref_episodes, deterministic=True, seed=30_000 + seed)
    target = random_score + (expert_score - random_score) / 3.0
    medium = min(range(best + 1), key=lambda i: abs(checkpoints[i][1] - target))
    os.makedirs(folder + ".tmp", exist_ok=True)
    model.save(os.path.join(folder + ".tmp", "expert.zip"))
    model.policy.load_state_dict(checkpoints[medium][2])
    model.save(os.path.join(folder + ".tmp", "medium.zip"))
    medium_step = checkpoints[medium][0]
    rb = model.replay_buffer
    np.savez(
        os.path.join(folder + ".tmp", "replay.npz"),
        observations=rb.observations[:medium_step, 0],
        next_observations=rb.next_observations[:medium_step, 0],
        actions=model.policy.unscale_action(rb.actions[:medium_step, 0]),
        rewards=rb.rewards[:medium_step, 0],
        dones=rb.dones[:medium_step, 0],
        timeouts=rb.timeouts[:medium_step, 0],
    )
    scores = {
        "env_id": recipe.env_id,
        "seed": seed,
        "random_score": random_score,
        "expert_score": expert_score,
        "expert_step": checkpoints[best][0],
        "medium_step": medium_step,
        "medium_eval_score": checkpoints[medium][1],
        "checkpoints": [(step, score) for step, score, _ in checkpoints],
        "train_seconds": time.time() - start,
    }
    with open(os.path.join(folder + ".tmp", "scores.json"), "w") as f:
        json.dump(scores, f, indent=2)
    os.makedirs(os.path.dirname(folder), exist_ok=True)
    os.replace(folder + ".tmp", folder)
    _log(
        verbose,
        f"behaviour ready in {scores['train_seconds']:.0f} s: random {random_score:.1f}, expert {expert_score:.1f}, "
        f"medium at step {medium_step} ({checkpoints[medium][1]:.1f})",
    )
    return folder


def replay_episodes(replay: dict[str, np.ndarray]) -> list[EpisodeBuffer]:
    """Split a SAC replay buffer (in insertion order, one env) into episodes; the last one is cut as truncated."""
    dones = replay["dones"].astype(bool)
    ends = list(np.flatnonzero(dones) + 1)
    if not ends or ends[-1] != len(dones):
        ends.append(len(dones))
    episodes, start = [], 0
    for k, end in enumerate(ends):
        timeouts = replay["timeouts"][start:end].astype(bool)
        terminated = dones[start:end] & ~timeouts
        truncated = ~terminated & (timeouts | (np.arange(start, end) == end - 1))
        truncated[:-1] = timeouts[:-1]
        observations = np.concatenate([replay["observations"][start:end], replay["next_observations"][end - 1 : end]])
        episodes.append(
            EpisodeBuffer(
                id=k,
                observations=observations,
                actions=replay["actions"][start:end],
                rewards=replay["rewards"][start:end].astype(np.float64),
                terminations=terminated,
                truncations=truncated,
            )
        )
        start = end
    return episodes


def _renumber(episodes: list[EpisodeBuffer], first: int) -> list[EpisodeBuffer]:
    return [EpisodeBuffer(**{**ep.__dict__, "id": first + i}) for i, ep in enumerate(episodes)]


def make_dataset(dataset_id: str, seed: int = 0, overwrite: bool = False, verbose: int = 1) -> MinariDataset:
    """Build one of this project's recipe datasets (``sb3-offline/<env>/<kind>-v0``), or return it if on disk.

    :param dataset_id: e.g. ``"sb3-offline/pendulum/medium-v0"``; see :func:`recipe_ids`.
    :param seed: seed of the behaviour SAC run and of the collection; the same seed gives the same dataset.
    :param overwrite: rebuild an existing dataset.
    """
    import minari
    from stable_baselines3 import SAC

    env_key, kind = parse_recipe_id(dataset_id)
    check_not_broken(dataset_id, overwrite)
    if dataset_exists(dataset_id) and not overwrite:
        return minari.load_dataset(dataset_id, download=False)
    recipe = RECIPE_ENVS[env_key]
    folder = train_behaviour(env_key, seed, verbose)
    with open(os.path.join(folder, "scores.json")) as f:
        scores = json.load(f)
    start = time.time()
    env = gym.make(recipe.env_id)
    _log(verbose, f"collecting {dataset_id}")
    if kind == "random":
        episodes = rollout_episodes(env, "random", n_steps=recipe.dataset_steps, seed=seed)
    elif kind in ("medium", "expert"):
        policy = SAC.load(os.path.join(folder, f"{kind}.zip"), device="cpu")
        episodes = rollout_episodes(
            env, policy, n_steps=recipe.dataset_steps, seed=seed + (0 if kind == "medium" else 1_000_000)
        )
    elif kind == "medium-replay":
        with np.load(os.path.join(folder, "replay.npz")) as replay:
            episodes = replay_episodes(dict(replay))
    else:
        medium = make_dataset(f"{NAMESPACE}/{env_key}/medium-v0", seed=seed, verbose=verbose)
        expert = make_dataset(f"{NAMESPACE}/{env_key}/expert-v0", seed=seed, verbose=verbose)
        episodes = []
        for ds in (medium, expert):
            for ep in ds.iterate_episodes():
                episodes.append(
                    EpisodeBuffer(
                        id=len(episodes),
                        observations=ep.observations,
                        actions=ep.actions,
                        rewards=ep.rewards,
                        terminations=ep.terminations,
                        truncations=ep.truncations,
                    )
                )
    ds = write_dataset(
        dataset_id,
        episodes,
        env,
        eval_env=recipe.env_id,
        ref_min_score=scores["random_score"],
        ref_max_score=scores["expert_score"],
        algorithm_name=f"SB3 SAC ({kind}), sb3-offline recipe",
        description=(
            f"D4RL-style {kind} dataset of {recipe.env_id} built by sb3-offline (seed {seed}): behaviour SAC trained "
            f"{recipe.sac_steps} steps; reference scores random {scores['random_score']:.1f}, "
            f"expert {scores['expert_score']:.1f}."
        ),
        overwrite=overwrite,
    )
    env.close()
    _log(verbose, f"{dataset_id}: {ds.total_steps} transitions, {ds.total_episodes} episodes, {time.time() - start:.0f} s")
    return ds
