"""The recipes' catalogue and what the package ships of them: the envs and kinds of ``sb3-offline/<env>/<kind>-v0``
(:data:`RECIPE_ENVS`, :data:`KINDS`), and for a pinned recipe its reference (``pinned/<env>/reference.json``: the
shipped files' hashes and each kind's fingerprint) and its reference scores (``scores.json``), which a fresh clone has
without building the dataset. Below :mod:`.loading` (which normalizes with these scores) and :mod:`.recipes` (which
builds): it imports neither."""

from __future__ import annotations

import difflib
import hashlib
import json
import os
import warnings
from dataclasses import dataclass, field
from typing import Any

import stable_baselines3
from minari import MinariDataset

from sb3_offline.datasets import fingerprint as fingerprints

# This project's own datasets (its recipes) live under this namespace.
NAMESPACE = "sb3-offline"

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
    # multiple of 2**-action_grid_bits (``actors.float64_gridded_sac``), so that every processor computes the same
    # actions and no recorded actions need shipping (``rollouts.npz``; HalfCheetah's would be 8.5 MB). ``None``: the
    # checkpoint acts through ``predict`` and the pinned builds play the recorded actions again.
    action_grid_bits: int | None = None

    @property
    def pinned_files(self) -> tuple[str, ...]:
        """The files a pinned recipe of this env ships beside ``reference.json``."""
        return BEHAVIOUR_FILES if self.action_grid_bits is not None else (*BEHAVIOUR_FILES, ROLLOUTS)

    @property
    def behaviour_class(self):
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
