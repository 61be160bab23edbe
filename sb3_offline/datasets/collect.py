"""Minari datasets out: roll a policy (an SB3 model, a random policy or a callable) and write the episodes."""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import tempfile
import time
import warnings
from collections.abc import Iterator, Sequence
from typing import Any

import gymnasium as gym
import minari
import numpy as np
import torch as th
from minari import MinariDataset
from minari.data_collector import EpisodeBuffer
from minari.dataset.minari_dataset import parse_dataset_id
from minari.namespace import list_local_namespaces

from sb3_offline.datasets.actors import PolicyLike, make_actor
from sb3_offline.datasets.checks import DatasetError, check_spaces
from sb3_offline.datasets.fingerprint import FINGERPRINT_KEY, fingerprint
from sb3_offline.datasets.loading import check_episodes
from sb3_offline.datasets.on_disk import check_not_broken, dataset_folder, dataset_state, datasets_root
from sb3_offline.files import InUseError, exclusive_use, fsync_path, temp_tag


def rollout_episodes(
    env: gym.Env,
    policy: PolicyLike = "random",
    n_steps: int | None = None,
    n_episodes: int | None = None,
    deterministic: bool = False,
    seed: int | None = 0,
    first_episode_id: int = 0,
    record_infos: bool = False,
) -> list[EpisodeBuffer]:
    """Run ``policy`` in ``env`` for ``n_steps`` transitions or ``n_episodes`` episodes, as Minari episode buffers.

    Dict observations are kept as Minari stores them: a dict of arrays (one row per observation) per episode.
    With ``record_infos=True`` each episode's ``infos`` hold the reset's info then every step's, stacked per key
    (one row per observation), as Minari's ``DataCollector(record_infos=True)`` records them; every info of an
    episode must have the keys, types and shapes of the reset's.

    The last episode is cut at ``n_steps`` and marked truncated. Episodes are seeded ``seed, seed + 1, ...``
    (the env's reset and torch's RNG, from which a stochastic SB3 policy samples) so a collection is reproducible
    and its first episodes do not depend on its size; the env's action space is seeded with ``seed`` for the random
    policy. Torch runs on one thread meanwhile, so that the policy's arithmetic does not depend on the core count.
    """
    if (n_steps is None) == (n_episodes is None):
        raise ValueError("Give exactly one of n_steps or n_episodes.")
    if (n_steps is not None and n_steps <= 0) or (n_episodes is not None and n_episodes <= 0):
        raise ValueError("n_steps / n_episodes must be positive.")
    with _machine_independent_torch():
        return _rollout(env, policy, n_steps, n_episodes, deterministic, seed, first_episode_id, record_infos)


@contextlib.contextmanager
def _machine_independent_torch():
    """One torch thread (a reduction split over threads rounds differently) and a private RNG stream."""
    threads = th.get_num_threads()
    with th.random.fork_rng(devices=[]):
        th.set_num_threads(1)
        try:
            yield
        finally:
            th.set_num_threads(threads)


def _stack(rows: list, what: str) -> Any:
    """A list of per-step values (arrays, scalars, or dicts of them) as one array per leaf (a dict of them); strings
    stay a list of str."""
    first = rows[0]
    if isinstance(first, dict):
        for row in rows[1:]:
            if not isinstance(row, dict) or row.keys() != first.keys():
                keys = sorted(row) if isinstance(row, dict) else type(row).__name__
                raise DatasetError(
                    f"{what}: the entries change within an episode ({sorted(first)} at its start, then {keys}); Minari "
                    "stores one array per entry, so every step must give the same ones."
                )
        return {key: _stack([row[key] for row in rows], f"{what}[{key!r}]") for key in first}
    if isinstance(first, str):  # a Text entry (MiniGrid's mission): Minari writes a list of str as utf-8 strings
        return [str(row) for row in rows]
    try:
        stacked = np.asarray(rows)
    except ValueError as e:
        raise DatasetError(f"{what}: the values cannot be stacked into one array ({e}).") from e
    if stacked.dtype == object:
        raise DatasetError(f"{what}: values of type {type(first).__name__} cannot be stored by Minari (not numeric).")
    return stacked


