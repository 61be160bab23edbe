"""Mid-cell checkpoints: a cell killed part way goes on from its last checkpoint and ends as if it never stopped.

A checkpoint holds everything the rest of the run depends on: the model (networks, optimizers, temperatures, the
replay buffer's generators, the step counts), the replay buffer, the evaluations so far, every random state (Python's,
numpy's, torch's, the model's action space, each env's generators) and the cell's time so far. It is taken only where
that state is whole:

- offline, after a gradient step (there is no env state to keep);
- online, at the start of SB3's ``collect_rollouts`` (after the previous ``train()``) when the last env step ended an
  episode: the env has just been reset, so its state is what that reset made, and :class:`ResumableEnv` can make it
  again from the generators' states the reset started from. A checkpoint that falls due mid-episode waits for the
  episode's end.

On CPU a resumed cell gives the same evaluations as an uninterrupted one, bit for bit (the test
``test_a_cell_killed_mid_run_resumes_to_the_same_evaluations`` checks it under SIGKILL and SIGTERM; LunarLander
offline-to-online was checked the same way by hand). One exception: the uniform protocol on LunarLander, whose
Box2D world keeps state across ``set_state`` that no checkpoint can read (the legs' poses relative to the lander, the
contact solver's warm-start impulses); a resumed run there agrees to float precision at the next evaluation and
then goes its own way, as a run of another seed would. On CUDA the kernels are not deterministic to begin with, so a
resumed run is as close as two uninterrupted ones are.

Layout: ``<checkpoint folder>/step-<N>/`` (``model.zip``, ``replay_buffer.pkl``, ``state.pkl``), each written in a
temporary folder and renamed into place, then ``latest.json`` (atomically) names it and older ones are removed. Seeds
trained side by side (``--batch-seeds``) keep one checkpoint for the group: ``step-<N>/replica-<k>/`` per seed and
one ``replay_buffers.pkl`` (:func:`save_group_checkpoint`), so the group resumes together or not at all.
"""

from __future__ import annotations

import copy
import json
import os
import pickle
import random
import shutil
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3.common.callbacks import BaseCallback, EvalCallback
from stable_baselines3.common.save_util import load_from_pkl, save_to_pkl

from sb3_offline.files import atomic_open, fsync_path, pid_alive, temp_tag, writer_pid

# Plain attributes of env layers that a reset does not make again: UniformTransitions' last observation, TimeLimit's
# step count (kept as they were, after the replayed resets).
_KEPT_ATTRIBUTES = ("_obs", "_elapsed_steps")
_EVALUATION_FIELDS = ("evaluations_results", "evaluations_timesteps", "evaluations_length", "evaluations_successes",
                      "best_mean_reward", "last_mean_reward")  # fmt: skip


def _layers(env: gym.Env) -> list[Any]:
    layers = [env]
    while isinstance(layers[-1], gym.Wrapper):
        layers.append(layers[-1].env)
    return layers


def env_random_state(env: gym.Env) -> list[dict[str, Any]]:
    """Per layer of ``env`` (outermost first): the states of the numpy generators it holds (its own and its spaces')
    and the attributes in ``_KEPT_ATTRIBUTES``."""
    out = []
    for layer in _layers(env):
        state: dict[str, Any] = {}
        for name, value in vars(layer).items():
            if isinstance(value, np.random.Generator):
                state[name] = copy.deepcopy(value.bit_generator.state)
            elif isinstance(value, gym.spaces.Space) and getattr(value, "_np_random", None) is not None:
                state[name] = ("space", copy.deepcopy(value.np_random.bit_generator.state))
            elif name in _KEPT_ATTRIBUTES:
                state[name] = ("value", copy.deepcopy(value))
        out.append(state)
    return out


def set_env_random_state(env: gym.Env, states: list[dict[str, Any]]) -> None:
    """Put back what :func:`env_random_state` read (the env must be built the same way)."""
    layers = _layers(env)
    if len(layers) != len(states):
        raise ValueError(f"the env has {len(layers)} layers, the checkpoint {len(states)}: it was built another way")
    for layer, state in zip(layers, states):
        for name, value in state.items():
            if isinstance(value, tuple) and value[0] == "value":
                setattr(layer, name, copy.deepcopy(value[1]))
            elif isinstance(value, tuple) and value[0] == "space":
                getattr(layer, name).np_random.bit_generator.state = copy.deepcopy(value[1])
            else:
                getattr(layer, name).bit_generator.state = copy.deepcopy(value)


