"""D4RL-style dataset recipes whose behaviour policies are trained with SB3's SAC (DQN for the Discrete-action
``cartpole``, ``acrobot``, ``lunarlander``), built on first use.

For an env, one SAC (or DQN) run (seeded) is evaluated every ``checkpoint_every`` steps. Its best checkpoint is the
*expert*; the checkpoint whose score is closest to one third of the way from the random to the expert score is
the *medium* policy (D4RL: "about 1/3 the performance of the expert"). Then, as D4RL defines them:

- ``random``: a uniform random policy; ``medium`` / ``expert``: the stochastic medium / expert policy;
- ``medium-replay``: every transition of the SAC run up to the medium checkpoint;
- ``medium-expert``: the medium and expert datasets together.

Reference scores (for :func:`normalized_score`) are the random policy's and the expert's mean returns.

**Pinned recipes.** For every env here (``pendulum``, ``mountaincar-continuous``, ``cartpole``, ``acrobot``,
``lunarlander``, ``halfcheetah``) the package ships what makes the data (under ``sb3_offline/datasets/pinned/<env>/``):
the medium and expert SAC (DQN) checkpoints (SB3 zips), the transitions of the behaviour run that ``medium-replay``
holds (for ``halfcheetah`` its actions only, played again in the env: :func:`replay_transitions`), the actions of the
medium and expert collections as the pinning machine's checkpoints chose them (``rollouts.npz``; not for
``halfcheetah``, below), the reference scores and the reference fingerprint of every kind (see
:mod:`sb3_offline.datasets.fingerprint`). Building one of these recipes with the default seed 0 plays those actions
again in the seeded env, so every machine whose env computes the same writes the same bytes: the checkpoints' own
float32 arithmetic rounds differently on another processor, and a rounding in an action can change an episode
(MountainCar's medium collection, rolled out from the checkpoint on another machine, gave other bytes: over the same
108 episodes a mean return of 1.10 against the reference's 0.13). HalfCheetah's 2 x 200k actions would take 8.5 MB, so
its collections act instead with the checkpoint's action computed in float64 and rounded to a grid of 2**-16
(``EnvRecipe.action_grid_bits``, :func:`~sb3_offline.datasets.actors.float64_gridded_sac`), which processors agree
on. The build is checked against the reference, and a warning names both when they differ.
``make_dataset(..., train_behaviour=True)`` (or another seed) trains the behaviour locally instead. A dataset's
metadata says which (``sb3_offline_behaviour``: ``"pinned"`` or ``"trained locally"``). A trained behaviour is
cached beside the datasets, so building a second recipe of the same env costs only its collection.
"""

from __future__ import annotations

import copy
import hashlib
import json
import os
import time
import warnings

import gymnasium as gym
import minari
import numpy as np
from gymnasium import spaces
from minari import MinariDataset
from minari.data_collector import EpisodeBuffer
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.monitor import Monitor

from sb3_offline.datasets import fingerprint as fingerprints
from sb3_offline.datasets.actors import float64_gridded_sac
from sb3_offline.datasets.checks import DatasetError
from sb3_offline.datasets.collect import mean_return, rollout_episodes, write_dataset, writing
from sb3_offline.datasets.on_disk import check_not_broken, dataset_exists, datasets_root
from sb3_offline.datasets.references import (
    NAMESPACE,
    POLICY_KINDS,
    RECIPE_ENVS,
    ROLLOUTS,
    EnvRecipe,
    behaviour_scores,
    check_pinned_files,
    check_stored,
    parse_recipe_id,
    pinned_folder,
    reference_fingerprints,
)


def behaviour_dir(env_key: str, seed: int) -> str:
    return os.path.join(datasets_root(), f".{NAMESPACE}-behaviour", f"{env_key}-seed{seed}")


def _log(verbose: int, message: str) -> None:
    if verbose:
        print(f"[sb3-offline] {message}", flush=True)


def played_back(actions: np.ndarray):
    """An actor that gives ``actions`` one after the other, whatever it observes (a collection played again)."""
    rows = iter(actions)

    def act(obs):
        try:
            return next(rows)
        except StopIteration:
            raise ValueError(f"the recorded collection has only {len(actions)} actions") from None

    return act