def _rollout(env, policy, n_steps, n_episodes, deterministic, seed, first_episode_id, record_infos) -> list[EpisodeBuffer]:
    act = make_actor(policy, env, deterministic)
    if seed is not None:
        env.action_space.seed(seed)
    episodes: list[EpisodeBuffer] = []
    total = 0
    while (n_steps is not None and total < n_steps) or (n_episodes is not None and len(episodes) < n_episodes):
        ep_seed = None if seed is None else seed + len(episodes)
        if ep_seed is not None:
            th.manual_seed(ep_seed)  # a stochastic SB3 policy samples its actions from torch's RNG
            np.random.seed(ep_seed)  # ... and DQN's epsilon-greedy draws from NumPy's global one
        obs, info = env.reset(seed=ep_seed)
        observations, actions, rewards, terms, truncs, infos = [obs], [], [], [], [], [info]
        while True:
            action = np.asarray(act(obs), dtype=env.action_space.dtype).reshape(env.action_space.shape)
            obs, reward, terminated, truncated, info = env.step(action)
            if record_infos:  # without the legacy key RL Zoo's gym patch adds at the step limit (`truncations` holds it)
                infos.append({k: v for k, v in info.items() if k != "TimeLimit.truncated"})
            total += 1
            cut = n_steps is not None and total >= n_steps
            observations.append(obs)
            actions.append(action)
            rewards.append(float(reward))
            terms.append(bool(terminated))
            truncs.append(bool(truncated or (cut and not terminated)))
            if terminated or truncated or cut:
                break
        episodes.append(
            EpisodeBuffer(
                id=first_episode_id + len(episodes),
                seed=ep_seed,
                observations=_stack(observations, "observations")
                if isinstance(observations[0], dict)
                else np.asarray(observations),
                actions=np.asarray(actions),
                rewards=np.asarray(rewards, dtype=np.float64),
                terminations=np.asarray(terms),
                truncations=np.asarray(truncs),
                infos=_stack(infos, "infos") if record_infos else None,
            )
        )
    return episodes


def mean_return(env: gym.Env, policy: PolicyLike, n_episodes: int, deterministic: bool = True, seed: int = 10_000) -> float:
    """Mean undiscounted return of ``policy`` over ``n_episodes`` (seeded apart from the collection seeds)."""
    eps = rollout_episodes(env, policy, n_episodes=n_episodes, deterministic=deterministic, seed=seed)
    return float(np.mean([ep.rewards.sum() for ep in eps]))


@contextlib.contextmanager
def _datasets_path(path: str):
    old = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = path
    try:
        yield
    finally:
        if old is None:
            del os.environ["MINARI_DATASETS_PATH"]
        else:
            os.environ["MINARI_DATASETS_PATH"] = old


def check_dataset_id(dataset_id: str) -> None:
    """A Minari id (``namespace/name-vN``) whose folder lies inside the datasets root, which can be written to."""
    try:
        parse_dataset_id(dataset_id)
        valid = True
    except (TypeError, ValueError):
        valid = False
    root = os.path.realpath(datasets_root())
    target = os.path.realpath(os.path.join(root, dataset_id)) if isinstance(dataset_id, str) else ""
    if not valid or os.path.isabs(dataset_id) or ".." in dataset_id.split("/") or not target.startswith(root + os.sep):
        raise DatasetError(
            f"Invalid dataset id {dataset_id!r}: an id is `namespace/name-vN` (e.g. 'mine/pendulum/random-v0'), "
            "letters, digits, '-' and '_', and stays inside the datasets root."
        )
    try:
        os.makedirs(root, exist_ok=True)
        with tempfile.TemporaryFile(dir=root):
            pass
    except OSError as e:
        raise DatasetError(
            f"Cannot write dataset {dataset_id!r}: the datasets root {root} is not writable ({e}). "
            "Set MINARI_DATASETS_PATH to a folder you can write to."
        ) from e