class ResumableEnv(gym.Wrapper):
    """Records the first and the last reset (seed, options and the generators' states before it), so that a checkpoint
    taken right after a reset can put a fresh env of the same make into the same state (:meth:`snapshot`, then
    :meth:`restore_on_next_reset` and one ``reset()`` through the outer wrappers)."""

    def __init__(self, env: gym.Env):
        super().__init__(env)
        self._first: dict[str, Any] | None = None
        self._last: dict[str, Any] | None = None
        self._resets = 0
        self._restore: dict[str, Any] | None = None

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        if self._restore is not None:
            return self._replay(self._restore)
        record = {"seed": seed, "options": copy.deepcopy(options), "random": env_random_state(self.env)}
        if self._first is None:
            self._first = record
        self._last = record
        self._resets += 1
        return self.env.reset(seed=seed, options=options)

    def snapshot(self) -> dict[str, Any]:
        return {"first": self._first, "last": self._last, "resets": self._resets, "now": env_random_state(self.env)}

    def restore_on_next_reset(self, snapshot: dict[str, Any]) -> None:
        self._restore = snapshot

    def _replay(self, snapshot: dict[str, Any]):
        self._restore = None
        first, last = snapshot["first"], snapshot["last"]
        result: Any = (None, {})
        if first is not None:  # what the first reset built (LunarLander's terrain under the uniform protocol)
            set_env_random_state(self.env, first["random"])
            result = self.env.reset(seed=first["seed"], options=first["options"])
            if snapshot["resets"] > 1:
                set_env_random_state(self.env, last["random"])
                result = self.env.reset(seed=last["seed"], options=last["options"])
        set_env_random_state(self.env, snapshot["now"])
        self._first, self._last, self._resets = first, last, snapshot["resets"]
        return result


def find_resumable(env: Any) -> ResumableEnv | None:
    """The :class:`ResumableEnv` inside ``env`` (a gym env or a one-env ``VecEnv``), or ``None``."""
    if hasattr(env, "envs"):
        if len(env.envs) != 1:
            return None
        env = env.envs[0]
    for layer in _layers(env):
        if isinstance(layer, ResumableEnv):
            return layer
    return None


def _global_random_state() -> dict[str, Any]:
    state = {"python": random.getstate(), "numpy": np.random.get_state(), "torch": th.get_rng_state()}
    if th.cuda.is_available() and th.cuda.is_initialized():
        state["cuda"] = th.cuda.get_rng_state_all()
    return state


def _set_global_random_state(state: dict[str, Any]) -> None:
    random.setstate(state["python"])
    np.random.set_state(state["numpy"])
    th.set_rng_state(state["torch"])
    if "cuda" in state and th.cuda.is_available():
        th.cuda.set_rng_state_all(state["cuda"])


def latest_checkpoint(folder: str, marker: str = "state.pkl") -> str | None:
    """The folder of the newest whole checkpoint in ``folder`` (one holding ``marker``), or ``None``."""
    try:
        with open(os.path.join(folder, "latest.json")) as f:
            path = os.path.join(folder, json.load(f)["step"])
    except (OSError, ValueError, KeyError, TypeError):
        return None
    return path if os.path.isfile(os.path.join(path, marker)) else None


def _state(model: Any, evaluation: EvalCallback, eval_env: Any, extra: dict[str, Any], random_state: dict[str, Any]):
    """What ``state.pkl`` holds beside a model's zip and replay buffer."""
    train_env, evaluation_env = find_resumable(model.get_env()), find_resumable(eval_env)
    return {
        "num_timesteps": model.num_timesteps,
        "random": random_state,
        "action_space": copy.deepcopy(model.action_space.np_random.bit_generator.state),
        "train_env": train_env.snapshot() if train_env is not None else None,
        "eval_env": evaluation_env.snapshot() if evaluation_env is not None else None,
        "evaluation": {k: copy.deepcopy(getattr(evaluation, k)) for k in _EVALUATION_FIELDS},
        "extra": extra,
    }


def _write_model(where: str, model: Any, state: dict[str, Any]) -> None:
    os.makedirs(where, exist_ok=True)
    model.save(os.path.join(where, "model.zip"))
    with open(os.path.join(where, "state.pkl"), "wb") as f:
        pickle.dump(state, f)


def _commit(folder: str, name: str, write) -> str:
    """``write(tmp)`` fills a temporary folder, synced and renamed to ``folder/name`` whole; then ``latest.json``
    (atomically) names it and the older checkpoints go."""
    os.makedirs(folder, exist_ok=True)
    tmp = os.path.join(folder, f".{name}{temp_tag()}")
    os.makedirs(tmp)
    try:
        write(tmp)
        for root, _, files in os.walk(tmp):
            for entry in files:
                fsync_path(os.path.join(root, entry))
            fsync_path(root)
        target = os.path.join(folder, name)
        shutil.rmtree(target, ignore_errors=True)
        os.replace(tmp, target)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    fsync_path(folder)
    with atomic_open(os.path.join(folder, "latest.json")) as f:
        json.dump({"step": name}, f)
    for entry in os.listdir(folder):  # the older checkpoints, and temporary folders of writers that died
        path = os.path.join(folder, entry)
        if entry == name or not os.path.isdir(path):
            continue
        pid = writer_pid(entry)
        if entry.startswith("step-") or (pid is not None and not pid_alive(pid)):
            shutil.rmtree(path, ignore_errors=True)
    return target


