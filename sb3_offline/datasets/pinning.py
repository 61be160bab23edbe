"""What a maintainer runs to pin a recipe (``python scripts/pin_recipes.py``): train its seed-0 behaviour, copy what
makes its datasets into ``pinned/<env>/`` (the checkpoints as acting needs them, the replay, the recorded
collections) and write its reference (``reference.json``: the files' hashes and each kind's fingerprint, from builds
in a temporary datasets root). Users only build from what this wrote (:mod:`.recipes`)."""

from __future__ import annotations

import json
import os
import shutil
import tempfile
import zipfile
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th

from sb3_offline.datasets import fingerprint as fingerprints
from sb3_offline.datasets import references
from sb3_offline.datasets.collect import _datasets_path, rollout_episodes
from sb3_offline.datasets.recipes import (
    behaviour_dir,
    build_behaviour,
    clear_optimizers,
    compact_replay,
    make_dataset,
)
from sb3_offline.datasets.references import (
    BEHAVIOUR_FILES,
    KINDS,
    NAMESPACE,
    PINNED_DIR,
    POLICY_KINDS,
    RECIPE_ENVS,
    ROLLOUTS,
    _sha256,
    behaviour_scores,
)


def pin_behaviour(env_key: str, out_dir: str = PINNED_DIR, verbose: int = 1, trained: bool = False) -> str:
    """Train the seed-0 behaviour of ``env_key`` (see :func:`build_behaviour`), copy what makes its recipes into
    ``out_dir/<env_key>/`` and write their reference fingerprints (``reference.json``). Maintainers run this once
    per env (``python scripts/pin_recipes.py``); users build from what it wrote. ``trained``: take the seed-0
    behaviour trained already under this datasets root (``build_behaviour(env_key, 0)``, or a
    ``make_dataset(..., train_behaviour=True)``) instead of training one."""
    shipped = references.PINNED_DIR
    target = os.path.join(out_dir, env_key)
    if trained:
        folder = behaviour_dir(env_key, 0)
        if not os.path.isfile(os.path.join(folder, "scores.json")):
            raise FileNotFoundError(f"no trained {env_key} behaviour at {folder}: train it first (build_behaviour)")
        _copy_behaviour(env_key, folder, target)
        return write_reference(env_key, out_dir, verbose)
    with tempfile.TemporaryDirectory() as root, _datasets_path(root):
        references.PINNED_DIR = out_dir
        try:
            _copy_behaviour(env_key, build_behaviour(env_key, 0, verbose), target)
        finally:
            references.PINNED_DIR = shipped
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


def write_reference(env_key: str, out_dir: str = PINNED_DIR, verbose: int = 1) -> str:
    """Build every kind of ``env_key``'s recipes from the files in ``out_dir/<env_key>/`` (in a temporary datasets
    root) and write their reference fingerprints there (``reference.json``). After a change of how a recipe is
    built from those files, this alone renews the reference (``python scripts/pin_recipes.py --references-only``);
    where the medium and expert kinds play ``rollouts.npz`` again, a change of how a checkpoint collects needs
    :func:`record_rollouts` first (``--record-rollouts``); an env with ``action_grid_bits`` computes them here."""
    shipped = references.PINNED_DIR
    target = os.path.join(out_dir, env_key)
    with tempfile.TemporaryDirectory() as root, _datasets_path(root):
        references.PINNED_DIR = out_dir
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
            references.PINNED_DIR = shipped
    return target


def acting_only(path: str, cls) -> None:
    """Rewrite the SB3 checkpoint ``path`` (SAC, TD3 or DQN) as what acting needs: the policy's own network as it
    is; the critics and target networks, which only training reads, zeroed; no optimizer moments; the zip
    compressed (SB3 stores its members uncompressed, and zeros then take no room). ``cls.load`` reads it as before,
    and ``predict`` gives the same actions."""
    model = cls.load(path, device="cpu")
    with th.no_grad():
        for name in ("critic", "critic_target", "actor_target", "q_net_target"):
            module = getattr(model.policy, name, None)
            if module is not None:
                for param in module.parameters():
                    param.zero_()
    clear_optimizers(model)
    with tempfile.TemporaryDirectory() as tmp:
        plain = os.path.join(tmp, "model.zip")
        model.save(plain)
        with zipfile.ZipFile(plain) as source, zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as out:
            for item in source.infolist():
                out.writestr(item.filename, source.read(item.filename))