def check_reference_scores(ref_min_score: float | None, ref_max_score: float | None) -> None:
    """Both or only ``ref_max_score`` (Minari then measures the random score), and never equal."""
    if ref_min_score is not None and ref_max_score is None:
        raise ValueError(
            f"ref_min_score={ref_min_score} was given without ref_max_score: Minari stores reference scores only as "
            "a pair. Give ref_max_score too (ref_min_score alone defaults to a random policy's mean when omitted)."
        )
    if ref_min_score is not None and ref_max_score is not None and float(ref_min_score) == float(ref_max_score):
        raise ValueError(
            f"ref_min_score and ref_max_score are both {ref_max_score}: normalized scores would divide by zero. "
            "Give the random policy's return as ref_min_score and an expert's as ref_max_score."
        )


def check_can_write(dataset_id: str, overwrite: bool) -> None:
    """A valid id, a writable root, and no dataset (or broken folder) in the way unless ``overwrite``."""
    check_dataset_id(dataset_id)
    state = dataset_state(dataset_id)  # also moves back a dataset a killed writer left aside
    check_not_broken(dataset_id, overwrite, state)
    if state == "ok" and not overwrite:
        raise FileExistsError(
            f"Dataset {dataset_id!r} already exists under {datasets_root()}; pass overwrite=True to replace it."
        )


# How often a writer that waits for another one of the same dataset id looks again, in seconds
WAIT_POLL = 0.5


@contextlib.contextmanager
def writing(dataset_id: str, wait: bool = False, verbose: int = 0) -> Iterator[None]:
    """Hold ``dataset_id`` for writing: a second process writing the same id (another ``collect``, a recipe build) is
    refused with :class:`~sb3_offline.files.InUseError` naming the first (``wait=False``: two collections of one id
    are two different datasets, and one would silently replace the other), or waits for it (``wait=True``: a recipe,
    whose builds are the same bytes; the caller then finds it on disk). The lock is a file under the datasets root's
    hidden ``.locks`` folder, which Minari does not list; one left by a killed writer is taken over."""
    check_dataset_id(dataset_id)
    folder = os.path.join(datasets_root(), ".locks")
    os.makedirs(folder, exist_ok=True)
    path = os.path.join(folder, dataset_id.replace("/", "__") + ".lock")
    told = refused = False
    while True:
        try:
            # (waiting after a first refusal: filelock may see an unreadable lock file unchanged for 2 s, and take it
            # over)
            with exclusive_use(path, f"Dataset {dataset_id!r}", timeout=3.0 if refused else 0):
                yield
            return
        except InUseError as e:
            if not wait:
                raise InUseError(f"{e} This writer is refused: nothing was written.") from None
            refused = True
            if verbose and not told:
                print(f"[sb3-offline] waiting for another process that writes {dataset_id} ({path})", flush=True)
                told = True
            time.sleep(WAIT_POLL)


def write_dataset(
    dataset_id: str,
    episodes: Sequence[EpisodeBuffer],
    env: gym.Env | str,
    eval_env: gym.Env | str | None = None,
    ref_min_score: float | None = None,
    ref_max_score: float | None = None,
    algorithm_name: str | None = None,
    description: str | None = None,
    overwrite: bool = False,
    extra_metadata: dict[str, Any] | None = None,
) -> MinariDataset:
    """Write episodes as a local Minari dataset, atomically: built in a temporary folder, then moved in.

    The dataset's metadata gets its fingerprint (``sb3_offline_fingerprint``: episode lengths and returns, shapes,
    a sha256; see :mod:`sb3_offline.datasets.fingerprint`) and ``extra_metadata``.

    Refuses to replace an existing ``dataset_id`` (or a folder of it that holds files but does not load) unless
    ``overwrite=True``. A replaced dataset is moved into the writer's temporary folder (``.tmp-PID-...`` under the
    datasets root, with a note of its id) before the new one is moved in; if the writer dies between the two
    moves, the next read or write of the datasets root moves it back.
    """
    if not episodes:
        raise DatasetError(f"No episodes to write for {dataset_id!r}.")
    check_reference_scores(ref_min_score, ref_max_score)
    with writing(dataset_id):
        return _write_dataset(dataset_id, episodes, env, eval_env, ref_min_score, ref_max_score, algorithm_name,
                              description, overwrite, extra_metadata)  # fmt: skip