def _collection_policy(folder: str, recipe: EnvRecipe, kind: str, pinned: bool, steps: int):
    """What collects ``steps`` of the ``kind`` (medium or expert) data: the checkpoint's float64 gridded action
    (an env with ``action_grid_bits``, pinned or not), the pinned collection's actions played again, or the behaviour
    checkpoint itself (a behaviour trained here)."""
    if recipe.action_grid_bits is not None or not pinned:
        model = recipe.behaviour_class.load(os.path.join(folder, f"{kind}.zip"), device="cpu")
        return model if recipe.action_grid_bits is None else float64_gridded_sac(model, recipe.action_grid_bits)
    with np.load(os.path.join(folder, ROLLOUTS)) as saved:
        actions = saved[kind]
    if steps > len(actions):
        raise ValueError(
            f"the pinned {kind} collection of {recipe.env_id} has {len(actions)} steps, fewer than the {steps} asked "
            "for: a pinned build is at most the recipe's size (train_behaviour=True collects more)"
        )
    return played_back(actions)


def clear_optimizers(model) -> None:
    """Drop the Adam moments of every optimizer of an SB3 model: the checkpoints only act (they would triple the file)."""
    optimizers = [getattr(m, "optimizer", None) for m in model.policy.modules()]
    for optimizer in [*optimizers, getattr(model, "ent_coef_optimizer", None)]:
        if optimizer is not None:
            optimizer.state.clear()


def build_behaviour(env_key: str, seed: int = 0, verbose: int = 1) -> str:
    """Train (once) and cache the behaviour policies of ``env_key`` (SB3's SAC, or DQN for Discrete actions);
    returns the cache folder."""
    folder = behaviour_dir(env_key, seed)
    if os.path.isfile(os.path.join(folder, "scores.json")):
        return folder
    recipe = RECIPE_ENVS[env_key]
    start = time.time()
    _log(verbose, f"training the {recipe.env_id} behaviour policy: {recipe.algo.upper()}, {recipe.sac_steps} steps, "
         f"seed {seed}")  # fmt: skip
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
    model = recipe.behaviour_class("MlpPolicy", recipe.env_id, seed=seed, device="cpu", **kwargs)
    model.learn(recipe.sac_steps, callback=Checkpoints())

    random_score = mean_return(eval_env, "random", recipe.ref_episodes, seed=20_000 + seed)
    best = max(range(len(checkpoints)), key=lambda i: checkpoints[i][1])
    model.policy.load_state_dict(checkpoints[best][2])
    expert_score = mean_return(eval_env, model, recipe.ref_episodes, deterministic=True, seed=30_000 + seed)
    target = random_score + (expert_score - random_score) / 3.0
    medium = min(range(best + 1), key=lambda i: abs(checkpoints[i][1] - target))
    os.makedirs(folder + ".tmp", exist_ok=True)
    medium_step = checkpoints[medium][0]
    rb = model.replay_buffer
    clear_optimizers(model)
    replay_actions = rb.actions[:medium_step, 0]
    if isinstance(model.action_space, spaces.Discrete):  # the index, as the env takes it
        replay_actions = replay_actions.reshape(-1).astype(np.int64)
    else:
        replay_actions = model.policy.unscale_action(replay_actions)
    model.policy.load_state_dict(checkpoints[best][2])
    model.save(os.path.join(folder + ".tmp", "expert.zip"))
    model.policy.load_state_dict(checkpoints[medium][2])
    model.save(os.path.join(folder + ".tmp", "medium.zip"))
    replay = {
        "observations": rb.observations[:medium_step, 0],
        "next_observations": rb.next_observations[:medium_step, 0],
        "actions": replay_actions,
        "rewards": rb.rewards[:medium_step, 0],
        "dones": rb.dones[:medium_step, 0],
        "timeouts": rb.timeouts[:medium_step, 0],
    }
    if recipe.replay_actions_only:
        replay = compact_replay(replay, recipe.env_id, seed)  # (SB3 seeds the env's first reset with the run's seed)
    np.savez_compressed(os.path.join(folder + ".tmp", "replay.npz"), **replay)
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