def save_checkpoint(folder: str, model: Any, evaluation: EvalCallback, eval_env: Any, extra: dict[str, Any]) -> str:
    """Write a checkpoint of ``model`` (and of its evaluation callback and envs) into ``folder``; returns its path."""

    def write(tmp: str) -> None:
        _write_model(tmp, model, _state(model, evaluation, eval_env, extra, _global_random_state()))
        model.save_replay_buffer(os.path.join(tmp, "replay_buffer.pkl"))

    return _commit(folder, f"step-{model.num_timesteps}", write)


GROUP_MARKER = "replay_buffers.pkl"


def save_group_checkpoint(folder: str, models: list[Any], evaluations: list[EvalCallback], eval_envs: list[Any],
                          extra: dict[str, Any]) -> str:  # fmt: skip
    """One checkpoint of seeds trained side by side (:class:`~sb3_offline.common.seed_batch.SeedBatch`), whole or not
    at all: ``step-<N>/replica-<k>/`` per replica (``model.zip``, ``state.pkl``, as :func:`save_checkpoint`), and one
    ``replay_buffers.pkl`` for all (one pickle: the dataset rows the replicas share are written once).
    ``models``: the replicas as ordinary models, taken out of the batch at this step."""
    if len({m.num_timesteps for m in models}) != 1:
        raise ValueError("the replicas of one checkpoint are at one step")
    random_state = _global_random_state()

    def write(tmp: str) -> None:
        for k, (model, evaluation, eval_env) in enumerate(zip(models, evaluations, eval_envs)):
            _write_model(os.path.join(tmp, f"replica-{k}"), model,
                         _state(model, evaluation, eval_env, extra, random_state))  # fmt: skip
        save_to_pkl(os.path.join(tmp, GROUP_MARKER), [m.replay_buffer for m in models])

    return _commit(folder, f"step-{models[0].num_timesteps}", write)


def load_group_buffers(checkpoint: str) -> list[Any]:
    """The replicas' replay buffers of a group checkpoint, in replica order."""
    return load_from_pkl(os.path.join(checkpoint, GROUP_MARKER))


def load_checkpoint_state(path: str) -> dict[str, Any]:
    with open(os.path.join(path, "state.pkl"), "rb") as f:
        return pickle.load(f)


def restore_checkpoint(model: Any, state: dict[str, Any], evaluation: EvalCallback, eval_env: Any) -> None:
    """Put a checkpoint's random states, envs and evaluations back, into a ``model`` loaded from its ``model.zip``
    (with ``force_reset=False``) and its replay buffer; ``eval_env`` is the evaluation env (before EvalCallback wraps
    it), built as the checkpointed one was."""
    for env, snapshot in ((model.get_env(), state["train_env"]), (eval_env, state["eval_env"])):
        resumable = find_resumable(env)
        if snapshot is None or resumable is None:
            continue
        resumable.restore_on_next_reset(snapshot)
        (env.envs[0] if hasattr(env, "envs") else env).reset()  # through the outer wrappers (Monitor) too
    venv = model.get_env()
    if venv is not None:
        venv._reset_seeds()  # load() seeded the VecEnv for a reset that must not come: the env is where it was
    for name, value in state["evaluation"].items():
        setattr(evaluation, name, copy.deepcopy(value))
    model.action_space.np_random.bit_generator.state = copy.deepcopy(state["action_space"])
    _set_global_random_state(state["random"])


class CellCheckpoint(BaseCallback):
    """Saves a checkpoint every ``every`` timesteps, at the first point after that where the state is whole (see the
    module's docstring). ``write``: what saves it instead of :func:`save_checkpoint` of the model (a group of seeds
    trained side by side: :func:`save_group_checkpoint`)."""

    def __init__(self, folder: str, every: int, evaluation: EvalCallback | None, eval_env: Any, extra=None,
                 write=None):  # fmt: skip
        super().__init__()
        self.folder, self.every, self.evaluation, self.eval_env = folder, every, evaluation, eval_env
        self.extra = extra or (lambda: {})
        self.write = write
        self._due = every
        self._at_episode_start = True
        self.saved: list[int] = []

    def _on_training_start(self) -> None:
        self._due = (self.model.num_timesteps // self.every + 1) * self.every
        self._at_episode_start = True

    def _save(self) -> None:
        now = self.model.num_timesteps
        if self.write is not None:
            self.write()
        else:
            save_checkpoint(self.folder, self.model, self.evaluation, self.eval_env, self.extra())
        self.saved.append(now)
        self._due = (now // self.every + 1) * self.every

    def _on_step(self) -> bool:
        if self.locals.get("phase") == "offline":  # after a gradient step: nothing else in flight
            self._at_episode_start = True
            if self.num_timesteps >= self._due and not self._at_end():
                self._save()
            return True
        dones = self.locals.get("dones")
        self._at_episode_start = dones is not None and bool(np.all(dones))
        return True

    def _on_rollout_start(self) -> None:
        if self.model.num_timesteps >= self._due and self._at_episode_start and not self._at_end():
            self._save()

    def _at_end(self) -> bool:
        """The last step of the training: what is left is its final evaluation, and the cell stores itself."""
        return self.model.num_timesteps >= self.model._total_timesteps