def _write_dataset(dataset_id, episodes, env, eval_env, ref_min_score, ref_max_score, algorithm_name, description,
                   overwrite, extra_metadata) -> MinariDataset:  # fmt: skip
    check_can_write(dataset_id, overwrite)
    root = datasets_root()
    tmp_root = os.path.join(root, temp_tag())
    # Minari stores ref_min_score only together with ref_max_score.
    refs = {} if ref_max_score is None else {"ref_min_score": ref_min_score, "ref_max_score": ref_max_score}
    env_spec = env.spec if isinstance(env, gym.Env) else env
    eval_spec = eval_env.spec if isinstance(eval_env, gym.Env) else eval_env
    try:
        with _datasets_path(tmp_root), warnings.catch_warnings():
            # Minari nags about author/email/permalink metadata on every write.
            warnings.filterwarnings("ignore", message=r"`(code_permalink|author|author_email)` is set to None")
            minari.create_dataset_from_buffers(
                dataset_id,
                buffer=list(episodes),
                env=env_spec,
                eval_env=eval_spec if eval_spec is not None else env_spec,
                algorithm_name=algorithm_name,
                description=description or f"{dataset_id}: collected with sb3-offline",
                author="sb3-offline",
                data_format="hdf5",
                **refs,
            )
        new = os.path.join(tmp_root, dataset_id)
        written = MinariDataset(os.path.join(new, "data"))
        written.storage.update_metadata({FINGERPRINT_KEY: fingerprint(episodes), **(extra_metadata or {})})
        for folder, _, files in os.walk(new):
            for name in files:
                fsync_path(os.path.join(folder, name))
        with open(os.path.join(tmp_root, "target.json"), "w") as f:
            json.dump({"dataset_id": dataset_id}, f)
        fsync_path(os.path.join(tmp_root, "target.json"))
        fsync_path(tmp_root)
        target = dataset_folder(dataset_id)
        os.makedirs(os.path.dirname(target), exist_ok=True)
        replaced = os.path.join(tmp_root, "replaced")
        if os.path.exists(target):
            os.replace(target, replaced)
        try:
            os.replace(new, target)
        except BaseException:
            if os.path.isdir(replaced) and not os.path.exists(target):
                os.replace(replaced, target)  # an error (not a kill) between the two moves: put the old one back
            raise
        fsync_path(os.path.dirname(target))
        namespace = minari.dataset.minari_dataset.parse_dataset_id(dataset_id)[0]
        if namespace is not None and namespace not in list_local_namespaces():
            for_ns = os.path.join(tmp_root, namespace, "namespace_metadata.json")
            if os.path.exists(for_ns):
                shutil.copy(for_ns, os.path.join(root, namespace, "namespace_metadata.json"))
    finally:
        shutil.rmtree(tmp_root, ignore_errors=True)
    return minari.load_dataset(dataset_id, download=False)


def policy_name(policy: PolicyLike) -> str:
    """The ``algorithm_name`` recorded for a policy: ``"random"``, an SB3 model's class, or the callable's name."""
    if policy is None or (isinstance(policy, str) and policy == "random"):
        return "random"
    if hasattr(policy, "predict"):
        return type(policy).__name__
    return getattr(policy, "__qualname__", None) or type(policy).__name__