def replay_transitions(env_id: str, actions: np.ndarray, seed: int) -> dict[str, np.ndarray]:
    """The transitions of a behaviour run played again from its actions, as SB3's replay buffer held them: the env
    made as SB3 makes it from an id, reset with ``seed`` first and without one after each episode's end (as a
    ``DummyVecEnv`` resets), observations in the observation space's dtype, rewards, dones and timeouts as float32."""
    env = gym.make(env_id)
    obs, _ = env.reset(seed=seed)
    rows: dict[str, list] = {"observations": [], "next_observations": [], "rewards": [], "dones": [], "timeouts": []}
    for action in actions:
        next_obs, reward, terminated, truncated, _ = env.step(action)
        for key, value in (("observations", obs), ("next_observations", next_obs), ("rewards", reward),
                           ("dones", terminated or truncated), ("timeouts", truncated and not terminated)):  # fmt: skip
            rows[key].append(value)
        obs = env.reset()[0] if terminated or truncated else next_obs
    env.close()
    dtype = env.observation_space.dtype
    out = {key: np.asarray(rows[key], dtype=dtype if "observations" in key else np.float32) for key in rows}
    out["actions"] = np.asarray(actions)
    return out


def compact_replay(replay: dict[str, np.ndarray], env_id: str, seed: int) -> dict[str, np.ndarray]:
    """``replay`` (a behaviour run's transitions) as its actions and first reset seed only, once playing them again
    here gives back every array bit for bit (a ValueError otherwise: the env is not deterministic here)."""
    again = replay_transitions(env_id, replay["actions"], seed)
    for key, value in replay.items():
        value = np.asarray(value)
        if again[key].dtype != value.dtype or again[key].shape != value.shape or not np.array_equal(again[key], value):
            raise ValueError(f"{env_id}: playing the behaviour run's actions again does not give back its {key}")
    return {"actions": replay["actions"], "first_reset_seed": np.array(seed, dtype=np.int64),
            "sha256": np.array(_replay_sha256(again))}  # fmt: skip


def _replay_sha256(replay: dict[str, np.ndarray]) -> str:
    digest = hashlib.sha256()
    for key in sorted(replay):
        digest.update(key.encode())
        digest.update(np.ascontiguousarray(replay[key]).tobytes())
    return digest.hexdigest()


def load_replay(folder: str, recipe: EnvRecipe) -> dict[str, np.ndarray]:
    """The behaviour run's transitions that ``medium-replay`` holds: stored whole, or played again from their
    actions (:func:`compact_replay`)."""
    with np.load(os.path.join(folder, "replay.npz")) as saved:
        replay = dict(saved)
    if "observations" in replay:
        return replay
    again = replay_transitions(recipe.env_id, replay["actions"], int(replay["first_reset_seed"]))
    if "sha256" in replay and _replay_sha256(again) != str(replay["sha256"]):
        raise DatasetError(
            f"{recipe.env_id}: playing the pinned behaviour run's actions again ({os.path.join(folder, 'replay.npz')}) "
            "gave other transitions than on the machine that pinned them: this machine's env computes otherwise "
            "(another MuJoCo or gymnasium version?), so its medium-replay would not be the published data."
        )
    return again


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


def behaviour_folder(env_key: str, seed: int = 0, train_behaviour: bool = False, verbose: int = 1) -> tuple[str, bool]:
    """Where the behaviour of ``env_key`` comes from: the pinned files (seed 0, unless ``train_behaviour``) or a
    local SAC run (trained once, cached). Returns the folder and whether it is pinned."""
    pinned = None if train_behaviour or seed != 0 else pinned_folder(env_key)
    if pinned is not None:
        check_pinned_files(pinned)
        return pinned, True
    return build_behaviour(env_key, seed, verbose), False


def make_dataset(
    dataset_id: str,
    seed: int = 0,
    overwrite: bool = False,
    verbose: int = 1,
    train_behaviour: bool = False,
    n_steps: int | None = None,
) -> MinariDataset:
    """Build one of this project's recipe datasets (``sb3-offline/<env>/<kind>-v0``), or return it if on disk.

    :param dataset_id: e.g. ``"sb3-offline/pendulum/medium-v0"``; see :func:`recipe_ids`.
    :param seed: seed of the collection (and of the behaviour SAC run when it is trained here); the same seed gives
        the same dataset. With seed 0 a pinned recipe uses the shipped behaviour.
    :param overwrite: rebuild an existing dataset.
    :param train_behaviour: train the behaviour SAC here even where the package ships it.
    :param n_steps: collect fewer transitions than the recipe's (``random``, ``medium``, ``expert``; tests): the
        first episodes are those of the full build. A pinned medium or expert build that plays recorded actions takes
        at most the recipe's.
    """
    env_key, kind = parse_recipe_id(dataset_id)
    # Two processes building one recipe (cells of a run, two commands): the second waits and then finds it on disk
    with writing(dataset_id, wait=True, verbose=verbose):
        return _make_dataset(dataset_id, env_key, kind, seed, overwrite, verbose, train_behaviour, n_steps)


