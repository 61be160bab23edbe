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
(``EnvRecipe.action_grid_bits``, :func:`~sb3_offline.datasets.collect.float64_gridded_sac`), which processors agree
on. The build is checked against the reference, and a warning names both when they differ.
``make_dataset(..., train_behaviour=True)`` (or another seed) trains the behaviour locally instead. A dataset's
metadata says which (``sb3_offline_behaviour``: ``"pinned"`` or ``"trained locally"``). A trained behaviour is
cached beside the datasets, so building a second recipe of the same env costs only its collection.
"""

from __future__ import annotations

import copy
import difflib
import hashlib
import json
import os
import shutil
import time
import warnings
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np
from minari import MinariDataset
from minari.data_collector import EpisodeBuffer

from sb3_offline.datasets import fingerprint as fingerprints
from sb3_offline.datasets.collect import (
    _datasets_path,
    float64_gridded_sac,
    mean_return,
    rollout_episodes,
    write_dataset,
    writing,
)
from sb3_offline.datasets.loading import NAMESPACE, check_not_broken, dataset_exists, datasets_root

KINDS = ("random", "medium", "expert", "medium-replay", "medium-expert")
PINNED_DIR = os.path.join(os.path.dirname(__file__), "pinned")
BEHAVIOUR_FILES = ("medium.zip", "expert.zip", "replay.npz", "scores.json")  # what a behaviour run leaves
ROLLOUTS = "rollouts.npz"  # the actions of the medium and expert collections, recorded when the recipe was pinned
# The kinds collected by running a behaviour checkpoint, and the offset of each one's collection seed.
POLICY_KINDS = {"medium": 0, "expert": 1_000_000}


@dataclass(frozen=True)
class EnvRecipe:
    """Budgets for one env. The behaviour is trained with SB3's ``algo`` (``"sac"``, or ``"dqn"`` for Discrete
    actions) for ``sac_steps`` env steps with ``sac_kwargs`` (RL Zoo's tuned settings where the defaults fail); the
    names say SAC because it came first."""

    env_id: str
    sac_steps: int
    dataset_steps: int
    checkpoint_every: int
    eval_episodes: int = 5
    ref_episodes: int = 20
    sac_kwargs: dict[str, Any] = field(default_factory=dict)
    algo: str = "sac"
    # ``replay.npz`` keeps only the actions of the behaviour run (and the seed of its first reset); ``medium-replay``
    # plays them again in the env (:func:`replay_transitions`). For envs whose transitions would make the shipped
    # files too large (HalfCheetah: 17 floats of observation twice per step against 6 of action).
    replay_actions_only: bool = False
    # The medium and expert collections act with the SAC checkpoint's action computed in float64 and rounded to a
    # multiple of 2**-action_grid_bits (``collect.float64_gridded_sac``), so that every processor computes the same
    # actions and no recorded actions need shipping (``rollouts.npz``; HalfCheetah's would be 8.5 MB). ``None``: the
    # checkpoint acts through ``predict`` and the pinned builds play the recorded actions again.
    action_grid_bits: int | None = None

    @property
    def pinned_files(self) -> tuple[str, ...]:
        """The files a pinned recipe of this env ships beside ``reference.json``."""
        return BEHAVIOUR_FILES if self.action_grid_bits is not None else (*BEHAVIOUR_FILES, ROLLOUTS)

    @property
    def behaviour_class(self):
        import stable_baselines3

        return getattr(stable_baselines3, self.algo.upper())


# RL Zoo's DQN hyperparameters (hyperparams/dqn.yml) for Acrobot-v1 and LunarLander-v3, which are the same.
_ZOO_DQN_CLASSIC = {
    "learning_rate": 6.3e-4,
    "batch_size": 128,
    "buffer_size": 50_000,
    "learning_starts": 0,
    "gamma": 0.99,
    "target_update_interval": 250,
    "train_freq": 4,
    "gradient_steps": -1,
    "exploration_fraction": 0.12,
    "exploration_final_eps": 0.1,
    "policy_kwargs": {"net_arch": [256, 256]},
}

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
    "cartpole": EnvRecipe(
        "CartPole-v1",
        sac_steps=50_000,
        dataset_steps=50_000,
        checkpoint_every=2_500,
        algo="dqn",
        # RL Zoo's DQN hyperparameters for CartPole-v1.
        sac_kwargs={
            "learning_rate": 2.3e-3,
            "batch_size": 64,
            "buffer_size": 100_000,
            "learning_starts": 1000,
            "gamma": 0.99,
            "target_update_interval": 10,
            "train_freq": 256,
            "gradient_steps": 128,
            "exploration_fraction": 0.16,
            "exploration_final_eps": 0.04,
            "policy_kwargs": {"net_arch": [256, 256]},
        },
    ),
    "acrobot": EnvRecipe(
        "Acrobot-v1",
        sac_steps=100_000,
        dataset_steps=50_000,
        checkpoint_every=5_000,
        algo="dqn",
        sac_kwargs=dict(_ZOO_DQN_CLASSIC),  # RL Zoo's DQN hyperparameters for Acrobot-v1
    ),
    "lunarlander": EnvRecipe(
        "LunarLander-v3",
        sac_steps=100_000,
        dataset_steps=100_000,
        checkpoint_every=5_000,
        algo="dqn",
        sac_kwargs=dict(_ZOO_DQN_CLASSIC),  # RL Zoo's DQN hyperparameters for LunarLander-v3 (the same as Acrobot's)
    ),
    "halfcheetah": EnvRecipe(
        "HalfCheetah-v5",
        sac_steps=100_000,
        dataset_steps=200_000,
        checkpoint_every=10_000,
        sac_kwargs={"learning_starts": 10_000},
        replay_actions_only=True,
        action_grid_bits=16,
    ),
}


def recipe_ids() -> list[str]:
    return [f"{NAMESPACE}/{env}/{kind}-v0" for env in RECIPE_ENVS for kind in KINDS]


def closest(dataset_id: str, candidates: list[str], n: int = 3) -> list[str]:
    """The ``n`` ids of ``candidates`` nearest to ``dataset_id`` (difflib's ratio, at least 0.6), nearest first."""
    return difflib.get_close_matches(dataset_id, candidates, n=n, cutoff=0.6)


def _not_a_recipe(dataset_id: str) -> ValueError:
    near = closest(dataset_id, recipe_ids())
    hint = f"; the closest: {', '.join(near)}" if near else ""
    return ValueError(f"{dataset_id!r} is not a recipe id{hint} (sb3-offline datasets lists the {len(recipe_ids())} "
                      "recipes)")  # fmt: skip


def parse_recipe_id(dataset_id: str) -> tuple[str, str]:
    parts = dataset_id.split("/")
    if len(parts) != 3 or parts[0] != NAMESPACE or parts[1] not in RECIPE_ENVS:
        raise _not_a_recipe(dataset_id)
    kind, _, version = parts[2].rpartition("-")
    if kind not in KINDS or version != "v0":
        raise _not_a_recipe(dataset_id)
    return parts[1], kind


def recipe_size(dataset_id: str) -> tuple[int, int] | None:
    """(transitions, episodes) of a recipe as its pinned reference built it (``None`` when not pinned)."""
    env_key, kind = parse_recipe_id(dataset_id)
    folder = pinned_folder(env_key)
    reference = {} if folder is None else reference_fingerprints(folder).get(kind, {})
    return (int(reference["total_steps"]), int(reference["n_episodes"])) if "total_steps" in reference else None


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


def pinned_folder(env_key: str) -> str | None:
    """The shipped behaviour of ``env_key`` (checkpoints, replay, recorded collections, scores, reference
    fingerprints), if any."""
    folder = os.path.join(PINNED_DIR, env_key)
    return folder if os.path.isfile(os.path.join(folder, "reference.json")) else None


def _sha256(path: str) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _reference(folder: str) -> dict[str, Any]:
    with open(os.path.join(folder, "reference.json")) as f:
        return json.load(f)


def reference_fingerprints(folder: str) -> dict[str, dict[str, Any]]:
    """Each kind's fingerprint (sha256, total steps, episode returns, ...) in the ``reference.json`` of a pinned
    env's ``folder``; empty where there is no reference yet, or none with fingerprints."""
    if not os.path.isfile(os.path.join(folder, "reference.json")):
        return {}
    return _reference(folder).get("fingerprints", {})


def _reference_fingerprint(dataset_id: str) -> dict[str, Any]:
    """The pinned reference's fingerprint of a recipe dataset; empty for other ids, or a recipe not pinned."""
    if not is_recipe_id(dataset_id):
        return {}
    env_key, kind = parse_recipe_id(dataset_id)
    folder = pinned_folder(env_key)
    return {} if folder is None else reference_fingerprints(folder).get(kind, {})


def reference_returns(dataset_id: str) -> list[float] | None:
    """The episode returns of a recipe dataset as its pinned reference records them (the bytes every machine builds:
    a fresh clone has them without building the dataset); ``None`` for other ids, or a recipe not pinned."""
    returns = _reference_fingerprint(dataset_id).get("episode_returns")
    return None if returns is None else [float(r) for r in returns]


def reference_scores(dataset_id: str) -> tuple[float, float] | None:
    """The reference scores (random, expert) that a build of a pinned recipe writes into its dataset: its shipped
    behaviour's ``scores.json``, which a fresh clone has without building the dataset; ``None`` for other ids, or a
    recipe not pinned."""
    folder = pinned_folder(parse_recipe_id(dataset_id)[0]) if is_recipe_id(dataset_id) else None
    if folder is None or not os.path.isfile(os.path.join(folder, "scores.json")):
        return None
    scores = behaviour_scores(folder)
    return float(scores["random_score"]), float(scores["expert_score"])


def behaviour_scores(folder: str) -> dict[str, Any]:
    """A behaviour folder's ``scores.json`` (its seed, the random and expert reference scores a build writes, the
    checkpoints' evaluations)."""
    with open(os.path.join(folder, "scores.json")) as f:
        return json.load(f)


def reference_sha256(dataset_id: str) -> str | None:
    """The sha256 of a recipe dataset's pinned reference (the bytes a build here writes); ``None`` for other ids, or
    a recipe not pinned."""
    return _reference_fingerprint(dataset_id).get("sha256")


_CHECKED: set[tuple[str, str]] = set()


def check_stored(dataset_id: str, ds: MinariDataset) -> bool:
    """Warn (once a process) when a pinned recipe's dataset on disk, built whole from the pinned files, is not the
    bytes a build writes today: an older version of this package built it from the checkpoints, on a processor that
    rounds otherwise, or the reference moved. Returns whether it is the reference's (or not checked: another id, a
    dataset built at reduced size, or from a behaviour trained here)."""
    pinned = _reference_fingerprint(dataset_id)
    reference = pinned.get("sha256")
    metadata = ds.storage.metadata
    built = metadata.get(fingerprints.FINGERPRINT_KEY) or {}
    if reference is None or metadata.get("sb3_offline_behaviour") != "pinned" or built.get("sha256") in (None, reference):
        return True
    if built.get("total_steps") != pinned.get("total_steps"):
        return True  # a reduced build (tests)
    if (dataset_id, built["sha256"]) not in _CHECKED:
        _CHECKED.add((dataset_id, built["sha256"]))
        warnings.warn(
            f"{dataset_id} on disk (sha256 {built['sha256'][:16]}...) is not the bytes a build of it writes today "
            f"(the pinned reference's {reference[:16]}...): an older version of sb3-offline built it, or another "
            f"machine. Rebuild it: sb3-offline collect --recipe --dataset-id {dataset_id} --overwrite",
            stacklevel=3,
        )
    return False


def check_pinned_files(folder: str) -> list[str]:
    """Warn, naming both hashes, for each shipped file that is not the one the reference was made from (``folder``:
    a pinned env's folder, named after its env key)."""
    expected = _reference(folder)["files"]
    recipe = RECIPE_ENVS[os.path.basename(os.path.normpath(folder))]
    played = recipe.action_grid_bits is None  # the medium and expert builds play the recorded actions
    changed = []
    for name in recipe.pinned_files:
        path = os.path.join(folder, name)
        if not os.path.isfile(path) or name not in expected:
            raise FileNotFoundError(
                f"{path} is missing, or the reference in {folder} was not made from it: the pinned recipe cannot be "
                "built (reinstall sb3-offline, or pin it again: python scripts/pin_recipes.py --references-only)"
            )
        actual = _sha256(path)
        if actual != expected[name]:
            changed.append(name)
            warnings.warn(
                f"{os.path.join(folder, name)} is not the pinned file: sha256 {actual[:16]}... vs the reference "
                f"{expected[name][:16]}... "
                + (f"It only records {ROLLOUTS} (python scripts/pin_recipes.py --record-rollouts); the builds play that."
                   if played and name in ("medium.zip", "expert.zip")
                   else "The recipe built from it will not be the published one."),
                stacklevel=3,
            )
    return changed


def pin_behaviour(env_key: str, out_dir: str = PINNED_DIR, verbose: int = 1, trained: bool = False) -> str:
    """Train the seed-0 behaviour of ``env_key`` (see :func:`build_behaviour`), copy what makes its recipes into
    ``out_dir/<env_key>/`` and write their reference fingerprints (``reference.json``). Maintainers run this once
    per env (``python scripts/pin_recipes.py``); users build from what it wrote. ``trained``: take the seed-0
    behaviour trained already under this datasets root (``build_behaviour(env_key, 0)``, or a
    ``make_dataset(..., train_behaviour=True)``) instead of training one."""
    import tempfile

    global PINNED_DIR
    shipped = PINNED_DIR
    target = os.path.join(out_dir, env_key)
    if trained:
        folder = behaviour_dir(env_key, 0)
        if not os.path.isfile(os.path.join(folder, "scores.json")):
            raise FileNotFoundError(f"no trained {env_key} behaviour at {folder}: train it first (build_behaviour)")
        _copy_behaviour(env_key, folder, target)
        return write_reference(env_key, out_dir, verbose)
    with tempfile.TemporaryDirectory() as root, _datasets_path(root):
        PINNED_DIR = out_dir
        try:
            _copy_behaviour(env_key, build_behaviour(env_key, 0, verbose), target)
        finally:
            PINNED_DIR = shipped
    return write_reference(env_key, out_dir, verbose)


def _copy_behaviour(env_key: str, folder: str, target: str) -> None:
    """The files that make ``env_key``'s recipes, from a behaviour folder into ``target`` (a replay kept whole by an
    earlier version, for a ``replay_actions_only`` recipe, as its actions: :func:`compact_replay`; the checkpoints of
    a ``replay_actions_only`` recipe as :func:`acting_only` leaves them)."""
    os.makedirs(target, exist_ok=True)
    for name in BEHAVIOUR_FILES:
        shutil.copy(os.path.join(folder, name), os.path.join(target, name))
    recipe = RECIPE_ENVS[env_key]
    if recipe.replay_actions_only:
        for name in ("medium.zip", "expert.zip"):
            acting_only(os.path.join(target, name), recipe.behaviour_class)
    with np.load(os.path.join(target, "replay.npz")) as saved:
        replay = dict(saved)
    if recipe.replay_actions_only and "observations" in replay:
        seed = int(behaviour_scores(folder)["seed"])
        np.savez_compressed(os.path.join(target, "replay.npz"), **compact_replay(replay, recipe.env_id, seed))
    if recipe.action_grid_bits is None:
        record_rollouts(target, env_key)


def record_rollouts(folder: str, env_key: str) -> str:
    """Roll out the medium and expert checkpoints in ``folder`` as their seed-0 collections do, here, and keep the
    actions they chose (``rollouts.npz``: one array per kind, in collection order), which the pinned builds play
    again. Returns the file's path. Not for an env whose collections act on a float64 grid (``action_grid_bits``):
    every processor computes those actions the same, so none are recorded."""
    recipe = RECIPE_ENVS[env_key]
    if recipe.action_grid_bits is not None:
        raise ValueError(
            f"{env_key}'s medium and expert collections act on a float64 grid (action_grid_bits="
            f"{recipe.action_grid_bits}): their builds compute the actions, so there are none to record"
        )
    env = gym.make(recipe.env_id)
    actions = {}
    for kind, offset in POLICY_KINDS.items():
        policy = recipe.behaviour_class.load(os.path.join(folder, f"{kind}.zip"), device="cpu")
        episodes = rollout_episodes(env, policy, n_steps=recipe.dataset_steps, seed=offset)
        actions[kind] = np.concatenate([ep.actions for ep in episodes])
    env.close()
    path = os.path.join(folder, ROLLOUTS)
    np.savez_compressed(path, **actions)
    return path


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


def write_reference(env_key: str, out_dir: str = PINNED_DIR, verbose: int = 1) -> str:
    """Build every kind of ``env_key``'s recipes from the files in ``out_dir/<env_key>/`` (in a temporary datasets
    root) and write their reference fingerprints there (``reference.json``). After a change of how a recipe is
    built from those files, this alone renews the reference (``python scripts/pin_recipes.py --references-only``);
    where the medium and expert kinds play ``rollouts.npz`` again, a change of how a checkpoint collects needs
    :func:`record_rollouts` first (``--record-rollouts``); an env with ``action_grid_bits`` computes them here."""
    import tempfile

    global PINNED_DIR
    shipped = PINNED_DIR
    target = os.path.join(out_dir, env_key)
    with tempfile.TemporaryDirectory() as root, _datasets_path(root):
        PINNED_DIR = out_dir
        path = os.path.join(target, "reference.json")
        before = open(path, "rb").read() if os.path.isfile(path) else None
        try:
            files = RECIPE_ENVS[env_key].pinned_files
            reference: dict[str, Any] = {"files": {name: _sha256(os.path.join(target, name)) for name in files}}
            with open(path, "w") as f:
                json.dump(reference, f)  # the files' hashes first: the builds below check them
            reference["fingerprints"] = {}
            for kind in KINDS:
                ds = make_dataset(f"{NAMESPACE}/{env_key}/{kind}-v0", verbose=verbose)
                reference["fingerprints"][kind] = ds.storage.metadata[fingerprints.FINGERPRINT_KEY]
            with open(path, "w") as f:
                json.dump(reference, f, indent=1)
        except BaseException:  # a failed build leaves the reference as it was, not one without fingerprints
            if before is None:
                os.remove(path)
            else:
                with open(path, "wb") as f:
                    f.write(before)
            raise
        finally:
            PINNED_DIR = shipped
    return target


def acting_only(path: str, cls) -> None:
    """Rewrite the SB3 checkpoint ``path`` (SAC, TD3 or DQN) as what acting needs: the policy's own network as it
    is; the critics and target networks, which only training reads, zeroed; no optimizer moments; the zip
    compressed (SB3 stores its members uncompressed, and zeros then take no room). ``cls.load`` reads it as before,
    and ``predict`` gives the same actions."""
    import tempfile
    import zipfile

    import torch as th

    model = cls.load(path, device="cpu")
    with th.no_grad():
        for name in ("critic", "critic_target", "actor_target", "q_net_target"):
            module = getattr(model.policy, name, None)
            if module is not None:
                for param in module.parameters():
                    param.zero_()
    _clear_optimizers(model)
    with tempfile.TemporaryDirectory() as tmp:
        plain = os.path.join(tmp, "model.zip")
        model.save(plain)
        with zipfile.ZipFile(plain) as source, zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as out:
            for item in source.infolist():
                out.writestr(item.filename, source.read(item.filename))


def _clear_optimizers(model) -> None:
    """Drop the Adam moments of every optimizer of an SB3 model: the checkpoints only act (they would triple the file)."""
    optimizers = [getattr(m, "optimizer", None) for m in model.policy.modules()]
    for optimizer in [*optimizers, getattr(model, "ent_coef_optimizer", None)]:
        if optimizer is not None:
            optimizer.state.clear()


def build_behaviour(env_key: str, seed: int = 0, verbose: int = 1) -> str:
    """Train (once) and cache the behaviour policies of ``env_key`` (SB3's SAC, or DQN for Discrete actions);
    returns the cache folder."""
    from gymnasium import spaces
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.monitor import Monitor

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
    _clear_optimizers(model)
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
        from sb3_offline.datasets.loading import DatasetError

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
    import minari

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