def collect_dataset(
    dataset_id: str,
    env: gym.Env | str,
    policy: PolicyLike = "random",
    n_steps: int | None = None,
    n_episodes: int | None = None,
    deterministic: bool = False,
    seed: int = 0,
    eval_env: gym.Env | str | None = None,
    ref_min_score: float | None = None,
    ref_max_score: float | None = None,
    ref_episodes: int = 10,
    algorithm_name: str | None = None,
    description: str | None = None,
    overwrite: bool = False,
    record_infos: bool = False,
) -> MinariDataset:
    """Collect a local Minari dataset by running ``policy`` in ``env``.

    The episodes go to Minari through its buffer API (``create_dataset_from_buffers``), not a per-step
    wrapper, so collection runs at the speed of the env and the policy. Episodes the loader would refuse (NaN or
    inf values, actions outside the action space: see :func:`~sb3_offline.datasets.checks.check_transitions`) are
    refused before anything is written.

    :param dataset_id: ``namespace/env/name-vN``; must not exist unless ``overwrite=True``.
    :param env: a gymnasium env or env id. Its observations may be a ``Dict`` of Box entries (goal-conditioned envs:
        ``observation`` / ``achieved_goal`` / ``desired_goal``): they are stored as Minari stores dict observations
        (one group per key) and flattened when loaded (see :mod:`sb3_offline.datasets.wrappers`).
    :param policy: ``"random"``, an SB3 model (its ``predict``), or a callable ``obs -> action``.
    :param n_steps: number of transitions (the last episode is cut and marked truncated), or
    :param n_episodes: number of whole episodes.
    :param deterministic: passed to an SB3 model's ``predict``.
    :param seed: episode ``k`` is reset with ``seed + k``; the random policy is seeded with ``seed``.
    :param eval_env: stored as the evaluation env spec (default: ``env``'s).
    :param ref_min_score: D4RL's random reference return; default: a random policy's mean over ``ref_episodes``
        (computed only when ``ref_max_score`` is given).
    :param ref_max_score: D4RL's expert reference return; without it no reference scores are stored.
    :param overwrite: replace an existing dataset of the same id.
    :param record_infos: store the step infos too (Minari's ``record_infos`` option: each episode's ``infos`` hold
        the reset's info then every step's, one row per observation). Every info of an episode must have the same
        keys, types and shapes as the reset's (MuJoCo v5 envs do not: their reset and step infos differ).
    """
    check_reference_scores(ref_min_score, ref_max_score)
    with writing(dataset_id):  # held from before the rollout: a second collection of the id is refused at once
        check_can_write(dataset_id, overwrite)
        return _collect(dataset_id, env, policy, n_steps, n_episodes, deterministic, seed, eval_env, ref_min_score,
                        ref_max_score, ref_episodes, algorithm_name, description, overwrite, record_infos)  # fmt: skip


def _collect(dataset_id, env, policy, n_steps, n_episodes, deterministic, seed, eval_env, ref_min_score, ref_max_score,
             ref_episodes, algorithm_name, description, overwrite, record_infos) -> MinariDataset:  # fmt: skip
    own_env = isinstance(env, str)
    env = gym.make(env) if own_env else env
    try:
        where = f"Env {env.spec.id if env.spec else env}"
        check_spaces(env.observation_space, env.action_space, where, discrete=True)
        episodes = rollout_episodes(
            env,
            policy,
            n_steps=n_steps,
            n_episodes=n_episodes,
            deterministic=deterministic,
            seed=seed,
            record_infos=record_infos,
        )
        # The loader's checks (finite values, actions within bounds), before anything is written.
        check_episodes(episodes, env.observation_space, env.action_space, f"{where}, collecting {dataset_id!r}")
        if ref_max_score is not None and ref_min_score is None:
            ref_min_score = mean_return(env, "random", ref_episodes)
        if ref_max_score is not None and float(ref_max_score) < float(ref_min_score):
            warnings.warn(
                f"{dataset_id}: the expert reference ref_max_score={ref_max_score:.1f} is below the random one "
                f"ref_min_score={ref_min_score:.1f}, so normalized scores run backwards (a return worse than random "
                "scores above 100). Give an expert's return as ref_max_score (a behaviour trained longer), or none."
            )
        return write_dataset(
            dataset_id,
            episodes,
            env,
            eval_env=eval_env,
            ref_min_score=ref_min_score,
            ref_max_score=ref_max_score,
            algorithm_name=algorithm_name or policy_name(policy),
            description=description,
            overwrite=overwrite,
        )
    finally:
        if own_env:
            env.close()