def _make_dataset(dataset_id, env_key, kind, seed, overwrite, verbose, train_behaviour, n_steps) -> MinariDataset:
    check_not_broken(dataset_id, overwrite)
    if dataset_exists(dataset_id) and not overwrite:
        ds = minari.load_dataset(dataset_id, download=False)
        check_stored(dataset_id, ds)
        return ds
    recipe = RECIPE_ENVS[env_key]
    folder, pinned = behaviour_folder(env_key, seed, train_behaviour, verbose)
    scores = behaviour_scores(folder)
    start = time.time()
    env = gym.make(recipe.env_id)
    _log(verbose, f"collecting {dataset_id}" + (" from the pinned behaviour" if pinned else ""))
    steps = recipe.dataset_steps if n_steps is None else n_steps
    if kind == "random":
        episodes = rollout_episodes(env, "random", n_steps=steps, seed=seed)
    elif kind in POLICY_KINDS:
        policy = _collection_policy(folder, recipe, kind, pinned, steps)
        episodes = rollout_episodes(env, policy, n_steps=steps, seed=seed + POLICY_KINDS[kind])
    elif kind == "medium-replay":
        episodes = replay_episodes(load_replay(folder, recipe))
    else:
        parts = []
        for part in ("medium", "expert"):
            part_id = f"{NAMESPACE}/{env_key}/{part}-v0"
            ds = make_dataset(part_id, seed, verbose=verbose, train_behaviour=train_behaviour)
            if not check_stored(part_id, ds):  # a part on disk from an older build: build it again first
                _log(verbose, f"building {part_id} again (the one on disk is not the pinned bytes) for {dataset_id}")
                ds = make_dataset(part_id, seed, verbose=verbose, train_behaviour=train_behaviour, overwrite=True)
            parts.append(ds)
        episodes = []
        for ds in parts:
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
    built = fingerprints.fingerprint(episodes)
    reference = reference_fingerprints(folder).get(kind) if pinned else None  # none while pinning
    if reference is not None:
        problems = fingerprints.compare(built, reference)
        if not problems and n_steps is None and built["sha256"] != reference["sha256"]:
            problems = ["every episode agrees within the fingerprint's tolerance, the bytes do not (this machine's env "
                        "computes otherwise: another MuJoCo, gymnasium or NumPy?"
                        + (" Or an action of the float64 grid that lay on a rounding boundary."
                           if recipe.action_grid_bits is not None and kind != "random" else "") + ")"]  # fmt: skip
        if problems:
            warnings.warn(
                f"{dataset_id} as built here (sha256 {built['sha256'][:16]}...) differs from the pinned reference "
                f"(sha256 {reference['sha256'][:16]}...): {'; '.join(problems)}.",
                stacklevel=2,
            )
    ds = write_dataset(
        dataset_id,
        episodes,
        env,
        eval_env=recipe.env_id,
        ref_min_score=scores["random_score"],
        ref_max_score=scores["expert_score"],
        algorithm_name=f"SB3 {recipe.algo.upper()} ({kind}), sb3-offline recipe",
        description=(
            f"D4RL-style {kind} dataset of {recipe.env_id} built by sb3-offline (seed {seed}): behaviour "
            f"{recipe.algo.upper()} trained "
            f"{recipe.sac_steps} steps ({'pinned' if pinned else 'trained locally'}); reference scores random "
            f"{scores['random_score']:.1f}, expert {scores['expert_score']:.1f}."
        ),
        overwrite=overwrite,
        extra_metadata={"sb3_offline_behaviour": "pinned" if pinned else "trained locally"},
    )
    env.close()
    _log(verbose, f"{dataset_id}: {ds.total_steps} transitions, {ds.total_episodes} episodes, {time.time() - start:.0f} s")
    return ds
